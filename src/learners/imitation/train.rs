//! An imitation run: iterations of labelling, aggregating and training until an evaluation
//! reaches the threshold, written to a run folder as a DQN run is (`config.toml`,
//! `metrics.jsonl` with one line per iteration, `best/` and `last/`), and many seeds as
//! populations over the threads.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module as _;
use burn::optim::GradientsParams;
use burn::tensor::activation::log_softmax;
use burn::tensor::{Int, Tensor, TensorData};
use rand::Rng as _;
use serde::Serialize;

use super::{ImitationConfig, ImitationConfigError, ImitationMethod};
use crate::eval::Policy;
use crate::eval::disturb::Disturbance;
use crate::learners::dqn::checkpoint::{
    self, CheckpointInfo, Counters, EvalRecord, Role, TrainingConfig,
};
use crate::learners::dqn::run_folder::{CONFIG_FILE, METRICS_FILE};
use crate::learners::population::Population;
use crate::learners::population::adam::PopulationAdam;
use crate::learners::population::greedy::GreedyPolicy;
use crate::learners::population::network::QNetwork;
use crate::rng;
use crate::store::{CheckpointError, WriteError, write_atomic};
use crate::tasks::Env;

/// Why a run could not go on.
#[derive(Debug, thiserror::Error)]
pub enum ImitationError {
    #[error("invalid imitation config: {0}")]
    Config(#[from] ImitationConfigError),
    #[error("cannot use the expert: {0}")]
    Expert(CheckpointError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// One line of `metrics.jsonl`: an iteration as it ended.
#[derive(Debug, Clone, Serialize)]
pub struct Iteration {
    pub iteration: usize,
    /// Expert labels so far (the dataset's size).
    pub labels: u64,
    /// Whether the expert drove this iteration's episodes.
    pub expert_drove: bool,
    /// Episodes this iteration's states came from (the last may be unfinished).
    pub episodes: u64,
    /// Mean cross-entropy over the last epoch.
    pub loss: f64,
    /// Share of the dataset where the network's greedy action is the expert's.
    pub agreement: f64,
    pub eval_mean: f64,
    pub gradient_steps: u64,
    pub wall_seconds: f64,
}

/// What a run did.
#[derive(Debug, Clone, Serialize)]
pub struct ImitationReport {
    pub seed: u64,
    pub method: &'static str,
    pub expert: PathBuf,
    /// The expert's own evaluation on the same episodes.
    pub expert_eval_mean: f64,
    pub iterations: Vec<Iteration>,
    pub solved: bool,
    /// Labels when an evaluation first reached the threshold.
    pub labels_to_solve: Option<u64>,
    pub solved_at: Option<EvalRecord>,
    pub best: Option<EvalRecord>,
    pub wall_seconds: f64,
}

/// The config's expert, loaded and checked to act in the config's task.
pub fn load_expert(
    config: &ImitationConfig,
) -> Result<crate::learners::LoadedModel, ImitationError> {
    let expert = crate::learners::load_model(&config.expert).map_err(ImitationError::Expert)?;
    expert
        .check_task(&config.env, &config.expert)
        .map_err(ImitationError::Expert)?;
    Ok(expert)
}

/// Trains one seed alone (a population of one); with `out`, writes its run folder there (which
/// must exist and be the run's own). `on_iteration` sees every iteration's line.
pub fn train(
    config: &ImitationConfig,
    seed: u64,
    out: Option<&Path>,
    on_iteration: &mut dyn FnMut(&Iteration),
) -> Result<ImitationReport, ImitationError> {
    let mut result = None;
    train_population(
        config,
        &[seed],
        &[out.map(Path::to_path_buf)],
        &mut |_, line| on_iteration(line),
        &mut |r| result = Some(r),
    )?;
    result
        .expect("the seed leaves before the population ends")
        .map_err(|(_, e)| e)
}

/// One seed of a population as it trains.
struct Member {
    rng: crate::rng::Rng,
    dir: Option<PathBuf>,
    /// Every label so far: the states (row-major) and the expert's actions.
    observations: Vec<f32>,
    labels: Vec<i64>,
    report: ImitationReport,
    metrics: String,
    gradient_steps: u64,
    episodes: u64,
    /// This iteration's: episodes its states came from, the last epoch's loss sum.
    these_episodes: u64,
    loss_sum: f64,
}

/// Trains every seed of `seeds` as one population (their networks stacked, one Adam), seed
/// `seeds[i]` writing its run folder to `dirs[i]` where given (which must exist and be the run's
/// own). Every seed's dataset grows by the same number of labels per iteration, so their
/// minibatches line up; a seed's run depends on its seed alone, not on the population it trains
/// in. `on_iteration` sees each seed's iteration lines, `on_done` each seed's report as it
/// leaves (solved, or at the last iteration).
///
/// # Panics
/// If `dirs` is not one entry per seed.
pub fn train_population(
    config: &ImitationConfig,
    seeds: &[u64],
    dirs: &[Option<PathBuf>],
    on_iteration: &mut dyn FnMut(u64, &Iteration),
    on_done: &mut dyn FnMut(Result<ImitationReport, (u64, ImitationError)>),
) -> Result<(), ImitationError> {
    config.validate()?;
    assert_eq!(seeds.len(), dirs.len(), "a folder (or none) per seed");
    if seeds.is_empty() {
        return Ok(());
    }
    let start = Instant::now();
    let task = &config.env;
    let mut expert = load_expert(config)?;
    let plain = crate::learners::dqn::config::Backend::Flex.device();
    let device = plain.clone().autodiff();
    let expert_eval = crate::eval::evaluate(
        expert.policy.as_mut(),
        task,
        &Disturbance::NONE,
        config.eval_episodes,
        config.eval_seed,
    );
    let mut members = Vec::with_capacity(seeds.len());
    let mut networks = Vec::with_capacity(seeds.len());
    for (&seed, dir) in seeds.iter().zip(dirs) {
        let mut rng = rng::seeded(seed);
        networks.push(config.network.init_for(
            task,
            config.normalize_observations,
            &mut rng,
            &device,
        ));
        if let Some(dir) = dir {
            let text = config.to_toml().expect("a valid config serialises");
            write_atomic(&dir.join(CONFIG_FILE), text.as_bytes())?;
            write_atomic(&dir.join(METRICS_FILE), b"")?;
        }
        members.push(Member {
            rng,
            dir: dir.clone(),
            observations: Vec::new(),
            labels: Vec::new(),
            report: ImitationReport {
                seed,
                method: config.method.name(),
                expert: config.expert.clone(),
                expert_eval_mean: expert_eval.mean,
                iterations: Vec::new(),
                solved: false,
                labels_to_solve: None,
                solved_at: None,
                best: None,
                wall_seconds: 0.0,
            },
            metrics: String::new(),
            gradient_steps: 0,
            episodes: 0,
            these_episodes: 0,
            loss_sum: 0.0,
        });
    }
    let mut population = Population::stack(&networks, &device);
    let mut adam = PopulationAdam::new(ADAM_EPSILON, &population);
    let width = task.obs_dim();
    let threshold = config.threshold();
    for iteration in 0..config.iterations {
        let expert_drives = iteration == 0 || config.method == ImitationMethod::Bc;
        let acting = population.valid();
        for (i, m) in members.iter_mut().enumerate() {
            let mut learner = GreedyPolicy {
                network: acting.network(i),
                device: plain.clone(),
            };
            let mut env = Env::new(task, m.rng.next_u64() >> 32);
            m.these_episodes = 1;
            for _ in 0..config.labels_per_iteration {
                let obs = env.observation();
                let mut action = [0usize];
                expert.policy.act_batch(&obs, &mut action);
                m.observations.extend_from_slice(&obs);
                m.labels.push(action[0] as i64);
                if !expert_drives {
                    learner.act_batch(&obs, &mut action);
                }
                let step = env.step(action[0]).expect("the episode is running");
                if step.done() {
                    env.reset();
                    m.these_episodes += 1;
                }
            }
            m.episodes += m.these_episodes;
            m.loss_sum = 0.0;
        }
        // Training: `epochs` passes over every label so far, each seed's in its own shuffled
        // order, the seeds' minibatches side by side.
        let n = members[0].labels.len();
        let seeds_now = members.len();
        let rates = vec![config.learning_rate; seeds_now];
        let mut batches = 0usize;
        let mut orders: Vec<Vec<usize>> = vec![(0..n).collect(); seeds_now];
        for epoch in 0..config.epochs {
            // Each epoch shuffles the last epoch's order again.
            for (m, order) in members.iter_mut().zip(&mut orders) {
                for i in (1..n).rev() {
                    order.swap(i, rng::below(&mut m.rng, i + 1));
                }
            }
            for start_row in (0..n).step_by(config.batch_size) {
                let rows = config.batch_size.min(n - start_row);
                let mut inputs = Vec::with_capacity(seeds_now * rows * width);
                let mut targets = Vec::with_capacity(seeds_now * rows);
                for (m, order) in members.iter().zip(&orders) {
                    for &r in &order[start_row..start_row + rows] {
                        inputs.extend_from_slice(&m.observations[r * width..(r + 1) * width]);
                        targets.push(m.labels[r]);
                    }
                }
                let input = population.input(inputs, rows, &device);
                let targets = Tensor::<3, Int>::from_data(
                    TensorData::new(targets, [seeds_now, rows, 1]),
                    &device,
                );
                // Each seed's mean cross-entropy of its logits against the expert's actions;
                // their sum's gradient is every seed's own.
                let per_seed = log_softmax(population.forward(input), 2)
                    .gather(2, targets)
                    .reshape([seeds_now, rows])
                    .mean_dim(1)
                    .neg();
                if epoch + 1 == config.epochs {
                    let losses = floats(per_seed.clone().detach());
                    for (m, loss) in members.iter_mut().zip(losses) {
                        m.loss_sum += f64::from(loss);
                    }
                    batches += 1;
                }
                let mut grads = GradientsParams::from_grads(per_seed.sum().backward(), &population);
                population = adam.step_each(&rates, population, &mut grads);
                for m in &mut members {
                    m.gradient_steps += 1;
                }
            }
        }
        let valid = population.valid();
        let last = iteration + 1 == config.iterations;
        let mut keep = Vec::new();
        let mut left = Vec::new();
        for (i, m) in members.iter_mut().enumerate() {
            let network = valid.network(i);
            let line = end_iteration(
                config,
                &plain,
                start,
                threshold,
                m,
                network,
                IterationEnd {
                    iteration,
                    expert_drives,
                    batches,
                    last,
                },
            );
            match line {
                Ok(line) => {
                    on_iteration(m.report.seed, &line);
                    m.report.iterations.push(line);
                    if m.report.solved || last {
                        left.push(Ok(i));
                    } else {
                        keep.push(i);
                    }
                }
                Err(e) => left.push(Err((i, e))),
            }
        }
        if left.is_empty() {
            continue;
        }
        let mut taken: Vec<Option<Member>> = members.drain(..).map(Some).collect();
        for outcome in left {
            let (i, result) = match outcome {
                Ok(i) => (i, Ok(())),
                Err((i, e)) => (i, Err(e)),
            };
            let mut m = taken[i].take().expect("a seed leaves once");
            m.report.wall_seconds = start.elapsed().as_secs_f64();
            let seed = m.report.seed;
            on_done(result.map(|()| m.report).map_err(|e| (seed, e)));
        }
        members = taken.into_iter().flatten().collect();
        if members.is_empty() {
            break;
        }
        adam = adam.select(&keep, population.len());
        population = population.select(&keep, &device);
    }
    Ok(())
}

/// Burn's default Adam epsilon, the optimizer imitation has always used.
const ADAM_EPSILON: f32 = 1e-5;

fn floats<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .try_into_vec::<f32>()
        .expect("the network computes in f32")
}

/// Where an iteration stands as a seed's part of it ends.
#[derive(Debug, Clone, Copy)]
struct IterationEnd {
    iteration: usize,
    expert_drives: bool,
    /// Minibatches in the last epoch.
    batches: usize,
    last: bool,
}

/// A seed's end of an iteration: its agreement with the expert, its evaluation, `best/` when it
/// improves, `metrics.jsonl`, `last/` when it leaves; its iteration's line.
fn end_iteration(
    config: &ImitationConfig,
    plain: &burn::tensor::Device,
    start: Instant,
    threshold: Option<f64>,
    m: &mut Member,
    network: QNetwork,
    at: IterationEnd,
) -> Result<Iteration, ImitationError> {
    let n = m.labels.len();
    let mut greedy = GreedyPolicy {
        network,
        device: plain.clone(),
    };
    let mut chosen = vec![0usize; n];
    greedy.act_batch(&m.observations, &mut chosen);
    let agreement = chosen
        .iter()
        .zip(&m.labels)
        .filter(|(a, l)| **a as i64 == **l)
        .count() as f64
        / n as f64;
    let summary = crate::eval::evaluate(
        &mut greedy,
        &config.env,
        &Disturbance::NONE,
        config.eval_episodes,
        config.eval_seed,
    );
    let counters = Counters {
        env_steps: n as u64,
        gradient_steps: m.gradient_steps,
        episodes: m.episodes,
    };
    let record = EvalRecord::new(counters, start.elapsed().as_secs_f64(), &summary);
    let seed = m.report.seed;
    if m.report.best.as_ref().is_none_or(|b| record.mean > b.mean) {
        m.report.best = Some(record.clone());
        if let Some(out) = &m.dir {
            save(out, Role::Best, config, seed, &greedy.network, &record)?;
        }
    }
    if threshold.is_some_and(|t| record.mean >= t) && !m.report.solved {
        m.report.solved = true;
        m.report.labels_to_solve = Some(n as u64);
        m.report.solved_at = Some(record.clone());
    }
    let line = Iteration {
        iteration: at.iteration + 1,
        labels: n as u64,
        expert_drove: at.expert_drives,
        episodes: m.these_episodes,
        loss: m.loss_sum / at.batches.max(1) as f64,
        agreement,
        eval_mean: record.mean,
        gradient_steps: m.gradient_steps,
        wall_seconds: start.elapsed().as_secs_f64(),
    };
    if let Some(out) = &m.dir {
        m.metrics
            .push_str(&serde_json::to_string(&line).expect("an iteration serialises"));
        m.metrics.push('\n');
        write_atomic(&out.join(METRICS_FILE), m.metrics.as_bytes())?;
        if m.report.solved || at.last {
            save(out, Role::Last, config, seed, &greedy.network, &record)?;
        }
    }
    Ok(line)
}

/// Writes `out/best/` or `out/last/`: a DQN-format checkpoint whose config is the run's.
fn save(
    out: &Path,
    role: Role,
    config: &ImitationConfig,
    seed: u64,
    network: &QNetwork,
    record: &EvalRecord,
) -> Result<(), ImitationError> {
    let info = CheckpointInfo::evaluated(
        role,
        TrainingConfig::Imitation(config.clone()),
        seed,
        record,
    );
    checkpoint::save(&out.join(role.folder()), network, info)?;
    Ok(())
}

/// One seed of a multi-seed run.
#[derive(Debug, Clone, Serialize)]
pub struct ImitationRow {
    pub seed: u64,
    pub solved: bool,
    pub labels_to_solve: Option<u64>,
    pub best_mean: Option<f64>,
    pub wall_seconds: Option<f64>,
    /// Why the run failed, if it did.
    pub error: Option<String>,
}

impl ImitationRow {
    fn of(seed: u64, result: Result<&ImitationReport, &ImitationError>) -> ImitationRow {
        match result {
            Ok(r) => ImitationRow {
                seed,
                solved: r.solved,
                labels_to_solve: r.labels_to_solve,
                best_mean: r.best.as_ref().map(|e| e.mean),
                wall_seconds: Some(r.wall_seconds),
                error: None,
            },
            Err(e) => ImitationRow {
                seed,
                solved: false,
                labels_to_solve: None,
                best_mean: None,
                wall_seconds: None,
                error: Some(e.to_string()),
            },
        }
    }
}

/// Many seeds of one config.
#[derive(Debug, Clone, Serialize)]
pub struct ImitationSeeds {
    pub method: &'static str,
    pub expert: PathBuf,
    /// The expert's own evaluation mean (the same episodes as every seed's).
    pub expert_eval_mean: Option<f64>,
    pub seeds: crate::stats::SeedRange,
    pub threads: usize,
    pub rows: Vec<ImitationRow>,
    pub solved: usize,
    /// The labels a run may use, at which seeds that did not solve are counted.
    pub budget: u64,
    /// Over the solved seeds.
    pub labels: Option<crate::stats::Quartiles>,
    /// Over every seed that ran, unsolved ones at the budget: quartiles and IQM [95% CI].
    pub labels_all: Option<crate::stats::Quartiles>,
    pub labels_iqm: Option<crate::stats::aggregate::Interval>,
    pub total_wall_seconds: f64,
}

/// Trains every seed, seed `N` writing `out/seed-N/` (made here), in populations of consecutive
/// seeds on `threads` threads: populations of `population` seeds, or by default one per thread
/// (the options are the DQN's). A seed's results do not depend on its population. `on_done` sees
/// every seed's row as it leaves (called from the training threads).
pub fn train_seeds(
    config: &ImitationConfig,
    seeds: crate::stats::SeedRange,
    threads: usize,
    population: Option<usize>,
    out: &Path,
    on_done: &(dyn Fn(&ImitationRow) + Sync),
) -> Result<ImitationSeeds, ImitationError> {
    config.validate()?;
    load_expert(config)?;
    let start = Instant::now();
    let list: Vec<u64> = seeds.seeds().collect();
    let threads = threads.clamp(1, list.len().max(1));
    let expert_eval_mean = std::sync::OnceLock::new();
    let rows = crate::learners::population::train_in_populations(
        &list,
        threads,
        population,
        |chunk, leave| {
            let dirs = crate::learners::population::seed_dirs(out, chunk)?;
            train_population(config, chunk, &dirs, &mut |_, _| {}, &mut |r| match &r {
                Ok(report) => {
                    // Every seed's run measures the expert on the same episodes.
                    expert_eval_mean.get_or_init(|| report.expert_eval_mean);
                    leave(report.seed, ImitationRow::of(report.seed, Ok(report)));
                }
                Err((seed, e)) => leave(*seed, ImitationRow::of(*seed, Err(e))),
            })
        },
        |seed, e| ImitationRow::of(seed, Err(e)),
        on_done,
    );
    let budget = (config.labels_per_iteration * config.iterations) as u64;
    let solved: Vec<f64> = rows
        .iter()
        .filter_map(|r| r.labels_to_solve.map(|v| v as f64))
        .collect();
    let (labels_all, labels_iqm) = crate::stats::to_solve(
        rows.iter()
            .filter(|r| r.error.is_none())
            .map(|r| r.labels_to_solve),
        budget,
    );
    Ok(ImitationSeeds {
        method: config.method.name(),
        expert: config.expert.clone(),
        expert_eval_mean: expert_eval_mean.get().copied(),
        seeds,
        threads,
        solved: solved.len(),
        budget,
        labels: crate::stats::Quartiles::of(&solved),
        labels_all,
        labels_iqm,
        total_wall_seconds: start.elapsed().as_secs_f64(),
        rows,
    })
}
