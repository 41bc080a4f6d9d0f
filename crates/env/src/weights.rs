//! Parsing reward weights written as `safety=5.7,task=1`.

/// Errors in a weights string.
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

/// Parses `name=value,...` into one weight per objective, in `objectives` order. An objective
/// that is not mentioned gets weight 0 (so `task=1` trains on the task alone).
pub fn parse_weights(text: &str, objectives: &[String]) -> Result<Vec<f32>, WeightsError> {
    let mut weights = vec![0.0f32; objectives.len()];
    let mut seen = vec![false; objectives.len()];
    for pair in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (name, value) = pair
            .split_once('=')
            .ok_or_else(|| WeightsError::Syntax(text.to_string()))?;
        let (name, value) = (name.trim(), value.trim());
        let i = objectives
            .iter()
            .position(|o| o == name)
            .ok_or_else(|| WeightsError::Unknown {
                name: name.to_string(),
                valid: objectives.join(", "),
            })?;
        let w: f32 = value
            .parse()
            .ok()
            .filter(|w: &f32| w.is_finite())
            .ok_or_else(|| WeightsError::Value {
                name: name.into(),
                value: value.into(),
            })?;
        if std::mem::replace(&mut seen[i], true) {
            return Err(WeightsError::Duplicate(name.to_string()));
        }
        weights[i] = w;
    }
    if !seen.iter().any(|s| *s) {
        return Err(WeightsError::Syntax(text.to_string()));
    }
    Ok(weights)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names() -> Vec<String> {
        vec!["safety".into(), "task".into()]
    }

    #[test]
    fn parses_pairs_and_defaults_missing_to_zero() {
        assert_eq!(
            parse_weights("safety=5.7,task=1", &names()).unwrap(),
            vec![5.7, 1.0]
        );
        assert_eq!(parse_weights("task=1", &names()).unwrap(), vec![0.0, 1.0]);
    }

    #[test]
    fn rejects_bad_input_with_a_reason() {
        assert!(matches!(
            parse_weights("speed=1", &names()),
            Err(WeightsError::Unknown { .. })
        ));
        assert!(matches!(
            parse_weights("task=x", &names()),
            Err(WeightsError::Value { .. })
        ));
        assert!(matches!(
            parse_weights("task=inf", &names()),
            Err(WeightsError::Value { .. })
        ));
        assert!(matches!(
            parse_weights("task", &names()),
            Err(WeightsError::Syntax(_))
        ));
        assert!(matches!(
            parse_weights("task=1,task=2", &names()),
            Err(WeightsError::Duplicate(_))
        ));
    }
}
