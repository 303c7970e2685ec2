//! Saving and loading what was learned, with the metadata that makes it trustworthy.
//!
//! Every file is written to a temporary file in the same folder and renamed into place, so a
//! reader sees the old file or the new one, never half of one. A model file says what it is in
//! its `format` field, so `evaluate --model PATH` can tell a Q-table from a DQN checkpoint and
//! refuse anything else by name.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::tabular::{QConfig, QRunResult, QTable};

/// The `format` of a Q-table file.
pub const Q_TABLE_FORMAT: &str = "cartpole-rl/q-table";
/// The `format` of a DQN checkpoint's metadata file.
pub const DQN_FORMAT: &str = "cartpole-rl/dqn-checkpoint";
/// The version of both file layouts this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;

/// A model file that could not be written or used.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("cannot write '{path}': {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot read '{path}': {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("'{path}' is not a cartpole-rl model: {reason}")]
    Foreign { path: PathBuf, reason: String },
    #[error("'{path}' is damaged: {reason}")]
    Corrupt { path: PathBuf, reason: String },
    #[error("'{path}' has format version {found}; this build reads version {FORMAT_VERSION}")]
    Version { path: PathBuf, found: u32 },
}

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CheckpointError> {
    let err = |source| CheckpointError::Write {
        path: path.to_path_buf(),
        source,
    };
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = path.file_name().ok_or_else(|| {
        err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "the path names no file",
        ))
    })?;
    let tmp = dir.join(format!(
        ".{}.tmp-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(err)
}

/// A Q-table with how it was made: the file `train-q` writes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QTableFile {
    /// Always [`Q_TABLE_FORMAT`].
    pub format: String,
    /// Always [`FORMAT_VERSION`] when written by this build.
    pub format_version: u32,
    /// The crate version that wrote it.
    pub crate_version: String,
    /// The seed of the run.
    pub seed: u64,
    /// The full training configuration.
    pub config: QConfig,
    /// What the run achieved.
    pub result: QRunResult,
    /// The learned table.
    pub table: QTable,
}

impl QTableFile {
    /// Wraps a trained table.
    pub fn new(seed: u64, config: QConfig, result: QRunResult, table: QTable) -> QTableFile {
        QTableFile {
            format: Q_TABLE_FORMAT.to_string(),
            format_version: FORMAT_VERSION,
            crate_version: env!("CARGO_PKG_VERSION").to_string(),
            seed,
            config,
            result,
            table,
        }
    }

    /// Saves as pretty JSON, atomically.
    pub fn save(&self, path: &Path) -> Result<(), CheckpointError> {
        let text = serde_json::to_string_pretty(self).expect("a Q-table file always serialises");
        write_atomic(path, text.as_bytes())
    }

    /// Loads and checks a file written by [`QTableFile::save`].
    pub fn load(path: &Path) -> Result<QTableFile, CheckpointError> {
        let value = read_model_json(path)?;
        check_format(path, &value, Q_TABLE_FORMAT)?;
        let file: QTableFile =
            serde_json::from_value(value).map_err(|e| CheckpointError::Corrupt {
                path: path.to_path_buf(),
                reason: e.to_string(),
            })?;
        if file.table.discretizer().buckets() != file.config.buckets {
            return Err(CheckpointError::Corrupt {
                path: path.to_path_buf(),
                reason: "the table's buckets differ from the config's".to_string(),
            });
        }
        Ok(file)
    }
}

/// What kind of model a path holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelKind {
    QTable,
    Dqn,
}

/// Reads a model's JSON, telling truncated or non-JSON files apart from I/O errors.
pub fn read_model_json(path: &Path) -> Result<serde_json::Value, CheckpointError> {
    let bytes = std::fs::read(path).map_err(|source| CheckpointError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_slice(&bytes).map_err(|e| {
        if e.is_eof() {
            CheckpointError::Corrupt {
                path: path.to_path_buf(),
                reason: format!("the file is truncated ({e})"),
            }
        } else {
            CheckpointError::Foreign {
                path: path.to_path_buf(),
                reason: format!("it is not JSON ({e})"),
            }
        }
    })
}

fn format_of(value: &serde_json::Value) -> Option<&str> {
    value.get("format").and_then(|f| f.as_str())
}

/// Checks a model file's `format` and `format_version` fields.
pub fn check_format(
    path: &Path,
    value: &serde_json::Value,
    expected: &str,
) -> Result<(), CheckpointError> {
    match format_of(value) {
        Some(f) if f == expected => {}
        Some(f) => {
            return Err(CheckpointError::Foreign {
                path: path.to_path_buf(),
                reason: format!("its format is '{f}', expected '{expected}'"),
            });
        }
        None => {
            return Err(CheckpointError::Foreign {
                path: path.to_path_buf(),
                reason: "it has no \"format\" field".to_string(),
            });
        }
    }
    let found = value
        .get("format_version")
        .and_then(|v| v.as_u64())
        .unwrap_or(0);
    if found != u64::from(FORMAT_VERSION) {
        return Err(CheckpointError::Version {
            path: path.to_path_buf(),
            found: found as u32,
        });
    }
    Ok(())
}

/// Tells what a model path holds: a Q-table file, or a DQN checkpoint (its folder or its
/// metadata file).
pub fn detect(path: &Path) -> Result<ModelKind, CheckpointError> {
    if path.is_dir() {
        return Ok(ModelKind::Dqn);
    }
    let value = read_model_json(path)?;
    match format_of(&value) {
        Some(Q_TABLE_FORMAT) => Ok(ModelKind::QTable),
        Some(DQN_FORMAT) => Ok(ModelKind::Dqn),
        Some(other) => Err(CheckpointError::Foreign {
            path: path.to_path_buf(),
            reason: format!(
                "its format '{other}' is neither '{Q_TABLE_FORMAT}' nor '{DQN_FORMAT}'"
            ),
        }),
        None => Err(CheckpointError::Foreign {
            path: path.to_path_buf(),
            reason: "it has no \"format\" field".to_string(),
        }),
    }
}
/// A saved model of either kind, ready to act.
pub struct LoadedModel {
    pub kind: ModelKind,
    /// The environment the model was trained on.
    pub params: crate::env::Params,
    /// Its greedy policy.
    pub policy: Box<dyn crate::eval::Policy>,
}

impl ModelKind {
    /// How the kind is named in output.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::QTable => "Q-table",
            ModelKind::Dqn => "DQN",
        }
    }
}

/// Loads a Q-table file or a DQN checkpoint (folder or metadata file), whichever `path` holds.
/// DQN weights run on the default (flex) backend.
pub fn load_model(path: &Path) -> Result<LoadedModel, CheckpointError> {
    Ok(match detect(path)? {
        ModelKind::QTable => {
            let file = QTableFile::load(path)?;
            LoadedModel {
                kind: ModelKind::QTable,
                params: file.config.env,
                policy: Box::new(file.table),
            }
        }
        ModelKind::Dqn => {
            let device = crate::dqn::config::Backend::Flex.device();
            let loaded = crate::dqn::checkpoint::load(path, &device)?;
            LoadedModel {
                kind: ModelKind::Dqn,
                params: loaded.metadata.config.env,
                policy: Box::new(crate::dqn::GreedyPolicy {
                    network: loaded.network,
                    device,
                }),
            }
        }
    })
}
