//! A warning for a run whose episodes were all cut by a time limit at the same step.
//!
//! A *truncated* episode end tells the trainer that the episode would have gone on, so it adds
//! `γ·V(final observation)` to the last reward (docs/design.md §3.3). Where the horizon is part
//! of the problem — the observation carries the time, or a cost is billed on the last step —
//! nothing follows that step, and the bootstrap adds a value the critic extrapolated from the
//! steps before it: a bill for the whole episode is charged again, and once more at every refit
//! of the critic (docs/lppo-rules.md, "A fixed-horizon road"). Such an env should end its
//! episodes as *terminated*. The trainer cannot know which kind of time limit an env has. A
//! limit the env declares (`EnvSpec::max_episode_steps`: Gymnasium's `max_episode_steps`, the
//! `TimeLimit` wrapper) is the usual kind, a cut outside the problem (Pendulum's 200 steps);
//! what the trainer can see besides is that every recent episode was truncated at one length
//! the env did not declare, and then it says so.

use se_env::Episode;

/// The one length every episode was truncated at, when there are episodes, each of them was
/// truncated at that length, and it is not the env's declared time limit `declared`; `None`
/// otherwise (any episode that terminated, lengths that differ, the declared limit).
pub fn undeclared_horizon<'a>(
    episodes: impl IntoIterator<Item = &'a Episode>,
    declared: Option<usize>,
) -> Option<usize> {
    let mut length = None;
    for e in episodes {
        if !e.truncated || length.is_some_and(|l| l != e.length) {
            return None;
        }
        length = Some(e.length);
    }
    length.filter(|&l| Some(l) != declared)
}

/// The warning for `n` episodes all truncated at `length` steps.
pub fn warning(env: &str, n: usize, length: usize) -> String {
    format!(
        "warning: every one of the last {n} training episodes on {env} was cut by its time \
         limit (truncated) at step {length}, which it does not declare as its time limit \
         (max_episode_steps), and none ended by itself. If that horizon is part of \
         the problem (the observation carries the time, or a cost is billed at the end), the \
         env should end them as terminated: at a truncated end the trainer adds the critic's \
         value of the final observation, which there counts the last steps' rewards again \
         (docs/design.md §3.3)"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episode(length: usize, truncated: bool) -> Episode {
        Episode {
            env_index: 0,
            returns: vec![0.0, 1.0],
            length,
            metrics: Vec::new(),
            truncated,
        }
    }

    #[test]
    fn only_episodes_all_truncated_at_one_undeclared_length_have_one() {
        let fixed = [episode(40, true), episode(40, true), episode(40, true)];
        assert_eq!(undeclared_horizon(&fixed, None), Some(40));
        assert_eq!(undeclared_horizon(&fixed, Some(50)), Some(40));
        assert_eq!(
            undeclared_horizon(&fixed, Some(40)),
            None,
            "the declared time limit"
        );
        let one_ended = [episode(40, true), episode(12, false), episode(40, true)];
        assert_eq!(undeclared_horizon(&one_ended, None), None);
        let two_lengths = [episode(40, true), episode(39, true)];
        assert_eq!(undeclared_horizon(&two_lengths, None), None);
        assert_eq!(undeclared_horizon(&[], None), None);
    }

    #[test]
    fn the_warning_names_the_env_the_count_and_the_step() {
        let text = warning("gym:Road-v0", 20, 40);
        assert!(
            text.contains("gym:Road-v0") && text.contains("last 20") && text.contains("step 40")
        );
        assert!(text.contains("terminated"));
    }
}
