//! Grids of configurations run over many seeds in parallel, summarised with medians and
//! interquartile ranges instead of one lucky run.
//!
//! A sweep file names a base configuration and a list of variants, each a set of overrides merged
//! into the base (`learning_rate.min = 0.5` changes one field), and optionally the report's
//! single-run figure to print beside the measured row.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::{self, ConfigError};
use crate::eval::{
    self, Policy,
    disturb::{Disturbance, PhysicsChange},
};
use crate::learners::Learner;
use crate::learners::dqn::checkpoint::EvalRecord;
use crate::learners::dqn::config::{DqnConfig, DqnConfigError};
use crate::learners::dqn::error::TrainError;
use crate::learners::dqn::train::{self as dqn_train, TrainReport};
use crate::learners::logs::Logs;
use crate::learners::policy_gradient::train::{self as pg_train, PgError, PgReport};
use crate::learners::policy_gradient::{PgConfig, PgConfigError};
use crate::learners::population::greedy::GreedyPolicy;
use crate::learners::population::network::QNetwork;
use crate::learners::tabular::{self, QConfig};
use crate::stats::aggregate::{Interval, improvement_interval, iqm_interval};
use crate::stats::{Quartiles, SeedRange, parallel_map};
use crate::tasks::Task;

/// A sweep file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// What the sweep compares.
    pub title: String,
    /// The learner trained in every run.
    pub learner: Learner,
    /// The task every run trains on (`cartpole`, `acrobot`, `mountain-car`,
    /// `cartpole-swingup`); absent: the base config's task.
    pub env: Option<String>,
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
    /// The task of every variant.
    pub task: Task,
    pub seeds: SeedRange,
    pub variants: Vec<Variant>,
    /// Changes to the task that every run's model is also scored on
    /// ([`RunOutcome::changed_score`]), for example a longer step limit; none by default.
    pub score_on: PhysicsChange,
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
    PolicyGradient(PgConfig),
}

impl VariantConfig {
    /// The task the variant trains on.
    pub fn task(&self) -> Task {
        match self {
            VariantConfig::QLearning(c) => c.env,
            VariantConfig::Dqn(c) => c.env,
            VariantConfig::PolicyGradient(c) => c.env,
        }
    }

    /// The full configuration as JSON (every key, defaults included).
    pub fn to_json(&self) -> serde_json::Value {
        let value = match self {
            VariantConfig::QLearning(c) => serde_json::to_value(c),
            VariantConfig::Dqn(c) => serde_json::to_value(c),
            VariantConfig::PolicyGradient(c) => serde_json::to_value(c),
        };
        value.expect("a config is plain data")
    }
}

/// Why a variant's merged table is not a config it can train.
#[derive(Debug, thiserror::Error)]
enum VariantError {
    #[error("{0}")]
    Parse(String),
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    QLearning(#[from] tabular::QConfigError),
    #[error(transparent)]
    Dqn(#[from] DqnConfigError),
    #[error(transparent)]
    PolicyGradient(#[from] PgConfigError),
    #[error(
        "the sweep's learner is {learner} but its config's [method] is {method}; set learner = \"{method}\" or give a config whose [method] has kind = \"{learner}\""
    )]
    Method {
        learner: &'static str,
        method: &'static str,
    },
}

fn build(learner: Learner, table: toml::Table, path: &Path) -> Result<VariantConfig, VariantError> {
    let parsed = |e: ConfigError| match e {
        ConfigError::Parse { message, .. } => VariantError::Parse(message),
        other => VariantError::Config(other),
    };
    Ok(match learner {
        Learner::QLearning => {
            let c = config::from_table::<QConfig>(table, path).map_err(parsed)?;
            c.validate()?;
            VariantConfig::QLearning(c)
        }
        Learner::Dqn => {
            let c = config::from_table::<DqnConfig>(table, path).map_err(parsed)?;
            c.validate()?;
            VariantConfig::Dqn(c)
        }
        Learner::Ppo | Learner::A2c | Learner::Reinforce | Learner::Sac | Learner::Td3 => {
            let c = config::from_table::<PgConfig>(table, path).map_err(parsed)?;
            if Learner::of_method(&c.method) != learner {
                return Err(VariantError::Method {
                    learner: learner.name(),
                    method: c.method.name(),
                });
            }
            c.validate()?;
            VariantConfig::PolicyGradient(c)
        }
    })
}

/// Parses a base file on its own, so that its errors name its own file.
fn check_base(learner: Learner, path: &Path) -> Result<(), ConfigError> {
    match learner {
        Learner::QLearning => config::load_toml::<QConfig>(path).map(drop),
        Learner::Dqn => config::load_toml::<DqnConfig>(path).map(drop),
        Learner::Ppo | Learner::A2c | Learner::Reinforce | Learner::Sac | Learner::Td3 => {
            config::load_toml::<PgConfig>(path).map(drop)
        }
    }
}

impl Sweep {
    /// Reads a sweep file and builds and validates every variant's configuration.
    pub fn load(path: &Path) -> Result<Sweep, ConfigError> {
        Sweep::parse(&config::read_text(path)?, path)
    }

    /// [`Sweep::load`] of the text of a sweep file at `path` (named in errors; its base config
    /// is found beside it, or among the built-in configs).
    pub fn parse(text: &str, path: &Path) -> Result<Sweep, ConfigError> {
        let file: SweepFile = config::from_toml_str(text, path)?;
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
        if let Some(name) = &file.env {
            Task::named(name).map_err(|e| invalid(format!("env: {e}")))?;
            let env = base
                .entry("env")
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            let Some(env) = env.as_table_mut() else {
                return Err(invalid("the base's `env` is not a table".into()));
            };
            match env.get("task").and_then(|t| t.as_str()) {
                Some(base_task) if base_task != name => {
                    return Err(invalid(format!(
                        "env is \"{name}\" but the base config trains on \"{base_task}\"; use a base config of that task"
                    )));
                }
                _ => {
                    env.insert("task".into(), toml::Value::String(name.clone()));
                }
            }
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
        let task = variants[0].config.task();
        if let Some(v) = variants
            .iter()
            .find(|v| v.config.task().name() != task.name())
        {
            return Err(invalid(format!(
                "variant '{}' trains on {} but the first trains on {}; a sweep compares configurations of one task",
                v.label,
                v.config.task().name(),
                task.name()
            )));
        }
        Ok(Sweep {
            title: file.title,
            learner: file.learner,
            task,
            seeds,
            variants,
            score_on: PhysicsChange::default(),
        })
    }
}

/// One training run of a sweep (also the body of a sharded sweep's record).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunOutcome {
    pub variant: usize,
    pub seed: u64,
    pub solved: bool,
    pub episodes_to_solve: Option<u64>,
    pub env_steps_to_solve: Option<u64>,
    /// The best Q-value (tabular) or the best evaluation mean (DQN); NaN (JSON null) for none.
    #[serde(with = "nan_as_null")]
    pub best_score: f64,
    /// Wall seconds to the solving point when solved, of the whole run otherwise; NaN (JSON
    /// null) when the run failed.
    #[serde(with = "nan_as_null")]
    pub wall_seconds: f64,
    /// Why the run failed, if it did.
    pub error: Option<String>,
    /// Environment steps trained: to the solving point when solved, the whole run otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub env_steps: Option<u64>,
    /// The mean greedy return of the run's model on [`SCORE_EPISODES`] episodes from
    /// [`SCORE_SEED`]: a DQN's best evaluation (the model in its `best/`, the episodes its
    /// configs evaluate on), a tabular run's final table evaluated on the same episodes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub score: Option<f64>,
    /// A DQN's evaluations as `(environment steps, mean return)`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub evaluations: Vec<(u64, f64)>,
    /// The same model scored on the same episodes of the task with the sweep's `score_on`
    /// changes, where it has any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub changed_score: Option<ChangedScore>,
}

/// A model's greedy evaluation on a changed task.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChangedScore {
    /// The mean return.
    pub mean: f64,
    /// The share of episodes that succeeded by the task's measure (CartPole: lasting to the
    /// step limit).
    pub share_succeeded: f64,
}

/// `score_on` changes that a task cannot be scored with.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScoreOnError {
    #[error("{task}: {source}")]
    Param {
        task: &'static str,
        source: crate::eval::disturb::DisturbanceError,
    },
    #[error(
        "{task}: scoring a model on {SCORE_EPISODES} episodes of up to {steps} steps would take more than {} steps; give a step limit of at most {}",
        ChangedScore::MAX_STEPS,
        ChangedScore::MAX_STEPS / SCORE_EPISODES as u64
    )]
    TooLong { task: &'static str, steps: u64 },
}

impl ChangedScore {
    /// The most environment steps scoring one model on a changed task may take.
    pub const MAX_STEPS: u64 = 10_000_000;

    /// `task` with the `score_on` changes, checked (`None` without changes): parameters it has,
    /// and a step limit that keeps scoring a model within [`ChangedScore::MAX_STEPS`].
    pub fn task(score_on: &PhysicsChange, task: &Task) -> Result<Option<Task>, ScoreOnError> {
        if score_on.is_empty() {
            return Ok(None);
        }
        let changed = score_on.apply(task).map_err(|source| ScoreOnError::Param {
            task: task.name(),
            source,
        })?;
        let steps = changed.max_episode_steps().map_or(u64::MAX, u64::from);
        if steps.saturating_mul(SCORE_EPISODES as u64) > ChangedScore::MAX_STEPS {
            return Err(ScoreOnError::TooLong {
                task: task.name(),
                steps,
            });
        }
        Ok(Some(changed))
    }

    /// `policy` scored on [`SCORE_EPISODES`] episodes of `task` from [`SCORE_SEED`].
    pub fn of(policy: &mut dyn Policy, task: &Task) -> ChangedScore {
        let e = eval::evaluate(policy, task, &Disturbance::NONE, SCORE_EPISODES, SCORE_SEED);
        ChangedScore {
            mean: e.mean,
            share_succeeded: e.share_succeeded,
        }
    }
}

/// Greedy episodes a tabular run's final table is scored on, from [`SCORE_SEED`]: those of
/// the shipped DQN configs' evaluations.
pub const SCORE_EPISODES: usize = 100;
/// The seed of the first scoring episode.
pub const SCORE_SEED: u64 = 1_000_000_000;

/// An `f64` that may be NaN, as JSON's `null` (serde_json writes NaN as null but cannot read it
/// back as a number).
mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_nan() {
            s.serialize_none()
        } else {
            s.serialize_f64(*v)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// Where a sweep's runs write their training logs: `dir/variant-K/seed-N/`.
#[derive(Debug, Clone)]
pub struct SweepLogs {
    pub dir: std::path::PathBuf,
    pub logs: Logs,
}

impl SweepLogs {
    /// The logs folder of `variant` at `seed`.
    pub fn of(&self, variant: usize, seed: u64) -> std::path::PathBuf {
        self.dir.join(format!("variant-{variant}/seed-{seed}"))
    }
}

/// Trains one variant at `seeds`: a DQN variant's seeds as one population (each seed's result
/// is the one it has alone), a tabular variant's one after another. `on_run` sees each run as
/// it finishes; the outcomes come back in the order of `seeds`.
pub(crate) fn train_group(
    variant: usize,
    config: &VariantConfig,
    seeds: &[u64],
    logs: Option<&SweepLogs>,
    score_on: &PhysicsChange,
    on_run: &(dyn Fn(&RunOutcome) + Sync),
) -> Vec<RunOutcome> {
    let failed = |seed: u64, error: String| RunOutcome {
        variant,
        seed,
        solved: false,
        episodes_to_solve: None,
        env_steps_to_solve: None,
        best_score: f64::NAN,
        wall_seconds: f64::NAN,
        error: Some(error),
        env_steps: None,
        score: None,
        evaluations: Vec::new(),
        changed_score: None,
    };
    let changed_task = match ChangedScore::task(score_on, &config.task()) {
        Ok(task) => task,
        Err(e) => {
            return seeds
                .iter()
                .map(|&seed| {
                    let o = failed(seed, e.to_string());
                    on_run(&o);
                    o
                })
                .collect();
        }
    };
    match config {
        VariantConfig::QLearning(config) => seeds
            .iter()
            .map(|&seed| {
                let (mut table, r) = tabular::train(config, seed, None, |_| {})
                    .expect("sweep configs are validated on load");
                let score = eval::evaluate(
                    &mut table,
                    &config.env,
                    &Disturbance::NONE,
                    SCORE_EPISODES,
                    SCORE_SEED,
                );
                let logged = logs.and_then(|l| {
                    tabular::write_logs(&l.of(variant, seed), l.logs, config, &r)
                        .err()
                        .map(|e| e.to_string())
                });
                let outcome = RunOutcome {
                    variant,
                    seed,
                    solved: r.solved,
                    episodes_to_solve: r.solved_after_episodes,
                    env_steps_to_solve: r.steps_to_solve(),
                    best_score: r.best_q,
                    wall_seconds: r.wall_seconds,
                    error: logged,
                    env_steps: Some(r.steps_to_solve().unwrap_or(r.steps)),
                    score: Some(score.mean),
                    evaluations: Vec::new(),
                    changed_score: changed_task
                        .as_ref()
                        .map(|task| ChangedScore::of(&mut table, task)),
                };
                on_run(&outcome);
                outcome
            })
            .collect(),
        VariantConfig::PolicyGradient(config) => {
            let outcome = |seed: u64, r: Result<&PgReport, &PgError>| match r {
                Ok(r) => NetworkRun {
                    solved: r.solved,
                    solved_at: r.solved_at.as_ref(),
                    best: r.best.as_ref(),
                    evaluations: &r.evaluations,
                    wall_seconds: r.wall_seconds,
                    env_steps: r.counters.env_steps,
                    best_network: r.best_network.as_ref(),
                    device: crate::learners::dqn::config::Backend::Flex.device(),
                }
                .outcome(variant, seed, changed_task.as_ref()),
                Err(e) => failed(seed, e.to_string()),
            };
            let mut outcomes: Vec<Option<RunOutcome>> = vec![None; seeds.len()];
            // With logs, each run writes its run folder (metrics.jsonl, checkpoints) there; a
            // folder that cannot be made fails the group, as a DQN's logs do.
            let dirs = seeds
                .iter()
                .map(|&seed| match logs {
                    None => Ok(None),
                    Some(l) => {
                        let dir = l.of(variant, seed);
                        crate::store::create_dir_all(&dir).map(|()| Some(dir))
                    }
                })
                .collect::<Result<Vec<_>, _>>()
                .map_err(PgError::from);
            let run_logs = logs.map_or(Logs::NONE, |l| l.logs);
            let result = dirs.and_then(|dirs| {
                pg_train::train_population(config, seeds, &dirs, run_logs, None, &mut |r| {
                    let (seed, o) = match &r {
                        Ok(report) => (report.seed, outcome(report.seed, Ok(report))),
                        Err((seed, e)) => (*seed, outcome(*seed, Err(e))),
                    };
                    on_run(&o);
                    let i = seeds
                        .iter()
                        .position(|&s| s == seed)
                        .expect("a seed of the group");
                    outcomes[i] = Some(o);
                })
            });
            match result {
                Ok(()) => outcomes
                    .into_iter()
                    .map(|o| o.expect("every seed reports"))
                    .collect(),
                Err(e) => seeds
                    .iter()
                    .map(|&seed| {
                        let o = failed(seed, e.to_string());
                        on_run(&o);
                        o
                    })
                    .collect(),
            }
        }
        VariantConfig::Dqn(config) => {
            let outcome = |seed: u64, r: &Result<TrainReport, TrainError>| match r {
                Ok(r) => NetworkRun {
                    solved: r.solved,
                    solved_at: r.solved_at.as_ref(),
                    best: r.best.as_ref(),
                    evaluations: &r.evaluations,
                    wall_seconds: r.wall_seconds,
                    env_steps: r.counters.env_steps,
                    best_network: r.best_network.as_ref(),
                    device: config.backend.device(),
                }
                .outcome(variant, seed, changed_task.as_ref()),
                Err(e) => failed(seed, e.to_string()),
            };
            let on_done =
                &mut |i: usize, r: &Result<TrainReport, TrainError>| on_run(&outcome(seeds[i], r));
            let results = match logs {
                Some(l) => dqn_train::train_population_logging(
                    config,
                    seeds,
                    l.logs,
                    &|seed| l.of(variant, seed),
                    on_done,
                ),
                None => dqn_train::train_population(
                    config,
                    seeds,
                    &|_| None,
                    Logs::NONE,
                    None,
                    &mut |_, _| {},
                    on_done,
                ),
            };
            match results {
                Ok(results) => seeds
                    .iter()
                    .zip(&results)
                    .map(|(&seed, r)| outcome(seed, r))
                    .collect(),
                Err(e) => seeds
                    .iter()
                    .map(|&seed| {
                        let o = failed(seed, e.to_string());
                        on_run(&o);
                        o
                    })
                    .collect(),
            }
        }
    }
}

/// What a network learner's run (a DQN's, a policy-gradient one's) reports, as a sweep reads it.
struct NetworkRun<'a> {
    solved: bool,
    solved_at: Option<&'a EvalRecord>,
    best: Option<&'a EvalRecord>,
    evaluations: &'a [EvalRecord],
    wall_seconds: f64,
    env_steps: u64,
    best_network: Option<&'a QNetwork>,
    /// Where the best network is scored on a changed task.
    device: burn::tensor::Device,
}

impl NetworkRun<'_> {
    /// The run's outcome: to its first solving evaluation, its best evaluation as its score,
    /// and the best network scored on `changed` where given.
    fn outcome(self, variant: usize, seed: u64, changed: Option<&Task>) -> RunOutcome {
        RunOutcome {
            variant,
            seed,
            solved: self.solved,
            episodes_to_solve: self.solved_at.map(|e| e.episodes),
            env_steps_to_solve: self.solved_at.map(|e| e.env_steps),
            best_score: self.best.map_or(f64::NAN, |e| e.mean),
            wall_seconds: self.solved_at.map_or(self.wall_seconds, |e| e.wall_seconds),
            error: None,
            env_steps: Some(self.solved_at.map_or(self.env_steps, |e| e.env_steps)),
            score: self.best.map(|e| e.mean),
            evaluations: self
                .evaluations
                .iter()
                .map(|e| (e.env_steps, e.mean))
                .collect(),
            changed_score: changed.and_then(|task| {
                let mut policy = GreedyPolicy {
                    network: self.best_network?.clone(),
                    device: self.device,
                };
                Some(ChangedScore::of(&mut policy, task))
            }),
        }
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
    /// The IQM of the environment steps to solve over the solved runs, with its 95% interval.
    pub env_steps_iqm: Option<Interval>,
    /// The probability that a run of this variant solves in fewer environment steps than a run
    /// of the first variant (a run that did not solve loses to one that did and ties with
    /// another that did not), with its 95% interval; the first's own is 0.5.
    pub improvement_over_first: Option<Interval>,
}

/// How one shard of a sharded sweep ran (its last start), as it wrote it into the results
/// folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShardLog {
    /// `K/N`.
    pub shard: String,
    pub host: String,
    pub threads: usize,
    /// Seconds since the Unix epoch when the shard's process started working.
    pub started: f64,
    /// ... and when it had written its last record.
    pub finished: f64,
    /// Runs it trained and recorded.
    pub trained: usize,
    /// Runs of its share that were recorded already, which it skipped.
    pub skipped: usize,
    /// The sum of its populations' training seconds (a population's runs train together, so
    /// each is counted once).
    pub training_seconds: f64,
}

/// A finished sweep.
#[derive(Debug, Clone, Serialize)]
pub struct SweepReport {
    pub title: String,
    pub learner: Learner,
    /// The task's `--env` name.
    pub env: String,
    pub seeds: SeedRange,
    /// Threads of the run (of a sharded sweep: the most any shard had).
    pub threads: usize,
    /// Wall seconds of the run (of a sharded sweep: from the first shard's start to the last
    /// record).
    pub wall_seconds: f64,
    /// A sharded sweep's shards, as each last ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shards: Option<Vec<ShardLog>>,
    pub variants: Vec<VariantSummary>,
    pub runs: Vec<RunOutcome>,
}

/// What a sweep's table names: everything of a [`Sweep`] but the configurations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepHead {
    pub title: String,
    pub learner: Learner,
    /// The task's `--env` name.
    pub env: String,
    pub seeds: SeedRange,
    pub variants: Vec<RowHead>,
    /// The task changes its runs' models are also scored on, if any.
    #[serde(default, skip_serializing_if = "PhysicsChange::is_empty")]
    pub score_on: PhysicsChange,
}

/// A row's name and the report's figure for it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RowHead {
    pub label: String,
    pub report_episodes: Option<u64>,
}

impl Sweep {
    /// Every run of the sweep in the table's order: each variant at each seed.
    pub fn jobs(&self) -> Vec<(usize, u64)> {
        (0..self.variants.len())
            .flat_map(|v| self.seeds.seeds().map(move |s| (v, s)))
            .collect()
    }

    /// The sweep's head.
    pub fn head(&self) -> SweepHead {
        SweepHead {
            title: self.title.clone(),
            learner: self.learner,
            env: self.task.name().to_string(),
            seeds: self.seeds,
            variants: self
                .variants
                .iter()
                .map(|v| RowHead {
                    label: v.label.clone(),
                    report_episodes: v.report_episodes,
                })
                .collect(),
            score_on: self.score_on.clone(),
        }
    }
}

/// Runs every variant at every seed on `threads` threads, each DQN variant's seeds as
/// `threads` populations; `on_run` sees each finished run.
pub fn run(sweep: &Sweep, threads: usize, on_run: impl Fn(&RunOutcome) + Sync) -> SweepReport {
    let start = std::time::Instant::now();
    let seeds: Vec<u64> = sweep.seeds.seeds().collect();
    let parts = threads.clamp(1, seeds.len().max(1));
    let groups: Vec<(usize, &[u64])> = (0..sweep.variants.len())
        .flat_map(|v| {
            let seeds = &seeds;
            (0..parts).map(move |k| {
                (
                    v,
                    &seeds[k * seeds.len() / parts..(k + 1) * seeds.len() / parts],
                )
            })
        })
        .filter(|(_, g)| !g.is_empty())
        .collect();
    let runs = parallel_map(&groups, threads, |&(variant, seeds)| {
        train_group(
            variant,
            &sweep.variants[variant].config,
            seeds,
            None,
            &sweep.score_on,
            &on_run,
        )
    })
    .into_iter()
    .flatten()
    .collect();
    summarize(
        &sweep.head(),
        runs,
        threads,
        start.elapsed().as_secs_f64(),
        None,
    )
}

/// The report of a sweep's runs (in the table's order).
pub fn summarize(
    head: &SweepHead,
    runs: Vec<RunOutcome>,
    threads: usize,
    wall_seconds: f64,
    shards: Option<Vec<ShardLog>>,
) -> SweepReport {
    // Fewer steps is better: the score is minus the steps, and a run that did not solve scores
    // below every run that did.
    let speed_of = |i: usize| -> Vec<f64> {
        runs.iter()
            .filter(|r| r.variant == i && r.error.is_none())
            .map(|r| r.env_steps_to_solve.map_or(f64::MIN, |s| -(s as f64)))
            .collect()
    };
    let first = speed_of(0);
    let variants = head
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
            let steps: Vec<f64> = solved
                .iter()
                .filter_map(|r| r.env_steps_to_solve.map(|s| s as f64))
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
                env_steps_iqm: iqm_interval(&steps),
                improvement_over_first: improvement_interval(&speed_of(i), &first),
            }
        })
        .collect();
    SweepReport {
        title: head.title.clone(),
        learner: head.learner,
        env: head.env.clone(),
        seeds: head.seeds,
        threads,
        wall_seconds,
        shards,
        variants,
        runs,
    }
}
