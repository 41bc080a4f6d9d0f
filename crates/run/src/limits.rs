//! The memory a run needs: an estimate from its config and its env's sizes, checked against
//! what the machine has before the learner is built or a run directory is made. (The bound on
//! each count of a config is one of the config's own checks, [`crate::config::check`].)

use anyhow::{bail, Result};
use se_env::EnvSpec;

use crate::config::RunConfig;

/// Bytes a run of `cfg` on an env with `spec` needs at most, roughly: the rollout buffer, the
/// networks with their gradients, Adam moments and packed copies, one minibatch's activations, and the envs'
/// own observation buffers (native envs' state is small beside these). An upper estimate
/// (factors of 2 are rounded up), for refusing runs that cannot fit, not for planning.
pub fn estimate_bytes(cfg: &RunConfig, spec: &EnvSpec) -> u64 {
    let p = &cfg.ppo;
    let obs = spec.obs_dim() as u64;
    let act = spec.action_dim() as u64;
    let m = spec.objectives.len().max(1) as u64;
    let mul = |a: u64, b: u64| a.saturating_mul(b);
    let layers = |input: u64, output: u64| -> (u64, u64) {
        // (parameters, widest activation per sample summed over layers)
        let mut sizes = vec![input];
        sizes.extend(p.hidden.iter().map(|&h| h as u64));
        sizes.push(output);
        let params = sizes
            .windows(2)
            .fold(0u64, |acc, w| acc.saturating_add(mul(w[0], w[1]) + w[1]));
        let acts = sizes.iter().fold(0u64, |acc, s| acc.saturating_add(*s));
        (params, acts)
    };
    let critics = if p.separate_critics { m } else { 1 };
    let critic_out = if p.separate_critics { 1 } else { m };
    let (actor_params, actor_acts) = layers(obs, act);
    let (critic_params, critic_acts) = layers(obs, critic_out);
    let params = actor_params.saturating_add(mul(critics, critic_params));
    // f32 parameters, gradients, Adam's two moments, a copy (checkpoints, restarts), the
    // weights packed twice for the kernels (Wᵀ and W, se-nn's `dense`) and the kernels'
    // weight-gradient scratch.
    let networks = mul(params, 4 * 8);
    // Forward values and backward gradients of one minibatch, f32.
    let per_sample_acts = actor_acts.saturating_add(mul(critics, critic_acts));
    let minibatch = mul(mul(p.minibatch_size as u64, per_sample_acts), 4 * 4);
    // Rollout: observation, action, log-prob, and per objective reward, value, advantage,
    // return (f32), plus flags; rounded up.
    let samples = mul(p.num_envs as u64, p.n_steps as u64);
    let per_sample = obs + 2 * act + 8 * m + 8;
    let rollout = mul(mul(samples, per_sample), 4 * 2);
    // Training, evaluation and selection envs' observation and reward buffers.
    let envs = (p.num_envs + cfg.eval.num_envs + cfg.selection.num_envs) as u64;
    let env_buffers = mul(envs, mul(obs + m + 4, 4 * 4).saturating_add(64 << 10));
    networks
        .saturating_add(minibatch)
        .saturating_add(rollout)
        .saturating_add(env_buffers)
}

/// Memory this process may use: `MemAvailable` from `/proc/meminfo` (Linux), else `None`.
pub fn available_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    parse_meminfo(&text)
}

fn parse_meminfo(text: &str) -> Option<u64> {
    let field = |name: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|rest| {
                rest.trim()
                    .trim_end_matches("kB")
                    .trim()
                    .parse::<u64>()
                    .ok()
            })
            .map(|kb| kb.saturating_mul(1024))
    };
    field("MemAvailable:").or_else(|| field("MemTotal:"))
}

/// Refuses a run whose estimate exceeds the memory available (when it is known).
pub fn check_memory(cfg: &RunConfig, spec: &EnvSpec, available: Option<u64>) -> Result<()> {
    let Some(available) = available else {
        return Ok(());
    };
    let need = estimate_bytes(cfg, spec);
    if need > available {
        bail!(
            "config: this run needs about {} of memory (ppo.num_envs = {}, ppo.n_steps = {}, \
             ppo.minibatch_size = {}, ppo.hidden = {:?}, {} observation values); the machine has \
             {} available",
            human(need),
            cfg.ppo.num_envs,
            cfg.ppo.n_steps,
            cfg.ppo.minibatch_size,
            cfg.ppo.hidden,
            spec.obs_dim(),
            human(available)
        );
    }
    Ok(())
}

fn human(bytes: u64) -> String {
    const GB: f64 = (1u64 << 30) as f64;
    const MB: f64 = (1u64 << 20) as f64;
    let b = bytes as f64;
    if b >= GB {
        format!("{:.1} GB", b / GB)
    } else {
        format!("{:.0} MB", (b / MB).ceil())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn meminfo_is_read_in_bytes() {
        let text = "MemTotal:       16000000 kB\nMemFree:  100 kB\nMemAvailable:    8000000 kB\n";
        assert_eq!(parse_meminfo(text), Some(8_000_000 * 1024));
        assert_eq!(parse_meminfo("MemTotal: 10 kB\n"), Some(10 * 1024));
        assert_eq!(parse_meminfo("nothing"), None);
    }

    #[test]
    fn a_huge_network_is_refused_for_memory() {
        let spec = EnvSpec {
            name: "test".into(),
            observation: se_env::Space::Box {
                low: vec![-1.0; 296],
                high: vec![1.0; 296],
            },
            action: se_env::Space::Box {
                low: vec![-1.0; 2],
                high: vec![1.0; 2],
            },
            objectives: vec!["safety".into(), "task".into()],
            metrics: Vec::new(),
            step_info: Vec::new(),
            max_episode_steps: None,
        };
        let mut cfg = RunConfig::default();
        assert!(
            estimate_bytes(&cfg, &spec) < 64 << 20,
            "the defaults need little"
        );
        cfg.ppo.hidden = vec![16_384, 16_384];
        let err = check_memory(&cfg, &spec, Some(4 << 30))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("needs about") && err.contains("4.0 GB available"),
            "{err}"
        );
        check_memory(&cfg, &spec, None).unwrap();
    }
}
