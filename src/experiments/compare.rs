//! The report's comparison, measured: tabular Q-learning and the DQN trained over the same seeds,
//! optionally beside the other learners (neuroevolution, imitation) and a classical controller,
//! then every model evaluated greedily on the same episodes (optionally under a disturbance).

use std::path::PathBuf;

use serde::Serialize;

use crate::eval::disturb::{Disturbance, DisturbanceError, PhysicsChange};
use crate::eval::{self, EvalSummary};
use crate::learners::dqn::config::DqnConfig;
use crate::learners::dqn::error::TrainError;
use crate::learners::dqn::seeds::{SeedsOptions, train_seeds};
use crate::learners::evolution::EvolutionConfig;
use crate::learners::evolution::train as evolution;
use crate::learners::imitation::ImitationConfig;
use crate::learners::imitation::train as imitation_train;
use crate::learners::logs::Logs;
use crate::learners::policy_gradient::PgConfig;
use crate::learners::policy_gradient::train::{self as pg_train, PgError};
use crate::learners::population::{seed_dirs, train_in_populations};
use crate::learners::tabular::{self, QConfig, QTableFile};
use crate::learners::{Learner, load_model};
use crate::stats::aggregate::{
    Aggregate, Bootstrap, Interval, Scores, improvement_interval, iqm_interval,
};
use crate::stats::{Quartiles, SeedRange, mean_std, parallel_map};
use crate::store::CheckpointError;
use crate::tasks::Task;

/// A comparison that could not run.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    #[error("evaluation setting: {0}")]
    Setting(#[from] DisturbanceError),
    #[error(transparent)]
    Train(#[from] TrainError),
    #[error(transparent)]
    Save(#[from] CheckpointError),
    #[error(transparent)]
    Write(#[from] crate::store::WriteError),
    #[error(
        "the tabular config trains on {q} but the DQN config on {dqn}; compare the learners on one task"
    )]
    Tasks { q: &'static str, dqn: &'static str },
    #[error(
        "{learner} acts in {found} but the comparison is on {task}; compare the learners on one task"
    )]
    OtherTask {
        learner: String,
        found: &'static str,
        task: &'static str,
    },
    #[error(transparent)]
    Evolution(#[from] crate::learners::evolution::train::EvolutionError),
    #[error(transparent)]
    Imitation(#[from] crate::learners::imitation::train::ImitationError),
    #[error(transparent)]
    PolicyGradient(#[from] PgError),
}

/// A learner or controller compared beside the two learners of the report.
#[derive(Debug, Clone)]
pub enum Other {
    /// Neuroevolution (CMA-ES or the GA), trained at every seed.
    Evolution(EvolutionConfig),
    /// Imitation (BC or DAgger), trained at every seed.
    Imitation(ImitationConfig),
    /// Policy gradients (PPO, A2C or REINFORCE), trained at every seed.
    PolicyGradient(PgConfig),
    /// A classical controller's file and its name: designed, not trained, so one model for
    /// every seed.
    Controller { path: PathBuf, label: String },
}

impl Other {
    /// Its column in the table and its folder under the comparison's `out`.
    pub fn name(&self) -> String {
        match self {
            Other::Evolution(c) => c.method.name().to_string(),
            Other::Imitation(c) => c.method.name().to_string(),
            Other::PolicyGradient(c) => c.method.name().to_string(),
            Other::Controller { path, .. } => path
                .file_stem()
                .map_or("controller".into(), |s| s.to_string_lossy().into_owned()),
        }
    }

    /// Its name in the table's header.
    pub fn label(&self) -> String {
        match self {
            Other::Evolution(c) => c.method.label().into(),
            Other::Imitation(c) => c.method.label().into(),
            Other::PolicyGradient(c) => c.method.label().into(),
            Other::Controller { label, .. } => format!("{label} (controller)"),
        }
    }
}

/// What to compare and how to evaluate.
#[derive(Debug, Clone)]
pub struct CompareSpec {
    pub q: QConfig,
    pub dqn: DqnConfig,
    pub seeds: SeedRange,
    pub threads: usize,
    /// Greedy episodes per trained model.
    pub episodes: usize,
    /// Evaluation episode `i` starts as `reset(seed = eval_seed + i)`.
    pub eval_seed: u64,
    pub disturbance: Disturbance,
    /// Changes to each learner's training physics for the evaluation.
    pub physics: PhysicsChange,
    /// Where the trained models go: `q-learning/seed-N.json` and `dqn/seed-N/`.
    pub out: PathBuf,
    /// The logs every run writes besides the DQN's `metrics.jsonl` (the tabular ones in
    /// `q-learning/seed-N/`).
    pub logs: Logs,
    /// Learners and controllers compared beside the two, each in `out/NAME/`.
    pub others: Vec<Other>,
}

/// One trained model, evaluated.
#[derive(Debug, Clone, Serialize)]
pub struct SeedResult {
    pub seed: u64,
    pub solved: bool,
    /// Training episodes and environment steps until the solving criterion was met.
    pub episodes_to_solve: Option<u64>,
    pub env_steps_to_solve: Option<u64>,
    /// Environment steps to solve, or for a run that did not solve all it took (its budget).
    pub env_steps: Option<u64>,
    /// Wall seconds of training (to the solving point when solved, the whole run otherwise).
    pub train_seconds: f64,
    /// The trained model's greedy evaluation (`None` if it could not be trained or loaded).
    pub eval: Option<EvalSummary>,
    pub model: PathBuf,
    pub error: Option<String>,
    /// Return per training episode.
    #[serde(skip)]
    pub episode_returns: Vec<f64>,
}

/// One learner's row of the comparison table.
#[derive(Debug, Clone, Serialize)]
pub struct LearnerSummary {
    pub learner: String,
    pub runs: usize,
    pub solved: usize,
    /// Over the solved runs.
    pub episodes_to_solve: Option<Quartiles>,
    pub env_steps_to_solve: Option<Quartiles>,
    /// Over all runs.
    pub train_seconds: Option<Quartiles>,
    /// Mean return over every evaluation episode of every model (for CartPole, the mean
    /// episode length).
    pub eval_mean: f64,
    /// Standard deviation of the return over every evaluation episode of every model.
    pub eval_std: f64,
    /// Share of all evaluation episodes reaching the step limit.
    pub share_reaching_limit: f64,
    /// Share of all evaluation episodes that succeeded by the task's measure.
    pub share_succeeded: f64,
    /// Standard deviation across seeds of each model's mean return: the variance between runs
    /// the report complained of.
    pub across_seed_std: f64,
    /// Quartiles across seeds of each model's mean return.
    pub model_means: Option<Quartiles>,
    /// The interquartile mean across seeds of each model's mean return, with its 95% interval.
    pub model_means_iqm: Option<Interval>,
    /// Environment steps to solve over all runs, unsolved runs counted at all the steps they
    /// took: quartiles, and the IQM with its 95% interval.
    pub env_steps: Option<Quartiles>,
    pub env_steps_iqm: Option<Interval>,
    pub seeds: Vec<SeedResult>,
}

/// A finished comparison.
#[derive(Debug, Clone, Serialize)]
pub struct CompareReport {
    /// The task's `--env` name.
    pub env: String,
    pub seeds: SeedRange,
    pub threads: usize,
    pub episodes: usize,
    pub eval_seed: u64,
    pub disturbance: Disturbance,
    pub physics: PhysicsChange,
    pub learners: Vec<LearnerSummary>,
    /// The probability that the DQN's model beats Q-learning's on mean evaluation return (one
    /// seed's against another's), with its 95% interval.
    pub dqn_beats_q_learning: Option<Interval>,
    /// The same for each other learner or controller compared, by its label.
    pub dqn_beats_others: Vec<(String, Option<Interval>)>,
    pub wall_seconds: f64,
}

impl CompareSpec {
    /// Checks everything a comparison can check before it writes anything: both configs train
    /// on one task, and the physics changes and disturbance fit it. Returns the task each
    /// learner's models are evaluated on.
    pub fn check(&self) -> Result<(Task, Task), CompareError> {
        if self.q.env.name() != self.dqn.env.name() {
            return Err(CompareError::Tasks {
                q: self.q.env.name(),
                dqn: self.dqn.env.name(),
            });
        }
        let q_task = self.physics.apply(&self.q.env)?;
        let dqn_task = self.physics.apply(&self.dqn.env)?;
        self.disturbance.validate(&q_task)?;
        for other in &self.others {
            let found = match other {
                Other::Evolution(c) => {
                    c.validate()
                        .map_err(crate::learners::evolution::train::EvolutionError::from)?;
                    c.env.name()
                }
                Other::Imitation(c) => {
                    c.validate()
                        .map_err(imitation_train::ImitationError::from)?;
                    imitation_train::load_expert(c)?;
                    c.env.name()
                }
                Other::PolicyGradient(c) => {
                    c.validate().map_err(PgError::from)?;
                    c.env.name()
                }
                Other::Controller { path, .. } => load_model(path)?.task.name(),
            };
            if found != q_task.name() {
                return Err(CompareError::OtherTask {
                    learner: other.label(),
                    found,
                    task: q_task.name(),
                });
            }
        }
        Ok((q_task, dqn_task))
    }
}

/// Trains both learners at every seed, saves the models under `spec.out`, and evaluates them.
/// The spec is checked ([`CompareSpec::check`]) before anything is trained.
pub fn run(
    spec: &CompareSpec,
    on_done: &(dyn Fn(&str, u64) + Sync),
) -> Result<CompareReport, CompareError> {
    let start = std::time::Instant::now();
    let (q_task, dqn_task) = spec.check()?;
    let seeds: Vec<u64> = spec.seeds.seeds().collect();
    let q_dir = spec.out.join(Learner::QLearning.name());
    crate::store::create_dir_all(&q_dir)?;
    let tabular_runs = parallel_map(&seeds, spec.threads, |&seed| {
        let path = q_dir.join(format!("seed-{seed}.json"));
        let outcome = tabular::train(&spec.q, seed, None, |_| {});
        on_done(Learner::QLearning.name(), seed);
        match outcome {
            Ok((mut table, result)) => {
                let eval = eval::evaluate(
                    &mut table,
                    &q_task,
                    &spec.disturbance,
                    spec.episodes,
                    spec.eval_seed,
                );
                let returns = result.episode_returns.clone();
                let mut r = SeedResult {
                    seed,
                    solved: result.solved,
                    episodes_to_solve: result.solved_after_episodes,
                    env_steps_to_solve: result.steps_to_solve(),
                    env_steps: Some(result.steps_to_solve().unwrap_or(result.steps)),
                    train_seconds: result.wall_seconds,
                    eval: Some(eval),
                    model: path.clone(),
                    error: None,
                    episode_returns: returns,
                };
                let logged =
                    tabular::write_logs(&tabular::logs_folder(&path), spec.logs, &spec.q, &result);
                let saved = logged.map_err(|e| e.to_string()).and_then(|_| {
                    QTableFile::new(seed, spec.q.clone(), result, table)
                        .save(&path)
                        .map_err(|e| e.to_string())
                });
                if let Err(e) = saved {
                    r.error = Some(e);
                }
                r
            }
            Err(e) => failed(seed, path, e.to_string()),
        }
    });
    let dqn_dir = spec.out.join(Learner::Dqn.name());
    let options = SeedsOptions {
        threads: spec.threads,
        population: None,
        out: &dqn_dir,
        logs: spec.logs,
        stop: None,
    };
    let summary = train_seeds(&spec.dqn, spec.seeds, &options, &|_, _| {}, &|r| {
        on_done(Learner::Dqn.name(), r.seed)
    })?;
    let dqn_runs: Vec<SeedResult> = summary
        .rows
        .into_iter()
        .map(|row| {
            let best = dqn_dir.join(format!("seed-{}", row.seed)).join("best");
            if let Some(e) = row.error {
                return failed(row.seed, best, e);
            }
            let eval = load_model(&best).map(|mut m| {
                eval::evaluate(
                    m.policy.as_mut(),
                    &dqn_task,
                    &spec.disturbance,
                    spec.episodes,
                    spec.eval_seed,
                )
            });
            let (eval, error) = match eval {
                Ok(e) => (Some(e), None),
                Err(e) => (None, Some(e.to_string())),
            };
            SeedResult {
                seed: row.seed,
                solved: row.solved,
                episodes_to_solve: row.episodes,
                env_steps_to_solve: row.env_steps,
                env_steps: Some(row.env_steps.unwrap_or(spec.dqn.total_timesteps)),
                train_seconds: row.run_wall_seconds,
                eval,
                model: best,
                error,
                episode_returns: row.episode_returns,
            }
        })
        .collect();
    let dqn_means = model_means(&dqn_runs);
    let dqn_beats_q_learning = improvement_interval(&dqn_means, &model_means(&tabular_runs));
    let mut others = Vec::new();
    for other in &spec.others {
        let runs = train_other(spec, other, &dqn_task, &seeds, on_done)?;
        others.push((other.label(), runs));
    }
    let dqn_beats_others = others
        .iter()
        .map(|(label, runs)| {
            (
                label.clone(),
                improvement_interval(&dqn_means, &model_means(runs)),
            )
        })
        .collect();
    let mut learners = vec![
        summarise(Learner::QLearning.label(), tabular_runs),
        summarise(Learner::Dqn.label(), dqn_runs),
    ];
    learners.extend(
        others
            .into_iter()
            .map(|(label, runs)| summarise(&label, runs)),
    );
    Ok(CompareReport {
        dqn_beats_others,
        env: q_task.name().to_string(),
        seeds: spec.seeds,
        threads: spec.threads,
        episodes: spec.episodes,
        eval_seed: spec.eval_seed,
        disturbance: spec.disturbance.clone(),
        physics: spec.physics.clone(),
        dqn_beats_q_learning,
        learners,
        wall_seconds: start.elapsed().as_secs_f64(),
    })
}

/// Trains (or for a controller, loads) another learner at every seed and evaluates its models
/// on the comparison's episodes in `task`.
/// Why one seed of another learner has no model.
#[derive(Debug, thiserror::Error)]
enum SeedFailed {
    #[error(transparent)]
    Folder(#[from] crate::store::WriteError),
    #[error(transparent)]
    Evolution(#[from] crate::learners::evolution::train::EvolutionError),
    #[error(transparent)]
    Imitation(#[from] crate::learners::imitation::train::ImitationError),
    #[error(transparent)]
    PolicyGradient(#[from] PgError),
}

fn train_other(
    spec: &CompareSpec,
    other: &Other,
    task: &Task,
    seeds: &[u64],
    on_done: &(dyn Fn(&str, u64) + Sync),
) -> Result<Vec<SeedResult>, CompareError> {
    let name = other.name();
    let dir = spec.out.join(&name);
    crate::store::create_dir_all(&dir)?;
    let evaluate = |model: &std::path::Path| -> Result<EvalSummary, CheckpointError> {
        let mut m = load_model(model)?;
        Ok(eval::evaluate(
            m.policy.as_mut(),
            task,
            &spec.disturbance,
            spec.episodes,
            spec.eval_seed,
        ))
    };
    let result = |seed: u64,
                  model: PathBuf,
                  solved_at: Option<&crate::learners::dqn::checkpoint::EvalRecord>,
                  budget: u64,
                  wall: f64| {
        let (eval, error) = match evaluate(&model) {
            Ok(e) => (Some(e), None),
            Err(e) => (None, Some(e.to_string())),
        };
        SeedResult {
            seed,
            solved: solved_at.is_some(),
            episodes_to_solve: solved_at.map(|e| e.episodes),
            env_steps_to_solve: solved_at.map(|e| e.env_steps),
            env_steps: Some(solved_at.map_or(budget, |e| e.env_steps)),
            train_seconds: solved_at.map_or(wall, |e| e.wall_seconds),
            eval,
            model,
            error,
            episode_returns: Vec::new(),
        }
    };
    let seed_dir = |seed: u64| dir.join(format!("seed-{seed}"));
    let runs = match other {
        Other::Evolution(config) => parallel_map(seeds, spec.threads, |&seed| {
            let run = dir.join(format!("seed-{seed}"));
            let trained = crate::store::create_dir_all(&run)
                .map_err(SeedFailed::from)
                .and_then(|()| {
                    Ok(evolution::train(
                        config,
                        seed,
                        Some(&run),
                        None,
                        &mut |_| {},
                    )?)
                });
            on_done(&name, seed);
            match trained {
                Ok(r) => result(
                    seed,
                    run.join("best"),
                    r.solved_at.as_ref(),
                    config.total_timesteps,
                    r.wall_seconds,
                ),
                Err(e) => failed(seed, run, e.to_string()),
            }
        }),
        // Imitation and the policy gradients train their seeds as populations (each seed bit
        // for bit what it gets alone), their models evaluated as each seed leaves.
        Other::Imitation(config) => train_in_populations(
            seeds,
            spec.threads,
            None,
            |chunk, leave| {
                let dirs = seed_dirs(&dir, chunk)?;
                imitation_train::train_population(config, chunk, &dirs, &mut |_, _| {}, &mut |r| {
                    let (seed, row) = match r {
                        Ok(r) => (
                            r.seed,
                            result(
                                r.seed,
                                seed_dir(r.seed).join("best"),
                                r.solved_at.as_ref(),
                                (config.labels_per_iteration * config.iterations) as u64,
                                r.wall_seconds,
                            ),
                        ),
                        Err((seed, e)) => (seed, failed(seed, seed_dir(seed), e.to_string())),
                    };
                    leave(seed, row);
                })
            },
            |seed, e: &imitation_train::ImitationError| failed(seed, seed_dir(seed), e.to_string()),
            &|r: &SeedResult| on_done(&name, r.seed),
        ),
        Other::PolicyGradient(config) => train_in_populations(
            seeds,
            spec.threads,
            None,
            |chunk, leave| {
                let dirs = seed_dirs(&dir, chunk)?;
                pg_train::train_population(config, chunk, &dirs, Logs::NONE, None, &mut |r| {
                    let (seed, row) = match r {
                        Ok(r) => (
                            r.seed,
                            result(
                                r.seed,
                                seed_dir(r.seed).join("best"),
                                r.solved_at.as_ref(),
                                config.total_timesteps,
                                r.wall_seconds,
                            ),
                        ),
                        Err((seed, e)) => (seed, failed(seed, seed_dir(seed), e.to_string())),
                    };
                    leave(seed, row);
                })
            },
            |seed, e: &PgError| failed(seed, seed_dir(seed), e.to_string()),
            &|r: &SeedResult| on_done(&name, r.seed),
        ),
        Other::Controller { path, .. } => {
            let mut r = result(seeds[0], path.clone(), None, 0, 0.0);
            // Designed, not trained: it needs no environment steps, and it "solves" the task
            // where its own evaluation reaches the threshold.
            r.solved = r
                .eval
                .as_ref()
                .zip(task.reward_threshold())
                .is_some_and(|(e, t)| e.mean >= t);
            r.env_steps_to_solve = r.solved.then_some(0);
            on_done(&name, seeds[0]);
            vec![r]
        }
    };
    Ok(runs)
}

fn failed(seed: u64, model: PathBuf, error: String) -> SeedResult {
    SeedResult {
        seed,
        solved: false,
        episodes_to_solve: None,
        env_steps_to_solve: None,
        env_steps: None,
        train_seconds: f64::NAN,
        eval: None,
        model,
        error: Some(error),
        episode_returns: Vec::new(),
    }
}

/// Each evaluated model's mean return.
fn model_means(seeds: &[SeedResult]) -> Vec<f64> {
    seeds
        .iter()
        .filter_map(|r| r.eval.as_ref().map(|e| e.mean))
        .collect()
}

fn summarise(learner: &str, seeds: Vec<SeedResult>) -> LearnerSummary {
    let solved: Vec<&SeedResult> = seeds.iter().filter(|r| r.solved).collect();
    let of = |v: Vec<f64>| Quartiles::of(&v);
    let pooled = EvalSummary::pooled(seeds.iter().filter_map(|r| r.eval.as_ref()));
    let means = model_means(&seeds);
    let steps: Vec<f64> = seeds
        .iter()
        .filter_map(|r| r.env_steps.map(|s| s as f64))
        .collect();
    LearnerSummary {
        learner: learner.to_string(),
        runs: seeds.len(),
        solved: solved.len(),
        episodes_to_solve: of(solved
            .iter()
            .filter_map(|r| r.episodes_to_solve.map(|e| e as f64))
            .collect()),
        env_steps_to_solve: of(solved
            .iter()
            .filter_map(|r| r.env_steps_to_solve.map(|e| e as f64))
            .collect()),
        train_seconds: of(seeds
            .iter()
            .map(|r| r.train_seconds)
            .filter(|s| s.is_finite())
            .collect()),
        // With no model evaluated the pooled figures are NaN, not 0.
        eval_mean: pooled.mean,
        eval_std: pooled.std,
        share_reaching_limit: pooled.share_reaching_limit,
        share_succeeded: pooled.share_succeeded,
        across_seed_std: mean_std(&means).1,
        model_means_iqm: iqm_interval(&means),
        model_means: of(means),
        env_steps_iqm: iqm_interval(&steps),
        env_steps: of(steps),
        seeds,
    }
}

/// rliable's views of a comparison's models (each model's mean evaluation return a run of one
/// task): the aggregates with their 95% intervals per learner, and performance profiles with
/// their bands.
#[derive(Debug, Clone, Serialize)]
pub struct AggregateViews {
    /// The optimality gap's threshold: the task's reward threshold, where it has one.
    pub gamma: Option<f64>,
    /// Per learner, each aggregate (mean, median, IQM, and the optimality gap where there is a
    /// threshold) with its interval.
    pub aggregates: Vec<(String, Vec<(Aggregate, Interval)>)>,
    /// What a score is (the profile's x axis).
    pub score: String,
    /// The scores the profiles are taken at.
    pub thresholds: Vec<f64>,
    /// Per learner, the share of its models above each threshold, with its band.
    pub profiles: Vec<(String, Vec<Interval>)>,
}

/// The aggregates (50,000 repetitions) and performance profiles (at 41 returns from the lowest
/// model's mean to the highest, 2,000 repetitions) of a comparison's models.
pub fn aggregate_views(report: &CompareReport, task: &Task) -> AggregateViews {
    let means: Vec<(String, Vec<f64>)> = report
        .learners
        .iter()
        .map(|l| (l.learner.clone(), model_means(&l.seeds)))
        .collect();
    views_of(
        &means,
        task.reward_threshold(),
        "mean evaluation return of a model",
    )
}

/// rliable's views of groups of models' scores (a run of one task each): the aggregates (50,000
/// repetitions; the optimality gap at `gamma`, where given) and performance profiles (at 41
/// scores from the lowest to the highest, 2,000 repetitions). `score` says what a score is.
pub fn views_of(means: &[(String, Vec<f64>)], gamma: Option<f64>, score: &str) -> AggregateViews {
    let mut aggregates = vec![Aggregate::Mean, Aggregate::Median, Aggregate::Iqm];
    if let Some(gamma) = gamma {
        aggregates.push(Aggregate::OptimalityGap { gamma });
    }
    let all = means.iter().flat_map(|(_, m)| m.iter().copied());
    let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let thresholds: Vec<f64> = if lo.is_finite() {
        (0..=40)
            .map(|k| lo + (hi - lo) * f64::from(k) / 40.0)
            .collect()
    } else {
        Vec::new()
    };
    let bootstrap = Bootstrap::default();
    let bands = Bootstrap {
        reps: 2_000,
        ..bootstrap
    };
    let mut views = AggregateViews {
        gamma,
        aggregates: Vec::new(),
        score: score.to_string(),
        thresholds,
        profiles: Vec::new(),
    };
    for (learner, m) in means {
        let Ok(scores) = Scores::single_task(m) else {
            continue;
        };
        let intervals = bootstrap.aggregates(&scores, &aggregates);
        views.aggregates.push((
            learner.clone(),
            aggregates.iter().copied().zip(intervals).collect(),
        ));
        views
            .profiles
            .push((learner.clone(), bands.profile(&scores, &views.thresholds)));
    }
    views
}
