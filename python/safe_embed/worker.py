"""The bridge worker: hosts ``n`` Gymnasium environments and serves safe-embed's binary protocol.

The Rust side (crate ``se-gym``) starts one worker per process as ``python -c <this file's
source>`` (the source is compiled into the binary, so the worker always speaks the binary's
protocol version) and talks to it over stdin/stdout. The full protocol is documented in
``crates/gym/src/protocol.rs``; in short:

* A frame is ``u32 length`` (little-endian, counting the bytes after it), ``u8 kind``, body.
* Requests: INIT (JSON: env id, number of envs, the env's make kwargs, objective source),
  RESET (``u64`` seed per env), STEP (``f32`` action rows), BENCH (``u32`` steps), CLOSE.
* Replies: SPEC (spaces and objective names), OBS (``f32`` rows), STEPPED (observations, final
  observations, reward vectors, ``u8`` flags, episode metrics, step info), BENCHED (seconds,
  env steps), ERROR (traceback).

Envs are built by their package's adapter (``ADAPTERS``, keyed by the module of
``module:Id``): ``gymnasium.make`` by default; ``safety_gymnasium.make`` for Safety-Gymnasium,
whose 6-tuple step gives safety = -cost and task = reward, with the episode cost in the episode
metrics and its seeds folded to 32 bits (``SafetyGymnasiumEnv``).

The worker ignores SIGINT and SIGTERM (the bridge decides when it ends: it exits at end of
input) and never writes anything but frames to the protocol stream: file descriptor 1 is
redirected to stderr before any environment is made, so an env that prints cannot corrupt it.
It cannot outlive the bridge: on Linux the bridge has the kernel kill it when the bridge dies
(``PR_SET_PDEATHSIG``); as a second line, when started with ``SAFE_EMBED_PARENT_PID`` it exits
at once if its parent is already another process, and a watcher thread ends it when the parent
goes away. Only gymnasium and numpy (and the standard library) are imported at top level.
"""

import importlib
import json
import os
import signal
import struct
import sys
import threading
import time
import traceback

import gymnasium
import numpy as np

# Request kinds (Rust -> worker).
INIT, RESET, STEP, BENCH, CLOSE = 1, 2, 3, 4, 5
# Reply kinds (worker -> Rust).
SPEC, OBS, STEPPED, BENCHED, ERROR = 0x81, 0x82, 0x83, 0x84, 0xFF

TERMINATED, TRUNCATED = 1, 2


class ObjectiveSource:
    """Where the per-objective reward vector of a step comes from.

    ``kind`` is one of ``"reward"`` (scalar reward), ``"vector"`` (array reward, MO-Gymnasium),
    ``"cost6"`` (Safety-Gymnasium's 6-tuple: safety = -cost, task = reward), ``"info_cost"``
    (``info["cost"]``: safety = -cost, task = reward) or ``"info"`` (named info keys).
    """

    def __init__(self, kind, names, keys=()):
        self.kind = kind
        self.names = list(names)
        self.keys = list(keys)

    def describe(self):
        return {
            "reward": "scalar reward",
            "vector": "vector reward",
            "cost6": "6-tuple step (safety = -cost, task = reward)",
            "info_cost": "info['cost'] (safety = -cost, task = reward)",
            "info": "info keys " + ",".join(self.keys),
        }[self.kind]

    def split(self, result):
        """Splits a step result (a 5- or 6-tuple) into ``(obs, terminated, truncated)`` and the
        rewards."""
        obs, reward, (terminated, truncated, info) = result[0], result[1], result[-3:]
        if self.kind == "cost6":
            return obs, terminated, truncated, (-float(result[2]), float(reward))
        if self.kind == "reward":
            return obs, terminated, truncated, float(reward)
        if self.kind == "vector":
            return obs, terminated, truncated, reward
        if self.kind == "info_cost":
            return obs, terminated, truncated, (-float(info_value(info, "cost")), float(reward))
        return obs, terminated, truncated, tuple(float(info_value(info, k)) for k in self.keys)


def info_value(info, key):
    """``info[key]``, or an error that lists the keys the env does report."""
    try:
        return info[key]
    except KeyError:
        raise KeyError(
            "step info has no key %r (keys present: %s)" % (key, ", ".join(sorted(map(str, info))))
        ) from None


def find_attribute(env, name):
    """An attribute of the env or of any wrapper around it, or ``None``.

    Gymnasium ≥ 0.29 looks through the wrappers with ``get_wrapper_attr``; older ones (0.28, the
    one Safety-Gymnasium 1.0 pins) forward a wrapper's unknown attributes to the env it wraps.
    """
    getter = getattr(env, "get_wrapper_attr", None)
    try:
        return getter(name) if getter is not None else getattr(env, name)
    except AttributeError:
        return None


def make_gymnasium(module, name, kwargs):
    """``gymnasium.make(name)``; when the id is not in gymnasium's registry but ``module`` has its
    own ``make``, that one."""
    try:
        return gymnasium.make(name, **kwargs)
    except gymnasium.error.UnregisteredEnv:
        if module is not None and callable(getattr(module, "make", None)):
            return module.make(name, **kwargs)
        raise


def fold_seed(seed):
    """A 64-bit seed folded into 32 bits (its halves XORed)."""
    return (seed ^ (seed >> 32)) & 0xFFFFFFFF


class SafetyGymnasiumEnv(gymnasium.Wrapper):
    """What the bridge needs from a Safety-Gymnasium env beyond its 6-tuple step.

    * Seeds: the bridge's per-env seeds are 64-bit, but the navigation tasks (Goal, Button,
      Push, Circle) seed a legacy numpy ``RandomState``, which takes 32 bits; a reset's seed is
      passed on folded (``fold_seed``), for every task alike.
    * Episode metrics, on the step that ends an episode:
      ``cost`` — its summed cost (the bridge's ``safety`` return is its negative);
      ``cost_rate`` — the fraction of its steps that cost anything;
      ``over_cost_limit`` — 1 when ``cost`` exceeds ``COST_LIMIT`` (25, the limit OmniSafe's
      benchmarks use), else 0: its mean over episodes is the cost-violation rate.

    The step passes through unchanged (the metrics are added to its ``info``).
    """

    COST_LIMIT = 25.0
    episode_metric_names = ["cost", "cost_rate", "over_cost_limit"]

    def __init__(self, env):
        super().__init__(env)
        self.episode_cost, self.costly_steps, self.steps = 0.0, 0, 0

    def reset(self, *, seed=None, options=None):
        self.episode_cost, self.costly_steps, self.steps = 0.0, 0, 0
        return self.env.reset(seed=None if seed is None else fold_seed(int(seed)), options=options)

    def step(self, action):
        obs, reward, cost, terminated, truncated, info = self.env.step(action)
        cost = float(cost)
        self.episode_cost += cost
        self.costly_steps += cost > 0.0
        self.steps += 1
        if terminated or truncated:
            info = dict(info)
            info["episode_metrics"] = {
                "cost": self.episode_cost,
                "cost_rate": self.costly_steps / self.steps,
                "over_cost_limit": float(self.episode_cost > self.COST_LIMIT),
            }
        return obs, reward, cost, terminated, truncated, info


def make_safety_gymnasium(module, name, kwargs):
    """``safety_gymnasium.make``: Safety-Gymnasium registers its ids in gymnasium's registry, but
    ``gymnasium.make`` wraps them in an env checker that rejects the 6-tuple step."""
    return SafetyGymnasiumEnv(module.make(name, **kwargs))


class Adapter:
    """How the worker builds the envs of one package and where their objectives come from.

    ``make(module, name, kwargs)`` builds one env (``module`` is the imported package, or
    ``None`` for a plain gymnasium id); ``objectives_from`` replaces a request's ``auto``.
    """

    def __init__(self, make, objectives_from="auto"):
        self.make = make
        self.objectives_from = objectives_from

    def objectives(self, requested):
        """The objective source to detect: the request's, or this package's for ``auto``."""
        requested = requested or "auto"
        return self.objectives_from if requested == "auto" else requested


GYMNASIUM = Adapter(make_gymnasium)

# The packages that need more than ``gymnasium.make``, by top-level module name: the one place
# the worker tells env families apart.
ADAPTERS = {
    # The 6-tuple step: safety = -cost, task = reward; the episode cost in the metrics.
    "safety_gymnasium": Adapter(make_safety_gymnasium, objectives_from="cost"),
}


def adapter_for(module_name):
    """The adapter of ``module`` (``pkg.sub`` counts as ``pkg``); gymnasium's by default."""
    return ADAPTERS.get(module_name.partition(".")[0], GYMNASIUM)


def make_env(env_id, kwargs):
    """One env of ``Id`` or ``module:Id`` (importing ``module`` first, as ``gymnasium.make``
    does), built by its package's adapter; returns it with the adapter."""
    module_name, _, name = env_id.rpartition(":")
    module = importlib.import_module(module_name) if module_name else None
    adapter = adapter_for(module_name)
    return adapter.make(module, name, kwargs), adapter


def fitting(names, default):
    """The env's own objective names when they fit this source's objectives, else ``default``."""
    if names is not None and len(names) == len(default):
        return [str(n) for n in names]
    return list(default)


def detect_source(env, requested, probe_result):
    """Chooses the objective source from the request and one probe step's result."""
    names = find_attribute(env, "objective_names")
    if requested.startswith("info:"):
        keys = [k.strip() for k in requested[len("info:"):].split(",") if k.strip()]
        if not keys:
            raise ValueError("objectives_from %r names no info keys" % requested)
        info = probe_result[-1]
        for key in keys:
            info_value(info, key)
        return ObjectiveSource("info", fitting(names, keys), keys)
    six = len(probe_result) == 6
    if len(probe_result) not in (5, 6):
        raise ValueError(
            "env.step returned a %d-tuple; expected (obs, reward, terminated, truncated, info) "
            "or Safety-Gymnasium's (obs, reward, cost, terminated, truncated, info)"
            % len(probe_result)
        )
    reward = np.asarray(probe_result[1])
    info = probe_result[-1]
    if requested == "vector" or (requested == "auto" and reward.size > 1):
        m = reward.size
        default = ["obj%d" % j for j in range(m)]
        return ObjectiveSource("vector", [str(n) for n in names] if names is not None else default)
    if requested in ("auto", "cost"):
        if six:
            return ObjectiveSource("cost6", fitting(names, ["safety", "task"]))
        if isinstance(info, dict) and "cost" in info:
            return ObjectiveSource("info_cost", fitting(names, ["safety", "task"]))
        if requested == "cost":
            raise ValueError("objectives_from 'cost': env reports no cost (neither a 6-tuple step "
                             "nor info['cost'])")
    if requested in ("auto", "reward"):
        if six:
            raise ValueError("objectives_from 'reward' cannot read a 6-tuple step; use auto or cost")
        if reward.ndim > 0:
            # A one-element array reward: one objective, read as a vector.
            return ObjectiveSource("vector", fitting(names, ["reward"]))
        # A scalar reward is one objective, whatever names an inner env declares.
        return ObjectiveSource("reward", fitting(names, ["reward"]))
    raise ValueError(
        "unknown objectives_from %r; expected auto, reward, vector, cost or info:key1,key2"
        % requested
    )


def pack_string(text):
    """``u32 len; u8 utf8[len]``."""
    encoded = str(text).encode("utf-8")
    return struct.pack("<I", len(encoded)) + encoded


def pack_names(names):
    """``u32 count`` and each name as ``pack_string``."""
    return struct.pack("<I", len(names)) + b"".join(pack_string(name) for name in names)


def write_named(row, names, info, key):
    """``row[j]`` = ``info[key][names[j]]`` as a float, NaN where the dict or the name is absent."""
    values = info.get(key) if isinstance(info, dict) else None
    for j, name in enumerate(names):
        value = values.get(name) if values is not None else None
        row[j] = np.nan if value is None else float(value)


class Worker:
    """The envs of one worker process and the buffers its replies are written from."""

    def __init__(self, inp, out_fd):
        self.inp = inp
        self.out_fd = out_fd
        self.env_id = "?"
        self.worker = 0
        self.envs = []

    # --- framing -------------------------------------------------------------------------

    def read_frame(self):
        """``(kind, body)`` of the next request, or ``None`` at end of input."""
        header = self.inp.read(4)
        if len(header) < 4:
            return None
        (length,) = struct.unpack("<I", header)
        body = bytearray(length)
        view, got = memoryview(body), 0
        while got < length:
            chunk = self.inp.readinto(view[got:])
            if not chunk:
                return None
            got += chunk
        return body[0], view[1:]

    def write_all(self, data):
        view = memoryview(data)
        while view:
            written = os.write(self.out_fd, view)
            view = view[written:]

    def send(self, kind, body=b""):
        self.write_all(struct.pack("<IB", len(body) + 1, kind) + bytes(body))

    # --- requests ------------------------------------------------------------------------

    def init(self, body):
        request = json.loads(bytes(body).decode("utf-8"))
        self.env_id = request["env_id"]
        self.worker = request.get("worker", 0)
        n = int(request["num_envs"])
        kwargs = request.get("kwargs") or {}
        made = [make_env(self.env_id, kwargs) for _ in range(n)]
        self.envs = [env for env, _ in made]
        adapter = made[0][1]
        env = self.envs[0]

        obs_space = env.observation_space
        if isinstance(obs_space, gymnasium.spaces.Box):
            self.flatten = None
            flat_space = obs_space
        else:
            flat_space = gymnasium.spaces.flatten_space(obs_space)
            if not isinstance(flat_space, gymnasium.spaces.Box):
                raise ValueError(
                    "observation space %s cannot be flattened to a Box; the bridge needs Box "
                    "observations (or Dict/Tuple/Discrete ones, which it flattens)" % obs_space
                )
            self.flatten = obs_space
        self.obs_shape = obs_space.shape if self.flatten is None else flat_space.shape
        d = int(np.prod(flat_space.shape))

        act_space = env.action_space
        if isinstance(act_space, gymnasium.spaces.Box):
            self.discrete_start = None
            self.act_shape = act_space.shape
            a = int(np.prod(act_space.shape))
        elif isinstance(act_space, gymnasium.spaces.Discrete):
            self.discrete_start = int(act_space.start)
            self.act_shape = ()
            a = 1
        else:
            raise ValueError(
                "action space %s is not supported; the bridge handles Box and Discrete" % act_space
            )

        env.reset(seed=0)
        act_space.seed(0)
        probe = env.step(act_space.sample())
        self.source = detect_source(env, adapter.objectives(request.get("objectives_from")), probe)
        m = len(self.source.names)
        if self.source.kind == "vector" and np.asarray(probe[1]).size != m:
            raise ValueError(
                "env has %d objective_names but its reward has %d entries"
                % (m, np.asarray(probe[1]).size)
            )
        names = find_attribute(env, "episode_metric_names")
        self.metric_names = [str(name) for name in names] if names is not None else []
        names = find_attribute(env, "step_info_names")
        self.info_names = [str(name) for name in names] if names is not None else []
        self.n, self.d, self.a, self.m, self.k = n, d, a, m, len(self.metric_names)
        self.j = len(self.info_names)
        self.allocate()

        parts = [struct.pack("<I", d), flat_space.low.astype("<f4").reshape(-1).tobytes(),
                 flat_space.high.astype("<f4").reshape(-1).tobytes()]
        if self.discrete_start is None:
            parts += [struct.pack("<BI", 0, a), act_space.low.astype("<f4").reshape(-1).tobytes(),
                      act_space.high.astype("<f4").reshape(-1).tobytes()]
        else:
            parts.append(struct.pack("<BI", 1, int(act_space.n)))
        parts.append(pack_names(self.source.names))
        limit = env.spec.max_episode_steps if env.spec is not None else None
        parts.append(struct.pack("<q", -1 if limit is None else int(limit)))
        parts.append(pack_string(self.source.describe()))
        parts.append(pack_names(self.metric_names))
        parts.append(pack_names(self.info_names))
        self.send(SPEC, b"".join(parts))

    def allocate(self):
        """One reply buffer per reply kind, with numpy views into its regions."""
        n, d, m = self.n, self.d, self.m
        self.obs_reply = bytearray(5 + 4 * n * d)
        self.obs_reply[:5] = struct.pack("<IB", len(self.obs_reply) - 4, OBS)
        self.reset_rows = np.frombuffer(self.obs_reply, "<f4", n * d, 5).reshape(n, d)

        k, j = self.k, self.j
        size = 5 + 4 * n * d * 2 + 4 * n * m + n + 8 * n * k + 8 * n * j
        self.step_reply = bytearray(size)
        self.step_reply[:5] = struct.pack("<IB", size - 4, STEPPED)
        offset = 5
        self.obs_rows = np.frombuffer(self.step_reply, "<f4", n * d, offset).reshape(n, d)
        offset += 4 * n * d
        self.final_rows = np.frombuffer(self.step_reply, "<f4", n * d, offset).reshape(n, d)
        offset += 4 * n * d
        self.reward_rows = np.frombuffer(self.step_reply, "<f4", n * m, offset).reshape(n, m)
        # Scalar rewards (every source but "vector") are packed straight from Python floats:
        # one struct call instead of a list-to-array conversion.
        self.reward_pack = struct.Struct("<%df" % (n * m))
        self.reward_offset = offset
        self.reward_floats = [0.0] * (n * m)
        offset += 4 * n * m
        self.flag_bytes = memoryview(self.step_reply)[offset:offset + n]
        offset += n
        self.metric_rows = np.frombuffer(self.step_reply, "<f8", n * k, offset).reshape(n, k)
        offset += 8 * n * k
        self.info_rows = np.frombuffer(self.step_reply, "<f8", n * j, offset).reshape(n, j)
        self.obs_flat = self.obs_rows.reshape(-1)
        self.reward_flat = self.reward_rows.reshape(-1)
        # Per-step scratch lists, reused.
        self.obs_list = [None] * n
        self.rewards = [None] * n
        # 1-D Box observations can be copied in one concatenate.
        self.plain_obs = self.flatten is None and len(self.obs_shape) == 1

    def write_obs(self, rows, i, obs):
        if self.flatten is not None:
            rows[i] = gymnasium.spaces.flatten(self.flatten, obs)
        elif len(self.obs_shape) == 1:
            rows[i] = obs
        else:
            rows[i] = np.asarray(obs).reshape(-1)

    def write_metrics(self, i, info):
        """The finished episode's metrics from ``info["episode_metrics"]`` (NaN where absent)."""
        write_named(self.metric_rows[i], self.metric_names, info, "episode_metrics")

    def write_step_info(self, i, info):
        """This step's values of ``info["step_info"]`` (NaN where absent)."""
        write_named(self.info_rows[i], self.info_names, info, "step_info")

    def reset(self, body):
        seeds = np.frombuffer(body, "<u8", self.n)
        for i, env in enumerate(self.envs):
            obs, _ = env.reset(seed=int(seeds[i]))
            self.write_obs(self.reset_rows, i, obs)
        self.write_all(self.obs_reply)

    def actions_of(self, body):
        """One action per env from a body of ``f32`` rows, as the env's action space wants it."""
        n = self.n
        actions = np.frombuffer(body, "<f4", n * self.a)
        if self.discrete_start is None:
            return list(actions.reshape((n,) + self.act_shape))
        return [int(x) + self.discrete_start for x in actions.tolist()]

    def step(self, body):
        actions = self.actions_of(body)
        source = self.source
        kind = source.kind
        obs_list, rewards, flags = self.obs_list, self.rewards, self.flag_bytes
        floats, m = self.reward_floats, self.m
        for i, env in enumerate(self.envs):
            result = env.step(actions[i])
            if kind == "reward":
                obs, reward, terminated, truncated, _ = result
                floats[i] = float(reward)
            elif kind == "vector":
                obs, reward, terminated, truncated, _ = result
                rewards[i] = reward
            else:
                obs, terminated, truncated, floats[i * m:(i + 1) * m] = source.split(result)
            if self.j:
                self.write_step_info(i, result[-1])
            if terminated or truncated:
                flags[i] = (TERMINATED if terminated else 0) | (TRUNCATED if truncated else 0)
                # Copied before the reset, which may reuse the env's observation buffer.
                self.write_obs(self.final_rows, i, obs)
                if self.k:
                    self.write_metrics(i, result[-1])
                obs, _ = env.reset()
            else:
                flags[i] = 0
            obs_list[i] = obs
        if self.plain_obs:
            # One conversion of the list of rows (about half the time of a casting concatenate).
            self.obs_rows[...] = obs_list
        else:
            for i, obs in enumerate(obs_list):
                self.write_obs(self.obs_rows, i, obs)
        if kind == "vector":
            np.concatenate([np.asarray(r, np.float32).reshape(-1) for r in rewards],
                           out=self.reward_flat)
        else:
            try:
                self.reward_pack.pack_into(self.step_reply, self.reward_offset, *floats)
            except OverflowError:  # beyond float32: inf, as numpy's cast gives (the bridge rejects it)
                self.reward_flat[:] = floats
        self.write_all(self.step_reply)

    def bench(self, body):
        """A plain Python loop over this worker's envs, stepping each with the action the
        request gives it: the reference the bridge is timed against."""
        (steps,) = struct.unpack_from("<I", body)
        actions = self.actions_of(body[4:])
        pairs = list(zip(self.envs, actions))
        start = time.perf_counter()
        for _ in range(steps):
            for env, action in pairs:
                result = env.step(action)
                if result[-3] or result[-2]:
                    env.reset()
        seconds = time.perf_counter() - start
        self.send(BENCHED, struct.pack("<dQ", seconds, steps * len(self.envs)))

    def serve(self):
        handlers = {INIT: self.init, RESET: self.reset, STEP: self.step, BENCH: self.bench}
        while True:
            frame = self.read_frame()
            if frame is None:
                return 0
            kind, body = frame
            if kind == CLOSE:
                return 0
            try:
                handler = handlers.get(kind)
                if handler is None:
                    raise ValueError("unknown request kind %d" % kind)
                handler(body)
            except Exception:
                message = "worker %d, env %s:\n%s" % (self.worker, self.env_id, traceback.format_exc())
                self.send(ERROR, message.encode("utf-8", "replace"))


def watch_parent(parent, interval=0.5):
    """Ends the process as soon as its parent is no longer ``parent`` (it died: the worker was
    handed to another process). Runs in a daemon thread."""
    while True:
        if os.getppid() != parent:
            os._exit(1)
        time.sleep(interval)


def main():
    # The bridge owns the worker's lifetime: Ctrl-C in a terminal reaches the whole process
    # group, and a batch system's SIGTERM often reaches every process of the job; the worker
    # must not die before the bridge has finished its update, saved its run and closed it.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    parent = os.environ.get("SAFE_EMBED_PARENT_PID")
    if parent:
        if os.getppid() != int(parent):
            sys.stderr.write("safe-embed worker: the bridge (pid %s) is gone; exiting\n" % parent)
            return 1
        threading.Thread(target=watch_parent, args=(int(parent),), daemon=True).start()
    # The protocol gets the original stdout; everything printed later goes to stderr.
    out_fd = os.dup(1)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    inp = os.fdopen(os.dup(0), "rb", buffering=1 << 16)
    return Worker(inp, out_fd).serve()


if __name__ == "__main__":
    sys.exit(main())
