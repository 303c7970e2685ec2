//! Why a DQN run could not start, go on or resume (and why any learner's run cannot resume). Every message says what to do about it.

use std::path::PathBuf;

use super::config::DqnConfigError;
use crate::learners::population::OptimizerStateError;
use crate::store::{CheckpointError, WriteError};

/// A run that could not go on.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("invalid DQN config: {0}")]
    Config(#[from] DqnConfigError),
    #[error("invalid DQN config: a population needs at least one seed")]
    NoSeeds,
    #[error(
        "the loss became {loss} at gradient step {gradient_steps} (environment step {env_steps}); \
         training stopped and the last checkpoint was left as it was. Lower learning_rate or set max_grad_norm"
    )]
    NonFiniteLoss {
        loss: f32,
        gradient_steps: u64,
        env_steps: u64,
    },
    #[error("init_weights '{path}' cannot start this run: {reason}")]
    InitWeights { path: PathBuf, reason: String },
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    Write(#[from] WriteError),
    /// A population's stacked optimizer state could not be cut per seed or put back together
    /// (never expected); it ends every seed of the population.
    #[error("{0}")]
    Population(#[from] OptimizerStateError),
    #[error("cannot resume from '{path}': {reason}")]
    Resume { path: PathBuf, reason: ResumeError },
}

/// Why a saved run (a DQN's or a policy-gradient run's) cannot be resumed.
#[derive(Debug, thiserror::Error)]
pub enum ResumeError {
    #[error(
        "it holds no training run (no last/checkpoint.json); give the --out folder of a {command} run"
    )]
    NoRun { command: &'static str },
    #[error(
        "the run there stopped before its first resumable checkpoint: last/ is written {written}, on Ctrl-C and at the end of a run; \
         train it again from the start with the same config and seed (the same run results): cartpole {command} --out {} --overwrite",
        dir.display()
    )]
    NotYetResumable {
        /// When the learner writes `last/`, as a phrase ("every 10000 environment steps").
        written: String,
        command: &'static str,
        dir: PathBuf,
    },
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("this checkpoint holds no training state")]
    NoTrainState,
    #[error(
        "its network was trained by {learner}, not by {expected}; {command} resumes only its own runs"
    )]
    WrongLearner {
        learner: &'static str,
        expected: &'static str,
        command: &'static str,
    },
    #[error(
        "--total-timesteps {budget} is not more than the {done} environment steps done already; give a larger budget"
    )]
    BudgetNotLarger { budget: u64, done: u64 },
    #[error(
        "the run ended at environment step {0}, its budget spent; give --total-timesteps larger than that to train it further"
    )]
    Finished(u64),
    #[error(
        "the run solved at environment step {0} and a run stops when it solves; there is no budget to extend"
    )]
    AlreadySolved(u64),
    #[error("its weights file {file} is missing or not the {bytes} bytes checkpoint.json says")]
    Weights { file: String, bytes: u64 },
    #[error("reading {file}: {source}")]
    Read {
        file: &'static str,
        source: std::io::Error,
    },
    #[error("{file}: {reason}")]
    Damaged { file: &'static str, reason: String },
    #[error("progress.json's environment is not the config's task")]
    TaskMismatch,
    #[error("progress.json and checkpoint.json disagree on the counters")]
    CountersDisagree,
}
