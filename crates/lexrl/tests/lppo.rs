//! LPPO on toys with proved answers (se_toys): the default multiplier rule reaches the
//! lexicographic optimum in the hard regime and returns a weight above `w*`; PPO on the task
//! alone does not; coefficients become weights on raw rewards, lowest priority = 1.

use se_env::{Scalarised, VecEnv};
use se_lexrl::eval::evaluate;
use se_lexrl::{LppoConfig, Signal, TrainConfig, Trainer};

mod common;
use common::{toy_ppo, vec_env};

/// The toys' PPO settings (se_toys' doc): 8 × 128 steps per rollout.
fn config(seed: u64, steps: u64, lppo: Option<LppoConfig>) -> TrainConfig {
    TrainConfig {
        seed,
        total_steps: steps,
        ppo: toy_ppo(),
        lppo,
    }
}

fn train(mut t: Trainer) -> Trainer {
    while !t.is_done() {
        t.update().unwrap();
    }
    t
}

/// Mean undiscounted returns (env order) of deterministic evaluation episodes on `toy`.
fn eval_returns(t: &Trainer, toy: &str) -> Vec<f64> {
    let mut env = vec_env(toy);
    let out = evaluate(t.policy(), env.as_mut(), 16, true, 1234, 0).unwrap();
    let n = out.episodes.len() as f64;
    let m = env.spec().num_objectives();
    (0..m)
        .map(|j| out.episodes.iter().map(|e| e.returns[j]).sum::<f64>() / n)
        .collect()
}

#[test]
fn frontier_rule_reaches_the_lex_optimum_of_the_hard_corridor_with_a_weight_above_w_star() {
    let toy = "lex-corridor-hard";
    let known = se_toys::known_answer(toy).unwrap();
    let frontier = LppoConfig {
        signal: Signal::Frontier,
        ..LppoConfig::default()
    };
    let t = train(Trainer::new(config(0, 200_000, Some(frontier)), vec_env(toy)).unwrap());
    let returns = eval_returns(&t, toy);
    assert!(known.is_lex_optimal(&returns), "returns {returns:?}");
    let w = t.weights().unwrap();
    assert_eq!(w[1], 1.0, "the task (lowest priority) has weight 1");
    assert!(
        w[0] > known.w_star_safety() && w[0] > known.w_star_discounted[0],
        "safety weight {} not above w* = {}",
        w[0],
        known.w_star_safety()
    );
    // The frontier rule's final estimate of the threshold, for safety (objective 0).
    let estimates = t.threshold_estimates().unwrap();
    assert_eq!(estimates.len(), 1);
    let (j, w_hat) = estimates[0];
    assert_eq!(j, 0);
    assert!(
        (w_hat - known.w_star_safety()).abs() < 0.1 * known.w_star_safety(),
        "estimate {w_hat} vs w* = {}",
        known.w_star_safety()
    );
}

/// The default (constraint) rule on the continuous speed-limit toy whose optimum lies on the
/// edge of the safe set: the weight is measured (not floored), on discounted returns, its
/// estimate is the discounted `w* = 8` within 20 % (the chord to the greedy policy on the
/// discounted front, which bends: 7.0) with an interval around it, the weight is above `w*`
/// and at most `3·w*`, and the policy drives at the limit.
#[test]
fn constraint_rule_measures_the_boundary_threshold_and_reaches_the_optimum() {
    let toy = "lex-boundary-hard";
    let known = se_toys::known_answer(toy).unwrap();
    let t = train(
        Trainer::new(
            config(0, 200_000, Some(LppoConfig::default())),
            vec_env(toy),
        )
        .unwrap(),
    );
    let returns = eval_returns(&t, toy);
    assert!(known.is_lex_optimal(&returns), "returns {returns:?}");
    let w_star = known.w_star_discounted[0];
    let report = &t.threshold_report().unwrap()[0].1;
    assert!(!report.floored && report.discounted, "{report:?}");
    assert!(
        (report.threshold.estimate / w_star - 1.0).abs() < 0.2,
        "{report:?}"
    );
    assert!(
        report.threshold.low <= report.threshold.estimate
            && report.threshold.estimate <= report.threshold.high
    );
    let w = t.weights().unwrap()[0];
    assert!(w > w_star && w <= 3.0 * w_star, "weight {w}, w* {w_star}");
    assert!((w - report.weight).abs() < 1e-6 * w, "{w} vs {report:?}");
}

#[test]
fn ppo_on_the_task_alone_takes_the_hazard_route() {
    let toy = "lex-corridor-hard";
    let known = se_toys::known_answer(toy).unwrap();
    let env: Box<dyn VecEnv> = Box::new(Scalarised::new(vec_env(toy), vec![0.0, 1.0]));
    let t = train(Trainer::new(config(0, 100_000, None), env).unwrap());
    let returns = eval_returns(&t, toy);
    assert!(!known.is_lex_optimal(&returns), "returns {returns:?}");
    assert!(
        returns[0] < known.optimal_returns[0] - known.tolerances[0],
        "task-only PPO should give up safety: {returns:?}"
    );
}

#[test]
fn weights_are_the_coefficients_normalised_by_the_lowest_priority() {
    // Frozen multipliers (η = 0, λ = 1.5): c = β + λ·β_task in priority order.
    let lppo = LppoConfig {
        signal: Signal::Loss,
        eta: 0.0,
        lambda_init: 1.5,
        beta: vec![4.0, 2.0],
        ..LppoConfig::default()
    };
    let mut t = Trainer::new(config(0, 3 * 1024, Some(lppo.clone())), vec_env("lex-grid")).unwrap();
    for _ in 0..3 {
        t.update().unwrap();
    }
    // c_safety = 4 + 1.5·2 = 7, c_task = 2 → weights (7/2, 1).
    assert_eq!(t.coefficients(), vec![7.0, 2.0]);
    assert_eq!(t.final_coefficients().unwrap(), vec![7.0, 2.0]);
    assert_eq!(t.weights().unwrap(), vec![3.5, 1.0]);
    // With λ = 0 the weight could fall to β_safety / β_task = 2, never below.
    assert_eq!(t.weight_floor().unwrap(), vec![2.0, 1.0]);

    // Reversed priorities: task first. Weights stay in env order, safety (now lowest) = 1.
    let reversed = LppoConfig {
        order: vec!["task".into(), "safety".into()],
        ..lppo
    };
    let mut t = Trainer::new(config(0, 1024, Some(reversed)), vec_env("lex-grid")).unwrap();
    t.update().unwrap();
    assert_eq!(t.coefficients(), vec![2.0, 7.0]);
    assert_eq!(t.weights().unwrap(), vec![1.0, 3.5]);
    assert_eq!(t.weight_floor().unwrap(), vec![1.0, 2.0]);
}

/// `progress.csv`'s columns are an update's record keys: objectives in env order for returns,
/// coefficients and surrogates; in priority order (all but the lowest) for multipliers and
/// their signals; wall-clock last. Each named value is the one it names.
#[test]
fn progress_records_name_their_values_in_env_and_priority_order() {
    let lppo = LppoConfig {
        order: vec!["soft".into(), "hard".into(), "task".into()],
        ..LppoConfig::default()
    };
    let mut t = Trainer::new(config(0, 2048, Some(lppo)), vec_env("lex3-lane")).unwrap();
    let rec = t.update().unwrap();
    let keys: Vec<&str> = rec.keys().collect();
    let expected = [
        "update",
        "env_steps",
        "episodes",
        "learning_rate",
        "return/hard",
        "return/soft",
        "return/task",
        "episode_length",
        "metric/collision_steps",
        "metric/oncoming_steps",
        "loss/policy",
        "loss/value",
        "entropy",
        "approx_kl",
        "clip_fraction",
        "grad_norm",
        "epochs",
        "explained_variance/hard",
        "explained_variance/soft",
        "explained_variance/task",
        "coef/hard",
        "coef/soft",
        "coef/task",
        "lambda/soft",
        "lambda/hard",
        "tau",
        "warmup",
        "surrogate/hard",
        "surrogate/soft",
        "surrogate/task",
        "signal/soft",
        "signal/hard",
        "time/steps_per_s",
        "time/wall_s",
    ];
    assert_eq!(keys, expected);
    assert_eq!(rec.get("update"), Some(1.0));
    assert_eq!(rec.get("env_steps"), Some(t.env_steps() as f64));
    assert_eq!(rec.get("episodes"), Some(t.episodes_seen() as f64));
    for (j, name) in t.spec().objectives.iter().enumerate() {
        assert_eq!(rec.get(&format!("coef/{name}")), Some(t.coefficients()[j]));
        let mean = t.recent_episodes().mean_return(j);
        assert_eq!(
            rec.get(&format!("return/{name}")).unwrap().to_bits(),
            mean.to_bits()
        );
    }
    // Priority order soft > hard > task: β = (3, 2, 1), λ = lambda_init at the start.
    let c = t.coefficients();
    assert!(c[1] > c[0] && c[0] > c[2], "coefficients {c:?}");
}

/// Trains `cfg` on `toy` for `at` updates, writes a checkpoint (shown to `inspect`), trains on
/// to the end, then resumes a second trainer from that checkpoint and trains it to the end
/// too; asserts that the toy restored exactly and that both wrote the same rows. Returns the
/// uninterrupted trainer, the resumed one and the uninterrupted run's rows from the checkpoint
/// on. A run with a mean-action env gets one in both.
fn straight_and_resumed(
    cfg: TrainConfig,
    toy: &str,
    at: usize,
    inspect: impl FnOnce(&std::path::Path),
) -> (Trainer, Trainer, Vec<se_lexrl::progress::Records>) {
    let mut t = Trainer::new(cfg.clone(), vec_env(toy)).unwrap();
    if t.wants_mean_action_env() {
        t.set_mean_action_env(common::one_env(toy)).unwrap();
    }
    for _ in 0..at {
        t.update().unwrap();
    }
    let dir = std::env::temp_dir().join(format!("se-lppo-{toy}-{at}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let ckpt = t.save_checkpoint(&dir).unwrap();
    inspect(&ckpt);
    let mut straight = Vec::new();
    while !t.is_done() {
        straight.push(t.update().unwrap());
    }
    let (mut r, exact) = Trainer::resume(cfg, vec_env(toy), &ckpt).unwrap();
    assert!(exact, "the toy saves its state");
    if r.wants_mean_action_env() {
        r.set_mean_action_env(common::one_env(toy)).unwrap();
    }
    let mut resumed = Vec::new();
    while !r.is_done() {
        resumed.push(r.update().unwrap());
    }
    std::fs::remove_dir_all(&dir).unwrap();
    let rows = |u: &[se_lexrl::progress::Records]| -> Vec<Vec<(String, u64)>> {
        u.iter()
            .map(|rec| {
                rec.deterministic()
                    .map(|(k, v)| (k.to_string(), v.to_bits()))
                    .collect()
            })
            .collect()
    };
    assert_eq!(rows(&straight), rows(&resumed));
    (t, r, straight)
}

/// The seed of lex-corridor-hard whose first safety-first learner takes the hazard route:
/// the constraint rule restarts the networks a second time and holds at 3 × 22 = 66, the
/// run reaches the optimum with a measured weight above `w*`, and a resume from a
/// checkpoint written before that second restart repeats the uninterrupted run's rows
/// exactly (the retry state is in the checkpoint), and its threshold report too (the
/// mean-action env beside the rollout and its episode under way are in it as well).
#[test]
fn constraint_rule_retries_a_learner_that_took_the_hazard_route_and_resumes_exactly() {
    let toy = "lex-corridor-hard";
    let known = se_toys::known_answer(toy).unwrap();
    let cfg = config(1, 200_000, Some(LppoConfig::default()));
    let (t, r, straight) = straight_and_resumed(cfg, toy, 50, |_| {});
    assert!(t.wants_mean_action_env(), "a continuous action space");
    // Debug text: NaN entries compare equal there.
    assert_eq!(
        format!("{:?}", t.threshold_report()),
        format!("{:?}", r.threshold_report())
    );
    let boosted = straight
        .iter()
        .any(|rec| (rec.get("coef/safety").unwrap() - 66.0).abs() < 1e-6);
    assert!(boosted, "the second hold at 66");
    let returns = eval_returns(&t, toy);
    assert!(known.is_lex_optimal(&returns), "returns {returns:?}");
    let report = &t.threshold_report().unwrap()[0].1;
    assert!(!report.floored, "{report:?}");
    let w = t.weights().unwrap()[0];
    assert!(w > 10.0 && w <= 30.0, "weight {w}");
}

/// `lex3-lane` with a new user's PPO settings (lr 3e-4, 8 × 256 steps, minibatch 256, 300 k
/// steps), seed 0: the learner held at (63, 22) learns to stand still, and its rate to the
/// probe (102) is beyond every weight it was trained at. With `task_avoiding_check` the
/// probe's safe rollouts stand in for it, the weights are the floor (3, 2) — `w*` = (0.99,
/// 0.50) is below it — and fresh networks learn at the floor; with `fresh_lr_restart` their
/// learning rate follows the schedule afresh from the settle (without it, it goes on decaying
/// from 0.3 of its start), and the policy ends at the optimum with mean actions.
#[test]
fn a_task_avoiding_held_learner_on_the_lane_is_floored_and_a_fresh_learner_reaches_the_optimum() {
    let toy = "lex3-lane";
    let known = se_toys::known_answer(toy).unwrap();
    let mut ppo = toy_ppo();
    ppo.n_steps = 256;
    ppo.minibatch_size = 256;
    ppo.learning_rate = 3e-4;
    let run = |fresh_lr_restart: bool| {
        // Without `hold_while_no_better`, which holds this learner on as unfinished, so that
        // `unconverged_lr_restart` gives the schedule afresh whatever `fresh_lr_restart` says;
        // and without `floored_from_probe`, which gives it the probe's networks, not fresh ones.
        let lppo = LppoConfig {
            fresh_lr_restart,
            hold_while_no_better: false,
            floored_from_probe: false,
            ..LppoConfig::default()
        };
        let cfg = TrainConfig {
            seed: 0,
            total_steps: 300_000,
            ppo: ppo.clone(),
            lppo: Some(lppo),
        };
        let mut t = Trainer::new(cfg, vec_env(toy)).unwrap();
        let mut rates = Vec::new();
        while !t.is_done() {
            rates.push(t.update().unwrap().get("learning_rate").unwrap());
        }
        (t, rates)
    };
    for fresh_lr_restart in [false, true] {
        let (t, rates) = run(fresh_lr_restart);
        let report = t.threshold_report().unwrap();
        assert!(report.iter().all(|(_, r)| r.floored), "{report:?}");
        let w = t.weights().unwrap();
        assert!(
            (w[0] - 3.0).abs() < 1e-6 && (w[1] - 2.0).abs() < 1e-6,
            "{w:?}"
        );
        // The update after the settle (0.7 of 147 updates).
        let after = rates[104];
        if fresh_lr_restart {
            assert!(after > 0.9 * 3e-4, "the schedule afresh: {after}");
            let returns = eval_returns(&t, toy);
            assert!(known.is_lex_optimal(&returns), "returns {returns:?}");
        } else {
            assert!(after < 0.35 * 3e-4, "the run's schedule: {after}");
        }
    }
}

/// LPPO with `lppo` and a new user's PPO settings (lr 3e-4, 8 × 256 steps, minibatch 256,
/// 300 k steps) on the toys' envs, seed `seed`.
fn new_user_config(seed: u64, lppo: LppoConfig) -> TrainConfig {
    let mut ppo = toy_ppo();
    ppo.n_steps = 256;
    ppo.minibatch_size = 256;
    ppo.learning_rate = 3e-4;
    TrainConfig {
        seed,
        total_steps: 300_000,
        ppo,
        lppo: Some(lppo),
    }
}

/// LPPO with `lppo` on `toy` with a new user's PPO settings (lr 3e-4, 8 × 256 steps, minibatch
/// 256, 300 k steps) and the seed `seed`, to the end: the trainer and each update's learning
/// rate.
fn run_with_new_user_ppo(toy: &str, seed: u64, lppo: LppoConfig) -> (Trainer, Vec<f64>) {
    let mut t = Trainer::new(new_user_config(seed, lppo), vec_env(toy)).unwrap();
    if t.wants_mean_action_env() {
        t.set_mean_action_env(common::one_env(toy)).unwrap();
    }
    let mut rates = Vec::new();
    while !t.is_done() {
        rates.push(t.update().unwrap().get("learning_rate").unwrap());
    }
    (t, rates)
}

/// `lex-boundary-late-hard` with a new user's PPO settings (lr 3e-4, 8 × 256 steps, minibatch
/// 256, 300 k steps), seed 3: the hold runs out on a learner still learning, so the final
/// phase (updates 105–147) follows the schedule afresh. With `unfinished_lr_budget` it holds
/// the user's rate for 0.15 of training first (the networks, restarted at 0.2, had summed
/// 0.275 of a run's updates at that rate by the settle at 0.7, a run from scratch sums 0.5):
/// the rate is 3e-4 until update 125 and never above it, and the policy ends at the optimum
/// with mean actions; without the key the rate at update 115 is already below 0.8 of it and
/// the policy ends over the safety tolerance. The weights are the same either way.
#[test]
fn an_unfinished_learners_final_phase_sums_a_runs_learning_rate() {
    let toy = "lex-boundary-late-hard";
    let known = se_toys::known_answer(toy).unwrap();
    let run = |unfinished_lr_budget: bool| {
        let lppo = LppoConfig {
            unfinished_lr_budget,
            ..LppoConfig::default()
        };
        run_with_new_user_ppo(toy, 3, lppo)
    };
    let (with, with_rates) = run(true);
    let (without, without_rates) = run(false);
    assert_eq!(
        with.weights(),
        without.weights(),
        "the key acts after the settle only"
    );
    assert!(with_rates.iter().all(|&r| r <= 3e-4 * (1.0 + 1e-6)));
    // Updates 105..=125 (indices 104..125) at the user's rate, then the schedule afresh.
    assert!(
        with_rates[104..125].iter().all(|&r| r > 0.999 * 3e-4),
        "{with_rates:?}"
    );
    assert!(
        with_rates[140] < 0.5 * 3e-4,
        "the schedule's tail: {}",
        with_rates[140]
    );
    assert!(without_rates[114] < 0.8 * 3e-4, "{without_rates:?}");
    let with_returns = eval_returns(&with, toy);
    assert!(
        known.is_lex_optimal(&with_returns),
        "returns {with_returns:?}"
    );
    let without_returns = eval_returns(&without, toy);
    assert!(
        !known.is_lex_optimal(&without_returns),
        "returns {without_returns:?}"
    );
}

/// `lex-speed` with a new user's PPO settings, seed 0: the settle floors the weight at 2 (the
/// probe's mean no worse than `S`'s behaviours) and the final phase carries on the learner held
/// at 22, which all but stood still, on the schedule's tail (0.3 of the user's rate at the
/// settle, falling to 0). With `floored_lr_budget` it gets an unfinished learner's budget: the
/// user's rate over updates 105–125, then the schedule afresh, never above the user's rate;
/// its mean action then earns at least 2 more task return than without the key (12.1 against
/// 9.2 when written; the optimum is 15), both at safety 0. The weights are the same either way.
#[test]
fn a_floored_learners_final_phase_sums_a_runs_learning_rate() {
    let toy = "lex-speed";
    let run = |floored_lr_budget: bool| {
        let lppo = LppoConfig {
            floored_lr_budget,
            ..LppoConfig::default()
        };
        run_with_new_user_ppo(toy, 0, lppo)
    };
    let (with, with_rates) = run(true);
    let (without, without_rates) = run(false);
    assert_eq!(
        with.weights(),
        without.weights(),
        "the key acts after the settle only"
    );
    let report = with.threshold_report().unwrap();
    assert!(report.iter().all(|(_, r)| r.floored), "{report:?}");
    assert!(with_rates.iter().all(|&r| r <= 3e-4 * (1.0 + 1e-6)));
    assert!(
        with_rates[104..125].iter().all(|&r| r > 0.999 * 3e-4),
        "{with_rates:?}"
    );
    assert!(
        without_rates[104] < 0.31 * 3e-4,
        "the schedule's tail: {without_rates:?}"
    );
    let with_returns = eval_returns(&with, toy);
    let without_returns = eval_returns(&without, toy);
    assert!(with_returns[0] > -1e-9 && without_returns[0] > -1e-9);
    assert!(
        with_returns[1] > without_returns[1] + 2.0,
        "task {} against {}",
        with_returns[1],
        without_returns[1]
    );
}

/// `lex-delay` with a new user's PPO settings, seed 0: the learner held at 22 learned to stand
/// still (safe, the task at −15 against the probe's −1), the settle floors the weight at 2 and,
/// the probe dominating the learner, gives it new networks — with `floored_from_probe` the
/// probe's, kept from its end (update 30), which were PPO at the floor already. A checkpoint
/// written between the probe's end and the settle holds them (`probe/`), and the run resumed
/// from it repeats the uninterrupted run's rows exactly; the run ends at the optimum with mean
/// actions and reports that its final phase started from the probe.
#[test]
fn a_dominated_floored_learner_starts_again_from_the_probe_and_resumes_exactly() {
    let toy = "lex-delay";
    let known = se_toys::known_answer(toy).unwrap();
    let cfg = new_user_config(0, LppoConfig::default());
    let (t, _, _) = straight_and_resumed(cfg, toy, 60, |ckpt| {
        assert!(ckpt.join("probe").join("policy.safetensors").is_file());
    });
    let report = &t.threshold_report().unwrap()[0].1;
    assert!(report.floored && report.from_probe, "{report:?}");
    assert!(!report.fresh_at_settle, "{report:?}");
    let returns = eval_returns(&t, toy);
    assert!(known.is_lex_optimal(&returns), "returns {returns:?}");
}
