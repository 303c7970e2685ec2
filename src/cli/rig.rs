//! `identify`, `rig` and `rig-emulator`: from the physical model to a rig and back.

use anyhow::{Context, Result, bail, ensure};
use clap::Args;

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use cartpole_rl::learners;
use cartpole_rl::rig::control_loop::{self, LoopOptions};
use cartpole_rl::rig::emulator::{self, EmulatorOptions, Port, Pty};
use cartpole_rl::rig::identify::{self, FitOptions};
use cartpole_rl::rig::log::Log;
use cartpole_rl::rig::protocol::{Address, Link};
use cartpole_rl::store::output;
use cartpole_rl::tasks::{Task, physical};

use super::print_json;

#[derive(Debug, Args)]
pub struct IdentifyArgs {
    /// A rig log to fit (the format `cartpole rig` writes; docs/rig.md); repeat for several
    /// logs of one rig, fitted together.
    #[arg(
        long = "log",
        value_name = "FILE",
        required_unless_present = "simulate"
    )]
    pub logs: Vec<PathBuf>,
    /// The base: the datasheet values the groups leave fixed, the cart's mass and the fit's
    /// starting point; a task file or `cartpole-physical` (Quanser's IP02).
    #[arg(long, default_value = "cartpole-physical")]
    pub env: Task,
    /// The cart's mass (kg), weighed [default: the base's]; with the pole's and the rotor's
    /// datasheet inertia it pins the scale every other group is fitted at.
    #[arg(long, allow_negative_numbers = true)]
    pub masscart: Option<f64>,
    /// The pole's mass (kg), weighed [default: the base's].
    #[arg(long, allow_negative_numbers = true)]
    pub masspole: Option<f64>,
    /// Seconds of log per fit window (each window's first state is fitted with the groups).
    #[arg(long, default_value_t = 2.0, allow_negative_numbers = true)]
    pub window: f64,
    /// A log held out of the fit and predicted open loop by the fitted model: 0.5 s to find
    /// each block's first state, then 2 s predicted from the commands alone.
    #[arg(long, value_name = "FILE")]
    pub holdout: Option<PathBuf>,
    /// Make a log instead of fitting one: this many seconds of the base model with the pole
    /// hanging and the cart driven by a random command, with the base's encoder noise.
    #[arg(
        long,
        value_name = "SECONDS",
        allow_negative_numbers = true,
        conflicts_with_all = ["logs", "holdout", "masscart", "masspole"]
    )]
    pub simulate: Option<f64>,
    /// The simulation's seed.
    #[arg(long, default_value_t = 0, requires = "simulate")]
    pub seed: u64,
    /// Where to write the fitted task file (which `--env FILE` takes), or with --simulate the
    /// log.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace a file written before.
    #[arg(long)]
    pub overwrite: bool,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

fn physical_of(task: &Task, option: &str) -> Result<physical::Params> {
    match task {
        Task::CartPolePhysical(p) => Ok(*p),
        other => bail!(
            "{option} must be the physical cart-pole (cartpole-physical or a task file of it), not {}",
            other.name()
        ),
    }
}

pub(super) fn identify(args: IdentifyArgs) -> Result<()> {
    let mut base = physical_of(&args.env, "--env")?;
    output::check_file(&args.out, args.overwrite)?;
    if let Some(seconds) = args.simulate {
        ensure!(
            seconds.is_finite() && seconds > 0.0 && seconds <= 86_400.0,
            "--simulate must be between 0 and 86400 seconds, not {seconds}"
        );
        let log = identify::simulate(&base, seconds, args.seed);
        make_parent(&args.out)?;
        log.save(&args.out)?;
        if args.json {
            print_json(&serde_json::json!({
                "log": args.out,
                "samples": log.rows.len(),
                "seconds": seconds,
                "seed": args.seed,
            }))?;
        } else {
            println!(
                "wrote '{}': {} samples ({seconds} s) of {} with the pole hanging, seed {}",
                args.out.display(),
                log.rows.len(),
                args.env.name(),
                args.seed
            );
        }
        return Ok(());
    }
    if let Some(m) = args.masscart {
        base.masscart = positive(m, "--masscart", "kg")?;
    }
    if let Some(m) = args.masspole {
        base.masspole = positive(m, "--masspole", "kg")?;
    }
    let logs = args
        .logs
        .iter()
        .map(|p| Log::load(p))
        .collect::<Result<Vec<_>, _>>()?;
    let holdout = args.holdout.as_deref().map(Log::load).transpose()?;
    ensure!(
        args.window.is_finite() && args.window > 0.0,
        "--window must be a positive number of seconds, not {}",
        args.window
    );
    let window = (args.window / logs[0].tau).round().max(10.0) as usize;
    let fit = identify::identify(
        &logs,
        &base,
        FitOptions {
            window,
            ..FitOptions::default()
        },
    )?;
    let prediction = holdout.as_ref().map(|log| {
        let steps = |s: f64| (s / log.tau).round().max(1.0) as usize;
        identify::predict(&fit.params, log, steps(0.5), steps(2.0))
    });
    let task = Task::CartPolePhysical(fit.params);
    make_parent(&args.out)?;
    write_task_file(&args.out, &task, &args.logs, &fit)?;
    if args.json {
        print_json(&serde_json::json!({
            "out": args.out,
            "fit": fit,
            "holdout": prediction,
            "env": task,
        }))?;
        return Ok(());
    }
    println!(
        "moving mass {:.6} kg (cart {}, pole {}, rotor {:.6}: the scale of the fit)",
        fit.moving_mass,
        fit.params.masscart,
        fit.params.masspole,
        fit.moving_mass - fit.params.masscart - fit.params.masspole
    );
    println!(
        "{} samples in {} windows, delay {} step(s) (rms residual: cart {:.2}, pole {:.2} counts; with delay {}: {:.2}, {:.2}), condition {:.3e}, {} iterations",
        fit.samples,
        fit.windows,
        fit.delay_steps,
        fit.rms_counts[0],
        fit.rms_counts[1],
        1 - fit.delay_steps,
        fit.other_delay_rms_counts[0],
        fit.other_delay_rms_counts[1],
        fit.condition,
        fit.iterations
    );
    println!();
    println!("| group | unit | start | fitted | std | std / value |");
    println!("|---|---|---:|---:|---:|---:|");
    for g in &fit.groups {
        if g.fixed {
            println!(
                "| {} | {} | {:.6} | {:.6} (held: the logs do not see it) | | |",
                g.name, g.unit, g.start, g.value
            );
            continue;
        }
        let relative = if g.value != 0.0 {
            format!("{:.2}%", 100.0 * g.std / g.value.abs())
        } else {
            String::new()
        };
        println!(
            "| {} | {} | {:.6} | {:.6} | {:.2e} | {relative} |",
            g.name, g.unit, g.start, g.value, g.std,
        );
    }
    if fit.rms_counts.iter().any(|&c| c > 5.0) {
        println!();
        println!(
            "the fit leaves residuals of {:.1} and {:.1} counts, far above the encoders' resolution: it may have found a wrong minimum; for logs of a balancing (upright) pole try shorter windows (--window 1)",
            fit.rms_counts[0], fit.rms_counts[1]
        );
    }
    if let Some(p) = prediction {
        println!();
        println!(
            "held out: {} blocks of {} s predicted open loop: rms angle error {:.3e} rad ({:.2} counts; worst block {:.3e} rad), position {:.3e} m",
            p.blocks,
            p.seconds,
            p.rms_theta,
            p.rms_theta / fit.params.theta_resolution,
            p.worst_block_rms_theta,
            p.rms_x
        );
    }
    println!();
    println!(
        "wrote '{}': train, evaluate or reality-gap with --env {}",
        args.out.display(),
        args.out.display()
    );
    Ok(())
}

/// Makes the folder a file is written into.
fn make_parent(path: &Path) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| {
            format!(
                "cannot write '{}': its folder cannot be made",
                path.display()
            )
        })?;
    }
    Ok(())
}

/// The fitted task as a task file, its header saying where it came from and what the fit found.
fn write_task_file(
    out: &Path,
    task: &Task,
    logs: &[PathBuf],
    fit: &identify::Identified,
) -> Result<()> {
    let mut text = String::new();
    let names: Vec<String> = logs.iter().map(|p| p.display().to_string()).collect();
    text.push_str(&format!(
        "# The physical cart-pole fitted by `cartpole identify` to {} ({} samples; rms residual: cart {:.2}, pole {:.2} counts).\n",
        names.join(", "),
        fit.samples,
        fit.rms_counts[0],
        fit.rms_counts[1]
    ));
    text.push_str(&format!(
        "# At a moving mass of {:.6} kg (cart {}, pole {}, rotor from the datasheet), the fitted groups (value, one standard deviation):\n",
        fit.moving_mass, fit.params.masscart, fit.params.masspole
    ));
    for g in &fit.groups {
        if g.fixed {
            text.push_str(&format!(
                "#   {} = {:e} {} (held at the base's: the logs do not see it)\n",
                g.name, g.value, g.unit
            ));
        } else {
            text.push_str(&format!(
                "#   {} = {:e} +- {:.2e} {}\n",
                g.name, g.value, g.std, g.unit
            ));
        }
    }
    text.push_str(&format!("#   delay_steps = {}\n", fit.delay_steps));
    text.push_str("# Use it as `--env FILE`.\n\n");
    #[derive(serde::Serialize)]
    struct File<'a> {
        env: &'a Task,
    }
    text.push_str(&toml::to_string(&File { env: task }).context("writing the task file")?);
    cartpole_rl::store::write_atomic(out, text.as_bytes())?;
    Ok(())
}

#[derive(Debug, Args)]
pub struct RigArgs {
    /// The rig: udp://HOST:PORT, or the path of a serial device (set its speed first, `stty -F
    /// PATH 115200 raw`).
    #[arg(long)]
    pub device: Address,
    /// The policy: a saved cart-pole model (trained on cartpole or cartpole-physical), a network
    /// checkpoint, a Q-table or a controller file.
    #[arg(long)]
    pub model: PathBuf,
    /// Stop after this many samples answered [default: until Ctrl-C or the envelope].
    #[arg(long)]
    pub steps: Option<u64>,
    /// The envelope: stop when the cart is measured further than this from the centre (m) ...
    #[arg(long, default_value_t = 2.0, allow_negative_numbers = true)]
    pub x_limit: f64,
    /// ... or faster than this (m/s) ...
    #[arg(long, default_value_t = 3.0, allow_negative_numbers = true)]
    pub velocity_limit: f64,
    /// ... or the pole further than this from upright (degrees).
    #[arg(long, default_value_t = 30.0, allow_negative_numbers = true)]
    pub theta_limit: f64,
    /// The voltage of each action (V) [default: the rig's limit].
    #[arg(long, allow_negative_numbers = true)]
    pub voltage: Option<f64>,
    /// Write every step here in the identify format.
    #[arg(long, value_name = "FILE")]
    pub log: Option<PathBuf>,
    /// Replace a log written before.
    #[arg(long)]
    pub overwrite: bool,
    /// Print one JSON object instead of a sentence.
    #[arg(long)]
    pub json: bool,
}

static STOP: AtomicBool = AtomicBool::new(false);

fn positive(value: f64, option: &str, unit: &str) -> Result<f64> {
    ensure!(
        value.is_finite() && value > 0.0,
        "{option} must be a positive number of {unit}, not {value}"
    );
    Ok(value)
}

pub(super) fn rig(args: RigArgs) -> Result<()> {
    let x_limit = positive(args.x_limit, "--x-limit", "metres")?;
    let velocity_limit = positive(args.velocity_limit, "--velocity-limit", "m/s")?;
    let theta_limit = positive(args.theta_limit, "--theta-limit", "degrees")?;
    if let Some(v) = args.voltage {
        positive(v, "--voltage", "volts")?;
    }
    ensure!(args.steps != Some(0), "--steps must be at least 1");
    if let Some(log) = &args.log {
        output::check_file(log, args.overwrite)?;
    }
    let mut model = learners::load_model(&args.model)
        .with_context(|| format!("--model '{}'", args.model.display()))?;
    ensure!(
        model.task.family() == "cartpole",
        "--model '{}' acts in {}; the rig loop runs cart-pole models (trained on cartpole or cartpole-physical)",
        args.model.display(),
        model.task.name()
    );
    let mut link = Link::open(&args.device)?;
    ctrlc::set_handler(|| STOP.store(true, Ordering::Relaxed))
        .context("installing the Ctrl-C handler")?;
    let report = control_loop::run(
        &mut link,
        &args.device.to_string(),
        model.policy.as_mut(),
        &LoopOptions {
            steps: args.steps,
            x_limit,
            velocity_limit,
            theta_limit: theta_limit.to_radians(),
            voltage: args.voltage,
        },
        &STOP,
    )?;
    if let Some(path) = &args.log {
        make_parent(path)?;
        report.log.save(path)?;
    }
    if args.json {
        print_json(&report)?;
    } else {
        println!(
            "{} samples at {:.0} Hz, {}: {}; missed deadlines {}, lost samples {}, watchdog {}, latency p50 {:.3} ms, p99 {:.3} ms, worst {:.3} ms; |x| at most {:.3} m, |theta| {:.2} degrees",
            report.steps,
            1.0 / report.period,
            report.ended,
            report.reason,
            report.missed_deadlines,
            report.lost_samples,
            report.watchdog_samples,
            report.latency_ms[0],
            report.latency_ms[1],
            report.latency_ms[2],
            report.max_abs_x,
            report.max_abs_theta.to_degrees()
        );
        if let Some(path) = &args.log {
            println!("wrote '{}'", path.display());
        }
    }
    Ok(())
}

#[derive(Debug, Args)]
pub struct RigEmulatorArgs {
    /// The UDP address to serve on (port 0: any free port, printed at start).
    #[arg(long, default_value = "127.0.0.1:5005")]
    pub listen: SocketAddr,
    /// Serve on a new pseudo-terminal instead, as a rig's serial port (its path, printed at
    /// start, is the controller's --device).
    #[arg(long, conflicts_with = "listen")]
    pub pty: bool,
    /// The rig emulated: cartpole-physical (Quanser's IP02) or a task file of it, such as
    /// `cartpole identify` writes. Its delay is the protocol's, one period.
    #[arg(long, default_value = "cartpole-physical")]
    pub env: Task,
    /// Connection i draws its start and sensor noise from seed + i.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Start each connection with the pole hanging (for identification logs).
    #[arg(long)]
    pub hanging: bool,
    /// Serve this many connections, then exit [default: until Ctrl-C].
    #[arg(long)]
    pub connections: Option<usize>,
    /// End a connection whose motor the watchdog has had off this many seconds.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub idle: f64,
    /// Write each connection's log (the identify format) here: FILE for the first, FILE with -1,
    /// -2, ... before its extension for the next.
    #[arg(long, value_name = "FILE")]
    pub log: Option<PathBuf>,
    /// Replace logs written before.
    #[arg(long)]
    pub overwrite: bool,
    /// Print each connection's report as one line of JSON.
    #[arg(long)]
    pub json: bool,
}

/// `FILE` for connection 0, `FILE-i.ext` for connection `i`.
fn connection_log(path: &Path, connection: usize) -> PathBuf {
    if connection == 0 {
        return path.to_path_buf();
    }
    let stem = path
        .file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    let name = match path.extension() {
        Some(ext) => format!("{stem}-{connection}.{}", ext.to_string_lossy()),
        None => format!("{stem}-{connection}"),
    };
    path.with_file_name(name)
}

pub(super) fn rig_emulator(args: RigEmulatorArgs) -> Result<()> {
    let params = physical_of(&args.env, "--env")?;
    let idle = positive(args.idle, "--idle", "seconds")?;
    ensure!(
        args.connections != Some(0),
        "--connections must be at least 1"
    );
    if let Some(log) = &args.log {
        output::check_file(log, args.overwrite)?;
    }
    let (mut port, at) = if args.pty {
        let pty = Pty::open().context("cannot open a pseudo-terminal")?;
        let at = pty.path.display().to_string();
        (Port::Pty(pty), at)
    } else {
        let socket = std::net::UdpSocket::bind(args.listen)
            .with_context(|| format!("cannot serve on --listen {}", args.listen))?;
        let local = socket.local_addr().context("reading the bound address")?;
        (Port::Udp(socket), format!("udp://{local}"))
    };
    ctrlc::set_handler(|| STOP.store(true, Ordering::Relaxed))
        .context("installing the Ctrl-C handler")?;
    eprintln!(
        "rig emulator at {at} ({}, {:.0} Hz, protocol version {}); Ctrl-C to stop",
        args.env.name(),
        1.0 / params.tau,
        cartpole_rl::rig::protocol::VERSION
    );
    let options = EmulatorOptions {
        params,
        seed: args.seed,
        hanging: args.hanging,
        idle: Duration::from_secs_f64(idle),
        connections: args.connections,
    };
    let mut failure = None;
    emulator::serve(&mut port, &options, &STOP, &mut |report| {
        if let Some(path) = &args.log {
            let path = connection_log(path, report.connection);
            if let Err(e) = make_parent(&path).and_then(|()| Ok(report.log.save(&path)?)) {
                failure.get_or_insert(e);
            }
        }
        if args.json {
            println!(
                "{}",
                serde_json::to_string(report).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
            );
        } else {
            println!(
                "connection {} with {}: {} samples, ended {}; late {}, refused {}, watchdog trips {}, overruns {}, round trip p50 {:.3} ms, p99 {:.3} ms",
                report.connection,
                report.peer,
                report.samples,
                report.ended,
                report.late,
                report.refused,
                report.watchdog_trips,
                report.overruns,
                report.round_trip_ms[0],
                report.round_trip_ms[1]
            );
        }
    })?;
    if let Some(e) = failure {
        return Err(e);
    }
    Ok(())
}
