//! `config list` and `config show`.

use anyhow::Result;
use clap::Subcommand;

use std::path::Path;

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
