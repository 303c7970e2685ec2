//! The analysis commands driven as a user would: disturbed evaluation, rendering and animation,
//! robustness sweeps, policy plots, `compare`, and DQN sweeps. The shipped models are the
//! subjects, so nothing here needs training except `compare` and the sweep (tiny budgets).

use std::path::Path;

use predicates::prelude::*;

mod common;
use common::{cartpole, json_of, refused};

const Q: &str = "models/q-table.json";
const DQN: &str = "models/dqn-cartpole-v1";

fn files_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn disturbances_change_the_evaluation_repeatably_and_physics_comes_from_flags() {
    let plain = json_of(&["evaluate", "--model", DQN, "--episodes", "30"]);
    let pushed = [
        "evaluate",
        "--model",
        DQN,
        "--episodes",
        "30",
        "--push-probability",
        "0.2",
        "--push-force",
        "40",
    ];
    let a = json_of(&pushed);
    let b = json_of(&pushed);
    assert_eq!(a["lengths"], b["lengths"], "same seed, same pushes");
    assert!(a["mean"].as_f64().unwrap() < plain["mean"].as_f64().unwrap());
    assert_eq!(a["disturbance"]["push_force"], 40.0);
    let noisy = json_of(&[
        "evaluate",
        "--model",
        DQN,
        "--episodes",
        "30",
        "--obs-noise",
        "0,0,0.1,0.5",
    ]);
    assert_ne!(noisy["lengths"], plain["lengths"]);
    assert_eq!(noisy["disturbance"]["obs_noise_std"][3], 0.5);
    let heavy = json_of(&[
        "evaluate",
        "--model",
        Q,
        "--episodes",
        "30",
        "--masspole",
        "1.0",
        "--length",
        "1.5",
    ]);
    assert_eq!(heavy["physics"]["masspole"], 1.0);
    let q_plain = json_of(&["evaluate", "--model", Q, "--episodes", "30"]);
    assert_ne!(heavy["lengths"], q_plain["lengths"]);
}

#[test]
fn nonsense_disturbances_are_refused_with_the_reason() {
    let base = ["evaluate", "--model", DQN];
    let cases: [(&[&str], &str); 10] = [
        (
            &["--push-probability", "1.5", "--push-force", "5"],
            "outside [0, 1]",
        ),
        (
            &["--push-probability", "-0.1", "--push-force", "5"],
            "outside [0, 1]",
        ),
        (&["--push-force", "5"], "need both --push-probability"),
        (&["--obs-noise", "0,-0.1,0,0"], "x_dot"),
        (
            &["--obs-noise", "0.1,0.1"],
            "observation noise has 2 values but cartpole observes 4",
        ),
        (
            &["--torque-noise", "0.1"],
            "no parameter `torque_noise_max`",
        ),
        (&["--param", "wind=3"], "no parameter `wind`"),
        (&["--param", "gravity"], "is not NAME=VALUE"),
        (&["--masspole", "0"], "`masspole` is 0"),
        (&["--length=-0.5"], "`length` is -0.5"),
    ];
    for (extra, message) in cases {
        let args: Vec<&str> = base.iter().chain(extra).copied().collect();
        refused(&args, message);
    }
    refused(
        &["evaluate", "--model", DQN, "--obs-noise-scale=-1"],
        "at least 0",
    );
    refused(
        &["evaluate", "--model", DQN, "--force-mag", "0"],
        "force_mag",
    );
}

#[test]
fn render_draws_every_step_and_animate_writes_a_gif_atomically() {
    let dir = tempfile::tempdir().unwrap();
    let out = cartpole()
        .args([
            "evaluate",
            "--model",
            Q,
            "--episodes",
            "1",
            "--render",
            "--fps",
            "0",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let lengths = json_of(&["evaluate", "--model", Q, "--episodes", "1"])["lengths"][0]
        .as_u64()
        .unwrap();
    assert!(text.contains("step 0/500"));
    assert!(text.contains(&format!("step {lengths}/500")));
    assert!(!text.contains(&format!("step {}/500", lengths + 1)));
    let frames = text.lines().filter(|l| l.starts_with("step ")).count() as u64;
    assert_eq!(frames, lengths + 1);
    assert_eq!(
        text.lines()
            .filter(|l| l.contains('[') && l.contains(']'))
            .count() as u64,
        lengths + 1,
        "one cart per frame"
    );
    assert!(text.contains(&format!("{lengths} steps")));

    let gif = dir.path().join("episode.gif");
    cartpole()
        .args(["evaluate", "--model", DQN, "--episodes", "1", "--animate"])
        .arg(&gif)
        .args(["--push-probability", "0.05", "--push-force", "20"])
        .assert()
        .success();
    let bytes = std::fs::read(&gif).unwrap();
    assert_eq!(&bytes[..6], b"GIF89a");
    assert_eq!(
        files_in(dir.path()),
        ["episode.gif"],
        "no temporary file left"
    );
    refused(
        &[
            "evaluate",
            "--model",
            DQN,
            "--animate",
            dir.path().join("missing/e.gif").to_str().unwrap(),
        ],
        "does not exist; create it first",
    );
}

#[test]
fn robustness_prints_curves_whose_zero_level_is_the_plain_evaluation() {
    let dir = tempfile::tempdir().unwrap();
    let svg = dir.path().join("robust.svg");
    let report = json_of(&[
        "robustness",
        "--model",
        Q,
        "--model",
        DQN,
        "--label",
        "tabular",
        "--label",
        "dqn",
        "--vary",
        "push-force",
        "--levels",
        "0,30",
        "--episodes",
        "20",
        "--plot",
        svg.to_str().unwrap(),
    ]);
    let curves = report["curves"].as_array().unwrap();
    assert_eq!(curves.len(), 2);
    assert_eq!(curves[1]["label"], "dqn");
    let plain = json_of(&["evaluate", "--model", DQN, "--episodes", "20"]);
    let zero = &curves[1]["points"][0];
    assert_eq!(zero["mean"], plain["mean"]);
    assert_eq!(zero["success"], plain["share_reaching_limit"]);
    assert!(
        curves[1]["points"][1]["mean"].as_f64().unwrap() < zero["mean"].as_f64().unwrap(),
        "30 N pushes shorten the episodes"
    );
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("<svg") && text.contains("dqn"));

    refused(
        &[
            "robustness",
            "--model",
            DQN,
            "--vary",
            "wind",
            "--levels",
            "1",
        ],
        "cartpole has no parameter `wind`; its parameters are: force_mag, gravity",
    );
    refused(
        &[
            "robustness",
            "--model",
            DQN,
            "--vary",
            "masspole",
            "--levels",
            "0.1,0",
        ],
        "`masspole` is 0",
    );
    refused(
        &[
            "robustness",
            "--model",
            DQN,
            "--label",
            "a",
            "--label",
            "b",
            "--vary",
            "length",
            "--levels",
            "1",
        ],
        "one --label per --model",
    );
    refused(
        &[
            "robustness",
            "--model",
            DQN,
            "--vary",
            "length",
            "--levels",
            "1",
            "--plot",
            dir.path().join("no/such.svg").to_str().unwrap(),
        ],
        "does not exist",
    );
}

#[test]
fn the_policy_heatmap_is_an_svg_for_both_kinds_of_model() {
    let dir = tempfile::tempdir().unwrap();
    for (model, name) in [(Q, "q.svg"), (DQN, "dqn.svg")] {
        let path = dir.path().join(name);
        cartpole()
            .args(["plot-policy", "--model", model, "--out"])
            .arg(&path)
            .args(["--cells", "20"])
            .assert()
            .success();
        let svg = std::fs::read_to_string(&path).unwrap();
        assert!(svg.starts_with("<svg"));
        assert!(svg.contains("push left") && svg.contains("push right"));
        // At least one run of cells per row of the 20 x 20 grid.
        assert!(svg.matches("<rect").count() >= 20, "{svg}");
    }
    refused(
        &[
            "plot-policy",
            "--model",
            Q,
            "--out",
            "/nonexistent-folder/p.svg",
        ],
        "the folder '/nonexistent-folder' does not exist",
    );
    refused(
        &[
            "plot-policy",
            "--model",
            "no-such-model.json",
            "--out",
            "p.svg",
        ],
        "no-such-model.json",
    );
}

const TINY_DQN: &str = "total_timesteps = 1500\nlearning_starts = 100\neval_interval = 500\neval_episodes = 10\ncheckpoint_interval = 1000\n[network]\nhidden = [16]\n";

#[test]
fn compare_trains_both_learners_saves_them_and_plots_learning_curves() {
    let dir = tempfile::tempdir().unwrap();
    let q = dir.path().join("q.toml");
    std::fs::write(
        &q,
        "max_episodes = 150\nsolved_length = 30\nsolved_streak = 10\n",
    )
    .unwrap();
    let dqn = dir.path().join("dqn.toml");
    std::fs::write(&dqn, TINY_DQN).unwrap();
    let out = dir.path().join("runs");
    let plot = dir.path().join("learning.svg");
    let report = json_of(&[
        "compare",
        "--seeds",
        "0..2",
        "--q-config",
        q.to_str().unwrap(),
        "--dqn-config",
        dqn.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--episodes",
        "10",
        "--plot",
        plot.to_str().unwrap(),
    ]);
    let learners = report["learners"].as_array().unwrap();
    assert_eq!(learners.len(), 2);
    for l in learners {
        assert_eq!(l["runs"], 2);
        for s in l["seeds"].as_array().unwrap() {
            assert!(s["error"].is_null(), "{s}");
            assert_eq!(s["eval"]["episodes"], 10);
            assert!(Path::new(s["model"].as_str().unwrap()).exists());
        }
    }
    // The tabular models saved by compare evaluate to the same figures compare printed.
    let seed0 = &learners[0]["seeds"][0];
    let again = json_of(&[
        "evaluate",
        "--model",
        seed0["model"].as_str().unwrap(),
        "--episodes",
        "10",
    ]);
    assert_eq!(again["lengths"], seed0["eval"]["lengths"]);
    let dqn0 = &learners[1]["seeds"][0];
    let again = json_of(&[
        "evaluate",
        "--model",
        dqn0["model"].as_str().unwrap(),
        "--episodes",
        "10",
    ]);
    assert_eq!(again["lengths"], dqn0["eval"]["lengths"]);
    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(svg.contains("tabular Q-learning (2 seeds)") && svg.contains("DQN (2 seeds)"));

    // The markdown table names both learners and every row.
    cartpole()
        .args([
            "compare",
            "--seeds",
            "0..1",
            "--episodes",
            "5",
            "--length",
            "0.8",
            "--overwrite",
        ])
        .args(["--q-config", q.to_str().unwrap()])
        .args(["--dqn-config", dqn.to_str().unwrap()])
        .args(["--out", out.to_str().unwrap()])
        .assert()
        .success()
        .stdout(predicate::str::contains("| | tabular Q-learning | DQN |"))
        .stdout(predicate::str::contains(
            "std of model mean return across seeds",
        ));
}

#[test]
fn a_dqn_sweep_runs_its_variants_and_checks_them_on_load() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("tiny.toml"), TINY_DQN).unwrap();
    let sweep = dir.path().join("sweep.toml");
    std::fs::write(
        &sweep,
        "title = \"t\"\nlearner = \"dqn\"\nseeds = \"0..2\"\nbase = \"tiny.toml\"\n\
         [[variant]]\nlabel = \"relu\"\n\
         [[variant]]\nlabel = \"tanh\"\nset = { network.activation = \"tanh\" }\n\
         [[variant]]\nlabel = \"eps\"\nset = { exploration = { kind = \"multiplicative\", start = 1.0, factor = 0.99, min = 0.05 } }\n",
    )
    .unwrap();
    let report = json_of(&["sweep", sweep.to_str().unwrap()]);
    assert_eq!(report["learner"], "dqn");
    let runs = report["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 6);
    assert!(runs.iter().all(|r| r["error"].is_null()));
    // A variant's run equals training its configuration directly.
    let direct = json_of(&[
        "train-dqn",
        "--config",
        dir.path().join("tiny.toml").to_str().unwrap(),
        "--seed",
        "1",
        "--out",
        dir.path().join("direct").to_str().unwrap(),
    ]);
    let run = runs
        .iter()
        .find(|r| r["variant"] == 0 && r["seed"] == 1)
        .unwrap();
    assert_eq!(run["best_score"], direct["best"]["mean"]);

    std::fs::write(
        &sweep,
        "title = \"t\"\nlearner = \"dqn\"\nbase = \"tiny.toml\"\n[[variant]]\nlabel = \"bad\"\nset = { gamma = 1.5 }\n",
    )
    .unwrap();
    refused(&["sweep", sweep.to_str().unwrap()], "variant 'bad'");
}
