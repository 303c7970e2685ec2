//! The command line: clap definitions, and their conversion into library calls.
//!
//! Every command that prints results takes `--json` and then prints one JSON object on stdout
//! with the same figures; progress and logs go to stderr.

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};

use std::path::{Path, PathBuf};

use cartpole_rl::eval::disturb::{Disturbance, PhysicsChange};
use cartpole_rl::eval::{self, EvalSummary};
use cartpole_rl::experiments::compare as comparison;
use cartpole_rl::experiments::robustness::{self as robust, Factor};
use cartpole_rl::experiments::shard::{self, Shard};
use cartpole_rl::experiments::sweep::{self, Sweep};
use cartpole_rl::learners::dqn::config::{Backend, DqnConfig};
use cartpole_rl::learners::dqn::history;
use cartpole_rl::learners::dqn::train::{self as dqn_train, Progress, TrainOptions, TrainReport};
use cartpole_rl::learners::tabular::{self, QConfig, QTableFile};
use cartpole_rl::learners::{self, Learner, LoadedModel};
use cartpole_rl::report::{plot, render};
use cartpole_rl::stats::SeedRange;
use cartpole_rl::store::output;
use cartpole_rl::tasks::{Status, Task};
use cartpole_rl::{bench, config};

/// Learn the classic-control tasks (CartPole-v1, Acrobot-v1, MountainCar-v0, the cart-pole
/// swing-up), each exact to its reference, with tabular Q-learning and a Burn DQN.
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
    /// Run a saved model's greedy policy on its task and summarise the returns.
    Evaluate(EvaluateArgs),
    /// Run a grid of configurations over many seeds in parallel and print a markdown table.
    Sweep(SweepArgs),
    /// Print the table of a sweep recorded in a results folder (by shards, say), as `sweep`
    /// prints it.
    SweepReport(SweepReportArgs),
    /// Train both learners over the same seeds and print the report's comparison, measured.
    Compare(CompareArgs),
    /// Success rate of saved models as one disturbance grows.
    Robustness(RobustnessArgs),
    /// Draw a saved model's greedy policy as a map over two observed values (SVG or PNG).
    PlotPolicy(PlotPolicyArgs),
    /// Draw a DQN training run's learning curve from its folder: returns, evaluations, epsilon
    /// and loss against environment steps; for a --seeds folder, median and band across seeds.
    PlotRun(PlotRunArgs),
    /// Measure throughput.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// The configs built into the binary (the files under configs/): list them, or print one
    /// to start a new config from.
    #[command(subcommand)]
    Config(ConfigCommand),
}

#[derive(Debug, Subcommand)]
pub enum ConfigCommand {
    /// Every built-in config with its first comment line.
    List,
    /// Print a built-in config exactly as shipped (redirect it into a file to edit it).
    Show {
        /// Its name, as `config list` prints it (dqn, qlearning-acrobot, sweep-dqn-tuning, ...).
        name: String,
    },
}

/// The `--env` help, shared by every command that trains.
const ENV_HELP: &str = "The task: cartpole, acrobot, mountain-car or cartpole-swingup [default: the config's, and without --config cartpole]";

#[derive(Debug, Args)]
pub struct TrainQArgs {
    /// TOML config (missing keys take the report's best settings) [default:
    /// configs/qlearning.toml, or configs/qlearning-ENV.toml with --env].
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[arg(long, help = ENV_HELP)]
    pub env: Option<Task>,
    /// Seed for start states and exploration.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Where to write the Q-table (JSON).
    #[arg(long, default_value = "q-table.json")]
    pub out: PathBuf,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
    /// Replace an earlier result at the output path (by default an existing result is refused).
    #[arg(long)]
    pub overwrite: bool,
}

#[derive(Debug, Args)]
pub struct TrainDqnArgs {
    /// TOML config (missing keys take the project's defaults) [default: configs/dqn.toml, or
    /// configs/dqn-ENV.toml with --env].
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[arg(long, help = ENV_HELP, conflicts_with = "resume")]
    pub env: Option<Task>,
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
    /// Seeds per population with --seeds: each population trains its seeds as one stacked
    /// network on one thread [default: the seeds split evenly over the threads]. 1 trains every
    /// seed separately, as builds before populations did; the results are the same.
    #[arg(long, requires = "seeds")]
    pub population: Option<usize>,
    /// Environment-step budget, overriding the config's total_timesteps; with --resume, the
    /// saved run's new budget.
    #[arg(long)]
    pub total_timesteps: Option<u64>,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
    /// Replace an earlier result at the output path (by default an existing result is refused).
    #[arg(long)]
    pub overwrite: bool,
}

#[derive(Debug, Args)]
pub struct EvaluateArgs {
    /// A Q-table file or a DQN checkpoint (folder or its metadata file); the task is the one it
    /// was trained on.
    #[arg(long)]
    pub model: PathBuf,
    /// The task to evaluate on; it must be the model's own (default: the model's).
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
    /// Chance per step of a random push on the cart, 0 to 1 (with --push-force; CartPole and
    /// the swing-up).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub push_probability: f64,
    /// Force of each push in newtons, in a random direction (with --push-probability).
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

fn parse_param(s: &str) -> Result<(String, f64), String> {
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
    fn disturbance(&self, task: &Task) -> Result<Disturbance> {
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
    fn check_pushes(&self) -> Result<()> {
        let (p, f) = (self.push_probability, self.push_force);
        anyhow::ensure!(
            (p == 0.0) == (f == 0.0),
            "pushes need both --push-probability and --push-force (got probability {p}, force {f} N)"
        );
        Ok(())
    }

    /// The physics changes, in the order of the flags' help.
    fn physics(&self) -> PhysicsChange {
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

#[derive(Debug, Args)]
pub struct CompareArgs {
    /// Seeds to train both learners at, START..END.
    #[arg(long, default_value = "0..10")]
    pub seeds: SeedRange,
    #[arg(long, help = ENV_HELP)]
    pub env: Option<Task>,
    /// Tabular config [default: configs/qlearning.toml, or configs/qlearning-ENV.toml].
    #[arg(long)]
    pub q_config: Option<PathBuf>,
    /// DQN config [default: configs/dqn.toml, or configs/dqn-ENV.toml].
    #[arg(long)]
    pub dqn_config: Option<PathBuf>,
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
    /// Also write learning curves (return per episode, mean and band across seeds), as SVG or
    /// PNG by the file's extension.
    #[arg(long, value_name = "FILE.svg|FILE.png")]
    pub plot: Option<PathBuf>,
    /// Threads (default: all available cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print one JSON object instead of a markdown table.
    #[arg(long)]
    pub json: bool,
    /// Replace an earlier result at the output path (by default an existing result is refused).
    #[arg(long)]
    pub overwrite: bool,
}

#[derive(Debug, Args)]
pub struct RobustnessArgs {
    /// A Q-table file or DQN checkpoint; repeat for several models.
    #[arg(long, required = true)]
    pub model: Vec<PathBuf>,
    /// A name for each model, in order (default: the file or folder name).
    #[arg(long)]
    pub label: Vec<String>,
    /// What to vary: push-force, push-probability, obs-noise-scale, torque-noise, or any
    /// parameter of the models' task (length, masspole, masscart, force-mag, link_mass_2, ...).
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
    /// Also write the curves, as SVG or PNG by the file's extension.
    #[arg(long, value_name = "FILE.svg|FILE.png")]
    pub plot: Option<PathBuf>,
    /// Print one JSON object instead of a markdown table.
    #[arg(long)]
    pub json: bool,
    /// Replace an earlier result at the output path (by default an existing result is refused).
    #[arg(long)]
    pub overwrite: bool,
}

#[derive(Debug, Args)]
pub struct PlotPolicyArgs {
    /// A Q-table file or DQN checkpoint.
    #[arg(long)]
    pub model: PathBuf,
    /// The file to write, SVG or PNG by its extension.
    #[arg(long, value_name = "FILE.svg|FILE.png")]
    pub out: PathBuf,
    /// Grid cells along each axis.
    #[arg(long, default_value_t = 80)]
    pub cells: usize,
    /// The observed value on the x axis, by name (default: the task's; CartPole: theta).
    #[arg(long)]
    pub x: Option<String>,
    /// The observed value on the y axis, by name (default: the task's; CartPole: theta_dot).
    #[arg(long)]
    pub y: Option<String>,
    /// Replace an earlier result at the output path (by default an existing result is refused).
    #[arg(long)]
    pub overwrite: bool,
}

#[derive(Debug, Args)]
pub struct PlotRunArgs {
    /// The --out folder of `train-dqn` (best/, last/, metrics.jsonl), or of `train-dqn --seeds`
    /// (seed-N/ folders).
    pub dir: PathBuf,
    /// The file to write, SVG or PNG by its extension.
    #[arg(long, value_name = "FILE.svg|FILE.png")]
    pub out: PathBuf,
    /// The plot's title [default: the task and the folder's name].
    #[arg(long)]
    pub title: Option<String>,
    /// Replace an earlier result at the output path (by default an existing result is refused).
    #[arg(long)]
    pub overwrite: bool,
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
    /// Train only the K-th of N shares of the runs (1 <= K <= N; needs --results), e.g. one
    /// task of a Slurm job array: scripts/slurm/sweep-array.sh.
    #[arg(long, value_name = "K/N", requires = "results")]
    pub shard: Option<Shard>,
    /// Record each finished run in this folder and skip runs recorded there already, so an
    /// interrupted run or shard is simply started again; `cartpole sweep-report DIR` prints
    /// the table once every run is recorded.
    #[arg(long, value_name = "DIR")]
    pub results: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct SweepReportArgs {
    /// The results folder of `cartpole sweep FILE --results DIR` (all shards finished).
    pub dir: PathBuf,
    /// Print one JSON object instead of a markdown table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Environment steps per second of every task (or --env's): one environment on one core,
    /// and batched on all cores.
    Env(BenchEnvArgs),
    /// Time per seed of one gradient step and one greedy action in populations of 1, 10 and 100 seeds, for 4-24-24-2 (the default), 4-64-64-2 and 4-256-256-2, per backend.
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
    /// Only this task [default: every task].
    #[arg(long)]
    pub env: Option<Task>,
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
        Command::SweepReport(args) => print_sweep_report(&shard::report(&args.dir)?, args.json),
        Command::Compare(args) => compare(args),
        Command::Robustness(args) => robustness(args),
        Command::PlotPolicy(args) => plot_policy(args),
        Command::PlotRun(args) => plot_run(args),
        Command::Bench(BenchCommand::Env(args)) => bench_env(args),
        Command::Bench(BenchCommand::Train(args)) => bench_train(args),
        Command::Config(ConfigCommand::List) => {
            for (name, text) in config::BUILTIN {
                let about = text
                    .lines()
                    .find_map(|l| l.strip_prefix('#'))
                    .map_or("", str::trim);
                println!("{name:<36} {about}");
            }
            Ok(())
        }
        Command::Config(ConfigCommand::Show { name }) => {
            let (_, text) = config::builtin(Path::new(&name)).ok_or_else(|| {
                anyhow::anyhow!(
                    "no built-in config is named '{name}'; the built-in configs are {}",
                    config::builtin_names()
                )
            })?;
            print!("{text}");
            Ok(())
        }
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

/// The config file to read: the one given, or the learner's shipped config for `--env`.
fn config_path(given: Option<&Path>, kind: Learner, env: Option<&Task>) -> PathBuf {
    given.map_or_else(|| kind.default_config(env), Path::to_path_buf)
}

/// Refuses a config whose task is not the one `--env` names.
fn check_env(config_task: &Task, env: Option<&Task>, path: &Path, kind: Learner) -> Result<()> {
    if let Some(env) = env {
        anyhow::ensure!(
            env.name() == config_task.name(),
            "config '{}' trains on {} but --env says {}; drop --env, or use a config of {} (such as {})",
            path.display(),
            config_task.name(),
            env.name(),
            env.name(),
            kind.default_config(Some(env)).display()
        );
    }
    Ok(())
}

fn load_q_config(path: &Path, env: Option<&Task>) -> Result<QConfig> {
    let config: QConfig = config::load_toml(path)?;
    check_env(&config.env, env, path, Learner::QLearning)?;
    config
        .validate()
        .with_context(|| format!("config '{}'", path.display()))?;
    Ok(config)
}

fn train_q(args: TrainQArgs) -> Result<()> {
    let path = config_path(
        args.config.as_deref(),
        Learner::QLearning,
        args.env.as_ref(),
    );
    let config = load_q_config(&path, args.env.as_ref())?;
    output::check_file(&args.out, args.overwrite)?;
    let bar = progress_bar(config.max_episodes, "{bar:30} episode {pos}/{len} {msg}");
    let (table, result) = tabular::train(&config, args.seed, |e| {
        bar.set_position(e.episode + 1);
        if e.episode % 16 == 0 {
            bar.set_message(format!(
                "return {:.0} streak {} epsilon {:.3}",
                e.episode_return, e.streak, e.exploration
            ));
        }
    })?;
    bar.finish_and_clear();
    let file = QTableFile::new(args.seed, config, result, table);
    // Checked again after training: another command may have written the file meanwhile.
    output::check_file(&args.out, args.overwrite)?;
    file.save(&args.out)?;
    let r = &file.result;
    if args.json {
        let mut out = serde_json::to_value(r).context("serialising results")?;
        out["seed"] = args.seed.into();
        out["env"] = file.config.env.name().into();
        out["out"] = args.out.display().to_string().into();
        if let Some(o) = out.as_object_mut() {
            o.remove("episode_lengths");
            o.remove("episode_returns");
        }
        return print_json(&out);
    }
    let env = file.config.env.name();
    match r.solved_after_episodes {
        Some(e) => println!(
            "{env}: solved after {e} episodes ({} steps) in {:.1} ms; best Q {:.4}",
            r.steps,
            r.wall_seconds * 1e3,
            r.best_q
        ),
        None => println!(
            "{env}: not solved in {} episodes ({} steps, {:.1} ms); best Q {:.4}",
            r.episodes,
            r.steps,
            r.wall_seconds * 1e3,
            r.best_q
        ),
    }
    println!("saved Q-table to '{}'", args.out.display());
    Ok(())
}

fn load_dqn_file(path: &Path, env: Option<&Task>) -> Result<DqnConfig> {
    let config: DqnConfig = config::load_toml(path)?;
    check_env(&config.env, env, path, Learner::Dqn)?;
    Ok(config)
}

fn load_dqn_config(args: &TrainDqnArgs) -> Result<DqnConfig> {
    let path = config_path(args.config.as_deref(), Learner::Dqn, args.env.as_ref());
    let mut config = load_dqn_file(&path, args.env.as_ref())?;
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
    anyhow::ensure!(
        args.population.is_none() || args.seeds.is_some(),
        "--population sets the seeds per population of a --seeds run; give --seeds START..END or drop it"
    );
    anyhow::ensure!(
        args.population != Some(0),
        "--population must be at least 1"
    );
    if let Some(seeds) = args.seeds {
        return train_dqn_seeds(&args, seeds);
    }
    static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
    ctrlc::set_handler(|| STOP.store(true, std::sync::atomic::Ordering::Relaxed))
        .context("installing the Ctrl-C handler")?;
    let stop = &STOP;
    // A fresh run's config is checked before its folder is made.
    let config = match &args.resume {
        Some(_) => None,
        None => Some(load_dqn_config(&args)?),
    };
    let out = args.resume.clone().unwrap_or_else(|| args.out.clone());
    let _lock = lock_run_folder(&out)?;
    if args.resume.is_none() {
        output::check_folder(&out, args.overwrite)?;
    }
    let options = TrainOptions {
        out: Some(out),
        stop: Some(stop),
    };
    let (config, report) = match &args.resume {
        Some(dir) => {
            anyhow::ensure!(
                args.backend.is_none() && !args.overwrite,
                "--resume continues the saved run; drop --backend and --overwrite"
            );
            let bar = dqn_bar(0);
            let result = dqn_train::resume(dir, args.total_timesteps, &options, &mut |p| {
                bar.set_length(p.total_timesteps);
                show_progress(&bar, p)
            });
            bar.finish_and_clear();
            result?
        }
        None => {
            let config = config.expect("loaded above for a fresh run");
            eprintln!(
                "train-dqn: {} seed {} backend {} {}",
                config.env.name(),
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
    let env = config.env.name();
    match (&r.solved_at, config.solved_threshold()) {
        (Some(e), Some(threshold)) => println!(
            "{env}: solved: evaluation mean {:.1} >= {threshold} after {} environment steps, {} gradient steps, {:.2} s",
            e.mean, e.env_steps, e.gradient_steps, e.wall_seconds
        ),
        _ if r.interrupted => {
            println!("{env}: interrupted after {} environment steps", c.env_steps)
        }
        (_, None) => println!(
            "{env}: trained for {} environment steps (the task has no reward threshold, so the whole budget is used)",
            c.env_steps
        ),
        _ => println!("{env}: not solved within {} environment steps", c.env_steps),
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

/// Checks before any work that a plot can be written to `path`: its folder, its format, and
/// no earlier result there unless `--overwrite`.
fn check_plot_out(path: &Path, overwrite: bool) -> Result<()> {
    plot::check_output(path)?;
    output::check_file(path, overwrite)?;
    Ok(())
}

/// Takes a training folder's lock, saying so when it takes over a killed run's.
fn lock_run_folder(dir: &Path) -> Result<output::RunLock> {
    Ok(output::lock(dir, &mut |m| eprintln!("{m}"))?)
}

fn train_dqn_seeds(args: &TrainDqnArgs, seeds: SeedRange) -> Result<()> {
    let config = load_dqn_config(args)?;
    let threads = args.threads.unwrap_or_else(available_threads);
    anyhow::ensure!(threads > 0, "--threads must be at least 1");
    let _lock = lock_run_folder(&args.out)?;
    output::check_folder(&args.out, args.overwrite)?;
    let bar = progress_bar(seeds.len() as u64, "{bar:30} seed {pos}/{len} {msg}");
    let solved = std::sync::atomic::AtomicUsize::new(0);
    let total = seeds.len();
    let summary =
        dqn_train::train_seeds(&config, seeds, threads, args.population, &args.out, &|r| {
            use std::sync::atomic::Ordering::Relaxed;
            let solved = solved.fetch_add(usize::from(r.solved), Relaxed) + usize::from(r.solved);
            bar.inc(1);
            let finished = bar.position() as usize;
            bar.set_message(format!(
                "solved {solved}, running {}",
                total.saturating_sub(finished)
            ));
        })?;
    bar.finish_and_clear();
    if args.json {
        return print_json(&summary);
    }
    print!("{}", summary.markdown());
    Ok(())
}

/// A model and the task it is evaluated on: its own (which `env`, if given, must name), with the
/// physics changes made.
fn model_and_task(
    path: &Path,
    env: Option<&Task>,
    d: &DisturbanceArgs,
) -> Result<(LoadedModel, Task)> {
    let model = learners::load_model(path)?;
    if let Some(env) = env {
        model.check_task(env, path)?;
    }
    let task = d.physics().apply(&model.task)?;
    Ok((model, task))
}

fn evaluate(args: EvaluateArgs) -> Result<()> {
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
                format!("{}, {}", task.name(), disturbance.describe())
            } else {
                format!("{}, {}; {physics}", task.name(), disturbance.describe())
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
fn animate_in_terminal(t: &eval::Trajectory, fps: f64) -> Result<()> {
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

fn print_eval(
    s: &EvalSummary,
    model: &LoadedModel,
    task: &Task,
    d: &Disturbance,
    args: &EvaluateArgs,
) -> Result<()> {
    let what = model.kind.name();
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
        d.describe()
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

fn compare(args: CompareArgs) -> Result<()> {
    anyhow::ensure!(args.episodes > 0, "--episodes must be at least 1");
    args.disturbance.check_pushes()?;
    let threads = args.threads.unwrap_or_else(available_threads);
    anyhow::ensure!(threads > 0, "--threads must be at least 1");
    let env = args.env.as_ref();
    let q_path = config_path(args.q_config.as_deref(), Learner::QLearning, env);
    let q = load_q_config(&q_path, env)?;
    let dqn_path = config_path(args.dqn_config.as_deref(), Learner::Dqn, env);
    let dqn = load_dqn_file(&dqn_path, env)?;
    dqn.validate()
        .map_err(|e| anyhow::anyhow!("config '{}': {e}", dqn_path.display()))?;
    let evaluated = args.disturbance.physics().apply(&q.env)?;
    let disturbance = args.disturbance.disturbance(&evaluated)?;
    if let Some(path) = &args.plot {
        // Fail before training, not after.
        check_plot_out(path, args.overwrite)?;
    }
    let _lock = lock_run_folder(&args.out)?;
    output::check_folder(&args.out, args.overwrite)?;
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
        check_plot_out(path, args.overwrite)?;
    }
    args.disturbance.check_pushes()?;
    let mut models = Vec::new();
    for (i, path) in args.model.iter().enumerate() {
        let label = args
            .label
            .get(i)
            .cloned()
            .unwrap_or_else(|| model_label(path));
        models.push((label, learners::load_model(path)?));
    }
    let first = models[0].1.task;
    if let Some((label, m)) = models.iter().find(|(_, m)| m.task.name() != first.name()) {
        anyhow::bail!(
            "model '{label}' was trained on {} but the first on {}; compare models of one task",
            m.task.name(),
            first.name()
        );
    }
    let disturbance = args.disturbance.disturbance(&first)?;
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
    check_plot_out(&args.out, args.overwrite)?;
    let mut model = learners::load_model(&args.model)?;
    let task = model.task;
    let names = task.obs_names();
    let index = |flag: &str, name: &Option<String>, default: usize| -> Result<usize> {
        match name {
            None => Ok(default),
            Some(n) => names.iter().position(|x| x == n).ok_or_else(|| {
                anyhow::anyhow!(
                    "--{flag} {n}: {} observes {}; name one of them",
                    task.name(),
                    names.join(", ")
                )
            }),
        }
    };
    let (dx, dy) = task.plot_axes();
    let (x, y) = (index("x", &args.x, dx)?, index("y", &args.y, dy)?);
    anyhow::ensure!(
        x != y,
        "--x and --y name the same value; draw two different ones"
    );
    let map = plot::PolicyMap::of(&task, x, y);
    let title = format!(
        "{} greedy policy on {}: {}",
        model.kind.name(),
        task.name(),
        model_label(&args.model)
    );
    plot::policy_heatmap(
        &args.out,
        model.policy.as_mut(),
        &task,
        &map,
        &title,
        args.cells,
    )?;
    println!("wrote '{}'", args.out.display());
    Ok(())
}

fn plot_run(args: PlotRunArgs) -> Result<()> {
    check_plot_out(&args.out, args.overwrite)?;
    let runs = history::read_runs(&args.dir)?;
    let title = args.title.clone().unwrap_or_else(|| {
        let task = runs.iter().find_map(|r| r.task.as_deref()).unwrap_or("DQN");
        format!("{task}: {}", model_label(&args.dir))
    });
    plot::run_curves(&args.out, &runs, &title)?;
    println!(
        "wrote '{}': {} run{} from '{}'",
        args.out.display(),
        runs.len(),
        if runs.len() == 1 { "" } else { "s" },
        args.dir.display()
    );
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
    let Some(dir) = args.results else {
        let bar = progress_bar(total, "{bar:30} run {pos}/{len}");
        let report = sweep::run(&sweep, threads, |_| bar.inc(1));
        bar.finish_and_clear();
        return print_sweep_report(&report, args.json);
    };
    let shard = args.shard.unwrap_or(Shard::WHOLE);
    let mine = (0..total as usize).filter(|&i| shard.owns(i)).count() as u64;
    let bar = progress_bar(mine, "{bar:30} run {pos}/{len} of this shard");
    let done = shard::run_shard(&sweep, &args.file, shard, &dir, threads, |_| bar.inc(1));
    bar.finish_and_clear();
    let done = done?;
    eprintln!(
        "shard {shard}: trained {} runs, skipped {} recorded before, {:.2} s; '{}' records {} of the sweep's {} runs",
        done.log.trained,
        done.log.skipped,
        done.log.finished - done.log.started,
        dir.display(),
        done.recorded,
        done.total
    );
    if done.recorded < done.total {
        if args.json {
            return print_json(&serde_json::json!({
                "shard": done.log,
                "recorded": done.recorded,
                "total": done.total,
            }));
        }
        println!(
            "{} of {} runs recorded in '{}'; when every shard has finished: cartpole sweep-report {}",
            done.recorded,
            done.total,
            dir.display(),
            dir.display()
        );
        return Ok(());
    }
    print_sweep_report(&shard::report(&dir)?, args.json)
}

fn print_sweep_report(report: &sweep::SweepReport, json: bool) -> Result<()> {
    if json {
        return print_json(report);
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
    let tasks: Vec<Task> = match args.env {
        Some(t) => vec![t],
        None => Task::all_defaults().to_vec(),
    };
    let mut rows = Vec::new();
    for task in &tasks {
        eprintln!(
            "bench env {}: {} single steps, {threads} threads x {} lanes",
            task.name(),
            args.steps,
            args.lanes
        );
        let single = bench::env_single(task, args.steps, args.seed);
        let steps_per_lane = (args.steps / args.lanes as u64).max(1);
        let batched = bench::env_batched(task, threads, args.lanes, steps_per_lane, args.seed);
        rows.push((task, single, batched));
    }
    if args.json {
        let out: Vec<serde_json::Value> = rows
            .iter()
            .map(|(task, single, batched)| {
                serde_json::json!({
                    "env": task.name(),
                    "single": single,
                    "batched": batched,
                    "threads": threads,
                    "lanes_per_thread": args.lanes,
                    "reference": task.reference(),
                    "reference_single_steps_per_sec": bench::reference_single_steps_per_sec(task),
                })
            })
            .collect();
        return print_json(&serde_json::json!({ "rows": out }));
    }
    println!(
        "| task | single, 1 core | batched, {threads} threads x {} lanes | reference, single env |",
        args.lanes
    );
    println!("|---|---:|---:|---:|");
    for (task, single, batched) in &rows {
        println!(
            "| {} | {} | {} | {} ({}) |",
            task.name(),
            si(single.steps_per_sec),
            si(batched.steps_per_sec),
            si(bench::reference_single_steps_per_sec(task)),
            task.reference()
        );
    }
    println!(
        "\nsteps per second; Gymnasium's vectorised CartPole (256 envs) does {} on this machine kind",
        si(bench::GYMNASIUM_VECTOR_STEPS_PER_SEC)
    );
    Ok(())
}

fn bench_train(args: BenchTrainArgs) -> Result<()> {
    anyhow::ensure!(args.iters > 0, "--iters must be at least 1");
    let mut rows = Vec::new();
    for hidden in [vec![24, 24], vec![64, 64], vec![256, 256]] {
        for backend in Backend::ALL {
            for seeds in [1, 10, 100] {
                let mut config = DqnConfig {
                    backend,
                    batch_size: args.batch_size,
                    ..DqnConfig::default()
                };
                config.network.hidden = hidden.clone();
                // About the same work per row: fewer repetitions of bigger populations.
                let iters = (args.iters / seeds as u32).max(10);
                eprintln!(
                    "bench train: {:?} on {}, population of {seeds}",
                    hidden,
                    backend.name()
                );
                let t = dqn_train::time_steps(&config, iters, seeds)?;
                rows.push(serde_json::json!({
                    "network": format!("4-{}-2", hidden.iter().map(|h| h.to_string()).collect::<Vec<_>>().join("-")),
                    "backend": backend.name(),
                    "seeds": seeds,
                    "iters": iters,
                    "batch_size": args.batch_size,
                    "gradient_step_us": t.gradient_step_us,
                    "greedy_action_us": t.greedy_action_us,
                }));
            }
        }
    }
    if args.json {
        return print_json(&serde_json::json!({ "iters": args.iters, "rows": rows }));
    }
    println!(
        "| network | backend | seeds | gradient step per seed (batch {}) | greedy action per seed |",
        args.batch_size
    );
    println!("|---|---|---:|---:|---:|");
    for r in &rows {
        println!(
            "| {} | {} | {} | {:.1} us | {:.2} us |",
            r["network"].as_str().unwrap_or_default(),
            r["backend"].as_str().unwrap_or_default(),
            r["seeds"].as_u64().unwrap_or_default(),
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
