//! The off-policy actor-critics, as Stable-Baselines3 trains them (their `train()` step for step):
//! soft actor-critic (SAC) and twin delayed DDPG (TD3). Every seed of the population has its own
//! replay buffer, its actor (the policy population), its two critics (the value population:
//! every seed's first critic, then every seed's second) and their targets; SAC's seeds their
//! entropy temperature, learned towards a target entropy, TD3's their target actor.
//!
//! One SAC gradient step of every seed, on its own minibatch: the actor's squashed sample of the
//! minibatch's observations and its log-probability; the temperature's step (with the
//! temperature before it, which the rest of the step uses); the critics' step towards
//! `r + gamma (1 - terminated) (min of the target critics - temperature x log-probability)` at
//! the next observations, the actor sampling there; the actor's step on
//! `temperature x log-probability - min of the critics` (the critics just stepped, their
//! weights held); the targets moved `tau` towards the critics. One TD3 gradient step: the
//! critics' step towards `r + gamma (1 - terminated) (min of the target critics)` at the target
//! actor's action plus clipped noise, and every `policy_delay` steps the actor's step on minus
//! the first critic (held) and the targets, actor's and critics', moved `tau`. A seed's sums
//! run over its own rows and layers, so its slice of the population computes what it would
//! alone.

use std::sync::atomic::{AtomicBool, Ordering};

use burn::module::Module as _;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use serde::Serialize;

use super::config::{Method, PgConfig};
use super::members::{
    Flags, LogStd, Networks, OFF_POLICY_STATS as STATS, PgError, PgReport, Record, Seed,
    end_episode, end_line, end_logged, evaluate_if_due, floats, gaussian_log_prob, learning_rates,
    leave,
};
use crate::learners::dqn::replay::{Batch, Transition};
use crate::learners::population::Population;
use crate::learners::population::greedy::unscale;
use crate::rng::{self};
use crate::tasks::Status;

/// The actor's squashed Gaussian draw from its outputs (`[seeds, rows, 2]`: mean, log standard
/// deviation) and standard normal `noise` (`[seeds, rows, 1]`): `tanh(mean + std x noise)` and
/// its log-probability, the Gaussian's less `ln(1 - tanh^2 + 1e-6)` (SB3's
/// `SquashedDiagGaussianDistribution` with its `TanhBijector`).
pub(super) fn squashed_sample(out: Tensor<3>, noise: Tensor<3>) -> (Tensor<3>, Tensor<3>) {
    let mean = out.clone().narrow(2, 0, 1);
    let log_std = out.narrow(2, 1, 1).clamp(-20.0, 2.0);
    let gaussian = mean.clone().add(log_std.clone().exp().mul(noise));
    let action = gaussian.clone().tanh();
    let correction = action
        .clone()
        .powi_scalar(2)
        .neg()
        .add_scalar(1.0)
        .add_scalar(1e-6)
        .log();
    let log_prob = gaussian_log_prob(mean, log_std, gaussian).sub(correction);
    (action, log_prob)
}

/// The smaller of the two critics' values, `[seeds, rows, 1]` from `[2 seeds, rows, 1]`.
fn twin_min(values: Tensor<3>, seeds: usize) -> Tensor<3> {
    let second = values.clone().narrow(0, seeds, seeds);
    values.narrow(0, 0, seeds).min_pair(second)
}

/// The critics' input: observations and actions side by side, once for each critic.
fn critic_input(obs: Tensor<3>, actions: Tensor<3>) -> Tensor<3> {
    let one = Tensor::cat(vec![obs, actions], 2);
    Tensor::cat(vec![one.clone(), one], 0)
}

/// One line of a SAC or TD3 run's `metrics.jsonl`, written when one of the seed's episodes
/// ends, at every evaluation and at the end: its training scalars named as SB3's SAC and TD3 log
/// them, each the mean over the gradient steps since the line before that had it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OffPolicyUpdate {
    /// Lines written, this one included.
    pub update: u64,
    pub env_steps: u64,
    pub total_timesteps: u64,
    pub episodes: u64,
    /// Gradient steps taken (SB3's `n_updates`).
    pub n_updates: u64,
    pub ep_rew_mean: Option<f64>,
    pub ep_len_mean: Option<f64>,
    /// None before learning starts.
    pub actor_loss: Option<f64>,
    pub critic_loss: Option<f64>,
    /// SAC's temperature.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ent_coef: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ent_coef_loss: Option<f64>,
    pub learning_rate: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eval_mean: Option<f64>,
    pub wall_seconds: f64,
}

/// Trains `members` (whose networks are `nets`, seed for seed) with SAC or TD3 until every
/// seed has left: `train_freq` steps of every lane, then, once more than `learning_starts`
/// steps are done, `gradient_steps` gradient steps.
pub(super) fn run(
    config: &PgConfig,
    mut members: Vec<Seed>,
    mut nets: Networks,
    stop: Option<&AtomicBool>,
    on_done: &mut dyn FnMut(Result<PgReport, (u64, PgError)>),
) -> Result<(), PgError> {
    let (Method::Sac {
        learning_starts,
        train_freq,
        gradient_steps,
        ..
    }
    | Method::Td3 {
        learning_starts,
        train_freq,
        gradient_steps,
        ..
    }) = config.method
    else {
        unreachable!("the off-policy loop runs SAC or TD3")
    };
    let mut batch = Batch::default();
    while !members.is_empty() {
        let mut ended = vec![false; members.len()];
        for _ in 0..train_freq {
            collect_step(config, &nets, &mut members, learning_starts, &mut ended);
        }
        // Seeds of a population are always at the same step.
        if members[0].counters.env_steps > learning_starts {
            let rates = learning_rates(config, &members);
            for _ in 0..gradient_steps {
                let stats = match config.method {
                    Method::Td3 { .. } => {
                        td3_step(config, &mut nets, &mut members, &rates, &mut batch)
                    }
                    _ => sac_step(config, &mut nets, &mut members, &rates, &mut batch),
                };
                for (m, s) in members.iter_mut().zip(stats) {
                    for (k, v) in s.iter().enumerate() {
                        if let Some(v) = v {
                            m.window.sums[k] += f64::from(*v);
                            m.window.counts[k] += 1;
                        }
                    }
                    m.counters.gradient_steps += 1;
                }
            }
        }
        let stopped = stop.is_some_and(|s| s.load(Ordering::Relaxed));
        let outcomes = members
            .iter_mut()
            .enumerate()
            .map(|(i, member)| end_cycle(config, &nets, i, member, ended[i], stopped))
            .collect();
        leave(&mut members, &mut nets, outcomes, on_done);
    }
    Ok(())
}

/// One step of every lane of every seed: before `learning_starts` steps a uniformly random
/// squashed action (SB3 samples the action space), then the actor's squashed draw; the action
/// scaled onto the task's bounds steps the task, and the transition (with the squashed action,
/// and the observation a truncated episode was cut off at) goes into the seed's buffer.
/// `ended[s]` is set where one of seed `s`'s episodes ended.
fn collect_step(
    config: &PgConfig,
    nets: &Networks,
    members: &mut [Seed],
    learning_starts: u64,
    ended: &mut [bool],
) {
    let bounds = config
        .env
        .continuous_bounds()
        .expect("an off-policy method's task has a continuous action (validated)");
    let lanes = config.n_envs;
    let width = config.env.obs_dim();
    let acting = members
        .iter()
        .any(|m| m.counters.env_steps >= learning_starts);
    let out = acting.then(|| {
        let obs: Vec<f32> = members.iter().flat_map(|m| m.obs.iter().copied()).collect();
        let actor = nets.policy.valid();
        floats(actor.forward(actor.input(obs, lanes, &nets.plain)))
    });
    let outputs = config.policy_outputs();
    let mut next = vec![0.0; width];
    for (s, member) in members.iter_mut().enumerate() {
        let warming = member.counters.env_steps < learning_starts;
        let squashed: Vec<f32> = (0..lanes)
            .map(|l| match (&out, config.method) {
                (Some(out), Method::Td3 { action_noise, .. }) if !warming => {
                    // SB3's `NormalActionNoise` on the squashed action, clipped to [-1, 1]; no
                    // draw without noise.
                    let action = out[s * lanes + l].tanh();
                    if action_noise > 0.0 {
                        let noise = rng::standard_normal(&mut member.rng) * action_noise;
                        (action + noise as f32).clamp(-1.0, 1.0)
                    } else {
                        action
                    }
                }
                (Some(out), _) if !warming => {
                    let row = &out[(s * lanes + l) * outputs..][..2];
                    let noise = rng::standard_normal(&mut member.rng) as f32;
                    (row[0] + row[1].clamp(-20.0, 2.0).exp() * noise).tanh()
                }
                _ => rng::uniform(&mut member.rng, -1.0, 1.0) as f32,
            })
            .collect();
        let actions: Vec<f32> = squashed.iter().map(|&a| unscale(a, bounds)).collect();
        member
            .env
            .step_continuous(&actions, None)
            .expect("an off-policy method's task has a continuous action (validated)");
        for (l, &action) in squashed.iter().enumerate() {
            member.counters.env_steps += 1;
            let status = member.env.status(l);
            member.env.observe(l, &mut next);
            let row = l * width..(l + 1) * width;
            member
                .replay
                .as_mut()
                .expect("an off-policy seed has its replay buffer")
                .push_continuous(
                    &Transition {
                        observation: &member.obs[row.clone()],
                        action: 0,
                        reward: member.env.last_reward(l) as f32,
                        next_observation: &next,
                        terminated: status == Status::Terminated,
                        truncated: status == Status::Truncated,
                    },
                    action,
                );
            member.obs[row.clone()].copy_from_slice(&next);
            let done = status != Status::Running;
            member.starts[l] = done;
            if done {
                ended[s] = true;
                end_episode(member, l);
                member.env.reset_lane(l);
                member.env.observe(l, &mut member.obs[row]);
            }
        }
    }
}

/// One minibatch of every seed, `rows` each (seed after seed), with `draws` sets of `rows`
/// standard normal draws per seed, each seed's drawn from its generator after its rows.
struct Minibatch {
    rows: usize,
    /// Scaled as the actor scales them, with autodiff.
    obs: Tensor<3>,
    /// Scaled as the actor scales them, without autodiff.
    next: Tensor<3>,
    /// The squashed actions taken, with autodiff.
    actions: Tensor<3>,
    rewards: Tensor<3>,
    continues: Tensor<3>,
    noise: Vec<Vec<f32>>,
}

impl Minibatch {
    fn draw(
        config: &PgConfig,
        nets: &Networks,
        members: &mut [Seed],
        rows: usize,
        draws: usize,
        batch: &mut Batch,
    ) -> Minibatch {
        let seeds = members.len();
        batch.reset(seeds * rows, config.env.obs_dim());
        let mut noise = vec![Vec::with_capacity(seeds * rows); draws];
        for member in members.iter_mut() {
            let replay = member
                .replay
                .as_ref()
                .expect("an off-policy seed has its replay buffer");
            replay.sample(&mut member.rng, rows, 1, config.gamma, batch);
            for set in &mut noise {
                set.extend((0..rows).map(|_| rng::standard_normal(&mut member.rng) as f32));
            }
        }
        let (plain, device) = (&nets.plain, &nets.device);
        let column = |values: Vec<f32>, device: &Device| {
            Tensor::<3>::from_data(TensorData::new(values, [seeds, rows, 1]), device)
        };
        let take = std::mem::take::<Vec<f32>>;
        Minibatch {
            rows,
            obs: nets
                .policy
                .input(take(&mut batch.observations), rows, device),
            next: nets
                .policy
                .input(take(&mut batch.next_observations), rows, plain),
            actions: column(take(&mut batch.continuous_actions), device),
            rewards: column(take(&mut batch.rewards), plain),
            continues: column(take(&mut batch.continues), plain),
            noise,
        }
    }

    /// Draw set `k` as a `[seeds, rows, 1]` tensor on `device`.
    fn noise(&mut self, k: usize, device: &Device) -> Tensor<3> {
        let values = std::mem::take(&mut self.noise[k]);
        let seeds = values.len() / self.rows;
        Tensor::<3>::from_data(TensorData::new(values, [seeds, self.rows, 1]), device)
    }
}

/// The critics' step towards `targets` (without autodiff): `scale` times the sum of their
/// mean squared errors (SAC's 0.5, TD3's 1); returns each seed's loss.
fn critic_step(
    nets: &mut Networks,
    obs: Tensor<3>,
    actions: Tensor<3>,
    targets: Tensor<3>,
    scale: f64,
    rates: &[f64],
) -> Vec<f32> {
    let seeds = nets.policy.len();
    let targets = targets.autodiff();
    let q = nets.value.forward(critic_input(obs, actions));
    let errors = q
        .sub(Tensor::cat(vec![targets.clone(), targets], 0))
        .powi_scalar(2)
        .mean_dim(1);
    let second = errors.clone().narrow(0, seeds, seeds);
    let loss = errors.narrow(0, 0, seeds).add(second).mul_scalar(scale);
    let losses = floats(loss.clone().detach());
    let mut grads = loss.sum().backward();
    let mut grads = GradientsParams::from_module(&mut grads, &nets.value);
    let both: Vec<f64> = rates.iter().chain(rates).copied().collect();
    let stand_in = empty(&nets.value);
    let value = std::mem::replace(&mut nets.value, stand_in);
    nets.value = nets.value_adam.step_each(&both, value, &mut grads);
    losses
}

/// The actor's step on `loss` (`[seeds, 1, 1]`, with autodiff); returns each seed's loss.
fn actor_step(nets: &mut Networks, loss: Tensor<3>, rates: &[f64]) -> Vec<f32> {
    let losses = floats(loss.clone().detach());
    let mut grads = loss.sum().backward();
    let mut grads = GradientsParams::from_module(&mut grads, &nets.policy);
    let stand_in = empty(&nets.policy);
    let policy = std::mem::replace(&mut nets.policy, stand_in);
    nets.policy = nets.policy_adam.step_each(rates, policy, &mut grads);
    losses
}

/// Every seed's scalars of one step, [`STATS`] each (none where the step had none).
type StepStats = Vec<[Option<f32>; STATS]>;

/// One SAC gradient step of every seed on its own minibatch (see the module's summary).
fn sac_step(
    config: &PgConfig,
    nets: &mut Networks,
    members: &mut [Seed],
    rates: &[f64],
    batch: &mut Batch,
) -> StepStats {
    let Method::Sac {
        batch_size: n,
        tau,
        learn_ent_coef,
        target_entropy,
        ..
    } = config.method
    else {
        unreachable!("SAC's step runs a SAC config")
    };
    let seeds = members.len();
    let mut b = Minibatch::draw(config, nets, members, n, 2, batch);
    let (plain, device) = (nets.plain.clone(), nets.device.clone());

    // The actor's sample at the observations, its graph kept for the actor's loss.
    let (pi_actions, log_prob) =
        squashed_sample(nets.policy.forward(b.obs.clone()), b.noise(0, &device));

    // The temperature: the step's is the one before its own update.
    let parts = nets
        .off_policy
        .as_mut()
        .expect("an off-policy run has its parts");
    let coef = parts
        .log_ent_coef
        .as_mut()
        .expect("a SAC run has its temperature");
    let ent_coef: Vec<f32> = floats(coef.heads.layers[0].bias.val())
        .into_iter()
        .map(f32::exp)
        .collect();
    let per_seed = |values: &[f32], device: &Device| {
        Tensor::<3>::from_data(TensorData::new(values.to_vec(), [seeds, 1, 1]), device)
    };
    let mut ent_coef_loss = None;
    if learn_ent_coef {
        let target = target_entropy.unwrap_or(-1.0);
        let entropy_gap = log_prob.clone().detach().add_scalar(target).mean_dim(1);
        let loss = LogStd::forward(&coef.heads, 1, &device)
            .mul(entropy_gap)
            .neg();
        ent_coef_loss = Some(floats(loss.clone().detach()));
        let mut grads = loss.sum().backward();
        let mut grads = GradientsParams::from_module(&mut grads, &coef.heads);
        let stand_in = empty(&coef.heads);
        let heads = std::mem::replace(&mut coef.heads, stand_in);
        coef.heads = coef.adam.step_each(rates, heads, &mut grads);
    }

    // The critics' targets, without autodiff.
    let next_out = nets.policy.valid().forward(b.next.clone());
    let (next_actions, next_log_prob) = squashed_sample(next_out, b.noise(1, &plain));
    let next_q = twin_min(
        parts
            .target
            .forward(critic_input(b.next.clone(), next_actions)),
        seeds,
    );
    let soft = next_q.sub(next_log_prob.mul(per_seed(&ent_coef, &plain)));
    let targets = b
        .rewards
        .clone()
        .add(b.continues.clone().mul_scalar(config.gamma).mul(soft));
    let critic_losses = critic_step(nets, b.obs.clone(), b.actions.clone(), targets, 0.5, rates);

    // The actor's step, on the critics as they now are, their weights held.
    let held = nets.value.clone().no_grad();
    let q_pi = twin_min(held.forward(critic_input(b.obs, pi_actions)), seeds);
    let actor_loss = log_prob
        .mul(per_seed(&ent_coef, &device))
        .sub(q_pi)
        .mean_dim(1);
    let actor_losses = actor_step(nets, actor_loss, rates);

    let parts = nets
        .off_policy
        .as_mut()
        .expect("an off-policy run has its parts");
    parts.target = parts.target.soft_update(&nets.value, tau);
    (0..seeds)
        .map(|s| {
            [
                Some(actor_losses[s]),
                Some(critic_losses[s]),
                Some(ent_coef[s]),
                ent_coef_loss.as_ref().map(|l| l[s]),
            ]
        })
        .collect()
}

/// One TD3 gradient step of every seed on its own minibatch (see the module's summary), the
/// actor's and the targets' on every `policy_delay`-th of the seed's gradient steps.
fn td3_step(
    config: &PgConfig,
    nets: &mut Networks,
    members: &mut [Seed],
    rates: &[f64],
    batch: &mut Batch,
) -> StepStats {
    let Method::Td3 {
        batch_size: n,
        tau,
        policy_delay,
        target_policy_noise,
        target_noise_clip,
        ..
    } = config.method
    else {
        unreachable!("TD3's step runs a TD3 config")
    };
    let seeds = members.len();
    // SB3 counts the step before taking it; seeds of a population are at the same step.
    let delayed = (members[0].counters.gradient_steps + 1).is_multiple_of(policy_delay as u64);
    let mut b = Minibatch::draw(config, nets, members, n, 1, batch);
    let plain = nets.plain.clone();

    // The critics' targets, without autodiff: the target actor's action plus clipped noise.
    let parts = nets
        .off_policy
        .as_ref()
        .expect("an off-policy run has its parts");
    let target_actor = parts
        .target_actor
        .as_ref()
        .expect("a TD3 run has its target actor");
    let noise = b
        .noise(0, &plain)
        .mul_scalar(target_policy_noise)
        .clamp(-target_noise_clip, target_noise_clip);
    let next_actions = target_actor
        .forward(b.next.clone())
        .tanh()
        .add(noise)
        .clamp(-1.0, 1.0);
    let next_q = twin_min(
        parts
            .target
            .forward(critic_input(b.next.clone(), next_actions)),
        seeds,
    );
    let targets = b
        .rewards
        .clone()
        .add(b.continues.clone().mul_scalar(config.gamma).mul(next_q));
    let critic_losses = critic_step(nets, b.obs.clone(), b.actions.clone(), targets, 1.0, rates);

    let mut actor_losses = None;
    if delayed {
        let held = nets.value.clone().no_grad();
        let pi_actions = nets.policy.forward(b.obs.clone()).tanh();
        let q = held.forward(critic_input(b.obs, pi_actions));
        let loss = q.narrow(0, 0, seeds).mean_dim(1).neg();
        actor_losses = Some(actor_step(nets, loss, rates));
        let parts = nets
            .off_policy
            .as_mut()
            .expect("an off-policy run has its parts");
        parts.target = parts.target.soft_update(&nets.value, tau);
        let actor = parts
            .target_actor
            .take()
            .expect("a TD3 run has its target actor");
        parts.target_actor = Some(actor.soft_update(&nets.policy, tau));
    }
    (0..seeds)
        .map(|s| {
            [
                actor_losses.as_ref().map(|l| l[s]),
                Some(critic_losses[s]),
                None,
                None,
            ]
        })
        .collect()
}

/// An empty population of `like`'s activation, standing in while Adam takes one by value.
fn empty(like: &Population) -> Population {
    Population {
        layers: Vec::new(),
        activation: like.activation,
        input: None,
    }
}

/// Ends a train-frequency cycle of seed `i`: evaluates it when due and, when one of its
/// episodes ended, it evaluated or it spent its budget, writes a metrics line of the means
/// since the last (and `last/` where due); a stopped seed writes `last/`, its sums since the
/// last line kept there, so that a resumed run writes the lines a straight one does. Returns
/// whether it leaves.
fn end_cycle(
    config: &PgConfig,
    nets: &Networks,
    i: usize,
    member: &mut Seed,
    ended: bool,
    stopped: bool,
) -> Result<bool, PgError> {
    let c = member.counters;
    if member.window.sums.iter().any(|v| !v.is_finite()) {
        return Err(PgError::Diverged {
            seed: member.report.seed,
            env_steps: c.env_steps,
        });
    }
    let spent = c.env_steps >= config.total_timesteps;
    let (due, eval_mean) = evaluate_if_due(config, nets, i, member, spent)?;
    if !(ended || due || spent) {
        return if stopped {
            let flags = Flags {
                due: false,
                stopped: true,
                spent: false,
            };
            end_line(config, nets, i, member, None, flags)
        } else {
            Ok(false)
        };
    }
    member.report.updates += 1;
    let window = std::mem::take(&mut member.window);
    let mean = |k: usize| (window.counts[k] > 0).then(|| window.sums[k] / window.counts[k] as f64);
    let (ep_rew_mean, ep_len_mean) = member.recent_means();
    let line = OffPolicyUpdate {
        update: member.report.updates,
        env_steps: c.env_steps,
        total_timesteps: config.total_timesteps,
        episodes: c.episodes,
        n_updates: c.gradient_steps,
        ep_rew_mean,
        ep_len_mean,
        actor_loss: mean(0),
        critic_loss: mean(1),
        ent_coef: mean(2),
        ent_coef_loss: mean(3),
        learning_rate: config.learning_rate_schedule.value(
            config.learning_rate,
            c.env_steps,
            config.total_timesteps,
        ),
        eval_mean,
        wall_seconds: member.wall(),
    };
    let scalars = [
        ("train/learning_rate", Some(line.learning_rate)),
        ("train/n_updates", Some(c.gradient_steps as f64)),
        ("train/actor_loss", line.actor_loss),
        ("train/critic_loss", line.critic_loss),
        ("train/ent_coef", line.ent_coef),
        ("train/ent_coef_loss", line.ent_coef_loss),
        ("rollout/ep_rew_mean", line.ep_rew_mean),
        ("rollout/ep_len_mean", line.ep_len_mean),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_squashed_sample_and_its_log_probability_are_the_closed_forms() {
        let device = crate::learners::dqn::config::Backend::Flex.device();
        let (mean, log_std, noise) = ([0.3f32, -1.2], [-0.5f32, 3.0], [0.7f32, -1.1]);
        let out = Tensor::<3>::from_data(
            TensorData::new(vec![mean[0], log_std[0], mean[1], log_std[1]], [1, 2, 2]),
            &device,
        );
        let noise_t = Tensor::<3>::from_data(TensorData::new(noise.to_vec(), [1, 2, 1]), &device);
        let (action, log_prob) = squashed_sample(out, noise_t);
        let (action, log_prob) = (floats(action), floats(log_prob));
        for k in 0..2 {
            // The log standard deviation is clamped to at most 2.
            let ls = f64::from(log_std[k]).min(2.0);
            let u = f64::from(mean[k]) + ls.exp() * f64::from(noise[k]);
            // tanh in f32, as the network computes it: far out it is exactly +-1, and the
            // correction is then ln(1e-6), as SB3's is in float32.
            let a = f64::from((u as f32).tanh());
            let expected = -0.5 * f64::from(noise[k]).powi(2)
                - ls
                - 0.5 * (2.0 * std::f64::consts::PI).ln()
                - (1.0 - a * a + 1e-6).ln();
            assert!((f64::from(action[k]) - a).abs() < 1e-6, "{k}");
            assert!(
                (f64::from(log_prob[k]) - expected).abs() < 1e-4,
                "{k}: {} vs {expected}",
                log_prob[k]
            );
        }
    }

    #[test]
    fn a_squashed_action_scales_onto_the_bounds() {
        assert_eq!(unscale(-1.0, (-2.0, 2.0)), -2.0);
        assert_eq!(unscale(1.0, (-2.0, 2.0)), 2.0);
        assert_eq!(unscale(0.0, (-1.0, 3.0)), 1.0);
    }
}
