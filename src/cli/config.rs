//! `config list` and `config show`, and reading the config files that the training commands
//! are given (or the shipped one for `--env`).

use anyhow::{Context, Result};
use clap::Subcommand;

use std::path::{Path, PathBuf};

use cartpole_rl::learners::Learner;
use cartpole_rl::learners::dqn::config::DqnConfig;
use cartpole_rl::learners::tabular::QConfig;
use cartpole_rl::tasks::Task;

#[derive(Debug, Subcommand)]
pub enum ConfigCommand {
    /// Every built-in config with its first comment line.
    List,
    /// Print a built-in config exactly as shipped (redirect it into a file to edit it).
    Show {
        /// Its name, as `config list` prints it (dqn, qlearning-acrobot, sweep-q-buckets, ...).
        name: String,
    },
}

/// Prints the built-in configs, or one of them.
pub(super) fn run(command: ConfigCommand) -> Result<()> {
    match command {
        ConfigCommand::List => {
            for (name, text) in cartpole_rl::config::BUILTIN {
                let about = text
                    .lines()
                    .find_map(|l| l.strip_prefix('#'))
                    .map_or("", str::trim);
                println!("{name:<36} {about}");
            }
            Ok(())
        }
        ConfigCommand::Show { name } => {
            let (_, text) = cartpole_rl::config::builtin(Path::new(&name)).ok_or_else(|| {
                anyhow::anyhow!(
                    "no built-in config is named '{name}'; the built-in configs are {}",
                    cartpole_rl::config::builtin_names()
                )
            })?;
            print!("{text}");
            Ok(())
        }
    }
}

/// The config file to read: the one given, or the learner's shipped config for `--env`.
pub(super) fn config_path(given: Option<&Path>, kind: Learner, env: Option<&Task>) -> PathBuf {
    given.map_or_else(|| kind.default_config(env), Path::to_path_buf)
}

/// Refuses a config whose task is not the one `--env` names.
pub(super) fn check_env(
    config_task: &Task,
    env: Option<&Task>,
    path: &Path,
    kind: Learner,
) -> Result<()> {
    if let Some(env) = env {
        anyhow::ensure!(
            env.name() == config_task.name(),
            "config '{}' trains on {} but --env says {}; drop --env, or use a config of {} (such as {})",
            path.display(),
            config_task.name(),
            env.name(),
            env.name(),
            kind.default_config(Some(env)).display()
        );
    }
    Ok(())
}

pub(super) fn load_q_config(path: &Path, env: Option<&Task>) -> Result<QConfig> {
    let config: QConfig = cartpole_rl::config::load_toml(path)?;
    check_env(&config.env, env, path, Learner::QLearning)?;
    config
        .validate()
        .with_context(|| format!("config '{}'", path.display()))?;
    Ok(config)
}

pub(super) fn load_dqn_file(path: &Path, env: Option<&Task>) -> Result<DqnConfig> {
    let config: DqnConfig = cartpole_rl::config::load_toml(path)?;
    check_env(&config.env, env, path, Learner::Dqn)?;
    Ok(config)
}
