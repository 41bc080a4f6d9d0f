//! "Did you mean …?": unknown config keys and env names answered with the nearest valid one.

use anyhow::{bail, Result};
use toml::{Table, Value};

/// The candidate closest to `word` by edit distance, if reasonably close.
pub fn nearest<'a>(word: &str, candidates: &[&'a str]) -> Option<&'a str> {
    candidates
        .iter()
        .map(|c| (levenshtein(word, c), *c))
        .min()
        .filter(|(d, c)| *d <= (c.len().max(word.len()) / 2).max(2))
        .map(|(_, c)| c)
}

/// ` (did you mean `x`?)`, or nothing when no candidate is close.
pub fn did_you_mean(word: &str, candidates: &[&str]) -> String {
    nearest(word, candidates)
        .map(|n| format!(" (did you mean `{n}`?)"))
        .unwrap_or_default()
}

/// Every key of `user` must exist in `reference` (sections recursively) or be one of
/// `optional(section)` (valid keys whose default is absent); sections named in `unchecked`
/// are left to whoever reads them. `origin` names the source in the error.
pub fn check_keys(
    user: &Table,
    reference: &Table,
    optional: fn(&str) -> &'static [&'static str],
    unchecked: &[&str],
    origin: &str,
) -> Result<()> {
    check_keys_at(user, reference, "", optional, unchecked, origin)
}

fn check_keys_at(
    user: &Table,
    reference: &Table,
    prefix: &str,
    optional: fn(&str) -> &'static [&'static str],
    unchecked: &[&str],
    origin: &str,
) -> Result<()> {
    for (key, value) in user {
        let path = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        if unchecked.contains(&path.as_str()) {
            continue;
        }
        match reference.get(key) {
            Some(Value::Table(sub)) => {
                if let Value::Table(u) = value {
                    check_keys_at(u, sub, &path, optional, unchecked, origin)?;
                } else {
                    bail!("{origin}: `{path}` is a section; write it as [{path}] with keys inside");
                }
            }
            Some(_) => {}
            None if optional(prefix).contains(&key.as_str()) => {}
            None => {
                let mut candidates: Vec<&str> = reference.keys().map(String::as_str).collect();
                candidates.extend(optional(prefix));
                let hint = nearest(key, &candidates)
                    .map(|n| {
                        let full = if prefix.is_empty() {
                            n.to_string()
                        } else {
                            format!("{prefix}.{n}")
                        };
                        format!(" (did you mean `{full}`?)")
                    })
                    .unwrap_or_default();
                bail!("{origin}: unknown key `{path}`{hint}");
            }
        }
    }
    Ok(())
}

fn levenshtein(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            cur[j + 1] = (prev[j] + usize::from(ca != *cb))
                .min(prev[j + 1] + 1)
                .min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_nearest_candidate_is_offered_only_when_close() {
        let keys = ["learning_rate", "gamma", "epochs"];
        assert_eq!(nearest("learning_rat", &keys), Some("learning_rate"));
        assert_eq!(nearest("gama", &keys), Some("gamma"));
        assert_eq!(nearest("zzzzzzzzzzzz", &keys), None);
        assert_eq!(did_you_mean("epoch", &keys), " (did you mean `epochs`?)");
    }
}
