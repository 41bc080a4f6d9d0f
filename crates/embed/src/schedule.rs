//! A pool of jobs with dependencies, run on at most `limit` cores' worth of threads at a time.
//!
//! A pipeline is planned as *tasks*: each names the tasks it waits for and a `make` step that,
//! once they have finished, reads their outputs and returns the [`Job`] to run — how many cores
//! it keeps busy and the work itself. Tasks are numbered in the order they are added; a task
//! may only wait for earlier ones, so a plan has no cycles. [`Schedule::run`] then:
//!
//! * makes every task whose dependencies have all succeeded, on the calling thread (cheap
//!   bookkeeping: a run config, the embedding weights), lowest number first;
//! * starts made jobs, lowest number first, each on a thread of its own, while the cores of
//!   the running jobs plus its own stay within `limit` (a job asking for more than `limit`
//!   runs with nothing beside it); a job that does not fit is passed over for a later one that
//!   does, so no core waits while some job could use it;
//! * after an error, or once the interrupt flag (Ctrl-C) is set, starts nothing more; the jobs
//!   already running finish (a training checkpoints and returns at its next update) and their
//!   outputs are kept on disk by the jobs themselves.
//!
//! The result is every task's output, read by its [`Task`] handle, or the first error in task
//! order — a failure before an interruption ([`Interrupted`]), which is what a task that never
//! started reports. Outputs do not depend on the order jobs finish in: each job is a pure
//! function of its inputs (every training is deterministic on its own), so the limit and the
//! machine change the wall time only.

use std::any::Any;
use std::marker::PhantomData;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;

use anyhow::{anyhow, Result};

use crate::stage::Interrupted;

type Value = Box<dyn Any + Send>;
type Work<'a> = Box<dyn FnOnce() -> Result<Value> + Send + 'a>;
type Make<'a> = Box<dyn FnOnce(&Finished) -> Result<Job<'a, Value>> + 'a>;

/// A task's number in its schedule, whatever its output type.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TaskId(usize);

/// The handle of a task whose output is a `T`.
pub struct Task<T> {
    id: TaskId,
    output: PhantomData<fn() -> T>,
}

impl<T> Clone for Task<T> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<T> Copy for Task<T> {}

impl<T> Task<T> {
    /// Its number, for another task's dependencies.
    pub fn id(self) -> TaskId {
        self.id
    }
}

/// What a task runs: the cores it keeps busy and its work, or a value at hand.
pub struct Job<'a, T> {
    cores: usize,
    work: Option<Box<dyn FnOnce() -> Result<T> + Send + 'a>>,
    value: Option<T>,
}

impl<'a, T: Send + 'static> Job<'a, T> {
    /// Work that keeps `cores` cores busy until it returns (a training of the native
    /// simulator: 1; an evaluation through Python workers: one per worker).
    pub fn new(cores: usize, work: impl FnOnce() -> Result<T> + Send + 'a) -> Self {
        Job {
            cores,
            work: Some(Box::new(work)),
            value: None,
        }
    }

    /// A result needing no thread (bookkeeping between jobs, e.g. the embedding weights).
    pub fn done(value: T) -> Self {
        Job {
            cores: 0,
            work: None,
            value: Some(value),
        }
    }

    fn erased(self) -> Job<'a, Value> {
        Job {
            cores: self.cores,
            work: self
                .work
                .map(|work| -> Work<'a> { Box::new(move || work().map(|v| Box::new(v) as Value)) }),
            value: self.value.map(|v| Box::new(v) as Value),
        }
    }
}

/// The outputs of the tasks finished so far (what a `make` step reads its dependencies from).
pub struct Finished {
    results: Vec<Option<Result<Value>>>,
}

impl Finished {
    /// The output of `task`, which must be finished (a dependency of the task asking).
    pub fn get<T: 'static>(&self, task: Task<T>) -> &T {
        match &self.results[task.id.0] {
            Some(Ok(value)) => value.downcast_ref().expect("a task's output has its type"),
            _ => panic!("task {} read before it finished", task.id.0),
        }
    }

    /// The output of `task`, moved out (each output is taken at most once).
    pub fn take<T: 'static>(&mut self, task: Task<T>) -> T {
        match self.results[task.id.0].take() {
            Some(Ok(value)) => *value.downcast().expect("a task's output has its type"),
            _ => panic!("task {} taken twice or not finished", task.id.0),
        }
    }

    /// Every output of `tasks`, moved out, in their order.
    pub fn take_all<T: 'static>(&mut self, tasks: &[Task<T>]) -> Vec<T> {
        tasks.iter().map(|t| self.take(*t)).collect()
    }

    fn succeeded(&self, id: TaskId) -> bool {
        matches!(self.results[id.0], Some(Ok(_)))
    }
}

struct Planned<'a> {
    after: Vec<TaskId>,
    make: Option<Make<'a>>,
}

/// A plan of tasks (see the module doc).
#[derive(Default)]
pub struct Schedule<'a> {
    tasks: Vec<Planned<'a>>,
}

impl<'a> Schedule<'a> {
    pub fn new() -> Self {
        Schedule { tasks: Vec::new() }
    }

    /// Adds a task that waits for `after` (earlier tasks) and then runs what `make` returns.
    pub fn add<T: Send + 'static>(
        &mut self,
        after: &[TaskId],
        make: impl FnOnce(&Finished) -> Result<Job<'a, T>> + 'a,
    ) -> Task<T> {
        let id = TaskId(self.tasks.len());
        assert!(
            after.iter().all(|d| *d < id),
            "a task waits only for earlier tasks"
        );
        self.tasks.push(Planned {
            after: after.to_vec(),
            make: Some(Box::new(move |done: &Finished| make(done).map(Job::erased))),
        });
        Task {
            id,
            output: PhantomData,
        }
    }

    /// Adds a task of no dependencies running `work` on `cores` cores.
    pub fn job<T: Send + 'static>(
        &mut self,
        cores: usize,
        work: impl FnOnce() -> Result<T> + Send + 'a,
    ) -> Task<T> {
        self.add(&[], move |_| Ok(Job::new(cores, work)))
    }

    /// Runs every task, at most `limit` cores' worth at a time (see the module doc).
    pub fn run(self, limit: usize, interrupt: Option<&AtomicBool>) -> Result<Finished> {
        let limit = limit.max(1);
        let interrupted = || interrupt.is_some_and(|f| f.load(Ordering::SeqCst));
        let n = self.tasks.len();
        let mut done = Finished {
            results: (0..n).map(|_| None).collect(),
        };
        let (afters, mut makes): (Vec<_>, Vec<_>) =
            self.tasks.into_iter().map(|t| (t.after, t.make)).unzip();
        // Made jobs waiting for cores, in task order.
        let mut waiting: Vec<(usize, usize, Work<'a>)> = Vec::new();
        let mut stopping = false;
        let (mut used, mut running) = (0, 0);
        let (tx, rx) = mpsc::channel::<(usize, usize, Result<Value>)>();
        std::thread::scope(|scope| loop {
            stopping |= interrupted();
            // Make every task whose dependencies succeeded; a value at hand may free more.
            let mut made_any = !stopping;
            while made_any && !stopping {
                made_any = false;
                for i in 0..n {
                    if makes[i].is_none() || !afters[i].iter().all(|d| done.succeeded(*d)) {
                        continue;
                    }
                    let make = makes[i].take().expect("checked above");
                    match make(&done) {
                        Ok(Job {
                            work: Some(work),
                            cores,
                            ..
                        }) => {
                            let at = waiting.partition_point(|(j, _, _)| *j < i);
                            waiting.insert(at, (i, cores.min(limit), work));
                        }
                        Ok(job) => {
                            done.results[i] =
                                Some(Ok(job.value.expect("a job has work or a value")));
                            made_any = true;
                        }
                        Err(e) => {
                            done.results[i] = Some(Err(e));
                            stopping = true;
                            break;
                        }
                    }
                }
            }
            // Start what fits, lowest task first.
            let mut k = 0;
            while k < waiting.len() && !stopping {
                if interrupted() {
                    stopping = true;
                    break;
                }
                if used + waiting[k].1 > limit {
                    k += 1;
                    continue;
                }
                let (i, cores, work) = waiting.remove(k);
                used += cores;
                running += 1;
                let tx = tx.clone();
                scope.spawn(move || {
                    let result = catch_unwind(AssertUnwindSafe(work)).unwrap_or_else(|panic| {
                        Err(anyhow!("job panicked: {}", panic_text(&panic)))
                    });
                    // The receiver outlives every job (it is dropped after the scope).
                    let _ = tx.send((i, cores, result));
                });
            }
            if running == 0 {
                break;
            }
            let (i, cores, result) = rx.recv().expect("a running job reports back");
            used -= cores;
            running -= 1;
            stopping |= result.is_err();
            done.results[i] = Some(result);
        });
        // The first failure in task order, else the first task Ctrl-C stopped or never started.
        let failed = done
            .results
            .iter()
            .position(|r| matches!(r, Some(Err(e)) if !is_interruption(e)));
        let unfinished = done.results.iter().position(|r| !matches!(r, Some(Ok(_))));
        match failed.or(unfinished) {
            Some(i) => Err(match done.results[i].take() {
                Some(Err(e)) => e,
                _ => anyhow!(Interrupted),
            }),
            None => Ok(done),
        }
    }
}

fn is_interruption(e: &anyhow::Error) -> bool {
    e.chain().any(|c| c.is::<Interrupted>())
}

fn panic_text(panic: &Box<dyn Any + Send>) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".into())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicUsize;
    use std::sync::{Arc, Mutex};
    use std::time::Duration;

    /// Records which fake jobs run at once.
    #[derive(Default)]
    struct Trace {
        running: AtomicUsize,
        cores: AtomicUsize,
        most_cores: AtomicUsize,
        events: Mutex<Vec<String>>,
    }

    impl Trace {
        /// A fake job: `name` runs `ms` milliseconds on `cores` cores, returning `value`.
        fn job<'a>(&'a self, name: &'a str, cores: usize, ms: u64, value: usize) -> Job<'a, usize> {
            Job::new(cores, move || {
                self.running.fetch_add(1, Ordering::SeqCst);
                let now = self.cores.fetch_add(cores, Ordering::SeqCst) + cores;
                self.most_cores.fetch_max(now, Ordering::SeqCst);
                self.events.lock().unwrap().push(format!("start {name}"));
                std::thread::sleep(Duration::from_millis(ms));
                self.events.lock().unwrap().push(format!("end {name}"));
                self.cores.fetch_sub(cores, Ordering::SeqCst);
                self.running.fetch_sub(1, Ordering::SeqCst);
                Ok(value)
            })
        }

        fn position(&self, event: &str) -> usize {
            let events = self.events.lock().unwrap();
            events
                .iter()
                .position(|e| e == event)
                .unwrap_or_else(|| panic!("no `{event}` in {events:?}"))
        }
    }

    #[test]
    fn dependents_start_after_their_dependencies_and_read_their_outputs() {
        let trace = Trace::default();
        let mut plan = Schedule::new();
        // Two "LPPO" seeds, a "weights" value from both, two "PPO" jobs on it, and an
        // "evaluation" of the first LPPO seed that need not wait for the weights.
        let a = plan.add(&[], |_| Ok(trace.job("a", 1, 60, 2)));
        let b = plan.add(&[], |_| Ok(trace.job("b", 1, 20, 3)));
        let w = plan.add(&[a.id(), b.id()], move |done| {
            Ok(Job::done(done.get(a) * 10 + done.get(b)))
        });
        let s = plan.add(&[w.id()], |done| {
            let w = *done.get(w);
            Ok(trace.job("s", 1, 10, w + 1))
        });
        let g = plan.add(&[w.id()], |done| {
            let w = *done.get(w);
            Ok(trace.job("g", 1, 10, w + 2))
        });
        let e = plan.add(&[a.id()], |done| {
            let a = *done.get(a);
            Ok(trace.job("e", 1, 10, a + 100))
        });
        let mut out = plan.run(2, None).unwrap();
        assert_eq!(*out.get(w), 23);
        assert_eq!((*out.get(s), *out.get(g), out.take(e)), (24, 25, 102));
        for (before, after) in [
            ("end a", "start s"),
            ("end b", "start s"),
            ("end a", "start g"),
            ("end a", "start e"),
        ] {
            assert!(
                trace.position(before) < trace.position(after),
                "{before} < {after}"
            );
        }
        assert!(trace.most_cores.load(Ordering::SeqCst) <= 2);
    }

    #[test]
    fn never_more_cores_busy_than_the_limit_and_no_core_left_idle() {
        for limit in [1, 2, 3] {
            let trace = Trace::default();
            let mut plan = Schedule::new();
            // A two-core job among one-core ones. With one core it runs alone (asking for more
            // than there is); with two it waits until both are free; with three the one-core
            // job after it takes the core it cannot use beside j0 and j1.
            let names = ["j0", "j1", "wide", "j3", "j4", "j5"];
            let tasks: Vec<Task<usize>> = names
                .iter()
                .enumerate()
                .map(|(k, name)| {
                    let cores = if *name == "wide" { 2.min(limit) } else { 1 };
                    let trace = &trace;
                    plan.add(&[], move |_| Ok(trace.job(name, cores, 80, k)))
                })
                .collect();
            let out = plan.run(limit, None).unwrap();
            let most = trace.most_cores.load(Ordering::SeqCst);
            assert_eq!(
                most, limit,
                "limit {limit}: at most, and at some time all, busy"
            );
            for (k, t) in tasks.iter().enumerate() {
                assert_eq!(*out.get(*t), k, "outputs by task, not by finishing order");
            }
            if limit == 2 {
                assert!(trace.position("end j0") < trace.position("start wide"));
                assert!(trace.position("end j1") < trace.position("start wide"));
            }
            if limit == 3 {
                assert!(trace.position("start j3") < trace.position("start wide"));
            }
        }
        // A job asking for more than the limit runs, alone.
        let trace = Trace::default();
        let mut plan = Schedule::new();
        plan.add(&[], |_| Ok(trace.job("small", 1, 20, 0)));
        let huge = plan.add(&[], |_| {
            Ok(Job::new(8, || {
                assert_eq!(trace.running.load(Ordering::SeqCst), 0, "alone");
                Ok(1)
            }))
        });
        assert_eq!(*plan.run(2, None).unwrap().get(huge), 1);
    }

    #[test]
    fn outputs_come_back_in_task_order_whatever_order_jobs_finish_in() {
        let mut plan = Schedule::new();
        let tasks: Vec<Task<(usize, u64)>> = [7u64, 3, 9, 1, 4]
            .into_iter()
            .enumerate()
            .map(|(k, seed)| {
                plan.job(1, move || {
                    // Later tasks finish first.
                    std::thread::sleep(Duration::from_millis(15 * (5 - k as u64)));
                    Ok((k, seed))
                })
            })
            .collect();
        let out = plan.run(5, None).unwrap();
        let got: Vec<_> = tasks.iter().map(|t| *out.get(*t)).collect();
        assert_eq!(got, vec![(0, 7), (1, 3), (2, 9), (3, 1), (4, 4)]);
    }

    #[test]
    fn after_an_error_or_ctrl_c_nothing_new_starts_and_running_jobs_finish() {
        let started = Arc::new(Mutex::new(Vec::new()));
        let finished = Arc::new(Mutex::new(Vec::new()));
        let log = |name: &'static str, ms: u64, fail: bool| {
            let (started, finished) = (started.clone(), finished.clone());
            move || {
                started.lock().unwrap().push(name);
                std::thread::sleep(Duration::from_millis(ms));
                finished.lock().unwrap().push(name);
                if fail {
                    Err(anyhow!("{name} failed"))
                } else {
                    Ok(name)
                }
            }
        };
        // One at a time: after the failure the next job never starts.
        let mut plan = Schedule::new();
        plan.job(1, log("bad", 1, true));
        plan.job(1, log("later", 1, false));
        let err = plan.run(1, None).err().expect("the failure is reported");
        assert!(err.to_string().contains("bad failed"), "{err}");
        assert_eq!(*started.lock().unwrap(), ["bad"]);
        // Two at a time: the job beside the failing one runs to its end, the failing one's
        // dependent never starts, and the failure (not an interruption) is what is reported.
        started.lock().unwrap().clear();
        finished.lock().unwrap().clear();
        let mut plan = Schedule::new();
        let slow = plan.job(1, log("slow", 30, false));
        let bad = plan.job(1, log("bad", 1, true));
        plan.add(&[bad.id(), slow.id()], |_| {
            Ok(Job::new(1, log("dependent", 1, false)))
        });
        let err = plan.run(2, None).err().expect("the failure is reported");
        assert!(err.to_string().contains("bad failed"), "{err}");
        let mut ended = finished.lock().unwrap().clone();
        ended.sort();
        assert_eq!(ended, ["bad", "slow"]);

        // Ctrl-C: the flag set during the second job; the other two never start.
        let flag = AtomicBool::new(false);
        let count = AtomicUsize::new(0);
        let mut plan = Schedule::new();
        for k in 0..4 {
            let (flag, count) = (&flag, &count);
            plan.job(1, move || {
                count.fetch_add(1, Ordering::SeqCst);
                if k == 1 {
                    flag.store(true, Ordering::SeqCst);
                }
                Ok(k)
            });
        }
        let err = plan.run(1, Some(&flag)).err().expect("interrupted");
        assert!(err.downcast_ref::<Interrupted>().is_some(), "{err}");
        assert_eq!(count.load(Ordering::SeqCst), 2);
    }

    #[test]
    fn a_panicking_job_is_an_error_not_a_hang() {
        let mut plan = Schedule::new();
        plan.job::<()>(1, || panic!("boom"));
        let err = plan.run(2, None).err().expect("an error");
        assert!(err.to_string().contains("boom"), "{err}");
    }
}
