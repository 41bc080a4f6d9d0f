//! Vector env and scalarising wrapper on a tiny env whose every output is known.

use se_env::{Env, EnvSpec, Episode, NativeVecEnv, Scalarised, Space, Status, VecEnv};

/// Counts its steps; the episode terminates after `limit` steps, where `limit` depends on the
/// seed (2 + seed % 3), or is truncated at 4. Rewards: `[1, action]`.
struct Counter {
    spec: EnvSpec,
    t: usize,
    limit: usize,
}

impl Counter {
    fn new() -> Self {
        let spec = EnvSpec {
            name: "counter".into(),
            observation: Space::uniform_box(1, 0.0, 10.0),
            action: Space::uniform_box(1, -1.0, 1.0),
            objectives: vec!["safety".into(), "task".into()],
            metrics: vec!["len_metric".into()],
            step_info: vec![],
            max_episode_steps: Some(4),
        };
        Counter {
            spec,
            t: 0,
            limit: 0,
        }
    }
}

impl Env for Counter {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) {
        if let Some(s) = seed {
            self.limit = 2 + (s % 3) as usize;
        }
        self.t = 0;
        obs[0] = 0.0;
    }
    fn step(&mut self, action: &[f32], obs: &mut [f32], reward: &mut [f32]) -> Status {
        self.t += 1;
        obs[0] = self.t as f32;
        reward[0] = 1.0;
        reward[1] = action[0];
        Status {
            terminated: self.t >= self.limit,
            truncated: self.t >= 4,
        }
    }
    fn episode_metrics(&self, out: &mut [f64]) {
        out[0] = self.t as f64;
    }
}

fn make(n: usize, parallel: bool) -> NativeVecEnv {
    NativeVecEnv::new(
        (0..n)
            .map(|_| Box::new(Counter::new()) as Box<dyn Env>)
            .collect(),
        parallel,
    )
}

fn run(env: &mut dyn VecEnv, steps: usize) -> (Vec<f32>, Vec<Episode>) {
    env.reset(7).unwrap();
    let n = env.num_envs();
    let mut trace = Vec::new();
    let mut episodes = Vec::new();
    for t in 0..steps {
        let actions: Vec<f32> = (0..n).map(|i| (i + t) as f32 * 0.1).collect();
        env.step(&actions).unwrap();
        trace.extend_from_slice(env.observations());
        trace.extend_from_slice(env.rewards());
        env.drain_episodes(&mut episodes);
    }
    (trace, episodes)
}

#[test]
fn auto_reset_reports_final_observation_and_episode() {
    let mut env = make(1, false);
    env.reset(0).unwrap(); // limit = 2 + seed_for_env(0,0) % 3
    let limit = 2 + (se_env::seed_for_env(0, 0) % 3) as usize;
    for t in 1..=limit {
        env.step(&[0.5]).unwrap();
        let done = env.terminated()[0] || env.truncated()[0];
        assert_eq!(done, t == limit);
    }
    assert_eq!(
        env.observations(),
        &[0.0],
        "auto-reset gives the new episode's first obs"
    );
    assert_eq!(env.final_observation(0), &[limit as f32]);
    let mut eps = Vec::new();
    env.drain_episodes(&mut eps);
    assert_eq!(eps.len(), 1);
    assert_eq!(eps[0].length, limit);
    assert_eq!(eps[0].returns, vec![limit as f64, 0.5 * limit as f64]);
    assert_eq!(eps[0].metrics, vec![limit as f64]);
    // terminated wins over truncated when both hold
    assert!(!eps[0].truncated);
}

#[test]
fn parallel_and_sequential_give_identical_results() {
    let (a, ea) = run(&mut make(9, false), 20);
    let (b, eb) = run(&mut make(9, true), 20);
    assert_eq!(a, b);
    assert_eq!(ea, eb);
    let order: Vec<usize> = ea.iter().map(|e| e.env_index).collect();
    assert!(!order.is_empty());
}

#[test]
fn scalarised_reward_and_returns_are_weighted_sums() {
    let mut env = Scalarised::new(Box::new(make(3, false)), vec![2.0, 1.0]);
    assert_eq!(env.spec().objectives, vec!["reward".to_string()]);
    assert_eq!(
        env.spec().metrics,
        vec!["len_metric", "return/safety", "return/task"]
    );
    env.reset(1).unwrap();
    env.step(&[0.5, -1.0, 0.0]).unwrap();
    assert_eq!(env.rewards(), &[2.5, 1.0, 2.0]);
    let (_, eps) = run(&mut env, 12);
    assert!(!eps.is_empty());
    for ep in eps {
        let (gs, gt) = (ep.metrics[1], ep.metrics[2]);
        assert!((ep.returns[0] - (2.0 * gs + gt)).abs() < 1e-9);
        assert_eq!(gs, ep.length as f64);
    }
}

#[test]
fn warm_up_ramps_every_weight_but_the_last_and_reports_designed_returns() {
    // Rewards are [1, action]; weights (4, 1) held at (0, 1) for 50 env steps, then ramped
    // over 100.
    let mut env = Scalarised::new(Box::new(make(3, false)), vec![4.0, 1.0]).with_warmup(50, 100);
    env.reset(1).unwrap();
    let reward_at = |env: &mut Scalarised, progress: u64| {
        env.set_training_progress(progress);
        env.step(&[0.5, 0.5, 0.5]).unwrap();
        env.rewards()[0]
    };
    assert_eq!(
        reward_at(&mut env, 0),
        0.5,
        "at the start only the last objective counts"
    );
    assert_eq!(reward_at(&mut env, 49), 0.5, "still holding");
    assert_eq!(
        reward_at(&mut env, 75),
        1.5,
        "a quarter of the ramp: safety weight 1"
    );
    assert_eq!(env.current_weights(), &[1.0, 1.0]);
    assert_eq!(
        reward_at(&mut env, 150),
        4.5,
        "the designed reward once warmed up"
    );
    assert_eq!(reward_at(&mut env, 5000), 4.5);
    // Episodes are scored with the designed weights whatever the schedule.
    env.set_training_progress(0);
    let (_, eps) = run(&mut env, 12);
    for ep in eps {
        let (gs, gt) = (ep.metrics[1], ep.metrics[2]);
        assert!((ep.returns[0] - (4.0 * gs + gt)).abs() < 1e-9);
    }
}

#[test]
fn without_warm_up_progress_changes_nothing() {
    let mut env = Scalarised::new(Box::new(make(3, false)), vec![2.0, 1.0]);
    env.reset(1).unwrap();
    env.set_training_progress(0);
    env.step(&[0.5, -1.0, 0.0]).unwrap();
    assert_eq!(env.rewards(), &[2.5, 1.0, 2.0]);
}
