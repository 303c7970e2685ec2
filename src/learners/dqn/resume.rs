//! Resuming a run from its `last/` checkpoint: the networks, the Adam state, the replay buffer,
//! the environment and the generator read back, checked against one another, and trained on as
//! a population of one, exactly as the run would have gone on.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;

use super::checkpoint::{self, DqnMetadata, EvalRecord, Role, TrainingConfig};
use super::config::DqnConfig;
use super::error::{ResumeError, TrainError};
use super::replay::ReplayBuffer;
use super::run_folder::{self, METRICS_FILE, Progress};
use super::train::{Seed, TrainOptions, TrainReport, Trainer};
use super::update::Start;
use crate::learners::population::{Population, stack_optimizer};
use crate::rng;
use crate::store::CheckpointError;

/// Resumes a run from the `last` checkpoint in `dir` (a training output folder or `dir/last`).
/// `total_timesteps`, if given, is the run's new environment-step budget, which must exceed the
/// steps done; everything else continues as saved.
pub fn resume(
    dir: &Path,
    total_timesteps: Option<u64>,
    options: &TrainOptions,
    on_episode: &mut dyn FnMut(&Progress),
) -> Result<(DqnConfig, TrainReport), TrainError> {
    let (config, seed) = saved_run(dir, total_timesteps)?;
    if let Some(out) = &options.out {
        run_folder::prepare(out)?;
        run_folder::write_config(out, &config)?;
        run_folder::trim_metrics(out, seed.state.counters.episodes)?;
    }
    let seed = Seed {
        out: options.out.clone(),
        logs: options.logs,
        ..seed
    };
    let trainer = Trainer::new(&config, vec![seed])?;
    let mut results = trainer.run(options.stop, &mut |_, p| on_episode(p), &mut |_, _| {});
    let report = results.pop().expect("one seed, one result")?;
    Ok((config, report))
}

/// Checks, reading only, that the run in `dir` can be resumed with `total_timesteps`: what
/// [`resume`] would refuse, it refuses here before anything is written.
pub fn check(dir: &Path, total_timesteps: Option<u64>) -> Result<(), TrainError> {
    saved_run(dir, total_timesteps).map(drop)
}

/// The saved run in `dir` with its config (and new budget), read and checked, writing nowhere.
fn saved_run(dir: &Path, total_timesteps: Option<u64>) -> Result<(DqnConfig, Seed), TrainError> {
    let (last, meta, state) = dqn_last_state(dir)?;
    let refuse = |reason: ResumeError| TrainError::Resume {
        path: last.clone(),
        reason,
    };
    let TrainingConfig::Dqn(mut config) = meta.config.clone() else {
        unreachable!("dqn_last_state reads only a DQN's checkpoints")
    };
    if let Some(budget) = total_timesteps {
        let done = meta.counters.env_steps;
        if budget <= done {
            return Err(refuse(ResumeError::BudgetNotLarger { budget, done }));
        }
        config.total_timesteps = budget;
    }
    config.validate()?;
    let seed = read_seed(&config, &last, &meta, &state).map_err(refuse)?;
    if let (Some(_), Some(solved)) = (total_timesteps, &seed.state.solved_at) {
        return Err(refuse(ResumeError::AlreadySolved(solved.env_steps)));
    }
    if seed.state.counters != meta.counters {
        return Err(refuse(ResumeError::CountersDisagree));
    }
    // The Adam state must stack into the population the run resumes as.
    let device = config.backend.device().autodiff();
    if let Start::Saved { optimizer, .. } = &seed.start {
        let population = Population::stack(std::slice::from_ref(&seed.online), &device);
        stack_optimizer(vec![optimizer.clone()], &population).map_err(|e| {
            refuse(ResumeError::Damaged {
                file: "optimizer.bpk",
                reason: e.to_string(),
            })
        })?;
    }
    Ok((config, seed))
}

/// Every evaluation of the run in `dir` so far, from its `last` checkpoint's training state.
pub fn evaluations_of(dir: &Path) -> Result<Vec<EvalRecord>, TrainError> {
    let (_, _, state) = dqn_last_state(dir)?;
    let file = run_folder::read_progress(&state).map_err(|e| CheckpointError::Corrupt {
        path: state.clone(),
        reason: e.to_string(),
    })?;
    Ok(file.progress.evaluations)
}

/// The saved run in the training-state folder `state` of checkpoint `last`, as a seed to train
/// on (writing nowhere yet).
fn read_seed(
    config: &DqnConfig,
    last: &Path,
    meta: &DqnMetadata,
    state: &Path,
) -> Result<Seed, ResumeError> {
    let device = config.backend.device().autodiff();
    let read = |file: &'static str| {
        std::fs::read(state.join(file)).map_err(|source| ResumeError::Read { file, source })
    };
    let damaged = |file: &'static str| move |e: String| ResumeError::Damaged { file, reason: e };
    let record = |file: &'static str| {
        ModuleRecord::from_bytes(Bytes::from_bytes_vec(read(file)?))
            .map_err(|e| damaged(file)(e.to_string()))
    };
    // The network is made only for metadata whose weights file is as large as it says.
    match std::fs::metadata(last.join(&meta.weights.file)) {
        Ok(m) if m.len() == meta.weights.bytes => {}
        _ => {
            return Err(ResumeError::Weights {
                file: meta.weights.file.clone(),
                bytes: meta.weights.bytes,
            });
        }
    }
    let skeleton = config.init_network(&mut rng::seeded(0), &device);
    let online = skeleton
        .clone()
        .try_load_record(record("online.bpk")?)
        .map_err(|e| damaged("online.bpk")(e.to_string()))?;
    let target = skeleton
        .valid()
        .try_load_record(record("target.bpk")?)
        .map_err(|e| damaged("target.bpk")(e.to_string()))?;
    let optimizer = Bytes::from_bytes_vec(read("optimizer.bpk")?);
    let replay = ReplayBuffer::read_from(
        &mut read("replay.bin")?.as_slice(),
        config.buffer_size,
        config.env.obs_dim(),
    )
    .map_err(|e| damaged("replay.bin")(e.to_string()))?;
    let file = run_folder::read_progress(state)?;
    // With domain randomisation the episode under way has its own drawn physics.
    let expected = config
        .episode_task(file.progress.seed, file.progress.counters.episodes)
        .unwrap_or(config.env);
    if file.env.task() != expected {
        return Err(ResumeError::TaskMismatch);
    }
    Ok(Seed {
        online,
        start: Start::Saved { target, optimizer },
        env: file.env,
        rng: file.rng,
        replay,
        state: file.progress,
        out: None,
        logs: crate::learners::logs::Logs::NONE,
        log_dir: None,
    })
}

/// How one learner's runs resume: the command that trains them, and how their checkpoints are
/// told from other learners' and say when `last/` is written.
pub(crate) struct Resumable {
    /// The command that trains and resumes them (`train-dqn`).
    pub command: &'static str,
    /// The learner, as a refusal names it ("a DQN").
    pub learner: &'static str,
    pub is_own: fn(&TrainingConfig) -> bool,
    /// When `last/` is written, as a phrase, from the run's config where its best checkpoint
    /// gives it.
    pub written: fn(Option<&TrainingConfig>) -> String,
}

/// A DQN's runs.
const DQN: Resumable = Resumable {
    command: "train-dqn",
    learner: "a DQN",
    is_own: |c| matches!(c, TrainingConfig::Dqn(_)),
    written: |c| match c {
        Some(TrainingConfig::Dqn(c)) => {
            format!("every {} environment steps", c.checkpoint_interval)
        }
        _ => "every checkpoint_interval environment steps".to_string(),
    },
};

/// The `last` checkpoint folder of the run in `dir` (a training output folder or its `last/`),
/// or why there is none yet and what to do instead.
fn last_checkpoint(dir: &Path, how: &Resumable) -> Result<PathBuf, ResumeError> {
    let last_dir = dir.join(Role::Last.folder());
    let last = if last_dir.is_dir() || !dir.join(checkpoint::METADATA_FILE).exists() {
        last_dir
    } else {
        dir.to_path_buf()
    };
    if last.join(checkpoint::METADATA_FILE).is_file() {
        return Ok(last);
    }
    let best = dir.join(Role::Best.folder());
    let started = dir.join(METRICS_FILE).is_file() || best.is_dir();
    Err(if started {
        // The best checkpoint, if any, knows the run's config and so when last/ is written.
        let config = checkpoint::read_metadata(&best.join(checkpoint::METADATA_FILE))
            .ok()
            .map(|m| m.config);
        ResumeError::NotYetResumable {
            written: (how.written)(config.as_ref()),
            command: how.command,
            dir: dir.to_path_buf(),
        }
    } else {
        ResumeError::NoRun {
            command: how.command,
        }
    })
}

/// The `last` checkpoint of the run in `dir`, of the learner `how` says: its folder, its
/// metadata and its training-state folder; or the path refused and why.
pub(crate) fn last_state(
    dir: &Path,
    how: &Resumable,
) -> Result<(PathBuf, DqnMetadata, PathBuf), (PathBuf, ResumeError)> {
    let last = last_checkpoint(dir, how).map_err(|e| (dir.to_path_buf(), e))?;
    let meta = checkpoint::read_metadata(&last.join(checkpoint::METADATA_FILE))
        .map_err(|e| (last.clone(), ResumeError::Checkpoint(e)))?;
    if !(how.is_own)(&meta.config) {
        let reason = ResumeError::WrongLearner {
            learner: meta.config.learner(),
            expected: how.learner,
            command: how.command,
        };
        return Err((last, reason));
    }
    let Some(state) = meta.train_state.clone() else {
        return Err((last, ResumeError::NoTrainState));
    };
    let state = last.join(state);
    Ok((last, meta, state))
}

/// [`last_state`] of a DQN's run.
fn dqn_last_state(dir: &Path) -> Result<(PathBuf, DqnMetadata, PathBuf), TrainError> {
    last_state(dir, &DQN).map_err(|(path, reason)| TrainError::Resume { path, reason })
}
