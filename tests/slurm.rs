//! The sharded sweep on a real Slurm cluster: a single-node cluster started on this machine by
//! `scripts/slurm/local-cluster.sh`, a small sweep submitted as a job array of three tasks
//! through `scripts/slurm/sweep-array.sh`, and its report compared with the local sweep's.
//!
//! It needs root and Debian's `slurm-wlm` and `munge`, so a plain `cargo test` skips it;
//! `.ci/run` installs them and runs `cargo test --release --test slurm -- --ignored`.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use common::{json_of, without_timing};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");
/// A fixed folder, so that a cluster left running by a killed test is stopped by the next.
const CLUSTER_DIR: &str = "/tmp/cartpole-rl-slurm-test";

/// `scripts/slurm/local-cluster.sh ACTION` on the test's folder.
fn cluster_script(action: &str) -> Command {
    let mut cmd = Command::new(Path::new(ROOT).join("scripts/slurm/local-cluster.sh"));
    cmd.args([action, CLUSTER_DIR]);
    cmd
}

/// The local cluster, stopped when dropped (also when the test fails).
struct Cluster;

impl Cluster {
    fn start() -> Cluster {
        let out = cluster_script("start").output().unwrap();
        assert!(
            out.status.success(),
            "the local cluster did not start: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        Cluster
    }

    fn conf() -> PathBuf {
        Path::new(CLUSTER_DIR).join("slurm.conf")
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = cluster_script("stop").status();
    }
}

#[test]
#[ignore = "needs root and slurm-wlm + munge: .ci/run runs it with --ignored"]
fn a_sweep_run_as_a_slurm_job_array_reports_the_local_sweeps_table() {
    let work = tempfile::tempdir().unwrap();
    let sweep = work.path().join("sweep.toml");
    std::fs::write(
        &sweep,
        format!(
            "title = \"through Slurm\"\nlearner = \"q-learning\"\nseeds = \"0..6\"\n\
             base = \"{ROOT}/configs/qlearning.toml\"\n\
             [[variant]]\nlabel = \"report's settings\"\n\
             [[variant]]\nlabel = \"min learning rate 0.3\"\nset = {{ learning_rate.min = 0.3 }}\n\
             [[variant]]\nlabel = \"(3,3,6,3) buckets\"\nset = {{ buckets = [3, 3, 6, 3] }}\n"
        ),
    )
    .unwrap();
    let results = work.path().join("results");
    let _cluster = Cluster::start();
    let mut submit = assert_cmd::Command::new("sbatch");
    submit
        .env("SLURM_CONF", Cluster::conf())
        .env("CARTPOLE", env!("CARGO_BIN_EXE_cartpole"))
        .current_dir(work.path())
        .args(["--wait", "--array=1-3", "--cpus-per-task=1", "--export=ALL"])
        .arg(format!("--output={}/task-%a.out", work.path().display()))
        .arg(Path::new(ROOT).join("scripts/slurm/sweep-array.sh"))
        .arg(&sweep)
        .arg(&results)
        .timeout(Duration::from_secs(300));
    let out = submit.output().unwrap();
    let logs: String = (1..=3)
        .map(|k| {
            std::fs::read_to_string(work.path().join(format!("task-{k}.out"))).unwrap_or_default()
        })
        .collect();
    assert!(
        out.status.success(),
        "the array job failed: {}{}\n{logs}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    for k in 1..=3 {
        assert!(
            logs.contains(&format!("shard {k}/3: trained 6 runs")),
            "{logs}"
        );
    }
    let sharded = json_of(&["sweep-report", results.to_str().unwrap()]);
    assert_eq!(sharded["shards"].as_array().unwrap().len(), 3);
    let local = json_of(&["sweep", sweep.to_str().unwrap()]);
    assert_eq!(without_timing(sharded), without_timing(local));
}
