//! `cartpole benchmark`: both learners on every task, each with its shipped config, over seeds
//! no shipped config was tuned on, reported as Agarwal et al. (2021) ask: per task, and pooled
//! across tasks on scores normalised per task, with stratified bootstrap intervals, the
//! probability of improvement, performance profiles and sample-efficiency curves.
//!
//! A benchmark is one sweep per task and learner (one variant: the shipped config), so it trains
//! as sweeps train (a DQN's seeds as populations) and, with a results folder, records, resumes
//! and shards as they do: `DIR/TASK-LEARNER/` is that sweep's results folder.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::config::ConfigError;
use crate::eval::{self, Policy, disturb::Disturbance};
use crate::experiments::compare::AggregateViews;
use crate::experiments::shard::{self, Shard, ShardError};
use crate::experiments::sweep::{self, RunOutcome, SCORE_SEED, Sweep, Variant, VariantConfig};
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

/// The learners, in the order of every table.
pub const LEARNERS: [Learner; 2] = [Learner::QLearning, Learner::Dqn];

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
    #[error(
        "'{dir}' records {recorded} of the benchmark's {total} runs; run the other shards (or this command without --shard), they train only what is missing"
    )]
    Incomplete {
        dir: PathBuf,
        recorded: usize,
        total: usize,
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
        format!("{}-{}", self.task.name(), learner_name(self.learner))
    }
}

fn learner_name(learner: Learner) -> &'static str {
    match learner {
        Learner::QLearning => "q-learning",
        Learner::Dqn => "dqn",
    }
}

/// The learner as tables and plots name it.
pub fn learner_label(learner: Learner) -> &'static str {
    match learner {
        Learner::QLearning => "tabular Q-learning",
        Learner::Dqn => "DQN",
    }
}

/// Every task (or those named) with both learners' shipped configs, over `seeds`.
pub fn cells(seeds: SeedRange, tasks: &[Task]) -> Result<Vec<Cell>, ConfigError> {
    let mut cells = Vec::new();
    for task in tasks {
        for learner in LEARNERS {
            let source = ConfigSource::file(learner, None, Some(task));
            let config = match learner {
                Learner::QLearning => VariantConfig::QLearning(source.q(Some(task), "--tasks")?),
                Learner::Dqn => {
                    let c = source.dqn(Some(task), "--tasks")?;
                    source.validate_dqn(&c)?;
                    VariantConfig::Dqn(c)
                }
            };
            let label = source.path.display().to_string();
            cells.push(Cell {
                task: *task,
                learner,
                config: source.path.clone(),
                sweep: Sweep {
                    title: format!("benchmark: {} on {}", learner_label(learner), task.name()),
                    learner,
                    task: *task,
                    seeds,
                    variants: vec![Variant {
                        label,
                        report_episodes: None,
                        config,
                    }],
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
    /// without one (the swing-up) the most a policy can earn, one per step of its step limit.
    pub fn of(task: &Task) -> Normalisation {
        let mut random = Uniform {
            rng: rng::seeded(0),
            actions: task.actions(),
        };
        let random = eval::evaluate(
            &mut random,
            task,
            &Disturbance::NONE,
            RANDOM_EPISODES,
            SCORE_SEED,
        )
        .mean;
        let (reference, reference_is) = match task.reward_threshold() {
            Some(t) => (t, "the reward threshold".to_string()),
            None => (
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

/// One task and learner's row.
#[derive(Debug, Clone, Serialize)]
pub struct CellSummary {
    pub task: String,
    pub learner: Learner,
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
    pub outcomes: Vec<RunOutcome>,
}

/// A sample-efficiency curve: the IQM of a task's DQN runs' normalised evaluation return at
/// each evaluation step, with its 95% interval (a run that stopped on solving keeps its last
/// evaluation).
#[derive(Debug, Clone, Serialize)]
pub struct Curve {
    pub task: String,
    pub steps: Vec<u64>,
    pub iqm: Vec<Interval>,
}

/// A finished benchmark.
#[derive(Debug, Clone, Serialize)]
pub struct BenchmarkReport {
    pub seeds: SeedRange,
    pub threads: usize,
    /// Wall seconds of this command (training only what a results folder did not record).
    pub wall_seconds: f64,
    pub normalisation: Vec<Normalisation>,
    pub cells: Vec<CellSummary>,
    /// Per learner, rliable's aggregates of the normalised scores over runs and tasks (the
    /// optimality gap at 1), with their 95% intervals; runs without a score on every task are
    /// left out.
    pub aggregates: Vec<(Learner, Vec<(Aggregate, Interval)>)>,
    /// The probability that a DQN run scores above a Q-learning run, per task and over all
    /// tasks (the per-task probabilities averaged), with 95% intervals.
    pub dqn_beats_q_learning: Vec<(String, Interval)>,
    pub dqn_beats_q_learning_overall: Option<Interval>,
    /// The normalised scores the performance profiles are taken at.
    pub thresholds: Vec<f64>,
    /// Per learner, the share of runs (over all tasks) above each threshold, with its band.
    pub profiles: Vec<(Learner, Vec<Interval>)>,
    pub curves: Vec<Curve>,
}

/// Trains what the benchmark needs: every cell's runs, in memory, or with `results` the runs
/// `shard` owns that the folder does not record yet. `on_run` sees each finished run. Returns
/// every cell's runs, or `None` when a results folder still lacks runs of other shards (how many
/// it records and of how many).
#[allow(clippy::type_complexity)]
pub fn train(
    cells: &[Cell],
    threads: usize,
    results: Option<(&Path, Shard)>,
    on_run: &(dyn Fn(&Cell, &RunOutcome) + Sync),
) -> Result<Result<Vec<Vec<RunOutcome>>, (usize, usize)>, BenchmarkError> {
    let Some((dir, shard)) = results else {
        return Ok(Ok(cells
            .iter()
            .map(|c| sweep::run(&c.sweep, threads, |r| on_run(c, r)).runs)
            .collect()));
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
        return Ok(Err((recorded, total)));
    }
    let mut runs = Vec::new();
    for c in cells {
        runs.push(shard::report(&dir.join(c.folder()))?.runs);
    }
    Ok(Ok(runs))
}

/// The report of every cell's runs (as [`train`] returns them).
pub fn summarize(
    cells: &[Cell],
    runs: Vec<Vec<RunOutcome>>,
    threads: usize,
    wall_seconds: f64,
) -> BenchmarkReport {
    let mut tasks: Vec<Task> = Vec::new();
    for c in cells {
        if !tasks.iter().any(|t| t.name() == c.task.name()) {
            tasks.push(c.task);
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
    let summaries: Vec<CellSummary> = cells
        .iter()
        .zip(runs)
        .map(|(c, outcomes)| {
            let scores: Vec<f64> = outcomes.iter().filter_map(|r| r.score).collect();
            let normalised: Vec<f64> = scores.iter().map(|&s| norm_of(&c.task).apply(s)).collect();
            let steps: Vec<f64> = outcomes
                .iter()
                .filter(|r| r.error.is_none())
                .filter_map(|r| r.env_steps_to_solve.or(r.env_steps).map(|s| s as f64))
                .collect();
            let iqm = |v: &[f64]| single(v).map(|s| bootstrap.aggregates(&s, &[Aggregate::Iqm])[0]);
            CellSummary {
                task: c.task.name().to_string(),
                learner: c.learner,
                config: c.config.display().to_string(),
                runs: outcomes.len(),
                solved: outcomes.iter().filter(|r| r.solved).count(),
                score: Quartiles::of(&scores),
                score_iqm: iqm(&scores),
                normalised_iqm: iqm(&normalised),
                env_steps: Quartiles::of(&steps),
                env_steps_iqm: iqm(&steps),
                outcomes,
            }
        })
        .collect();
    // Each learner's normalised scores as runs x tasks, run n being the n-th seed of every task.
    let matrix = |learner: Learner| -> Option<Scores> {
        let per_task: Vec<Vec<Option<f64>>> = tasks
            .iter()
            .map(|t| {
                summaries
                    .iter()
                    .find(|s| s.learner == learner && s.task == t.name())
                    .map(|s| {
                        s.outcomes
                            .iter()
                            .map(|r| r.score.map(|v| norm_of(t).apply(v)))
                            .collect()
                    })
                    .unwrap_or_default()
            })
            .collect();
        let runs = per_task.iter().map(Vec::len).min()?;
        let mut values = Vec::new();
        let mut kept = 0;
        for n in 0..runs {
            let row: Option<Vec<f64>> = per_task.iter().map(|t| t[n]).collect();
            if let Some(row) = row {
                values.extend(row);
                kept += 1;
            }
        }
        Scores::new(values, kept, tasks.len()).ok()
    };
    let learners: Vec<(Learner, Scores)> = LEARNERS
        .iter()
        .filter_map(|&l| matrix(l).map(|m| (l, m)))
        .collect();
    let all = Aggregate::all(1.0);
    let aggregates = learners
        .iter()
        .map(|(l, m)| {
            (
                *l,
                all.iter()
                    .copied()
                    .zip(bootstrap.aggregates(m, &all))
                    .collect(),
            )
        })
        .collect();
    let of = |learner: Learner, task: &str| {
        summaries
            .iter()
            .find(|s| s.learner == learner && s.task == task)
            .map(|s| {
                s.outcomes
                    .iter()
                    .filter_map(|r| r.score)
                    .collect::<Vec<f64>>()
            })
            .unwrap_or_default()
    };
    let dqn_beats_q_learning = tasks
        .iter()
        .filter_map(|t| {
            let (x, y) = (
                single(&of(Learner::Dqn, t.name()))?,
                single(&of(Learner::QLearning, t.name()))?,
            );
            Some((t.name().to_string(), bootstrap.improvement(&x, &y)))
        })
        .collect();
    let find = |l: Learner| learners.iter().find(|(m, _)| *m == l).map(|(_, s)| s);
    let dqn_beats_q_learning_overall = match (find(Learner::Dqn), find(Learner::QLearning)) {
        (Some(x), Some(y)) => Some(bootstrap.improvement(x, y)),
        _ => None,
    };
    let bands = Bootstrap {
        reps: 2_000,
        ..bootstrap
    };
    let (lo, hi) = learners
        .iter()
        .flat_map(|(_, m)| m.values().iter().copied())
        .fold((0.0f64, 1.0f64), |(a, b), v| (a.min(v), b.max(v)));
    let thresholds: Vec<f64> = (0..=40)
        .map(|k| lo + (hi - lo) * f64::from(k) / 40.0)
        .collect();
    let profiles = learners
        .iter()
        .map(|(l, m)| (*l, bands.profile(m, &thresholds)))
        .collect();
    let curves = cells
        .iter()
        .zip(&summaries)
        .filter(|(c, _)| c.learner == Learner::Dqn)
        .filter_map(|(c, s)| curve(c, &s.outcomes, norm_of(&c.task), &bands))
        .collect();
    BenchmarkReport {
        seeds: cells
            .first()
            .map_or(SeedRange { start: 0, end: 0 }, |c| c.sweep.seeds),
        threads,
        wall_seconds,
        normalisation,
        cells: summaries,
        aggregates,
        dqn_beats_q_learning,
        dqn_beats_q_learning_overall,
        thresholds,
        profiles,
        curves,
    }
}

impl BenchmarkReport {
    /// The aggregates and performance profiles in the form `compare --intervals` draws them.
    pub fn views(&self) -> AggregateViews {
        let named = |l: &Learner| learner_label(*l).to_string();
        AggregateViews {
            gamma: Some(1.0),
            aggregates: self
                .aggregates
                .iter()
                .map(|(l, a)| (named(l), a.clone()))
                .collect(),
            score: "normalised score of a run on a task".to_string(),
            thresholds: self.thresholds.clone(),
            profiles: self
                .profiles
                .iter()
                .map(|(l, p)| (named(l), p.clone()))
                .collect(),
        }
    }
}

/// The sample-efficiency curve of a DQN cell's runs, at every multiple of its evaluation
/// interval at which every run has been evaluated, up to the last evaluation of any.
fn curve(
    cell: &Cell,
    outcomes: &[RunOutcome],
    norm: &Normalisation,
    bands: &Bootstrap,
) -> Option<Curve> {
    let VariantConfig::Dqn(config) = &cell.sweep.variants[0].config else {
        return None;
    };
    let interval = config.eval_interval.max(1);
    let runs: Vec<&RunOutcome> = outcomes
        .iter()
        .filter(|r| !r.evaluations.is_empty())
        .collect();
    if runs.is_empty() {
        return None;
    }
    // Up to the last evaluation of the run that trained longest: past it every run has
    // stopped.
    let last = runs
        .iter()
        .filter_map(|r| r.evaluations.last().map(|e| e.0))
        .max()
        .unwrap_or(0);
    let mut steps = Vec::new();
    let mut iqm = Vec::new();
    for at in (interval..=last.min(config.total_timesteps)).step_by(interval as usize) {
        // Each run's last evaluation at or before `at`.
        let values: Option<Vec<f64>> = runs
            .iter()
            .map(|r| {
                r.evaluations
                    .iter()
                    .take_while(|e| e.0 <= at)
                    .last()
                    .map(|e| norm.apply(e.1))
            })
            .collect();
        let Some(values) = values else { continue };
        let scores = Scores::single_task(&values).ok()?;
        steps.push(at);
        iqm.push(bands.aggregates(&scores, &[Aggregate::Iqm])[0]);
    }
    Some(Curve {
        task: cell.task.name().to_string(),
        steps,
        iqm,
    })
}
