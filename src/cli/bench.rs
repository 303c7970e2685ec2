//! `bench env`, `bench train` and `bench stats`: throughput of the tasks, of the DQN's hot
//! operations, and of the aggregate estimators' bootstrap.

use anyhow::Result;
use clap::{Args, Subcommand};

use std::path::PathBuf;

use cartpole_rl::learners::Learner;
use cartpole_rl::learners::configs::ConfigSource;
use cartpole_rl::learners::dqn::config::{Backend, DqnConfig};
use cartpole_rl::learners::dqn::timing;
use cartpole_rl::stats::aggregate::{Aggregate, Bootstrap, Scores};
use cartpole_rl::tasks::Task;

use super::{available_threads, print_json};

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Environment steps per second of every task (or --env's): one environment on one core,
    /// and batched on all cores.
    Env(BenchEnvArgs),
    /// Time per seed of one gradient step and one greedy action in populations of 1, 10 and 100 seeds, for 4-24-24-2 (the default), 4-64-64-2 and 4-256-256-2, per backend.
    Train(BenchTrainArgs),
    /// Seconds for the stratified bootstrap intervals of the four aggregates (mean, median, IQM,
    /// optimality gap), the probability of improvement and a performance profile, on random
    /// scores of RUNS runs x TASKS tasks.
    Stats(BenchStatsArgs),
    /// Where DQN training spends its time: one population each of 1, 10, 50 and 100 seeds (or
    /// --sizes) trained with the config, each phase of the loop in microseconds per seed and
    /// environment step.
    Phases(BenchPhasesArgs),
}

#[derive(Debug, Args)]
pub struct BenchPhasesArgs {
    /// DQN config [default: configs/dqn.toml, or configs/dqn-ENV.toml with --env].
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[arg(long, help = super::ENV_HELP)]
    pub env: Option<Task>,
    /// Seeds per population, comma-separated; a population of N trains seeds 0..N.
    #[arg(long, value_delimiter = ',', default_value = "1,10,50,100")]
    pub sizes: Vec<usize>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct BenchStatsArgs {
    /// Runs (seeds) per task of the random scores.
    #[arg(long, default_value_t = 100)]
    pub runs: usize,
    /// Tasks of the random scores.
    #[arg(long, default_value_t = 4)]
    pub tasks: usize,
    /// Bootstrap repetitions.
    #[arg(long, default_value_t = 50_000)]
    pub reps: usize,
    /// Threads (default: all available cores).
    #[arg(long)]
    pub threads: Option<usize>,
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

pub(super) fn run(command: BenchCommand) -> Result<()> {
    match command {
        BenchCommand::Env(args) => bench_env(args),
        BenchCommand::Train(args) => bench_train(args),
        BenchCommand::Stats(args) => bench_stats(args),
        BenchCommand::Phases(args) => bench_phases(args),
    }
}

pub(super) fn bench_env(args: BenchEnvArgs) -> Result<()> {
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
        let single = cartpole_rl::bench::env_single(task, args.steps, args.seed);
        let steps_per_lane = (args.steps / args.lanes as u64).max(1);
        let batched =
            cartpole_rl::bench::env_batched(task, threads, args.lanes, steps_per_lane, args.seed);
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
                })
            })
            .collect();
        return print_json(&serde_json::json!({ "rows": out }));
    }
    println!(
        "| task | single, 1 core | batched, {threads} threads x {} lanes | reference |",
        args.lanes
    );
    println!("|---|---:|---:|---|");
    for (task, single, batched) in &rows {
        println!(
            "| {} | {} | {} | {} |",
            task.name(),
            si(single.steps_per_sec),
            si(batched.steps_per_sec),
            task.reference()
        );
    }
    println!(
        "\nsteps per second, random actions; the references' own rates on this machine: python3 scripts/reference_step_rates.py"
    );
    Ok(())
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

pub(super) fn bench_train(args: BenchTrainArgs) -> Result<()> {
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
                let t = timing::time_steps(&config, iters, seeds)?;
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

pub(super) fn bench_stats(args: BenchStatsArgs) -> Result<()> {
    anyhow::ensure!(
        args.runs > 0 && args.tasks > 0,
        "--runs and --tasks must be at least 1"
    );
    anyhow::ensure!(args.reps > 0, "--reps must be at least 1");
    let threads = args.threads.unwrap_or_else(available_threads);
    anyhow::ensure!(threads > 0, "--threads must be at least 1");
    let random = |seed| {
        let mut rng = cartpole_rl::rng::seeded(seed);
        let values = (0..args.runs * args.tasks)
            .map(|_| cartpole_rl::rng::uniform(&mut rng, 0.0, 1.2))
            .collect();
        Scores::new(values, args.runs, args.tasks)
    };
    let (x, y) = (random(1)?, random(2)?);
    let bootstrap = Bootstrap {
        reps: args.reps,
        threads,
        ..Bootstrap::default()
    };
    let thresholds: Vec<f64> = (0..=12).map(|k| f64::from(k) / 10.0).collect();
    let time = |f: &dyn Fn()| {
        let start = std::time::Instant::now();
        f();
        start.elapsed().as_secs_f64()
    };
    let rows = [
        (
            "mean, median, IQM and optimality gap",
            time(&|| {
                bootstrap.aggregates(&x, &Aggregate::all(1.0));
            }),
        ),
        (
            "probability of improvement",
            time(&|| {
                bootstrap.improvement(&x, &y);
            }),
        ),
        (
            "performance profile at 13 thresholds",
            time(&|| {
                bootstrap.profile(&x, &thresholds);
            }),
        ),
    ];
    if args.json {
        let out: Vec<serde_json::Value> = rows
            .iter()
            .map(|(what, seconds)| serde_json::json!({ "estimate": what, "seconds": seconds }))
            .collect();
        return print_json(&serde_json::json!({
            "runs": args.runs, "tasks": args.tasks, "reps": args.reps, "threads": threads, "rows": out,
        }));
    }
    println!(
        "| {} runs x {} tasks, {} repetitions, {threads} threads | seconds |",
        args.runs, args.tasks, args.reps
    );
    println!("|---|---:|");
    for (what, seconds) in rows {
        println!("| {what} | {seconds:.3} |");
    }
    Ok(())
}

pub(super) fn bench_phases(args: BenchPhasesArgs) -> Result<()> {
    anyhow::ensure!(
        !args.sizes.is_empty() && args.sizes.iter().all(|&n| n > 0),
        "--sizes must list populations of at least 1 seed"
    );
    let source = ConfigSource::file(Learner::Dqn, args.config.as_deref(), args.env.as_ref());
    let config = source.dqn(args.env.as_ref(), "--env")?;
    source.validate_dqn(&config)?;
    let path = &source.path;
    let mut rows = Vec::new();
    for &n in &args.sizes {
        eprintln!(
            "bench phases: {} seeds of '{}' as one population",
            n,
            path.display()
        );
        let seeds: Vec<u64> = (0..n as u64).collect();
        rows.push(timing::breakdown(&config, &seeds)?);
    }
    if args.json {
        return print_json(&serde_json::json!({ "config": path, "rows": rows }));
    }
    let names = rows[0].phases.named().map(|(name, _)| name);
    println!(
        "| seeds | env steps | wall s | us per seed-step | {} |",
        names.join(" | ")
    );
    println!("|---:|---:|---:|---:|{}", "---:|".repeat(names.len()));
    for r in &rows {
        let per = |s: f64| 1e6 * s / r.env_steps.max(1) as f64;
        let cells: Vec<String> = r
            .phases
            .named()
            .iter()
            .map(|(_, s)| format!("{:.2} ({:.0}%)", per(*s), 100.0 * s / r.wall_seconds))
            .collect();
        println!(
            "| {} | {} | {:.2} | {:.2} | {} |",
            r.seeds,
            r.env_steps,
            r.wall_seconds,
            per(r.wall_seconds),
            cells.join(" | ")
        );
    }
    println!(
        "\nmicroseconds per seed and environment step (share of the wall time); one population on one thread"
    );
    Ok(())
}

/// A rate with an SI suffix: 35.2 M, 166 k.
pub(super) fn si(value: f64) -> String {
    if value >= 1e6 {
        format!("{:.1} M", value / 1e6)
    } else if value >= 1e3 {
        format!("{:.0} k", value / 1e3)
    } else {
        format!("{value:.0}")
    }
}
