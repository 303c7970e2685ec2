//! What the CLI tests share: the binary run from the repository root, its JSON output, and a
//! refusal with its reason.
#![allow(dead_code)] // each test crate uses its own part of this

use assert_cmd::Command;
use predicates::prelude::*;

/// The `cartpole` binary, run from the repository root.
pub fn cartpole() -> Command {
    let mut cmd = Command::cargo_bin("cartpole").unwrap();
    cmd.current_dir(env!("CARGO_MANIFEST_DIR"));
    cmd
}

/// The JSON a successful command prints with `--json`.
pub fn json_of(args: &[&str]) -> serde_json::Value {
    let out = cartpole().args(args).arg("--json").output().unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The command fails, says `message`, and does not panic.
pub fn refused(args: &[&str], message: &str) {
    cartpole()
        .args(args)
        .assert()
        .failure()
        .stderr(predicate::str::contains(message))
        .stderr(predicate::str::contains("panicked").not());
}

/// A sweep report (`--json` of `sweep` or `sweep-report`) without what depends on the clock
/// and on how the runs were spread: threads, wall times, shards.
pub fn without_timing(mut report: serde_json::Value) -> serde_json::Value {
    let top = report.as_object_mut().unwrap();
    for key in ["threads", "wall_seconds", "shards"] {
        top.remove(key);
    }
    for list in ["variants", "runs"] {
        for row in top[list].as_array_mut().unwrap() {
            row.as_object_mut().unwrap().remove("wall_seconds");
        }
    }
    report
}

/// A sweep's markdown with the wall-time column and the line of threads and seconds left out.
pub fn table_without_timing(markdown: &str) -> String {
    markdown
        .lines()
        .filter(|l| !l.contains(" s in all") && !l.contains(" s from the first shard"))
        .map(|l| {
            let mut cells: Vec<&str> = l.split('|').collect();
            if cells.len() > 7 {
                cells.remove(6);
            }
            cells.join("|")
        })
        .collect::<Vec<_>>()
        .join("\n")
}
