//! `cartpole benchmark`: every learner on every task, each with its shipped config, over seeds
//! no shipped config was tuned on, reported as Agarwal et al. (2021) ask: per task, and pooled
//! across tasks on scores normalised per task, with stratified bootstrap intervals, the
//! probability of improvement, performance profiles and sample-efficiency curves.
//!
//! A benchmark is one sweep per task and learner (one variant: the shipped config), so it trains
//! as sweeps train (a DQN's seeds as populations) and, with a results folder, records, resumes
//! and shards as they do: `DIR/TASK-LEARNER/` is that sweep's results folder.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;
use crate::eval::disturb::{Disturbance, PhysicsChange};
use crate::eval::{self, Policy};
use crate::experiments::compare::AggregateViews;
use crate::experiments::shard::{self, Shard, ShardError};
use crate::experiments::sweep::{
    self, ChangedScore, RunOutcome, SCORE_SEED, Sweep, Variant, VariantConfig,
};
use crate::learners::Learner;
use crate::learners::configs::ConfigSource;
use crate::learners::logs::Logs;
use crate::rng::{self, Rng};
use crate::stats::aggregate::{Aggregate, Bootstrap, Interval, Scores};
use crate::stats::{Quartiles, SeedRange};
use crate::tasks::Task;

/// The benchmark's seeds unless others are given: apart from every seed a shipped config was
/// chosen on (CartPole's DQN 0..100, the other tasks' 100..120) or judged on (0..10, 200..220,
/// 1000..1100).
pub const DEFAULT_SEEDS: &str = "20000..20020";

/// The learners a benchmark can train, in the order of every table; each trains on the tasks it
/// has a shipped config for.
pub const LEARNERS: [Learner; 7] = Learner::ALL;

/// The learners trained unless others are named: those with a shipped config for every task of
/// [`Task::benchmark_defaults`].
pub const DEFAULT_LEARNERS: [Learner; 3] = [Learner::QLearning, Learner::Dqn, Learner::Ppo];

/// Episodes of a uniformly random policy that measure a task's random score, from
/// [`SCORE_SEED`].
pub const RANDOM_EPISODES: usize = 1_000;

/// A benchmark that cannot run.
#[derive(Debug, thiserror::Error)]
pub enum BenchmarkError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Results(#[from] ShardError),
    #[error("cannot use the scores file '{path}': {reason}")]
    Scores { path: PathBuf, reason: String },
    #[error("--param: {0} (every --param applies to every task of --tasks)")]
    ScoreOn(#[from] crate::experiments::sweep::ScoreOnError),
    #[error(
        "the benchmark trains every learner with its shipped config, and {learner} has none for {task}; name the learners that do with --learners ({with})"
    )]
    NoShipped {
        learner: &'static str,
        task: &'static str,
        with: String,
    },
}

/// One task and learner: the sweep of its shipped config over the seeds.
#[derive(Debug, Clone)]
pub struct Cell {
    pub task: Task,
    pub learner: Learner,
    /// The shipped config's name.
    pub config: PathBuf,
    pub sweep: Sweep,
}

impl Cell {
    /// Its results folder's name, `TASK-LEARNER`.
    pub fn folder(&self) -> String {
        format!("{}-{}", self.task.name(), self.learner.name())
    }
}

/// Every task (or those named) with each of `learners`' shipped configs (in the order of
/// [`LEARNERS`]), over `seeds`, every run's model also scored on its task with the `score_on`
/// changes where there are any (checked against every task).
pub fn cells(
    seeds: SeedRange,
    tasks: &[Task],
    learners: &[Learner],
    score_on: &PhysicsChange,
) -> Result<Vec<Cell>, BenchmarkError> {
    let mut cells = Vec::new();
    for task in tasks {
        ChangedScore::task(score_on, task)?;
        for learner in LEARNERS.into_iter().filter(|l| learners.contains(l)) {
            let source = ConfigSource::file(learner, None, Some(task));
            let shipped = |path: &Path| crate::config::builtin(path).is_some() || path.exists();
            if !shipped(&source.path) {
                let with: Vec<&str> = LEARNERS
                    .into_iter()
                    .filter(|&l| shipped(&ConfigSource::file(l, None, Some(task)).path))
                    .map(|l| l.name())
                    .collect();
                return Err(BenchmarkError::NoShipped {
                    learner: learner.name(),
                    task: task.name(),
                    with: with.join(", "),
                });
            }
            let config = match learner {
                Learner::QLearning => VariantConfig::QLearning(source.q(Some(task), "--tasks")?),
                Learner::Dqn => {
                    let c = source.dqn(Some(task), "--tasks")?;
                    source.validate_dqn(&c)?;
                    VariantConfig::Dqn(c)
                }
                Learner::Ppo | Learner::A2c | Learner::Reinforce | Learner::Sac | Learner::Td3 => {
                    let c = source.pg(Some(task), "--tasks")?;
                    source.validate_pg(&c)?;
                    VariantConfig::PolicyGradient(c)
                }
            };
            let label = source.path.display().to_string();
            cells.push(Cell {
                task: *task,
                learner,
                config: source.path.clone(),
                sweep: Sweep {
                    title: format!("benchmark: {} on {}", learner.label(), task.name()),
                    learner,
                    task: *task,
                    seeds,
                    variants: vec![Variant {
                        label,
                        report_episodes: None,
                        config,
                    }],
                    score_on: score_on.clone(),
                },
            });
        }
    }
    Ok(cells)
}

/// Where a task's scores are normalised from: a uniformly random policy's mean return maps to
/// 0 and the reference to 1.
#[derive(Debug, Clone, Serialize)]
pub struct Normalisation {
    pub task: String,
    /// The mean return of a uniformly random policy over [`RANDOM_EPISODES`] episodes from
    /// [`SCORE_SEED`] (its actions drawn from a generator seeded 0).
    pub random: f64,
    pub reference: f64,
    /// What the reference is.
    pub reference_is: String,
}

/// Uniformly random actions from a seeded generator.
struct Uniform {
    rng: Rng,
    actions: usize,
}

impl Policy for Uniform {
    fn act_batch(&mut self, _: &[f32], actions: &mut [usize]) {
        for a in actions {
            *a = rng::below(&mut self.rng, self.actions);
        }
    }
}

impl Normalisation {
    /// Measures `task`'s random score; the reference is its reward threshold, or for a task
    /// without one the most a policy can earn where that is one per step of its step limit
    /// (the swing-up), and on Pendulum (whose best is 0 at every step, beyond any policy from
    /// most starts) the return of its energy-based swing-up controller
    /// (`models/energy-pendulum.json`'s, designed for the task's parameters) on the same
    /// episodes.
    pub fn of(task: &Task) -> Normalisation {
        let mut random = Uniform {
            rng: rng::seeded(0),
            actions: task.actions(),
        };
        let mean_of = |policy: &mut dyn Policy| {
            eval::evaluate(
                policy,
                task,
                &Disturbance::NONE,
                RANDOM_EPISODES,
                SCORE_SEED,
            )
            .mean
        };
        let random = mean_of(&mut random);
        let (reference, reference_is) = match (task, task.reward_threshold()) {
            (_, Some(t)) => (t, "the reward threshold".to_string()),
            (Task::Pendulum(_), None) => {
                let spec = crate::control::ControllerSpec::energy_pendulum();
                let mut controller = crate::control::Controller::new(spec, task)
                    .and_then(|c| c.acting(crate::control::ControllerAction::Continuous))
                    .expect("the pendulum's controller is built for any valid pendulum");
                (
                    mean_of(&mut controller),
                    "the energy-based swing-up controller's return".to_string(),
                )
            }
            (_, None) => (
                f64::from(task.max_episode_steps().unwrap_or(1)),
                "the most a policy can earn (1 a step for every step)".to_string(),
            ),
        };
        Normalisation {
            task: task.name().to_string(),
            random,
            reference,
            reference_is,
        }
    }

    /// `score` on the scale where random is 0 and the reference 1.
    pub fn apply(&self, score: f64) -> f64 {
        (score - self.random) / (self.reference - self.random)
    }
}

/// Runs of another learner on the benchmark's tasks and seeds, written by another tool
/// (`scripts/sb3_peers.py --benchmark-scores FILE` for Stable-Baselines3's DQN, PPO or A2C), so
/// the benchmark puts it beside ours in the same tables and plots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScoresFile {
    pub format: String,
    pub format_version: u32,
    /// The learner's name in tables and plots.
    pub learner: String,
    pub runs: Vec<ScoredRun>,
}

/// One run of a [`ScoresFile`], measured as ours are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScoredRun {
    pub task: String,
    pub seed: u64,
    pub solved: bool,
    /// The mean greedy return over the 100 episodes from seed 1,000,000,000 of the model the
    /// run ends with (for a DQN, its best evaluation); `null` if it has none.
    pub score: Option<f64>,
    pub env_steps_to_solve: Option<u64>,
    /// Environment steps trained.
    pub env_steps: Option<u64>,
    /// `(environment steps, mean return)` of its evaluations.
    #[serde(default)]
    pub evaluations: Vec<(u64, f64)>,
}

/// The `format` of a scores file.
pub const SCORES_FORMAT: &str = "cartpole-rl/benchmark-scores";

impl ScoresFile {
    /// Reads a scores file and checks that it has exactly one run of every task at every seed.
    pub fn load(
        path: &Path,
        seeds: SeedRange,
        tasks: &[Task],
    ) -> Result<ScoresFile, BenchmarkError> {
        let bad = |reason: String| BenchmarkError::Scores {
            path: path.to_path_buf(),
            reason,
        };
        let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
        let file: ScoresFile = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        if file.format != SCORES_FORMAT || file.format_version != 1 {
            return Err(bad(format!(
                "its format is '{}' version {}, not '{SCORES_FORMAT}' version 1",
                file.format, file.format_version
            )));
        }
        for task in tasks {
            for seed in seeds.seeds() {
                let n = file
                    .runs
                    .iter()
                    .filter(|r| r.task == task.name() && r.seed == seed)
                    .count();
                if n != 1 {
                    return Err(bad(format!(
                        "it has {n} runs of {} at seed {seed}; the benchmark needs one of every task at every seed {}..{}",
                        task.name(),
                        seeds.start,
                        seeds.end
                    )));
                }
            }
        }
        Ok(file)
    }

    /// Its runs of `task` at `seeds`, in seed order, as outcomes.
    fn outcomes(&self, task: &Task, seeds: SeedRange) -> Vec<RunOutcome> {
        seeds
            .seeds()
            .filter_map(|seed| {
                let r = self
                    .runs
                    .iter()
                    .find(|r| r.task == task.name() && r.seed == seed)?;
                Some(RunOutcome {
                    variant: 0,
                    seed,
                    solved: r.solved,
                    episodes_to_solve: None,
                    env_steps_to_solve: r.env_steps_to_solve,
                    best_score: r.score.unwrap_or(f64::NAN),
                    wall_seconds: f64::NAN,
                    error: None,
                    env_steps: r.env_steps,
                    score: r.score,
                    evaluations: r.evaluations.clone(),
                    changed_score: None,
                })
            })
            .collect()
    }
}

/// One learner's runs on one task, as the report summarises them.
#[derive(Debug, Clone)]
pub struct Row {
    pub task: Task,
    /// The learner as tables name it.
    pub learner: String,
    /// Its config, or the scores file it came from.
    pub config: String,
    /// Whether it came from a scores file (another tool's learner) rather than our training.
    pub imported: bool,
    pub outcomes: Vec<RunOutcome>,
}

impl Row {
    /// A cell's runs.
    pub fn of(cell: &Cell, outcomes: Vec<RunOutcome>) -> Row {
        Row {
            task: cell.task,
            learner: cell.learner.label().to_string(),
            config: cell.config.display().to_string(),
            imported: false,
            outcomes,
        }
    }

    /// A scores file's runs of every task.
    pub fn imported(file: &ScoresFile, path: &Path, seeds: SeedRange, tasks: &[Task]) -> Vec<Row> {
        tasks
            .iter()
            .map(|t| Row {
                task: *t,
                learner: file.learner.clone(),
                config: path.display().to_string(),
                imported: true,
                outcomes: file.outcomes(t, seeds),
            })
            .collect()
    }
}

/// One task and learner's row.
#[derive(Debug, Clone, Serialize)]
pub struct CellSummary {
    pub task: String,
    pub learner: String,
    pub config: String,
    pub runs: usize,
    pub solved: usize,
    /// Each run's score ([`RunOutcome::score`]): quartiles and the IQM with its 95% interval.
    pub score: Option<Quartiles>,
    pub score_iqm: Option<Interval>,
    /// The IQM of the normalised scores with its 95% interval.
    pub normalised_iqm: Option<Interval>,
    /// Environment steps to solve, unsolved runs counted at all the steps they took (their
    /// budget).
    pub env_steps: Option<Quartiles>,
    pub env_steps_iqm: Option<Interval>,
    /// The runs' models on the changed task, where the benchmark has `score_on` changes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub changed: Option<ChangedSummary>,
    pub outcomes: Vec<RunOutcome>,
}

/// One task and learner's models scored on the changed task.
#[derive(Debug, Clone, Serialize)]
pub struct ChangedSummary {
    /// Runs with a model so scored.
    pub runs: usize,
    /// Their mean returns: the IQM with its 95% interval.
    pub score_iqm: Option<Interval>,
    /// Their shares of episodes that succeeded: quartiles.
    pub share_succeeded: Option<Quartiles>,
    /// Runs whose model succeeded in every episode.
    pub all_succeeded: usize,
}

impl ChangedSummary {
    fn of(outcomes: &[RunOutcome], bootstrap: &Bootstrap) -> Option<ChangedSummary> {
        let scored: Vec<ChangedScore> = outcomes.iter().filter_map(|o| o.changed_score).collect();
        if scored.is_empty() {
            return None;
        }
        let means: Vec<f64> = scored.iter().map(|c| c.mean).collect();
        let shares: Vec<f64> = scored.iter().map(|c| c.share_succeeded).collect();
        Some(ChangedSummary {
            runs: scored.len(),
            score_iqm: Scores::single_task(&means)
                .ok()
                .map(|s| bootstrap.aggregates(&s, &[Aggregate::Iqm])[0]),
            share_succeeded: Quartiles::of(&shares),
            all_succeeded: shares.iter().filter(|&&s| s >= 1.0).count(),
        })
    }
}

/// A sample-efficiency curve: the IQM of one learner's runs' normalised evaluation return on a
/// task at each evaluation step, with its 95% interval (a run that stopped on solving keeps its
/// last evaluation).
#[derive(Debug, Clone, Serialize)]
pub struct Curve {
    pub task: String,
    pub learner: String,
    pub steps: Vec<u64>,
    pub iqm: Vec<Interval>,
}

/// The probability that a run of `x` scores above a run of `y`, per task and over all tasks
/// (the per-task probabilities averaged), with 95% intervals.
#[derive(Debug, Clone, Serialize)]
pub struct Improvement {
    pub x: String,
    pub y: String,
    pub per_task: Vec<(String, Interval)>,
    pub overall: Option<Interval>,
}

/// A finished benchmark.
#[derive(Debug, Clone, Serialize)]
pub struct BenchmarkReport {
    pub seeds: SeedRange,
    /// The task changes every run's model was also scored on (the cells' `changed`).
    #[serde(skip_serializing_if = "PhysicsChange::is_empty")]
    pub score_on: PhysicsChange,
    pub threads: usize,
    /// Wall seconds of this command (training only what a results folder did not record).
    pub wall_seconds: f64,
    pub normalisation: Vec<Normalisation>,
    pub cells: Vec<CellSummary>,
    /// Per learner, rliable's aggregates of the normalised scores over runs and tasks (the
    /// optimality gap at 1), with their 95% intervals; runs without a score on every task are
    /// left out.
    pub aggregates: Vec<(String, Vec<(Aggregate, Interval)>)>,
    /// Each of our learners against each of ours before it in the tables (the DQN against
    /// Q-learning, PPO against Q-learning, PPO against the DQN), then each of ours against each
    /// imported learner.
    pub improvements: Vec<Improvement>,
    /// The same on the changed task's scores, per task (where the benchmark has `score_on`
    /// changes and both learners' models were so scored).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub changed_improvements: Vec<Improvement>,
    /// The normalised scores the performance profiles are taken at.
    pub thresholds: Vec<f64>,
    /// Per learner, the share of runs (over all tasks) above each threshold, with its band.
    pub profiles: Vec<(String, Vec<Interval>)>,
    pub curves: Vec<Curve>,
}

/// What [`train`] leaves.
#[derive(Debug)]
pub enum Trained {
    /// Every cell's runs, in the order of the cells.
    All(Vec<Vec<RunOutcome>>),
    /// A results folder that still lacks runs of other shards: how many it records, of how many.
    Partly { recorded: usize, total: usize },
}

/// Trains what the benchmark needs: every cell's runs, in memory, or with `results` the runs
/// `shard` owns that the folder does not record yet. `on_run` sees each finished run.
pub fn train(
    cells: &[Cell],
    threads: usize,
    results: Option<(&Path, Shard)>,
    on_run: &(dyn Fn(&Cell, &RunOutcome) + Sync),
) -> Result<Trained, BenchmarkError> {
    let Some((dir, shard)) = results else {
        return Ok(Trained::All(
            cells
                .iter()
                .map(|c| sweep::run(&c.sweep, threads, |r| on_run(c, r)).runs)
                .collect(),
        ));
    };
    crate::store::create_dir_all(dir).map_err(ShardError::from)?;
    let (mut recorded, mut total) = (0, 0);
    for c in cells {
        let done = shard::run_shard(
            &c.sweep,
            &c.config,
            shard,
            &dir.join(c.folder()),
            threads,
            Logs::NONE,
            |r| on_run(c, r),
        )?;
        recorded += done.recorded;
        total += done.total;
    }
    if recorded < total {
        return Ok(Trained::Partly { recorded, total });
    }
    let mut runs = Vec::new();
    for c in cells {
        runs.push(shard::report(&dir.join(c.folder()))?.runs);
    }
    Ok(Trained::All(runs))
}

/// The report of every learner's runs on every task (each learner with a row per task).
pub fn summarize(
    rows: Vec<Row>,
    seeds: SeedRange,
    score_on: PhysicsChange,
    threads: usize,
    wall_seconds: f64,
) -> BenchmarkReport {
    let mut tasks: Vec<Task> = Vec::new();
    let mut learners: Vec<String> = Vec::new();
    // Our learners, then the imported ones, each in the order of the rows.
    let (mut ours, mut imported): (Vec<String>, Vec<String>) = (Vec::new(), Vec::new());
    for r in &rows {
        if !tasks.iter().any(|t| t.name() == r.task.name()) {
            tasks.push(r.task);
        }
        if !learners.contains(&r.learner) {
            learners.push(r.learner.clone());
            if r.imported {
                imported.push(r.learner.clone());
            } else {
                ours.push(r.learner.clone());
            }
        }
    }
    let normalisation: Vec<Normalisation> = tasks.iter().map(Normalisation::of).collect();
    let norm_of = |task: &Task| {
        normalisation
            .iter()
            .find(|n| n.task == task.name())
            .expect("every task is normalised")
    };
    let bootstrap = Bootstrap::default();
    let single = |v: &[f64]| Scores::single_task(v).ok();
    let iqm = |v: &[f64]| single(v).map(|s| bootstrap.aggregates(&s, &[Aggregate::Iqm])[0]);
    let bands = Bootstrap {
        reps: 2_000,
        ..bootstrap
    };
    let curves = rows
        .iter()
        .filter_map(|r| curve(r, norm_of(&r.task), &bands))
        .collect();
    let summaries: Vec<CellSummary> = rows
        .into_iter()
        .map(|r| {
            let scores: Vec<f64> = r.outcomes.iter().filter_map(|o| o.score).collect();
            let normalised: Vec<f64> = scores.iter().map(|&s| norm_of(&r.task).apply(s)).collect();
            let steps: Vec<f64> = r
                .outcomes
                .iter()
                .filter(|o| o.error.is_none())
                .filter_map(|o| o.env_steps_to_solve.or(o.env_steps).map(|s| s as f64))
                .collect();
            CellSummary {
                task: r.task.name().to_string(),
                learner: r.learner,
                config: r.config,
                runs: r.outcomes.len(),
                solved: r.outcomes.iter().filter(|o| o.solved).count(),
                score: Quartiles::of(&scores),
                score_iqm: iqm(&scores),
                normalised_iqm: iqm(&normalised),
                env_steps: Quartiles::of(&steps),
                env_steps_iqm: iqm(&steps),
                changed: ChangedSummary::of(&r.outcomes, &bootstrap),
                outcomes: r.outcomes,
            }
        })
        .collect();
    let row = |learner: &str, task: &Task| {
        summaries
            .iter()
            .find(|s| s.learner == learner && s.task == task.name())
    };
    // A learner's normalised scores as runs x tasks, run n being the n-th seed of every task.
    let matrix = |learner: &str| -> Option<Scores> {
        let per_task: Vec<Vec<Option<f64>>> = tasks
            .iter()
            .map(|t| {
                row(learner, t)
                    .map(|s| {
                        s.outcomes
                            .iter()
                            .map(|o| o.score.map(|v| norm_of(t).apply(v)))
                            .collect()
                    })
                    .unwrap_or_default()
            })
            .collect();
        let runs = per_task.iter().map(Vec::len).min()?;
        let mut values = Vec::new();
        let mut kept = 0;
        for n in 0..runs {
            let scores: Option<Vec<f64>> = per_task.iter().map(|t| t[n]).collect();
            if let Some(scores) = scores {
                values.extend(scores);
                kept += 1;
            }
        }
        Scores::new(values, kept, tasks.len()).ok()
    };
    let matrices: Vec<(String, Scores)> = learners
        .iter()
        .filter_map(|l| matrix(l).map(|m| (l.clone(), m)))
        .collect();
    let all = Aggregate::all(1.0);
    let aggregates = matrices
        .iter()
        .map(|(l, m)| {
            let intervals = bootstrap.aggregates(m, &all);
            (l.clone(), all.iter().copied().zip(intervals).collect())
        })
        .collect();
    // Each pair compared: each of ours against each of ours before it, then against each
    // imported learner.
    let pairs: Vec<(&String, &String)> = ours
        .iter()
        .enumerate()
        .flat_map(|(j, x)| ours[..j].iter().map(move |y| (x, y)))
        .chain(
            imported
                .iter()
                .flat_map(|y| ours.iter().map(move |x| (x, y))),
        )
        .collect();
    // `x` against `y`, per task on what `score` takes of each run.
    let per_task = |x: &str, y: &str, score: &dyn Fn(&RunOutcome) -> Option<f64>| {
        let scores = |learner: &str, task: &Task| -> Option<Scores> {
            let s = row(learner, task)?;
            single(&s.outcomes.iter().filter_map(score).collect::<Vec<_>>())
        };
        tasks
            .iter()
            .filter_map(|t| {
                let (x, y) = (scores(x, t)?, scores(y, t)?);
                Some((t.name().to_string(), bootstrap.improvement(&x, &y)))
            })
            .collect::<Vec<_>>()
    };
    let find = |l: &str| matrices.iter().find(|(m, _)| m == l).map(|(_, s)| s);
    let improvements = pairs
        .iter()
        .map(|&(x, y)| Improvement {
            x: x.clone(),
            y: y.clone(),
            per_task: per_task(x, y, &|o| o.score),
            overall: match (find(x), find(y)) {
                (Some(x), Some(y)) => Some(bootstrap.improvement(x, y)),
                _ => None,
            },
        })
        .collect();
    let changed_improvements = pairs
        .iter()
        .map(|&(x, y)| Improvement {
            x: x.clone(),
            y: y.clone(),
            per_task: per_task(x, y, &|o| o.changed_score.map(|c| c.mean)),
            overall: None,
        })
        .filter(|i| !i.per_task.is_empty())
        .collect();
    let (lo, hi) = matrices
        .iter()
        .flat_map(|(_, m)| m.values().iter().copied())
        .fold((0.0f64, 1.0f64), |(a, b), v| (a.min(v), b.max(v)));
    let thresholds: Vec<f64> = (0..=40)
        .map(|k| lo + (hi - lo) * f64::from(k) / 40.0)
        .collect();
    let profiles = matrices
        .iter()
        .map(|(l, m)| (l.clone(), bands.profile(m, &thresholds)))
        .collect();
    BenchmarkReport {
        seeds,
        score_on,
        threads,
        wall_seconds,
        normalisation,
        cells: summaries,
        aggregates,
        improvements,
        changed_improvements,
        thresholds,
        profiles,
        curves,
    }
}

impl BenchmarkReport {
    /// The aggregates and performance profiles in the form `compare --intervals` draws them.
    pub fn views(&self) -> AggregateViews {
        AggregateViews {
            gamma: Some(1.0),
            aggregates: self.aggregates.clone(),
            score: "normalised score of a run on a task".to_string(),
            thresholds: self.thresholds.clone(),
            profiles: self.profiles.clone(),
        }
    }
}

/// The sample-efficiency curve of a row's runs, at every step where one of them was evaluated
/// and every run has been, up to the last evaluation of any; `None` for runs without
/// evaluations (tabular ones).
fn curve(row: &Row, norm: &Normalisation, bands: &Bootstrap) -> Option<Curve> {
    let runs: Vec<Vec<(u64, f64)>> = row
        .outcomes
        .iter()
        .map(|r| {
            r.evaluations
                .iter()
                .map(|e| (e.0, norm.apply(e.1)))
                .collect()
        })
        .collect();
    iqm_curve(row.task.name(), &row.learner, &runs, bands)
}

/// The sample-efficiency curve of some runs' evaluations `(environment steps, score)`: at every
/// step one of them evaluated, the IQM across runs of each run's last score so far, with its
/// interval (runs without evaluations left out; `None` if no run has any).
pub fn iqm_curve(
    task: &str,
    learner: &str,
    runs: &[Vec<(u64, f64)>],
    bands: &Bootstrap,
) -> Option<Curve> {
    let runs: Vec<&Vec<(u64, f64)>> = runs.iter().filter(|r| !r.is_empty()).collect();
    if runs.is_empty() {
        return None;
    }
    let mut at: Vec<u64> = runs.iter().flat_map(|r| r.iter().map(|e| e.0)).collect();
    at.sort_unstable();
    at.dedup();
    let mut steps = Vec::new();
    let mut iqm = Vec::new();
    for step in at {
        // Each run's last evaluation at or before `step`.
        let values: Option<Vec<f64>> = runs
            .iter()
            .map(|r| r.iter().take_while(|e| e.0 <= step).last().map(|e| e.1))
            .collect();
        let Some(values) = values else { continue };
        let scores = Scores::single_task(&values).ok()?;
        steps.push(step);
        iqm.push(bands.aggregates(&scores, &[Aggregate::Iqm])[0]);
    }
    Some(Curve {
        task: task.to_string(),
        learner: learner.to_string(),
        steps,
        iqm,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_continuous_tasks_normalise_against_their_references() {
        let pendulum = Normalisation::of(&Task::named("pendulum").unwrap());
        // The controller's 1,000 episodes: about -145 (its 100 from seed 0 average -144.7),
        // far above random's.
        assert!(
            pendulum.random < -1000.0 && (-170.0..-120.0).contains(&pendulum.reference),
            "{pendulum:?}"
        );
        assert!(pendulum.reference_is.contains("controller"));
        let car = Normalisation::of(&Task::named("mountain-car-continuous").unwrap());
        assert_eq!(car.reference, 90.0);
        assert!(car.random < 0.0, "{car:?}");
    }

    #[test]
    fn the_continuous_learners_train_where_they_have_configs_in_the_tables_order() {
        let pendulum = Task::named("pendulum").unwrap();
        let seeds: SeedRange = "0..2".parse().unwrap();
        let none = PhysicsChange(Vec::new());
        let learners = [Learner::Td3, Learner::Ppo, Learner::Sac];
        let made = cells(seeds, &[pendulum], &learners, &none).unwrap();
        let names: Vec<(&str, String)> = made
            .iter()
            .map(|c| (c.learner.name(), c.config.display().to_string()))
            .collect();
        assert_eq!(
            names,
            [
                ("ppo", "configs/ppo-pendulum.toml".to_string()),
                ("sac", "configs/sac-pendulum.toml".to_string()),
                ("td3", "configs/td3-pendulum.toml".to_string()),
            ]
        );
        for cell in &made {
            let VariantConfig::PolicyGradient(c) = &cell.sweep.variants[0].config else {
                panic!("{} is not a policy-gradient config", cell.folder());
            };
            assert_eq!(Learner::of_method(&c.method), cell.learner);
        }
        let err = cells(seeds, &[pendulum], &[Learner::A2c], &none).unwrap_err();
        assert!(
            err.to_string()
                .contains("a2c has none for pendulum; name the learners that do with --learners (ppo, sac, td3)"),
            "{err}"
        );
    }
}
