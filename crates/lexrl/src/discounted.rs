//! Each environment's discounted return of its current episode, from the episode's first
//! step: `Σ_t γ^t r_t` per objective — the return PPO with discount `γ` maximises from the
//! start state. LPPO's constraint rule reads these (`lppo.discounted_estimate`), so the
//! threshold it measures is the one of the objective the downstream PPO optimises: on a
//! problem whose penalty comes late and whose costs come early the undiscounted threshold is
//! too low for it (`se_toys`' `lex-delay`: 5 against 7.29).
//!
//! The sums live in the trainer's state and in LPPO checkpoints; after a resume from a
//! checkpoint without them an environment's current episode began before the record, so its
//! discounted return is unknown (NaN) and the rule leaves it out.

use se_env::Episode;
use serde::{Deserialize, Serialize};

/// Per environment, the discounted sums of its current episode so far.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct DiscountedReturns {
    /// `num_envs × m` sums, env-major.
    sums: Vec<f64>,
    /// `γ^t` of each env's next step.
    discount: Vec<f64>,
    /// Whether each env's sums started at its episode's first step.
    whole: Vec<bool>,
}

impl DiscountedReturns {
    /// Sums for `n` envs with `m` objectives, all at the start of an episode.
    pub fn new(n: usize, m: usize) -> Self {
        DiscountedReturns {
            sums: vec![0.0; n * m],
            discount: vec![1.0; n],
            whole: vec![true; n],
        }
    }

    /// Sums for `n` envs whose current episodes began before anything was recorded (a resume
    /// from a checkpoint that has none): their first discounted returns are unknown.
    pub fn mid_episode(n: usize, m: usize) -> Self {
        DiscountedReturns {
            whole: vec![false; n],
            ..Self::new(n, m)
        }
    }

    /// Whether these are sums for `n` envs with `m` objectives.
    pub fn fits(&self, n: usize, m: usize) -> bool {
        self.sums.len() == n * m && self.discount.len() == n && self.whole.len() == n
    }

    /// One vector step: adds `rewards` (`n × m`, the env's raw rewards) at each env's
    /// discount, then, for each env whose episode ended (`done`), moves its sums into
    /// `ended[i]` (NaN when they did not start at the episode's start) and starts afresh.
    pub fn step(&mut self, rewards: &[f32], done: &[bool], gamma: f64, ended: &mut [Vec<f64>]) {
        let n = self.discount.len();
        let m = self.sums.len() / n.max(1);
        for i in 0..n {
            let row = &mut self.sums[i * m..(i + 1) * m];
            for (s, &r) in row.iter_mut().zip(&rewards[i * m..(i + 1) * m]) {
                *s += self.discount[i] * r as f64;
            }
            self.discount[i] *= gamma;
            if done[i] {
                ended[i] = if self.whole[i] {
                    row.to_vec()
                } else {
                    vec![f64::NAN; m]
                };
                row.iter_mut().for_each(|s| *s = 0.0);
                self.discount[i] = 1.0;
                self.whole[i] = true;
            }
        }
    }
}

/// The discounted returns of `episodes` (drained from the env after the step whose ended
/// sums are `ended`), in the same order; NaN for an episode whose env has none.
pub(crate) fn of_episodes(episodes: &[Episode], ended: &mut [Vec<f64>], m: usize) -> Vec<Vec<f64>> {
    episodes
        .iter()
        .map(|e| match ended.get_mut(e.env_index) {
            Some(v) if !v.is_empty() => std::mem::take(v),
            _ => vec![f64::NAN; m],
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sums_discount_each_env_from_its_episode_start() {
        let mut d = DiscountedReturns::new(2, 1);
        let mut ended = vec![Vec::new(); 2];
        // Env 0 ends after two steps, env 1 after three.
        d.step(&[1.0, 1.0], &[false, false], 0.5, &mut ended);
        d.step(&[1.0, 2.0], &[true, false], 0.5, &mut ended);
        assert_eq!(ended[0], vec![1.5]);
        assert!(ended[1].is_empty());
        d.step(&[4.0, 4.0], &[false, true], 0.5, &mut ended);
        assert_eq!(ended[1], vec![1.0 + 0.5 * 2.0 + 0.25 * 4.0]);
        // Env 0's new episode started afresh at discount 1.
        d.step(&[1.0, 0.0], &[true, false], 0.5, &mut ended);
        assert_eq!(ended[0], vec![4.0 + 0.5]);
    }

    #[test]
    fn an_episode_begun_before_the_record_is_unknown_and_the_next_is_whole() {
        let mut d = DiscountedReturns::mid_episode(1, 2);
        assert!(d.fits(1, 2) && !d.fits(2, 2));
        let mut ended = vec![Vec::new()];
        d.step(&[1.0, 1.0], &[true], 0.9, &mut ended);
        assert!(ended[0].iter().all(|x| x.is_nan()));
        d.step(&[1.0, 2.0], &[true], 0.9, &mut ended);
        assert_eq!(ended[0], vec![1.0, 2.0]);
    }

    #[test]
    fn episodes_get_their_envs_sums_in_their_order() {
        let ep = |i: usize| Episode {
            env_index: i,
            returns: vec![0.0],
            length: 1,
            metrics: Vec::new(),
            truncated: false,
        };
        let mut ended = vec![vec![1.0], Vec::new(), vec![3.0]];
        let out = of_episodes(&[ep(2), ep(0), ep(1)], &mut ended, 1);
        assert_eq!(out[0], vec![3.0]);
        assert_eq!(out[1], vec![1.0]);
        assert!(out[2][0].is_nan(), "no sums for env 1");
    }
}
