//! The normal sampler that the swing-up's exact resets and the web app's observation noise
//! depend on, against NumPy's `Generator.standard_normal` on 10 million draws from five seeds
//! (`tests/data/normal_fixtures.json`, made by `tests/data/make_normal_fixtures.py` with the
//! NumPy version it records): every draw's bytes through a SHA-256 digest, and every draw of
//! the ziggurat's tail branch (thousands of them) by value and position.

use cartpole_rl::rng;
use sha2::{Digest as _, Sha256};

#[test]
fn ten_million_draws_are_numpys_tail_included() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/normal_fixtures.json"
    );
    let fixtures: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let r = fixtures["r"].as_f64().unwrap();
    let (mut draws, mut tails) = (0u64, 0usize);
    for case in fixtures["cases"].as_array().unwrap() {
        let seed = case["seed"].as_u64().unwrap();
        let n = case["draws"].as_u64().unwrap();
        let mut g = rng::seeded(seed);
        let mut digest = Sha256::new();
        let mut tail = Vec::new();
        for i in 0..n {
            let x = rng::standard_normal(&mut g);
            digest.update(x.to_le_bytes());
            if x.abs() >= r {
                tail.push((i, x));
            }
            if i < 4 {
                assert_eq!(
                    x,
                    case["first"][i as usize].as_f64().unwrap(),
                    "seed {seed} draw {i}"
                );
            }
        }
        let expected: Vec<(u64, f64)> = case["tail_indices"]
            .as_array()
            .unwrap()
            .iter()
            .zip(case["tail_values"].as_array().unwrap())
            .map(|(i, x)| (i.as_u64().unwrap(), x.as_f64().unwrap()))
            .collect();
        assert_eq!(tail, expected, "seed {seed}: the tail draws");
        let hex: String = digest
            .finalize()
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(
            hex,
            case["sha256"].as_str().unwrap(),
            "seed {seed}: the draws' digest"
        );
        draws += n;
        tails += tail.len();
    }
    assert!(draws >= 10_000_000, "{draws} draws");
    assert!(tails >= 1_000, "only {tails} draws from the tail branch");
}
