//! Which executor an experiment runs on: the `[executor]` table of an experiment config and
//! the command line's `--executor`, `--ray-address` and `--ray-shared-dir`, which win over it.
//!
//! ```toml
//! [executor]
//! kind = "ray"           # "local" (the default: this process) or "ray"
//! address = "auto"       # the Ray cluster (`auto`: the one this machine belongs to)
//! shared_dir = false     # whether every node sees the experiment directory; omit to detect
//! binary = "ship"        # "ship" this binary to the nodes, or its path on every node
//! python = "python3"     # the Python with `ray` here (default $SAFE_EMBED_RAY_PYTHON)
//! max_retries = 3        # Ray's retries of a task whose node or worker died
//! ```

use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};

/// Where jobs run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExecutorKind {
    /// Threads of this process.
    #[default]
    Local,
    /// Tasks of a Ray cluster.
    Ray,
}

impl std::str::FromStr for ExecutorKind {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "local" => Ok(ExecutorKind::Local),
            "ray" => Ok(ExecutorKind::Ray),
            other => bail!("--executor `{other}`: expected `local` or `ray`"),
        }
    }
}

/// The `[executor]` table.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExecutorConfig {
    pub kind: ExecutorKind,
    pub address: Option<String>,
    pub shared_dir: Option<bool>,
    pub binary: Option<String>,
    pub python: Option<String>,
    pub max_retries: Option<u32>,
}

/// The command line's executor flags (none given: the config decides).
#[derive(Clone, Debug, Default)]
pub struct ExecutorFlags {
    pub kind: Option<ExecutorKind>,
    pub ray_address: Option<String>,
    /// `--ray-shared-dir yes|no|auto`: Some(Some(b)) forces, Some(None) detects.
    pub shared_dir: Option<Option<bool>>,
}

/// What a Ray executor is started with.
#[derive(Clone, Debug, PartialEq)]
pub struct RaySettings {
    /// Ray's address (`auto`, `HOST:PORT`, `ray://…`).
    pub address: String,
    /// None: detect by asking every node whether it sees the experiment directory.
    pub shared_dir: Option<bool>,
    /// None: ship this binary; Some(path): the binary's path on every node.
    pub binary: Option<String>,
    pub python: String,
    pub max_retries: u32,
}

/// Ray's retries of a task whose node died, unless the config says otherwise.
pub const DEFAULT_MAX_RETRIES: u32 = 3;

/// The executor `flags` and the config's `[executor]` table choose: None for the local one.
pub fn resolve(
    config: Option<&ExecutorConfig>,
    flags: &ExecutorFlags,
) -> Result<Option<RaySettings>> {
    let table = config.cloned().unwrap_or_default();
    let kind = flags.kind.unwrap_or(table.kind);
    if kind == ExecutorKind::Local {
        if flags.ray_address.is_some() {
            bail!("--ray-address is for the Ray executor: add --executor ray");
        }
        if flags.shared_dir.is_some() {
            bail!("--ray-shared-dir is for the Ray executor: add --executor ray");
        }
        return Ok(None);
    }
    let address = flags
        .ray_address
        .clone()
        .or(table.address)
        .unwrap_or_else(|| "auto".into());
    if address.trim().is_empty() {
        bail!("the Ray address is empty: give --ray-address HOST:PORT (or `auto`)");
    }
    let binary = match table.binary.as_deref() {
        None | Some("ship") => None,
        Some("") => {
            bail!("`[executor] binary` is empty: `ship` or the path of safe-embed on every node")
        }
        Some(path) => Some(path.to_string()),
    };
    let python = table
        .python
        .or_else(|| {
            std::env::var("SAFE_EMBED_RAY_PYTHON")
                .ok()
                .filter(|p| !p.is_empty())
        })
        .unwrap_or_else(|| "python3".into());
    Ok(Some(RaySettings {
        address,
        shared_dir: flags.shared_dir.unwrap_or(table.shared_dir),
        binary,
        python,
        max_retries: table.max_retries.unwrap_or(DEFAULT_MAX_RETRIES),
    }))
}

/// `--ray-shared-dir`'s value: `yes`, `no` or `auto`.
pub fn parse_shared_dir(s: &str) -> Result<Option<bool>> {
    match s {
        "yes" | "true" => Ok(Some(true)),
        "no" | "false" => Ok(Some(false)),
        "auto" => Ok(None),
        other => bail!("--ray-shared-dir `{other}`: expected `yes`, `no` or `auto`"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_flags_win_over_the_table_and_ray_flags_need_the_ray_executor() {
        let table = ExecutorConfig {
            kind: ExecutorKind::Ray,
            address: Some("head:6379".into()),
            shared_dir: Some(false),
            max_retries: Some(1),
            ..ExecutorConfig::default()
        };
        let ray = resolve(Some(&table), &ExecutorFlags::default())
            .unwrap()
            .unwrap();
        assert_eq!(ray.address, "head:6379");
        assert_eq!(
            (ray.shared_dir, ray.max_retries, ray.binary),
            (Some(false), 1, None)
        );
        let flags = ExecutorFlags {
            ray_address: Some("other:1".into()),
            shared_dir: Some(None),
            ..ExecutorFlags::default()
        };
        let ray = resolve(Some(&table), &flags).unwrap().unwrap();
        assert_eq!((ray.address.as_str(), ray.shared_dir), ("other:1", None));
        let local = ExecutorFlags {
            kind: Some(ExecutorKind::Local),
            ..ExecutorFlags::default()
        };
        assert_eq!(resolve(Some(&table), &local).unwrap(), None);
        assert_eq!(resolve(None, &ExecutorFlags::default()).unwrap(), None);
        let stray = ExecutorFlags {
            ray_address: Some("x:1".into()),
            ..ExecutorFlags::default()
        };
        let err = resolve(None, &stray).unwrap_err().to_string();
        assert!(err.contains("--executor ray"), "{err}");
        assert!("slurm"
            .parse::<ExecutorKind>()
            .unwrap_err()
            .to_string()
            .contains("`local` or `ray`"));
        assert!(parse_shared_dir("maybe").is_err());
        assert_eq!(parse_shared_dir("no").unwrap(), Some(false));
    }

    #[test]
    fn a_misspelt_key_of_the_table_is_named() {
        let err = toml::from_str::<ExecutorConfig>("kind = \"ray\"\nadress = \"x\"\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("adress"), "{err}");
        let err = toml::from_str::<ExecutorConfig>("kind = \"slurm\"\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("slurm"), "{err}");
    }
}
