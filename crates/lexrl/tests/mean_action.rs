//! The constraint rule measured on episodes that act on the policy's mean: beside the sampled
//! ones (`lppo.mean_action_estimate`, default) and instead of them (`lppo.mean_action_envs`
//! alone, experimental). On the hard speed limit with a new user's PPO settings the sampled
//! returns of a Gaussian learner trade at about 1.3 `w*` (docs/lppo-rules.md, "Held-out
//! problems through the bridge"); its mean-action episodes trade at the threshold.

use se_lexrl::lagrange::{Measurement, ThresholdReport};
use se_lexrl::{LppoConfig, PpoConfig, TrainConfig, Trainer};

mod common;
use common::{toy_ppo, vec_env};

/// A new user's PPO settings (lr 3e-4, 256 steps per env and rollout, minibatch 256), the
/// mean-action episodes beside the sampled ones (`lppo.mean_action_estimate`) off.
fn new_user(seed: u64, mean_action_envs: usize) -> TrainConfig {
    let cfg = with_estimate(seed);
    TrainConfig {
        lppo: Some(LppoConfig {
            mean_action_envs,
            mean_action_estimate: false,
            ..LppoConfig::default()
        }),
        ..cfg
    }
}

/// A new user's PPO settings with the default `[lppo]` (`mean_action_estimate` on).
fn with_estimate(seed: u64) -> TrainConfig {
    TrainConfig {
        seed,
        total_steps: 300_000,
        ppo: PpoConfig {
            n_steps: 256,
            minibatch_size: 256,
            learning_rate: 3e-4,
            ..toy_ppo()
        },
        lppo: Some(LppoConfig::default()),
    }
}

fn report(cfg: TrainConfig, toy: &str) -> ThresholdReport {
    let mut t = Trainer::new(cfg, vec_env(toy)).unwrap();
    if t.wants_mean_action_env() {
        t.set_mean_action_env(common::one_env(toy)).unwrap();
    }
    while !t.is_done() {
        t.update().unwrap();
    }
    t.threshold_report().unwrap().remove(0).1
}

fn estimate(cfg: TrainConfig) -> f64 {
    report(cfg, "lex-boundary-hard").threshold.estimate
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

/// The default rule (`lppo.mean_action_estimate`) on the same run: the sampled pools as
/// before, the rate off one env of eight acting on the mean, within 15 % of `w*`, and the
/// report says so.
#[test]
fn beside_the_sampled_pools_the_speed_limits_estimate_is_its_threshold() {
    let w_star = se_toys::known_answer("lex-boundary-hard")
        .unwrap()
        .w_star_discounted[0];
    let r = report(with_estimate(0), "lex-boundary-hard");
    assert_eq!(r.measured_on, Some(Measurement::MeanAction), "{r:?}");
    let e = r.threshold;
    assert!((e.estimate / w_star - 1.0).abs() < 0.15, "{r:?}");
    assert!(
        e.low <= w_star && w_star <= e.high,
        "the interval covers w*: {r:?}"
    );
}

/// A discrete action space keeps its sampled measurement: the key changes nothing there.
#[test]
fn a_discrete_problem_is_measured_as_without_the_key() {
    let short = |estimate: bool| TrainConfig {
        seed: 1,
        total_steps: 60_000,
        ppo: common::toy_ppo(),
        lppo: Some(LppoConfig {
            mean_action_estimate: estimate,
            ..LppoConfig::default()
        }),
    };
    let (on, off) = (
        report(short(true), "lex-grid-hard"),
        report(short(false), "lex-grid-hard"),
    );
    assert_eq!(on, off);
    assert_eq!(on.measured_on, None);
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
