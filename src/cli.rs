//! The command line: clap definitions, and their conversion into library calls.
//!
//! Every command that prints results takes `--json` and then prints one JSON object on stdout
//! with the same figures; progress and logs go to stderr.

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};

use std::path::{Path, PathBuf};

use cartpole_rl::checkpoint::{self, QTableFile};
use cartpole_rl::disturb::{Disturbance, PhysicsChange};
use cartpole_rl::dqn::config::{Backend, DqnConfig};
use cartpole_rl::dqn::train::{self as dqn_train, Progress, TrainOptions, TrainReport};
use cartpole_rl::env::Params;
use cartpole_rl::eval::{self, EvalSummary};
use cartpole_rl::robustness::{self as robust, Factor};
use cartpole_rl::sweep::{self, SeedRange, Sweep};
use cartpole_rl::tabular::{self, QConfig};
use cartpole_rl::{bench, compare as comparison, config, plot, render};

/// Balance a pole on a cart with tabular Q-learning and a Burn DQN, on a Gymnasium-exact CartPole-v1.
#[derive(Debug, Parser)]
#[command(name = "cartpole", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Train a Q-table with the report's tabular Q-learning and save it.
    TrainQ(TrainQArgs),
    /// Train a DQN on Burn, checkpointing best and last weights; --seeds trains many in parallel.
    TrainDqn(TrainDqnArgs),
    /// Run a saved model's greedy policy and summarise the episode lengths.
    Evaluate(EvaluateArgs),
    /// Run a grid of configurations over many seeds in parallel and print a markdown table.
    Sweep(SweepArgs),
    /// Train both learners over the same seeds and print the report's comparison, measured.
    Compare(CompareArgs),
    /// Success rate of saved models as one disturbance grows.
    Robustness(RobustnessArgs),
    /// Draw a saved model's greedy policy as a heatmap over theta and theta_dot (SVG).
    PlotPolicy(PlotPolicyArgs),
    /// Measure throughput.
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Debug, Args)]
pub struct TrainQArgs {
    /// TOML config (missing keys take the report's best settings).
    #[arg(long, default_value = "configs/qlearning.toml")]
    pub config: PathBuf,
    /// Seed for start states and exploration.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Where to write the Q-table (JSON).
    #[arg(long, default_value = "q-table.json")]
    pub out: PathBuf,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct TrainDqnArgs {
    /// TOML config (missing keys take the project's defaults) [default: configs/dqn.toml].
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Seed for weights, start states, exploration and replay sampling.
    #[arg(long, default_value_t = 0, conflicts_with = "seeds")]
    pub seed: u64,
    /// Train every seed of START..END in parallel and summarise them.
    #[arg(long, conflicts_with = "resume")]
    pub seeds: Option<SeedRange>,
    /// Output folder: best/, last/ and metrics.jsonl (with --seeds, one seed-N/ each).
    #[arg(long, default_value = "runs/dqn")]
    pub out: PathBuf,
    /// Continue the run saved in this folder (its config and seed are used).
    #[arg(long, conflicts_with = "config")]
    pub resume: Option<PathBuf>,
    /// Tensor backend, overriding the config's: flex or ndarray.
    #[arg(long)]
    pub backend: Option<Backend>,
    /// Threads for --seeds (default: all available cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Environment-step budget, overriding the config's total_timesteps.
    #[arg(long)]
    pub total_timesteps: Option<u64>,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct EvaluateArgs {
    /// A Q-table file or a DQN checkpoint (folder or its metadata file).
    #[arg(long)]
    pub model: PathBuf,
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
    /// Frames per second of --render (50 is real time; 0 draws as fast as possible).
    #[arg(long, default_value_t = 50.0)]
    pub fps: f64,
    /// Write the episode seeded SEED as an animated GIF to this file.
    #[arg(long, value_name = "FILE.gif")]
    pub animate: Option<PathBuf>,
    /// Every how many steps --animate draws a frame.
    #[arg(long, default_value_t = 2)]
    pub frame_every: usize,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
}

/// Disturbances of an evaluation: random pushes, observation noise, changed physics.
#[derive(Debug, Clone, Args)]
pub struct DisturbanceArgs {
    /// Chance per step of a random push on the cart, 0 to 1 (with --push-force).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub push_probability: f64,
    /// Force of each push in newtons, in a random direction (with --push-probability).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub push_force: f64,
    /// Standard deviation of Gaussian noise on each observed value: X,X_DOT,THETA,THETA_DOT.
    #[arg(
        long,
        value_delimiter = ',',
        value_name = "SX,SXD,ST,STD",
        conflicts_with = "obs_noise_scale",
        allow_negative_numbers = true
    )]
    pub obs_noise: Option<Vec<f64>>,
    /// Observation noise as a multiple of 2.4 m, 0.5 m/s, 24 degrees, 50 degrees/s.
    #[arg(long, value_name = "SCALE", allow_negative_numbers = true)]
    pub obs_noise_scale: Option<f64>,
    /// Half the pole's length in metres (Gymnasium's `length`, default 0.5).
    #[arg(long, allow_negative_numbers = true)]
    pub length: Option<f64>,
    /// Pole mass in kg (default 0.1).
    #[arg(long, allow_negative_numbers = true)]
    pub masspole: Option<f64>,
    /// Cart mass in kg (default 1.0).
    #[arg(long, allow_negative_numbers = true)]
    pub masscart: Option<f64>,
    /// Force of one action in newtons (default 10).
    #[arg(long, allow_negative_numbers = true)]
    pub force_mag: Option<f64>,
}

impl DisturbanceArgs {
    /// The pushes and noise, checked.
    fn disturbance(&self) -> Result<Disturbance> {
        let obs_noise_std = match (&self.obs_noise, self.obs_noise_scale) {
            (Some(v), _) => <[f64; 4]>::try_from(v.as_slice()).map_err(|_| {
                anyhow::anyhow!(
                    "--obs-noise takes 4 comma-separated standard deviations (x, x_dot, theta, theta_dot), got {}",
                    v.len()
                )
            })?,
            (None, Some(scale)) => Disturbance::scaled_noise(scale)?,
            (None, None) => [0.0; 4],
        };
        let d = Disturbance {
            push_probability: self.push_probability,
            push_force: self.push_force,
            obs_noise_std,
        };
        d.validate()?;
        Ok(d)
    }

    /// Pushes need both a probability and a force; say so rather than silently not pushing.
    fn check_pushes(&self) -> Result<()> {
        let (p, f) = (self.push_probability, self.push_force);
        anyhow::ensure!(
            (p == 0.0) == (f == 0.0),
            "pushes need both --push-probability and --push-force (got probability {p}, force {f} N)"
        );
        Ok(())
    }

    /// The physics changes.
    fn physics(&self) -> PhysicsChange {
        PhysicsChange {
            length: self.length,
            masspole: self.masspole,
            masscart: self.masscart,
            force_mag: self.force_mag,
        }
    }
}

#[derive(Debug, Args)]
pub struct CompareArgs {
    /// Seeds to train both learners at, START..END.
    #[arg(long, default_value = "0..10")]
    pub seeds: SeedRange,
    /// Tabular config (default: the report's best settings).
    #[arg(long, default_value = "configs/qlearning.toml")]
    pub q_config: PathBuf,
    /// DQN config.
    #[arg(long, default_value = "configs/dqn.toml")]
    pub dqn_config: PathBuf,
    /// Where the trained models go (q-learning/seed-N.json, dqn/seed-N/).
    #[arg(long, default_value = "runs/compare")]
    pub out: PathBuf,
    /// Greedy evaluation episodes per trained model.
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// Evaluation episode i starts as reset(seed = EVAL_SEED + i).
    #[arg(long, default_value_t = 1_000_000)]
    pub eval_seed: u64,
    #[command(flatten)]
    pub disturbance: DisturbanceArgs,
    /// Also write learning curves (return per episode, mean and band across seeds) as SVG.
    #[arg(long, value_name = "FILE.svg")]
    pub plot: Option<PathBuf>,
    /// Threads (default: all available cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print one JSON object instead of a markdown table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct RobustnessArgs {
    /// A Q-table file or DQN checkpoint; repeat for several models.
    #[arg(long, required = true)]
    pub model: Vec<PathBuf>,
    /// A name for each model, in order (default: the file or folder name).
    #[arg(long)]
    pub label: Vec<String>,
    /// What to vary: push-force, push-probability, obs-noise-scale, length, masspole, masscart,
    /// force-mag.
    #[arg(long)]
    pub vary: Factor,
    /// The levels, comma-separated (newtons, probabilities, noise scales, metres, kg).
    #[arg(
        long,
        value_delimiter = ',',
        required = true,
        allow_negative_numbers = true
    )]
    pub levels: Vec<f64>,
    /// Greedy episodes per model and level.
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// Episode i starts as reset(seed = SEED + i), at every level.
    #[arg(long, default_value_t = 1_000_000)]
    pub seed: u64,
    /// Disturbances held fixed while --vary changes (e.g. --push-probability with push-force).
    #[command(flatten)]
    pub disturbance: DisturbanceArgs,
    /// Also write the curves as SVG.
    #[arg(long, value_name = "FILE.svg")]
    pub plot: Option<PathBuf>,
    /// Print one JSON object instead of a markdown table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct PlotPolicyArgs {
    /// A Q-table file or DQN checkpoint.
    #[arg(long)]
    pub model: PathBuf,
    /// The SVG file to write.
    #[arg(long, value_name = "FILE.svg")]
    pub out: PathBuf,
    /// Grid cells along each axis.
    #[arg(long, default_value_t = 80)]
    pub cells: usize,
}

#[derive(Debug, Args)]
pub struct SweepArgs {
    /// Sweep file (see configs/sweep-*.toml).
    pub file: PathBuf,
    /// Seeds, START..END, overriding the file's.
    #[arg(long)]
    pub seeds: Option<SeedRange>,
    /// Threads (default: all available cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print one JSON object instead of a markdown table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Environment steps per second: one environment on one core, and batched on all cores.
    Env(BenchEnvArgs),
    /// Time of one gradient step and one greedy action, for 4-24-24-2, 4-64-64-2 (the default) and 4-256-256-2, per backend.
    Train(BenchTrainArgs),
}

#[derive(Debug, Args)]
pub struct BenchTrainArgs {
    /// Timed repetitions of each operation.
    #[arg(long, default_value_t = 2000)]
    pub iters: u32,
    /// Minibatch size for the gradient step.
    #[arg(long, default_value_t = 64)]
    pub batch_size: usize,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchEnvArgs {
    /// Steps for the single-environment measurement.
    #[arg(long, default_value_t = 50_000_000)]
    pub steps: u64,
    /// Lanes in each thread's batched environment.
    #[arg(long, default_value_t = 256)]
    pub lanes: usize,
    /// Threads for the batched measurement (default: all available cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Seed for start states and random actions.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::TrainQ(args) => train_q(args),
        Command::TrainDqn(args) => train_dqn(args),
        Command::Evaluate(args) => evaluate(args),
        Command::Sweep(args) => run_sweep(args),
        Command::Compare(args) => compare(args),
        Command::Robustness(args) => robustness(args),
        Command::PlotPolicy(args) => plot_policy(args),
        Command::Bench(BenchCommand::Env(args)) => bench_env(args),
        Command::Bench(BenchCommand::Train(args)) => bench_train(args),
    }
}

fn print_json(value: &impl serde::Serialize) -> Result<()> {
    println!(
        "{}",
        serde_json::to_string_pretty(value).context("serialising results")?
    );
    Ok(())
}

fn progress_bar(len: u64, template: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(len),
        indicatif::ProgressDrawTarget::stderr(),
    );
    let style = indicatif::ProgressStyle::with_template(template)
        .expect("progress templates are constant and valid")
        .progress_chars("=> ");
    bar.set_style(style);
    bar
}

fn load_q_config(path: &Path) -> Result<QConfig> {
    let config: QConfig = config::load_toml(path)?;
    config
        .validate()
        .with_context(|| format!("config '{}'", path.display()))?;
    Ok(config)
}

fn train_q(args: TrainQArgs) -> Result<()> {
    let config = load_q_config(&args.config)?;
    let bar = progress_bar(config.max_episodes, "{bar:30} episode {pos}/{len} {msg}");
    let (table, result) = tabular::train(&config, args.seed, |e| {
        bar.set_position(e.episode + 1);
        if e.episode % 16 == 0 {
            bar.set_message(format!(
                "length {} streak {} epsilon {:.3}",
                e.length, e.streak, e.exploration
            ));
        }
    })?;
    bar.finish_and_clear();
    let file = QTableFile::new(args.seed, config, result, table);
    file.save(&args.out)?;
    let r = &file.result;
    if args.json {
        let mut out = serde_json::to_value(r).context("serialising results")?;
        out["seed"] = args.seed.into();
        out["out"] = args.out.display().to_string().into();
        out.as_object_mut().map(|o| o.remove("episode_lengths"));
        return print_json(&out);
    }
    match r.solved_after_episodes {
        Some(e) => println!(
            "solved after {e} episodes ({} steps) in {:.1} ms; best Q {:.4}",
            r.steps,
            r.wall_seconds * 1e3,
            r.best_q
        ),
        None => println!(
            "not solved in {} episodes ({} steps, {:.1} ms); best Q {:.4}",
            r.episodes,
            r.steps,
            r.wall_seconds * 1e3,
            r.best_q
        ),
    }
    println!("saved Q-table to '{}'", args.out.display());
    Ok(())
}

fn load_dqn_config(args: &TrainDqnArgs) -> Result<DqnConfig> {
    let path = args
        .config
        .clone()
        .unwrap_or_else(|| PathBuf::from("configs/dqn.toml"));
    let mut config: DqnConfig = config::load_toml(&path)?;
    if let Some(b) = args.backend {
        config.backend = b;
    }
    if let Some(t) = args.total_timesteps {
        config.total_timesteps = t;
    }
    config
        .validate()
        .map_err(|e| anyhow::anyhow!("config '{}': {e}", path.display()))?;
    Ok(config)
}

fn dqn_bar(total: u64) -> indicatif::ProgressBar {
    progress_bar(total, "{bar:30} step {pos}/{len} {msg}")
}

fn show_progress(bar: &indicatif::ProgressBar, p: &Progress) {
    bar.set_position(p.env_steps);
    bar.set_message(format!(
        "ep {} return {:.0} (mean {:.1}) eps {:.3} loss {:.4} {:.0} steps/s{}",
        p.episodes,
        p.episode_return,
        p.recent_mean_return,
        p.epsilon,
        p.loss,
        p.steps_per_sec,
        p.last_eval_mean
            .map_or(String::new(), |m| format!(" eval {m:.1}"))
    ));
}

fn train_dqn(args: TrainDqnArgs) -> Result<()> {
    if let Some(seeds) = args.seeds {
        return train_dqn_seeds(&args, seeds);
    }
    static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
    ctrlc::set_handler(|| STOP.store(true, std::sync::atomic::Ordering::Relaxed))
        .context("installing the Ctrl-C handler")?;
    let stop = &STOP;
    let options = TrainOptions {
        out: Some(args.resume.clone().unwrap_or_else(|| args.out.clone())),
        stop: Some(stop),
    };
    let (config, report) = match &args.resume {
        Some(dir) => {
            anyhow::ensure!(
                args.backend.is_none() && args.total_timesteps.is_none(),
                "--resume continues the saved config; drop --backend and --total-timesteps"
            );
            let bar = dqn_bar(0);
            let result = dqn_train::resume(dir, &options, &mut |p| {
                bar.set_length(p.total_timesteps);
                show_progress(&bar, p)
            });
            bar.finish_and_clear();
            result?
        }
        None => {
            let config = load_dqn_config(&args)?;
            eprintln!(
                "train-dqn: seed {} backend {} {}",
                args.seed,
                config.backend.name(),
                serde_json::to_string(&config)?
            );
            let bar = dqn_bar(config.total_timesteps);
            let result = dqn_train::train(&config, args.seed, &options, &mut |p| {
                show_progress(&bar, p)
            });
            bar.finish_and_clear();
            (config, result?)
        }
    };
    if args.json {
        return print_json(&report);
    }
    print_train_report(&config, &report);
    Ok(())
}

fn print_train_report(config: &DqnConfig, r: &TrainReport) {
    let c = r.counters;
    match &r.solved_at {
        Some(e) => println!(
            "solved: evaluation mean {:.1} >= {} after {} environment steps, {} gradient steps, {:.2} s",
            e.mean, config.eval_threshold, e.env_steps, e.gradient_steps, e.wall_seconds
        ),
        None if r.interrupted => println!("interrupted after {} environment steps", c.env_steps),
        None => println!("not solved within {} environment steps", c.env_steps),
    }
    if let Some(b) = &r.best {
        println!(
            "best evaluation: mean {:.1} std {:.1} min {} max {} at step {}",
            b.mean, b.std, b.min, b.max, b.env_steps
        );
    }
    println!(
        "{} episodes, {} gradient steps, {:.2} s, {:.0} environment steps/s",
        c.episodes, c.gradient_steps, r.wall_seconds, r.steps_per_sec
    );
    if let Some(out) = &r.out {
        println!(
            "checkpoints in '{}' (best/, last/); resume with --resume {}",
            out.display(),
            out.display()
        );
    }
}

fn train_dqn_seeds(args: &TrainDqnArgs, seeds: SeedRange) -> Result<()> {
    let config = load_dqn_config(args)?;
    let threads = args.threads.unwrap_or_else(available_threads);
    anyhow::ensure!(threads > 0, "--threads must be at least 1");
    let bar = progress_bar(seeds.len() as u64, "{bar:30} seed {pos}/{len} {msg}");
    let summary = cartpole_rl::dqn::train::train_seeds(&config, seeds, threads, &args.out, &|r| {
        bar.inc(1);
        bar.set_message(format!("seed {} solved {}", r.seed, r.solved));
    })?;
    bar.finish_and_clear();
    if args.json {
        return print_json(&summary);
    }
    print!("{}", summary.markdown());
    Ok(())
}

fn evaluate(args: EvaluateArgs) -> Result<()> {
    anyhow::ensure!(args.episodes > 0, "--episodes must be at least 1");
    anyhow::ensure!(
        args.fps.is_finite() && args.fps >= 0.0,
        "--fps must be a number of at least 0"
    );
    anyhow::ensure!(args.frame_every > 0, "--frame-every must be at least 1");
    args.disturbance.check_pushes()?;
    let disturbance = args.disturbance.disturbance()?;
    let mut model = checkpoint::load_model(&args.model)?;
    let params = args.disturbance.physics().apply(model.params)?;
    if args.render || args.animate.is_some() {
        let t = eval::rollout(model.policy.as_mut(), params, &disturbance, args.seed);
        if let Some(path) = &args.animate {
            plot::episode_gif(path, &params, &t, args.frame_every)?;
            eprintln!(
                "wrote '{}': episode seeded {}, {} steps",
                path.display(),
                args.seed,
                t.actions.len()
            );
        }
        if args.render {
            animate_in_terminal(&params, &t, args.fps)?;
        }
    }
    let summary = eval::evaluate(
        model.policy.as_mut(),
        params,
        &disturbance,
        args.episodes,
        args.seed,
    );
    print_eval(&summary, model.kind.name(), &disturbance, &args)
}

/// Draws every step of an episode, redrawing in place on a terminal.
fn animate_in_terminal(params: &Params, t: &eval::Trajectory, fps: f64) -> Result<()> {
    use std::io::{IsTerminal as _, Write as _};
    let mut stdout = std::io::stdout().lock();
    let terminal = stdout.is_terminal();
    let pause = (fps > 0.0).then(|| std::time::Duration::from_secs_f64(1.0 / fps));
    for (k, state) in t.states.iter().enumerate() {
        let push = k.checked_sub(1).map_or(0.0, |i| t.pushes[i]);
        let frame = render::frame(params, state, k as u32, push);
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
        "episode {}: {} steps",
        match t.status {
            cartpole_rl::env::Status::Truncated => "reached the step limit",
            _ => "terminated",
        },
        t.actions.len()
    )?;
    Ok(())
}

fn print_eval(s: &EvalSummary, what: &str, d: &Disturbance, args: &EvaluateArgs) -> Result<()> {
    if args.json {
        let mut out = serde_json::to_value(s).context("serialising results")?;
        out["model"] = args.model.display().to_string().into();
        out["kind"] = what.into();
        out["seed"] = args.seed.into();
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
        "{what} '{}', {} greedy episodes from seed {} ({}{changed}):",
        args.model.display(),
        s.episodes,
        args.seed,
        d.describe()
    );
    println!(
        "  mean {:.2}  std {:.2}  min {}  max {}  reaching the limit {:.1}%",
        s.mean,
        s.std,
        s.min,
        s.max,
        100.0 * s.share_reaching_limit
    );
    Ok(())
}

fn compare(args: CompareArgs) -> Result<()> {
    anyhow::ensure!(args.episodes > 0, "--episodes must be at least 1");
    args.disturbance.check_pushes()?;
    let disturbance = args.disturbance.disturbance()?;
    let threads = args.threads.unwrap_or_else(available_threads);
    anyhow::ensure!(threads > 0, "--threads must be at least 1");
    let q = load_q_config(&args.q_config)?;
    let dqn: DqnConfig = config::load_toml(&args.dqn_config)?;
    dqn.validate()
        .map_err(|e| anyhow::anyhow!("config '{}': {e}", args.dqn_config.display()))?;
    if let Some(path) = &args.plot {
        // Fail before training, not after.
        plot::check_folder(path)?;
    }
    let spec = comparison::CompareSpec {
        physics: args.disturbance.physics(),
        q,
        dqn,
        seeds: args.seeds,
        threads,
        episodes: args.episodes,
        eval_seed: args.eval_seed,
        disturbance,
        out: args.out.clone(),
    };
    let bar = progress_bar(
        2 * args.seeds.len() as u64,
        "{bar:30} run {pos}/{len} {msg}",
    );
    let report = comparison::run(&spec, &|learner, seed| {
        bar.inc(1);
        bar.set_message(format!("{learner} seed {seed}"));
    })?;
    bar.finish_and_clear();
    if let Some(path) = &args.plot {
        let panels: Vec<plot::LearningPanel> = report
            .learners
            .iter()
            .map(|l| plot::LearningPanel {
                title: l.learner.clone(),
                runs: l.seeds.iter().map(|r| r.episode_returns.clone()).collect(),
            })
            .collect();
        plot::learning_curves(path, &panels)?;
        eprintln!("wrote learning curves to '{}'", path.display());
    }
    if args.json {
        return print_json(&report);
    }
    print!("{}", report.markdown());
    println!("\nmodels saved under '{}'", args.out.display());
    Ok(())
}

fn robustness(args: RobustnessArgs) -> Result<()> {
    anyhow::ensure!(args.episodes > 0, "--episodes must be at least 1");
    anyhow::ensure!(
        args.label.is_empty() || args.label.len() == args.model.len(),
        "give one --label per --model ({} labels for {} models), or none",
        args.label.len(),
        args.model.len()
    );
    if let Some(path) = &args.plot {
        plot::check_folder(path)?;
    }
    let disturbance = args.disturbance.disturbance()?;
    let mut models = Vec::new();
    for (i, path) in args.model.iter().enumerate() {
        let label = args
            .label
            .get(i)
            .cloned()
            .unwrap_or_else(|| model_label(path));
        models.push((label, checkpoint::load_model(path)?));
    }
    let report = robust::run(
        &mut models,
        args.vary,
        &args.levels,
        disturbance,
        args.disturbance.physics(),
        args.episodes,
        args.seed,
    )?;
    if let Some(path) = &args.plot {
        plot::robustness_curves(path, &report)?;
        eprintln!("wrote robustness curves to '{}'", path.display());
    }
    if args.json {
        return print_json(&report);
    }
    print!("{}", report.markdown());
    Ok(())
}

/// A short name for a model path: its file stem, or for a checkpoint folder named best/last,
/// the run folder's name with it.
fn model_label(path: &Path) -> String {
    let name = |p: &Path| {
        p.file_stem().map_or_else(
            || p.display().to_string(),
            |s| s.to_string_lossy().into_owned(),
        )
    };
    match path.file_name().and_then(|n| n.to_str()) {
        Some("best" | "last" | "checkpoint.json") => path
            .parent()
            .map_or_else(|| name(path), |p| format!("{}/{}", name(p), name(path))),
        _ => name(path),
    }
}

fn plot_policy(args: PlotPolicyArgs) -> Result<()> {
    anyhow::ensure!(
        (2..=400).contains(&args.cells),
        "--cells must be between 2 and 400"
    );
    let mut model = checkpoint::load_model(&args.model)?;
    let title = format!(
        "{} greedy policy: {}",
        model.kind.name(),
        model_label(&args.model)
    );
    plot::policy_heatmap(
        &args.out,
        model.policy.as_mut(),
        &model.params,
        &title,
        args.cells,
    )?;
    println!("wrote '{}'", args.out.display());
    Ok(())
}

fn run_sweep(args: SweepArgs) -> Result<()> {
    let mut sweep = Sweep::load(&args.file)?;
    if let Some(seeds) = args.seeds {
        sweep.seeds = seeds;
    }
    let threads = args.threads.unwrap_or_else(available_threads);
    anyhow::ensure!(threads > 0, "--threads must be at least 1");
    let total = (sweep.variants.len() * sweep.seeds.len()) as u64;
    let bar = progress_bar(total, "{bar:30} run {pos}/{len}");
    let report = sweep::run(&sweep, threads, |_| bar.inc(1));
    bar.finish_and_clear();
    if args.json {
        return print_json(&report);
    }
    print!("{}", report.markdown());
    Ok(())
}

fn available_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

fn bench_env(args: BenchEnvArgs) -> Result<()> {
    anyhow::ensure!(args.steps > 0, "--steps must be at least 1");
    anyhow::ensure!(args.lanes > 0, "--lanes must be at least 1");
    let threads = args.threads.unwrap_or_else(available_threads);
    anyhow::ensure!(threads > 0, "--threads must be at least 1");
    let params = Params::default();
    eprintln!(
        "bench env: {} single steps, {threads} threads x {} lanes",
        args.steps, args.lanes
    );
    let single = bench::env_single(params, args.steps, args.seed);
    let steps_per_lane = (args.steps / args.lanes as u64).max(1);
    let batched = bench::env_batched(params, threads, args.lanes, steps_per_lane, args.seed);
    if args.json {
        let out = serde_json::json!({
            "single": single,
            "batched": batched,
            "threads": threads,
            "lanes_per_thread": args.lanes,
            "reference_gymnasium_single_steps_per_sec": bench::GYMNASIUM_SINGLE_STEPS_PER_SEC,
            "reference_gymnasium_vector_steps_per_sec": bench::GYMNASIUM_VECTOR_STEPS_PER_SEC,
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&out).context("serialising results")?
        );
    } else {
        println!("| environment | steps | seconds | steps/s | Gymnasium 1.4 reference |");
        println!("|---|---:|---:|---:|---:|");
        println!(
            "| single, 1 core | {} | {:.3} | {} | {} (single env) |",
            single.steps,
            single.seconds,
            si(single.steps_per_sec),
            si(bench::GYMNASIUM_SINGLE_STEPS_PER_SEC)
        );
        println!(
            "| batched, {threads} threads x {} lanes | {} | {:.3} | {} | {} (vector, 256 envs) |",
            args.lanes,
            batched.steps,
            batched.seconds,
            si(batched.steps_per_sec),
            si(bench::GYMNASIUM_VECTOR_STEPS_PER_SEC)
        );
    }
    Ok(())
}

fn bench_train(args: BenchTrainArgs) -> Result<()> {
    anyhow::ensure!(args.iters > 0, "--iters must be at least 1");
    let mut rows = Vec::new();
    for hidden in [vec![24, 24], vec![64, 64], vec![256, 256]] {
        for backend in Backend::ALL {
            let mut config = DqnConfig {
                backend,
                batch_size: args.batch_size,
                ..DqnConfig::default()
            };
            config.network.hidden = hidden.clone();
            eprintln!("bench train: {:?} on {}", hidden, backend.name());
            let t = dqn_train::time_steps(&config, args.iters)?;
            rows.push(serde_json::json!({
                "network": format!("4-{}-2", hidden.iter().map(|h| h.to_string()).collect::<Vec<_>>().join("-")),
                "backend": backend.name(),
                "batch_size": args.batch_size,
                "gradient_step_us": t.gradient_step_us,
                "greedy_action_us": t.greedy_action_us,
            }));
        }
    }
    if args.json {
        return print_json(&serde_json::json!({ "iters": args.iters, "rows": rows }));
    }
    println!(
        "| network | backend | gradient step (batch {}) | greedy action (1 state) |",
        args.batch_size
    );
    println!("|---|---|---:|---:|");
    for r in &rows {
        println!(
            "| {} | {} | {:.1} us | {:.2} us |",
            r["network"].as_str().unwrap_or_default(),
            r["backend"].as_str().unwrap_or_default(),
            r["gradient_step_us"].as_f64().unwrap_or(f64::NAN),
            r["greedy_action_us"].as_f64().unwrap_or(f64::NAN)
        );
    }
    Ok(())
}

/// A rate with an SI suffix: 35.2 M, 166 k.
fn si(value: f64) -> String {
    if value >= 1e6 {
        format!("{:.1} M", value / 1e6)
    } else if value >= 1e3 {
        format!("{:.0} k", value / 1e3)
    } else {
        format!("{value:.0}")
    }
}
