//! Evaluation: episode quotas per env and which episodes are recorded.

use se_env::{Env, NativeVecEnv, VecEnv};
use se_lexrl::eval::evaluate;
use se_lexrl::{LppoConfig, PpoConfig, TrainConfig, Trainer};

#[test]
fn recording_keeps_the_first_episodes_in_slot_order_beyond_one_per_env() {
    let n = 4;
    let make = || -> Box<dyn VecEnv> {
        let envs: Vec<Box<dyn Env>> = (0..n).map(|_| se_toys::make("lex-grid").unwrap()).collect();
        Box::new(NativeVecEnv::new(envs, false))
    };
    // An untrained policy with sampled actions: episode lengths differ between episodes.
    let cfg = TrainConfig {
        seed: 3,
        total_steps: 1_000,
        ppo: PpoConfig {
            num_envs: n,
            ..PpoConfig::default()
        },
        lppo: Some(LppoConfig::default()),
    };
    let trainer = Trainer::new(cfg, make()).unwrap();
    let mut env = make();
    let out = evaluate(trainer.policy(), env.as_mut(), 30, false, 7, 11).unwrap();
    assert_eq!(out.episodes.len(), 30);
    assert_eq!(out.recorded.len(), 11);
    // Episode j of env i has slot i + j·n; each recording has that episode's length.
    let lengths: Vec<Vec<usize>> = (0..n)
        .map(|i| {
            out.episodes
                .iter()
                .filter(|e| e.env_index == i)
                .map(|e| e.length)
                .collect()
        })
        .collect();
    let distinct: std::collections::BTreeSet<usize> =
        out.episodes.iter().map(|e| e.length).collect();
    assert!(
        distinct.len() > 1,
        "episode lengths all equal: {distinct:?}"
    );
    for (s, rec) in out.recorded.iter().enumerate() {
        assert_eq!(rec.env_index, s % n);
        assert_eq!(rec.steps.len(), lengths[s % n][s / n], "slot {s}");
    }
    // Recording does not change what happens.
    let plain = evaluate(trainer.policy(), env.as_mut(), 30, false, 7, 0).unwrap();
    assert!(plain.recorded.is_empty());
    let key = |o: &se_lexrl::eval::EvalOutcome| -> Vec<(usize, usize)> {
        o.episodes.iter().map(|e| (e.env_index, e.length)).collect()
    };
    assert_eq!(key(&plain), key(&out));
}
