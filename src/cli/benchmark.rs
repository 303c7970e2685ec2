//! `benchmark`: every learner over the task family, with rliable's statistics.

use anyhow::Result;
use clap::Args;

use std::path::PathBuf;

use cartpole_rl::eval::disturb::PhysicsChange;
use cartpole_rl::experiments::benchmark::{self, DEFAULT_SEEDS};
use cartpole_rl::experiments::shard::Shard;
use cartpole_rl::learners::Learner;
use cartpole_rl::report::{plot, tables};
use cartpole_rl::stats::SeedRange;
use cartpole_rl::tasks::Task;

use super::{available_threads, check_plot_out, print_json, progress_bar};

#[derive(Debug, Args)]
pub struct BenchmarkArgs {
    /// Seeds of every task and learner, START..END (the default is apart from every seed a
    /// shipped config was chosen or judged on).
    #[arg(long, default_value = DEFAULT_SEEDS)]
    pub seeds: SeedRange,
    /// Tasks, comma-separated [default: cartpole, acrobot, mountain-car, cartpole-swingup].
    #[arg(long, value_delimiter = ',', value_name = "TASK,...")]
    pub tasks: Vec<Task>,
    /// Learners, comma-separated, each with its shipped config per task: q-learning, dqn, ppo,
    /// a2c, reinforce, sac, td3 [default: q-learning, dqn, ppo].
    #[arg(long, value_delimiter = ',', value_name = "LEARNER,...", value_parser = parse_learner)]
    pub learners: Vec<Learner>,
    /// Threads (default: all available cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Record each finished run in this folder (a sweep's results folder per task and learner,
    /// DIR/TASK-LEARNER/) and skip runs recorded there already, so an interrupted benchmark or
    /// shard is simply started again.
    #[arg(long, value_name = "DIR")]
    pub results: Option<PathBuf>,
    /// Train only the K-th of N shares of every task and learner's runs (needs --results);
    /// the benchmark prints its report once every share is recorded.
    #[arg(long, value_name = "K/N", requires = "results")]
    pub shard: Option<Shard>,
    /// Write the plots into this folder, each as SVG and PNG: aggregates (interval estimates
    /// and performance profiles) and sample-efficiency.
    #[arg(long, value_name = "DIR")]
    pub plots: Option<PathBuf>,
    /// Replace plots written before (by default an existing plot is refused).
    #[arg(long)]
    pub overwrite: bool,
    /// Another learner's runs on the same tasks and seeds, put beside ours in every table and
    /// plot (repeatable): a scores file, as `scripts/sb3_peers.py --benchmark-scores FILE` writes
    /// for Stable-Baselines3's DQN, PPO or A2C.
    #[arg(long, value_name = "FILE")]
    pub scores: Vec<PathBuf>,
    /// Also score every run's model on its task with this parameter changed, NAME=VALUE
    /// (repeatable), on the same episodes: max_episode_steps=10000 asks whether the models keep
    /// the pole up on 10,000-step episodes. A table of its own; the other scores are unchanged.
    #[arg(long = "param", value_name = "NAME=VALUE", value_parser = super::evaluate::parse_param)]
    pub params: Vec<(String, f64)>,
    /// Print one JSON object instead of markdown tables.
    #[arg(long)]
    pub json: bool,
}

/// The learner of the benchmark's with this name (`q-learning`, `dqn`, `ppo`), or an error that
/// names them.
fn parse_learner(name: &str) -> Result<Learner, String> {
    benchmark::LEARNERS
        .into_iter()
        .find(|l| l.name() == name)
        .ok_or_else(|| {
            let names: Vec<&str> = benchmark::LEARNERS.iter().map(|l| l.name()).collect();
            format!(
                "unknown learner '{name}': the benchmark's learners are {} (by default {}, which have a shipped config for every default task)",
                names.join(", "),
                benchmark::DEFAULT_LEARNERS.map(|l| l.name()).join(", ")
            )
        })
}

/// The plots' file names, without extension.
const PLOTS: [&str; 2] = ["aggregates", "sample-efficiency"];

pub(super) fn benchmark(args: BenchmarkArgs) -> Result<()> {
    let start = std::time::Instant::now();
    let threads = args.threads.unwrap_or_else(available_threads);
    anyhow::ensure!(threads > 0, "--threads must be at least 1");
    let tasks = if args.tasks.is_empty() {
        Task::benchmark_defaults().to_vec()
    } else {
        args.tasks.clone()
    };
    let plots: Vec<PathBuf> = match &args.plots {
        Some(dir) => PLOTS
            .iter()
            .flat_map(|name| ["svg", "png"].map(|ext| dir.join(format!("{name}.{ext}"))))
            .collect(),
        None => Vec::new(),
    };
    // Fail before training, not after.
    for path in &plots {
        check_plot_out(path, args.overwrite)?;
    }
    let score_on = PhysicsChange(args.params.clone());
    let learners = if args.learners.is_empty() {
        benchmark::DEFAULT_LEARNERS.to_vec()
    } else {
        args.learners.clone()
    };
    let cells = benchmark::cells(args.seeds, &tasks, &learners, &score_on)?;
    let imported = args
        .scores
        .iter()
        .map(|path| {
            benchmark::ScoresFile::load(path, args.seeds, &tasks)
                .map(|file| benchmark::Row::imported(&file, path, args.seeds, &tasks))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let total = (cells.len() * args.seeds.len()) as u64;
    let shard = args.shard.unwrap_or(Shard::WHOLE);
    let bar = progress_bar(total, "{bar:30} run {pos}/{len} {msg}");
    let trained = benchmark::train(
        &cells,
        threads,
        args.results.as_deref().map(|d| (d, shard)),
        &|cell, run| {
            bar.inc(1);
            bar.set_message(format!(
                "{} on {}, seed {}",
                cell.learner.label(),
                cell.task.name(),
                run.seed
            ));
        },
    );
    bar.finish_and_clear();
    let runs = match trained? {
        benchmark::Trained::All(runs) => runs,
        benchmark::Trained::Partly { recorded, total } => {
            let dir = args
                .results
                .as_deref()
                .expect("only a results folder is incomplete");
            if args.json {
                return print_json(&serde_json::json!({
                    "shard": shard.to_string(),
                    "recorded": recorded,
                    "total": total,
                }));
            }
            println!(
                "shard {shard}: '{}' records {recorded} of the benchmark's {total} runs; when every shard has finished, run `cartpole benchmark --results {}` (without --shard) for the report",
                dir.display(),
                dir.display()
            );
            return Ok(());
        }
    };
    let mut rows: Vec<benchmark::Row> = cells
        .iter()
        .zip(runs)
        .map(|(c, outcomes)| benchmark::Row::of(c, outcomes))
        .collect();
    rows.extend(imported.into_iter().flatten());
    let report = benchmark::summarize(
        rows,
        args.seeds,
        score_on,
        threads,
        start.elapsed().as_secs_f64(),
    );
    if let Some(dir) = &args.plots {
        let title = format!(
            "{} tasks, {} seeds each: normalised scores",
            report.normalisation.len(),
            args.seeds.len()
        );
        for ext in ["svg", "png"] {
            plot::aggregate_views(
                &dir.join(format!("aggregates.{ext}")),
                &report.views(),
                &title,
            )?;
            plot::sample_efficiency(
                &dir.join(format!("sample-efficiency.{ext}")),
                &report.curves,
                "IQM of the normalised evaluation return with its 95% interval",
            )?;
        }
        eprintln!(
            "wrote {} into '{}'",
            plots
                .iter()
                .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
                .collect::<Vec<_>>()
                .join(", "),
            dir.display()
        );
    }
    if args.json {
        return print_json(&report);
    }
    print!("{}", tables::benchmark(&report));
    Ok(())
}
