"""Replays an action sequence in the paper's MetaDrive env and reports what happened, for the
parity check against the native ``drive:`` simulator (``se_drive::parity``).

Protocol: one JSON object on stdin, ``{"scenario": "turns", "actions": [[steer, throttle], ...],
"map": true}``; one JSON object on stdout:

* ``"steps"``: the state after ``reset`` and after each action until the episode ends, each
  ``{"obs": [297 values], "x", "y", "heading", "speed_kmh", "crashed", "out_of_road",
  "arrived"}`` (MetaDrive's world frame; heading in radians);
* ``"map"`` (when asked): the positive-direction roads in route order, each with its lanes'
  start/end, length, width and (curves) centre, radius and direction, sampled points of every
  lane's centre line and of the carriageway's two outer edges; the spawn pose; the static
  obstacles with their footprints (a cone's ``radius``; a box's extent ``along`` its heading and
  ``across`` it).

``python -m safe_embed.md_replay < request.json``. MetaDrive prints its banner on stdout, so the
answer is the last line of stdout.
"""

import json
import math
import sys

import numpy as np

from safe_embed.metadrive import make_paper_env


def _state(vehicle, obs, info):
    return {
        "obs": [float(v) for v in obs],
        "x": float(vehicle.position[0]),
        "y": float(vehicle.position[1]),
        "heading": float(vehicle.heading_theta),
        "speed_kmh": float(vehicle.speed_km_h),
        "crashed": bool(info.get("paper_crashed", False)),
        "out_of_road": bool(info.get("out_of_road", False)),
        "arrived": bool(info.get("arrive_dest", False)),
    }


def _lane(lane):
    d = {"kind": type(lane).__name__, "length": float(lane.length), "width": float(lane.width),
         "start": [float(v) for v in lane.position(0.0, 0.0)],
         "end": [float(v) for v in lane.position(lane.length, 0.0)]}
    if hasattr(lane, "center"):
        d.update(centre=[float(v) for v in lane.center], radius=float(lane.radius),
                 direction=int(lane.direction), angle=float(lane.angle))
    samples = np.linspace(0.0, lane.length, 9)
    d["centre_line"] = [[float(v) for v in lane.position(s, 0.0)] for s in samples]
    d["left_edge"] = [[float(v) for v in lane.position(s, -lane.width / 2)] for s in samples]
    d["right_edge"] = [[float(v) for v in lane.position(s, lane.width / 2)] for s in samples]
    return d


def describe_map(env):
    """The route's roads, the spawn and the static obstacles (see the module doc)."""
    md = env.env
    vehicle = md.agent
    network = md.engine.current_map.road_network
    checkpoints = vehicle.navigation.checkpoints
    roads = []
    for a, b in zip(checkpoints[:-1], checkpoints[1:]):
        roads.append({"from": a, "to": b, "lanes": [_lane(l) for l in network.graph[a][b]]})
    obstacles = []
    for obj in md.engine.get_objects().values():
        if obj is vehicle:
            continue
        kind = type(obj).__name__
        entry = {"kind": kind, "x": float(obj.position[0]), "y": float(obj.position[1]),
                 "heading": float(obj.heading_theta)}
        if kind == "TrafficCone":
            entry["radius"] = float(obj.RADIUS)
        elif kind == "TrafficBarrier":
            # Its collision box is WIDTH along its heading and LENGTH across it.
            entry["along"], entry["across"] = float(obj.WIDTH), float(obj.LENGTH)
        else:
            entry["along"], entry["across"] = float(obj.LENGTH), float(obj.WIDTH)
        obstacles.append(entry)
    return {
        "roads": roads,
        "spawn": {"x": float(vehicle.position[0]), "y": float(vehicle.position[1]),
                  "heading": float(vehicle.heading_theta)},
        "obstacles": obstacles,
        "max_lane_width": float(md.engine.current_map.MAX_LANE_WIDTH),
    }


def replay(scenario, actions, want_map=False):
    """Runs ``actions`` from the spawn; stops at the end of the episode."""
    env = make_paper_env(scenario)
    try:
        obs, info = env.reset(seed=0)
        vehicle = env.env.agent
        steps = [_state(vehicle, obs, info)]
        answer = {"map": describe_map(env)} if want_map else {}
        for action in actions:
            a = [float(v) if math.isfinite(float(v)) else 0.0 for v in action]
            obs, _, terminated, truncated, info = env.step(np.asarray(a, dtype=np.float32))
            steps.append(_state(vehicle, obs, info))
            if terminated or truncated:
                break
        answer["steps"] = steps
        return answer
    finally:
        env.close()


def main():
    request = json.load(sys.stdin)
    answer = replay(request.get("scenario", "turns"), request.get("actions", []),
                    bool(request.get("map", False)))
    sys.stdout.write("\n" + json.dumps(answer) + "\n")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
