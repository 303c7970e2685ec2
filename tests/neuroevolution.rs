//! Neuroevolution (`train-ga`): CMA-ES and the GA solve CartPole on a small budget, their
//! checkpoints evaluate as their runs recorded, a seed gives the same run, and bad configs are
//! refused by name.

mod common;

use common::{cartpole, json_of, refused};

fn train(method: &str, seed: &str, out: &std::path::Path) -> serde_json::Value {
    json_of(&[
        "train-ga",
        "--method",
        method,
        "--seed",
        seed,
        "--out",
        out.to_str().unwrap(),
    ])
}

#[test]
fn both_searches_solve_cartpole_and_their_checkpoints_evaluate_as_recorded() {
    let dir = tempfile::tempdir().unwrap();
    for method in ["cma-es", "ga"] {
        let out = dir.path().join(method);
        let report = train(method, "3", &out);
        assert_eq!(report["solved"], true, "{report}");
        assert_eq!(report["method"], method);
        let best = &report["best"];
        assert!(best["mean"].as_f64().unwrap() >= 475.0, "{report}");
        // The best checkpoint is a DQN checkpoint whose config names the search ...
        let meta: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.join("best/checkpoint.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(meta["format"], "cartpole-rl/dqn-checkpoint");
        assert_eq!(meta["config"]["method"]["kind"], method);
        // ... and `evaluate` on the same episodes measures what the run recorded.
        let evaluated = json_of(&[
            "evaluate",
            "--model",
            out.to_str().unwrap(),
            "--episodes",
            "100",
            "--seed",
            "1000000000",
        ]);
        assert_eq!(evaluated["mean"], best["mean"], "{method}");
        assert_eq!(
            evaluated["kind"],
            if method == "ga" { "GA" } else { "CMA-ES" }
        );
        // Every generation has its line; the last one evaluated.
        let metrics = std::fs::read_to_string(out.join("metrics.jsonl")).unwrap();
        assert_eq!(
            metrics.lines().count() as u64,
            report["generations"].as_u64().unwrap()
        );
        let last: serde_json::Value =
            serde_json::from_str(metrics.lines().last().unwrap()).unwrap();
        assert_eq!(last["eval_mean"], report["solved_at"]["mean"]);
    }
}

#[test]
fn a_seed_gives_the_same_run() {
    let dir = tempfile::tempdir().unwrap();
    for method in ["cma-es", "ga"] {
        let runs: Vec<(Vec<serde_json::Value>, Vec<u8>)> = ["a", "b"]
            .iter()
            .map(|name| {
                let out = dir.path().join(format!("{method}-{name}"));
                train(method, "5", &out);
                let lines = std::fs::read_to_string(out.join("metrics.jsonl"))
                    .unwrap()
                    .lines()
                    .map(|l| {
                        let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                        v.as_object_mut().unwrap().remove("wall_seconds");
                        v
                    })
                    .collect();
                let meta: serde_json::Value = serde_json::from_str(
                    &std::fs::read_to_string(out.join("last/checkpoint.json")).unwrap(),
                )
                .unwrap();
                let weights = std::fs::read(
                    out.join("last")
                        .join(meta["weights"]["file"].as_str().unwrap()),
                )
                .unwrap();
                (lines, weights)
            })
            .collect();
        assert_eq!(runs[0], runs[1], "{method}");
    }
}

#[test]
fn many_seeds_are_summarised() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("seeds");
    let summary = json_of(&[
        "train-ga",
        "--method",
        "cma-es",
        "--seeds",
        "10..13",
        "--out",
        out.to_str().unwrap(),
    ]);
    let rows = summary["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    for (row, seed) in rows.iter().zip(10..) {
        assert_eq!(row["seed"], seed);
        assert!(
            out.join(format!("seed-{seed}/best/checkpoint.json"))
                .is_file()
        );
    }
    let solved = rows.iter().filter(|r| r["solved"] == true).count();
    assert_eq!(summary["solved"], solved);
}

#[test]
fn bad_configs_and_foreign_runs_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("ga.toml");
    std::fs::write(
        &config,
        "population = 4\n[method]\nkind = \"ga\"\nelite = 4\n",
    )
    .unwrap();
    let out = dir.path().join("run");
    let out = out.to_str().unwrap();
    refused(
        &[
            "train-ga",
            "--config",
            config.to_str().unwrap(),
            "--out",
            out,
        ],
        "method.elite is 4 but population is 4",
    );
    assert!(
        !dir.path().join("run").exists(),
        "a refused run leaves no folder"
    );
    std::fs::write(&config, "[method]\nkind = \"cma-es\"\nsigma = -1.0\n").unwrap();
    refused(
        &[
            "train-ga",
            "--config",
            config.to_str().unwrap(),
            "--out",
            out,
        ],
        "method.sigma is -1",
    );
    refused(
        &["train-ga", "--env", "acrobot", "--out", out],
        "it trains on cartpole but --env says acrobot",
    );
    // A GA run folder is not a DQN run: train-dqn does not resume it.
    cartpole()
        .args(["train-ga", "--seed", "1", "--out", out])
        .assert()
        .success();
    refused(&["train-dqn", "--resume", out], "cannot resume");
}
