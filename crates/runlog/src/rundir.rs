//! Run directories and atomic writes.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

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
            std::fs::create_dir_all(&dir)?;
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

/// Writes `text` to `path` through a temporary file and a rename.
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
    std::fs::rename(path, &aside)?;
    Ok(aside)
}

pub fn write_text_atomic(path: &Path, text: &str) -> std::io::Result<()> {
    let tmp = path.with_extension(format!(
        "{}.tmp",
        path.extension().and_then(|e| e.to_str()).unwrap_or("")
    ));
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(text.as_bytes())?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)
}

/// Pretty JSON, written atomically.
pub fn write_json_atomic(path: &Path, value: &impl serde::Serialize) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(std::io::Error::other)?;
    write_text_atomic(path, &(text + "\n"))
}

#[cfg(test)]
mod tests {
    #[test]
    fn timestamp_has_the_expected_shape() {
        let t = super::timestamp();
        assert_eq!(t.len(), 15);
        assert_eq!(&t[8..9], "-");
        assert!(t.starts_with("20"));
    }
}
