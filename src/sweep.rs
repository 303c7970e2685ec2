//! Grids of configurations run over many seeds in parallel, summarised with medians and
//! interquartile ranges instead of one lucky run.
//!
//! A sweep file names a base configuration and a list of variants, each a set of overrides merged
//! into the base (`learning_rate.min = 0.5` changes one field), and optionally the report's
//! single-run figure to print beside the measured row.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use serde::{Deserialize, Serialize};

use crate::config::{self, ConfigError};
use crate::dqn::config::DqnConfig;
use crate::dqn::train::{self as dqn_train, TrainOptions};
use crate::tabular::{self, QConfig};

/// A half-open range of seeds, written `START..END` (or `N` for `0..N`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SeedRange {
    pub start: u64,
    pub end: u64,
}

impl SeedRange {
    /// The seeds in order.
    pub fn seeds(&self) -> impl Iterator<Item = u64> {
        self.start..self.end
    }

    /// How many seeds.
    pub fn len(&self) -> usize {
        (self.end - self.start) as usize
    }

    /// Whether the range holds no seed.
    pub fn is_empty(&self) -> bool {
        self.end <= self.start
    }
}

impl std::str::FromStr for SeedRange {
    type Err = String;
    fn from_str(s: &str) -> Result<SeedRange, String> {
        let bad =
            || format!("'{s}' is not a seed range; write START..END (e.g. 0..30) or a count N");
        let (start, end) = match s.split_once("..") {
            Some((a, b)) => (
                a.trim().parse().map_err(|_| bad())?,
                b.trim().parse().map_err(|_| bad())?,
            ),
            None => (0, s.trim().parse().map_err(|_| bad())?),
        };
        if end <= start {
            return Err(format!(
                "seed range '{s}' is empty; END must be greater than START"
            ));
        }
        Ok(SeedRange { start, end })
    }
}

/// Which learner a sweep trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Learner {
    QLearning,
    Dqn,
}

/// A sweep file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// What the sweep compares.
    pub title: String,
    /// The learner trained in every run.
    pub learner: Learner,
    /// Seeds, unless given on the command line.
    #[serde(default = "default_seeds")]
    pub seeds: String,
    /// The base configuration file, relative to the sweep file.
    pub base: Option<PathBuf>,
    /// The configurations compared.
    #[serde(rename = "variant")]
    pub variants: Vec<VariantSpec>,
}

fn default_seeds() -> String {
    "0..30".to_string()
}

/// One row of a sweep.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariantSpec {
    /// The row's name.
    pub label: String,
    /// The report's single-run episodes to solve, where the report gives it.
    pub report_episodes: Option<u64>,
    /// Overrides merged into the base configuration.
    #[serde(default)]
    pub set: toml::Table,
}

/// A sweep ready to run: every variant's full configuration.
#[derive(Debug, Clone)]
pub struct Sweep {
    pub title: String,
    pub learner: Learner,
    pub seeds: SeedRange,
    pub variants: Vec<Variant>,
}

/// One configuration of a sweep.
#[derive(Debug, Clone)]
pub struct Variant {
    pub label: String,
    pub report_episodes: Option<u64>,
    pub config: VariantConfig,
}

/// A variant's full configuration, for the sweep's learner.
#[derive(Debug, Clone)]
pub enum VariantConfig {
    QLearning(QConfig),
    Dqn(DqnConfig),
}

fn build(learner: Learner, table: toml::Table, path: &Path) -> Result<VariantConfig, String> {
    let parsed = match learner {
        Learner::QLearning => config::from_table::<QConfig>(table, path).map(|c| {
            let checked = c.validate().map_err(|e| e.to_string());
            checked.map(|()| VariantConfig::QLearning(c))
        }),
        Learner::Dqn => config::from_table::<DqnConfig>(table, path)
            .map(|c| c.validate().map(|()| VariantConfig::Dqn(c))),
    };
    match parsed {
        Ok(checked) => checked,
        Err(ConfigError::Parse { message, .. }) => Err(message),
        Err(other) => Err(other.to_string()),
    }
}

/// Parses a base file on its own, so that its errors name its own file.
fn check_base(learner: Learner, path: &Path) -> Result<(), ConfigError> {
    match learner {
        Learner::QLearning => config::load_toml::<QConfig>(path).map(drop),
        Learner::Dqn => config::load_toml::<DqnConfig>(path).map(drop),
    }
}

impl Sweep {
    /// Reads a sweep file and builds and validates every variant's configuration.
    pub fn load(path: &Path) -> Result<Sweep, ConfigError> {
        let file: SweepFile = config::load_toml(path)?;
        let invalid = |message: String| ConfigError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        if file.variants.is_empty() {
            return Err(invalid(
                "it lists no [[variant]]; add at least one".to_string(),
            ));
        }
        let seeds = file
            .seeds
            .parse()
            .map_err(|e| invalid(format!("seeds: {e}")))?;
        // Keys missing from the base and the overrides take their defaults when the merged
        // table is parsed, exactly as when the base file is loaded on its own.
        let mut base = toml::Table::new();
        if let Some(rel) = &file.base {
            let base_path = path.parent().unwrap_or(Path::new(".")).join(rel);
            check_base(file.learner, &base_path)?;
            config::merge(&mut base, &config::load_table(&base_path)?);
        }
        let mut variants = Vec::new();
        for spec in file.variants {
            let mut table = base.clone();
            config::merge(&mut table, &spec.set);
            let config = build(file.learner, table, path)
                .map_err(|e| invalid(format!("variant '{}': {e}", spec.label)))?;
            variants.push(Variant {
                label: spec.label,
                report_episodes: spec.report_episodes,
                config,
            });
        }
        Ok(Sweep {
            title: file.title,
            learner: file.learner,
            seeds,
            variants,
        })
    }
}

/// One training run of a sweep.
#[derive(Debug, Clone, Serialize)]
pub struct RunOutcome {
    pub variant: usize,
    pub seed: u64,
    pub solved: bool,
    pub episodes_to_solve: Option<u64>,
    pub env_steps_to_solve: Option<u64>,
    /// The best Q-value (tabular) or the best evaluation mean (DQN).
    pub best_score: f64,
    /// Wall seconds to the solving point when solved, of the whole run otherwise.
    pub wall_seconds: f64,
    /// Why the run failed, if it did.
    pub error: Option<String>,
}

/// Trains one run of a sweep.
fn train_one(variant: usize, config: &VariantConfig, seed: u64) -> RunOutcome {
    match config {
        VariantConfig::QLearning(config) => {
            let (_, r) =
                tabular::train(config, seed, |_| {}).expect("sweep configs are validated on load");
            RunOutcome {
                variant,
                seed,
                solved: r.solved,
                episodes_to_solve: r.solved_after_episodes,
                env_steps_to_solve: r.steps_to_solve(),
                best_score: r.best_q,
                wall_seconds: r.wall_seconds,
                error: None,
            }
        }
        VariantConfig::Dqn(config) => {
            match dqn_train::train(config, seed, &TrainOptions::default(), &mut |_| {}) {
                Ok(r) => RunOutcome {
                    variant,
                    seed,
                    solved: r.solved,
                    episodes_to_solve: r.solved_at.as_ref().map(|e| e.episodes),
                    env_steps_to_solve: r.solved_at.as_ref().map(|e| e.env_steps),
                    best_score: r.best.as_ref().map_or(f64::NAN, |e| e.mean),
                    wall_seconds: r
                        .solved_at
                        .as_ref()
                        .map_or(r.wall_seconds, |e| e.wall_seconds),
                    error: None,
                },
                Err(e) => RunOutcome {
                    variant,
                    seed,
                    solved: false,
                    episodes_to_solve: None,
                    env_steps_to_solve: None,
                    best_score: f64::NAN,
                    wall_seconds: f64::NAN,
                    error: Some(e.to_string()),
                },
            }
        }
    }
}

/// `f` applied to every job on `threads` threads, each taking the next job as it finishes one;
/// the results come back in the jobs' order.
pub fn parallel_map<T: Sync, R: Send>(
    jobs: &[T],
    threads: usize,
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let results = Mutex::new(Vec::with_capacity(jobs.len()));
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(job) = jobs.get(i) else { break };
                    let r = f(job);
                    results
                        .lock()
                        .expect("no thread panics holding the lock")
                        .push((i, r));
                }
            });
        }
    });
    let mut results = results
        .into_inner()
        .expect("no thread panics holding the lock");
    results.sort_by_key(|(i, _)| *i);
    results.into_iter().map(|(_, r)| r).collect()
}

/// Median and quartiles with linear interpolation (NumPy's default percentile).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quartiles {
    pub q1: f64,
    pub median: f64,
    pub q3: f64,
}

impl Quartiles {
    /// `median [q1-q3]` with `digits` decimals; `-` for none.
    pub fn iqr(q: Option<Quartiles>, digits: usize) -> String {
        q.map_or("-".to_string(), |q| {
            format!(
                "{:.*} [{:.*}-{:.*}]",
                digits, q.median, digits, q.q1, digits, q.q3
            )
        })
    }

    /// The quartiles of some values, or `None` when there are none.
    pub fn of(values: &[f64]) -> Option<Quartiles> {
        if values.is_empty() {
            return None;
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let at = |q: f64| {
            let pos = q * (v.len() - 1) as f64;
            let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
            v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
        };
        Some(Quartiles {
            q1: at(0.25),
            median: at(0.5),
            q3: at(0.75),
        })
    }
}

/// One row of a sweep's table.
#[derive(Debug, Clone, Serialize)]
pub struct VariantSummary {
    pub label: String,
    pub runs: usize,
    pub solved: usize,
    pub share_solved: f64,
    /// Over the solved runs.
    pub episodes_to_solve: Option<Quartiles>,
    pub env_steps_to_solve: Option<Quartiles>,
    /// Over all runs: best Q-value (tabular) or best evaluation mean (DQN).
    pub best_score: Option<Quartiles>,
    /// Wall seconds to solve, over the solved runs.
    pub wall_seconds: Option<Quartiles>,
    pub report_episodes: Option<u64>,
}

/// A finished sweep.
#[derive(Debug, Clone, Serialize)]
pub struct SweepReport {
    pub title: String,
    pub learner: Learner,
    pub seeds: SeedRange,
    pub threads: usize,
    pub wall_seconds: f64,
    pub variants: Vec<VariantSummary>,
    pub runs: Vec<RunOutcome>,
}

/// Runs every variant at every seed on `threads` threads; `on_run` sees each finished run.
pub fn run(sweep: &Sweep, threads: usize, on_run: impl Fn(&RunOutcome) + Sync) -> SweepReport {
    let start = std::time::Instant::now();
    let jobs: Vec<(usize, u64)> = (0..sweep.variants.len())
        .flat_map(|v| sweep.seeds.seeds().map(move |s| (v, s)))
        .collect();
    let runs = parallel_map(&jobs, threads, |&(variant, seed)| {
        let outcome = train_one(variant, &sweep.variants[variant].config, seed);
        on_run(&outcome);
        outcome
    });
    let variants = sweep
        .variants
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let mine: Vec<&RunOutcome> = runs.iter().filter(|r| r.variant == i).collect();
            let solved: Vec<&&RunOutcome> = mine.iter().filter(|r| r.solved).collect();
            let of_solved = |f: &dyn Fn(&RunOutcome) -> Option<f64>| {
                Quartiles::of(&solved.iter().filter_map(|r| f(r)).collect::<Vec<_>>())
            };
            let scores: Vec<f64> = mine
                .iter()
                .map(|r| r.best_score)
                .filter(|s| !s.is_nan())
                .collect();
            VariantSummary {
                label: v.label.clone(),
                runs: mine.len(),
                solved: solved.len(),
                share_solved: solved.len() as f64 / mine.len().max(1) as f64,
                episodes_to_solve: of_solved(&|r| r.episodes_to_solve.map(|e| e as f64)),
                env_steps_to_solve: of_solved(&|r| r.env_steps_to_solve.map(|e| e as f64)),
                best_score: Quartiles::of(&scores),
                wall_seconds: of_solved(&|r| Some(r.wall_seconds)),
                report_episodes: v.report_episodes,
            }
        })
        .collect();
    SweepReport {
        title: sweep.title.clone(),
        learner: sweep.learner,
        seeds: sweep.seeds,
        threads,
        wall_seconds: start.elapsed().as_secs_f64(),
        variants,
        runs,
    }
}

impl SweepReport {
    /// The report as a markdown table.
    pub fn markdown(&self) -> String {
        let mut out = format!(
            "### {}\n\n{} seeds ({}..{}), {} threads, {:.2} s in all\n\n",
            self.title,
            self.seeds.len(),
            self.seeds.start,
            self.seeds.end,
            self.threads,
            self.wall_seconds
        );
        let (score, wall_unit, wall_scale) = match self.learner {
            Learner::QLearning => ("median best Q", "ms", 1e3),
            Learner::Dqn => ("median best eval mean", "s", 1.0),
        };
        out.push_str(&format!("| configuration | solved | median episodes to solve [IQR] | median env steps to solve | {score} | median wall {wall_unit} to solve | report (one run) |\n"));
        out.push_str("|---|---:|---:|---:|---:|---:|---:|\n");
        for v in &self.variants {
            let episodes = Quartiles::iqr(v.episodes_to_solve, 0);
            let steps = v
                .env_steps_to_solve
                .map_or("-".to_string(), |q| format!("{:.0}", q.median));
            let best = v
                .best_score
                .map_or("-".to_string(), |q| format!("{:.2}", q.median));
            let wall = v
                .wall_seconds
                .map_or("-".to_string(), |q| format!("{:.2}", q.median * wall_scale));
            let report = v
                .report_episodes
                .map_or("not given".to_string(), |e| format!("{e} episodes"));
            out.push_str(&format!(
                "| {} | {}/{} | {} | {} | {} | {} | {} |\n",
                v.label, v.solved, v.runs, episodes, steps, best, wall, report
            ));
        }
        for r in self.runs.iter().filter(|r| r.error.is_some()) {
            out.push_str(&format!(
                "\n{} seed {}: {}",
                self.variants[r.variant].label,
                r.seed,
                r.error.as_deref().unwrap_or_default()
            ));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_ranges_parse_and_refuse() {
        assert_eq!(
            "0..30".parse::<SeedRange>().unwrap(),
            SeedRange { start: 0, end: 30 }
        );
        assert_eq!(
            "10".parse::<SeedRange>().unwrap(),
            SeedRange { start: 0, end: 10 }
        );
        assert!("5..5".parse::<SeedRange>().is_err());
        assert!(
            "a..b"
                .parse::<SeedRange>()
                .unwrap_err()
                .contains("START..END")
        );
    }

    #[test]
    fn quartiles_interpolate_like_numpy() {
        // np.percentile([1, 2, 3, 4], [25, 50, 75]) = [1.75, 2.5, 3.25]
        let q = Quartiles::of(&[4.0, 1.0, 3.0, 2.0]).unwrap();
        assert_eq!((q.q1, q.median, q.q3), (1.75, 2.5, 3.25));
        assert!(Quartiles::of(&[]).is_none());
    }
}
