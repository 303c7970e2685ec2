//! The DQN training loop, by phase: a [`Trainer`] owns a running population of seeds and has one
//! method per phase of an environment step, so the loop in [`Trainer::run`] reads top to bottom.
//!
//! Per step: every seed picks an epsilon-greedy action (the greedy ones through one batched
//! forward pass), steps its environment and stores the transition. Every `train_frequency`
//! steps after `learning_starts`: `gradient_steps` minibatch updates of the TD loss, with
//! targets from the target network computed without autodiff; every `target_update_interval`
//! steps the target moves towards the online network by `tau` (as in CleanRL and
//! Stable-Baselines3, both counted in environment steps); episodes cut by the time limit
//! bootstrap from their next state, only termination stops bootstrapping. Every
//! `eval_interval` steps: a greedy evaluation on seeds kept apart from training, the best
//! checkpoint kept, and the run solved once the mean reaches the threshold and (with a `stable`
//! check) the policy then succeeds in every one of the check's longer episodes, which ends the
//! run unless it trains on (`stop_when_solved = false`, at `learning_rate_after_solved`); every
//! `checkpoint_interval` steps the resumable `last/` checkpoint.
//!
//! Seeds leave the population in one place, at the top of a pass: solved, out of budget,
//! interrupted, or failed in a phase of the pass before (a non-finite loss, a disk that refuses a
//! write). A single run is a population of one; a seed's results do not depend on its
//! population.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use burn::tensor::Device;
use rand::RngExt as _;
use serde::{Deserialize, Serialize};

use super::checkpoint::{Counters, EvalRecord, Role};
use super::config::{DqnConfig, ScheduleUnit, StableCheck};
use super::error::TrainError;
use super::replay::{Batch, ReplayBuffer, Transition};
use super::run_folder::{self, LastCheckpoint, MetricsLog, Progress, RunState};
use super::update::{Networks, SeedNetworks, Start, UpdateSeconds};
use crate::eval::{self, EvalSummary, disturb::Disturbance};
use crate::learners::logs::{self, Logs, RunLogs};
use crate::learners::population::Population;
use crate::learners::population::greedy::{
    GreedyPolicy, GreedyPopulation, greedy_population_actions,
};
use crate::learners::population::network::QNetwork;
use crate::rng::{self, Rng};
use crate::tasks::{Env, Obs};

/// Where a run writes and what may stop it.
#[derive(Debug, Default)]
pub struct TrainOptions<'a> {
    /// Checkpoint folder (`best/`, `last/`, `metrics.jsonl`); nothing is written without one.
    pub out: Option<PathBuf>,
    /// Set to stop cleanly: the last checkpoint is saved and the run returns.
    pub stop: Option<&'a AtomicBool>,
    /// The logs written besides `metrics.jsonl` (with a checkpoint folder).
    pub logs: Logs,
}

/// How a run ended.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainReport {
    pub seed: u64,
    /// The run is solved (see `solved_at`).
    pub solved: bool,
    /// The evaluation that solved it (reached the threshold, and passed the stable check where
    /// the config has one).
    pub solved_at: Option<EvalRecord>,
    /// The first evaluation that reached the threshold.
    pub first_passed: Option<EvalRecord>,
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
    /// The network of `best` (without autodiff), when this process made that evaluation (a
    /// resumed run's earlier best is in its `best/` checkpoint only).
    #[serde(skip)]
    pub best_network: Option<QNetwork>,
}

/// A seed's result as it leaves the population.
pub type Outcome = Result<TrainReport, TrainError>;

/// The stable check of `members` policies at once: whether each succeeds in every one of its
/// episodes on `task` (the config's with the check's step limit).
fn stable_check(
    config: &DqnConfig,
    task: &crate::tasks::Task,
    policies: &mut GreedyPopulation,
    members: usize,
) -> Vec<bool> {
    let stable = config
        .stable
        .expect("a stable task comes from a stable check");
    eval::succeeds_in_all(
        policies,
        members,
        task,
        stable.episodes,
        config.eval_seed.wrapping_add(StableCheck::SEED_OFFSET),
    )
}

/// Episodes in the progress display's recent mean return.
const RECENT: usize = 20;

/// Trains a DQN: a population of one seed.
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
        options.logs,
        options.stop,
        &mut |_, p| on_episode(p),
        &mut |_, _| {},
    )?;
    results.pop().expect("one seed, one result")
}

/// [`train_population`] without run folders, each seed writing only the logs `logs` asks for
/// (fresh) into `log_dir(seed)`: a sweep's runs.
pub fn train_population_logging(
    config: &DqnConfig,
    seeds: &[u64],
    logs: Logs,
    log_dir: &dyn Fn(u64) -> PathBuf,
    on_done: &mut dyn FnMut(usize, &Outcome),
) -> Result<Vec<Outcome>, TrainError> {
    config.validate()?;
    let device = config.backend.device().autodiff();
    let weights = initial_weights(config, &device)?;
    let fresh = seeds
        .iter()
        .map(|&seed| Seed {
            logs,
            log_dir: Some(log_dir(seed)),
            ..Seed::fresh(config, seed, &device, None, weights.as_ref())
        })
        .collect();
    Ok(Trainer::new(config, fresh)?.run(None, &mut |_, _| {}, on_done))
}

/// Trains `seeds` as one population: every seed exactly as it would train alone, its
/// checkpoints and `logs` in `out(seed)` (cleared of an earlier run's). `on_episode(i, p)` sees the
/// episodes of `seeds[i]`, `on_done(i, r)` its result as soon as it has one (seeds stop at their
/// solving evaluation); the results come back in the order of `seeds`.
pub fn train_population(
    config: &DqnConfig,
    seeds: &[u64],
    out: &dyn Fn(u64) -> Option<PathBuf>,
    logs: Logs,
    stop: Option<&AtomicBool>,
    on_episode: &mut dyn FnMut(usize, &Progress),
    on_done: &mut dyn FnMut(usize, &Outcome),
) -> Result<Vec<Outcome>, TrainError> {
    config.validate()?;
    let device = config.backend.device().autodiff();
    let weights = initial_weights(config, &device)?;
    let mut fresh = Vec::with_capacity(seeds.len());
    for &seed in seeds {
        let out = out(seed);
        if let Some(out) = &out {
            run_folder::start(out, config)?;
        }
        fresh.push(Seed {
            logs,
            ..Seed::fresh(config, seed, &device, out, weights.as_ref())
        });
    }
    Ok(Trainer::new(config, fresh)?.run(stop, on_episode, on_done))
}

/// Checks that the config's `init_weights`, if it names any, can start its runs (before any
/// folder is claimed).
pub fn check_init_weights(config: &DqnConfig) -> Result<(), TrainError> {
    initial_weights(config, &config.backend.device().autodiff()).map(drop)
}

/// The network of the config's `init_weights`, on `device`, checked to fit the config: the same
/// shape, observation scaling and observations and actions.
pub(super) fn initial_weights(
    config: &DqnConfig,
    device: &Device,
) -> Result<Option<QNetwork>, TrainError> {
    let Some(path) = &config.init_weights else {
        return Ok(None);
    };
    let refuse = |reason: String| TrainError::InitWeights {
        path: path.clone(),
        reason,
    };
    let loaded = super::checkpoint::load(path, device).map_err(|e| refuse(e.to_string()))?;
    let saved = &loaded.metadata.config;
    if saved.task().family() != config.env.family() {
        return Err(refuse(format!(
            "it acts in {} and this run trains on {}",
            saved.task().name(),
            config.env.name()
        )));
    }
    if saved.network() != &config.network {
        return Err(refuse(format!(
            "its network has hidden layers {:?} ({:?}) and this run's {:?} ({:?}); give the run its [network]",
            saved.network().hidden,
            saved.network().activation,
            config.network.hidden,
            config.network.activation
        )));
    }
    let mut network = loaded.network;
    let scaled = network.input.is_some();
    if scaled != config.normalize_observations {
        return Err(refuse(format!(
            "it was trained with normalize_observations = {scaled}; set the same here"
        )));
    }
    network.input = config.init_network(&mut rng::seeded(0), device).input;
    Ok(Some(network))
}

/// One seed as it joins a population: its networks' start and everything else of its run.
pub(super) struct Seed {
    pub online: QNetwork,
    pub start: Start,
    pub env: Env,
    pub rng: Rng,
    pub replay: ReplayBuffer,
    pub state: RunState,
    pub out: Option<PathBuf>,
    /// The logs it writes in `out` besides `metrics.jsonl` (and those it already writes there).
    pub logs: Logs,
    /// Without `out`, where its logs go (started afresh).
    pub log_dir: Option<PathBuf>,
}

impl Seed {
    /// A new run of `seed`: its network drawn from its generator on `device` (autodiff), or
    /// `weights` where the config starts from saved ones (drawn all the same, so that the
    /// generator goes on as in any run), its environment at its first reset, its replay empty.
    pub fn fresh(
        config: &DqnConfig,
        seed: u64,
        device: &Device,
        out: Option<PathBuf>,
        weights: Option<&QNetwork>,
    ) -> Seed {
        let mut rng = rng::seeded(seed);
        let drawn = config.init_network(&mut rng, device);
        let online = weights.cloned().unwrap_or(drawn);
        let mut env = Env::new(&config.env, seed);
        if let Some(task) = config.episode_task(seed, 0) {
            let _ = env.set_task(&task);
        }
        Seed {
            online,
            start: Start::Fresh,
            env,
            rng,
            replay: ReplayBuffer::new(config.buffer_size, config.env.obs_dim()),
            state: RunState::start(seed),
            out,
            logs: Logs::NONE,
            log_dir: None,
        }
    }
}

/// One seed of a population in training: everything of its run but the networks, which the
/// population holds for all its seeds.
struct Lane {
    env: Env,
    rng: Rng,
    replay: ReplayBuffer,
    state: RunState,
    observation: Obs,
    /// Where the seed's checkpoints and metrics go, if anywhere.
    out: Option<PathBuf>,
    metrics: Option<MetricsLog>,
    /// Its TensorBoard and CSV logs.
    logs: Option<RunLogs>,
    /// Environment steps done before this process (a resumed run's).
    started_at_step: u64,
    /// The seed's place in the caller's list.
    index: usize,
    /// This step's epsilon, exploring action (None: greedy) and whether its episode ended.
    epsilon: f64,
    action: Option<usize>,
    episode_done: bool,
    /// Why the seed stops, if a phase of this pass failed it; it takes no part in later phases
    /// and leaves at the top of the next pass.
    failed: Option<TrainError>,
    /// The network of its best evaluation in this process.
    best_network: Option<QNetwork>,
}

/// Wall seconds a population's training spent in each phase of its loop.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct PhaseSeconds {
    /// Seeds leaving: final evaluations, `last/` checkpoints, cutting their state out.
    pub retire: f64,
    /// Epsilon-greedy actions, with the batched greedy forward pass.
    pub act: f64,
    /// Environment steps and replay pushes.
    pub step: f64,
    /// Sampling the minibatches from replay.
    pub sample: f64,
    /// The gradient steps: targets and forward pass, backward pass, Adam.
    pub update: UpdateSeconds,
    /// Target network updates.
    pub target: f64,
    /// Episode bookkeeping: metrics lines, resets.
    pub episodes: f64,
    /// Greedy evaluations and `best/` checkpoints.
    pub evaluate: f64,
    /// `last/` checkpoints.
    pub checkpoint: f64,
}

impl PhaseSeconds {
    /// Every phase's seconds, named, in the loop's order.
    pub fn named(&self) -> [(&'static str, f64); 11] {
        [
            ("retire", self.retire),
            ("act", self.act),
            ("step", self.step),
            ("sample", self.sample),
            ("forward", self.update.forward),
            ("backward", self.update.backward),
            ("adam", self.update.adam),
            ("target", self.target),
            ("episodes", self.episodes),
            ("evaluate", self.evaluate),
            ("checkpoint", self.checkpoint),
        ]
    }
}

/// Seconds since `start`.
fn since(start: Instant) -> f64 {
    start.elapsed().as_secs_f64()
}

/// A population in training: its networks, what acts for them, and its lanes.
pub(super) struct Trainer<'c> {
    config: &'c DqnConfig,
    networks: Networks,
    /// The online networks without autodiff, refreshed whenever they change.
    policy: Population,
    lanes: Vec<Lane>,
    plain: Device,
    threshold: Option<f64>,
    batch: Batch,
    /// Buffers of the greedy forward pass.
    observations: Vec<f32>,
    greedy: Vec<usize>,
    /// Each seed's learning rate for the gradient step (a buffer reused every step).
    rates: Vec<f64>,
    started: Instant,
    interrupted: bool,
    results: Vec<Option<Outcome>>,
    seconds: PhaseSeconds,
}

impl<'c> Trainer<'c> {
    /// A population of `seeds`, fresh or resumed, for `config` (already validated). Each seed's
    /// metrics file is opened for appending.
    pub fn new(config: &'c DqnConfig, seeds: Vec<Seed>) -> Result<Trainer<'c>, TrainError> {
        if seeds.is_empty() {
            return Err(TrainError::NoSeeds);
        }
        let plain = config.backend.device();
        let device = plain.clone().autodiff();
        let mut online = Vec::with_capacity(seeds.len());
        let mut starts = Vec::with_capacity(seeds.len());
        let mut lanes = Vec::with_capacity(seeds.len());
        for (index, seed) in seeds.into_iter().enumerate() {
            online.push(seed.online);
            starts.push(seed.start);
            let (metrics, logs) = match (&seed.out, &seed.log_dir) {
                (Some(out), _) => (
                    Some(MetricsLog::open(out)?),
                    run_folder::open_logs(out, seed.logs, seed.state.counters.env_steps)?,
                ),
                (None, Some(dir)) if seed.logs != Logs::NONE => {
                    crate::store::create_dir_all(dir)?;
                    logs::remove_from(dir)?;
                    (None, Some(RunLogs::open(dir, seed.logs, None)?))
                }
                (None, _) => (None, None),
            };
            lanes.push(Lane {
                observation: seed.env.observation(),
                started_at_step: seed.state.counters.env_steps,
                env: seed.env,
                rng: seed.rng,
                replay: seed.replay,
                state: seed.state,
                out: seed.out,
                metrics,
                logs,
                index,
                epsilon: 0.0,
                action: None,
                episode_done: false,
                failed: None,
                best_network: None,
            });
        }
        let networks = Networks::stack(config, online, starts, &plain, &device)?;
        Ok(Trainer {
            config,
            policy: networks.policy(),
            networks,
            results: (0..lanes.len()).map(|_| None).collect(),
            lanes,
            plain,
            threshold: config.solved_threshold(),
            batch: Batch::default(),
            observations: Vec::new(),
            greedy: Vec::new(),
            rates: Vec::new(),
            started: Instant::now(),
            interrupted: false,
            seconds: PhaseSeconds::default(),
        })
    }

    /// Trains until every seed has left; each seed's result goes to `on_done` as it leaves and
    /// all come back in the order the seeds were given.
    pub fn run(
        self,
        stop: Option<&AtomicBool>,
        on_episode: &mut dyn FnMut(usize, &Progress),
        on_done: &mut dyn FnMut(usize, &Outcome),
    ) -> Vec<Outcome> {
        self.run_timed(stop, on_episode, on_done).0
    }

    /// [`Trainer::run`], with the seconds spent in each phase.
    pub fn run_timed(
        mut self,
        stop: Option<&AtomicBool>,
        on_episode: &mut dyn FnMut(usize, &Progress),
        on_done: &mut dyn FnMut(usize, &Outcome),
    ) -> (Vec<Outcome>, PhaseSeconds) {
        let config = self.config;
        loop {
            self.retire(on_done);
            if self.lanes.is_empty() {
                break;
            }
            if stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
                self.interrupted = true;
                continue;
            }
            // The population steps in lockstep: every seed is at the same step.
            let step = self.lanes[0].state.counters.env_steps + 1;
            self.act();
            self.step_and_remember();
            if step > config.learning_starts && step.is_multiple_of(config.train_frequency) {
                self.learn();
            }
            if step.is_multiple_of(config.target_update_interval) {
                self.update_target();
            }
            self.end_episodes(step, on_episode);
            if config.eval_interval > 0 && step.is_multiple_of(config.eval_interval) {
                self.evaluate();
            }
            if config.checkpoint_interval > 0 && step.is_multiple_of(config.checkpoint_interval) {
                self.checkpoint();
            }
        }
        let results = self
            .results
            .into_iter()
            .map(|r| r.expect("every seed leaves with a result"))
            .collect();
        (results, self.seconds)
    }

    /// Seeds that end now leave the population: those a phase failed with their error, and those
    /// solved at the last evaluation, out of budget, or stopped, each after a final evaluation
    /// (where its last is older than its last step and it is not interrupted) and its `last`
    /// checkpoint. The others go on with their networks and Adam state unchanged.
    fn retire(&mut self, on_done: &mut dyn FnMut(usize, &Outcome)) {
        let start = Instant::now();
        self.leave(on_done);
        self.seconds.retire += since(start);
    }

    /// [`Trainer::retire`]'s work.
    fn leave(&mut self, on_done: &mut dyn FnMut(usize, &Outcome)) {
        let config = self.config;
        let interrupted = self.interrupted;
        let leaving: Vec<usize> = (0..self.lanes.len())
            .filter(|&i| {
                let lane = &self.lanes[i];
                interrupted || lane.failed.is_some() || !lane.running(config)
            })
            .collect();
        if leaving.is_empty() {
            return;
        }
        // Only the seeds that end well need their state cut out.
        let ending: Vec<usize> = leaving
            .iter()
            .copied()
            .filter(|&i| self.lanes[i].failed.is_none())
            .collect();
        // In the order of `ending`, which is `leaving`'s without the failed seeds.
        let mut cut = self.networks.cut(&ending).map(Vec::into_iter);
        for &i in &leaving {
            let outcome = match (self.lanes[i].failed.take(), &mut cut) {
                (Some(e), _) => Err(e),
                (None, Ok(networks)) => {
                    let networks = networks.next().expect("one cut per ending seed");
                    self.end(i, &networks)
                }
                (None, Err(e)) => Err(TrainError::Population(e.clone())),
            };
            self.finish(i, outcome, on_done);
        }
        let keep: Vec<usize> = (0..self.lanes.len())
            .filter(|i| !leaving.contains(i))
            .collect();
        if !keep.is_empty() {
            self.networks.keep(&keep);
        }
        let mut lanes: Vec<Option<Lane>> = self.lanes.drain(..).map(Some).collect();
        self.lanes = keep
            .iter()
            .map(|&i| lanes[i].take().expect("each lane kept once"))
            .collect();
        if !self.lanes.is_empty() {
            self.policy = self.networks.policy();
        }
    }

    /// Records lane `i`'s result.
    fn finish(&mut self, i: usize, outcome: Outcome, on_done: &mut dyn FnMut(usize, &Outcome)) {
        let index = self.lanes[i].index;
        on_done(index, &outcome);
        self.results[index] = Some(outcome);
    }

    /// Lane `i`'s end: a final evaluation where one is due, its `last` checkpoint, its report.
    fn end(&mut self, i: usize, networks: &SeedNetworks) -> Outcome {
        let (config, threshold, plain) = (self.config, self.threshold, &self.plain);
        let started = self.started;
        let interrupted = self.interrupted;
        let lane = &mut self.lanes[i];
        let c = lane.state.counters;
        let evaluated_last_step = lane
            .state
            .evaluations
            .last()
            .is_some_and(|e| e.env_steps == c.env_steps);
        if !interrupted && !evaluated_last_step {
            let seconds = lane.wall_seconds(started);
            lane.evaluate(config, threshold, networks.online.clone(), plain, seconds)?;
        }
        let seconds = lane.wall_seconds(started);
        if let Some(out) = &lane.out {
            run_folder::save_last(out, config, &lane.last(networks), seconds)?;
        }
        Ok(lane.report(interrupted, seconds, started))
    }

    /// 1. Act epsilon-greedily: each seed draws from its own generator; the greedy actions of
    ///    the seeds that need one come from one batched forward pass.
    fn act(&mut self) {
        let start = Instant::now();
        let config = self.config;
        let actions = config.env.actions();
        let mut any_greedy = false;
        for lane in &mut self.lanes {
            let c = lane.state.counters;
            lane.epsilon = config.epsilon_at(
                match config.exploration_unit {
                    ScheduleUnit::Step => c.env_steps,
                    ScheduleUnit::Episode => c.episodes,
                },
                lane.state.solved_at.is_some(),
            );
            lane.action = if lane.rng.random::<f64>() < lane.epsilon {
                Some(rng::below(&mut lane.rng, actions))
            } else {
                any_greedy = true;
                None
            };
        }
        if any_greedy {
            self.observations.clear();
            for lane in &self.lanes {
                self.observations.extend_from_slice(&lane.observation);
            }
            self.greedy.resize(self.lanes.len(), 0);
            greedy_population_actions(
                &self.policy,
                &self.observations,
                &self.plain,
                &mut self.greedy,
            );
            for (lane, &best) in self.lanes.iter_mut().zip(&self.greedy) {
                lane.action.get_or_insert(best);
            }
        }
        self.seconds.act += since(start);
    }

    /// 2. Step every environment and remember the transition.
    fn step_and_remember(&mut self) {
        let start = Instant::now();
        for lane in &mut self.lanes {
            let action = lane.action.expect("every lane chose an action");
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
            lane.state.counters.env_steps += 1;
            lane.state.episode_return += result.reward;
            lane.episode_done = result.done();
        }
        self.seconds.step += since(start);
    }

    /// 3. Learn: `gradient_steps` gradient steps of the whole population. A seed whose loss is
    ///    not finite fails there, its last checkpoint as it was; its slice of the later steps
    ///    changes no other seed's.
    fn learn(&mut self) {
        for _ in 0..self.config.gradient_steps {
            let losses = self.gradient_step();
            for (lane, &loss) in self.lanes.iter_mut().zip(&losses) {
                if lane.failed.is_some() {
                    continue;
                }
                let c = &mut lane.state.counters;
                if loss.is_finite() {
                    c.gradient_steps += 1;
                    let (sum, count) = lane.state.episode_loss;
                    lane.state.episode_loss = (sum + f64::from(loss), count + 1);
                } else {
                    lane.failed = Some(TrainError::NonFiniteLoss {
                        loss,
                        gradient_steps: c.gradient_steps,
                        env_steps: c.env_steps,
                    });
                }
            }
            if self.lanes.iter().all(|l| l.failed.is_some()) {
                break;
            }
        }
        self.policy = self.networks.policy();
    }

    /// One gradient step of every seed, each on a minibatch sampled from its own replay with its
    /// own generator; returns each seed's loss.
    pub fn gradient_step(&mut self) -> Vec<f32> {
        let start = Instant::now();
        let config = self.config;
        self.batch.reset(
            self.lanes.len() * config.batch_size,
            self.networks.online.inputs(),
        );
        for lane in &mut self.lanes {
            lane.replay.sample(
                &mut lane.rng,
                config.batch_size,
                config.n_step,
                config.gamma,
                &mut self.batch,
            );
        }
        self.seconds.sample += since(start);
        self.rates.clear();
        self.rates.extend(
            self.lanes
                .iter()
                .map(|l| config.learning_rate_at(l.state.solved_at.is_some())),
        );
        self.networks.gradient_step(
            config,
            &self.rates,
            &mut self.batch,
            &mut self.seconds.update,
        )
    }

    /// The target networks move towards the online ones.
    fn update_target(&mut self) {
        let start = Instant::now();
        self.networks.update_target(self.config);
        self.seconds.target += since(start);
    }

    /// The online networks as they are now, without autodiff.
    pub fn current_policy(&self) -> Population {
        self.networks.policy()
    }

    /// 4. End the episodes that ended: a metrics line each, then a reset.
    fn end_episodes(&mut self, step: u64, on_episode: &mut dyn FnMut(usize, &Progress)) {
        let start = Instant::now();
        let config = self.config;
        let seconds = self.started.elapsed().as_secs_f64().max(1e-9);
        for lane in &mut self.lanes {
            if !lane.episode_done || lane.failed.is_some() {
                continue;
            }
            let s = &mut lane.state;
            s.counters.episodes += 1;
            s.recent_returns.push(s.episode_return);
            if s.recent_returns.len() > RECENT {
                s.recent_returns.remove(0);
            }
            let progress = Progress {
                env_steps: step,
                total_timesteps: config.total_timesteps,
                episodes: s.counters.episodes,
                episode_return: s.episode_return,
                recent_mean_return: s.recent_returns.iter().sum::<f64>()
                    / s.recent_returns.len() as f64,
                epsilon: lane.epsilon,
                loss: match s.episode_loss {
                    (_, 0) => f64::NAN,
                    (sum, count) => sum / f64::from(count),
                },
                steps_per_sec: (step - lane.started_at_step) as f64 / seconds,
                last_eval_mean: s.evaluations.last().map(|e| e.mean),
                last_eval_steps: s.evaluations.last().map(|e| e.env_steps),
            };
            if let Some(m) = lane.metrics.as_mut()
                && let Err(e) = m.write(&progress)
            {
                lane.failed = Some(e.into());
            }
            if let Some(logs) = lane.logs.as_mut() {
                let episode = logs::Episode {
                    env_steps: step,
                    episodes: progress.episodes,
                    length: u64::from(lane.env.steps()),
                    episode_return: progress.episode_return,
                    exploration_rate: progress.epsilon,
                    loss: Some(progress.loss).filter(|l| !l.is_nan()),
                    learning_rate: config.learning_rate,
                    fps: progress.steps_per_sec,
                };
                if let Err(e) = logs.episode(&episode) {
                    lane.failed = Some(e.into());
                }
            }
            on_episode(lane.index, &progress);
            lane.state.episode_loss = (0.0, 0);
            lane.state.episode_return = 0.0;
            lane.env.reset();
            if let Some(task) = config.episode_task(lane.state.seed, lane.state.counters.episodes) {
                // The start state does not depend on the physics, so it stands.
                let _ = lane.env.set_task(&task);
            }
            lane.observation = lane.env.observation();
        }
        self.seconds.episodes += since(start);
    }

    /// 5. Evaluate every seed greedily, all seeds' episodes stepped together, keep its best
    ///    checkpoint, and mark it solved when it reaches the threshold (and, with a stable
    ///    check, when the seeds that reach it also pass the check, stepped together too).
    fn evaluate(&mut self) {
        let start = Instant::now();
        let (config, threshold) = (self.config, self.threshold);
        let mut policies = GreedyPopulation {
            population: &self.policy,
            device: self.plain.clone(),
        };
        let summaries = eval::evaluate_each(
            &mut policies,
            self.lanes.len(),
            &config.env,
            &Disturbance::NONE,
            config.eval_episodes,
            config.eval_seed,
            eval::EvalOptions::default(),
        );
        let candidates: Vec<usize> = (0..self.lanes.len())
            .filter(|&i| {
                let lane = &self.lanes[i];
                lane.failed.is_none() && lane.candidate(config, threshold, &summaries[i])
            })
            .collect();
        let mut stable_passes = vec![None; self.lanes.len()];
        if let Some(task) = config.stable_task()
            && !candidates.is_empty()
        {
            let population = self.policy.select(&candidates, &self.plain);
            let mut policies = GreedyPopulation {
                population: &population,
                device: self.plain.clone(),
            };
            let checks = stable_check(config, &task, &mut policies, candidates.len());
            for (&i, passed) in candidates.iter().zip(checks) {
                stable_passes[i] = Some(passed);
            }
        }
        for (i, (lane, summary)) in self.lanes.iter_mut().zip(&summaries).enumerate() {
            if lane.failed.is_some() {
                continue;
            }
            let seconds = lane.wall_seconds(self.started);
            let network = || self.policy.network(i);
            let stable_passed = stable_passes[i];
            if let Err(e) =
                lane.record(config, threshold, summary, stable_passed, &network, seconds)
            {
                lane.failed = Some(e);
            }
        }
        self.seconds.evaluate += since(start);
    }

    /// 6. Save every seed's resumable `last/` checkpoint.
    fn checkpoint(&mut self) {
        if self.lanes.iter().all(|l| l.out.is_none()) {
            return;
        }
        let start = Instant::now();
        let config = self.config;
        let all: Vec<usize> = (0..self.lanes.len()).collect();
        let networks = self.networks.cut(&all);
        for (i, lane) in self.lanes.iter_mut().enumerate() {
            let (Some(out), None) = (&lane.out, &lane.failed) else {
                continue;
            };
            let seconds = lane.wall_seconds(self.started);
            let saved = match &networks {
                Ok(networks) => {
                    run_folder::save_last(out, config, &lane.last(&networks[i]), seconds)
                }
                Err(e) => Err(TrainError::Population(e.clone())),
            };
            if let Err(e) = saved {
                lane.failed = Some(e);
            }
        }
        self.seconds.checkpoint += since(start);
    }
}

impl Lane {
    /// Whether the lane trains on: budget left, and not solved where solving ends the run.
    fn running(&self, config: &DqnConfig) -> bool {
        self.state.counters.env_steps < config.total_timesteps
            && (self.state.solved_at.is_none() || !config.stop_when_solved)
    }

    /// The run's wall seconds: those of earlier processes and this one's since `started`.
    fn wall_seconds(&self, started: Instant) -> f64 {
        self.state.wall_seconds_before + started.elapsed().as_secs_f64()
    }

    /// Whether an evaluation's `summary` would solve the run, not solved yet, but for the
    /// stable check.
    fn candidate(&self, config: &DqnConfig, threshold: Option<f64>, summary: &EvalSummary) -> bool {
        config.stable.is_some()
            && self.state.solved_at.is_none()
            && threshold.is_some_and(|t| summary.mean >= t)
    }

    /// A greedy evaluation of `network` alone (with its stable check where it is a candidate),
    /// recorded as [`Lane::record`] records it.
    fn evaluate(
        &mut self,
        config: &DqnConfig,
        threshold: Option<f64>,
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
            &Disturbance::NONE,
            config.eval_episodes,
            config.eval_seed,
        );
        let network = policy.network;
        let stable_passed = match config.stable_task() {
            Some(task) if self.candidate(config, threshold, &summary) => {
                let population = Population::stack(std::slice::from_ref(&network), plain);
                let mut policies = GreedyPopulation {
                    population: &population,
                    device: plain.clone(),
                };
                stable_check(config, &task, &mut policies, 1).pop()
            }
            _ => None,
        };
        self.record(
            config,
            threshold,
            &summary,
            stable_passed,
            &|| network.clone(),
            wall_seconds,
        )
    }

    /// An evaluation's `summary` (with whether it passed its stable check, where it had one)
    /// recorded. The run is solved by the first that reaches `threshold` and
    /// passes the check; `best/` keeps the solved model from then on, and before, the highest
    /// evaluation.
    fn record(
        &mut self,
        config: &DqnConfig,
        threshold: Option<f64>,
        summary: &EvalSummary,
        stable_passed: Option<bool>,
        network: &dyn Fn() -> QNetwork,
        wall_seconds: f64,
    ) -> Result<(), TrainError> {
        let mut record = EvalRecord::new(self.state.counters, wall_seconds, summary);
        record.stable_passed = stable_passed;
        if let Some(logs) = self.logs.as_mut() {
            logs.evaluation(record.env_steps, record.mean)?;
        }
        let s = &mut self.state;
        s.evaluations.push(record.clone());
        if s.solved_at.is_some() {
            return Ok(());
        }
        let passes = threshold.is_some_and(|t| record.mean >= t);
        if passes && s.first_passed.is_none() {
            s.first_passed = Some(record.clone());
        }
        let solves = passes && (config.stable.is_none() || stable_passed == Some(true));
        if solves || s.best.as_ref().is_none_or(|b| record.mean > b.mean) {
            s.best = Some(record.clone());
            let network = network();
            if let Some(out) = &self.out {
                let dir = out.join(Role::Best.folder());
                run_folder::save_checkpoint(&dir, Role::Best, config, &network, s, None)?;
            }
            self.best_network = Some(network);
        }
        if solves {
            s.solved_at = Some(record);
        }
        Ok(())
    }

    /// What the lane's `last/` checkpoint saves, with its cut-out `networks`.
    fn last<'a>(&'a self, networks: &'a SeedNetworks) -> LastCheckpoint<'a> {
        LastCheckpoint {
            state: &self.state,
            env: &self.env,
            rng: &self.rng,
            replay: &self.replay,
            online: &networks.online,
            target: &networks.target,
            optimizer: &networks.optimizer,
        }
    }

    /// The lane's report as it leaves.
    fn report(&self, interrupted: bool, wall_seconds: f64, started: Instant) -> TrainReport {
        let s = &self.state;
        TrainReport {
            seed: s.seed,
            solved: s.solved_at.is_some(),
            solved_at: s.solved_at.clone(),
            first_passed: s.first_passed.clone(),
            best: s.best.clone(),
            evaluations: s.evaluations.clone(),
            counters: s.counters,
            wall_seconds,
            steps_per_sec: (s.counters.env_steps - self.started_at_step) as f64
                / started.elapsed().as_secs_f64().max(1e-9),
            interrupted,
            out: self.out.clone(),
            best_network: self.best_network.clone(),
        }
    }
}
