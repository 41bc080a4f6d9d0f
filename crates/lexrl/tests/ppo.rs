//! PPO on tiny problems with known answers; determinism and exact resume.

use se_env::{Env, NativeVecEnv, VecEnv};
use se_lexrl::eval::evaluate;
use se_lexrl::{PpoConfig, Records, TrainConfig, Trainer};

fn vec_env(name: &str, n: usize) -> Box<dyn VecEnv> {
    let envs: Vec<Box<dyn Env>> = (0..n).map(|_| se_toys::make(name).unwrap()).collect();
    Box::new(NativeVecEnv::new(envs, false))
}

fn config(seed: u64, steps: u64) -> TrainConfig {
    TrainConfig {
        seed,
        total_steps: steps,
        ppo: PpoConfig {
            num_envs: 8,
            n_steps: 64,
            minibatch_size: 128,
            ..PpoConfig::default()
        },
        lppo: None,
    }
}

/// Progress records without the wall-clock ones (`time/…`), values as bits.
fn deterministic_part(updates: &[Records]) -> Vec<Vec<(String, u64)>> {
    updates
        .iter()
        .map(|r| {
            r.deterministic()
                .map(|(k, v)| (k.to_string(), v.to_bits()))
                .collect()
        })
        .collect()
}

#[test]
fn ppo_drives_target1d_close_to_its_optimum() {
    let mut t = Trainer::new(config(0, 60_000), vec_env("target1d", 8)).unwrap();
    while !t.is_done() {
        t.update().unwrap();
    }
    let mut env = vec_env("target1d", 10);
    let out = evaluate(t.policy(), env.as_mut(), 100, true, 99, 0).unwrap();
    let mean = out.episodes.iter().map(|e| e.returns[0]).sum::<f64>() / out.episodes.len() as f64;
    // Optimum −0.125, standing still −10 (se_toys::target1d).
    assert!(mean > -0.6, "mean return {mean}");
}

#[test]
fn same_seed_same_rows_different_seed_different_rows() {
    let run = |seed| {
        let mut t = Trainer::new(config(seed, 5 * 512), vec_env("target1d", 8)).unwrap();
        (0..5).map(|_| t.update().unwrap()).collect::<Vec<_>>()
    };
    let (a, b, c) = (run(3), run(3), run(4));
    assert_eq!(deterministic_part(&a), deterministic_part(&b));
    assert_ne!(deterministic_part(&a), deterministic_part(&c));
}

/// Trains 3 updates, checkpoints, and checks that 3 more updates after a resume equal 3 more
/// without one.
fn check_resume_is_exact(name: &str, cfg: TrainConfig) {
    let dir = std::env::temp_dir().join(format!("se-resume-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut t = Trainer::new(cfg.clone(), vec_env("pendulum", 8)).unwrap();
    for _ in 0..3 {
        t.update().unwrap();
    }
    let ckpt = t.save_checkpoint(&dir).unwrap();
    let straight: Vec<_> = (0..3).map(|_| t.update().unwrap()).collect();
    let (mut r, exact) = Trainer::resume(cfg, vec_env("pendulum", 8), &ckpt).unwrap();
    assert!(exact, "pendulum saves its state");
    let resumed: Vec<_> = (0..3).map(|_| r.update().unwrap()).collect();
    assert_eq!(deterministic_part(&straight), deterministic_part(&resumed));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn resume_from_a_checkpoint_continues_bit_for_bit() {
    check_resume_is_exact("plain", config(7, 6 * 512));
}

#[test]
fn resume_with_held_exploration_noise_continues_bit_for_bit() {
    let mut cfg = config(7, 6 * 512);
    // 64 steps per env per rollout: a held draw straddles the checkpoint.
    cfg.ppo.noise_repeat = 5;
    check_resume_is_exact("held", cfg);
}

#[test]
fn held_noise_is_deterministic_and_explores_differently() {
    let run = |repeat: usize| {
        let mut cfg = config(3, 2 * 512);
        cfg.ppo.noise_repeat = repeat;
        let mut t = Trainer::new(cfg, vec_env("pendulum", 8)).unwrap();
        deterministic_part(&[t.update().unwrap(), t.update().unwrap()])
    };
    assert_eq!(run(4), run(4));
    assert_ne!(run(1), run(4), "holding the noise explores differently");
}

#[test]
fn ppo_refuses_a_multi_objective_env_and_says_what_to_do() {
    let err = Trainer::new(config(0, 1000), vec_env("lex-corridor", 8))
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("--weights") && err.contains("lppo"), "{err}");
}

#[test]
fn corrupt_checkpoint_is_an_error_not_a_panic() {
    let dir = std::env::temp_dir().join(format!("se-corrupt-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let cfg = config(1, 512);
    let mut t = Trainer::new(cfg.clone(), vec_env("target1d", 8)).unwrap();
    t.update().unwrap();
    let ckpt = t.save_checkpoint(&dir).unwrap();
    let p = ckpt.join("policy.safetensors");
    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
    let err = Trainer::resume(cfg.clone(), vec_env("target1d", 8), &ckpt)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("policy.safetensors"), "{err}");
    std::fs::write(ckpt.join("trainer.json"), b"{ not json").unwrap();
    let err = Trainer::resume(cfg, vec_env("target1d", 8), &ckpt)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("trainer.json"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
