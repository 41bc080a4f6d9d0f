//! Reliability of the `safe-embed` binary under signals, concurrency and damaged run
//! directories: SIGTERM is a clean stop; no Python worker outlives the trainer, however it
//! ends (checked by PID in `/proc`); a run directory is used by one process at a time; a
//! resume survives a corrupt newest checkpoint and a cut-short `progress.csv`.
//!
//! The worker tests need `$SAFE_EMBED_PYTHON` with gymnasium and numpy; without it they print
//! "skipped: <reason>" and pass. Every run is tiny (seconds).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{bin, csv_without_time, python_with_gym, run_dir_of, stderr, temp_dir};

const PYTHON_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../python");

/// Sends `signal` (a `kill` name: TERM, INT, KILL) to `pid`.
fn send(signal: &str, pid: u32) {
    let status = Command::new("kill")
        .args([&format!("-{signal}"), &pid.to_string()])
        .status()
        .unwrap();
    assert!(status.success(), "kill -{signal} {pid} failed");
}

/// `(state, parent pid)` of a process from `/proc/<pid>/stat`, or `None` when it is gone.
fn proc_stat(pid: u32) -> Option<(char, u32)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // "pid (comm) state ppid …": the command may contain spaces, so parse after the last ')'.
    let mut fields = stat[stat.rfind(')')? + 1..].split_whitespace();
    let state = fields.next()?.chars().next()?;
    let ppid = fields.next()?.parse().ok()?;
    Some((state, ppid))
}

/// Whether `pid` is a running process (a zombie has ended; it only waits to be reaped).
fn is_running(pid: u32) -> bool {
    proc_stat(pid).is_some_and(|(state, _)| state != 'Z')
}

/// Waits up to `limit` for `pid` to stop running; panics naming `what` otherwise.
fn assert_gone_within(pid: u32, limit: Duration, what: &str) {
    let start = Instant::now();
    while is_running(pid) {
        assert!(
            start.elapsed() < limit,
            "{what} (pid {pid}) is still running {limit:?} later: {:?}",
            proc_stat(pid)
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Polls `f` every 20 ms until it returns `Some`, for at most `limit`.
fn wait_for<T>(limit: Duration, what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let start = Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(start.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits for a child to exit, at most `limit`; returns its output and how long it took.
fn wait_exit(child: Child, limit: Duration) -> (Output, Duration) {
    let start = Instant::now();
    let pid = child.id();
    let waiter = std::thread::spawn(move || child.wait_with_output().unwrap());
    while !waiter.is_finished() {
        if start.elapsed() > limit {
            send("KILL", pid);
            panic!("safe-embed (pid {pid}) did not exit within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    (waiter.join().unwrap(), start.elapsed())
}

/// A tiny native run: target1d, 2 048 env steps per update, a checkpoint every 4 updates.
fn native_args(out: &Path, updates: u64) -> Vec<String> {
    [
        "train",
        "--env",
        "target1d",
        "--seed",
        "3",
        "--quiet",
        "--set",
        "run.tensorboard=false",
        "--set",
        "run.checkpoint_every=4",
        "--steps",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([
        (updates * 2048).to_string(),
        "--out".into(),
        out.to_string_lossy().into_owned(),
    ])
    .collect()
}

/// Runs a tiny native run to the end; returns its run directory.
fn finished_native_run(name: &str, updates: u64) -> PathBuf {
    let root = temp_dir(name);
    let out = bin().args(native_args(&root, updates)).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    run_dir_of(&root).unwrap()
}

fn resume(run_dir: &Path, extra: &[&str]) -> Output {
    bin()
        .args(["train", "--quiet", "--resume", run_dir.to_str().unwrap()])
        .args(extra)
        .output()
        .unwrap()
}

/// Starts a long native run and waits until it has written `rows` progress rows.
fn start_native_run(root: &Path, rows: usize) -> (Child, PathBuf) {
    let child = bin()
        .args(native_args(root, 100_000))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let run_dir = wait_for(Duration::from_secs(60), "progress rows", || {
        let dir = run_dir_of(root)?;
        let text = std::fs::read_to_string(dir.join("progress.csv")).ok()?;
        (text.lines().count() > rows).then_some(dir)
    });
    (child, run_dir)
}

#[test]
fn sigterm_checkpoints_exits_143_and_the_resume_matches_an_uninterrupted_run() {
    let updates = 12;
    let reference_dir = finished_native_run("term-ref", updates);
    let reference = csv_without_time(&reference_dir.join("progress.csv"));

    let root = temp_dir("term");
    let child = bin()
        .args(native_args(&root, updates))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let run_dir = wait_for(Duration::from_secs(60), "two progress rows", || {
        let dir = run_dir_of(&root)?;
        let text = std::fs::read_to_string(dir.join("progress.csv")).ok()?;
        (text.lines().count() > 2).then_some(dir)
    });
    send("TERM", child.id());
    let (out, _) = wait_exit(child, Duration::from_secs(60));
    assert_eq!(out.status.code(), Some(143), "{}", stderr(&out));
    assert!(stderr(&out).contains("SIGTERM"), "{}", stderr(&out));
    let rows = csv_without_time(&run_dir.join("progress.csv")).len() - 1;
    let latest = std::fs::read_to_string(run_dir.join("checkpoints/latest")).unwrap();
    assert_eq!(
        latest,
        format!("update-{rows:06}"),
        "the checkpoint is of the last update logged"
    );
    if rows as u64 == updates {
        println!("note: the run finished before SIGTERM arrived; resume has nothing to do");
    }
    let resumed = resume(&run_dir, &[]);
    assert!(resumed.status.success(), "{}", stderr(&resumed));
    assert_eq!(csv_without_time(&run_dir.join("progress.csv")), reference);
    std::fs::remove_dir_all(reference_dir.parent().unwrap().parent().unwrap()).unwrap();
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_second_process_in_a_run_directory_is_refused_naming_it_and_the_holder() {
    let root = temp_dir("lock");
    // An interrupted run, resumed by one process while a second resume is attempted.
    let (first, run_dir) = start_native_run(&root, 1);
    send("INT", first.id());
    let (out, _) = wait_exit(first, Duration::from_secs(60));
    assert_eq!(out.status.code(), Some(130), "{}", stderr(&out));
    let holder = bin()
        .args(["train", "--quiet", "--resume", run_dir.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The holder writes its PID into the lock file once it holds the lock.
    let lock = run_dir.join("run.lock");
    wait_for(
        Duration::from_secs(30),
        "the resume to take the lock",
        || {
            let text = std::fs::read_to_string(&lock).ok()?;
            (text.trim() == holder.id().to_string()).then_some(())
        },
    );
    let progress_before = std::fs::read_to_string(run_dir.join("progress.csv")).unwrap();
    let second = resume(&run_dir, &[]);
    let err = stderr(&second);
    assert_eq!(second.status.code(), Some(2), "{err}");
    assert_eq!(
        err.trim().lines().count(),
        1,
        "one-line error expected: {err}"
    );
    assert!(err.contains(&run_dir.display().to_string()), "{err}");
    assert!(err.contains(&format!("process {}", holder.id())), "{err}");
    assert!(err.contains("in use"), "{err}");
    // The refused process touched nothing: the holder's rows only grow.
    let progress_after = std::fs::read_to_string(run_dir.join("progress.csv")).unwrap();
    assert!(progress_after.starts_with(progress_before.trim_end()));
    send("INT", holder.id());
    let (out, _) = wait_exit(holder, Duration::from_secs(60));
    assert_eq!(out.status.code(), Some(130), "{}", stderr(&out));
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_corrupt_newest_checkpoint_falls_back_to_the_previous_one_with_a_warning() {
    // 10 updates, checkpoints every 4: update-8 and the final update-10 are kept.
    let run_dir = finished_native_run("corrupt", 10);
    let reference = csv_without_time(&run_dir.join("progress.csv"));
    let newest = run_dir.join("checkpoints/update-000010");
    assert!(newest.is_dir() && run_dir.join("checkpoints/update-000008").is_dir());
    std::fs::write(newest.join("trainer.json"), "{\"format\": 1, \"upd").unwrap();

    let out = resume(&run_dir, &[]);
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("warning: checkpoint update-000010 cannot be loaded")
            && err.contains("resuming from update-000008"),
        "{err}"
    );
    // Updates 9 and 10 were trained again, exactly as the first time.
    assert_eq!(csv_without_time(&run_dir.join("progress.csv")), reference);
    // The corrupt checkpoint is kept aside, not deleted.
    assert!(run_dir
        .join("checkpoints/set-aside/update-000010/trainer.json")
        .exists());
    std::fs::remove_dir_all(run_dir.parent().unwrap().parent().unwrap()).unwrap();
}

#[test]
fn resume_from_a_named_checkpoint_cuts_progress_back_to_whole_rows() {
    let run_dir = finished_native_run("from", 10);
    let csv = run_dir.join("progress.csv");
    let reference = csv_without_time(&csv);
    // A row cut short by a crash after the last whole one.
    let mut text = std::fs::read_to_string(&csv).unwrap();
    text.push_str("11,0.");
    std::fs::write(&csv, &text).unwrap();

    let out = resume(&run_dir, &["--resume-from", "update-8"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(
        csv_without_time(&csv),
        reference,
        "rows 9, 10 again, no short row"
    );

    // A row cut short inside the rows the checkpoint covers: the rows after it are dropped,
    // with a warning, and every row left is whole.
    let lines: Vec<&str> = reference.iter().map(String::as_str).collect();
    let full = std::fs::read_to_string(&csv).unwrap();
    let cut = full.match_indices('\n').nth(4).unwrap().0 + 3; // inside update 5's row
    std::fs::write(&csv, &full[..cut]).unwrap();
    let out = resume(&run_dir, &["--resume-from", "update-8"]);
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("only 4 whole rows"), "{err}");
    let repaired = csv_without_time(&csv);
    assert_eq!(repaired[..5], lines[..5]);
    assert_eq!(
        repaired.len(),
        1 + 4 + 2,
        "header, updates 1-4, then 9 and 10"
    );

    let out = resume(&run_dir, &["--resume-from", "update-3"]);
    let err = stderr(&out);
    assert!(!out.status.success());
    assert!(
        err.contains("no such checkpoint") && err.contains("update-000008"),
        "{err}"
    );
    std::fs::remove_dir_all(run_dir.parent().unwrap().parent().unwrap()).unwrap();
}

/// Starts training on a Python env whose worker hangs in `step()` (with a 60 s `timeout_s`),
/// and returns the trainer and the hanging worker's PID once it hangs.
fn start_hanging_run(python: &str, name: &str) -> (Child, u32, PathBuf) {
    let root = temp_dir(name);
    let marker = root.join("hanging.pid");
    let config = root.join("hang.toml");
    std::fs::write(
        &config,
        format!(
            "algo = \"ppo\"\nenv = \"gym:safe_embed.testing.envs:Misbehaving-v0\"\n\
             steps = 100000\n[ppo]\nnum_envs = 2\n[run]\ntensorboard = false\n\
             [env_config]\npython = {python:?}\ntimeout_s = 60.0\npythonpath = [{PYTHON_DIR:?}]\n\
             [env_config.env_kwargs]\nmode = \"hang\"\nat = 2\nmarker = {:?}\n",
            marker.to_string_lossy()
        ),
    )
    .unwrap();
    let child = bin()
        .args(["train", "--quiet", "--config", config.to_str().unwrap()])
        .args(["--out", root.join("runs").to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let worker = wait_for(Duration::from_secs(60), "the worker to hang", || {
        std::fs::read_to_string(&marker)
            .ok()?
            .trim()
            .parse::<u32>()
            .ok()
    });
    assert_eq!(
        proc_stat(worker).map(|(_, ppid)| ppid),
        Some(child.id()),
        "the hanging process is the trainer's worker"
    );
    (child, worker, root)
}

#[test]
fn kill_9_of_the_trainer_leaves_no_worker_behind() {
    let Some(python) = python_with_gym() else {
        return;
    };
    let (child, worker, root) = start_hanging_run(&python, "kill9");
    send("KILL", child.id());
    let (out, _) = wait_exit(child, Duration::from_secs(10));
    assert_eq!(out.status.code(), None, "killed by a signal");
    assert_gone_within(worker, Duration::from_secs(5), "the hanging worker");
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn sigterm_during_a_hung_worker_exits_143_promptly_and_leaves_no_worker_behind() {
    let Some(python) = python_with_gym() else {
        return;
    };
    let (child, worker, root) = start_hanging_run(&python, "termhang");
    let pid = child.id();
    send("TERM", pid);
    // The grace for a hanging worker is 3 s; far below the 60 s timeout_s.
    let (out, took) = wait_exit(child, Duration::from_secs(30));
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(143), "{err}");
    assert!(took < Duration::from_secs(15), "took {took:?}: {err}");
    assert!(
        err.contains("asked to stop") && err.contains("no checkpoint for it"),
        "{err}"
    );
    // The worker hangs in the first update, so there is nothing to resume from yet.
    assert!(err.contains("before the first checkpoint"), "{err}");
    assert_gone_within(worker, Duration::from_secs(5), "the hanging worker");
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn one_ctrl_c_during_a_hung_worker_exits_130_promptly() {
    let Some(python) = python_with_gym() else {
        return;
    };
    let (child, worker, root) = start_hanging_run(&python, "inthang");
    send("INT", child.id());
    let (out, took) = wait_exit(child, Duration::from_secs(30));
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(took < Duration::from_secs(15), "took {took:?}: {err}");
    assert_gone_within(worker, Duration::from_secs(5), "the hanging worker");
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn double_ctrl_c_during_a_hung_worker_exits_at_once_and_leaves_no_worker_behind() {
    let Some(python) = python_with_gym() else {
        return;
    };
    let (child, worker, root) = start_hanging_run(&python, "int2hang");
    send("INT", child.id());
    std::thread::sleep(Duration::from_millis(200));
    let start = Instant::now();
    send("INT", child.id());
    let (out, _) = wait_exit(child, Duration::from_secs(30));
    let took = start.elapsed();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("second signal"), "{err}");
    assert!(
        took < Duration::from_secs(2),
        "took {took:?} after the second Ctrl-C"
    );
    assert_gone_within(worker, Duration::from_secs(5), "the hanging worker");
    std::fs::remove_dir_all(&root).unwrap();
}
