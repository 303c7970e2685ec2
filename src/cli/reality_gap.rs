//! `reality-gap`: DQNs trained on CartPole, evaluated and fine-tuned on the physical cart-pole,
//! beside domain randomisation, training from scratch and LQR.

use anyhow::Result;
use clap::Args;

use std::path::PathBuf;

use cartpole_rl::experiments::benchmark::iqm_curve;
use cartpole_rl::experiments::compare::views_of;
use cartpole_rl::experiments::reality_gap::{self as gap, GapSpec};
use cartpole_rl::learners::Learner;
use cartpole_rl::learners::configs::ConfigSource;
use cartpole_rl::report::{plot, tables};
use cartpole_rl::stats::SeedRange;
use cartpole_rl::stats::aggregate::Bootstrap;
use cartpole_rl::tasks::Task;

use super::{available_threads, check_plot_out, claim_run_folder, print_json};

#[derive(Debug, Args)]
pub struct RealityGapArgs {
    /// Seeds of every trained arm, START..END.
    #[arg(long, default_value = "0..10")]
    pub seeds: SeedRange,
    /// The DQN trained on the simulation (CartPole) [default: configs/dqn.toml].
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The same with domain randomisation (a `randomize` table).
    #[arg(long, default_value = "configs/dqn-randomized.toml")]
    pub randomized_config: PathBuf,
    /// The physical model crossed to: cartpole-physical (Quanser's IP02) or a task file of it,
    /// such as `cartpole identify` fits to a rig's logs.
    #[arg(long, default_value = "cartpole-physical")]
    pub env: Task,
    /// Environment steps of fine-tuning on the physical model (and of training there from
    /// scratch).
    #[arg(long, default_value_t = 5000)]
    pub finetune_steps: u64,
    /// Fine-tuning's constant exploration rate.
    #[arg(long, default_value_t = 0.05)]
    pub finetune_epsilon: f64,
    /// Greedy episodes per model and system.
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// Evaluation episode i starts as reset(seed = EVAL_SEED + i).
    #[arg(long, default_value_t = 1_000_000)]
    pub eval_seed: u64,
    /// Where the models go (plain/, randomized/, fine-tuned/, scratch/, each with seed-N/).
    #[arg(long, default_value = "runs/reality-gap")]
    pub out: PathBuf,
    /// Also write rliable's views of every arm's returns on the physical model (aggregates with
    /// intervals and performance profiles), SVG or PNG by the extension.
    #[arg(long, value_name = "FILE.svg|FILE.png")]
    pub plot: Option<PathBuf>,
    /// Also write how fast fine-tuning recovers: the IQM of the evaluation return on the
    /// physical model against its environment steps, fine-tuned against from scratch.
    #[arg(long, value_name = "FILE.svg|FILE.png")]
    pub curves: Option<PathBuf>,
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

pub(super) fn reality_gap(args: RealityGapArgs) -> Result<()> {
    anyhow::ensure!(args.episodes > 0, "--episodes must be at least 1");
    anyhow::ensure!(
        args.finetune_steps > 0,
        "--finetune-steps must be at least 1"
    );
    anyhow::ensure!(
        (0.0..=1.0).contains(&args.finetune_epsilon),
        "--finetune-epsilon is a probability: give a number from 0 to 1"
    );
    anyhow::ensure!(
        matches!(args.env, Task::CartPolePhysical(_)),
        "--env must be the physical cart-pole (cartpole-physical or a task file of it), not {}",
        args.env.name()
    );
    let threads = args.threads.unwrap_or_else(available_threads);
    anyhow::ensure!(threads > 0, "--threads must be at least 1");
    let dqn =
        ConfigSource::file(Learner::Dqn, args.config.as_deref(), None).dqn(None, "--config")?;
    let randomized = ConfigSource::file(Learner::Dqn, Some(&args.randomized_config), None)
        .dqn(None, "--randomized-config")?;
    for path in args.plot.iter().chain(&args.curves) {
        check_plot_out(path, args.overwrite)?;
    }
    let spec = GapSpec {
        dqn,
        randomized,
        physical: args.env,
        seeds: args.seeds,
        threads,
        finetune_steps: args.finetune_steps,
        finetune_epsilon: args.finetune_epsilon,
        controller: Some(PathBuf::from("models/lqr-cartpole.json")),
        episodes: args.episodes,
        eval_seed: args.eval_seed,
        out: args.out.clone(),
    };
    spec.check()?;
    let _lock = claim_run_folder(&args.out, args.overwrite)?;
    let report = gap::run(&spec, &|stage| eprintln!("reality-gap: {stage}"))?;
    if let Some(path) = &args.plot {
        let means: Vec<(String, Vec<f64>)> = report
            .arms
            .iter()
            .map(|a| (a.arm.clone(), a.physical.clone()))
            .collect();
        let views = views_of(
            &means,
            Some(475.0),
            "mean return of a model on the physical cart-pole",
        );
        let title = format!(
            "cartpole-physical: models' mean return over {} seeds",
            args.seeds.len()
        );
        plot::aggregate_views(path, &views, &title)?;
        eprintln!(
            "wrote the arms' interval estimates and performance profiles to '{}'",
            path.display()
        );
    }
    if let Some(path) = &args.curves {
        let bands = Bootstrap {
            reps: 2_000,
            ..Bootstrap::default()
        };
        let curves: Vec<_> = report
            .arms
            .iter()
            .filter_map(|a| iqm_curve("cartpole-physical", &a.arm, &a.curves, &bands))
            .collect();
        plot::sample_efficiency(
            path,
            &curves,
            "on the physical cart-pole: fine-tuned and from scratch",
        )?;
        eprintln!("wrote the fine-tuning curves to '{}'", path.display());
    }
    if args.json {
        return print_json(&report);
    }
    print!("{}", tables::reality_gap(&report));
    println!("\nmodels saved under '{}'", args.out.display());
    Ok(())
}
