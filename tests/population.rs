//! Population training: seeds trained together as one stacked Burn module end bit for bit where
//! each seed alone does (weights, counters, evaluations, metrics, replay), whenever each seed
//! leaves the population; and a population's per-seed checkpoints resume as single runs.

mod common;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use cartpole_rl::learners::dqn::config::{DqnConfig, Loss};
use cartpole_rl::learners::dqn::resume;
use cartpole_rl::learners::dqn::train::{self, TrainOptions, TrainReport};
use cartpole_rl::learners::schedule::Schedule;
use common::{json_file as json, weights_of};

/// The shared tiny config, learning more often and longer, with the learning rules fixed here
/// rather than taken from the default, so the seeds' fates stay as the tests need them (some
/// solve early, some never) when the default changes.
fn tiny() -> DqnConfig {
    DqnConfig {
        total_timesteps: 1800,
        train_frequency: 50,
        gradient_steps: 4,
        eval_interval: 300,
        learning_rate: 5e-3,
        gamma: 0.99,
        loss: Loss::Huber,
        n_step: 1,
        normalize_observations: false,
        double_dqn: true,
        target_update_interval: 80,
        ..common::tiny_dqn()
    }
}

/// A run folder's results that must not depend on how it was trained: both checkpoints'
/// weights, the last training state's replay and progress, and the metrics without the rate.
fn results_of(
    dir: &Path,
) -> (
    Vec<u8>,
    Vec<u8>,
    Vec<u8>,
    serde_json::Value,
    Vec<serde_json::Value>,
) {
    let last = dir.join("last");
    let state = last.join(
        json(&last.join("checkpoint.json"))["train_state"]
            .as_str()
            .unwrap(),
    );
    let mut progress = json(&state.join("progress.json"));
    // Wall-clock fields differ between any two runs.
    let strip = |v: &mut serde_json::Value| {
        fn walk(v: &mut serde_json::Value) {
            match v {
                serde_json::Value::Object(m) => {
                    m.retain(|k, _| !k.contains("wall") && k != "steps_per_sec");
                    m.values_mut().for_each(walk);
                }
                serde_json::Value::Array(a) => a.iter_mut().for_each(walk),
                _ => {}
            }
        }
        walk(v)
    };
    strip(&mut progress);
    let metrics = std::fs::read_to_string(dir.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            strip(&mut v);
            v
        })
        .collect();
    (
        weights_of(&dir.join("best")),
        weights_of(&last),
        std::fs::read(state.join("replay.bin")).unwrap(),
        progress,
        metrics,
    )
}

fn means(r: &TrainReport) -> Vec<(u64, f64)> {
    r.evaluations
        .iter()
        .map(|e| (e.env_steps, e.mean))
        .collect()
}

/// Trains `seeds` as one population and each alone; checks every seed agrees; returns the
/// population's reports.
fn population_equals_alone(config: &DqnConfig, seeds: &[u64]) -> Vec<TrainReport> {
    let dir = tempfile::tempdir().unwrap();
    let pop_dir = dir.path().join("pop");
    let mut episodes = vec![0u64; seeds.len()];
    let mut done_order = Vec::new();
    let reports: Vec<TrainReport> = train::train_population(
        config,
        seeds,
        &|seed| Some(pop_dir.join(format!("seed-{seed}"))),
        Default::default(),
        None,
        &mut |i, _| episodes[i] += 1,
        &mut |i, r| {
            assert!(r.is_ok(), "{r:?}");
            done_order.push(i)
        },
    )
    .unwrap()
    .into_iter()
    .map(|r| r.unwrap())
    .collect();
    assert_eq!(done_order.len(), seeds.len(), "each seed reports once");
    for (i, &seed) in seeds.iter().enumerate() {
        let alone_dir = dir.path().join(format!("alone-{seed}"));
        let options = TrainOptions {
            out: Some(alone_dir.clone()),
            stop: None,
            ..Default::default()
        };
        let alone = train::train(config, seed, &options, &mut |_| {}).unwrap();
        let together = &reports[i];
        assert_eq!(together.seed, seed);
        assert_eq!(together.counters, alone.counters, "seed {seed}");
        assert_eq!(together.solved, alone.solved, "seed {seed}");
        assert_eq!(means(together), means(&alone), "seed {seed}");
        assert_eq!(episodes[i], alone.counters.episodes, "seed {seed}");
        let (a, b) = (
            results_of(&pop_dir.join(format!("seed-{seed}"))),
            results_of(&alone_dir),
        );
        assert!(a.0 == b.0, "seed {seed}: best weights differ");
        assert!(a.1 == b.1, "seed {seed}: last weights differ");
        assert!(a.2 == b.2, "seed {seed}: replay differs");
        assert_eq!(a.3, b.3, "seed {seed}: progress differs");
        assert_eq!(a.4, b.4, "seed {seed}: metrics differ");
    }
    reports
}

#[test]
fn a_population_trains_each_seed_exactly_as_alone_while_seeds_leave_it() {
    // A threshold that some seeds reach early and some never: seeds leave at their solving
    // evaluation, the rest train on to the budget, and none is changed by the others.
    let config = DqnConfig {
        total_timesteps: 6000,
        learning_starts: 500,
        train_frequency: 16,
        gradient_steps: 5,
        eval_interval: 1000,
        eval_episodes: 10,
        checkpoint_interval: 2000,
        exploration: Schedule::Linear {
            start: 1.0,
            end: 0.04,
            duration: 3000,
        },
        eval_threshold: Some(150.0),
        ..tiny()
    };
    let reports = population_equals_alone(&config, &[0, 1, 2, 3, 4]);
    let solved: Vec<u64> = reports
        .iter()
        .filter_map(|r| r.solved_at.as_ref().map(|e| e.env_steps))
        .collect();
    assert!(
        !solved.is_empty(),
        "some seed must solve early to leave the population"
    );
    assert!(
        solved.len() < reports.len(),
        "some seed must train to the budget: {solved:?}"
    );
}

#[test]
fn a_population_with_mse_clipping_soft_targets_and_n_step_equals_alone() {
    let config = DqnConfig {
        loss: Loss::Mse,
        max_grad_norm: Some(0.5),
        tau: 0.2,
        target_update_interval: 10,
        double_dqn: false,
        n_step: 3,
        total_timesteps: 900,
        ..tiny()
    };
    population_equals_alone(&config, &[5, 6, 7]);
}

/// The default's learning rules with a smaller stable check, training on after solving.
fn training_on() -> DqnConfig {
    DqnConfig {
        total_timesteps: 7000,
        eval_episodes: 20,
        stable: Some(cartpole_rl::learners::dqn::config::StableCheck {
            episodes: 3,
            max_episode_steps: 1000,
        }),
        stop_when_solved: false,
        buffer_size: 10_000,
        ..DqnConfig::default()
    }
}

#[test]
fn a_population_with_a_stable_check_training_on_at_its_own_rate_equals_alone() {
    // The default's learning rules with a smaller check: seeds pass it at different
    // evaluations, train on at the lower rate after it while the others keep theirs, and each
    // ends where it ends alone.
    let config = DqnConfig {
        learning_rate_after_solved: Some(1e-4),
        ..training_on()
    };
    let reports = population_equals_alone(&config, &[0, 1, 2]);
    let solved: Vec<u64> = reports
        .iter()
        .filter_map(|r| r.solved_at.as_ref().map(|e| e.env_steps))
        .collect();
    assert!(
        solved.iter().any(|&s| s < config.total_timesteps),
        "some seed must pass the check before the end: {solved:?}"
    );
    assert!(
        solved.len() < reports.len() || solved.windows(2).any(|w| w[0] != w[1]),
        "the seeds must pass at different steps: {solved:?}"
    );
    assert!(
        reports
            .iter()
            .flat_map(|r| &r.evaluations)
            .any(|e| e.stable_passed == Some(false)),
        "some evaluation must reach the threshold and fail its check"
    );
    for r in &reports {
        assert_eq!(r.counters.env_steps, config.total_timesteps, "all train on");
        if let (Some(first), Some(at)) = (&r.first_passed, &r.solved_at) {
            assert!(first.env_steps <= at.env_steps);
            assert_eq!(at.stable_passed, Some(true));
        }
        // Evaluations that reached the threshold before solving failed their check.
        for e in &r.evaluations {
            let before = r
                .solved_at
                .as_ref()
                .is_none_or(|s| e.env_steps < s.env_steps);
            if before && e.mean >= 475.0 {
                assert_eq!(e.stable_passed, Some(false), "{e:?}");
            }
        }
    }
}

#[test]
fn a_stopped_populations_seeds_resume_alone_to_where_a_straight_run_ends() {
    let config = tiny();
    let dir = tempfile::tempdir().unwrap();
    let pop_dir = dir.path().join("pop");
    let stop = AtomicBool::new(false);
    let seeds = [3u64, 8];
    let out = |seed: u64| -> Option<PathBuf> { Some(pop_dir.join(format!("seed-{seed}"))) };
    let first = train::train_population(
        &config,
        &seeds,
        &out,
        Default::default(),
        Some(&stop),
        &mut |_, p| {
            if p.env_steps >= 700 {
                stop.store(true, Ordering::Relaxed);
            }
        },
        &mut |_, _| {},
    )
    .unwrap();
    for r in &first {
        let r = r.as_ref().unwrap();
        assert!(r.interrupted && r.counters.env_steps < config.total_timesteps);
    }
    for seed in seeds {
        let folder = pop_dir.join(format!("seed-{seed}"));
        let options = TrainOptions {
            out: Some(folder.clone()),
            stop: None,
            ..Default::default()
        };
        let (_, resumed) = resume::resume(&folder, None, &options, &mut |_| {}).unwrap();
        let straight_dir = dir.path().join(format!("straight-{seed}"));
        let options = TrainOptions {
            out: Some(straight_dir.clone()),
            stop: None,
            ..Default::default()
        };
        let straight = train::train(&config, seed, &options, &mut |_| {}).unwrap();
        assert_eq!(resumed.counters, straight.counters);
        assert_eq!(means(&resumed), means(&straight));
        assert!(weights_of(&folder.join("last")) == weights_of(&straight_dir.join("last")));
    }
}

#[test]
fn train_dqn_seeds_gives_the_same_rows_in_any_population_size_and_refuses_bad_sizes() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("tiny.toml");
    std::fs::write(
        &config,
        "total_timesteps = 900\nlearning_starts = 200\ntrain_frequency = 50\ngradient_steps = 4\n\
         buffer_size = 2000\neval_interval = 300\neval_episodes = 5\neval_threshold = 30.0\n",
    )
    .unwrap();
    let rows = |extra: &[&str], name: &str| -> Vec<serde_json::Value> {
        let mut args = vec![
            "train-dqn",
            "--config",
            config.to_str().unwrap(),
            "--seeds",
            "0..5",
        ];
        args.extend_from_slice(extra);
        let out = dir.path().join(name);
        args.extend_from_slice(&["--out", out.to_str().unwrap(), "--json"]);
        let o = assert_cmd::Command::cargo_bin("cartpole")
            .unwrap()
            .args(&args)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        v["rows"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                let mut r = r.clone();
                let m = r.as_object_mut().unwrap();
                m.retain(|k, _| !k.contains("wall"));
                r
            })
            .collect()
    };
    let default = rows(&[], "default");
    assert_eq!(default.len(), 5);
    assert_eq!(default, rows(&["--population", "1"], "one"));
    assert_eq!(
        default,
        rows(&["--population", "2", "--threads", "1"], "two")
    );
    for (args, message) in [
        (
            vec!["--seeds", "0..2", "--population", "0"],
            "--population must be at least 1",
        ),
        (vec!["--seed", "1", "--population", "2"], "--population"),
    ] {
        let mut all = vec!["train-dqn", "--out", dir.path().to_str().unwrap()];
        all.extend(args);
        let o = assert_cmd::Command::cargo_bin("cartpole")
            .unwrap()
            .args(&all)
            .output()
            .unwrap();
        assert!(!o.status.success());
        assert!(String::from_utf8_lossy(&o.stderr).contains(message));
    }
}

#[test]
fn ctrl_c_stops_every_seed_of_a_seeds_run_where_it_resumes() {
    let dir = tempfile::tempdir().unwrap();
    // A budget no test waits for and a threshold no seed reaches: only the signal ends it.
    std::fs::write(
        dir.path().join("long.toml"),
        "total_timesteps = 5000000\neval_threshold = 1e9\n",
    )
    .unwrap();
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_cartpole"))
        .args(["train-dqn", "--config", "long.toml", "--seeds", "0..2"])
        .args(["--out", "r"])
        .current_dir(dir.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    let metrics = |seed: u64| dir.path().join(format!("r/seed-{seed}/metrics.jsonl"));
    while !(0..2).all(|s| std::fs::metadata(metrics(s)).is_ok_and(|m| m.len() > 0)) {
        assert!(started.elapsed().as_secs() < 60, "the seeds never started");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let kill = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("interrupted: 2 seeds stopped early; each resumes with --resume r/seed-N"),
        "{stdout}"
    );
    for seed in 0..2 {
        let folder = dir.path().join(format!("r/seed-{seed}"));
        let saved = json(&folder.join("last/checkpoint.json"))["counters"]["env_steps"]
            .as_u64()
            .unwrap();
        assert!(
            saved > 0 && saved < 5_000_000,
            "seed {seed} saved at {saved}"
        );
        let more = (saved + 300).to_string();
        let resumed: serde_json::Value = serde_json::from_slice(
            &assert_cmd::Command::cargo_bin("cartpole")
                .unwrap()
                .args(["train-dqn", "--resume", folder.to_str().unwrap()])
                .args(["--total-timesteps", &more, "--json"])
                .output()
                .unwrap()
                .stdout,
        )
        .unwrap();
        assert_eq!(resumed["counters"]["env_steps"], saved + 300);
    }
}

#[test]
fn once_solved_a_run_that_trains_on_explores_at_its_rate_after_solving() {
    let config = DqnConfig {
        exploration_after_solved: Some(0.0),
        ..training_on()
    };
    let dir = tempfile::tempdir().unwrap();
    // The epsilon of every episode of a run (as it ends) and the step it was solved at.
    let run = |config: &DqnConfig, name: &str| {
        let out = dir.path().join(name);
        let options = TrainOptions {
            out: Some(out.clone()),
            ..Default::default()
        };
        let r = train::train(config, 0, &options, &mut |_| {}).unwrap();
        let epsilons: Vec<(u64, f64)> = std::fs::read_to_string(out.join("metrics.jsonl"))
            .unwrap()
            .lines()
            .map(|l| {
                let v: serde_json::Value = serde_json::from_str(l).unwrap();
                (
                    v["env_steps"].as_u64().unwrap(),
                    v["epsilon"].as_f64().unwrap(),
                )
            })
            .collect();
        (r, epsilons)
    };
    let (greedy, after) = run(&config, "greedy");
    let solved = greedy.solved_at.as_ref().expect("seed 0 solves").env_steps;
    assert!(solved < config.total_timesteps);
    let schedule = DqnConfig {
        exploration_after_solved: None,
        ..config.clone()
    };
    let (exploring, on_schedule) = run(&schedule, "schedule");
    // Both runs are the same up to the solving evaluation; from then on one acts greedily.
    let at = |r: &TrainReport| r.solved_at.as_ref().map(|e| (e.env_steps, e.mean));
    assert_eq!(at(&exploring), at(&greedy));
    let (before, later): (Vec<_>, Vec<_>) = after.iter().copied().partition(|e| e.0 <= solved);
    assert!(!later.is_empty());
    assert!(later.iter().all(|e: &(u64, f64)| e.1 == 0.0), "{later:?}");
    assert!(before.iter().all(|e| e.1 > 0.0));
    assert_eq!(&on_schedule[..before.len()], &before[..]);
    assert!(
        on_schedule
            .iter()
            .filter(|e| e.0 > solved)
            .all(|e| e.1 == 0.2)
    );
    assert_ne!(
        means(&exploring),
        means(&greedy),
        "acting greedily after solving changes what the run learns"
    );
}
