//! The learner families: tabular Q-learning ([`tabular`]), the DQN ([`dqn`]), neuroevolution
//! ([`evolution`]: GA and CMA-ES) and imitation ([`imitation`]: BC and DAgger); the networks and
//! the populations of them that train many seeds as one ([`population`]); policy gradients
//! ([`policy_gradient`]: PPO, A2C and REINFORCE, and the off-policy SAC and TD3); their schedules, reading their configs ([`configs`]), and loading any of the three kinds of model file (a
//! Q-table, a network checkpoint, a classical controller's file) as a policy.

pub mod configs;
pub mod dqn;
pub mod evolution;
pub mod imitation;
pub mod logs;
pub mod policy_gradient;
pub mod population;
pub mod schedule;
pub mod tabular;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::control::{CONTROLLER_FORMAT, ControllerFile};
use crate::eval::Policy;
use crate::store::{CheckpointError, DQN_FORMAT, Q_TABLE_FORMAT, format_of, read_model_json};
use crate::tasks::Task;
use tabular::QTableFile;

/// The learner of a sweep file (`learner`): tabular Q-learning, the DQN, or a policy-gradient
/// method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Learner {
    QLearning,
    Dqn,
    Ppo,
    A2c,
    Reinforce,
    Sac,
    Td3,
}

impl Learner {
    /// Every learner, in the order of every table that lists learners.
    pub const ALL: [Learner; 7] = [
        Learner::QLearning,
        Learner::Dqn,
        Learner::Ppo,
        Learner::A2c,
        Learner::Reinforce,
        Learner::Sac,
        Learner::Td3,
    ];

    /// Its name in sweep files, run folders and JSON: `q-learning`, `dqn`, `ppo`, `a2c`,
    /// `reinforce`, `sac`, `td3`.
    pub fn name(self) -> &'static str {
        match self {
            Learner::QLearning => "q-learning",
            Learner::Dqn => "dqn",
            Learner::Ppo => "ppo",
            Learner::A2c => "a2c",
            Learner::Reinforce => "reinforce",
            Learner::Sac => "sac",
            Learner::Td3 => "td3",
        }
    }

    /// Its name in tables and plots: `tabular Q-learning`, `DQN`, `PPO`, `A2C`, `REINFORCE`,
    /// `SAC`, `TD3`.
    pub fn label(self) -> &'static str {
        match self {
            Learner::QLearning => "tabular Q-learning",
            Learner::Dqn => "DQN",
            Learner::Ppo => "PPO",
            Learner::A2c => "A2C",
            Learner::Reinforce => "REINFORCE",
            Learner::Sac => "SAC",
            Learner::Td3 => "TD3",
        }
    }

    /// Whether it trains with `train-pg`'s config (PPO, A2C, REINFORCE, SAC, TD3).
    pub fn is_policy_gradient(self) -> bool {
        matches!(
            self,
            Learner::Ppo | Learner::A2c | Learner::Reinforce | Learner::Sac | Learner::Td3
        )
    }

    /// The policy-gradient learner of a method, as its config's `[method]` names it.
    pub fn of_method(method: &policy_gradient::Method) -> Learner {
        match method {
            policy_gradient::Method::Ppo { .. } => Learner::Ppo,
            policy_gradient::Method::A2c { .. } => Learner::A2c,
            policy_gradient::Method::Reinforce { .. } => Learner::Reinforce,
            policy_gradient::Method::Sac { .. } => Learner::Sac,
            policy_gradient::Method::Td3 { .. } => Learner::Td3,
        }
    }

    /// The shipped config of this learner for `task`: `configs/STEM.toml` for CartPole,
    /// `configs/STEM-NAME.toml` for the others, the stem `qlearning`, `dqn`, `ppo`, `a2c`,
    /// `reinforce`, `sac` or `td3`.
    pub fn default_config(self, task: Option<&Task>) -> PathBuf {
        let stem = self.config_stem();
        match task.map(Task::name) {
            None | Some("cartpole") => PathBuf::from(format!("configs/{stem}.toml")),
            Some(name) => PathBuf::from(format!("configs/{stem}-{name}.toml")),
        }
    }

    /// The stem of its shipped configs' names.
    pub fn config_stem(self) -> &'static str {
        match self {
            Learner::QLearning => "qlearning",
            Learner::Dqn => "dqn",
            Learner::Ppo => "ppo",
            Learner::A2c => "a2c",
            Learner::Reinforce => "reinforce",
            Learner::Sac => "sac",
            Learner::Td3 => "td3",
        }
    }

    /// The learner and task whose shipped config `path` would be ([`Learner::default_config`]),
    /// if its name is one of that form.
    pub fn of_default_config(path: &std::path::Path) -> Option<(Learner, Task)> {
        let name = path
            .strip_prefix("configs")
            .ok()?
            .to_str()?
            .strip_suffix(".toml")?;
        Learner::ALL.into_iter().find_map(|learner| {
            let rest = name.strip_prefix(learner.config_stem())?;
            if rest.is_empty() {
                return Some((learner, Task::named("cartpole").ok()?));
            }
            Some((learner, Task::named(rest.strip_prefix('-')?).ok()?))
        })
    }
}

/// What kind of model a path holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelKind {
    QTable,
    Dqn,
    /// A classical controller ([`crate::control`]): no learning, its gains from its task.
    Controller,
}

/// Tells what a model path holds: a Q-table file, a network checkpoint (its folder or its
/// metadata file) or a controller file.
pub fn detect(path: &Path) -> Result<ModelKind, CheckpointError> {
    if crate::store::shipped::is_dir(path) {
        return Ok(ModelKind::Dqn);
    }
    let value = read_model_json(path)?;
    match format_of(&value) {
        Some(Q_TABLE_FORMAT) => Ok(ModelKind::QTable),
        Some(DQN_FORMAT) => Ok(ModelKind::Dqn),
        Some(CONTROLLER_FORMAT) => Ok(ModelKind::Controller),
        Some(other) => Err(CheckpointError::Foreign {
            path: path.to_path_buf(),
            reason: format!(
                "its format '{other}' is none of '{Q_TABLE_FORMAT}', '{DQN_FORMAT}' and '{CONTROLLER_FORMAT}'"
            ),
        }),
        None => Err(CheckpointError::Foreign {
            path: path.to_path_buf(),
            reason: "it has no \"format\" field".to_string(),
        }),
    }
}
/// A saved model of any kind, ready to act.
pub struct LoadedModel {
    pub kind: ModelKind,
    /// The task the model was trained on.
    pub task: Task,
    /// Its greedy policy.
    pub policy: Box<dyn Policy>,
    /// What made it, as output names it: `Q-table`, `controller`, or for a network checkpoint
    /// its learner (`DQN`, `CMA-ES`, `GA`, `BC`, `DAgger`, `PPO`, `A2C`, `REINFORCE`, `SAC`,
    /// `TD3`).
    pub label: &'static str,
}

impl ModelKind {
    /// How the kind is named in output.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::QTable => "Q-table",
            ModelKind::Dqn => "DQN",
            ModelKind::Controller => "controller",
        }
    }
}

/// Loads a Q-table file, a DQN checkpoint (folder or metadata file) or a controller file,
/// whichever `path` holds.
/// DQN weights run on the default (flex) backend. Files written before there were other tasks
/// record no task and load as CartPole.
pub fn load_model(path: &Path) -> Result<LoadedModel, CheckpointError> {
    Ok(match detect(path)? {
        ModelKind::QTable => {
            let file = QTableFile::load(path)?;
            LoadedModel {
                kind: ModelKind::QTable,
                task: file.config.env,
                policy: Box::new(file.table),
                label: ModelKind::QTable.name(),
            }
        }
        ModelKind::Dqn => {
            let device = dqn::config::Backend::Flex.device();
            let loaded = dqn::checkpoint::load(path, &device)?;
            LoadedModel {
                kind: ModelKind::Dqn,
                task: *loaded.metadata.config.task(),
                label: loaded.metadata.config.label(),
                policy: population::greedy::policy_of(
                    loaded.network,
                    loaded.metadata.config.outputs(),
                    loaded.metadata.config.continuous_bounds(),
                    device,
                ),
            }
        }
        ModelKind::Controller => {
            let controller = ControllerFile::load(path)?;
            LoadedModel {
                kind: ModelKind::Controller,
                task: controller.task,
                label: ModelKind::Controller.name(),
                policy: Box::new(controller),
            }
        }
    })
}

impl LoadedModel {
    /// Checks that the model can act in `task`: the same task (its parameters may differ, as
    /// disturbances change them), or one of the same observations and actions (a CartPole model
    /// on the physical cart-pole).
    pub fn check_task(&self, task: &Task, path: &Path) -> Result<(), CheckpointError> {
        if task.family() != self.task.family() {
            return Err(CheckpointError::Foreign {
                path: path.to_path_buf(),
                reason: format!(
                    "it was trained on {} ({} observations, {} actions) and cannot act in {}; evaluate it on its own task",
                    self.task.name(),
                    self.task.obs_dim(),
                    self.task.actions(),
                    task.name()
                ),
            });
        }
        Ok(())
    }
}
