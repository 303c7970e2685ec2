//! The `cartpole` binary's tabular and benchmark commands, driven as a user would.

use std::path::Path;

use assert_cmd::Command;
use predicates::prelude::*;

fn cartpole() -> Command {
    let mut cmd = Command::cargo_bin("cartpole").unwrap();
    cmd.current_dir(env!("CARGO_MANIFEST_DIR"));
    cmd
}

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn every_subcommand_has_help() {
    cartpole()
        .arg("--help")
        .assert()
        .success()
        .stdout(predicate::str::contains("train-q"));
    for sub in [
        &["train-q"][..],
        &["evaluate"],
        &["sweep"],
        &["compare"],
        &["robustness"],
        &["bench", "env"],
    ] {
        cartpole()
            .args(sub)
            .arg("--help")
            .assert()
            .success()
            .stdout(predicate::str::contains("--json"));
    }
}

#[test]
fn bench_env_prints_json_with_both_measurements() {
    let out = cartpole()
        .args([
            "bench", "env", "--steps", "20000", "--lanes", "16", "--json",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let all: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = all["rows"].as_array().unwrap();
    let names: Vec<&str> = rows.iter().map(|r| r["env"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "cartpole",
            "acrobot",
            "mountain-car",
            "cartpole-swingup",
            "pendulum",
            "mountain-car-continuous"
        ],
        "every reference task by default"
    );
    let v = &rows[0];
    assert_eq!(v["single"]["steps"], 20000);
    assert!(v["single"]["steps_per_sec"].as_f64().unwrap() > 0.0);
    assert!(v["batched"]["steps"].as_u64().unwrap() >= 20000);
    assert!(
        v["batched"]["resets"].as_u64().unwrap() > 0,
        "random actions end episodes"
    );
}

#[test]
fn bench_phases_and_stats_account_for_their_time() {
    let json_of = |args: &[&str]| -> serde_json::Value {
        let out = cartpole().args(args).arg("--json").output().unwrap();
        assert!(out.status.success(), "{args:?}");
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let phases = json_of(&["bench", "phases", "--sizes", "1,2"]);
    let rows = phases["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    for r in rows {
        let wall = r["wall_seconds"].as_f64().unwrap();
        let p = &r["phases"];
        let parts = [
            "retire",
            "act",
            "step",
            "sample",
            "target",
            "episodes",
            "evaluate",
            "checkpoint",
        ]
        .iter()
        .map(|k| p[k].as_f64().unwrap())
        .chain(
            ["forward", "backward", "adam"]
                .iter()
                .map(|k| p["update"][k].as_f64().unwrap()),
        );
        let sum: f64 = parts.sum();
        // The phases are the loop: they add up to nearly all of the wall time.
        assert!(sum <= wall && sum > 0.8 * wall, "{sum} of {wall}: {r}");
        assert!(p["update"]["backward"].as_f64().unwrap() > 0.0);
        assert!(r["env_steps"].as_u64().unwrap() > 0);
    }
    let stats = json_of(&["bench", "stats", "--runs", "10", "--reps", "200"]);
    assert_eq!(stats["rows"].as_array().unwrap().len(), 3);
}

#[test]
fn train_q_then_evaluate_round_trips_through_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let table = dir.path().join("q.json");
    let out = cartpole()
        .args(["train-q", "--seed", "3", "--json", "--out"])
        .arg(&table)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["solved"], true);
    assert!(summary["solved_after_episodes"].as_u64().unwrap() >= 100);

    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&table).unwrap()).unwrap();
    assert_eq!(file["format"], "cartpole-rl/q-table");
    assert_eq!(file["seed"], 3);
    assert_eq!(file["config"]["buckets"], serde_json::json!([1, 1, 6, 3]));
    assert_eq!(file["crate_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(file["result"]["best_q"], summary["best_q"]);

    let out = cartpole()
        .args(["evaluate", "--episodes", "20", "--json", "--model"])
        .arg(&table)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let eval: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(eval["episodes"], 20);
    assert_eq!(eval["kind"], "Q-table");
    assert!(
        eval["mean"].as_f64().unwrap() >= 100.0,
        "a solved table balances: {eval}"
    );
    assert!(eval["min"].as_f64().unwrap() <= eval["max"].as_f64().unwrap());

    cartpole()
        .args(["evaluate", "--episodes", "5", "--model"])
        .arg(&table)
        .assert()
        .success()
        .stdout(
            predicate::str::contains("mean").and(predicate::str::contains("reaching the limit")),
        );
}

#[test]
fn the_same_seed_gives_the_same_q_table() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str| {
        let path = dir.path().join(name);
        cartpole()
            .args(["train-q", "--seed", "9", "--out"])
            .arg(&path)
            .assert()
            .success();
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        (v["table"].clone(), v["result"]["episode_lengths"].clone())
    };
    assert_eq!(run("a.json"), run("b.json"));
}

#[test]
fn train_q_refuses_bad_configs_naming_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("unknown.toml", "gama = 0.9\n", "gama"),
        ("zero.toml", "buckets = [1, 0, 6, 3]\n", "buckets[1]"),
        (
            "inverted.toml",
            "lower_bounds = [2.4, -0.5, -0.4, -0.8]\nupper_bounds = [-2.4, 0.5, 0.4, 0.8]\n",
            "lower_bounds[0]",
        ),
        (
            "rate.toml",
            "learning_rate = { kind = \"log10\", min = 0.1, cap = 1.5, divisor = 25.0 }\n",
            "learning_rate",
        ),
        ("gamma.toml", "gamma = 2.0\n", "gamma"),
        ("mass.toml", "[env]\nmasspole = -1.0\n", "masspole"),
        ("syntax.toml", "gamma = = 1\n", "syntax.toml"),
    ];
    for (name, text, needle) in cases {
        let path = write(dir.path(), name, text);
        cartpole()
            .args(["train-q", "--out"])
            .arg(dir.path().join("never.json"))
            .arg("--config")
            .arg(&path)
            .assert()
            .failure()
            .stderr(predicate::str::contains(needle).and(predicate::str::contains(name)));
        assert!(!dir.path().join("never.json").exists());
    }
    cartpole()
        .args(["train-q", "--config", "/no/such/config.toml"])
        .assert()
        .failure()
        .stderr(predicate::str::contains("/no/such/config.toml"));
}

#[test]
fn train_q_into_a_missing_folder_says_so() {
    cartpole()
        .args(["train-q", "--out", "/no/such/dir/q.json"])
        .assert()
        .failure()
        .stderr(predicate::str::contains(
            "cannot write '/no/such/dir/q.json'",
        ));
}

#[test]
fn evaluate_refuses_missing_truncated_and_foreign_models() {
    let dir = tempfile::tempdir().unwrap();
    let q = dir.path().join("q.json");
    cartpole()
        .args(["train-q", "--out"])
        .arg(&q)
        .assert()
        .success();
    let text = std::fs::read_to_string(&q).unwrap();
    let truncated = write(dir.path(), "truncated.json", &text[..text.len() / 2]);
    let foreign = write(dir.path(), "foreign.json", "{\"hello\": 1}");
    let binary = write(dir.path(), "weights.bin", "\u{1}\u{2}not json");
    let wrong_rows = write(
        dir.path(),
        "rows.json",
        &text.replacen("\"values\": [", "\"values\": [\n[0.0, 0.0],", 1),
    );
    let cases = [
        (dir.path().join("absent.json"), "cannot read"),
        (truncated, "truncated"),
        (foreign, "no \"format\" field"),
        (binary, "not JSON"),
        (wrong_rows, "rows"),
    ];
    for (path, needle) in cases {
        cartpole()
            .arg("evaluate")
            .arg("--model")
            .arg(&path)
            .assert()
            .failure()
            .stderr(predicate::str::contains(needle));
    }
}

#[test]
fn sweep_prints_a_row_per_variant_with_report_figures() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/configs/qlearning.toml"
    ))
    .unwrap();
    write(dir.path(), "base.toml", &base);
    let sweep = write(
        dir.path(),
        "sweep.toml",
        "title = \"t\"\nlearner = \"q-learning\"\nbase = \"base.toml\"\n\
         [[variant]]\nlabel = \"A\"\nreport_episodes = 234\nset = { learning_rate.min = 0.1 }\n\
         [[variant]]\nlabel = \"B\"\nset = { buckets = [3, 3, 6, 3] }\n",
    );
    cartpole()
        .args(["sweep", "--seeds", "0..4"])
        .arg(&sweep)
        .assert()
        .success()
        .stdout(predicate::str::contains("| A | ").and(predicate::str::contains("234 episodes")))
        .stdout(predicate::str::contains("| B | "));
    let out = cartpole()
        .args(["sweep", "--seeds", "0..3", "--json"])
        .arg(&sweep)
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["runs"].as_array().unwrap().len(), 6);
    assert_eq!(v["variants"][1]["label"], "B");
}

#[test]
fn sweep_names_the_variant_with_a_bad_override() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = write(
        dir.path(),
        "bad.toml",
        "title = \"t\"\nlearner = \"q-learning\"\n[[variant]]\nlabel = \"broken\"\nset = { gamma = 7.0 }\n",
    );
    cartpole()
        .arg("sweep")
        .arg(&sweep)
        .assert()
        .failure()
        .stderr(
            predicate::str::contains("variant 'broken'").and(predicate::str::contains("gamma")),
        );
}

#[test]
fn the_shipped_sweep_configs_load() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    let mut loaded = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if name.starts_with("sweep-") && name.ends_with(".toml") {
            cartpole_rl::experiments::sweep::Sweep::load(&path)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            loaded += 1;
        }
    }
    assert_eq!(
        loaded, 8,
        "the report's eight experiments are the built-in sweeps"
    );
}

#[test]
fn a_tabular_run_too_long_to_record_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "huge.toml", "max_episodes = 100000000000\n");
    cartpole()
        .args(["train-q", "--config"])
        .arg(&path)
        .arg("--out")
        .arg(dir.path().join("never.json"))
        .assert()
        .failure()
        .stderr(
            predicate::str::contains("at most 10000000 is allowed")
                .and(predicate::str::contains("huge.toml")),
        );
    assert!(!dir.path().join("never.json").exists());
}
