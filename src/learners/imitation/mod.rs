//! Imitation learning: a network of the DQN's kind learns to act as an expert does, from the
//! expert's labels of the states it visits. The expert is any model the project loads (a DQN
//! checkpoint, a Q-table, a classical controller).
//!
//! Both methods run in iterations. Each iteration visits `labels_per_iteration` states of the
//! task (episodes one after another, the first seeded from the run's generator), asks the expert
//! for its action in every one (one label each), adds the pairs to the dataset, and trains the
//! network on the whole dataset: `epochs` passes in shuffled minibatches, cross-entropy of the
//! network's outputs (read as logits) against the expert's action, Adam, the network going on
//! from the last iteration's weights. Then the greedy network is evaluated, as `evaluate`
//! would; the best is kept in `best/`, and the run stops once an evaluation reaches the
//! threshold.
//! - **Behaviour cloning** (`bc`): the expert drives every iteration's episodes, so the dataset
//!   holds the states the expert visits.
//! - **DAgger** (Ross, Gordon and Bagnell 2011): the expert drives the first iteration only;
//!   from then on the network drives (its mixing weight beta is 1 in the first iteration and 0
//!   after, the paper's simplest schedule), so the dataset gathers the states the learner
//!   itself reaches, labelled with what the expert would have done there.
//!
//! Many seeds train as one population (their networks stacked, one Adam), every seed bit for
//! bit what it gets alone. The config is here; the run is in [`train`].

pub mod train;

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::learners::population::network::{NetworkError, QNetworkConfig};
use crate::tasks::{Task, TaskError};

/// Who drives the episodes whose states are labelled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ImitationMethod {
    /// Behaviour cloning: the expert, always.
    Bc,
    /// DAgger: the expert in the first iteration, the network after.
    Dagger,
}

impl ImitationMethod {
    /// Its name in output: `bc` or `dagger`.
    pub fn name(self) -> &'static str {
        match self {
            ImitationMethod::Bc => "bc",
            ImitationMethod::Dagger => "dagger",
        }
    }

    /// Its name in tables: `BC` or `DAgger`.
    pub fn label(self) -> &'static str {
        match self {
            ImitationMethod::Bc => "BC",
            ImitationMethod::Dagger => "DAgger",
        }
    }
}

/// Everything that defines an imitation run except the seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImitationConfig {
    /// The task, as every config's `[env]` table.
    #[serde(with = "crate::tasks::serde_task")]
    pub env: Task,
    /// The network that learns (its `init` draws the start).
    pub network: QNetworkConfig,
    /// `[method]` with `kind = "bc"` or `kind = "dagger"`.
    pub method: ImitationMethod,
    /// The model that labels states: a DQN checkpoint, a Q-table or a controller file (shipped
    /// ones by their `models/...` path), of this task.
    pub expert: PathBuf,
    /// States labelled per iteration.
    pub labels_per_iteration: usize,
    /// Iterations at most.
    pub iterations: usize,
    /// Passes over the dataset after each iteration's labels.
    pub epochs: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// Greedy episodes per evaluation (after every iteration).
    pub eval_episodes: usize,
    /// Stop once an evaluation's mean return reaches this; absent: the task's reward threshold.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eval_threshold: Option<f64>,
    /// Evaluation episode i starts as the reference's reset(seed = eval_seed + i).
    pub eval_seed: u64,
    /// Map each observed value from the task's plausible range onto [-1, 1] first.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub normalize_observations: bool,
}

impl Default for ImitationConfig {
    fn default() -> Self {
        ImitationConfig {
            env: Task::default(),
            network: QNetworkConfig::default(),
            method: ImitationMethod::Dagger,
            expert: PathBuf::from("models/lqr-cartpole.json"),
            labels_per_iteration: 100,
            iterations: 20,
            epochs: 30,
            batch_size: 64,
            learning_rate: 3e-3,
            eval_episodes: 100,
            eval_threshold: None,
            eval_seed: 1_000_000_000,
            normalize_observations: false,
        }
    }
}

/// An imitation config that cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ImitationConfigError {
    #[error(transparent)]
    Task(#[from] TaskError),
    #[error(transparent)]
    Network(#[from] NetworkError),
    #[error("{field} is 0; it must be at least 1")]
    Zero { field: &'static str },
    #[error("learning_rate is {0}; it must be a positive number")]
    LearningRate(f64),
    #[error("labels_per_iteration x iterations is {0}; at most 10,000,000 labels are kept")]
    TooManyLabels(usize),
}

impl ImitationConfig {
    /// Checks every field, naming the first bad one and what is allowed (the expert is checked
    /// when it is loaded).
    pub fn validate(&self) -> Result<(), ImitationConfigError> {
        self.env.validate()?;
        self.network.validate()?;
        for (field, v) in [
            ("labels_per_iteration", self.labels_per_iteration),
            ("iterations", self.iterations),
            ("epochs", self.epochs),
            ("batch_size", self.batch_size),
            ("eval_episodes", self.eval_episodes),
        ] {
            if v == 0 {
                return Err(ImitationConfigError::Zero { field });
            }
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return Err(ImitationConfigError::LearningRate(self.learning_rate));
        }
        let labels = self.labels_per_iteration.saturating_mul(self.iterations);
        if labels > 10_000_000 {
            return Err(ImitationConfigError::TooManyLabels(labels));
        }
        Ok(())
    }

    /// The mean return an evaluation must reach to stop the run, if any.
    pub fn threshold(&self) -> Option<f64> {
        self.eval_threshold.or(self.env.reward_threshold())
    }

    /// The config as TOML that trains the run again.
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped(name: &str) -> ImitationConfig {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("configs")
            .join(name);
        crate::config::load_toml(&path).unwrap()
    }

    #[test]
    fn the_shipped_configs_load_and_dagger_toml_is_the_built_in_default() {
        assert_eq!(shipped("dagger.toml"), ImitationConfig::default());
        let bc = shipped("bc.toml");
        assert_eq!(
            bc,
            ImitationConfig {
                method: ImitationMethod::Bc,
                ..ImitationConfig::default()
            }
        );
    }
}
