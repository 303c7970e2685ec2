//! The command line: clap definitions, and their conversion into library calls.
//!
//! Every command that prints results takes `--json` and then prints one JSON object on stdout
//! with the same figures; progress and logs go to stderr.

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};

use std::path::{Path, PathBuf};

use cartpole_rl::checkpoint::{self, ModelKind, QTableFile};
use cartpole_rl::dqn::config::{Backend, DqnConfig};
use cartpole_rl::dqn::train::{self as dqn_train, Progress, TrainOptions, TrainReport};
use cartpole_rl::dqn::{GreedyPolicy, checkpoint as dqn_checkpoint};
use cartpole_rl::env::Params;
use cartpole_rl::eval::{self, EvalSummary};
use cartpole_rl::sweep::{self, SeedRange, Sweep};
use cartpole_rl::tabular::{self, QConfig};
use cartpole_rl::{bench, config};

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
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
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
    /// Time of one gradient step and one greedy action, for 4-24-24-2 and 4-256-256-2, per backend.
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
    let (summary, what) = match checkpoint::detect(&args.model)? {
        ModelKind::QTable => {
            let mut file = QTableFile::load(&args.model)?;
            let params = file.config.env;
            (
                eval::evaluate(&mut file.table, params, args.episodes, args.seed),
                "Q-table",
            )
        }
        ModelKind::Dqn => {
            let device = Backend::Flex.device();
            let loaded = dqn_checkpoint::load(&args.model, &device)?;
            let params = loaded.metadata.config.env;
            let mut policy = GreedyPolicy {
                network: loaded.network,
                device,
            };
            (
                eval::evaluate(&mut policy, params, args.episodes, args.seed),
                "DQN",
            )
        }
    };
    print_eval(&summary, what, &args)
}

fn print_eval(s: &EvalSummary, what: &str, args: &EvaluateArgs) -> Result<()> {
    if args.json {
        let mut out = serde_json::to_value(s).context("serialising results")?;
        out["model"] = args.model.display().to_string().into();
        out["kind"] = what.into();
        out["seed"] = args.seed.into();
        return print_json(&out);
    }
    println!(
        "{what} '{}', {} greedy episodes from seed {}:",
        args.model.display(),
        s.episodes,
        args.seed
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
    for hidden in [vec![24, 24], vec![256, 256]] {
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
