"""Tiny environments that exercise every path of the bridge. Importing this module registers
them, so the bridge can make them as ``gym:safe_embed.testing.envs:<Id>``.

* ``SafetyTuple-v0`` — Safety-Gymnasium style: ``step`` returns a 6-tuple with a cost.
* ``InfoCost-v0`` — 5-tuple step with ``info["cost"]``, other numeric info keys, and
  episode metrics.
* ``NamedVector-v0`` — array reward with an ``objective_names`` attribute.
* ``DictObs-v0`` — Dict observations and a Discrete action.
* ``Misbehaving-v0`` — raises, exits, hangs, returns NaN or prints to stdout (kwarg ``mode``;
  a hanging one first writes its pid to the file ``marker``, when given).

All are deterministic: the observation is ``[t, seed % 1000]`` where ``t`` counts the steps of
the episode, and episodes end after ``length`` steps (terminated) or hit ``limit`` (truncated).
"""

import os
import sys
import time

import gymnasium
import numpy as np
from gymnasium import spaces


class Counting(gymnasium.Env):
    """Counts its steps; rewards ``1 + action[0]``, costs ``t % 2``."""

    def __init__(self, length=3, limit=None):
        self.observation_space = spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.length = length
        self.limit = limit
        self.t = 0
        self.seed_value = 0

    def obs(self):
        return np.array([self.t, self.seed_value % 1000], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self.seed_value = seed
        self.t = 0
        return self.obs(), {}

    def advance(self, action):
        self.t += 1
        reward = 1.0 + float(np.asarray(action).reshape(-1)[0])
        cost = float(self.t % 2)
        terminated = self.t >= self.length
        truncated = self.limit is not None and self.t >= self.limit
        return reward, cost, terminated, truncated


class SafetyTuple(Counting):
    def step(self, action):
        reward, cost, terminated, truncated = self.advance(action)
        return self.obs(), reward, cost, terminated, truncated, {}


class InfoCost(Counting):
    """Also reports episode metrics: ``length`` (and never ``unreported``, which is NaN), and
    step info: ``t`` and the action (and never ``unreported``)."""

    episode_metric_names = ["length", "unreported"]
    step_info_names = ["t", "action", "unreported"]

    def step(self, action):
        reward, cost, terminated, truncated = self.advance(action)
        info = {"cost": cost, "speed": 10.0 * self.t, "progress": 0.5 * self.t,
                "step_info": {"t": self.t, "action": float(np.asarray(action).reshape(-1)[0])}}
        if terminated or truncated:
            info["episode_metrics"] = {"length": self.t}
        return self.obs(), reward, terminated, truncated, info


class NamedVector(Counting):
    objective_names = ["safety", "task"]

    def step(self, action):
        reward, cost, terminated, truncated = self.advance(action)
        return self.obs(), np.array([-cost, reward]), terminated, truncated, {}


class DictObs(gymnasium.Env):
    def __init__(self):
        self.observation_space = spaces.Dict(
            {"position": spaces.Box(-1.0, 1.0, (2,), np.float32), "gear": spaces.Discrete(3)}
        )
        self.action_space = spaces.Discrete(2)
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return {"position": np.array([0.5, -0.5], np.float32), "gear": 1}, {}

    def step(self, action):
        self.t += 1
        obs = {"position": np.array([0.1 * self.t, -0.1], np.float32), "gear": int(action) + 1}
        return obs, float(action), self.t >= 4, False, {}


class Misbehaving(Counting):
    """``mode``: ``raise`` / ``exit`` / ``hang`` / ``nan_reward`` / ``nan_obs`` at step
    ``at`` of the first episode, only in the env reset with seed ``only_seed`` (any if None);
    ``print`` writes to stdout on every step and otherwise behaves. With ``marker``, ``hang``
    writes the process id to that file just before it hangs (tests wait for it)."""

    def __init__(self, mode="raise", at=3, only_seed=None, marker=None):
        super().__init__(length=100)
        self.mode = mode
        self.at = at
        self.only_seed = only_seed
        self.marker = marker

    def step(self, action):
        reward, cost, terminated, truncated = self.advance(action)
        obs = self.obs()
        if self.mode == "print":
            print("Misbehaving-v0 prints on stdout at step %d" % self.t)
        chosen = self.only_seed is None or self.seed_value == self.only_seed
        if chosen and self.t == self.at:
            if self.mode == "raise":
                raise RuntimeError("Misbehaving-v0 raised on purpose at step %d" % self.t)
            if self.mode == "exit":
                sys.stderr.write("Misbehaving-v0 is exiting on purpose\n")
                sys.stderr.flush()
                os._exit(3)
            if self.mode == "hang":
                if self.marker is not None:
                    with open(self.marker + ".tmp", "w") as f:
                        f.write("%d\n" % os.getpid())
                    os.replace(self.marker + ".tmp", self.marker)
                time.sleep(3600)
            if self.mode == "nan_reward":
                reward = float("nan")
            if self.mode == "nan_obs":
                obs[0] = np.inf
        return obs, reward, terminated, truncated, {}


PREFIX = __name__ + ":"
gymnasium.register("SafetyTuple-v0", entry_point=PREFIX + "SafetyTuple", disable_env_checker=True)
gymnasium.register("InfoCost-v0", entry_point=PREFIX + "InfoCost")
gymnasium.register("NamedVector-v0", entry_point=PREFIX + "NamedVector", disable_env_checker=True)
gymnasium.register("DictObs-v0", entry_point=PREFIX + "DictObs")
gymnasium.register("Misbehaving-v0", entry_point=PREFIX + "Misbehaving", disable_env_checker=True)
