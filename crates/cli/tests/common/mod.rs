//! What the binary's integration tests share: the binary itself, a scratch directory per
//! test, finding the run directory a `train --out ROOT` made, its `progress.csv` without
//! the wall-clock columns, and the Python interpreter for the bridge tests.

// Each test file uses part of this.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

/// A sweep file of `train` runs: 2 envs × 2 values of `lppo.eta` × 2 seeds, each a few
/// hundred steps (tests/sweep.rs, tests/ray.rs).
pub const TINY_SWEEP: &str = r#"
command = "train"
envs = ["lex-grid", "lex-corridor"]
seeds = [0, 1]
figures = ["eval.return.safety", "eval.length"]

[base]
algo = "lppo"
steps = 512
ppo.num_envs = 4
ppo.n_steps = 64
ppo.minibatch_size = 128
eval.episodes = 4
run.tensorboard = false

[grid]
"lppo.eta" = [0.1, 0.2]
"#;

/// The interpreter for the tests of Python envs (`SAFE_EMBED_PYTHON`, else `python3`), if it
/// has gymnasium and numpy; None (the test skips itself, saying why) otherwise.
pub fn python_with_gym() -> Option<String> {
    let python = std::env::var("SAFE_EMBED_PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = Command::new(&python)
        .args(["-c", "import gymnasium, numpy"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if ok {
        Some(python)
    } else {
        println!("skipped: `{python}` cannot import gymnasium and numpy (set SAFE_EMBED_PYTHON)");
        None
    }
}

/// The `safe-embed` binary under test.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_safe-embed"))
}

/// An empty scratch directory for the test `name` (per process, so test binaries don't meet).
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("se-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A command's standard error as text.
pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The one run directory under `root` (`root/<algo>-<env>/seed-…`), once it exists.
pub fn run_dir_of(root: &Path) -> Option<PathBuf> {
    let algo_env = std::fs::read_dir(root).ok()?.next()?.ok()?.path();
    Some(std::fs::read_dir(algo_env).ok()?.next()?.ok()?.path())
}

/// `progress.csv` without its wall-clock columns (named `time/…`); every row must be whole.
pub fn csv_without_time(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let keep: Vec<usize> = (0..header.len())
        .filter(|&i| !header[i].starts_with("time/"))
        .collect();
    text.lines()
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            assert_eq!(
                cells.len(),
                header.len(),
                "short row `{l}` in {}",
                path.display()
            );
            keep.iter().map(|&i| cells[i]).collect::<Vec<_>>().join(",")
        })
        .collect()
}
