//! The models under models/ load and still do what models/README.md says they do.

use assert_cmd::Command;

fn evaluate(args: &[&str]) -> serde_json::Value {
    let out = Command::cargo_bin("cartpole")
        .unwrap()
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .arg("evaluate")
        .args(args)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Evaluates a shipped DQN on the seeds of its recorded evaluation and checks it gives the same
/// figures; returns the evaluation on `evaluate`'s default (unseen) seeds.
fn reproduces_its_recorded_evaluation(dir: &str, env: &str) -> serde_json::Value {
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join(dir)
                .join("checkpoint.json"),
        )
        .unwrap(),
    )
    .unwrap();
    let seed = meta["config"]["eval_seed"].as_u64().unwrap().to_string();
    let episodes = meta["config"]["eval_episodes"]
        .as_u64()
        .unwrap()
        .to_string();
    let eval = evaluate(&["--model", dir, "--seed", &seed, "--episodes", &episodes]);
    assert_eq!(eval["env"], env);
    assert_eq!(eval["mean"], meta["evaluation"]["mean"]);
    // Older files record the shortest episode as an integer; it is the lowest return.
    assert_eq!(eval["min"].as_f64(), meta["evaluation"]["min"].as_f64());
    evaluate(&["--model", dir])
}

#[test]
fn the_shipped_dqn_reproduces_its_recorded_evaluation() {
    let unseen = reproduces_its_recorded_evaluation("models/dqn-cartpole-v1", "cartpole");
    assert_eq!(
        unseen["mean"], 500.0,
        "models/README.md records this figure"
    );
}

#[test]
fn the_shipped_acrobot_dqn_reaches_the_goal_as_recorded() {
    let unseen = reproduces_its_recorded_evaluation("models/dqn-acrobot-v1", "acrobot");
    assert_eq!(
        unseen["mean"], -92.03,
        "models/README.md records this figure"
    );
    assert_eq!(unseen["share_succeeded"], 1.0);
}

#[test]
fn the_shipped_mountain_car_dqn_reaches_the_flag_as_recorded() {
    let unseen = reproduces_its_recorded_evaluation("models/dqn-mountain-car-v0", "mountain-car");
    assert_eq!(
        unseen["mean"], -108.21,
        "models/README.md records this figure"
    );
    assert_eq!(unseen["share_succeeded"], 1.0);
}

#[test]
fn the_shipped_swing_up_dqn_holds_the_pole_as_recorded() {
    let unseen =
        reproduces_its_recorded_evaluation("models/dqn-cartpole-swingup-v0", "cartpole-swingup");
    let mean = unseen["mean"].as_f64().unwrap();
    assert_eq!(
        format!("{mean:.2}"),
        "971.66",
        "models/README.md records this figure"
    );
    assert_eq!(unseen["share_reaching_limit"], 1.0);
}

#[test]
fn the_shipped_q_table_evaluates_as_recorded() {
    let eval = evaluate(&["--model", "models/q-table.json"]);
    assert_eq!(eval["mean"], 251.79, "models/README.md records this figure");
    assert_eq!(eval["share_reaching_limit"], 0.0);
}

#[test]
fn a_dqn_evaluates_the_same_whatever_the_chunk_size() {
    use cartpole_rl::eval::{self, EvalOptions, disturb::Disturbance};
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/dqn-acrobot-v1");
    let mut model = cartpole_rl::learners::load_model(&path).unwrap();
    let task = model.task;
    let mut run = |chunk: usize| {
        let options = EvalOptions {
            chunk,
            ..EvalOptions::default()
        };
        eval::evaluate_with(
            model.policy.as_mut(),
            &task,
            &Disturbance::NONE,
            40,
            7,
            options,
        )
    };
    let whole = run(4096);
    for chunk in [1, 6, 39] {
        assert_eq!(run(chunk), whole, "chunk {chunk}");
    }
}
