//! Mountain car with a continuous engine, computed exactly as Gymnasium 1.4.0's
//! `MountainCarContinuous-v0` (`gymnasium/envs/classic_control/continuous_mountain_car.py`).
//!
//! The car of [`super::mountain_car`] with an engine whose force the agent chooses: reaching
//! the flag pays 100, and every step costs the square of the force.
//!
//! ## Action space
//! The reference's action is continuous: a force in [`min_action`, `max_action`] = [-1, 1], a
//! float32 clipped into the bounds by Python's `min(max(action[0], -1.0), 1.0)`. The discrete
//! actions here are three of its values:
//!
//! | value | force |
//! |---|---|
//! | 0 | `min_action` |
//! | 1 | 0 |
//! | 2 | `max_action` |
//!
//! ## Observation space
//! | index | observation | min | max |
//! |---|---|---|---|
//! | 0 | position along the x axis | -1.2 | 0.6 |
//! | 1 | velocity | -0.07 | 0.07 |
//!
//! ## Reward
//! `100` on reaching the flag, minus `0.1 a^2` of the action `a` as given (before clipping) on
//! every step, `math.pow(action[0], 2)`. Reward threshold 90.
//!
//! ## Starting state
//! Position uniform in (-0.6, -0.4), velocity 0.
//!
//! ## Episode end
//! - *Terminated*: position >= 0.45 with velocity >= 0 (`goal_velocity`).
//! - *Truncated*: 999 steps.
//!
//! ## Dynamics
//! `velocity += force * power - 0.0025 cos(3 position)`, clipped to +-`max_speed`;
//! `position += velocity`, clipped to the track; at the left wall a car still moving left stops.
//! The reference keeps its state as a float32 array after the first step (a float64 one after a
//! reset), so its arithmetic mixes NumPy float32 scalars, float64 scalars and Python floats;
//! [`Params::step_continuous`] follows NumPy 2's promotion rules value by value ([`Num`]).
//!
//! ## The state
//! `[position, velocity, reward, start, reached]`: the reference's `state`; the reward of the
//! step that arrived in it (0 after a reset), which depends on the action; `start`, 1 while the
//! state is the reset's float64 draw and 0 once a step has stored it as float32 (the reference's
//! arithmetic differs between the two); `reached`, 1 when the step that arrived in it reached
//! the flag, as the reference decided it before rounding the state to float32.

use serde::{Deserialize, Serialize};

use super::codegen::in_register;
use super::pymath::square;
use super::{Dynamics, ParamsError, Push, Sketch, Success, check_finite, check_positive};
use crate::rng::{self, Rng};

/// `[position, velocity, reward of the step that arrived here, start flag, reached flag]`.
pub type State = [f64; 5];

/// The parameters, named as Gymnasium names its attributes; `gravity` is the reference's literal
/// 0.0025.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Lower bound of the action.
    pub min_action: f64,
    /// Upper bound of the action.
    pub max_action: f64,
    /// Left end of the track (an inelastic wall).
    pub min_position: f64,
    /// Right end of the track.
    pub max_position: f64,
    /// Largest speed either way.
    pub max_speed: f64,
    /// Position of the flag.
    pub goal_position: f64,
    /// Least velocity at the flag that counts as reaching it
    /// (`gymnasium.make("MountainCarContinuous-v0", goal_velocity=...)`).
    pub goal_velocity: f64,
    /// Acceleration per unit of force.
    pub power: f64,
    /// Gravity's pull along the slope (times cos(3 x)).
    pub gravity: f64,
    /// The episode is truncated after this many steps; `None` never truncates.
    pub max_episode_steps: Option<u32>,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            min_action: -1.0,
            max_action: 1.0,
            min_position: -1.2,
            max_position: 0.6,
            max_speed: 0.07,
            goal_position: 0.45,
            goal_velocity: 0.0,
            power: 0.0015,
            gravity: 0.0025,
            max_episode_steps: Some(999),
        }
    }
}

/// A number as the reference's step holds it: a NumPy float32 scalar, a NumPy float64 scalar,
/// or a Python float. NumPy 2 computes float32 with a Python float in float32 (the Python float
/// rounded first, comparisons too), float32 with float64 in float64.
#[derive(Debug, Clone, Copy)]
enum Num {
    F32(f32),
    F64(f64),
    Py(f64),
}

impl Num {
    fn value(self) -> f64 {
        match self {
            Num::F32(v) => f64::from(v),
            Num::F64(v) | Num::Py(v) => v,
        }
    }

    /// `self op other` with NumPy 2's promotion.
    fn with(self, other: Num, f32_op: fn(f32, f32) -> f32, f64_op: fn(f64, f64) -> f64) -> Num {
        match (self, other) {
            (Num::F32(a), Num::F32(b)) => Num::F32(f32_op(a, b)),
            (Num::F32(a), Num::Py(b)) => Num::F32(f32_op(a, b as f32)),
            (Num::Py(a), Num::F32(b)) => Num::F32(f32_op(a as f32, b)),
            (Num::Py(a), Num::Py(b)) => Num::Py(f64_op(a, b)),
            (a, b) => Num::F64(f64_op(a.value(), b.value())),
        }
    }

    fn add(self, other: Num) -> Num {
        self.with(other, |a, b| a + b, |a, b| a + b)
    }

    fn sub(self, other: Num) -> Num {
        self.with(other, |a, b| a - b, |a, b| a - b)
    }

    fn mul(self, other: Num) -> Num {
        self.with(other, |a, b| a * b, |a, b| a * b)
    }

    /// `self > other` for a Python float `other`, as NumPy or Python compares them.
    fn gt(self, other: f64) -> bool {
        match self {
            Num::F32(a) => a > other as f32,
            Num::F64(a) | Num::Py(a) => a > other,
        }
    }

    fn lt(self, other: f64) -> bool {
        match self {
            Num::F32(a) => a < other as f32,
            Num::F64(a) | Num::Py(a) => a < other,
        }
    }

    fn ge(self, other: f64) -> bool {
        match self {
            Num::F32(a) => a >= other as f32,
            Num::F64(a) | Num::Py(a) => a >= other,
        }
    }

    fn eq(self, other: f64) -> bool {
        match self {
            Num::F32(a) => a == other as f32,
            Num::F64(a) | Num::Py(a) => a == other,
        }
    }
}

impl Dynamics for Params {
    type State = State;
    const NAME: &'static str = "mountain-car-continuous";
    const REFERENCE: &'static str = "Gymnasium 1.4.0 MountainCarContinuous-v0";
    const OBS: usize = 2;
    const OBS_NAMES: &'static [&'static str] = &["position", "velocity"];
    const ACTION_NAMES: &'static [&'static str] =
        &["full force left", "no force", "full force right"];
    const REWARD_THRESHOLD: Option<f64> = Some(90.0);
    /// Half the track (0.9) and the largest speed (0.07).
    const OBS_NOISE_REFERENCE: &'static [f64] = &[0.9, 0.07];
    /// A force on the car in units of the engine's largest, added to the clipped action's: two
    /// actions' worth, up to five.
    const PUSH: Push = Push {
        acts_on: "the car",
        unit: "engine forces",
        typical: 2.0,
        max: 5.0,
    };
    const TUNABLE: &'static [&'static str] = &["power", "gravity"];
    const SUCCESS: Success = Success::ReachingTheGoal;
    const OBS_RANGES: &'static [(f64, f64)] = &[(-1.2, 0.6), (-0.07, 0.07)];
    /// At rest at the bottom of the valley.
    const REFERENCE_OBS: &'static [f64] = &[-0.5, 0.0];
    const PLOT_AXES: (usize, usize) = (0, 1);
    const REFERENCE_STATE: Option<usize> = Some(2);

    fn validate(&self) -> Result<(), ParamsError> {
        check_positive(&[
            ("max_speed", self.max_speed),
            ("power", self.power),
            ("gravity", self.gravity),
        ])?;
        check_finite(&[
            ("min_action", self.min_action),
            ("max_action", self.max_action),
        ])?;
        let range = |name, value, reason| {
            Err(ParamsError::Range {
                name,
                value,
                reason,
            })
        };
        if !(self.min_action < 0.0 && self.max_action > 0.0) {
            return range(
                "min_action",
                self.min_action,
                "the action's bounds must have 0 between them (min_action < 0 < max_action)",
            );
        }
        if !(self.min_action as f32).is_finite() || !(self.max_action as f32).is_finite() {
            return range(
                "max_action",
                self.max_action,
                "the action's bounds are float32; use at most 3.4e38",
            );
        }
        super::mountain_car::check_track(
            self.min_position,
            self.max_position,
            self.goal_position,
            self.goal_velocity,
        )?;
        if self.max_episode_steps == Some(0) {
            return Err(ParamsError::ZeroStepLimit);
        }
        Ok(())
    }

    fn max_episode_steps(&self) -> Option<u32> {
        self.max_episode_steps
    }

    fn seconds_per_step(&self) -> f64 {
        // Gymnasium renders it at 30 frames per second, one step a frame.
        1.0 / 30.0
    }

    const START_BOUNDS: Option<(f64, f64)> = Some((-0.6, -0.4));

    fn start(&self, rng: &mut Rng) -> State {
        self.start_between(rng, -0.6, -0.4)
    }

    /// The bounds are the position's; the car starts at rest.
    fn start_between(&self, rng: &mut Rng, low: f64, high: f64) -> State {
        [rng::uniform(rng, low, high), 0.0, 0.0, 1.0, 0.0]
    }

    #[inline]
    fn step(&self, s: &State, action: usize, push: f64, rng: &mut Rng) -> State {
        self.step_continuous(s, self.twin_action(action), push, rng)
    }

    fn continuous_bounds(&self) -> Option<(f32, f32)> {
        Some((self.min_action as f32, self.max_action as f32))
    }

    /// The reference's step, operation by operation in its types. A push adds to the clipped
    /// force (in engine forces); with none nothing is added.
    fn step_continuous(&self, s: &State, action: f32, push: f64, _: &mut Rng) -> State {
        let (mut position, mut velocity) = if s[3] == 1.0 {
            (Num::F64(s[0]), Num::F64(s[1]))
        } else {
            (Num::F32(s[0] as f32), Num::F32(s[1] as f32))
        };
        let py = Num::Py;
        // Python's max(a, b) keeps a unless b > a; min(a, b) keeps a unless b < a.
        let mut force = Num::F32(action);
        if force.lt(self.min_action) {
            force = py(self.min_action);
        }
        if force.gt(self.max_action) {
            force = py(self.max_action);
        }
        if push != 0.0 {
            force = force.add(py(push));
        }
        let slope = py(self.gravity * (py(3.0).mul(position).value()).cos());
        velocity = velocity.add(force.mul(py(self.power)).sub(slope));
        if velocity.gt(self.max_speed) {
            velocity = py(self.max_speed);
        }
        if velocity.lt(-self.max_speed) {
            velocity = py(-self.max_speed);
        }
        position = position.add(velocity);
        if position.gt(self.max_position) {
            position = py(self.max_position);
        }
        if position.lt(self.min_position) {
            position = py(self.min_position);
        }
        if position.eq(self.min_position) && velocity.lt(0.0) {
            velocity = py(0.0);
        }
        let reached = position.ge(self.goal_position) && velocity.ge(self.goal_velocity);
        let base = if reached { 100.0 } else { 0.0 };
        let reward = base - square(f64::from(action)) * 0.1;
        let stored = |v: Num| f64::from(v.value() as f32);
        [
            stored(position),
            stored(velocity),
            reward,
            0.0,
            f64::from(u8::from(reached)),
        ]
        .map(in_register)
    }

    #[inline]
    fn is_terminal(&self, s: &State) -> bool {
        s[4] == 1.0
    }

    #[inline]
    fn reward(&self, s: &State, _: bool) -> f64 {
        s[2]
    }

    #[inline]
    fn observe_f64(&self, s: &State, out: &mut [f64]) {
        out.copy_from_slice(&s[..2]);
    }

    fn sketch(&self, s: &State) -> Sketch {
        super::mountain_car::hill_sketch(
            (self.min_position, self.max_position),
            self.goal_position,
            s[0],
            format!(
                "position {:+.3}   velocity {:+.4}   reward {:+.3}",
                s[0], s[1], s[2]
            ),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_step_is_float64_and_the_later_ones_float32() {
        let p = Params::default();
        let start = p.start(&mut rng::seeded(0));
        assert_eq!(start[3], 1.0);
        let s = p.step_continuous(&start, 0.5, 0.0, &mut rng::seeded(0));
        assert_eq!(s[3], 0.0);
        assert_eq!(s[0], s[0] as f32 as f64);
        assert_eq!(s[2], -(0.5f64 * 0.5) * 0.1);
    }

    #[test]
    fn the_left_wall_stops_a_car_moving_left_and_the_flag_pays() {
        let p = Params::default();
        let mut rng = rng::seeded(0);
        let s = p.step(&[-1.2, -0.05, 0.0, 0.0, 0.0], 0, 0.0, &mut rng);
        assert_eq!((s[0], s[1]), (-1.2f32 as f64, 0.0));
        let s = p.step(&[0.44, 0.06, 0.0, 0.0, 0.0], 2, 0.0, &mut rng);
        assert!(p.is_terminal(&s));
        assert_eq!(p.reward(&s, true), 100.0 - 0.1);
    }

    #[test]
    fn the_reward_charges_the_action_as_given_and_the_force_is_clipped() {
        let p = Params::default();
        let s = [-0.5, 0.01, 0.0, 0.0, 0.0];
        let mut rng = rng::seeded(0);
        let far = p.step_continuous(&s, 3.0, 0.0, &mut rng);
        let full = p.step_continuous(&s, 1.0, 0.0, &mut rng);
        assert_eq!(far[..2], full[..2]);
        assert_eq!(far[2], -(9.0 * 0.1));
    }
}
