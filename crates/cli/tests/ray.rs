//! `embed` and `approx` on a real Ray cluster (`--executor ray`): the experiment directory
//! ends up the same as a local run's — every file, apart from wall-clock figures and the run
//! locks' PIDs — with the experiment directory shared and with run directories shipped, and a
//! node killed during a task costs a retry, not the run.
//!
//! They need a cluster: `SAFE_EMBED_RAY_ADDRESS` (HOST:PORT) and `SAFE_EMBED_RAY_PYTHON` (a
//! Python with the cluster's `ray`), as `.ci/run` sets them after starting a two-node cluster
//! (`scripts/ray_local_cluster.sh`); without them each test prints "skipped: …" and passes.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use common::{bin, csv_without_time, stderr, temp_dir, TINY_SWEEP};

/// One test at a time on the cluster (its CPUs are few).
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// The cluster's address and Python, or None (the test says it is skipped).
fn cluster(test: &str) -> Option<(String, String)> {
    let get = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
    match (get("SAFE_EMBED_RAY_ADDRESS"), get("SAFE_EMBED_RAY_PYTHON")) {
        (Some(address), Some(python)) => Some((address, python)),
        _ => {
            println!("skipped: {test}: no Ray cluster (SAFE_EMBED_RAY_ADDRESS and SAFE_EMBED_RAY_PYTHON are set by .ci/run)");
            None
        }
    }
}

/// A tiny experiment over 3 seeds (`lppo_steps` for the LPPO stage).
fn tiny(lppo_steps: usize) -> String {
    format!(
        "name = \"tiny-ray\"\nsource = \"drive:turns\"\ngeneralisation = \"drive:turns-wide\"\n\
         seeds = [0, 1, 2]\n[eval]\nepisodes = 2\n[ae]\nprobes = 2\n\
         [lppo]\nsteps = {lppo_steps}\n[lppo.ppo]\nnum_envs = 4\nn_steps = 512\nminibatch_size = 512\n\
         [lppo.run]\ntensorboard = false\ncheckpoint_every = 1\n\
         [ppo]\nsteps = 2048\n[ppo.ppo]\nnum_envs = 4\nn_steps = 512\nminibatch_size = 512\n\
         [ppo.run]\ntensorboard = false\n"
    )
}

/// `safe-embed COMMAND --config tiny.toml --out OUT EXTRA…` in `root` (relative paths, so
/// the files that record a path record the same one on every executor).
fn experiment(root: &Path, command: &str, out: &str, extra: &[&str], python: &str) -> Output {
    bin()
        .current_dir(root)
        .args([command, "--quiet", "--config", "tiny.toml", "--out", out])
        .args(extra)
        .env("SAFE_EMBED_RAY_PYTHON", python)
        .output()
        .unwrap()
}

/// Every file of an experiment directory by its relative path, with what the clock decides
/// taken out: JSON keys naming wall times, rates or the creation time, `progress.csv`'s
/// `time/` columns; run locks (a PID) and what renders wall times (the Markdown and HTML
/// reports, the cost figure) are left out.
fn timeless_files(dir: &Path) -> BTreeMap<String, String> {
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(map) => {
                map.retain(|k, _| {
                    !(k.contains("wall") || k == "created_unix" || k == "steps_per_s")
                });
                map.values_mut().for_each(strip);
            }
            serde_json::Value::Array(items) => items.iter_mut().for_each(strip),
            _ => {}
        }
    }
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<String, String>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(root, &path, out);
                continue;
            }
            let rel = path.strip_prefix(root).unwrap().display().to_string();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            if name == "run.lock"
                || matches!(name.as_str(), "report.md" | "report.html")
                || name.starts_with("cost.")
            {
                continue;
            }
            let bytes = std::fs::read(&path).unwrap();
            let text = if name.ends_with(".json") {
                let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
                strip(&mut v);
                v.to_string()
            } else if name == "progress.csv" {
                csv_without_time(&path).join("\n")
            } else {
                format!("{:x?}", bytes)
            };
            out.insert(rel, text);
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

fn assert_same_experiment(local: &Path, other: &Path) {
    let (a, b) = (timeless_files(local), timeless_files(other));
    let names = |m: &BTreeMap<String, String>| m.keys().cloned().collect::<Vec<_>>();
    assert_eq!(names(&a), names(&b), "the same files");
    for (name, text) in &a {
        assert!(text == &b[name], "{name} differs from the local run's");
    }
    assert!(
        a.contains_key("report.json") && a.len() > 20,
        "{:?}",
        names(&a)
    );
}

#[test]
fn embed_and_approx_on_ray_match_a_local_run_with_and_without_a_shared_directory() {
    let Some((address, python)) = cluster("ray: embed and approx") else {
        return;
    };
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let root = temp_dir("ray-same");
    std::fs::write(root.join("tiny.toml"), tiny(2048)).unwrap();
    let ray = ["--executor", "ray", "--ray-address", address.as_str()];
    for command in ["embed", "approx"] {
        let local = experiment(&root, command, &format!("{command}-local"), &[], &python);
        assert!(local.status.success(), "{}", stderr(&local));
        for shared in ["yes", "no"] {
            let out = format!("{command}-ray-shared-{shared}");
            let extra: Vec<&str> = ray
                .iter()
                .copied()
                .chain(["--ray-shared-dir", shared])
                .collect();
            let run = experiment(&root, command, &out, &extra, &python);
            assert!(
                run.status.success(),
                "{command} shared {shared}: {}",
                stderr(&run)
            );
            assert_same_experiment(&root.join(format!("{command}-local")), &root.join(&out));
        }
    }
    // Re-running on the cluster reuses every stage, wherever it ran.
    let again = experiment(
        &root,
        "embed",
        "embed-ray-shared-no",
        &[&ray[..], &["--ray-shared-dir", "no", "--json"]].concat(),
        &python,
    );
    assert!(again.status.success(), "{}", stderr(&again));
    let report: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    let stages = report["cost"]["stages"].as_array().unwrap();
    assert!(stages.iter().all(|s| s["reused"] == true), "{stages:?}");
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn a_ray_address_without_the_ray_executor_or_a_wrong_one_is_a_clear_error() {
    let root = temp_dir("ray-flags");
    std::fs::write(root.join("tiny.toml"), tiny(2048)).unwrap();
    let stray = experiment(&root, "embed", "x", &["--ray-address", "h:1"], "python3");
    assert!(!stray.status.success());
    assert!(
        stderr(&stray).contains("--executor ray"),
        "{}",
        stderr(&stray)
    );
    let wrong = experiment(&root, "embed", "x", &["--executor", "slurm"], "python3");
    assert!(
        stderr(&wrong).contains("`local` or `ray`"),
        "{}",
        stderr(&wrong)
    );
    let no_ray = experiment(
        &root,
        "embed",
        "x",
        &["--executor", "ray"],
        "/nonexistent/python",
    );
    assert!(!no_ray.status.success());
    assert!(
        stderr(&no_ray).contains("SAFE_EMBED_RAY_PYTHON"),
        "{}",
        stderr(&no_ray)
    );
    std::fs::remove_dir_all(&root).ok();
}

/// PIDs whose command line contains `needle`, and their descendants.
fn processes_under(needle: &str) -> Vec<u32> {
    let mut parents: BTreeMap<u32, u32> = BTreeMap::new();
    let mut roots = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
        if String::from_utf8_lossy(&cmdline).contains(needle) {
            roots.push(pid);
        }
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
        if let Some(ppid) = stat
            .rsplit(')')
            .next()
            .and_then(|rest| rest.split_whitespace().nth(1))
            .and_then(|p| p.parse().ok())
        {
            parents.insert(pid, ppid);
        }
    }
    let mut all = roots.clone();
    let mut grew = true;
    while grew {
        grew = false;
        for (&pid, ppid) in &parents {
            if all.contains(ppid) && !all.contains(&pid) {
                all.push(pid);
                grew = true;
            }
        }
    }
    all
}

/// `safe-embed job` processes working in `dir`.
fn jobs_in(dir: &Path) -> Vec<u32> {
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| e.file_name().to_string_lossy().parse::<u32>().ok())
        .filter(|&pid| {
            is_job(pid)
                && std::fs::read_link(format!("/proc/{pid}/cwd")).is_ok_and(|c| c.starts_with(dir))
        })
        .collect()
}

fn is_job(pid: u32) -> bool {
    let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
    let args: Vec<&[u8]> = cmdline.split(|b| *b == 0).collect();
    args.len() >= 2 && args[0].ends_with(b"safe-embed") && args[1] == b"job"
}

#[test]
fn a_node_killed_during_a_task_costs_a_retry_and_the_embed_completes_as_locally() {
    let Some((address, python)) = cluster("ray: node killed") else {
        return;
    };
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let root = temp_dir("ray-kill");
    std::fs::write(root.join("tiny.toml"), tiny(8192)).unwrap();
    // A node of this test's own, so the cluster's two stay as they are.
    let ray_bin = Path::new(&python).with_file_name("ray");
    let node_dir = PathBuf::from(format!("/tmp/se-ray-kill-{}", std::process::id()));
    let start = Command::new(&ray_bin)
        .args([
            "start",
            "--address",
            address.as_str(),
            "--num-cpus",
            "1",
            "--node-ip-address",
            "127.0.0.4",
        ])
        .arg("--temp-dir")
        .arg(&node_dir)
        .arg("--disable-usage-stats")
        .output()
        .unwrap();
    assert!(start.status.success(), "{}", stderr(&start));
    let local = experiment(&root, "embed", "local", &[], &python);
    assert!(local.status.success(), "{}", stderr(&local));
    let embed = bin()
        .current_dir(&root)
        .args(["embed", "--quiet", "--config", "tiny.toml", "--out", "ray"])
        .args([
            "--executor",
            "ray",
            "--ray-address",
            address.as_str(),
            "--ray-shared-dir",
            "yes",
        ])
        .env("SAFE_EMBED_RAY_PYTHON", &python)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait for a job on the test's node, then kill the node: its raylet and all under it.
    let needle = node_dir.display().to_string();
    let began = Instant::now();
    let mut killed = false;
    while began.elapsed() < Duration::from_secs(300) {
        let ours = processes_under(&needle);
        if ours.iter().any(|&p| is_job(p)) {
            std::thread::sleep(Duration::from_secs(2));
            for pid in processes_under(&needle) {
                unsafe { libc::kill(pid as i32, libc::SIGKILL) };
            }
            killed = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let out = embed.wait_with_output().unwrap();
    for pid in processes_under(&needle) {
        unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    }
    assert!(killed, "no job ran on the test's node");
    assert!(out.status.success(), "{}", stderr(&out));
    assert_same_experiment(&root.join("local"), &root.join("ray"));
    // No job of this experiment is left on any node.
    let left: Vec<u32> = jobs_in(&root);
    assert!(left.is_empty(), "jobs left running: {left:?}");
    std::fs::remove_dir_all(&root).ok();
    std::fs::remove_dir_all(&node_dir).ok();
}

#[test]
fn a_sweep_on_ray_without_a_shared_directory_matches_a_local_one() {
    let Some((address, python)) = cluster("ray: sweep") else {
        return;
    };
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let root = temp_dir("ray-sweep");
    std::fs::write(root.join("grid.toml"), TINY_SWEEP).unwrap();
    let sweep = |out: &str, extra: &[&str]| {
        let o = bin()
            .current_dir(&root)
            .args(["sweep", "grid.toml", "--quiet", "--out", out])
            .args(extra)
            .env("SAFE_EMBED_RAY_PYTHON", &python)
            .output()
            .unwrap();
        assert!(o.status.success(), "{out}: {}", stderr(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    sweep("local", &[]);
    let ray = [
        "--executor",
        "ray",
        "--ray-address",
        address.as_str(),
        "--ray-shared-dir",
        "no",
    ];
    assert!(sweep("on-ray", &ray).contains("8 runs (0 reused)"));
    let (local, on_ray) = (
        timeless_files(&root.join("local")),
        timeless_files(&root.join("on-ray")),
    );
    assert_eq!(
        local.keys().collect::<Vec<_>>(),
        on_ray.keys().collect::<Vec<_>>()
    );
    assert!(local.contains_key("results.csv"), "{:?}", local.keys());
    for (name, text) in &local {
        assert!(
            text == &on_ray[name],
            "{name} differs from the local sweep's"
        );
    }
    // Run again on the cluster: every run is reused.
    assert!(sweep("on-ray", &ray).contains("8 runs (8 reused)"));
    std::fs::remove_dir_all(&root).ok();
}
