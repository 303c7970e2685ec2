//! The files of a DQN run folder: `metrics.jsonl` (one line per training episode), the `best/`
//! and `last/` checkpoints, and in `last/state-<step>/` what resuming needs (both networks, the
//! Adam state, the replay buffer, and `progress.json` with the counters, the environment and the
//! generator). Every file is written atomically; a failed write names its full path.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::tensor::Bytes;
use serde::{Deserialize, Serialize};

use super::checkpoint::{self, CheckpointInfo, Counters, EvalRecord, Role, TrainingConfig};
use super::config::DqnConfig;
use super::error::{ResumeError, TrainError};
use super::replay::ReplayBuffer;
use crate::learners::logs::{self, Logs, RunLogs};
use crate::learners::population::network::QNetwork;
use crate::rng::Rng;
use crate::store::{self, WriteError, write_atomic};
use crate::tasks::Env;

/// The metrics file's name inside a run folder.
pub const METRICS_FILE: &str = "metrics.jsonl";

/// The run's full config inside a run folder, as TOML that trains the run again.
pub const CONFIG_FILE: &str = "config.toml";

/// One line of `metrics.jsonl`: a training episode as it ended. The progress display sees the
/// same.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Progress {
    pub env_steps: u64,
    pub total_timesteps: u64,
    pub episodes: u64,
    pub episode_return: f64,
    /// Mean return of the last (up to) 20 episodes.
    pub recent_mean_return: f64,
    pub epsilon: f64,
    /// Mean loss since the previous episode ended (NaN before learning starts).
    pub loss: f64,
    pub steps_per_sec: f64,
    /// The last evaluation's mean, if any.
    pub last_eval_mean: Option<f64>,
    /// The environment step of that evaluation (not a column of `metrics.jsonl`).
    #[serde(skip)]
    pub last_eval_steps: Option<u64>,
}

/// The counters and histories of a run, as saved in `state-*/progress.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(super) struct RunState {
    pub seed: u64,
    pub counters: Counters,
    pub episode_return: f64,
    /// Loss sum and count over the episode in progress, whose metrics line has their mean (a
    /// checkpoint without them starts the sum at its step).
    #[serde(default)]
    pub episode_loss: (f64, u32),
    pub recent_returns: Vec<f64>,
    pub evaluations: Vec<EvalRecord>,
    pub best: Option<EvalRecord>,
    /// The first evaluation reaching the threshold.
    #[serde(default)]
    pub first_passed: Option<EvalRecord>,
    pub solved_at: Option<EvalRecord>,
    /// Wall seconds spent before this process (for resumed runs).
    pub wall_seconds_before: f64,
}

impl RunState {
    /// A run of `seed` before its first step.
    pub fn start(seed: u64) -> RunState {
        RunState {
            seed,
            counters: Counters {
                env_steps: 0,
                gradient_steps: 0,
                episodes: 0,
            },
            episode_return: 0.0,
            episode_loss: (0.0, 0),
            recent_returns: Vec::new(),
            evaluations: Vec::new(),
            best: None,
            first_passed: None,
            solved_at: None,
            wall_seconds_before: 0.0,
        }
    }
}

/// `state-*/progress.json`: the counters with the environment and the generator.
#[derive(Serialize, Deserialize)]
pub(super) struct ProgressFile {
    pub progress: RunState,
    pub env: Env,
    pub rng: Rng,
}

/// Makes a run's folder if it is missing.
pub(super) fn prepare(out: &Path) -> Result<(), WriteError> {
    store::create_dir_all(out)
}

/// Prepares the folder of a new run: what an earlier run left there (its checkpoints and
/// metrics) is removed, so the two never mix, and the run's config is written. Callers refuse
/// a folder with results unless asked to replace them (`store::output`).
pub(super) fn start(out: &Path, config: &DqnConfig) -> Result<(), WriteError> {
    prepare(out)?;
    write_config(out, config)?;
    let gone = |r: std::io::Result<()>, path: PathBuf| match r {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(WriteError { path, source: e }),
        _ => Ok(()),
    };
    for role in [Role::Best, Role::Last] {
        let path = out.join(role.folder());
        gone(std::fs::remove_dir_all(&path), path)?;
    }
    let metrics = out.join(METRICS_FILE);
    gone(std::fs::remove_file(&metrics), metrics)?;
    logs::remove_from(out)
}

/// Writes `config.toml`: every key of the run's config, so that `train-dqn --config` on it
/// trains the same run (with the same seed) and a reader sees every setting in one place.
pub(super) fn write_config(out: &Path, config: &DqnConfig) -> Result<(), WriteError> {
    let path = out.join(CONFIG_FILE);
    let toml = config
        .to_toml()
        .map_err(|e| WriteError::at(&path)(std::io::Error::other(e)))?;
    let text = format!(
        "# The full config of this run; `cartpole train-dqn --config {CONFIG_FILE}` trains it again.\n{toml}"
    );
    write_atomic(&path, text.as_bytes())
}

/// `metrics.jsonl`, open for appending: one line per training episode, flushed as written.
pub(super) struct MetricsLog {
    path: PathBuf,
    file: std::io::BufWriter<std::fs::File>,
}

impl MetricsLog {
    pub fn open(out: &Path) -> Result<MetricsLog, WriteError> {
        let path = out.join(METRICS_FILE);
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(WriteError::at(&path))?;
        Ok(MetricsLog {
            path,
            file: std::io::BufWriter::new(file),
        })
    }

    pub fn write(&mut self, p: &Progress) -> Result<(), WriteError> {
        let line = serde_json::to_string(p).expect("progress always serialises");
        writeln!(self.file, "{line}")
            .and_then(|_| self.file.flush())
            .map_err(WriteError::at(&self.path))
    }
}

/// One training episode as `metrics.jsonl` records it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodePoint {
    /// Environment steps when the episode ended.
    pub env_steps: u64,
    pub episode_return: f64,
    pub epsilon: f64,
    /// Mean loss over the episode; none before learning starts.
    pub loss: Option<f64>,
}

/// A `metrics.jsonl` that could not be read.
#[derive(Debug, thiserror::Error)]
pub enum MetricsError {
    #[error("cannot read '{path}': {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("'{path}' line {line} is not a metrics record: {reason}")]
    Line {
        path: PathBuf,
        line: usize,
        reason: String,
    },
}

/// The training episodes the `metrics.jsonl` of the run in `dir` records, in order.
pub fn read_metrics(dir: &Path) -> Result<Vec<EpisodePoint>, MetricsError> {
    let path = dir.join(METRICS_FILE);
    let text = std::fs::read_to_string(&path).map_err(|source| MetricsError::Read {
        path: path.clone(),
        source,
    })?;
    let mut episodes = Vec::new();
    for (i, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let bad = |reason: String| MetricsError::Line {
            path: path.clone(),
            line: i + 1,
            reason,
        };
        let v: serde_json::Value = serde_json::from_str(line).map_err(|e| bad(e.to_string()))?;
        let number = |key: &str| v.get(key).and_then(serde_json::Value::as_f64);
        let (Some(steps), Some(ret), Some(epsilon)) = (
            v.get("env_steps").and_then(serde_json::Value::as_u64),
            number("episode_return"),
            number("epsilon"),
        ) else {
            return Err(bad("it lacks env_steps, episode_return or epsilon".into()));
        };
        episodes.push(EpisodePoint {
            env_steps: steps,
            episode_return: ret,
            epsilon,
            // Written as null while it is NaN (before learning starts).
            loss: number("loss").filter(|l| l.is_finite()),
        });
    }
    Ok(episodes)
}

/// Opens the TensorBoard and CSV logs of the run in `out`: those `logs` asks for and those the
/// run already writes there; none if neither. A run resumed at `env_steps` (above 0) refills the
/// logs' rollout means from its `metrics.jsonl`.
pub(super) fn open_logs(
    out: &Path,
    logs: Logs,
    env_steps: u64,
) -> Result<Option<RunLogs>, WriteError> {
    let logs = logs.with_those_in(out);
    if logs == Logs::NONE {
        return Ok(None);
    }
    // A run's own metrics always read; a file that does not starts the means afresh.
    let episodes: Vec<(u64, f64)> = if env_steps > 0 {
        read_metrics(out)
            .unwrap_or_default()
            .iter()
            .map(|e| (e.env_steps, e.episode_return))
            .collect()
    } else {
        Vec::new()
    };
    let resumed = (env_steps > 0).then_some((env_steps, episodes.as_slice()));
    RunLogs::open(out, logs, resumed).map(Some)
}

/// Keeps the first `episodes` lines of `metrics.jsonl` (those the resumed checkpoint had seen).
pub(super) fn trim_metrics(out: &Path, episodes: u64) -> Result<(), WriteError> {
    let path = out.join(METRICS_FILE);
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(());
    };
    let kept: String = text
        .lines()
        .take(episodes as usize)
        .map(|l| format!("{l}\n"))
        .collect();
    write_atomic(&path, kept.as_bytes())
}

/// Writes a checkpoint of `network` into `dir`: its weights, then `checkpoint.json`.
pub(super) fn save_checkpoint(
    dir: &Path,
    role: Role,
    config: &DqnConfig,
    network: &QNetwork,
    state: &RunState,
    train_state: Option<String>,
) -> Result<(), TrainError> {
    let evaluation = match role {
        Role::Best => state.best.clone(),
        Role::Last => state.evaluations.last().cloned(),
    };
    let info = CheckpointInfo {
        role,
        config: TrainingConfig::Dqn(config.clone()),
        seed: state.seed,
        counters: state.counters,
        evaluation,
        train_state,
    };
    checkpoint::save(dir, network, info)?;
    Ok(())
}

/// Everything of one seed that its `last/` checkpoint saves.
pub(super) struct LastCheckpoint<'a> {
    pub state: &'a RunState,
    pub env: &'a Env,
    pub rng: &'a Rng,
    pub replay: &'a ReplayBuffer,
    pub online: &'a QNetwork,
    pub target: &'a QNetwork,
    /// The Adam state, as a single network's optimizer writes it.
    pub optimizer: &'a Bytes,
}

/// Writes `out/last/`: the training state into a new `state-<step>/` folder, then the weights and
/// `checkpoint.json`.
pub(super) fn save_last(
    out: &Path,
    config: &DqnConfig,
    last: &LastCheckpoint,
    wall_seconds: f64,
) -> Result<(), TrainError> {
    save_last_with(
        out,
        last.state.counters.env_steps,
        |state| write_state(state, last, wall_seconds),
        |dir, state_name| {
            save_checkpoint(
                dir,
                Role::Last,
                config,
                last.online,
                last.state,
                Some(state_name),
            )
        },
    )
}

/// Writes `out/last/` of any learner's run at `env_steps`: `write_state` fills a new
/// `state-<step>/` folder with what resuming needs, then `commit` writes the checkpoint into
/// `last/` naming that folder. On a failing disk the previous checkpoint stays as it was, and
/// what was written of this one goes, so it takes no space.
pub fn save_last_with<E: From<WriteError>>(
    out: &Path,
    env_steps: u64,
    write_state: impl FnOnce(&Path) -> Result<(), E>,
    commit: impl FnOnce(&Path, String) -> Result<(), E>,
) -> Result<(), E> {
    let dir = out.join(Role::Last.folder());
    let state_name = format!("state-{env_steps:09}");
    let state = dir.join(&state_name);
    let fresh = !state.exists();
    store::create_dir_all(&state)?;
    let saved = write_state(&state).and_then(|()| commit(&dir, state_name));
    if saved.is_err() && fresh {
        let _ = std::fs::remove_dir_all(&state);
    }
    saved
}

/// A network's Burn record, as a training state keeps it.
pub fn network_record(net: &QNetwork) -> Vec<u8> {
    net.clone()
        .into_record()
        .into_bytes()
        .expect("an in-memory burnpack always encodes")
        .to_vec()
}

/// The files of a training-state folder.
fn write_state(state: &Path, last: &LastCheckpoint, wall_seconds: f64) -> Result<(), TrainError> {
    write_atomic(&state.join("online.bpk"), &network_record(last.online))?;
    write_atomic(&state.join("target.bpk"), &network_record(last.target))?;
    write_atomic(&state.join("optimizer.bpk"), last.optimizer)?;
    let replay = &last.replay;
    let mut bytes = Vec::with_capacity(replay.len() * (8 * replay.width() + 7) + 40);
    replay
        .write_to(&mut bytes)
        .expect("writing to memory cannot fail");
    write_atomic(&state.join("replay.bin"), &bytes)?;
    let mut progress = last.state.clone();
    progress.wall_seconds_before = wall_seconds;
    let file = ProgressFile {
        progress,
        env: last.env.clone(),
        rng: last.rng.clone(),
    };
    let progress = serde_json::to_vec(&file).expect("progress always serialises");
    write_atomic(&state.join("progress.json"), &progress)?;
    Ok(())
}

/// A training-state folder's `progress.json`, upgraded from an older layout where needed.
pub(super) fn read_progress(state: &Path) -> Result<ProgressFile, ResumeError> {
    let bytes = std::fs::read(state.join("progress.json")).map_err(|source| ResumeError::Read {
        file: "progress.json",
        source,
    })?;
    let damaged = |reason: String| ResumeError::Damaged {
        file: "progress.json",
        reason,
    };
    let bytes = store::upgrade::progress(&bytes).map_err(|e| damaged(e.to_string()))?;
    serde_json::from_slice(&bytes).map_err(|e| damaged(e.to_string()))
}
