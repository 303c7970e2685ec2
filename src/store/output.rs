//! What a command may write: an earlier result is never replaced without `--overwrite`, and a
//! run folder in use by a live run is never shared.
//!
//! One convention for every command: an output file that exists, or an output folder that holds
//! anything, is refused with a hint (another path, `--resume` where a run can go on, or
//! `--overwrite`); with `--overwrite` the command replaces what it writes. A training takes a
//! lock on its folder (`.cartpole-rl.lock`, naming the process, its host and its start), so a
//! second training into the same folder is refused while the first lives; a lock left by a
//! killed run is recognised as stale (its process is gone, or is another process with the same
//! id) and taken over with a message.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The lock file's name inside a run folder.
pub const LOCK_FILE: &str = ".cartpole-rl.lock";

/// An output that may not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("'{path}' exists already; write to another path, or pass --overwrite to replace it")]
    FileExists { path: PathBuf },
    #[error(
        "'{path}' holds an earlier result ({found}); write to another folder{resume}, or pass --overwrite to replace it"
    )]
    FolderInUse {
        path: PathBuf,
        found: String,
        resume: String,
    },
    #[error(
        "'{path}' is in use by a live run (process {pid} on {host}, holding it for {held_seconds} s); wait for it to end, or write to another folder{remote}"
    )]
    Locked {
        path: PathBuf,
        pid: u32,
        host: String,
        held_seconds: u64,
        remote: String,
    },
    #[error("cannot use '{path}': {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> OutputError + '_ {
    move |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Refuses an output file that exists, unless `overwrite`.
pub fn check_file(path: &Path, overwrite: bool) -> Result<(), OutputError> {
    if !overwrite && path.symlink_metadata().is_ok() {
        return Err(OutputError::FileExists {
            path: path.to_path_buf(),
        });
    }
    Ok(())
}

/// Refuses an output folder that holds anything but a lock, unless `overwrite`; the message
/// adds a `--resume` hint when the folder holds a run that can go on.
pub fn check_folder(dir: &Path, overwrite: bool) -> Result<(), OutputError> {
    if overwrite {
        return Ok(());
    }
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotADirectory => {
            return Err(OutputError::FileExists {
                path: dir.to_path_buf(),
            });
        }
        Err(e) => return Err(io(dir)(e)),
    };
    let mut names: Vec<String> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        // The lock, and the private file a lock is linked from (left if a run died between).
        .filter(|n| !n.starts_with(LOCK_FILE))
        .collect();
    if names.is_empty() {
        return Ok(());
    }
    names.sort();
    // Only a run whose last checkpoint keeps its training state (a DQN's, a policy-gradient
    // run's) can be resumed.
    let resumable = std::fs::read(dir.join("last").join("checkpoint.json"))
        .ok()
        .and_then(|bytes| serde_json::from_slice::<serde_json::Value>(&bytes).ok())
        .is_some_and(|meta| meta["train_state"].is_string());
    let resume = if resumable {
        format!(", continue it with --resume {}", dir.display())
    } else {
        String::new()
    };
    let shown = names.len().min(4);
    let mut found = names[..shown].join(", ");
    if names.len() > shown {
        found.push_str(&format!(" and {} more", names.len() - shown));
    }
    Err(OutputError::FolderInUse {
        path: dir.to_path_buf(),
        found,
        resume,
    })
}

/// Who holds a lock.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
struct Holder {
    pid: u32,
    host: String,
    /// The process's start time in clock ticks since boot (Linux), which tells a live holder
    /// from a later process that was given the same id.
    process_start: Option<u64>,
    /// Seconds since the Unix epoch when the lock was taken.
    since: u64,
}

impl Holder {
    fn me() -> Holder {
        let pid = std::process::id();
        Holder {
            pid,
            host: host_name(),
            process_start: process_start(pid),
            since: unix_seconds(),
        }
    }

    /// Whether the holder is certainly gone: on this host, and no process with its id and start
    /// time exists. A holder on another host, or where processes cannot be inspected, is taken
    /// to be alive.
    fn is_gone(&self) -> bool {
        if self.host != host_name() || !Path::new("/proc/self/stat").exists() {
            return false;
        }
        match process_start(self.pid) {
            None => true,
            Some(start) => self.process_start.is_some_and(|s| s != start),
        }
    }
}

/// Seconds since the Unix epoch.
fn unix_seconds() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// This machine's name.
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "unknown".to_string())
}

/// Field 22 of `/proc/PID/stat`: when the process started, in clock ticks since boot.
fn process_start(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) is in parentheses and may hold spaces: count after it.
    let rest = &stat[stat.rfind(')')? + 1..];
    rest.split_whitespace().nth(19)?.parse().ok()
}

/// A run folder's lock, released when dropped. Folders that taking the lock created and that
/// are still empty then (a command refused after it took the lock) are removed with it, so a
/// refusal leaves nothing behind.
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
    holder: Holder,
    /// The outermost folder the lock created, if it created any.
    created: Option<PathBuf>,
}

impl Drop for RunLock {
    fn drop(&mut self) {
        // Only our own: never remove a lock that another run took over.
        if read_holder(&self.path).is_some_and(|h| h == self.holder) {
            let _ = std::fs::remove_file(&self.path);
        }
        if let (Some(top), Some(dir)) = (&self.created, self.path.parent()) {
            remove_empty(dir, top);
        }
    }
}

/// Removes `dir` and its parents up to `top` while they are empty (inner folder first).
fn remove_empty(dir: &Path, top: &Path) {
    let mut d = Some(dir);
    while let Some(p) = d {
        if std::fs::remove_dir(p).is_err() || p == top {
            break;
        }
        d = p.parent();
    }
}

/// The outermost of `dir` and its parents that does not exist yet, if any does not.
fn first_missing(dir: &Path) -> Option<PathBuf> {
    let mut missing = None;
    let mut d = Some(dir);
    while let Some(p) = d {
        if p.as_os_str().is_empty() || p.symlink_metadata().is_ok() {
            break;
        }
        missing = Some(p.to_path_buf());
        d = p.parent();
    }
    missing
}

fn read_holder(path: &Path) -> Option<Holder> {
    serde_json::from_slice(&std::fs::read(path).ok()?).ok()
}

/// Claims output folder `dir` for a run: refuses an earlier result there (unless `overwrite`,
/// as [`check_folder`]), takes its lock ([`lock`]), and checks again under the lock, since
/// another run may have written there between the two.
pub fn claim_folder(
    dir: &Path,
    overwrite: bool,
    on_stale: &mut dyn FnMut(&str),
) -> Result<RunLock, OutputError> {
    check_folder(dir, overwrite)?;
    let lock = lock(dir, on_stale)?;
    check_folder(dir, overwrite)?;
    Ok(lock)
}

/// Takes the lock of run folder `dir` (creating the folder), or says who holds it. A stale lock
/// is taken over, and `on_stale` hears about it.
pub fn lock(dir: &Path, on_stale: &mut dyn FnMut(&str)) -> Result<RunLock, OutputError> {
    let created = first_missing(dir);
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let path = dir.join(LOCK_FILE);
    let holder = Holder::me();
    // Written whole to a private file, then linked into place: the link fails if a lock
    // exists, so exactly one of two racing runs gets it and no reader sees half a lock.
    let tmp = dir.join(format!("{LOCK_FILE}.{}", holder.pid));
    let bytes = serde_json::to_vec(&holder).expect("plain data serializes");
    std::fs::write(&tmp, bytes).map_err(io(&tmp))?;
    let result = (|| {
        for _ in 0..3 {
            match std::fs::hard_link(&tmp, &path) {
                Ok(()) => {
                    return Ok(RunLock {
                        path: path.clone(),
                        holder: holder.clone(),
                        created: created.clone(),
                    });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                Err(e) => return Err(io(&path)(e)),
            }
            match read_holder(&path) {
                Some(other) if !other.is_gone() => {
                    let remote = if other.host == host_name() {
                        String::new()
                    } else {
                        format!(" (if no run is using it, delete '{}')", path.display())
                    };
                    return Err(OutputError::Locked {
                        path: dir.to_path_buf(),
                        pid: other.pid,
                        host: other.host,
                        held_seconds: unix_seconds().saturating_sub(other.since),
                        remote,
                    });
                }
                Some(other) => on_stale(&format!(
                    "taking over the stale lock of '{}': process {} on {} is no longer running",
                    dir.display(),
                    other.pid,
                    other.host
                )),
                None => on_stale(&format!(
                    "taking over the unreadable lock file '{}'",
                    path.display()
                )),
            }
            match std::fs::remove_file(&path) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(io(&path)(e)),
            }
        }
        Err(io(&path)(std::io::Error::other(
            "other runs kept taking the lock; try again",
        )))
    })();
    let _ = std::fs::remove_file(&tmp);
    if result.is_err()
        && let Some(top) = &created
    {
        remove_empty(dir, top);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_a_folder_is_refused_while_the_first_is_held() {
        let dir = tempfile::tempdir().unwrap();
        let first = lock(dir.path(), &mut |_| panic!("not stale")).unwrap();
        let err = lock(dir.path(), &mut |_| panic!("not stale")).unwrap_err();
        assert!(matches!(err, OutputError::Locked { .. }), "{err}");
        drop(first);
        assert!(!dir.path().join(LOCK_FILE).exists());
        lock(dir.path(), &mut |_| panic!("not stale")).unwrap();
    }

    #[test]
    fn the_folders_a_lock_made_go_with_it_when_they_are_still_empty() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("runs/new");
        drop(lock(&run, &mut |_| panic!("not stale")).unwrap());
        assert!(
            !dir.path().join("runs").exists(),
            "an empty folder was left"
        );
        let held = lock(&run, &mut |_| panic!("not stale")).unwrap();
        std::fs::write(run.join("metrics.jsonl"), b"").unwrap();
        drop(held);
        assert!(run.join("metrics.jsonl").is_file());
        assert!(!run.join(LOCK_FILE).exists());
        // A folder that was there before stays, empty or not.
        let existing = dir.path().join("existing");
        std::fs::create_dir(&existing).unwrap();
        drop(lock(&existing, &mut |_| panic!("not stale")).unwrap());
        assert!(existing.is_dir());
    }

    #[test]
    fn a_lock_whose_process_is_gone_is_taken_over_with_a_message() {
        let dir = tempfile::tempdir().unwrap();
        // A process that has exited: its id names no process with its start time.
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let pid = child.id();
        let start = process_start(pid);
        child.wait().unwrap();
        let dead = Holder {
            pid,
            host: host_name(),
            process_start: start.or(Some(0)),
            since: 0,
        };
        std::fs::write(
            dir.path().join(LOCK_FILE),
            serde_json::to_vec(&dead).unwrap(),
        )
        .unwrap();
        let mut heard = Vec::new();
        let held = lock(dir.path(), &mut |m| heard.push(m.to_string())).unwrap();
        assert_eq!(heard.len(), 1);
        assert!(heard[0].contains("no longer running"), "{heard:?}");
        assert_eq!(
            read_holder(&dir.path().join(LOCK_FILE)),
            Some(held.holder.clone())
        );
    }

    #[test]
    fn a_folder_with_results_is_refused_and_an_empty_one_is_not() {
        let dir = tempfile::tempdir().unwrap();
        check_folder(&dir.path().join("new"), false).unwrap();
        check_folder(dir.path(), false).unwrap();
        std::fs::write(dir.path().join(LOCK_FILE), b"{}").unwrap();
        check_folder(dir.path(), false).unwrap();
        std::fs::write(dir.path().join("metrics.jsonl"), b"").unwrap();
        let err = check_folder(dir.path(), false).unwrap_err().to_string();
        assert!(
            err.contains("metrics.jsonl") && err.contains("--overwrite"),
            "{err}"
        );
        check_folder(dir.path(), true).unwrap();
        let file = dir.path().join("metrics.jsonl");
        assert!(check_file(&file, false).is_err());
        check_file(&file, true).unwrap();
    }

    #[test]
    fn claiming_a_folder_refuses_an_earlier_result_and_locks_a_new_one() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run");
        let held = claim_folder(&out, false, &mut |_| {}).unwrap();
        assert!(out.join(LOCK_FILE).is_file());
        assert!(matches!(
            claim_folder(&out, true, &mut |_| {}),
            Err(OutputError::Locked { .. })
        ));
        drop(held);
        assert!(
            !out.exists(),
            "the lock and the empty folder it made are gone"
        );
        std::fs::create_dir(&out).unwrap();
        std::fs::write(out.join("metrics.jsonl"), b"").unwrap();
        assert!(matches!(
            claim_folder(&out, false, &mut |_| {}),
            Err(OutputError::FolderInUse { .. })
        ));
        assert!(!out.join(LOCK_FILE).exists(), "a refusal takes no lock");
        claim_folder(&out, true, &mut |_| {}).unwrap();
    }
}
