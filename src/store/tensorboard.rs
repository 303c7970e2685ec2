//! TensorBoard event files: scalars as TensorBoard's own writers record them, so that
//! `tensorboard --logdir` (or any reader of its format) shows a run.
//!
//! A file is a sequence of TFRecords, each `length (u64, little-endian)`, the masked CRC-32C of
//! those 8 bytes, the data, and the masked CRC-32C of the data; the data is an `Event` protocol
//! buffer (`tensorboard/compat/proto/event.proto`), of which the first carries the file version
//! and the others a `Summary` of `simple_value` scalars. A run folder holds one file, created by
//! the run and appended to when it resumes: a resumed run first records a restart (status START) at
//! the first step it can record, and TensorBoard drops what earlier processes recorded from
//! that step on (what a process killed after its last checkpoint recorded), which the resumed
//! run records again.

use std::io::{Seek as _, Write as _};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use prost::Message as _;

use super::WriteError;

/// What an event file's name starts with; TensorBoard reads the files whose names contain
/// `tfevents`.
pub const FILE_PREFIX: &str = "events.out.tfevents.";

/// The file version TensorBoard's writers put in a file's first event.
const FILE_VERSION: &str = "brain.Event:2";

#[derive(Clone, PartialEq, prost::Message)]
struct Event {
    #[prost(double, tag = "1")]
    wall_time: f64,
    #[prost(int64, tag = "2")]
    step: i64,
    #[prost(string, optional, tag = "3")]
    file_version: Option<String>,
    #[prost(message, optional, tag = "5")]
    summary: Option<Summary>,
    /// Tag 7: 6 is the deprecated `LogMessage`.
    #[prost(message, optional, tag = "7")]
    restart: Option<Restart>,
}

#[derive(Clone, PartialEq, prost::Message)]
struct Summary {
    #[prost(message, repeated, tag = "1")]
    value: Vec<Value>,
}

#[derive(Clone, PartialEq, prost::Message)]
struct Value {
    #[prost(string, tag = "1")]
    tag: String,
    #[prost(float, optional, tag = "2")]
    simple_value: Option<f32>,
}

/// The proto's log of a writer's status; a START tells readers the writer restarted there.
#[derive(Clone, PartialEq, prost::Message)]
struct Restart {
    /// 1 is START.
    #[prost(int32, tag = "1")]
    status: i32,
}

const START: i32 = 1;

/// CRC-32C masked as TFRecord stores it.
fn masked_crc(data: &[u8]) -> u32 {
    let crc = crc32c::crc32c(data);
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// One TFRecord around `data`.
fn record(data: &[u8]) -> Vec<u8> {
    let len = (data.len() as u64).to_le_bytes();
    let mut out = Vec::with_capacity(data.len() + 16);
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc(&len).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked_crc(data).to_le_bytes());
    out
}

/// The length of the whole records at the start of `bytes`: where a file cut short in the
/// middle of a record (a process killed while writing) is cut back to.
fn whole_records(bytes: &[u8]) -> usize {
    let mut at = 0;
    while bytes.len() - at >= 12 {
        let len_bytes: [u8; 8] = bytes[at..at + 8].try_into().expect("8 bytes");
        let crc = u32::from_le_bytes(bytes[at + 8..at + 12].try_into().expect("4 bytes"));
        if masked_crc(&len_bytes) != crc {
            break;
        }
        let Some(end) = usize::try_from(u64::from_le_bytes(len_bytes))
            .ok()
            .and_then(|len| (at + 12).checked_add(len))
            .and_then(|end| end.checked_add(4))
            .filter(|&end| end <= bytes.len())
        else {
            break;
        };
        let data = &bytes[at + 12..end - 4];
        let crc = u32::from_le_bytes(bytes[end - 4..end].try_into().expect("4 bytes"));
        if masked_crc(data) != crc {
            break;
        }
        at = end;
    }
    at
}

fn now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// The machine's name, as TensorBoard's writers put it in a file's name.
fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .or_else(|| std::env::var("COMPUTERNAME").ok())
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty() && !h.contains(['/', '\\']))
        .unwrap_or_else(|| "localhost".into())
}

/// The event files in `dir`, by name.
pub fn files_in(dir: &Path) -> Vec<PathBuf> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(FILE_PREFIX))
        .map(|e| e.path())
        .collect();
    found.sort();
    found
}

/// An open event file.
pub struct EventWriter {
    path: PathBuf,
    file: std::fs::File,
}

impl EventWriter {
    /// Opens the run's event file in `dir`: the one already there (cut back to its last whole
    /// record), or a new one. `resumed_at`: the first step a resumed run can record, written as
    /// a restart (status START) so that TensorBoard drops the points earlier processes recorded at
    /// that step or later.
    pub fn open(dir: &Path, resumed_at: Option<u64>) -> Result<EventWriter, WriteError> {
        static FILES: AtomicU64 = AtomicU64::new(0);
        let mut writer = match files_in(dir).pop() {
            Some(path) => {
                let mut file = std::fs::OpenOptions::new()
                    .read(true)
                    .write(true)
                    .open(&path)
                    .map_err(WriteError::at(&path))?;
                let bytes = std::fs::read(&path).map_err(WriteError::at(&path))?;
                let keep = whole_records(&bytes) as u64;
                file.set_len(keep)
                    .and_then(|_| file.seek(std::io::SeekFrom::Start(keep)))
                    .map_err(WriteError::at(&path))?;
                EventWriter { path, file }
            }
            None => {
                let name = format!(
                    "{FILE_PREFIX}{:010}.{}.{}.{}",
                    now() as u64,
                    host(),
                    std::process::id(),
                    FILES.fetch_add(1, Ordering::Relaxed)
                );
                let path = dir.join(name);
                let file = std::fs::OpenOptions::new()
                    .create_new(true)
                    .write(true)
                    .open(&path)
                    .map_err(WriteError::at(&path))?;
                let mut writer = EventWriter { path, file };
                writer.write(&Event {
                    wall_time: now(),
                    file_version: Some(FILE_VERSION.into()),
                    ..Event::default()
                })?;
                writer
            }
        };
        if let Some(step) = resumed_at {
            writer.write(&Event {
                wall_time: now(),
                step: step as i64,
                restart: Some(Restart { status: START }),
                ..Event::default()
            })?;
        }
        Ok(writer)
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Records `values` (tag, value) at `step` as one event, written through to the file.
    pub fn scalars(&mut self, step: u64, values: &[(&str, f64)]) -> Result<(), WriteError> {
        let summary = Summary {
            value: values
                .iter()
                .map(|&(tag, v)| Value {
                    tag: tag.into(),
                    simple_value: Some(v as f32),
                })
                .collect(),
        };
        self.write(&Event {
            wall_time: now(),
            step: step as i64,
            summary: Some(summary),
            ..Event::default()
        })
    }

    fn write(&mut self, event: &Event) -> Result<(), WriteError> {
        self.file
            .write_all(&record(&event.encode_to_vec()))
            .map_err(WriteError::at(&self.path))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The events of a file, decoded.
    fn events(path: &Path) -> Vec<Event> {
        let bytes = std::fs::read(path).unwrap();
        assert_eq!(whole_records(&bytes), bytes.len(), "every record whole");
        let mut at = 0;
        let mut out = Vec::new();
        while at < bytes.len() {
            let len = u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap()) as usize;
            out.push(Event::decode(&bytes[at + 12..at + 12 + len]).unwrap());
            at += 16 + len;
        }
        out
    }

    #[test]
    fn the_masked_crc_is_tfrecords() {
        // Values of TensorBoard's own masked_crc32c (tensorboard 2.22,
        // tensorboard.compat.tensorflow_stub.pywrap_tensorflow).
        assert_eq!(masked_crc(b"a"), 0x28e4_6e78);
        assert_eq!(masked_crc(&24u64.to_le_bytes()), 0x224b_7fa3);
    }

    #[test]
    fn a_file_starts_with_its_version_and_resumes_in_place() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = EventWriter::open(dir.path(), None).unwrap();
        w.scalars(10, &[("rollout/ep_rew_mean", 12.5), ("time/fps", 1000.0)])
            .unwrap();
        let path = w.path().to_path_buf();
        drop(w);
        // A record cut short, as a killed process leaves it, is dropped on opening.
        let mut bytes = std::fs::read(&path).unwrap();
        let whole = bytes.len();
        bytes.extend_from_slice(&record(b"torn")[..9]);
        std::fs::write(&path, &bytes).unwrap();
        let mut w = EventWriter::open(dir.path(), Some(5)).unwrap();
        assert_eq!(w.path(), path, "the same file goes on");
        w.scalars(6, &[("rollout/ep_rew_mean", 3.0)]).unwrap();
        assert!(std::fs::metadata(&path).unwrap().len() > whole as u64);
        let events = events(&path);
        assert_eq!(events.len(), 4);
        assert_eq!(events[0].file_version.as_deref(), Some(FILE_VERSION));
        let first = events[1].summary.as_ref().unwrap();
        assert_eq!(events[1].step, 10);
        assert_eq!(first.value[0].tag, "rollout/ep_rew_mean");
        assert_eq!(first.value[0].simple_value, Some(12.5));
        assert_eq!(first.value[1].simple_value, Some(1000.0));
        assert_eq!(events[2].restart.as_ref().unwrap().status, START);
        assert_eq!(events[2].step, 5);
        assert_eq!(events[3].step, 6);
        assert_eq!(files_in(dir.path()), vec![path]);
    }
}
