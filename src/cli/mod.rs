//! The command line: clap definitions, one file per command family, each `Args` struct beside
//! the function that turns it into library calls.
//!
//! Every command that prints results takes `--json` and then prints one JSON object on stdout
//! with the same figures; progress and logs go to stderr.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

use std::path::Path;

use cartpole_rl::report::plot;
use cartpole_rl::stats::available_threads;
use cartpole_rl::store::output;

mod bench;
mod benchmark;
mod config;
mod evaluate;
mod experiments;
mod export;
mod plots;
mod reality_gap;
mod rig;
mod serve;
mod train;
mod train_ga;
mod train_imitation;
mod train_pg;

use bench::BenchCommand;
use benchmark::BenchmarkArgs;
use config::ConfigCommand;
use evaluate::EvaluateArgs;
use experiments::{CompareArgs, RobustnessArgs, SweepArgs, SweepReportArgs};
use export::ExportArgs;
use plots::{PlotPolicyArgs, PlotRunArgs};
use reality_gap::RealityGapArgs;
use rig::{IdentifyArgs, RigArgs, RigEmulatorArgs};
use serve::ServeArgs;
use train::{TrainDqnArgs, TrainQArgs};
use train_ga::TrainGaArgs;
use train_imitation::TrainImitationArgs;
use train_pg::TrainPgArgs;

/// Learns the classic-control tasks with tabular Q-learning, a Deep Q-Network on Burn, policy
/// gradients (PPO, A2C, REINFORCE, SAC, TD3), neuroevolution (GA, CMA-ES) and imitation (BC,
/// DAgger),
/// checkpoints what it learned, and evaluates saved models (Q-tables, network checkpoints and
/// classical controllers' files).
///
/// Six tasks are bit for bit their references: cartpole (Gymnasium 1.4.0's CartPole-v1),
/// acrobot (Acrobot-v1), mountain-car (MountainCar-v0), pendulum (Pendulum-v1),
/// mountain-car-continuous (MountainCarContinuous-v0) and cartpole-swingup
/// (gymnasium-cartpole-swingup 0.1.8); cartpole-physical is a cart-pole on a laboratory rig's
/// parameters. Every config is built in (`cartpole config list`), so the tool works in any
/// folder.
///
/// Start with `cartpole train-dqn` (CartPole, the default config, into runs/dqn), then
/// `cartpole evaluate --model runs/dqn`.
#[derive(Debug, Parser)]
#[command(name = "cartpole", version = VERSION)]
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
    /// Train a policy network by neuroevolution: a plain genetic algorithm or CMA-ES; its
    /// checkpoints are DQN checkpoints, so every model command reads them.
    TrainGa(TrainGaArgs),
    /// Train a policy by policy gradients: PPO, A2C or REINFORCE with a learned baseline, or SAC
    /// or TD3 on a continuous action, many seeds as populations; its checkpoints are read by
    /// every model command.
    TrainPg(TrainPgArgs),
    /// Train a network to act as an expert does (any saved model or controller): behaviour
    /// cloning or DAgger, counting the expert's labels.
    TrainImitation(TrainImitationArgs),
    /// Run a saved model's greedy policy on its task and summarise the returns.
    Evaluate(EvaluateArgs),
    /// Run a grid of configurations over many seeds in parallel and print a markdown table.
    Sweep(SweepArgs),
    /// Print the table of a sweep recorded in a results folder (by shards, say), as `sweep`
    /// prints it.
    SweepReport(SweepReportArgs),
    /// Train both learners over the same seeds and print the report's comparison, measured.
    Compare(CompareArgs),
    /// Tabular Q-learning, the DQN and PPO on every task with their shipped configs over seeds
    /// no config was tuned on: per-task tables and rliable's aggregates across tasks, with
    /// intervals and plots.
    Benchmark(BenchmarkArgs),
    /// Success rate of saved models as one disturbance grows.
    Robustness(RobustnessArgs),
    /// The reality gap: DQNs trained on CartPole evaluated and fine-tuned on the physical
    /// cart-pole, beside domain randomisation, training there from scratch and LQR.
    RealityGap(RealityGapArgs),
    /// Draw a saved model's greedy policy as a map over two observed values (SVG or PNG).
    PlotPolicy(PlotPolicyArgs),
    /// Draw a DQN training run's learning curve from its folder: returns, evaluations, epsilon
    /// and loss against environment steps; for a --seeds folder, median and band across seeds.
    PlotRun(PlotRunArgs),
    /// A local web app: watch a model play any task at its real rate, push it, change its
    /// physics, and train a new policy from the page.
    Serve(ServeArgs),
    /// Write a network model as source for another program: C99 without heap, the weights as
    /// exact constants, acting as the model does here.
    Export(ExportArgs),
    /// Fit the physical cart-pole's identifiable parameters to a rig's logs (or make such logs
    /// by simulation), writing a task file that --env takes.
    Identify(IdentifyArgs),
    /// Run a saved cart-pole policy against a rig (or its emulator) at the rig's rate, inside a
    /// safety envelope, logging every step.
    Rig(RigArgs),
    /// Serve the physical cart-pole in real time as a rig over UDP, watchdog and all, so that
    /// `cartpole rig` runs without hardware.
    RigEmulator(RigEmulatorArgs),
    /// Measure throughput.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// The configs built into the binary (the files under configs/): list them, or print one
    /// to start a new config from.
    #[command(subcommand)]
    Config(ConfigCommand),
}

/// `--version`: the crate's version with the Burn it runs on, its backends and its tasks.
const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (Burn 0.22.1 on the CPU: backends flex, the default, and ndarray; tasks cartpole, acrobot, mountain-car, cartpole-swingup, cartpole-physical, pendulum, mountain-car-continuous)"
);

/// The `--env` help, shared by every command that trains.
const ENV_HELP: &str = "The task: cartpole, acrobot, mountain-car, cartpole-swingup, cartpole-physical, pendulum or mountain-car-continuous, or a task file (an [env] table, as `cartpole identify` writes; its parameters replace the config's) [default: the config's, and without --config cartpole]";

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::TrainQ(args) => train::train_q(args),
        Command::TrainDqn(args) => train::train_dqn(args),
        Command::TrainGa(args) => train_ga::train_ga(args),
        Command::TrainPg(args) => train_pg::train_pg(args),
        Command::TrainImitation(args) => train_imitation::train_imitation(args),
        Command::Evaluate(args) => evaluate::evaluate(args),
        Command::Sweep(args) => experiments::sweep(args),
        Command::SweepReport(args) => experiments::sweep_report(args),
        Command::Compare(args) => experiments::compare(args),
        Command::Benchmark(args) => benchmark::benchmark(args),
        Command::Robustness(args) => experiments::robustness(args),
        Command::RealityGap(args) => reality_gap::reality_gap(args),
        Command::PlotPolicy(args) => plots::plot_policy(args),
        Command::Export(args) => export::export(args),
        Command::Identify(args) => rig::identify(args),
        Command::Rig(args) => rig::rig(args),
        Command::RigEmulator(args) => rig::rig_emulator(args),
        Command::PlotRun(args) => plots::plot_run(args),
        Command::Serve(args) => serve::serve(args),
        Command::Bench(command) => bench::run(command),
        Command::Config(command) => config::run(command),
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

/// Takes a training folder's lock, saying so when it takes over a killed run's.
fn lock_run_folder(dir: &Path) -> Result<output::RunLock> {
    Ok(output::lock(dir, &mut |m| eprintln!("{m}"))?)
}

/// Claims an output folder for a new run ([`output::claim_folder`]), saying so when it takes
/// over a killed run's lock.
fn claim_run_folder(dir: &Path, overwrite: bool) -> Result<output::RunLock> {
    Ok(output::claim_folder(dir, overwrite, &mut |m| {
        eprintln!("{m}")
    })?)
}

/// Checks before any work that a plot can be written to `path`: its folder, its format, and
/// no earlier result there unless `--overwrite`.
fn check_plot_out(path: &Path, overwrite: bool) -> Result<()> {
    plot::check_output(path)?;
    output::check_file(path, overwrite)?;
    Ok(())
}

/// A short name for a model path: its file stem, or for a checkpoint folder named best/last,
/// the run folder's name with it.
fn model_label(path: &Path) -> String {
    let name = |p: &Path| {
        p.file_stem().map_or_else(
            || p.display().to_string(),
            |s| s.to_string_lossy().into_owned(),
        )
    };
    match path.file_name().and_then(|n| n.to_str()) {
        Some("best" | "last" | "checkpoint.json") => path
            .parent()
            .map_or_else(|| name(path), |p| format!("{}/{}", name(p), name(path))),
        _ => name(path),
    }
}
