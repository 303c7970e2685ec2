//! The history of a training run, read back from its folder: one line per training episode
//! from `metrics.jsonl`, and every greedy evaluation from its `last` checkpoint. What
//! `cartpole plot-run` draws.

use std::path::{Path, PathBuf};

use super::error::TrainError;
use super::{checkpoint, resume, run_folder};

/// A run folder that could not be read as a history.
#[derive(Debug, thiserror::Error)]
pub enum HistoryError {
    #[error("cannot read '{path}': {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Metrics(#[from] run_folder::MetricsError),
    #[error(
        "'{path}' holds no training run: no metrics.jsonl, and no seed-N/ folders with one; give the --out folder of train-dqn"
    )]
    NoRun { path: PathBuf },
    #[error(
        "'{path}' holds a {learner} run, which has no training episodes to draw; plot-run draws train-dqn runs (its metrics.jsonl has one line per generation or iteration)"
    )]
    NotDqn {
        path: PathBuf,
        learner: &'static str,
    },
    #[error(transparent)]
    Train(#[from] TrainError),
}

pub use super::run_folder::EpisodePoint;

/// A run's episodes and evaluations.
#[derive(Debug, Clone, PartialEq)]
pub struct History {
    /// The run's name: its folder's.
    pub label: String,
    /// The task's name, from the run's checkpoint (none before its first).
    pub task: Option<String>,
    pub episodes: Vec<EpisodePoint>,
    /// `(environment steps, greedy evaluation mean)`, in order.
    pub evaluations: Vec<(u64, f64)>,
}

impl History {
    /// The environment steps the run reached.
    pub fn last_step(&self) -> u64 {
        let e = self.episodes.last().map_or(0, |e| e.env_steps);
        let v = self.evaluations.last().map_or(0, |v| v.0);
        e.max(v)
    }
}

/// Reads one run folder. Evaluations come from the `last` checkpoint; a run stopped before its
/// first has its episodes only.
pub fn read(dir: &Path) -> Result<History, HistoryError> {
    let meta = checkpoint::read_metadata(&checkpoint::metadata_path(dir)).ok();
    if let Some(m) = &meta
        && !matches!(m.config, checkpoint::TrainingConfig::Dqn(_))
    {
        return Err(HistoryError::NotDqn {
            path: dir.to_path_buf(),
            learner: m.config.learner(),
        });
    }
    let episodes = run_folder::read_metrics(dir)?;
    let evaluations = if dir.join("last").is_dir() {
        resume::evaluations_of(dir)?
            .iter()
            .map(|e| (e.env_steps, e.mean))
            .collect()
    } else {
        Vec::new()
    };
    let task = meta.map(|m| m.config.task().name().to_string());
    let label = dir.file_name().map_or_else(
        || dir.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    Ok(History {
        label,
        task,
        episodes,
        evaluations,
    })
}

/// Reads a run folder, or a `--seeds` folder's `seed-N/` runs in seed order.
pub fn read_runs(dir: &Path) -> Result<Vec<History>, HistoryError> {
    if dir.join("metrics.jsonl").is_file() {
        return Ok(vec![read(dir)?]);
    }
    let entries = std::fs::read_dir(dir).map_err(|source| HistoryError::Read {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut seeds: Vec<(u64, PathBuf)> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let seed = name.strip_prefix("seed-")?.parse().ok()?;
            e.path()
                .join("metrics.jsonl")
                .is_file()
                .then(|| (seed, e.path()))
        })
        .collect();
    if seeds.is_empty() {
        return Err(HistoryError::NoRun {
            path: dir.to_path_buf(),
        });
    }
    seeds.sort();
    seeds.iter().map(|(_, p)| read(p)).collect()
}
