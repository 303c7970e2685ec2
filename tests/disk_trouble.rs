//! Full and read-only disks: a clear error, and the previous result left intact.
//!
//! These mount small tmpfs file systems, which needs root, so a plain `cargo test` skips them;
//! `.ci/run` runs them (`cargo test --release --test disk_trouble -- --ignored`).

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use assert_cmd::Command;
use predicates::prelude::*;

use cartpole_rl::learners::dqn::resume;
use cartpole_rl::learners::dqn::train::{self, TrainOptions};

/// A tmpfs of `size` mounted on a fresh folder, unmounted when dropped.
struct Mount {
    _dir: tempfile::TempDir,
    path: PathBuf,
}

impl Mount {
    fn new(size: &str) -> Mount {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("disk");
        std::fs::create_dir(&path).unwrap();
        let status = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&path)
            .status()
            .expect("running mount");
        assert!(status.success(), "mounting a tmpfs needs root");
        Mount { _dir: dir, path }
    }

    /// Fills the file system to the last byte.
    fn fill(&self) {
        let mut f = std::fs::File::create(self.path.join("filler")).unwrap();
        let block = vec![0u8; 4096];
        while f.write_all(&block).is_ok() {}
        while f.write_all(&[0]).is_ok() {}
        let _ = f.sync_all();
    }

    fn remount_read_only(&self) {
        let status = std::process::Command::new("mount")
            .args(["-o", "remount,ro"])
            .arg(&self.path)
            .status()
            .unwrap();
        assert!(status.success());
    }

    /// Every file under the mount, so a test can tell that nothing half-written stayed.
    fn files(&self) -> Vec<String> {
        fn walk(dir: &Path, out: &mut Vec<String>) {
            for e in std::fs::read_dir(dir).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    walk(&p, out);
                } else {
                    out.push(p.display().to_string());
                }
            }
        }
        let mut out = Vec::new();
        walk(&self.path, &mut out);
        out.sort();
        out
    }
}

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount")
            .arg(&self.path)
            .status();
    }
}

fn cartpole() -> Command {
    let mut cmd = Command::cargo_bin("cartpole").unwrap();
    cmd.current_dir(env!("CARGO_MANIFEST_DIR"));
    cmd
}

fn small_q_config(dir: &Path) -> PathBuf {
    let path = dir.join("q.toml");
    std::fs::write(&path, "max_episodes = 20\nbuckets = [1, 1, 3, 3]\n").unwrap();
    path
}

/// A tmpfs of `size` holding a Q-table trained there: the disk, the config, the table's path
/// and its bytes.
fn disk_with_a_q_table(size: &str) -> (Mount, PathBuf, PathBuf, Vec<u8>) {
    let disk = Mount::new(size);
    let config = small_q_config(disk._dir.path());
    let table = disk.path.join("q.json");
    cartpole()
        .args(["train-q", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&table)
        .assert()
        .success();
    let before = std::fs::read(&table).unwrap();
    (disk, config, table, before)
}

/// `train-q --overwrite` of `table` fails, saying it cannot write and why (`os_reason`).
fn retraining_fails_with(config: &Path, table: &Path, os_reason: &str) {
    cartpole()
        .args(["train-q", "--overwrite", "--seed", "1", "--config"])
        .arg(config)
        .arg("--out")
        .arg(table)
        .assert()
        .failure()
        .stderr(predicate::str::contains("cannot write"))
        .stderr(predicate::str::contains(os_reason));
}

const TINY: &str = "total_timesteps = 1200\nlearning_starts = 200\ntrain_frequency = 100\n\
gradient_steps = 8\nbuffer_size = 2000\neval_interval = 600\neval_episodes = 5\n\
checkpoint_interval = 600\n[network]\nhidden = [24, 24]\n";

#[test]
#[ignore = "mounts a tmpfs (root); run by .ci/run"]
fn a_full_disk_refuses_the_new_q_table_and_keeps_the_old_one() {
    let (disk, config, table, before) = disk_with_a_q_table("256k");
    disk.fill();
    let files = disk.files();
    retraining_fails_with(&config, &table, "No space left on device");
    assert_eq!(std::fs::read(&table).unwrap(), before);
    assert_eq!(disk.files(), files, "nothing half-written is left behind");
}

#[test]
#[ignore = "mounts a tmpfs (root); run by .ci/run"]
fn a_full_disk_stops_a_checkpoint_and_keeps_the_previous_one() {
    let disk = Mount::new("2m");
    let out = disk.path.join("run");
    let config: cartpole_rl::learners::dqn::config::DqnConfig =
        cartpole_rl::config::from_toml_str(TINY, Path::new("tiny.toml")).unwrap();
    let options = TrainOptions {
        out: Some(out.clone()),
        ..TrainOptions::default()
    };
    train::train(&config, 3, &options, &mut |_| {}).unwrap();
    let last = out.join("last/checkpoint.json");
    let before = std::fs::read(&last).unwrap();
    disk.fill();
    let files = disk.files();
    // Stopped at once, the resumed run only saves its last checkpoint: on a full disk that
    // fails, and the one there stays whole.
    let stop = AtomicBool::new(true);
    let options = TrainOptions {
        out: Some(out.clone()),
        stop: Some(&stop),
        ..TrainOptions::default()
    };
    let err = resume::resume(&out, Some(1800), &options, &mut |_| {}).unwrap_err();
    let message = err.to_string();
    assert!(
        message.contains("cannot write") && message.contains("No space left on device"),
        "{message}"
    );
    assert_eq!(std::fs::read(&last).unwrap(), before);
    assert_eq!(disk.files(), files, "nothing half-written is left behind");
    cartpole()
        .args(["evaluate", "--episodes", "2", "--model"])
        .arg(out.join("last"))
        .assert()
        .success();
    // The command line says it as clearly, from its lock on.
    cartpole()
        .args(["train-dqn", "--total-timesteps", "1800", "--resume"])
        .arg(&out)
        .assert()
        .failure()
        .stderr(predicate::str::contains("No space left on device"));
    assert_eq!(std::fs::read(&last).unwrap(), before);
}

#[test]
#[ignore = "mounts a tmpfs (root); run by .ci/run"]
fn a_read_only_folder_refuses_writes_and_keeps_what_it_holds() {
    let (disk, config, table, before) = disk_with_a_q_table("1m");
    disk.remount_read_only();
    retraining_fails_with(&config, &table, "Read-only file system");
    assert_eq!(std::fs::read(&table).unwrap(), before);
    cartpole()
        .args(["train-dqn", "--total-timesteps", "600", "--out"])
        .arg(disk.path.join("run"))
        .assert()
        .failure()
        .stderr(predicate::str::contains("Read-only file system"));
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/q-table.json");
    cartpole()
        .args(["plot-policy", "--cells", "4", "--model"])
        .arg(&model)
        .arg("--out")
        .arg(disk.path.join("map.svg"))
        .assert()
        .failure()
        .stderr(predicate::str::contains("Read-only file system"));
}
