//! Run directories and atomic writes.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use crate::with_path;

/// `root/<algo>-<env>/seed-<s>-<timestamp>/`, created; `:` and `/` in env names become `-`.
/// A clash (two runs in the same second) gets a numeric suffix rather than sharing a directory.
pub fn new_run_dir(root: &Path, algo: &str, env: &str, seed: u64) -> std::io::Result<PathBuf> {
    let env = env.replace([':', '/', '\\'], "-");
    let stamp = timestamp();
    let base = root.join(format!("{algo}-{env}"));
    for k in 0.. {
        let name = if k == 0 {
            format!("seed-{seed}-{stamp}")
        } else {
            format!("seed-{seed}-{stamp}-{k}")
        };
        let dir = base.join(name);
        if !dir.exists() {
            std::fs::create_dir_all(&dir).map_err(|e| with_path(&dir, e))?;
            return Ok(dir);
        }
    }
    unreachable!()
}

/// A unix time as UTC `(year, month, day, hour, minute, second)`, without a date library
/// (proleptic Gregorian calendar; Howard Hinnant's civil-from-days).
pub fn civil_from_unix(secs: i64) -> (i64, i64, i64, i64, i64, i64) {
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d, rem / 3600, rem / 60 % 60, rem % 60)
}

/// UTC `YYYYmmdd-HHMMSS` of now.
fn timestamp() -> String {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    let (y, m, d, hh, mm, ss) = civil_from_unix(secs);
    format!("{y:04}{m:02}{d:02}-{hh:02}{mm:02}{ss:02}")
}

/// Moves `path` aside to the first free `<name>.stale-<k>` beside it (k = 1, 2, …) and returns
/// the new path: superseded work is kept, never deleted.
pub fn move_aside(path: &Path) -> std::io::Result<PathBuf> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let aside = (1..)
        .map(|k| path.with_file_name(format!("{name}.stale-{k}")))
        .find(|p| !p.exists())
        .expect("a free name");
    std::fs::rename(path, &aside).map_err(|e| {
        std::io::Error::new(
            e.kind(),
            format!("cannot move {} to {}: {e}", path.display(), aside.display()),
        )
    })?;
    Ok(aside)
}

/// Writes `text` to `path` through a temporary file and a rename. The temporary file is
/// `.<name>.tmp-<pid>-<n>` beside `path` (`n` counts writes in this process), so two
/// processes or threads writing the same file never share one; it is removed if the write
/// fails.
pub fn write_text_atomic(path: &Path, text: &str) -> std::io::Result<()> {
    let tmp = temporary_path(path);
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(text.as_bytes())?;
        f.sync_all()
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(with_path(path, e));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        with_path(path, e)
    })
}

/// The temporary file [`write_text_atomic`] writes `path` through.
fn temporary_path(path: &Path) -> PathBuf {
    static WRITES: AtomicU64 = AtomicU64::new(0);
    let n = WRITES.fetch_add(1, Ordering::Relaxed);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}-{n}", std::process::id()))
}

/// Pretty JSON, written atomically.
pub fn write_json_atomic(path: &Path, value: &impl serde::Serialize) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| with_path(path, std::io::Error::other(e)))?;
    write_text_atomic(path, &(text + "\n"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_writes_use_a_temporary_file_of_their_own_and_name_the_path_on_error() {
        let dir = std::env::temp_dir().join(format!("se-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("progress.csv");
        let (a, b) = (temporary_path(&path), temporary_path(&path));
        assert_ne!(a, b, "every write has its own temporary file");
        assert!(a
            .file_name()
            .unwrap()
            .to_string_lossy()
            .contains(&format!(".progress.csv.tmp-{}-", std::process::id())));
        // Threads writing one file at once all succeed and leave one whole version.
        std::thread::scope(|s| {
            for k in 0..8 {
                let path = &path;
                s.spawn(move || write_text_atomic(path, &format!("{k}\n").repeat(1000)).unwrap());
            }
        });
        let text = std::fs::read_to_string(&path).unwrap();
        let first = text.lines().next().unwrap();
        assert!(text.lines().all(|l| l == first) && text.lines().count() == 1000);
        assert_eq!(
            std::fs::read_dir(&dir).unwrap().count(),
            1,
            "no temporary file left"
        );
        let missing = dir.join("gone").join("summary.json");
        let err = write_text_atomic(&missing, "{}").unwrap_err();
        assert_eq!(err.kind(), std::io::ErrorKind::NotFound);
        assert!(
            err.to_string().contains(&missing.display().to_string()),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn timestamp_has_the_expected_shape() {
        let t = super::timestamp();
        assert_eq!(t.len(), 15);
        assert_eq!(&t[8..9], "-");
        assert!(t.starts_with("20"));
    }
}
