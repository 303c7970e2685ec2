//! A policy-gradient run's config: the task, the method (`[method]` with `kind = "ppo"`, `"a2c"`,
//! `"reinforce"`, `"sac"` or `"td3"` and the keys only it has), and the keys every method shares, named as
//! Stable-Baselines3 names them where it has them.

use serde::{Deserialize, Serialize};

use crate::learners::dqn::replay::MAX_CAPACITY;
use crate::learners::population::network::{Activation, NetworkError, Outputs, QNetworkConfig};
use crate::tasks::{Task, TaskError};

/// How a learning rate or clip range moves over the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Anneal {
    /// The value throughout.
    #[default]
    Constant,
    /// From the value down to 0 as the budget is spent: SB3's `progress_remaining` (1 minus
    /// the steps taken over `total_timesteps`, read before each update) times the value, as the
    /// RL Zoo's `lin_` values are.
    Linear,
}

impl Anneal {
    /// The value after `steps` of `total` environment steps.
    pub fn value(self, initial: f64, steps: u64, total: u64) -> f64 {
        match self {
            Anneal::Constant => initial,
            Anneal::Linear => initial * (1.0 - steps as f64 / total as f64),
        }
    }
}

/// How the policy picks its action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ActionDistribution {
    /// One of the task's discrete actions, from a softmax over the policy network's logits.
    #[default]
    Categorical,
    /// The task's continuous action, from a normal distribution whose mean is the policy
    /// network's single output and whose log standard deviation is a learned number of its own,
    /// not a function of the observation (SB3's `DiagGaussianDistribution`); the action is
    /// clipped to the task's bounds to step the task and learned from unclipped, as SB3 does.
    /// Acting greedily, the policy takes the mean, clipped.
    Gaussian,
}

/// The policy-gradient method and the keys only it has.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Method {
    /// Proximal policy optimisation (Schulman et al. 2017): rollouts of `n_steps` per lane,
    /// GAE, then `n_epochs` passes over the rollout in shuffled minibatches of `batch_size`
    /// rows, the probability ratio clipped to 1 ± `clip_range`.
    /// Missing keys: the RL Zoo's CartPole values (`configs/ppo.toml`'s).
    Ppo {
        #[serde(default = "defaults::ppo_n_steps")]
        n_steps: usize,
        #[serde(default = "defaults::ppo_n_epochs")]
        n_epochs: usize,
        #[serde(default = "defaults::ppo_batch_size")]
        batch_size: usize,
        #[serde(default = "defaults::clip_range")]
        clip_range: f64,
        #[serde(default = "defaults::linear")]
        clip_range_schedule: Anneal,
        #[serde(default = "defaults::ppo_gae_lambda")]
        gae_lambda: f64,
        /// Each minibatch's advantages shifted to mean 0 and scaled to standard deviation 1.
        #[serde(default = "defaults::yes")]
        normalize_advantage: bool,
    },
    /// Advantage actor-critic (Mnih et al. 2016, synchronous): rollouts of `n_steps` per lane,
    /// GAE, one gradient step on the whole rollout. Missing keys: SB3's A2C defaults.
    A2c {
        #[serde(default = "defaults::a2c_n_steps")]
        n_steps: usize,
        #[serde(default = "defaults::a2c_gae_lambda")]
        gae_lambda: f64,
        #[serde(default)]
        normalize_advantage: bool,
    },
    /// REINFORCE (Williams 1992) with a learned baseline: every lane plays one whole episode,
    /// each step's advantage is its discounted return from there on less the value network's
    /// estimate, one gradient step on all of the episodes. Missing key: normalised advantages.
    Reinforce {
        #[serde(default = "defaults::yes")]
        normalize_advantage: bool,
    },
    /// Soft actor-critic (Haarnoja et al. 2018, with the automatic entropy temperature), as
    /// Stable-Baselines3's `SAC` runs it: off-policy from a replay buffer of `buffer_size`
    /// transitions per seed, uniformly random actions for the first `learning_starts` steps,
    /// then every `train_freq` steps of every lane `gradient_steps` gradient steps on minibatches
    /// of `batch_size`: the temperature's, then the two critics' (the policy network is the
    /// actor, the value network each critic, reading the observation and the action), then the
    /// actor's, and the target critics moved `tau` towards the critics. The actor's two outputs
    /// are a Gaussian's mean and log standard deviation (clamped to [-20, 2]); its action is
    /// tanh of a draw, scaled to the task's bounds, and acting greedily, tanh of the mean.
    /// Missing keys: SB3's SAC defaults.
    Sac {
        #[serde(default = "defaults::sac_buffer_size")]
        buffer_size: usize,
        #[serde(default = "defaults::sac_learning_starts")]
        learning_starts: u64,
        #[serde(default = "defaults::sac_batch_size")]
        batch_size: usize,
        #[serde(default = "defaults::sac_tau")]
        tau: f64,
        #[serde(default = "defaults::one")]
        train_freq: usize,
        #[serde(default = "defaults::one")]
        gradient_steps: usize,
        /// The entropy temperature at the start (SB3's `ent_coef = "auto_X"`'s X; "auto" is 1).
        #[serde(default = "defaults::sac_ent_coef_init")]
        ent_coef_init: f64,
        /// Learn the temperature towards `target_entropy` (SB3's `"auto"`); otherwise it stays
        /// `ent_coef_init` (SB3's fixed `ent_coef`).
        #[serde(default = "defaults::yes")]
        learn_ent_coef: bool,
        /// The entropy the temperature steers towards; absent: minus the action's dimension
        /// (SB3's `"auto"`: -1).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        target_entropy: Option<f64>,
    },
    /// Twin delayed DDPG (Fujimoto et al. 2018), as Stable-Baselines3's `TD3` runs it: the replay,
    /// warm-up and training cadence of SAC; a deterministic actor (tanh of its one output,
    /// scaled to the task's bounds) acting with Gaussian noise of `action_noise` (on the
    /// squashed action, clipped to [-1, 1]); two critics whose targets take the target actor's
    /// action plus noise of `target_policy_noise` clipped to `target_noise_clip`; the actor
    /// (maximising the first critic) and both targets updated every `policy_delay` gradient
    /// steps. Missing keys: SB3's TD3 defaults (no action noise unless given).
    Td3 {
        #[serde(default = "defaults::sac_buffer_size")]
        buffer_size: usize,
        #[serde(default = "defaults::sac_learning_starts")]
        learning_starts: u64,
        #[serde(default = "defaults::sac_batch_size")]
        batch_size: usize,
        #[serde(default = "defaults::sac_tau")]
        tau: f64,
        #[serde(default = "defaults::one")]
        train_freq: usize,
        #[serde(default = "defaults::one")]
        gradient_steps: usize,
        #[serde(default = "defaults::td3_policy_delay")]
        policy_delay: usize,
        #[serde(default = "defaults::td3_target_policy_noise")]
        target_policy_noise: f64,
        #[serde(default = "defaults::td3_target_noise_clip")]
        target_noise_clip: f64,
        /// The standard deviation of the exploration noise on the squashed action (SB3's
        /// `NormalActionNoise` sigma; the RL Zoo's `noise_std`); 0: none.
        #[serde(default)]
        action_noise: f64,
    },
}

/// The defaults of a `[method]` table's missing keys.
mod defaults {
    use super::Anneal;

    pub fn ppo_n_steps() -> usize {
        32
    }
    pub fn ppo_n_epochs() -> usize {
        20
    }
    pub fn ppo_batch_size() -> usize {
        256
    }
    pub fn clip_range() -> f64 {
        0.2
    }
    pub fn linear() -> Anneal {
        Anneal::Linear
    }
    pub fn ppo_gae_lambda() -> f64 {
        0.8
    }
    pub fn yes() -> bool {
        true
    }
    pub fn a2c_n_steps() -> usize {
        5
    }
    pub fn a2c_gae_lambda() -> f64 {
        1.0
    }
    pub fn sac_buffer_size() -> usize {
        1_000_000
    }
    pub fn sac_learning_starts() -> u64 {
        100
    }
    pub fn sac_batch_size() -> usize {
        256
    }
    pub fn sac_tau() -> f64 {
        0.005
    }
    pub fn one() -> usize {
        1
    }
    pub fn sac_ent_coef_init() -> f64 {
        1.0
    }
    pub fn td3_policy_delay() -> usize {
        2
    }
    pub fn td3_target_policy_noise() -> f64 {
        0.2
    }
    pub fn td3_target_noise_clip() -> f64 {
        0.5
    }
}

impl Method {
    /// Its name in output and on the command line: `ppo`, `a2c`, `reinforce`, `sac`, `td3`.
    pub fn name(&self) -> &'static str {
        match self {
            Method::Ppo { .. } => "ppo",
            Method::A2c { .. } => "a2c",
            Method::Reinforce { .. } => "reinforce",
            Method::Sac { .. } => "sac",
            Method::Td3 { .. } => "td3",
        }
    }

    /// Its name in tables: `PPO`, `A2C`, `REINFORCE`, `SAC`, `TD3`.
    pub fn label(&self) -> &'static str {
        match self {
            Method::Ppo { .. } => "PPO",
            Method::A2c { .. } => "A2C",
            Method::Reinforce { .. } => "REINFORCE",
            Method::Sac { .. } => "SAC",
            Method::Td3 { .. } => "TD3",
        }
    }
}

/// Everything that defines a policy-gradient run except the seed. Every key is optional in a
/// file: a missing one takes `configs/ppo.toml`'s value, but for `max_grad_norm` (absent: no
/// clipping) and `eval_threshold` (absent: the task's reward threshold); a `[method]` table's
/// missing keys take that method's defaults ([`Method`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PgConfig {
    /// The task, as every config's `[env]` table.
    #[serde(with = "crate::tasks::serde_task")]
    pub env: Task,
    pub method: Method,
    /// How the policy picks its action (absent: categorical, over the task's discrete actions).
    #[serde(default, skip_serializing_if = "is_categorical")]
    pub action_distribution: ActionDistribution,
    /// A Gaussian policy's log standard deviation at the start (SB3's `log_std_init`).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub log_std_init: f64,
    /// Environments (lanes) each seed steps side by side.
    pub n_envs: usize,
    /// The environment-step budget, every lane's steps counted.
    pub total_timesteps: u64,
    pub gamma: f64,
    /// Adam's learning rate (shared by the policy and value networks).
    pub learning_rate: f64,
    pub learning_rate_schedule: Anneal,
    /// Adam's epsilon (SB3's PPO and A2C with Adam: 1e-5).
    pub adam_epsilon: f64,
    /// Weight of the entropy bonus.
    pub ent_coef: f64,
    /// Weight of the value loss.
    pub vf_coef: f64,
    /// Each seed's gradient (both networks' together) is scaled to at most this L2 norm, as
    /// `torch.nn.utils.clip_grad_norm_` does; absent, no clipping.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_grad_norm: Option<f64>,
    /// The policy network: observations to one logit per action.
    pub policy_network: QNetworkConfig,
    /// The value network: observations to one value.
    pub value_network: QNetworkConfig,
    /// Map each observed value from the task's plausible range onto [-1, 1] first.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub normalize_observations: bool,
    /// Environment steps between greedy evaluations (at the first update at or past each
    /// multiple), and at the end.
    pub eval_interval: u64,
    /// Greedy episodes per evaluation.
    pub eval_episodes: usize,
    /// Evaluation episode i starts as the reference's reset(seed = eval_seed + i).
    pub eval_seed: u64,
    /// The mean return an evaluation must reach to count as solved; absent: the task's reward
    /// threshold.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eval_threshold: Option<f64>,
    /// Stop a seed at its first evaluation at or above the threshold (otherwise it spends its
    /// whole budget).
    pub stop_when_solved: bool,
}

fn is_categorical(d: &ActionDistribution) -> bool {
    *d == ActionDistribution::Categorical
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Default for PgConfig {
    /// The RL Zoo's PPO for CartPole-v1 (its `hyperparams/ppo.yml`), with SB3's default networks
    /// (separate policy and value networks of two tanh layers of 64).
    fn default() -> Self {
        let network = QNetworkConfig {
            hidden: vec![64, 64],
            activation: Activation::Tanh,
            ..QNetworkConfig::default()
        };
        PgConfig {
            env: Task::default(),
            action_distribution: ActionDistribution::Categorical,
            log_std_init: 0.0,
            method: Method::Ppo {
                n_steps: defaults::ppo_n_steps(),
                n_epochs: defaults::ppo_n_epochs(),
                batch_size: defaults::ppo_batch_size(),
                clip_range: defaults::clip_range(),
                clip_range_schedule: defaults::linear(),
                gae_lambda: defaults::ppo_gae_lambda(),
                normalize_advantage: true,
            },
            n_envs: 8,
            total_timesteps: 100_000,
            gamma: 0.98,
            learning_rate: 1e-3,
            learning_rate_schedule: Anneal::Linear,
            adam_epsilon: 1e-5,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: Some(0.5),
            policy_network: network.clone(),
            value_network: network,
            normalize_observations: false,
            eval_interval: 2560,
            eval_episodes: 100,
            eval_seed: 1_000_000_000,
            eval_threshold: None,
            stop_when_solved: true,
        }
    }
}

/// A policy-gradient config that cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PgConfigError {
    #[error(transparent)]
    Task(#[from] TaskError),
    #[error("{which}: {error}")]
    Network {
        which: &'static str,
        error: NetworkError,
    },
    #[error("{field} is 0; it must be at least 1")]
    Zero { field: &'static str },
    #[error("{field} is {value}; it must be {allowed}")]
    Range {
        field: &'static str,
        value: f64,
        allowed: &'static str,
    },
    #[error(
        "method.batch_size is {batch}, more than a rollout's {rows} rows (n_envs x method.n_steps); lower it or lengthen the rollout"
    )]
    BatchTooLarge { batch: usize, rows: usize },
    #[error(
        "a rollout is {0} rows (n_envs x method.n_steps, or n_envs whole episodes); at most 1,000,000 are allowed"
    )]
    RolloutTooLarge(u64),
    #[error(
        "action_distribution = \"gaussian\" acts with a task's continuous action, and {0} has none; train it with the categorical policy (leave action_distribution out) or choose pendulum, mountain-car-continuous or cartpole-swingup"
    )]
    NotContinuous(&'static str),
    #[error(
        "log_std_init is {0}, and only a Gaussian policy has a standard deviation; remove it or set action_distribution = \"gaussian\""
    )]
    LogStdWithoutGaussian(f64),
    #[error(
        "REINFORCE plays whole episodes, and {0} has no step limit; give the task max_episode_steps"
    )]
    Unbounded(&'static str),
    #[error(
        "{method} learns a task's continuous action, and {task} has none; choose pendulum, mountain-car-continuous or cartpole-swingup, or train {task} with PPO, A2C or REINFORCE"
    )]
    OffPolicyNotContinuous {
        method: &'static str,
        task: &'static str,
    },
    #[error(
        "{field} is {value}; at most {most} is allowed (every seed keeps a replay buffer of method.buffer_size transitions, and each gradient step runs method.batch_size rows through every network)"
    )]
    ReplayTooLarge {
        field: &'static str,
        value: usize,
        most: usize,
    },
    #[error("{key} is not {method}'s ({why}); remove it from the config")]
    NotOffPolicys {
        key: &'static str,
        method: &'static str,
        why: &'static str,
    },
}

/// The most rows a SAC or TD3 minibatch may have.
pub const MAX_BATCH_SIZE: usize = 65_536;

impl PgConfig {
    /// Checks every field, naming the first bad one and what is allowed.
    pub fn validate(&self) -> Result<(), PgConfigError> {
        self.env.validate()?;
        for (which, network) in [
            ("policy_network", &self.policy_network),
            ("value_network", &self.value_network),
        ] {
            network
                .validate()
                .map_err(|error| PgConfigError::Network { which, error })?;
        }
        let mut counts = vec![
            ("n_envs", self.n_envs as u64),
            ("total_timesteps", self.total_timesteps),
            ("eval_interval", self.eval_interval),
            ("eval_episodes", self.eval_episodes as u64),
        ];
        match self.method {
            Method::Ppo {
                n_steps,
                n_epochs,
                batch_size,
                ..
            } => counts.extend([
                ("method.n_steps", n_steps as u64),
                ("method.n_epochs", n_epochs as u64),
                ("method.batch_size", batch_size as u64),
            ]),
            Method::A2c { n_steps, .. } => counts.push(("method.n_steps", n_steps as u64)),
            Method::Reinforce { .. } => {}
            Method::Sac {
                buffer_size,
                batch_size,
                train_freq,
                gradient_steps,
                ..
            } => counts.extend([
                ("method.buffer_size", buffer_size as u64),
                ("method.batch_size", batch_size as u64),
                ("method.train_freq", train_freq as u64),
                ("method.gradient_steps", gradient_steps as u64),
            ]),
            Method::Td3 {
                buffer_size,
                batch_size,
                train_freq,
                gradient_steps,
                policy_delay,
                ..
            } => counts.extend([
                ("method.buffer_size", buffer_size as u64),
                ("method.batch_size", batch_size as u64),
                ("method.train_freq", train_freq as u64),
                ("method.gradient_steps", gradient_steps as u64),
                ("method.policy_delay", policy_delay as u64),
            ]),
        }
        if let Some(&(field, _)) = counts.iter().find(|(_, v)| *v == 0) {
            return Err(PgConfigError::Zero { field });
        }
        let positive = "a number greater than 0";
        let unit = "a number from 0 to 1";
        let mut ranges = vec![
            ("gamma", self.gamma, unit, (0.0..=1.0).contains(&self.gamma)),
            (
                "learning_rate",
                self.learning_rate,
                positive,
                self.learning_rate > 0.0,
            ),
            (
                "adam_epsilon",
                self.adam_epsilon,
                positive,
                self.adam_epsilon > 0.0,
            ),
            (
                "ent_coef",
                self.ent_coef,
                "a number 0 or greater",
                self.ent_coef >= 0.0,
            ),
            (
                "vf_coef",
                self.vf_coef,
                "a number 0 or greater",
                self.vf_coef >= 0.0,
            ),
            (
                "log_std_init",
                self.log_std_init,
                "a number from -20 to 2",
                (-20.0..=2.0).contains(&self.log_std_init),
            ),
        ];
        if let Some(n) = self.max_grad_norm {
            ranges.push((
                "max_grad_norm",
                n,
                "a number greater than 0 (or absent)",
                n > 0.0,
            ));
        }
        match self.method {
            Method::Ppo {
                clip_range,
                gae_lambda,
                ..
            } => ranges.extend([
                ("method.clip_range", clip_range, positive, clip_range > 0.0),
                (
                    "method.gae_lambda",
                    gae_lambda,
                    unit,
                    (0.0..=1.0).contains(&gae_lambda),
                ),
            ]),
            Method::A2c { gae_lambda, .. } => ranges.push((
                "method.gae_lambda",
                gae_lambda,
                unit,
                (0.0..=1.0).contains(&gae_lambda),
            )),
            Method::Reinforce { .. } => {}
            Method::Sac {
                tau,
                ent_coef_init,
                target_entropy,
                ..
            } => {
                ranges.extend([
                    (
                        "method.tau",
                        tau,
                        "a number greater than 0 and at most 1",
                        tau > 0.0 && tau <= 1.0,
                    ),
                    (
                        "method.ent_coef_init",
                        ent_coef_init,
                        positive,
                        ent_coef_init > 0.0,
                    ),
                ]);
                if let Some(t) = target_entropy {
                    ranges.push(("method.target_entropy", t, "a finite number", true));
                }
            }
            Method::Td3 {
                tau,
                target_policy_noise,
                target_noise_clip,
                action_noise,
                ..
            } => {
                let at_least_0 = "a number 0 or greater";
                ranges.extend([
                    (
                        "method.tau",
                        tau,
                        "a number greater than 0 and at most 1",
                        tau > 0.0 && tau <= 1.0,
                    ),
                    (
                        "method.target_policy_noise",
                        target_policy_noise,
                        at_least_0,
                        target_policy_noise >= 0.0,
                    ),
                    (
                        "method.target_noise_clip",
                        target_noise_clip,
                        at_least_0,
                        target_noise_clip >= 0.0,
                    ),
                    (
                        "method.action_noise",
                        action_noise,
                        at_least_0,
                        action_noise >= 0.0,
                    ),
                ]);
            }
        }
        if let Some(&(field, value, allowed, _)) =
            ranges.iter().find(|(_, v, _, ok)| !(v.is_finite() && *ok))
        {
            return Err(PgConfigError::Range {
                field,
                value,
                allowed,
            });
        }
        let rows = self.rollout_rows();
        if rows > 1_000_000 {
            return Err(PgConfigError::RolloutTooLarge(rows));
        }
        if let Method::Ppo { batch_size, .. } = self.method
            && batch_size as u64 > rows
        {
            return Err(PgConfigError::BatchTooLarge {
                batch: batch_size,
                rows: rows as usize,
            });
        }
        if self.is_off_policy() {
            return self.validate_off_policy();
        }
        match self.action_distribution {
            ActionDistribution::Gaussian if self.env.continuous_bounds().is_none() => {
                return Err(PgConfigError::NotContinuous(self.env.name()));
            }
            ActionDistribution::Categorical if self.log_std_init != 0.0 => {
                return Err(PgConfigError::LogStdWithoutGaussian(self.log_std_init));
            }
            _ => {}
        }
        if matches!(self.method, Method::Reinforce { .. }) && self.env.max_episode_steps().is_none()
        {
            return Err(PgConfigError::Unbounded(self.env.name()));
        }
        Ok(())
    }

    /// SAC's and TD3's checks past the shared ones: a continuous task, and none of the keys only
    /// the on-policy methods read.
    fn validate_off_policy(&self) -> Result<(), PgConfigError> {
        if self.env.continuous_bounds().is_none() {
            return Err(PgConfigError::OffPolicyNotContinuous {
                method: self.method.label(),
                task: self.env.name(),
            });
        }
        let not_sacs = [
            (
                "action_distribution",
                self.action_distribution != ActionDistribution::Categorical,
                "its actor is tanh-squashed",
            ),
            (
                "log_std_init",
                self.log_std_init != 0.0,
                "its actor outputs its own log standard deviation",
            ),
            (
                "ent_coef",
                self.ent_coef != 0.0,
                if self.is_sac() {
                    "its entropy temperature is method.ent_coef_init"
                } else {
                    "TD3 has no entropy bonus"
                },
            ),
            (
                "max_grad_norm",
                self.max_grad_norm.is_some(),
                "SB3's SAC and TD3 do not clip gradients",
            ),
        ];
        if let Some(&(key, _, why)) = not_sacs.iter().find(|(_, set, _)| *set) {
            return Err(PgConfigError::NotOffPolicys {
                key,
                method: self.method.label(),
                why,
            });
        }
        if let Method::Sac {
            buffer_size,
            batch_size,
            ..
        }
        | Method::Td3 {
            buffer_size,
            batch_size,
            ..
        } = self.method
        {
            let bounds = [
                ("method.buffer_size", buffer_size, MAX_CAPACITY),
                ("method.batch_size", batch_size, MAX_BATCH_SIZE),
            ];
            if let Some(&(field, value, most)) = bounds.iter().find(|(_, v, most)| v > most) {
                return Err(PgConfigError::ReplayTooLarge { field, value, most });
            }
        }
        Ok(())
    }

    /// Whether the method is SAC.
    pub fn is_sac(&self) -> bool {
        matches!(self.method, Method::Sac { .. })
    }

    /// Whether the method learns off-policy from a replay buffer (SAC, TD3).
    pub fn is_off_policy(&self) -> bool {
        matches!(self.method, Method::Sac { .. } | Method::Td3 { .. })
    }

    /// The most rows a rollout of one seed holds: `n_envs` lanes of `n_steps`, or for REINFORCE
    /// `n_envs` whole episodes of at most the task's step limit, or for SAC and TD3 `n_envs` lanes
    /// of `train_freq` steps.
    pub fn rollout_rows(&self) -> u64 {
        let steps = match self.method {
            Method::Ppo { n_steps, .. } | Method::A2c { n_steps, .. } => n_steps as u64,
            Method::Reinforce { .. } => u64::from(self.env.max_episode_steps().unwrap_or(0)),
            Method::Sac { train_freq, .. } | Method::Td3 { train_freq, .. } => train_freq as u64,
        };
        steps.saturating_mul(self.n_envs as u64)
    }

    /// Whether the policy acts with the task's continuous action (a Gaussian policy, or SAC's
    /// squashed one).
    pub fn continuous(&self) -> bool {
        self.gaussian() || self.is_off_policy()
    }

    /// Whether the policy is PPO's, A2C's or REINFORCE's Gaussian, with a log standard deviation
    /// of its own.
    pub fn gaussian(&self) -> bool {
        self.action_distribution == ActionDistribution::Gaussian
    }

    /// What the policy network outputs: a logit per discrete action, a Gaussian's mean, SAC's
    /// mean and log standard deviation before the squashing, or TD3's action before it.
    pub fn outputs(&self) -> Outputs {
        if self.is_sac() {
            Outputs::Squashed
        } else if self.is_off_policy() {
            Outputs::Tanh
        } else if self.gaussian() {
            Outputs::Mean
        } else {
            Outputs::Logits
        }
    }

    /// The policy network's outputs in number.
    pub fn policy_outputs(&self) -> usize {
        self.outputs().count(&self.env)
    }

    /// The CSV columns of its `progress.csv`: SB3's SAC and TD3 scalars, or its PPO's and A2C's.
    pub fn log_columns(&self) -> &'static [&'static str] {
        if self.is_off_policy() {
            crate::learners::logs::SAC_COLUMNS
        } else {
            crate::learners::logs::PG_COLUMNS
        }
    }

    /// The mean return an evaluation must reach to count as solved, if any.
    pub fn threshold(&self) -> Option<f64> {
        self.eval_threshold.or(self.env.reward_threshold())
    }

    /// The config as TOML that trains the run again.
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped(name: &str) -> PgConfig {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("configs")
            .join(name);
        crate::config::load_toml(&path).unwrap()
    }

    #[test]
    fn ppo_toml_is_the_built_in_default_and_every_shipped_config_is_valid() {
        assert_eq!(shipped("ppo.toml"), PgConfig::default());
        for name in [
            "ppo.toml",
            "a2c.toml",
            "reinforce.toml",
            "ppo-acrobot.toml",
            "ppo-mountain-car.toml",
            "ppo-pendulum.toml",
            "ppo-cartpole-swingup-continuous.toml",
            "ppo-mountain-car-continuous.toml",
            "ppo-cartpole-swingup.toml",
            "ppo-cartpole-physical.toml",
            "sac-pendulum.toml",
            "td3-pendulum.toml",
        ] {
            shipped(name).validate().unwrap();
        }
    }

    #[test]
    fn missing_keys_take_their_defaults() {
        let read = |text: &str| -> PgConfig {
            crate::config::from_toml_str(text, std::path::Path::new("x")).unwrap()
        };
        assert_eq!(
            read("max_grad_norm = 0.5\n"),
            PgConfig::default(),
            "an almost empty file is ppo.toml"
        );
        let a2c = read("[method]\nkind = \"a2c\"\n");
        assert_eq!(
            a2c.method,
            Method::A2c {
                n_steps: 5,
                gae_lambda: 1.0,
                normalize_advantage: false
            }
        );
        assert_eq!(a2c.max_grad_norm, None);
    }

    #[test]
    fn bad_values_are_named() {
        let bad = |f: &dyn Fn(&mut PgConfig)| {
            let mut c = PgConfig::default();
            f(&mut c);
            c.validate().unwrap_err().to_string()
        };
        assert_eq!(bad(&|c| c.n_envs = 0), "n_envs is 0; it must be at least 1");
        assert_eq!(
            bad(&|c| c.gamma = 1.5),
            "gamma is 1.5; it must be a number from 0 to 1"
        );
        assert!(
            bad(&|c| {
                if let Method::Ppo { batch_size, .. } = &mut c.method {
                    *batch_size = 257;
                }
            })
            .starts_with("method.batch_size is 257, more than a rollout's 256 rows")
        );
        assert_eq!(
            bad(&|c| c.max_grad_norm = Some(f64::NAN)),
            "max_grad_norm is NaN; it must be a number greater than 0 (or absent)"
        );
    }

    #[test]
    fn linear_annealing_is_sb3s_progress_remaining() {
        assert_eq!(
            Anneal::Linear.value(1e-3, 256, 100_000),
            1e-3 * (1.0 - 0.00256)
        );
        assert_eq!(Anneal::Constant.value(0.2, 99_999, 100_000), 0.2);
    }
}
