//! What the CLI and training tests share: the binary run from the repository root, its JSON
//! output, a refusal with its reason, a tiny DQN config and a checkpoint's files.
#![allow(dead_code)] // each test crate uses its own part of this

use assert_cmd::Command;
use predicates::prelude::*;

/// The `cartpole` binary, run from the repository root.
pub fn cartpole() -> Command {
    let mut cmd = Command::cargo_bin("cartpole").unwrap();
    cmd.current_dir(env!("CARGO_MANIFEST_DIR"));
    cmd
}

/// The JSON a successful command prints with `--json`.
pub fn json_of(args: &[&str]) -> serde_json::Value {
    let out = cartpole().args(args).arg("--json").output().unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The command fails, says `message`, and does not panic.
pub fn refused(args: &[&str], message: &str) {
    cartpole()
        .args(args)
        .assert()
        .failure()
        .stderr(predicate::str::contains(message))
        .stderr(predicate::str::contains("panicked").not());
}

/// A sweep report (`--json` of `sweep` or `sweep-report`) without what depends on the clock
/// and on how the runs were spread: threads, wall times, shards.
pub fn without_timing(mut report: serde_json::Value) -> serde_json::Value {
    let top = report.as_object_mut().unwrap();
    for key in ["threads", "wall_seconds", "shards"] {
        top.remove(key);
    }
    for list in ["variants", "runs"] {
        for row in top[list].as_array_mut().unwrap() {
            row.as_object_mut().unwrap().remove("wall_seconds");
        }
    }
    report
}

/// A sweep's markdown with the wall-time column and the line of threads and seconds left out.
pub fn table_without_timing(markdown: &str) -> String {
    // The wall-time column, by its header.
    let wall = markdown
        .lines()
        .find(|l| l.starts_with("| configuration"))
        .and_then(|h| h.split('|').position(|c| c.contains("median wall")));
    markdown
        .lines()
        .filter(|l| !l.contains(" s in all") && !l.contains(" s from the first shard"))
        .map(|l| {
            let mut cells: Vec<&str> = l.split('|').collect();
            if let Some(w) = wall
                && cells.len() > w + 1
            {
                cells.remove(w);
            }
            cells.join("|")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// A DQN that trains in about a second: 1,200 steps of CartPole, learning every 100 from step
/// 200, two evaluations of 5 episodes, a checkpoint every 600 steps; the default otherwise.
pub fn tiny_dqn() -> cartpole_rl::learners::dqn::config::DqnConfig {
    use cartpole_rl::learners::dqn::config::DqnConfig;
    DqnConfig {
        total_timesteps: 1200,
        learning_starts: 200,
        train_frequency: 100,
        gradient_steps: 8,
        buffer_size: 2000,
        eval_interval: 600,
        eval_episodes: 5,
        checkpoint_interval: 600,
        exploration: cartpole_rl::learners::schedule::Schedule::Linear {
            start: 1.0,
            end: 0.05,
            duration: 600,
        },
        network: cartpole_rl::learners::population::network::QNetworkConfig {
            hidden: vec![24, 24],
            ..Default::default()
        },
        // Solved at the first evaluation reaching the threshold, as the tests' fates need.
        stable: None,
        ..DqnConfig::default()
    }
}

/// A JSON file's value.
pub fn json_file(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The lines of `dir/metrics.jsonl` without their wall-clock seconds.
pub fn metrics_of(dir: &std::path::Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("wall_seconds");
            v
        })
        .collect()
}

/// The weights file of the checkpoint in `dir`, as its `checkpoint.json` names it.
pub fn weights_of(dir: &std::path::Path) -> Vec<u8> {
    let meta = json_file(&dir.join("checkpoint.json"));
    std::fs::read(dir.join(meta["weights"]["file"].as_str().unwrap())).unwrap()
}

/// One HTTP/1.1 request with a JSON body (none when `body` is null): the status and the body.
/// Reads to the end of the body its Content-Length gives, as some servers keep the connection
/// open.
pub fn http(
    addr: std::net::SocketAddr,
    method: &str,
    path: &str,
    body: &serde_json::Value,
) -> (u16, String) {
    use std::io::{BufRead as _, Read as _, Write as _};
    let mut stream = std::net::TcpStream::connect(addr).unwrap();
    let body = if body.is_null() {
        String::new()
    } else {
        body.to_string()
    };
    write!(
        stream,
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    )
    .unwrap();
    let mut reader = std::io::BufReader::new(stream);
    let mut status_line = String::new();
    reader.read_line(&mut status_line).unwrap();
    let status = status_line[9..12].parse().unwrap();
    let mut length = 0usize;
    loop {
        let mut line = String::new();
        reader.read_line(&mut line).unwrap();
        let line = line.trim_end();
        if line.is_empty() {
            break;
        }
        if let Some((name, value)) = line.split_once(':')
            && name.eq_ignore_ascii_case("content-length")
        {
            length = value.trim().parse().unwrap();
        }
    }
    let mut body = vec![0u8; length];
    reader.read_exact(&mut body).unwrap();
    (status, String::from_utf8(body).unwrap())
}

/// The pendulum model at `model` acts with its continuous torque: it says so, and one episode
/// from `reset(seed)` stepped with its torques (each within the bounds) is what `evaluate`
/// plays. Returns how many of its torques lie strictly inside the bounds and are not 0.
pub fn plays_the_pendulum_with_its_torques(model: &std::path::Path, seed: u64) -> usize {
    use cartpole_rl::tasks::{Env, Task};
    let mut policy = cartpole_rl::learners::load_model(model).unwrap().policy;
    assert_eq!(policy.continuous(), Some((-2.0, 2.0)));
    let mut env = Env::new(&Task::named("pendulum").unwrap(), seed);
    let (mut total, mut inside) = (0.0, 0);
    loop {
        let mut torque = [0f32];
        policy.act_batch_continuous(&env.observation(), (-2.0, 2.0), &mut torque);
        assert!(torque[0].abs() <= 2.0, "{}", torque[0]);
        inside += usize::from(torque[0].abs() != 2.0 && torque[0] != 0.0);
        let step = env.step_continuous(torque[0], 0.0).unwrap();
        total += step.reward;
        if step.done() {
            break;
        }
    }
    let seed = seed.to_string();
    let one = json_of(&[
        "evaluate",
        "--model",
        model.to_str().unwrap(),
        "--episodes",
        "1",
        "--seed",
        &seed,
    ]);
    assert_eq!(one["mean"].as_f64().unwrap(), total);
    inside
}
