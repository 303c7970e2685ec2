//! `compare --with`: the other learners and a controller beside the report's two, on the same
//! seeds and episodes, each model where the table says and evaluating as the table says, a
//! population's seed what it is alone, and a learner of another task refused before anything
//! trains.

mod common;

use common::{json_of, refused};

#[test]
fn every_learner_and_the_controller_sit_in_one_table() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("compare");
    let report = json_of(&[
        "compare",
        "--seeds",
        "0..3",
        "--episodes",
        "20",
        "--with",
        "cma-es,dagger,ppo,lqr",
        "--out",
        out.to_str().unwrap(),
    ]);
    let learners = report["learners"].as_array().unwrap();
    let names: Vec<&str> = learners
        .iter()
        .map(|l| l["learner"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "tabular Q-learning",
            "DQN",
            "CMA-ES",
            "DAgger",
            "PPO",
            "LQR (controller)"
        ]
    );
    for l in &learners[2..5] {
        assert_eq!(l["runs"], 3, "{l}");
        for run in l["seeds"].as_array().unwrap() {
            // Each model is saved, and `evaluate` on the same episodes agrees with the table.
            let model = run["model"].as_str().unwrap();
            let evaluated = json_of(&[
                "evaluate",
                "--model",
                model,
                "--episodes",
                "20",
                "--seed",
                "1000000",
            ]);
            assert_eq!(evaluated["mean"], run["eval"]["mean"], "{model}");
        }
    }
    // PPO's seeds train as one population, each what `train-pg --seed` gives alone.
    let alone = dir.path().join("ppo-alone");
    let alone = json_of(&["train-pg", "--seed", "1", "--out", alone.to_str().unwrap()]);
    let ppo = &learners[4]["seeds"][1];
    assert_eq!(ppo["seed"], 1);
    assert_eq!(
        ppo["env_steps_to_solve"], alone["solved_at"]["env_steps"],
        "{alone}"
    );
    // The controller is designed, not trained: one model, no steps, and it holds the pole.
    let lqr = &learners[5];
    assert_eq!(lqr["runs"], 1);
    assert_eq!(lqr["seeds"][0]["env_steps"], 0);
    assert_eq!(lqr["eval_mean"], 500.0);
    let beats: Vec<&str> = report["dqn_beats_others"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p[0].as_str().unwrap())
        .collect();
    assert_eq!(beats, ["CMA-ES", "DAgger", "PPO", "LQR (controller)"]);
}

#[test]
fn a_learner_of_another_task_is_refused_before_training() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("compare");
    refused(
        &[
            "compare",
            "--env",
            "acrobot",
            "--with",
            "lqr",
            "--out",
            out.to_str().unwrap(),
        ],
        "LQR (controller) acts in cartpole but the comparison is on acrobot",
    );
    assert!(!out.exists());
}
