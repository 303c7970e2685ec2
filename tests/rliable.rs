//! The aggregate estimators against `rliable` itself (`tests/data/rliable_fixtures.json`, made
//! by `tests/data/make_rliable_fixtures.py` with rliable 1.2.0).
//!
//! Point estimates are deterministic and must match to 1e-12. Interval endpoints are Monte-Carlo
//! estimates on both sides (rliable's from NumPy's generator, ours from our own), so they match
//! only within Monte-Carlo error: an endpoint at probability `p` estimated from `B` repetitions
//! has a standard error of `sqrt(p (1 - p) / B)` in probability, and the difference of two
//! independent estimates `sqrt(2)` times that. rliable's endpoint and the one our code prints
//! must both lie between our bootstrap distribution's quantiles at `p` plus and minus five such
//! standard errors, which converts the error into score units through our own distribution (and
//! so also holds where it is lumpy, with ties or few runs). Every estimate takes at least 10,000
//! repetitions, so the band is narrow.

use cartpole_rl::stats::aggregate::{
    Aggregate, Bootstrap, Estimate, Scores, percentile, performance_profile,
    probability_of_improvement,
};
use serde_json::Value;

fn fixtures() -> Value {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/rliable_fixtures.json"
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn matrix(v: &Value) -> Scores {
    let rows: Vec<Vec<f64>> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect();
    let (runs, tasks) = (rows.len(), rows[0].len());
    Scores::new(rows.into_iter().flatten().collect(), runs, tasks).unwrap()
}

fn floats(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().map(|x| x.as_f64().unwrap()).collect(),
        other => vec![other.as_f64().unwrap()],
    }
}

/// Checks the interval endpoints our code prints against rliable's `low` and `high`: both must
/// lie in the band of our bootstrap distribution's quantiles at `p` plus and minus five
/// standard errors of a difference of two estimates, so the two are within that band's width
/// of each other.
fn within_monte_carlo_error(
    name: &str,
    estimate: &Estimate,
    reps: usize,
    low: &[f64],
    high: &[f64],
) {
    let bootstrap = Bootstrap {
        reps,
        confidence: 0.95,
        seed: 7,
        threads: 2,
    };
    let distribution = bootstrap.distribution(estimate);
    let ours = bootstrap.intervals(estimate);
    assert_eq!(ours.len(), low.len(), "{name}: one interval per estimate");
    for (i, (&lo, &hi)) in low.iter().zip(high).enumerate() {
        let mut column: Vec<f64> = distribution.iter().map(|r| r[i]).collect();
        column.sort_by(f64::total_cmp);
        for (p, theirs, mine) in [(0.025, lo, ours[i].low), (0.975, hi, ours[i].high)] {
            let delta = 5.0 * (2.0 * p * (1.0 - p) / reps as f64).sqrt();
            let (a, b) = (
                percentile(&column, (p - delta).max(0.0)),
                percentile(&column, (p + delta).min(1.0)),
            );
            for (who, x) in [("rliable's", theirs), ("ours", mine)] {
                assert!(
                    a - 1e-12 <= x && x <= b + 1e-12,
                    "{name} [{i}] at {p}: {who} endpoint out of band (rliable {theirs}, ours {mine}, allowed [{a}, {b}])"
                );
            }
            assert!(
                (mine - theirs).abs() <= b - a + 1e-12,
                "{name} [{i}] at {p}: rliable {theirs}, ours {mine}, further apart than {}",
                b - a
            );
        }
    }
}

#[test]
fn aggregates_match_rliable() {
    let f = fixtures();
    let gamma = f["gamma"].as_f64().unwrap();
    let reps = f["reps"].as_u64().unwrap() as usize;
    let aggregates = Aggregate::all(gamma);
    for case in f["aggregates"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap();
        let scores = matrix(&case["scores"]);
        for (a, expected) in aggregates.iter().zip(floats(&case["point"])) {
            let got = a.of(&scores);
            assert!(
                (got - expected).abs() <= 1e-12,
                "{name} {a:?}: {got} != {expected}"
            );
        }
        let estimate = Estimate::Aggregates(&scores, &aggregates);
        within_monte_carlo_error(
            name,
            &estimate,
            reps,
            &floats(&case["low"]),
            &floats(&case["high"]),
        );
    }
}

#[test]
fn the_probability_of_improvement_matches_rliable() {
    let f = fixtures();
    let reps = f["small_reps"].as_u64().unwrap() as usize;
    for case in f["improvement"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap();
        let (x, y) = (matrix(&case["x"]), matrix(&case["y"]));
        let expected = case["point"].as_f64().unwrap();
        let got = probability_of_improvement(&x, &y);
        assert!(
            (got - expected).abs() <= 1e-12,
            "{name}: {got} != {expected}"
        );
        let estimate = Estimate::Improvement { x: &x, y: &y };
        within_monte_carlo_error(
            name,
            &estimate,
            reps,
            &floats(&case["low"]),
            &floats(&case["high"]),
        );
    }
}

#[test]
fn performance_profiles_match_rliable() {
    let f = fixtures();
    let reps = f["small_reps"].as_u64().unwrap() as usize;
    for case in f["profiles"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap();
        let scores = matrix(&case["scores"]);
        let thresholds = floats(&case["thresholds"]);
        for (got, expected) in performance_profile(&scores, &thresholds)
            .into_iter()
            .zip(floats(&case["point"]))
        {
            assert!(
                (got - expected).abs() <= 1e-12,
                "{name}: {got} != {expected}"
            );
        }
        let estimate = Estimate::Profile(&scores, &thresholds);
        within_monte_carlo_error(
            name,
            &estimate,
            reps,
            &floats(&case["low"]),
            &floats(&case["high"]),
        );
    }
}
