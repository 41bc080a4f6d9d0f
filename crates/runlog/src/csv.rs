//! `progress.csv`: a header of column names, then one row per update.

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use crate::with_path;

/// An append-only CSV of numbers. Non-finite values are written as empty cells.
pub struct ProgressCsv {
    file: File,
    path: PathBuf,
    width: usize,
}

impl ProgressCsv {
    /// Creates the file with a header, or — with `append` — continues an existing file whose
    /// header must match (an empty file gets the header).
    pub fn open(path: &Path, columns: &[String], append: bool) -> std::io::Result<Self> {
        let header = columns.join(",");
        let at = |e| with_path(path, e);
        if append && path.exists() {
            let mut first = String::new();
            BufReader::new(File::open(path).map_err(at)?)
                .read_line(&mut first)
                .map_err(at)?;
            if !first.is_empty() && first.trim_end() != header {
                return Err(std::io::Error::other(format!(
                    "{}: its columns differ from this run's; refusing to append",
                    path.display()
                )));
            }
            let mut file = OpenOptions::new().append(true).open(path).map_err(at)?;
            if first.is_empty() {
                writeln!(file, "{header}").map_err(at)?;
            }
            return Ok(ProgressCsv {
                file,
                path: path.to_path_buf(),
                width: columns.len(),
            });
        }
        let mut file = File::create(path).map_err(at)?;
        writeln!(file, "{header}").map_err(at)?;
        Ok(ProgressCsv {
            file,
            path: path.to_path_buf(),
            width: columns.len(),
        })
    }

    pub fn write(&mut self, row: &[f64]) -> std::io::Result<()> {
        assert_eq!(
            row.len(),
            self.width,
            "progress row width differs from the header"
        );
        let cells: Vec<String> = row.iter().map(|v| format_cell(*v)).collect();
        // One write per row, so a crash leaves at worst one partial last row (which
        // `truncate_rows` removes on resume).
        let line = cells.join(",") + "\n";
        self.file
            .write_all(line.as_bytes())
            .and_then(|()| self.file.flush())
            .map_err(|e| with_path(&self.path, e))
    }
}

/// Integers without a fraction, other numbers with enough digits to round-trip.
fn format_cell(v: f64) -> String {
    if !v.is_finite() {
        String::new()
    } else if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{}", v as i64)
    } else {
        format!("{v}")
    }
}

/// Cuts `progress.csv` back to its header and its first whole rows, at most `keep_updates`
/// of them, and returns how many rows it kept (used by `--resume`, which continues from a
/// checkpoint that may be older than the last rows written).
///
/// A whole row ends with a newline and has as many cells as the header; the first row that is
/// not whole (a write cut short by a crash or a full disk) ends the rows kept, since nothing
/// after it can be trusted. When even the header is not whole the file is emptied, and
/// [`ProgressCsv::open`] writes the header again.
pub fn truncate_rows(path: &Path, keep_updates: usize) -> std::io::Result<usize> {
    let text = std::fs::read_to_string(path).map_err(|e| with_path(path, e))?;
    let mut lines = text.split_inclusive('\n');
    let header = match lines.next() {
        Some(h) if h.ends_with('\n') => h,
        _ => {
            crate::write_text_atomic(path, "")?;
            return Ok(0);
        }
    };
    let width = header.split(',').count();
    let mut kept = String::from(header);
    let mut rows = 0;
    for line in lines.take(keep_updates) {
        if !line.ends_with('\n') || line.trim_end().split(',').count() != width {
            break;
        }
        kept.push_str(line);
        rows += 1;
    }
    if kept.len() != text.len() {
        crate::write_text_atomic(path, &kept)?;
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("se-csv-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn writes_header_and_rows_and_refuses_mismatched_append() {
        let dir = temp("rows");
        let path = dir.join("progress.csv");
        let cols = vec!["update".to_string(), "loss".to_string()];
        let mut csv = ProgressCsv::open(&path, &cols, false).unwrap();
        csv.write(&[1.0, 0.25]).unwrap();
        csv.write(&[2.0, f64::NAN]).unwrap();
        drop(csv);
        let mut csv = ProgressCsv::open(&path, &cols, true).unwrap();
        csv.write(&[3.0, -1.5]).unwrap();
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "update,loss\n1,0.25\n2,\n3,-1.5\n"
        );
        assert_eq!(truncate_rows(&path, 1).unwrap(), 1);
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "update,loss\n1,0.25\n"
        );
        let other = vec!["update".to_string()];
        let err = ProgressCsv::open(&path, &other, true).err().unwrap();
        assert!(err.to_string().contains("progress.csv"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn truncation_keeps_only_whole_rows() {
        let dir = temp("whole");
        let path = dir.join("progress.csv");
        // A last row cut short mid-number, with no newline.
        std::fs::write(&path, "update,loss\n1,0.5\n2,0.25\n3,0.1").unwrap();
        assert_eq!(truncate_rows(&path, 10).unwrap(), 2);
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "update,loss\n1,0.5\n2,0.25\n"
        );
        // A short row (missing cells) ends the rows kept, even with a newline.
        std::fs::write(&path, "update,loss\n1,0.5\n2\n3,0.1\n").unwrap();
        assert_eq!(truncate_rows(&path, 10).unwrap(), 1);
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "update,loss\n1,0.5\n"
        );
        // A header cut short: the file is emptied and gets its header on the next open.
        std::fs::write(&path, "upd").unwrap();
        assert_eq!(truncate_rows(&path, 10).unwrap(), 0);
        let cols = vec!["update".to_string(), "loss".to_string()];
        let mut csv = ProgressCsv::open(&path, &cols, true).unwrap();
        csv.write(&[1.0, 2.0]).unwrap();
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "update,loss\n1,2\n"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn errors_name_the_file() {
        let dir = temp("missing");
        let path = dir.join("no-such-dir").join("progress.csv");
        let err = ProgressCsv::open(&path, &["a".to_string()], false)
            .err()
            .unwrap();
        assert_eq!(err.kind(), std::io::ErrorKind::NotFound);
        assert!(
            err.to_string().contains(&path.display().to_string()),
            "{err}"
        );
        let err = truncate_rows(&path, 1).unwrap_err().to_string();
        assert!(err.contains(&path.display().to_string()), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
