"""DesignedReward applies an exported reward.json to envs of every objective source."""

import json
import os
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402

import safe_embed.testing.envs  # noqa: E402,F401  (registers the test envs)
from safe_embed.reward import DesignedReward, load_reward  # noqa: E402
from safe_embed.worker import detect_source  # noqa: E402

REWARD = {"objectives": ["safety", "task"], "weights": {"safety": 2.0, "task": 1.0},
          "provenance": {"env": "test"}}


def write_json(data):
    f = tempfile.NamedTemporaryFile("w", suffix=".json", delete=False)
    json.dump(data, f)
    f.close()
    return f.name


class DesignedRewardTest(unittest.TestCase):
    def rollout(self, env):
        """Three steps with action 0.5: task = 1.5, safety = -(t % 2)."""
        env.reset(seed=0)
        return [env.step(np.array([0.5], np.float32)) for _ in range(3)]

    def check(self, env_id, **kwargs):
        path = write_json(REWARD)
        try:
            env = DesignedReward(gymnasium.make(env_id), path, **kwargs)
            steps = self.rollout(env)
        finally:
            os.unlink(path)
        self.assertEqual([len(s) for s in steps], [5, 5, 5])
        self.assertEqual([s[1] for s in steps], [2 * -1 + 1.5, 1.5, 2 * -1 + 1.5])
        self.assertEqual(steps[0][4]["objective_rewards"], {"safety": -1.0, "task": 1.5})
        self.assertEqual([s[2] for s in steps], [False, False, True])
        return steps

    def test_vector_reward_with_names(self):
        self.check("safe_embed.testing.envs:NamedVector-v0")

    def test_safety_gymnasium_six_tuple(self):
        steps = self.check("safe_embed.testing.envs:SafetyTuple-v0")
        self.assertEqual(steps[0][4]["cost"], 1.0)

    def test_info_cost(self):
        self.check("safe_embed.testing.envs:InfoCost-v0")

    def test_info_keys_and_missing_weight_counts_zero(self):
        path = write_json({"objectives": ["speed", "progress"], "weights": {"speed": 0.1}})
        try:
            env = DesignedReward(gymnasium.make("safe_embed.testing.envs:InfoCost-v0"), path,
                                 objectives_from="info:speed,progress")
            steps = self.rollout(env)
        finally:
            os.unlink(path)
        self.assertEqual([s[1] for s in steps], [1.0, 2.0, 3.0])

    def test_unknown_objective_is_an_error_naming_both_sides(self):
        env = DesignedReward(gymnasium.make("safe_embed.testing.envs:InfoCost-v0"),
                             {"objectives": ["comfort"], "weights": {"comfort": 1.0}})
        env.reset(seed=0)
        with self.assertRaises(ValueError) as caught:
            env.step(np.array([0.0], np.float32))
        self.assertIn("comfort", str(caught.exception))
        self.assertIn("safety, task", str(caught.exception))

    def test_bad_weight_is_rejected(self):
        path = write_json({"objectives": ["task"], "weights": {"task": "high"}})
        try:
            with self.assertRaises(ValueError) as caught:
                load_reward(path)
        finally:
            os.unlink(path)
        self.assertIn("'task'", str(caught.exception))

    def test_bridge_sees_the_wrapped_env_as_one_objective(self):
        env = DesignedReward(gymnasium.make("safe_embed.testing.envs:NamedVector-v0"), REWARD)
        env.reset(seed=0)
        source = detect_source(env, "auto", env.step(np.array([0.0], np.float32)))
        self.assertEqual((source.kind, source.names), ("reward", ["reward"]))


if __name__ == "__main__":
    unittest.main()
