//! `evaluate`: a saved model's greedy policy over many episodes, optionally disturbed, drawn in
//! the terminal or as a GIF; and the disturbance flags that `compare` and `robustness` share.

use anyhow::{Context, Result};
use clap::Args;

use std::path::{Path, PathBuf};

use cartpole_rl::eval::disturb::{Disturbance, PhysicsChange};
use cartpole_rl::eval::{self, EvalSummary};
use cartpole_rl::learners::{self, LoadedModel};
use cartpole_rl::report::{plot, render};
use cartpole_rl::store::output;
use cartpole_rl::tasks::{Status, Task};

use super::{print_json, progress_bar};

#[derive(Debug, Args)]
pub struct EvaluateArgs {
    /// The model: a Q-table file, a network checkpoint (a training folder, a checkpoint folder or
    /// its checkpoint.json) or a controller file; the task is the one it was trained on.
    #[arg(long)]
    pub model: PathBuf,
    /// The task to evaluate on: the model's own (the default), or one of the same observations
    /// and actions (cartpole-physical for a CartPole model).
    #[arg(long)]
    pub env: Option<Task>,
    /// Greedy episodes to run.
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// Episode i starts as Gymnasium's reset(seed = SEED + i).
    #[arg(long, default_value_t = 1_000_000)]
    pub seed: u64,
    #[command(flatten)]
    pub disturbance: DisturbanceArgs,
    /// Animate the episode seeded SEED in the terminal before the evaluation.
    #[arg(long, conflicts_with = "json")]
    pub render: bool,
    /// Frames per second of --render (default: real time; 0 draws as fast as possible).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Write the episode seeded SEED as an animated GIF to this file.
    #[arg(long, value_name = "FILE.gif")]
    pub animate: Option<PathBuf>,
    /// Every how many steps --animate draws a frame.
    #[arg(long, default_value_t = 2)]
    pub frame_every: usize,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
    /// Replace an earlier result at the output path (by default an existing result is refused).
    #[arg(long)]
    pub overwrite: bool,
}

/// Disturbances of an evaluation: random pushes, observation noise, changed physics.
#[derive(Debug, Clone, Args)]
pub struct DisturbanceArgs {
    /// Chance per step of a random push, 0 to 1 (with --push-force).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub push_probability: f64,
    /// Size of each push, in a random direction (with --push-probability), added to the
    /// action's actuation: newtons on a cart, N m of torque on Acrobot's joint, engine forces on
    /// MountainCar's car.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub push_force: f64,
    /// Standard deviation of Gaussian noise on each observed value, comma-separated in the
    /// task's observation order (CartPole: x, x_dot, theta, theta_dot).
    #[arg(
        long,
        value_delimiter = ',',
        value_name = "STD,...",
        conflicts_with = "obs_noise_scale",
        allow_negative_numbers = true
    )]
    pub obs_noise: Option<Vec<f64>>,
    /// Observation noise as a multiple of the task's reference scale (CartPole: 2.4 m, 0.5 m/s,
    /// 24 degrees, 50 degrees/s).
    #[arg(long, value_name = "SCALE", allow_negative_numbers = true)]
    pub obs_noise_scale: Option<f64>,
    /// Acrobot's torque noise: a torque uniform in (-MAX, MAX) added to every action, drawn from
    /// the environment's generator as Gymnasium draws it (`torque_noise_max`).
    #[arg(long, value_name = "MAX", allow_negative_numbers = true)]
    pub torque_noise: Option<f64>,
    /// CartPole: half the pole's length in metres (Gymnasium's `length`, default 0.5).
    #[arg(long, allow_negative_numbers = true)]
    pub length: Option<f64>,
    /// CartPole: pole mass in kg (default 0.1).
    #[arg(long, allow_negative_numbers = true)]
    pub masspole: Option<f64>,
    /// CartPole: cart mass in kg (default 1.0).
    #[arg(long, allow_negative_numbers = true)]
    pub masscart: Option<f64>,
    /// CartPole and the swing-up: force of one action in newtons (default 10).
    #[arg(long, allow_negative_numbers = true)]
    pub force_mag: Option<f64>,
    /// Any parameter of the task by its reference name, NAME=VALUE (repeatable), e.g.
    /// link_mass_2=1.5 or gravity=0.003.
    #[arg(long = "param", value_name = "NAME=VALUE", value_parser = parse_param)]
    pub params: Vec<(String, f64)>,
}

pub(super) fn parse_param(s: &str) -> Result<(String, f64), String> {
    let (name, value) = s
        .split_once('=')
        .ok_or_else(|| format!("'{s}' is not NAME=VALUE (for example gravity=0.003)"))?;
    let value: f64 = value
        .trim()
        .parse()
        .map_err(|_| format!("'{value}' in '{s}' is not a number"))?;
    Ok((name.trim().to_string(), value))
}

impl DisturbanceArgs {
    /// The pushes and noise for `task`, checked against it.
    pub(super) fn disturbance(&self, task: &Task) -> Result<Disturbance> {
        let obs_noise_std = match (&self.obs_noise, self.obs_noise_scale) {
            (Some(v), _) => v.clone(),
            (None, Some(scale)) => Disturbance::scaled_noise(task, scale)?,
            (None, None) => Vec::new(),
        };
        let d = Disturbance {
            push_probability: self.push_probability,
            push_force: self.push_force,
            obs_noise_std,
        };
        d.validate(task)?;
        Ok(d)
    }

    /// Pushes need both a probability and a force; say so rather than silently not pushing.
    pub(super) fn check_pushes(&self) -> Result<()> {
        let (p, f) = (self.push_probability, self.push_force);
        anyhow::ensure!(
            (p == 0.0) == (f == 0.0),
            "pushes need both --push-probability and --push-force (got probability {p}, force {f})"
        );
        Ok(())
    }

    /// The physics changes, in the order of the flags' help.
    pub(super) fn physics(&self) -> PhysicsChange {
        let named = [
            ("torque_noise_max", self.torque_noise),
            ("length", self.length),
            ("masspole", self.masspole),
            ("masscart", self.masscart),
            ("force_mag", self.force_mag),
        ];
        let mut changes: Vec<(String, f64)> = named
            .into_iter()
            .filter_map(|(n, v)| v.map(|v| (n.to_string(), v)))
            .collect();
        changes.extend(self.params.iter().cloned());
        PhysicsChange(changes)
    }
}

/// A model and the task it is evaluated on: its own, or `env` where that acts as the model's own
/// (a CartPole model on the physical cart-pole), with the physics changes made.
pub(super) fn model_and_task(
    path: &Path,
    env: Option<&Task>,
    d: &DisturbanceArgs,
) -> Result<(LoadedModel, Task)> {
    let model = learners::load_model(path)?;
    let base = match env {
        Some(env) => {
            model.check_task(env, path)?;
            *env
        }
        None => model.task,
    };
    let task = d.physics().apply(&base)?;
    Ok((model, task))
}

pub(super) fn evaluate(args: EvaluateArgs) -> Result<()> {
    anyhow::ensure!(args.episodes > 0, "--episodes must be at least 1");
    if let Some(fps) = args.fps {
        anyhow::ensure!(
            fps.is_finite() && fps >= 0.0,
            "--fps must be a number of at least 0"
        );
    }
    anyhow::ensure!(args.frame_every > 0, "--frame-every must be at least 1");
    args.disturbance.check_pushes()?;
    let (mut model, task) = model_and_task(&args.model, args.env.as_ref(), &args.disturbance)?;
    let disturbance = args.disturbance.disturbance(&task)?;
    if let Some(path) = &args.animate {
        plot::check_folder(path)?;
        output::check_file(path, args.overwrite)?;
    }
    if args.render || args.animate.is_some() {
        let t = eval::rollout(model.policy.as_mut(), &task, &disturbance, args.seed);
        if let Some(path) = &args.animate {
            let physics = args.disturbance.physics().describe();
            let caption = if physics.is_empty() {
                format!("{}, {}", task.name(), disturbance.describe(&task))
            } else {
                format!(
                    "{}, {}; {physics}",
                    task.name(),
                    disturbance.describe(&task)
                )
            };
            plot::episode_gif(path, &t, args.frame_every, &caption)?;
            eprintln!(
                "wrote '{}': {} episode seeded {}, {} steps",
                path.display(),
                task.name(),
                args.seed,
                t.actions.len()
            );
        }
        if args.render {
            let fps = args.fps.unwrap_or(1.0 / task.seconds_per_step());
            animate_in_terminal(&t, fps)?;
        }
    }
    // Any number of episodes, in chunks: Ctrl-C ends after the chunk under way and the
    // summary covers the episodes finished.
    static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
    ctrlc::set_handler(|| STOP.store(true, std::sync::atomic::Ordering::Relaxed))
        .context("installing the Ctrl-C handler")?;
    let bar = progress_bar(
        args.episodes as u64,
        "{bar:30} episode {pos}/{len} {per_sec} eta {eta}",
    );
    let summary = eval::evaluate_with(
        model.policy.as_mut(),
        &task,
        &disturbance,
        args.episodes,
        args.seed,
        eval::EvalOptions {
            stop: Some(&STOP),
            on_progress: Some(&mut |n| bar.set_position(n as u64)),
            ..eval::EvalOptions::default()
        },
    );
    bar.finish_and_clear();
    if summary.episodes < args.episodes {
        eprintln!(
            "interrupted: the summary covers the first {} of the {} episodes (seeds {}..{})",
            summary.episodes,
            args.episodes,
            args.seed,
            args.seed.wrapping_add(summary.episodes as u64)
        );
    }
    print_eval(&summary, &model, &task, &disturbance, &args)
}

/// Draws every step of an episode, redrawing in place on a terminal.
pub(super) fn animate_in_terminal(t: &eval::Trajectory, fps: f64) -> Result<()> {
    use std::io::{IsTerminal as _, Write as _};
    let mut stdout = std::io::stdout().lock();
    let terminal = stdout.is_terminal();
    let pause = (fps > 0.0).then(|| std::time::Duration::from_secs_f64(1.0 / fps));
    let limit = t.task.max_episode_steps();
    for (k, state) in t.states.iter().enumerate() {
        let push = k.checked_sub(1).map_or(0.0, |i| t.pushes[i]);
        let frame = render::frame(&t.task.sketch(state), k as u32, limit, push);
        if terminal {
            // Home the cursor and clear below it, then draw.
            write!(stdout, "\x1b[H\x1b[J{frame}")?;
        } else {
            writeln!(stdout, "{frame}")?;
        }
        stdout.flush()?;
        if let Some(p) = pause {
            std::thread::sleep(p);
        }
    }
    writeln!(
        stdout,
        "episode {}: {} steps, return {:.2}",
        match t.status {
            Status::Truncated => "reached the step limit",
            _ => "terminated",
        },
        t.actions.len(),
        t.rewards.iter().sum::<f64>()
    )?;
    Ok(())
}

pub(super) fn print_eval(
    s: &EvalSummary,
    model: &LoadedModel,
    task: &Task,
    d: &Disturbance,
    args: &EvaluateArgs,
) -> Result<()> {
    let what = model.label;
    if args.json {
        let mut out = serde_json::to_value(s).context("serialising results")?;
        out["model"] = args.model.display().to_string().into();
        out["kind"] = what.into();
        out["env"] = task.name().into();
        out["seed"] = args.seed.into();
        out["requested_episodes"] = args.episodes.into();
        out["interrupted"] = (s.episodes < args.episodes).into();
        out["disturbance"] = serde_json::to_value(d)?;
        out["physics"] = serde_json::to_value(args.disturbance.physics())?;
        return print_json(&out);
    }
    let physics = args.disturbance.physics().describe();
    let changed = if physics.is_empty() {
        String::new()
    } else {
        format!("; physics changed: {physics}")
    };
    println!(
        "{what} '{}' on {}, {} greedy episodes from seed {} ({}{changed}):",
        args.model.display(),
        task.name(),
        s.episodes,
        args.seed,
        d.describe(task)
    );
    // Whole returns (CartPole's, MountainCar's) print as integers, others with two decimals.
    let num = |v: f64| {
        if v.fract() == 0.0 {
            format!("{v:.0}")
        } else {
            format!("{v:.2}")
        }
    };
    println!(
        "  mean return {:.2}  std {:.2}  min {}  max {}  mean length {:.1}  reaching the limit {:.1}%  succeeding {:.1}%",
        s.mean,
        s.std,
        num(s.min),
        num(s.max),
        s.mean_length,
        100.0 * s.share_reaching_limit,
        100.0 * s.share_succeeded
    );
    Ok(())
}
