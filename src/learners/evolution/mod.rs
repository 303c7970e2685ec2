//! Neuroevolution: learning a policy network's weights by evolution instead of gradients, the
//! report's "genetic algorithm" and, as the strong member of the same family, CMA-ES.
//!
//! A genome is the weight vector of a network of the DQN's kind ([`genome`]): its greedy action
//! is the argmax of its outputs, so a genome's network is saved as a DQN checkpoint and every
//! command that reads a saved model reads it unchanged. A generation plays every genome on the
//! same episodes (common start states, drawn afresh each generation), all as the lanes of one
//! batch; a genome's fitness is its mean return. The search is either a plain genetic algorithm
//! ([`ga`]) or CMA-ES ([`cmaes`]). Every `eval_interval` generations the run's candidate (CMA-ES:
//! the distribution's mean; the GA: the generation's fittest genome) is evaluated greedily on
//! the evaluation episodes, exactly as `evaluate` would; the best is kept in `best/`, and the
//! run stops once an evaluation reaches the threshold or its environment steps reach the budget
//! ([`train`]).

pub mod cmaes;
pub mod ga;
pub mod genome;
pub mod train;

use serde::{Deserialize, Serialize};

use crate::learners::population::network::{NetworkError, QNetworkConfig};
use crate::tasks::{Task, TaskError};

/// How the weights are searched for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Method {
    /// CMA-ES from the seed's initial network with step size `sigma`.
    CmaEs {
        #[serde(default = "default_sigma")]
        sigma: f64,
    },
    /// A plain genetic algorithm: the first generation is `population` networks drawn as the
    /// DQN draws its initial one.
    Ga {
        /// The fittest this many pass unchanged to the next generation.
        #[serde(default = "default_elite")]
        elite: usize,
        /// Each parent is the fittest of this many genomes drawn at random.
        #[serde(default = "default_tournament")]
        tournament: usize,
        /// The chance that a child mixes two parents gene by gene rather than copying one.
        #[serde(default = "default_crossover")]
        crossover: f64,
        /// The chance that each gene of a child is mutated ...
        #[serde(default = "default_mutation_rate")]
        mutation_rate: f64,
        /// ... by this times a standard normal draw.
        #[serde(default = "default_mutation_sigma")]
        mutation_sigma: f64,
    },
}

fn default_sigma() -> f64 {
    0.5
}
fn default_elite() -> usize {
    2
}
fn default_tournament() -> usize {
    3
}
fn default_crossover() -> f64 {
    0.5
}
fn default_mutation_rate() -> f64 {
    0.2
}
fn default_mutation_sigma() -> f64 {
    0.1
}

impl Method {
    /// Its name in output: `cma-es` or `ga`.
    pub fn name(&self) -> &'static str {
        match self {
            Method::CmaEs { .. } => "cma-es",
            Method::Ga { .. } => "ga",
        }
    }

    /// Its name in tables: `CMA-ES` or `GA`.
    pub fn label(&self) -> &'static str {
        match self {
            Method::CmaEs { .. } => "CMA-ES",
            Method::Ga { .. } => "GA",
        }
    }
}

/// Everything that defines a neuroevolution run except the seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvolutionConfig {
    /// The task, as every config's `[env]` table.
    #[serde(with = "crate::tasks::serde_task")]
    pub env: Task,
    /// The network whose weights evolve (its `init` draws the start).
    pub network: QNetworkConfig,
    /// CMA-ES or the GA, with its settings: a `[method]` table with `kind = "cma-es"` or
    /// `kind = "ga"`.
    pub method: Method,
    /// Genomes per generation.
    pub population: usize,
    /// Episodes each genome plays per generation (the same start states for every genome).
    pub episodes: usize,
    /// Environment steps of the generations' episodes at most (evaluations are apart, as a
    /// DQN's are).
    pub total_timesteps: u64,
    /// Evaluate the candidate every this many generations (and after the last).
    pub eval_interval: u64,
    /// Greedy episodes per evaluation.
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

impl Default for EvolutionConfig {
    fn default() -> Self {
        EvolutionConfig {
            env: Task::default(),
            network: QNetworkConfig {
                hidden: vec![8],
                ..QNetworkConfig::default()
            },
            method: Method::CmaEs {
                sigma: default_sigma(),
            },
            population: 16,
            episodes: 4,
            total_timesteps: 1_000_000,
            eval_interval: 1,
            eval_episodes: 100,
            eval_threshold: None,
            eval_seed: 1_000_000_000,
            normalize_observations: false,
        }
    }
}

/// A neuroevolution config that cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvolutionConfigError {
    #[error(transparent)]
    Task(#[from] TaskError),
    #[error(transparent)]
    Network(#[from] NetworkError),
    #[error("{field} is 0; it must be at least 1")]
    Zero { field: &'static str },
    #[error("population is {0}; it must be at least 2")]
    Population(usize),
    #[error("{field} is {value}; it must be between 0 and 1")]
    Chance { field: &'static str, value: f64 },
    #[error("{field} is {value}; it must be a positive number")]
    NotPositive { field: &'static str, value: f64 },
    #[error(
        "method.elite is {elite} but population is {population}; keep fewer than the population"
    )]
    Elite { elite: usize, population: usize },
    #[error(
        "the network has {0} weights; CMA-ES keeps a covariance of every pair, so it takes at most 2000 (make network.hidden smaller)"
    )]
    TooManyGenes(usize),
    #[error(
        "population x episodes is {0} lanes; at most 1,000,000 are stepped together (fewer genomes or episodes)"
    )]
    TooManyLanes(usize),
}

impl EvolutionConfig {
    /// Checks every field, naming the first bad one and what is allowed.
    pub fn validate(&self) -> Result<(), EvolutionConfigError> {
        self.env.validate()?;
        self.network.validate()?;
        for (field, v) in [
            ("episodes", self.episodes as u64),
            ("total_timesteps", self.total_timesteps),
            ("eval_interval", self.eval_interval),
            ("eval_episodes", self.eval_episodes as u64),
        ] {
            if v == 0 {
                return Err(EvolutionConfigError::Zero { field });
            }
        }
        if self.population < 2 {
            return Err(EvolutionConfigError::Population(self.population));
        }
        let lanes = self.population.saturating_mul(self.episodes);
        if lanes > 1_000_000 {
            return Err(EvolutionConfigError::TooManyLanes(lanes));
        }
        let positive = |field, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(EvolutionConfigError::NotPositive { field, value })
            }
        };
        match &self.method {
            Method::CmaEs { sigma } => {
                positive("method.sigma", *sigma)?;
                let genes = genome::Shape::new(&self.network, &self.env, false).genes();
                if genes > 2000 {
                    return Err(EvolutionConfigError::TooManyGenes(genes));
                }
            }
            Method::Ga {
                elite,
                tournament,
                crossover,
                mutation_rate,
                mutation_sigma,
            } => {
                if *elite >= self.population {
                    return Err(EvolutionConfigError::Elite {
                        elite: *elite,
                        population: self.population,
                    });
                }
                if *tournament == 0 {
                    return Err(EvolutionConfigError::Zero {
                        field: "method.tournament",
                    });
                }
                for (field, value) in [
                    ("method.crossover", *crossover),
                    ("method.mutation_rate", *mutation_rate),
                ] {
                    if !(0.0..=1.0).contains(&value) {
                        return Err(EvolutionConfigError::Chance { field, value });
                    }
                }
                positive("method.mutation_sigma", *mutation_sigma)?;
            }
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

    fn shipped(name: &str) -> EvolutionConfig {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("configs")
            .join(name);
        crate::config::load_toml(&path).unwrap()
    }

    #[test]
    fn the_shipped_configs_load_and_cmaes_toml_is_the_built_in_default() {
        assert_eq!(shipped("cmaes.toml"), EvolutionConfig::default());
        let ga = shipped("ga.toml");
        ga.validate().unwrap();
        assert_eq!(ga.method.name(), "ga");
    }

    #[test]
    fn bad_settings_are_named() {
        let mut c = EvolutionConfig {
            population: 1,
            ..EvolutionConfig::default()
        };
        assert_eq!(c.validate(), Err(EvolutionConfigError::Population(1)));
        c.population = 16;
        c.network.hidden = vec![64, 64];
        assert!(matches!(
            c.validate(),
            Err(EvolutionConfigError::TooManyGenes(4610))
        ));
    }
}
