//! `train-ga`: neuroevolution, a plain genetic algorithm or CMA-ES, one seed or many.

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use cartpole_rl::learners::configs::ConfigSource;
use cartpole_rl::learners::evolution::EvolutionConfig;
use cartpole_rl::learners::evolution::train::{self, EvolutionReport};
use cartpole_rl::report::tables;
use cartpole_rl::stats::SeedRange;
use cartpole_rl::tasks::Task;

use super::{ENV_HELP, available_threads, claim_run_folder, print_json, progress_bar};

/// The search a shipped config runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MethodName {
    /// A plain genetic algorithm: configs/ga.toml.
    Ga,
    /// CMA-ES: configs/cmaes.toml.
    CmaEs,
}

#[derive(Debug, Args)]
pub struct TrainGaArgs {
    /// TOML config; its [method] table says which search runs [default: configs/ga.toml, or
    /// configs/cmaes.toml with --method cma-es].
    #[arg(long, conflicts_with = "method")]
    pub config: Option<PathBuf>,
    /// The shipped config to run: ga or cma-es.
    #[arg(long, value_enum)]
    pub method: Option<MethodName>,
    #[arg(long, help = ENV_HELP)]
    pub env: Option<Task>,
    /// Seed for the start network, every generation's episodes and the search's draws.
    #[arg(long, default_value_t = 0, conflicts_with = "seeds")]
    pub seed: u64,
    /// Train every seed of START..END in parallel and summarise them.
    #[arg(long)]
    pub seeds: Option<SeedRange>,
    /// Output folder: best/, last/ (checkpoints evaluate and every model command read),
    /// metrics.jsonl (one line per generation) and config.toml; with --seeds, one seed-N/ each.
    #[arg(long, default_value = "runs/ga")]
    pub out: PathBuf,
    /// Threads for --seeds (default: all available cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Environment-step budget, overriding the config's total_timesteps.
    #[arg(long)]
    pub total_timesteps: Option<u64>,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
    /// Replace an earlier result at the output path (by default an existing result is refused).
    #[arg(long)]
    pub overwrite: bool,
}

fn load_config(args: &TrainGaArgs) -> Result<EvolutionConfig> {
    let path = args.config.clone().unwrap_or_else(|| {
        PathBuf::from(match args.method {
            Some(MethodName::CmaEs) => "configs/cmaes.toml",
            _ => "configs/ga.toml",
        })
    });
    let source = ConfigSource {
        path,
        table: None,
        overrides: None,
    };
    let mut config = source.evolution(args.env.as_ref(), "--env")?;
    if let Some(t) = args.total_timesteps {
        config.total_timesteps = t;
    }
    source.validate_evolution(&config)?;
    Ok(config)
}

static STOP: AtomicBool = AtomicBool::new(false);

pub(super) fn train_ga(args: TrainGaArgs) -> Result<()> {
    let config = load_config(&args)?;
    let _lock = claim_run_folder(&args.out, args.overwrite)?;
    ctrlc::set_handler(|| STOP.store(true, Ordering::Relaxed))
        .context("installing the Ctrl-C handler")?;
    let method = config.method.name();
    let genes = cartpole_rl::learners::evolution::genome::Shape::new(
        &config.network,
        &config.env,
        config.normalize_observations,
    )
    .genes();
    if let Some(seeds) = args.seeds {
        let threads = args.threads.unwrap_or_else(available_threads);
        anyhow::ensure!(threads > 0, "--threads must be at least 1");
        eprintln!(
            "{method} on {}: seeds {}..{} on {threads} threads, {} genomes of {genes} weights x {} episodes a generation, into '{}'",
            config.env.name(),
            seeds.start,
            seeds.end,
            config.population,
            config.episodes,
            args.out.display()
        );
        let bar = progress_bar(seeds.len() as u64, "{bar:30} seed {pos}/{len} {msg}");
        let solved = AtomicUsize::new(0);
        let summary = train::train_seeds(&config, seeds, threads, &args.out, Some(&STOP), &|r| {
            let solved =
                solved.fetch_add(usize::from(r.solved), Ordering::Relaxed) + usize::from(r.solved);
            bar.inc(1);
            bar.set_message(format!("solved {solved}"));
        })?;
        bar.finish_and_clear();
        if args.json {
            return print_json(&summary);
        }
        print!("{}", tables::evolution_seeds(&summary));
        return Ok(());
    }
    eprintln!(
        "{method} on {}: seed {}, {} genomes of {genes} weights x {} episodes a generation, into '{}'",
        config.env.name(),
        args.seed,
        config.population,
        config.episodes,
        args.out.display()
    );
    let bar = progress_bar(config.total_timesteps, "{bar:30} step {pos}/{len} {msg}");
    let result = train::train(&config, args.seed, Some(&args.out), Some(&STOP), &mut |g| {
        bar.set_position(g.env_steps);
        bar.set_message(format!(
            "generation {} fitness best {:.1} mean {:.1}{}",
            g.generation,
            g.best_fitness,
            g.mean_fitness,
            g.eval_mean
                .map_or(String::new(), |m| format!(" eval {m:.1}"))
        ));
    });
    bar.finish_and_clear();
    let report = result?;
    if args.json {
        return print_json(&report);
    }
    print_report(&config, &report, &args.out);
    Ok(())
}

fn print_report(config: &EvolutionConfig, r: &EvolutionReport, out: &std::path::Path) {
    let env = config.env.name();
    let c = r.counters;
    match (&r.solved_at, config.threshold()) {
        (Some(e), Some(threshold)) => println!(
            "{env}: solved by {}: evaluation mean {:.1} >= {threshold} after {} generations, {} environment steps, {:.2} s",
            r.method, e.mean, r.generations, e.env_steps, e.wall_seconds
        ),
        _ if r.interrupted => println!(
            "{env}: interrupted after {} generations, {} environment steps",
            r.generations, c.env_steps
        ),
        (_, None) => println!(
            "{env}: {} ran {} generations, {} environment steps (the task has no reward threshold, so the whole budget is used)",
            r.method, r.generations, c.env_steps
        ),
        _ => println!(
            "{env}: {} did not solve it within {} environment steps ({} generations)",
            r.method, c.env_steps, r.generations
        ),
    }
    if let Some(b) = &r.best {
        println!(
            "best evaluation: mean {:.1} std {:.1} min {} max {} at step {}",
            b.mean, b.std, b.min, b.max, b.env_steps
        );
    }
    println!(
        "{} episodes, {:.2} s; checkpoints in '{}' (best/, last/): cartpole evaluate --model {}",
        c.episodes,
        r.wall_seconds,
        out.display(),
        out.display()
    );
}
