//! The Q-table file that `train-q` writes: the table with the config, seed and result that
//! made it.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{QConfig, QRunResult, QTable};
use crate::store::{
    CheckpointError, FORMAT_VERSION, Q_TABLE_FORMAT, check_format, parse_model_json, write_atomic,
};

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
        Ok(write_atomic(path, text.as_bytes())?)
    }

    /// Loads and checks a file written by [`QTableFile::save`].
    pub fn load(path: &Path) -> Result<QTableFile, CheckpointError> {
        let bytes = crate::store::shipped::read(path).map_err(|source| CheckpointError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        QTableFile::from_slice(&bytes, path)
    }

    /// Parses and checks the bytes of a Q-table file read from `path` (named in errors).
    pub fn from_slice(bytes: &[u8], path: &Path) -> Result<QTableFile, CheckpointError> {
        let mut value = parse_model_json(bytes, path)?;
        check_format(path, &value, Q_TABLE_FORMAT)?;
        crate::store::upgrade::q_table_file(&mut value);
        let file: QTableFile =
            serde_json::from_value(value).map_err(|e| CheckpointError::Corrupt {
                path: path.to_path_buf(),
                reason: e.to_string(),
            })?;
        if let Err(e) = file.config.validate() {
            return Err(CheckpointError::Corrupt {
                path: path.to_path_buf(),
                reason: format!("its config is not valid: {e}"),
            });
        }
        if file.table.discretizer().buckets() != file.config.buckets {
            return Err(CheckpointError::Corrupt {
                path: path.to_path_buf(),
                reason: "the table's buckets differ from the config's".to_string(),
            });
        }
        if file.table.actions() != file.config.env.actions() {
            return Err(CheckpointError::Corrupt {
                path: path.to_path_buf(),
                reason: format!(
                    "the table has {} actions but task {} has {}",
                    file.table.actions(),
                    file.config.env.name(),
                    file.config.env.actions()
                ),
            });
        }
        Ok(file)
    }
}
