//! `train-q` and `train-dqn` (one seed, a resumed run, or many seeds with `--seeds`).

use anyhow::{Context, Result};
use clap::Args;

use std::path::PathBuf;

use cartpole_rl::learners::Learner;
use cartpole_rl::learners::configs::ConfigSource;
use cartpole_rl::learners::dqn::config::{Backend, DqnConfig};
use cartpole_rl::learners::dqn::run_folder::Progress;
use cartpole_rl::learners::dqn::train::{self as dqn_train, TrainOptions, TrainReport};
use cartpole_rl::learners::dqn::{resume, seeds};
use cartpole_rl::learners::logs::Logs;
use cartpole_rl::learners::tabular::{self, QTableFile};
use cartpole_rl::report::tables;
use cartpole_rl::stats::SeedRange;
use cartpole_rl::store::output;
use cartpole_rl::tasks::Task;

use super::{
    ENV_HELP, available_threads, claim_run_folder, lock_run_folder, print_json, progress_bar,
};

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
    /// Logs of the run's episodes, comma-separated: tensorboard (an event file), csv
    /// (progress.csv), with Stable-Baselines3's scalar names, written in the folder named by
    /// --out without its extension (q-table.json: q-table/).
    #[arg(long, value_name = "FORMATS", default_value = "jsonl")]
    pub log: Logs,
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
    /// seed separately; the results are the same.
    #[arg(long, requires = "seeds")]
    pub population: Option<usize>,
    /// Environment-step budget, overriding the config's total_timesteps; with --resume, the
    /// saved run's new budget.
    #[arg(long)]
    pub total_timesteps: Option<u64>,
    /// Overriding the config's stop_when_solved: false trains on to the budget after the run is
    /// solved (the model it reports stays the solved one), to see whether learning stays solved.
    #[arg(long, value_name = "BOOL")]
    pub stop_when_solved: Option<bool>,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
    /// Also print the run's full config (every key, as the run folder's config.toml holds it)
    /// before training.
    #[arg(long, short)]
    pub verbose: bool,
    /// Replace an earlier result at the output path (by default an existing result is refused).
    #[arg(long)]
    pub overwrite: bool,
    /// Logs besides metrics.jsonl, comma-separated: tensorboard (event files for `tensorboard
    /// --logdir OUT`), csv (progress.csv), with Stable-Baselines3's scalar names; one of each
    /// per run folder. A resumed run goes on with the logs it has.
    #[arg(long, value_name = "FORMATS", default_value = "jsonl")]
    pub log: Logs,
}

/// The line that says where a run's logs go, if it writes more than metrics.jsonl.
pub(super) fn announce_logs(logs: Logs, out: &std::path::Path) {
    if logs != Logs::NONE {
        eprintln!(
            "  logs: {} (tensorboard --logdir '{}')",
            logs.files().join(", "),
            out.display()
        );
    }
}

/// The first lines of a DQN training: what trains, where, and the settings that matter most;
/// with `verbose`, every key as TOML.
fn announce(
    config: &DqnConfig,
    who: &str,
    out: &std::path::Path,
    logs: Logs,
    verbose: bool,
) -> Result<()> {
    let task = &config.env;
    let widths: Vec<String> = std::iter::once(task.obs_dim())
        .chain(config.network.hidden.iter().copied())
        .chain(std::iter::once(task.actions()))
        .map(|w| w.to_string())
        .collect();
    let solved = config.solved_threshold().map_or(
        "the task has no threshold: the whole budget runs".to_string(),
        |t| match config.stable {
            Some(s) => format!(
                "solved at a mean of {t} and then all of {} greedy {}-step episodes succeeding",
                s.episodes, s.max_episode_steps
            ),
            None => format!("solved at a mean of {t}"),
        },
    );
    eprintln!(
        "train-dqn: {}, {who}, backend {}, into '{}'",
        task.name(),
        config.backend.name(),
        out.display()
    );
    eprintln!(
        "  network {} {}, loss {}, Adam lr {}, batch {}, budget {} steps; {} evaluation episodes every {} steps, {solved}",
        widths.join("-"),
        format!("{:?}", config.network.activation).to_lowercase(),
        format!("{:?}", config.loss).to_lowercase(),
        config.learning_rate,
        config.batch_size,
        config.total_timesteps,
        config.eval_episodes,
        config.eval_interval,
    );
    announce_logs(logs, out);
    if verbose {
        let toml = config.to_toml().context("writing the config as TOML")?;
        eprintln!("{}", toml.trim_end());
    } else {
        eprintln!("  every setting: --verbose, or config.toml in the run folder");
    }
    Ok(())
}

pub(super) fn train_q(args: TrainQArgs) -> Result<()> {
    let config = ConfigSource::file(
        Learner::QLearning,
        args.config.as_deref(),
        args.env.as_ref(),
    )
    .q(args.env.as_ref(), "--env")?;
    output::check_file(&args.out, args.overwrite)?;
    let bar = progress_bar(config.max_episodes, "{bar:30} episode {pos}/{len} {msg}");
    let (table, result) = tabular::train(&config, args.seed, None, |e| {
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
    tabular::write_logs(
        &tabular::logs_folder(&args.out),
        args.log,
        &file.config,
        &file.result,
    )?;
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

pub(super) fn load_dqn_config(args: &TrainDqnArgs) -> Result<DqnConfig> {
    let source = ConfigSource::file(Learner::Dqn, args.config.as_deref(), args.env.as_ref());
    let mut config = source.dqn(args.env.as_ref(), "--env")?;
    if let Some(b) = args.backend {
        config.backend = b;
    }
    if let Some(t) = args.total_timesteps {
        config.total_timesteps = t;
    }
    if let Some(stop) = args.stop_when_solved {
        config.stop_when_solved = stop;
    }
    source.validate_dqn(&config)?;
    dqn_train::check_init_weights(&config)?;
    Ok(config)
}

pub(super) fn dqn_bar(total: u64) -> indicatif::ProgressBar {
    progress_bar(total, "{bar:30} step {pos}/{len} {msg}")
}

pub(super) fn show_progress(bar: &indicatif::ProgressBar, p: &Progress) {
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

pub(super) fn train_dqn(args: TrainDqnArgs) -> Result<()> {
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
    let (config, report) = match &args.resume {
        Some(dir) => {
            anyhow::ensure!(
                args.backend.is_none() && !args.overwrite && args.stop_when_solved.is_none(),
                "--resume continues the saved run with its own config; drop --backend, --stop-when-solved and --overwrite"
            );
            resume::check(dir, args.total_timesteps)?;
            ctrlc::set_handler(|| STOP.store(true, std::sync::atomic::Ordering::Relaxed))
                .context("installing the Ctrl-C handler")?;
            let _lock = lock_run_folder(dir)?;
            let options = TrainOptions {
                out: Some(dir.clone()),
                stop: Some(&STOP),
                logs: args.log,
            };
            let bar = dqn_bar(0);
            let result = resume::resume(dir, args.total_timesteps, &options, &mut |p| {
                bar.set_length(p.total_timesteps);
                show_progress(&bar, p)
            });
            bar.finish_and_clear();
            result?
        }
        None => {
            let config = load_dqn_config(&args)?;
            let _lock = claim_run_folder(&args.out, args.overwrite)?;
            ctrlc::set_handler(|| STOP.store(true, std::sync::atomic::Ordering::Relaxed))
                .context("installing the Ctrl-C handler")?;
            let options = TrainOptions {
                out: Some(args.out.clone()),
                stop: Some(&STOP),
                logs: args.log,
            };
            announce(
                &config,
                &format!("seed {}", args.seed),
                &args.out,
                args.log,
                args.verbose,
            )?;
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

pub(super) fn train_dqn_seeds(args: &TrainDqnArgs, seeds: SeedRange) -> Result<()> {
    static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
    let config = load_dqn_config(args)?;
    let threads = args.threads.unwrap_or_else(available_threads);
    anyhow::ensure!(threads > 0, "--threads must be at least 1");
    let _lock = claim_run_folder(&args.out, args.overwrite)?;
    ctrlc::set_handler(|| STOP.store(true, std::sync::atomic::Ordering::Relaxed))
        .context("installing the Ctrl-C handler")?;
    announce(
        &config,
        &format!("seeds {}..{} on {threads} threads", seeds.start, seeds.end),
        &args.out,
        args.log,
        args.verbose,
    )?;
    let bar = progress_bar(seeds.len() as u64, "{bar:30} seed {pos}/{len} {msg}");
    let solved = std::sync::atomic::AtomicUsize::new(0);
    let total = seeds.len();
    let options = seeds::SeedsOptions {
        threads,
        population: args.population,
        out: &args.out,
        logs: args.log,
        stop: Some(&STOP),
    };
    let summary = seeds::train_seeds(&config, seeds, &options, &|_, _| {}, &|r| {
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
    print!("{}", tables::seeds(&summary));
    let interrupted = summary.rows.iter().filter(|r| r.interrupted).count();
    if interrupted > 0 {
        println!(
            "interrupted: {interrupted} seeds stopped early; each resumes with --resume {}",
            args.out.join("seed-N").display()
        );
    }
    Ok(())
}

pub(super) fn print_train_report(config: &DqnConfig, r: &TrainReport) {
    let c = r.counters;
    let env = config.env.name();
    match (&r.solved_at, config.solved_threshold()) {
        (Some(e), Some(threshold)) => {
            let check = match config.stable {
                Some(s) => format!(
                    " and all of {} greedy {}-step episodes succeeding",
                    s.episodes, s.max_episode_steps
                ),
                None => String::new(),
            };
            println!(
                "{env}: solved: evaluation mean {:.1} >= {threshold}{check} after {} environment steps, {} gradient steps, {:.2} s",
                e.mean, e.env_steps, e.gradient_steps, e.wall_seconds
            );
            if let Some(first) = r
                .first_passed
                .as_ref()
                .filter(|f| f.env_steps < e.env_steps)
            {
                println!(
                    "first evaluation at or above {threshold}: mean {:.1} after {} environment steps, {:.2} s",
                    first.mean, first.env_steps, first.wall_seconds
                );
            }
        }
        _ if r.interrupted => {
            println!("{env}: interrupted after {} environment steps", c.env_steps)
        }
        (_, None) => println!(
            "{env}: trained for {} environment steps (the task has no reward threshold, so the whole budget is used)",
            c.env_steps
        ),
        _ => println!("{env}: not solved within {} environment steps", c.env_steps),
    }
    if !config.stop_when_solved && r.solved_at.is_some() {
        println!(
            "trained on to {} environment steps (stop_when_solved = false); best/ holds the solved model",
            c.env_steps
        );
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
