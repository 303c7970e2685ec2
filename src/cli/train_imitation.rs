//! `train-imitation`: behaviour cloning or DAgger from any saved model or controller.

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use cartpole_rl::learners::configs::ConfigSource;
use cartpole_rl::learners::imitation::ImitationConfig;
use cartpole_rl::learners::imitation::train::{self as imitation, ImitationReport};
use cartpole_rl::report::tables;
use cartpole_rl::stats::SeedRange;

use super::{available_threads, claim_run_folder, print_json, progress_bar};

/// The method a shipped config runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MethodName {
    /// DAgger: configs/dagger.toml.
    Dagger,
    /// Behaviour cloning: configs/bc.toml.
    Bc,
}

#[derive(Debug, Args)]
pub struct TrainImitationArgs {
    /// TOML config; its [method] table says which method runs [default: configs/dagger.toml,
    /// or configs/bc.toml with --method bc].
    #[arg(long, conflicts_with = "method")]
    pub config: Option<PathBuf>,
    /// The shipped config to run: dagger or bc.
    #[arg(long, value_enum)]
    pub method: Option<MethodName>,
    /// The expert, overriding the config's: any saved model or controller of the config's task
    /// (models/lqr-cartpole.json, a DQN run folder, a Q-table).
    #[arg(long)]
    pub expert: Option<PathBuf>,
    /// Seed for the start network, the episodes and the minibatches.
    #[arg(long, default_value_t = 0, conflicts_with = "seeds")]
    pub seed: u64,
    /// Train every seed of START..END, in populations, and summarise them.
    #[arg(long)]
    pub seeds: Option<SeedRange>,
    /// Output folder: best/, last/ (checkpoints every model command reads), metrics.jsonl (one
    /// line per iteration) and config.toml; with --seeds, one seed-N/ each.
    #[arg(long, default_value = "runs/imitation")]
    pub out: PathBuf,
    /// Threads for --seeds (default: all available cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Seeds per population with --seeds: each population trains its seeds as one stacked
    /// network on one thread [default: the seeds split evenly over the threads]. 1 trains every
    /// seed alone; a seed's results are the same either way.
    #[arg(long, requires = "seeds")]
    pub population: Option<usize>,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
    /// Replace an earlier result at the output path (by default an existing result is refused).
    #[arg(long)]
    pub overwrite: bool,
}

fn load_config(args: &TrainImitationArgs) -> Result<ImitationConfig> {
    let path = args.config.clone().unwrap_or_else(|| {
        PathBuf::from(match args.method {
            Some(MethodName::Bc) => "configs/bc.toml",
            _ => "configs/dagger.toml",
        })
    });
    let source = ConfigSource {
        path,
        table: None,
        overrides: None,
    };
    let mut config: ImitationConfig = source.read()?;
    if let Some(expert) = &args.expert {
        config.expert = expert.clone();
    }
    source.validate_imitation(&config)?;
    imitation::load_expert(&config)?;
    Ok(config)
}

pub(super) fn train_imitation(args: TrainImitationArgs) -> Result<()> {
    let config = load_config(&args)?;
    let _lock = claim_run_folder(&args.out, args.overwrite)?;
    let method = config.method.name();
    let budget = config.labels_per_iteration * config.iterations;
    if let Some(seeds) = args.seeds {
        let threads = args.threads.unwrap_or_else(available_threads);
        anyhow::ensure!(threads > 0, "--threads must be at least 1");
        anyhow::ensure!(
            args.population != Some(0),
            "--population must be at least 1"
        );
        eprintln!(
            "{method} on {} from '{}': seeds {}..{} on {threads} threads, up to {budget} expert labels each, into '{}'",
            config.env.name(),
            config.expert.display(),
            seeds.start,
            seeds.end,
            args.out.display()
        );
        let bar = progress_bar(seeds.len() as u64, "{bar:30} seed {pos}/{len} {msg}");
        let solved = AtomicUsize::new(0);
        let summary =
            imitation::train_seeds(&config, seeds, threads, args.population, &args.out, &|r| {
                let solved = solved.fetch_add(usize::from(r.solved), Ordering::Relaxed)
                    + usize::from(r.solved);
                bar.inc(1);
                bar.set_message(format!("solved {solved}"));
            })?;
        bar.finish_and_clear();
        if args.json {
            return print_json(&summary);
        }
        print!("{}", tables::imitation_seeds(&summary));
        return Ok(());
    }
    eprintln!(
        "{method} on {} from '{}': seed {}, up to {budget} expert labels, into '{}'",
        config.env.name(),
        config.expert.display(),
        args.seed,
        args.out.display()
    );
    let bar = progress_bar(
        config.iterations as u64,
        "{bar:30} iteration {pos}/{len} {msg}",
    );
    let result = imitation::train(&config, args.seed, Some(&args.out), &mut |i| {
        bar.set_position(i.iteration as u64);
        bar.set_message(format!(
            "labels {} agreement {:.3} eval {:.1}",
            i.labels, i.agreement, i.eval_mean
        ));
    });
    bar.finish_and_clear();
    let report = result.context("training by imitation")?;
    if args.json {
        return print_json(&report);
    }
    print_report(&config, &report, &args.out);
    Ok(())
}

fn print_report(config: &ImitationConfig, r: &ImitationReport, out: &std::path::Path) {
    let env = config.env.name();
    let last = r.iterations.last();
    match (&r.solved_at, config.threshold()) {
        (Some(e), Some(threshold)) => println!(
            "{env}: solved by {}: evaluation mean {:.1} >= {threshold} after {} expert labels ({} iterations)",
            r.method,
            e.mean,
            r.labels_to_solve.unwrap_or_default(),
            r.iterations.len()
        ),
        (_, None) => println!(
            "{env}: {} used {} expert labels (the task has no reward threshold)",
            r.method,
            last.map_or(0, |i| i.labels)
        ),
        _ => println!(
            "{env}: {} did not solve it with {} expert labels",
            r.method,
            last.map_or(0, |i| i.labels)
        ),
    }
    println!(
        "expert '{}': evaluation mean {:.1} on the same episodes",
        r.expert.display(),
        r.expert_eval_mean
    );
    if let Some(b) = &r.best {
        println!(
            "best evaluation: mean {:.1} std {:.1} min {} max {} with {} labels",
            b.mean, b.std, b.min, b.max, b.env_steps
        );
    }
    println!(
        "{:.2} s; checkpoints in '{}' (best/, last/): cartpole evaluate --model {}",
        r.wall_seconds,
        out.display(),
        out.display()
    );
}
