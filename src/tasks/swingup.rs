//! Cart-pole swing-up, computed exactly as `CartPoleSwingUp-v0` of the PyPI package
//! `gymnasium-cartpole-swingup` 0.1.8 (`gymnasium_cartpole_swingup/cartpole_swingup.py`).
//!
//! The pole starts hanging down; the cart, on a track with friction, must swing it up and hold
//! it upright, while staying on the track.
//!
//! ## Action space
//! The package's action is continuous in [-1, 1] (a force of `action * force_mag`); the learners
//! here take three of its values:
//!
//! | value | package action | force |
//! |---|---|---|
//! | 0 | -1 | `-force_mag` N |
//! | 1 | 0 | 0 N |
//! | 2 | +1 | `+force_mag` N |
//!
//! The force is computed as the package computes it: the float32 action times `force_mag` in
//! float32 (NumPy 2's promotion of a Python float against a float32 scalar), then widened.
//!
//! ## Observation space ("raw", the package's default)
//! | index | observation | min | max |
//! |---|---|---|---|
//! | 0 | cart position (m) | -4.8 | 4.8 |
//! | 1 | cart velocity (m/s) | -inf | inf |
//! | 2 | pole angle theta (rad; 0 upright, +-pi hanging) | -2 pi | 2 pi |
//! | 3 | pole angular velocity (rad/s) | -inf | inf |
//!
//! Theta is wrapped into [-pi, pi) after every step; the start state is not wrapped.
//!
//! ## Reward
//! `cos(theta) * cos(x)` of the new state: 1 upright in the middle, -1 hanging in the middle.
//! The package defines no reward threshold.
//!
//! ## Starting state
//! `np_random.normal(loc=[0, 0, pi, 0], scale=[0.05] * 4)` with both given as float32 arrays,
//! so the mean angle is pi rounded to float32 and the scale 0.05 rounded to float32; NumPy's
//! ziggurat normal sampler is reproduced in [`crate::rng::standard_normal`].
//!
//! ## Episode end
//! - *Terminated*: the cart leaves [-2.4, 2.4].
//! - *Truncated*: 1000 steps.
//!
//! ## Dynamics
//! The package's closed-form accelerations with friction 0.1, then Euler with dt = 0.1 s, in its
//! order of operations, powers as Python's `**`.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use super::codegen::in_register;
use super::pymath::{clip, remainder, square};
use super::{
    CartLayout, Dynamics, ParamsError, Push, Sketch, Success, cart_and_pole, check_non_negative,
    check_positive, check_time_step,
};
use crate::rng::{self, Rng};

/// `[x, x_dot, theta, theta_dot]`.
pub type State = [f64; 4];

/// The swing-up's parameters, named as the package's constructor names them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Gravitational acceleration (m/s^2).
    pub gravity: f64,
    /// Mass of the cart (kg).
    pub cart_mass: f64,
    /// Mass of the pole (kg).
    pub pole_mass: f64,
    /// The pole's length (m).
    pub pole_length: f64,
    /// Force of a full action (N).
    pub force_mag: f64,
    /// Seconds per step.
    pub dt: f64,
    /// Friction coefficient of the cart on the track.
    pub friction: f64,
    /// The episode terminates when `|x|` exceeds this (m).
    pub x_threshold: f64,
    /// The episode is truncated after this many steps.
    pub time_limit: u32,
    /// Mean of the start state `[x, x_dot, theta, theta_dot]` (the package's float32 values).
    pub initial_state_mean: [f64; 4],
    /// Standard deviation of each start value (the package's float32 values).
    pub initial_state_noise: [f64; 4],
}

impl Default for Params {
    fn default() -> Self {
        Params {
            gravity: 9.82,
            cart_mass: 0.5,
            pole_mass: 0.5,
            pole_length: 0.6,
            force_mag: 10.0,
            dt: 0.1,
            friction: 0.1,
            x_threshold: 2.4,
            time_limit: 1000,
            initial_state_mean: [0.0, 0.0, PI as f32 as f64, 0.0],
            initial_state_noise: [0.05f32 as f64; 4],
        }
    }
}

impl Params {
    /// `m_p * l`, as the package derives it.
    fn m_p_l(&self) -> f64 {
        self.pole_mass * self.pole_length
    }

    /// `m_c + m_p`.
    fn total_m(&self) -> f64 {
        self.cart_mass + self.pole_mass
    }

    /// The force of the package's continuous action `act` (already clipped to [-1, 1] and cast
    /// to float32, as the package does): `act * force_mag` in float32, then widened. Action
    /// index `i` is `act = i - 1`.
    #[inline]
    pub fn force(&self, act: f32) -> f64 {
        f64::from(act * self.force_mag as f32)
    }

    /// The step with a force of `force` N on the cart: the package's closed-form accelerations
    /// with friction, then Euler, in its order of operations. [`Dynamics::step`] is this with
    /// an action's force plus the push, and so is [`Dynamics::step_continuous`] with
    /// [`Params::force`] of the clipped action.
    #[inline]
    pub fn step_with_force(&self, state: &State, force: f64) -> State {
        let [x, x_dot, theta, theta_dot] = *state;
        let (m_p, g, b, l) = (
            self.pole_mass,
            self.gravity,
            self.friction,
            self.pole_length,
        );
        let (m_p_l, total_m) = (self.m_p_l(), self.total_m());
        let s = theta.sin();
        let c = theta.cos();
        let xdot_update =
            (-2.0 * m_p_l * square(theta_dot) * s + 3.0 * m_p * g * s * c + 4.0 * force
                - 4.0 * b * x_dot)
                / (4.0 * total_m - 3.0 * m_p * square(c));
        let thetadot_update = (-3.0 * m_p_l * square(theta_dot) * s * c
            + 6.0 * total_m * g * s
            + 6.0 * (force - b * x_dot) * c)
            / (4.0 * l * total_m - 3.0 * m_p_l * square(c));
        let x = x + x_dot * self.dt;
        let theta = theta + theta_dot * self.dt;
        let x_dot = x_dot + xdot_update * self.dt;
        let theta_dot = theta_dot + thetadot_update * self.dt;
        let theta = remainder(theta + PI, 2.0 * PI) - PI;
        [x, x_dot, theta, theta_dot].map(in_register)
    }
}

impl Dynamics for Params {
    type State = State;
    const NAME: &'static str = "cartpole-swingup";
    const REFERENCE: &'static str = "gymnasium-cartpole-swingup 0.1.8 CartPoleSwingUp-v0";
    const OBS: usize = 4;
    const OBS_NAMES: &'static [&'static str] = &["x", "x_dot", "theta", "theta_dot"];
    const ACTION_NAMES: &'static [&'static str] = &["push left", "no push", "push right"];
    const REWARD_THRESHOLD: Option<f64> = None;
    const STEP_LIMIT: &'static str = "time_limit";
    /// The track's half-width, 1 m/s, pi/2 rad and 2 pi rad/s.
    const OBS_NOISE_REFERENCE: &'static [f64] = &[2.4, 1.0, PI / 2.0, 2.0 * PI];
    /// Twice the action's largest force, up to ten times it.
    const PUSH: Push = Push {
        acts_on: "the cart",
        unit: "N",
        typical: 20.0,
        max: 100.0,
    };
    const TUNABLE: &'static [&'static str] = &[
        "cart_mass",
        "pole_mass",
        "pole_length",
        "force_mag",
        "friction",
        "gravity",
    ];
    const SUCCESS: Success = Success::ReachingTheLimit;
    const OBS_RANGES: &'static [(f64, f64)] = &[(-2.4, 2.4), (-3.0, 3.0), (-PI, PI), (-10.0, 10.0)];
    /// The cart at rest in the middle.
    const REFERENCE_OBS: &'static [f64] = &[0.0, 0.0, 0.0, 0.0];
    const PLOT_AXES: (usize, usize) = (2, 3);

    fn validate(&self) -> Result<(), ParamsError> {
        check_positive(&[
            ("gravity", self.gravity),
            ("cart_mass", self.cart_mass),
            ("pole_mass", self.pole_mass),
            ("pole_length", self.pole_length),
            ("force_mag", self.force_mag),
            ("dt", self.dt),
            ("x_threshold", self.x_threshold),
        ])?;
        check_time_step(self.dt)?;
        check_non_negative(&[("friction", self.friction)])?;
        if self.time_limit == 0 {
            return Err(ParamsError::Range {
                name: "time_limit",
                value: 0.0,
                reason: "the step limit must be at least 1",
            });
        }
        for (name, values) in [
            ("initial_state_mean", self.initial_state_mean),
            ("initial_state_noise", self.initial_state_noise),
        ] {
            if let Some(&value) = values.iter().find(|v| !v.is_finite()) {
                return Err(ParamsError::NotFinite { name, value });
            }
        }
        let noise = self.initial_state_noise.map(|v| ("initial_state_noise", v));
        check_non_negative(&noise)?;
        Ok(())
    }

    fn max_episode_steps(&self) -> Option<u32> {
        Some(self.time_limit)
    }

    fn seconds_per_step(&self) -> f64 {
        self.dt
    }

    /// The package's reset draws from a normal distribution (its `initial_state_mean` and
    /// `initial_state_noise` parameters); its only reset option sets an exact float32 state.
    const START_BOUNDS: Option<(f64, f64)> = None;

    fn start(&self, rng: &mut Rng) -> State {
        std::array::from_fn(|i| {
            self.initial_state_mean[i] + self.initial_state_noise[i] * rng::standard_normal(rng)
        })
    }

    #[inline]
    fn step(&self, state: &State, action: usize, push: f64, _: &mut Rng) -> State {
        self.step_with_force(state, self.force(action as f32 - 1.0) + push)
    }

    fn continuous_bounds(&self) -> Option<(f32, f32)> {
        Some((-1.0, 1.0))
    }

    /// The package's `np.clip(action, -1.0, 1.0)` in float32, its force, then the push.
    #[inline]
    fn step_continuous(&self, state: &State, action: f32, push: f64, _: &mut Rng) -> State {
        let act = clip(f64::from(action), -1.0, 1.0) as f32;
        self.step_with_force(state, self.force(act) + push)
    }

    #[inline]
    fn is_terminal(&self, s: &State) -> bool {
        s[0] < -self.x_threshold || s[0] > self.x_threshold
    }

    #[inline]
    fn reward(&self, s: &State, _: bool) -> f64 {
        s[2].cos() * s[0].cos()
    }

    #[inline]
    fn observe_f64(&self, s: &State, out: &mut [f64]) {
        out.copy_from_slice(s);
    }

    fn sketch(&self, s: &State) -> Sketch {
        let [x, _, theta, _] = *s;
        let l = self.pole_length;
        let caption = format!(
            "x {x:+.3} m   theta {:+.0} deg   reward {:+.2}",
            theta.to_degrees(),
            theta.cos() * x.cos()
        );
        // The pole turns about the cart's axle: a full circle around it.
        cart_and_pole(
            x,
            theta,
            l,
            self.x_threshold,
            &CartLayout {
                ground: -0.12,
                cart: (0.25, -0.1, 0.0),
                y: (-l - 0.3, l + 0.3),
            },
            caption,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn it_starts_hanging_down_near_the_middle() {
        let p = Params::default();
        let s = p.start(&mut rng::seeded(0));
        assert!((s[2] - PI).abs() < 0.3, "{s:?}");
        assert!(s[0].abs() < 0.3);
        assert_eq!(p.initial_state_mean[2], 3.1415927410125732);
    }

    #[test]
    fn the_angle_wraps_into_minus_pi_to_pi() {
        let p = Params::default();
        let s = p.step(&[0.0, 0.0, PI - 0.01, 1.0], 1, 0.0, &mut rng::seeded(0));
        assert!(s[2] < 0.0 && s[2] >= -PI, "{s:?}");
    }
}
