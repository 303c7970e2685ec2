//! Reading a learner's config the way every front end does (the command line, the Python
//! package): a file or a built-in config's name, or a table given in code, with overrides merged
//! over it, checked against the task the caller named and against itself, every error naming
//! the config.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

use super::Learner;
use super::dqn::config::DqnConfig;
use super::evolution::EvolutionConfig;
use super::imitation::ImitationConfig;
use super::policy_gradient::PgConfig;
use super::tabular::QConfig;
use crate::config::{self, ConfigError};
use crate::tasks::Task;

/// Where a config comes from.
#[derive(Debug, Clone)]
pub struct ConfigSource {
    /// The file or built-in config read, or, with `table`, the name the table goes by in
    /// messages.
    pub path: PathBuf,
    /// The config itself, given in code (a Python dict) rather than read from `path`.
    pub table: Option<toml::Table>,
    /// Keys merged over the config, table by table (as a sweep's variants are).
    pub overrides: Option<toml::Table>,
}

impl ConfigSource {
    /// The config file (or built-in name) given, or else `learner`'s shipped config for `task`.
    pub fn file(learner: Learner, given: Option<&Path>, task: Option<&Task>) -> ConfigSource {
        ConfigSource {
            path: given.map_or_else(|| learner.default_config(task), Path::to_path_buf),
            table: None,
            overrides: None,
        }
    }

    /// The config as a value: a file's text is parsed as text (so its errors name the line),
    /// a table or overrides go through [`config::merge`].
    pub fn read<T: DeserializeOwned>(&self) -> Result<T, ConfigError> {
        self.read_value().map_err(|e| match e {
            ConfigError::Missing { path, .. } if Learner::of_default_config(&path).is_some() => {
                let (learner, task) = Learner::of_default_config(&path).expect("just matched");
                let stem = learner.config_stem();
                // The learner's own config for CartPole, or else its first for another task.
                let start = config::BUILTIN
                    .iter()
                    .map(|(name, _)| *name)
                    .filter(|name| {
                        *name == stem || name.strip_prefix(stem).is_some_and(|r| r.starts_with('-'))
                    })
                    .min_by_key(|name| name.len())
                    .unwrap_or(stem);
                ConfigError::NoShipped {
                    learner: stem,
                    task: task.name(),
                    path,
                    start,
                }
            }
            other => other,
        })
    }

    fn read_value<T: DeserializeOwned>(&self) -> Result<T, ConfigError> {
        if self.table.is_none() && self.overrides.is_none() {
            return config::load_toml(&self.path);
        }
        let mut table = match &self.table {
            Some(t) => t.clone(),
            None => config::load_table(&self.path)?,
        };
        if let Some(o) = &self.overrides {
            config::merge(&mut table, o);
        }
        config::from_table(table, &self.path)
    }

    fn invalid(&self, message: impl std::fmt::Display) -> ConfigError {
        ConfigError::Invalid {
            path: self.path.clone(),
            message: message.to_string(),
        }
    }

    /// Refuses a config of `learner` whose task is not `task`, the one the caller named with
    /// `option` (`--env` on the command line), the hint naming `learner`'s config for it where
    /// it has one per task; a task given with parameters of its own (a task
    /// file, `--env FILE`) replaces the config's `[env]`, a task given by name keeps it.
    fn take_task(
        &self,
        learner: Option<Learner>,
        config_task: &mut Task,
        task: Option<&Task>,
        option: &str,
    ) -> Result<(), ConfigError> {
        let Some(task) = task else {
            return Ok(());
        };
        if task.name() != config_task.name() {
            let hint = match learner {
                Some(learner) => format!(
                    "use a config of {} (such as {})",
                    task.name(),
                    learner.default_config(Some(task)).display()
                ),
                None => format!(
                    "give a config whose [env] has task = \"{}\" (start one from `cartpole config show {}`)",
                    task.name(),
                    self.path.display()
                ),
            };
            return Err(self.invalid(format_args!(
                "it trains on {} but {option} says {}; drop {option}, or {hint}",
                config_task.name(),
                task.name(),
            )));
        }
        if Task::named(task.name()).as_ref() != Ok(task) {
            *config_task = *task;
        }
        Ok(())
    }

    /// A DQN config, of `task` when one is named (by `option`). Not yet validated: callers
    /// override keys first, then call [`ConfigSource::validate_dqn`].
    pub fn dqn(&self, task: Option<&Task>, option: &str) -> Result<DqnConfig, ConfigError> {
        let mut config: DqnConfig = self.read()?;
        self.take_task(Some(Learner::Dqn), &mut config.env, task, option)?;
        Ok(config)
    }

    /// Checks a DQN config read from this source, the error naming it.
    pub fn validate_dqn(&self, config: &DqnConfig) -> Result<(), ConfigError> {
        config.validate().map_err(|e| self.invalid(e))
    }

    /// A neuroevolution config, of `task` when one is named (by `option`). Not yet validated:
    /// callers override keys first, then call [`ConfigSource::validate_evolution`].
    pub fn evolution(
        &self,
        task: Option<&Task>,
        option: &str,
    ) -> Result<EvolutionConfig, ConfigError> {
        let mut config: EvolutionConfig = self.read()?;
        self.take_task(None, &mut config.env, task, option)?;
        Ok(config)
    }

    /// Checks a neuroevolution config read from this source, the error naming it.
    pub fn validate_evolution(&self, config: &EvolutionConfig) -> Result<(), ConfigError> {
        config.validate().map_err(|e| self.invalid(e))
    }

    /// A policy-gradient config, of `task` when one is named (by `option`). Not yet validated:
    /// callers override keys first, then call [`ConfigSource::validate_pg`].
    pub fn pg(&self, task: Option<&Task>, option: &str) -> Result<PgConfig, ConfigError> {
        let mut config: PgConfig = self.read()?;
        self.take_task(None, &mut config.env, task, option)?;
        Ok(config)
    }

    /// Checks a policy-gradient config read from this source, the error naming it.
    pub fn validate_pg(&self, config: &PgConfig) -> Result<(), ConfigError> {
        config.validate().map_err(|e| self.invalid(e))
    }

    /// Checks an imitation config read from this source, the error naming it.
    pub fn validate_imitation(&self, config: &ImitationConfig) -> Result<(), ConfigError> {
        config.validate().map_err(|e| self.invalid(e))
    }

    /// A tabular Q-learning config, of `task` when one is named (by `option`), validated.
    pub fn q(&self, task: Option<&Task>, option: &str) -> Result<QConfig, ConfigError> {
        let mut config: QConfig = self.read()?;
        self.take_task(Some(Learner::QLearning), &mut config.env, task, option)?;
        config.validate().map_err(|e| self.invalid(e))?;
        Ok(config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(text: &str) -> toml::Table {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn a_shipped_config_is_the_learners_for_the_task() {
        let task = Task::named("acrobot").unwrap();
        let source = ConfigSource::file(Learner::Dqn, None, Some(&task));
        assert_eq!(source.path, Path::new("configs/dqn-acrobot.toml"));
        assert_eq!(
            source.dqn(Some(&task), "--env").unwrap().env.name(),
            "acrobot"
        );
    }

    #[test]
    fn overrides_change_only_their_keys() {
        let base = ConfigSource::file(Learner::Dqn, None, None);
        let plain = base.dqn(None, "--env").unwrap();
        let changed = ConfigSource {
            overrides: Some(table("learning_rate = 0.5\ntotal_timesteps = 777\n")),
            ..base
        }
        .dqn(None, "--env")
        .unwrap();
        assert_eq!(changed.learning_rate, 0.5);
        assert_eq!(changed.total_timesteps, 777);
        assert_eq!(changed.batch_size, plain.batch_size);
        assert_eq!(changed.network.hidden, plain.network.hidden);
    }

    #[test]
    fn a_table_reads_as_a_file_of_the_same_keys_would() {
        let text = "batch_size = 32\n[env]\ntask = \"acrobot\"\n";
        let source = ConfigSource {
            path: PathBuf::from("<dict>"),
            table: Some(table(text)),
            overrides: None,
        };
        let from_table = source.dqn(None, "task").unwrap();
        let from_text: DqnConfig = config::from_toml_str(text, Path::new("x")).unwrap();
        assert_eq!(from_table.to_toml().unwrap(), from_text.to_toml().unwrap());
    }

    #[test]
    fn another_tasks_config_and_bad_keys_are_refused_naming_the_config() {
        let cartpole = Task::named("cartpole").unwrap();
        let source = ConfigSource::file(
            Learner::QLearning,
            Some(Path::new("qlearning-acrobot")),
            None,
        );
        let err = source.q(Some(&cartpole), "task").unwrap_err().to_string();
        assert!(err.contains("config 'qlearning-acrobot'"), "{err}");
        assert!(
            err.contains("trains on acrobot but task says cartpole"),
            "{err}"
        );
        let bad = ConfigSource {
            path: PathBuf::from("<dict>"),
            table: Some(table("gamma = 2.0\n")),
            overrides: None,
        };
        let err = bad.q(None, "task").unwrap_err().to_string();
        assert!(err.starts_with("config '<dict>': gamma is 2"), "{err}");
        let unknown = ConfigSource {
            overrides: Some(table("learning_rat = 0.1\n")),
            ..ConfigSource::file(Learner::Dqn, None, None)
        };
        let err = unknown.dqn(None, "task").unwrap_err().to_string();
        assert!(err.contains("learning_rat"), "{err}");
    }
}
