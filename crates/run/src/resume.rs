//! Which checkpoint a resumed run continues from.
//!
//! A run keeps its newest checkpoint and the one before it (`checkpoints/update-<n>/`). A
//! resume tries them newest first ([`candidates`]); when one cannot be loaded — a file cut
//! short, a corrupt JSON, a missing tensor — the caller warns and tries the next older one.
//! `--resume-from update-<n>` asks for one checkpoint and never falls back. Once a checkpoint
//! is loaded, every newer one is moved into `checkpoints/set-aside/` (kept for inspection,
//! never deleted, and out of the way of the run's own checkpoint rotation) and
//! `checkpoints/latest` is pointed at the loaded one ([`set_aside_newer`]).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use se_runlog::write_text_atomic;

/// The update number of a checkpoint directory name `update-<n>` (any zero padding).
fn update_of(name: &str) -> Option<u64> {
    let digits = name.strip_prefix("update-")?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    digits.parse().ok()
}

/// The run's checkpoints, newest first, as `(update, directory)`.
fn checkpoints(run_dir: &Path) -> Result<Vec<(u64, PathBuf)>> {
    let root = run_dir.join("checkpoints");
    let mut found = Vec::new();
    let entries = match std::fs::read_dir(&root) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(found),
        Err(e) => return Err(e).with_context(|| format!("cannot list {}", root.display())),
    };
    for entry in entries {
        let entry = entry.with_context(|| format!("cannot list {}", root.display()))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if let Some(update) = update_of(&name) {
            if entry.path().is_dir() {
                found.push((update, entry.path()));
            }
        }
    }
    found.sort_by_key(|(update, _)| std::cmp::Reverse(*update));
    Ok(found)
}

/// The checkpoints a resume of `run_dir` may load, in the order to try them: all of them,
/// newest first, or — with `from` (`update-<n>`) — exactly that one.
pub fn candidates(run_dir: &Path, from: Option<&str>) -> Result<Vec<PathBuf>> {
    let all = checkpoints(run_dir)?;
    let names = || {
        let names: Vec<String> = all
            .iter()
            .filter_map(|(_, p)| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .collect();
        if names.is_empty() {
            "there are none".to_string()
        } else {
            format!("there are: {}", names.join(", "))
        }
    };
    match from {
        None if all.is_empty() => bail!("{}: no checkpoint to resume from", run_dir.display()),
        None => Ok(all.into_iter().map(|(_, p)| p).collect()),
        Some(name) => {
            let Some(update) = update_of(name.trim()) else {
                bail!("--resume-from {name}: expected a checkpoint name like update-50");
            };
            match all.iter().find(|(u, _)| *u == update) {
                Some((_, dir)) => Ok(vec![dir.clone()]),
                None => bail!(
                    "--resume-from {name}: {} has no such checkpoint ({})",
                    run_dir.join("checkpoints").display(),
                    names()
                ),
            }
        }
    }
}

/// After `loaded` (a checkpoint of `run_dir`) was loaded: moves every newer checkpoint into
/// `checkpoints/set-aside/` and points `checkpoints/latest` at `loaded`. Returns where the
/// newer ones went.
pub fn set_aside_newer(run_dir: &Path, loaded: &Path) -> Result<Vec<PathBuf>> {
    let root = run_dir.join("checkpoints");
    let name = loaded
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let Some(loaded_update) = update_of(&name) else {
        bail!("{} is not a checkpoint directory", loaded.display());
    };
    let mut moved = Vec::new();
    for (update, dir) in checkpoints(run_dir)? {
        if update <= loaded_update {
            continue;
        }
        let aside_root = root.join("set-aside");
        std::fs::create_dir_all(&aside_root)
            .with_context(|| format!("cannot create {}", aside_root.display()))?;
        let base = dir.file_name().unwrap_or_default().to_string_lossy();
        let target = (0..)
            .map(|k| match k {
                0 => aside_root.join(&*base),
                k => aside_root.join(format!("{base}-{k}")),
            })
            .find(|p| !p.exists())
            .expect("a free name");
        std::fs::rename(&dir, &target)
            .with_context(|| format!("cannot move {} to {}", dir.display(), target.display()))?;
        moved.push(target);
    }
    write_text_atomic(&root.join("latest"), &name)?;
    Ok(moved)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run_dir(name: &str, updates: &[&str]) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("se-resume-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        for u in updates {
            std::fs::create_dir_all(dir.join("checkpoints").join(u)).unwrap();
        }
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn candidates_are_newest_first_and_skip_temporaries() {
        let dir = run_dir(
            "order",
            &[
                "update-000050",
                "update-000060",
                "update-000070.tmp",
                "set-aside",
            ],
        );
        let names: Vec<String> = candidates(&dir, None)
            .unwrap()
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["update-000060", "update-000050"]);
        let one = candidates(&dir, Some("update-50")).unwrap();
        assert!(one[0].ends_with("update-000050"));
        let err = candidates(&dir, Some("update-70")).unwrap_err().to_string();
        assert!(
            err.contains("no such checkpoint") && err.contains("update-000060"),
            "{err}"
        );
        let err = candidates(&dir, Some("latest")).unwrap_err().to_string();
        assert!(err.contains("like update-50"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
        let empty = run_dir("empty", &[]);
        let err = candidates(&empty, None).unwrap_err().to_string();
        assert!(err.contains("no checkpoint to resume from"), "{err}");
        std::fs::remove_dir_all(&empty).unwrap();
    }

    #[test]
    fn newer_checkpoints_are_set_aside_and_latest_points_at_the_loaded_one() {
        let dir = run_dir("aside", &["update-000050", "update-000060"]);
        let loaded = dir.join("checkpoints/update-000050");
        let moved = set_aside_newer(&dir, &loaded).unwrap();
        assert_eq!(moved, [dir.join("checkpoints/set-aside/update-000060")]);
        assert!(moved[0].is_dir() && loaded.is_dir());
        assert_eq!(
            std::fs::read_to_string(dir.join("checkpoints/latest")).unwrap(),
            "update-000050"
        );
        // A second time, a name already set aside gets a suffix.
        std::fs::create_dir_all(dir.join("checkpoints/update-000060")).unwrap();
        let moved = set_aside_newer(&dir, &loaded).unwrap();
        assert_eq!(moved, [dir.join("checkpoints/set-aside/update-000060-1")]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
