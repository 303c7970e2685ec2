//! The seeds of a policy-gradient population and their networks, whatever the method: each
//! seed's lanes, generator, counters and report ([`Seed`]), the stacked networks and their Adam
//! states ([`Networks`]: the policy and value populations, a Gaussian policy's log standard
//! deviation, SAC's and TD3's target networks and SAC's temperature), the seeds' networks as they start, their
//! greedy evaluations and best checkpoints, the `last/` checkpoint with everything resuming
//! needs, and seeds leaving the population. The methods' loops (`train.rs` for PPO, A2C
//! and REINFORCE, `off_policy.rs` for SAC and TD3) build on it.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module as _;
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};

use super::config::{Method, PgConfig, PgConfigError};
use super::rollout::RolloutError;
use crate::eval::disturb::Disturbance;
use crate::learners::dqn::checkpoint::{
    self, CheckpointInfo, Counters, EvalRecord, Role, TrainingConfig,
};
use crate::learners::dqn::error::ResumeError;
use crate::learners::dqn::replay::ReplayBuffer;
use crate::learners::dqn::run_folder::{METRICS_FILE, network_record, save_last_with};
use crate::learners::logs::RunLogs;
use crate::learners::population::adam::PopulationAdam;
use crate::learners::population::greedy::policy_of;
use crate::learners::population::network::{Activation, QNetwork};
use crate::learners::population::{OptimizerStateError, Population};
use crate::rng::Rng;
use crate::store::{CheckpointError, WriteError, write_atomic};
use crate::tasks::VecEnv;

/// Why a run could not go on.
#[derive(Debug, thiserror::Error)]
pub enum PgError {
    #[error("invalid policy-gradient config: {0}")]
    Config(#[from] PgConfigError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error(transparent)]
    Rollout(#[from] RolloutError),
    /// A population's stacked optimizer state could not be cut per seed or put back together
    /// (never expected).
    #[error("{0}")]
    Population(#[from] OptimizerStateError),
    #[error("cannot resume from '{path}': {reason}")]
    Resume { path: PathBuf, reason: ResumeError },
    #[error(
        "seed {seed}'s losses became NaN or infinite at environment step {env_steps}; training stopped and its checkpoints were left as they were. Lower learning_rate or set max_grad_norm"
    )]
    Diverged { seed: u64, env_steps: u64 },
}

/// What one seed's run did.
#[derive(Debug, Clone, Serialize)]
pub struct PgReport {
    pub seed: u64,
    pub method: &'static str,
    pub updates: u64,
    pub counters: Counters,
    pub wall_seconds: f64,
    pub solved: bool,
    /// The first evaluation that reached the threshold.
    pub solved_at: Option<EvalRecord>,
    /// The highest evaluation (the `best/` checkpoint's).
    pub best: Option<EvalRecord>,
    /// Every evaluation, in order.
    pub evaluations: Vec<EvalRecord>,
    /// Stopped by the stop flag before solving or spending its budget.
    pub interrupted: bool,
    /// The policy network of the best evaluation, kept in memory for callers that score it
    /// further (a sweep's `score_on`); none for a resumed run that has not bettered its
    /// earlier best (which is in its `best/` checkpoint).
    #[serde(skip)]
    pub best_network: Option<QNetwork>,
}

/// One seed of the population: its lanes, generator, counters and what it reports.
pub(super) struct Seed {
    pub(super) rng: Rng,
    pub(super) env: VecEnv,
    /// The lanes' current observations, `[lanes, obs]`.
    pub(super) obs: Vec<f32>,
    /// Whether each lane's current observation starts an episode.
    pub(super) starts: Vec<bool>,
    pub(super) counters: Counters,
    pub(super) next_eval: u64,
    /// The last 100 training episodes' returns and lengths.
    pub(super) recent: VecDeque<(f64, u32)>,
    pub(super) report: PgReport,
    pub(super) dir: Option<PathBuf>,
    /// TensorBoard and CSV logs, where asked for.
    pub(super) logs: Option<RunLogs>,
    pub(super) metrics: String,
    pub(super) start: Instant,
    /// Wall seconds spent before this process (a resumed run's).
    pub(super) wall_before: f64,
    /// SAC's and TD3's replay buffer.
    pub(super) replay: Option<ReplayBuffer>,
    /// SAC's and TD3's training scalars since the last metrics line.
    pub(super) window: Window,
}

impl Seed {
    /// The mean return and length of the last 100 training episodes (none before one ends).
    pub(super) fn recent_means(&self) -> (Option<f64>, Option<f64>) {
        let n = self.recent.len() as f64;
        let mean = |f: &dyn Fn(&(f64, u32)) -> f64| {
            (n > 0.0).then(|| self.recent.iter().map(f).sum::<f64>() / n)
        };
        (mean(&|e| e.0), mean(&|e| f64::from(e.1)))
    }

    /// Wall seconds of training so far, a resumed run's earlier ones included.
    pub(super) fn wall(&self) -> f64 {
        self.wall_before + self.start.elapsed().as_secs_f64()
    }
}

/// The stacked networks that learn, with their Adam states.
pub(super) struct Networks {
    pub(super) policy: Population,
    pub(super) value: Population,
    pub(super) policy_adam: PopulationAdam,
    pub(super) value_adam: PopulationAdam,
    /// A Gaussian policy's log standard deviation.
    pub(super) log_std: Option<LogStd>,
    /// SAC's and TD3's target networks and SAC's temperature; their value population holds
    /// every seed's first critic, then every seed's second.
    pub(super) off_policy: Option<OffPolicyParts>,
    pub(super) plain: Device,
    pub(super) device: Device,
}

/// A Gaussian policy's log standard deviations, one per seed, learned with the policy: each a
/// network of one layer from one input to one output that is always fed 0, so that its output
/// is its bias (the log standard deviation) and its weight, whose gradient is always 0, stays
/// 0. As a [`Population`] it is stacked, cut per seed, saved, resumed and stepped by Adam as
/// the networks are, with no mechanism of its own.
pub(super) struct LogStd {
    pub(super) heads: Population,
    pub(super) adam: PopulationAdam,
}

impl LogStd {
    /// `seeds` log standard deviations of `init`, on `device`.
    pub(super) fn new(init: f64, seeds: usize, epsilon: f32, device: &Device) -> LogStd {
        let heads = Population::stack(&vec![log_std_head(init, device); seeds], device);
        LogStd {
            adam: PopulationAdam::new(epsilon, &heads),
            heads,
        }
    }

    /// Every seed's log standard deviation repeated over `rows` rows, `[seeds, rows, 1]`.
    pub(super) fn forward(heads: &Population, rows: usize, device: &Device) -> Tensor<3> {
        heads.forward(Tensor::zeros([heads.len(), rows, 1], device))
    }
}

/// One seed's log standard deviation of `init` as a one-layer network (see [`LogStd`]).
pub(super) fn log_std_head(init: f64, device: &Device) -> QNetwork {
    QNetwork {
        layers: vec![crate::learners::population::network::linear(
            vec![0.0],
            vec![init as f32],
            1,
            1,
            device,
        )],
        activation: Activation::Tanh,
        input: None,
    }
}

/// `ln(sqrt(2 pi))`, as torch's `Normal.log_prob` subtracts it.
const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_7;

/// A normal distribution's log-density of `actions` (torch's `Normal.log_prob`, with
/// `scale = exp(log_std)`): `-(a - mean)^2 / (2 scale^2) - ln scale - ln sqrt(2 pi)`.
pub(super) fn gaussian_log_prob(
    mean: Tensor<3>,
    log_std: Tensor<3>,
    actions: Tensor<3>,
) -> Tensor<3> {
    let scale = log_std.exp();
    let var = scale.clone().powi_scalar(2);
    actions
        .sub(mean)
        .powi_scalar(2)
        .div(var.mul_scalar(2.0))
        .neg()
        .sub(scale.log())
        .sub_scalar(LN_SQRT_2PI)
}

/// A normal distribution's entropy (torch's `Normal.entropy`): `1/2 + ln sqrt(2 pi) + ln scale`.
pub(super) fn gaussian_entropy(log_std: Tensor<3>) -> Tensor<3> {
    log_std.exp().log().add_scalar(0.5 + LN_SQRT_2PI)
}

pub(super) fn floats<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .try_into_vec::<f32>()
        .expect("the networks compute in f32")
}

/// A seed's policy and value networks as they start, drawn from `rng` (the policy's first), the
/// value network with the policy's observation scaling; for SAC and TD3, the actor and two
/// critics.
pub(super) fn init_networks(
    config: &PgConfig,
    rng: &mut Rng,
    device: &Device,
) -> (QNetwork, Vec<QNetwork>) {
    let task = &config.env;
    let policy = config.policy_network.init_outputs_for(
        task,
        config.normalize_observations,
        config.outputs(),
        rng,
        device,
    );
    if config.is_off_policy() {
        return (policy, init_critics(config, rng, device));
    }
    let mut value = config.value_network.init(task.obs_dim(), 1, rng, device);
    value.input = policy.input.clone();
    (policy, vec![value])
}

/// Every seed's value networks (`values[s]`: seed `s`'s) as one population: every seed's
/// first, then every seed's second.
pub(super) fn stack_values(values: &[Vec<QNetwork>], device: &Device) -> Population {
    let per_seed = values[0].len();
    let members: Vec<QNetwork> = (0..per_seed)
        .flat_map(|k| values.iter().map(move |v| v[k].clone()))
        .collect();
    Population::stack(&members, device)
}

impl Seed {
    /// A seed whose lanes are in `env`, their observations read from it, its counters those of
    /// `report`.
    pub(super) fn new(
        config: &PgConfig,
        rng: Rng,
        env: VecEnv,
        starts: Vec<bool>,
        report: PgReport,
        dir: Option<PathBuf>,
        wall_before: f64,
    ) -> Seed {
        let (lanes, width) = (config.n_envs, config.env.obs_dim());
        let mut obs = vec![0.0; lanes * width];
        for l in 0..lanes {
            env.observe(l, &mut obs[l * width..(l + 1) * width]);
        }
        Seed {
            rng,
            env,
            obs,
            starts,
            counters: report.counters,
            next_eval: 0,
            recent: VecDeque::new(),
            report,
            dir,
            logs: None,
            metrics: String::new(),
            start: Instant::now(),
            wall_before,
            replay: None,
            window: Default::default(),
        }
    }
}

/// Every seed's update ended with `outcomes[i]` (whether it leaves, or why it failed): those
/// that leave go (each with its last checkpoint written), in their order in the population,
/// their reports or errors to `on_done`; the others stay, with their networks.
pub(super) fn leave(
    members: &mut Vec<Seed>,
    nets: &mut Networks,
    outcomes: Vec<Result<bool, PgError>>,
    on_done: &mut dyn FnMut(Result<PgReport, (u64, PgError)>),
) {
    if outcomes.iter().all(|o| matches!(o, Ok(false))) {
        return;
    }
    let mut keep = Vec::new();
    let mut stayed = Vec::new();
    for (i, (member, outcome)) in members.drain(..).zip(outcomes).enumerate() {
        match outcome {
            Ok(false) => {
                keep.push(i);
                stayed.push(member);
            }
            Ok(true) => on_done(Ok(finish(member))),
            Err(e) => on_done(Err((member.report.seed, e))),
        }
    }
    *members = stayed;
    nets.keep(&keep);
}

/// Every seed's learning rate now, as the schedule gives it at the seed's step.
pub(super) fn learning_rates(config: &PgConfig, members: &[Seed]) -> Vec<f64> {
    members
        .iter()
        .map(|m| {
            config.learning_rate_schedule.value(
                config.learning_rate,
                m.counters.env_steps,
                config.total_timesteps,
            )
        })
        .collect()
}

/// Counts the episode lane `l` of `member` just ended, its return and length among the recent.
pub(super) fn end_episode(member: &mut Seed, l: usize) {
    let ret = member.env.episode_return(l);
    let len = member.env.steps(l);
    if member.recent.len() == 100 {
        member.recent.pop_front();
    }
    member.recent.push_back((ret, len));
    member.counters.episodes += 1;
}

/// Ends seed `i`'s update with its metrics `line` (if it writes one): appended to
/// `metrics.jsonl`, `last/` written if it evaluated (`due`) or was `stopped`; returns whether
/// the seed leaves (solved and told to stop, its budget `spent`, or stopped).
pub(super) fn end_line(
    config: &PgConfig,
    nets: &Networks,
    i: usize,
    member: &mut Seed,
    line: Option<&str>,
    Flags {
        due,
        stopped,
        spent,
    }: Flags,
) -> Result<bool, PgError> {
    if let Some(dir) = member.dir.clone() {
        if let Some(line) = line {
            member.metrics.push_str(line);
            member.metrics.push('\n');
            write_atomic(&dir.join(METRICS_FILE), member.metrics.as_bytes())?;
        }
        if due || stopped {
            save_last(&dir, config, nets, i, member, due)?;
        }
    }
    let solved = member.report.solved && config.stop_when_solved;
    member.report.interrupted = stopped && !solved && !spent;
    Ok(solved || spent || stopped)
}

/// How an update ended: it evaluated, the seed was stopped, its budget is spent.
#[derive(Debug, Clone, Copy)]
pub(super) struct Flags {
    pub(super) due: bool,
    pub(super) stopped: bool,
    pub(super) spent: bool,
}

/// What an update logs: its scalars (in their order, under SB3's names; absent ones left out)
/// at `wall_seconds` of training.
pub(super) struct Record<'a> {
    pub(super) wall_seconds: f64,
    pub(super) scalars: &'a [(&'static str, Option<f64>)],
}

/// [`end_line`] with the update's `line` written, after its log record: the episodes and
/// steps per second at the record's wall seconds, then each finite scalar of the record.
pub(super) fn end_logged(
    config: &PgConfig,
    nets: &Networks,
    i: usize,
    member: &mut Seed,
    line: &impl Serialize,
    record: Record,
    flags: Flags,
) -> Result<bool, PgError> {
    let c = member.counters;
    if let Some(logs) = &mut member.logs {
        let mut values = vec![
            ("time/episodes", c.episodes as f64),
            (
                "time/fps",
                (c.env_steps as f64 / record.wall_seconds.max(1e-9)).floor(),
            ),
        ];
        values.extend(
            record
                .scalars
                .iter()
                .filter_map(|&(k, v)| v.map(|v| (k, v))),
        );
        values.retain(|(_, v)| v.is_finite());
        // One record (one CSV row) per update.
        logs.record(c.env_steps, &values)?;
    }
    let line = serde_json::to_string(line).expect("a metrics line serialises");
    end_line(config, nets, i, member, Some(&line), flags)
}

/// Evaluates seed `i` if an evaluation is due (its interval passed, or its budget `spent`),
/// keeping a new best (and writing `best/`) and the first solving evaluation; returns whether
/// it evaluated, and the mean.
pub(super) fn evaluate_if_due(
    config: &PgConfig,
    nets: &Networks,
    i: usize,
    member: &mut Seed,
    spent: bool,
) -> Result<(bool, Option<f64>), PgError> {
    let c = member.counters;
    let mut eval_mean = None;
    // A stopped seed is not evaluated (its last/ resumes it where an unstopped run goes on).
    let due = c.env_steps >= member.next_eval || spent;
    if due {
        while member.next_eval <= c.env_steps {
            member.next_eval += config.eval_interval;
        }
        let record = evaluate(config, nets, i, c, member.wall());
        eval_mean = Some(record.mean);
        if member
            .report
            .best
            .as_ref()
            .is_none_or(|b| record.mean > b.mean)
        {
            member.report.best = Some(record.clone());
            member.report.best_network = Some(nets.policy.valid().network(i));
            if let Some(dir) = &member.dir {
                save(
                    dir,
                    Role::Best,
                    config,
                    member.report.seed,
                    nets,
                    i,
                    &record,
                )?;
            }
        }
        if !member.report.solved && config.threshold().is_some_and(|t| record.mean >= t) {
            member.report.solved = true;
            member.report.solved_at = Some(record.clone());
        }
        member.report.evaluations.push(record);
    }
    Ok((due, eval_mean))
}

/// A leaving seed's final report (its `last/` checkpoint was written by its last update).
fn finish(member: Seed) -> PgReport {
    let wall_seconds = member.wall();
    let mut report = member.report;
    report.counters = member.counters;
    report.wall_seconds = wall_seconds;
    report
}

/// Seed `i`'s greedy policy evaluated as `evaluate` evaluates its checkpoint.
fn evaluate(
    config: &PgConfig,
    nets: &Networks,
    i: usize,
    counters: Counters,
    wall_seconds: f64,
) -> EvalRecord {
    let mut policy = policy_of(
        nets.policy.valid().network(i),
        config.outputs(),
        config
            .env
            .continuous_bounds()
            .filter(|_| config.continuous()),
        nets.plain.clone(),
    );
    let summary = crate::eval::evaluate(
        policy.as_mut(),
        &config.env,
        &Disturbance::NONE,
        config.eval_episodes,
        config.eval_seed,
    );
    EvalRecord::new(counters, wall_seconds, &summary)
}

/// Writes `dir/best/` or `dir/last/` with seed `i`'s policy network.
fn save(
    dir: &Path,
    role: Role,
    config: &PgConfig,
    seed: u64,
    nets: &Networks,
    i: usize,
    record: &EvalRecord,
) -> Result<(), PgError> {
    let info = CheckpointInfo::evaluated(
        role,
        TrainingConfig::PolicyGradient(config.clone()),
        seed,
        record,
    );
    checkpoint::save(
        &dir.join(role.folder()),
        &nets.policy.valid().network(i),
        info,
    )?;
    Ok(())
}

/// What `last/state-<step>/progress.json` holds: a seed between two updates, but for its
/// networks and Adam states (files of their own beside it) and its lanes' observations (which
/// its environment gives again).
#[derive(Serialize, Deserialize)]
pub(super) struct SavedSeed {
    pub(super) seed: u64,
    pub(super) counters: Counters,
    pub(super) updates: u64,
    pub(super) next_eval: u64,
    pub(super) recent: Vec<(f64, u32)>,
    pub(super) evaluations: Vec<EvalRecord>,
    pub(super) best: Option<EvalRecord>,
    pub(super) solved_at: Option<EvalRecord>,
    pub(super) wall_seconds: f64,
    pub(super) starts: Vec<bool>,
    pub(super) env: VecEnv,
    pub(super) rng: Rng,
    /// SAC's and TD3's scalars since the last metrics line.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) window: Option<Window>,
}

/// The files of a training-state folder.
pub(super) const POLICY_FILE: &str = "policy.bpk";
pub(super) const VALUE_FILE: &str = "value.bpk";
pub(super) const POLICY_ADAM_FILE: &str = "policy-optimizer.bpk";
pub(super) const VALUE_ADAM_FILE: &str = "value-optimizer.bpk";
/// A Gaussian policy's log standard deviation and its Adam state.
pub(super) const LOG_STD_FILE: &str = "log-std.bpk";
pub(super) const LOG_STD_ADAM_FILE: &str = "log-std-optimizer.bpk";
pub(super) const PROGRESS_FILE: &str = "progress.json";

/// Writes `dir/last/` of seed `i` of the population after an update: its policy network as
/// the checkpoint's (with the update's evaluation, if `evaluated`), and in `state-<step>/`
/// everything its run needs to go on.
fn save_last(
    dir: &Path,
    config: &PgConfig,
    nets: &Networks,
    i: usize,
    member: &Seed,
    evaluated: bool,
) -> Result<(), PgError> {
    let all = nets.policy.len();
    let policy = nets.policy.valid().network(i);
    let value = nets.value.valid().network(i);
    let policy_adam = nets.policy_adam.seed_record(i, all, &policy, &nets.plain)?;
    let value_adam = nets
        .value_adam
        .seed_record(i, nets.value.len(), &value, &nets.plain)?;
    let log_std = match &nets.log_std {
        Some(head) => {
            let net = head.heads.valid().network(i);
            let adam = head.adam.seed_record(i, all, &net, &nets.plain)?;
            Some((network_record(&net), adam))
        }
        None => None,
    };
    let report = &member.report;
    let saved = SavedSeed {
        seed: report.seed,
        counters: member.counters,
        updates: report.updates,
        next_eval: member.next_eval,
        recent: member.recent.iter().copied().collect(),
        evaluations: report.evaluations.clone(),
        best: report.best.clone(),
        solved_at: report.solved_at.clone(),
        wall_seconds: member.wall(),
        starts: member.starts.clone(),
        env: member.env.clone(),
        rng: member.rng.clone(),
        window: member.replay.is_some().then(|| member.window.clone()),
    };
    save_last_with(
        dir,
        member.counters.env_steps,
        |state| -> Result<(), PgError> {
            write_atomic(&state.join(POLICY_FILE), &network_record(&policy))?;
            write_atomic(&state.join(VALUE_FILE), &network_record(&value))?;
            write_atomic(&state.join(POLICY_ADAM_FILE), &policy_adam)?;
            write_atomic(&state.join(VALUE_ADAM_FILE), &value_adam)?;
            if let Some((record, adam)) = &log_std {
                write_atomic(&state.join(LOG_STD_FILE), record)?;
                write_atomic(&state.join(LOG_STD_ADAM_FILE), adam)?;
            }
            if nets.off_policy.is_some() {
                save_off_policy_state(state, nets, i, member)?;
            }
            let progress = serde_json::to_vec(&saved).expect("progress always serialises");
            write_atomic(&state.join(PROGRESS_FILE), &progress)?;
            Ok(())
        },
        |last, state_name| {
            let info = CheckpointInfo {
                role: Role::Last,
                config: TrainingConfig::PolicyGradient(config.clone()),
                seed: report.seed,
                counters: member.counters,
                evaluation: report.evaluations.last().filter(|_| evaluated).cloned(),
                train_state: Some(state_name),
            };
            checkpoint::save(last, &policy, info)?;
            Ok(())
        },
    )
}

impl Networks {
    /// The value population's members of the seeds at `seeds`: the seeds themselves, or for
    /// SAC and TD3 every seed's first critic, then every seed's second.
    pub(super) fn value_members(&self, seeds: &[usize]) -> Vec<usize> {
        let all = self.policy.len();
        let critics = self.value.len() / all.max(1);
        (0..critics)
            .flat_map(|c| seeds.iter().map(move |&i| c * all + i))
            .collect()
    }

    /// Seed `i`'s standard deviation, for a Gaussian policy.
    pub(super) fn scale(&self, i: usize) -> Option<f64> {
        let head = self.log_std.as_ref()?;
        let log_std = floats(head.heads.layers[0].bias.val().narrow(0, i, 1));
        Some(f64::from(log_std[0].exp()))
    }

    /// Keeps the seeds at `keep` (in that order), networks and Adam states; the others leave.
    pub(super) fn keep(&mut self, keep: &[usize]) {
        let all = self.policy.len();
        let members = self.value_members(keep);
        self.policy_adam = self.policy_adam.select(keep, all);
        self.policy = self.policy.select(keep, &self.device);
        self.value_adam = self.value_adam.select(&members, self.value.len());
        self.value = self.value.select(&members, &self.device);
        if let Some(parts) = &mut self.off_policy {
            parts.keep(keep, &members, &self.device, &self.plain);
        }
        if let Some(head) = &mut self.log_std {
            head.adam = head.adam.select(keep, all);
            head.heads = head.heads.select(keep, &self.device);
        }
    }
}

/// SAC's and TD3's parts besides the actor and critics.
pub(super) struct OffPolicyParts {
    /// The target critics, on the plain device, ordered as the critics are.
    pub(super) target: Population,
    /// TD3's target actors, on the plain device.
    pub(super) target_actor: Option<Population>,
    /// SAC's temperatures' logarithms, one per seed, learned as a Gaussian policy's log
    /// standard deviation is ([`LogStd`]).
    pub(super) log_ent_coef: Option<LogStd>,
}

impl OffPolicyParts {
    /// Targets copied from `critics` (and for TD3 from `actors`), and for SAC `seeds`
    /// temperatures of its `ent_coef_init`.
    pub(super) fn new(
        critics: &Population,
        actors: &Population,
        config: &PgConfig,
        seeds: usize,
        device: &Device,
    ) -> OffPolicyParts {
        let log_ent_coef = match config.method {
            Method::Sac { ent_coef_init, .. } => Some(LogStd::new(
                ent_coef_init.ln(),
                seeds,
                config.adam_epsilon as f32,
                device,
            )),
            _ => None,
        };
        OffPolicyParts {
            target: critics.valid(),
            target_actor: matches!(config.method, Method::Td3 { .. }).then(|| actors.valid()),
            log_ent_coef,
        }
    }

    /// Keeps the seeds at `keep`, whose critics are the `members` of the value population.
    pub(super) fn keep(
        &mut self,
        keep: &[usize],
        members: &[usize],
        device: &Device,
        plain: &Device,
    ) {
        if let Some(coef) = &mut self.log_ent_coef {
            let all = coef.heads.len();
            coef.adam = coef.adam.select(keep, all);
            coef.heads = coef.heads.select(keep, device);
        }
        if let Some(actor) = &mut self.target_actor {
            *actor = actor.select(keep, plain);
        }
        self.target = self.target.select(members, plain);
    }
}

/// A seed's two critics as they start, drawn from `rng` after its actor: each from the
/// observation and the squashed action to one value, unscaled (they are fed the actor's scaled
/// observations).
pub(super) fn init_critics(config: &PgConfig, rng: &mut Rng, device: &Device) -> Vec<QNetwork> {
    (0..2)
        .map(|_| {
            config
                .value_network
                .init(config.env.obs_dim() + 1, 1, rng, device)
        })
        .collect()
}

/// A seed's replay buffer as it starts.
pub(super) fn replay_of(config: &PgConfig) -> ReplayBuffer {
    let (Method::Sac { buffer_size, .. } | Method::Td3 { buffer_size, .. }) = config.method else {
        unreachable!("only SAC and TD3 replay")
    };
    ReplayBuffer::continuous(buffer_size, config.env.obs_dim())
}

/// The scalars a gradient step may report per seed, as SB3 names them: `actor_loss`,
/// `critic_loss`, `ent_coef` and `ent_coef_loss` (TD3's actor steps only every
/// `policy_delay` steps, and it has no temperature).
pub(super) const OFF_POLICY_STATS: usize = 4;

/// A seed's scalars summed since its last metrics line, and how many of each were summed.
#[derive(Debug, Default, Clone, PartialEq, Serialize, serde::Deserialize)]
pub(super) struct Window {
    pub(super) sums: [f64; OFF_POLICY_STATS],
    pub(super) counts: [u64; OFF_POLICY_STATS],
}

/// The files of an off-policy seed's training state besides the actor's and the first
/// critic's (`policy.bpk`, `value.bpk` and their optimizers'): the second critic, both
/// targets, SAC's temperature, TD3's target actor, and the replay buffer.
pub(super) const CRITIC_2_FILE: &str = "value-2.bpk";
pub(super) const CRITIC_2_ADAM_FILE: &str = "value-2-optimizer.bpk";
pub(super) const TARGET_FILE: &str = "value-target.bpk";
pub(super) const TARGET_2_FILE: &str = "value-2-target.bpk";
pub(super) const TARGET_ACTOR_FILE: &str = "policy-target.bpk";
pub(super) const ENT_COEF_FILE: &str = "log-ent-coef.bpk";
pub(super) const ENT_COEF_ADAM_FILE: &str = "log-ent-coef-optimizer.bpk";
pub(super) const REPLAY_FILE: &str = "replay.bin";

/// Writes seed `i`'s off-policy state besides the rest into `state`.
pub(super) fn save_off_policy_state(
    state: &Path,
    nets: &Networks,
    i: usize,
    member: &Seed,
) -> Result<(), PgError> {
    let parts = nets
        .off_policy
        .as_ref()
        .expect("an off-policy run has its parts");
    let seeds = nets.policy.len();
    let critic = nets.value.valid().network(seeds + i);
    let adam = nets
        .value_adam
        .seed_record(seeds + i, 2 * seeds, &critic, &nets.plain)?;
    write_atomic(&state.join(CRITIC_2_FILE), &network_record(&critic))?;
    write_atomic(&state.join(CRITIC_2_ADAM_FILE), &adam)?;
    write_atomic(
        &state.join(TARGET_FILE),
        &network_record(&parts.target.network(i)),
    )?;
    write_atomic(
        &state.join(TARGET_2_FILE),
        &network_record(&parts.target.network(seeds + i)),
    )?;
    if let Some(actor) = &parts.target_actor {
        write_atomic(
            &state.join(TARGET_ACTOR_FILE),
            &network_record(&actor.network(i)),
        )?;
    }
    if let Some(coef) = &parts.log_ent_coef {
        let head = coef.heads.valid().network(i);
        let adam = coef.adam.seed_record(i, seeds, &head, &nets.plain)?;
        write_atomic(&state.join(ENT_COEF_FILE), &network_record(&head))?;
        write_atomic(&state.join(ENT_COEF_ADAM_FILE), &adam)?;
    }
    let mut bytes = Vec::new();
    member
        .replay
        .as_ref()
        .expect("an off-policy seed has its replay buffer")
        .write_to(&mut bytes)
        .expect("writing to memory cannot fail");
    write_atomic(&state.join(REPLAY_FILE), &bytes)?;
    Ok(())
}
