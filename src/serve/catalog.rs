//! What the server can play: the shipped models (built into the binary), the files given with
//! `--model`, and the models of the runs in its runs folder, each named by an id. Requests name
//! models by id only; a path never comes from a page.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::Serialize;

use super::runs::Runs;
use crate::eval::Policy;
use crate::learners::{self, Learner};
use crate::store::CheckpointError;
use crate::tasks::Task;

/// One model a page can play.
#[derive(Debug, Clone, Serialize)]
pub struct ModelEntry {
    pub id: String,
    /// Where it comes from: `shipped`, `file` or `run`.
    pub source: &'static str,
    pub task: String,
    /// The kind of model file: `DQN`, `Q-table` or a controller's (the loaded model's label).
    pub kind: &'static str,
    #[serde(skip)]
    pub path: PathBuf,
}

/// The models: those fixed at start and those of the runs.
pub struct Catalog {
    fixed: Vec<ModelEntry>,
    pub runs: Arc<Runs>,
}

/// A `--model` path that does not load.
#[derive(Debug, thiserror::Error)]
#[error("--model '{path}': {reason}")]
pub struct BadModel {
    pub path: PathBuf,
    #[source]
    pub reason: CheckpointError,
}

/// Why a page's model cannot act.
#[derive(Debug, thiserror::Error)]
pub enum ModelRefused {
    #[error("no model '{0}'; GET /api/models lists them")]
    Unknown(String),
    #[error(transparent)]
    Unreadable(#[from] CheckpointError),
    #[error("model '{id}' was trained on {trained} and cannot act in {asked}")]
    OtherTask {
        id: String,
        trained: String,
        asked: String,
    },
}

fn entry(id: String, source: &'static str, path: &Path) -> Result<ModelEntry, CheckpointError> {
    let model = learners::load_model(path)?;
    Ok(ModelEntry {
        id,
        source,
        task: model.task.name().into(),
        kind: model.label,
        path: path.to_path_buf(),
    })
}

impl Catalog {
    /// The shipped models and the files `models` names (each must load), with `runs`' models.
    pub fn new(models: &[PathBuf], runs: Arc<Runs>) -> Result<Catalog, BadModel> {
        let mut fixed = Vec::new();
        for name in crate::store::shipped::names() {
            let path = PathBuf::from("models").join(name);
            // A shipped model always loads: a test loads every one.
            if let Ok(e) = entry(name.trim_end_matches(".json").to_string(), "shipped", &path) {
                fixed.push(e);
            }
        }
        for (i, path) in models.iter().enumerate() {
            let stem = path
                .file_stem()
                .map_or_else(|| "model".into(), |s| s.to_string_lossy().into_owned());
            let id = format!("file-{}-{stem}", i + 1);
            let e = entry(id, "file", path).map_err(|reason| BadModel {
                path: path.clone(),
                reason,
            })?;
            fixed.push(e);
        }
        Ok(Catalog { fixed, runs })
    }

    /// Every model, the runs' included, as they are now.
    pub fn models(&self) -> Vec<ModelEntry> {
        let mut all = self.fixed.clone();
        for (id, path, task, learner) in self.runs.models() {
            all.push(ModelEntry {
                id,
                source: "run",
                task,
                kind: match learner {
                    Learner::QLearning => "Q-table",
                    other => other.label(),
                },
                path,
            });
        }
        all
    }

    /// The greedy policy of model `id`, checked to act in `task`.
    pub fn policy(&self, id: &str, task: &Task) -> Result<Box<dyn Policy>, ModelRefused> {
        let path = match self.fixed.iter().find(|m| m.id == id) {
            Some(m) => m.path.clone(),
            None => self
                .runs
                .models()
                .into_iter()
                .find(|(run, ..)| run == id)
                .map(|(_, path, ..)| path)
                .ok_or_else(|| ModelRefused::Unknown(id.to_string()))?,
        };
        let model = learners::load_model(&path)?;
        if model.task.name() != task.name() {
            return Err(ModelRefused::OtherTask {
                id: id.to_string(),
                trained: model.task.name().to_string(),
                asked: task.name().to_string(),
            });
        }
        Ok(model.policy)
    }
}
