//! Training logs in the forms Stable-Baselines3 users read: TensorBoard event files and an
//! SB3-style `progress.csv`, beside the `metrics.jsonl` every run folder has.
//!
//! The scalars carry SB3's names and meanings, at the environment step as SB3's logger's x-axis:
//! `rollout/ep_rew_mean` and `rollout/ep_len_mean` (the mean return and length of the last 100
//! training episodes, SB3's `stats_window_size`), `rollout/exploration_rate`, `train/loss`
//! (the DQN's mean loss over the episode, once learning has started), `train/learning_rate`,
//! `time/fps` and `time/episodes`, recorded as each training episode ends (SB3's DQN records
//! every fourth), and `eval/mean_reward` at each greedy evaluation. `progress.csv` has one row
//! per record with a column per name (and `time/total_timesteps`), empty where a row has no
//! value, as SB3's CSV writer leaves it.

use std::collections::VecDeque;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use crate::store::tensorboard::{self, EventWriter};
use crate::store::{WriteError, write_atomic};

/// The CSV file's name inside a run folder.
pub const CSV_FILE: &str = "progress.csv";

/// Episodes in the rollout means (SB3's `stats_window_size`).
pub const WINDOW: usize = 100;

/// The CSV's columns of a value-based run (the DQN's, tabular Q-learning's), in order.
const COLUMNS: &[&str] = &[
    "time/total_timesteps",
    "time/episodes",
    "time/fps",
    "rollout/ep_rew_mean",
    "rollout/ep_len_mean",
    "rollout/exploration_rate",
    "train/loss",
    "train/learning_rate",
    "eval/mean_reward",
];

/// The CSV's columns of a policy-gradient run, in order: SB3's PPO and A2C scalars.
pub const PG_COLUMNS: &[&str] = &[
    "time/total_timesteps",
    "time/episodes",
    "time/fps",
    "rollout/ep_rew_mean",
    "rollout/ep_len_mean",
    "train/policy_gradient_loss",
    "train/value_loss",
    "train/entropy_loss",
    "train/approx_kl",
    "train/clip_fraction",
    "train/clip_range",
    "train/explained_variance",
    "train/learning_rate",
    "train/n_updates",
    "eval/mean_reward",
];

/// The CSV's columns of a SAC or TD3 run, in order: SB3's SAC scalars (TD3 logs those but the
/// temperature's).
pub const SAC_COLUMNS: &[&str] = &[
    "time/total_timesteps",
    "time/episodes",
    "time/fps",
    "rollout/ep_rew_mean",
    "rollout/ep_len_mean",
    "train/actor_loss",
    "train/critic_loss",
    "train/ent_coef",
    "train/ent_coef_loss",
    "train/learning_rate",
    "train/n_updates",
    "eval/mean_reward",
];

/// Which logs a run writes besides `metrics.jsonl` (`--log tensorboard,csv`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Logs {
    pub tensorboard: bool,
    pub csv: bool,
}

/// A `--log` value this build does not know.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "unknown log format '{0}'; choose from: jsonl (always written), tensorboard, csv (comma-separated, e.g. --log tensorboard,csv)"
)]
pub struct UnknownLog(pub String);

impl std::str::FromStr for Logs {
    type Err = UnknownLog;
    fn from_str(s: &str) -> Result<Logs, UnknownLog> {
        let mut logs = Logs::default();
        for name in s.split(',').map(str::trim) {
            match name {
                "jsonl" => {}
                "tensorboard" => logs.tensorboard = true,
                "csv" => logs.csv = true,
                other => return Err(UnknownLog(other.into())),
            }
        }
        Ok(logs)
    }
}

impl Logs {
    /// No log but `metrics.jsonl`.
    pub const NONE: Logs = Logs {
        tensorboard: false,
        csv: false,
    };

    /// These, and those a run in `dir` already writes (a resumed run goes on with its logs).
    pub fn with_those_in(self, dir: &Path) -> Logs {
        Logs {
            tensorboard: self.tensorboard || !tensorboard::files_in(dir).is_empty(),
            csv: self.csv || dir.join(CSV_FILE).is_file(),
        }
    }

    /// The files a run folder holds of these logs, for messages.
    pub fn files(self) -> Vec<&'static str> {
        let mut files = vec!["metrics.jsonl"];
        if self.tensorboard {
            files.push("events.out.tfevents.*");
        }
        if self.csv {
            files.push(CSV_FILE);
        }
        files
    }
}

/// Removes what an earlier run wrote of these logs in `dir` (a new run starts them afresh).
pub fn remove_from(dir: &Path) -> Result<(), WriteError> {
    let mut files = tensorboard::files_in(dir);
    files.push(dir.join(CSV_FILE));
    for path in files {
        match std::fs::remove_file(&path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(WriteError { path, source: e });
            }
            _ => {}
        }
    }
    Ok(())
}

/// One training episode as the logs record it.
#[derive(Debug, Clone, Copy)]
pub struct Episode {
    /// Environment steps when it ended.
    pub env_steps: u64,
    /// Episodes finished, this one included.
    pub episodes: u64,
    pub length: u64,
    pub episode_return: f64,
    pub exploration_rate: f64,
    /// None before learning starts, and for the tabular learner.
    pub loss: Option<f64>,
    pub learning_rate: f64,
    pub fps: f64,
}

/// `progress.csv`, open for appending.
struct Csv {
    path: PathBuf,
    file: std::io::BufWriter<std::fs::File>,
    columns: &'static [&'static str],
}

impl Csv {
    /// Opens `dir/progress.csv`: a new file with its header, or the one there with the rows
    /// after `keep_to` (the step a resumed run goes on from) and any cut-off last line removed.
    fn open(
        dir: &Path,
        keep_to: Option<u64>,
        columns: &'static [&'static str],
    ) -> Result<Csv, WriteError> {
        let path = dir.join(CSV_FILE);
        let header = columns.join(",");
        let kept = match std::fs::read_to_string(&path) {
            Ok(text) if text.lines().next() == Some(header.as_str()) => {
                let complete = &text[..text.rfind('\n').map_or(0, |i| i + 1)];
                let mut kept = String::new();
                for line in complete.lines() {
                    let step = line.split(',').next().and_then(|s| s.parse::<u64>().ok());
                    if step.is_none_or(|s| keep_to.is_none_or(|k| s <= k)) {
                        kept.push_str(line);
                        kept.push('\n');
                    }
                }
                kept
            }
            _ => format!("{header}\n"),
        };
        write_atomic(&path, kept.as_bytes())?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .map_err(WriteError::at(&path))?;
        Ok(Csv {
            path,
            file: std::io::BufWriter::new(file),
            columns,
        })
    }

    fn row(&mut self, step: u64, values: &[(&str, f64)]) -> Result<(), WriteError> {
        let mut line = step.to_string();
        for column in &self.columns[1..] {
            line.push(',');
            if let Some((_, v)) = values.iter().find(|(name, _)| name == column) {
                line.push_str(&format!("{v}"));
            }
        }
        writeln!(self.file, "{line}")
            .and_then(|_| self.file.flush())
            .map_err(WriteError::at(&self.path))
    }
}

/// A run's TensorBoard and CSV logs, as it trains.
pub struct RunLogs {
    tensorboard: Option<EventWriter>,
    csv: Option<Csv>,
    returns: VecDeque<f64>,
    lengths: VecDeque<u64>,
}

impl RunLogs {
    /// Opens the logs `logs` asks for in `dir`. A resumed run gives the step it goes on from and
    /// its episodes so far as `(environment steps at the end, return)`, which fill the rollout
    /// means as an uninterrupted run would have them.
    pub fn open(
        dir: &Path,
        logs: Logs,
        resumed: Option<(u64, &[(u64, f64)])>,
    ) -> Result<RunLogs, WriteError> {
        RunLogs::open_with(dir, logs, resumed, COLUMNS)
    }

    /// [`RunLogs::open`] with the CSV's `columns` (the first the step's): [`PG_COLUMNS`] for a
    /// policy-gradient run, which records with [`RunLogs::record`].
    pub fn open_with(
        dir: &Path,
        logs: Logs,
        resumed: Option<(u64, &[(u64, f64)])>,
        columns: &'static [&'static str],
    ) -> Result<RunLogs, WriteError> {
        let at = resumed.map(|(step, _)| step);
        let mut run = RunLogs {
            tensorboard: if logs.tensorboard {
                Some(EventWriter::open(dir, at.map(|step| step + 1))?)
            } else {
                None
            },
            csv: if logs.csv {
                Some(Csv::open(dir, at, columns)?)
            } else {
                None
            },
            returns: VecDeque::with_capacity(WINDOW),
            lengths: VecDeque::with_capacity(WINDOW),
        };
        if let Some((_, episodes)) = resumed {
            let mut before = 0;
            for &(steps, episode_return) in episodes {
                run.remember(steps.saturating_sub(before), episode_return);
                before = steps;
            }
        }
        Ok(run)
    }

    /// Whether any log is open.
    pub fn any(&self) -> bool {
        self.tensorboard.is_some() || self.csv.is_some()
    }

    fn remember(&mut self, length: u64, episode_return: f64) {
        if self.returns.len() == WINDOW {
            self.returns.pop_front();
            self.lengths.pop_front();
        }
        self.returns.push_back(episode_return);
        self.lengths.push_back(length);
    }

    /// Records a training episode.
    pub fn episode(&mut self, e: &Episode) -> Result<(), WriteError> {
        if !self.any() {
            return Ok(());
        }
        self.remember(e.length, e.episode_return);
        let n = self.returns.len() as f64;
        let mut values = vec![
            ("time/episodes", e.episodes as f64),
            ("time/fps", e.fps.floor()),
            ("rollout/ep_rew_mean", self.returns.iter().sum::<f64>() / n),
            (
                "rollout/ep_len_mean",
                self.lengths.iter().sum::<u64>() as f64 / n,
            ),
            ("rollout/exploration_rate", e.exploration_rate),
            ("train/learning_rate", e.learning_rate),
        ];
        if let Some(loss) = e.loss.filter(|l| l.is_finite()) {
            values.push(("train/loss", loss));
        }
        self.record(e.env_steps, &values)
    }

    /// Records a greedy evaluation's mean return at `env_steps`.
    pub fn evaluation(&mut self, env_steps: u64, mean_reward: f64) -> Result<(), WriteError> {
        self.record(env_steps, &[("eval/mean_reward", mean_reward)])
    }

    /// Records scalars by their names at `step`, in every log that is open.
    pub fn record(&mut self, step: u64, values: &[(&str, f64)]) -> Result<(), WriteError> {
        if let Some(tb) = &mut self.tensorboard {
            tb.scalars(step, values)?;
        }
        if let Some(csv) = &mut self.csv {
            csv.row(step, values)?;
        }
        Ok(())
    }
}

/// Writes the logs of a finished tabular run into `dir` at once: its episodes, in order, as
/// `(length, return, learning rate, exploration rate)`, at `fps` environment steps a second.
pub fn write_finished(
    dir: &Path,
    logs: Logs,
    episodes: impl Iterator<Item = (u64, f64, f64, f64)>,
    fps: f64,
) -> Result<(), WriteError> {
    if logs == Logs::NONE {
        return Ok(());
    }
    crate::store::create_dir_all(dir)?;
    remove_from(dir)?;
    let mut run = RunLogs::open(dir, logs, None)?;
    let mut steps = 0;
    for (i, (length, episode_return, learning_rate, exploration_rate)) in episodes.enumerate() {
        steps += length;
        run.episode(&Episode {
            env_steps: steps,
            episodes: i as u64 + 1,
            length,
            episode_return,
            exploration_rate,
            loss: None,
            learning_rate,
            fps,
        })?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_names_parse_and_unknown_ones_are_named() {
        let both: Logs = "tensorboard,csv".parse().unwrap();
        assert!(both.tensorboard && both.csv);
        assert_eq!("jsonl".parse::<Logs>().unwrap(), Logs::NONE);
        let err = "tensorbord".parse::<Logs>().unwrap_err().to_string();
        assert!(
            err.contains("'tensorbord'") && err.contains("tensorboard, csv"),
            "{err}"
        );
    }

    fn episode(env_steps: u64, length: u64, episode_return: f64) -> Episode {
        Episode {
            env_steps,
            episodes: 1,
            length,
            episode_return,
            exploration_rate: 0.5,
            loss: None,
            learning_rate: 1e-3,
            fps: 100.0,
        }
    }

    #[test]
    fn the_csv_keeps_what_a_resumed_run_does_not_redo() {
        let dir = tempfile::tempdir().unwrap();
        let logs = Logs {
            tensorboard: false,
            csv: true,
        };
        let mut run = RunLogs::open(dir.path(), logs, None).unwrap();
        for (steps, ret) in [(10, 10.0), (30, 20.0), (60, 30.0)] {
            run.episode(&episode(steps, 10, ret)).unwrap();
        }
        run.evaluation(60, 42.0).unwrap();
        drop(run);
        let path = dir.path().join(CSV_FILE);
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.lines().count(), 5);
        assert!(text.lines().last().unwrap().ends_with(",42"), "{text}");
        // Cut mid-line, then resumed from step 30 with its two episodes.
        std::fs::write(&path, format!("{text}70,2,10")).unwrap();
        let mut run =
            RunLogs::open(dir.path(), logs, Some((30, &[(10, 10.0), (30, 20.0)]))).unwrap();
        run.episode(&episode(40, 10, 60.0)).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let rows: Vec<&str> = text.lines().collect();
        assert_eq!(rows.len(), 4, "{text}");
        // The window holds the resumed episodes: (10 + 20 + 60) / 3, lengths (10 + 20 + 10) / 3.
        let cells: Vec<&str> = rows[3].split(',').collect();
        assert_eq!(cells[0], "40");
        assert_eq!(cells[3], "30");
        assert_eq!(cells[4].parse::<f64>().unwrap(), 40.0 / 3.0);
        assert_eq!(cells[6], "", "no loss before learning starts");
    }
}
