//! Sharded sweeps: `sweep FILE --shard K/N --results DIR` and `sweep-report DIR`. A sweep split
//! into shards reports what the whole sweep reports; an interrupted shard is started again and
//! trains only what is missing; a results folder refuses what is not its own sweep's.

mod common;

use std::path::Path;

use common::{cartpole, json_of, refused, table_without_timing, without_timing};
use predicates::prelude::*;

const SWEEP: &str = "configs/sweep-q-learning-rate.toml";

fn shard(dir: &Path, k: usize, n: usize, seeds: &str) -> assert_cmd::assert::Assert {
    cartpole()
        .args(["sweep", SWEEP, "--seeds", seeds, "--threads", "2"])
        .args(["--shard", &format!("{k}/{n}"), "--results"])
        .arg(dir)
        .assert()
}

/// A DQN sweep of 900 steps per run in `dir` (with its base config): variant "a" the base,
/// "b" with `b_set`, over `seeds`, solved at `threshold`.
fn tiny_dqn_sweep(dir: &Path, threshold: &str, seeds: &str, b_set: &str) -> std::path::PathBuf {
    std::fs::write(
        dir.join("base.toml"),
        format!(
            "total_timesteps = 900\nlearning_starts = 200\ntrain_frequency = 50\ngradient_steps = 4\n\
             buffer_size = 2000\neval_interval = 300\neval_episodes = 5\neval_threshold = {threshold}\n"
        ),
    )
    .unwrap();
    let file = dir.join("sweep.toml");
    std::fs::write(
        &file,
        format!(
            "title = \"tiny\"\nlearner = \"dqn\"\nseeds = \"{seeds}\"\nbase = \"base.toml\"\n\
             [[variant]]\nlabel = \"a\"\nset = {{}}\n\
             [[variant]]\nlabel = \"b\"\nset = {{ {b_set} }}\n"
        ),
    )
    .unwrap();
    file
}

fn report_json(dir: &Path) -> serde_json::Value {
    json_of(&["sweep-report", dir.to_str().unwrap()])
}

#[test]
fn a_sweep_split_three_ways_reports_what_the_whole_sweep_reports() {
    let whole = json_of(&["sweep", SWEEP, "--seeds", "0..8"]);
    let dir = tempfile::tempdir().unwrap();
    let results = dir.path().join("results");
    for k in 1..=3 {
        shard(&results, k, 3, "0..8").success();
    }
    let sharded = report_json(&results);
    assert_eq!(sharded["runs"].as_array().unwrap().len(), 5 * 8);
    assert_eq!(sharded["shards"].as_array().unwrap().len(), 3);
    let trained: u64 = sharded["shards"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["trained"].as_u64().unwrap())
        .sum();
    assert_eq!(trained, 40, "every run is trained by exactly one shard");
    assert_eq!(without_timing(sharded), without_timing(whole));

    // The markdown tables agree too, but for the wall times.
    let text = |args: &[&str]| {
        let out = cartpole().args(args).output().unwrap();
        assert!(out.status.success());
        String::from_utf8(out.stdout).unwrap()
    };
    let whole_md = text(&["sweep", SWEEP, "--seeds", "0..8"]);
    let sharded_md = text(&["sweep-report", results.to_str().unwrap()]);
    assert!(sharded_md.contains("3 shards"), "{sharded_md}");
    assert_eq!(
        table_without_timing(&sharded_md),
        table_without_timing(&whole_md)
    );
    // The last shard to finish prints the table itself.
    let last = cartpole()
        .args([
            "sweep",
            SWEEP,
            "--seeds",
            "0..8",
            "--shard",
            "3/3",
            "--results",
        ])
        .arg(&results)
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&last.stderr).contains("trained 0 runs, skipped 13"));
    assert_eq!(
        table_without_timing(&String::from_utf8(last.stdout).unwrap()),
        table_without_timing(&whole_md)
    );
}

#[test]
fn an_interrupted_shard_is_started_again_and_trains_only_what_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    let results = dir.path().join("r");
    shard(&results, 1, 2, "0..4")
        .success()
        .stdout(predicate::str::contains("10 of 20 runs recorded"));
    refused(
        &["sweep-report", results.to_str().unwrap()],
        "records 10 of the sweep's 20 runs",
    );
    // With --json an unfinished sweep's shard says what it did as JSON.
    let status = json_of(&[
        "sweep",
        SWEEP,
        "--seeds",
        "0..4",
        "--shard",
        "1/2",
        "--results",
        results.to_str().unwrap(),
    ]);
    assert_eq!(status["recorded"], 10);
    assert_eq!(status["total"], 20);
    assert_eq!(status["shard"]["skipped"], 10);
    // As if the shard had been killed before these two runs were written.
    std::fs::remove_file(results.join("runs/0-0.json")).unwrap();
    std::fs::remove_file(results.join("runs/4-2.json")).unwrap();
    shard(&results, 1, 2, "0..4")
        .success()
        .stderr(predicate::str::contains("trained 2 runs, skipped 8"));
    shard(&results, 2, 2, "0..4")
        .success()
        .stdout(predicate::str::contains("| min learning rate 0.5 | 4/4 |"));
    let whole = json_of(&["sweep", SWEEP, "--seeds", "0..4"]);
    assert_eq!(without_timing(report_json(&results)), without_timing(whole));
}

#[test]
fn a_results_folder_refuses_what_is_not_its_own_sweeps() {
    let dir = tempfile::tempdir().unwrap();
    let results = dir.path().join("r");
    shard(&results, 1, 1, "0..2").success();
    let d = results.to_str().unwrap();

    // The same file with other seeds, and another sweep file, are other sweeps.
    shard(&results, 1, 2, "0..3")
        .failure()
        .stderr(predicate::str::contains("belongs to another sweep"));
    refused(
        &[
            "sweep",
            "configs/sweep-q-exploration.toml",
            "--seeds",
            "0..2",
            "--results",
            d,
        ],
        "belongs to another sweep",
    );

    // A record of another sweep's folder copied in is refused by the report and by shards.
    let other = dir.path().join("other");
    cartpole()
        .args([
            "sweep",
            "configs/sweep-q-exploration.toml",
            "--seeds",
            "0..2",
        ])
        .arg("--results")
        .arg(&other)
        .assert()
        .success();
    let mine = results.join("runs/1-1.json");
    let kept = std::fs::read(&mine).unwrap();
    std::fs::copy(other.join("runs/1-1.json"), &mine).unwrap();
    refused(&["sweep-report", d], "is a record of another sweep");
    shard(&results, 1, 1, "0..2")
        .failure()
        .stderr(predicate::str::contains("is a record of another sweep"));

    // A record whose label or configuration was changed by hand, or that is damaged.
    let text = String::from_utf8(kept.clone()).unwrap();
    std::fs::write(
        &mine,
        text.replace("min learning rate", "max learning rate"),
    )
    .unwrap();
    refused(&["sweep-report", d], "another configuration");
    std::fs::write(&mine, &kept[..kept.len() / 2]).unwrap();
    refused(&["sweep-report", d], "is damaged");
    std::fs::write(&mine, &kept).unwrap();
    std::fs::write(results.join("runs/0-7.json"), &kept).unwrap();
    refused(&["sweep-report", d], "is not a run of this sweep");
    std::fs::remove_file(results.join("runs/0-7.json")).unwrap();
    assert_eq!(report_json(&results)["runs"].as_array().unwrap().len(), 10);

    // Not a results folder at all, and bad shard arguments.
    refused(
        &["sweep-report", dir.path().to_str().unwrap()],
        "holds no sweep.json",
    );
    refused(&["sweep", SWEEP, "--shard", "5/4", "--results", d], "K/N");
    refused(&["sweep", SWEEP, "--shard", "1/2"], "--results");
}

#[test]
fn a_dqn_sweep_trained_as_shards_of_populations_reports_what_the_whole_sweep_reports() {
    // DQN variants' seeds train as populations, locally and in each shard; every run's result
    // is the one it has alone, so how the seeds are grouped changes nothing.
    let dir = tempfile::tempdir().unwrap();
    let file = tiny_dqn_sweep(
        dir.path(),
        "40.0",
        "0..5",
        "learning_rate = 1e-3, n_step = 2",
    );
    let file = file.to_str().unwrap();
    let whole = json_of(&["sweep", file, "--threads", "2"]);
    let results = dir.path().join("results");
    for k in 1..=2 {
        cartpole()
            .args([
                "sweep",
                file,
                "--threads",
                "2",
                "--shard",
                &format!("{k}/2"),
            ])
            .arg("--results")
            .arg(&results)
            .assert()
            .success();
    }
    let sharded = report_json(&results);
    assert_eq!(sharded["runs"].as_array().unwrap().len(), 10);
    assert_eq!(without_timing(sharded), without_timing(whole.clone()));
    let one_thread = json_of(&["sweep", file, "--threads", "1"]);
    assert_eq!(
        without_timing(one_thread)["variants"],
        without_timing(whole)["variants"]
    );
}

#[test]
fn a_sweep_with_logs_writes_each_runs_logs_and_the_same_results() {
    let dir = tempfile::tempdir().unwrap();
    let file = tiny_dqn_sweep(dir.path(), "1e9", "0..3", "learning_rate = 1e-3");
    let file = file.to_str().unwrap();
    let whole = json_of(&["sweep", file, "--threads", "2"]);
    let results = dir.path().join("results");
    cartpole()
        .args([
            "sweep",
            file,
            "--threads",
            "2",
            "--log",
            "tensorboard,csv",
            "--results",
        ])
        .arg(&results)
        .assert()
        .success();
    assert_eq!(
        without_timing(report_json(&results))["variants"],
        without_timing(whole)["variants"]
    );
    for variant in 0..2 {
        for seed in 0..3 {
            let run = results.join(format!("logs/variant-{variant}/seed-{seed}"));
            let csv = std::fs::read_to_string(run.join("progress.csv")).unwrap();
            // Episodes and the evaluations at 300, 600 and 900 steps.
            assert!(csv.lines().count() > 4, "{csv}");
            assert!(csv.lines().last().unwrap().starts_with("900,"), "{csv}");
            let events = std::fs::read_dir(&run)
                .unwrap()
                .filter(|e| {
                    e.as_ref()
                        .unwrap()
                        .file_name()
                        .to_string_lossy()
                        .contains("tfevents")
                })
                .count();
            assert_eq!(events, 1);
            assert!(
                !run.join("metrics.jsonl").exists(),
                "logs only, no run folder"
            );
        }
    }
    // A tabular sweep's runs too; --log needs --results.
    let q = dir.path().join("q");
    cartpole()
        .args([
            "sweep",
            SWEEP,
            "--seeds",
            "0..2",
            "--log",
            "csv",
            "--results",
        ])
        .arg(&q)
        .assert()
        .success();
    assert!(q.join("logs/variant-0/seed-1/progress.csv").is_file());
    cartpole()
        .args(["sweep", SWEEP, "--seeds", "0..2", "--log", "csv"])
        .assert()
        .failure()
        .stderr(predicate::str::contains("--results"));
}
