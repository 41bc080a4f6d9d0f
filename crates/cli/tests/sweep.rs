//! `safe-embed sweep FILE`: a tiny grid runs, a second invocation reuses every run, and a bad
//! sweep file fails before anything trains with an error naming the file and the key.

mod common;

use common::{bin, stderr, temp_dir, TINY_SWEEP};

#[test]
fn a_sweep_runs_once_and_is_reused_after() {
    let dir = temp_dir("sweep");
    let file = dir.join("tiny.toml");
    std::fs::write(&file, TINY_SWEEP).unwrap();
    let out = dir.join("out");
    let run = || {
        let o = bin()
            .args(["sweep", file.to_str().unwrap(), "--quiet", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    assert!(run().contains("4 grid points × 2 seeds: 8 runs (0 reused)"));
    assert!(run().contains("8 runs (8 reused)"));
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("| `lex-corridor` | 0.2 |"), "{md}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_bad_key_fails_before_training_and_names_the_file_and_the_key() {
    let dir = temp_dir("sweep-bad");
    let file = dir.join("bad.toml");
    std::fs::write(&file, TINY_SWEEP.replace("\"lppo.eta\"", "\"lppo.etta\"")).unwrap();
    let out = dir.join("out");
    let o = bin()
        .args(["sweep", file.to_str().unwrap(), "--quiet", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(err.contains("bad.toml") && err.contains("etta"), "{err}");
    assert!(!out.exists(), "nothing was made");
    std::fs::remove_dir_all(&dir).ok();
}
