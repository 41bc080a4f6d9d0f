"""How the worker chooses where the reward vector comes from."""

import os
import sys
import unittest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402

from safe_embed.testing.envs import SafetyTuple  # noqa: E402
from safe_embed.worker import (  # noqa: E402
    ADAPTERS, GYMNASIUM, SafetyGymnasiumEnv, adapter_for, detect_source, find_attribute, fold_seed,
)

ENV = gymnasium.make("Pendulum-v1")
OBS = np.zeros(3, np.float32)


def source(result, requested="auto"):
    s = detect_source(ENV, requested, result)
    return s.kind, s.names


class DetectSourceTest(unittest.TestCase):
    def test_scalar_array_six_tuple_and_cost(self):
        self.assertEqual(source((OBS, 1.0, False, False, {})), ("reward", ["reward"]))
        self.assertEqual(source((OBS, np.array([1.0]), False, False, {})), ("vector", ["reward"]))
        self.assertEqual(source((OBS, np.zeros(3), False, False, {})),
                         ("vector", ["obj0", "obj1", "obj2"]))
        self.assertEqual(source((OBS, 1.0, 0.5, False, False, {})), ("cost6", ["safety", "task"]))
        self.assertEqual(source((OBS, 1.0, False, False, {"cost": 0.0})),
                         ("info_cost", ["safety", "task"]))

    def test_explicit_requests(self):
        self.assertEqual(source((OBS, 1.0, False, False, {"cost": 0.0}), "reward"),
                         ("reward", ["reward"]))
        self.assertEqual(source((OBS, 1.0, False, False, {"a": 1, "b": 2}), "info:b,a"),
                         ("info", ["b", "a"]))
        with self.assertRaises(ValueError):
            source((OBS, 1.0, False, False, {}), "cost")
        with self.assertRaises(ValueError):
            source((OBS, 1.0, False, False, {}), "sideways")

    def test_split_reads_each_source(self):
        s = detect_source(ENV, "auto", (OBS, 1.0, 0.5, False, True, {}))
        self.assertEqual(s.split((OBS, 2.0, 0.25, True, False, {})), (OBS, True, False, (-0.25, 2.0)))
        s = detect_source(ENV, "info:speed", (OBS, 1.0, False, False, {"speed": 3}))
        with self.assertRaises(KeyError) as caught:
            s.split((OBS, 1.0, False, False, {"velocity": 3}))
        self.assertIn("keys present: velocity", str(caught.exception))

    def test_info_keys_are_read_from_a_six_tuple_too(self):
        s = detect_source(ENV, "info:speed", (OBS, 1.0, 0.5, False, False, {"speed": 3}))
        self.assertEqual(s.split((OBS, 1.0, 0.5, False, True, {"speed": 4})),
                         (OBS, False, True, (4.0,)))


class AdapterTest(unittest.TestCase):
    def test_the_table_picks_the_package_adapter(self):
        safety = ADAPTERS["safety_gymnasium"]
        self.assertIs(adapter_for("safety_gymnasium"), safety)
        self.assertIs(adapter_for("safety_gymnasium.tasks"), safety)
        self.assertIs(adapter_for(""), GYMNASIUM)
        self.assertIs(adapter_for("mo_gymnasium"), GYMNASIUM)
        # Safety-Gymnasium reads its 6-tuple unless a run asks for something else.
        self.assertEqual(safety.objectives(None), "cost")
        self.assertEqual(safety.objectives("auto"), "cost")
        self.assertEqual(safety.objectives("info:cost_hazards"), "info:cost_hazards")
        self.assertEqual(GYMNASIUM.objectives(None), "auto")

    def test_episode_metrics_sum_the_cost_of_a_six_tuple_env(self):
        # SafetyTuple costs t % 2 at step t: 1 + 0 + 1 over a 3-step episode.
        env = SafetyGymnasiumEnv(SafetyTuple(length=3))
        self.assertEqual(find_attribute(env, "episode_metric_names"),
                         ["cost", "cost_rate", "over_cost_limit"])
        source = detect_source(env, "cost", (OBS, 1.0, 0.5, False, False, {}))
        self.assertEqual(source.kind, "cost6")
        for _ in range(2):  # the second episode starts from zero again
            env.reset(seed=1)
            results = [env.step(np.zeros(1, np.float32)) for _ in range(3)]
            self.assertNotIn("episode_metrics", results[1][-1])
            self.assertEqual(results[-1][-1]["episode_metrics"],
                             {"cost": 2.0, "cost_rate": 2 / 3, "over_cost_limit": 0.0})
            self.assertEqual([r[2] for r in results], [1.0, 0.0, 1.0])

    def test_seeds_are_folded_into_32_bits(self):
        self.assertEqual(fold_seed(7), 7)
        self.assertEqual(fold_seed((3 << 32) | 5), 6)
        self.assertLess(fold_seed(2**64 - 1), 2**32)
        env = SafetyGymnasiumEnv(SafetyTuple())
        env.reset(seed=(1 << 40) | 9)
        self.assertEqual(env.unwrapped.seed_value, (1 << 8) ^ 9)


if __name__ == "__main__":
    unittest.main()
