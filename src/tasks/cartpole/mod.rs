//! The cart-pole environment, computed exactly as Gymnasium's `CartPole-v1`.
//!
//! A pole is attached by an un-actuated joint to a cart that moves along a frictionless track.
//! The pole starts upright; the goal is to keep it up by pushing the cart left or right.
//!
//! ## Action space
//! | value | [`Action`] | meaning |
//! |---|---|---|
//! | 0 | `Left` | push the cart to the left with `force_mag` newtons |
//! | 1 | `Right` | push the cart to the right with `force_mag` newtons |
//!
//! ## Observation space
//! | index | observation | min | max |
//! |---|---|---|---|
//! | 0 | cart position (m) | -4.8 | 4.8 |
//! | 1 | cart velocity (m/s) | -inf | inf |
//! | 2 | pole angle (rad) | ~ -0.418 (-24 deg) | ~ 0.418 (24 deg) |
//! | 3 | pole angular velocity (rad/s) | -inf | inf |
//!
//! The state is kept in `f64`; observations are its `f32` cast, as Gymnasium returns them.
//! The episode ends long before the bounds above: see termination.
//!
//! ## Reward
//! +1 for every step taken, the terminating step included.
//!
//! ## Starting state
//! Each of the four values uniform in (-0.05, 0.05), drawn from NumPy's `PCG64` seeded as
//! `np.random.default_rng(seed)` (see [`crate::rng`]): `Episode::new(params, seed)` followed
//! by resets gives the same start states as `env.reset(seed=seed)` followed by `env.reset()`.
//!
//! ## Episode end
//! - *Terminated*: the new state has `|x| > 2.4` or `|theta| > 12 * 2 * pi / 360` (strictly).
//! - *Truncated*: the step count reaches `max_episode_steps` (500 for v1) without termination.
//!
//! Learners bootstrap through truncation and never through termination, so the two are kept apart.
//!
//! ## Dynamics
//! Euler integration with `tau = 0.02` s (semi-implicit Euler selectable), with the arithmetic in
//! Gymnasium's order so that results agree bit for bit: see [`step`]. Sources: Gymnasium
//! `gymnasium/envs/classic_control/cartpole.py`; Barto, Sutton and Anderson (1983); Florian,
//! "Correct equations for the dynamics of the cart-pole system" (2007).

use serde::{Deserialize, Serialize};

use super::codegen::in_register;
#[cfg(target_arch = "x86_64")]
use super::sincos;
use super::{
    CartLayout, Dynamics, LaneResults, Lanes, ParamsError, Push, Sketch, Success,
    batch::step_lanes_one_by_one, cart_and_pole, check_positive,
};
use crate::rng::{self, Rng};

/// A push to the left or to the right.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum Action {
    Left = 0,
    Right = 1,
}

impl Action {
    /// Both actions, in index order.
    pub const ALL: [Action; 2] = [Action::Left, Action::Right];

    /// The action with Gymnasium's index (0 = left, anything else = right).
    pub fn from_index(index: usize) -> Action {
        if index == 0 {
            Action::Left
        } else {
            Action::Right
        }
    }

    /// Gymnasium's index of the action.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The action pushing the other way.
    pub fn mirrored(self) -> Action {
        match self {
            Action::Left => Action::Right,
            Action::Right => Action::Left,
        }
    }
}

/// How the state is advanced by one time step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Integrator {
    /// Positions from the old velocities, then velocities (Gymnasium's default).
    #[default]
    Euler,
    /// Velocities first, then positions from the new velocities.
    SemiImplicitEuler,
}

/// The exact physical state: `[x, x_dot, theta, theta_dot]`.
pub type State = [f64; 4];

/// The physical and episode parameters. The default is Gymnasium's `CartPole-v1`.
///
/// Derived quantities (total mass, pole mass times half-length) are computed by methods, never
/// stored, so changing one parameter changes everything that depends on it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Gravitational acceleration (m/s^2).
    pub gravity: f64,
    /// Mass of the cart (kg).
    pub masscart: f64,
    /// Mass of the pole (kg).
    pub masspole: f64,
    /// Half the pole's length (m).
    pub length: f64,
    /// Magnitude of the force of one push (N).
    pub force_mag: f64,
    /// Seconds between state updates.
    pub tau: f64,
    /// How the state is integrated.
    pub integrator: Integrator,
    /// The episode terminates when `|theta|` exceeds this (rad).
    pub theta_threshold_radians: f64,
    /// The episode terminates when `|x|` exceeds this (m).
    pub x_threshold: f64,
    /// The episode is truncated after this many steps; `None` never truncates.
    pub max_episode_steps: Option<u32>,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            gravity: 9.8,
            masscart: 1.0,
            masspole: 0.1,
            length: 0.5,
            force_mag: 10.0,
            tau: 0.02,
            integrator: Integrator::Euler,
            // Gymnasium's expression; `12f64.to_radians()` differs in the last bit.
            theta_threshold_radians: 12.0 * 2.0 * std::f64::consts::PI / 360.0,
            x_threshold: 2.4,
            max_episode_steps: Some(500),
        }
    }
}

impl Params {
    /// Total mass of cart and pole (kg).
    #[inline]
    pub fn total_mass(&self) -> f64 {
        self.masspole + self.masscart
    }

    /// Pole mass times half-length (kg m).
    #[inline]
    pub fn polemass_length(&self) -> f64 {
        self.masspole * self.length
    }

    /// Checks that every parameter is physically meaningful.
    pub fn validate(&self) -> Result<(), ParamsError> {
        check_positive(&[
            ("gravity", self.gravity),
            ("masscart", self.masscart),
            ("masspole", self.masspole),
            ("length", self.length),
            ("tau", self.tau),
            ("theta_threshold_radians", self.theta_threshold_radians),
            ("x_threshold", self.x_threshold),
        ])?;
        // The force is a magnitude; a negative one would swap the actions.
        if !(self.force_mag.is_finite() && self.force_mag > 0.0) {
            return Err(ParamsError::NotPositive {
                name: "force_mag",
                value: self.force_mag,
            });
        }
        if self.max_episode_steps == Some(0) {
            return Err(ParamsError::ZeroStepLimit);
        }
        Ok(())
    }
}

/// The state one time step after `state` when `action` is taken: Gymnasium's arithmetic, in
/// Gymnasium's order.
#[inline]
pub fn step(params: &Params, state: &State, action: Action) -> State {
    step_with_force(params, state, signed_force(params, action))
}

/// The horizontal force (N) an action applies.
#[inline]
pub fn signed_force(params: &Params, action: Action) -> f64 {
    match action {
        Action::Right => params.force_mag,
        Action::Left => -params.force_mag,
    }
}

/// [`signed_force`] of an action index (1 right, 0 left) without a branch: with random or
/// learned actions a branch on the action is mispredicted half the time, which in a tight loop
/// costs more than the step's arithmetic. `(2a - 1) * force_mag` is exactly `+-force_mag`.
/// Without a push the caller adds 0.0, which leaves the force exactly `+-force_mag`.
#[inline(always)]
fn action_force(params: &Params, action: usize) -> f64 {
    (2.0 * (action & 1) as f64 - 1.0) * params.force_mag
}

/// [`step`] with an arbitrary horizontal force on the cart (used for disturbances).
///
/// Each new state value passes through [`in_register`], an identity, so that it leaves as a scalar.
/// Without it, once a loop of single steps is inlined LLVM packs the new angle and the new
/// angular velocity into one vector register (or stores them as one 16-byte value), and the next
/// step's `sin(theta)` then waits for this step's divisions, which Euler's `theta + tau *
/// theta_dot` does not need, which slows the single environment (`cartpole bench env --env
/// cartpole` measures it). `std::hint::black_box` as the barrier would send each value through
/// the stack instead, a store and a load on the chain from one step to the next.
#[inline]
pub fn step_with_force(params: &Params, state: &State, force: f64) -> State {
    let theta = state[2];
    advance(params, state, force, theta.sin(), theta.cos()).map(in_register)
}

/// The step arithmetic given `sin(theta)` and `cos(theta)`: the definition of the dynamics that
/// [`step_with_force`] runs. The batch's vector step (`vector::advance4`) performs the same
/// operations in the same order on four lanes at once; `tests/env_properties.rs` holds the two
/// equal bit for bit.
#[inline(always)]
pub(crate) fn advance(
    params: &Params,
    state: &State,
    force: f64,
    sintheta: f64,
    costheta: f64,
) -> State {
    let [x, x_dot, theta, theta_dot] = *state;
    let total_mass = params.total_mass();
    let polemass_length = params.polemass_length();
    let temp = (force + polemass_length * (theta_dot * theta_dot) * sintheta) / total_mass;
    let thetaacc = (params.gravity * sintheta - costheta * temp)
        / (params.length * (4.0 / 3.0 - params.masspole * (costheta * costheta) / total_mass));
    let xacc = temp - polemass_length * thetaacc * costheta / total_mass;
    match params.integrator {
        Integrator::Euler => [
            x + params.tau * x_dot,
            x_dot + params.tau * xacc,
            theta + params.tau * theta_dot,
            theta_dot + params.tau * thetaacc,
        ],
        Integrator::SemiImplicitEuler => {
            let x_dot = x_dot + params.tau * xacc;
            let theta_dot = theta_dot + params.tau * thetaacc;
            [
                x + params.tau * x_dot,
                x_dot,
                theta + params.tau * theta_dot,
                theta_dot,
            ]
        }
    }
}

/// Whether a state is outside the track or the angle limit (Gymnasium's strict comparisons).
#[inline]
pub fn is_terminal(params: &Params, state: &State) -> bool {
    let [x, _, theta, _] = *state;
    x < -params.x_threshold
        || x > params.x_threshold
        || theta < -params.theta_threshold_radians
        || theta > params.theta_threshold_radians
}

/// A start state drawn as Gymnasium draws it: four uniforms in (-0.05, 0.05).
#[inline]
pub fn sample_start(rng: &mut Rng) -> State {
    sample_start_between(rng, -0.05, 0.05)
}

/// [`sample_start`] between `low` and `high` (Gymnasium's `reset(options={"low", "high"})`).
pub fn sample_start_between(rng: &mut Rng, low: f64, high: f64) -> State {
    std::array::from_fn(|_| rng::uniform(rng, low, high))
}

impl Dynamics for Params {
    type State = State;
    const NAME: &'static str = "cartpole";
    const REFERENCE: &'static str = "Gymnasium 1.4.0 CartPole-v1";
    const OBS: usize = 4;
    const OBS_NAMES: &'static [&'static str] = &["x", "x_dot", "theta", "theta_dot"];
    const ACTION_NAMES: &'static [&'static str] = &["push left", "push right"];
    const REWARD_THRESHOLD: Option<f64> = Some(475.0);
    /// The half-widths of the report's discretizer bounds: 2.4 m, 0.5 m/s, 24 deg, 50 deg/s.
    const OBS_NOISE_REFERENCE: &'static [f64] = &[
        2.4,
        0.5,
        24.0 * std::f64::consts::PI / 180.0,
        50.0 * std::f64::consts::PI / 180.0,
    ];
    /// Twice the action's force, up to ten times it.
    const PUSH: Push = Push {
        acts_on: "the cart",
        unit: "N",
        typical: 20.0,
        max: 100.0,
    };
    const TUNABLE: &'static [&'static str] =
        &["masscart", "masspole", "length", "force_mag", "gravity"];
    const SUCCESS: Success = Success::ReachingTheLimit;
    /// The track, +-1 m/s, the termination angle, +-2 rad/s.
    const OBS_RANGES: &'static [(f64, f64)] = &[
        (-2.4, 2.4),
        (-1.0, 1.0),
        (-0.20943951023931953, 0.20943951023931953),
        (-2.0, 2.0),
    ];
    /// The cart at rest in the middle with the pole upright.
    const REFERENCE_OBS: &'static [f64] = &[0.0, 0.0, 0.0, 0.0];
    const PLOT_AXES: (usize, usize) = (2, 3);

    fn validate(&self) -> Result<(), ParamsError> {
        Params::validate(self)
    }

    fn max_episode_steps(&self) -> Option<u32> {
        self.max_episode_steps
    }

    fn seconds_per_step(&self) -> f64 {
        self.tau
    }

    const START_BOUNDS: Option<(f64, f64)> = Some((-0.05, 0.05));

    #[inline]
    fn start(&self, rng: &mut Rng) -> State {
        sample_start(rng)
    }

    fn start_between(&self, rng: &mut Rng, low: f64, high: f64) -> State {
        sample_start_between(rng, low, high)
    }

    #[inline]
    fn step(&self, state: &State, action: usize, push: f64, _: &mut Rng) -> State {
        step_with_force(self, state, action_force(self, action) + push)
    }

    /// Four lanes at a time with AVX2 where [`sincos::sin_cos_many`]'s vector path is exact
    /// (the same operations as [`step_with_force`], in vector registers), else lane by lane.
    fn step_lanes(
        &self,
        lanes: Lanes<State>,
        actions: &[usize],
        pushes: Option<&[f64]>,
        out: Option<&mut LaneResults>,
    ) {
        #[cfg(target_arch = "x86_64")]
        if sincos::vector_path_exact() {
            // SAFETY: the vector path is exact only where AVX2 and FMA are available.
            unsafe { vector::step_lanes(self, lanes, actions, pushes, out) };
            return;
        }
        step_lanes_one_by_one(self, lanes, actions, pushes, out)
    }

    #[inline]
    fn is_terminal(&self, state: &State) -> bool {
        is_terminal(self, state)
    }

    #[inline]
    fn reward(&self, _: &State, _: bool) -> f64 {
        1.0
    }

    #[inline]
    fn observe_f64(&self, state: &State, out: &mut [f64]) {
        out.copy_from_slice(state);
    }

    fn sketch(&self, state: &State) -> Sketch {
        let [x, _, theta, _] = *state;
        let pole = 2.0 * self.length;
        let caption = format!("x {x:+.3} m   theta {:+.2} deg", theta.to_degrees());
        cart_and_pole(
            x,
            theta,
            pole,
            self.x_threshold,
            &CartLayout::on_the_ground(pole),
            caption,
        )
    }
}

/// CartPole's batch step in AVX2 registers, four lanes at a time.
#[cfg(target_arch = "x86_64")]
mod vector;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tasks::{Episode, Status};

    #[test]
    fn default_is_cartpole_v1() {
        let p = Params::default();
        assert_eq!(p.total_mass(), 1.1);
        assert_eq!(p.polemass_length(), 0.05);
        assert_eq!(p.theta_threshold_radians, 0.20943951023931953);
        assert_ne!(p.theta_threshold_radians, 12f64.to_radians());
        assert_eq!(p.max_episode_steps, Some(500));
        p.validate().unwrap();
    }

    #[test]
    fn first_start_state_is_gymnasium_reset_seed_0() {
        // gym.make("CartPole-v1").reset(seed=0)[0] as f64 state, from tests/data fixtures.
        let env = Episode::new(Params::default(), 0);
        let bits = env.state().map(f64::to_bits);
        assert_eq!(
            bits,
            [
                0x3f8c0cbca647ced0,
                0xbf9792e736320f47,
                0xbfa7808d4489d6d2,
                0xbfa8c0f80ec8f29d
            ]
        );
    }

    #[test]
    fn stepping_a_finished_episode_is_an_error() {
        let mut env = Episode::from_state(Params::default(), [2.4, 1.0, 0.0, 0.0], 0);
        let r = env.step(1, 0.0).unwrap();
        assert!(r.terminated && !r.truncated);
        let err = env.step(1, 0.0).unwrap_err();
        assert!(err.to_string().contains("call reset"), "{err}");
        env.reset();
        assert!(env.step(0, 0.0).is_ok());
        let err = env.step(2, 0.0).unwrap_err();
        assert!(err.to_string().contains("actions are 0 to 1"), "{err}");
    }

    #[test]
    fn truncates_at_the_step_limit_without_terminating() {
        let params = Params {
            max_episode_steps: Some(3),
            ..Params::default()
        };
        let mut env = Episode::from_state(params, [0.0; 4], 0);
        let a = env.step(0, 0.0).unwrap();
        let b = env.step(1, 0.0).unwrap();
        let c = env.step(0, 0.0).unwrap();
        assert!(!a.done() && !b.done());
        assert!(c.truncated && !c.terminated);
        assert_eq!(env.status(), Status::Truncated);
    }

    #[test]
    fn validate_names_the_bad_parameter() {
        let p = Params {
            masspole: 0.0,
            ..Params::default()
        };
        assert!(p.validate().unwrap_err().to_string().contains("masspole"));
        let p = Params {
            max_episode_steps: Some(0),
            ..Params::default()
        };
        assert!(
            p.validate()
                .unwrap_err()
                .to_string()
                .contains("max_episode_steps")
        );
    }
}
