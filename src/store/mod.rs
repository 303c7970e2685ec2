//! Writing files so that nothing is ever half-written, and reading model files that say what
//! they are.
//!
//! Every file is written to a temporary file in the same folder and renamed into place, so a
//! reader sees the old file or the new one, never half of one. A model file says what it is in
//! its `format` field, so `evaluate --model PATH` can tell a Q-table from a DQN checkpoint and
//! refuse anything else by name.

pub mod output;
pub mod shipped;
pub mod tensorboard;
pub mod upgrade;

use std::io::Write as _;
use std::path::{Path, PathBuf};

/// The `format` of a Q-table file.
pub const Q_TABLE_FORMAT: &str = "cartpole-rl/q-table";
/// The `format` of a DQN checkpoint's metadata file.
pub const DQN_FORMAT: &str = "cartpole-rl/dqn-checkpoint";
/// The version of both file layouts this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;

/// A file or folder that could not be written: its full path and the system's reason. Every
/// file the tool writes reports its failures as this.
#[derive(Debug, thiserror::Error)]
#[error("cannot write '{path}': {source}")]
pub struct WriteError {
    pub path: PathBuf,
    pub source: std::io::Error,
}

impl WriteError {
    /// The error for `path`, as `map_err(WriteError::at(path))` makes it.
    pub fn at(path: &Path) -> impl FnOnce(std::io::Error) -> WriteError + '_ {
        move |source| WriteError {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Creates `path` and the folders above it.
pub fn create_dir_all(path: &Path) -> Result<(), WriteError> {
    std::fs::create_dir_all(path).map_err(WriteError::at(path))
}

/// A model file that could not be written or used.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error(transparent)]
    Write(#[from] WriteError),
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

/// FNV-1a, 64-bit: the checksum of checkpoint weights and the fingerprint of a sharded sweep,
/// stable across builds and platforms (unlike std's hasher).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let err = |source| WriteError {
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
    // Unique per process, thread and call, so that writers sharing a folder (the threads of a
    // sweep, or shards on other hosts writing one results folder) never share a temporary file.
    static CALLS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let tmp = dir.join(format!(
        ".{}.tmp-{}-{call}-{nanos}",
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

/// Reads a model's JSON, telling truncated or non-JSON files apart from I/O errors.
pub fn read_model_json(path: &Path) -> Result<serde_json::Value, CheckpointError> {
    let bytes = shipped::read(path).map_err(|source| CheckpointError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_model_json(&bytes, path)
}

/// Parses a model's JSON read from `path` (named in errors).
pub fn parse_model_json(bytes: &[u8], path: &Path) -> Result<serde_json::Value, CheckpointError> {
    serde_json::from_slice(bytes).map_err(|e| {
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

pub fn format_of(value: &serde_json::Value) -> Option<&str> {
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
