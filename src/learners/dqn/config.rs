//! The DQN's hyper-parameters, each declared once with its default and a one-line meaning.
//! Names follow CleanRL and Stable-Baselines3 so a reader can cross-check them.

use serde::{Deserialize, Serialize};

use crate::learners::population::network::QNetworkConfig;
use crate::learners::schedule::Schedule;
use crate::tasks::Task;

/// The tensor backend: a runtime choice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Backend {
    /// burn-flex, the maintained pure-Rust CPU backend.
    #[default]
    Flex,
    /// burn-ndarray (deprecated upstream, kept selectable for comparison).
    Ndarray,
}

impl Backend {
    /// The backend's plain (inference) device.
    pub fn device(self) -> burn::tensor::Device {
        match self {
            Backend::Flex => burn::tensor::Device::flex(),
            #[allow(deprecated)] // burn-ndarray is deprecated upstream; the issue asks for it
            Backend::Ndarray => burn::tensor::Device::ndarray(),
        }
    }

    /// Every backend, for help texts and errors.
    pub const ALL: [Backend; 2] = [Backend::Flex, Backend::Ndarray];

    /// The name used in configs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Flex => "flex",
            Backend::Ndarray => "ndarray",
        }
    }
}

/// A backend name this build does not have.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("unknown backend '{0}'; choose one of: flex, ndarray")]
pub struct UnknownBackend(pub String);

impl std::str::FromStr for Backend {
    type Err = UnknownBackend;
    fn from_str(s: &str) -> Result<Backend, UnknownBackend> {
        Backend::ALL
            .into_iter()
            .find(|b| b.name() == s)
            .ok_or_else(|| UnknownBackend(s.to_string()))
    }
}

/// The regression loss on the TD error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Loss {
    /// Mean squared error (the report's).
    #[default]
    Mse,
    /// Huber (smooth L1) with delta 1.
    Huber,
}

/// What the exploration schedule's index counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ScheduleUnit {
    /// Environment steps.
    #[default]
    Step,
    /// Finished episodes.
    Episode,
}

/// Everything that defines a DQN run except the seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DqnConfig {
    /// The task trained on: a table with `task = "NAME"` and its parameters (an older table
    /// without `task` is CartPole's, see [`crate::store::upgrade`]).
    #[serde(with = "crate::tasks::serde_task")]
    pub env: Task,
    /// The Q-network's shape.
    pub network: QNetworkConfig,
    /// Tensor backend.
    pub backend: Backend,
    /// Environment steps at most.
    pub total_timesteps: u64,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// Adam's learning rate once the run is solved (with `stop_when_solved = false`); absent:
    /// `learning_rate` throughout.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub learning_rate_after_solved: Option<f64>,
    /// The exploration rate once the run is solved (with `stop_when_solved = false`), 0 to 1;
    /// absent: the `exploration` schedule throughout.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exploration_after_solved: Option<f64>,
    /// Adam's epsilon (Keras 1e-7, PyTorch 1e-8).
    pub adam_epsilon: f64,
    /// Replay capacity in transitions.
    pub buffer_size: usize,
    /// Discount factor.
    pub gamma: f64,
    /// Bootstrap after this many steps: the target of a sampled transition is its next `n`
    /// rewards discounted, `r_0 + gamma r_1 + ... + gamma^(m-1) r_(m-1)`, plus `gamma^m` times
    /// the target network's value `m` steps on, where `m` is `n` or fewer when the episode ends
    /// (or the replay holds no later step) first; 1 is plain DQN's one-step target.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub n_step: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Environment steps before learning starts (and before the buffer is sampled).
    pub learning_starts: u64,
    /// Learn every this many environment steps ...
    pub train_frequency: u64,
    /// ... taking this many gradient steps each time.
    pub gradient_steps: u64,
    /// Every this many environment steps, the target network moves towards the online one ...
    pub target_update_interval: u64,
    /// ... by this fraction: target = tau * online + (1 - tau) * target (1 = hard copy).
    pub tau: f64,
    /// Bootstrap with the online network's argmax evaluated by the target network.
    pub double_dqn: bool,
    /// TD loss.
    pub loss: Loss,
    /// Clip each seed's gradient, parameter tensor by parameter tensor, to this L2 norm (as
    /// Burn's clipping does; not the global norm over all tensors); without the key, no clipping.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_grad_norm: Option<f64>,
    /// Epsilon for epsilon-greedy exploration.
    pub exploration: Schedule,
    /// What the exploration schedule counts.
    pub exploration_unit: ScheduleUnit,
    /// Evaluate the greedy policy every this many environment steps (0: only at the end).
    pub eval_interval: u64,
    /// Greedy episodes per evaluation.
    pub eval_episodes: usize,
    /// Stop once an evaluation's mean return reaches this; absent: the task's reward threshold
    /// (CartPole-v1 475, Acrobot-v1 -100, MountainCar-v0 -110; the swing-up has none, so its
    /// runs use their whole budget).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eval_threshold: Option<f64>,
    /// A stricter test of an evaluation that reaches the threshold before the run counts as
    /// solved: every one of a few longer greedy episodes must succeed (CartPole: last all their
    /// steps). Absent: the first evaluation reaching the threshold solves the run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stable: Option<StableCheck>,
    /// End the run once it is solved (the model it reports is the solved one either way); false
    /// trains on to the budget, for measuring whether learning stays solved.
    #[serde(default = "yes", skip_serializing_if = "is_true")]
    pub stop_when_solved: bool,
    /// Evaluation episode i starts as Gymnasium's reset(seed = eval_seed + i), apart from training.
    pub eval_seed: u64,
    /// Save the last checkpoint every this many environment steps (0: only at the end).
    pub checkpoint_interval: u64,
    /// Map each observed value from the task's plausible range onto [-1, 1] before the network
    /// (MountainCar's velocity spans 0.14 where its position spans 1.8).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub normalize_observations: bool,
    /// Start from this saved network's weights instead of drawing them (fine-tuning a model of
    /// the same shape, trained on this task or one of the same observations and actions); the
    /// target network, Adam and the replay start afresh.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init_weights: Option<std::path::PathBuf>,
    /// Domain randomisation: before every training episode, each parameter named here is drawn
    /// uniformly from its `[low, high]` (`randomize = { length = [0.25, 1.0] }`); evaluations
    /// run on `env` as it is.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub randomize: std::collections::BTreeMap<String, [f64; 2]>,
}

impl Default for DqnConfig {
    /// The project's default: the design card's 4-24-24-2 with Adam and MSE, tuned on seeds
    /// 0..100 and judged on 1000..1100 (see configs/dqn.toml).
    fn default() -> Self {
        DqnConfig {
            env: Task::default(),
            network: QNetworkConfig::default(),
            backend: Backend::Flex,
            total_timesteps: 50_000,
            learning_rate: 2e-2,
            learning_rate_after_solved: Some(1e-3),
            exploration_after_solved: Some(0.0),
            adam_epsilon: 1e-8,
            buffer_size: 100_000,
            gamma: 0.999,
            n_step: 2,
            batch_size: 64,
            learning_starts: 500,
            train_frequency: 8,
            gradient_steps: 5,
            target_update_interval: 80,
            tau: 1.0,
            double_dqn: true,
            loss: Loss::Mse,
            max_grad_norm: None,
            exploration: Schedule::Linear {
                start: 1.0,
                end: 0.2,
                duration: 3_000,
            },
            exploration_unit: ScheduleUnit::Step,
            eval_interval: 500,
            eval_episodes: 100,
            eval_threshold: None,
            stable: Some(StableCheck {
                episodes: 20,
                max_episode_steps: 10_000,
            }),
            stop_when_solved: true,
            eval_seed: 1_000_000_000,
            checkpoint_interval: 10_000,
            normalize_observations: true,
            init_weights: None,
            randomize: Default::default(),
        }
    }
}

/// The long evaluation that an evaluation reaching the threshold must also pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StableCheck {
    /// Greedy episodes, on seeds apart from the evaluation's ...
    pub episodes: usize,
    /// ... each of at most this many steps (the task's `max_episode_steps` for this test).
    pub max_episode_steps: u32,
}

impl StableCheck {
    /// Evaluation episode i of the check starts as reset(seed = eval_seed + SEED_OFFSET
    /// + i): apart from the ordinary evaluation's episodes.
    pub const SEED_OFFSET: u64 = 1 << 32;
    /// The most environment steps one check may take (episodes times their step limit).
    pub const MAX_STEPS: u64 = 10_000_000;
}

fn yes() -> bool {
    true
}

fn is_true(b: &bool) -> bool {
    *b
}

fn one() -> usize {
    1
}

fn is_one(n: &usize) -> bool {
    *n == 1
}

/// A DQN configuration that cannot be trained: the first bad field, what it holds and what is
/// allowed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DqnConfigError {
    #[error("randomize.{name}: {reason}")]
    Randomize { name: String, reason: String },
    #[error("env: {0}")]
    Env(#[from] crate::tasks::TaskError),
    #[error(transparent)]
    Network(#[from] crate::learners::population::network::NetworkError),
    #[error(transparent)]
    Schedule(#[from] crate::learners::schedule::ScheduleError),
    #[error("{field} is 0; it must be at least 1")]
    Zero { field: &'static str },
    #[error(
        "n_step is {n_step}; it must be at least 1 (one-step targets), at most 1000 and at most buffer_size ({buffer_size})"
    )]
    NStep { n_step: usize, buffer_size: usize },
    #[error("buffer_size is {0}; at most 50,000,000 is allowed")]
    BufferTooLarge(usize),
    #[error("{field} is {value}; it must be a number greater than 0")]
    NotPositive { field: &'static str, value: f64 },
    #[error("gamma is {0}; it must be in [0, 1]")]
    Gamma(f64),
    #[error("tau is {0}; it must be in (0, 1]")]
    Tau(f64),
    #[error("exploration_after_solved is {0}; it must be a probability in [0, 1] (or absent)")]
    ExplorationAfterSolved(f64),
    #[error("max_grad_norm is {0}; it must be a number greater than 0 (or absent)")]
    MaxGradNorm(f64),
    #[error("eval_threshold must be a finite number")]
    EvalThreshold,
    #[error(
        "stable.{field} is 0; it must be at least 1 (or leave out `stable` to count the first passing evaluation as solved)"
    )]
    StableZero { field: &'static str },
    #[error(
        "stable is set but the task has no solved threshold; give eval_threshold, or leave out `stable`"
    )]
    StableWithoutThreshold,
    #[error(
        "stable asks for {episodes} episodes of up to {max_episode_steps} steps each time an evaluation reaches the threshold; at most {} steps in all are allowed (fewer episodes or shorter ones)",
        StableCheck::MAX_STEPS
    )]
    StableTooLong {
        episodes: usize,
        max_episode_steps: u32,
    },
    #[error(
        "batch_size ({batch_size}) is larger than buffer_size ({buffer_size}): a minibatch would repeat transitions however long the run; make buffer_size at least batch_size"
    )]
    BatchLargerThanBuffer {
        batch_size: usize,
        buffer_size: usize,
    },
    #[error(
        "learning_starts ({learning_starts}) is less than batch_size - 1 ({}): learning would start before one minibatch of transitions is stored; raise learning_starts",
        batch_size - 1
    )]
    LearningStartsTooEarly {
        learning_starts: u64,
        batch_size: usize,
    },
    #[error(
        "no gradient step fits in total_timesteps ({total_timesteps}): the first comes at environment step {first_update} (the first multiple of train_frequency = {train_frequency} after learning_starts = {learning_starts}); raise total_timesteps or lower learning_starts"
    )]
    NoGradientStep {
        total_timesteps: u64,
        first_update: u64,
        train_frequency: u64,
        learning_starts: u64,
    },
    #[error(
        "target_update_interval ({target_update_interval}) is longer than total_timesteps ({total_timesteps}): the target network would never move from its initial weights"
    )]
    TargetNeverMoves {
        target_update_interval: u64,
        total_timesteps: u64,
    },
    #[error(
        "n_step is {0} but gamma is 0: every reward after the first would count nothing; use n_step = 1"
    )]
    NStepWithoutDiscount(usize),
}

impl DqnConfig {
    /// Every key as TOML, which reads back as this config (TOML integers stop at 2^63 - 1,
    /// so a larger count is an error).
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }

    /// Checks every field, naming the first bad one and what is allowed.
    pub fn validate(&self) -> Result<(), DqnConfigError> {
        self.env.validate()?;
        self.network.validate()?;
        for (name, &[low, high]) in &self.randomize {
            if low.partial_cmp(&high).is_none_or(|o| o.is_gt()) {
                return Err(DqnConfigError::Randomize {
                    name: name.clone(),
                    reason: format!(
                        "its range [{low}, {high}] is empty; give [low, high] with low <= high"
                    ),
                });
            }
            for value in [low, high] {
                self.env
                    .with_parameter(name, value)
                    .map_err(|e| DqnConfigError::Randomize {
                        name: name.clone(),
                        reason: e.to_string(),
                    })?;
            }
        }
        let positive_int = [
            ("total_timesteps", self.total_timesteps),
            ("buffer_size", self.buffer_size as u64),
            ("batch_size", self.batch_size as u64),
            ("train_frequency", self.train_frequency),
            ("gradient_steps", self.gradient_steps),
            ("eval_episodes", self.eval_episodes as u64),
        ];
        for (field, v) in positive_int {
            if v == 0 {
                return Err(DqnConfigError::Zero { field });
            }
        }
        if self.n_step == 0 || self.n_step > 1000 || self.n_step > self.buffer_size {
            return Err(DqnConfigError::NStep {
                n_step: self.n_step,
                buffer_size: self.buffer_size,
            });
        }
        if self.buffer_size > super::replay::MAX_CAPACITY {
            return Err(DqnConfigError::BufferTooLarge(self.buffer_size));
        }
        for (field, value) in [
            ("learning_rate", self.learning_rate),
            (
                "learning_rate_after_solved",
                self.learning_rate_after_solved
                    .unwrap_or(self.learning_rate),
            ),
            ("adam_epsilon", self.adam_epsilon),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(DqnConfigError::NotPositive { field, value });
            }
        }
        if !(self.gamma.is_finite() && (0.0..=1.0).contains(&self.gamma)) {
            return Err(DqnConfigError::Gamma(self.gamma));
        }
        if self.target_update_interval == 0 {
            return Err(DqnConfigError::Zero {
                field: "target_update_interval",
            });
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return Err(DqnConfigError::Tau(self.tau));
        }
        if let Some(e) = self.exploration_after_solved
            && !(0.0..=1.0).contains(&e)
        {
            return Err(DqnConfigError::ExplorationAfterSolved(e));
        }
        if let Some(n) = self.max_grad_norm
            && !(n.is_finite() && n > 0.0)
        {
            return Err(DqnConfigError::MaxGradNorm(n));
        }
        self.exploration.validate_unit("exploration")?;
        if let Some(t) = self.eval_threshold
            && !t.is_finite()
        {
            return Err(DqnConfigError::EvalThreshold);
        }
        if let Some(stable) = self.stable {
            if stable.episodes == 0 {
                return Err(DqnConfigError::StableZero { field: "episodes" });
            }
            if stable.max_episode_steps == 0 {
                return Err(DqnConfigError::StableZero {
                    field: "max_episode_steps",
                });
            }
            if self.solved_threshold().is_none() {
                return Err(DqnConfigError::StableWithoutThreshold);
            }
            if stable.episodes as u64 * u64::from(stable.max_episode_steps) > StableCheck::MAX_STEPS
            {
                return Err(DqnConfigError::StableTooLong {
                    episodes: stable.episodes,
                    max_episode_steps: stable.max_episode_steps,
                });
            }
        }
        self.check_together()
    }

    /// The exploration rate at `step` (of the config's unit) in a run that is `solved` or not
    /// yet.
    pub fn epsilon_at(&self, step: u64, solved: bool) -> f64 {
        match self.exploration_after_solved {
            Some(rate) if solved => rate,
            _ => self.exploration.value(step),
        }
    }

    /// Adam's learning rate in a run that is `solved` or not yet.
    pub fn learning_rate_at(&self, solved: bool) -> f64 {
        match self.learning_rate_after_solved {
            Some(rate) if solved => rate,
            _ => self.learning_rate,
        }
    }

    /// The task of the stable check's episodes: `env` with their step limit.
    pub fn stable_task(&self) -> Option<Task> {
        let stable = self.stable?;
        Some(
            self.env
                .with_parameter("max_episode_steps", f64::from(stable.max_episode_steps))
                .expect("every task has a step limit of at least 1"),
        )
    }

    /// Settings that are each allowed but cannot work together.
    fn check_together(&self) -> Result<(), DqnConfigError> {
        if self.batch_size > self.buffer_size {
            return Err(DqnConfigError::BatchLargerThanBuffer {
                batch_size: self.batch_size,
                buffer_size: self.buffer_size,
            });
        }
        if self.learning_starts + 1 < self.batch_size as u64 {
            return Err(DqnConfigError::LearningStartsTooEarly {
                learning_starts: self.learning_starts,
                batch_size: self.batch_size,
            });
        }
        // The first gradient step: the first multiple of train_frequency after learning_starts.
        let first_update = (self.learning_starts / self.train_frequency + 1) * self.train_frequency;
        if first_update > self.total_timesteps {
            return Err(DqnConfigError::NoGradientStep {
                total_timesteps: self.total_timesteps,
                first_update,
                train_frequency: self.train_frequency,
                learning_starts: self.learning_starts,
            });
        }
        if self.target_update_interval > self.total_timesteps {
            return Err(DqnConfigError::TargetNeverMoves {
                target_update_interval: self.target_update_interval,
                total_timesteps: self.total_timesteps,
            });
        }
        if self.n_step > 1 && self.gamma == 0.0 {
            return Err(DqnConfigError::NStepWithoutDiscount(self.n_step));
        }
        Ok(())
    }

    /// A network of the config's shape for its task, weights drawn from `rng`, on `device`.
    /// The task of training episode `episode` (counted from 0) of `seed`: `env` with every
    /// `randomize` parameter drawn uniformly in its range, from a generator of the seed and the
    /// episode alone (so a resumed run draws what an uninterrupted one does); `None` without
    /// randomisation.
    pub fn episode_task(&self, seed: u64, episode: u64) -> Option<crate::tasks::Task> {
        if self.randomize.is_empty() {
            return None;
        }
        let mut rng = crate::rng::seeded(
            seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ episode.wrapping_add(0x5851_f42d_4c95_7f2d),
        );
        let mut task = self.env;
        for (name, &[low, high]) in &self.randomize {
            let value = crate::rng::uniform(&mut rng, low, high);
            task = task
                .with_parameter(name, value)
                .expect("validate checked both ends of every range");
        }
        Some(task)
    }

    pub fn init_network(
        &self,
        rng: &mut crate::rng::Rng,
        device: &burn::tensor::Device,
    ) -> crate::learners::population::network::QNetwork {
        self.network
            .init_for(&self.env, self.normalize_observations, rng, device)
    }

    /// The mean evaluation return that counts as solved, if there is one.
    pub fn solved_threshold(&self) -> Option<f64> {
        self.eval_threshold.or(self.env.reward_threshold())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn randomised_physics_are_drawn_in_range_per_episode_and_bad_ranges_refused() {
        let config = DqnConfig {
            randomize: [("length".to_string(), [0.3, 0.8])].into(),
            ..DqnConfig::default()
        };
        config.validate().unwrap();
        let length = |seed, episode| match config.episode_task(seed, episode) {
            Some(crate::tasks::Task::CartPole(p)) => p.length,
            other => panic!("{other:?}"),
        };
        let drawn: Vec<f64> = (0..50).map(|e| length(3, e)).collect();
        assert!(drawn.iter().all(|l| (0.3..=0.8).contains(l)), "{drawn:?}");
        assert!(drawn.windows(2).any(|w| w[0] != w[1]));
        assert_eq!(
            length(3, 7),
            length(3, 7),
            "a seed and an episode give one draw"
        );
        assert_ne!(length(3, 7), length(4, 7));
        assert_eq!(DqnConfig::default().episode_task(3, 7), None);
        for (name, range, message) in [
            ("length", [0.8, 0.3], "is empty"),
            ("lenght", [0.3, 0.8], "has no parameter `lenght`"),
            ("length", [-1.0, 0.5], "length"),
        ] {
            let bad = DqnConfig {
                randomize: [(name.to_string(), range)].into(),
                ..DqnConfig::default()
            };
            let err = bad.validate().unwrap_err().to_string();
            assert!(
                err.starts_with(&format!("randomize.{name}")) && err.contains(message),
                "{err}"
            );
        }
    }
}

#[cfg(test)]
mod stable_tests {
    use super::*;

    #[test]
    fn a_stable_check_needs_episodes_steps_and_a_threshold_and_absent_means_none() {
        let check = |episodes, max_episode_steps| DqnConfig {
            stable: Some(StableCheck {
                episodes,
                max_episode_steps,
            }),
            ..DqnConfig::default()
        };
        assert!(check(20, 10_000).validate().is_ok());
        assert!(check(1_000, 10_000).validate().is_ok());
        assert_eq!(
            check(1_001, 10_000).validate(),
            Err(DqnConfigError::StableTooLong {
                episodes: 1_001,
                max_episode_steps: 10_000
            })
        );
        assert_eq!(
            check(0, 10_000).validate(),
            Err(DqnConfigError::StableZero { field: "episodes" })
        );
        assert_eq!(
            check(20, 0).validate(),
            Err(DqnConfigError::StableZero {
                field: "max_episode_steps"
            })
        );
        let swingup = DqnConfig {
            env: Task::CartPoleSwingUp(Default::default()),
            ..check(20, 10_000)
        };
        assert_eq!(
            swingup.validate(),
            Err(DqnConfigError::StableWithoutThreshold)
        );
        assert_eq!(
            check(3, 700).stable_task().unwrap().max_episode_steps(),
            Some(700)
        );
        // Given a threshold, the swing-up takes the check too, its step limit being its own.
        let swingup_check = DqnConfig {
            eval_threshold: Some(900.0),
            ..swingup
        };
        assert_eq!(swingup_check.validate(), Ok(()));
        assert_eq!(
            swingup_check.stable_task().unwrap().max_episode_steps(),
            Some(10_000)
        );
        // A file that leaves the key out has no check, and stops when solved.
        let read: DqnConfig = toml::from_str("total_timesteps = 1000").unwrap();
        assert_eq!((read.stable, read.stop_when_solved), (None, true));
        assert_eq!(read.learning_rate_after_solved, None);
        let plain = DqnConfig {
            learning_rate_after_solved: None,
            ..DqnConfig::default()
        };
        assert_eq!(plain.learning_rate_at(true), plain.learning_rate);
        let bad = DqnConfig {
            learning_rate_after_solved: Some(0.0),
            ..DqnConfig::default()
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("learning_rate_after_solved")
        );
        // The exploration rate once solved replaces the schedule then, not before.
        let after = DqnConfig::default();
        assert_eq!(after.epsilon_at(100_000, false), 0.2);
        assert_eq!(after.epsilon_at(100_000, true), 0.0);
        let read: DqnConfig = toml::from_str("total_timesteps = 1000").unwrap();
        assert_eq!(read.exploration_after_solved, None);
        assert_eq!(read.epsilon_at(100_000, true), 0.2);
        let bad = DqnConfig {
            exploration_after_solved: Some(1.5),
            ..DqnConfig::default()
        };
        assert_eq!(
            bad.validate(),
            Err(DqnConfigError::ExplorationAfterSolved(1.5))
        );
    }
}
