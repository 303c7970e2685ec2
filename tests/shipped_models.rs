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

#[test]
fn the_shipped_dqn_reproduces_its_recorded_evaluation() {
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/models/dqn-cartpole-v1/checkpoint.json"
        ))
        .unwrap(),
    )
    .unwrap();
    let seed = meta["config"]["eval_seed"].as_u64().unwrap().to_string();
    let episodes = meta["config"]["eval_episodes"]
        .as_u64()
        .unwrap()
        .to_string();
    let eval = evaluate(&[
        "--model",
        "models/dqn-cartpole-v1",
        "--seed",
        &seed,
        "--episodes",
        &episodes,
    ]);
    assert_eq!(eval["mean"], meta["evaluation"]["mean"]);
    // Older files record the shortest episode as an integer; it is the lowest return.
    assert_eq!(eval["min"].as_f64(), meta["evaluation"]["min"].as_f64());
    assert!(eval["mean"].as_f64().unwrap() >= 475.0);
    let unseen = evaluate(&["--model", "models/dqn-cartpole-v1"]);
    assert_eq!(
        unseen["mean"], 500.0,
        "models/README.md records this figure"
    );
}

#[test]
fn the_shipped_q_table_evaluates_as_recorded() {
    let eval = evaluate(&["--model", "models/q-table.json"]);
    assert_eq!(eval["mean"], 251.79, "models/README.md records this figure");
    assert_eq!(eval["share_reaching_limit"], 0.0);
}
