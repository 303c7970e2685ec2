//! The inverted pendulum swing-up, computed exactly as Gymnasium 1.4.0's `Pendulum-v1`
//! (`gymnasium/envs/classic_control/pendulum.py`).
//!
//! A pendulum hangs from a fixed pivot; a torque at the pivot, too weak to lift it directly,
//! must swing it up and hold it upright.
//!
//! ## Action space
//! The reference's action is continuous: a torque in [-`max_torque`, `max_torque`] N m, a
//! float32 clipped into the bounds (`np.clip` of a float32 array against Python floats stays
//! float32). The discrete actions here are three of its values:
//!
//! | value | torque |
//! |---|---|
//! | 0 | `-max_torque` |
//! | 1 | 0 |
//! | 2 | `+max_torque` |
//!
//! ## Observation space
//! | index | observation | min | max |
//! |---|---|---|---|
//! | 0 | cos(theta) | -1 | 1 |
//! | 1 | sin(theta) | -1 | 1 |
//! | 2 | angular velocity (rad/s) | -8 | 8 |
//!
//! Theta is 0 upright and grows counter-clockwise; it is never wrapped.
//!
//! ## Reward
//! `-(normalize(theta)^2 + 0.1 theta_dot^2 + 0.001 u^2)` of the state before the step and the
//! clipped torque `u`, with `normalize` into [-pi, pi): 0 at best, about -16.27 at worst. The
//! torque term is float32 (`0.001 * (u ** 2)` of a float32 `u` is float32 in NumPy 2, and its
//! square is the C library's `powf`). Gymnasium defines no reward threshold.
//!
//! ## Starting state
//! Theta uniform in (-pi, pi), theta_dot uniform in (-1, 1), drawn in that order.
//!
//! ## Episode end
//! Never terminates; truncated at 200 steps.
//!
//! ## Dynamics
//! `theta_dot += (3 g / (2 l) sin(theta) + 3 / (m l^2) u) dt`, clipped to +-`max_speed`, then
//! `theta += theta_dot dt` (semi-implicit Euler); `3 / (m l^2) u` is float32 as NumPy computes
//! it. A push is a torque on the pendulum added to `u` in the dynamics, not in the cost.
//!
//! ## The state
//! `[theta, theta_dot, reward]`: the reference's `state` and, last, the reward of the step that
//! arrived in it (0 after a reset), which the reference computes from the state before the
//! step and the action, so the step keeps it.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use super::codegen::in_register;
use super::pymath::{clip, remainder, square, square_f32};
use super::{
    Dynamics, Line, LineKind, ParamsError, Push, Sketch, Success, check_positive, check_time_step,
};
use crate::rng::{self, Rng};

/// `[theta, theta_dot, reward of the step that arrived here]`.
pub type State = [f64; 3];

/// Pendulum's parameters, named as Gymnasium names its attributes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Largest angular speed either way (rad/s).
    pub max_speed: f64,
    /// Largest torque either way (N m): the action's bounds.
    pub max_torque: f64,
    /// Seconds per step.
    pub dt: f64,
    /// Gravity (m/s^2), `gymnasium.make("Pendulum-v1", g=...)`.
    pub g: f64,
    /// Mass (kg).
    pub m: f64,
    /// Length (m).
    pub l: f64,
    /// The episode is truncated after this many steps; `None` never truncates.
    pub max_episode_steps: Option<u32>,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            max_speed: 8.0,
            max_torque: 2.0,
            dt: 0.05,
            g: 10.0,
            m: 1.0,
            l: 1.0,
            max_episode_steps: Some(200),
        }
    }
}

/// Gymnasium's `angle_normalize`: `((x + pi) % (2 pi)) - pi` with Python's remainder.
#[inline]
pub fn angle_normalize(x: f64) -> f64 {
    remainder(x + PI, 2.0 * PI) - PI
}

impl Dynamics for Params {
    type State = State;
    const NAME: &'static str = "pendulum";
    const REFERENCE: &'static str = "Gymnasium 1.4.0 Pendulum-v1";
    const OBS: usize = 3;
    const OBS_NAMES: &'static [&'static str] = &["cos_theta", "sin_theta", "theta_dot"];
    const ACTION_NAMES: &'static [&'static str] = &[
        "full torque clockwise",
        "no torque",
        "full torque counter-clockwise",
    ];
    const REWARD_THRESHOLD: Option<f64> = None;
    /// Both coordinates' range and the largest speed.
    const OBS_NOISE_REFERENCE: &'static [f64] = &[1.0, 1.0, 8.0];
    /// A torque on the pendulum: two actions' worth, up to five.
    const PUSH: Push = Push {
        acts_on: "the pendulum",
        unit: "N m",
        typical: 4.0,
        max: 10.0,
    };
    const TUNABLE: &'static [&'static str] = &["g", "m", "l", "max_torque"];
    /// Nothing ends an episode early, so success is a return: -200, about the mean the RL Zoo
    /// reports for its SAC (-202).
    const SUCCESS: Success = Success::ReturnAtLeast(-200);
    const OBS_RANGES: &'static [(f64, f64)] = &[(-1.0, 1.0), (-1.0, 1.0), (-8.0, 8.0)];
    /// Upright at rest.
    const REFERENCE_OBS: &'static [f64] = &[1.0, 0.0, 0.0];
    const PLOT_AXES: (usize, usize) = (1, 2);
    const REFERENCE_STATE: Option<usize> = Some(2);

    fn validate(&self) -> Result<(), ParamsError> {
        check_positive(&[
            ("max_speed", self.max_speed),
            ("max_torque", self.max_torque),
            ("dt", self.dt),
            ("g", self.g),
            ("m", self.m),
            ("l", self.l),
        ])?;
        check_time_step(self.dt)?;
        if !(self.max_torque as f32).is_finite() {
            return Err(ParamsError::Range {
                name: "max_torque",
                value: self.max_torque,
                reason: "the action's bounds are float32; use at most 3.4e38",
            });
        }
        if self.max_episode_steps == Some(0) {
            return Err(ParamsError::ZeroStepLimit);
        }
        Ok(())
    }

    fn max_episode_steps(&self) -> Option<u32> {
        self.max_episode_steps
    }

    fn seconds_per_step(&self) -> f64 {
        self.dt
    }

    /// Its reset options are `x_init` and `y_init`, the angle's and the speed's own bounds.
    const START_BOUNDS: Option<(f64, f64)> = Some((PI, 1.0));
    const START_OPTIONS: (&'static str, &'static str) = ("x_init", "y_init");

    fn start(&self, rng: &mut Rng) -> State {
        self.start_between(rng, PI, 1.0)
    }

    /// `np_random.uniform(low=-high, high=high)` with `high = [x_init, y_init]`: one draw each.
    fn start_between(&self, rng: &mut Rng, x_init: f64, y_init: f64) -> State {
        let theta = rng::uniform(rng, -x_init, x_init);
        let theta_dot = rng::uniform(rng, -y_init, y_init);
        [theta, theta_dot, 0.0]
    }

    #[inline]
    fn step(&self, s: &State, action: usize, push: f64, rng: &mut Rng) -> State {
        self.step_continuous(s, self.twin_action(action), push, rng)
    }

    fn continuous_bounds(&self) -> Option<(f32, f32)> {
        let high = self.max_torque as f32;
        Some((-high, high))
    }

    #[inline]
    fn step_continuous(&self, s: &State, action: f32, push: f64, _: &mut Rng) -> State {
        let [th, thdot, _] = *s;
        let high = self.max_torque as f32;
        let u = clip(f64::from(action), f64::from(-high), f64::from(high)) as f32;
        let costs =
            square(angle_normalize(th)) + 0.1 * square(thdot) + f64::from(0.001f32 * square_f32(u));
        let per_torque = 3.0 / (self.m * square(self.l));
        let mut acceleration =
            3.0 * self.g / (2.0 * self.l) * th.sin() + f64::from(per_torque as f32 * u);
        if push != 0.0 {
            acceleration += per_torque * push;
        }
        let newthdot = thdot + acceleration * self.dt;
        let newthdot = clip(newthdot, -self.max_speed, self.max_speed);
        let newth = th + newthdot * self.dt;
        [newth, newthdot, -costs].map(in_register)
    }

    #[inline]
    fn is_terminal(&self, _: &State) -> bool {
        false
    }

    #[inline]
    fn reward(&self, s: &State, _: bool) -> f64 {
        s[2]
    }

    #[inline]
    fn observe_f64(&self, s: &State, out: &mut [f64]) {
        out[0] = s[0].cos();
        out[1] = s[0].sin();
        out[2] = s[1];
    }

    fn sketch(&self, s: &State) -> Sketch {
        let [th, thdot, reward] = *s;
        let l = self.l;
        // Gymnasium draws the rod rotated by theta + pi/2 from the x axis: upright at 0,
        // counter-clockwise for positive theta.
        let tip = (-l * th.sin(), l * th.cos());
        let r = l * 1.2;
        Sketch {
            view: [-r, r, -r, r],
            lines: vec![Line {
                points: vec![(0.0, 0.0), tip],
                kind: LineKind::Body,
            }],
            boxes: Vec::new(),
            dots: vec![(0.0, 0.0), tip],
            caption: format!(
                "theta {:+.0} deg   theta_dot {thdot:+.2} rad/s   reward {reward:+.2}",
                angle_normalize(th).to_degrees()
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_discrete_actions_are_the_bounds_and_zero() {
        let p = Params::default();
        let s = [0.3, -0.2, 0.0];
        let mut rng = rng::seeded(0);
        for (i, torque) in [-2.0f32, 0.0, 2.0].into_iter().enumerate() {
            assert_eq!(
                p.step(&s, i, 0.0, &mut rng),
                p.step_continuous(&s, torque, 0.0, &mut rng)
            );
        }
        // An action beyond the bounds is clipped, as np.clip does.
        assert_eq!(
            p.step_continuous(&s, 7.5, 0.0, &mut rng),
            p.step_continuous(&s, 2.0, 0.0, &mut rng)
        );
    }

    #[test]
    fn upright_at_rest_costs_nothing_and_stays() {
        let p = Params::default();
        let s = p.step_continuous(&[0.0, 0.0, -3.0], 0.0, 0.0, &mut rng::seeded(0));
        assert_eq!(s, [0.0, 0.0, -0.0]);
        assert_eq!(p.reward(&s, false), 0.0);
    }
}
