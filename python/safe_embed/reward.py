"""The designed reward as a Gymnasium wrapper.

``safe-embed export`` writes the weights it designed as ``reward.json``::

    {"order": ["safety", "task"],
     "weights": {"safety": 5.7, "task": 1.0},
     "provenance": {"method": "embed", "env": "...", "seeds": [...], "config_hash": "...", ...}}

Only ``weights`` is read; a hand-written file may add ``"objectives": [...]``, the names the
weights must come from (default: the weights' own names).

``DesignedReward(env, "reward.json")`` turns a multi-objective env into a single-reward one with
``R = sum_j weights[j] * R_j`` (an objective without a weight counts 0), so an agent from any
library trains on the designed environment::

    env = DesignedReward(gymnasium.make("mo-mountaincarcontinuous-v0"), "reward.json")

The per-objective rewards ``R_j`` are read from the env exactly as safe-embed's bridge reads
them: an array reward (MO-Gymnasium), Safety-Gymnasium's 6-tuple step or ``info["cost"]``
(``safety = -cost``, ``task = reward``), or named info keys (``objectives_from="info:a,b"``).
Each step's info gets ``info["objective_rewards"] = {name: R_j}``.
"""

import json

import gymnasium
import numpy as np

from .worker import detect_source


def load_reward(path):
    """Reads and checks a ``reward.json``; returns ``(objectives, weights, provenance)``."""
    with open(path, encoding="utf-8") as f:
        return parse_reward(json.load(f), path)


def parse_reward(data, path):
    """Checks the contents of a ``reward.json`` (``path`` names it in errors)."""
    if not isinstance(data, dict) or not isinstance(data.get("weights"), dict):
        raise ValueError('%s: expected an object with "weights": {"name": number, ...}' % path)
    weights = {}
    for name, value in data["weights"].items():
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not np.isfinite(value):
            raise ValueError("%s: weight of %r is %r; expected a finite number" % (path, name, value))
        weights[str(name)] = float(value)
    objectives = data.get("objectives", list(weights))
    if not isinstance(objectives, list) or not all(isinstance(o, str) for o in objectives):
        raise ValueError('%s: "objectives" must be a list of names' % path)
    unknown = sorted(set(weights) - set(objectives))
    if unknown:
        raise ValueError("%s: weights name objectives not listed in \"objectives\": %s"
                         % (path, ", ".join(unknown)))
    return objectives, weights, data.get("provenance", {})


class DesignedReward(gymnasium.Wrapper):
    """Replaces a multi-objective env's reward by the designed scalar reward.

    ``reward`` is a path to ``reward.json`` or an already loaded dict of the same shape.
    ``objectives_from`` chooses where the reward vector comes from (``"auto"`` as the bridge;
    ``"info:key1,key2"`` for info keys); ``objective_names`` renames the env's objectives
    before they are matched against the names in ``reward.json``.
    """

    objective_names = ["reward"]

    def __init__(self, env, reward, objectives_from="auto", objective_names=None):
        super().__init__(env)
        if isinstance(reward, dict):
            loaded = parse_reward(reward, "<reward dict>")
        else:
            loaded = load_reward(str(reward))
        self.reward_objectives, self.weights, self.provenance = loaded
        self.objectives_from = objectives_from
        self.renames = objective_names
        self.source = None
        self.coefficients = None

    def _bind(self, result):
        """Works out the objective source and each objective's weight on the first step."""
        source = detect_source(self.env, self.objectives_from, result)
        names = list(self.renames) if self.renames is not None else source.names
        if len(names) != len(source.names):
            raise ValueError("objective_names gives %d names but the env has %d objectives (%s)"
                             % (len(names), len(source.names), ", ".join(source.names)))
        missing = [o for o in self.reward_objectives if o not in names]
        if missing:
            raise ValueError(
                "reward.json names objectives %s that the env does not have; the env's objectives "
                "are %s (pass objective_names=[...] to rename them)"
                % (", ".join(missing), ", ".join(names)))
        self.source = source
        self.names = names
        self.coefficients = np.array([self.weights.get(n, 0.0) for n in names], dtype=np.float64)

    def reward_vector(self, result):
        """The per-objective rewards of a raw step result, in the env's objective order."""
        if self.source is None:
            self._bind(result)
        obs, terminated, truncated, reward = self.source.split(result)
        return obs, terminated, truncated, np.asarray(reward, dtype=np.float64).reshape(-1)

    def step(self, action):
        result = self.env.step(action)
        obs, terminated, truncated, vector = self.reward_vector(result)
        info = dict(result[-1]) if isinstance(result[-1], dict) else {}
        if len(result) == 6:
            info.setdefault("cost", result[2])
        info["objective_rewards"] = {n: float(v) for n, v in zip(self.names, vector)}
        return obs, float(self.coefficients @ vector), terminated, truncated, info
