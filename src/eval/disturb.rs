//! Disturbances for evaluation: random pushes (added to the actuation, in the task's own unit), noise on
//! what the policy observes (every task), and changed physics (any parameter of a task, by its
//! reference name; Acrobot's `torque_noise_max` is one).
//!
//! Pushes and noise are drawn from a generator of their own per episode, seeded from the
//! episode's seed, so a disturbed evaluation is as repeatable as a plain one and episode `i` sees
//! the same pushes whatever else is in the batch. Changed physics is a change of the task's
//! parameters, validated like any other parameter set; a disturbance a task does not have is
//! refused, not ignored.

use serde::{Deserialize, Serialize};

use crate::rng::{self, Rng};
use crate::tasks::{Task, TaskError};

/// Random pushes and observation noise applied during an evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Disturbance {
    /// Chance per step of a push (0 to 1).
    pub push_probability: f64,
    /// Magnitude of a push in the task's unit ([`Task::push`]: N on a cart, N m on Acrobot's
    /// joint), added to the action's actuation with a random sign.
    pub push_force: f64,
    /// Standard deviation of the Gaussian noise added to each observed value, in the task's
    /// observation order (empty: no noise); the environment's true state is not changed.
    pub obs_noise_std: Vec<f64>,
}

impl Default for Disturbance {
    fn default() -> Self {
        Disturbance::NONE
    }
}

/// A disturbance level that makes no sense.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DisturbanceError {
    #[error("push probability {0} is outside [0, 1]; give a chance per step such as 0.05")]
    Probability(f64),
    #[error("push force {0} is not a finite number of at least 0")]
    PushForce(f64),
    #[error(
        "observation noise {value} for {dimension} is not a finite standard deviation of at least 0"
    )]
    Noise { dimension: &'static str, value: f64 },
    #[error(
        "observation noise has {given} values but {task} observes {width} ({names}); give one per observed value"
    )]
    NoiseWidth {
        task: &'static str,
        given: usize,
        width: usize,
        names: String,
    },
    #[error("observation noise scale {0} is not a finite number of at least 0")]
    NoiseScale(f64),
    #[error(transparent)]
    Physics(#[from] TaskError),
}

impl Disturbance {
    /// No pushes and no noise: an evaluation exactly as without disturbances.
    pub const NONE: Disturbance = Disturbance {
        push_probability: 0.0,
        push_force: 0.0,
        obs_noise_std: Vec::new(),
    };

    /// Observation noise of `scale` times the task's reference scale
    /// ([`Task::obs_noise_reference`]) in every observed value; the scale must be a finite
    /// number of at least 0.
    pub fn scaled_noise(task: &Task, scale: f64) -> Result<Vec<f64>, DisturbanceError> {
        if !(scale.is_finite() && scale >= 0.0) {
            return Err(DisturbanceError::NoiseScale(scale));
        }
        Ok(task
            .obs_noise_reference()
            .iter()
            .map(|r| scale * r)
            .collect())
    }

    /// The disturbance in words, pushes in `task`'s unit.
    pub fn describe(&self, task: &Task) -> String {
        let mut parts = Vec::new();
        if self.pushes() {
            let push = task.push();
            parts.push(format!(
                "pushes of {} {} on {} with probability {} per step",
                self.push_force, push.unit, push.acts_on, self.push_probability
            ));
        }
        if self.noisy() {
            let stds: Vec<String> = self
                .obs_noise_std
                .iter()
                .map(|s| format!("{s:.4}"))
                .collect();
            parts.push(format!("observation noise std [{}]", stds.join(", ")));
        }
        if parts.is_empty() {
            "no disturbance".to_string()
        } else {
            parts.join(" and ")
        }
    }

    /// Checks every level, and that `task` has what the disturbance acts on.
    pub fn validate(&self, task: &Task) -> Result<(), DisturbanceError> {
        if !(0.0..=1.0).contains(&self.push_probability) {
            return Err(DisturbanceError::Probability(self.push_probability));
        }
        if !(self.push_force.is_finite() && self.push_force >= 0.0) {
            return Err(DisturbanceError::PushForce(self.push_force));
        }
        let names = task.obs_names();
        if !self.obs_noise_std.is_empty() && self.obs_noise_std.len() != names.len() {
            return Err(DisturbanceError::NoiseWidth {
                task: task.name(),
                given: self.obs_noise_std.len(),
                width: names.len(),
                names: names.join(", "),
            });
        }
        for (&dimension, &value) in names.iter().zip(&self.obs_noise_std) {
            if !(value.is_finite() && value >= 0.0) {
                return Err(DisturbanceError::Noise { dimension, value });
            }
        }
        Ok(())
    }

    /// Whether pushes can happen.
    pub fn pushes(&self) -> bool {
        self.push_probability > 0.0 && self.push_force > 0.0
    }

    /// Whether observations are noisy.
    pub fn noisy(&self) -> bool {
        self.obs_noise_std.iter().any(|&s| s > 0.0)
    }
}

/// Changed physics: task parameters set by their reference names (`length`, `masspole`,
/// `link_mass_2`, `torque_noise_max`, `gravity`, ...), in order. Written as a table of names
/// and values.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PhysicsChange(pub Vec<(String, f64)>);

impl Serialize for PhysicsChange {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap as _;
        let mut map = s.serialize_map(Some(self.0.len()))?;
        for (name, value) in &self.0 {
            map.serialize_entry(name, value)?;
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for PhysicsChange {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let map = std::collections::BTreeMap::<String, f64>::deserialize(d)?;
        Ok(PhysicsChange(map.into_iter().collect()))
    }
}

impl PhysicsChange {
    /// One parameter changed.
    pub fn one(name: &str, value: f64) -> PhysicsChange {
        PhysicsChange(vec![(name.to_string(), value)])
    }

    /// Whether nothing changes.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The changes in words ("masspole 0.5, length 1"), empty when there are none.
    pub fn describe(&self) -> String {
        self.0
            .iter()
            .map(|(name, v)| format!("{name} {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// `task` with the changes made, checked; a parameter the task does not have is refused.
    pub fn apply(&self, task: &Task) -> Result<Task, DisturbanceError> {
        let mut changed = *task;
        for (name, value) in &self.0 {
            changed = changed.with_parameter(name, *value)?;
        }
        Ok(changed)
    }
}

/// One episode's source of pushes and noise.
#[derive(Debug, Clone)]
pub struct EpisodeDisturbance {
    disturbance: Disturbance,
    rng: Rng,
}

impl EpisodeDisturbance {
    /// The disturbances of the episode seeded `seed`, from a stream apart from its start state.
    pub fn new(disturbance: Disturbance, seed: u64) -> EpisodeDisturbance {
        // A fixed odd multiplier and offset move the seed away from the start-state stream.
        let stream = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD15E_A5ED_0B5E_55ED;
        EpisodeDisturbance {
            disturbance,
            rng: rng::seeded(stream),
        }
    }

    /// Whether observations get noise.
    pub fn noisy(&self) -> bool {
        self.disturbance.noisy()
    }

    /// What the policy observes of the observed values `values` (in `f64`): each plus its
    /// noise, as `f32`.
    pub fn observe(&mut self, values: &[f64], out: &mut [f32]) {
        for ((o, &v), &std) in out
            .iter_mut()
            .zip(values)
            .zip(&self.disturbance.obs_noise_std)
        {
            let z = standard_normal(&mut self.rng);
            *o = (v + std * z) as f32;
        }
    }

    /// The push this step adds to the action's force (N): 0 or `±push_force`.
    pub fn push(&mut self) -> f64 {
        if !self.disturbance.pushes() {
            return 0.0;
        }
        if rng::next_double(&mut self.rng) < self.disturbance.push_probability {
            if rng::next_double(&mut self.rng) < 0.5 {
                -self.disturbance.push_force
            } else {
                self.disturbance.push_force
            }
        } else {
            0.0
        }
    }
}

/// A standard normal draw (Box-Muller on two uniforms in (0, 1]).
fn standard_normal(rng: &mut Rng) -> f64 {
    let u1 = 1.0 - rng::next_double(rng);
    let u2 = rng::next_double(rng);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nonsense_levels_are_refused() {
        let cartpole = Task::default();
        let bad = [
            Disturbance {
                push_probability: 1.5,
                ..Disturbance::NONE
            },
            Disturbance {
                push_probability: -0.1,
                ..Disturbance::NONE
            },
            Disturbance {
                push_force: -1.0,
                ..Disturbance::NONE
            },
            Disturbance {
                obs_noise_std: vec![0.0, -0.1, 0.0, 0.0],
                ..Disturbance::NONE
            },
            Disturbance {
                obs_noise_std: vec![f64::NAN, 0.0, 0.0, 0.0],
                ..Disturbance::NONE
            },
            Disturbance {
                obs_noise_std: vec![0.1, 0.1],
                ..Disturbance::NONE
            },
        ];
        for d in bad {
            assert!(d.validate(&cartpole).is_err(), "{d:?}");
        }
        assert!(Disturbance::NONE.validate(&cartpole).is_ok());
        for (name, value) in [
            ("length", 0.0),
            ("masspole", -1.0),
            ("masscart", 0.0),
            ("force_mag", -10.0),
        ] {
            let err = PhysicsChange::one(name, value)
                .apply(&cartpole)
                .unwrap_err()
                .to_string();
            assert!(err.contains(name), "{err}");
        }
        let Task::CartPole(p) = PhysicsChange::one("length", 1.0).apply(&cartpole).unwrap() else {
            panic!("still CartPole")
        };
        assert_eq!(p.length, 1.0);
        assert_eq!(
            p.masspole,
            crate::tasks::cartpole::Params::default().masspole
        );
    }

    #[test]
    fn a_parameter_the_task_lacks_is_refused_by_name() {
        let car = Task::named("mountain-car").unwrap();
        let err = PhysicsChange::one("length", 1.0)
            .apply(&car)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("no parameter `length`") && err.contains("goal_position"),
            "{err}"
        );
        let acrobot = Task::named("acrobot").unwrap();
        let Task::Acrobot(p) = PhysicsChange::one("torque_noise_max", 0.2)
            .apply(&acrobot)
            .unwrap()
        else {
            panic!("still Acrobot")
        };
        assert_eq!(p.torque_noise_max, 0.2);
        assert_eq!(
            Disturbance::scaled_noise(&acrobot, 0.1).unwrap().len(),
            acrobot.obs_dim()
        );
    }

    #[test]
    fn pushes_come_at_the_given_rate_with_both_signs() {
        let d = Disturbance {
            push_probability: 0.2,
            push_force: 5.0,
            ..Disturbance::NONE
        };
        let mut e = EpisodeDisturbance::new(d, 7);
        let pushes: Vec<f64> = (0..20_000).map(|_| e.push()).collect();
        let left = pushes.iter().filter(|&&p| p == -5.0).count() as f64;
        let right = pushes.iter().filter(|&&p| p == 5.0).count() as f64;
        assert!(pushes.iter().all(|&p| p == 0.0 || p.abs() == 5.0));
        assert!(((left + right) / 20_000.0 - 0.2).abs() < 0.01);
        assert!((left / (left + right) - 0.5).abs() < 0.03);
    }

    #[test]
    fn noise_has_the_given_spread_and_none_changes_nothing() {
        let values = [0.1, -0.2, 0.03, 0.4];
        let mut quiet = EpisodeDisturbance::new(Disturbance::NONE, 1);
        assert!(!quiet.noisy());
        assert_eq!(quiet.push(), 0.0);
        let d = Disturbance {
            obs_noise_std: vec![0.0, 0.5, 0.0, 2.0],
            ..Disturbance::NONE
        };
        let mut e = EpisodeDisturbance::new(d, 1);
        let n = 20_000;
        let (mut s1, mut s3) = (0.0, 0.0);
        let mut o = [0f32; 4];
        for _ in 0..n {
            e.observe(&values, &mut o);
            assert_eq!(o[0], values[0] as f32);
            s1 += (f64::from(o[1]) - values[1]).powi(2);
            s3 += (f64::from(o[3]) - values[3]).powi(2);
        }
        assert!(((s1 / n as f64).sqrt() - 0.5).abs() < 0.02);
        assert!(((s3 / n as f64).sqrt() - 2.0).abs() < 0.08);
    }
}
