//! Works anywhere, loses nothing: built-in configs from any folder, earlier results never
//! replaced without `--overwrite`, live run folders never shared, resumes that say what they
//! can and cannot do.

use std::path::{Path, PathBuf};

use assert_cmd::Command;
use predicates::prelude::*;

/// The binary, run in `dir` (not the checkout, so no configs/ folder is at hand).
fn cartpole_in(dir: &Path) -> Command {
    let mut cmd = Command::cargo_bin("cartpole").unwrap();
    cmd.current_dir(dir);
    cmd
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// A DQN config that trains in about a second and does not solve.
const TINY: &str = "total_timesteps = 1200\nlearning_starts = 200\ntrain_frequency = 100\n\
gradient_steps = 8\nbuffer_size = 2000\neval_interval = 600\neval_episodes = 5\n\
checkpoint_interval = 600\nexploration = { kind = \"linear\", start = 1.0, end = 0.05, duration = 600 }\n\
[network]\nhidden = [24, 24]\n";

fn json_of(out: &[u8]) -> serde_json::Value {
    serde_json::from_slice(out).unwrap()
}

#[test]
fn every_command_finds_its_built_in_config_in_an_empty_folder() {
    let dir = tempfile::tempdir().unwrap();
    cartpole_in(dir.path())
        .args(["train-q", "--json"])
        .assert()
        .success();
    assert!(dir.path().join("q-table.json").is_file());
    cartpole_in(dir.path())
        .args(["train-dqn", "--total-timesteps", "600", "--json"])
        .assert()
        .success();
    assert!(dir.path().join("runs/dqn/last/checkpoint.json").is_file());
    cartpole_in(dir.path())
        .args(["train-q", "--env", "acrobot", "--out", "a.json", "--json"])
        .assert()
        .success();
    // A sweep by name, its base config found among the built-in ones too.
    cartpole_in(dir.path())
        .args([
            "sweep",
            "configs/sweep-q-learning-rate.toml",
            "--seeds",
            "0..2",
        ])
        .assert()
        .success()
        .stdout(predicate::str::contains(
            "| min learning rate 0.1 (report's best) | 2/2 |",
        ));
    cartpole_in(dir.path())
        .args(["sweep", "sweep-q-buckets", "--seeds", "0..1", "--json"])
        .assert()
        .success();
}

#[test]
fn config_list_and_show_print_the_built_in_configs_as_shipped() {
    let dir = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let listed = cartpole_in(dir.path())
        .args(["config", "list"])
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    let listed = String::from_utf8(listed).unwrap();
    for entry in std::fs::read_dir(root.join("configs")).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        assert!(
            listed.lines().any(|l| l.starts_with(&format!("{name} "))),
            "{name} missing from config list"
        );
        let shown = cartpole_in(dir.path())
            .args(["config", "show", &name])
            .assert()
            .success()
            .get_output()
            .stdout
            .clone();
        assert_eq!(shown, std::fs::read(&path).unwrap(), "{name}");
    }
    cartpole_in(dir.path())
        .args(["config", "show", "dqn-nope"])
        .assert()
        .failure()
        .stderr(predicate::str::contains(
            "no built-in config is named 'dqn-nope'",
        ))
        .stderr(predicate::str::contains("dqn-acrobot"));
    cartpole_in(dir.path())
        .args(["train-dqn", "--config", "mine.toml"])
        .assert()
        .failure()
        .stderr(predicate::str::contains("no such file"))
        .stderr(predicate::str::contains("cartpole config list"));
}

#[test]
fn a_second_training_into_a_folder_with_results_is_refused_unless_overwrite() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "tiny.toml", TINY);
    let train = |extra: &[&str]| {
        let mut cmd = cartpole_in(dir.path());
        cmd.args([
            "train-dqn",
            "--config",
            "tiny.toml",
            "--out",
            "r1",
            "--json",
        ])
        .args(extra);
        cmd.assert()
    };
    let first = json_of(&train(&[]).success().get_output().stdout);
    let metrics = || std::fs::read_to_string(dir.path().join("r1/metrics.jsonl")).unwrap();
    let before = metrics();
    train(&[])
        .failure()
        .stderr(predicate::str::contains("'r1' holds an earlier result"))
        .stderr(predicate::str::contains("--resume r1"))
        .stderr(predicate::str::contains("--overwrite"));
    assert_eq!(metrics(), before, "a refused run must not touch the folder");
    let again = json_of(&train(&["--overwrite"]).success().get_output().stdout);
    assert_eq!(first["counters"], again["counters"]);
    // Replaced, not appended to: one line per episode of the new run.
    assert_eq!(
        metrics().lines().count() as u64,
        again["counters"]["episodes"].as_u64().unwrap()
    );
    // Many seeds, and the comparison, follow the same rule.
    std::fs::create_dir(dir.path().join("many")).unwrap();
    write(&dir.path().join("many"), "notes.txt", "mine");
    cartpole_in(dir.path())
        .args([
            "train-dqn",
            "--config",
            "tiny.toml",
            "--seeds",
            "0..1",
            "--out",
            "many",
        ])
        .assert()
        .failure()
        .stderr(predicate::str::contains("notes.txt"));
    cartpole_in(dir.path())
        .args(["compare", "--seeds", "0..1", "--out", "many"])
        .assert()
        .failure()
        .stderr(predicate::str::contains("holds an earlier result"));
}

#[test]
fn an_existing_output_file_is_refused_unless_overwrite() {
    let dir = tempfile::tempdir().unwrap();
    let table = write(dir.path(), "q.json", "mine");
    cartpole_in(dir.path())
        .args(["train-q", "--out", "q.json"])
        .assert()
        .failure()
        .stderr(predicate::str::contains("'q.json' exists already"));
    assert_eq!(std::fs::read_to_string(&table).unwrap(), "mine");
    cartpole_in(dir.path())
        .args(["train-q", "--out", "q.json", "--overwrite"])
        .assert()
        .success();
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/q-table.json");
    let plot = write(dir.path(), "map.svg", "mine");
    cartpole_in(dir.path())
        .args(["plot-policy", "--cells", "4", "--out", "map.svg", "--model"])
        .arg(&model)
        .assert()
        .failure()
        .stderr(predicate::str::contains("'map.svg' exists already"));
    assert_eq!(std::fs::read_to_string(&plot).unwrap(), "mine");
    cartpole_in(dir.path())
        .args([
            "plot-policy",
            "--cells",
            "4",
            "--out",
            "map.svg",
            "--overwrite",
            "--model",
        ])
        .arg(&model)
        .assert()
        .success();
    cartpole_in(dir.path())
        .args([
            "evaluate",
            "--episodes",
            "1",
            "--animate",
            "map.svg",
            "--model",
        ])
        .arg(&model)
        .assert()
        .failure()
        .stderr(predicate::str::contains("exists already"));
}

#[test]
fn resume_extends_the_budget_as_if_the_run_had_been_given_it_from_the_start() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "tiny.toml", TINY);
    let run = |args: &[&str]| {
        json_of(
            &cartpole_in(dir.path())
                .args(["train-dqn", "--json"])
                .args(args)
                .assert()
                .success()
                .get_output()
                .stdout,
        )
    };
    let straight = run(&["--config", "tiny.toml", "--out", "straight"]);
    let short = run(&[
        "--config",
        "tiny.toml",
        "--out",
        "parted",
        "--total-timesteps",
        "600",
    ]);
    assert_eq!(short["counters"]["env_steps"], 600);
    cartpole_in(dir.path())
        .args([
            "train-dqn",
            "--resume",
            "parted",
            "--total-timesteps",
            "600",
        ])
        .assert()
        .failure()
        .stderr(predicate::str::contains(
            "not more than the 600 environment steps done",
        ));
    let extended = run(&["--resume", "parted", "--total-timesteps", "1200"]);
    assert_eq!(extended["counters"], straight["counters"]);
    let means = |r: &serde_json::Value| {
        let evals = r["evaluations"].as_array().unwrap().clone();
        evals
            .iter()
            .map(|e| (e["env_steps"].clone(), e["mean"].clone()))
            .collect::<Vec<_>>()
    };
    assert_eq!(means(&extended), means(&straight));
    let meta = |run: &str| -> serde_json::Value {
        let path = dir.path().join(run).join("last/checkpoint.json");
        serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
    };
    let weights = |run: &str| {
        let file = meta(run)["weights"]["file"].as_str().unwrap().to_string();
        std::fs::read(dir.path().join(run).join("last").join(file)).unwrap()
    };
    assert_eq!(weights("parted"), weights("straight"));
    assert_eq!(meta("parted")["config"]["total_timesteps"], 1200);
}

#[test]
fn resuming_a_folder_without_a_resumable_checkpoint_says_why_and_what_to_do() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("early")).unwrap();
    write(&dir.path().join("early"), "metrics.jsonl", "");
    cartpole_in(dir.path())
        .args(["train-dqn", "--resume", "early"])
        .assert()
        .failure()
        .stderr(predicate::str::contains(
            "before its first resumable checkpoint",
        ))
        .stderr(predicate::str::contains(
            "last/ is written every checkpoint_interval",
        ))
        .stderr(predicate::str::contains("--out early --overwrite"));
    std::fs::create_dir(dir.path().join("empty")).unwrap();
    cartpole_in(dir.path())
        .args(["train-dqn", "--resume", "empty"])
        .assert()
        .failure()
        .stderr(predicate::str::contains("holds no training run"));
}

#[cfg(unix)]
#[test]
fn ctrl_c_during_a_long_evaluation_prints_the_summary_of_the_finished_episodes() {
    use std::time::Duration;
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/q-table.json");
    let child = std::process::Command::new(assert_cmd::cargo::cargo_bin("cartpole"))
        .args(["evaluate", "--json", "--episodes", "100000000", "--model"])
        .arg(&model)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(700));
    let status = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let output = child.wait_with_output().unwrap();
    assert!(output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("interrupted: the summary covers the first"),
        "{stderr}"
    );
    let summary = json_of(&output.stdout);
    assert_eq!(summary["interrupted"], true);
    assert_eq!(summary["requested_episodes"], 100_000_000);
    let done = summary["episodes"].as_u64().unwrap();
    assert!(
        done > 0 && done < 100_000_000 && done.is_multiple_of(4096),
        "{done}"
    );
    // The same episodes evaluated on purpose give the same figures.
    let again = json_of(
        &cartpole_in(Path::new(env!("CARGO_MANIFEST_DIR")))
            .args([
                "evaluate",
                "--json",
                "--episodes",
                &done.to_string(),
                "--model",
            ])
            .arg(&model)
            .assert()
            .success()
            .get_output()
            .stdout,
    );
    assert_eq!(again["mean"], summary["mean"]);
    assert_eq!(again["std"], summary["std"]);
}

#[test]
fn a_model_trained_under_settings_now_refused_still_evaluates() {
    // learning_starts 0 with batch 64 is refused for training now, not for a saved model.
    let dir = tempfile::tempdir().unwrap();
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/dqn-cartpole-v1");
    let model = dir.path().join("old");
    std::fs::create_dir(&model).unwrap();
    for entry in std::fs::read_dir(&shipped).unwrap() {
        let path = entry.unwrap().path();
        std::fs::copy(&path, model.join(path.file_name().unwrap())).unwrap();
    }
    let meta_path = model.join("checkpoint.json");
    let mut meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&meta_path).unwrap()).unwrap();
    meta["config"]["learning_starts"] = 0.into();
    std::fs::write(&meta_path, serde_json::to_vec(&meta).unwrap()).unwrap();
    cartpole_in(dir.path())
        .args(["evaluate", "--episodes", "3", "--model", "old"])
        .assert()
        .success();
}

#[test]
fn training_logs_start_afresh_with_each_run_and_unknown_formats_are_named() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "tiny.toml", TINY);
    let train = |extra: &[&str]| {
        let out = cartpole_in(dir.path())
            .args(["train-dqn", "--config", "tiny.toml", "--out", "r", "--json"])
            .args(extra)
            .assert()
            .success();
        json_of(&out.get_output().stdout)
    };
    let events = || -> Vec<PathBuf> {
        let mut found: Vec<PathBuf> = std::fs::read_dir(dir.path().join("r"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.to_string_lossy().contains("tfevents"))
            .collect();
        found.sort();
        found
    };
    let csv = dir.path().join("r/progress.csv");
    let report = train(&["--log", "tensorboard,csv"]);
    assert_eq!(events().len(), 1);
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some(
            "time/total_timesteps,time/episodes,time/fps,rollout/ep_rew_mean,rollout/ep_len_mean,\
             rollout/exploration_rate,train/loss,train/learning_rate,eval/mean_reward"
        )
    );
    // A row per training episode and one per evaluation.
    let episodes = report["counters"]["episodes"].as_u64().unwrap() as usize;
    let evaluations = report["evaluations"].as_array().unwrap().len();
    assert_eq!(lines.count(), episodes + evaluations);
    // A new run in the folder replaces the old one's logs with its own, or with none.
    train(&["--overwrite"]);
    assert!(events().is_empty() && !csv.exists());
    train(&["--overwrite", "--log", "tensorboard"]);
    assert_eq!(events().len(), 1);
    assert!(!csv.exists());
    cartpole_in(dir.path())
        .args(["train-dqn", "--log", "tensorboard,parquet", "--out", "x"])
        .assert()
        .failure()
        .stderr(predicate::str::contains("unknown log format 'parquet'"))
        .stderr(predicate::str::contains("tensorboard, csv"));
    assert!(!dir.path().join("x").exists());
}
