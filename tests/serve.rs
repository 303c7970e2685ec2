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
        cartpole_rl::tasks::Task::all_defaults().map(|t| t.name())
    );
    assert_eq!(tasks[0]["steps_per_second"], 50.0);
    let models = get_json(s.addr, "/api/models");
    // Every task has a shipped model.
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

/// `cartpole evaluate --json` of one episode of `model` from `seed`.
fn evaluate_one(model: &str, seed: u64) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_cartpole"))
        .args(["evaluate", "--model", model, "--episodes", "1", "--json"])
        .args(["--seed", &seed.to_string()])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn a_played_episode_is_the_evaluations_and_a_push_changes_it() {
    let s = server(&[]);
    let rt = runtime();
    let play = json!({"cmd": "play", "task": "cartpole", "model": "dqn-cartpole-v1", "seed": 3});
    let frames = rt.block_on(episode(s.addr, play.clone(), 0, &[]));
    // The same episode as `evaluate` plays from reset(seed=3).
    let eval = evaluate_one("models/dqn-cartpole-v1", 3);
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
    // A controller of continuous torque plays with its own torques: the episode `evaluate`
    // plays, not its discrete twin's.
    let play = json!({"cmd": "play", "task": "pendulum", "model": "energy-pendulum", "seed": 3});
    let frames = rt.block_on(episode(s.addr, play, 0, &[]));
    let eval = evaluate_one("models/energy-pendulum.json", 3);
    assert_eq!(frames.len(), 200);
    assert_eq!(frames.last().unwrap()["return"], eval["mean"], "{eval}");
}

#[test]
fn a_person_holds_a_continuous_action_and_the_task_steps_with_it() {
    use cartpole_rl::tasks::{Env, Task};
    let s = server(&[]);
    let rt = runtime();
    let play = json!({"cmd": "play", "task": "pendulum", "model": null, "seed": 3});
    let frames = rt.block_on(episode(
        s.addr,
        play,
        5,
        &[json!({"cmd": "hold", "value": 0.75})],
    ));
    assert_eq!(frames.len(), 200);
    let held = frames
        .iter()
        .position(|f| f["value"] == 0.75)
        .expect("held");
    assert!(frames[held..].iter().all(|f| f["value"] == 0.75));
    // Every frame is the task stepped with the frame's action: the held value, or the discrete
    // action before it.
    let mut env = Env::new(&Task::named("pendulum").unwrap(), 3);
    for f in &frames {
        match f["value"].as_f64() {
            Some(v) => env.step_continuous(v as f32, 0.0).unwrap(),
            None => env.step(f["action"].as_u64().unwrap() as usize).unwrap(),
        };
        let state: Vec<f64> = serde_json::from_value(f["state"].clone()).unwrap();
        assert_eq!(state, env.state(), "step {}", f["step"]);
    }
    rt.block_on(async {
        let mut ws = socket(s.addr).await;
        for (play, hold, message) in [
            (
                "pendulum",
                3.0,
                "a held action on pendulum is -2 to 2, not 3",
            ),
            ("cartpole", 0.5, "cartpole has no continuous action to hold"),
        ] {
            send(
                &mut ws,
                json!({"cmd": "play", "task": play, "model": null, "seed": 0}),
            )
            .await;
            send(&mut ws, json!({"cmd": "hold", "value": hold})).await;
            loop {
                let m = next(&mut ws).await;
                if m["kind"] == "error" {
                    assert!(m["message"].as_str().unwrap().contains(message), "{m}");
                    break;
                }
            }
        }
    });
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
fn a_policy_gradient_run_trained_from_the_page_solves_and_is_listed_as_its_method() {
    let s = server(&[]);
    let (status, body) = http(
        s.addr,
        "POST",
        "/api/runs",
        Some(&json!({"task": "cartpole", "learner": "ppo", "seed": 0})),
    );
    assert_eq!(status, 201, "{body}");
    let id = serde_json::from_str::<Value>(&body).unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    assert_eq!(id, "cartpole-ppo-1");
    let run = until_not_training(s.addr, &id, Duration::from_secs(300));
    assert_eq!(run["run"]["status"], "finished", "{run}");
    assert_eq!(run["run"]["solved"], true, "{run}");
    assert_eq!(run["run"]["learner"], "ppo", "{run}");
    // One point per update after the first episode ends, with the policy's entropy in 0..1.
    let folder = s._dir.path().join("serve-runs").join(&id);
    let updates = std::fs::read_to_string(folder.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .count();
    let points = run["curve"]["episodes"].as_array().unwrap();
    assert!(!points.is_empty() && points.len() <= updates, "{run}");
    assert!(
        points
            .iter()
            .all(|p| (0.0..=1.0).contains(&p[2].as_f64().unwrap()))
    );
    let evals = run["curve"]["evaluations"].as_array().unwrap();
    assert!(evals.last().unwrap()[1].as_f64().unwrap() >= 475.0, "{run}");
    // The same run as `train-pg --seed 0` makes.
    let out = s._dir.path().join("cli-ppo");
    let ok = Command::new(env!("CARGO_BIN_EXE_cartpole"))
        .args(["train-pg", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(ok.status.success());
    assert_eq!(
        common::weights_of(&folder.join("best")),
        common::weights_of(&out.join("best"))
    );
    let model = run["run"]["model"].as_str().unwrap().to_string();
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
    // A config of another method is refused by name.
    let (got, body) = http(
        s.addr,
        "POST",
        "/api/runs",
        Some(&json!({"task": "cartpole", "learner": "a2c", "config": "ppo"})),
    );
    assert_eq!(got, 400, "{body}");
    assert!(body.contains("config 'ppo' trains ppo, not a2c"), "{body}");
}

#[test]
fn an_off_policy_run_trained_from_the_page_is_train_pgs_and_plays_its_continuous_actions() {
    let s = server(&[]);
    let start = json!({"task": "pendulum", "learner": "sac", "seed": 0, "set": {"budget": 600}});
    let (status, body) = http(s.addr, "POST", "/api/runs", Some(&start));
    assert_eq!(status, 201, "{body}");
    let run = until_not_training(s.addr, "pendulum-sac-1", Duration::from_secs(300));
    assert_eq!(run["run"]["status"], "finished", "{run}");
    assert_eq!(run["run"]["learner"], "sac", "{run}");
    // A point per episode; past its first 100 random steps the temperature falls from its first.
    let points = run["curve"]["episodes"].as_array().unwrap();
    assert_eq!(points.len(), 3, "{run}");
    assert!(
        points
            .iter()
            .all(|p| (0.0..1.0).contains(&p[2].as_f64().unwrap())),
        "{run}"
    );
    let evals = run["curve"]["evaluations"].as_array().unwrap();
    assert_eq!(evals.last().unwrap()[0], 600, "{run}");
    // The same run as `train-pg --method sac` makes.
    let out = s._dir.path().join("cli-sac");
    let ok = Command::new(env!("CARGO_BIN_EXE_cartpole"))
        .args(["train-pg", "--method", "sac", "--env", "pendulum"])
        .args(["--total-timesteps", "600", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(ok.status.success(), "{ok:?}");
    let folder = s._dir.path().join("serve-runs/pendulum-sac-1");
    assert_eq!(
        common::weights_of(&folder.join("best")),
        common::weights_of(&out.join("best"))
    );
    // Its model plays the episode `evaluate` plays, with its own continuous torques.
    let model = run["run"]["model"].as_str().unwrap().to_string();
    let play = json!({"cmd": "play", "task": "pendulum", "model": model, "seed": 0});
    let frames = runtime().block_on(episode(s.addr, play, 0, &[]));
    assert_eq!(frames.len(), 200);
    let eval = evaluate_one(folder.join("best").to_str().unwrap(), 0);
    assert_eq!(frames.last().unwrap()["return"], eval["mean"], "{eval}");
    // Its budget has a cap of its own, and it needs a continuous action.
    for (request, says) in [
        (
            json!({"task": "pendulum", "learner": "td3", "set": {"budget": 20_001}}),
            "set.budget 20001 is over this server's cap of 20000 environment steps for SAC and TD3 (serve --max-off-policy-budget raises it)",
        ),
        (
            json!({"task": "cartpole", "learner": "sac"}),
            "there is no shipped sac config for cartpole",
        ),
    ] {
        let (got, body) = http(s.addr, "POST", "/api/runs", Some(&request));
        assert_eq!(got, 400, "{request}: {body}");
        assert!(body.contains(says), "{request}: {body}");
    }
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

/// One raw HTTP/1.1 request, headers as given (`Host` among them, or not): the status and body.
fn raw(addr: SocketAddr, head: &str, body: &[u8]) -> (u16, String) {
    use std::io::Write as _;
    let mut stream = std::net::TcpStream::connect(addr).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(30)))
        .unwrap();
    // The server may answer before it reads a body it refuses; a write it cut short is fine.
    let _ = stream
        .write_all(head.as_bytes())
        .and_then(|()| stream.write_all(body));
    let mut text = Vec::new();
    let _ = stream.read_to_end(&mut text);
    let text = String::from_utf8_lossy(&text).into_owned();
    let status = text
        .get(9..12)
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no status in {text:?}"));
    let body = text
        .split_once("\r\n\r\n")
        .map_or("", |(_, b)| b)
        .to_string();
    (status, body)
}

/// A request with `host` and extra header lines, and a JSON body when `body` is not empty.
fn request(
    addr: SocketAddr,
    method: &str,
    path: &str,
    host: Option<&str>,
    extra: &str,
    body: &str,
) -> (u16, String) {
    let host = host.map_or_else(String::new, |h| format!("Host: {h}\r\n"));
    let head = format!(
        "{method} {path} HTTP/1.1\r\n{host}{extra}Connection: close\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
        body.len()
    );
    raw(addr, &head, body.as_bytes())
}

/// Every file under `root` but those under `skip`: its path, length and modification time.
fn tree(
    root: &std::path::Path,
    skip: &std::path::Path,
) -> Vec<(std::path::PathBuf, u64, std::time::SystemTime)> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap().flatten() {
            let path = entry.path();
            if path.starts_with(skip) {
                continue;
            }
            let meta = std::fs::symlink_metadata(&path).unwrap();
            if meta.is_dir() {
                stack.push(path.clone());
            }
            out.push((path, meta.len(), meta.modified().unwrap()));
        }
    }
    out.sort();
    out
}

fn accessed(path: &std::path::Path) -> std::time::SystemTime {
    std::fs::metadata(path).unwrap().accessed().unwrap()
}

/// Sets `path`'s access time a day before its modification time, so that the filesystem
/// (relatime, Linux's default) records the next read of it.
fn age_access_time(path: &std::path::Path) {
    let ok = Command::new("touch")
        .args(["-a", "-d", "2001-01-01 00:00:00"])
        .arg(path)
        .status()
        .unwrap();
    assert!(ok.success());
}

/// A hostile request and its answer: what it tries, the method, the path, the `Host` (none: no
/// header), more header lines, the body, the status and what the answer must name.
type Hostile<'a> = (
    &'a str,
    &'a str,
    &'a str,
    Option<&'a str>,
    String,
    String,
    u16,
    &'a str,
);

#[test]
fn hostile_requests_are_refused_and_nothing_outside_the_runs_folder_is_opened() {
    let s = server(&["--runs", "serve-runs"]);
    let root = s._dir.path().to_path_buf();
    let runs = root.join("serve-runs");
    // Canaries outside --runs: a plain file and a real model, each recording any read.
    let outside = root.join("outside");
    std::fs::create_dir_all(outside.join("model")).unwrap();
    std::fs::write(outside.join("canary.txt"), "not for the server\n").unwrap();
    let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/dqn-cartpole-v1");
    for entry in std::fs::read_dir(&shipped).unwrap().flatten() {
        std::fs::copy(entry.path(), outside.join("model").join(entry.file_name())).unwrap();
    }
    let canaries: Vec<_> = tree(&outside, &runs)
        .into_iter()
        .map(|(p, ..)| p)
        .filter(|p| p.is_file())
        .collect();
    assert!(canaries.len() >= 3);
    // This filesystem must record reads, or the canaries would say nothing.
    let probe = root.join("probe.txt");
    std::fs::write(&probe, "probe").unwrap();
    age_access_time(&probe);
    let before = accessed(&probe);
    std::fs::read(&probe).unwrap();
    assert_ne!(
        accessed(&probe),
        before,
        "this filesystem does not record reads (noatime)"
    );
    for c in &canaries {
        age_access_time(c);
    }
    let read_times: Vec<_> = canaries.iter().map(|c| accessed(c)).collect();
    let files_before = tree(&root, &runs);

    let addr = s.addr;
    let host = addr.to_string();
    let here = Some(host.as_str());
    let other_port = format!("127.0.0.1:{}", addr.port().wrapping_add(1).max(1));
    let canary = outside.join("canary.txt").display().to_string();
    let model = outside.join("model").display().to_string();
    let run = |body: Value| body.to_string();
    let dqn = |set: Value| run(json!({"task": "cartpole", "learner": "dqn", "set": set}));
    let q = |set: Value| run(json!({"task": "cartpole", "learner": "q-learning", "set": set}));
    let big = "x".repeat(20 * 1024);
    let evil_here = format!("evil.example:{}", addr.port());
    let cases: Vec<Hostile> = vec![
        ("init_weights naming a system file", "POST", "/api/runs", here, String::new(), dqn(json!({"init_weights": "/etc/passwd"})), 400, "set.init_weights"),
        ("init_weights naming a model outside --runs", "POST", "/api/runs", here, String::new(), dqn(json!({"init_weights": model})), 400, "set.init_weights"),
        ("init_weights by a relative path", "POST", "/api/runs", here, String::new(), dqn(json!({"init_weights": "outside/model"})), 400, "set.init_weights"),
        ("a key naming an output folder", "POST", "/api/runs", here, String::new(), dqn(json!({"out": "/tmp/x"})), 400, "set.out"),
        ("a config that is a path", "POST", "/api/runs", here, String::new(), run(json!({"task": "cartpole", "learner": "dqn", "config": canary})), 400, "no built-in config"),
        ("a config that climbs out", "POST", "/api/runs", here, String::new(), run(json!({"task": "cartpole", "learner": "dqn", "config": "../outside/canary"})), 400, "no built-in config"),
        ("a config by file name", "POST", "/api/runs", here, String::new(), run(json!({"task": "cartpole", "learner": "dqn", "config": "configs/dqn.toml"})), 400, "no built-in config"),
        ("a task that is a path", "POST", "/api/runs", here, String::new(), run(json!({"task": canary, "learner": "dqn"})), 400, "unknown task"),
        ("a learner that is a path", "POST", "/api/runs", here, String::new(), run(json!({"task": "cartpole", "learner": "../../x"})), 400, "learner '../../x'"),
        ("evaluation episodes by the hundred million", "POST", "/api/runs", here, String::new(), dqn(json!({"eval_episodes": 100_000_000})), 400, "set.eval_episodes"),
        ("Q-learning's episodes by the ten million", "POST", "/api/runs", here, String::new(), q(json!({"max_episodes": 10_000_000})), 400, "set.max_episodes"),
        ("a DQN budget by its config's name", "POST", "/api/runs", here, String::new(), dqn(json!({"total_timesteps": 1_000_000_000})), 400, "set.total_timesteps"),
        ("a network a million wide", "POST", "/api/runs", here, String::new(), dqn(json!({"network": {"hidden": [1_000_000]}})), 400, "set.network"),
        ("a replay buffer of a billion", "POST", "/api/runs", here, String::new(), dqn(json!({"buffer_size": 1_000_000_000})), 400, "set.buffer_size"),
        ("a DQN budget over the cap", "POST", "/api/runs", here, String::new(), dqn(json!({"budget": 1_000_000_000_000u64})), 400, "--max-budget"),
        ("a Q-learning budget over 5,000 episodes", "POST", "/api/runs", here, String::new(), q(json!({"budget": 5001})), 400, "5000 episodes"),
        ("a budget of nothing", "POST", "/api/runs", here, String::new(), dqn(json!({"budget": 0})), 400, "set.budget"),
        ("a negative budget", "POST", "/api/runs", here, String::new(), dqn(json!({"budget": -5})), 400, "set.budget"),
        ("a fractional budget", "POST", "/api/runs", here, String::new(), dqn(json!({"budget": 1.5})), 400, "set.budget"),
        ("a budget as text", "POST", "/api/runs", here, String::new(), dqn(json!({"budget": "100"})), 400, "set.budget"),
        ("a huge learning rate", "POST", "/api/runs", here, String::new(), dqn(json!({"learning_rate": 1e308})), 400, "set.learning_rate"),
        ("a negative learning rate", "POST", "/api/runs", here, String::new(), dqn(json!({"learning_rate": -0.1})), 400, "set.learning_rate"),
        ("a learning rate of zero", "POST", "/api/runs", here, String::new(), q(json!({"learning_rate": 0})), 400, "set.learning_rate"),
        ("a DQN's learning rate of Q-learning's size", "POST", "/api/runs", here, String::new(), dqn(json!({"learning_rate": 0.5})), 400, "outside 0.00001 to 0.1"),
        ("a learning rate as NaN text", "POST", "/api/runs", here, String::new(), dqn(json!({"learning_rate": "NaN"})), 400, "set.learning_rate"),
        ("an infinite learning rate", "POST", "/api/runs", here, String::new(), r#"{"task": "cartpole", "learner": "dqn", "set": {"learning_rate": 1e999}}"#.into(), 400, "not JSON"),
        ("NaN as JavaScript writes it", "POST", "/api/runs", here, String::new(), r#"{"task": "cartpole", "learner": "dqn", "set": {"gamma": NaN}}"#.into(), 400, "not JSON"),
        ("gamma of one", "POST", "/api/runs", here, String::new(), dqn(json!({"gamma": 1.0})), 400, "set.gamma"),
        ("gamma too short-sighted", "POST", "/api/runs", here, String::new(), q(json!({"gamma": 0.5})), 400, "set.gamma"),
        ("gamma as null", "POST", "/api/runs", here, String::new(), dqn(json!({"gamma": null})), 400, "set.gamma"),
        ("a negative seed", "POST", "/api/runs", here, String::new(), run(json!({"task": "cartpole", "learner": "dqn", "seed": -1})), 400, "seed"),
        ("a seed past 2^32-1", "POST", "/api/runs", here, String::new(), run(json!({"task": "cartpole", "learner": "dqn", "seed": 4_294_967_296u64})), 400, "seed"),
        ("a fractional seed", "POST", "/api/runs", here, String::new(), run(json!({"task": "cartpole", "learner": "dqn", "seed": 1.5})), 400, "seed"),
        ("an unknown key naming a folder", "POST", "/api/runs", here, String::new(), run(json!({"task": "cartpole", "learner": "dqn", "out": "/tmp"})), 400, "unknown key 'out'"),
        ("a resume of another folder", "POST", "/api/runs", here, String::new(), run(json!({"task": "cartpole", "learner": "dqn", "resume": model})), 400, "unknown key 'resume'"),
        ("a body that is a list", "POST", "/api/runs", here, String::new(), "[]".into(), 400, "JSON object"),
        ("a body that is not JSON", "POST", "/api/runs", here, String::new(), "task=cartpole".into(), 400, "not JSON"),
        ("set as text", "POST", "/api/runs", here, String::new(), run(json!({"task": "cartpole", "learner": "dqn", "set": "learning_rate=1"})), 400, "set must be an object"),
        ("a body over 16 KiB", "POST", "/api/runs", here, String::new(), format!(r#"{{"task": "cartpole", "learner": "dqn", "pad": "{big}"}}"#), 413, "16384 bytes"),
        ("a foreign Host on the page", "GET", "/", Some("evil.example:8080"), String::new(), String::new(), 421, "is not this server's address"),
        ("a foreign Host with the right port", "GET", "/api/models", Some(evil_here.as_str()), String::new(), String::new(), 421, "is not this server's address"),
        ("a foreign Host starting a run", "POST", "/api/runs", Some("evil.example"), String::new(), dqn(json!({})), 421, "is not this server's address"),
        ("another port's Host", "GET", "/api/runs", Some(&other_port), String::new(), String::new(), 421, "is not this server's address"),
        ("no Host at all", "GET", "/api/tasks", None, String::new(), String::new(), 421, "Host"),
        ("another site's page starting a run", "POST", "/api/runs", here, "Origin: http://evil.example\r\n".into(), dqn(json!({})), 403, "http://evil.example"),
        ("a sandboxed page starting a run", "POST", "/api/runs", here, "Origin: null\r\n".into(), dqn(json!({})), 403, "'null'"),
        ("another port's page starting a run", "POST", "/api/runs", here, format!("Origin: http://{other_port}\r\n"), dqn(json!({})), 403, "cannot drive"),
        ("another site's page stopping a run", "POST", "/api/runs/cartpole-dqn-1/stop", here, "Origin: https://evil.example\r\n".into(), String::new(), 403, "cannot drive"),
        ("another site's page opening a WebSocket", "GET", "/ws", here, "Origin: http://evil.example\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n".into(), String::new(), 403, "cannot drive"),
        ("a WebSocket through a foreign Host", "GET", "/ws", Some("evil.example"), "Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n".into(), String::new(), 421, "is not this server's address"),
        ("stopping a run that does not exist", "POST", "/api/runs/cartpole-dqn-1/stop", here, String::new(), String::new(), 404, "no run 'cartpole-dqn-1'"),
        ("stopping a path", "POST", "/api/runs/..%2F..%2Fetc%2Fpasswd/stop", here, String::new(), String::new(), 404, "no run"),
        ("a run's curve by a path", "GET", "/api/runs/..%2Foutside%2Fmodel", here, String::new(), String::new(), 404, "no run"),
        ("a file by a climbing path", "GET", "/../outside/canary.txt", here, String::new(), String::new(), 404, "nothing here"),
    ];
    assert!(cases.len() >= 40);
    for (what, method, path, host, extra, body, status, names) in &cases {
        let (got, answer) = request(addr, method, path, *host, extra, body);
        assert_eq!(got, *status, "{what}: {answer}");
        assert!(
            answer.contains(names),
            "{what}: {answer} should name {names}"
        );
    }
    // A body that claims a gigabyte is refused from its headers alone.
    let (got, answer) = raw(
        addr,
        &format!(
            "POST /api/runs HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\nContent-Length: 1000000000\r\n\r\n"
        ),
        b"",
    );
    assert_eq!(got, 413, "{answer}");

    // The WebSocket: models by path, a flood of commands, an oversized message.
    runtime().block_on(async {
        let mut ws = socket(addr).await;
        for model in [
            "/etc/passwd",
            model.as_str(),
            "outside/model",
            "../serve-runs",
        ] {
            send(
                &mut ws,
                json!({"cmd": "play", "task": "cartpole", "model": model}),
            )
            .await;
            let m = next(&mut ws).await;
            assert_eq!(m["kind"], "error", "{m}");
            assert!(m["message"].as_str().unwrap().contains("no model"), "{m}");
        }
        send(
            &mut ws,
            json!({"cmd": "set", "param": "../../etc/passwd", "value": 1.0}),
        )
        .await;
        assert_eq!(next(&mut ws).await["kind"], "error");
        // Pausing for a second first, so that the window holds none of the above.
        tokio::time::sleep(Duration::from_millis(1100)).await;
        for _ in 0..300 {
            send(&mut ws, json!({"cmd": "speed", "value": 1.0})).await;
        }
        let mut refused = 0;
        while let Ok(Some(Ok(m))) =
            tokio::time::timeout(Duration::from_millis(500), ws.next()).await
        {
            if let Message::Text(t) = m {
                let v: Value = serde_json::from_str(&t).unwrap();
                assert!(
                    v["message"]
                        .as_str()
                        .unwrap()
                        .contains("100 commands in a second"),
                    "{v}"
                );
                refused += 1;
            }
        }
        assert!((100..=200).contains(&refused), "{refused} of 300 refused");
        tokio::time::sleep(Duration::from_millis(1100)).await;
        send(
            &mut ws,
            json!({"cmd": "play", "task": "cartpole", "model": null}),
        )
        .await;
        assert_eq!(
            next(&mut ws).await["kind"],
            "episode",
            "taken again after a second"
        );
        let huge = json!({"cmd": "push", "force": 1.0, "pad": "x".repeat(20 * 1024)});
        let _ = ws.send(Message::Text(huge.to_string().into())).await;
        let closed = loop {
            match tokio::time::timeout(Duration::from_secs(10), ws.next()).await {
                Ok(Some(Ok(Message::Text(_)))) => continue,
                Ok(Some(Ok(Message::Close(_)) | Err(_)) | None) => break true,
                Ok(Some(Ok(_))) => continue,
                Err(_) => break false,
            }
        };
        assert!(closed, "a message over 16 KiB closes the socket");
        // A WebSocket from another site is refused at the handshake.
        use tokio_tungstenite::tungstenite::client::IntoClientRequest as _;
        let mut foreign = format!("ws://{addr}/ws").into_client_request().unwrap();
        foreign
            .headers_mut()
            .insert("Origin", "http://evil.example".parse().unwrap());
        match tokio_tungstenite::connect_async(foreign).await {
            Err(tokio_tungstenite::tungstenite::Error::Http(r)) => assert_eq!(r.status(), 403),
            other => panic!(
                "a foreign page's WebSocket was not refused: {:?}",
                other.map(|_| ())
            ),
        }
    });

    // Nothing outside --runs was read or written, and no run started.
    for (c, t) in canaries.iter().zip(&read_times) {
        assert_eq!(accessed(c), *t, "'{}' was read", c.display());
    }
    assert_eq!(tree(&root, &runs), files_before);
    assert!(!runs.exists() || std::fs::read_dir(&runs).unwrap().count() == 0);
    // A page of this server still starts a run at once, from either of its names.
    let (got, answer) = request(
        addr,
        "POST",
        "/api/runs",
        Some(&format!("localhost:{}", addr.port())),
        &format!("Origin: http://localhost:{}\r\n", addr.port()),
        &q(json!({"budget": 50, "learning_rate": 0.5, "gamma": 0.99})),
    );
    assert_eq!(got, 201, "{answer}");
}

/// Waits until run `id` is no longer training, at most `limit`; its listing then.
fn until_not_training(addr: SocketAddr, id: &str, limit: Duration) -> Value {
    let started = Instant::now();
    loop {
        let r = get_json(addr, &format!("/api/runs/{id}"));
        if r["run"]["status"] != "training" {
            return r;
        }
        assert!(
            started.elapsed() < limit,
            "still training after {limit:?}: {}",
            r["run"]
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_run_stopped_from_the_page_stops_within_a_second_and_resumes_exactly() {
    let s = server(&[]);
    let root = s._dir.path().to_path_buf();
    // A learning rate at the bottom of its range: the run goes on, unsolved, until stopped.
    let start = json!({"task": "cartpole", "learner": "dqn", "seed": 5,
                       "set": {"learning_rate": 1e-5, "budget": 30000}});
    let (status, body) = http(s.addr, "POST", "/api/runs", Some(&start));
    assert_eq!(status, 201, "{body}");
    let id = "cartpole-dqn-1";
    let folder = root.join("serve-runs").join(id);
    let deadline = Instant::now() + Duration::from_secs(60);
    while std::fs::read_to_string(folder.join("metrics.jsonl")).map_or(0, |t| t.lines().count())
        < 20
    {
        assert!(Instant::now() < deadline, "no episodes");
        std::thread::sleep(Duration::from_millis(20));
    }
    let asked = Instant::now();
    let (status, body) = http(s.addr, "POST", &format!("/api/runs/{id}/stop"), None);
    assert_eq!(status, 202, "{body}");
    let run = until_not_training(s.addr, id, Duration::from_secs(1));
    let took = asked.elapsed();
    assert_eq!(run["run"]["status"], "stopped", "{run}");
    assert!(took < Duration::from_secs(1), "stopped after {took:?}");
    // Its place is free at once: a Q-learning run starts (5,000 Acrobot episodes take seconds),
    // and is stopped with its table saved.
    let (status, body) = http(
        s.addr,
        "POST",
        "/api/runs",
        Some(&json!({"task": "acrobot", "learner": "q-learning", "set": {"budget": 5000}})),
    );
    assert_eq!(status, 201, "{body}");
    let q_id = "acrobot-q-learning-1";
    let (status, body) = http(s.addr, "POST", &format!("/api/runs/{q_id}/stop"), None);
    assert_eq!(status, 202, "{body}");
    let q_run = until_not_training(s.addr, q_id, Duration::from_secs(1));
    assert_eq!(q_run["run"]["status"], "stopped", "{q_run}");
    let table = common::json_file(&root.join("serve-runs").join(q_id).join("q-table.json"));
    assert_eq!(table["result"]["interrupted"], true);
    assert!(table["result"]["episodes"].as_u64().unwrap() < 5000);
    // A stopped run cannot be stopped again.
    let (status, body) = http(s.addr, "POST", &format!("/api/runs/{id}/stop"), None);
    assert_eq!(status, 409, "{body}");

    // Resumed, the DQN ends exactly where the same run never stopped ends.
    let saved = common::json_file(&folder.join("last/checkpoint.json"));
    let done = saved["counters"]["env_steps"].as_u64().unwrap();
    assert!(done > 0 && done < 30000, "{done}");
    let resumed = common::json_of(&["train-dqn", "--resume", folder.to_str().unwrap()]);
    let config = folder.join("config.toml");
    let straight_dir = root.join("straight");
    let straight = common::json_of(&[
        "train-dqn",
        "--config",
        config.to_str().unwrap(),
        "--seed",
        "5",
        "--out",
        straight_dir.to_str().unwrap(),
    ]);
    assert_eq!(resumed["counters"], straight["counters"]);
    assert_eq!(resumed["counters"]["env_steps"], 30000);
    let means = |r: &Value| -> Vec<Value> {
        r["evaluations"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["mean"].clone())
            .collect()
    };
    assert_eq!(means(&resumed), means(&straight));
    assert_eq!(
        common::weights_of(&folder.join("last")),
        common::weights_of(&straight_dir.join("last"))
    );
}

/// The costliest runs a page can start at the default caps, one after the other: MountainCar's
/// RL Zoo DQN config (a 256-256 network, 8 gradient steps every 16 environment steps, 100
/// evaluation episodes every 2,000), with the smallest learning rate a page may set so that it
/// never solves and runs its whole budget, the most `--max-budget` allows; and SAC on Pendulum
/// (an actor and two critics of 256-256, a gradient step on 256 transitions at every step,
/// trained for its whole budget), the most `--max-off-policy-budget` allows. Each must free the
/// server within 5 minutes. Run alone by `.ci/run`, as their time is the point.
#[test]
#[ignore]
fn the_costliest_runs_a_page_can_start_end_within_five_minutes() {
    let s = server(&[]);
    let dqn_most = cartpole_rl::serve::runs::DEFAULT_MAX_BUDGET;
    // SAC trains its whole budget, solved or not (its config has stop_when_solved = false).
    let sac_most = cartpole_rl::serve::runs::DEFAULT_MAX_OFF_POLICY_BUDGET;
    for (start, id, most) in [
        (
            json!({"task": "mountain-car", "learner": "dqn", "config": "dqn-mountain-car-zoo",
                   "set": {"learning_rate": 1e-5, "budget": dqn_most}}),
            "mountain-car-dqn-1",
            dqn_most,
        ),
        (
            json!({"task": "pendulum", "learner": "sac", "set": {"budget": sac_most}}),
            "pendulum-sac-1",
            sac_most,
        ),
    ] {
        let started = Instant::now();
        let (status, body) = http(s.addr, "POST", "/api/runs", Some(&start));
        assert_eq!(status, 201, "{body}");
        let run = until_not_training(s.addr, id, Duration::from_secs(300));
        let took = started.elapsed();
        println!(
            "the costliest page run {id} took {:.1} s",
            took.as_secs_f64()
        );
        assert_eq!(run["run"]["status"], "finished", "{run}");
        if id.contains("dqn") {
            assert_eq!(run["run"]["solved"], false, "the DQN never solves: {run}");
        }
        let last = s._dir.path().join("serve-runs").join(id).join("last");
        let saved: Value =
            serde_json::from_str(&std::fs::read_to_string(last.join("checkpoint.json")).unwrap())
                .unwrap();
        assert_eq!(
            saved["counters"]["env_steps"], most,
            "the whole budget ran: {id}"
        );
    }
}
