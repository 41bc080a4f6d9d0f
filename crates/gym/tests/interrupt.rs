//! The stop flag against real Python: once it is up, a worker hanging in `step()` is killed
//! after the grace period (not the much longer `timeout_s`), and workers that answer carry on.
//! A test binary of its own, because the flag is process-wide.
//!
//! The interpreter is `$SAFE_EMBED_PYTHON` (else `python3`). Without gymnasium and numpy the
//! test prints "skipped: <reason>" and passes.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use se_env::VecEnv;
use se_gym::{python_has, set_interrupt_flag, GymConfig, GymVecEnv, INTERRUPT_GRACE};

const PYTHON_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../python");

fn is_alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|stat| {
        let after = &stat[stat.rfind(')').map_or(0, |i| i + 1)..];
        after.split_whitespace().next() != Some("Z")
    })
}

#[test]
fn a_hanging_worker_is_given_up_on_soon_after_the_stop_flag_and_healthy_ones_carry_on() {
    let python = GymConfig::default().interpreter();
    for module in ["gymnasium", "numpy"] {
        if !python_has(&python, module) {
            println!("skipped: `{python}` cannot import {module} (set SAFE_EMBED_PYTHON)");
            return;
        }
    }
    let flag = Arc::new(AtomicBool::new(false));
    set_interrupt_flag(flag.clone());
    let base = GymConfig {
        python: Some(python.clone()),
        pythonpath: vec![PYTHON_DIR.to_string()],
        timeout_s: 60.0,
        ..GymConfig::default()
    };

    // A healthy env keeps stepping with the flag up: the current update can finish.
    let mut healthy = GymVecEnv::new("Pendulum-v1", 2, &base).unwrap();
    healthy.reset(0).unwrap();
    flag.store(true, Ordering::SeqCst);
    for _ in 0..20 {
        healthy.step(&[0.0, 0.0]).unwrap();
    }
    drop(healthy);
    flag.store(false, Ordering::SeqCst);

    // A worker that hangs at its second step: the flag goes up while it hangs.
    let mut cfg = base.clone();
    cfg.set_env_kwargs_json(r#"{"mode": "hang", "at": 2}"#)
        .unwrap();
    let mut env = GymVecEnv::new("safe_embed.testing.envs:Misbehaving-v0", 1, &cfg).unwrap();
    env.reset(0).unwrap();
    env.step(&[0.0]).unwrap();
    let pids = env.worker_pids();
    let raiser = {
        let flag = flag.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(300));
            flag.store(true, Ordering::SeqCst);
        })
    };
    let start = Instant::now();
    let err = env.step(&[0.0]).unwrap_err().to_string();
    let waited = start.elapsed();
    raiser.join().unwrap();
    assert!(err.contains("asked to stop"), "{err}");
    assert!(
        waited >= INTERRUPT_GRACE && waited < INTERRUPT_GRACE + Duration::from_secs(5),
        "gave up after {waited:?}, expected the grace period ({INTERRUPT_GRACE:?}) after the flag"
    );
    assert!(
        pids.iter().all(|&p| !is_alive(p)),
        "hanging worker still alive"
    );
    drop(env);
}
