//! `train-pg`: policy gradients (PPO, A2C, REINFORCE with a baseline), one seed or many as
//! populations.

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use cartpole_rl::learners::Learner;
use cartpole_rl::learners::configs::ConfigSource;
use cartpole_rl::learners::policy_gradient::PgConfig;
use cartpole_rl::learners::policy_gradient::train::{self, PgReport};
use cartpole_rl::report::tables;
use cartpole_rl::stats::SeedRange;
use cartpole_rl::tasks::Task;

use super::{ENV_HELP, available_threads, claim_run_folder, print_json, progress_bar};

/// The method a shipped config runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MethodName {
    /// Proximal policy optimisation: configs/ppo.toml.
    Ppo,
    /// Advantage actor-critic: configs/a2c.toml.
    A2c,
    /// REINFORCE with a learned baseline: configs/reinforce.toml.
    Reinforce,
    /// Soft actor-critic, on a continuous task only: configs/sac-NAME.toml for --env NAME.
    Sac,
    /// Twin delayed DDPG, on a continuous task only: configs/td3-NAME.toml for --env NAME.
    Td3,
}

#[derive(Debug, Args)]
pub struct TrainPgArgs {
    /// TOML config; its [method] table says which method runs [default: configs/ppo.toml, or
    /// configs/a2c.toml or configs/reinforce.toml with --method; with --env NAME other than
    /// cartpole, configs/METHOD-NAME.toml].
    #[arg(long, conflicts_with = "method")]
    pub config: Option<PathBuf>,
    /// The shipped config to run: ppo, a2c, reinforce, sac or td3.
    #[arg(long, value_enum)]
    pub method: Option<MethodName>,
    #[arg(long, help = ENV_HELP)]
    pub env: Option<Task>,
    /// Seed for the networks, the lanes' episodes, the sampled actions and the minibatches.
    #[arg(long, default_value_t = 0, conflicts_with = "seeds")]
    pub seed: u64,
    /// Train every seed of START..END, in populations, and summarise them.
    #[arg(long)]
    pub seeds: Option<SeedRange>,
    /// Seeds per population with --seeds: each population trains its seeds as one stacked
    /// network on one thread [default: the seeds split evenly over the threads]. 1 trains every
    /// seed alone; a seed's results are the same either way.
    #[arg(long, requires = "seeds")]
    pub population: Option<usize>,
    /// Output folder: best/, last/ (checkpoints evaluate and every model command read),
    /// metrics.jsonl (one line per update) and config.toml; with --seeds, one seed-N/ each.
    #[arg(long, default_value = "runs/pg")]
    pub out: PathBuf,
    /// Continue the run saved in this folder (a train-pg --out folder, or one seed-N/ of a
    /// --seeds run) from its last/ checkpoint, with its own config and seed, exactly as it
    /// would have gone on.
    #[arg(long, conflicts_with_all = ["config", "method", "env", "seeds", "overwrite"])]
    pub resume: Option<PathBuf>,
    /// Threads for --seeds (default: all available cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Environment-step budget, overriding the config's total_timesteps; with --resume, the
    /// run's new budget (more than the steps done).
    #[arg(long)]
    pub total_timesteps: Option<u64>,
    /// Logs besides metrics.jsonl, comma-separated: tensorboard (an event file), csv
    /// (progress.csv), with Stable-Baselines3's PPO and A2C scalar names; with --seeds, in each
    /// seed-N/. A resumed run goes on with the logs it has.
    #[arg(long, value_name = "FORMATS", default_value = "jsonl")]
    pub log: cartpole_rl::learners::logs::Logs,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
    /// Replace an earlier result at the output path (by default an existing result is refused).
    #[arg(long)]
    pub overwrite: bool,
}

fn load_config(args: &TrainPgArgs) -> Result<PgConfig> {
    let learner = match args.method {
        Some(MethodName::A2c) => Learner::A2c,
        Some(MethodName::Reinforce) => Learner::Reinforce,
        Some(MethodName::Sac) => Learner::Sac,
        Some(MethodName::Td3) => Learner::Td3,
        Some(MethodName::Ppo) | None => Learner::Ppo,
    };
    if matches!(learner, Learner::Sac | Learner::Td3) && args.config.is_none() {
        anyhow::ensure!(
            args.env.is_some_and(|t| t.continuous_bounds().is_some()),
            "{} learns a task's continuous action: name one with --env pendulum, mountain-car-continuous or cartpole-swingup (its config is configs/{}-NAME.toml)",
            learner.label(),
            learner.name()
        );
    }
    let path = args
        .config
        .clone()
        .unwrap_or_else(|| learner.default_config(args.env.as_ref()));
    let source = ConfigSource {
        path,
        table: None,
        overrides: None,
    };
    let mut config = source.pg(args.env.as_ref(), "--env")?;
    if let Some(t) = args.total_timesteps {
        config.total_timesteps = t;
    }
    source.validate_pg(&config)?;
    Ok(config)
}

static STOP: AtomicBool = AtomicBool::new(false);

pub(super) fn train_pg(args: TrainPgArgs) -> Result<()> {
    anyhow::ensure!(
        args.population != Some(0),
        "--population must be at least 1"
    );
    if let Some(dir) = &args.resume {
        return resume(&args, dir);
    }
    let config = load_config(&args)?;
    let _lock = claim_run_folder(&args.out, args.overwrite)?;
    ctrlc::set_handler(|| STOP.store(true, Ordering::Relaxed))
        .context("installing the Ctrl-C handler")?;
    let method = config.method.label();
    if let Some(seeds) = args.seeds {
        let threads = args.threads.unwrap_or_else(available_threads);
        anyhow::ensure!(threads > 0, "--threads must be at least 1");
        eprintln!(
            "{method} on {}: seeds {}..{} on {threads} threads, {} lanes each, into '{}'",
            config.env.name(),
            seeds.start,
            seeds.end,
            config.n_envs,
            args.out.display()
        );
        let bar = progress_bar(seeds.len() as u64, "{bar:30} seed {pos}/{len} {msg}");
        let solved = AtomicUsize::new(0);
        let options = cartpole_rl::learners::dqn::seeds::SeedsOptions {
            threads,
            population: args.population,
            out: &args.out,
            logs: args.log,
            stop: Some(&STOP),
        };
        let summary = train::train_seeds(&config, seeds, &options, &|r| {
            let solved =
                solved.fetch_add(usize::from(r.solved), Ordering::Relaxed) + usize::from(r.solved);
            bar.inc(1);
            bar.set_message(format!("solved {solved}"));
        })?;
        bar.finish_and_clear();
        if args.json {
            return print_json(&summary);
        }
        print!("{}", tables::pg_seeds(&summary));
        let interrupted = summary.rows.iter().filter(|r| r.interrupted).count();
        if interrupted > 0 {
            println!(
                "interrupted: {interrupted} seeds stopped early; each resumes with --resume {}",
                args.out.join("seed-N").display()
            );
        }
        return Ok(());
    }
    eprintln!(
        "{method} on {}: seed {}, {} lanes, into '{}'",
        config.env.name(),
        args.seed,
        config.n_envs,
        args.out.display()
    );
    let report = train::train(&config, args.seed, Some(&args.out), args.log, Some(&STOP))?;
    if args.json {
        return print_json(&report);
    }
    print_report(&config, &report, &args.out);
    Ok(())
}

/// `--resume DIR`: the saved run goes on in its own folder.
fn resume(args: &TrainPgArgs, dir: &std::path::Path) -> Result<()> {
    cartpole_rl::learners::policy_gradient::resume::check(dir, args.total_timesteps)?;
    ctrlc::set_handler(|| STOP.store(true, Ordering::Relaxed))
        .context("installing the Ctrl-C handler")?;
    let _lock = super::lock_run_folder(dir)?;
    eprintln!("resuming the run in '{}'", dir.display());
    let (config, report) = cartpole_rl::learners::policy_gradient::resume::resume(
        dir,
        args.total_timesteps,
        args.log,
        Some(&STOP),
    )?;
    if args.json {
        return print_json(&report);
    }
    print_report(&config, &report, dir);
    Ok(())
}

fn print_report(config: &PgConfig, r: &PgReport, out: &std::path::Path) {
    let env = config.env.name();
    let c = r.counters;
    let method = config.method.label();
    match (&r.solved_at, config.threshold()) {
        (Some(e), Some(threshold)) => println!(
            "{env}: solved by {method}: evaluation mean {:.1} >= {threshold} after {} environment steps and {} gradient steps, {:.2} s",
            e.mean, e.env_steps, e.gradient_steps, e.wall_seconds
        ),
        _ if r.interrupted => println!(
            "{env}: interrupted after {} updates, {} environment steps",
            r.updates, c.env_steps
        ),
        (_, None) => println!(
            "{env}: {method} ran {} updates, {} environment steps (the task has no reward threshold, so the whole budget is used)",
            r.updates, c.env_steps
        ),
        _ => println!(
            "{env}: {method} did not solve it within {} environment steps ({} updates)",
            c.env_steps, r.updates
        ),
    }
    if let Some(b) = &r.best {
        println!(
            "best evaluation: mean {:.1} std {:.1} min {} max {} at step {}",
            b.mean, b.std, b.min, b.max, b.env_steps
        );
    }
    println!(
        "{} episodes, {} gradient steps, {:.2} s; checkpoints in '{}' (best/, last/): cartpole evaluate --model {}",
        c.episodes,
        c.gradient_steps,
        r.wall_seconds,
        out.display(),
        out.display()
    );
    if r.interrupted {
        println!("resume with: cartpole train-pg --resume {}", out.display());
    }
}
