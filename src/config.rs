//! TOML configuration files: read with defaults for missing keys, unknown keys refused, and
//! every error naming the file and the key.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// A configuration file that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config '{path}': {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("config '{path}' is not valid: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("config '{path}': {message}")]
    Invalid { path: PathBuf, message: String },
}

/// Reads a TOML file into a value.
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    from_toml_str(&text, path)
}

/// Parses TOML text (from `path`, named in errors) into a value.
pub fn from_toml_str<T: DeserializeOwned>(text: &str, path: &Path) -> Result<T, ConfigError> {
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
