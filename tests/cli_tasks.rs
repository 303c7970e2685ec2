//! The task family through the `cartpole` binary: `--env` on every command that trains, models
//! that carry their task, and bad task input refused with the reason.

use std::path::Path;

mod common;
use common::{cartpole, json_of, refused};

const TASKS: [&str; 3] = ["acrobot", "mountain-car", "cartpole-swingup"];

fn write(dir: &Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

/// A small tabular config of `task`, built on its shipped config.
fn small_q_config(dir: &Path, task: &str) -> String {
    let shipped = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("configs/qlearning-{task}.toml")),
    )
    .unwrap();
    let small = shipped
        .lines()
        .map(|l| {
            if l.starts_with("max_episodes") {
                "max_episodes = 3".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    write(dir, &format!("q-{task}.toml"), &small)
}

#[test]
fn train_q_and_evaluate_run_on_every_task_with_its_own_shape() {
    let dir = tempfile::tempdir().unwrap();
    for task in TASKS {
        let config = small_q_config(dir.path(), task);
        let out = dir.path().join(format!("{task}.json"));
        let trained = json_of(&[
            "train-q",
            "--env",
            task,
            "--config",
            &config,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(trained["env"], task);
        assert_eq!(trained["episodes"], 3);
        let file: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
        let actions = file["table"]["values"][0].as_array().unwrap().len();
        assert_eq!(actions, 3, "{task} has three actions");
        let eval = json_of(&[
            "evaluate",
            "--model",
            out.to_str().unwrap(),
            "--episodes",
            "4",
        ]);
        assert_eq!(eval["env"], task);
        assert_eq!(eval["episodes"], 4);
        let returns = eval["returns"].as_array().unwrap();
        assert_eq!(returns.len(), 4);
        if task != "cartpole-swingup" {
            // Acrobot and MountainCar pay -1 per step.
            assert!(returns.iter().all(|r| r.as_f64().unwrap() < 0.0), "{eval}");
        }
    }
}

#[test]
fn train_dqn_trains_another_task_and_its_checkpoint_records_the_task() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("acro");
    let report = json_of(&[
        "train-dqn",
        "--env",
        "acrobot",
        "--total-timesteps",
        "1100",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(report["counters"]["env_steps"], 1100);
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("last/checkpoint.json")).unwrap())
            .unwrap();
    assert_eq!(meta["config"]["env"]["task"], "acrobot");
    assert_eq!(meta["tensors"][0]["shape"][0], 6, "six observed values in");
    let last = meta["tensors"].as_array().unwrap().last().unwrap().clone();
    assert_eq!(last["shape"][0], 3, "three Q-values out");
    let eval = json_of(&[
        "evaluate",
        "--model",
        out.to_str().unwrap(),
        "--episodes",
        "3",
    ]);
    assert_eq!(eval["env"], "acrobot");
    // The run resumes on its task and goes on where it stopped.
    let resumed = json_of(&["train-dqn", "--resume", out.to_str().unwrap()]);
    assert_eq!(
        resumed["counters"]["env_steps"], 1100,
        "the budget was spent"
    );
}

#[test]
fn a_config_of_another_task_or_an_unknown_task_is_refused() {
    refused(
        &["train-q", "--env", "lunar-lander"],
        "unknown task 'lunar-lander'; the tasks are: cartpole, acrobot, mountain-car, cartpole-swingup, cartpole-physical, pendulum, mountain-car-continuous",
    );
    refused(
        &[
            "train-q",
            "--env",
            "acrobot",
            "--config",
            "configs/qlearning.toml",
        ],
        "trains on cartpole but --env says acrobot",
    );
    // A task no config is shipped for names what to do instead of a file it never asked for.
    refused(
        &["train-q", "--env", "pendulum"],
        "there is no shipped qlearning config for pendulum (no built-in 'configs/qlearning-pendulum.toml'); pass --config FILE",
    );
    let dir = tempfile::tempdir().unwrap();
    let wrong_key = write(
        dir.path(),
        "wrong.toml",
        "[env]\ntask = \"acrobot\"\nmasspole = 0.2\n",
    );
    refused(
        &[
            "train-dqn",
            "--config",
            &wrong_key,
            "--total-timesteps",
            "10",
        ],
        "[env] of task acrobot: unknown field `masspole`",
    );
    let bad_value = write(
        dir.path(),
        "bad.toml",
        "[env]\ntask = \"mountain-car\"\nforce = -0.001\n",
    );
    refused(
        &["train-dqn", "--config", &bad_value],
        "parameter `force` is -0.001",
    );
    let zero_dt = write(dir.path(), "dt.toml", "[env]\ntask = \"acrobot\"\ndt = 0\n");
    refused(&["train-dqn", "--config", &zero_dt], "parameter `dt` is 0");
    let q_width = write(
        dir.path(),
        "qw.toml",
        "buckets = [1, 1, 6, 3]\n[env]\ntask = \"acrobot\"\n",
    );
    refused(
        &["train-q", "--config", &q_width],
        "buckets has 4 values but the task observes 6",
    );
    assert!(
        std::fs::read_dir(dir.path()).unwrap().count() == 4,
        "nothing was written beside the configs"
    );
}

#[test]
fn a_model_evaluated_on_another_task_is_refused() {
    refused(
        &[
            "evaluate",
            "--model",
            "models/dqn-acrobot-v1",
            "--env",
            "cartpole",
        ],
        "it was trained on acrobot (6 observations, 3 actions) and cannot act in cartpole",
    );
    refused(
        &[
            "evaluate",
            "--model",
            "models/q-table.json",
            "--env",
            "mountain-car",
        ],
        "it was trained on cartpole",
    );
    let ok = json_of(&[
        "evaluate",
        "--model",
        "models/dqn-acrobot-v1",
        "--env",
        "acrobot",
        "--episodes",
        "2",
    ]);
    assert_eq!(ok["env"], "acrobot");
    refused(
        &[
            "robustness",
            "--model",
            "models/dqn-acrobot-v1",
            "--model",
            "models/dqn-cartpole-v1",
            "--vary",
            "obs-noise-scale",
            "--levels",
            "0",
        ],
        "was trained on cartpole but the first on acrobot",
    );
}

#[test]
fn disturbances_a_task_lacks_are_refused_and_its_own_apply() {
    let dir = tempfile::tempdir().unwrap();
    let config = small_q_config(dir.path(), "acrobot");
    let model = dir.path().join("a.json");
    cartpole()
        .args(["train-q", "--config", &config, "--out"])
        .arg(&model)
        .assert()
        .success();
    let m = model.to_str().unwrap();
    refused(
        &["evaluate", "--model", m, "--length", "1"],
        "task acrobot has no parameter `length`",
    );
    refused(
        &["evaluate", "--model", m, "--obs-noise", "0.1,0.1,0.1,0.1"],
        "acrobot observes 6",
    );
    let noisy = json_of(&[
        "evaluate",
        "--model",
        m,
        "--episodes",
        "5",
        "--torque-noise",
        "0.5",
    ]);
    // Gymnasium's own noisy episodes are matched bit for bit in tests/task_fidelity.rs.
    assert_eq!(noisy["physics"]["torque_noise_max"], 0.5);
    let again = json_of(&[
        "evaluate",
        "--model",
        m,
        "--episodes",
        "5",
        "--torque-noise",
        "0.5",
    ]);
    assert_eq!(noisy["returns"], again["returns"], "and repeats");
    // On a policy that reaches the goal, the noise changes how fast it gets there.
    let dqn = "models/dqn-acrobot-v1";
    let plain = json_of(&["evaluate", "--model", dqn, "--episodes", "5"]);
    let shaken = json_of(&[
        "evaluate",
        "--model",
        dqn,
        "--episodes",
        "5",
        "--torque-noise",
        "0.5",
    ]);
    assert_ne!(plain["lengths"], shaken["lengths"], "torque noise acts");
    // Pushes are torques on the joint, in N m.
    let pushed = |force: &str| {
        json_of(&[
            "evaluate",
            "--model",
            dqn,
            "--episodes",
            "5",
            "--push-probability",
            "0.2",
            "--push-force",
            force,
        ])
    };
    let (once, twice) = (pushed("2"), pushed("2"));
    assert_ne!(plain["lengths"], once["lengths"], "pushes act");
    assert_eq!(once["lengths"], twice["lengths"], "and repeat");
}

#[test]
fn render_animate_and_plot_policy_draw_every_task() {
    let dir = tempfile::tempdir().unwrap();
    for task in TASKS {
        let config = small_q_config(dir.path(), task);
        let model = dir.path().join(format!("{task}.json"));
        cartpole()
            .args(["train-q", "--config", &config, "--out"])
            .arg(&model)
            .assert()
            .success();
        let m = model.to_str().unwrap();
        let out = cartpole()
            .args([
                "evaluate",
                "--model",
                m,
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
        assert!(text.contains("step 0/") && text.contains('@'), "{task}");
        let gif = dir.path().join(format!("{task}.gif"));
        cartpole()
            .args(["evaluate", "--model", m, "--episodes", "1", "--animate"])
            .arg(&gif)
            .assert()
            .success();
        assert_eq!(&std::fs::read(&gif).unwrap()[..6], b"GIF89a");
        let svg = dir.path().join(format!("{task}.svg"));
        cartpole()
            .args(["plot-policy", "--model", m, "--cells", "8", "--out"])
            .arg(&svg)
            .assert()
            .success();
        assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    }
    let m = dir.path().join("mountain-car.json");
    refused(
        &[
            "plot-policy",
            "--model",
            m.to_str().unwrap(),
            "--x",
            "theta",
            "--out",
            "x.svg",
        ],
        "mountain-car observes position, velocity",
    );
}

#[test]
fn sweeps_and_compare_take_the_task() {
    let dir = tempfile::tempdir().unwrap();
    let base = small_q_config(dir.path(), "mountain-car");
    let sweep = write(
        dir.path(),
        "sweep.toml",
        &format!(
            "title = \"t\"\nlearner = \"q-learning\"\nenv = \"mountain-car\"\nseeds = \"0..2\"\nbase = \"{}\"\n[[variant]]\nlabel = \"a\"\n",
            Path::new(&base).file_name().unwrap().to_str().unwrap()
        ),
    );
    let report = json_of(&["sweep", &sweep]);
    assert_eq!(report["env"], "mountain-car");
    assert_eq!(report["runs"].as_array().unwrap().len(), 2);
    let mismatch = write(
        dir.path(),
        "mismatch.toml",
        "title = \"t\"\nlearner = \"q-learning\"\nenv = \"acrobot\"\nbase = \"q-mountain-car.toml\"\n[[variant]]\nlabel = \"a\"\n",
    );
    refused(
        &["sweep", &mismatch],
        "the base config trains on \"mountain-car\"",
    );
    refused(
        &[
            "compare",
            "--q-config",
            "configs/qlearning-acrobot.toml",
            "--dqn-config",
            "configs/dqn.toml",
        ],
        "the tabular config trains on acrobot but the DQN config on cartpole",
    );
}
