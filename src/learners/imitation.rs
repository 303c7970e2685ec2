//! Imitation learning: a network of the DQN's kind learns to act as an expert does, from the
//! expert's labels of the states it visits. The expert is any model the project loads (a DQN
//! checkpoint, a Q-table, a classical controller).
//!
//! Both methods run in iterations. Each iteration visits `labels_per_iteration` states of the
//! task (episodes one after another, the first seeded from the run's generator), asks the expert
//! for its action in every one (one label each), adds the pairs to the dataset, and trains the
//! network on the whole dataset: `epochs` passes in shuffled minibatches, cross-entropy of the
//! network's outputs (read as logits) against the expert's action, Adam, the network going on
//! from the last iteration's weights. Then the greedy network is evaluated, as `evaluate`
//! would; the best is kept in `best/`, and the run stops once an evaluation reaches the
//! threshold.
//! - **Behaviour cloning** (`bc`): the expert drives every iteration's episodes, so the dataset
//!   holds the states the expert visits.
//! - **DAgger** (Ross, Gordon and Bagnell 2011): the expert drives the first iteration only;
//!   from then on the network drives (its mixing weight beta is 1 in the first iteration and 0
//!   after, the paper's simplest schedule), so the dataset gathers the states the learner
//!   itself reaches, labelled with what the expert would have done there.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module as _;
use burn::nn::loss::CrossEntropyLossConfig;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Int, Tensor, TensorData};
use rand::Rng as _;
use serde::{Deserialize, Serialize};

use crate::eval::Policy;
use crate::eval::disturb::Disturbance;
use crate::learners::dqn::GreedyPolicy;
use crate::learners::dqn::checkpoint::{
    self, Counters, DqnMetadata, EvalRecord, Role, TrainingConfig,
};
use crate::learners::dqn::model::{NetworkError, QNetwork, QNetworkConfig};
use crate::learners::dqn::run_folder::{CONFIG_FILE, METRICS_FILE};
use crate::rng;
use crate::store::{self, CheckpointError, WriteError, write_atomic};
use crate::tasks::{Env, Task, TaskError};

/// Who drives the episodes whose states are labelled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ImitationMethod {
    /// Behaviour cloning: the expert, always.
    Bc,
    /// DAgger: the expert in the first iteration, the network after.
    Dagger,
}

impl ImitationMethod {
    /// Its name in output: `bc` or `dagger`.
    pub fn name(self) -> &'static str {
        match self {
            ImitationMethod::Bc => "bc",
            ImitationMethod::Dagger => "dagger",
        }
    }
}

/// Everything that defines an imitation run except the seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImitationConfig {
    /// The task, as every config's `[env]` table.
    #[serde(with = "crate::tasks::serde_task")]
    pub env: Task,
    /// The network that learns (its `init` draws the start).
    pub network: QNetworkConfig,
    /// `[method]` with `kind = "bc"` or `kind = "dagger"`.
    pub method: ImitationMethod,
    /// The model that labels states: a DQN checkpoint, a Q-table or a controller file (shipped
    /// ones by their `models/...` path), of this task.
    pub expert: PathBuf,
    /// States labelled per iteration.
    pub labels_per_iteration: usize,
    /// Iterations at most.
    pub iterations: usize,
    /// Passes over the dataset after each iteration's labels.
    pub epochs: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// Greedy episodes per evaluation (after every iteration).
    pub eval_episodes: usize,
    /// Stop once an evaluation's mean return reaches this; absent: the task's reward threshold.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eval_threshold: Option<f64>,
    /// Evaluation episode i starts as the reference's reset(seed = eval_seed + i).
    pub eval_seed: u64,
    /// Map each observed value from the task's plausible range onto [-1, 1] first.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub normalize_observations: bool,
}

impl Default for ImitationConfig {
    fn default() -> Self {
        ImitationConfig {
            env: Task::default(),
            network: QNetworkConfig::default(),
            method: ImitationMethod::Dagger,
            expert: PathBuf::from("models/lqr-cartpole.json"),
            labels_per_iteration: 100,
            iterations: 20,
            epochs: 30,
            batch_size: 64,
            learning_rate: 3e-3,
            eval_episodes: 100,
            eval_threshold: None,
            eval_seed: 1_000_000_000,
            normalize_observations: false,
        }
    }
}

/// An imitation config that cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ImitationConfigError {
    #[error(transparent)]
    Task(#[from] TaskError),
    #[error(transparent)]
    Network(#[from] NetworkError),
    #[error("{field} is 0; it must be at least 1")]
    Zero { field: &'static str },
    #[error("learning_rate is {0}; it must be a positive number")]
    LearningRate(f64),
    #[error("labels_per_iteration x iterations is {0}; at most 10,000,000 labels are kept")]
    TooManyLabels(usize),
}

impl ImitationConfig {
    /// Checks every field, naming the first bad one and what is allowed (the expert is checked
    /// when it is loaded).
    pub fn validate(&self) -> Result<(), ImitationConfigError> {
        self.env.validate()?;
        self.network.validate()?;
        for (field, v) in [
            ("labels_per_iteration", self.labels_per_iteration),
            ("iterations", self.iterations),
            ("epochs", self.epochs),
            ("batch_size", self.batch_size),
            ("eval_episodes", self.eval_episodes),
        ] {
            if v == 0 {
                return Err(ImitationConfigError::Zero { field });
            }
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return Err(ImitationConfigError::LearningRate(self.learning_rate));
        }
        let labels = self.labels_per_iteration.saturating_mul(self.iterations);
        if labels > 10_000_000 {
            return Err(ImitationConfigError::TooManyLabels(labels));
        }
        Ok(())
    }

    /// The mean return an evaluation must reach to stop the run, if any.
    pub fn threshold(&self) -> Option<f64> {
        self.eval_threshold.or(self.env.reward_threshold())
    }

    /// The config as TOML that trains the run again.
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }
}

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
    let dir = out.join(role.folder());
    store::create_dir_all(&dir)?;
    let counters = Counters {
        env_steps: record.env_steps,
        gradient_steps: record.gradient_steps,
        episodes: record.episodes,
    };
    let weights = checkpoint::write_weights(&dir, network, counters.env_steps)?;
    let meta = DqnMetadata {
        format: store::DQN_FORMAT.into(),
        format_version: store::FORMAT_VERSION,
        role,
        crate_version: env!("CARGO_PKG_VERSION").into(),
        burn_version: checkpoint::BURN_VERSION.into(),
        network: config.network.clone(),
        config: TrainingConfig::Imitation(config.clone()),
        seed,
        counters,
        evaluation: Some(record.clone()),
        weights,
        tensors: checkpoint::tensor_infos(&config.network, &config.env),
        train_state: None,
    };
    checkpoint::commit(&dir, &meta)?;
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
    let all: Vec<f64> = rows
        .iter()
        .filter(|r| r.error.is_none())
        .map(|r| r.labels_to_solve.unwrap_or(budget) as f64)
        .collect();
    Ok(ImitationSeeds {
        method: config.method.name(),
        expert: config.expert.clone(),
        expert_eval_mean,
        seeds,
        threads,
        solved: solved.len(),
        budget,
        labels: crate::stats::Quartiles::of(&solved),
        labels_all: crate::stats::Quartiles::of(&all),
        labels_iqm: crate::stats::aggregate::iqm_interval(&all),
        total_wall_seconds: start.elapsed().as_secs_f64(),
        rows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped(name: &str) -> ImitationConfig {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("configs")
            .join(name);
        crate::config::load_toml(&path).unwrap()
    }

    #[test]
    fn the_shipped_configs_load_and_dagger_toml_is_the_built_in_default() {
        assert_eq!(shipped("dagger.toml"), ImitationConfig::default());
        let bc = shipped("bc.toml");
        assert_eq!(
            bc,
            ImitationConfig {
                method: ImitationMethod::Bc,
                ..ImitationConfig::default()
            }
        );
    }
}
