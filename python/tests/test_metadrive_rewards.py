"""The MetaDrive adapter's reward terms and track conversion (no MetaDrive needed)."""

import os
import sys
import unittest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from safe_embed.metadrive import (  # noqa: E402
    PAPER, block_sequence, load_scenario, paper_rewards)


def rewards(**overrides):
    state = dict(speed_kmh=40.0, progress_m=1.0, lateral_in_lane=0.0, lateral_to_rightmost=0.0,
                 lane_width=3.5, t=100, t_max=1100, arrived=False, crashed=False,
                 out_of_road=False)
    state.update(overrides)
    return paper_rewards(**state)


class PaperRewardsTest(unittest.TestCase):
    def test_centred_in_the_right_lane_above_min_speed(self):
        r = rewards()
        self.assertAlmostEqual(r["safety"], 0.125 + 0.5)
        self.assertAlmostEqual(r["task"], 0.2 * 40 / 80 + 0.3 * 1.0)

    def test_soft_terms_fall_off_linearly(self):
        r = rewards(lateral_in_lane=0.875, lateral_to_rightmost=3.5, speed_kmh=10.0)
        self.assertAlmostEqual(r["r_c"], 0.0625)
        self.assertAlmostEqual(r["r_r"], 0.0)
        self.assertAlmostEqual(r["r_ms"], -0.35)

    def test_arrival_bonus_shrinks_with_time(self):
        self.assertAlmostEqual(rewards(arrived=True, t=550)["r_arrival"], 300 * (1 - 0.45))

    def test_crash_and_out_of_road_cost_exactly_2000(self):
        for flag in ("crashed", "out_of_road"):
            r = rewards(**{flag: True})
            self.assertEqual(r["safety"], -2000.0)
            self.assertEqual((r["hard"], r["soft"]), (-2000.0, 0.0))

    def test_the_penalty_form_shifts_the_positive_terms_by_their_maxima(self):
        for state in (dict(), dict(lateral_in_lane=0.875, lateral_to_rightmost=3.5, speed_kmh=10.0)):
            paper, penalty = rewards(**state), rewards(soft_terms="penalty", **state)
            self.assertEqual((paper["r_c"], paper["r_r"], paper["r_ms"]),
                             (penalty["r_c"], penalty["r_r"], penalty["r_ms"]))
            self.assertAlmostEqual(penalty["soft"], paper["soft"] - 0.625)
            self.assertEqual(penalty["safety"], penalty["soft"])
            self.assertLessEqual(penalty["soft"], 0.0)
        self.assertAlmostEqual(rewards(soft_terms="penalty")["safety"], 0.0)
        crash = rewards(soft_terms="penalty", crashed=True)
        self.assertEqual((crash["safety"], crash["hard"], crash["soft"]), (-2000.0, -2000.0, 0.0))

    def test_an_unknown_form_is_an_error_naming_it(self):
        with self.assertRaisesRegex(ValueError, "soft_terms 'other'"):
            rewards(soft_terms="other")

    def test_the_constants_come_from_the_file_the_native_simulator_embeds(self):
        self.assertEqual(PAPER, load_scenario(os.path.join(
            os.path.dirname(__file__), "..", "..", "scenarios", "paper-rewards.toml")))
        self.assertEqual(PAPER["crash_penalty"], -2000.0)


class TrackConversionTest(unittest.TestCase):
    def test_turns_becomes_first_block_and_two_curves(self):
        scenario = load_scenario("turns")
        configs, first_length, places = block_sequence(scenario)
        self.assertEqual([c["id"] for c in configs], ["I", "C", "C"])
        self.assertEqual(first_length, scenario["block"][0]["length"])
        right, left = configs[1], configs[2]
        self.assertEqual((right["dir"], left["dir"]), (1, 0))
        # Centre-line radius 60 on two 3.5 m lanes: the rightmost lane is 1.75 m inside/outside.
        self.assertAlmostEqual(right["radius"], 60.0 - 1.75)
        self.assertAlmostEqual(left["radius"], 60.0 + 1.75)
        self.assertEqual(right["length"], scenario["block"][2]["length"])
        self.assertEqual(places, [(0, 0, 0.0), (1, 0, 0.0), (1, 1, 0.0), (2, 0, 0.0), (2, 1, 0.0)])


if __name__ == "__main__":
    unittest.main()
