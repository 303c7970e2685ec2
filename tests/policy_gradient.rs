//! Policy-gradient learning against Stable-Baselines3: the advantages and returns of rollouts
//! bit for bit SB3's own (tests/data/sb3_gae_fixtures.json, made by
//! tests/data/make_sb3_gae_fixtures.py with SB3's `RolloutBuffer`).

use cartpole_rl::learners::policy_gradient::rollout::{Rollout, advantages};
use serde_json::Value;

fn floats(v: &Value) -> Vec<f32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

fn bools(v: &Value) -> Vec<bool> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_bool().unwrap())
        .collect()
}

#[test]
fn advantages_and_returns_are_sb3s_bit_for_bit() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/sb3_gae_fixtures.json"
    );
    let fixtures: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let cases = fixtures["cases"].as_array().unwrap();
    assert!(cases.len() >= 5);
    for (k, c) in cases.iter().enumerate() {
        let (rewards, values) = (floats(&c["rewards"]), floats(&c["values"]));
        let (starts, last_values, dones) = (
            bools(&c["episode_starts"]),
            floats(&c["last_values"]),
            bools(&c["dones"]),
        );
        let rollout = Rollout {
            lanes: c["lanes"].as_u64().unwrap() as usize,
            rewards: &rewards,
            values: &values,
            episode_starts: &starts,
            last_values: &last_values,
            dones: &dones,
        };
        assert_eq!(
            rollout.steps().unwrap() as u64,
            c["steps"].as_u64().unwrap()
        );
        let got = advantages(
            &rollout,
            c["gamma"].as_f64().unwrap(),
            c["gae_lambda"].as_f64().unwrap(),
        )
        .unwrap();
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(&got.advantages),
            bits(&floats(&c["advantages"])),
            "case {k}: advantages"
        );
        assert_eq!(
            bits(&got.returns),
            bits(&floats(&c["returns"])),
            "case {k}: returns"
        );
    }
}
