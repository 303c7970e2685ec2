//! The physical cart-pole against an independent implementation of the same equations
//! (`tests/data/make_physical_fixtures.py`: the Newton-Euler equations solved as a linear
//! system with NumPy, and the step around them written in its own way), every acceleration put
//! back into those equations, and CartPole models acting on it.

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

fn close_to(a: f64, b: f64, tolerance: f64, what: &str) {
    assert!(
        (a - b).abs() <= tolerance * (1.0 + b.abs()),
        "{what}: {a} against the reference's {b}"
    );
}

/// The closed form and the linear solve round differently: agreement to 1e-10 relative.
fn close(a: f64, b: f64, what: &str) {
    close_to(a, b, 1e-10, what);
}

/// How far `(x_ddot, theta_ddot, N_c)` is from the Newton-Euler equations of cart and pole
/// (the docs of `make_physical_fixtures.py`) with Coulomb friction `mu sgn(N_c x_dot) N_c`
/// (`coulomb` false: none): the largest residual, relative to the terms' size.
fn residual(p: &Params, s: &[f64], force: f64, r: (f64, f64, f64), coulomb: bool) -> f64 {
    let (x_acc, th_acc, normal) = r;
    let (m, l, g) = (p.masspole, p.length, p.gravity);
    let (sin, cos) = s[2].sin_cos();
    let h = m * (x_acc + l * th_acc * cos - l * s[3] * s[3] * sin);
    let v = m * g + m * (-l * th_acc * sin - l * s[3] * s[3] * cos);
    let sgn = |x: f64| {
        if x > 0.0 {
            1.0
        } else if x < 0.0 {
            -1.0
        } else {
            0.0
        }
    };
    let k = if coulomb {
        p.cart_friction * sgn(normal * s[1])
    } else {
        0.0
    };
    let scale = 1.0 + force.abs() + h.abs() + v.abs() + (p.cart_inertia() * x_acc).abs();
    let equations = [
        normal - (p.masscart * g + v),
        p.pole_inertia * th_acc - (l * sin * v - l * cos * h - p.pole_friction * s[3]),
        p.cart_inertia() * x_acc - (force - h - k * normal),
    ];
    equations.iter().fold(0.0, |a: f64, e| a.max(e.abs())) / scale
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
    let mut paradoxes = 0;
    let mut rig = 0;
    for (i, c) in cases.iter().enumerate() {
        let p = params(&c["params"]);
        let s: Vec<f64> = serde_json::from_value(c["state"].clone()).unwrap();
        let force = c["force"].as_f64().unwrap();
        let r = p.accelerations(&[s[0], s[1], s[2], s[3]], force);
        close(
            r.0,
            c["x_acc"].as_f64().unwrap(),
            &format!("case {i} x_ddot"),
        );
        close(
            r.1,
            c["theta_acc"].as_f64().unwrap(),
            &format!("case {i} theta_ddot"),
        );
        close(r.2, c["normal"].as_f64().unwrap(), &format!("case {i} N_c"));
        negative_normal += usize::from(r.2 < 0.0);
        let consistent = residual(&p, &s, force, r, true);
        if c["rule"] == "painleve" {
            // Neither sign was consistent: the instant is solved without the Coulomb term.
            paradoxes += 1;
            assert!(
                residual(&p, &s, force, r, false) < 1e-12,
                "case {i}: not the frictionless solution"
            );
            assert!(consistent > 1e-6, "case {i}: consistent, so not a paradox");
            for sign in [1.0, -1.0] {
                // Solved with the sign fixed, N_c comes out of the other sign.
                let fixed = fixed_sign(&p, &s, force, sign);
                assert!(fixed.2 * sign < 0.0, "case {i}: N_c > 0 assumed, {fixed:?}");
            }
        } else {
            assert!(
                consistent < 1e-12,
                "case {i}: residual {consistent} with friction of N_c's sign"
            );
        }
        if c["range"] == "rig" {
            rig += 1;
            assert_ne!(
                c["rule"], "painleve",
                "case {i}: within 12 degrees and friction up to 1"
            );
        }
    }
    assert!(
        negative_normal > 10,
        "the fixture covers a cart lifting off the track"
    );
    assert_eq!(paradoxes, 7, "the fixture's cases with no consistent sign");
    assert!(rig >= 300, "{rig} cases of the rig's range");
}

/// The accelerations with `N_c`'s sign taken as `sign` whatever comes out: Florian's closed
/// form with `s = mu sign sgn(x_dot)`, as the docs write it.
fn fixed_sign(p: &Params, s: &[f64], force: f64, sign: f64) -> (f64, f64, f64) {
    let (m, l, g) = (p.masspole, p.length, p.gravity);
    let (sin, cos) = s[2].sin_cos();
    let inertia = p.cart_inertia() + m;
    let weight = p.masscart + m;
    let sg = p.cart_friction
        * sign
        * if s[1] > 0.0 {
            1.0
        } else if s[1] < 0.0 {
            -1.0
        } else {
            0.0
        };
    let pp = force + m * l * s[3] * s[3] * (sin + sg * cos) - sg * weight * g;
    let th = (m * g * l * sin - m * l * cos * pp / inertia - p.pole_friction * s[3])
        / (p.pole_inertia + m * l * l - m * m * l * l * cos * (cos - sg * sin) / inertia);
    let x = (pp - m * l * th * (cos - sg * sin)) / inertia;
    (x, th, weight * g - m * l * (th * sin + s[3] * s[3] * cos))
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
                // Two codes of the step, rounding differently: agreement to 1e-9 relative.
                close_to(
                    state[i],
                    step["state"][i].as_f64().unwrap(),
                    1e-9,
                    &what("state", i),
                );
                close_to(
                    state[6 + i],
                    step["obs"][i].as_f64().unwrap(),
                    1e-9,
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
