//! The rig loop against its emulator over loopback UDP, in real time: a policy trained on the
//! physical model balances the emulated rig, step for step what it does in the task itself;
//! the watchdog switches the motor off when the controller is killed; refusals.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use cartpole_rl::eval::{self, disturb::Disturbance};
use cartpole_rl::learners::load_model;
use cartpole_rl::rig::log::Log;
use cartpole_rl::tasks::Task;

fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_cartpole"))
}

/// A running emulator and the address it serves on (its `--device` for `rig`).
struct Emulator {
    child: Child,
    address: String,
}

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn emulator(dir: &Path, args: &[&str]) -> Emulator {
    let mut child = Command::new(bin())
        .current_dir(dir)
        .args(["rig-emulator", "--json"])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    BufReader::new(child.stderr.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    // "rig emulator at ADDRESS (...)": udp://HOST:PORT or the pseudo-terminal's path.
    let address = first
        .split_whitespace()
        .skip_while(|w| *w != "at")
        .nth(1)
        .unwrap_or_else(|| panic!("no address in {first:?}"))
        .to_string();
    Emulator { child, address }
}

/// `cartpole rig --device DEVICE --model MODEL ARGS...` in `dir`, ready to run or spawn.
fn controller(dir: &Path, device: &str, model: &Path, args: &[&str]) -> Command {
    let mut c = Command::new(bin());
    c.current_dir(dir)
        .args(["rig", "--device", device, "--model"])
        .arg(model)
        .args(args);
    c
}

/// A controller's JSON report after it has run to its end.
fn run_controller(dir: &Path, device: &str, model: &Path, args: &[&str]) -> serde_json::Value {
    let out = controller(dir, device, model, args).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The emulator's connection reports, after it has exited.
fn reports(emulator: &mut Emulator) -> Vec<serde_json::Value> {
    let status = emulator.child.wait().unwrap();
    assert!(status.success(), "the emulator failed: {status}");
    let mut out = String::new();
    std::io::Read::read_to_string(emulator.child.stdout.as_mut().unwrap(), &mut out).unwrap();
    out.lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// A PPO policy trained on the physical cart-pole (its shipped config, one seed), once for
/// every test here.
fn trained_policy() -> PathBuf {
    static TRAINED: std::sync::OnceLock<(tempfile::TempDir, PathBuf)> = std::sync::OnceLock::new();
    TRAINED
        .get_or_init(|| {
            let dir = tempfile::tempdir().unwrap();
            let best = train(dir.path());
            (dir, best)
        })
        .1
        .clone()
}

fn train(dir: &Path) -> PathBuf {
    let out = dir.join("ppo");
    let status = Command::new(bin())
        .current_dir(dir)
        .args([
            "train-pg",
            "--env",
            "cartpole-physical",
            "--seed",
            "1000",
            "--out",
        ])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    out.join("best")
}

#[test]
fn a_policy_trained_on_the_physical_model_balances_the_emulated_rig_as_it_does_the_task() {
    let dir = tempfile::tempdir().unwrap();
    let model = trained_policy();
    let mut emu = emulator(
        dir.path(),
        &[
            "--listen",
            "127.0.0.1:0",
            "--connections",
            "1",
            "--seed",
            "7",
            "--log",
            "emu.csv",
        ],
    );
    let report = run_controller(
        dir.path(),
        &emu.address,
        &model,
        &["--steps", "500", "--json", "--log", "rig.csv"],
    );
    assert_eq!(report["ended"], "steps", "{report}");
    assert_eq!(report["steps"], 500);
    assert!(report["max_abs_theta"].as_f64().unwrap() < 12f64.to_radians());
    assert!(report["max_abs_x"].as_f64().unwrap() < 2.4);
    let connection = &reports(&mut emu)[0];
    assert_eq!(connection["ended"], "stop", "{connection}");
    assert_eq!(connection["watchdog_trips"], 0, "{connection}");
    let rig = Log::load(&dir.path().join("rig.csv")).unwrap();
    let emulated = Log::load(&dir.path().join("emu.csv")).unwrap();
    assert_eq!(rig.rows.len(), 500);
    // Both sides logged the same samples, and the rig applied what the controller sent.
    for (a, b) in rig.rows.iter().zip(&emulated.rows) {
        assert_eq!(
            (a.t, a.x_counts, a.theta_counts),
            (b.t, b.x_counts, b.theta_counts)
        );
    }
    // The emulator's log (what the rig applied) identifies the rig it emulated: the IP02's
    // groups, from 10 s of balancing, with windows short enough for the upright plant.
    let fit = Command::new(bin())
        .current_dir(dir.path())
        .args([
            "identify", "--log", "emu.csv", "--window", "1", "--out", "fit.toml", "--json",
        ])
        .output()
        .unwrap();
    assert!(
        fit.status.success(),
        "{}",
        String::from_utf8_lossy(&fit.stderr)
    );
    let fit: serde_json::Value = serde_json::from_slice(&fit.stdout).unwrap();
    let Task::CartPolePhysical(ip02) = Task::named("cartpole-physical").unwrap() else {
        unreachable!()
    };
    let truth = cartpole_rl::rig::identify::groups(&ip02);
    for (g, want) in fit["fit"]["groups"].as_array().unwrap().iter().zip(truth) {
        let value = g["value"].as_f64().unwrap();
        if g["name"] != "lag" {
            assert!((value - want).abs() <= 0.05 * want.abs() + 1e-4, "{g}");
        }
    }
    // With every command in time, the emulated rig is the task itself: the same readings and
    // the same actions as the policy's own episode on cartpole-physical from the same seed.
    if report["missed_deadlines"] == 0 && report["lost_samples"] == 0 {
        for (a, b) in rig.rows.iter().zip(&emulated.rows).take(499) {
            assert_eq!(a.command, b.command, "at t = {}", a.t);
        }
        let mut loaded = load_model(&model).unwrap();
        let task = Task::named("cartpole-physical").unwrap();
        let t = eval::rollout(loaded.policy.as_mut(), &task, &Disturbance::default(), 7);
        let Task::CartPolePhysical(p) = task else {
            unreachable!()
        };
        for (k, row) in rig.rows.iter().enumerate() {
            let s = &t.states[k];
            assert_eq!(
                (row.x_counts, row.theta_counts),
                (
                    (s[6] / p.x_resolution).round() as i64,
                    (s[8] / p.theta_resolution).round() as i64
                ),
                "sample {k}"
            );
            assert_eq!(row.command > 0.0, t.actions[k] == 1, "action {k}");
        }
    } else {
        eprintln!("deadlines were missed ({report}); the step-for-step check is skipped");
    }
}

#[test]
fn the_watchdog_switches_the_motor_off_within_two_periods_of_the_controller_dying() {
    let dir = tempfile::tempdir().unwrap();
    let mut emu = emulator(
        dir.path(),
        &[
            "--listen",
            "127.0.0.1:0",
            "--connections",
            "1",
            "--idle",
            "0.5",
            "--log",
            "emu.csv",
        ],
    );
    let mut controller = controller(
        dir.path(),
        &emu.address,
        &trained_policy(),
        &["--steps", "1000000"],
    )
    .stdout(Stdio::null())
    .stderr(Stdio::null())
    .spawn()
    .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    controller.kill().unwrap();
    let killed = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_micros() as f64;
    controller.wait().unwrap();
    let connection = reports(&mut emu).remove(0);
    assert_eq!(connection["ended"], "idle", "{connection}");
    assert_eq!(connection["watchdog_trips"], 1, "{connection}");
    let off = connection["watchdog_off_unix_us"][0].as_f64().unwrap();
    let last = connection["watchdog_last_command_unix_us"][0]
        .as_f64()
        .unwrap();
    assert!(last < killed + 1e3, "the last command came before the kill");
    assert!(
        off - killed <= 40e3,
        "the motor went off {:.1} ms after the kill",
        (off - killed) / 1e3
    );
    assert!(
        (off - last - 40e3).abs() < 1.0,
        "two periods after the last command"
    );
    // The log: commands until the controller died, the motor off after.
    let log = Log::load(&dir.path().join("emu.csv")).unwrap();
    assert!(log.rows.len() > 50);
    assert!(log.rows[..50].iter().any(|r| r.command != 0.0));
    assert!(
        log.rows[log.rows.len() - 10..]
            .iter()
            .all(|r| r.command == 0.0)
    );
}

#[test]
fn the_loop_runs_over_a_pseudo_terminal_as_over_a_rigs_serial_port() {
    let dir = tempfile::tempdir().unwrap();
    let mut emu = emulator(dir.path(), &["--pty", "--connections", "1", "--seed", "7"]);
    assert!(emu.address.starts_with("/dev/"), "{}", emu.address);
    let report = run_controller(
        dir.path(),
        &emu.address,
        &trained_policy(),
        &["--steps", "200", "--json", "--log", "rig.csv"],
    );
    assert_eq!(report["ended"], "steps", "{report}");
    assert_eq!(
        report["rig_errors"].as_array().unwrap().len(),
        0,
        "{report}"
    );
    let connection = &reports(&mut emu)[0];
    assert_eq!(connection["ended"], "stop", "{connection}");
    assert_eq!(connection["refused"], 0, "{connection}");
    assert_eq!(connection["peer"], "the pseudo-terminal");
    assert_eq!(
        Log::load(&dir.path().join("rig.csv")).unwrap().rows.len(),
        200
    );
}

#[test]
fn the_rig_loop_refuses_what_it_cannot_run() {
    let dir = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let run = |args: &[&str]| {
        let out = Command::new(bin())
            .current_dir(root)
            .args(args)
            .output()
            .unwrap();
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    // Nobody at the address: said after the handshake's three tries.
    let e = run(&[
        "rig",
        "--device",
        "udp://127.0.0.1:9",
        "--model",
        "models/dqn-cartpole-v1",
    ]);
    assert!(e.contains("did not answer HELLO"), "{e}");
    let e = run(&[
        "rig",
        "--device",
        "udp://127.0.0.1:9",
        "--model",
        "models/dqn-acrobot-v1",
    ]);
    assert!(e.contains("the rig loop runs cart-pole models"), "{e}");
    let mut emu = emulator(
        dir.path(),
        &["--listen", "127.0.0.1:0", "--connections", "1"],
    );
    let e = run(&[
        "rig",
        "--device",
        &emu.address,
        "--model",
        "models/dqn-cartpole-v1",
        "--voltage",
        "12",
    ]);
    assert!(
        e.contains("--voltage 12 is beyond the rig's limit of 6 V"),
        "{e}"
    );
    assert_eq!(reports(&mut emu)[0]["ended"], "stop");
}

/// The real-time figures, measured alone (`.ci/run` runs it by itself): 60 s of loop at 50 Hz,
/// over as many episodes as the policy takes (one ends where it leaves the envelope), with no
/// missed deadline and the loop's latency p99 under 2 ms.
#[test]
#[ignore = "a minute of real time, measured alone: cargo test --release --test rig -- --ignored --nocapture"]
fn sixty_seconds_at_50_hz_without_a_missed_deadline() {
    let dir = tempfile::tempdir().unwrap();
    let model = trained_policy();
    let mut emu = emulator(dir.path(), &["--listen", "127.0.0.1:0", "--seed", "11"]);
    let (mut samples, mut runs, mut missed, mut lost) = (0u64, 0, 0u64, 0u64);
    let mut p99 = 0.0f64;
    while samples < 3000 {
        let steps = (3000 - samples).to_string();
        let report = run_controller(
            dir.path(),
            &emu.address,
            &model,
            &["--steps", &steps, "--json"],
        );
        assert!(
            ["steps", "envelope"].contains(&report["ended"].as_str().unwrap()),
            "{report}"
        );
        samples += report["steps"].as_u64().unwrap() + u64::from(report["ended"] == "envelope");
        missed += report["missed_deadlines"].as_u64().unwrap();
        lost += report["lost_samples"].as_u64().unwrap();
        p99 = p99.max(report["latency_ms"][1].as_f64().unwrap());
        runs += 1;
    }
    let _ = emu.child.kill();
    emu.child.wait().unwrap();
    let mut out = String::new();
    std::io::Read::read_to_string(emu.child.stdout.as_mut().unwrap(), &mut out).unwrap();
    let connections: Vec<serde_json::Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let late: u64 = connections
        .iter()
        .map(|s| s["late"].as_u64().unwrap())
        .sum();
    let overruns: u64 = connections
        .iter()
        .map(|s| s["overruns"].as_u64().unwrap())
        .sum();
    let round_trip = connections
        .iter()
        .map(|s| s["round_trip_ms"][1].as_f64().unwrap())
        .fold(0.0, f64::max);
    println!(
        "rig loop, {samples} samples at 50 Hz over loopback UDP in {runs} episodes: missed deadlines {missed} (the emulator: {late} late), lost samples {lost}, latency p99 at most {p99:.3} ms, round trip p99 at most {round_trip:.3} ms, emulator overruns {overruns}"
    );
    assert_eq!(connections.len(), runs);
    assert_eq!((missed, late, lost), (0, 0, 0));
    assert!(p99 < 2.0, "{p99} ms");
}
