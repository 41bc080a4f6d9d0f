//! Rolling statistics over the most recent finished episodes (what the progress bar and
//! `progress.csv` show as "episode return").

use std::collections::VecDeque;

use se_env::{EnvSpec, Episode};

use crate::progress::Records;

/// The last `capacity` episodes and the total seen.
#[derive(Clone, Debug)]
pub struct EpisodeWindow {
    capacity: usize,
    recent: VecDeque<Episode>,
    pub total: u64,
}

impl EpisodeWindow {
    pub fn new(capacity: usize) -> Self {
        EpisodeWindow {
            capacity,
            recent: VecDeque::new(),
            total: 0,
        }
    }

    pub fn push(&mut self, ep: Episode) {
        if self.recent.len() == self.capacity {
            self.recent.pop_front();
        }
        self.recent.push_back(ep);
        self.total += 1;
    }

    pub fn is_empty(&self) -> bool {
        self.recent.is_empty()
    }

    pub fn episodes(&self) -> impl Iterator<Item = &Episode> {
        self.recent.iter()
    }

    /// Mean return of objective `j` (NaN when the window is empty).
    pub fn mean_return(&self, j: usize) -> f64 {
        nan_mean(self.recent.iter().map(|e| e.returns[j]))
    }

    pub fn mean_length(&self) -> f64 {
        nan_mean(self.recent.iter().map(|e| e.length as f64))
    }

    /// Mean of metric `k` over the episodes where it applies (NaN when none).
    pub fn mean_metric(&self, k: usize) -> f64 {
        nan_mean(self.recent.iter().map(|e| e.metrics[k]))
    }

    /// Records the window's means: `return/<objective>`, `episode_length`, `metric/<name>`.
    pub fn record(&self, rec: &mut Records, spec: &EnvSpec) {
        let returns = (0..spec.num_objectives()).map(|j| self.mean_return(j));
        rec.record_each("return", &spec.objectives, returns);
        rec.record("episode_length", self.mean_length());
        let metrics = (0..spec.metrics.len()).map(|k| self.mean_metric(k));
        rec.record_each("metric", &spec.metrics, metrics);
    }
}

/// Mean of the finite values; NaN when there are none.
pub fn nan_mean(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values
        .filter(|v| v.is_finite())
        .fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        sum / n as f64
    }
}
