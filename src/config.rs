//! TOML configuration files: read with defaults for missing keys, unknown keys refused, and
//! every error naming the file and the key.
//!
//! Every file under `configs/` is also compiled into the binary ([`BUILTIN`]), so every command
//! works from any folder: a config path that names no file on disk but names a built-in config
//! (`dqn`, `dqn.toml` or `configs/dqn.toml`) reads the built-in copy. A file on disk always wins,
//! so a checkout's edited `configs/dqn.toml` is the one read there.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// The configs shipped under `configs/`, by name (the file stem), compiled into the binary; a
/// test keeps them identical to the files.
pub const BUILTIN: &[(&str, &str)] = &[
    ("a2c", include_str!("../configs/a2c.toml")),
    ("bc", include_str!("../configs/bc.toml")),
    ("cmaes", include_str!("../configs/cmaes.toml")),
    ("dagger", include_str!("../configs/dagger.toml")),
    ("dqn", include_str!("../configs/dqn.toml")),
    (
        "dqn-64-64-huber",
        include_str!("../configs/dqn-64-64-huber.toml"),
    ),
    ("dqn-acrobot", include_str!("../configs/dqn-acrobot.toml")),
    (
        "dqn-cartpole-physical",
        include_str!("../configs/dqn-cartpole-physical.toml"),
    ),
    (
        "dqn-cartpole-swingup",
        include_str!("../configs/dqn-cartpole-swingup.toml"),
    ),
    (
        "dqn-mountain-car",
        include_str!("../configs/dqn-mountain-car.toml"),
    ),
    (
        "dqn-mountain-car-zoo",
        include_str!("../configs/dqn-mountain-car-zoo.toml"),
    ),
    (
        "dqn-randomized",
        include_str!("../configs/dqn-randomized.toml"),
    ),
    ("dqn-report", include_str!("../configs/dqn-report.toml")),
    ("ga", include_str!("../configs/ga.toml")),
    ("ppo", include_str!("../configs/ppo.toml")),
    ("ppo-acrobot", include_str!("../configs/ppo-acrobot.toml")),
    (
        "ppo-cartpole-physical",
        include_str!("../configs/ppo-cartpole-physical.toml"),
    ),
    (
        "ppo-cartpole-swingup",
        include_str!("../configs/ppo-cartpole-swingup.toml"),
    ),
    (
        "ppo-cartpole-swingup-continuous",
        include_str!("../configs/ppo-cartpole-swingup-continuous.toml"),
    ),
    (
        "ppo-mountain-car",
        include_str!("../configs/ppo-mountain-car.toml"),
    ),
    (
        "ppo-mountain-car-continuous",
        include_str!("../configs/ppo-mountain-car-continuous.toml"),
    ),
    ("ppo-pendulum", include_str!("../configs/ppo-pendulum.toml")),
    ("qlearning", include_str!("../configs/qlearning.toml")),
    (
        "qlearning-acrobot",
        include_str!("../configs/qlearning-acrobot.toml"),
    ),
    (
        "qlearning-cartpole-physical",
        include_str!("../configs/qlearning-cartpole-physical.toml"),
    ),
    (
        "qlearning-cartpole-swingup",
        include_str!("../configs/qlearning-cartpole-swingup.toml"),
    ),
    (
        "qlearning-mountain-car",
        include_str!("../configs/qlearning-mountain-car.toml"),
    ),
    ("reinforce", include_str!("../configs/reinforce.toml")),
    (
        "sac-cartpole-swingup",
        include_str!("../configs/sac-cartpole-swingup.toml"),
    ),
    ("sac-pendulum", include_str!("../configs/sac-pendulum.toml")),
    (
        "sweep-dqn-activation",
        include_str!("../configs/sweep-dqn-activation.toml"),
    ),
    (
        "sweep-dqn-epsilon",
        include_str!("../configs/sweep-dqn-epsilon.toml"),
    ),
    (
        "sweep-dqn-hidden",
        include_str!("../configs/sweep-dqn-hidden.toml"),
    ),
    (
        "sweep-dqn-memory",
        include_str!("../configs/sweep-dqn-memory.toml"),
    ),
    (
        "sweep-q-buckets",
        include_str!("../configs/sweep-q-buckets.toml"),
    ),
    (
        "sweep-q-exploration",
        include_str!("../configs/sweep-q-exploration.toml"),
    ),
    (
        "sweep-q-learning-rate",
        include_str!("../configs/sweep-q-learning-rate.toml"),
    ),
    (
        "sweep-q-terminal-masking",
        include_str!("../configs/sweep-q-terminal-masking.toml"),
    ),
    ("td3-pendulum", include_str!("../configs/td3-pendulum.toml")),
];

/// The built-in config `path` names, if it names one: `NAME`, `NAME.toml`, or either under a
/// folder called `configs`.
pub fn builtin(path: &Path) -> Option<(&'static str, &'static str)> {
    let parent = path.parent().map(Path::as_os_str).unwrap_or_default();
    if !(parent.is_empty() || parent == "configs" || parent == "./configs") {
        return None;
    }
    let file = path.file_name()?.to_str()?;
    let name = file.strip_suffix(".toml").unwrap_or(file);
    BUILTIN.iter().copied().find(|(n, _)| *n == name)
}

/// The names of the built-in configs, comma-separated, for messages.
pub fn builtin_names() -> String {
    BUILTIN
        .iter()
        .map(|(n, _)| *n)
        .collect::<Vec<_>>()
        .join(", ")
}

/// The text of the config at `path`: the file, or if there is none, the built-in config it
/// names.
pub fn read_text(path: &Path) -> Result<std::borrow::Cow<'static, str>, ConfigError> {
    match std::fs::read_to_string(path) {
        Ok(text) => Ok(text.into()),
        Err(source) if source.kind() == std::io::ErrorKind::NotFound => match builtin(path) {
            Some((_, text)) => Ok(text.into()),
            None => Err(ConfigError::Missing {
                path: path.to_path_buf(),
                builtin: builtin_names(),
            }),
        },
        Err(source) => Err(ConfigError::Read {
            path: path.to_path_buf(),
            source,
        }),
    }
}

/// A configuration file that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config '{path}': {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(
        "cannot read config '{path}': there is no such file, and it names none of the built-in configs ({builtin}); `cartpole config list` shows them (the searches that chose them are files in the source tree, under experiments/tuning/)"
    )]
    Missing { path: PathBuf, builtin: String },
    #[error(
        "there is no shipped {learner} config for {task} (no built-in '{path}'); pass --config FILE, a config whose [env] has task = \"{task}\" (start one from `cartpole config show {start}`)"
    )]
    NoShipped {
        learner: &'static str,
        task: &'static str,
        path: PathBuf,
        /// A built-in config of the same learner to start from.
        start: &'static str,
    },
    #[error("config '{path}' is not valid: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("config '{path}': {message}")]
    Invalid { path: PathBuf, message: String },
}

/// Reads a TOML file into a value.
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    from_toml_str(&read_text(path)?, path)
}

/// Parses TOML text (from `path`, named in errors) into a value.
/// A table in an older layout ([`crate::store::upgrade`]) is upgraded first; today's are parsed
/// from the text, so that errors point at their line.
pub fn from_toml_str<T: DeserializeOwned>(text: &str, path: &Path) -> Result<T, ConfigError> {
    if let Ok(table) = toml::from_str::<toml::Table>(text) {
        let mut upgraded = table.clone();
        crate::store::upgrade::config_table(&mut upgraded);
        if upgraded != table {
            return from_table(upgraded, path);
        }
    }
    toml::from_str(text).map_err(|e| ConfigError::Parse {
        path: path.to_path_buf(),
        message: e.to_string().trim_end().to_string(),
    })
}

/// Reads a TOML file as a generic table (for sweeps that merge overrides into a base).
pub fn load_table(path: &Path) -> Result<toml::Table, ConfigError> {
    load_toml(path)
}

/// Merges `overrides` into `base`, table by table, so `learning_rate.min = 0.5` changes one field.
/// A table that names its `kind` (a schedule) replaces the one it overrides whole, since the
/// other kind's fields would not belong to it.
pub fn merge(base: &mut toml::Table, overrides: &toml::Table) {
    for (key, value) in overrides {
        match (base.get_mut(key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) if !o.contains_key("kind") => {
                merge(b, o)
            }
            _ => {
                base.insert(key.clone(), value.clone());
            }
        }
    }
}

/// Turns a merged table into a typed config, errors naming `path`.
pub fn from_table<T: DeserializeOwned>(table: toml::Table, path: &Path) -> Result<T, ConfigError> {
    table
        .try_into()
        .map_err(|e: toml::de::Error| ConfigError::Parse {
            path: path.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_config_file_is_built_in_unchanged_and_nothing_else_is() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
        let mut on_disk: Vec<(String, String)> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .map(|p| {
                let name = p.file_stem().unwrap().to_string_lossy().into_owned();
                (name, std::fs::read_to_string(&p).unwrap())
            })
            .collect();
        on_disk.sort();
        let built_in: Vec<(String, String)> = BUILTIN
            .iter()
            .map(|(n, t)| (n.to_string(), t.to_string()))
            .collect();
        assert_eq!(
            built_in, on_disk,
            "update config::BUILTIN to match configs/"
        );
    }

    #[test]
    fn a_missing_path_reads_the_built_in_config_it_names() {
        let dqn = BUILTIN.iter().find(|(n, _)| *n == "dqn").unwrap().1;
        let dir = tempfile::tempdir().unwrap();
        for name in ["dqn", "dqn.toml", "configs/dqn.toml", "./configs/dqn.toml"] {
            assert_eq!(read_text(Path::new(name)).unwrap(), dqn, "{name}");
        }
        // A path elsewhere that names no file is an error, even under a folder named configs.
        let absent = dir.path().join("configs").join("dqn.toml");
        assert!(matches!(
            read_text(&absent),
            Err(ConfigError::Missing { .. })
        ));
        let err = read_text(Path::new("elsewhere/dqn.toml"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("config list"), "{err}");
        assert!(err.contains("dqn-acrobot"), "{err}");
    }

    #[test]
    fn merge_replaces_leaves_and_keeps_siblings() {
        let mut base: toml::Table = toml::from_str("a = 1\n[s]\nmin = 0.1\ncap = 0.5\n").unwrap();
        let over: toml::Table = toml::from_str("s.min = 0.3\n").unwrap();
        merge(&mut base, &over);
        assert_eq!(base["s"]["min"].as_float(), Some(0.3));
        assert_eq!(base["s"]["cap"].as_float(), Some(0.5));
        assert_eq!(base["a"].as_integer(), Some(1));
    }

    #[test]
    fn a_table_with_a_kind_replaces_the_old_one_whole() {
        let mut base: toml::Table =
            toml::from_str("[e]\nkind = \"linear\"\nstart = 1.0\nduration = 5\n").unwrap();
        let over: toml::Table =
            toml::from_str("e = { kind = \"multiplicative\", factor = 0.9 }\n").unwrap();
        merge(&mut base, &over);
        assert_eq!(base["e"].as_table().unwrap().len(), 2);
        assert_eq!(base["e"]["factor"].as_float(), Some(0.9));
    }
}
