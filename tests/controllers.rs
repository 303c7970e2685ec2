//! The classical controllers play as saved models do: LQR balances CartPole, a controller
//! designed for a longer pole balances it where the nominal one fails, the energy-based
//! swing-up swings the pole up and holds it (with the discrete forces or the continuous one),
//! the energy-based pendulum swing-up does with its continuous torque, and a controller for a
//! task it cannot control is refused by name.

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
fn the_energy_pendulum_swings_up_with_its_continuous_torque_and_lqr_holds_it() {
    let r = evaluate("models/energy-pendulum.json", &[]);
    // -144.7 on these 100 episodes (measured); the bound leaves margin. Every one is swung up
    // and held: the worst costs what a swing from hanging down costs.
    assert!(r["mean"].as_f64().unwrap() > -170.0, "{r}");
    assert!(r["min"].as_f64().unwrap() > -450.0, "{r}");
    // It acts with the continuous torque: one episode is the task stepped with the torques the
    // controller's own force gives, clipped, and not the discrete twin's.
    let inside = common::plays_the_pendulum_with_its_torques(
        std::path::Path::new("models/energy-pendulum.json"),
        0,
    );
    assert!(inside > 10, "LQR's torques are not only the bounds");
}

#[test]
fn the_swing_ups_energy_controller_acts_with_its_continuous_force_too() {
    let r = evaluate("models/energy-swingup-continuous.json", &[]);
    // 89 of these 100 episodes last the 1,000 steps (measured).
    assert!(r["share_reaching_limit"].as_f64().unwrap() >= 0.8, "{r}");
    let discrete = evaluate("models/energy-swingup.json", &[]);
    assert_ne!(r["mean"], discrete["mean"]);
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
    let path = dir.path().join("lqr-continuous.json");
    std::fs::write(
        &path,
        r#"{"format": "cartpole-rl/controller", "format_version": 1, "controller": {"kind": "lqr"}, "action": "continuous", "env": {"task": "cartpole"}}"#,
    )
    .unwrap();
    refused(
        &["evaluate", "--model", path.to_str().unwrap()],
        "cartpole has discrete actions only; drop `action = \"continuous\"`",
    );
    let pendulum = controller_file(
        dir.path(),
        "energy-pendulum-on-acrobot.json",
        r#"{"kind": "energy-pendulum"}"#,
        r#"{"task": "acrobot"}"#,
    );
    refused(
        &["evaluate", "--model", &pendulum],
        "the energy-pendulum controller works on pendulum, not acrobot",
    );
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

/// The Riccati iteration's gains against SciPy's `solve_discrete_are` on the same matrices
/// (`tests/data/make_lqr_fixtures.py`), and the gains of the task's own linearisation against
/// the same: the analytic Euler step of each parameter set.
#[test]
fn lqr_gains_match_scipys_riccati_solution() {
    use cartpole_rl::control::{linearise, lqr_gain};
    use cartpole_rl::tasks::Task;
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/lqr_fixtures.json");
    let fixture: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    for case in fixture["cases"].as_array().unwrap() {
        let a: [[f64; 4]; 4] = serde_json::from_value(case["a"].clone()).unwrap();
        let b: [f64; 4] = serde_json::from_value(case["b"].clone()).unwrap();
        let q: [f64; 4] = serde_json::from_value(case["q"].clone()).unwrap();
        let r = case["r"].as_f64().unwrap();
        let scipy: [f64; 4] = serde_json::from_value(case["gain"].clone()).unwrap();
        let ours = lqr_gain(&a, &b, &q, r).unwrap();
        for i in 0..4 {
            // The iteration stops when P moves by under 1e-10 of its scale.
            assert!(
                (ours[i] - scipy[i]).abs() <= 1e-7 * scipy[i].abs().max(1.0),
                "{case}: {ours:?} against SciPy's {scipy:?}"
            );
        }
        let mut task = Task::named("cartpole").unwrap();
        for (name, value) in case["params"].as_object().unwrap() {
            task = task.with_parameter(name, value.as_f64().unwrap()).unwrap();
        }
        let (a, b) = linearise(&task).unwrap();
        let linearised = lqr_gain(&a, &b, &q, r).unwrap();
        for i in 0..4 {
            // Central differences of the step agree with its derivative to about 1e-8.
            assert!(
                (linearised[i] - scipy[i]).abs() <= 1e-5 * scipy[i].abs().max(1.0),
                "{case}: {linearised:?} against SciPy's {scipy:?}"
            );
        }
    }
}
