"""How the worker chooses where the reward vector comes from."""

import os
import sys
import unittest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402

from safe_embed.worker import detect_source  # noqa: E402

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


if __name__ == "__main__":
    unittest.main()
