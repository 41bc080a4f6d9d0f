//! The rollout buffer: what `N` environments did over `T` steps, and GAE per objective.
//!
//! Layout: step-major, index `t·N + i` for step `t` of environment `i`. Rewards, values,
//! advantages and returns have `m` entries per index (one per objective, in the env's
//! objective order).

/// Storage for one rollout.
pub struct RolloutBuffer {
    pub num_envs: usize,
    pub n_steps: usize,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub objectives: usize,
    /// Normalised observations the policy saw.
    pub obs: Vec<f32>,
    /// Actions as sampled (before clipping to the box).
    pub actions: Vec<f32>,
    pub log_probs: Vec<f32>,
    /// Rewards, with `γ·V(final obs)` added where an episode was truncated.
    pub rewards: Vec<f32>,
    /// Value estimates in raw reward units.
    pub values: Vec<f32>,
    /// The episode ended at this step (terminated or truncated).
    pub dones: Vec<bool>,
    pub advantages: Vec<f32>,
    pub returns: Vec<f32>,
}

impl RolloutBuffer {
    pub fn new(num_envs: usize, n_steps: usize, obs_dim: usize, act_dim: usize, m: usize) -> Self {
        let n = num_envs * n_steps;
        RolloutBuffer {
            num_envs,
            n_steps,
            obs_dim,
            act_dim,
            objectives: m,
            obs: vec![0.0; n * obs_dim],
            actions: vec![0.0; n * act_dim],
            log_probs: vec![0.0; n],
            rewards: vec![0.0; n * m],
            values: vec![0.0; n * m],
            dones: vec![false; n],
            advantages: vec![0.0; n * m],
            returns: vec![0.0; n * m],
        }
    }

    /// Number of transitions held.
    pub fn len(&self) -> usize {
        self.num_envs * self.n_steps
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Fills `advantages` and `returns` by GAE(γ, λ) for every objective independently.
    /// `last_values` (`N × m`) are the values of the observations after the last step.
    pub fn compute_gae(&mut self, last_values: &[f32], gamma: f64, lambda: f64) {
        gae(
            &self.rewards,
            &self.values,
            &self.dones,
            last_values,
            self.num_envs,
            self.objectives,
            gamma,
            lambda,
            &mut self.advantages,
        );
        for ((r, a), v) in self
            .returns
            .iter_mut()
            .zip(&self.advantages)
            .zip(&self.values)
        {
            *r = a + v;
        }
    }
}

/// Generalised advantage estimation over a step-major buffer with `m` objectives.
///
/// `dones[t·N+i]` means the episode ended at step `t` (its next observation belongs to a new
/// episode), so nothing is bootstrapped across it. Truncation is handled by the caller, who
/// adds `γ·V(final obs)` to the last reward.
#[allow(clippy::too_many_arguments)]
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    dones: &[bool],
    last_values: &[f32],
    num_envs: usize,
    m: usize,
    gamma: f64,
    lambda: f64,
    advantages: &mut [f32],
) {
    let n_steps = dones.len() / num_envs;
    let mut running = vec![0.0f64; num_envs * m];
    for t in (0..n_steps).rev() {
        for i in 0..num_envs {
            let idx = t * num_envs + i;
            let not_done = if dones[idx] { 0.0 } else { 1.0 };
            for j in 0..m {
                let next_value = if t + 1 == n_steps {
                    last_values[i * m + j]
                } else {
                    values[(idx + num_envs) * m + j]
                } as f64;
                let delta = rewards[idx * m + j] as f64 + gamma * next_value * not_done
                    - values[idx * m + j] as f64;
                let acc = &mut running[i * m + j];
                *acc = delta + gamma * lambda * not_done * *acc;
                advantages[idx * m + j] = *acc as f32;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gae_with_lambda_one_is_discounted_return_minus_value() {
        // One env, 3 steps, episode ends at step 1; two objectives.
        let rewards = [1.0, 10.0, 2.0, 20.0, 3.0, 30.0];
        let values = [0.5, 5.0, 0.25, 2.5, 0.0, 0.0];
        let dones = [false, true, false];
        let last = [4.0, 40.0];
        let mut adv = [0.0; 6];
        gae(&rewards, &values, &dones, &last, 1, 2, 0.9, 1.0, &mut adv);
        // step 2: 3 + 0.9·4 − 0 ; step 1: 2 − 0.25 (done) ; step 0: 1 + 0.9·2 − 0.5
        let want = [
            1.0 + 0.9 * 2.0 - 0.5,
            10.0 + 0.9 * 20.0 - 5.0,
            1.75,
            17.5,
            6.6,
            66.0,
        ];
        for (a, w) in adv.iter().zip(want) {
            assert!((a - w).abs() < 1e-5, "{adv:?}");
        }
    }

    #[test]
    fn gae_with_lambda_zero_is_the_td_error() {
        let rewards = [1.0, 2.0];
        let values = [0.5, 1.5];
        let mut adv = [0.0; 2];
        gae(
            &rewards,
            &values,
            &[false, false],
            &[3.0],
            1,
            1,
            0.5,
            0.0,
            &mut adv,
        );
        assert!((adv[0] - (1.0 + 0.5 * 1.5 - 0.5)).abs() < 1e-6);
        assert!((adv[1] - (2.0 + 0.5 * 3.0 - 1.5)).abs() < 1e-6);
    }

    #[test]
    fn gae_is_linear_in_rewards_across_objectives() {
        // Σ c_j A_j equals the advantage of the scalarised reward Σ c_j R_j (docs/design.md §4).
        let (n, t, m) = (2, 5, 2);
        let rewards: Vec<f32> = (0..n * t * m).map(|k| ((k * 7) % 5) as f32 - 2.0).collect();
        let values: Vec<f32> = (0..n * t * m).map(|k| ((k * 3) % 4) as f32 * 0.5).collect();
        let dones: Vec<bool> = (0..n * t).map(|k| k % 4 == 3).collect();
        let last = [1.0, -1.0, 0.5, 2.0];
        let mut adv = vec![0.0; n * t * m];
        gae(&rewards, &values, &dones, &last, n, m, 0.99, 0.95, &mut adv);
        let c = [3.0f32, 1.0];
        let scal = |x: &[f32]| {
            x.chunks(m)
                .map(|r| r[0] * c[0] + r[1] * c[1])
                .collect::<Vec<_>>()
        };
        let mut adv_s = vec![0.0; n * t];
        gae(
            &scal(&rewards),
            &scal(&values),
            &dones,
            &scal(&last),
            n,
            1,
            0.99,
            0.95,
            &mut adv_s,
        );
        for (a, s) in scal(&adv).iter().zip(&adv_s) {
            assert!((a - s).abs() < 1e-4);
        }
    }
}
