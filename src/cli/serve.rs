//! `serve`: the local web app.

use anyhow::Result;
use clap::Args;

use std::net::SocketAddr;
use std::path::PathBuf;

use cartpole_rl::serve::{self, ServeOptions};

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Address and port to listen on; anything but a loopback address lets other machines in
    /// (a warning says so). Port 0 picks a free one.
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub bind: SocketAddr,
    /// A saved model to offer besides the shipped ones (a Q-table file, a network checkpoint (a
    /// training folder, a checkpoint folder or its checkpoint.json) or a controller file);
    /// repeatable.
    #[arg(long = "model", value_name = "PATH")]
    pub models: Vec<PathBuf>,
    /// Where runs started from the page go (each in a new folder, never written over); run
    /// folders other processes write here are shown too.
    #[arg(long, default_value = "serve-runs")]
    pub runs: PathBuf,
    /// Open pages at most.
    #[arg(long, default_value_t = 64)]
    pub max_pages: usize,
    /// Runs training at once at most.
    #[arg(long, default_value_t = 1)]
    pub max_runs: usize,
    /// A DQN or on-policy (PPO, A2C, REINFORCE) run's environment steps at most (its config's
    /// budget is cut to it; a page may ask for up to this many).
    #[arg(long, default_value_t = cartpole_rl::serve::runs::DEFAULT_MAX_BUDGET)]
    pub max_budget: u64,
    /// A SAC or TD3 run's environment steps at most (each is a gradient step of three networks,
    /// several times a DQN step's work).
    #[arg(long, default_value_t = cartpole_rl::serve::runs::DEFAULT_MAX_OFF_POLICY_BUDGET)]
    pub max_off_policy_budget: u64,
}

pub(super) fn serve(args: ServeArgs) -> Result<()> {
    anyhow::ensure!(args.max_pages > 0, "--max-pages must be at least 1");
    anyhow::ensure!(args.max_runs > 0, "--max-runs must be at least 1");
    anyhow::ensure!(args.max_budget > 0, "--max-budget must be at least 1");
    anyhow::ensure!(
        args.max_off_policy_budget > 0,
        "--max-off-policy-budget must be at least 1"
    );
    if !serve::is_loopback(&args.bind) {
        eprintln!(
            "warning: --bind {} is not a loopback address: other machines can open the app and start runs on this one",
            args.bind
        );
    }
    let options = ServeOptions {
        bind: args.bind,
        models: args.models,
        runs: args.runs,
        max_pages: args.max_pages,
        max_runs: args.max_runs,
        max_budget: args.max_budget,
        max_off_policy_budget: args.max_off_policy_budget,
    };
    serve::serve(options, &mut |addr| {
        println!(
            "serving on http://{addr}/ (Ctrl-C stops; runs training from the page save their last/ first)"
        );
    })
}
