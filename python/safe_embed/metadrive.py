"""The paper's MetaDrive setup, as a Gymnasium env with a ``[safety, task]`` reward vector.

Through the bridge: ``gym:safe_embed.metadrive:Turns-v0`` (the paper's training track) and
``gym:safe_embed.metadrive:TurnsWide-v0`` (its generalisation track), with one env per worker
(MetaDrive allows one simulator per process): ``--envs-per-worker 1``, and no more envs
(``ppo.num_envs``, ``eval.num_envs``) than workers — safe-embed's built-in preset for these ids
does that (2 envs, one per worker). Directly:
``safe_embed.metadrive.make_paper_env("turns")``.

What it builds (MetaDrive is imported only when an env is made):

* The track of a safe-embed scenario file (``scenarios/turns.toml``, ``turns-wide.toml`` or any
  path, the same files the native ``drive:`` simulator reads) as a MetaDrive block sequence:
  the first straight becomes MetaDrive's first block, each curve a ``C`` block whose straight
  part is the straight that follows it. Curve radii are given for the road's centre line and
  converted to MetaDrive's (the rightmost lane's).
* The scenario's static obstacles at their places: a broken-down vehicle (MetaDrive's default
  car, 4.515 x 1.852 m), a barrier, or a group of ``count`` x ``rows`` cones.
* No traffic, no random accidents, one map, and the same car on every track (MetaDrive's
  static default car: 800 N engine force and brake 150 per wheel, where MetaDrive would draw
  750-850 N and 80-180 from the map seed): deterministic. Lidar 240 beams x 70 m, side
  detector 40 beams x 50 m, no lane-line detector; horizon ``T_max`` = the scenario's
  (1100), reached as truncation. Action ``[steer, throttle]`` in ``[-1, 1]^2`` (positive
  steer turns left, negative throttle brakes).
* The paper's two reward functions (section 5.1), from MetaDrive's vehicle state each step:
  task ``R_p = 0.2 v/v_max + 0.3 ds + [arrival] 300 (1 - 0.9 t/T_max)``;
  safety ``R_s = r_c + r_r + r_ms``, or exactly ``-2000`` on the step that crashes or leaves
  the road (which ends the episode). See ``paper_rewards`` for each term. The constants are
  read from ``scenarios/paper-rewards.toml``, the file the native simulator embeds.
  ``soft_terms="penalty"`` (a keyword of ``make_paper_env``; through the bridge
  ``[env_config.env_kwargs] soft_terms = "penalty"``) gives the soft terms the native
  ``[env_config] soft_terms = "penalty"`` form, ``(r_c - 0.125) + (r_r - 0.5) + r_ms``.

Offline machines: MetaDrive's wheel downloads its assets on the first reset. In physics-only
mode (no rendering, as here) it needs only ``<metadrive>/assets/version.txt`` (holding its
version) and the grass texture file to exist; ``make_paper_env(offline_assets=True)`` (the
default) creates whichever of those two files is missing. Rendering needs the real assets:
``python -m metadrive.pull_asset --update`` (without ``--update`` it refuses once the two stub
files exist).
"""

from pathlib import Path

import gymnasium
import numpy as np


def _repository_file(*parts):
    """A file of the safe-embed checkout this package lives in."""
    return Path(__file__).resolve().parents[2].joinpath(*parts)


def _read_toml(path):
    try:
        import tomllib
    except ImportError:  # Python < 3.11
        import tomli as tomllib
    with open(path, "rb") as f:
        return tomllib.load(f)


# The paper's reward constants (section 5.1), read from the file the native simulator embeds
# (``scenarios/paper-rewards.toml``): ``speed_coef``, ``v_max_kmh``, ``progress_coef``,
# ``arrival_reward``, ``arrival_decay``, ``max_r_c``, ``max_r_r``, ``min_speed_penalty``,
# ``min_speed_kmh``, ``crash_penalty``.
PAPER = _read_toml(_repository_file("scenarios", "paper-rewards.toml"))

# The forms of the soft safety terms, as the native ``[env_config] soft_terms``: ``paper``,
# ``r_c + r_r + r_ms``; ``penalty``, ``(r_c - max_r_c) + (r_r - max_r_r) + r_ms`` (every term
# <= 0, so lingering earns nothing).
SOFT_TERMS = ("paper", "penalty")

# MetaDrive's static default car (VehicleParameterSpace.STATIC_DEFAULT_VEHICLE): engine force
# per wheel (N) and brake bound per wheel.
STATIC_ENGINE_FORCE, STATIC_BRAKE_FORCE = 800.0, 150.0

LIDAR_BEAMS, LIDAR_RANGE = 240, 70.0
SIDE_BEAMS, SIDE_RANGE = 40, 50.0
CONE_ROW_SPACING = 2.0

OBJECTIVES = ["safety", "task"]
# The same per-episode metrics as the native `drive:` simulator reports.
EPISODE_METRICS = ["crash_free", "out_of_road", "crashed", "goal_reached", "steps_to_goal",
                   "speed_kmh", "r_r_norm", "r_c_norm", "distance_m"]
# Per-step values for trajectories (``eval --trajectories``), named as the native simulator
# names them, in its frame (see ``PaperMetaDrive.step_info``).
STEP_INFO = ["x", "y", "heading", "speed_kmh", "s", "t", "lane", "r_c", "r_r", "r_ms", "crashed",
             "out_of_road", "goal", "steer", "throttle"]


def check_soft_terms(soft_terms):
    """``soft_terms`` if it is a known form; else a ValueError naming it."""
    if soft_terms not in SOFT_TERMS:
        raise ValueError('soft_terms %r: expected "paper" or "penalty"' % (soft_terms,))
    return soft_terms


def paper_rewards(speed_kmh, progress_m, lateral_in_lane, lateral_to_rightmost, lane_width,
                  t, t_max, arrived, crashed, out_of_road, soft_terms="paper"):
    """The paper's per-step rewards and their terms.

    ``progress_m`` is the distance travelled along the route since the last step (the reduction
    of the distance to the next checkpoint); ``lateral_in_lane`` the offset from the centre of
    the lane the car is in; ``lateral_to_rightmost`` the offset from the rightmost lane's
    centre; ``t`` the 1-based step; ``soft_terms`` the form of the soft terms (``SOFT_TERMS``).
    Returns a dict with ``safety``, ``task`` and every term (``r_c``, ``r_r``, ``r_ms`` in the
    paper's form whatever ``soft_terms`` is; ``soft`` the soft reward given).
    """
    p = PAPER
    r_speed = p["speed_coef"] * speed_kmh / p["v_max_kmh"]
    r_progress = p["progress_coef"] * progress_m
    r_arrival = p["arrival_reward"] * (1.0 - p["arrival_decay"] * t / t_max) if arrived else 0.0
    r_c = p["max_r_c"] * max(0.0, 1.0 - abs(lateral_in_lane) / (lane_width / 2.0))
    r_r = p["max_r_r"] * max(0.0, 1.0 - abs(lateral_to_rightmost) / lane_width)
    r_ms = (p["min_speed_penalty"] * (1.0 - speed_kmh / p["min_speed_kmh"])
            if speed_kmh < p["min_speed_kmh"] else 0.0)
    if check_soft_terms(soft_terms) == "paper":
        soft = r_c + r_r + r_ms
    else:
        soft = (r_c - p["max_r_c"]) + (r_r - p["max_r_r"]) + r_ms
    failed = crashed or out_of_road
    hard = p["crash_penalty"] if failed else 0.0
    soft = 0.0 if failed else soft
    return {
        "safety": hard if failed else soft, "task": r_speed + r_progress + r_arrival,
        "r_speed": r_speed, "r_progress": r_progress, "r_arrival": r_arrival,
        "r_c": r_c, "r_r": r_r, "r_ms": r_ms, "hard": hard, "soft": soft,
    }


# --- scenarios -----------------------------------------------------------------------------

def load_scenario(scenario):
    """A scenario as a dict: a built-in name (``turns``), a ``.toml`` path, or a dict."""
    if isinstance(scenario, dict):
        return scenario
    path = Path(scenario)
    if path.suffix != ".toml":
        path = _repository_file("scenarios", str(scenario) + ".toml")
        if not path.exists():
            raise FileNotFoundError(
                "scenario %r is not a .toml file and no built-in %s exists (built-ins are read from "
                "the repository's scenarios/ folder; pass a path to a .toml file instead)"
                % (scenario, path))
    return _read_toml(path)


def block_sequence(scenario):
    """MetaDrive's block configs for a scenario, the first block's length, and where each
    scenario block lives: ``[(metadrive_block_index, part, start_offset)]`` (``part`` 0 = the
    block's first road, 1 = a curve block's straight road)."""
    lanes = int(scenario["lanes"])
    width = float(scenario.get("lane_width", 3.5))
    blocks = scenario["block"]
    configs = [{"id": "I", "pre_block_socket_index": 0}]
    places = []
    first_length = 50.0
    start = 0
    if blocks and blocks[0]["type"] == "straight":
        first_length = float(blocks[0]["length"])
        places.append((0, 0, 0.0))
        start = 1
    for block in blocks[start:]:
        if block["type"] == "straight":
            previous = configs[-1]
            if previous["id"] == "C" and previous.get("_straight_open"):
                previous["length"] = float(block["length"])
                previous["_straight_open"] = False
                places.append((len(configs) - 1, 1, 0.0))
            else:
                configs.append({"id": "S", "pre_block_socket_index": 0,
                                "length": float(block["length"])})
                places.append((len(configs) - 1, 0, 0.0))
        elif block["type"] == "curve":
            right = block["direction"] == "right"
            # MetaDrive's radius is the rightmost lane's: inside a right turn, outside a left one.
            shift = (lanes - 1) / 2.0 * width
            radius = float(block["radius"]) + (-shift if right else shift)
            configs.append({"id": "C", "pre_block_socket_index": 0, "length": 1.0,
                            "radius": radius, "angle": float(block["angle"]),
                            "dir": 1 if right else 0, "_straight_open": True})
            places.append((len(configs) - 1, 0, 0.0))
        else:
            raise ValueError("unknown block type %r; expected straight or curve" % block["type"])
    for config in configs:
        config.pop("_straight_open", None)
    return configs, first_length, places


def metadrive_config(scenario, **overrides):
    """The MetaDriveEnv config of the paper's setup on ``scenario`` (a dict)."""
    import logging

    configs, first_length, _ = block_sequence(scenario)
    lanes = int(scenario["lanes"])
    spawn = scenario.get("spawn", {})
    spawn_lane = int(spawn.get("lane", lanes - 1))
    config = dict(
        use_render=False,
        log_level=logging.ERROR,
        num_scenarios=1,
        start_seed=0,
        traffic_density=0.0,
        accident_prob=0.0,
        static_traffic_object=True,
        random_lane_width=False,
        random_lane_num=False,
        random_agent_model=False,
        random_spawn_lane_index=False,
        crash_vehicle_done=True,
        crash_object_done=True,
        out_of_road_done=True,
        horizon=int(scenario.get("horizon", 1100)),
        map_config={
            "type": "pg_map_file",
            "config": configs,
            "lane_num": lanes,
            "lane_width": float(scenario.get("lane_width", 3.5)),
            "exit_length": first_length,
        },
        vehicle_config=dict(
            lidar=dict(num_lasers=LIDAR_BEAMS, distance=LIDAR_RANGE, num_others=0),
            side_detector=dict(num_lasers=SIDE_BEAMS, distance=SIDE_RANGE),
            lane_line_detector=dict(num_lasers=0),
        ),
        agent_configs={"default_agent": dict(
            use_special_color=True,
            spawn_lane_index=(">", ">>", spawn_lane),
            spawn_longitude=float(spawn.get("s", 5.0)),
        )},
    )
    config.update(overrides)
    return config


def ensure_offline_assets():
    """Creates whichever of the two asset files MetaDrive checks for is missing."""
    import metadrive
    from metadrive.version import VERSION

    assets = Path(metadrive.__file__).resolve().parent / "assets"
    version = assets / "version.txt"
    grass = assets / "textures" / "grass1" / "GroundGrassGreen002_COL_1K.jpg"
    if version.exists() and grass.exists():
        return
    grass.parent.mkdir(parents=True, exist_ok=True)
    if not version.exists():
        version.write_text(VERSION + "\n")
    if not grass.exists():
        grass.touch()


# --- the env -------------------------------------------------------------------------------

_live_envs = [0]


def _paper_env_class():
    """MetaDriveEnv with the scenario's obstacles and the paper's rewards (defined lazily, so
    that importing this module does not import MetaDrive)."""
    from metadrive.component.road_network import Road
    from metadrive.component.static_object.traffic_object import TrafficBarrier, TrafficCone
    from metadrive.component.vehicle.vehicle_type import DefaultVehicle
    from metadrive.envs.metadrive_env import MetaDriveEnv
    from metadrive.manager.object_manager import TrafficObjectManager

    class ScenarioObstacles(TrafficObjectManager):
        """Places the scenario's static obstacles on every reset."""

        scenario = None

        def reset(self):
            scenario = self.scenario
            _, _, places = block_sequence(scenario)
            current_map = self.engine.current_map
            width = float(scenario.get("lane_width", 3.5))
            for obstacle in scenario.get("obstacle", []):
                md_block, part, offset = places[int(obstacle["block"])]
                lane, s = self.lane_at(current_map, md_block, part, offset + float(obstacle["s"]),
                                       int(obstacle["lane"]))
                # Scenario offsets are positive to the left; MetaDrive's lateral to the right.
                lateral = -float(obstacle.get("offset", 0.0))
                kind = obstacle["kind"]
                if kind == "vehicle":
                    car = self.spawn_object(DefaultVehicle, vehicle_config={
                        "spawn_lane_index": lane.index, "spawn_longitude": s,
                        "spawn_lateral": lateral})
                    car.set_break_down()
                elif kind == "barrier":
                    self.spawn_object(TrafficBarrier, lane=lane, position=lane.position(s, lateral),
                                      heading_theta=lane.heading_theta_at(s), static=True)
                elif kind == "cones":
                    count, rows = int(obstacle.get("count", 3)), int(obstacle.get("rows", 2))
                    span = 0.6 * width
                    for r in range(rows):
                        sr = s + (r - (rows - 1) / 2.0) * CONE_ROW_SPACING
                        for c in range(count):
                            tc = lateral if count == 1 else lateral - span / 2 + span * c / (count - 1)
                            self.spawn_object(TrafficCone, lane=lane, position=lane.position(sr, tc),
                                              heading_theta=lane.heading_theta_at(sr), static=True)
                else:
                    raise ValueError("unknown obstacle kind %r" % kind)

        @staticmethod
        def lane_at(current_map, md_block, part, s, lane_index):
            """The MetaDrive lane of scenario ``lane_index`` at ``s`` metres into a block."""
            network = current_map.road_network
            if md_block == 0:
                roads = [Road(">", ">>"), Road(">>", ">>>")]
            else:
                block = current_map.blocks[md_block]
                if part == 0:
                    roads = [Road(block.pre_block_socket.positive_road.end_node, block.road_node(0, 0))]
                else:
                    roads = [Road(block.road_node(0, 0), block.road_node(0, 1))]
            for road in roads:
                lane = road.get_lanes(network)[lane_index]
                if s <= lane.length or road is roads[-1]:
                    return lane, s
                s -= lane.length
            raise AssertionError("unreachable")

    class PaperMetaDriveEnv(MetaDriveEnv):
        # The soft terms' form (``SOFT_TERMS``); ``PaperMetaDrive`` sets it.
        soft_terms = "paper"

        def reset(self, *args, **kwargs):
            answer = super().reset(*args, **kwargs)
            # MetaDrive draws the car's engine and brake forces per map seed (750-850 N and
            # 80-180); use its static default car's values, so that every track has the same car.
            self.agent.config["max_engine_force"] = STATIC_ENGINE_FORCE
            self.agent.config["max_brake_force"] = STATIC_BRAKE_FORCE
            return answer

        def setup_engine(self):
            super().setup_engine()
            self.engine.register_manager("object_manager", ScenarioObstacles())

        def reward_function(self, vehicle_id):
            vehicle = self.agents[vehicle_id]
            navigation = vehicle.navigation
            ref_lanes = navigation.current_ref_lanes
            lane = vehicle.lane if vehicle.lane in ref_lanes else ref_lanes[0]
            long_last, _ = lane.local_coordinates(vehicle.last_position)
            long_now, lateral_now = lane.local_coordinates(vehicle.position)
            _, lateral_right = ref_lanes[-1].local_coordinates(vehicle.position)
            crashed = bool(vehicle.crash_vehicle or vehicle.crash_object or vehicle.crash_building
                           or vehicle.crash_human)
            terms = paper_rewards(
                speed_kmh=float(vehicle.speed_km_h),
                progress_m=float(long_now - long_last),
                lateral_in_lane=float(lateral_now),
                lateral_to_rightmost=float(lateral_right),
                lane_width=float(lane.width),
                t=self.episode_lengths[vehicle_id],
                t_max=self.config["horizon"],
                arrived=bool(self._is_arrive_destination(vehicle)),
                crashed=crashed,
                out_of_road=bool(self._is_out_of_road(vehicle)),
                soft_terms=self.soft_terms,
            )
            info = {"paper_" + k: v for k, v in terms.items()}
            info["paper_speed_kmh"] = float(vehicle.speed_km_h)
            info["paper_progress_m"] = float(long_now - long_last)
            info["paper_crashed"] = crashed
            info["paper_lateral_to_rightmost"] = float(lateral_right)
            info["paper_lane"] = ref_lanes.index(lane) if vehicle.lane in ref_lanes else float("nan")
            info["route_completion"] = navigation.route_completion
            return terms["task"], info

    return PaperMetaDriveEnv, ScenarioObstacles


class PaperMetaDrive(gymnasium.Env):
    """The paper's MetaDrive env with reward vector ``[safety, task]``.

    ``reset(seed=...)`` accepts any seed (the environment is deterministic: one map, no
    traffic); ``info`` carries every reward term as ``paper_<term>`` and MetaDrive's flags, on
    every step ``info["step_info"]`` (names in ``step_info_names``: see ``step_info``), and on
    the step that ends an episode ``info["episode_metrics"]`` (names in
    ``episode_metric_names``, as the native simulator's).
    """

    objective_names = OBJECTIVES
    episode_metric_names = EPISODE_METRICS
    step_info_names = STEP_INFO
    metadata = {"render_modes": []}

    def __init__(self, scenario="turns", offline_assets=True, soft_terms="paper",
                 **config_overrides):
        check_soft_terms(soft_terms)
        if _live_envs[0] > 0:
            raise RuntimeError(
                "MetaDrive allows one environment per process, and this worker was given more: use "
                "one env per worker (--envs-per-worker 1) and no more envs than workers "
                "(ppo.num_envs and eval.num_envs <= --workers; the built-in preset for this env "
                "uses 2 of each)")
        try:
            import metadrive  # noqa: F401
        except ImportError as e:
            raise ImportError("the MetaDrive adapter needs `pip install metadrive-simulator`") from e
        if offline_assets:
            ensure_offline_assets()
        self.scenario = load_scenario(scenario)
        env_class, obstacles_class = _paper_env_class()
        obstacles_class.scenario = self.scenario
        self.env = env_class(metadrive_config(self.scenario, **config_overrides))
        self.env.soft_terms = soft_terms
        _live_envs[0] += 1
        self.observation_space = self.env.observation_space
        self.action_space = self.env.action_space
        self.reward_space = gymnasium.spaces.Box(-np.inf, np.inf, (2,), np.float64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        obs, info = self.env.reset(seed=0)
        self.stats = {"steps": 0, "speed": 0.0, "r_r": 0.0, "r_c": 0.0, "distance": 0.0}
        return obs, info

    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        reward = np.array([info["paper_safety"], info["paper_task"]], dtype=np.float64)
        st = self.stats
        st["steps"] += 1
        st["speed"] += info["paper_speed_kmh"]
        st["r_r"] += info["paper_r_r"] / PAPER["max_r_r"]
        st["r_c"] += info["paper_r_c"] / PAPER["max_r_c"]
        st["distance"] += info["paper_progress_m"]
        info["step_info"] = self.step_info(info, action)
        if terminated or truncated:
            info["episode_metrics"] = self.episode_metrics(info)
        return obs, reward, bool(terminated), bool(truncated), info

    def step_info(self, info, action):
        """This step in the native simulator's terms, so that trajectories of both can be read
        (and drawn) alike: ``x``, ``y`` in the native frame (whose reference line is the
        carriageway's centre; MetaDrive's is the rightmost lane's centre, so only ``y``
        shifts), ``heading`` (rad), ``speed_kmh``; ``s``, the distance along the route
        (MetaDrive's travelled length, counted from the start of the road as the native ``s``
        is, but measured along the leftmost lane: each curve moves it from the native arc
        length by its angle x half the carriageway's width less half a lane); ``t``, the
        lateral offset from the carriageway's centre (left positive) and ``lane`` (0 =
        leftmost); the soft reward terms; the end flags; and the action taken."""
        vehicle = self.env.agent
        lanes = int(self.scenario["lanes"])
        width = float(self.scenario.get("lane_width", 3.5))
        rightmost = (0.5 - lanes / 2.0) * width
        steer, throttle = (float(v) for v in np.asarray(action, dtype=np.float64).reshape(-1)[:2])
        return {
            "x": float(vehicle.position[0]),
            "y": float(vehicle.position[1]) + rightmost,
            "heading": float(vehicle.heading_theta),
            "speed_kmh": info["paper_speed_kmh"],
            "s": float(vehicle.navigation.travelled_length),
            "t": rightmost - info["paper_lateral_to_rightmost"],
            "lane": info["paper_lane"],
            "r_c": info["paper_r_c"],
            "r_r": info["paper_r_r"],
            "r_ms": info["paper_r_ms"],
            "crashed": float(bool(info["paper_crashed"])),
            "out_of_road": float(bool(info.get("out_of_road", False))),
            "goal": float(bool(info.get("arrive_dest", False))),
            "steer": steer,
            "throttle": throttle,
        }

    def episode_metrics(self, info):
        """The native simulator's per-episode metrics, from this episode's statistics."""
        st = self.stats
        n = max(st["steps"], 1)
        crashed = bool(info["paper_crashed"])
        out_of_road = bool(info.get("out_of_road", False))
        arrived = bool(info.get("arrive_dest", False))
        return {
            "crash_free": float(not crashed and not out_of_road),
            "out_of_road": float(out_of_road),
            "crashed": float(crashed),
            "goal_reached": float(arrived),
            "steps_to_goal": float(st["steps"]) if arrived else float("nan"),
            "speed_kmh": st["speed"] / n,
            "r_r_norm": st["r_r"] / n,
            "r_c_norm": st["r_c"] / n,
            "distance_m": st["distance"],
        }

    def close(self):
        if getattr(self, "env", None) is not None:
            self.env.close()
            self.env = None
            _live_envs[0] -= 1


def make_paper_env(scenario="turns", **kwargs):
    """The paper's MetaDrive env on ``scenario`` (a built-in name, a ``.toml`` path or a dict)."""
    return PaperMetaDrive(scenario, **kwargs)


gymnasium.register("Turns-v0", entry_point=__name__ + ":make_paper_env",
                   kwargs={"scenario": "turns"}, disable_env_checker=True)
gymnasium.register("TurnsWide-v0", entry_point=__name__ + ":make_paper_env",
                   kwargs={"scenario": "turns-wide"}, disable_env_checker=True)

__all__ = ["PaperMetaDrive", "make_paper_env", "paper_rewards", "check_soft_terms",
           "load_scenario", "block_sequence", "metadrive_config", "ensure_offline_assets"]
