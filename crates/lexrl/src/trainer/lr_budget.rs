//! The learning an unfinished or floored learner's final phase is owed
//! (`lppo.unfinished_lr_budget`, `lppo.floored_lr_budget`).
//!
//! A learner's progress at a fixed weight goes with the learning rate it has summed over its
//! updates, not with their count: on `lex-boundary-late-hard` with a new user's settings the
//! policy LPPO ends with is where PPO trained from scratch at the same weight was at the update
//! at which PPO's summed rate equalled the one LPPO's networks had had since they started
//! (docs/lppo-rules.md, "An unfinished learner's final phase gets a run's learning"). PPO from
//! scratch at the settled weight, which the embedding's target compares with, sums
//! `∫₀¹ f(p) dp` of `ppo.learning_rate` over training (`f` the schedule's factor: ½ for a linear
//! one). Where the constraint rule's controller took over a learner that had not finished
//! ([`crate::lagrange::Multipliers::unfinished_at_settle`]), its networks, started at `r` (the
//! probe's restart), have had `∫_r^s f` by the settle at `s`, and the final phase with the
//! schedule afresh adds `(1 − s)·∫₀¹ f`. Where that leaves it short of a run from scratch, the
//! final phase holds the schedule at its start (`ppo.learning_rate`, never more) for a fraction
//! `h` of training before the schedule runs afresh over the rest, `h` the least that makes up
//! the difference (all of the final phase at most). A learner that has had as much as a run
//! from scratch already (a late settle, networks that started early) keeps the schedule
//! afresh exactly as before; a constant schedule is unchanged.
//!
//! A settle that puts every weight on its floor owes the same (`lppo.floored_lr_budget`). The
//! floor says the hold's weight, and the controller's on its way down, bought nothing the floor
//! does not: the learner the final phase carries on was trained at weights the run then
//! dropped. On the easy fixed-horizon road with a new user's settings the learner held at 22
//! all but stood still, and at the settle its return under the floor's weights was what PPO
//! from scratch at the floor had by its updates 25–30 of 147. On the schedule's tail (0.3 of
//! the rate, falling to 0) its final phase summed 0.045 of the run's updates at the user's
//! rate, where a run from scratch sums 0.5. Counting every update since the networks started
//! as learning towards the floor, as for an unfinished learner, gives the least it lacks. That
//! is the lower bound, so the schedule still anneals at the end. Crediting none of those
//! updates would hold the user's rate to the end, and on `lex-boundary` with the toys' default
//! settings that cost two seeds of five (docs/lppo-rules.md, "A floored learner's final phase
//! gets a run's learning"). A learner that had converged at the floor before the settle gets
//! more updates at the rate PPO from scratch had at its start, never more.

use crate::config::LrSchedule;
use crate::PpoConfig;

/// `∫₀^p f(q) dq`: the learning rate summed from the start of training to `progress` `p`
/// ∈ [0, 1], in units of `ppo.learning_rate` times the run's updates.
fn summed_rate(ppo: &PpoConfig, p: f64) -> f64 {
    match ppo.lr_schedule {
        LrSchedule::Constant => p,
        LrSchedule::Linear => {
            let a = ppo.anneal_start.clamp(0.0, 1.0);
            if p <= a || a >= 1.0 {
                p
            } else {
                a + (p - a) - (p - a).powi(2) / (2.0 * (1.0 - a))
            }
        }
    }
}

/// The fraction `h` of training, from the settle at `settle`, for which the final phase holds
/// the schedule at its start so that networks started at `started` sum as much learning rate
/// by the end as a run from scratch does (see the module doc); 0 where they already do, at
/// most `1 − settle`.
pub(super) fn held_at_start(ppo: &PpoConfig, started: f64, settle: f64) -> f64 {
    let whole = summed_rate(ppo, 1.0);
    if whole >= 1.0 - 1e-12 || settle >= 1.0 {
        return 0.0; // a constant schedule: every phase learns at the full rate
    }
    let had = summed_rate(ppo, settle) - summed_rate(ppo, started.clamp(0.0, settle));
    let afresh = (1.0 - settle) * whole;
    let owed = whole - had - afresh;
    (owed / (1.0 - whole)).clamp(0.0, 1.0 - settle)
}

/// Where in `ppo.lr_schedule` the final phase is at `progress` ≥ `settle`: at its start for
/// `held` of training, then afresh over the rest.
pub(super) fn final_schedule_progress(progress: f64, settle: f64, held: f64) -> f64 {
    let from = settle + held;
    if progress <= from || from >= 1.0 {
        0.0
    } else {
        (progress - from) / (1.0 - from)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn linear() -> PpoConfig {
        PpoConfig {
            lr_schedule: LrSchedule::Linear,
            anneal_start: 0.0,
            ..PpoConfig::default()
        }
    }

    /// The learning rate summed over the updates `from..to` of `n`, at schedule progress
    /// `at(progress)`, in units of `ppo.learning_rate`.
    fn summed(ppo: &PpoConfig, n: usize, from: usize, to: usize, at: impl Fn(f64) -> f64) -> f64 {
        (from..to)
            .map(|u| f64::from(ppo.learning_rate_at(at(u as f64 / n as f64)) / ppo.learning_rate))
            .sum()
    }

    /// Networks restarted at 0.2 that settle at 0.7 on a linear schedule have had 0.275 of
    /// the run's updates at the full rate where a run from scratch has 0.5 in all; the
    /// schedule afresh over the last 0.3 adds 0.15, so the final phase holds the full rate for
    /// 0.15 of training, and the discrete sum over 1 000 updates then equals a run from
    /// scratch's to within a few updates' worth — never with a rate above the user's.
    #[test]
    fn an_unfinished_learner_sums_as_much_learning_rate_as_a_run_from_scratch() {
        let ppo = linear();
        let held = held_at_start(&ppo, 0.2, 0.7);
        assert!((held - 0.15).abs() < 1e-12, "held {held}");
        let n = 1000;
        let scratch = summed(&ppo, n, 0, n, |p| p);
        let before = summed(&ppo, n, 200, 700, |p| p);
        let after = summed(&ppo, n, 700, n, |p| final_schedule_progress(p, 0.7, held));
        assert!(
            ((before + after) - scratch).abs() < 2.0,
            "{before} + {after} vs {scratch}"
        );
        let afresh = summed(&ppo, n, 700, n, |p| (p - 0.7) / 0.3);
        assert!(
            before + afresh < scratch - 70.0,
            "the schedule afresh falls short"
        );
        for u in 700..n {
            let p = u as f64 / n as f64;
            assert!(
                ppo.learning_rate_at(final_schedule_progress(p, 0.7, held)) <= ppo.learning_rate
            );
        }
    }

    /// Networks that started with the run and settle at 0.7 have had 0.455 ≥ 0.5 − 0.15: the
    /// schedule afresh as before. Networks started at the settle itself are owed all of a
    /// run's learning, more than the final phase can give at the user's rate: it holds the
    /// full rate to the end. A constant schedule holds nothing.
    #[test]
    fn nothing_is_held_where_the_learner_has_had_a_runs_learning() {
        let ppo = linear();
        assert_eq!(held_at_start(&ppo, 0.0, 0.7), 0.0);
        assert!((held_at_start(&ppo, 0.7, 0.7) - 0.3).abs() < 1e-12);
        assert_eq!(final_schedule_progress(0.95, 0.7, 0.3), 0.0);
        let constant = PpoConfig {
            lr_schedule: LrSchedule::Constant,
            ..linear()
        };
        assert_eq!(held_at_start(&constant, 0.2, 0.7), 0.0);
        assert!((final_schedule_progress(0.8, 0.7, 0.0) - 1.0 / 3.0).abs() < 1e-12);
    }
}
