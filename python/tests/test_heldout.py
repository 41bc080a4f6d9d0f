"""The held-out problems' closed-form answers hold: brute force agrees with each ``w*``, and the
envs pay what their docstrings say for the optimum and the task-greedy behaviour."""

import os
import sys
import unittest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402

from safe_embed import heldout  # noqa: E402


def returns(env, actions):
    """Undiscounted (safety, task) returns of one episode of ``actions`` (cycled)."""
    env.reset(seed=0)
    safety = task = 0.0
    for t in range(1000):
        _, reward, terminated, truncated, info = env.step(actions(t))
        task += reward
        safety -= info["cost"]
        if terminated or truncated:
            return safety, task
    raise AssertionError("the episode did not end")


class HeldoutTest(unittest.TestCase):
    def test_brute_force_agrees_with_every_threshold(self):
        heldout.check()

    def test_the_optimum_and_the_greedy_behaviour_pay_what_the_answers_say(self):
        answers = heldout.answers()
        speed = lambda v: (lambda t: np.array([2 * v - 1.0]))  # noqa: E731  (speed v)
        # (ids, the speed limit): at the limit the optimum, at full speed the greedy behaviour.
        for ids, limit in ((("SpeedLimitEasy-v0", "SpeedLimitHard-v0"), 0.6),
                           (("LateBillEasy-v0", "LateBillHard-v0", "LateBillEndedEasy-v0",
                             "LateBillEndedHard-v0"), 0.5)):
            for env_id in ids:
                env = gymnasium.make(env_id)
                np.testing.assert_allclose(returns(env, speed(limit)),
                                           answers[env_id]["optimum"], atol=1e-5)
                np.testing.assert_allclose(returns(env, speed(1.0)), heldout.greedy(env_id),
                                           atol=1e-5)
        up, down, right = 0, 1, 3
        detour = [down, down] + [right] * 8 + [up, up]  # y counts up; round the block at y = 0
        for env_id in ("DetourEasy-v0", "DetourHard-v0"):
            env = gymnasium.make(env_id)
            self.assertEqual(returns(env, lambda t: detour[t]), answers[env_id]["optimum"])
            np.testing.assert_allclose(returns(env, lambda t: right), heldout.greedy(env_id))

    def test_the_late_bill_arrives_on_the_last_step_only(self):
        env = gymnasium.make("LateBillHard-v0")
        env.reset(seed=0)
        costs = []
        for _ in range(40):
            _, _, _, truncated, info = env.step(np.array([1.0]))
            costs.append(info["cost"])
        self.assertTrue(truncated)
        self.assertEqual(costs[:-1], [0.0] * 39)
        self.assertAlmostEqual(costs[-1], 0.19 * 0.5 * 40)


if __name__ == "__main__":
    unittest.main()

    def test_the_ended_late_bill_terminates_at_its_horizon_and_the_other_truncates(self):
        for env_id, ends in (("LateBillHard-v0", False), ("LateBillEndedHard-v0", True)):
            env = gymnasium.make(env_id)
            env.reset(seed=0)
            for t in range(40):
                _, _, terminated, truncated, _ = env.step(np.array([0.0]))
                self.assertEqual((terminated, truncated), (ends, not ends) if t == 39 else (False, False))
