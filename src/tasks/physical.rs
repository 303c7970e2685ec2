//! A more physical cart-pole: the same task as CartPole-v1 (balance the pole within 12 degrees
//! and the cart within 2.4 m for 500 steps of 0.02 s, +1 a step, two actions), on a plant
//! modelled after a laboratory rig instead of Gymnasium's idealisation. It is the far side of
//! the report's "reality gap": a policy trained on `cartpole` acts here unchanged (the same
//! observations and actions), and the drop in its return measures the gap.
//!
//! ## What differs from CartPole-v1
//! - **Friction**, with the equations of Florian (2007, "Correct equations for the dynamics of
//!   the cart-pole system"): Coulomb friction of the cart on the track against the normal force
//!   `N_c` (`cart_friction`, whose sign follows `sgn(N_c x_dot)`, found as Florian does by
//!   assuming `N_c > 0` and solving again if it is not; where the second solution's `N_c`
//!   contradicts its assumption too, no sign is consistent, which large friction at large
//!   angles allows (Painleve's paradox), and that instant is solved without the Coulomb term),
//!   viscous friction at the pole's pivot
//!   (`pole_friction`), and the rig's viscous damping of the cart (`cart_damping`). The pole is a
//!   body of any inertia about its centre of mass (`pole_inertia`), not only a uniform rod.
//! - **A DC motor drives the cart** through a gearbox and a pinion: an action commands
//!   `-voltage` or `+voltage` (the amplifier saturated at its limit), the armature voltage
//!   follows the command with a first-order lag (`actuator_lag`, the armature's `L/R`), and the
//!   force on the cart is `K_g K_t / (R_m r) V - K_g^2 K_t K_m / (R_m r^2) x_dot` (the back EMF
//!   brakes a moving cart); the rotor's inertia adds `K_g^2 J_m / r^2` to the cart's inertia.
//! - **One step of control delay** (`delay_steps`): the action chosen now is applied during the
//!   next step (nothing is applied during the first).
//! - **Encoders**: the observed cart position and pole angle are the true ones plus Gaussian
//!   noise (`x_noise`, `theta_noise`, 0 by default) rounded to the encoders' resolution
//!   (`x_resolution`, `theta_resolution`), and the observed velocities are their differences
//!   over one step, as a rig without tachometers estimates them.
//! - **A finer integrator**: `substeps` semi-implicit Euler steps per control step.
//!
//! With no friction, no motor (a force of `force_per_volt * voltage` and no back EMF), no lag,
//! delay, noise or quantisation, a uniform rod, one Euler substep and exact velocities, a step
//! is Gymnasium's CartPole step to rounding (tested).
//!
//! ## Parameters (defaults)
//! Quanser's IP02 cart with its long single pendulum: the pendulum's mass 0.230 kg, pivot to
//! centre of mass 0.3302 m, inertia about the centre of mass 7.88e-3 kg m^2 and pivot damping
//! 0.0024 N m s/rad, and g = 9.81 (Quanser, "IP01 and IP02 Single Inverted Pendulum User
//! Manual", document 511, table 6); the cart's mass 0.57 kg, armature resistance 2.6 ohm, gear
//! ratio 3.71, motor pinion radius 6.35 mm and equivalent viscous damping 4.3 N s/m (the IP02
//! servo cart's parameters as tabulated by Hindawi's Mathematical Problems in Engineering
//! 2021, article 7411673, table 1, with motor and gear efficiencies 1); the motor's torque and
//! back-EMF constants 7.68e-3, rotor inertia 3.90e-7 kg m^2, armature inductance 0.18 mH and
//! nominal voltage 6 V (Quanser's SRV02 User Manual, table 3.1, for the same family of
//! motors); encoders of 4096 counts a revolution (that table's encoder), on the pendulum's axis
//! and, an assumption where no source was at hand, on a pinion of the motor pinion's radius for
//! the cart. The cart's Coulomb friction and the sensors' noise are 0 unless set.

use serde::{Deserialize, Serialize};

use super::cartpole::{Integrator, sample_start, sample_start_between};
use super::{
    CartLayout, Dynamics, ParamsError, Push, Sketch, Success, cart_and_pole, check_non_negative,
    check_positive, check_time_step,
};
use crate::rng::{self, Rng};

/// `[x, x_dot, theta, theta_dot, voltage, pending, x_measured, x_dot_measured,
/// theta_measured, theta_dot_measured]`: the true state, the armature voltage, the action
/// waiting out the delay (-1 for none), and what the sensors last reported.
pub type State = [f64; 10];

/// No action waiting (the first step of a delayed episode).
const NO_ACTION: f64 = -1.0;

/// The rig's parameters; the default is Quanser's IP02 with its long pendulum.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Gravitational acceleration (m/s^2).
    pub gravity: f64,
    /// Mass of the cart (kg).
    pub masscart: f64,
    /// Mass of the pole (kg).
    pub masspole: f64,
    /// From the pivot to the pole's centre of mass (m).
    pub length: f64,
    /// The pole's moment of inertia about its centre of mass (kg m^2; a uniform rod of half
    /// length `l` has `m l^2 / 3`).
    pub pole_inertia: f64,
    /// Viscous friction at the pivot (N m s/rad): Florian's `mu_p`.
    pub pole_friction: f64,
    /// Coulomb friction of the cart on the track: Florian's `mu_c`.
    pub cart_friction: f64,
    /// Viscous damping of the cart (N s/m).
    pub cart_damping: f64,
    /// The motor's rotor inertia (kg m^2).
    pub motor_inertia: f64,
    /// The gearbox's ratio.
    pub gear_ratio: f64,
    /// The motor pinion's radius (m).
    pub pinion_radius: f64,
    /// The motor's torque constant (N m/A).
    pub torque_constant: f64,
    /// The motor's back-EMF constant (V s/rad).
    pub back_emf_constant: f64,
    /// The armature's resistance (ohm).
    pub armature_resistance: f64,
    /// The voltage each action commands, `-voltage` (0) or `+voltage` (1) (V).
    pub voltage: f64,
    /// The time constant of the armature voltage's first-order lag behind the command (s; 0
    /// for none).
    pub actuator_lag: f64,
    /// Steps between choosing an action and applying it (0 or 1).
    pub delay_steps: u32,
    /// The cart encoder's resolution (m per count; 0 for exact).
    pub x_resolution: f64,
    /// The pendulum encoder's resolution (rad per count; 0 for exact).
    pub theta_resolution: f64,
    /// Standard deviation of the noise on the measured position (m) ...
    pub x_noise: f64,
    /// ... and angle (rad), before they are rounded to counts.
    pub theta_noise: f64,
    /// Observe velocities as differences of the measured positions over one step (a rig
    /// without tachometers); `false` observes the true velocities.
    pub velocity_from_encoders: bool,
    /// Seconds between control steps.
    pub tau: f64,
    /// Integration steps per control step.
    pub substeps: u32,
    /// How each substep integrates.
    pub integrator: Integrator,
    /// The episode terminates when `|theta|` exceeds this (rad).
    pub theta_threshold_radians: f64,
    /// The episode terminates when `|x|` exceeds this (m).
    pub x_threshold: f64,
    /// The episode is truncated after this many steps.
    pub max_episode_steps: Option<u32>,
}

impl Default for Params {
    fn default() -> Self {
        let counts = 4096.0;
        Params {
            gravity: 9.81,
            masscart: 0.57,
            masspole: 0.230,
            length: 0.3302,
            pole_inertia: 7.88e-3,
            pole_friction: 0.0024,
            cart_friction: 0.0,
            cart_damping: 4.3,
            motor_inertia: 3.90e-7,
            gear_ratio: 3.71,
            pinion_radius: 6.35e-3,
            torque_constant: 7.68e-3,
            back_emf_constant: 7.68e-3,
            armature_resistance: 2.6,
            voltage: 6.0,
            actuator_lag: 0.18e-3 / 2.6,
            delay_steps: 1,
            x_resolution: 2.0 * std::f64::consts::PI * 6.35e-3 / counts,
            theta_resolution: 2.0 * std::f64::consts::PI / counts,
            x_noise: 0.0,
            theta_noise: 0.0,
            velocity_from_encoders: true,
            tau: 0.02,
            substeps: 10,
            integrator: Integrator::SemiImplicitEuler,
            theta_threshold_radians: 12.0 * 2.0 * std::f64::consts::PI / 360.0,
            x_threshold: 2.4,
            max_episode_steps: Some(500),
        }
    }
}

/// `sgn(v)`, 0 at 0.
fn sign(v: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

impl Params {
    /// The cart's inertia with the rotor's reflected through gearbox and pinion (kg).
    pub fn cart_inertia(&self) -> f64 {
        self.masscart
            + self.gear_ratio * self.gear_ratio * self.motor_inertia
                / (self.pinion_radius * self.pinion_radius)
    }

    /// Newtons on a cart at rest per volt of armature voltage.
    pub fn force_per_volt(&self) -> f64 {
        self.gear_ratio * self.torque_constant / (self.armature_resistance * self.pinion_radius)
    }

    /// Newtons per m/s that the back EMF brakes the cart by.
    pub fn back_emf_damping(&self) -> f64 {
        self.gear_ratio * self.gear_ratio * self.torque_constant * self.back_emf_constant
            / (self.armature_resistance * self.pinion_radius * self.pinion_radius)
    }

    /// The cart's and the pole's accelerations and the track's normal force on the cart,
    /// `(x_ddot, theta_ddot, N_c)`, in `[x, x_dot, theta, theta_dot]` with `force` on the cart
    /// (Florian's equations (21)-(23), with a pole of any inertia).
    pub fn accelerations(&self, s: &[f64; 4], force: f64) -> (f64, f64, f64) {
        let [_, x_dot, theta, theta_dot] = *s;
        let (m, l, g) = (self.masspole, self.length, self.gravity);
        let inertia = self.cart_inertia() + m;
        let weight = self.masscart + m;
        let pivot = self.pole_inertia + m * l * l;
        let mu = self.cart_friction;
        let (sin, cos) = theta.sin_cos();
        let mut normal_sign = 1.0;
        // With N_c's sign assumed (0: no Coulomb friction).
        let solve = |normal_sign: f64| {
            let sg = mu * normal_sign * sign(x_dot);
            let p = force + m * l * theta_dot * theta_dot * (sin + sg * cos) - sg * weight * g;
            let theta_acc =
                (m * g * l * sin - m * l * cos * p / inertia - self.pole_friction * theta_dot)
                    / (pivot - m * m * l * l * cos * (cos - sg * sin) / inertia);
            let x_acc = (p - m * l * theta_acc * (cos - sg * sin)) / inertia;
            let normal = weight * g - m * l * (theta_acc * sin + theta_dot * theta_dot * cos);
            (x_acc, theta_acc, normal)
        };
        let mut r = solve(normal_sign);
        if mu != 0.0 && sign(r.2) != normal_sign && r.2 != 0.0 {
            normal_sign = sign(r.2);
            r = solve(normal_sign);
            if sign(r.2) != normal_sign && r.2 != 0.0 {
                // Neither sign of N_c is consistent: Coulomb friction this large at this angle
                // has no solution (Painleve's paradox). The instant is taken without the
                // cart's Coulomb friction, whose solution always exists.
                r = solve(0.0);
            }
        }
        r
    }

    /// The armature voltage an applied action commands (none: 0).
    fn command(&self, applied: f64) -> f64 {
        if applied < 0.0 {
            0.0
        } else {
            (2.0 * applied - 1.0) * self.voltage
        }
    }

    /// A measured position: `value` plus noise of `std` drawn from `rng` (none when 0), rounded
    /// to counts of `resolution` (exact when 0).
    pub fn measure(value: f64, std: f64, resolution: f64, rng: &mut Rng) -> f64 {
        let noisy = if std > 0.0 {
            value + std * rng::standard_normal(rng)
        } else {
            value
        };
        if resolution > 0.0 {
            (noisy / resolution).round() * resolution
        } else {
            noisy
        }
    }

    /// The state with its sensors' readings taken of its true state; the previous readings
    /// give the velocities.
    fn read_sensors(&self, mut s: State, previous: Option<(f64, f64)>, rng: &mut Rng) -> State {
        let x = Self::measure(s[0], self.x_noise, self.x_resolution, rng);
        let theta = Self::measure(s[2], self.theta_noise, self.theta_resolution, rng);
        let (x_dot, theta_dot) = if self.velocity_from_encoders {
            previous.map_or((0.0, 0.0), |(px, pt)| {
                ((x - px) / self.tau, (theta - pt) / self.tau)
            })
        } else {
            (s[1], s[3])
        };
        s[6..].copy_from_slice(&[x, x_dot, theta, theta_dot]);
        s
    }

    /// One control step with `action` chosen (0 left, 1 right) and `push` N added on the cart.
    pub fn advance(&self, state: &State, action: usize, push: f64, rng: &mut Rng) -> State {
        let (applied, pending) = if self.delay_steps == 0 {
            (action as f64, NO_ACTION)
        } else {
            (state[5], action as f64)
        };
        let (s, voltage) = self.integrate(
            [state[0], state[1], state[2], state[3]],
            state[4],
            self.command(applied),
            push,
        );
        let next = [s[0], s[1], s[2], s[3], voltage, pending, 0.0, 0.0, 0.0, 0.0];
        self.read_sensors(next, Some((state[6], state[8])), rng)
    }

    /// The plant over one control step, without delay or sensors: `substeps` integration steps
    /// from `[x, x_dot, theta, theta_dot]` with the armature voltage starting at `voltage` and
    /// following `command` (V) through the actuator's lag, and `push` N on the cart. Returns the
    /// new state and armature voltage. Every simulation of the rig (the task, the emulator,
    /// identification) steps through this.
    pub fn integrate(
        &self,
        mut s: [f64; 4],
        mut voltage: f64,
        command: f64,
        push: f64,
    ) -> ([f64; 4], f64) {
        let h = self.tau / f64::from(self.substeps);
        let decay = self.lag_decay();
        let (gain, damping) = (
            self.force_per_volt(),
            self.back_emf_damping() + self.cart_damping,
        );
        for _ in 0..self.substeps {
            voltage = command + (voltage - command) * decay;
            let force = gain * voltage - damping * s[1] + push;
            let (x_acc, theta_acc, _) = self.accelerations(&s, force);
            let [x, x_dot, theta, theta_dot] = s;
            s = match self.integrator {
                Integrator::Euler => [
                    x + h * x_dot,
                    x_dot + h * x_acc,
                    theta + h * theta_dot,
                    theta_dot + h * theta_acc,
                ],
                Integrator::SemiImplicitEuler => {
                    let x_dot = x_dot + h * x_acc;
                    let theta_dot = theta_dot + h * theta_acc;
                    [x + h * x_dot, x_dot, theta + h * theta_dot, theta_dot]
                }
            };
        }
        (s, voltage)
    }

    /// The factor by which the armature voltage's distance from its command shrinks over one
    /// substep (0 without lag).
    pub fn lag_decay(&self) -> f64 {
        if self.actuator_lag > 0.0 {
            (-self.tau / f64::from(self.substeps) / self.actuator_lag).exp()
        } else {
            0.0
        }
    }

    fn started(&self, start: [f64; 4], rng: &mut Rng) -> State {
        let s = [
            start[0], start[1], start[2], start[3], 0.0, NO_ACTION, 0.0, 0.0, 0.0, 0.0,
        ];
        self.read_sensors(s, None, rng)
    }
}

impl Dynamics for Params {
    type State = State;
    const NAME: &'static str = "cartpole-physical";
    const REFERENCE: &'static str = "Florian (2007) cart-pole with friction, a DC motor, a delay and encoders, on Quanser IP02 parameters";
    const OBS: usize = 4;
    const OBS_NAMES: &'static [&'static str] = &["x", "x_dot", "theta", "theta_dot"];
    const ACTION_NAMES: &'static [&'static str] = &["push left", "push right"];
    const REWARD_THRESHOLD: Option<f64> = Some(475.0);
    const OBS_NOISE_REFERENCE: &'static [f64] =
        <super::cartpole::Params as Dynamics>::OBS_NOISE_REFERENCE;
    const PUSH: Push = <super::cartpole::Params as Dynamics>::PUSH;
    const TUNABLE: &'static [&'static str] = &[
        "masscart",
        "masspole",
        "length",
        "voltage",
        "cart_friction",
        "pole_friction",
        "gravity",
    ];
    const SUCCESS: Success = Success::ReachingTheLimit;
    const OBS_RANGES: &'static [(f64, f64)] = <super::cartpole::Params as Dynamics>::OBS_RANGES;
    const REFERENCE_OBS: &'static [f64] = &[0.0, 0.0, 0.0, 0.0];
    const PLOT_AXES: (usize, usize) = (2, 3);

    fn validate(&self) -> Result<(), ParamsError> {
        check_positive(&[
            ("gravity", self.gravity),
            ("masscart", self.masscart),
            ("masspole", self.masspole),
            ("length", self.length),
            ("pole_inertia", self.pole_inertia),
            ("gear_ratio", self.gear_ratio),
            ("pinion_radius", self.pinion_radius),
            ("torque_constant", self.torque_constant),
            ("armature_resistance", self.armature_resistance),
            ("voltage", self.voltage),
            ("tau", self.tau),
            ("theta_threshold_radians", self.theta_threshold_radians),
            ("x_threshold", self.x_threshold),
        ])?;
        check_time_step(self.tau)?;
        check_non_negative(&[
            ("pole_friction", self.pole_friction),
            ("cart_friction", self.cart_friction),
            ("cart_damping", self.cart_damping),
            ("motor_inertia", self.motor_inertia),
            ("back_emf_constant", self.back_emf_constant),
            ("actuator_lag", self.actuator_lag),
            ("x_resolution", self.x_resolution),
            ("theta_resolution", self.theta_resolution),
            ("x_noise", self.x_noise),
            ("theta_noise", self.theta_noise),
        ])?;
        if self.delay_steps > 1 {
            return Err(ParamsError::Range {
                name: "delay_steps",
                value: f64::from(self.delay_steps),
                reason: "the model delays by 0 or 1 step",
            });
        }
        if !(1..=1000).contains(&self.substeps) {
            return Err(ParamsError::Range {
                name: "substeps",
                value: f64::from(self.substeps),
                reason: "integrate with 1 to 1000 substeps a step",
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
        self.tau
    }

    const START_BOUNDS: Option<(f64, f64)> = Some((-0.05, 0.05));

    /// CartPole's start draw (the same start states for the same seed), then the sensors'
    /// first readings (their noise drawn after it).
    fn start(&self, rng: &mut Rng) -> State {
        let start = sample_start(rng);
        self.started(start, rng)
    }

    fn start_between(&self, rng: &mut Rng, low: f64, high: f64) -> State {
        let start = sample_start_between(rng, low, high);
        self.started(start, rng)
    }

    #[inline]
    fn step(&self, state: &State, action: usize, push: f64, rng: &mut Rng) -> State {
        self.advance(state, action, push, rng)
    }

    #[inline]
    fn is_terminal(&self, s: &State) -> bool {
        s[0] < -self.x_threshold
            || s[0] > self.x_threshold
            || s[2] < -self.theta_threshold_radians
            || s[2] > self.theta_threshold_radians
    }

    #[inline]
    fn reward(&self, _: &State, _: bool) -> f64 {
        1.0
    }

    #[inline]
    fn observe_f64(&self, s: &State, out: &mut [f64]) {
        out.copy_from_slice(&s[6..]);
    }

    fn sketch(&self, state: &State) -> Sketch {
        let (x, theta) = (state[0], state[2]);
        // The pole drawn from its pivot past its centre of mass to twice that distance.
        let pole = 2.0 * self.length;
        let caption = format!(
            "x {x:+.3} m   theta {:+.2} deg   motor {:+.1} V",
            theta.to_degrees(),
            state[4]
        );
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tasks::cartpole;

    /// The physical model with everything that makes it physical switched off.
    fn ideal() -> Params {
        let c = cartpole::Params::default();
        Params {
            gravity: c.gravity,
            masscart: c.masscart,
            masspole: c.masspole,
            length: c.length,
            pole_inertia: c.masspole * c.length * c.length / 3.0,
            pole_friction: 0.0,
            cart_friction: 0.0,
            cart_damping: 0.0,
            motor_inertia: 0.0,
            gear_ratio: 1.0,
            pinion_radius: 1.0,
            torque_constant: 1.0,
            back_emf_constant: 0.0,
            armature_resistance: 1.0,
            voltage: c.force_mag,
            actuator_lag: 0.0,
            delay_steps: 0,
            x_resolution: 0.0,
            theta_resolution: 0.0,
            x_noise: 0.0,
            theta_noise: 0.0,
            velocity_from_encoders: false,
            tau: c.tau,
            substeps: 1,
            integrator: Integrator::Euler,
            ..Params::default()
        }
    }

    #[test]
    fn without_friction_motor_lag_delay_or_sensors_a_step_is_cartpoles() {
        let (p, c) = (ideal(), cartpole::Params::default());
        p.validate().unwrap();
        let mut rng = rng::seeded(9);
        for _ in 0..1000 {
            let s: [f64; 4] = std::array::from_fn(|i| {
                rng::uniform(&mut rng, -1.0, 1.0) * [2.0, 2.0, 0.2, 2.0][i]
            });
            let action = rng::below(&mut rng, 2);
            let physical = p.advance(&p.started(s, &mut rng), action, 0.0, &mut rng);
            let gym = cartpole::step(&c, &s, cartpole::Action::from_index(action));
            for i in 0..4 {
                assert!(
                    (physical[i] - gym[i]).abs() <= 1e-12 * (1.0 + gym[i].abs()),
                    "{i}: {physical:?} vs {gym:?}"
                );
                assert_eq!(
                    physical[6 + i],
                    physical[i],
                    "the sensors read the true state"
                );
            }
        }
    }

    #[test]
    fn the_start_is_cartpoles_and_the_sensors_read_counts() {
        let p = Params::default();
        let s = p.start(&mut rng::seeded(0));
        assert_eq!(s[..4], cartpole::sample_start(&mut rng::seeded(0)));
        let counts = s[8] / p.theta_resolution;
        assert!((counts - counts.round()).abs() < 1e-9, "{counts} counts");
        assert!((s[8] - s[2]).abs() <= p.theta_resolution / 2.0);
        assert_eq!(
            (s[7], s[9]),
            (0.0, 0.0),
            "no velocity before a second reading"
        );
        assert_eq!(s[5], NO_ACTION);
    }

    #[test]
    fn the_delay_applies_each_action_one_step_late() {
        let p = Params::default();
        let mut rng = rng::seeded(1);
        let s0 = p.started([0.0; 4], &mut rng);
        // First step: nothing applied yet, so the pole, upright at rest, stays put.
        let s1 = p.advance(&s0, 1, 0.0, &mut rng);
        assert_eq!(s1[..4], [0.0; 4]);
        assert_eq!(s1[5], 1.0);
        // Second: the right push chosen before moves the cart right.
        let s2 = p.advance(&s1, 0, 0.0, &mut rng);
        assert!(s2[1] > 0.0, "{s2:?}");
        assert!(
            (s2[4] - p.voltage).abs() < 1e-9,
            "the lag is far shorter than a step"
        );
    }

    #[test]
    fn the_motor_brakes_a_moving_cart_and_friction_opposes_motion() {
        let p = Params::default();
        let (a, _, _) = p.accelerations(
            &[0.0, 1.0, 0.0, 0.0],
            -p.back_emf_damping() - p.cart_damping,
        );
        assert!(a < 0.0);
        let rough = Params {
            cart_friction: 0.1,
            ..p
        };
        let (smooth, _, _) = p.accelerations(&[0.0, 1.0, 0.0, 0.0], 0.0);
        let (slowed, _, normal) = rough.accelerations(&[0.0, 1.0, 0.0, 0.0], 0.0);
        assert!(slowed < smooth && normal > 0.0);
        // The IP02 at 6 V: about 10.3 N at rest, close to CartPole-v1's 10 N.
        assert!(
            (p.force_per_volt() * p.voltage - 10.35).abs() < 0.01,
            "{}",
            p.force_per_volt() * p.voltage
        );
    }
}
