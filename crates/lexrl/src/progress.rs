//! Progress records: what one update reports, as named `(key, value)` pairs in the order they
//! were recorded (the order of `progress.csv`'s columns). Each value is recorded next to the code
//! that computes it, the way Stable-Baselines3's `logger.record(key, value)` is used, so no list
//! of column names has to be kept in step with a row of numbers.
//!
//! Keys are `/`-separated (`return/safety`, `loss/value`); wall-clock records start `time/` and
//! come last, so a run's deterministic part is everything before them.

/// One update's records, in recording order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Records {
    entries: Vec<(String, f64)>,
}

impl Records {
    pub fn new() -> Self {
        Records::default()
    }

    /// Appends `key = value`.
    pub fn record(&mut self, key: impl Into<String>, value: f64) {
        self.entries.push((key.into(), value));
    }

    /// Appends `prefix/name = value` for each name and value.
    pub fn record_each<'a>(
        &mut self,
        prefix: &str,
        names: impl IntoIterator<Item = &'a String>,
        values: impl IntoIterator<Item = f64>,
    ) {
        for (name, value) in names.into_iter().zip(values) {
            self.record(format!("{prefix}/{name}"), value);
        }
    }

    /// The value recorded under `key`, if any.
    pub fn get(&self, key: &str) -> Option<f64> {
        self.entries.iter().find(|(k, _)| k == key).map(|(_, v)| *v)
    }

    /// The keys, in recording order.
    pub fn keys(&self) -> impl Iterator<Item = &str> {
        self.entries.iter().map(|(k, _)| k.as_str())
    }

    /// The values, in recording order.
    pub fn values(&self) -> impl Iterator<Item = f64> + '_ {
        self.entries.iter().map(|(_, v)| *v)
    }

    pub fn iter(&self) -> impl Iterator<Item = (&str, f64)> {
        self.entries.iter().map(|(k, v)| (k.as_str(), *v))
    }

    /// The records without the wall-clock ones (`time/…`): what a seeded run reproduces.
    pub fn deterministic(&self) -> impl Iterator<Item = (&str, f64)> {
        self.iter().filter(|(k, _)| !k.starts_with("time/"))
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}
