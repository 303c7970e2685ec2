//! `cartpole serve` as a page uses it: a real server on a free loopback port, its HTTP API read
//! with plain HTTP/1.1, its WebSocket with a real WebSocket client; episodes that match the
//! project's own evaluation, pushes that change them, training from the page to a model that
//! plays, and refusals by name.

use std::io::Read as _;
use std::net::SocketAddr;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod common;

use futures_util::{SinkExt as _, StreamExt as _};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;

/// A server running in its own empty folder, killed when dropped.
struct Server {
    child: Child,
    addr: SocketAddr,
    _dir: tempfile::TempDir,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn server(args: &[&str]) -> Server {
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_cartpole"))
        .args(["serve", "--bind", "127.0.0.1:0"])
        .args(args)
        .current_dir(dir.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = child.stdout.take().unwrap();
    let mut line = Vec::new();
    let mut byte = [0u8];
    while out.read(&mut byte).unwrap() == 1 && byte[0] != b'\n' {
        line.push(byte[0]);
    }
    let line = String::from_utf8(line).unwrap();
    let addr = line
        .strip_prefix("serving on http://")
        .and_then(|rest| rest.split('/').next())
        .unwrap_or_else(|| panic!("no address in {line:?}"))
        .parse()
        .unwrap();
    Server {
        child,
        addr,
        _dir: dir,
    }
}

/// One HTTP/1.1 request: the status and the body.
fn http(addr: SocketAddr, method: &str, path: &str, body: Option<&Value>) -> (u16, String) {
    common::http(addr, method, path, body.unwrap_or(&Value::Null))
}

fn get_json(addr: SocketAddr, path: &str) -> Value {
    let (status, body) = http(addr, "GET", path, None);
    assert_eq!(status, 200, "{path}: {body}");
    serde_json::from_str(&body).unwrap()
}

type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn socket(addr: SocketAddr) -> Socket {
    tokio_tungstenite::connect_async(format!("ws://{addr}/ws"))
        .await
        .unwrap()
        .0
}

async fn send(ws: &mut Socket, command: Value) {
    ws.send(Message::Text(command.to_string().into()))
        .await
        .unwrap();
}

async fn next(ws: &mut Socket) -> Value {
    loop {
        let message = tokio::time::timeout(Duration::from_secs(30), ws.next())
            .await
            .expect("a message within 30 s")
            .unwrap()
            .unwrap();
        if let Message::Text(t) = message {
            return serde_json::from_str(&t).unwrap();
        }
    }
}

/// The frames of one episode from its start, the commands sent after `at` frames.
async fn episode(addr: SocketAddr, play: Value, at: u64, then: &[Value]) -> Vec<Value> {
    let mut ws = socket(addr).await;
    send(&mut ws, json!({"cmd": "speed", "value": 5.0})).await;
    send(&mut ws, play).await;
    let mut frames = Vec::new();
    loop {
        let m = next(&mut ws).await;
        match m["kind"].as_str().unwrap() {
            "episode" if !frames.is_empty() => return frames,
            "frame" => {
                let done = m["status"] != "running";
                frames.push(m);
                if frames.len() as u64 == at {
                    for c in then {
                        send(&mut ws, c.clone()).await;
                    }
                }
                if done {
                    return frames;
                }
            }
            "error" => panic!("{m}"),
            _ => {}
        }
    }
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
}

#[test]
fn an_empty_folder_serves_the_page_every_task_and_the_shipped_models() {
    let s = server(&[]);
    let (status, page) = http(s.addr, "GET", "/", None);
    assert_eq!(status, 200);
    assert!(page.contains("<canvas id=\"view\"") && page.contains("new WebSocket"));
    assert!(
        !page.contains("http://") && !page.contains("https://"),
        "nothing is loaded from the internet"
    );
    let tasks = get_json(s.addr, "/api/tasks");
    let names: Vec<&str> = tasks
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["cartpole", "acrobot", "mountain-car", "cartpole-swingup"]
    );
    assert_eq!(tasks[0]["steps_per_second"], 50.0);
    let models = get_json(s.addr, "/api/models");
    for task in &names {
        assert!(
            models
                .as_array()
                .unwrap()
                .iter()
                .any(|m| m["task"] == *task && m["source"] == "shipped"),
            "a shipped model of {task}: {models}"
        );
    }
    // Anything else is refused: no paths, no files of the machine.
    for path in [
        "/api/runs/..%2F..%2Fetc%2Fpasswd",
        "/etc/passwd",
        "/api/models/x",
        "/models/q-table.json",
    ] {
        let (status, body) = http(s.addr, "GET", path, None);
        assert_eq!(status, 404, "{path}: {body}");
    }
}

#[test]
fn a_played_episode_is_the_evaluations_and_a_push_changes_it() {
    let s = server(&[]);
    let rt = runtime();
    let play = json!({"cmd": "play", "task": "cartpole", "model": "dqn-cartpole-v1", "seed": 3});
    let frames = rt.block_on(episode(s.addr, play.clone(), 0, &[]));
    // The same episode as `evaluate` plays from reset(seed=3).
    let out = Command::new(env!("CARGO_BIN_EXE_cartpole"))
        .args([
            "evaluate",
            "--model",
            "models/dqn-cartpole-v1",
            "--episodes",
            "1",
            "--seed",
            "3",
            "--json",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let eval: Value = serde_json::from_slice(&out.stdout).unwrap();
    let last = frames.last().unwrap();
    assert_eq!(last["return"], eval["mean"], "{eval}");
    assert_eq!(frames.len() as f64, eval["mean"].as_f64().unwrap());
    let steps: Vec<u64> = frames.iter().map(|f| f["step"].as_u64().unwrap()).collect();
    assert_eq!(steps, (1..=frames.len() as u64).collect::<Vec<_>>());
    // A push after 20 frames: the same 20 frames, then another trajectory.
    let pushed = rt.block_on(episode(
        s.addr,
        play,
        20,
        &[json!({"cmd": "push", "force": 40.0})],
    ));
    assert_eq!(pushed[..20], frames[..20]);
    let first = pushed
        .iter()
        .position(|f| f["push"] != 0.0)
        .expect("a pushed step");
    assert!(first >= 20);
    assert_eq!(pushed[first]["push"], 40.0);
    assert_ne!(pushed[first]["state"], frames[first]["state"]);
    // Acrobot's push is a torque on its joint, in N m.
    let play = json!({"cmd": "play", "task": "acrobot", "model": "dqn-acrobot-v1", "seed": 3});
    let frames = rt.block_on(episode(s.addr, play.clone(), 0, &[]));
    let push = [json!({"cmd": "push", "force": -2.0})];
    let pushed = rt.block_on(episode(s.addr, play, 10, &push));
    assert_eq!(pushed[..10], frames[..10]);
    let first = pushed.iter().position(|f| f["push"] != 0.0).unwrap();
    assert_eq!(pushed[first]["push"], -2.0);
    assert_ne!(pushed[first]["state"], frames[first]["state"]);
}

#[test]
fn frames_come_at_the_tasks_rate_and_bad_commands_are_named() {
    let s = server(&[]);
    let rt = runtime();
    rt.block_on(async {
        let mut ws = socket(s.addr).await;
        send(
            &mut ws,
            json!({"cmd": "play", "task": "cartpole", "model": null, "seed": 0}),
        )
        .await;
        assert_eq!(next(&mut ws).await["kind"], "episode");
        let start = Instant::now();
        for _ in 0..10 {
            assert_eq!(next(&mut ws).await["kind"], "frame");
        }
        // 10 frames at 50 a second: about 0.2 s (the first comes at once).
        let took = start.elapsed().as_secs_f64();
        assert!((0.12..1.0).contains(&took), "{took} s for 10 frames");
        for (command, message) in [
            (
                json!({"cmd": "play", "task": "cartpol"}),
                "unknown task 'cartpol'",
            ),
            (
                json!({"cmd": "play", "task": "acrobot", "model": "dqn-cartpole-v1"}),
                "trained on cartpole and cannot act in acrobot",
            ),
            (
                json!({"cmd": "play", "task": "cartpole", "model": "../../etc/passwd"}),
                "no model '../../etc/passwd'",
            ),
            (
                json!({"cmd": "set", "param": "lenght", "value": 1.0}),
                "lenght",
            ),
            (json!({"cmd": "speed", "value": 1000.0}), "outside"),
            (
                json!({"cmd": "push", "force": 101.0}),
                "a push on the cart is at most 100 N either way",
            ),
            (json!({"cmd": "jump"}), "not a command"),
        ] {
            send(&mut ws, command).await;
            loop {
                let m = next(&mut ws).await;
                if m["kind"] == "error" {
                    assert!(m["message"].as_str().unwrap().contains(message), "{m}");
                    break;
                }
            }
        }
        // Physics change mid-episode: the episode goes on with the new parameters.
        send(
            &mut ws,
            json!({"cmd": "set", "param": "length", "value": 1.0}),
        )
        .await;
        loop {
            let m = next(&mut ws).await;
            if m["kind"] == "episode" {
                assert_eq!(m["parameters"]["length"], 1.0);
                break;
            }
        }
    });
}

#[test]
fn a_run_trained_from_the_page_solves_and_its_model_plays() {
    let s = server(&[]);
    let (status, body) = http(
        s.addr,
        "POST",
        "/api/runs",
        Some(&json!({"task": "cartpole", "learner": "dqn", "seed": 0})),
    );
    assert_eq!(status, 201, "{body}");
    let id = serde_json::from_str::<Value>(&body).unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    assert_eq!(id, "cartpole-dqn-1");
    let deadline = Instant::now() + Duration::from_secs(300);
    let run = loop {
        let r = get_json(s.addr, &format!("/api/runs/{id}"));
        if r["run"]["status"] != "training" {
            break r;
        }
        assert!(Instant::now() < deadline, "the run did not finish: {r}");
        std::thread::sleep(Duration::from_millis(200));
    };
    assert_eq!(run["run"]["status"], "finished", "{run}");
    assert_eq!(run["run"]["solved"], true, "{run}");
    assert!(!run["curve"]["episodes"].as_array().unwrap().is_empty());
    let evals = run["curve"]["evaluations"].as_array().unwrap();
    assert!(evals.last().unwrap()[1].as_f64().unwrap() >= 475.0);
    let model = run["run"]["model"].as_str().unwrap().to_string();
    assert!(
        get_json(s.addr, "/api/models")
            .as_array()
            .unwrap()
            .iter()
            .any(|m| m["id"] == model)
    );
    // The same run as `train-dqn --seed 0` makes, in an ordinary run folder.
    let folder = s._dir.path().join("serve-runs").join(&id);
    assert!(
        folder.join("best/checkpoint.json").is_file() && folder.join("metrics.jsonl").is_file()
    );
    // Locked while it trained, as the command line locks a run folder, and released after.
    assert!(!folder.join(".cartpole-rl.lock").exists());
    let frames = runtime().block_on(episode(
        s.addr,
        json!({"cmd": "play", "task": "cartpole", "model": model, "seed": 0}),
        0,
        &[],
    ));
    assert!(
        frames.len() >= 100,
        "its model balances: {} steps",
        frames.len()
    );
    // Bad requests are named; nothing is written for them.
    for (request, status, message) in [
        (
            json!({"task": "cartpol", "learner": "dqn"}),
            400,
            "unknown task 'cartpol'",
        ),
        (
            json!({"task": "cartpole", "learner": "dqn", "config": "../x"}),
            400,
            "no built-in config '../x'",
        ),
        (
            json!({"task": "cartpole", "learner": "dqn", "set": {"gamma": 2.0}}),
            400,
            "gamma",
        ),
        (
            json!({"task": "cartpole", "learner": "sarsa"}),
            400,
            "sarsa",
        ),
    ] {
        let (got, body) = http(s.addr, "POST", "/api/runs", Some(&request));
        assert_eq!(got, status, "{request}: {body}");
        assert!(body.contains(message), "{request}: {body}");
    }
    let runs = std::fs::read_dir(s._dir.path().join("serve-runs"))
        .unwrap()
        .count();
    assert_eq!(runs, 1);
}

#[test]
fn runs_other_processes_write_are_shown_and_a_non_loopback_bind_is_warned_about() {
    let s = server(&[]);
    let folder = s._dir.path().join("serve-runs/elsewhere");
    let ok = Command::new(env!("CARGO_BIN_EXE_cartpole"))
        .args(["train-dqn", "--total-timesteps", "1000", "--out"])
        .arg(&folder)
        .output()
        .unwrap();
    assert!(ok.status.success());
    let runs = get_json(s.addr, "/api/runs");
    let run = runs
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["id"] == "elsewhere")
        .expect("listed");
    assert_eq!(run["here"], false);
    assert_eq!(run["task"], "cartpole");
    let curve = get_json(s.addr, "/api/runs/elsewhere");
    let lines = std::fs::read_to_string(folder.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(curve["curve"]["episodes"].as_array().unwrap().len(), lines);
    drop(s);

    let mut child = Command::new(env!("CARGO_BIN_EXE_cartpole"))
        .args(["serve", "--bind", "0.0.0.0:0"])
        .current_dir(tempfile::tempdir().unwrap().path())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut text = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(child.stderr.take().unwrap()),
        &mut text,
    )
    .unwrap();
    let _ = child.kill();
    let _ = child.wait();
    assert!(text.contains("is not a loopback address"), "{text}");
}

#[test]
fn ctrl_c_stops_the_server_and_its_runs_leave_a_resumable_checkpoint() {
    let mut s = server(&[]);
    let (status, body) = http(
        s.addr,
        "POST",
        "/api/runs",
        Some(&json!({"task": "mountain-car", "learner": "dqn"})),
    );
    assert_eq!(status, 201, "{body}");
    // Training: one more run is refused while it is.
    let (status, body) = http(
        s.addr,
        "POST",
        "/api/runs",
        Some(&json!({"task": "cartpole", "learner": "dqn"})),
    );
    assert_eq!(status, 409, "{body}");
    assert!(body.contains("--max-runs"), "{body}");
    let folder = s._dir.path().join("serve-runs/mountain-car-dqn-1");
    let deadline = Instant::now() + Duration::from_secs(60);
    while std::fs::read_to_string(folder.join("metrics.jsonl")).map_or(0, |t| t.lines().count()) < 3
    {
        assert!(Instant::now() < deadline, "no episodes");
        std::thread::sleep(Duration::from_millis(100));
    }
    let pid = s.child.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-INT", &pid])
            .status()
            .unwrap()
            .success()
    );
    let started = Instant::now();
    loop {
        if let Some(code) = s.child.try_wait().unwrap() {
            assert!(code.success(), "{code:?}");
            break;
        }
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "the server did not stop"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(folder.join("last/checkpoint.json").is_file());
    let saved: Value = serde_json::from_str(
        &std::fs::read_to_string(folder.join("last/checkpoint.json")).unwrap(),
    )
    .unwrap();
    let done = saved["counters"]["env_steps"].as_u64().unwrap();
    assert!(done > 0);
    let resumed = Command::new(env!("CARGO_BIN_EXE_cartpole"))
        .args(["train-dqn", "--resume"])
        .arg(&folder)
        .args(["--total-timesteps", &(done + 300).to_string(), "--json"])
        .output()
        .unwrap();
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    let report: Value = serde_json::from_slice(&resumed.stdout).unwrap();
    assert_eq!(report["counters"]["env_steps"], done + 300);
}

/// The process's resident memory in kB (Linux's VmRSS).
fn resident_kb(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap()
}

/// 50 pages at once for 30 seconds, each playing CartPole with the shipped DQN at 50 frames a
/// second: every page gets every frame with no gap longer than a step plus 100 ms, and the
/// server's memory stays flat. Run alone (`.ci/run` does), since other tests' load would be
/// measured too: `cargo test --release --test serve -- --ignored`.
#[test]
#[ignore]
fn fifty_pages_get_their_frames_on_time_with_flat_memory() {
    const PAGES: usize = 50;
    const SECONDS: u64 = 30;
    let s = server(&[]);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let addr = s.addr;
    let pid = s.child.id();
    let memory = std::sync::Mutex::new(Vec::new());
    let results: Vec<(usize, f64)> = rt.block_on(async {
        let mut pages = Vec::new();
        for page in 0..PAGES {
            pages.push(tokio::spawn(async move {
                let mut ws = socket(addr).await;
                send(&mut ws, json!({"cmd": "play", "task": "cartpole", "model": "dqn-cartpole-v1", "seed": page})).await;
                let end = Instant::now() + Duration::from_secs(SECONDS);
                let (mut frames, mut worst, mut last) = (0usize, 0f64, None::<Instant>);
                let mut expected_step = 0;
                while Instant::now() < end {
                    let m = next(&mut ws).await;
                    let now = Instant::now();
                    if m["kind"] == "episode" {
                        // The pause between episodes is a second by design.
                        last = None;
                        expected_step = 0;
                        continue;
                    }
                    let step = m["step"].as_u64().unwrap();
                    assert_eq!(step, expected_step + 1, "page {page} missed a frame");
                    expected_step = step;
                    if let Some(t) = last {
                        worst = worst.max(now.duration_since(t).as_secs_f64());
                    }
                    last = Some(now);
                    frames += 1;
                }
                (frames, worst)
            }));
        }
        let watch = async {
            for _ in 0..SECONDS {
                tokio::time::sleep(Duration::from_secs(1)).await;
                memory.lock().unwrap().push(resident_kb(pid));
            }
        };
        let (results, ()) = tokio::join!(futures_util::future::join_all(pages), watch);
        results.into_iter().map(|r| r.unwrap()).collect()
    });
    for (page, &(frames, worst)) in results.iter().enumerate() {
        // 50 a second, less the pauses between episodes (the shipped model plays 500 steps).
        assert!(
            frames as f64 >= 0.9 * 50.0 * SECONDS as f64 * 500.0 / 550.0,
            "page {page}: {frames} frames"
        );
        assert!(
            worst <= 0.02 + 0.1,
            "page {page}: a gap of {worst:.3} s between frames"
        );
    }
    let memory = memory.into_inner().unwrap();
    let (early, late) = (memory[4], *memory.last().unwrap());
    eprintln!(
        "{PAGES} pages for {SECONDS} s: fewest frames {}, longest gap {:.3} s, resident memory {early} kB at 5 s, {late} kB at the end",
        results.iter().map(|r| r.0).min().unwrap(),
        results.iter().map(|r| r.1).fold(0.0, f64::max)
    );
    assert!(
        late <= early + 20_000,
        "resident memory grew from {early} kB to {late} kB: {memory:?}"
    );
}

#[test]
fn a_reset_to_a_seed_plays_that_seeds_episode_again() {
    let s = server(&[]);
    runtime().block_on(async {
        let mut ws = socket(s.addr).await;
        send(&mut ws, json!({"cmd": "speed", "value": 5.0})).await;
        send(
            &mut ws,
            json!({"cmd": "play", "task": "cartpole", "model": "dqn-cartpole-v1", "seed": 5}),
        )
        .await;
        let mut runs: Vec<Vec<Value>> = Vec::new();
        for _ in 0..2 {
            let mut states = None::<Vec<Value>>;
            while states.as_ref().is_none_or(|s| s.len() < 10) {
                let m = next(&mut ws).await;
                match (m["kind"].as_str().unwrap(), &mut states) {
                    ("episode", _) => states = Some(Vec::new()),
                    ("frame", Some(list)) => list.push(m["state"].clone()),
                    _ => {}
                }
            }
            runs.push(states.unwrap());
            send(&mut ws, json!({"cmd": "reset", "seed": 5})).await;
        }
        assert_eq!(runs[0], runs[1]);
    });
}
