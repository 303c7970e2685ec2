//! Imitation learning (`train-imitation`): behaviour cloning reaches its expert's return,
//! DAgger's dataset grows by one iteration's labels at a time with the expert driving only the
//! first, both solve CartPole from the LQR controller within 2,000 labels, and a bad expert is
//! refused before anything is written.

mod common;

use common::{json_of, refused};

fn train(method: &str, seed: &str, out: &std::path::Path) -> serde_json::Value {
    json_of(&[
        "train-imitation",
        "--method",
        method,
        "--seed",
        seed,
        "--out",
        out.to_str().unwrap(),
    ])
}

fn metrics(out: &std::path::Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(out.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn the_dataset_grows_as_each_method_says_and_both_solve_from_lqr() {
    let dir = tempfile::tempdir().unwrap();
    for method in ["dagger", "bc"] {
        let out = dir.path().join(method);
        let report = train(method, "2", &out);
        assert_eq!(report["solved"], true, "{report}");
        assert_eq!(report["expert_eval_mean"], 500.0);
        let labels = report["labels_to_solve"].as_u64().unwrap();
        assert!(labels <= 2000, "{report}");
        let lines = metrics(&out);
        for (k, line) in lines.iter().enumerate() {
            // 100 labels an iteration (the shipped configs), aggregated.
            assert_eq!(line["labels"], 100 * (k as u64 + 1), "{method} {line}");
            let expert_drove = method == "bc" || k == 0;
            assert_eq!(line["expert_drove"], expert_drove, "{method} {line}");
        }
        assert_eq!(lines.last().unwrap()["labels"], labels);
        // The checkpoint evaluates as the run measured it, on the same episodes.
        let evaluated = json_of(&[
            "evaluate",
            "--model",
            out.to_str().unwrap(),
            "--episodes",
            "100",
            "--seed",
            "1000000000",
        ]);
        assert_eq!(evaluated["mean"], report["best"]["mean"], "{method}");
    }
}

#[test]
fn behaviour_cloning_reaches_the_experts_return_and_a_seed_repeats() {
    let dir = tempfile::tempdir().unwrap();
    let a = train("bc", "4", &dir.path().join("a"));
    let b = train("bc", "4", &dir.path().join("b"));
    let best = a["best"]["mean"].as_f64().unwrap();
    assert!(
        best >= 0.95 * a["expert_eval_mean"].as_f64().unwrap(),
        "{a}"
    );
    let strip = |mut v: Vec<serde_json::Value>| {
        for line in &mut v {
            line.as_object_mut().unwrap().remove("wall_seconds");
        }
        v
    };
    assert_eq!(
        strip(metrics(&dir.path().join("a"))),
        strip(metrics(&dir.path().join("b")))
    );
    assert_eq!(a["labels_to_solve"], b["labels_to_solve"]);
}

#[test]
fn a_bad_expert_or_config_is_refused_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let out_s = out.to_str().unwrap();
    refused(
        &[
            "train-imitation",
            "--expert",
            "models/energy-swingup.json",
            "--out",
            out_s,
        ],
        "it was trained on cartpole-swingup",
    );
    refused(
        &[
            "train-imitation",
            "--expert",
            "no-such-model.json",
            "--out",
            out_s,
        ],
        "no-such-model.json",
    );
    let config = dir.path().join("bad.toml");
    std::fs::write(&config, "epochs = 0\n").unwrap();
    refused(
        &[
            "train-imitation",
            "--config",
            config.to_str().unwrap(),
            "--out",
            out_s,
        ],
        "epochs is 0",
    );
    assert!(!out.exists(), "a refused run leaves no folder");
}
