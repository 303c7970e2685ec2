#![allow(dead_code)] // each fuzz target uses one of these functions
//! What each fuzz target feeds its input to: the project's own readers, exactly as the commands
//! call them. Shared by the cargo-fuzz targets (nightly, `fuzz/fuzz_targets/`) and by
//! `tests/fuzz_corpus.rs`, which replays the committed corpus and every crash input through the
//! same functions on the stable toolchain. A reader may refuse its input; it must never panic,
//! and what it accepts must be usable.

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
        let mut policy = cartpole_rl::learners::dqn::GreedyPolicy { network, device };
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
