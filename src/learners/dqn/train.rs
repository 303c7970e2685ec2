//! The DQN training loop, top to bottom: seed, environment, Q-network and target, optimizer,
//! replay buffer, then one loop over environment steps.
//!
//! Per step: pick an epsilon-greedy action, step the environment, store the transition. Every
//! `train_frequency` steps after `learning_starts`: `gradient_steps` minibatch updates of the
//! TD loss, with targets from the target network computed without autodiff; every
//! `target_update_interval` steps the target moves towards the online network by `tau` (as in
//! CleanRL and Stable-Baselines3, both counted in environment steps); episodes cut by the
//! time limit bootstrap from their next state, only termination stops bootstrapping. Every
//! `eval_interval` steps: a greedy evaluation on seeds kept apart from training, the best
//! checkpoint kept, and a stop once the mean reaches `eval_threshold`.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use burn::module::Module;
use burn::nn::loss::{HuberLossConfig, MseLoss, Reduction};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::store::ModuleRecord;
use burn::tensor::{Bytes, Device, Int, Tensor, TensorData};
use rand::RngExt as _;
use serde::{Deserialize, Serialize};

use super::checkpoint::{self, Counters, DqnMetadata, EvalRecord};
use super::config::{DqnConfig, Loss, ScheduleUnit};
use super::model::QNetwork;
use super::replay::{Batch, ReplayBuffer, Transition};
use super::{GreedyPolicy, greedy_actions};
use crate::eval;
use crate::rng::{self, Rng};
use crate::stats::{Quartiles, SeedRange, parallel_map};
use crate::store::{CheckpointError, write_atomic};
use crate::tasks::{Env, Episode, cartpole};

/// A run that could not go on.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("invalid DQN config: {0}")]
    Config(String),
    #[error(
        "the loss became {loss} at gradient step {gradient_steps} (environment step {env_steps}); \
         training stopped and the last checkpoint was left as it was. Lower learning_rate or set max_grad_norm"
    )]
    NonFiniteLoss {
        loss: f32,
        gradient_steps: u64,
        env_steps: u64,
    },
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("cannot resume from '{path}': {reason}")]
    Resume { path: PathBuf, reason: String },
}

/// Where a run writes and what may stop it.
#[derive(Debug, Default)]
pub struct TrainOptions<'a> {
    /// Checkpoint folder (`best/`, `last/`, `metrics.jsonl`); nothing is written without one.
    pub out: Option<PathBuf>,
    /// Set to stop cleanly: the last checkpoint is saved and the run returns.
    pub stop: Option<&'a AtomicBool>,
}

/// What the progress display sees after every episode.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Progress {
    pub env_steps: u64,
    pub total_timesteps: u64,
    pub episodes: u64,
    pub episode_return: f64,
    /// Mean return of the last (up to) 20 episodes.
    pub recent_mean_return: f64,
    pub epsilon: f64,
    /// Mean loss since the previous episode ended (NaN before learning starts).
    pub loss: f64,
    pub steps_per_sec: f64,
    /// The last evaluation's mean, if any.
    pub last_eval_mean: Option<f64>,
}

/// How a run ended.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainReport {
    pub seed: u64,
    /// An evaluation reached the threshold.
    pub solved: bool,
    /// The evaluation that reached it.
    pub solved_at: Option<EvalRecord>,
    /// The best evaluation.
    pub best: Option<EvalRecord>,
    pub evaluations: Vec<EvalRecord>,
    pub counters: Counters,
    pub wall_seconds: f64,
    /// Environment steps per second over the whole run (evaluation included).
    pub steps_per_sec: f64,
    /// Stopped by the stop flag (Ctrl-C) rather than by solving or the budget.
    pub interrupted: bool,
    /// The checkpoint folder, if one was written.
    pub out: Option<PathBuf>,
}

/// Everything that changes during a run: what a `last` checkpoint saves to resume exactly.
struct Run {
    online: QNetwork,
    target: QNetwork,
    optimizer: ModuleOptimizer,
    replay: ReplayBuffer,
    env: Env,
    rng: Rng,
    progress: Saved,
}

/// The counters and histories of a run, as saved in `state-*/progress.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Saved {
    seed: u64,
    counters: Counters,
    episode_return: f64,
    recent_returns: Vec<f64>,
    evaluations: Vec<EvalRecord>,
    best: Option<EvalRecord>,
    solved_at: Option<EvalRecord>,
    /// Wall seconds spent before this process (for resumed runs).
    wall_seconds_before: f64,
}

/// `state-*/progress.json`: the counters with the environment and the generator. A CartPole
/// environment is saved under `env` as builds before there were other tasks saved it (so
/// either build resumes the other's CartPole runs); any other task's under `task_env`.
#[derive(Serialize, Deserialize)]
struct ProgressFile {
    progress: Saved,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    env: Option<Episode<cartpole::Params>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    task_env: Option<Env>,
    rng: Rng,
}

impl ProgressFile {
    fn new(progress: Saved, env: &Env, rng: Rng) -> ProgressFile {
        let (env, task_env) = match env {
            Env::CartPole(e) => (Some(e.clone()), None),
            other => (None, Some(other.clone())),
        };
        ProgressFile {
            progress,
            env,
            task_env,
            rng,
        }
    }

    fn env(self) -> Result<(Saved, Env, Rng), String> {
        let env = match (self.env, self.task_env) {
            (Some(e), None) => Env::CartPole(e),
            (None, Some(e)) => e,
            _ => return Err("it must hold exactly one of `env` and `task_env`".into()),
        };
        Ok((self.progress, env, self.rng))
    }
}

const RECENT: usize = 20;

/// Trains a DQN. See the module documentation for the loop.
pub fn train(
    config: &DqnConfig,
    seed: u64,
    options: &TrainOptions,
    on_episode: &mut dyn FnMut(&Progress),
) -> Result<TrainReport, TrainError> {
    config.validate().map_err(TrainError::Config)?;
    let plain = config.backend.device();
    let device = plain.clone().autodiff();
    let mut rng = rng::seeded(seed);
    let inputs = config.env.obs_dim();
    let online = config.init_network(&mut rng, &device);
    let run = Run {
        target: online.valid(),
        online,
        optimizer: optimizer(config),
        replay: ReplayBuffer::new(config.buffer_size, inputs),
        env: Env::new(&config.env, seed),
        rng,
        progress: Saved::start(seed),
    };
    if let Some(out) = &options.out {
        start_out(out)?;
    }
    run_loop(config, run, &plain, &device, options, on_episode)
}

/// The `last` checkpoint folder of the run in `dir` (a training output folder or its `last/`),
/// or why there is none yet and what to do instead.
fn last_checkpoint(dir: &Path) -> Result<PathBuf, TrainError> {
    let last = if dir.join("last").is_dir() || !dir.join(checkpoint::METADATA_FILE).exists() {
        dir.join("last")
    } else {
        dir.to_path_buf()
    };
    if last.join(checkpoint::METADATA_FILE).is_file() {
        return Ok(last);
    }
    let started = dir.join("metrics.jsonl").is_file() || dir.join("best").is_dir();
    let reason = if started {
        // The best checkpoint, if any, knows the run's config and so its checkpoint interval.
        let interval = checkpoint::read_metadata(&dir.join("best").join(checkpoint::METADATA_FILE))
            .map(|m| format!("every {} environment steps", m.config.checkpoint_interval))
            .unwrap_or_else(|_| "every checkpoint_interval environment steps".into());
        format!(
            "the run there stopped before its first resumable checkpoint: last/ is written {interval}, on Ctrl-C and at the end of a run; \
             train it again from the start with the same config and seed (the same run results): cartpole train-dqn --out {} --overwrite",
            dir.display()
        )
    } else {
        "it holds no training run (no last/checkpoint.json); give the --out folder of a train-dqn run"
            .into()
    };
    Err(TrainError::Resume {
        path: dir.to_path_buf(),
        reason,
    })
}

/// The `last` checkpoint of the run in `dir`: its folder, its metadata and its training-state
/// folder.
fn last_state(dir: &Path) -> Result<(PathBuf, DqnMetadata, PathBuf), TrainError> {
    let last = last_checkpoint(dir)?;
    let meta = checkpoint::read_metadata(&last.join(checkpoint::METADATA_FILE))?;
    let state = meta.train_state.clone().ok_or_else(|| TrainError::Resume {
        path: last.clone(),
        reason: "this checkpoint holds no training state".into(),
    })?;
    let state = last.join(state);
    Ok((last, meta, state))
}

/// A training-state folder's `progress.json`, or why it cannot be read.
fn read_progress(state: &Path) -> Result<ProgressFile, String> {
    let bytes = std::fs::read(state.join("progress.json"))
        .map_err(|e| format!("reading progress.json: {e}"))?;
    serde_json::from_slice(&bytes).map_err(|e| format!("progress.json: {e}"))
}

/// Resumes a run from the `last` checkpoint in `dir` (a training output folder or `dir/last`).
/// `total_timesteps`, if given, is the run's new environment-step budget, which must exceed the
/// steps done; everything else continues as saved.
pub fn resume(
    dir: &Path,
    total_timesteps: Option<u64>,
    options: &TrainOptions,
    on_episode: &mut dyn FnMut(&Progress),
) -> Result<(DqnConfig, TrainReport), TrainError> {
    let (last, meta, state) = last_state(dir)?;
    let resume_err = |reason: String| TrainError::Resume {
        path: last.clone(),
        reason,
    };
    let mut config = meta.config.clone();
    if let Some(budget) = total_timesteps {
        let done = meta.counters.env_steps;
        if budget <= done {
            return Err(resume_err(format!(
                "--total-timesteps {budget} is not more than the {done} environment steps done already; give a larger budget"
            )));
        }
        config.total_timesteps = budget;
    }
    config.validate().map_err(TrainError::Config)?;
    let plain = config.backend.device();
    let device = plain.clone().autodiff();
    let read = |name: &str| {
        std::fs::read(state.join(name)).map_err(|e| resume_err(format!("reading {name}: {e}")))
    };
    let record = |name: &str| {
        ModuleRecord::from_bytes(Bytes::from_bytes_vec(read(name)?))
            .map_err(|e| resume_err(format!("{name}: {e}")))
    };
    // The network is made only for metadata whose weights file is as large as it says.
    let weights = last.join(&meta.weights.file);
    match std::fs::metadata(&weights) {
        Ok(m) if m.len() == meta.weights.bytes => {}
        _ => {
            return Err(resume_err(format!(
                "its weights file {} is missing or not the {} bytes checkpoint.json says",
                meta.weights.file, meta.weights.bytes
            )));
        }
    }
    let skeleton = config.init_network(&mut rng::seeded(0), &device);
    let online = skeleton
        .clone()
        .try_load_record(record("online.bpk")?)
        .map_err(|e| resume_err(format!("online.bpk: {e}")))?;
    let target = skeleton
        .valid()
        .try_load_record(record("target.bpk")?)
        .map_err(|e| resume_err(format!("target.bpk: {e}")))?;
    let optimizer = optimizer(&config)
        .from_bytes(Bytes::from_bytes_vec(read("optimizer.bpk")?))
        .map_err(|e| resume_err(format!("optimizer.bpk: {e}")))?;
    let replay = ReplayBuffer::read_from(
        &mut read("replay.bin")?.as_slice(),
        config.buffer_size,
        config.env.obs_dim(),
    )
    .map_err(|e| resume_err(format!("replay.bin: {e}")))?;
    let file = read_progress(&state).map_err(resume_err)?;
    let (progress, env, rng) = file
        .env()
        .map_err(|e| resume_err(format!("progress.json: {e}")))?;
    if env.task() != config.env {
        return Err(resume_err(
            "progress.json's environment is not the config's task".into(),
        ));
    }
    if let (Some(_), Some(solved)) = (total_timesteps, &progress.solved_at) {
        return Err(resume_err(format!(
            "the run solved at environment step {} and a run stops when it solves; there is no budget to extend",
            solved.env_steps
        )));
    }
    if progress.counters != meta.counters {
        return Err(resume_err(
            "progress.json and checkpoint.json disagree on the counters".into(),
        ));
    }
    let run = Run {
        online,
        target,
        optimizer,
        replay,
        env,
        rng,
        progress,
    };
    if let Some(out) = &options.out {
        prepare_out(out)?;
        trim_metrics(out, run.progress.counters.episodes)?;
    }
    let report = run_loop(&config, run, &plain, &device, options, on_episode)?;
    Ok((config, report))
}

/// Every evaluation of the run in `dir` so far, from its `last` checkpoint's training state.
pub fn evaluations_of(dir: &Path) -> Result<Vec<EvalRecord>, TrainError> {
    let (_, _, state) = last_state(dir)?;
    let file = read_progress(&state).map_err(|reason| CheckpointError::Corrupt {
        path: state.clone(),
        reason,
    })?;
    Ok(file.progress.evaluations)
}

fn optimizer(config: &DqnConfig) -> ModuleOptimizer {
    let clip = config
        .max_grad_norm
        .map(|n| burn::grad_clipping::GradientClippingConfig::Norm(n as f32));
    AdamConfig::new()
        .with_epsilon(config.adam_epsilon as f32)
        .with_grad_clipping(clip)
        .init()
}

impl Saved {
    fn start(seed: u64) -> Saved {
        Saved {
            seed,
            counters: Counters {
                env_steps: 0,
                gradient_steps: 0,
                episodes: 0,
            },
            episode_return: 0.0,
            recent_returns: Vec::new(),
            evaluations: Vec::new(),
            best: None,
            solved_at: None,
            wall_seconds_before: 0.0,
        }
    }
}

fn run_loop(
    config: &DqnConfig,
    mut run: Run,
    plain: &Device,
    device: &Device,
    options: &TrainOptions,
    on_episode: &mut dyn FnMut(&Progress),
) -> Result<TrainReport, TrainError> {
    let start = Instant::now();
    let started_at_step = run.progress.counters.env_steps;
    let wall = |p: &Saved| p.wall_seconds_before + start.elapsed().as_secs_f64();
    let mut batch = Batch::default();
    let mut policy = run.online.valid();
    let mut observation = run.env.observation();
    let actions = config.env.actions();
    let threshold = config.solved_threshold();
    let mut losses = (0.0f64, 0u32);
    let mut metrics = match &options.out {
        Some(out) => Some(open_metrics(out)?),
        None => None,
    };
    let mut interrupted = false;
    let mut action = [0usize];

    while run.progress.counters.env_steps < config.total_timesteps
        && run.progress.solved_at.is_none()
    {
        if options.stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
            interrupted = true;
            break;
        }
        let c = run.progress.counters;
        // 1. Act epsilon-greedily.
        let epsilon = config.exploration.value(match config.exploration_unit {
            ScheduleUnit::Step => c.env_steps,
            ScheduleUnit::Episode => c.episodes,
        });
        action[0] = if run.rng.random::<f64>() < epsilon {
            rng::below(&mut run.rng, actions)
        } else {
            greedy_actions(&policy, &observation, plain, &mut action);
            action[0]
        };
        // 2. Step and remember.
        let result = run
            .env
            .step(action[0])
            .expect("the episode is reset as soon as it ends");
        let next = run.env.observation();
        run.replay.push(&Transition {
            observation: &observation,
            action: action[0],
            reward: result.reward as f32,
            next_observation: &next,
            terminated: result.terminated,
            truncated: result.truncated,
        });
        observation = next;
        run.progress.counters.env_steps += 1;
        run.progress.episode_return += result.reward;
        let step = run.progress.counters.env_steps;

        // 3. Learn.
        if step > config.learning_starts && step.is_multiple_of(config.train_frequency) {
            for _ in 0..config.gradient_steps {
                let loss = learn(config, &mut run, &mut batch, plain, device)?;
                losses = (losses.0 + f64::from(loss), losses.1 + 1);
            }
            policy = run.online.valid();
        }
        if step.is_multiple_of(config.target_update_interval) {
            run.target = if config.tau >= 1.0 {
                run.online.valid()
            } else {
                let target = std::mem::replace(&mut run.target, policy.clone());
                target.soft_update(&run.online, config.tau)
            };
        }

        // 4. Episode bookkeeping.
        if result.done() {
            let p = &mut run.progress;
            p.counters.episodes += 1;
            p.recent_returns.push(p.episode_return);
            if p.recent_returns.len() > RECENT {
                p.recent_returns.remove(0);
            }
            let progress = Progress {
                env_steps: step,
                total_timesteps: config.total_timesteps,
                episodes: p.counters.episodes,
                episode_return: p.episode_return,
                recent_mean_return: p.recent_returns.iter().sum::<f64>()
                    / p.recent_returns.len() as f64,
                epsilon,
                loss: if losses.1 == 0 {
                    f64::NAN
                } else {
                    losses.0 / f64::from(losses.1)
                },
                steps_per_sec: (step - started_at_step) as f64
                    / start.elapsed().as_secs_f64().max(1e-9),
                last_eval_mean: p.evaluations.last().map(|e| e.mean),
            };
            if let Some(m) = metrics.as_mut() {
                write_metrics_line(m, &progress)?;
            }
            on_episode(&progress);
            losses = (0.0, 0);
            p.episode_return = 0.0;
            run.env.reset();
            observation = run.env.observation();
        }

        // 5. Evaluate, keep the best, stop when solved.
        if config.eval_interval > 0 && step.is_multiple_of(config.eval_interval) {
            let seconds = wall(&run.progress);
            evaluate_and_keep(config, threshold, &mut run, plain, options, seconds)?;
        }
        if let Some(out) = &options.out
            && config.checkpoint_interval > 0
            && step.is_multiple_of(config.checkpoint_interval)
        {
            save_last(out, config, &run, wall(&run.progress))?;
        }
    }
    let needs_final_eval = run
        .progress
        .evaluations
        .last()
        .is_none_or(|e| e.env_steps != run.progress.counters.env_steps);
    if !interrupted && needs_final_eval && run.progress.solved_at.is_none() {
        let seconds = wall(&run.progress);
        evaluate_and_keep(config, threshold, &mut run, plain, options, seconds)?;
    }
    let seconds = wall(&run.progress);
    if let Some(out) = &options.out {
        save_last(out, config, &run, seconds)?;
    }
    let p = run.progress;
    Ok(TrainReport {
        seed: p.seed,
        solved: p.solved_at.is_some(),
        solved_at: p.solved_at,
        best: p.best,
        evaluations: p.evaluations,
        counters: p.counters,
        wall_seconds: seconds,
        steps_per_sec: (p.counters.env_steps - started_at_step) as f64
            / start.elapsed().as_secs_f64().max(1e-9),
        interrupted,
        out: options.out.clone(),
    })
}

/// One gradient step on a sampled minibatch; returns the loss.
fn learn(
    config: &DqnConfig,
    run: &mut Run,
    batch: &mut Batch,
    plain: &Device,
    device: &Device,
) -> Result<f32, TrainError> {
    let n = config.batch_size;
    run.replay
        .sample(&mut run.rng, n, config.n_step, config.gamma, batch);
    let observations = run
        .online
        .input(std::mem::take(&mut batch.observations), n, device);
    let actions = Tensor::<2, Int>::from_data(
        TensorData::new(std::mem::take(&mut batch.actions), [n, 1]),
        device,
    );
    let next = run
        .target
        .input(std::mem::take(&mut batch.next_observations), n, plain);
    let rewards = Tensor::<2>::from_data(
        TensorData::new(std::mem::take(&mut batch.rewards), [n, 1]),
        plain,
    );
    let continues = Tensor::<2>::from_data(
        TensorData::new(std::mem::take(&mut batch.continues), [n, 1]),
        plain,
    );

    // Targets, without autodiff: r + gamma * (1 - terminated) * Q_target(s', a*); with n-step
    // returns r is the discounted sum of up to n rewards and the bootstrap is discounted by
    // gamma^(m - 1) more (a factor left out for n = 1, so one-step targets keep their bits).
    let next_q = run.target.forward(next.clone());
    let next_value = if config.double_dqn {
        let best = run.online.valid().forward(next).argmax(1);
        next_q.gather(1, best)
    } else {
        next_q.max_dim(1)
    };
    let mut bootstrap = next_value.mul(continues).mul_scalar(config.gamma);
    if !batch.extra_discounts.is_empty() {
        let extra = Tensor::<2>::from_data(
            TensorData::new(std::mem::take(&mut batch.extra_discounts), [n, 1]),
            plain,
        );
        bootstrap = bootstrap.mul(extra);
    }
    let targets = rewards.add(bootstrap);

    let q_taken = run.online.forward(observations).gather(1, actions);
    let loss = match config.loss {
        Loss::Mse => MseLoss::new().forward(q_taken, targets.autodiff(), Reduction::Mean),
        Loss::Huber => {
            HuberLossConfig::new(1.0)
                .init()
                .forward(q_taken, targets.autodiff(), Reduction::Mean)
        }
    };
    let value = loss.clone().into_scalar::<f32>();
    let c = &mut run.progress.counters;
    if !value.is_finite() {
        return Err(TrainError::NonFiniteLoss {
            loss: value,
            gradient_steps: c.gradient_steps,
            env_steps: c.env_steps,
        });
    }
    let grads = GradientsParams::from_grads(loss.backward(), &run.online);
    let online = std::mem::replace(&mut run.online, run.target.clone());
    run.online = run.optimizer.step(config.learning_rate, online, grads);
    c.gradient_steps += 1;
    Ok(value)
}

fn evaluate_and_keep(
    config: &DqnConfig,
    threshold: Option<f64>,
    run: &mut Run,
    plain: &Device,
    options: &TrainOptions,
    wall_seconds: f64,
) -> Result<(), TrainError> {
    let mut policy = GreedyPolicy {
        network: run.online.valid(),
        device: plain.clone(),
    };
    let summary = eval::evaluate(
        &mut policy,
        &config.env,
        &eval::disturb::Disturbance::NONE,
        config.eval_episodes,
        config.eval_seed,
    );
    let record = EvalRecord::new(run.progress.counters, wall_seconds, &summary);
    let p = &mut run.progress;
    p.evaluations.push(record.clone());
    if p.best.as_ref().is_none_or(|b| record.mean > b.mean) {
        p.best = Some(record.clone());
        if let Some(out) = &options.out {
            save_checkpoint(&out.join("best"), "best", config, &policy.network, p, None)?;
        }
    }
    if threshold.is_some_and(|t| record.mean >= t) {
        p.solved_at = Some(record);
    }
    Ok(())
}

fn save_checkpoint(
    dir: &Path,
    role: &str,
    config: &DqnConfig,
    network: &QNetwork,
    p: &Saved,
    train_state: Option<String>,
) -> Result<(), TrainError> {
    std::fs::create_dir_all(dir).map_err(|source| CheckpointError::Write {
        path: dir.to_path_buf(),
        source,
    })?;
    let weights = checkpoint::write_weights(dir, network, p.counters.env_steps)?;
    let evaluation = if role == "best" {
        p.best.clone()
    } else {
        p.evaluations.last().cloned()
    };
    let meta = DqnMetadata {
        format: crate::store::DQN_FORMAT.into(),
        format_version: crate::store::FORMAT_VERSION,
        role: role.into(),
        crate_version: env!("CARGO_PKG_VERSION").into(),
        burn_version: checkpoint::BURN_VERSION.into(),
        network: config.network.clone(),
        config: config.clone(),
        seed: p.seed,
        counters: p.counters,
        evaluation,
        weights,
        tensors: checkpoint::tensor_infos(&config.network, &config.env),
        train_state,
    };
    checkpoint::commit(dir, &meta)?;
    Ok(())
}

/// Writes `last/`: the weights, the training state, then `checkpoint.json`.
fn save_last(
    out: &Path,
    config: &DqnConfig,
    run: &Run,
    wall_seconds: f64,
) -> Result<(), TrainError> {
    let dir = out.join("last");
    let state_name = format!("state-{:09}", run.progress.counters.env_steps);
    let state = dir.join(&state_name);
    let werr = |path: &Path| {
        let path = path.to_path_buf();
        move |source| CheckpointError::Write { path, source }
    };
    let fresh = !state.exists();
    std::fs::create_dir_all(&state).map_err(werr(&state))?;
    let saved = write_last(&dir, &state, state_name, config, run, wall_seconds);
    if saved.is_err() && fresh {
        // A full or failing disk: the previous checkpoint stays as it was and what was
        // written of this one goes, so it takes no space.
        let _ = std::fs::remove_dir_all(&state);
    }
    saved
}

/// The files of [`save_last`], into its new state folder.
fn write_last(
    dir: &Path,
    state: &Path,
    state_name: String,
    config: &DqnConfig,
    run: &Run,
    wall_seconds: f64,
) -> Result<(), TrainError> {
    let record = |net: &QNetwork| {
        net.clone()
            .into_record()
            .into_bytes()
            .expect("an in-memory burnpack always encodes")
    };
    write_atomic(&state.join("online.bpk"), &record(&run.online))?;
    write_atomic(&state.join("target.bpk"), &record(&run.target))?;
    let optimizer = run
        .optimizer
        .into_bytes()
        .expect("an in-memory burnpack always encodes");
    write_atomic(&state.join("optimizer.bpk"), &optimizer)?;
    let mut replay = Vec::with_capacity(run.replay.len() * (8 * run.replay.width() + 7) + 40);
    run.replay
        .write_to(&mut replay)
        .expect("writing to memory cannot fail");
    write_atomic(&state.join("replay.bin"), &replay)?;
    let mut progress = run.progress.clone();
    progress.wall_seconds_before = wall_seconds;
    let file = ProgressFile::new(progress, &run.env, run.rng.clone());
    let progress = serde_json::to_vec(&file).expect("progress always serialises");
    write_atomic(&state.join("progress.json"), &progress)?;
    save_checkpoint(
        dir,
        "last",
        config,
        &run.online.valid(),
        &run.progress,
        Some(state_name),
    )
}

fn prepare_out(out: &Path) -> Result<(), TrainError> {
    std::fs::create_dir_all(out).map_err(|source| CheckpointError::Write {
        path: out.to_path_buf(),
        source,
    })?;
    Ok(())
}

/// Prepares the folder of a new run: what an earlier run left there (its checkpoints and
/// metrics) is removed, so the two never mix. Callers refuse a folder with results unless
/// asked to replace them (`store::output`).
fn start_out(out: &Path) -> Result<(), TrainError> {
    prepare_out(out)?;
    let gone = |r: std::io::Result<()>, path: PathBuf| match r {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(CheckpointError::Write { path, source: e })
        }
        _ => Ok(()),
    };
    for sub in ["best", "last"] {
        let path = out.join(sub);
        gone(std::fs::remove_dir_all(&path), path)?;
    }
    let metrics = out.join("metrics.jsonl");
    gone(std::fs::remove_file(&metrics), metrics)?;
    Ok(())
}

fn open_metrics(out: &Path) -> Result<std::io::BufWriter<std::fs::File>, TrainError> {
    let path = out.join("metrics.jsonl");
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .map_err(|source| CheckpointError::Write {
            path: path.clone(),
            source,
        })?;
    Ok(std::io::BufWriter::new(file))
}

fn write_metrics_line(
    out: &mut std::io::BufWriter<std::fs::File>,
    p: &Progress,
) -> Result<(), TrainError> {
    let line = serde_json::to_string(p).expect("progress always serialises");
    writeln!(out, "{line}")
        .and_then(|_| out.flush())
        .map_err(|source| {
            CheckpointError::Write {
                path: PathBuf::from("metrics.jsonl"),
                source,
            }
            .into()
        })
}

/// Keeps the first `episodes` lines of `metrics.jsonl` (those the resumed checkpoint had seen).
fn trim_metrics(out: &Path, episodes: u64) -> Result<(), TrainError> {
    let path = out.join("metrics.jsonl");
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(());
    };
    let kept: String = text
        .lines()
        .take(episodes as usize)
        .map(|l| format!("{l}\n"))
        .collect();
    write_atomic(&path, kept.as_bytes())?;
    Ok(())
}

/// One seed of a multi-seed run.
#[derive(Debug, Clone, Serialize)]
pub struct SeedRow {
    pub seed: u64,
    pub solved: bool,
    /// Environment steps, gradient steps and wall seconds at the solving evaluation.
    pub env_steps: Option<u64>,
    pub gradient_steps: Option<u64>,
    pub wall_seconds: Option<f64>,
    /// Training episodes finished by the solving evaluation.
    pub episodes: Option<u64>,
    /// Wall seconds of the whole run (to the solving evaluation when solved).
    pub run_wall_seconds: f64,
    pub best_mean: Option<f64>,
    /// Why the run failed, if it did.
    pub error: Option<String>,
    /// The return of every training episode (for learning curves; not printed).
    #[serde(skip)]
    pub episode_returns: Vec<f64>,
}

/// Many seeds of one configuration.
#[derive(Debug, Clone, Serialize)]
pub struct SeedsSummary {
    pub seeds: SeedRange,
    pub threads: usize,
    pub rows: Vec<SeedRow>,
    pub solved: usize,
    pub share_solved: f64,
    /// Over the solved seeds.
    pub env_steps: Option<Quartiles>,
    pub wall_seconds: Option<Quartiles>,
    pub gradient_steps: Option<Quartiles>,
    pub total_wall_seconds: f64,
}

/// Trains every seed in parallel on `threads` threads, each writing to `out/seed-N`.
pub fn train_seeds(
    config: &DqnConfig,
    seeds: SeedRange,
    threads: usize,
    out: &Path,
    on_done: &(dyn Fn(&SeedRow) + Sync),
) -> Result<SeedsSummary, TrainError> {
    config.validate().map_err(TrainError::Config)?;
    let start = Instant::now();
    let list: Vec<u64> = seeds.seeds().collect();
    let rows = parallel_map(&list, threads, |&seed| {
        let options = TrainOptions {
            out: Some(out.join(format!("seed-{seed}"))),
            stop: None,
        };
        let mut returns = Vec::new();
        let result = train(config, seed, &options, &mut |p| {
            returns.push(p.episode_return)
        });
        let row = match result {
            Ok(r) => SeedRow {
                seed,
                solved: r.solved,
                env_steps: r.solved_at.as_ref().map(|e| e.env_steps),
                gradient_steps: r.solved_at.as_ref().map(|e| e.gradient_steps),
                wall_seconds: r.solved_at.as_ref().map(|e| e.wall_seconds),
                episodes: r.solved_at.as_ref().map(|e| e.episodes),
                run_wall_seconds: r
                    .solved_at
                    .as_ref()
                    .map_or(r.wall_seconds, |e| e.wall_seconds),
                best_mean: r.best.as_ref().map(|e| e.mean),
                error: None,
                episode_returns: returns,
            },
            Err(e) => SeedRow {
                seed,
                solved: false,
                env_steps: None,
                gradient_steps: None,
                wall_seconds: None,
                episodes: None,
                run_wall_seconds: f64::NAN,
                best_mean: None,
                error: Some(e.to_string()),
                episode_returns: returns,
            },
        };
        on_done(&row);
        row
    });
    let solved: Vec<&SeedRow> = rows.iter().filter(|r| r.solved).collect();
    let q = |f: &dyn Fn(&SeedRow) -> Option<f64>| {
        Quartiles::of(&solved.iter().filter_map(|r| f(r)).collect::<Vec<_>>())
    };
    Ok(SeedsSummary {
        seeds,
        threads,
        solved: solved.len(),
        share_solved: solved.len() as f64 / rows.len().max(1) as f64,
        env_steps: q(&|r| r.env_steps.map(|v| v as f64)),
        wall_seconds: q(&|r| r.wall_seconds),
        gradient_steps: q(&|r| r.gradient_steps.map(|v| v as f64)),
        total_wall_seconds: start.elapsed().as_secs_f64(),
        rows,
    })
}

impl SeedsSummary {
    /// Per-seed rows, then the share solved with medians and interquartile ranges.
    pub fn markdown(&self) -> String {
        let mut out = String::from(
            "| seed | solved | env steps | gradient steps | wall s | best eval mean |\n|---:|---|---:|---:|---:|---:|\n",
        );
        let opt = |v: Option<String>| v.unwrap_or_else(|| "-".into());
        for r in &self.rows {
            out.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} |\n",
                r.seed,
                if r.solved {
                    "yes"
                } else if r.error.is_some() {
                    "error"
                } else {
                    "no"
                },
                opt(r.env_steps.map(|v| v.to_string())),
                opt(r.gradient_steps.map(|v| v.to_string())),
                opt(r.wall_seconds.map(|v| format!("{v:.2}"))),
                opt(r.best_mean.map(|v| format!("{v:.1}"))),
            ));
        }
        let iqr = Quartiles::iqr;
        out.push_str(&format!(
            "\nsolved {}/{} seeds; median [IQR] over solved seeds: env steps {}, gradient steps {}, wall s {}; {} threads, {:.1} s in all\n",
            self.solved,
            self.rows.len(),
            iqr(self.env_steps, 0),
            iqr(self.gradient_steps, 0),
            iqr(self.wall_seconds, 2),
            self.threads,
            self.total_wall_seconds
        ));
        for r in self.rows.iter().filter(|r| r.error.is_some()) {
            out.push_str(&format!(
                "seed {}: {}\n",
                r.seed,
                r.error.as_deref().unwrap_or_default()
            ));
        }
        out
    }
}

/// Timings of the training loop's two hot operations, measured through the loop's own code.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct StepTimings {
    /// Microseconds per gradient step (sample, targets, loss, backward, Adam, target update).
    pub gradient_step_us: f64,
    /// Microseconds per greedy action for one observation.
    pub greedy_action_us: f64,
}

/// Times `iters` gradient steps and `iters` greedy actions for `config` (its network, batch
/// size, backend and update rules) on a replay buffer filled with random transitions.
pub fn time_steps(config: &DqnConfig, iters: u32) -> Result<StepTimings, TrainError> {
    config.validate().map_err(TrainError::Config)?;
    let plain = config.backend.device();
    let device = plain.clone().autodiff();
    let mut rng = rng::seeded(0);
    let (inputs, outputs) = (config.env.obs_dim(), config.env.actions());
    let online = config.init_network(&mut rng, &device);
    let mut run = Run {
        target: online.valid(),
        online,
        optimizer: optimizer(config),
        replay: ReplayBuffer::new(config.buffer_size.min(10_000), inputs),
        env: Env::new(&config.env, 0),
        rng: rng::seeded(1),
        progress: Saved::start(0),
    };
    for _ in 0..run.replay.capacity() {
        let a = rng::below(&mut rng, outputs);
        let before = run.env.observation();
        let r = run.env.step(a).expect("reset after every finished episode");
        run.replay.push(&Transition {
            observation: &before,
            action: a,
            reward: r.reward as f32,
            next_observation: &run.env.observation(),
            terminated: r.terminated,
            truncated: r.truncated,
        });
        if r.done() {
            run.env.reset();
        }
    }
    let mut batch = Batch::default();
    for _ in 0..10 {
        learn(config, &mut run, &mut batch, &plain, &device)?;
    }
    let start = Instant::now();
    for _ in 0..iters {
        learn(config, &mut run, &mut batch, &plain, &device)?;
    }
    let gradient_step_us = start.elapsed().as_secs_f64() * 1e6 / f64::from(iters);
    let policy = run.online.valid();
    let observation = run.env.observation();
    let mut action = [0usize];
    let start = Instant::now();
    for _ in 0..iters {
        greedy_actions(&policy, &observation, &plain, &mut action);
    }
    let greedy_action_us = start.elapsed().as_secs_f64() * 1e6 / f64::from(iters);
    Ok(StepTimings {
        gradient_step_us,
        greedy_action_us,
    })
}
