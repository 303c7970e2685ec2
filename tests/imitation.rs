//! Imitation learning (`train-imitation`): behaviour cloning reaches its expert's return,
//! DAgger's dataset grows by one iteration's labels at a time with the expert driving only the
//! first, both solve CartPole from the LQR controller within 2,000 labels, a seed in a
//! population is the seed alone bit for bit, and a bad expert is refused before anything is
//! written.

mod common;

use common::{json_of, metrics_of, refused, weights_of};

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
        let lines = metrics_of(&out);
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
    assert_eq!(
        metrics_of(&dir.path().join("a")),
        metrics_of(&dir.path().join("b"))
    );
    assert_eq!(a["labels_to_solve"], b["labels_to_solve"]);
}

#[test]
fn a_seed_in_a_population_is_the_seed_alone_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let pop = dir.path().join("pop");
    // DAgger from the DQN expert: seeds 0 and 2 solve at 600 labels, seed 1 at 500, so the
    // population goes on without seed 1.
    let together = json_of(&[
        "train-imitation",
        "--method",
        "dagger",
        "--expert",
        "models/dqn-cartpole-v1",
        "--seeds",
        "0..3",
        "--population",
        "3",
        "--out",
        pop.to_str().unwrap(),
    ]);
    let labels: Vec<u64> = together["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["labels_to_solve"].as_u64().unwrap())
        .collect();
    assert!(labels[1] < labels[0] && labels[1] < labels[2], "{together}");
    for seed in ["0", "2"] {
        let alone = dir.path().join(format!("alone-{seed}"));
        let report = json_of(&[
            "train-imitation",
            "--method",
            "dagger",
            "--expert",
            "models/dqn-cartpole-v1",
            "--seed",
            seed,
            "--out",
            alone.to_str().unwrap(),
        ]);
        let member = pop.join(format!("seed-{seed}"));
        assert_eq!(metrics_of(&member), metrics_of(&alone), "seed {seed}");
        for role in ["best", "last"] {
            assert_eq!(
                weights_of(&member.join(role)),
                weights_of(&alone.join(role)),
                "seed {seed} {role}"
            );
        }
        assert_eq!(
            report["labels_to_solve"],
            together["rows"][seed.parse::<usize>().unwrap()]["labels_to_solve"]
        );
    }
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
