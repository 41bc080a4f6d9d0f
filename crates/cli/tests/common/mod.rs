//! What the binary's integration tests share: the binary itself, a scratch directory per
//! test, and finding the run directory a `train --out ROOT` made.

// Each test file uses part of this.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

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
