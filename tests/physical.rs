//! The physical cart-pole against an independent implementation of the same equations
//! (`tests/data/make_physical_fixtures.py`: the Newton-Euler equations solved as a linear
//! system with NumPy, and the step around them written again), and CartPole models acting on it.

mod common;

use cartpole_rl::tasks::physical::Params;
use cartpole_rl::tasks::{Env, Task};
use common::{json_of, refused};

fn fixtures() -> serde_json::Value {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/physical_fixtures.json"
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn close(a: f64, b: f64, what: &str) {
    // The closed form and the linear solve round differently: agreement to 1e-10 relative.
    assert!(
        (a - b).abs() <= 1e-10 * (1.0 + b.abs()),
        "{what}: {a} against the reference's {b}"
    );
}

fn params(p: &serde_json::Value) -> Params {
    let mut params = Params::default();
    for (k, v) in p.as_object().unwrap() {
        let v = v.as_f64().unwrap();
        match k.as_str() {
            "cart_friction" => params.cart_friction = v,
            "masspole" => params.masspole = v,
            "x_noise" => params.x_noise = v,
            "theta_noise" => params.theta_noise = v,
            other => panic!("unexpected parameter {other}"),
        }
    }
    params
}

#[test]
fn the_accelerations_are_the_newton_euler_equations_solution() {
    let f = fixtures();
    let cases = f["accelerations"].as_array().unwrap();
    let mut negative_normal = 0;
    for (i, c) in cases.iter().enumerate() {
        let p = params(&c["params"]);
        let s: Vec<f64> = serde_json::from_value(c["state"].clone()).unwrap();
        let (x_acc, theta_acc, normal) =
            p.accelerations(&[s[0], s[1], s[2], s[3]], c["force"].as_f64().unwrap());
        close(
            x_acc,
            c["x_acc"].as_f64().unwrap(),
            &format!("case {i} x_ddot"),
        );
        close(
            theta_acc,
            c["theta_acc"].as_f64().unwrap(),
            &format!("case {i} theta_ddot"),
        );
        close(
            normal,
            c["normal"].as_f64().unwrap(),
            &format!("case {i} N_c"),
        );
        negative_normal += usize::from(normal < 0.0);
    }
    assert!(
        negative_normal > 10,
        "the fixture covers a cart lifting off the track"
    );
}

#[test]
fn episodes_step_observe_and_draw_noise_as_the_reference_does() {
    let f = fixtures();
    for e in f["episodes"].as_array().unwrap() {
        let task = Task::CartPolePhysical(params(&e["params"]));
        let seed = e["seed"].as_u64().unwrap();
        let mut env = Env::new(&task, seed);
        let steps = e["steps"].as_array().unwrap();
        let actions = e["actions"].as_array().unwrap();
        for (k, step) in steps.iter().enumerate() {
            if k > 0 {
                env.step(actions[k - 1].as_u64().unwrap() as usize).unwrap();
            }
            let state = env.state();
            let what = |name: &str, i: usize| format!("seed {seed} step {k} {name}[{i}]");
            for i in 0..4 {
                close(
                    state[i],
                    step["state"][i].as_f64().unwrap(),
                    &what("state", i),
                );
                close(
                    state[6 + i],
                    step["obs"][i].as_f64().unwrap(),
                    &what("observation", i),
                );
            }
        }
        assert!(env.status() != cartpole_rl::tasks::Status::Running || steps.len() == 201);
    }
}

#[test]
fn cartpole_models_act_on_it_and_others_are_refused() {
    for model in ["models/dqn-cartpole-v1", "models/lqr-cartpole.json"] {
        let sim = json_of(&["evaluate", "--model", model, "--episodes", "20"]);
        let physical = json_of(&[
            "evaluate",
            "--model",
            model,
            "--env",
            "cartpole-physical",
            "--episodes",
            "20",
        ]);
        assert_eq!(physical["env"], "cartpole-physical");
        // The reality gap: both lose most of their return on the rig's physics.
        assert!(
            physical["mean"].as_f64().unwrap() < sim["mean"].as_f64().unwrap() - 100.0,
            "{model}: {sim} against {physical}"
        );
    }
    refused(
        &[
            "evaluate",
            "--model",
            "models/dqn-acrobot-v1",
            "--env",
            "cartpole-physical",
        ],
        "cannot act in cartpole-physical",
    );
}
