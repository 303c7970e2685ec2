//! Every multi-seed result carries rliable's statistics: the IQM with its 95% interval beside
//! the median and IQR, and the probability of improvement where two things are compared.

mod common;

use common::json_of;
use serde_json::Value;

/// An interval that holds its estimate.
fn interval(v: &Value) -> (f64, f64, f64) {
    let (e, lo, hi) = (
        v["estimate"].as_f64().unwrap(),
        v["low"].as_f64().unwrap(),
        v["high"].as_f64().unwrap(),
    );
    assert!(lo <= e && e <= hi, "{v}");
    (e, lo, hi)
}

#[test]
fn seeds_compare_sweep_and_robustness_report_iqms_and_improvements() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("seeds");
    let seeds = json_of(&[
        "train-dqn",
        "--seeds",
        "0..3",
        "--total-timesteps",
        "1500",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(seeds["budget"], 1500);
    let (steps, _, hi) = interval(&seeds["env_steps_iqm"]);
    assert!((500.0..=1500.0).contains(&steps) && hi <= 1500.0, "{seeds}");
    interval(&seeds["best_eval_iqm"]);
    assert!(seeds["env_steps_all"]["median"].is_number());

    let out = dir.path().join("compare");
    let views = dir.path().join("views.svg");
    let compare = json_of(&[
        "compare",
        "--seeds",
        "0..2",
        "--episodes",
        "5",
        "--out",
        out.to_str().unwrap(),
        "--intervals",
        views.to_str().unwrap(),
    ]);
    let svg = std::fs::read_to_string(&views).unwrap();
    for text in [
        "Mean",
        "Median",
        "IQM",
        "Optimality gap (at 475)",
        "performance profile",
        "DQN",
    ] {
        assert!(svg.contains(text), "{text} missing from the interval plot");
    }
    let (p, lo, hi) = interval(&compare["dqn_beats_q_learning"]);
    assert!((0.0..=1.0).contains(&p) && lo >= 0.0 && hi <= 1.0);
    for learner in compare["learners"].as_array().unwrap() {
        interval(&learner["model_means_iqm"]);
        interval(&learner["env_steps_iqm"]);
    }

    let sweep = json_of(&["sweep", "sweep-q-learning-rate", "--seeds", "0..4"]);
    let variants = sweep["variants"].as_array().unwrap();
    let (first, _, _) = interval(&variants[0]["improvement_over_first"]);
    assert_eq!(first, 0.5, "a variant is as good as itself");
    for v in variants {
        interval(&v["env_steps_iqm"]);
        interval(&v["improvement_over_first"]);
    }

    let models = ["models/dqn-cartpole-v1", "models/q-table.json"];
    let robust = json_of(&[
        "robustness",
        "--model",
        models[0],
        "--model",
        models[1],
        "--vary",
        "push-force",
        "--levels",
        "0,10",
        "--episodes",
        "5",
    ]);
    let across = robust["across_models"].as_array().unwrap();
    assert_eq!(across.len(), 2);
    interval(&across[0]["mean_return_iqm"]);
}
