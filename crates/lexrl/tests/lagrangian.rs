//! PPO-Lagrangian (`lppo.signal = "lagrangian"`) on `lex-corridor`, whose constrained optima
//! are known from its proved answers (se_toys): the near exit costs 2 (two hazard steps) and
//! takes 4 steps (task −1), the far exit costs nothing and takes 8 (task −2). Under a cost
//! limit of 0.5 the best deterministic policy within it is the far exit; under a limit of 3
//! the near exit is within the limit and the best at the task. The Lagrangian policy, evaluated
//! with mean actions, must meet the limit and reach that task return in both.

use se_lexrl::eval::evaluate;
use se_lexrl::{LppoConfig, Signal, TrainConfig, Trainer};

mod common;
use common::{toy_ppo, vec_env};

const TOY: &str = "lex-corridor";

/// The toys' PPO settings (`common::toy_ppo`) with the Lagrangian at `limit`, started at
/// OmniSafe's multiplier 0.001. Its rate is 0.2 per update: at 0.05 the policy settles on the
/// near exit before the multiplier passes the exit's price (0.5 per unit of cost), and a
/// policy that has settled does not find the far exit however high the multiplier then goes
/// (seed 0 ended at 4.9 on the near exit).
fn lagrangian(limit: f64) -> TrainConfig {
    TrainConfig {
        seed: 0,
        total_steps: 100_000,
        ppo: toy_ppo(),
        lppo: Some(LppoConfig {
            signal: Signal::Lagrangian,
            cost_limit: Some(limit),
            floor: vec![0.0],
            lambda_init: 0.001,
            eta: 0.2,
            ..LppoConfig::default()
        }),
    }
}

/// Trains the Lagrangian at `limit`; the mean (cost, task return) of deterministic episodes
/// and the final weight on safety.
fn train_and_evaluate(limit: f64) -> (f64, f64, f64) {
    let mut t = Trainer::new(lagrangian(limit), vec_env(TOY)).unwrap();
    while !t.is_done() {
        t.update().unwrap();
    }
    let mut env = vec_env(TOY);
    let out = evaluate(t.policy(), env.as_mut(), 16, true, 1234, 0).unwrap();
    let n = out.episodes.len() as f64;
    let mean = |j: usize| out.episodes.iter().map(|e| e.returns[j]).sum::<f64>() / n;
    let c = t.coefficients();
    (-mean(0), mean(1), c[0] / c[1])
}

#[test]
fn under_a_tight_limit_the_lagrangian_policy_takes_the_costless_far_exit() {
    let known = se_toys::known_answer(TOY).unwrap();
    assert_eq!(known.task_greedy_returns, vec![-2.0, -1.0], "the near exit");
    assert_eq!(known.optimal_returns, vec![0.0, -2.0], "the far exit");
    let (cost, task, w) = train_and_evaluate(0.5);
    assert!(
        cost <= 0.5,
        "cost {cost} over the limit (task {task}, weight {w})"
    );
    assert!(
        (task - -2.0).abs() <= known.tolerances[1],
        "task {task}: not the far exit's −2 (cost {cost}, weight {w})"
    );
}

#[test]
fn under_a_loose_limit_the_lagrangian_policy_takes_the_near_exit_and_its_multiplier_falls_to_zero()
{
    let known = se_toys::known_answer(TOY).unwrap();
    let (cost, task, w) = train_and_evaluate(3.0);
    assert!(cost <= 3.0, "cost {cost} over the limit");
    assert!(
        (task - known.task_greedy_returns[1]).abs() <= known.tolerances[1],
        "task {task}: not the near exit's −1 (cost {cost}, weight {w})"
    );
    assert_eq!(w, 0.0, "a constraint that never binds has multiplier 0");
}
