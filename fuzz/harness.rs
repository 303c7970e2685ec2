#![allow(dead_code)] // each fuzz target uses one of these functions
//! What each fuzz target feeds its input to: the project's own readers, exactly as the commands
//! and the web app call them. Shared by the AFL++ targets (afl.rs on the stable toolchain,
//! `fuzz/fuzz_targets/`, run by `scripts/fuzz.sh`) and by `tests/fuzz_corpus.rs`, which replays
//! the committed corpus and every crash input through the same functions. A reader may refuse
//! its input; it must never panic, and what it accepts must be usable and within its bounds.

use std::path::Path;

use cartpole_rl::eval::Policy as _;
use cartpole_rl::learners::dqn::checkpoint;
use cartpole_rl::learners::dqn::config::DqnConfig;
use cartpole_rl::learners::tabular::{QConfig, QTableFile};

/// A shipped checkpoint's metadata, whose safetensors file the `safetensors` target replaces.
const SHIPPED_METADATA: &[u8] = include_bytes!("../models/dqn-cartpole-v1/checkpoint.json");

/// A Q-table file; an accepted one must act on any observation of its task's width.
pub fn q_table(data: &[u8]) {
    if let Ok(mut file) = QTableFile::from_slice(data, Path::new("fuzz.json")) {
        let width = file.config.env.obs_dim();
        let observations = [0.0f32, 1e30, -1e30, f32::NAN].repeat(width);
        let mut actions = [0usize; 4];
        file.table.act_batch(&observations, &mut actions);
        assert!(actions.iter().all(|&a| a < file.config.env.actions()));
    }
}

/// A DQN checkpoint's `checkpoint.json`.
pub fn checkpoint_json(data: &[u8]) {
    if let Ok(meta) = checkpoint::metadata_from_slice(data, Path::new("checkpoint.json")) {
        assert_eq!(&meta.network, meta.config.network());
    }
}

/// A DQN checkpoint's safetensors file, under the shipped model's metadata; an accepted one
/// must act.
pub fn safetensors(data: &[u8]) {
    let mut meta = checkpoint::metadata_from_slice(SHIPPED_METADATA, Path::new("shipped"))
        .expect("the shipped metadata reads");
    meta.weights.bytes = data.len() as u64;
    let device = cartpole_rl::learners::dqn::config::Backend::Flex.device();
    if let Ok(network) = checkpoint::network_from_safetensors(&meta, data.to_vec(), &device) {
        let mut policy =
            cartpole_rl::learners::population::greedy::GreedyPolicy { network, device };
        let mut actions = [0usize; 2];
        policy.act_batch(
            &[0.0, 0.1, -0.2, 0.3, 1e30, -1e30, f32::NAN, 0.0],
            &mut actions,
        );
        assert!(actions.iter().all(|&a| a < 2));
    }
}

/// A TOML config of either learner, read and checked as `train-dqn` and `train-q` do.
pub fn config(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz.toml");
    if let Ok(c) = cartpole_rl::config::from_toml_str::<DqnConfig>(text, path) {
        let _ = c.validate();
    }
    if let Ok(c) = cartpole_rl::config::from_toml_str::<QConfig>(text, path) {
        let _ = c.validate();
    }
}

/// A sweep file (its base config, if any, found among the built-in ones).
pub fn sweep(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(sweep) =
        cartpole_rl::experiments::sweep::Sweep::parse(text, Path::new("configs/fuzz.toml"))
    {
        assert!(!sweep.variants.is_empty());
    }
}

/// A message of the web app's WebSocket, read as the server reads it; an accepted command is
/// carried out on an episode of CartPole, as a page's would be.
pub fn socket_message(data: &[u8]) {
    use cartpole_rl::serve::{catalog::Catalog, play, runs::Runs};
    static CATALOG: std::sync::OnceLock<Catalog> = std::sync::OnceLock::new();
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(command) = play::parse(text) else {
        return;
    };
    let catalog = CATALOG.get_or_init(|| {
        let runs = Runs::new(
            std::env::temp_dir().join("cartpole-rl-fuzz-no-runs"),
            1,
            1000,
            1000,
        );
        Catalog::new(&[], std::sync::Arc::new(runs)).expect("the shipped models load")
    });
    let (send, commands) = std::sync::mpsc::channel();
    let start = play::Command::Play {
        task: "cartpole".into(),
        model: None,
        seed: 0,
    };
    send.send(start).unwrap();
    send.send(command).unwrap();
    drop(send);
    play::run(catalog, commands, &mut |message| {
        serde_json::to_string(&message).expect("a message serialises");
        true
    });
}

/// A web app run request's body, read as `POST /api/runs` reads it; an accepted one is planned
/// as the server plans it (its config built, nothing started), within the page's bounds.
pub fn run_request(data: &[u8]) {
    use cartpole_rl::learners::Learner;
    use cartpole_rl::serve::runs::{self, RunConfig, Runs, StartRequest};
    static RUNS: std::sync::OnceLock<Runs> = std::sync::OnceLock::new();
    let Ok(request) = StartRequest::parse(data) else {
        return;
    };
    assert!(request.seed <= u64::from(u32::MAX));
    let (low, high) = runs::learning_rates(request.learner);
    let s = &request.settings;
    assert!(s.learning_rate.is_none_or(|x| (low..=high).contains(&x)));
    assert!(
        s.gamma
            .is_none_or(|x| (runs::GAMMAS.0..=runs::GAMMAS.1).contains(&x))
    );
    assert!(s.budget.is_none_or(|n| n >= 1));
    let runs = RUNS.get_or_init(|| {
        Runs::new(
            std::env::temp_dir().join("cartpole-rl-fuzz-no-runs"),
            1,
            runs::DEFAULT_MAX_BUDGET,
            runs::DEFAULT_MAX_OFF_POLICY_BUDGET,
        )
    });
    match runs.plan(&request) {
        Ok(RunConfig::Dqn(c)) => {
            assert_eq!(request.learner, Learner::Dqn);
            assert!(c.total_timesteps <= runs::DEFAULT_MAX_BUDGET);
        }
        Ok(RunConfig::Q(c)) => {
            assert_eq!(request.learner, Learner::QLearning);
            assert!(c.max_episodes <= runs::MAX_Q_EPISODES);
        }
        Ok(RunConfig::PolicyGradient(c)) => {
            assert!(request.learner.is_policy_gradient());
            assert_eq!(Learner::of_method(&c.method), request.learner);
            let cap = if c.is_off_policy() {
                runs::DEFAULT_MAX_OFF_POLICY_BUDGET
            } else {
                runs::DEFAULT_MAX_BUDGET
            };
            assert!(c.total_timesteps <= cap);
        }
        Err(refused) => assert!(refused.status == 400 && !refused.message.is_empty()),
    }
}

/// A `Host` header (the input's first line) and an `Origin` (the rest), judged as the web app's
/// guard judges them for a server on 127.0.0.1:8080: what it takes names this machine.
pub fn request_host(data: &[u8]) {
    use cartpole_rl::serve::guard::Guard;
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let (host, origin) = text.split_once('\n').unwrap_or((text, ""));
    let guard = Guard::new("127.0.0.1:8080".parse().unwrap());
    // Independently of the guard: `localhost`, a loopback IPv4 address or a loopback IPv6
    // address in brackets, with the port written as 8080.
    let names_this_machine = |authority: &str| {
        let Some(name) = authority.strip_suffix(":8080") else {
            return false;
        };
        let v6 = name
            .strip_prefix('[')
            .and_then(|n| n.strip_suffix(']'))
            .and_then(|n| n.parse::<std::net::Ipv6Addr>().ok());
        name.eq_ignore_ascii_case("localhost")
            || name
                .parse::<std::net::Ipv4Addr>()
                .is_ok_and(|ip| ip.is_loopback())
            || v6.is_some_and(|ip| ip.is_loopback())
    };
    if guard.names_this_server(host, 80) {
        assert!(names_this_machine(host), "took Host {host:?}");
    }
    if guard.is_own_origin(origin) {
        let authority = origin.strip_prefix("http://").expect("an http origin");
        assert!(names_this_machine(authority), "took Origin {origin:?}");
    }
}
