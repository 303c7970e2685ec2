//! Policy-gradient learning (`train-pg`): the advantages and returns of rollouts bit for bit
//! Stable-Baselines3's own (tests/data/sb3_gae_fixtures.json, made by
//! tests/data/make_sb3_gae_fixtures.py with SB3's `RolloutBuffer`); PPO, A2C and REINFORCE solve
//! CartPole on a few seeds and their checkpoints are read by the model commands; PPO with a
//! Gaussian policy swings the pendulum up and its checkpoints act with its mean; a seed in a
//! population is bit for bit the seed alone; bad configs are refused by name.

mod common;

use std::path::Path;

use cartpole_rl::learners::logs::Logs;
use cartpole_rl::learners::policy_gradient::rollout::{Rollout, advantages};
use cartpole_rl::learners::policy_gradient::train::{PgReport, train_population};
use cartpole_rl::learners::policy_gradient::{ActionDistribution, Method, PgConfig};
use common::{json_of, metrics_of, refused, weights_of};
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

/// `evaluate` of the run in `out` on the episodes its evaluations play (the configs' `eval_seed`
/// and `eval_episodes`).
fn evaluated_as_in_training(out: &Path) -> Value {
    json_of(&[
        "evaluate",
        "--model",
        out.to_str().unwrap(),
        "--episodes",
        "100",
        "--seed",
        "1000000000",
    ])
}

fn train(method: &str, seed: &str, out: &Path) -> Value {
    json_of(&[
        "train-pg",
        "--method",
        method,
        "--seed",
        seed,
        "--out",
        out.to_str().unwrap(),
    ])
}

#[test]
fn each_method_solves_cartpole_and_its_checkpoints_are_read_by_the_model_commands() {
    let dir = tempfile::tempdir().unwrap();
    for (method, label, seeds) in [
        ("ppo", "PPO", &["0", "1", "2"][..]),
        ("a2c", "A2C", &["0", "1"][..]),
        ("reinforce", "REINFORCE", &["1"][..]),
    ] {
        for seed in seeds {
            let out = dir.path().join(format!("{method}-{seed}"));
            let report = train(method, seed, &out);
            assert_eq!(report["solved"], true, "{method} seed {seed}: {report}");
            assert_eq!(report["method"], method);
            let best = &report["best"];
            assert!(best["mean"].as_f64().unwrap() >= 475.0, "{report}");
            // The checkpoint's config names the method, and `evaluate` on the run's episodes
            // measures what the run recorded.
            let meta = common::json_file(&out.join("best/checkpoint.json"));
            assert_eq!(meta["config"]["method"]["kind"], method);
            let evaluated = evaluated_as_in_training(&out);
            assert_eq!(evaluated["mean"], best["mean"], "{method} seed {seed}");
            assert_eq!(evaluated["kind"], label);
            // Every update has its metrics line with SB3's names; the last one evaluated.
            let metrics = std::fs::read_to_string(out.join("metrics.jsonl")).unwrap();
            assert_eq!(
                metrics.lines().count() as u64,
                report["updates"].as_u64().unwrap()
            );
            let last: Value = serde_json::from_str(metrics.lines().last().unwrap()).unwrap();
            assert_eq!(last["eval_mean"], report["solved_at"]["mean"]);
            for key in [
                "policy_gradient_loss",
                "value_loss",
                "entropy_loss",
                "approx_kl",
                "clip_fraction",
                "explained_variance",
                "ep_rew_mean",
            ] {
                assert!(last[key].is_number(), "{method}: {key} in {last}");
            }
        }
    }
    // The other model commands read the checkpoints too.
    let model = dir.path().join("ppo-0");
    let model = model.to_str().unwrap();
    let robust = json_of(&[
        "robustness",
        "--model",
        model,
        "--vary",
        "push-force",
        "--levels",
        "0,5",
        "--episodes",
        "10",
    ]);
    let points = robust["curves"][0]["points"].as_array().unwrap();
    assert_eq!(points.len(), 2, "{robust}");
    assert!(points[0]["mean"].as_f64().unwrap() > 400.0, "{robust}");
    let svg = dir.path().join("policy.svg");
    common::cartpole()
        .args([
            "plot-policy",
            "--model",
            model,
            "--out",
            svg.to_str().unwrap(),
        ])
        .assert()
        .success();
    assert!(std::fs::read_to_string(&svg).unwrap().starts_with("<svg"));
}

#[test]
fn gaussian_ppo_swings_the_pendulum_up_and_its_checkpoints_act_with_their_mean() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ppo-pendulum");
    let report = json_of(&[
        "train-pg",
        "--env",
        "pendulum",
        "--seed",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    // configs/ppo-pendulum.toml trains its whole budget; the run reaches -200 on the way.
    assert_eq!(report["solved"], true, "{report}");
    let best = &report["best"];
    assert!(best["mean"].as_f64().unwrap() > -190.0, "{report}");
    let meta = common::json_file(&out.join("best/checkpoint.json"));
    assert_eq!(meta["config"]["action_distribution"], "gaussian");
    let evaluated = evaluated_as_in_training(&out);
    assert_eq!(evaluated["mean"], best["mean"]);
    assert_eq!(evaluated["kind"], "PPO");
    // Every update logs its standard deviation, which learning shrinks from its first, 1.
    let metrics = std::fs::read_to_string(out.join("metrics.jsonl")).unwrap();
    let std: Vec<f64> = metrics
        .lines()
        .map(|l| {
            serde_json::from_str::<Value>(l).unwrap()["std"]
                .as_f64()
                .unwrap()
        })
        .collect();
    assert!(std.last().unwrap() < &0.8, "{std:?}");

    // The checkpoint acts with its mean, clipped, as a continuous policy: an episode stepped
    // with those torques is what `evaluate` plays.
    let inside = common::plays_the_pendulum_with_its_torques(&out.join("best"), 5);
    assert!(inside > 10, "the mean's torques are not only the bounds");

    // The other model commands read it; export says why it cannot write it.
    a_pendulum_model_is_read_and_not_exported(&out, dir.path(), "onnx");
}

#[test]
fn sac_swings_the_pendulum_up_and_its_checkpoints_act_with_their_squashed_mean() {
    let dir = tempfile::tempdir().unwrap();
    // configs/sac-pendulum.toml with smaller networks and a shorter budget.
    let config = dir.path().join("sac.toml");
    let text = cartpole_rl::config::builtin(Path::new("sac-pendulum"))
        .unwrap()
        .1
        .replace("hidden = [256, 256]", "hidden = [64, 64]")
        .replace("total_timesteps = 20000", "total_timesteps = 6000")
        .replace("eval_interval = 2000", "eval_interval = 1000");
    std::fs::write(&config, text).unwrap();
    let out = dir.path().join("sac-pendulum");
    let report = json_of(&[
        "train-pg",
        "--config",
        config.to_str().unwrap(),
        "--seed",
        "0",
        "--out",
        out.to_str().unwrap(),
        "--log",
        "csv",
    ]);
    assert_eq!(report["solved"], true, "{report}");
    assert_eq!(report["method"], "sac");
    let best = &report["best"];
    assert!(best["mean"].as_f64().unwrap() > -200.0, "{report}");
    assert_eq!(
        report["counters"]["gradient_steps"], 5900,
        "one per step after the first 100"
    );
    let meta = common::json_file(&out.join("best/checkpoint.json"));
    assert_eq!(meta["config"]["method"]["kind"], "sac");
    let evaluated = evaluated_as_in_training(&out);
    assert_eq!(evaluated["mean"], best["mean"]);
    assert_eq!(evaluated["kind"], "SAC");
    // A line per episode (200 steps), with SB3's SAC names; the temperature falls from 1.
    let metrics = std::fs::read_to_string(out.join("metrics.jsonl")).unwrap();
    assert_eq!(metrics.lines().count(), 30);
    let last: Value = serde_json::from_str(metrics.lines().last().unwrap()).unwrap();
    for key in [
        "actor_loss",
        "critic_loss",
        "ent_coef",
        "ent_coef_loss",
        "ep_rew_mean",
    ] {
        assert!(last[key].is_number(), "{key} in {last}");
    }
    assert!(last["ent_coef"].as_f64().unwrap() < 0.5, "{last}");
    let csv = std::fs::read_to_string(out.join("progress.csv")).unwrap();
    assert!(
        csv.lines().next().unwrap().contains("train/ent_coef"),
        "{csv}"
    );

    // The checkpoint acts with tanh of its mean, scaled onto the bounds: an episode stepped with
    // those torques is what `evaluate` plays.
    let inside = common::plays_the_pendulum_with_its_torques(&out.join("best"), 5);
    assert!(inside > 10, "the mean's torques are not only the bounds");
    // Its outputs: the mean and the log standard deviation.
    acts_with_tanh_of_its_first_output(&out.join("best"), 2);
    // Its two outputs export (tests/export.rs compares the C export's actions bit for bit).
    robustness_reads_it(&out);
    let exported = json_of(&[
        "export",
        "--model",
        out.to_str().unwrap(),
        "--format",
        "onnx",
        "--out",
        dir.path().join("onnx").to_str().unwrap(),
    ]);
    assert_eq!(exported["layers"], serde_json::json!([3, 64, 64, 2]));
}

#[test]
fn td3_swings_the_pendulum_up_and_its_checkpoints_act_with_their_squashed_action() {
    let dir = tempfile::tempdir().unwrap();
    // configs/td3-pendulum.toml with smaller networks, a shorter warm-up and budget.
    let config = dir.path().join("td3.toml");
    let text = cartpole_rl::config::builtin(Path::new("td3-pendulum"))
        .unwrap()
        .1
        .replace("hidden = [400, 300]", "hidden = [64, 64]")
        .replace("total_timesteps = 20000", "total_timesteps = 6000")
        .replace("learning_starts = 10000", "learning_starts = 1000")
        .replace("eval_interval = 2000", "eval_interval = 1000");
    std::fs::write(&config, text).unwrap();
    let out = dir.path().join("td3-pendulum");
    let report = json_of(&[
        "train-pg",
        "--config",
        config.to_str().unwrap(),
        "--seed",
        "0",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(report["solved"], true, "{report}");
    assert_eq!(report["method"], "td3");
    assert_eq!(
        report["counters"]["gradient_steps"], 5000,
        "one per step after the first 1000"
    );
    let evaluated = evaluated_as_in_training(&out);
    assert_eq!(evaluated["mean"], report["best"]["mean"]);
    assert_eq!(evaluated["kind"], "TD3");
    // SB3's TD3 names; no temperature.
    let metrics = std::fs::read_to_string(out.join("metrics.jsonl")).unwrap();
    let last: Value = serde_json::from_str(metrics.lines().last().unwrap()).unwrap();
    assert!(
        last["actor_loss"].is_number() && last["critic_loss"].is_number(),
        "{last}"
    );
    assert!(last.get("ent_coef").is_none(), "{last}");
    // The actor's one output is the action before tanh and the scaling.
    acts_with_tanh_of_its_first_output(&out.join("best"), 1);
    let inside = common::plays_the_pendulum_with_its_torques(&out.join("best"), 5);
    assert!(inside > 10, "the actor's torques are not only the bounds");
    a_pendulum_model_is_read_and_not_exported(&out, dir.path(), "onnx");
}

/// The pendulum checkpoint at `model`, a network of `outputs` outputs, acts with tanh of its
/// first output scaled onto the torque's bounds, as computed here from the network itself.
fn acts_with_tanh_of_its_first_output(model: &Path, outputs: usize) {
    let device = cartpole_rl::learners::dqn::config::Backend::Flex.device();
    let loaded = cartpole_rl::learners::dqn::checkpoint::load(model, &device).unwrap();
    assert_eq!(loaded.network.outputs(), outputs);
    let mut policy = cartpole_rl::learners::load_model(model).unwrap().policy;
    for obs in [[0.5f32, -0.3, 1.2], [-0.2, 0.9, -2.0]] {
        let raw = loaded
            .network
            .forward(loaded.network.input(obs.to_vec(), 1, &device))
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let mut torque = [0f32];
        policy.act_batch_continuous(&obs, (-2.0, 2.0), &mut torque);
        assert_eq!(torque[0], -2.0 + 0.5 * (raw[0].tanh() + 1.0) * 4.0);
    }
}

/// `robustness` reads the pendulum model in `out`; `export --format FORMAT` refuses it by name.
fn a_pendulum_model_is_read_and_not_exported(out: &Path, dir: &Path, format: &str) {
    robustness_reads_it(out);
    let learner = common::json_file(&out.join("best/checkpoint.json"))["config"]["method"]["kind"]
        .as_str()
        .unwrap()
        .to_uppercase();
    refused(
        &[
            "export",
            "--model",
            out.to_str().unwrap(),
            "--format",
            format,
            "--out",
            dir.join(format).to_str().unwrap(),
        ],
        &format!("is a {learner} policy whose single output is pendulum's continuous action"),
    );
}

/// `robustness` reads the pendulum run at `out` and scores it at two levels of `g`.
fn robustness_reads_it(out: &Path) {
    let robust = json_of(&[
        "robustness",
        "--model",
        out.to_str().unwrap(),
        "--vary",
        "g",
        "--levels",
        "10,11",
        "--episodes",
        "10",
    ]);
    let points = robust["curves"][0]["points"].as_array().unwrap();
    assert_eq!(points.len(), 2, "{robust}");
}

/// A short run that spends its budget (no stop at solving), so every seed takes every update.
fn short(method: Method) -> PgConfig {
    PgConfig {
        method,
        total_timesteps: 6_000,
        eval_interval: 2_000,
        eval_episodes: 5,
        stop_when_solved: false,
        ..PgConfig::default()
    }
}

/// A short run of a Gaussian policy on the pendulum: lanes of 32 steps for PPO (minibatches
/// of 32, so each update takes several), the observations unscaled.
fn gaussian(method: Method) -> PgConfig {
    let method = match method {
        Method::Ppo {
            n_epochs,
            clip_range,
            clip_range_schedule,
            gae_lambda,
            normalize_advantage,
            ..
        } => Method::Ppo {
            n_steps: 32,
            n_epochs: n_epochs.min(4),
            batch_size: 32,
            clip_range,
            clip_range_schedule,
            gae_lambda,
            normalize_advantage,
        },
        other => other,
    };
    PgConfig {
        env: cartpole_rl::tasks::Task::named("pendulum").unwrap(),
        action_distribution: ActionDistribution::Gaussian,
        log_std_init: -0.5,
        n_envs: 4,
        total_timesteps: 1_600,
        eval_interval: 600,
        eval_episodes: 3,
        ..short(method)
    }
}

/// A short SAC run on the pendulum: small networks, a small buffer, minibatches of 32, learning
/// from step 100.
fn sac() -> PgConfig {
    PgConfig {
        env: cartpole_rl::tasks::Task::named("pendulum").unwrap(),
        method: Method::Sac {
            buffer_size: 1_000,
            learning_starts: 100,
            batch_size: 32,
            tau: 0.005,
            train_freq: 1,
            gradient_steps: 1,
            ent_coef_init: 1.0,
            learn_ent_coef: true,
            target_entropy: None,
        },
        n_envs: 1,
        total_timesteps: 500,
        eval_interval: 200,
        eval_episodes: 3,
        adam_epsilon: 1e-8,
        learning_rate_schedule: cartpole_rl::learners::policy_gradient::Anneal::Constant,
        max_grad_norm: None,
        policy_network: small_relu(),
        value_network: small_relu(),
        stop_when_solved: false,
        ..PgConfig::default()
    }
}

/// A short TD3 run on the pendulum, as [`sac`]'s, with exploration noise.
fn td3() -> PgConfig {
    PgConfig {
        method: Method::Td3 {
            buffer_size: 1_000,
            learning_starts: 100,
            batch_size: 32,
            tau: 0.005,
            train_freq: 1,
            gradient_steps: 1,
            policy_delay: 2,
            target_policy_noise: 0.2,
            target_noise_clip: 0.5,
            action_noise: 0.1,
        },
        ..sac()
    }
}

fn small_relu() -> cartpole_rl::learners::population::network::QNetworkConfig {
    cartpole_rl::learners::population::network::QNetworkConfig {
        hidden: vec![16, 16],
        ..Default::default()
    }
}

fn run(config: &PgConfig, seeds: &[u64], root: &Path) -> Vec<PgReport> {
    let dirs: Vec<Option<std::path::PathBuf>> = seeds
        .iter()
        .map(|s| {
            let d = root.join(format!("seed-{s}"));
            std::fs::create_dir_all(&d).unwrap();
            Some(d)
        })
        .collect();
    let mut reports = Vec::new();
    train_population(config, seeds, &dirs, Logs::NONE, None, &mut |r| {
        reports.push(r.map_err(|(_, e)| e).unwrap())
    })
    .unwrap();
    reports.sort_by_key(|r| r.seed);
    reports
}

#[test]
fn a_seed_in_a_population_is_the_seed_alone_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let methods = [
        PgConfig::default().method,
        Method::A2c {
            n_steps: 5,
            gae_lambda: 1.0,
            normalize_advantage: false,
        },
        // Its seeds' rollouts differ in length, so the population pads them.
        Method::Reinforce {
            normalize_advantage: true,
        },
    ];
    let configs = methods
        .into_iter()
        .map(|m| (m.name().to_string(), short(m)))
        .chain([
            (
                "gaussian-ppo".to_string(),
                gaussian(PgConfig::default().method),
            ),
            (
                "gaussian-a2c".to_string(),
                gaussian(Method::A2c {
                    n_steps: 8,
                    gae_lambda: 1.0,
                    normalize_advantage: false,
                }),
            ),
            ("sac".to_string(), sac()),
            ("td3".to_string(), td3()),
        ]);
    for (name, config) in configs {
        let together = run(&config, &[3, 4, 5], &dir.path().join(format!("{name}-pop")));
        for (i, seed) in [3u64, 5].into_iter().enumerate() {
            let alone = run(&config, &[seed], &dir.path().join(format!("{name}-{seed}")));
            let pop = &together[if i == 0 { 0 } else { 2 }];
            assert_eq!(pop.counters, alone[0].counters, "{name} seed {seed}");
            let means = |r: &PgReport| -> Vec<(u64, f64, f64)> {
                r.evaluations
                    .iter()
                    .map(|e| (e.env_steps, e.mean, e.std))
                    .collect()
            };
            assert_eq!(means(pop), means(&alone[0]), "{name} seed {seed}");
            for role in ["best", "last"] {
                assert_eq!(
                    weights_of(&dir.path().join(format!("{name}-pop/seed-{seed}/{role}"))),
                    weights_of(&dir.path().join(format!("{name}-{seed}/seed-{seed}/{role}"))),
                    "{name} seed {seed} {role}"
                );
            }
            assert_eq!(
                metrics_of(&dir.path().join(format!("{name}-pop/seed-{seed}"))),
                metrics_of(&dir.path().join(format!("{name}-{seed}/seed-{seed}"))),
                "{name} seed {seed}"
            );
        }
    }
}

#[test]
fn bad_configs_are_refused_by_name_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("ppo.toml");
    let mut text = cartpole_rl::config::builtin(Path::new("ppo"))
        .unwrap()
        .1
        .to_string();
    text = text.replace("batch_size = 256", "batch_size = 512");
    std::fs::write(&config, &text).unwrap();
    let out = dir.path().join("run");
    refused(
        &[
            "train-pg",
            "--config",
            config.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        "method.batch_size is 512, more than a rollout's 256 rows (n_envs x method.n_steps)",
    );
    assert!(!out.exists(), "a refused run leaves no folder");
    refused(
        &["train-pg", "--config", "ppo", "--env", "acrobot"],
        "it trains on cartpole but --env says acrobot",
    );
    refused(
        &["train-pg", "--method", "sarsa"],
        "invalid value 'sarsa' for '--method <METHOD>'",
    );
    // A Gaussian policy needs a continuous action; a standard deviation needs a Gaussian.
    let ppo = cartpole_rl::config::builtin(Path::new("ppo")).unwrap().1;
    for (line, says) in [
        (
            "action_distribution = \"gaussian\"\n",
            "action_distribution = \"gaussian\" acts with a task's continuous action, and cartpole has none",
        ),
        (
            "log_std_init = -1.0\n",
            "log_std_init is -1, and only a Gaussian policy has a standard deviation",
        ),
    ] {
        std::fs::write(&config, format!("{line}{ppo}")).unwrap();
        refused(
            &[
                "train-pg",
                "--config",
                config.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            says,
        );
        assert!(!out.exists());
    }
    // SAC needs a continuous action, and refuses the keys only the on-policy methods read.
    let sac = cartpole_rl::config::builtin(Path::new("sac-pendulum"))
        .unwrap()
        .1;
    for (text, says) in [
        (
            sac.replace("task = \"pendulum\"", "task = \"cartpole\""),
            "SAC learns a task's continuous action, and cartpole has none",
        ),
        (
            format!("max_grad_norm = 0.5\n{sac}"),
            "max_grad_norm is not SAC's (SB3's SAC and TD3 do not clip gradients)",
        ),
        (
            format!("ent_coef = 0.1\n{sac}"),
            "ent_coef is not SAC's (its entropy temperature is method.ent_coef_init)",
        ),
        (
            sac.replace("tau = 0.005", "tau = 0.0"),
            "method.tau is 0; it must be a number greater than 0 and at most 1",
        ),
        (
            cartpole_rl::config::builtin(Path::new("td3-pendulum"))
                .unwrap()
                .1
                .replace("task = \"pendulum\"", "task = \"acrobot\""),
            "TD3 learns a task's continuous action, and acrobot has none",
        ),
        (
            format!(
                "ent_coef = 0.1\n{}",
                cartpole_rl::config::builtin(Path::new("td3-pendulum"))
                    .unwrap()
                    .1
            ),
            "ent_coef is not TD3's (TD3 has no entropy bonus)",
        ),
        // A size that could not be allocated is refused before anything is.
        (
            sac.replace("buffer_size = 1000000", "buffer_size = 1000000000000"),
            "method.buffer_size is 1000000000000; at most 50000000 is allowed",
        ),
        (
            cartpole_rl::config::builtin(Path::new("td3-pendulum"))
                .unwrap()
                .1
                .replace("batch_size = 256", "batch_size = 65537"),
            "method.batch_size is 65537; at most 65536 is allowed",
        ),
    ] {
        std::fs::write(&config, text).unwrap();
        refused(
            &[
                "train-pg",
                "--config",
                config.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            says,
        );
        assert!(!out.exists());
    }
}

#[test]
fn sweeps_take_the_policy_gradient_learners_and_a_seed_runs_as_alone() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = dir.path().join("sweep.toml");
    let base = cartpole_rl::config::builtin(Path::new("ppo")).unwrap().1;
    std::fs::write(dir.path().join("ppo.toml"), base).unwrap();
    let text = "title = \"PPO epochs\"\nlearner = \"ppo\"\nseeds = \"0..2\"\nbase = \"ppo.toml\"\n\n[[variant]]\nlabel = \"20\"\nset = { method.n_epochs = 20 }\n\n[[variant]]\nlabel = \"10\"\nset = { method.n_epochs = 10 }\n";
    std::fs::write(&sweep, text).unwrap();
    let report = json_of(&["sweep", sweep.to_str().unwrap()]);
    let variants = report["variants"].as_array().unwrap();
    assert_eq!(variants.len(), 2, "{report}");
    for v in variants {
        assert_eq!(v["runs"], 2, "{v}");
        assert_eq!(v["solved"], 2, "{v}");
    }
    // The same seed trained by train-pg solves at the same step as the sweep's first variant.
    let alone = train("ppo", "0", &dir.path().join("ppo-0"));
    let runs = report["runs"].as_array().unwrap();
    let first = runs
        .iter()
        .find(|r| r["variant"] == 0 && r["seed"] == 0)
        .unwrap();
    assert_eq!(first["env_steps_to_solve"], alone["solved_at"]["env_steps"]);
    std::fs::write(
        &sweep,
        text.replace("learner = \"ppo\"", "learner = \"a2c\""),
    )
    .unwrap();
    refused(
        &["sweep", sweep.to_str().unwrap()],
        "the sweep's learner is a2c but its config's [method] is ppo",
    );
}

#[test]
fn a_stopped_run_resumes_to_exactly_where_a_straight_one_ends() {
    use cartpole_rl::learners::policy_gradient::resume::resume;
    use cartpole_rl::learners::policy_gradient::train::train;
    use std::sync::atomic::AtomicBool;
    let dir = tempfile::tempdir().unwrap();
    // PPO's lanes are mid-episode between updates; REINFORCE's start afresh each update; a
    // Gaussian policy's standard deviation and its Adam state go on too.
    for (name, config) in [
        ("ppo", short(PgConfig::default().method)),
        (
            "reinforce",
            short(Method::Reinforce {
                normalize_advantage: true,
            }),
        ),
        ("gaussian-ppo", gaussian(PgConfig::default().method)),
        // SAC's critics, targets, temperature and replay buffer go on too, lanes mid-episode, and
        // TD3's target actor and the gradient step its delayed actor counts from.
        ("sac", sac()),
        ("td3", td3()),
    ] {
        let straight = dir.path().join(format!("{name}-straight"));
        let parted = dir.path().join(format!("{name}-parted"));
        for d in [&straight, &parted] {
            std::fs::create_dir_all(d).unwrap();
        }
        let full = train(&config, 9, Some(&straight), Logs::NONE, None).unwrap();
        assert!(!full.interrupted);

        // A stop before the run starts ends it after its first update (for SAC and TD3 their
        // first step, which writes no metrics line: they write them as episodes end).
        let stop = AtomicBool::new(true);
        let first = train(&config, 9, Some(&parted), Logs::NONE, Some(&stop)).unwrap();
        assert!(first.interrupted, "{name}");
        let off_policy = name == "sac" || name == "td3";
        assert_eq!(first.updates, u64::from(!off_policy), "{name}");
        // Stopped twice more, each time one update on; then a line the checkpoint did not see,
        // as a run killed after writing its metrics leaves, which the resumed run drops.
        for _ in 0..2 {
            let (_, again) = resume(&parted, None, Logs::NONE, Some(&stop)).unwrap();
            assert!(again.interrupted, "{name}");
        }
        let metrics = parted.join("metrics.jsonl");
        let mut text = std::fs::read_to_string(&metrics).unwrap();
        text.push_str("{\"update\":99}\n");
        std::fs::write(&metrics, text).unwrap();
        let (_, rest) = resume(&parted, None, Logs::NONE, None).unwrap();
        assert!(!rest.interrupted);
        assert_eq!(rest.counters, full.counters, "{name}");
        assert_eq!(rest.updates, full.updates, "{name}");
        let means = |r: &PgReport| -> Vec<(u64, f64)> {
            r.evaluations
                .iter()
                .map(|e| (e.env_steps, e.mean))
                .collect()
        };
        assert_eq!(means(&rest), means(&full), "{name}");
        for role in ["best", "last"] {
            assert_eq!(
                weights_of(&parted.join(role)),
                weights_of(&straight.join(role)),
                "{name} {role}"
            );
        }
        assert_eq!(metrics_of(&parted), metrics_of(&straight), "{name}");
        // A finished run has nothing left to resume without a larger budget.
        let err = resume(&parted, None, Logs::NONE, None).unwrap_err();
        assert!(err.to_string().contains("budget spent"), "{err}");
    }
}

#[test]
fn the_sac_swing_up_config_is_its_searchs_choice() {
    use cartpole_rl::experiments::sweep::{Sweep, VariantConfig};
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let search =
        Sweep::load(&root.join("experiments/tuning/sweep-sac-cartpole-swingup.toml")).unwrap();
    let shipped: PgConfig =
        cartpole_rl::config::load_toml(&root.join("configs/sac-cartpole-swingup.toml")).unwrap();
    let configs: Vec<&PgConfig> = search
        .variants
        .iter()
        .map(|v| match &v.config {
            VariantConfig::PolicyGradient(c) => c,
            _ => panic!("a SAC sweep"),
        })
        .collect();
    // The last variant is the shipped config; the first, the search's start: 64-64 networks,
    // 40,000 steps, a constant learning rate.
    assert!(search.variants.last().unwrap().label.ends_with("(shipped)"));
    assert_eq!(configs.last().unwrap(), &&shipped);
    let start = configs[0];
    assert_eq!(start.policy_network.hidden, [64, 64]);
    assert_eq!(start.value_network.hidden, [64, 64]);
    assert_eq!(
        (start.total_timesteps, start.learning_rate_schedule),
        (
            40_000,
            cartpole_rl::learners::policy_gradient::Anneal::Constant
        )
    );
}
