//! Acrobot, computed exactly as Gymnasium 1.4.0's `Acrobot-v1`
//! (`gymnasium/envs/classic_control/acrobot.py`).
//!
//! Two links hang in a chain from a fixed pivot; only the joint between them is actuated. The
//! goal is to swing the free end above a bar one link length above the pivot.
//!
//! ## Action space
//! | value | meaning |
//! |---|---|
//! | 0 | torque -1 N m on the joint between the links |
//! | 1 | no torque |
//! | 2 | torque +1 N m |
//!
//! ## Observation space
//! | index | observation | min | max |
//! |---|---|---|---|
//! | 0 | cos(theta1) | -1 | 1 |
//! | 1 | sin(theta1) | -1 | 1 |
//! | 2 | cos(theta2) | -1 | 1 |
//! | 3 | sin(theta2) | -1 | 1 |
//! | 4 | theta1_dot (rad/s) | -4 pi | 4 pi |
//! | 5 | theta2_dot (rad/s) | -9 pi | 9 pi |
//!
//! `theta1` is the first link's angle from hanging straight down, `theta2` the second link's angle
//! relative to the first. The state `[theta1, theta2, theta1_dot, theta2_dot]` is `f64`;
//! observations are `f32`.
//!
//! ## Reward
//! -1 for every step that does not reach the goal, 0 for the step that does. Reward threshold
//! -100.
//!
//! ## Starting state
//! Each of the four state values uniform in (-0.1, 0.1), drawn as four doubles and rounded to
//! `f32` (Gymnasium's `.astype(np.float32)`), so the first step starts from float32 values.
//!
//! ## Episode end
//! - *Terminated*: `-cos(theta1) - cos(theta2 + theta1) > 1` after the step.
//! - *Truncated*: 500 steps.
//!
//! ## Dynamics
//! The "book" equations (Sutton and Barto), fourth-order Runge-Kutta over one step of
//! `dt = 0.2` s exactly as Gymnasium's `rk4` helper computes it (`y0 + dt / 6 * (k1 + 2 k2 +
//! 2 k3 + k4)`), then both angles wrapped into [-pi, pi] and the velocities bounded to +-4 pi and
//! +-9 pi. Powers are the C library's `pow(x, 2)` as Python's `**` computes them (see
//! [`super::pymath`]). With `torque_noise_max > 0`, each step adds a torque uniform in
//! (-max, max) drawn from the environment's own generator, as Gymnasium does.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use super::codegen::in_register;
use super::pymath::{clip, numpy_cos_f32, numpy_sin_f32, square};
use super::{
    Dynamics, Line, LineKind, ParamsError, Push, Sketch, Success, check_non_negative,
    check_positive, check_time_step,
};
use crate::rng::{self, Rng};

/// `[theta1, theta2, theta1_dot, theta2_dot]`.
pub type State = [f64; 4];

/// Which equations of motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Equations {
    /// Sutton and Barto's book (Gymnasium's default).
    #[default]
    Book,
    /// The NeurIPS 1995 paper, which lacks one term.
    Nips,
}

/// Acrobot's parameters, named after Gymnasium's class attributes (in lower case).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Integration time step (s).
    pub dt: f64,
    /// Length of the first link (m).
    pub link_length_1: f64,
    /// Length of the second link (m); Gymnasium draws it but its dynamics never use it.
    pub link_length_2: f64,
    /// Mass of the first link (kg).
    pub link_mass_1: f64,
    /// Mass of the second link (kg).
    pub link_mass_2: f64,
    /// Position of the first link's centre of mass along it (m).
    pub link_com_pos_1: f64,
    /// Position of the second link's centre of mass along it (m).
    pub link_com_pos_2: f64,
    /// Moment of inertia of both links.
    pub link_moi: f64,
    /// Bound of theta1_dot (rad/s).
    pub max_vel_1: f64,
    /// Bound of theta2_dot (rad/s).
    pub max_vel_2: f64,
    /// Gravitational acceleration (Gymnasium's literal 9.8 in `_dsdt`).
    pub gravity: f64,
    /// Uniform torque noise added to every action (N m); 0 for none.
    pub torque_noise_max: f64,
    /// Which equations of motion.
    pub book_or_nips: Equations,
    /// The episode is truncated after this many steps; `None` never truncates.
    pub max_episode_steps: Option<u32>,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            dt: 0.2,
            link_length_1: 1.0,
            link_length_2: 1.0,
            link_mass_1: 1.0,
            link_mass_2: 1.0,
            link_com_pos_1: 0.5,
            link_com_pos_2: 0.5,
            link_moi: 1.0,
            max_vel_1: 4.0 * PI,
            max_vel_2: 9.0 * PI,
            gravity: 9.8,
            torque_noise_max: 0.0,
            book_or_nips: Equations::Book,
            max_episode_steps: Some(500),
        }
    }
}

/// Gymnasium's `AVAIL_TORQUE`.
const TORQUES: [f64; 3] = [-1.0, 0.0, 1.0];

impl Params {
    /// Gymnasium's `_dsdt`: the state's time derivative under torque `a`, in its order of
    /// operations.
    #[inline]
    fn dsdt(&self, s: &[f64; 5]) -> [f64; 5] {
        let m1 = self.link_mass_1;
        let m2 = self.link_mass_2;
        let l1 = self.link_length_1;
        let lc1 = self.link_com_pos_1;
        let lc2 = self.link_com_pos_2;
        let i1 = self.link_moi;
        let i2 = self.link_moi;
        let g = self.gravity;
        let a = s[4];
        let [theta1, theta2, dtheta1, dtheta2] = [s[0], s[1], s[2], s[3]];
        let d1 = m1 * square(lc1)
            + m2 * (square(l1) + square(lc2) + 2.0 * l1 * lc2 * theta2.cos())
            + i1
            + i2;
        let d2 = m2 * (square(lc2) + l1 * lc2 * theta2.cos()) + i2;
        let phi2 = m2 * lc2 * g * (theta1 + theta2 - PI / 2.0).cos();
        let phi1 = -m2 * l1 * lc2 * square(dtheta2) * theta2.sin()
            - 2.0 * m2 * l1 * lc2 * dtheta2 * dtheta1 * theta2.sin()
            + (m1 * lc1 + m2 * l1) * g * (theta1 - PI / 2.0).cos()
            + phi2;
        let ddtheta2 = match self.book_or_nips {
            Equations::Nips => {
                (a + d2 / d1 * phi1 - phi2) / (m2 * square(lc2) + i2 - square(d2) / d1)
            }
            Equations::Book => {
                (a + d2 / d1 * phi1 - m2 * l1 * lc2 * square(dtheta1) * theta2.sin() - phi2)
                    / (m2 * square(lc2) + i2 - square(d2) / d1)
            }
        };
        let ddtheta1 = -(d2 * ddtheta2 + phi1) / d1;
        [dtheta1, dtheta2, ddtheta1, ddtheta2, 0.0]
    }
}

/// Gymnasium's `wrap`: shifts `x` by whole periods into `[m, M]`.
#[inline]
fn wrap(mut x: f64, m: f64, big_m: f64) -> f64 {
    let diff = big_m - m;
    while x > big_m {
        x -= diff;
    }
    while x < m {
        x += diff;
    }
    x
}

/// `a + c * b`, elementwise, as NumPy computes `y0 + dt2 * k1`.
#[inline]
fn axpy(a: &[f64; 5], c: f64, b: &[f64; 5]) -> [f64; 5] {
    std::array::from_fn(|i| a[i] + c * b[i])
}

impl Dynamics for Params {
    type State = State;
    const NAME: &'static str = "acrobot";
    const REFERENCE: &'static str = "Gymnasium 1.4.0 Acrobot-v1";
    const OBS: usize = 6;
    const OBS_NAMES: &'static [&'static str] = &[
        "cos_theta1",
        "sin_theta1",
        "cos_theta2",
        "sin_theta2",
        "theta1_dot",
        "theta2_dot",
    ];
    const ACTION_NAMES: &'static [&'static str] = &["torque -1", "no torque", "torque +1"];
    const REWARD_THRESHOLD: Option<f64> = Some(-100.0);
    /// Half the range of each observed value: 1 for the cosines and sines, 4 pi and 9 pi rad/s
    /// for the velocities.
    const OBS_NOISE_REFERENCE: &'static [f64] = &[1.0, 1.0, 1.0, 1.0, 4.0 * PI, 9.0 * PI];
    /// A torque on the actuated joint, added to the action's: two actions' worth, up to five.
    const PUSH: Push = Push {
        acts_on: "the joint between the links",
        unit: "N m",
        typical: 2.0,
        max: 5.0,
    };
    /// Not `link_length_2`, which Gymnasium's dynamics never read.
    const TUNABLE: &'static [&'static str] = &[
        "link_length_1",
        "link_mass_1",
        "link_mass_2",
        "link_com_pos_1",
        "link_com_pos_2",
        "link_moi",
        "gravity",
    ];
    const SUCCESS: Success = Success::ReachingTheGoal;
    const OBS_RANGES: &'static [(f64, f64)] = &[
        (-1.0, 1.0),
        (-1.0, 1.0),
        (-1.0, 1.0),
        (-1.0, 1.0),
        (-4.0 * PI, 4.0 * PI),
        (-9.0 * PI, 9.0 * PI),
    ];
    /// Both links hanging straight down.
    const REFERENCE_OBS: &'static [f64] = &[1.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    const PLOT_AXES: (usize, usize) = (4, 5);

    fn validate(&self) -> Result<(), ParamsError> {
        check_positive(&[
            ("dt", self.dt),
            ("link_length_1", self.link_length_1),
            ("link_length_2", self.link_length_2),
            ("link_mass_1", self.link_mass_1),
            ("link_mass_2", self.link_mass_2),
            ("link_com_pos_1", self.link_com_pos_1),
            ("link_com_pos_2", self.link_com_pos_2),
            ("link_moi", self.link_moi),
            ("max_vel_1", self.max_vel_1),
            ("max_vel_2", self.max_vel_2),
            ("gravity", self.gravity),
        ])?;
        check_time_step(self.dt)?;
        check_non_negative(&[("torque_noise_max", self.torque_noise_max)])?;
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

    const START_BOUNDS: Option<(f64, f64)> = Some((-0.1, 0.1));

    fn start(&self, rng: &mut Rng) -> State {
        self.start_between(rng, -0.1, 0.1)
    }

    /// Gymnasium casts the drawn start to float32.
    fn start_between(&self, rng: &mut Rng, low: f64, high: f64) -> State {
        std::array::from_fn(|_| rng::uniform(rng, low, high) as f32 as f64)
    }

    fn step(&self, s: &State, action: usize, push: f64, rng: &mut Rng) -> State {
        let mut torque = TORQUES[action] + push;
        if self.torque_noise_max > 0.0 {
            torque += rng::uniform(rng, -self.torque_noise_max, self.torque_noise_max);
        }
        let y0 = [s[0], s[1], s[2], s[3], torque];
        // Gymnasium's rk4 over t = [0, dt]: dt = t[1] - t[0], dt2 = dt / 2.
        let dt = self.dt - 0.0;
        let dt2 = dt / 2.0;
        let k1 = self.dsdt(&y0);
        let k2 = self.dsdt(&axpy(&y0, dt2, &k1));
        let k3 = self.dsdt(&axpy(&y0, dt2, &k2));
        let k4 = self.dsdt(&axpy(&y0, dt, &k3));
        let sixth = dt / 6.0;
        let y: [f64; 5] =
            std::array::from_fn(|i| y0[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        [
            wrap(y[0], -PI, PI),
            wrap(y[1], -PI, PI),
            // Gymnasium's `bound`: Python's `min(max(x, m), M)`.
            clip(y[2], -self.max_vel_1, self.max_vel_1),
            clip(y[3], -self.max_vel_2, self.max_vel_2),
        ]
        .map(in_register)
    }

    #[inline]
    fn is_terminal(&self, s: &State) -> bool {
        -s[0].cos() - (s[1] + s[0]).cos() > 1.0
    }

    #[inline]
    fn reward(&self, _: &State, terminated: bool) -> f64 {
        if terminated { 0.0 } else { -1.0 }
    }

    fn observe_f64(&self, s: &State, out: &mut [f64]) {
        out.copy_from_slice(&[s[0].cos(), s[0].sin(), s[1].cos(), s[1].sin(), s[2], s[3]]);
    }

    fn observe_start(&self, s: &State, out: &mut [f32]) {
        // After a reset the state is a float32 array, and NumPy computes cos and sin of float32
        // scalars with its own float32 algorithm.
        let f = |v: f64| v as f32;
        let (t1, t2) = (f(s[0]), f(s[1]));
        out.copy_from_slice(&[
            numpy_cos_f32(t1),
            numpy_sin_f32(t1),
            numpy_cos_f32(t2),
            numpy_sin_f32(t2),
            f(s[2]),
            f(s[3]),
        ]);
    }

    fn sketch(&self, s: &State) -> Sketch {
        let (l1, l2) = (self.link_length_1, self.link_length_2);
        let reach = l1 + l2;
        // Gymnasium draws theta1 = 0 hanging down: the first joint at (l1 sin t1, -l1 cos t1).
        let p1 = (l1 * s[0].sin(), -l1 * s[0].cos());
        let p2 = (
            p1.0 + l2 * (s[0] + s[1]).sin(),
            p1.1 - l2 * (s[0] + s[1]).cos(),
        );
        let height = -s[0].cos() - (s[1] + s[0]).cos();
        Sketch {
            view: [-reach - 0.2, reach + 0.2, -reach - 0.2, reach + 0.2],
            lines: vec![
                Line {
                    points: vec![(-reach - 0.2, l1), (reach + 0.2, l1)],
                    kind: LineKind::Marker,
                },
                Line {
                    points: vec![(0.0, 0.0), p1, p2],
                    kind: LineKind::Body,
                },
            ],
            boxes: Vec::new(),
            dots: vec![(0.0, 0.0), p1],
            caption: format!(
                "tip height {height:+.2} (goal > 1)   theta1 {:+.0} deg   theta2 {:+.0} deg",
                s[0].to_degrees(),
                s[1].to_degrees()
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_follows_gymnasium() {
        assert_eq!(wrap(3.5, -PI, PI), 3.5 - 2.0 * PI);
        assert_eq!(wrap(-7.0, -PI, PI), -7.0 + 2.0 * PI);
        assert_eq!(wrap(-13.0, -PI, PI), -13.0 + 2.0 * PI + 2.0 * PI);
        assert_eq!(wrap(PI, -PI, PI), PI);
    }

    #[test]
    fn hanging_still_with_no_torque_stays_put() {
        let p = Params::default();
        // Not exactly still: Gymnasium's cos(theta1 - pi / 2) is 6.1e-17, not 0.
        let s = p.step(&[0.0; 4], 1, 0.0, &mut rng::seeded(0));
        assert!(s.iter().all(|v| v.abs() < 1e-15), "{s:?}");
        assert!(!p.is_terminal(&s));
        assert!(p.is_terminal(&[PI, 0.0, 0.0, 0.0]));
    }

    #[test]
    fn bad_parameters_are_named() {
        let p = Params {
            link_mass_2: -1.0,
            ..Params::default()
        };
        assert!(
            p.validate()
                .unwrap_err()
                .to_string()
                .contains("link_mass_2")
        );
        let p = Params {
            torque_noise_max: -0.1,
            ..Params::default()
        };
        assert!(
            p.validate()
                .unwrap_err()
                .to_string()
                .contains("torque_noise_max")
        );
    }
}
