//! `reality-gap`: every arm trains and is evaluated on both systems as the table says, the
//! fine-tuned models start from the plain ones, and a config of another task is refused before
//! anything trains.

mod common;

use common::{json_file, json_of, refused};

#[test]
fn every_arm_trains_and_evaluates_on_both_systems() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("gap");
    let out_s = out.to_str().unwrap();
    let r = json_of(&[
        "reality-gap",
        "--seeds",
        "0..2",
        "--episodes",
        "10",
        "--finetune-steps",
        "3000",
        "--out",
        out_s,
    ]);
    let arms: Vec<&str> = r["arms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["arm"].as_str().unwrap())
        .collect();
    assert_eq!(
        arms,
        ["plain", "randomized", "fine-tuned", "scratch", "LQR"]
    );
    let arm = |name: &str| {
        r["arms"]
            .as_array()
            .unwrap()
            .iter()
            .find(|a| a["arm"] == name)
            .unwrap()
            .clone()
    };
    let plain = arm("plain");
    assert_eq!(plain["models"], 2);
    // The gap: the plain models lose most of their return on the physical model.
    for (sim, phys) in plain["simulation"]
        .as_array()
        .unwrap()
        .iter()
        .zip(plain["physical"].as_array().unwrap())
    {
        assert!(
            phys.as_f64().unwrap() < sim.as_f64().unwrap() - 100.0,
            "{plain}"
        );
    }
    // A fine-tuned model started from its seed's plain model and evaluates as the table says.
    for seed in 0..2 {
        let best = out.join(format!("fine-tuned/seed-{seed}/best"));
        let meta = json_file(&best.join("checkpoint.json"));
        let init = meta["config"]["init_weights"].as_str().unwrap();
        assert!(init.ends_with(&format!("plain/seed-{seed}/best")), "{init}");
        assert_eq!(meta["config"]["env"]["task"], "cartpole-physical");
        let evaluated = json_of(&[
            "evaluate",
            "--model",
            best.to_str().unwrap(),
            "--env",
            "cartpole-physical",
            "--episodes",
            "10",
        ]);
        assert_eq!(evaluated["mean"], arm("fine-tuned")["physical"][seed]);
    }
    assert_eq!(
        arm("fine-tuned")["physical_steps"]
            .as_array()
            .unwrap()
            .len(),
        2
    );
    assert_eq!(arm("LQR")["models"], 1);
    assert!(r["randomized_beats_plain"]["estimate"].is_number());
}

#[test]
fn a_config_of_another_task_is_refused_before_training() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("gap");
    refused(
        &[
            "reality-gap",
            "--config",
            "dqn-acrobot",
            "--out",
            out.to_str().unwrap(),
        ],
        "the reality gap is measured from CartPole",
    );
    refused(
        &[
            "reality-gap",
            "--randomized-config",
            "dqn",
            "--out",
            out.to_str().unwrap(),
        ],
        "does not randomise anything",
    );
    assert!(!out.exists());
}

#[test]
fn init_weights_that_cannot_start_the_run_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    for (body, message) in [
        (
            "init_weights = \"models/dqn-cartpole-v1\"\nnormalize_observations = true\n[network]\nhidden = [64, 64]\n",
            "its network has hidden layers [24, 24] (Relu) and this run's [64, 64] (Relu)",
        ),
        (
            "init_weights = \"models/dqn-cartpole-v1\"\n",
            "it was trained with normalize_observations = true; set the same here",
        ),
        (
            "init_weights = \"models/dqn-acrobot-v1\"\n",
            "it acts in acrobot and this run trains on cartpole",
        ),
        ("init_weights = \"no-such-run\"\n", "no-such-run"),
    ] {
        let config = dir.path().join("ft.toml");
        std::fs::write(&config, body).unwrap();
        refused(
            &[
                "train-dqn",
                "--config",
                config.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            message,
        );
        assert!(!out.exists(), "{body}: a refused run leaves no folder");
    }
}
