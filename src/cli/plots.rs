//! `plot-policy` and `plot-run`: pictures of a saved model and of a training run.

use anyhow::Result;
use clap::Args;

use std::path::PathBuf;

use cartpole_rl::learners;
use cartpole_rl::learners::dqn::history;
use cartpole_rl::report::plot;

use super::{check_plot_out, model_label};

#[derive(Debug, Args)]
pub struct PlotPolicyArgs {
    /// The model: a Q-table file, a network checkpoint (a training folder, a checkpoint folder or
    /// its checkpoint.json) or a controller file.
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

pub(super) fn plot_policy(args: PlotPolicyArgs) -> Result<()> {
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
        model.label,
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
    /// Draw several runs as their interquartile mean with its 95% stratified bootstrap interval
    /// at each step (rliable's sample-efficiency curve) instead of their median and
    /// interquartile range.
    #[arg(long)]
    pub iqm: bool,
    /// Replace an earlier result at the output path (by default an existing result is refused).
    #[arg(long)]
    pub overwrite: bool,
}

pub(super) fn plot_run(args: PlotRunArgs) -> Result<()> {
    check_plot_out(&args.out, args.overwrite)?;
    let runs = history::read_runs(&args.dir)?;
    let title = args.title.clone().unwrap_or_else(|| {
        let task = runs.iter().find_map(|r| r.task.as_deref()).unwrap_or("DQN");
        format!("{task}: {}", model_label(&args.dir))
    });
    let across = if args.iqm {
        plot::Across::Iqm
    } else {
        plot::Across::MedianIqr
    };
    plot::run_curves(&args.out, &runs, &title, across)?;
    println!(
        "wrote '{}': {} run{} from '{}'",
        args.out.display(),
        runs.len(),
        if runs.len() == 1 { "" } else { "s" },
        args.dir.display()
    );
    Ok(())
}
