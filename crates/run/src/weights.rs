//! The reward weights a PPO run scalarises its env with, written `safety=5.7,task=1`.
//!
//! They are parsed once, when the config is read ([`Weights`] deserialises from that text and
//! rejects bad syntax there), and travel typed from then on. A config file keeps the text as
//! it was written, so a run's `config.toml` (and its config hash) is the same whichever way
//! the weights came in.

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Errors in a weights string, or in matching it to an env's objectives.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum WeightsError {
    #[error(
        "weights `{0}`: expected `name=value` pairs separated by commas, e.g. `safety=5.7,task=1`"
    )]
    Syntax(String),
    #[error("weights: `{value}` is not a finite number (for objective `{name}`)")]
    Value { name: String, value: String },
    #[error("weights: unknown objective `{name}`; this env's objectives are: {valid}")]
    Unknown { name: String, valid: String },
    #[error("weights: objective `{0}` is given twice")]
    Duplicate(String),
}

/// Named reward weights, in the order they were written; empty = the env is not scalarised.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Weights {
    /// As written (what `config.toml` holds).
    text: String,
    entries: Vec<(String, f32)>,
}

impl Weights {
    /// Parses `name=value,...`; the empty string is "no weights".
    pub fn parse(text: &str) -> Result<Weights, WeightsError> {
        let mut entries: Vec<(String, f32)> = Vec::new();
        for pair in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (name, value) = pair
                .split_once('=')
                .ok_or_else(|| WeightsError::Syntax(text.to_string()))?;
            let (name, value) = (name.trim(), value.trim());
            if name.is_empty() {
                return Err(WeightsError::Syntax(text.to_string()));
            }
            let w: f32 = value
                .parse()
                .ok()
                .filter(|w: &f32| w.is_finite())
                .ok_or_else(|| WeightsError::Value {
                    name: name.into(),
                    value: value.into(),
                })?;
            if entries.iter().any(|(n, _)| n == name) {
                return Err(WeightsError::Duplicate(name.to_string()));
            }
            entries.push((name.to_string(), w));
        }
        if entries.is_empty() && !text.trim().is_empty() {
            return Err(WeightsError::Syntax(text.to_string()));
        }
        Ok(Weights {
            text: text.to_string(),
            entries,
        })
    }

    /// Weights from a map (an embedding's), written in `objectives` order; an objective the map
    /// lacks gets 0.
    pub fn from_map(weights: &BTreeMap<String, f64>, objectives: &[String]) -> Weights {
        let text = objectives
            .iter()
            .map(|o| format!("{o}={}", weights.get(o).copied().unwrap_or(0.0)))
            .collect::<Vec<_>>()
            .join(",");
        Weights::parse(&text).expect("names and finite numbers make valid weights")
    }

    /// No weights: the env is trained as it is.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The weights as written.
    pub fn as_text(&self) -> &str {
        &self.text
    }

    /// `(name, weight)` in the order written.
    pub fn entries(&self) -> &[(String, f32)] {
        &self.entries
    }

    /// One weight per objective, in `objectives` order. An objective that is not mentioned gets
    /// weight 0 (so `task=1` trains on the task alone); a name the env lacks is an error.
    pub fn for_objectives(&self, objectives: &[String]) -> Result<Vec<f32>, WeightsError> {
        let mut weights = vec![0.0f32; objectives.len()];
        for (name, w) in &self.entries {
            let i =
                objectives
                    .iter()
                    .position(|o| o == name)
                    .ok_or_else(|| WeightsError::Unknown {
                        name: name.clone(),
                        valid: objectives.join(", "),
                    })?;
            weights[i] = *w;
        }
        Ok(weights)
    }
}

impl fmt::Display for Weights {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.text)
    }
}

impl Serialize for Weights {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.text)
    }
}

impl<'de> Deserialize<'de> for Weights {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        Weights::parse(&text).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names() -> Vec<String> {
        vec!["safety".into(), "task".into()]
    }

    #[test]
    fn parses_pairs_and_defaults_missing_to_zero() {
        let w = Weights::parse("safety=5.7,task=1").unwrap();
        assert_eq!(w.for_objectives(&names()).unwrap(), vec![5.7, 1.0]);
        let w = Weights::parse("task=1").unwrap();
        assert_eq!(w.for_objectives(&names()).unwrap(), vec![0.0, 1.0]);
        assert!(Weights::parse("").unwrap().is_empty());
    }

    #[test]
    fn rejects_bad_input_with_a_reason() {
        assert!(matches!(
            Weights::parse("speed=1").unwrap().for_objectives(&names()),
            Err(WeightsError::Unknown { .. })
        ));
        assert!(matches!(
            Weights::parse("task=x"),
            Err(WeightsError::Value { .. })
        ));
        assert!(matches!(
            Weights::parse("task=inf"),
            Err(WeightsError::Value { .. })
        ));
        assert!(matches!(
            Weights::parse("task"),
            Err(WeightsError::Syntax(_))
        ));
        assert!(matches!(Weights::parse(","), Err(WeightsError::Syntax(_))));
        assert!(matches!(
            Weights::parse("task=1,task=2"),
            Err(WeightsError::Duplicate(_))
        ));
    }

    #[test]
    fn the_text_is_kept_as_written_through_toml() {
        #[derive(Serialize, Deserialize)]
        struct Doc {
            weights: Weights,
        }
        let doc: Doc = toml::from_str("weights = \"safety=5.70, task=1\"").unwrap();
        assert_eq!(doc.weights.as_text(), "safety=5.70, task=1");
        assert_eq!(
            toml::to_string(&doc).unwrap(),
            "weights = \"safety=5.70, task=1\"\n"
        );
        let err = toml::from_str::<Doc>("weights = \"safety=\"")
            .err()
            .unwrap();
        assert!(err.message().contains("not a finite number"), "{err}");
        let map = BTreeMap::from([("safety".to_string(), 5.25), ("task".to_string(), 1.0)]);
        assert_eq!(
            Weights::from_map(&map, &names()).as_text(),
            "safety=5.25,task=1"
        );
    }
}
