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
