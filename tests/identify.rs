//! `identify`: the physical model's groups recovered from simulated logs with encoder
//! quantisation and noise, at parameters other than the defaults; the fitted model predicting
//! held-out motion open loop; a log that excites nothing refused; and the command's task file
//! taken by `--env FILE`.

use std::path::Path;
use std::process::Command;

use cartpole_rl::rig::identify::{self, FitOptions, IdentifyError, groups};
use cartpole_rl::rig::log::{Log, Row};
use cartpole_rl::tasks::Task;
use cartpole_rl::tasks::physical::Params;

/// A rig unlike the IP02 the fit starts from: a heavier cart and pole (weighed, so given to the
/// fit), the other groups 9-31% off, Coulomb friction and a lag the default lacks, encoders
/// with noise.
fn rig() -> Params {
    Params {
        length: 0.30,
        pole_inertia: 9.5e-3,
        pole_friction: 0.0035,
        cart_friction: 0.02,
        cart_damping: 5.5,
        torque_constant: 8.4e-3,
        actuator_lag: 4e-3,
        x_noise: 2e-5,
        theta_noise: 1e-3,
        ..weighed()
    }
}

/// The IP02's datasheet values with the rig's weighed masses: what the fit starts from.
fn weighed() -> Params {
    Params {
        masscart: 0.65,
        masspole: 0.25,
        ..Params::default()
    }
}

#[test]
fn every_group_is_recovered_within_5_percent_and_predicts_held_out_motion() {
    let truth = rig();
    let fit_log = identify::simulate(&truth, 60.0, 1);
    let held_out = identify::simulate(&truth, 30.0, 2);
    let fit = identify::identify(
        std::slice::from_ref(&fit_log),
        &weighed(),
        FitOptions::default(),
    )
    .unwrap();
    let want = groups(&truth);
    let start = groups(&weighed());
    for (g, (w, s)) in fit.groups.iter().zip(want.iter().zip(&start)) {
        let off = (g.value - w).abs() / w;
        eprintln!(
            "{:>15}: true {w:.6e}, start {s:.6e} ({:+.1}%), fitted {:.6e} ({:+.2}%), std {:.2e}",
            g.name,
            100.0 * (s - w) / w,
            g.value,
            100.0 * (g.value - w) / w,
            g.std
        );
        assert!(off < 0.05, "{} is {:.1}% off", g.name, 100.0 * off);
        // The uncertainty is an honest one: the error within a few standard deviations.
        assert!(
            (g.value - w).abs() < 5.0 * g.std + 1e-3 * w,
            "{} beyond its std",
            g.name
        );
    }
    assert_eq!(fit.delay_steps, 1);
    // The Jacobian in every unknown has full rank: the fit is not refused and its condition
    // is finite and moderate.
    assert!(
        fit.condition.is_finite() && fit.condition < 1e8,
        "{}",
        fit.condition
    );
    let p = identify::predict(&fit.params, &held_out, 25, 100);
    let floor = (truth.theta_noise.powi(2) + truth.theta_resolution.powi(2) / 12.0).sqrt();
    eprintln!(
        "held out: {} blocks, rms angle error {:.3e} rad against a noise floor of {floor:.3e}",
        p.blocks, p.rms_theta
    );
    assert!(p.blocks >= 10);
    assert!(p.rms_theta < 2.0 * floor, "{} rad", p.rms_theta);
}

#[test]
fn a_log_in_which_nothing_moves_is_refused_naming_what_it_cannot_tell() {
    let p = Params::default();
    let mut log = Log::new(p.tau, p.x_resolution, p.theta_resolution);
    for k in 0..1000 {
        log.rows.push(Row {
            t: k as f64 * p.tau,
            command: 0.0,
            x_counts: 0,
            theta_counts: 2048,
        });
    }
    let e = identify::identify(&[log], &p, FitOptions::default()).unwrap_err();
    assert!(matches!(e, IdentifyError::RankDeficient { .. }), "{e}");
    assert!(e.to_string().contains("do not tell"), "{e}");
}

fn cartpole(dir: &Path, args: &[&str]) -> std::process::Output {
    let out = Command::new(env!("CARGO_BIN_EXE_cartpole"))
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

#[test]
fn the_fitted_task_file_is_what_train_and_evaluate_run_on() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let truth = Task::CartPolePhysical(rig());
    std::fs::write(
        d.join("rig.toml"),
        toml::to_string(&serde_json::json!({ "env": truth })).unwrap(),
    )
    .unwrap();
    cartpole(
        d,
        &[
            "identify",
            "--simulate",
            "40",
            "--env",
            "rig.toml",
            "--out",
            "log.csv",
        ],
    );
    let out = cartpole(
        d,
        &[
            "identify",
            "--log",
            "log.csv",
            "--masscart",
            "0.65",
            "--masspole",
            "0.25",
            "--out",
            "fitted.toml",
            "--json",
        ],
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let fitted = Task::from_file(&d.join("fitted.toml")).unwrap();
    assert_eq!(serde_json::to_value(fitted).unwrap(), report["env"]);
    let Task::CartPolePhysical(f) = fitted else {
        panic!("{fitted:?}")
    };
    for (a, b) in groups(&f).iter().zip(groups(&rig())) {
        assert!((a - b).abs() < 0.05 * b, "{a} vs {b}");
    }
    // Training on it: the run's config has the file's parameters, not the shipped config's.
    cartpole(d, &["train-q", "--env", "fitted.toml", "--out", "q.json"]);
    let q: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("q.json")).unwrap()).unwrap();
    let env = &q["config"]["env"];
    assert_eq!(env["task"], "cartpole-physical");
    assert_eq!(env["cart_friction"].as_f64().unwrap(), f.cart_friction);
    // Evaluating on it: the returns differ from the default physical model's.
    let on = |env: &str| -> serde_json::Value {
        let out = cartpole(
            d,
            &[
                "evaluate",
                "--model",
                "models/lqr-cartpole.json",
                "--env",
                env,
                "--episodes",
                "20",
                "--json",
            ],
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    assert_ne!(
        on("fitted.toml")["returns"],
        on("cartpole-physical")["returns"]
    );
}

#[test]
fn a_group_the_logs_cannot_see_is_held_at_the_base_and_said_so() {
    // The IP02's armature lag (69 us) is far below one 2 ms integration substep: no reading
    // shows it, so the fit holds it and fits the rest.
    let p = Params::default();
    let log = identify::simulate(&p, 60.0, 0);
    let fit = identify::identify(&[log], &p, FitOptions::default()).unwrap();
    for (g, want) in fit.groups.iter().zip(groups(&p)) {
        assert_eq!(g.fixed, g.name == "lag", "{}", g.name);
        assert!(
            (g.value - want).abs() <= 0.01 * want.abs() + 1e-6,
            "{}: {}",
            g.name,
            g.value
        );
    }
    assert_eq!(fit.params.actuator_lag, p.actuator_lag);
}

#[test]
fn a_model_with_exact_encoders_logs_in_micro_units_that_read_back() {
    let p = Params {
        x_resolution: 0.0,
        theta_resolution: 0.0,
        ..Params::default()
    };
    let log = identify::simulate(&p, 1.0, 0);
    let back = Log::parse(&log.to_text(), Path::new("exact.csv")).unwrap();
    assert_eq!((back.x_resolution, back.theta_resolution), (1e-6, 1e-6));
    assert!((back.theta(0) - std::f64::consts::PI).abs() < 0.25);
}
