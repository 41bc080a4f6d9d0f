//! `progress.csv`: a header of column names, then one row per update.

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::Path;

/// An append-only CSV of numbers. Non-finite values are written as empty cells.
pub struct ProgressCsv {
    file: File,
    width: usize,
}

impl ProgressCsv {
    /// Creates the file with a header, or — with `append` — continues an existing file whose
    /// header must match.
    pub fn open(path: &Path, columns: &[String], append: bool) -> std::io::Result<Self> {
        let header = columns.join(",");
        if append && path.exists() {
            let mut first = String::new();
            BufReader::new(File::open(path)?).read_line(&mut first)?;
            if first.trim_end() != header {
                return Err(std::io::Error::other(format!(
                    "{}: its columns differ from this run's; refusing to append",
                    path.display()
                )));
            }
            let file = OpenOptions::new().append(true).open(path)?;
            return Ok(ProgressCsv {
                file,
                width: columns.len(),
            });
        }
        let mut file = File::create(path)?;
        writeln!(file, "{header}")?;
        Ok(ProgressCsv {
            file,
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
        writeln!(self.file, "{}", cells.join(","))?;
        self.file.flush()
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

/// Drops trailing rows after update `keep_updates` (used by `--resume`, which continues
/// from a checkpoint that may be older than the last rows written).
pub fn truncate_rows(path: &Path, keep_updates: usize) -> std::io::Result<()> {
    let text = std::fs::read_to_string(path)?;
    let kept: Vec<&str> = text.lines().take(keep_updates + 1).collect();
    crate::write_text_atomic(path, &(kept.join("\n") + "\n"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_header_and_rows_and_refuses_mismatched_append() {
        let dir = std::env::temp_dir().join(format!("se-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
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
        truncate_rows(&path, 1).unwrap();
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "update,loss\n1,0.25\n"
        );
        let other = vec!["update".to_string()];
        assert!(ProgressCsv::open(&path, &other, true).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
