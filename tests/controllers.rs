//! The classical controllers play as saved models do: LQR balances CartPole, a controller
//! designed for a longer pole balances it where the nominal one fails, the energy-based
//! swing-up swings the pole up and holds it, and a controller for a task it cannot control is
//! refused by name.

mod common;

use common::{json_of, refused};

fn evaluate(model: &str, extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "evaluate",
        "--model",
        model,
        "--episodes",
        "100",
        "--seed",
        "0",
    ];
    args.extend(extra);
    json_of(&args)
}

/// A controller file in `dir`: `controller` designed for `env`.
fn controller_file(dir: &std::path::Path, name: &str, controller: &str, env: &str) -> String {
    let path = dir.join(name);
    let body = format!(
        r#"{{"format": "cartpole-rl/controller", "format_version": 1, "controller": {controller}, "env": {env}}}"#
    );
    std::fs::write(&path, body).unwrap();
    path.to_str().unwrap().to_string()
}

#[test]
fn lqr_balances_and_its_gains_follow_the_pole() {
    let nominal = evaluate("models/lqr-cartpole.json", &[]);
    assert_eq!(nominal["share_reaching_limit"], 1.0, "{nominal}");
    let dir = tempfile::tempdir().unwrap();
    let long = controller_file(
        dir.path(),
        "lqr-long.json",
        r#"{"kind": "lqr"}"#,
        r#"{"task": "cartpole", "length": 2.0}"#,
    );
    // On a pole four times as long, the nominal gains lose it; gains designed for it hold it.
    let nominal_on_long = evaluate("models/lqr-cartpole.json", &["--length", "2"]);
    let designed = evaluate(&long, &["--length", "2"]);
    assert!(
        nominal_on_long["share_reaching_limit"].as_f64().unwrap() < 0.1,
        "{nominal_on_long}"
    );
    assert_eq!(designed["share_reaching_limit"], 1.0, "{designed}");
}

#[test]
fn the_energy_swingup_swings_up_and_holds_the_pole() {
    let r = evaluate("models/energy-swingup.json", &[]);
    // 95 of these 100 episodes last the 1,000 steps (measured); the bound leaves margin.
    assert!(r["share_reaching_limit"].as_f64().unwrap() >= 0.85, "{r}");
    assert!(r["mean"].as_f64().unwrap() > 700.0, "{r}");
}

#[test]
fn a_controller_is_refused_where_it_cannot_work() {
    let dir = tempfile::tempdir().unwrap();
    let acrobot = controller_file(
        dir.path(),
        "lqr-acrobot.json",
        r#"{"kind": "lqr"}"#,
        r#"{"task": "acrobot"}"#,
    );
    refused(
        &["evaluate", "--model", &acrobot],
        "the lqr controller works on cartpole and cartpole-swingup, not acrobot",
    );
    let cartpole = r#"{"task": "cartpole"}"#;
    let costs = controller_file(
        dir.path(),
        "lqr-bad.json",
        r#"{"kind": "lqr", "r": 0.0}"#,
        cartpole,
    );
    refused(&["evaluate", "--model", &costs], "r above 0");
    let typo = controller_file(
        dir.path(),
        "lqr-typo.json",
        r#"{"kind": "lqr", "rr": 1.0}"#,
        cartpole,
    );
    refused(&["evaluate", "--model", &typo], "unknown field `rr`");
    // A controller on another task than it was designed for is refused as a model would be.
    refused(
        &[
            "robustness",
            "--model",
            "models/lqr-cartpole.json",
            "--model",
            "models/energy-swingup.json",
            "--vary",
            "push-force",
            "--levels",
            "0,10",
        ],
        "compare models of one task",
    );
}
