//! Files in the oldest layouts of format version 1 (`tests/data/v1/`, made by
//! `tests/data/make_v1_fixtures.py` from an older build's output) load, evaluate and resume
//! exactly as the same run written in today's layout.

mod common;

use std::path::{Path, PathBuf};

use common::{json_file, json_of};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/v1")
        .join(name)
}

/// A copy of `from` under `to`, so that resuming it leaves the fixture as it is.
fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// An evaluation's JSON without the path it names.
fn evaluation(model: &Path) -> serde_json::Value {
    let mut v = json_of(&[
        "evaluate",
        "--episodes",
        "20",
        "--model",
        model.to_str().unwrap(),
    ]);
    v.as_object_mut().unwrap().remove("model");
    v
}

#[test]
fn an_old_q_table_file_evaluates_as_the_same_table_trained_today() {
    let dir = tempfile::tempdir().unwrap();
    let today = dir.path().join("q.json");
    json_of(&["train-q", "--seed", "3", "--out", today.to_str().unwrap()]);
    let old = fixture("q-table.json");
    assert_eq!(evaluation(&old), evaluation(&today));
    let (old, today) = (json_file(&old), json_file(&today));
    assert_eq!(old["table"], today["table"]);
    // The upgrade fills in what the old file lacks: CartPole's returns are its lengths.
    assert!(old["config"]["env"].get("task").is_none());
    assert_eq!(
        today["result"]["episode_returns"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r.as_f64().unwrap() as u64)
            .collect::<Vec<_>>(),
        old["result"]["episode_lengths"]
            .as_array()
            .unwrap()
            .iter()
            .map(|l| l.as_u64().unwrap())
            .collect::<Vec<_>>()
    );
}

#[test]
fn an_old_dqn_run_evaluates_and_resumes_exactly_as_the_same_run_written_today() {
    let dir = tempfile::tempdir().unwrap();
    let old = dir.path().join("old");
    copy_dir(&fixture("run"), &old);
    let today = dir.path().join("today");
    // The fixture's config: the default of its day, where it differs from today's.
    let then = dir.path().join("then.toml");
    std::fs::write(
        &then,
        "learning_rate = 5e-3\ngamma = 0.99\nn_step = 2\nnormalize_observations = true\n\
         exploration = { kind = \"linear\", start = 1.0, end = 0.04, duration = 3000 }\n",
    )
    .unwrap();
    let steps = ["--total-timesteps", "1000"];
    json_of(
        &[
            &["train-dqn", "--seed", "5", "--out", today.to_str().unwrap()][..],
            &["--config", then.to_str().unwrap()],
            &steps[..],
        ]
        .concat(),
    );
    for role in ["best", "last"] {
        assert_eq!(evaluation(&old.join(role)), evaluation(&today.join(role)));
    }
    let resume = |run: &Path| {
        let mut r = json_of(&[
            "train-dqn",
            "--total-timesteps",
            "1500",
            "--resume",
            run.to_str().unwrap(),
        ]);
        let r = r.as_object_mut().unwrap();
        for key in ["wall_seconds", "steps_per_sec", "out"] {
            r.remove(key);
        }
        for e in r["evaluations"].as_array_mut().unwrap() {
            e.as_object_mut().unwrap().remove("wall_seconds");
        }
        for key in ["best", "solved_at"] {
            if let Some(e) = r[key].as_object_mut() {
                e.remove("wall_seconds");
            }
        }
        r.clone()
    };
    let (old_report, today_report) = (resume(&old), resume(&today));
    assert_eq!(old_report["counters"]["env_steps"], 1500);
    // The old run's first evaluations recorded no episode count; the upgrade records 0.
    let evaluations = |r: &serde_json::Map<String, serde_json::Value>| {
        r["evaluations"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["mean"].as_f64().unwrap())
            .collect::<Vec<_>>()
    };
    assert_eq!(evaluations(&old_report), evaluations(&today_report));
    assert_eq!(old_report["counters"], today_report["counters"]);
    let weights = |run: &Path| json_file(&run.join("last/checkpoint.json"))["weights"].clone();
    assert_eq!(weights(&old), weights(&today));
}
