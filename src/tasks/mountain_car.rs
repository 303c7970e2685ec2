//! Mountain car, computed exactly as Gymnasium 1.4.0's `MountainCar-v0`
//! (`gymnasium/envs/classic_control/mountain_car.py`).
//!
//! An underpowered car sits in a valley between two hills; it must rock back and forth to
//! build up the momentum that gets it up the right-hand hill to the flag.
//!
//! ## Action space
//! | value | meaning |
//! |---|---|
//! | 0 | accelerate to the left |
//! | 1 | do not accelerate |
//! | 2 | accelerate to the right |
//!
//! ## Observation space
//! | index | observation | min | max |
//! |---|---|---|---|
//! | 0 | position along the x axis | -1.2 | 0.6 |
//! | 1 | velocity | -0.07 | 0.07 |
//!
//! ## Reward
//! -1 for every step, the terminating one included. Reward threshold -110.
//!
//! ## Starting state
//! Position uniform in (-0.6, -0.4), velocity 0.
//!
//! ## Episode end
//! - *Terminated*: position >= 0.5 (the flag) with velocity >= 0 (`goal_velocity`).
//! - *Truncated*: 200 steps.
//!
//! ## Dynamics
//! `velocity += (action - 1) * force + cos(3 * position) * (-gravity)`, clipped to
//! +-`max_speed`; `position += velocity`, clipped to [`min_position`, `max_position`]; at the
//! left wall a car still moving left stops (an inelastic wall), all in Gymnasium's order.

use serde::{Deserialize, Serialize};

use super::codegen::in_register;
use super::pymath::clip;
use super::{
    Dynamics, Line, LineKind, ParamsError, Push, Sketch, Success, check_finite, check_positive,
};
use crate::rng::{self, Rng};

/// `[position, velocity]`.
pub type State = [f64; 2];

/// Mountain car's parameters, named as Gymnasium names its attributes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Left end of the track (an inelastic wall).
    pub min_position: f64,
    /// Right end of the track.
    pub max_position: f64,
    /// Largest speed either way.
    pub max_speed: f64,
    /// Position of the flag.
    pub goal_position: f64,
    /// Least velocity at the flag that counts as reaching it.
    pub goal_velocity: f64,
    /// Acceleration of one push.
    pub force: f64,
    /// Gravity's pull along the slope (times cos(3 x)).
    pub gravity: f64,
    /// The episode is truncated after this many steps; `None` never truncates.
    pub max_episode_steps: Option<u32>,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            min_position: -1.2,
            max_position: 0.6,
            max_speed: 0.07,
            goal_position: 0.5,
            goal_velocity: 0.0,
            force: 0.001,
            gravity: 0.0025,
            max_episode_steps: Some(200),
        }
    }
}

impl Dynamics for Params {
    type State = State;
    const NAME: &'static str = "mountain-car";
    const REFERENCE: &'static str = "Gymnasium 1.4.0 MountainCar-v0";
    const OBS: usize = 2;
    const OBS_NAMES: &'static [&'static str] = &["position", "velocity"];
    const ACTION_NAMES: &'static [&'static str] =
        &["accelerate left", "no acceleration", "accelerate right"];
    const REWARD_THRESHOLD: Option<f64> = Some(-110.0);
    /// Half the track (0.9) and the largest speed (0.07).
    const OBS_NOISE_REFERENCE: &'static [f64] = &[0.9, 0.07];
    /// An acceleration of the car in units of the engine's (`force`), added to the action's:
    /// two actions' worth, up to five.
    const PUSH: Push = Push {
        acts_on: "the car",
        unit: "engine forces",
        typical: 2.0,
        max: 5.0,
    };
    const TUNABLE: &'static [&'static str] = &["force", "gravity"];
    const SUCCESS: Success = Success::ReachingTheGoal;
    const OBS_RANGES: &'static [(f64, f64)] = &[(-1.2, 0.6), (-0.07, 0.07)];
    /// At rest at the bottom of the valley.
    const REFERENCE_OBS: &'static [f64] = &[-0.5, 0.0];
    const PLOT_AXES: (usize, usize) = (0, 1);

    fn validate(&self) -> Result<(), ParamsError> {
        check_positive(&[
            ("max_speed", self.max_speed),
            ("force", self.force),
            ("gravity", self.gravity),
        ])?;
        check_track(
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
        [rng::uniform(rng, low, high), 0.0]
    }

    #[inline]
    /// A push adds to the action's -1, 0 or +1 before the force multiplies them; with none the
    /// sum is the action's exactly.
    fn step(&self, s: &State, action: usize, push: f64, _: &mut Rng) -> State {
        let [mut position, mut velocity] = *s;
        velocity +=
            (action as f64 - 1.0 + push) * self.force + (3.0 * position).cos() * (-self.gravity);
        velocity = clip(velocity, -self.max_speed, self.max_speed);
        position += velocity;
        position = clip(position, self.min_position, self.max_position);
        if position == self.min_position && velocity < 0.0 {
            velocity = 0.0;
        }
        [position, velocity].map(in_register)
    }

    #[inline]
    fn is_terminal(&self, s: &State) -> bool {
        s[0] >= self.goal_position && s[1] >= self.goal_velocity
    }

    #[inline]
    fn reward(&self, _: &State, _: bool) -> f64 {
        -1.0
    }

    #[inline]
    fn observe_f64(&self, s: &State, out: &mut [f64]) {
        out.copy_from_slice(s);
    }

    fn sketch(&self, s: &State) -> Sketch {
        hill_sketch(
            (self.min_position, self.max_position),
            self.goal_position,
            s[0],
            format!("position {:+.3}   velocity {:+.4}", s[0], s[1]),
        )
    }
}

/// Checks a mountain car's track: finite ends in order, the flag on it, and room on it for the
/// start positions (-0.6 to -0.4); both mountain cars' check.
pub(crate) fn check_track(
    min_position: f64,
    max_position: f64,
    goal_position: f64,
    goal_velocity: f64,
) -> Result<(), ParamsError> {
    check_finite(&[
        ("min_position", min_position),
        ("max_position", max_position),
        ("goal_position", goal_position),
        ("goal_velocity", goal_velocity),
    ])?;
    let range = |name, value, reason| {
        Err(ParamsError::Range {
            name,
            value,
            reason,
        })
    };
    if min_position >= max_position {
        return range(
            "min_position",
            min_position,
            "it must be below max_position",
        );
    }
    if !(min_position..=max_position).contains(&goal_position) {
        return range(
            "goal_position",
            goal_position,
            "the flag must be on the track, between min_position and max_position",
        );
    }
    if min_position > -0.6 {
        return range(
            "min_position",
            min_position,
            "the start positions (-0.6 to -0.4) must be on the track",
        );
    }
    if max_position < -0.4 {
        return range(
            "max_position",
            max_position,
            "the start positions (-0.6 to -0.4) must be on the track",
        );
    }
    Ok(())
}

/// A car on the hill between `track`'s ends with its flag at `goal`: both mountain cars'
/// picture.
pub(crate) fn hill_sketch(track: (f64, f64), goal: f64, position: f64, caption: String) -> Sketch {
    let height = |x: f64| (3.0 * x).sin() * 0.45 + 0.55;
    let (low, high) = track;
    let hill: Vec<(f64, f64)> = (0..=90)
        .map(|i| {
            let x = low + (high - low) * f64::from(i) / 90.0;
            (x, height(x))
        })
        .collect();
    Sketch {
        view: [low, high, -0.05, 1.15],
        lines: vec![
            Line {
                points: hill,
                kind: LineKind::Ground,
            },
            Line {
                points: vec![(goal, height(goal)), (goal, height(goal) + 0.12)],
                kind: LineKind::Marker,
            },
        ],
        boxes: Vec::new(),
        dots: vec![(position, height(position) + 0.03)],
        caption,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_left_wall_stops_a_car_moving_left() {
        let p = Params::default();
        let s = p.step(&[-1.2, -0.05], 0, 0.0, &mut rng::seeded(0));
        assert_eq!(s, [-1.2, 0.0]);
        let s = p.step(&[0.49, 0.06], 2, 0.0, &mut rng::seeded(0));
        assert!(p.is_terminal(&s));
    }

    #[test]
    fn a_flag_off_the_track_is_refused() {
        let p = Params {
            goal_position: 0.9,
            ..Params::default()
        };
        assert!(
            p.validate()
                .unwrap_err()
                .to_string()
                .contains("goal_position")
        );
    }
}
