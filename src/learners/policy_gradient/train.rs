//! A policy-gradient run: many seeds as one population (every seed's policy and value networks
//! stacked, one batched forward pass to act, one batched gradient step to learn), each seed what
//! it would be alone, bit for bit. Each seed steps `n_envs` lanes of its task, collects a rollout,
//! learns from it as its method says, and is evaluated greedily every `eval_interval`
//! environment steps; it leaves the population once solved (with `stop_when_solved`), out of
//! budget or stopped, its checkpoints written as every network learner's are (`best/`, `last/`),
//! read by every model command. `last/` is written at every evaluation and on a stop, with what
//! resuming needs to go on in `last/state-<step>/`.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use burn::module::Module as _;
use burn::optim::GradientsParams;
use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Int, Tensor, TensorData};
use rand::Rng as _;
use serde::Serialize;

use super::config::{Method, PgConfig};
use super::rollout::{Rollout, advantages};
use crate::learners::dqn::checkpoint::Counters;
use crate::learners::dqn::run_folder::{CONFIG_FILE, METRICS_FILE};
use crate::learners::dqn::seeds::SeedsOptions;
use crate::learners::logs::{Logs, RunLogs};
use crate::learners::population::adam::PopulationAdam;
use crate::learners::population::{Population, clip_global_norm_per_seed};
use crate::rng::{self, Rng};
use crate::stats::aggregate::{Interval, iqm_interval};
use crate::stats::{Quartiles, SeedRange};
use crate::store::write_atomic;
use crate::tasks::{Status, VecEnv};

use super::members::{
    Flags, LogStd, Networks, Record, Seed, end_episode, end_logged, evaluate_if_due, floats,
    gaussian_entropy, gaussian_log_prob, init_networks, learning_rates, leave, stack_values,
};
pub use super::members::{PgError, PgReport};

/// One line of `metrics.jsonl`: an update as it ended, the training scalars named as SB3 logs
/// them (without their `train/` and `rollout/` prefixes), each the mean over the update's
/// minibatches.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Update {
    /// Updates finished, this one included.
    pub update: u64,
    pub env_steps: u64,
    pub total_timesteps: u64,
    pub episodes: u64,
    /// Mean return and length of the last 100 training episodes (none before the first ends).
    pub ep_rew_mean: Option<f64>,
    pub ep_len_mean: Option<f64>,
    pub policy_gradient_loss: f64,
    pub value_loss: f64,
    /// Minus the mean entropy of the policy.
    pub entropy_loss: f64,
    /// PPO's estimate of the KL divergence from the rollout's policy, `mean((r - 1) - log r)`.
    pub approx_kl: f64,
    /// Share of rows whose probability ratio was clipped.
    pub clip_fraction: f64,
    /// `1 - Var(returns - values) / Var(returns)` over the rollout.
    pub explained_variance: f64,
    pub learning_rate: f64,
    /// PPO's clip range at this update.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clip_range: Option<f64>,
    /// A Gaussian policy's standard deviation after the update.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub std: Option<f64>,
    /// The greedy evaluation's mean return, on updates that evaluate.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eval_mean: Option<f64>,
    pub wall_seconds: f64,
}

/// One seed's rollout, rows in the order the update reads them.
#[derive(Default)]
struct SeedRows {
    obs: Vec<f32>,
    /// Action indices (as f32), or a Gaussian policy's unclipped continuous actions.
    actions: Vec<f32>,
    log_probs: Vec<f32>,
    advantages: Vec<f32>,
    returns: Vec<f32>,
    values: Vec<f32>,
}

impl SeedRows {
    fn len(&self) -> usize {
        self.actions.len()
    }
}

/// One minibatch of every seed, `rows` each (seed after seed), rows past a seed's own weighing 0.
struct Minibatch {
    rows: usize,
    obs: Vec<f32>,
    actions: Vec<f32>,
    log_probs: Vec<f32>,
    advantages: Vec<f32>,
    returns: Vec<f32>,
    weights: Vec<f32>,
}

impl Minibatch {
    /// The minibatch as chunks of `rows` rows each (seed after seed in each), the last padded
    /// with rows weighing 0. Summing the chunks' losses gives a seed the gradient it has alone
    /// whatever the population pads it to: a seed's rows fill the same chunks either way, and a
    /// chunk of rows weighing 0 adds an exact 0; one long batch would not, as the matrix
    /// products' sums over rows are grouped by how many rows there are.
    fn chunks(self, rows: usize) -> Vec<Minibatch> {
        let seeds = self.actions.len() / self.rows.max(1);
        let width = self.obs.len() / self.actions.len().max(1);
        let count = self.rows.div_ceil(rows).max(1);
        (0..count)
            .map(|c| {
                let mut part = Minibatch {
                    rows,
                    obs: vec![0.0; seeds * rows * width],
                    actions: vec![0.0; seeds * rows],
                    log_probs: vec![0.0; seeds * rows],
                    advantages: vec![0.0; seeds * rows],
                    returns: vec![0.0; seeds * rows],
                    weights: vec![0.0; seeds * rows],
                };
                let from = c * rows;
                let taken = rows.min(self.rows - from);
                for s in 0..seeds {
                    let (src, dst) = (s * self.rows + from, s * rows);
                    let span = src..src + taken;
                    part.obs[dst * width..(dst + taken) * width]
                        .copy_from_slice(&self.obs[span.start * width..span.end * width]);
                    part.actions[dst..dst + taken].copy_from_slice(&self.actions[span.clone()]);
                    part.log_probs[dst..dst + taken].copy_from_slice(&self.log_probs[span.clone()]);
                    part.advantages[dst..dst + taken]
                        .copy_from_slice(&self.advantages[span.clone()]);
                    part.returns[dst..dst + taken].copy_from_slice(&self.returns[span.clone()]);
                    part.weights[dst..dst + taken].copy_from_slice(&self.weights[span]);
                }
                part
            })
            .collect()
    }
}

/// Rows per chunk of a REINFORCE update, whose seeds' rollouts differ in length.
const CHUNK_ROWS: usize = 256;

/// The number of scalars a gradient step reports per seed: the policy-gradient, value and entropy
/// losses, the approximate KL and the clip fraction.
const STATS: usize = 5;

/// The networks as they act during one rollout: without autodiff, taken once per rollout (the
/// weights do not change until it ends).
struct Acting {
    policy: Population,
    value: Population,
    log_std: Option<Population>,
    device: Device,
}

impl Acting {
    /// Every seed's policy's log-probabilities `[seeds, rows, actions]` (a Gaussian policy's
    /// means `[seeds, rows]`) and values `[seeds, rows]` for its own rows of `obs`.
    fn act(&self, obs: Vec<f32>, rows: usize) -> (Vec<f32>, Vec<f32>) {
        let values = self.values(obs.clone(), rows);
        let out = self
            .policy
            .forward(self.policy.input(obs, rows, &self.device));
        match self.log_std {
            Some(_) => (floats(out), values),
            None => (floats(log_softmax(out, 2)), values),
        }
    }

    /// A Gaussian policy's standard deviation of every seed.
    fn scales(&self, heads: &Population) -> Vec<f32> {
        floats(LogStd::forward(heads, 1, &self.device).exp())
    }

    /// A Gaussian policy's log-probabilities of `actions` given `means` (both `[seeds, rows]`),
    /// computed as the loss computes them.
    fn gaussian_log_probs(
        &self,
        heads: &Population,
        means: &[f32],
        actions: &[f32],
        rows: usize,
    ) -> Vec<f32> {
        let seeds = heads.len();
        let column = |v: &[f32]| {
            Tensor::<3>::from_data(TensorData::new(v.to_vec(), [seeds, rows, 1]), &self.device)
        };
        let log_std = LogStd::forward(heads, rows, &self.device);
        floats(gaussian_log_prob(column(means), log_std, column(actions)))
    }

    /// Every seed's value estimates for its own rows of `obs`.
    fn values(&self, obs: Vec<f32>, rows: usize) -> Vec<f32> {
        floats(
            self.value
                .forward(self.value.input(obs, rows, &self.device)),
        )
    }
}

impl Networks {
    /// The networks for acting in the next rollout.
    fn acting(&self) -> Acting {
        Acting {
            policy: self.policy.valid(),
            value: self.value.valid(),
            log_std: self.log_std.as_ref().map(|h| h.heads.valid()),
            device: self.plain.clone(),
        }
    }

    /// Every seed's loss on its own rows of `batch` (`[seeds, 1, 1]`, with autodiff) and its
    /// [`STATS`] scalars (`[seeds, 1, STATS]`, without).
    fn loss(
        &self,
        config: &PgConfig,
        clip: Option<f64>,
        batch: Minibatch,
    ) -> (Tensor<3>, Tensor<3>) {
        let seeds = self.policy.len();
        let device = &self.device;
        let rows = batch.rows;
        let column = |values: Vec<f32>| {
            Tensor::<3>::from_data(TensorData::new(values, [seeds, rows, 1]), device)
        };
        let obs = self.policy.input(batch.obs.clone(), rows, device);
        let value_obs = self.value.input(batch.obs, rows, device);
        let old = column(batch.log_probs);
        let adv = column(batch.advantages);
        let returns = column(batch.returns);
        let weights = column(batch.weights);

        let out = self.policy.forward(obs);
        let (log_prob, entropy) = match &self.log_std {
            Some(head) => {
                let log_std = LogStd::forward(&head.heads, rows, device);
                let actions = column(batch.actions);
                (
                    gaussian_log_prob(out, log_std.clone(), actions),
                    gaussian_entropy(log_std),
                )
            }
            None => {
                let indices = batch.actions.iter().map(|&a| a as i64).collect();
                let actions =
                    Tensor::<3, Int>::from_data(TensorData::new(indices, [seeds, rows, 1]), device);
                let all = log_softmax(out, 2);
                let log_prob = all.clone().gather(2, actions);
                (log_prob, all.clone().exp().mul(all).sum_dim(2).neg())
            }
        };
        let log_ratio = log_prob.clone().sub(old);
        let ratio = log_ratio.clone().exp();
        let pg_term = match clip {
            Some(c) => {
                let clipped = ratio.clone().clamp(1.0 - c, 1.0 + c);
                adv.clone()
                    .mul(ratio.clone())
                    .min_pair(adv.mul(clipped))
                    .neg()
            }
            None => adv.mul(log_prob).neg(),
        };
        let weighted = |t: Tensor<3>| t.mul(weights.clone()).sum_dim(1);
        let pg_loss = weighted(pg_term);
        let value = self.value.forward(value_obs);
        let value_loss = weighted(returns.sub(value).powi_scalar(2));
        let entropy_loss = weighted(entropy).neg();
        let loss = pg_loss
            .clone()
            .add(entropy_loss.clone().mul_scalar(config.ent_coef))
            .add(value_loss.clone().mul_scalar(config.vf_coef));
        let ratio = ratio.detach();
        let approx_kl = weighted(ratio.clone().sub_scalar(1.0).sub(log_ratio.detach()));
        let clipped = ratio
            .sub_scalar(1.0)
            .abs()
            .greater_elem(clip.unwrap_or(f64::INFINITY))
            .float();
        let stats = Tensor::cat(
            vec![
                pg_loss.detach(),
                value_loss.detach(),
                entropy_loss.detach(),
                approx_kl,
                weighted(clipped),
            ],
            2,
        );
        (loss, stats.inner())
    }

    /// One gradient step of every seed on its own rows of `parts` (a minibatch, or the chunks of
    /// one, summed); the loss minimised is the sum of the seeds' losses, so each seed's gradient
    /// is the one it would have alone. Returns each seed's [`STATS`] scalars, as a tensor to sum
    /// over the update's steps.
    fn gradient_step(
        &mut self,
        config: &PgConfig,
        clip: Option<f64>,
        rates: &[f64],
        parts: Vec<Minibatch>,
    ) -> Tensor<3> {
        let mut total: Option<(Tensor<3>, Tensor<3>)> = None;
        for part in parts {
            let (loss, stats) = self.loss(config, clip, part);
            total = Some(match total.take() {
                None => (loss, stats),
                Some((l, s)) => (l.add(loss), s.add(stats)),
            });
        }
        let (loss, stats) = total.expect("a gradient step has rows");
        let mut grads = loss.sum().backward();
        let mut policy_grads = GradientsParams::from_module(&mut grads, &self.policy);
        let mut value_grads = GradientsParams::from_module(&mut grads, &self.value);
        let mut std_grads = self
            .log_std
            .as_ref()
            .map(|h| GradientsParams::from_module(&mut grads, &h.heads));
        if let Some(max) = config.max_grad_norm {
            let mut parts = vec![
                (&mut policy_grads, &self.policy),
                (&mut value_grads, &self.value),
            ];
            if let (Some(g), Some(h)) = (std_grads.as_mut(), &self.log_std) {
                parts.push((g, &h.heads));
            }
            clip_global_norm_per_seed(&mut parts, max as f32);
        }
        // Adam takes each population by value; an empty one stands in meanwhile.
        let activation = self.policy.activation;
        let empty = || Population {
            layers: Vec::new(),
            activation,
            input: None,
        };
        let policy = std::mem::replace(&mut self.policy, empty());
        self.policy = self.policy_adam.step_each(rates, policy, &mut policy_grads);
        let value = std::mem::replace(&mut self.value, empty());
        self.value = self.value_adam.step_each(rates, value, &mut value_grads);
        if let (Some(head), Some(grads)) = (self.log_std.as_mut(), std_grads.as_mut()) {
            let heads = std::mem::replace(&mut head.heads, empty());
            head.heads = head.adam.step_each(rates, heads, grads);
        }
        stats
    }
}

/// Trains every seed of `seeds` as one population, seed `seeds[i]` writing its run folder to
/// `dirs[i]` where given (which must exist and be the run's own), with the `logs` besides
/// `metrics.jsonl` (TensorBoard, `progress.csv`, SB3's PPO and A2C names). `on_done` sees each seed's
/// report as it leaves. A seed's run depends on its seed alone, not on the population it trains
/// in.
///
/// # Panics
/// If `dirs` is not one entry per seed.
pub fn train_population(
    config: &PgConfig,
    seeds: &[u64],
    dirs: &[Option<PathBuf>],
    logs: Logs,
    stop: Option<&AtomicBool>,
    on_done: &mut dyn FnMut(Result<PgReport, (u64, PgError)>),
) -> Result<(), PgError> {
    config.validate()?;
    assert_eq!(seeds.len(), dirs.len(), "a folder (or none) per seed");
    if seeds.is_empty() {
        return Ok(());
    }
    let plain = crate::learners::dqn::config::Backend::Flex.device();
    let device = plain.clone().autodiff();
    let mut members = Vec::new();
    let (mut policies, mut values) = (Vec::new(), Vec::new());
    for (&seed, dir) in seeds.iter().zip(dirs) {
        let mut rng = rng::seeded(seed);
        let (policy, value) = init_networks(config, &mut rng, &device);
        policies.push(policy);
        values.push(value);
        // Lane seeds below 2^32, as Gymnasium's reset takes any of them.
        let env = VecEnv::new(
            &config.env,
            (0..config.n_envs).map(|_| rng.next_u64() >> 32),
        );
        let mut run_logs = None;
        if let Some(dir) = dir {
            let text = config.to_toml().expect("a valid config serialises");
            write_atomic(&dir.join(CONFIG_FILE), text.as_bytes())?;
            write_atomic(&dir.join(METRICS_FILE), b"")?;
            if logs != Logs::NONE {
                crate::learners::logs::remove_from(dir)?;
                run_logs = Some(RunLogs::open_with(dir, logs, None, config.log_columns())?);
            }
        }
        let counters = Counters {
            env_steps: 0,
            gradient_steps: 0,
            episodes: 0,
        };
        let report = PgReport {
            seed,
            method: config.method.name(),
            updates: 0,
            counters,
            wall_seconds: 0.0,
            solved: false,
            solved_at: None,
            best: None,
            evaluations: Vec::new(),
            interrupted: false,
            best_network: None,
        };
        let starts = vec![true; config.n_envs];
        let mut member = Seed::new(config, rng, env, starts, report, dir.clone(), 0.0);
        member.next_eval = config.eval_interval;
        member.logs = run_logs;
        member.replay = config
            .is_off_policy()
            .then(|| super::members::replay_of(config));
        members.push(member);
    }
    let policy = Population::stack(&policies, &device);
    let value = stack_values(&values, &device);
    let epsilon = config.adam_epsilon as f32;
    let nets = Networks {
        policy_adam: PopulationAdam::new(epsilon, &policy),
        value_adam: PopulationAdam::new(epsilon, &value),
        log_std: config
            .gaussian()
            .then(|| LogStd::new(config.log_std_init, seeds.len(), epsilon, &device)),
        off_policy: config.is_off_policy().then(|| {
            super::members::OffPolicyParts::new(&value, &policy, config, seeds.len(), &device)
        }),
        policy,
        value,
        plain,
        device,
    };
    run(config, members, nets, stop, on_done)
}

/// Trains `members` (whose networks and Adam states are `nets`, seed for seed) until every seed
/// has left.
pub(super) fn run(
    config: &PgConfig,
    mut members: Vec<Seed>,
    mut nets: Networks,
    stop: Option<&AtomicBool>,
    on_done: &mut dyn FnMut(Result<PgReport, (u64, PgError)>),
) -> Result<(), PgError> {
    if config.is_off_policy() {
        return super::off_policy::run(config, members, nets, stop, on_done);
    }
    while !members.is_empty() {
        let rows = match config.method {
            Method::Reinforce { .. } => collect_episodes(config, &nets.acting(), &mut members),
            Method::Ppo {
                n_steps,
                gae_lambda,
                ..
            }
            | Method::A2c {
                n_steps,
                gae_lambda,
                ..
            } => collect_rollout(config, &nets.acting(), &mut members, n_steps, gae_lambda)?,
            Method::Sac { .. } | Method::Td3 { .. } => {
                unreachable!("SAC and TD3 run their own loop")
            }
        };
        let stats = learn(config, &mut nets, &mut members, &rows);
        let stopped = stop.is_some_and(|s| s.load(Ordering::Relaxed));
        let outcomes = members
            .iter_mut()
            .zip(stats.iter().zip(&rows))
            .enumerate()
            .map(|(i, (member, (stats, rows)))| {
                end_update(config, &nets, i, member, stats, rows, stopped)
            })
            .collect();
        leave(&mut members, &mut nets, outcomes, on_done);
    }
    Ok(())
}

/// Samples an action from log-probabilities with one uniform draw (inverse CDF, in f64).
fn sample(log_probs: &[f32], rng: &mut Rng) -> usize {
    let u = rng::next_double(rng);
    let mut cumulative = 0.0;
    for (a, &lp) in log_probs.iter().enumerate() {
        cumulative += f64::from(lp).exp();
        if u < cumulative {
            return a;
        }
    }
    log_probs.len() - 1
}

/// One step of every lane of every seed, per seed and lane (`[seeds, lanes]`): the action (an
/// index as f32, or a Gaussian policy's unclipped action), its log-probability, the
/// observation's value, the reward (as f32) and the lane's status after the step.
struct StepOut {
    actions: Vec<f32>,
    log_probs: Vec<f32>,
    values: Vec<f32>,
    rewards: Vec<f32>,
    status: Vec<Status>,
}

/// Steps every running lane (all, or those marked in `running`) of every seed with an action
/// sampled from its seed's policy; a lane cut off by the step limit leaves the observation it
/// was cut off at in `terminal` (`[seeds, lanes, obs]`). A Gaussian policy's action is its mean
/// plus its standard deviation times a standard normal draw, clipped to the task's bounds to
/// step the task (SB3's `np.clip`) and returned unclipped, as SB3 stores it.
fn step_all(
    config: &PgConfig,
    nets: &Acting,
    members: &mut [Seed],
    running: Option<&[bool]>,
    terminal: &mut [f32],
) -> StepOut {
    let lanes = members[0].starts.len();
    let width = members[0].obs.len() / lanes;
    let obs: Vec<f32> = members.iter().flat_map(|m| m.obs.iter().copied()).collect();
    let (policy, values) = nets.act(obs, lanes);
    let n = members.len() * lanes;
    let mut out = StepOut {
        actions: vec![0.0; n],
        log_probs: vec![0.0; n],
        values,
        rewards: vec![0.0; n],
        status: vec![Status::Running; n],
    };
    let is_running = |i: usize| running.is_none_or(|r| r[i]);
    match (&nets.log_std, config.env.continuous_bounds()) {
        (Some(heads), Some((low, high))) => {
            let scales = nets.scales(heads);
            for (s, member) in members.iter_mut().enumerate() {
                let mut clipped = vec![0.0; lanes];
                for (l, c) in clipped.iter_mut().enumerate() {
                    let i = s * lanes + l;
                    if is_running(i) {
                        let noise = rng::standard_normal(&mut member.rng) as f32;
                        out.actions[i] = policy[i] + scales[s] * noise;
                        *c = out.actions[i].clamp(low, high);
                    }
                }
                member
                    .env
                    .step_continuous(&clipped, None)
                    .expect("a Gaussian policy's task has a continuous action (validated)");
            }
            out.log_probs = nets.gaussian_log_probs(heads, &policy, &out.actions, lanes);
        }
        _ => {
            let count = config.env.actions();
            for (s, member) in members.iter_mut().enumerate() {
                let mut actions = vec![0; lanes];
                for (l, action) in actions.iter_mut().enumerate() {
                    let i = s * lanes + l;
                    if is_running(i) {
                        let row = &policy[i * count..(i + 1) * count];
                        *action = sample(row, &mut member.rng);
                        out.actions[i] = *action as f32;
                        out.log_probs[i] = row[*action];
                    }
                }
                member.env.step(&actions);
            }
        }
    }
    for (s, member) in members.iter_mut().enumerate() {
        for l in 0..lanes {
            let i = s * lanes + l;
            if !is_running(i) {
                out.status[i] = Status::Terminated;
                continue;
            }
            member.counters.env_steps += 1;
            out.rewards[i] = member.env.last_reward(l) as f32;
            out.status[i] = member.env.status(l);
            member
                .env
                .observe(l, &mut member.obs[l * width..(l + 1) * width]);
            if out.status[i] == Status::Truncated {
                terminal[i * width..(i + 1) * width]
                    .copy_from_slice(&member.obs[l * width..(l + 1) * width]);
            }
        }
    }
    out
}

/// Adds `gamma` times the value of the observation a truncated lane was cut off at to its
/// reward, as SB3 does (`rewards[idx] += gamma * terminal_value`, in float32).
fn bootstrap_truncated(
    config: &PgConfig,
    nets: &Acting,
    lanes: usize,
    step: &mut StepOut,
    terminal: &[f32],
) {
    if step.status.contains(&Status::Truncated) {
        let values = nets.values(terminal.to_vec(), lanes);
        let gamma = config.gamma as f32;
        for (i, status) in step.status.iter().enumerate() {
            if *status == Status::Truncated {
                step.rewards[i] += gamma * values[i];
            }
        }
    }
}

/// PPO's and A2C's rollout: `n_steps` steps of every lane, episodes reset as they end, then
/// each seed's GAE advantages; rows step-major (step `t` of lane `l` at `t * lanes + l`).
fn collect_rollout(
    config: &PgConfig,
    nets: &Acting,
    members: &mut [Seed],
    n_steps: usize,
    gae_lambda: f64,
) -> Result<Vec<SeedRows>, PgError> {
    let lanes = config.n_envs;
    let width = config.env.obs_dim();
    let seeds = members.len();
    let per_seed = n_steps * lanes;
    let mut rows: Vec<SeedRows> = (0..seeds).map(|_| SeedRows::default()).collect();
    let mut rewards = vec![Vec::with_capacity(per_seed); seeds];
    let mut starts = vec![Vec::with_capacity(per_seed); seeds];
    let mut terminal = vec![0.0; seeds * lanes * width];
    for _ in 0..n_steps {
        for (s, member) in members.iter().enumerate() {
            rows[s].obs.extend_from_slice(&member.obs);
            starts[s].extend_from_slice(&member.starts);
        }
        let mut step = step_all(config, nets, members, None, &mut terminal);
        bootstrap_truncated(config, nets, lanes, &mut step, &terminal);
        for (s, member) in members.iter_mut().enumerate() {
            for l in 0..lanes {
                let i = s * lanes + l;
                let r = &mut rows[s];
                r.actions.push(step.actions[i]);
                r.log_probs.push(step.log_probs[i]);
                r.values.push(step.values[i]);
                rewards[s].push(step.rewards[i]);
                let done = step.status[i] != Status::Running;
                member.starts[l] = done;
                if done {
                    end_episode(member, l);
                    member.env.reset_lane(l);
                    member
                        .env
                        .observe(l, &mut member.obs[l * width..(l + 1) * width]);
                }
            }
        }
    }
    let obs: Vec<f32> = members.iter().flat_map(|m| m.obs.iter().copied()).collect();
    let last_values = nets.values(obs, lanes);
    for s in 0..seeds {
        let a = advantages(
            &Rollout {
                lanes,
                rewards: &rewards[s],
                values: &rows[s].values,
                episode_starts: &starts[s],
                last_values: &last_values[s * lanes..(s + 1) * lanes],
                // Each lane's last step ended its episode if its next observation starts one.
                dones: &members[s].starts,
            },
            config.gamma,
            gae_lambda,
        )?;
        rows[s].advantages = a.advantages;
        rows[s].returns = a.returns;
    }
    Ok(rows)
}

/// REINFORCE's rollout: every lane plays one whole episode; each seed's rows are its lanes'
/// episodes one after another, with Monte Carlo returns (GAE with lambda 1 cut at each
/// episode's end, a truncated one bootstrapped by its reward).
fn collect_episodes(config: &PgConfig, nets: &Acting, members: &mut [Seed]) -> Vec<SeedRows> {
    let lanes = config.n_envs;
    let width = config.env.obs_dim();
    let seeds = members.len();
    let n = seeds * lanes;
    // Per seed and lane: observations, actions, log-probabilities, values, rewards.
    let mut episodes: Vec<SeedRows> = (0..n).map(|_| SeedRows::default()).collect();
    let mut rewards: Vec<Vec<f32>> = vec![Vec::new(); n];
    let mut running = vec![true; n];
    let mut terminal = vec![0.0; n * width];
    while running.contains(&true) {
        for (s, member) in members.iter().enumerate() {
            for l in 0..lanes {
                if running[s * lanes + l] {
                    episodes[s * lanes + l]
                        .obs
                        .extend_from_slice(&member.obs[l * width..(l + 1) * width]);
                }
            }
        }
        let mut step = step_all(config, nets, members, Some(&running), &mut terminal);
        bootstrap_truncated(config, nets, lanes, &mut step, &terminal);
        for (s, member) in members.iter_mut().enumerate() {
            for l in 0..lanes {
                let i = s * lanes + l;
                if !running[i] {
                    continue;
                }
                let e = &mut episodes[i];
                e.actions.push(step.actions[i]);
                e.log_probs.push(step.log_probs[i]);
                e.values.push(step.values[i]);
                rewards[i].push(step.rewards[i]);
                if step.status[i] != Status::Running {
                    running[i] = false;
                    end_episode(member, l);
                }
            }
        }
    }
    let mut rows: Vec<SeedRows> = (0..seeds).map(|_| SeedRows::default()).collect();
    for (i, mut e) in episodes.into_iter().enumerate() {
        let steps = e.len();
        let mut starts = vec![false; steps];
        starts[0] = true;
        let a = advantages(
            &Rollout {
                lanes: 1,
                rewards: &rewards[i],
                values: &e.values,
                episode_starts: &starts,
                last_values: &[0.0],
                dones: &[true],
            },
            config.gamma,
            1.0,
        )
        .expect("an episode's arrays have one entry per step");
        let r = &mut rows[i / lanes];
        r.obs.append(&mut e.obs);
        r.actions.append(&mut e.actions);
        r.log_probs.append(&mut e.log_probs);
        r.values.append(&mut e.values);
        r.advantages.extend(a.advantages);
        r.returns.extend(a.returns);
    }
    for (member, r) in members.iter_mut().zip(&rows) {
        debug_assert_eq!(r.obs.len(), r.len() * width);
        // The next rollout starts every lane afresh.
        member.env.reset_done();
        for l in 0..lanes {
            member
                .env
                .observe(l, &mut member.obs[l * width..(l + 1) * width]);
        }
        member.starts = vec![true; lanes];
    }
    rows
}

/// SB3's advantage normalisation: `(a - mean) / (std + 1e-8)`, `std` with Bessel's correction
/// (torch's default), over the rows given; left alone for a single row.
fn normalise(advantages: &mut [f32]) {
    let n = advantages.len();
    if n < 2 {
        return;
    }
    let mean = advantages.iter().map(|&a| f64::from(a)).sum::<f64>() / n as f64;
    let var = advantages
        .iter()
        .map(|&a| (f64::from(a) - mean).powi(2))
        .sum::<f64>()
        / (n - 1) as f64;
    let (mean, std) = (mean as f32, var.sqrt() as f32);
    for a in advantages {
        *a = (*a - mean) / (std + 1e-8);
    }
}

/// The update's gradient steps for every seed; returns each seed's mean [`STATS`] over them.
fn learn(
    config: &PgConfig,
    nets: &mut Networks,
    members: &mut [Seed],
    rows: &[SeedRows],
) -> Vec<[f64; STATS]> {
    let width = config.env.obs_dim();
    let rates = learning_rates(config, members);
    // Rows `order[s]` of every seed, each weighing 1/n over its own; a seed with fewer rows
    // than the longest is padded with rows weighing 0.
    let minibatch = |orders: &[Vec<usize>], normalize: bool| -> Minibatch {
        let rows_max = orders.iter().map(Vec::len).max().unwrap_or(0);
        let seeds = orders.len();
        let mut b = Minibatch {
            rows: rows_max,
            obs: vec![0.0; seeds * rows_max * width],
            actions: vec![0.0; seeds * rows_max],
            log_probs: vec![0.0; seeds * rows_max],
            advantages: vec![0.0; seeds * rows_max],
            returns: vec![0.0; seeds * rows_max],
            weights: vec![0.0; seeds * rows_max],
        };
        for (s, order) in orders.iter().enumerate() {
            let r = &rows[s];
            let base = s * rows_max;
            let mut adv: Vec<f32> = order.iter().map(|&k| r.advantages[k]).collect();
            if normalize {
                normalise(&mut adv);
            }
            let w = 1.0 / order.len() as f32;
            for (j, &k) in order.iter().enumerate() {
                let at = base + j;
                b.obs[at * width..(at + 1) * width]
                    .copy_from_slice(&r.obs[k * width..(k + 1) * width]);
                b.actions[at] = r.actions[k];
                b.log_probs[at] = r.log_probs[k];
                b.advantages[at] = adv[j];
                b.returns[at] = r.returns[k];
                b.weights[at] = w;
            }
        }
        b
    };
    let seeds = members.len();
    let mut sum: Option<Tensor<3>> = None;
    let mut steps = 0u64;
    let mut add = |t: Tensor<3>| {
        sum = Some(match sum.take() {
            None => t,
            Some(s) => s.add(t),
        });
    };
    match config.method {
        Method::Ppo {
            n_epochs,
            batch_size,
            clip_range,
            clip_range_schedule,
            normalize_advantage,
            ..
        } => {
            let clip = clip_range_schedule.value(
                clip_range,
                members[0].counters.env_steps,
                config.total_timesteps,
            );
            let n = rows[0].len();
            for _ in 0..n_epochs {
                let perms: Vec<Vec<usize>> = members
                    .iter_mut()
                    .map(|m| permutation(n, &mut m.rng))
                    .collect();
                for start in (0..n).step_by(batch_size) {
                    let end = (start + batch_size).min(n);
                    let orders: Vec<Vec<usize>> =
                        perms.iter().map(|p| p[start..end].to_vec()).collect();
                    let b = minibatch(&orders, normalize_advantage);
                    add(nets.gradient_step(config, Some(clip), &rates, vec![b]));
                    steps += 1;
                }
            }
        }
        Method::A2c {
            normalize_advantage,
            ..
        }
        | Method::Reinforce {
            normalize_advantage,
        } => {
            let orders: Vec<Vec<usize>> = rows.iter().map(|r| (0..r.len()).collect()).collect();
            let b = minibatch(&orders, normalize_advantage);
            // A2C's seeds' rollouts are all of one length; REINFORCE's differ.
            let parts = if matches!(config.method, Method::Reinforce { .. }) {
                b.chunks(CHUNK_ROWS)
            } else {
                vec![b]
            };
            add(nets.gradient_step(config, None, &rates, parts));
            steps = 1;
        }
        Method::Sac { .. } | Method::Td3 { .. } => {
            unreachable!("SAC and TD3 learn in their own loop")
        }
    }
    for m in members.iter_mut() {
        m.counters.gradient_steps += steps;
    }
    let totals = floats(sum.expect("an update takes at least one gradient step"));
    (0..seeds)
        .map(|s| std::array::from_fn(|k| f64::from(totals[s * STATS + k]) / steps as f64))
        .collect()
}

/// A uniform random permutation of `0..n` (Fisher-Yates, from the top).
fn permutation(n: usize, rng: &mut Rng) -> Vec<usize> {
    let mut p: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        let j = rng::below(rng, i + 1);
        p.swap(i, j);
    }
    p
}

/// `1 - Var(returns - values) / Var(returns)` (population variances), NaN when the returns do
/// not vary, as SB3's `explained_variance` gives.
fn explained_variance(values: &[f32], returns: &[f32]) -> f64 {
    let var = |v: &mut dyn Iterator<Item = f64>| {
        let v: Vec<f64> = v.collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64
    };
    let of_returns = var(&mut returns.iter().map(|&r| f64::from(r)));
    if of_returns == 0.0 {
        return f64::NAN;
    }
    let residual = var(&mut returns
        .iter()
        .zip(values)
        .map(|(&r, &v)| f64::from(r) - f64::from(v)));
    1.0 - residual / of_returns
}

/// After seed `i`'s update: its metrics line, its evaluation when due (and `best/`), and whether
/// it leaves (solved, out of budget or stopped).
fn end_update(
    config: &PgConfig,
    nets: &Networks,
    i: usize,
    member: &mut Seed,
    stats: &[f64; STATS],
    rows: &SeedRows,
    stopped: bool,
) -> Result<bool, PgError> {
    member.report.updates += 1;
    let c = member.counters;
    if stats.iter().any(|v| !v.is_finite()) {
        return Err(PgError::Diverged {
            seed: member.report.seed,
            env_steps: c.env_steps,
        });
    }
    let spent = c.env_steps >= config.total_timesteps;
    let (due, eval_mean) = evaluate_if_due(config, nets, i, member, spent)?;
    let (ep_rew_mean, ep_len_mean) = member.recent_means();
    let line = Update {
        update: member.report.updates,
        env_steps: c.env_steps,
        total_timesteps: config.total_timesteps,
        episodes: c.episodes,
        ep_rew_mean,
        ep_len_mean,
        policy_gradient_loss: stats[0],
        value_loss: stats[1],
        entropy_loss: stats[2],
        approx_kl: stats[3],
        clip_fraction: stats[4],
        explained_variance: explained_variance(&rows.values, &rows.returns),
        learning_rate: config.learning_rate_schedule.value(
            config.learning_rate,
            c.env_steps,
            config.total_timesteps,
        ),
        clip_range: match config.method {
            Method::Ppo {
                clip_range,
                clip_range_schedule,
                ..
            } => Some(clip_range_schedule.value(clip_range, c.env_steps, config.total_timesteps)),
            _ => None,
        },
        std: nets.scale(i),
        eval_mean,
        wall_seconds: member.wall(),
    };
    let n_updates = match config.method {
        Method::Ppo { n_epochs, .. } => line.update * n_epochs as u64,
        _ => line.update,
    };
    let scalars = [
        (
            "train/policy_gradient_loss",
            Some(line.policy_gradient_loss),
        ),
        ("train/value_loss", Some(line.value_loss)),
        ("train/entropy_loss", Some(line.entropy_loss)),
        ("train/approx_kl", Some(line.approx_kl)),
        ("train/clip_fraction", Some(line.clip_fraction)),
        ("train/explained_variance", Some(line.explained_variance)),
        ("train/learning_rate", Some(line.learning_rate)),
        ("train/n_updates", Some(n_updates as f64)),
        ("rollout/ep_rew_mean", line.ep_rew_mean),
        ("rollout/ep_len_mean", line.ep_len_mean),
        ("train/clip_range", line.clip_range),
        ("train/std", line.std),
        ("eval/mean_reward", line.eval_mean),
    ];
    let record = Record {
        wall_seconds: line.wall_seconds,
        scalars: &scalars,
    };
    let flags = Flags {
        due,
        stopped,
        spent,
    };
    end_logged(config, nets, i, member, &line, record, flags)
}

/// Trains one seed alone, writing its run folder (with `logs`) to `out` where given.
pub fn train(
    config: &PgConfig,
    seed: u64,
    out: Option<&Path>,
    logs: Logs,
    stop: Option<&AtomicBool>,
) -> Result<PgReport, PgError> {
    let mut result = None;
    train_population(
        config,
        &[seed],
        &[out.map(Path::to_path_buf)],
        logs,
        stop,
        &mut |r| result = Some(r),
    )?;
    result
        .expect("the seed leaves before the population ends")
        .map_err(|(_, e)| e)
}

/// One seed of a multi-seed run.
#[derive(Debug, Clone, Serialize)]
pub struct PgRow {
    pub seed: u64,
    pub solved: bool,
    /// Environment steps, updates and wall seconds at the solving evaluation.
    pub env_steps: Option<u64>,
    pub wall_seconds: Option<f64>,
    pub updates: Option<u64>,
    pub best_mean: Option<f64>,
    /// Stopped (by Ctrl-C) before solving or spending its budget; its `last/` resumes it.
    pub interrupted: bool,
    /// Why the run failed, if it did.
    pub error: Option<String>,
}

impl PgRow {
    fn of(seed: u64, result: Result<&PgReport, &PgError>) -> PgRow {
        match result {
            Ok(r) => PgRow {
                seed,
                solved: r.solved,
                env_steps: r.solved_at.as_ref().map(|e| e.env_steps),
                wall_seconds: r.solved_at.as_ref().map(|e| e.wall_seconds),
                updates: r.solved.then_some(r.updates),
                best_mean: r.best.as_ref().map(|e| e.mean),
                interrupted: r.interrupted,
                error: None,
            },
            Err(e) => PgRow {
                seed,
                solved: false,
                env_steps: None,
                wall_seconds: None,
                updates: None,
                best_mean: None,
                interrupted: false,
                error: Some(e.to_string()),
            },
        }
    }
}

/// Many seeds of one config.
#[derive(Debug, Clone, Serialize)]
pub struct PgSeeds {
    pub method: &'static str,
    pub seeds: SeedRange,
    pub threads: usize,
    pub rows: Vec<PgRow>,
    pub solved: usize,
    pub total_wall_seconds: f64,
    /// The environment-step budget, at which seeds that did not solve are counted.
    pub budget: u64,
    /// Over the solved seeds.
    pub env_steps: Option<Quartiles>,
    pub wall_seconds: Option<Quartiles>,
    /// Over every seed that ran, unsolved ones at the budget: quartiles and IQM [95% CI].
    pub env_steps_all: Option<Quartiles>,
    pub env_steps_iqm: Option<Interval>,
    /// Every seed's best evaluation mean: quartiles and IQM [95% CI].
    pub best_eval: Option<Quartiles>,
    pub best_eval_iqm: Option<Interval>,
}

/// Trains every seed, seed `N` writing `out/seed-N/` (made here) with its `logs`, in populations
/// of consecutive seeds on `threads` threads: populations of `population` seeds, or by default
/// one per thread (the options are the DQN's).
/// A seed's results do not depend on its population. `on_done` sees every seed's row as it
/// leaves (called from the training threads).
pub fn train_seeds(
    config: &PgConfig,
    seeds: SeedRange,
    options: &SeedsOptions,
    on_done: &(dyn Fn(&PgRow) + Sync),
) -> Result<PgSeeds, PgError> {
    let SeedsOptions {
        threads,
        population,
        out,
        logs,
        stop,
    } = *options;
    config.validate()?;
    let start = Instant::now();
    let list: Vec<u64> = seeds.seeds().collect();
    let threads = threads.clamp(1, list.len().max(1));
    let rows = crate::learners::population::train_in_populations(
        &list,
        threads,
        population,
        |chunk, leave| {
            let dirs = crate::learners::population::seed_dirs(out, chunk)?;
            train_population(config, chunk, &dirs, logs, stop, &mut |r| match &r {
                Ok(report) => leave(report.seed, PgRow::of(report.seed, Ok(report))),
                Err((seed, e)) => leave(*seed, PgRow::of(*seed, Err(e))),
            })
        },
        |seed, e| PgRow::of(seed, Err(e)),
        on_done,
    );
    let solved: Vec<&PgRow> = rows.iter().filter(|r| r.solved).collect();
    let q = |f: &dyn Fn(&PgRow) -> Option<f64>| {
        Quartiles::of(&solved.iter().filter_map(|r| f(r)).collect::<Vec<_>>())
    };
    let (env_steps_all, env_steps_iqm) = crate::stats::to_solve(
        rows.iter()
            .filter(|r| r.error.is_none())
            .map(|r| r.env_steps),
        config.total_timesteps,
    );
    let best: Vec<f64> = rows.iter().filter_map(|r| r.best_mean).collect();
    Ok(PgSeeds {
        method: config.method.name(),
        seeds,
        threads,
        solved: solved.len(),
        total_wall_seconds: start.elapsed().as_secs_f64(),
        budget: config.total_timesteps,
        env_steps: q(&|r| r.env_steps.map(|v| v as f64)),
        wall_seconds: q(&|r| r.wall_seconds),
        env_steps_iqm,
        env_steps_all,
        best_eval_iqm: iqm_interval(&best),
        best_eval: Quartiles::of(&best),
        rows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gaussian_log_density_and_entropy_are_the_normal_distributions() {
        let device = Device::flex();
        let cases = [
            (0.3f32, -0.5f32, 1.7f32),
            (-1.2, 0.0, -1.2),
            (2.0, 0.7, -3.5),
            (0.0, -3.0, 0.01),
        ];
        let column = |k: usize| {
            let v: Vec<f32> = cases.iter().map(|c| [c.0, c.1, c.2][k]).collect();
            Tensor::<3>::from_data(TensorData::new(v, [1, cases.len(), 1]), &device)
        };
        let log_prob = floats(gaussian_log_prob(column(0), column(1), column(2)));
        let entropy = floats(gaussian_entropy(column(1)));
        for (i, &(mean, log_std, a)) in cases.iter().enumerate() {
            let (mean, log_std, a) = (f64::from(mean), f64::from(log_std), f64::from(a));
            let sigma = log_std.exp();
            let density = (-(a - mean).powi(2) / (2.0 * sigma * sigma)).exp()
                / (sigma * (2.0 * std::f64::consts::PI).sqrt());
            let want = density.ln();
            assert!(
                (f64::from(log_prob[i]) - want).abs() < 1e-5 * want.abs().max(1.0),
                "{i}: {} vs {want}",
                log_prob[i]
            );
            let want = 0.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E).ln() + log_std;
            assert!((f64::from(entropy[i]) - want).abs() < 1e-5, "{i}");
        }
    }
}
