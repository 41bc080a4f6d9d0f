//! `lppo.mean_action_envs` (experimental): the constraint rule measured on episodes that act on
//! the policy's mean. On the hard speed limit with a new user's PPO settings the sampled
//! returns of a Gaussian learner trade at about 1.3 `w*` (docs/lppo-rules.md, "Held-out
//! problems through the bridge"); its mean-action episodes trade at the threshold.

use se_lexrl::{LppoConfig, PpoConfig, TrainConfig, Trainer};

mod common;
use common::{toy_ppo, vec_env};

/// A new user's PPO settings (lr 3e-4, 256 steps per env and rollout, minibatch 256).
fn new_user(seed: u64, mean_action_envs: usize) -> TrainConfig {
    TrainConfig {
        seed,
        total_steps: 300_000,
        ppo: PpoConfig {
            n_steps: 256,
            minibatch_size: 256,
            learning_rate: 3e-4,
            ..toy_ppo()
        },
        lppo: Some(LppoConfig {
            mean_action_envs,
            ..LppoConfig::default()
        }),
    }
}

fn estimate(cfg: TrainConfig) -> f64 {
    let mut t = Trainer::new(cfg, vec_env("lex-boundary-hard")).unwrap();
    while !t.is_done() {
        t.update().unwrap();
    }
    t.threshold_report().unwrap()[0].1.threshold.estimate
}

/// `lex-boundary-hard` (`w*` = 8, discounted as well), seed 0: measured on the sampled
/// episodes the estimate is 1.3 `w*`; on one env of eight acting on the mean it is within
/// 15 % of `w*`.
#[test]
fn on_mean_action_episodes_the_speed_limits_estimate_is_its_threshold() {
    let w_star = se_toys::known_answer("lex-boundary-hard")
        .unwrap()
        .w_star_discounted[0];
    let sampled = estimate(new_user(0, 0));
    assert!(sampled / w_star > 1.15, "sampled episodes: {sampled}");
    let mean = estimate(new_user(0, 1));
    assert!(
        (mean / w_star - 1.0).abs() < 0.15,
        "mean-action episodes: {mean}"
    );
}

#[test]
fn mean_action_envs_must_leave_an_env_to_learn_from() {
    let cfg = new_user(0, common::NUM_ENVS);
    let Err(err) = Trainer::new(cfg, vec_env("lex-boundary-hard")) else {
        panic!("a trainer with no env to learn from");
    };
    let text = err.to_string();
    assert!(
        text.contains("lppo.mean_action_envs = 8") && text.contains("ppo.num_envs = 8"),
        "{text}"
    );
}
