//! Replays Gymnasium's own CartPole-v1 trajectories (tests/data/gym_cartpole_v1.json, made by
//! tests/data/make_gym_fixtures.py) and requires every f64 state, terminated flag and start state
//! to match bit for bit.

use cartpole_rl::tasks::cartpole::{Action, Integrator, Params, is_terminal, step};
use cartpole_rl::tasks::{Batch, Episode as Env, Status};
use serde::Deserialize;

#[derive(Deserialize)]
struct Fixture {
    gymnasium: String,
    episodes: Vec<Episode>,
}

#[derive(Deserialize)]
struct Episode {
    seed: u64,
    policy: String,
    integrator: String,
    initial_state: [String; 4],
    actions: Vec<u8>,
    states: Vec<[String; 4]>,
    terminated: Vec<bool>,
}

fn bits(hex: &[String; 4]) -> [u64; 4] {
    std::array::from_fn(|i| u64::from_str_radix(&hex[i], 16).expect("fixture holds hex bits"))
}

fn fixture() -> Fixture {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/gym_cartpole_v1.json"
    ))
    .expect("fixture file is committed");
    serde_json::from_str(&text).expect("fixture parses")
}

fn params_for(episode: &Episode) -> Params {
    let integrator = match episode.integrator.as_str() {
        "euler" => Integrator::Euler,
        "semi-implicit euler" => Integrator::SemiImplicitEuler,
        other => panic!("unknown integrator in fixture: {other}"),
    };
    Params {
        integrator,
        max_episode_steps: None,
        ..Params::default()
    }
}

#[test]
fn fixture_covers_what_the_issue_asks() {
    let f = fixture();
    assert!(f.gymnasium.starts_with("1."));
    assert!(f.episodes.len() >= 20);
    assert!(f.episodes.iter().filter(|e| e.policy == "random").count() >= 10);
    assert!(f.episodes.iter().filter(|e| e.states.len() >= 1000).count() >= 5);
    assert!(
        f.episodes
            .iter()
            .any(|e| e.terminated.last() == Some(&true))
    );
}

#[test]
fn every_state_and_flag_matches_gymnasium_bit_for_bit() {
    let mut compared = 0usize;
    for ep in fixture().episodes {
        let params = params_for(&ep);
        let mut state = bits(&ep.initial_state).map(f64::from_bits);
        for (t, (action, expected)) in ep.actions.iter().zip(&ep.states).enumerate() {
            state = step(&params, &state, Action::from_index(*action as usize));
            assert_eq!(
                state.map(f64::to_bits),
                bits(expected),
                "seed {} ({}) differs from Gymnasium at step {}",
                ep.seed,
                ep.policy,
                t + 1
            );
            assert_eq!(
                is_terminal(&params, &state),
                ep.terminated[t],
                "seed {} step {}",
                ep.seed,
                t + 1
            );
            compared += 1;
        }
    }
    assert!(compared > 10_000, "only {compared} steps compared");
}

#[test]
fn seeded_reset_matches_gymnasium_reset_seed() {
    for ep in fixture().episodes {
        let env = Env::new(params_for(&ep), ep.seed);
        assert_eq!(
            env.state().map(f64::to_bits),
            bits(&ep.initial_state),
            "seed {}",
            ep.seed
        );
    }
}

#[test]
fn the_environment_and_the_batch_replay_the_fixtures_identically() {
    let episodes = fixture().episodes;
    let euler: Vec<&Episode> = episodes
        .iter()
        .filter(|e| e.integrator == "euler")
        .collect();
    let params = params_for(euler[0]);
    let mut batch = Batch::new(params, euler.iter().map(|e| e.seed));
    let mut singles: Vec<Env<Params>> = euler.iter().map(|e| Env::new(params, e.seed)).collect();
    let longest = euler.iter().map(|e| e.actions.len()).max().unwrap();
    for t in 0..longest {
        let actions: Vec<usize> = euler
            .iter()
            .map(|e| *e.actions.get(t).unwrap_or(&0) as usize)
            .collect();
        batch.reset_done();
        batch.step(&actions, None);
        for (i, env) in singles.iter_mut().enumerate() {
            if env.status() != Status::Running {
                env.reset();
            }
            env.step(actions[i], 0.0).unwrap();
            assert_eq!(
                env.state().map(f64::to_bits),
                batch.state(i).map(f64::to_bits)
            );
            assert_eq!(env.status(), batch.status(i));
            if let Some(expected) = euler[i].states.get(t) {
                assert_eq!(
                    env.state().map(f64::to_bits),
                    bits(expected),
                    "lane {i} step {t}"
                );
            }
        }
    }
}
