//! Tabular Q-learning on a bucketed state, exactly as the report describes it, on any task.
//!
//! The observation is cut into buckets per dimension ([`Discretizer`]), the Q-table (one row per
//! bucketed state, one column per action of the task) starts at zero, actions are
//! epsilon-greedy, and after every step
//! `Q(s,a) += lr * (r + gamma * max_a' Q(s',a') - Q(s,a))`. Learning and exploration rates are
//! recomputed at the start of every episode from the report's log10 schedule. Like the report's
//! code, the update bootstraps from terminal states too; `terminal_masking = true` uses `r`
//! alone when the episode terminated (never when it was truncated), so the fix can be measured.
//! "Solved" is `solved_streak` consecutive episodes each with a return of at least
//! `solved_return` (for CartPole, where every step earns 1, the report's "lasting at least 150
//! steps").

mod discretizer;
mod file;
pub mod seeds;

pub use discretizer::{Discretizer, DiscretizerError};
pub use file::QTableFile;

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use rand::RngExt as _;
use serde::{Deserialize, Serialize};

use crate::eval::Policy;
use crate::learners::logs::{self, Logs};
use crate::learners::schedule::Schedule;
use crate::rng;
use crate::store::WriteError;
use crate::tasks::{Dynamics, Episode, Task};
use crate::with_task;

/// Everything that defines a tabular run except the seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QConfig {
    /// The task trained on: a table with `task = "NAME"` and its parameters (an older table
    /// without `task` is CartPole's, see [`crate::store::upgrade`]).
    #[serde(with = "crate::tasks::serde_task")]
    pub env: Task,
    /// Buckets per observed value, in the task's observation order; 1 ignores the value.
    pub buckets: Vec<usize>,
    /// Lower bound per observed value; values at or below go to the first bucket.
    pub lower_bounds: Vec<f64>,
    /// Upper bound per observed value; values at or above go to the last bucket.
    pub upper_bounds: Vec<f64>,
    /// Discount factor.
    pub gamma: f64,
    /// Learning rate per episode.
    pub learning_rate: Schedule,
    /// Exploration rate (epsilon) per episode.
    pub exploration: Schedule,
    /// Episodes at most.
    pub max_episodes: u64,
    /// An episode counts towards the streak when its return is at least this (for CartPole:
    /// lasting this many steps).
    pub solved_return: f64,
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
            env: Task::default(),
            buckets: vec![1, 1, 6, 3],
            lower_bounds: vec![-2.4, -0.5, -0.41887902047863906, -(50f64.to_radians())],
            upper_bounds: vec![2.4, 0.5, 0.41887902047863906, 50f64.to_radians()],
            gamma: 0.99,
            learning_rate: Schedule::report_log10(0.1, 0.5),
            exploration: Schedule::report_log10(0.01, 1.0),
            max_episodes: 1200,
            solved_return: 150.0,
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
    Env(#[from] crate::tasks::TaskError),
    #[error(transparent)]
    Buckets(#[from] DiscretizerError),
    #[error(transparent)]
    Schedule(#[from] crate::learners::schedule::ScheduleError),
    #[error("solved_return is {0}; it must be a finite number")]
    SolvedReturn(f64),
    #[error("gamma is {0}; it must be in [0, 1]")]
    Gamma(f64),
    #[error("{field} is 0; it must be at least 1")]
    Zero { field: &'static str },
    #[error(
        "max_episodes is {0}; at most {MAX_EPISODES} is allowed (every episode's return and length are kept)"
    )]
    TooManyEpisodes(u64),
}

/// The most episodes one tabular run may take: its result keeps every episode's return and
/// length (16 bytes each), so this bounds that record to 160 MB.
pub const MAX_EPISODES: u64 = 10_000_000;

impl QConfig {
    /// Checks every field, naming the first bad one.
    pub fn validate(&self) -> Result<(), QConfigError> {
        self.env.validate()?;
        self.discretizer()?;
        if !self.solved_return.is_finite() {
            return Err(QConfigError::SolvedReturn(self.solved_return));
        }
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
        if self.max_episodes > MAX_EPISODES {
            return Err(QConfigError::TooManyEpisodes(self.max_episodes));
        }
        Ok(())
    }

    /// The discretizer of the config, checked against the task's observation width.
    pub fn discretizer(&self) -> Result<Discretizer, DiscretizerError> {
        let names = self.env.obs_names();
        if self.buckets.len() != names.len() {
            return Err(DiscretizerError::Width {
                given: self.buckets.len(),
                width: names.len(),
                names: names.join(", "),
            });
        }
        Discretizer::new(&self.buckets, &self.lower_bounds, &self.upper_bounds)
    }
}

/// Q-values for every bucketed state and action, row-major `[state][action]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "QTableSpec", into = "QTableSpec")]
pub struct QTable {
    discretizer: Discretizer,
    actions: usize,
    /// `states * actions` values, row-major.
    values: Vec<f64>,
}

/// The serialised form of a [`QTable`] (one row of values per state), checked by
/// [`QTable::from_rows`] when read.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct QTableSpec {
    discretizer: Discretizer,
    values: Vec<Vec<f64>>,
}

/// Saved rows that do not make a Q-table for their discretizer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QTableError {
    #[error("the table has {rows} rows but buckets {buckets:?} make {states} states")]
    Rows {
        rows: usize,
        buckets: Vec<usize>,
        states: usize,
    },
    #[error("the table's rows have {0} values; a row holds one value per action, 2 to 256")]
    Actions(usize),
    #[error("row {row} has {values} values but row 0 has {actions}")]
    Ragged {
        row: usize,
        values: usize,
        actions: usize,
    },
    #[error("row {0} holds a value that is not a finite number")]
    NotFinite(usize),
}

impl TryFrom<QTableSpec> for QTable {
    type Error = QTableError;
    fn try_from(spec: QTableSpec) -> Result<QTable, QTableError> {
        QTable::from_rows(spec.discretizer, spec.values)
    }
}

impl From<QTable> for QTableSpec {
    fn from(t: QTable) -> QTableSpec {
        QTableSpec {
            values: t.rows().map(<[f64]>::to_vec).collect(),
            discretizer: t.discretizer,
        }
    }
}

impl QTable {
    /// A table of zeros over the discretizer's states, `actions` columns.
    pub fn zeros(discretizer: Discretizer, actions: usize) -> QTable {
        let values = vec![0.0; discretizer.states() * actions];
        QTable {
            discretizer,
            actions,
            values,
        }
    }

    /// A table from saved rows, checked against the discretizer's size.
    pub fn from_rows(discretizer: Discretizer, rows: Vec<Vec<f64>>) -> Result<QTable, QTableError> {
        if rows.len() != discretizer.states() {
            return Err(QTableError::Rows {
                rows: rows.len(),
                buckets: discretizer.buckets(),
                states: discretizer.states(),
            });
        }
        let actions = rows.first().map_or(0, Vec::len);
        if !(2..=256).contains(&actions) {
            return Err(QTableError::Actions(actions));
        }
        if let Some(row) = rows.iter().position(|r| r.len() != actions) {
            return Err(QTableError::Ragged {
                row,
                values: rows[row].len(),
                actions,
            });
        }
        if let Some(row) = rows.iter().position(|r| !r.iter().all(|v| v.is_finite())) {
            return Err(QTableError::NotFinite(row));
        }
        Ok(QTable {
            discretizer,
            actions,
            values: rows.into_iter().flatten().collect(),
        })
    }

    /// The discretizer that indexes the table.
    pub fn discretizer(&self) -> &Discretizer {
        &self.discretizer
    }

    /// Columns: one per action.
    pub fn actions(&self) -> usize {
        self.actions
    }

    /// The rows, one per bucketed state.
    pub fn rows(&self) -> impl Iterator<Item = &[f64]> {
        self.values.chunks_exact(self.actions)
    }

    /// One state's row.
    #[inline]
    pub fn row(&self, state: usize) -> &[f64] {
        &self.values[state * self.actions..(state + 1) * self.actions]
    }

    /// The greedy action in a bucketed state; ties go to the lowest index, as `np.argmax` does.
    #[inline]
    pub fn greedy(&self, state: usize) -> usize {
        let row = self.row(state);
        let mut best = 0;
        for (a, &v) in row.iter().enumerate().skip(1) {
            if v > row[best] {
                best = a;
            }
        }
        best
    }

    /// The largest value in a state's row.
    #[inline]
    fn max_value(&self, state: usize) -> f64 {
        self.row(state)
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// The greedy action for an observation.
    #[inline]
    pub fn act(&self, observation: &[f32]) -> usize {
        self.greedy(self.discretizer.index(observation))
    }

    /// The largest value in the table (the report's "best Q").
    pub fn best_q(&self) -> f64 {
        self.values
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
    }
}

impl Policy for QTable {
    fn act_batch(&mut self, observations: &[f32], actions: &mut [usize]) {
        let width = self.discretizer.dims();
        for (row, action) in observations.chunks_exact(width).zip(actions.iter_mut()) {
            *action = self.act(row);
        }
    }
}

/// What one episode of training did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EpisodeStats {
    /// 0-based episode index.
    pub episode: u64,
    /// Steps the episode lasted.
    pub length: u32,
    /// The episode's return.
    pub episode_return: f64,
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
    /// Return of every episode, in order.
    pub episode_returns: Vec<f64>,
    /// Stopped by the stop flag before its budget or its streak ended it (the table is as it
    /// stood then). Written only when true.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub interrupted: bool,
}

/// Where the TensorBoard and CSV logs of the table saved at `table` go: the table's path
/// without its extension (`q-table.json` -> `q-table/`), or with `.logs` added if it has none.
pub fn logs_folder(table: &std::path::Path) -> std::path::PathBuf {
    if table.extension().is_some() {
        table.with_extension("")
    } else {
        let mut name = table.as_os_str().to_os_string();
        name.push(".logs");
        name.into()
    }
}

/// Writes the TensorBoard and CSV logs `logs` asks for of a finished run of `config` into
/// `dir`, replacing an earlier run's: every episode, with the schedules' rates it used.
pub fn write_logs(
    dir: &std::path::Path,
    logs: Logs,
    config: &QConfig,
    result: &QRunResult,
) -> Result<(), WriteError> {
    let fps = result.steps as f64 / result.wall_seconds.max(1e-9);
    let episodes = result.episodes().map(|(i, _, length, episode_return)| {
        (
            u64::from(length),
            episode_return,
            config.learning_rate.value(i),
            config.exploration.value(i),
        )
    });
    logs::write_finished(dir, logs, episodes, fps)
}

impl QRunResult {
    /// Every episode, in order: `(index, environment steps at its end, length, return)`.
    pub fn episodes(&self) -> impl Iterator<Item = (u64, u64, u32, f64)> + '_ {
        let mut steps = 0u64;
        (self.episode_lengths.iter().zip(&self.episode_returns))
            .enumerate()
            .map(move |(i, (&length, &episode_return))| {
                steps += u64::from(length);
                (i as u64, steps, length, episode_return)
            })
    }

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

/// Trains a Q-table with the report's algorithm; `on_episode` sees every finished episode.
pub fn train(
    config: &QConfig,
    seed: u64,
    stop: Option<&AtomicBool>,
    mut on_episode: impl FnMut(&EpisodeStats),
) -> Result<(QTable, QRunResult), QConfigError> {
    config.validate()?;
    let table = QTable::zeros(config.discretizer()?, config.env.actions());
    Ok(
        with_task!(&config.env, p: D => train_on(Episode::new(*p, seed), table, config, seed, stop, &mut on_episode)),
    )
}

/// [`train`] on one task's environment, compiled for that task so that each step is inlined.
fn train_on<D: Dynamics>(
    mut env: Episode<D>,
    mut table: QTable,
    config: &QConfig,
    seed: u64,
    stop: Option<&AtomicBool>,
    on_episode: &mut impl FnMut(&EpisodeStats),
) -> (QTable, QRunResult) {
    let start = Instant::now();
    let actions = table.actions;
    // Exploration has its own stream, derived from the seed, so that it is independent of resets.
    let mut rng = rng::seeded(seed.wrapping_add(0x9e37_79b9_7f4a_7c15));
    let mut streak = 0u32;
    let mut solved_after = None;
    let mut lengths = Vec::new();
    let mut returns = Vec::new();
    let mut steps = 0u64;
    let mut interrupted = false;
    for episode in 0..config.max_episodes {
        if stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
            interrupted = true;
            break;
        }
        let learning_rate = config.learning_rate.value(episode);
        let exploration = config.exploration.value(episode);
        if episode > 0 {
            env.reset();
        }
        let mut state = table.discretizer.index(&env.observation());
        let mut length = 0u32;
        let mut episode_return = 0.0;
        loop {
            let action = if rng.random::<f64>() < exploration {
                rng::below(&mut rng, actions)
            } else {
                table.greedy(state)
            };
            let result = env
                .step(action, 0.0)
                .expect("the episode is running until it is done");
            let next = table.discretizer.index(&env.observation());
            let bootstrap = if config.terminal_masking && result.terminated {
                0.0
            } else {
                config.gamma * table.max_value(next)
            };
            let q = &mut table.values[state * actions + action];
            *q += learning_rate * (result.reward + bootstrap - *q);
            state = next;
            length += 1;
            episode_return += result.reward;
            if result.done() {
                break;
            }
        }
        steps += u64::from(length);
        lengths.push(length);
        returns.push(episode_return);
        streak = if episode_return >= config.solved_return {
            streak + 1
        } else {
            0
        };
        on_episode(&EpisodeStats {
            episode,
            length,
            episode_return,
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
        episode_returns: returns,
        interrupted,
    };
    (table, result)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tasks::Env;

    #[test]
    fn the_same_seed_trains_the_same_table() {
        let config = QConfig::default();
        let (a, ra) = train(&config, 5, None, |_| {}).unwrap();
        let (b, rb) = train(&config, 5, None, |_| {}).unwrap();
        assert_eq!(a, b);
        assert_eq!(ra.episode_lengths, rb.episode_lengths);
    }

    #[test]
    fn the_report_config_learns_to_balance() {
        let (table, result) = train(&QConfig::default(), 0, None, |_| {}).unwrap();
        assert!(result.solved, "{:?}", result.solved_after_episodes);
        assert!(
            result.best_q > 50.0 && result.best_q < 101.0,
            "best Q {}",
            result.best_q
        );
        let mut env = Env::new(&Task::default(), 1234);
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
        let (a, _) = train(&QConfig::default(), 1, None, |_| {}).unwrap();
        let (b, _) = train(&masked, 1, None, |_| {}).unwrap();
        assert_ne!(a, b);
    }

    #[test]
    fn validation_names_the_field() {
        let c = QConfig {
            gamma: 1.5,
            ..QConfig::default()
        };
        assert!(c.validate().unwrap_err().to_string().contains("gamma"));
        let c = QConfig {
            buckets: vec![1, 0, 6, 3],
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
        let c = QConfig {
            env: Task::named("acrobot").unwrap(),
            ..QConfig::default()
        };
        let err = c.validate().unwrap_err().to_string();
        assert!(err.contains("observes 6"), "{err}");
    }

    #[test]
    fn it_learns_on_a_task_with_three_actions() {
        let config = QConfig {
            env: Task::named("mountain-car").unwrap(),
            buckets: vec![12, 12],
            lower_bounds: vec![-1.2, -0.07],
            upper_bounds: vec![0.6, 0.07],
            solved_return: -200.0,
            max_episodes: 30,
            ..QConfig::default()
        };
        let (table, result) = train(&config, 0, None, |_| {}).unwrap();
        assert_eq!(table.actions(), 3);
        assert_eq!(result.episode_returns.len(), 30);
        assert!(
            result
                .episode_returns
                .iter()
                .all(|&r| (-200.0..0.0).contains(&r))
        );
        assert!(table.best_q() <= 0.0, "every reward is -1");
    }
}
