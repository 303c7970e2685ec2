//! The experiments over seeds: `compare`, `robustness`, `sweep` and `sweep-report`.

use anyhow::Result;
use clap::Args;

use std::path::PathBuf;

use cartpole_rl::experiments::compare as comparison;
use cartpole_rl::experiments::robustness::{self as robust, Factor};
use cartpole_rl::experiments::shard::{self, Shard};
use cartpole_rl::experiments::sweep::{self, Sweep};
use cartpole_rl::learners::configs::ConfigSource;
use cartpole_rl::learners::{self, Learner};
use cartpole_rl::report::{plot, tables};
use cartpole_rl::stats::SeedRange;
use cartpole_rl::tasks::Task;

use super::evaluate::DisturbanceArgs;
use super::{
    ENV_HELP, available_threads, check_plot_out, claim_run_folder, model_label, print_json,
    progress_bar,
};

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
    /// Also write rliable's views of the models' mean returns: each learner's mean, median,
    /// IQM and optimality gap (at the task's reward threshold) with 95% intervals, and their
    /// performance profiles with bands; SVG or PNG by the file's extension.
    #[arg(long, value_name = "FILE.svg|FILE.png")]
    pub intervals: Option<PathBuf>,
    /// Threads (default: all available cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print one JSON object instead of a markdown table.
    #[arg(long)]
    pub json: bool,
    /// Replace an earlier result at the output path (by default an existing result is refused).
    #[arg(long)]
    pub overwrite: bool,
    /// Logs of every run besides the DQN's metrics.jsonl, comma-separated: tensorboard, csv
    /// (as train-dqn --log), in dqn/seed-N/ and q-learning/seed-N/.
    #[arg(long, value_name = "FORMATS", default_value = "jsonl")]
    pub log: learners::logs::Logs,
    /// Others beside the two, comma-separated, each with its shipped file, in OUT/NAME/: ga
    /// (configs/ga.toml), cma-es (configs/cmaes.toml), bc (configs/bc.toml), dagger
    /// (configs/dagger.toml), ppo (configs/ppo.toml), a2c (configs/a2c.toml), reinforce
    /// (configs/reinforce.toml), lqr (models/lqr-cartpole.json), energy-swingup
    /// (models/energy-swingup.json), energy-swingup-continuous
    /// (models/energy-swingup-continuous.json), energy-pendulum (models/energy-pendulum.json).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub with: Vec<OtherName>,
}

/// A learner or controller `compare --with` adds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum OtherName {
    Ga,
    CmaEs,
    Bc,
    Dagger,
    Ppo,
    A2c,
    Reinforce,
    Lqr,
    EnergySwingup,
    EnergySwingupContinuous,
    EnergyPendulum,
}

impl OtherName {
    fn load(self) -> Result<comparison::Other> {
        let source = |path: &str| ConfigSource {
            path: PathBuf::from(path),
            table: None,
            overrides: None,
        };
        let evolution = |path: &str| -> Result<comparison::Other> {
            let source = source(path);
            let config = source.evolution(None, "--with")?;
            source.validate_evolution(&config)?;
            Ok(comparison::Other::Evolution(config))
        };
        let imitation = |path: &str| -> Result<comparison::Other> {
            let source = source(path);
            let config = source.read()?;
            source.validate_imitation(&config)?;
            Ok(comparison::Other::Imitation(config))
        };
        let pg = |path: &str| -> Result<comparison::Other> {
            let source = source(path);
            let config = source.pg(None, "--with")?;
            source.validate_pg(&config)?;
            Ok(comparison::Other::PolicyGradient(config))
        };
        match self {
            OtherName::Ppo => pg("configs/ppo.toml"),
            OtherName::A2c => pg("configs/a2c.toml"),
            OtherName::Reinforce => pg("configs/reinforce.toml"),
            OtherName::Ga => evolution("configs/ga.toml"),
            OtherName::CmaEs => evolution("configs/cmaes.toml"),
            OtherName::Bc => imitation("configs/bc.toml"),
            OtherName::Dagger => imitation("configs/dagger.toml"),
            OtherName::Lqr => Ok(comparison::Other::Controller {
                path: "models/lqr-cartpole.json".into(),
                label: "LQR".into(),
            }),
            OtherName::EnergySwingup => Ok(comparison::Other::Controller {
                path: "models/energy-swingup.json".into(),
                label: "energy swing-up".into(),
            }),
            OtherName::EnergySwingupContinuous => Ok(comparison::Other::Controller {
                path: "models/energy-swingup-continuous.json".into(),
                label: "energy swing-up, continuous".into(),
            }),
            OtherName::EnergyPendulum => Ok(comparison::Other::Controller {
                path: "models/energy-pendulum.json".into(),
                label: "energy swing-up".into(),
            }),
        }
    }
}

pub(super) fn compare(args: CompareArgs) -> Result<()> {
    anyhow::ensure!(args.episodes > 0, "--episodes must be at least 1");
    args.disturbance.check_pushes()?;
    let threads = args.threads.unwrap_or_else(available_threads);
    anyhow::ensure!(threads > 0, "--threads must be at least 1");
    let env = args.env.as_ref();
    let q =
        ConfigSource::file(Learner::QLearning, args.q_config.as_deref(), env).q(env, "--env")?;
    let dqn_source = ConfigSource::file(Learner::Dqn, args.dqn_config.as_deref(), env);
    let dqn = dqn_source.dqn(env, "--env")?;
    dqn_source.validate_dqn(&dqn)?;
    let evaluated = args.disturbance.physics().apply(&q.env)?;
    let disturbance = args.disturbance.disturbance(&evaluated)?;
    // Fail before training, not after.
    for path in args.plot.iter().chain(&args.intervals) {
        check_plot_out(path, args.overwrite)?;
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
        logs: args.log,
        others: args
            .with
            .iter()
            .map(|o| o.load())
            .collect::<Result<Vec<_>>>()?,
    };
    spec.check()?;
    let _lock = claim_run_folder(&args.out, args.overwrite)?;
    let runs: usize = spec
        .others
        .iter()
        .map(|o| match o {
            comparison::Other::Controller { .. } => 1,
            _ => args.seeds.len(),
        })
        .sum::<usize>()
        + 2 * args.seeds.len();
    let bar = progress_bar(runs as u64, "{bar:30} run {pos}/{len} {msg}");
    let report = comparison::run(&spec, &|learner, seed| {
        bar.inc(1);
        bar.set_message(format!("{learner} seed {seed}"));
    })?;
    bar.finish_and_clear();
    if let Some(path) = &args.plot {
        // The learners with training episodes to draw (neuroevolution and imitation have none).
        let panels: Vec<plot::LearningPanel> = report
            .learners
            .iter()
            .filter(|l| l.seeds.iter().any(|r| !r.episode_returns.is_empty()))
            .map(|l| plot::LearningPanel {
                title: l.learner.clone(),
                runs: l.seeds.iter().map(|r| r.episode_returns.clone()).collect(),
            })
            .collect();
        plot::learning_curves(path, &panels)?;
        eprintln!("wrote learning curves to '{}'", path.display());
    }
    if let Some(path) = &args.intervals {
        let views = comparison::aggregate_views(&report, &evaluated);
        let title = format!(
            "{}: models' mean evaluation return over {} seeds",
            report.env,
            args.seeds.len()
        );
        plot::aggregate_views(path, &views, &title)?;
        eprintln!(
            "wrote interval estimates and performance profiles to '{}'",
            path.display()
        );
    }
    if args.json {
        return print_json(&report);
    }
    print!("{}", tables::compare(&report));
    println!("\nmodels saved under '{}'", args.out.display());
    Ok(())
}

#[derive(Debug, Args)]
pub struct RobustnessArgs {
    /// A model: a Q-table file, a network checkpoint (a training folder, a checkpoint folder or its
    /// checkpoint.json) or a controller file; repeat for several models.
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

pub(super) fn robustness(args: RobustnessArgs) -> Result<()> {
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
    print!("{}", tables::robustness(&report));
    Ok(())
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
    /// Training logs of every run, comma-separated: tensorboard, csv (as train-dqn --log), in
    /// DIR/logs/variant-K/seed-N/ of --results (K counts the variants from 0).
    #[arg(long, value_name = "FORMATS", requires = "results")]
    pub log: Option<learners::logs::Logs>,
}

pub(super) fn sweep(args: SweepArgs) -> Result<()> {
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
    let logs = args.log.unwrap_or_default();
    let done = shard::run_shard(&sweep, &args.file, shard, &dir, threads, logs, |_| {
        bar.inc(1)
    });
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

#[derive(Debug, Args)]
pub struct SweepReportArgs {
    /// The results folder of `cartpole sweep FILE --results DIR` (all shards finished).
    pub dir: PathBuf,
    /// Print one JSON object instead of a markdown table.
    #[arg(long)]
    pub json: bool,
}

pub(super) fn sweep_report(args: SweepReportArgs) -> Result<()> {
    print_sweep_report(&shard::report(&args.dir)?, args.json)
}

fn print_sweep_report(report: &sweep::SweepReport, json: bool) -> Result<()> {
    if json {
        return print_json(report);
    }
    print!("{}", tables::sweep(report));
    Ok(())
}
