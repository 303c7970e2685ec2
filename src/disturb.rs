//! Disturbances for evaluation: random pushes on the cart, noise on what the policy observes,
//! and changed physics.
//!
//! Pushes and noise are drawn from a generator of their own per episode, seeded from the
//! episode's seed, so a disturbed evaluation is as repeatable as a plain one and episode `i` sees
//! the same pushes whatever else is in the batch. Changed physics is a change of [`Params`],
//! validated like any other parameter set.

use serde::{Deserialize, Serialize};

use crate::env::{Params, ParamsError, State};
use crate::rng::{self, Rng};

/// The reference scale of each observation dimension for `--obs-noise-scale`: the half-widths
/// of the report's discretizer bounds (x 2.4 m, x_dot 0.5 m/s, theta 24 degrees, theta_dot 50
/// degrees/s). Noise of scale `s` has standard deviation `s * OBS_NOISE_REFERENCE[i]`.
pub const OBS_NOISE_REFERENCE: [f64; 4] = [
    2.4,
    0.5,
    24.0 * std::f64::consts::PI / 180.0,
    50.0 * std::f64::consts::PI / 180.0,
];

/// Random pushes and observation noise applied during an evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Disturbance {
    /// Chance per step of a push (0 to 1).
    pub push_probability: f64,
    /// Magnitude of a push (N), added to the action's force with a random sign.
    pub push_force: f64,
    /// Standard deviation of the Gaussian noise added to each observed dimension
    /// (x, x_dot, theta, theta_dot); the environment's true state is not changed.
    pub obs_noise_std: [f64; 4],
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
    #[error("push force {0} N is not a finite number of at least 0")]
    PushForce(f64),
    #[error(
        "observation noise {value} for {dimension} is not a finite standard deviation of at least 0"
    )]
    Noise { dimension: &'static str, value: f64 },
    #[error("observation noise scale {0} is not a finite number of at least 0")]
    NoiseScale(f64),
    #[error(transparent)]
    Physics(#[from] ParamsError),
}

const DIMENSIONS: [&str; 4] = ["x", "x_dot", "theta", "theta_dot"];

impl Disturbance {
    /// No pushes and no noise: an evaluation exactly as without disturbances.
    pub const NONE: Disturbance = Disturbance {
        push_probability: 0.0,
        push_force: 0.0,
        obs_noise_std: [0.0; 4],
    };

    /// Observation noise of `scale` times [`OBS_NOISE_REFERENCE`] in every dimension; the scale
    /// must be a finite number of at least 0.
    pub fn scaled_noise(scale: f64) -> Result<[f64; 4], DisturbanceError> {
        if !(scale.is_finite() && scale >= 0.0) {
            return Err(DisturbanceError::NoiseScale(scale));
        }
        Ok(OBS_NOISE_REFERENCE.map(|r| scale * r))
    }

    /// The disturbance in words.
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        if self.pushes() {
            parts.push(format!(
                "pushes of {} N with probability {} per step",
                self.push_force, self.push_probability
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

    /// Checks every level.
    pub fn validate(&self) -> Result<(), DisturbanceError> {
        if !(0.0..=1.0).contains(&self.push_probability) {
            return Err(DisturbanceError::Probability(self.push_probability));
        }
        if !(self.push_force.is_finite() && self.push_force >= 0.0) {
            return Err(DisturbanceError::PushForce(self.push_force));
        }
        for (dimension, value) in DIMENSIONS.into_iter().zip(self.obs_noise_std) {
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

/// Changed physics: any of the four parameters a disturbance study varies, by Gymnasium's names.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PhysicsChange {
    /// Half the pole's length (m); Gymnasium's `length`, 0.5 by default.
    pub length: Option<f64>,
    /// Pole mass (kg), 0.1 by default.
    pub masspole: Option<f64>,
    /// Cart mass (kg), 1.0 by default.
    pub masscart: Option<f64>,
    /// Force of one action (N), 10 by default.
    pub force_mag: Option<f64>,
}

impl PhysicsChange {
    /// The changes in words ("masspole 0.5, length 1"), empty when there are none.
    pub fn describe(&self) -> String {
        [
            ("length", self.length),
            ("masspole", self.masspole),
            ("masscart", self.masscart),
            ("force_mag", self.force_mag),
        ]
        .into_iter()
        .filter_map(|(name, v)| v.map(|v| format!("{name} {v}")))
        .collect::<Vec<_>>()
        .join(", ")
    }

    /// `params` with the changes made, checked.
    pub fn apply(&self, params: Params) -> Result<Params, DisturbanceError> {
        let mut p = params;
        if let Some(v) = self.length {
            p.length = v;
        }
        if let Some(v) = self.masspole {
            p.masspole = v;
        }
        if let Some(v) = self.masscart {
            p.masscart = v;
        }
        if let Some(v) = self.force_mag {
            // The force is a magnitude; a negative one would swap the actions.
            if !(v.is_finite() && v > 0.0) {
                return Err(ParamsError::NotPositive {
                    name: "force_mag",
                    value: v,
                }
                .into());
            }
            p.force_mag = v;
        }
        p.validate()?;
        Ok(p)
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

    /// What the policy observes of `state`: the state plus noise, as `f32`.
    pub fn observe(&mut self, state: &State) -> [f32; 4] {
        if !self.disturbance.noisy() {
            return crate::env::observe(state);
        }
        std::array::from_fn(|i| {
            let z = standard_normal(&mut self.rng);
            (state[i] + self.disturbance.obs_noise_std[i] * z) as f32
        })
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
                obs_noise_std: [0.0, -0.1, 0.0, 0.0],
                ..Disturbance::NONE
            },
            Disturbance {
                obs_noise_std: [f64::NAN, 0.0, 0.0, 0.0],
                ..Disturbance::NONE
            },
        ];
        for d in bad {
            assert!(d.validate().is_err(), "{d:?}");
        }
        assert!(Disturbance::NONE.validate().is_ok());
        for change in [
            PhysicsChange {
                length: Some(0.0),
                ..Default::default()
            },
            PhysicsChange {
                masspole: Some(-1.0),
                ..Default::default()
            },
            PhysicsChange {
                masscart: Some(0.0),
                ..Default::default()
            },
            PhysicsChange {
                force_mag: Some(-10.0),
                ..Default::default()
            },
        ] {
            let err = change.apply(Params::default()).unwrap_err().to_string();
            assert!(err.contains("greater than 0"), "{err}");
        }
        let p = PhysicsChange {
            length: Some(1.0),
            ..Default::default()
        }
        .apply(Params::default())
        .unwrap();
        assert_eq!(p.length, 1.0);
        assert_eq!(p.masspole, Params::default().masspole);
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
        let state = [0.1, -0.2, 0.03, 0.4];
        let mut quiet = EpisodeDisturbance::new(Disturbance::NONE, 1);
        assert_eq!(quiet.observe(&state), crate::env::observe(&state));
        assert_eq!(quiet.push(), 0.0);
        let d = Disturbance {
            obs_noise_std: [0.0, 0.5, 0.0, 2.0],
            ..Disturbance::NONE
        };
        let mut e = EpisodeDisturbance::new(d, 1);
        let n = 20_000;
        let (mut s1, mut s3) = (0.0, 0.0);
        for _ in 0..n {
            let o = e.observe(&state);
            assert_eq!(o[0], state[0] as f32);
            s1 += (f64::from(o[1]) - state[1]).powi(2);
            s3 += (f64::from(o[3]) - state[3]).powi(2);
        }
        assert!(((s1 / n as f64).sqrt() - 0.5).abs() < 0.02);
        assert!(((s3 / n as f64).sqrt() - 2.0).abs() < 0.08);
    }
}
