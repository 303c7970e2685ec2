//! Tabular Q-learning on a bucketed state, exactly as the report describes it.
//!
//! The observation is cut into buckets per dimension ([`Discretizer`]), the Q-table starts at
//! zero, actions are epsilon-greedy, and after every step
//! `Q(s,a) += lr * (r + gamma * max_a' Q(s',a') - Q(s,a))`. Learning and exploration rates are
//! recomputed at the start of every episode from the report's log10 schedule. Like the report's
//! code, the update bootstraps from terminal states too; `terminal_masking = true` uses `r`
//! alone when the episode terminated (never when it was truncated), so the fix can be measured.
//! "Solved" is `solved_streak` consecutive episodes each lasting at least `solved_length` steps.

mod discretizer;

pub use discretizer::{Discretizer, DiscretizerError};

use std::time::Instant;

use rand::RngExt as _;
use serde::{Deserialize, Serialize};

use crate::env::{Action, CartPole, Environment, Observation, Params};
use crate::rng;
use crate::schedule::Schedule;

/// Everything that defines a tabular run except the seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QConfig {
    /// The environment trained in.
    pub env: Params,
    /// Buckets per dimension (x, x_dot, theta, theta_dot); 1 ignores the dimension.
    pub buckets: [usize; 4],
    /// Lower bound per dimension; values at or below go to the first bucket.
    pub lower_bounds: [f64; 4],
    /// Upper bound per dimension; values at or above go to the last bucket.
    pub upper_bounds: [f64; 4],
    /// Discount factor.
    pub gamma: f64,
    /// Learning rate per episode.
    pub learning_rate: Schedule,
    /// Exploration rate (epsilon) per episode.
    pub exploration: Schedule,
    /// Episodes at most.
    pub max_episodes: u64,
    /// An episode counts towards the streak when it lasts at least this many steps.
    pub solved_length: u32,
    /// Consecutive qualifying episodes that make the task solved.
    pub solved_streak: u32,
    /// Stop training as soon as the task is solved.
    pub stop_when_solved: bool,
    /// Do not bootstrap from terminated (as opposed to truncated) transitions.
    pub terminal_masking: bool,
}

impl Default for QConfig {
    /// The report's best settings.
    fn default() -> Self {
        QConfig {
            env: Params::default(),
            buckets: [1, 1, 6, 3],
            lower_bounds: [-2.4, -0.5, -0.41887902047863906, -(50f64.to_radians())],
            upper_bounds: [2.4, 0.5, 0.41887902047863906, 50f64.to_radians()],
            gamma: 0.99,
            learning_rate: Schedule::report_log10(0.1, 0.5),
            exploration: Schedule::report_log10(0.01, 1.0),
            max_episodes: 1200,
            solved_length: 150,
            solved_streak: 100,
            stop_when_solved: true,
            terminal_masking: false,
        }
    }
}

/// A configuration that cannot be trained.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QConfigError {
    #[error(transparent)]
    Env(#[from] crate::env::ParamsError),
    #[error(transparent)]
    Buckets(#[from] DiscretizerError),
    #[error(transparent)]
    Schedule(#[from] crate::schedule::ScheduleError),
    #[error("gamma is {0}; it must be in [0, 1]")]
    Gamma(f64),
    #[error("{field} is 0; it must be at least 1")]
    Zero { field: &'static str },
}

impl QConfig {
    /// Checks every field, naming the first bad one.
    pub fn validate(&self) -> Result<(), QConfigError> {
        self.env.validate()?;
        Discretizer::new(self.buckets, self.lower_bounds, self.upper_bounds)?;
        if !(self.gamma.is_finite() && (0.0..=1.0).contains(&self.gamma)) {
            return Err(QConfigError::Gamma(self.gamma));
        }
        self.learning_rate.validate_unit("learning_rate")?;
        self.exploration.validate_unit("exploration")?;
        for (field, value) in [
            ("max_episodes", self.max_episodes),
            ("solved_streak", u64::from(self.solved_streak)),
        ] {
            if value == 0 {
                return Err(QConfigError::Zero { field });
            }
        }
        Ok(())
    }
}

/// Q-values for every bucketed state and action, row-major `[state][action]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "QTableSpec")]
pub struct QTable {
    discretizer: Discretizer,
    values: Vec<[f64; 2]>,
}

/// The serialised form of a [`QTable`], checked by [`QTable::from_values`] when read.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct QTableSpec {
    discretizer: Discretizer,
    values: Vec<[f64; 2]>,
}

impl TryFrom<QTableSpec> for QTable {
    type Error = String;
    fn try_from(spec: QTableSpec) -> Result<QTable, String> {
        QTable::from_values(spec.discretizer, spec.values)
    }
}

impl QTable {
    /// A table of zeros over the discretizer's states.
    pub fn zeros(discretizer: Discretizer) -> QTable {
        let values = vec![[0.0; 2]; discretizer.states()];
        QTable {
            discretizer,
            values,
        }
    }

    /// A table from saved values, checked against the discretizer's size.
    pub fn from_values(discretizer: Discretizer, values: Vec<[f64; 2]>) -> Result<QTable, String> {
        if values.len() != discretizer.states() {
            return Err(format!(
                "the table has {} rows but buckets {:?} make {} states",
                values.len(),
                discretizer.buckets(),
                discretizer.states()
            ));
        }
        if let Some(i) = values
            .iter()
            .position(|row| !row.iter().all(|v| v.is_finite()))
        {
            return Err(format!("row {i} holds a value that is not a finite number"));
        }
        Ok(QTable {
            discretizer,
            values,
        })
    }

    /// The discretizer that indexes the table.
    pub fn discretizer(&self) -> &Discretizer {
        &self.discretizer
    }

    /// The rows, one per bucketed state.
    pub fn values(&self) -> &[[f64; 2]] {
        &self.values
    }

    /// The greedy action in a bucketed state; ties go to `Left`, as `np.argmax` does.
    #[inline]
    pub fn greedy(&self, state: usize) -> Action {
        let [left, right] = self.values[state];
        if right > left {
            Action::Right
        } else {
            Action::Left
        }
    }

    /// The greedy action for an observation.
    #[inline]
    pub fn act(&self, observation: &Observation) -> Action {
        self.greedy(self.discretizer.index(observation))
    }

    /// The largest value in the table (the report's "best Q").
    pub fn best_q(&self) -> f64 {
        self.values
            .iter()
            .flatten()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
    }
}

/// What one episode of training did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EpisodeStats {
    /// 0-based episode index.
    pub episode: u64,
    /// Steps the episode lasted.
    pub length: u32,
    /// Learning rate used.
    pub learning_rate: f64,
    /// Exploration rate used.
    pub exploration: f64,
    /// Current run of qualifying episodes.
    pub streak: u32,
}

/// The outcome of a training run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QRunResult {
    /// The streak was reached.
    pub solved: bool,
    /// Episodes trained when the streak was reached (counting from 1), if it was.
    pub solved_after_episodes: Option<u64>,
    /// Episodes trained in all.
    pub episodes: u64,
    /// Environment steps taken in all.
    pub steps: u64,
    /// The largest Q-value at the end.
    pub best_q: f64,
    /// Wall-clock seconds of training.
    pub wall_seconds: f64,
    /// Length of every episode, in order.
    pub episode_lengths: Vec<u32>,
}

/// Trains a Q-table with the report's algorithm; `on_episode` sees every finished episode.
impl QRunResult {
    /// Environment steps taken until the solving criterion was met, if it was.
    pub fn steps_to_solve(&self) -> Option<u64> {
        self.solved_after_episodes.map(|e| {
            self.episode_lengths[..e as usize]
                .iter()
                .map(|&l| u64::from(l))
                .sum()
        })
    }
}

pub fn train(
    config: &QConfig,
    seed: u64,
    mut on_episode: impl FnMut(&EpisodeStats),
) -> Result<(QTable, QRunResult), QConfigError> {
    config.validate()?;
    let start = Instant::now();
    let discretizer = Discretizer::new(config.buckets, config.lower_bounds, config.upper_bounds)?;
    let mut table = QTable::zeros(discretizer);
    let mut env = CartPole::new(config.env, seed);
    // Exploration has its own stream, derived from the seed, so that it is independent of resets.
    let mut rng = rng::seeded(seed.wrapping_add(0x9e37_79b9_7f4a_7c15));
    let mut streak = 0u32;
    let mut solved_after = None;
    let mut lengths = Vec::new();
    let mut steps = 0u64;
    for episode in 0..config.max_episodes {
        let learning_rate = config.learning_rate.value(episode);
        let exploration = config.exploration.value(episode);
        let mut observation = if episode == 0 {
            env.observation()
        } else {
            env.reset()
        };
        let mut state = table.discretizer.index(&observation);
        let mut length = 0u32;
        loop {
            let action = if rng.random::<f64>() < exploration {
                Action::from_index(rng::below(&mut rng, 2))
            } else {
                table.greedy(state)
            };
            let result = env
                .step(action)
                .expect("the episode is running until it is done");
            observation = result.observation;
            let next = table.discretizer.index(&observation);
            let bootstrap = if config.terminal_masking && result.terminated {
                0.0
            } else {
                let [l, r] = table.values[next];
                config.gamma * l.max(r)
            };
            let q = &mut table.values[state][action.index()];
            *q += learning_rate * (result.reward + bootstrap - *q);
            state = next;
            length += 1;
            if result.done() {
                break;
            }
        }
        steps += u64::from(length);
        lengths.push(length);
        streak = if length >= config.solved_length {
            streak + 1
        } else {
            0
        };
        on_episode(&EpisodeStats {
            episode,
            length,
            learning_rate,
            exploration,
            streak,
        });
        if streak >= config.solved_streak && solved_after.is_none() {
            solved_after = Some(episode + 1);
            if config.stop_when_solved {
                break;
            }
        }
    }
    let result = QRunResult {
        solved: solved_after.is_some(),
        solved_after_episodes: solved_after,
        episodes: lengths.len() as u64,
        steps,
        best_q: table.best_q(),
        wall_seconds: start.elapsed().as_secs_f64(),
        episode_lengths: lengths,
    };
    Ok((table, result))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_trains_the_same_table() {
        let config = QConfig::default();
        let (a, ra) = train(&config, 5, |_| {}).unwrap();
        let (b, rb) = train(&config, 5, |_| {}).unwrap();
        assert_eq!(a, b);
        assert_eq!(ra.episode_lengths, rb.episode_lengths);
    }

    #[test]
    fn the_report_config_learns_to_balance() {
        let (table, result) = train(&QConfig::default(), 0, |_| {}).unwrap();
        assert!(result.solved, "{:?}", result.solved_after_episodes);
        assert!(
            result.best_q > 50.0 && result.best_q < 101.0,
            "best Q {}",
            result.best_q
        );
        let mut env = CartPole::new(Params::default(), 1234);
        let mut length = 0;
        while !env.step(table.act(&env.observation())).unwrap().done() {
            length += 1;
        }
        assert!(length >= 150, "greedy episode lasted {length}");
    }

    #[test]
    fn terminal_masking_changes_the_updates() {
        let masked = QConfig {
            terminal_masking: true,
            ..QConfig::default()
        };
        let (a, _) = train(&QConfig::default(), 1, |_| {}).unwrap();
        let (b, _) = train(&masked, 1, |_| {}).unwrap();
        assert_ne!(a.values(), b.values());
    }

    #[test]
    fn validation_names_the_field() {
        let c = QConfig {
            gamma: 1.5,
            ..QConfig::default()
        };
        assert!(c.validate().unwrap_err().to_string().contains("gamma"));
        let c = QConfig {
            buckets: [1, 0, 6, 3],
            ..QConfig::default()
        };
        assert!(c.validate().unwrap_err().to_string().contains("buckets"));
        let c = QConfig {
            learning_rate: Schedule::report_log10(0.1, 1.5),
            ..QConfig::default()
        };
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("learning_rate")
        );
    }
}
