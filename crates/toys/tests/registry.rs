//! The registry, determinism, and how episodes end.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use se_env::{Env, NativeVecEnv, Space, VecEnv};
use se_toys::{known_answer, make, names, Corridor, Grid, Lane, Regime};

#[test]
fn every_name_makes_an_env_of_that_name() {
    for name in names() {
        let env = make(name).unwrap_or_else(|| panic!("{name} not made"));
        let spec = env.spec();
        assert_eq!(spec.name, *name);
        let lexicographic = spec.num_objectives() > 1;
        assert_eq!(known_answer(name).is_some(), lexicographic, "{name}");
        if let Some(k) = known_answer(name) {
            assert_eq!(k.env, *name);
            let objectives: Vec<&str> = spec.objectives.iter().map(String::as_str).collect();
            assert_eq!(
                k.objectives, objectives,
                "{name}: priority order = objective order"
            );
        }
    }
    assert!(make("lex-nothing").is_none());
    assert!(known_answer("pendulum").is_none());
}

/// Random actions valid for `space`.
fn random_action(space: &Space, rng: &mut ChaCha8Rng, out: &mut [f32]) {
    match space {
        Space::Box { low, high } => {
            for ((a, lo), hi) in out.iter_mut().zip(low).zip(high) {
                *a = rng.random_range(*lo..=*hi);
            }
        }
        Space::Discrete { n } => out[0] = rng.random_range(0..*n) as f32,
    }
}

/// Runs `steps` random steps on `n` copies; returns everything observable.
fn trace(name: &str, parallel: bool, steps: usize) -> (Vec<f32>, Vec<se_env::Episode>) {
    let n = 4;
    let envs = (0..n).map(|_| make(name).unwrap()).collect();
    let mut venv = NativeVecEnv::new(envs, parallel);
    venv.reset(11).unwrap();
    let spec = venv.spec().clone();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut actions = vec![0.0; n * spec.action_dim()];
    let mut out = Vec::new();
    let mut episodes = Vec::new();
    for _ in 0..steps {
        for a in actions.chunks_mut(spec.action_dim()) {
            random_action(&spec.action, &mut rng, a);
        }
        venv.step(&actions).unwrap();
        out.extend_from_slice(venv.observations());
        out.extend_from_slice(venv.rewards());
        out.extend(venv.terminated().iter().map(|&t| t as u8 as f32));
        out.extend(venv.truncated().iter().map(|&t| t as u8 as f32));
        venv.drain_episodes(&mut episodes);
    }
    (out, episodes)
}

#[test]
fn runs_are_deterministic_sequential_or_parallel() {
    for name in names() {
        let (a, ea) = trace(name, false, 450);
        let (b, eb) = trace(name, true, 450);
        assert_eq!(a, b, "{name}");
        assert_eq!(ea, eb, "{name}");
        assert!(!ea.is_empty(), "{name}: no episode finished");
        for ep in &ea {
            assert!(ep.returns.iter().all(|r| r.is_finite()), "{name}");
            assert!(ep.length <= make(name).unwrap().spec().max_episode_steps.unwrap());
        }
    }
}

fn run(env: &mut dyn Env, actions: &[f32]) -> Vec<se_env::Status> {
    let mut obs = vec![0.0; env.spec().obs_dim()];
    let mut r = vec![0.0; env.spec().num_objectives()];
    env.reset(Some(0), &mut obs);
    actions
        .iter()
        .map(|a| env.step(&[*a], &mut obs, &mut r))
        .collect()
}

#[test]
fn corridor_terminates_at_an_exit_and_truncates_at_the_limit() {
    let mut env = Corridor::new(Regime::Easy);
    let s = run(&mut env, &[1.0; 4]);
    assert!(s[..3].iter().all(|s| !s.done()));
    assert!(s[3].terminated && !s[3].truncated);
    let mut m = [0.0; 2];
    env.episode_metrics(&mut m);
    assert_eq!(m, [2.0, 0.0], "two hazard steps, near exit");
    let s = run(&mut env, &[-1.0; 8]);
    assert!(s[7].terminated && s[..7].iter().all(|s| !s.done()));
    env.episode_metrics(&mut m);
    assert_eq!(m, [0.0, 1.0], "no hazard, far exit");
    // Standing still: truncated at step 30, never terminated.
    let s = run(&mut env, &[0.0; 30]);
    assert!(s[29].truncated && !s[29].terminated);
    assert!(s[..29].iter().all(|s| !s.done()));
}

#[test]
fn grid_terminates_at_the_goal_and_truncates_at_the_limit() {
    let mut env = Grid::new(Regime::Hard);
    let s = run(&mut env, &[0.0; 5]);
    assert!(s[4].terminated && !s[4].truncated);
    assert!(s[..4].iter().all(|s| !s.done()));
    // Bumping into the left wall for 30 steps: truncated.
    let s = run(&mut env, &[2.0; 30]);
    assert!(s[29].truncated && !s[29].terminated);
    assert_eq!(env.cell(), (0, 0));
    // An invalid index means "stay".
    let s = run(&mut env, &[7.0, f32::NAN, 0.5]);
    assert!(s.iter().all(|s| !s.done()));
    assert_eq!(env.cell(), (0, 0));
}

#[test]
fn lane_only_truncates() {
    let mut env = Lane::new();
    let s = run(&mut env, &[0.0; 20]);
    assert!(s.iter().all(|s| !s.terminated));
    assert!(s[19].truncated && s[..19].iter().all(|s| !s.truncated));
    let mut m = [0.0; 2];
    env.episode_metrics(&mut m);
    assert_eq!(m, [2.0, 0.0], "driving straight collides twice");
}

/// The rewards of the optimal behaviours, step by step, as the module docs describe them.
#[test]
fn optimal_behaviours_score_their_known_returns() {
    let cases: Vec<(Box<dyn Env>, Vec<f32>)> = vec![
        (Box::new(Corridor::new(Regime::Hard)), vec![-1.0; 8]),
        // Up, right ×5, down.
        (
            Box::new(Grid::new(Regime::Easy)),
            vec![1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0],
        ),
        (
            Box::new(Lane::new()),
            [vec![0.0; 3], vec![2.0; 4], vec![0.0; 13]].concat(),
        ),
    ];
    for (mut env, actions) in cases {
        let name = env.spec().name.clone();
        let known = known_answer(&name).unwrap();
        let mut obs = vec![0.0; env.spec().obs_dim()];
        let mut r = vec![0.0; env.spec().num_objectives()];
        let mut total = vec![0.0f64; r.len()];
        env.reset(None, &mut obs);
        for a in &actions {
            env.step(&[*a], &mut obs, &mut r);
            total.iter_mut().zip(&r).for_each(|(t, x)| *t += *x as f64);
        }
        for (g, w) in total.iter().zip(&known.optimal_returns) {
            assert!(
                (g - w).abs() < 1e-5,
                "{name}: {total:?} vs {:?}",
                known.optimal_returns
            );
        }
        assert!(known.is_lex_optimal(&total), "{name}");
    }
}
