//! An imitation run: iterations of labelling, aggregating and training until an evaluation
//! reaches the threshold, written to a run folder as a DQN run is (`config.toml`,
//! `metrics.jsonl` with one line per iteration, `best/` and `last/`), and many seeds over the
//! threads.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module as _;
use burn::nn::loss::CrossEntropyLossConfig;
use burn::optim::{AdamConfig, GradientsParams};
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
use crate::learners::population::greedy::GreedyPolicy;
use crate::learners::population::network::QNetwork;
use crate::rng;
use crate::store::{self, CheckpointError, WriteError, write_atomic};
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

/// Trains one seed; with `out`, writes its run folder there (which must exist and be the
/// run's own). `on_iteration` sees every iteration's line.
pub fn train(
    config: &ImitationConfig,
    seed: u64,
    out: Option<&Path>,
    on_iteration: &mut dyn FnMut(&Iteration),
) -> Result<ImitationReport, ImitationError> {
    config.validate()?;
    let start = Instant::now();
    let task = &config.env;
    let mut expert = load_expert(config)?;
    let plain = crate::learners::dqn::config::Backend::Flex.device();
    let device = plain.clone().autodiff();
    let mut rng = rng::seeded(seed);
    let mut network =
        config
            .network
            .init_for(task, config.normalize_observations, &mut rng, &device);
    let mut adam = AdamConfig::new().init();
    let loss_fn = CrossEntropyLossConfig::new().init(&device);
    let width = task.obs_dim();
    let expert_eval = crate::eval::evaluate(
        expert.policy.as_mut(),
        task,
        &Disturbance::NONE,
        config.eval_episodes,
        config.eval_seed,
    );
    if let Some(out) = out {
        let text = config.to_toml().expect("a valid config serialises");
        write_atomic(&out.join(CONFIG_FILE), text.as_bytes())?;
        write_atomic(&out.join(METRICS_FILE), b"")?;
    }
    let mut observations: Vec<f32> = Vec::new();
    let mut labels: Vec<i64> = Vec::new();
    let mut report = ImitationReport {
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
    };
    let mut metrics = String::new();
    let mut gradient_steps = 0u64;
    let mut episodes = 0u64;
    let threshold = config.threshold();
    for iteration in 0..config.iterations {
        let expert_drives = iteration == 0 || config.method == ImitationMethod::Bc;
        let mut learner = GreedyPolicy {
            network: network.valid(),
            device: plain.clone(),
        };
        let mut env = Env::new(task, rng.next_u64() >> 32);
        let mut these_episodes = 1u64;
        for _ in 0..config.labels_per_iteration {
            let obs = env.observation();
            let mut action = [0usize];
            expert.policy.act_batch(&obs, &mut action);
            observations.extend_from_slice(&obs);
            labels.push(action[0] as i64);
            if !expert_drives {
                learner.act_batch(&obs, &mut action);
            }
            let step = env.step(action[0]).expect("the episode is running");
            if step.done() {
                env.reset();
                these_episodes += 1;
            }
        }
        episodes += these_episodes;
        // Training: `epochs` shuffled passes over every label so far.
        let n = labels.len();
        let mut order: Vec<usize> = (0..n).collect();
        let mut loss_sum = 0.0;
        let mut batches = 0usize;
        for epoch in 0..config.epochs {
            for i in (1..n).rev() {
                order.swap(i, rng::below(&mut rng, i + 1));
            }
            for chunk in order.chunks(config.batch_size) {
                let rows: Vec<f32> = chunk
                    .iter()
                    .flat_map(|&i| observations[i * width..(i + 1) * width].iter().copied())
                    .collect();
                let targets: Vec<i64> = chunk.iter().map(|&i| labels[i]).collect();
                let input = network.input(rows, chunk.len(), &device);
                let targets =
                    Tensor::<1, Int>::from_data(TensorData::new(targets, [chunk.len()]), &device);
                let loss = loss_fn.forward(network.forward(input), targets);
                if epoch + 1 == config.epochs {
                    loss_sum += f64::from(loss.clone().into_scalar::<f32>());
                    batches += 1;
                }
                let grads = GradientsParams::from_grads(loss.backward(), &network);
                network = adam.step(config.learning_rate, network, grads);
                gradient_steps += 1;
            }
        }
        let valid = network.valid();
        let mut greedy = GreedyPolicy {
            network: valid.clone(),
            device: plain.clone(),
        };
        let mut chosen = vec![0usize; n];
        greedy.act_batch(&observations, &mut chosen);
        let agreement = chosen
            .iter()
            .zip(&labels)
            .filter(|(a, l)| **a as i64 == **l)
            .count() as f64
            / n as f64;
        let summary = crate::eval::evaluate(
            &mut greedy,
            task,
            &Disturbance::NONE,
            config.eval_episodes,
            config.eval_seed,
        );
        let counters = Counters {
            env_steps: n as u64,
            gradient_steps,
            episodes,
        };
        let record = EvalRecord::new(counters, start.elapsed().as_secs_f64(), &summary);
        if report.best.as_ref().is_none_or(|b| record.mean > b.mean) {
            report.best = Some(record.clone());
            if let Some(out) = out {
                save(out, Role::Best, config, seed, &valid, &record)?;
            }
        }
        let solved_now = threshold.is_some_and(|t| record.mean >= t);
        if solved_now && !report.solved {
            report.solved = true;
            report.labels_to_solve = Some(n as u64);
            report.solved_at = Some(record.clone());
        }
        let line = Iteration {
            iteration: iteration + 1,
            labels: n as u64,
            expert_drove: expert_drives,
            episodes: these_episodes,
            loss: loss_sum / batches.max(1) as f64,
            agreement,
            eval_mean: record.mean,
            gradient_steps,
            wall_seconds: start.elapsed().as_secs_f64(),
        };
        on_iteration(&line);
        if let Some(out) = out {
            metrics.push_str(&serde_json::to_string(&line).expect("an iteration serialises"));
            metrics.push('\n');
            write_atomic(&out.join(METRICS_FILE), metrics.as_bytes())?;
        }
        report.iterations.push(line);
        let last = iteration + 1 == config.iterations;
        if (report.solved || last)
            && let Some(out) = out
        {
            save(out, Role::Last, config, seed, &valid, &record)?;
        }
        if report.solved {
            break;
        }
    }
    report.wall_seconds = start.elapsed().as_secs_f64();
    Ok(report)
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

/// Trains every seed on `threads` threads, seed `N` writing `out/seed-N/` (made here).
pub fn train_seeds(
    config: &ImitationConfig,
    seeds: crate::stats::SeedRange,
    threads: usize,
    out: &Path,
    on_done: &(dyn Fn(&ImitationRow) + Sync),
) -> Result<ImitationSeeds, ImitationError> {
    config.validate()?;
    load_expert(config)?;
    let start = Instant::now();
    let list: Vec<u64> = seeds.seeds().collect();
    let threads = threads.clamp(1, list.len().max(1));
    let results = crate::stats::parallel_map(&list, threads, |&seed| {
        let dir = out.join(format!("seed-{seed}"));
        let result = store::create_dir_all(&dir)
            .map_err(ImitationError::from)
            .and_then(|()| train(config, seed, Some(&dir), &mut |_| {}));
        let row = match &result {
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
        };
        on_done(&row);
        (row, result.ok().map(|r| r.expert_eval_mean))
    });
    let expert_eval_mean = results.iter().find_map(|(_, m)| *m);
    let rows: Vec<ImitationRow> = results.into_iter().map(|(r, _)| r).collect();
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
        expert_eval_mean,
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
