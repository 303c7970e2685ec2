//! The DQN end to end with tiny budgets: train -> save -> load -> evaluate, determinism, exact
//! resume, both backends, and every kind of bad input the issue lists.

mod common;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use cartpole_rl::learners::dqn::config::{Backend, DqnConfig};
use cartpole_rl::learners::dqn::resume;
use cartpole_rl::learners::dqn::train::{self, TrainOptions};
use common::{cartpole, json_file as json, tiny_dqn as tiny, weights_of};
use predicates::prelude::*;

const TINY: &str = "total_timesteps = 1200\nlearning_starts = 200\ntrain_frequency = 100\n\
gradient_steps = 8\nbuffer_size = 2000\neval_interval = 600\neval_episodes = 5\n\
checkpoint_interval = 600\nexploration = { kind = \"linear\", start = 1.0, end = 0.05, duration = 600 }\n\
[network]\nhidden = [24, 24]\n";

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn train_save_load_evaluate_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let config = write(dir.path(), "tiny.toml", TINY);
    let out = dir.path().join("run");
    let o = cartpole()
        .args(["train-dqn", "--seed", "1", "--json", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["counters"]["env_steps"], 1200);
    assert_eq!(report["counters"]["gradient_steps"], 10 * 8);
    assert_eq!(report["evaluations"].as_array().unwrap().len(), 2);

    for role in ["best", "last"] {
        let meta = json(&out.join(role).join("checkpoint.json"));
        assert_eq!(meta["format"], "cartpole-rl/dqn-checkpoint");
        assert_eq!(meta["role"], role);
        assert_eq!(meta["seed"], 1);
        assert_eq!(meta["burn_version"], "0.22.1");
        assert_eq!(meta["config"]["total_timesteps"], 1200);
        assert_eq!(meta["network"]["hidden"], serde_json::json!([24, 24]));
        assert_eq!(meta["tensors"][0]["name"], "layers.0.weight");
        assert_eq!(meta["tensors"][0]["shape"], serde_json::json!([4, 24]));
        assert!(
            out.join(role)
                .join(meta["weights"]["file"].as_str().unwrap())
                .is_file()
        );
    }
    let last = json(&out.join("last/checkpoint.json"));
    let state = out.join("last").join(last["train_state"].as_str().unwrap());
    for f in [
        "online.bpk",
        "target.bpk",
        "optimizer.bpk",
        "replay.bin",
        "progress.json",
    ] {
        assert!(state.join(f).is_file(), "{f}");
    }
    let lines = std::fs::read_to_string(out.join("metrics.jsonl")).unwrap();
    assert_eq!(
        lines.lines().count() as u64,
        report["counters"]["episodes"].as_u64().unwrap()
    );

    // The best checkpoint's evaluation is reproduced by `evaluate` on the same seeds.
    let best = json(&out.join("best/checkpoint.json"));
    let o = cartpole()
        .args([
            "evaluate",
            "--episodes",
            "5",
            "--seed",
            "1000000000",
            "--json",
            "--model",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let eval: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(eval["kind"], "DQN");
    assert_eq!(eval["mean"], best["evaluation"]["mean"]);
    cartpole()
        .args(["evaluate", "--episodes", "3", "--model"])
        .arg(out.join("last/checkpoint.json"))
        .assert()
        .success();
}

#[test]
fn the_same_seed_gives_the_same_weights_and_another_seed_does_not() {
    let dir = tempfile::tempdir().unwrap();
    let run = |seed: u64, name: &str| {
        let out = dir.path().join(name);
        let options = TrainOptions {
            out: Some(out.clone()),
            stop: None,
            ..Default::default()
        };
        train::train(&tiny(), seed, &options, &mut |_| {}).unwrap();
        weights_of(&out.join("last"))
    };
    let a = run(4, "a");
    assert_eq!(a, run(4, "b"));
    assert_ne!(a, run(5, "c"));
}

#[test]
fn a_resumed_run_ends_exactly_where_an_uninterrupted_one_does() {
    // One-step and 3-step targets; the n-step sums are taken from the replay when sampled, so
    // a resumed run needs nothing more than the buffer. The two train different weights.
    let one = resumed_equals_straight(1, false);
    let three = resumed_equals_straight(3, false);
    assert_ne!(one, three, "n_step = 3 must change the targets");
    // Domain randomisation draws each episode's physics from the seed and the episode alone,
    // so a resumed run draws what an uninterrupted one does.
    let randomized = resumed_equals_straight(1, true);
    assert_ne!(one, randomized, "randomised physics must change the run");
}

/// Trains straight and with a stop and resume; checks they agree; returns the last weights.
fn resumed_equals_straight(n_step: usize, randomized: bool) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let config = DqnConfig {
        tau: 0.1,
        target_update_interval: 3,
        double_dqn: true,
        n_step,
        randomize: if randomized {
            [
                ("length".to_string(), [0.3, 0.8]),
                ("masscart".to_string(), [0.5, 2.0]),
            ]
            .into()
        } else {
            Default::default()
        },
        ..tiny()
    };
    let straight = dir.path().join("straight");
    let full = train::train(
        &config,
        7,
        &TrainOptions {
            out: Some(straight.clone()),
            stop: None,
            ..Default::default()
        },
        &mut |_| {},
    )
    .unwrap();

    let parted = dir.path().join("parted");
    let stop = AtomicBool::new(false);
    let options = TrainOptions {
        out: Some(parted.clone()),
        stop: Some(&stop),
        ..Default::default()
    };
    let first = train::train(&config, 7, &options, &mut |p| {
        if p.env_steps >= 700 {
            stop.store(true, Ordering::Relaxed);
        }
    })
    .unwrap();
    assert!(first.interrupted);
    assert!(first.counters.env_steps < 1200);
    let options = TrainOptions {
        out: Some(parted.clone()),
        stop: None,
        ..Default::default()
    };
    let (_, second) = resume::resume(&parted, None, &options, &mut |_| {}).unwrap();
    assert_eq!(second.counters, full.counters);
    assert_eq!(
        weights_of(&parted.join("last")),
        weights_of(&straight.join("last"))
    );
    let means = |r: &train::TrainReport| r.evaluations.iter().map(|e| e.mean).collect::<Vec<_>>();
    assert_eq!(means(&second), means(&full));
    // Metrics continue without duplicates; only the wall-clock rate may differ.
    let lines = |dir: &Path| -> Vec<serde_json::Value> {
        std::fs::read_to_string(dir.join("metrics.jsonl"))
            .unwrap()
            .lines()
            .map(|l| {
                let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                v.as_object_mut().unwrap().remove("steps_per_sec");
                v
            })
            .collect()
    };
    assert_eq!(lines(&parted), lines(&straight));
    weights_of(&straight.join("last"))
}

#[test]
fn both_backends_train_and_initialise_identically() {
    let dir = tempfile::tempdir().unwrap();
    let weights: Vec<Vec<u8>> = Backend::ALL
        .iter()
        .map(|&backend| {
            let config = DqnConfig { backend, ..tiny() };
            let net = config.init_network(&mut cartpole_rl::rng::seeded(2), &backend.device());
            cartpole_rl::learners::dqn::checkpoint::weights_bytes(&net)
        })
        .collect();
    assert_eq!(
        weights[0], weights[1],
        "the same seed gives the same initial weights on both"
    );
    // Acting greedily through either backend takes the same actions: a run whose only gradient
    // steps come after its last action (learning starts at step 300, the budget's end) counts
    // the same episodes on both.
    let counters: Vec<_> = Backend::ALL
        .iter()
        .map(|&backend| {
            let config = DqnConfig {
                backend,
                total_timesteps: 300,
                learning_starts: 200,
                ..tiny()
            };
            train::train(&config, 2, &TrainOptions::default(), &mut |_| {})
                .unwrap()
                .counters
        })
        .collect();
    assert_eq!(counters[0], counters[1]);
    let config = write(dir.path(), "tiny.toml", TINY);
    cartpole()
        .args([
            "train-dqn",
            "--backend",
            "ndarray",
            "--total-timesteps",
            "400",
            "--config",
        ])
        .arg(&config)
        .arg("--out")
        .arg(dir.path().join("nd"))
        .assert()
        .success();
}

#[test]
fn an_unknown_backend_is_refused_by_name() {
    cartpole()
        .args(["train-dqn", "--backend", "tpu"])
        .assert()
        .failure()
        .stderr(
            predicate::str::contains("unknown backend 'tpu'")
                .and(predicate::str::contains("flex, ndarray")),
        );
    let dir = tempfile::tempdir().unwrap();
    let config = write(dir.path(), "b.toml", "backend = \"cuda\"\n");
    cartpole()
        .arg("train-dqn")
        .arg("--config")
        .arg(&config)
        .assert()
        .failure()
        .stderr(predicate::str::contains("backend"));
}

#[test]
fn malformed_and_impossible_dqn_configs_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    for (name, text, needle) in [
        ("key.toml", "learning_rat = 0.1\n", "learning_rat"),
        ("batch.toml", "batch_size = 0\n", "batch_size"),
        ("gamma.toml", "gamma = -1.0\n", "gamma"),
        (
            "eps.toml",
            "exploration = { kind = \"linear\", start = 2.0, end = 0.1, duration = 10 }\n",
            "exploration",
        ),
        (
            "net.toml",
            "[network]\nhidden = [24, 0]\n",
            "network.hidden[1]",
        ),
        (
            "target.toml",
            "target_update_interval = 0\n",
            "target_update_interval",
        ),
        ("nstep.toml", "n_step = 0\n", "n_step"),
        (
            "nstep-buffer.toml",
            "n_step = 20\nbuffer_size = 10\n",
            "at most buffer_size",
        ),
        // Each allowed alone, impossible together.
        (
            "small-buffer.toml",
            "buffer_size = 10\nbatch_size = 64\n",
            "batch_size (64) is larger than buffer_size (10)",
        ),
        (
            "early.toml",
            "learning_starts = 10\nbatch_size = 64\n",
            "before one minibatch of transitions is stored",
        ),
        (
            "no-update.toml",
            "total_timesteps = 1000\nlearning_starts = 995\ntrain_frequency = 16\n",
            "first comes at environment step 1008",
        ),
        (
            "no-update-2.toml",
            "total_timesteps = 1000\nlearning_starts = 990\ntrain_frequency = 64\n",
            "first comes at environment step 1024",
        ),
        (
            "frozen-target.toml",
            "total_timesteps = 1000\ntarget_update_interval = 2000\n",
            "would never move",
        ),
    ] {
        let path = write(dir.path(), name, text);
        cartpole()
            .arg("train-dqn")
            .arg("--config")
            .arg(&path)
            .arg("--out")
            .arg(dir.path().join("never"))
            .assert()
            .failure()
            .stderr(predicate::str::contains(needle).and(predicate::str::contains(name)));
    }
    assert!(!dir.path().join("never").exists());
}

#[test]
fn damaged_and_mismatched_checkpoints_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str, seed: u64| {
        let out = dir.path().join(name);
        train::train(
            &DqnConfig {
                total_timesteps: 300,
                ..tiny()
            },
            seed,
            &TrainOptions {
                out: Some(out.clone()),
                stop: None,
                ..Default::default()
            },
            &mut |_| {},
        )
        .unwrap();
        out.join("last")
    };
    let a = run("a", 1);
    let b = run("b", 2);
    let meta_a = json(&a.join("checkpoint.json"));
    let weights_a = a.join(meta_a["weights"]["file"].as_str().unwrap());
    let meta_b = json(&b.join("checkpoint.json"));
    let weights_b = b.join(meta_b["weights"]["file"].as_str().unwrap());

    let evaluate = |model: &Path| {
        cartpole()
            .args(["evaluate", "--episodes", "2", "--model"])
            .arg(model)
            .assert()
            .failure()
    };

    // Weights from another run under this metadata.
    let swapped = dir.path().join("swapped");
    std::fs::create_dir(&swapped).unwrap();
    std::fs::copy(a.join("checkpoint.json"), swapped.join("checkpoint.json")).unwrap();
    std::fs::copy(&weights_b, swapped.join(weights_a.file_name().unwrap())).unwrap();
    evaluate(&swapped).stderr(predicate::str::contains("do not belong to this metadata"));

    // A truncated weights file.
    let truncated = dir.path().join("truncated");
    std::fs::create_dir(&truncated).unwrap();
    std::fs::copy(a.join("checkpoint.json"), truncated.join("checkpoint.json")).unwrap();
    let bytes = std::fs::read(&weights_a).unwrap();
    std::fs::write(
        truncated.join(weights_a.file_name().unwrap()),
        &bytes[..bytes.len() - 100],
    )
    .unwrap();
    evaluate(&truncated).stderr(predicate::str::contains("truncated"));

    // Metadata claiming another architecture.
    let other = dir.path().join("other");
    std::fs::create_dir(&other).unwrap();
    std::fs::copy(&weights_a, other.join(weights_a.file_name().unwrap())).unwrap();
    let mut meta = meta_a.clone();
    meta["network"]["hidden"] = serde_json::json!([32, 32]);
    meta["config"]["network"]["hidden"] = serde_json::json!([32, 32]);
    std::fs::write(other.join("checkpoint.json"), meta.to_string()).unwrap();
    evaluate(&other).stderr(predicate::str::contains("[32, 32]"));

    // A consistent checkpoint of another architecture whose weights are for 24-24.
    let mut meta = meta_a.clone();
    meta["network"]["hidden"] = serde_json::json!([16]);
    meta["config"]["network"]["hidden"] = serde_json::json!([16]);
    meta["tensors"] = serde_json::json!([
        {"name": "layers.0.weight", "shape": [4, 16], "dtype": "F32"},
        {"name": "layers.0.bias", "shape": [16], "dtype": "F32"},
        {"name": "layers.1.weight", "shape": [16, 2], "dtype": "F32"},
        {"name": "layers.1.bias", "shape": [2], "dtype": "F32"}
    ]);
    std::fs::write(other.join("checkpoint.json"), meta.to_string()).unwrap();
    evaluate(&other).stderr(predicate::str::contains("do not fit a network"));

    // Metadata that is cut off, and a folder with no checkpoint.
    let text = std::fs::read_to_string(a.join("checkpoint.json")).unwrap();
    std::fs::write(other.join("checkpoint.json"), &text[..text.len() / 3]).unwrap();
    evaluate(&other).stderr(predicate::str::contains("truncated"));
    evaluate(&dir.path().join("nothing-here")).stderr(predicate::str::contains("cannot read"));
}

#[test]
fn a_non_finite_loss_stops_training_and_keeps_the_last_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    // Checkpoints at step 200; the first gradient steps, at step 300, explode.
    let bad = write(
        dir.path(),
        "explode.toml",
        &TINY
            .replace(
                "total_timesteps = 1200",
                "total_timesteps = 5000\nlearning_rate = 1e30\nmax_grad_norm = 1e30",
            )
            .replace("checkpoint_interval = 600", "checkpoint_interval = 200"),
    );
    cartpole()
        .args(["train-dqn", "--config"])
        .arg(&bad)
        .arg("--out")
        .arg(&out)
        .assert()
        .failure()
        .stderr(
            predicate::str::contains("the loss became")
                .and(predicate::str::contains("learning_rate")),
        );
    assert_eq!(
        json(&out.join("last/checkpoint.json"))["counters"]["env_steps"],
        200
    );
    cartpole()
        .args(["evaluate", "--episodes", "2", "--model"])
        .arg(out.join("last"))
        .assert()
        .success();
}

#[cfg(unix)]
#[test]
fn ctrl_c_saves_and_a_killed_run_leaves_a_loadable_checkpoint() {
    use std::time::{Duration, Instant};
    let dir = tempfile::tempdir().unwrap();
    let config = write(
        dir.path(),
        "long.toml",
        "total_timesteps = 10000000\ncheckpoint_interval = 500\neval_interval = 0\nlearning_starts = 200\n\
         train_frequency = 50\ngradient_steps = 1\nbuffer_size = 5000\n",
    );
    for (signal, expect_success) in [("-INT", true), ("-KILL", false)] {
        let out = dir.path().join(signal);
        let child = std::process::Command::new(assert_cmd::cargo::cargo_bin("cartpole"))
            .args(["train-dqn", "--config"])
            .arg(&config)
            .arg("--out")
            .arg(&out)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let start = Instant::now();
        while !out.join("last/checkpoint.json").exists() {
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "no checkpoint appeared"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        std::thread::sleep(Duration::from_millis(200));
        // The folder is the live run's: a second training is refused, even with --overwrite.
        cartpole()
            .args(["train-dqn", "--overwrite", "--config"])
            .arg(&config)
            .arg("--out")
            .arg(&out)
            .assert()
            .failure()
            .stderr(predicates::str::contains("is in use by a live run"));
        let status = std::process::Command::new("kill")
            .arg(signal)
            .arg(child.id().to_string())
            .status()
            .unwrap();
        assert!(status.success());
        let output = child.wait_with_output().unwrap();
        assert_eq!(output.status.success(), expect_success, "{signal}");
        if expect_success {
            assert!(String::from_utf8_lossy(&output.stdout).contains("interrupted"));
        }
        cartpole()
            .args(["evaluate", "--episodes", "2", "--model"])
            .arg(out.join("last"))
            .assert()
            .success();
        // A killed run's lock is stale: resuming takes it over and says so.
        let done = json(&out.join("last/checkpoint.json"))["counters"]["env_steps"]
            .as_u64()
            .unwrap();
        let resumed = cartpole()
            .arg("train-dqn")
            .arg("--resume")
            .arg(&out)
            .args(["--total-timesteps", &(done + 50).to_string()])
            .assert()
            .success();
        let stderr = String::from_utf8_lossy(&resumed.get_output().stderr).into_owned();
        assert_eq!(
            stderr.contains("taking over the stale lock"),
            !expect_success,
            "{signal}: {stderr}"
        );
        assert!(!out.join(".cartpole-rl.lock").exists());
    }
}

#[test]
fn the_shipped_configs_load_and_the_default_file_is_the_built_in_default() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let default: DqnConfig =
        cartpole_rl::config::load_toml(&root.join("configs/dqn.toml")).unwrap();
    assert_eq!(default, DqnConfig::default());
    let report: DqnConfig =
        cartpole_rl::config::load_toml(&root.join("configs/dqn-report.toml")).unwrap();
    report.validate().unwrap();
    assert_eq!(report.network.hidden, [24, 24]);
    assert_eq!(report.learning_rate, 0.01);
    assert_eq!(report.max_grad_norm, None);
}

#[test]
fn mountain_cars_configs_are_the_tuning_searches_choices() {
    use cartpole_rl::experiments::sweep::{Sweep, VariantConfig};
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let zoo_search =
        Sweep::load(&root.join("experiments/tuning/sweep-dqn-mountain-car-zoo-256-256.toml"))
            .unwrap();
    let variant = |i: usize| match &zoo_search.variants[i].config {
        VariantConfig::Dqn(c) => c.clone(),
        _ => panic!("a DQN sweep"),
    };
    let load = |name: &str| -> DqnConfig {
        cartpole_rl::config::load_toml(&root.join("configs").join(name)).unwrap()
    };
    // The first variant, the RL Zoo's settings, against the 64-64 config.
    assert_eq!(load("dqn-mountain-car-zoo.toml"), variant(0));
    // The n-step search's first variant, 3-step returns on a 64-64 network, is the shipped one.
    let n_step =
        Sweep::load(&root.join("experiments/tuning/sweep-dqn-mountain-car-n-step.toml")).unwrap();
    match &n_step.variants[0].config {
        VariantConfig::Dqn(c) => assert_eq!(&load("dqn-mountain-car.toml"), c),
        _ => panic!("a DQN sweep"),
    }
    let tuned: DqnConfig = cartpole_rl::config::load_toml(
        &root.join("experiments/tuning/dqn-mountain-car-64-64.toml"),
    )
    .unwrap();
    assert_eq!(tuned, variant(2));
    assert_eq!(variant(0).network.hidden, [256, 256]);
}

#[test]
fn a_run_folders_config_toml_reads_back_as_the_config_it_was_written_from() {
    for name in [
        "dqn",
        "dqn-acrobot",
        "dqn-mountain-car",
        "dqn-cartpole-swingup",
        "dqn-report",
    ] {
        let path = Path::new(name);
        let config: DqnConfig = cartpole_rl::config::load_toml(path).unwrap();
        let text = config.to_toml().unwrap();
        let back: DqnConfig = cartpole_rl::config::from_toml_str(&text, path).unwrap();
        assert_eq!(back, config, "{name}:\n{text}");
    }
}

#[test]
fn the_tuning_searches_still_load_from_their_folder() {
    use cartpole_rl::experiments::sweep::Sweep;
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/tuning");
    let mut sweeps = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if name.starts_with("sweep-") {
            let sweep = Sweep::load(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(!sweep.variants.is_empty(), "{name}");
            sweeps += 1;
        } else {
            let config: DqnConfig = cartpole_rl::config::load_toml(&path).unwrap();
            config.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
        }
    }
    assert_eq!(sweeps, 24);
}
