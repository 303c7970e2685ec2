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
//!
//! The loop runs a population of seeds ([`Population`]) in lockstep: every seed takes its
//! environment step, the greedy ones through one batched forward pass, and every gradient step
//! is one for all of them. A single run is a population of one.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use burn::module::Module;
use burn::nn::loss::{HuberLossConfig, MseLoss};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::store::ModuleRecord;
use burn::tensor::{Bytes, Device, Int, Tensor, TensorData};
use rand::RngExt as _;
use serde::{Deserialize, Serialize};

use super::checkpoint::{self, Counters, DqnMetadata, EvalRecord};
use super::config::{DqnConfig, Loss, ScheduleUnit};
use super::model::QNetwork;
use super::population::{Population, select_optimizer, split_optimizer, stack_optimizer};
use super::replay::{Batch, ReplayBuffer, Transition};
use super::{GreedyPolicy, greedy_population_actions};
use crate::eval;
use crate::rng::{self, Rng};
use crate::stats::{Quartiles, SeedRange, parallel_map};
use crate::store::{CheckpointError, write_atomic};
use crate::tasks::{Env, Episode, Obs, cartpole};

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
    /// A population's stacked state could not be cut per seed (never expected), or an error
    /// that ended several of its seeds at once, by its message.
    #[error("{0}")]
    Population(String),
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

/// One seed of a population in training: everything of its run but the networks and the
/// optimizer, which the population holds for all its seeds.
struct Lane {
    env: Env,
    rng: Rng,
    replay: ReplayBuffer,
    progress: Saved,
    observation: Obs,
    /// Loss sum and count since the lane's last episode ended.
    losses: (f64, u32),
    /// Where the seed's checkpoints and metrics go, if anywhere.
    out: Option<PathBuf>,
    metrics: Option<std::io::BufWriter<std::fs::File>>,
    /// Environment steps done before this process (a resumed run's).
    started_at_step: u64,
    /// The seed's place in the caller's list.
    index: usize,
    /// This step's epsilon, exploring action (None: greedy) and whether its episode ended.
    epsilon: f64,
    action: Option<usize>,
    episode_done: bool,
}

/// A population in training: the networks of its running seeds stacked (seed axis first, in the
/// order of `lanes`), one optimizer for all of them, and the lanes.
struct Pop {
    online: Population,
    target: Population,
    optimizer: ModuleOptimizer,
    lanes: Vec<Lane>,
}

/// One seed's networks and Adam state, cut out of its population in the single network's format.
struct SeedState {
    online: QNetwork,
    target: QNetwork,
    optimizer: Bytes,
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

/// Trains a DQN: a population of one seed. See the module documentation for the loop.
pub fn train(
    config: &DqnConfig,
    seed: u64,
    options: &TrainOptions,
    on_episode: &mut dyn FnMut(&Progress),
) -> Result<TrainReport, TrainError> {
    let mut results = train_population(
        config,
        &[seed],
        &|_| options.out.clone(),
        options.stop,
        &mut |_, p| on_episode(p),
        &mut |_, _| {},
    )?;
    results.pop().expect("one seed, one result")
}

/// Trains `seeds` as one population (see [`Population`]): every seed exactly as it would train
/// alone, its checkpoints in `out(seed)`. `on_episode(i, p)` sees the episodes of `seeds[i]`,
/// `on_done(i, r)` its result as soon as it has one (seeds stop at their solving evaluation);
/// the results come back in the order of `seeds`.
pub fn train_population(
    config: &DqnConfig,
    seeds: &[u64],
    out: &dyn Fn(u64) -> Option<PathBuf>,
    stop: Option<&AtomicBool>,
    on_episode: &mut dyn FnMut(usize, &Progress),
    on_done: &mut dyn FnMut(usize, &Result<TrainReport, TrainError>),
) -> Result<Vec<Result<TrainReport, TrainError>>, TrainError> {
    config.validate().map_err(TrainError::Config)?;
    let plain = config.backend.device();
    let device = plain.clone().autodiff();
    let inputs = config.env.obs_dim();
    let mut networks = Vec::with_capacity(seeds.len());
    let mut lanes = Vec::with_capacity(seeds.len());
    for (index, &seed) in seeds.iter().enumerate() {
        let mut rng = rng::seeded(seed);
        networks.push(config.init_network(&mut rng, &device));
        let out = out(seed);
        if let Some(out) = &out {
            start_out(out)?;
        }
        lanes.push(Lane::new(
            Env::new(&config.env, seed),
            rng,
            ReplayBuffer::new(config.buffer_size, inputs),
            Saved::start(seed),
            out,
            index,
        )?);
    }
    let online = Population::stack(&networks, &device);
    let pop = Pop {
        target: online.valid(),
        online,
        optimizer: optimizer(config),
        lanes,
    };
    Ok(run_population(
        config,
        pop,
        seeds.len(),
        &plain,
        &device,
        stop,
        on_episode,
        on_done,
    ))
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
    let online = Population::stack(&[online], &device);
    let target = Population::stack(&[target], &plain);
    let adam = stack_optimizer(vec![Bytes::from_bytes_vec(read("optimizer.bpk")?)], &online)
        .map_err(|e| resume_err(format!("optimizer.bpk: {e}")))?;
    let optimizer = optimizer(&config)
        .from_bytes(adam)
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
    if let Some(out) = &options.out {
        prepare_out(out)?;
        trim_metrics(out, progress.counters.episodes)?;
    }
    let lane = Lane::new(env, rng, replay, progress, options.out.clone(), 0)?;
    let pop = Pop {
        online,
        target,
        optimizer,
        lanes: vec![lane],
    };
    let mut results = run_population(
        &config,
        pop,
        1,
        &plain,
        &device,
        options.stop,
        &mut |_, p| on_episode(p),
        &mut |_, _| {},
    );
    let report = results.pop().expect("one seed, one result")?;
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

/// Adam over a population's stacked parameters. Gradient clipping (`max_grad_norm`) is not
/// Burn's, which would take one norm over all seeds at once: `learn` clips each seed's slice.
fn optimizer(config: &DqnConfig) -> ModuleOptimizer {
    AdamConfig::new()
        .with_epsilon(config.adam_epsilon as f32)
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

impl Lane {
    fn new(
        env: Env,
        rng: Rng,
        replay: ReplayBuffer,
        progress: Saved,
        out: Option<PathBuf>,
        index: usize,
    ) -> Result<Lane, TrainError> {
        let metrics = match &out {
            Some(out) => Some(open_metrics(out)?),
            None => None,
        };
        Ok(Lane {
            observation: env.observation(),
            started_at_step: progress.counters.env_steps,
            env,
            rng,
            replay,
            progress,
            losses: (0.0, 0),
            out,
            metrics,
            index,
            epsilon: 0.0,
            action: None,
            episode_done: false,
        })
    }

    /// Whether the lane trains on: budget left and not solved.
    fn running(&self, config: &DqnConfig) -> bool {
        self.progress.counters.env_steps < config.total_timesteps
            && self.progress.solved_at.is_none()
    }
}

impl Pop {
    /// Every lane's networks and Adam state in the single network's format.
    fn seed_states(&mut self, plain: &Device) -> Result<Vec<SeedState>, TrainError> {
        let online = self.online.networks(plain);
        let target = self.target.networks(plain);
        let adam = self
            .optimizer
            .into_bytes()
            .expect("an in-memory burnpack always encodes");
        let adam = split_optimizer(adam, &self.online, &online).map_err(|e| {
            TrainError::Population(format!("splitting a population's optimizer state: {e}"))
        })?;
        Ok(online
            .into_iter()
            .zip(target)
            .zip(adam)
            .map(|((online, target), optimizer)| SeedState {
                online,
                target,
                optimizer,
            })
            .collect())
    }

    /// Keeps the lanes at `keep` (in order), their networks and their Adam state; the others
    /// leave the population.
    fn keep(
        &mut self,
        keep: &[usize],
        config: &DqnConfig,
        plain: &Device,
        device: &Device,
    ) -> Result<(), TrainError> {
        let adam = self
            .optimizer
            .into_bytes()
            .expect("an in-memory burnpack always encodes");
        let online = self.online.select(keep, device);
        let adam = select_optimizer(adam, &self.online, keep, &online).map_err(|e| {
            TrainError::Population(format!(
                "selecting from a population's optimizer state: {e}"
            ))
        })?;
        self.optimizer = optimizer(config).from_bytes(adam).map_err(|e| {
            TrainError::Population(format!("reloading a population's optimizer state: {e}"))
        })?;
        self.target = self.target.select(keep, plain);
        self.online = online;
        let mut lanes: Vec<Option<Lane>> = self.lanes.drain(..).map(Some).collect();
        self.lanes = keep
            .iter()
            .map(|&i| lanes[i].take().expect("each lane kept once"))
            .collect();
        Ok(())
    }
}

/// A seed's result as it leaves the population.
type Outcome = Result<TrainReport, TrainError>;

/// The population's loop: one environment step of every running seed per pass, one batched
/// gradient step for all of them, and each seed's own bookkeeping, evaluations, checkpoints and
/// stop. Seeds that finish leave the population at once (their result reported through
/// `on_done`); the rest go on with their networks and optimizer state cut out unchanged.
#[allow(clippy::too_many_arguments)]
fn run_population(
    config: &DqnConfig,
    mut pop: Pop,
    seeds: usize,
    plain: &Device,
    device: &Device,
    stop: Option<&AtomicBool>,
    on_episode: &mut dyn FnMut(usize, &Progress),
    on_done: &mut dyn FnMut(usize, &Outcome),
) -> Vec<Outcome> {
    let start = Instant::now();
    let wall = |p: &Saved| p.wall_seconds_before + start.elapsed().as_secs_f64();
    let mut results: Vec<Option<Outcome>> = (0..seeds).map(|_| None).collect();
    let mut finish = |lane: &Lane, result: Outcome| {
        on_done(lane.index, &result);
        results[lane.index] = Some(result);
    };
    let report = |lane: &Lane, interrupted: bool, seconds: f64| {
        let p = &lane.progress;
        TrainReport {
            seed: p.seed,
            solved: p.solved_at.is_some(),
            solved_at: p.solved_at.clone(),
            best: p.best.clone(),
            evaluations: p.evaluations.clone(),
            counters: p.counters,
            wall_seconds: seconds,
            steps_per_sec: (p.counters.env_steps - lane.started_at_step) as f64
                / start.elapsed().as_secs_f64().max(1e-9),
            interrupted,
            out: lane.out.clone(),
        }
    };
    let actions = config.env.actions();
    let threshold = config.solved_threshold();
    let mut batch = Batch::default();
    let mut policy = pop.online.valid();
    let mut observations = Vec::new();
    let mut best = Vec::new();
    let mut interrupted = false;

    loop {
        // Seeds that end now: solved at the last evaluation, out of budget, or all of them when
        // stopped.
        let ending: Vec<usize> = (0..pop.lanes.len())
            .filter(|&i| interrupted || !pop.lanes[i].running(config))
            .collect();
        if !ending.is_empty() {
            let ended = end_lanes(
                config,
                threshold,
                &mut pop,
                &ending,
                interrupted,
                plain,
                &wall,
                &report,
            );
            if !remove_lanes(&mut pop, ended, config, plain, device, &mut finish) {
                break;
            }
            policy = pop.online.valid();
        }
        if stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
            interrupted = true;
            continue;
        }
        let step = pop.lanes[0].progress.counters.env_steps + 1;
        // 1. Act epsilon-greedily: each seed draws from its own generator; the greedy actions
        // of the seeds that need one come from one batched forward pass.
        let mut any_greedy = false;
        for lane in &mut pop.lanes {
            let c = lane.progress.counters;
            lane.epsilon = config.exploration.value(match config.exploration_unit {
                ScheduleUnit::Step => c.env_steps,
                ScheduleUnit::Episode => c.episodes,
            });
            lane.action = if lane.rng.random::<f64>() < lane.epsilon {
                Some(rng::below(&mut lane.rng, actions))
            } else {
                any_greedy = true;
                None
            };
        }
        if any_greedy {
            observations.clear();
            for lane in &pop.lanes {
                observations.extend_from_slice(&lane.observation);
            }
            best.resize(pop.lanes.len(), 0);
            greedy_population_actions(&policy, &observations, plain, &mut best);
            for (lane, &b) in pop.lanes.iter_mut().zip(&best) {
                lane.action.get_or_insert(b);
            }
        }
        // 2. Step and remember.
        for lane in &mut pop.lanes {
            let action = lane.action.expect("every lane chose an action above");
            let result = lane
                .env
                .step(action)
                .expect("the episode is reset as soon as it ends");
            let next = lane.env.observation();
            lane.replay.push(&Transition {
                observation: &lane.observation,
                action,
                reward: result.reward as f32,
                next_observation: &next,
                terminated: result.terminated,
                truncated: result.truncated,
            });
            lane.observation = next;
            lane.progress.counters.env_steps += 1;
            lane.progress.episode_return += result.reward;
            lane.episode_done = result.done();
        }

        // 3. Learn: one gradient step of the whole population at a time. A seed whose loss is
        // not finite stops there, its last checkpoint as it was; the others take the rest of
        // the round's steps without it.
        if step > config.learning_starts && step.is_multiple_of(config.train_frequency) {
            for _ in 0..config.gradient_steps {
                let losses = learn(config, &mut pop, &mut batch, plain, device);
                let mut failed = Vec::new();
                for (i, (lane, &loss)) in pop.lanes.iter_mut().zip(&losses).enumerate() {
                    let c = &mut lane.progress.counters;
                    if loss.is_finite() {
                        c.gradient_steps += 1;
                        lane.losses = (lane.losses.0 + f64::from(loss), lane.losses.1 + 1);
                    } else {
                        failed.push((
                            i,
                            Err(TrainError::NonFiniteLoss {
                                loss,
                                gradient_steps: c.gradient_steps,
                                env_steps: c.env_steps,
                            }),
                        ));
                    }
                }
                if !remove_lanes(&mut pop, failed, config, plain, device, &mut finish) {
                    break;
                }
            }
            if pop.lanes.is_empty() {
                break;
            }
            policy = pop.online.valid();
        }
        if step.is_multiple_of(config.target_update_interval) {
            pop.target = if config.tau >= 1.0 {
                pop.online.valid()
            } else {
                let target = std::mem::replace(&mut pop.target, policy.clone());
                target.soft_update(&pop.online, config.tau)
            };
        }

        // 4. Episode bookkeeping, seed by seed.
        let mut failed = Vec::new();
        for (i, lane) in pop.lanes.iter_mut().enumerate() {
            if !lane.episode_done {
                continue;
            }
            let p = &mut lane.progress;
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
                epsilon: lane.epsilon,
                loss: if lane.losses.1 == 0 {
                    f64::NAN
                } else {
                    lane.losses.0 / f64::from(lane.losses.1)
                },
                steps_per_sec: (step - lane.started_at_step) as f64
                    / start.elapsed().as_secs_f64().max(1e-9),
                last_eval_mean: p.evaluations.last().map(|e| e.mean),
            };
            if let Some(m) = lane.metrics.as_mut()
                && let Err(e) = write_metrics_line(m, &progress)
            {
                failed.push((i, Err(e)));
            }
            on_episode(lane.index, &progress);
            lane.losses = (0.0, 0);
            p.episode_return = 0.0;
            lane.env.reset();
            lane.observation = lane.env.observation();
        }

        // 5. Evaluate, keep the best, stop when solved; save the last checkpoints.
        if config.eval_interval > 0 && step.is_multiple_of(config.eval_interval) {
            let networks = policy.networks(plain);
            for (i, (lane, network)) in pop.lanes.iter_mut().zip(networks).enumerate() {
                let seconds = wall(&lane.progress);
                if let Err(e) = evaluate_and_keep(config, threshold, lane, network, plain, seconds)
                {
                    failed.push((i, Err(e)));
                }
            }
        }
        if config.checkpoint_interval > 0
            && step.is_multiple_of(config.checkpoint_interval)
            && pop.lanes.iter().any(|l| l.out.is_some())
        {
            let states = pop.seed_states(plain);
            for (i, lane) in pop.lanes.iter().enumerate() {
                let saved = match (&states, &lane.out) {
                    (Ok(states), Some(out)) => {
                        save_last(out, config, lane, &states[i], wall(&lane.progress))
                    }
                    (Ok(_), None) => Ok(()),
                    (Err(e), _) => Err(TrainError::Population(e.to_string())),
                };
                if let Err(e) = saved {
                    failed.push((i, Err(e)));
                }
            }
        }
        // A seed whose folder cannot be written ends with that error; the rest go on.
        failed.sort_by_key(|(i, _)| *i);
        failed.dedup_by_key(|(i, _)| *i);
        let removed = !failed.is_empty();
        if !remove_lanes(&mut pop, failed, config, plain, device, &mut finish) {
            break;
        }
        if removed {
            policy = pop.online.valid();
        }
    }
    results
        .into_iter()
        .map(|r| r.expect("every seed ends with a result"))
        .collect()
}

/// Takes the lanes in `ending` out of the population, each with its result; false when none is
/// left. A failure to cut the others' state out (never expected) ends them all with it.
fn remove_lanes(
    pop: &mut Pop,
    ending: Vec<(usize, Outcome)>,
    config: &DqnConfig,
    plain: &Device,
    device: &Device,
    finish: &mut dyn FnMut(&Lane, Outcome),
) -> bool {
    if ending.is_empty() {
        return !pop.lanes.is_empty();
    }
    let gone: Vec<usize> = ending.iter().map(|(i, _)| *i).collect();
    for (i, r) in ending {
        finish(&pop.lanes[i], r);
    }
    let keep: Vec<usize> = (0..pop.lanes.len()).filter(|i| !gone.contains(i)).collect();
    if keep.is_empty() {
        pop.lanes.clear();
        return false;
    }
    if let Err(e) = pop.keep(&keep, config, plain, device) {
        let message = e.to_string();
        for &i in &keep {
            finish(&pop.lanes[i], Err(TrainError::Population(message.clone())));
        }
        pop.lanes.clear();
        return false;
    }
    true
}

/// Ends the lanes at `ending`: a final evaluation where the run did not solve and its last
/// evaluation is older than its last step (not when interrupted), then the `last` checkpoint.
#[allow(clippy::too_many_arguments)]
fn end_lanes(
    config: &DqnConfig,
    threshold: Option<f64>,
    pop: &mut Pop,
    ending: &[usize],
    interrupted: bool,
    plain: &Device,
    wall: &dyn Fn(&Saved) -> f64,
    report: &dyn Fn(&Lane, bool, f64) -> TrainReport,
) -> Vec<(usize, Outcome)> {
    let states = match pop.seed_states(plain) {
        Ok(s) => s,
        Err(e) => {
            let message = e.to_string();
            return ending
                .iter()
                .map(|&i| (i, Err(TrainError::Population(message.clone()))))
                .collect();
        }
    };
    let mut out = Vec::with_capacity(ending.len());
    for &i in ending {
        let state = &states[i];
        let lane = &mut pop.lanes[i];
        let needs_final_eval = lane
            .progress
            .evaluations
            .last()
            .is_none_or(|e| e.env_steps != lane.progress.counters.env_steps);
        let mut outcome = Ok(());
        if !interrupted && needs_final_eval && lane.progress.solved_at.is_none() {
            let seconds = wall(&lane.progress);
            let network = state.online.clone();
            outcome = evaluate_and_keep(config, threshold, lane, network, plain, seconds);
        }
        let seconds = wall(&lane.progress);
        if outcome.is_ok()
            && let Some(dir) = &lane.out
        {
            outcome = save_last(dir, config, lane, state, seconds);
        }
        out.push((i, outcome.map(|()| report(lane, interrupted, seconds))));
    }
    out
}

/// One gradient step of the whole population, each seed on its own sampled minibatch; returns
/// each seed's loss (the mean over its minibatch). The loss minimised is the sum of the seeds'
/// losses, so each seed's gradient is the one it would have alone.
fn learn(
    config: &DqnConfig,
    pop: &mut Pop,
    batch: &mut Batch,
    plain: &Device,
    device: &Device,
) -> Vec<f32> {
    let n = config.batch_size;
    let seeds = pop.lanes.len();
    // Every seed's minibatch onto one batch, seed after seed: the `[seeds, n, ...]` tensors.
    batch.reset(seeds * n, pop.online.inputs());
    for lane in &mut pop.lanes {
        lane.replay
            .sample(&mut lane.rng, n, config.n_step, config.gamma, batch);
    }
    let take = std::mem::take::<Vec<f32>>;
    let column = |values: Vec<f32>, device: &Device| {
        Tensor::<3>::from_data(TensorData::new(values, [seeds, n, 1]), device)
    };
    let observations = pop.online.input(take(&mut batch.observations), n, device);
    let actions = Tensor::<3, Int>::from_data(
        TensorData::new(std::mem::take(&mut batch.actions), [seeds, n, 1]),
        device,
    );
    let next = pop
        .target
        .input(take(&mut batch.next_observations), n, plain);
    let rewards = column(take(&mut batch.rewards), plain);
    let continues = column(take(&mut batch.continues), plain);

    // Targets, without autodiff: r + gamma * (1 - terminated) * Q_target(s', a*); with n-step
    // returns r is the discounted sum of up to n rewards and the bootstrap is discounted by
    // gamma^(m - 1) more (a factor left out for n = 1, so one-step targets keep their bits).
    let next_q = pop.target.forward(next.clone());
    let next_value = if config.double_dqn {
        let best = pop.online.valid().forward(next).argmax(2);
        next_q.gather(2, best)
    } else {
        next_q.max_dim(2)
    };
    let mut bootstrap = next_value.mul(continues).mul_scalar(config.gamma);
    if !batch.extra_discounts.is_empty() {
        bootstrap = bootstrap.mul(column(take(&mut batch.extra_discounts), plain));
    }
    let targets = rewards.add(bootstrap);

    let q_taken = pop.online.forward(observations).gather(2, actions);
    let per_sample = match config.loss {
        Loss::Mse => MseLoss::new().forward_no_reduction(q_taken, targets.autodiff()),
        Loss::Huber => HuberLossConfig::new(1.0)
            .init()
            .forward_no_reduction(q_taken, targets.autodiff()),
    };
    let per_seed = per_sample.mean_dim(1);
    let values = per_seed
        .clone()
        .into_data()
        .try_into_vec::<f32>()
        .expect("the loss is f32");
    let mut grads = GradientsParams::from_grads(per_seed.sum().backward(), &pop.online);
    if let Some(threshold) = config.max_grad_norm {
        clip_per_seed(&mut grads, &pop.online, threshold as f32);
    }
    let online = std::mem::replace(&mut pop.online, pop.target.clone());
    pop.online = pop.optimizer.step(config.learning_rate, online, grads);
    values
}

/// Clips each seed's gradient of each parameter tensor to the L2 norm `threshold`, as Burn's
/// norm clipping does to a single network's (per parameter tensor).
fn clip_per_seed(grads: &mut GradientsParams, online: &Population, threshold: f32) {
    for layer in &online.layers {
        for id in [layer.weight.id, layer.bias.id] {
            if let Some(g) = grads.remove::<3>(id) {
                let norm = g.clone().square().sum_dim(2).sum_dim(1).sqrt();
                let coef = norm
                    .add_scalar(f32::MIN_POSITIVE)
                    .recip()
                    .mul_scalar(threshold)
                    .clamp_max(1.0);
                grads.register(id, g.mul(coef));
            }
        }
    }
}

fn evaluate_and_keep(
    config: &DqnConfig,
    threshold: Option<f64>,
    lane: &mut Lane,
    network: QNetwork,
    plain: &Device,
    wall_seconds: f64,
) -> Result<(), TrainError> {
    let mut policy = GreedyPolicy {
        network,
        device: plain.clone(),
    };
    let summary = eval::evaluate(
        &mut policy,
        &config.env,
        &eval::disturb::Disturbance::NONE,
        config.eval_episodes,
        config.eval_seed,
    );
    let record = EvalRecord::new(lane.progress.counters, wall_seconds, &summary);
    let p = &mut lane.progress;
    p.evaluations.push(record.clone());
    if p.best.as_ref().is_none_or(|b| record.mean > b.mean) {
        p.best = Some(record.clone());
        if let Some(out) = &lane.out {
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
    lane: &Lane,
    nets: &SeedState,
    wall_seconds: f64,
) -> Result<(), TrainError> {
    let dir = out.join("last");
    let state_name = format!("state-{:09}", lane.progress.counters.env_steps);
    let state = dir.join(&state_name);
    let werr = |path: &Path| {
        let path = path.to_path_buf();
        move |source| CheckpointError::Write { path, source }
    };
    let fresh = !state.exists();
    std::fs::create_dir_all(&state).map_err(werr(&state))?;
    let saved = write_last(&dir, &state, state_name, config, lane, nets, wall_seconds);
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
    lane: &Lane,
    nets: &SeedState,
    wall_seconds: f64,
) -> Result<(), TrainError> {
    let record = |net: &QNetwork| {
        net.clone()
            .into_record()
            .into_bytes()
            .expect("an in-memory burnpack always encodes")
    };
    write_atomic(&state.join("online.bpk"), &record(&nets.online))?;
    write_atomic(&state.join("target.bpk"), &record(&nets.target))?;
    write_atomic(&state.join("optimizer.bpk"), &nets.optimizer)?;
    let mut replay = Vec::with_capacity(lane.replay.len() * (8 * lane.replay.width() + 7) + 40);
    lane.replay
        .write_to(&mut replay)
        .expect("writing to memory cannot fail");
    write_atomic(&state.join("replay.bin"), &replay)?;
    let mut progress = lane.progress.clone();
    progress.wall_seconds_before = wall_seconds;
    let file = ProgressFile::new(progress, &lane.env, lane.rng.clone());
    let progress = serde_json::to_vec(&file).expect("progress always serialises");
    write_atomic(&state.join("progress.json"), &progress)?;
    save_checkpoint(
        dir,
        "last",
        config,
        &nets.online,
        &lane.progress,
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
    /// The process's peak resident memory when the seeds were done (Linux's VmHWM), replay
    /// buffers included; absent where the system does not report it.
    pub peak_memory_bytes: Option<u64>,
    /// Replay storage each seed allocates (`buffer_size` transitions of the task's width).
    pub replay_bytes_per_seed: usize,
}

/// Trains every seed, each writing to `out/seed-N`, in populations of consecutive seeds run on
/// `threads` threads: populations of `population` seeds, or by default one population per
/// thread. A seed's results do not depend on its population.
pub fn train_seeds(
    config: &DqnConfig,
    seeds: SeedRange,
    threads: usize,
    population: Option<usize>,
    out: &Path,
    on_done: &(dyn Fn(&SeedRow) + Sync),
) -> Result<SeedsSummary, TrainError> {
    config.validate().map_err(TrainError::Config)?;
    let start = Instant::now();
    let list: Vec<u64> = seeds.seeds().collect();
    let threads = threads.clamp(1, list.len().max(1));
    let parts = match population {
        Some(size) => list.len().div_ceil(size.max(1)),
        None => threads,
    }
    .max(1);
    let chunks: Vec<&[u64]> = (0..parts)
        .map(|k| &list[k * list.len() / parts..(k + 1) * list.len() / parts])
        .collect();
    let rows = parallel_map(&chunks, threads, |chunk| {
        let returns = std::cell::RefCell::new(vec![Vec::new(); chunk.len()]);
        let mut rows: Vec<Option<SeedRow>> = vec![None; chunk.len()];
        let result = train_population(
            config,
            chunk,
            &|seed| Some(out.join(format!("seed-{seed}"))),
            None,
            &mut |i, p| returns.borrow_mut()[i].push(p.episode_return),
            &mut |i, r| {
                let returns = std::mem::take(&mut returns.borrow_mut()[i]);
                let row = seed_row(chunk[i], r.as_ref(), returns);
                on_done(&row);
                rows[i] = Some(row);
            },
        );
        match result {
            Ok(_) => rows
                .into_iter()
                .map(|r| r.expect("every seed reports"))
                .collect(),
            Err(e) => chunk
                .iter()
                .map(|&seed| {
                    let row = seed_row(seed, Err(&e), Vec::new());
                    on_done(&row);
                    row
                })
                .collect::<Vec<_>>(),
        }
    })
    .into_iter()
    .flatten()
    .collect::<Vec<SeedRow>>();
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
        peak_memory_bytes: crate::stats::peak_memory_bytes(),
        replay_bytes_per_seed: ReplayBuffer::new(config.buffer_size, config.env.obs_dim()).bytes(),
        rows,
    })
}

/// A seed's row from its result.
fn seed_row(
    seed: u64,
    result: Result<&TrainReport, &TrainError>,
    episode_returns: Vec<f64>,
) -> SeedRow {
    match result {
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
            episode_returns,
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
            episode_returns,
        },
    }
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
        out.push_str(&format!(
            "replay {:.1} MB per seed; peak memory {}\n",
            self.replay_bytes_per_seed as f64 / 1e6,
            self.peak_memory_bytes
                .map_or("not reported here".into(), |b| format!(
                    "{:.1} MB",
                    b as f64 / 1e6
                ))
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
    /// Seeds in the population timed.
    pub seeds: usize,
    /// Microseconds per gradient step of the whole population (sample, targets, loss, backward,
    /// Adam), divided by its seeds.
    pub gradient_step_us: f64,
    /// Microseconds per greedy action (one observation per seed), divided by the seeds.
    pub greedy_action_us: f64,
}

/// Times `iters` gradient steps and `iters` greedy actions of a population of `seeds` seeds for
/// `config` (its network, batch size, backend and update rules), each seed's replay buffer
/// filled with random transitions.
pub fn time_steps(config: &DqnConfig, iters: u32, seeds: usize) -> Result<StepTimings, TrainError> {
    config.validate().map_err(TrainError::Config)?;
    if seeds == 0 {
        return Err(TrainError::Config(
            "a population needs at least one seed".into(),
        ));
    }
    let plain = config.backend.device();
    let device = plain.clone().autodiff();
    let (inputs, outputs) = (config.env.obs_dim(), config.env.actions());
    let mut networks = Vec::new();
    let mut lanes = Vec::new();
    for seed in 0..seeds as u64 {
        let mut rng = rng::seeded(seed);
        networks.push(config.init_network(&mut rng, &device));
        let mut env = Env::new(&config.env, seed);
        let mut replay = ReplayBuffer::new(config.buffer_size.min(10_000), inputs);
        for _ in 0..replay.capacity() {
            let a = rng::below(&mut rng, outputs);
            let before = env.observation();
            let r = env.step(a).expect("reset after every finished episode");
            replay.push(&Transition {
                observation: &before,
                action: a,
                reward: r.reward as f32,
                next_observation: &env.observation(),
                terminated: r.terminated,
                truncated: r.truncated,
            });
            if r.done() {
                env.reset();
            }
        }
        lanes.push(Lane::new(
            env,
            rng,
            replay,
            Saved::start(seed),
            None,
            seed as usize,
        )?);
    }
    let online = Population::stack(&networks, &device);
    let mut pop = Pop {
        target: online.valid(),
        online,
        optimizer: optimizer(config),
        lanes,
    };
    let mut batch = Batch::default();
    for _ in 0..10 {
        learn(config, &mut pop, &mut batch, &plain, &device);
    }
    let start = Instant::now();
    for _ in 0..iters {
        learn(config, &mut pop, &mut batch, &plain, &device);
    }
    let per = f64::from(iters) * seeds as f64;
    let gradient_step_us = start.elapsed().as_secs_f64() * 1e6 / per;
    let policy = pop.online.valid();
    let observations: Vec<f32> = pop
        .lanes
        .iter()
        .flat_map(|l| l.observation.iter().copied())
        .collect();
    let mut actions = vec![0usize; seeds];
    let start = Instant::now();
    for _ in 0..iters {
        greedy_population_actions(&policy, &observations, &plain, &mut actions);
    }
    let greedy_action_us = start.elapsed().as_secs_f64() * 1e6 / per;
    Ok(StepTimings {
        seeds,
        gradient_step_us,
        greedy_action_us,
    })
}
