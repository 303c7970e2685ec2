//! The classical controllers a control course teaches first, as policies: LQR on the linearised
//! cart-pole, and for the swing-up the energy-based swing-up of Astrom and Furuta (2000) with a
//! switch to LQR near the top.
//!
//! ## Linearisation
//! A task's step is a map `s' = f(s, F)` of the state `s = [x, x_dot, theta, theta_dot]` and the
//! force `F` on the cart. The controllers linearise the task's own step, exactly as it runs
//! (Gymnasium's Euler or semi-implicit Euler at `tau`, the swing-up's friction and `dt`), around
//! the upright pole at rest in the middle with no force: `A = df/ds`, `B = df/dF` by central
//! differences of the step with a step of `1e-6` (the analytic Jacobian of CartPole's Euler step,
//! `I + tau * A_c`, agrees to 1e-8; `tests` below check it). So the gains follow the task's
//! parameters: a longer pole gives other gains.
//!
//! ## LQR
//! The discrete-time LQR gain `K = (R + B'PB)^-1 B'PA` from the solution `P` of the discrete
//! algebraic Riccati equation `P = Q + A'PA - A'PB (R + B'PB)^-1 B'PA`, found by iterating it
//! from `P = Q` in its symmetric form `P = Q + K'RK + (A - BK)'P(A - BK)` until it moves by
//! less than 1e-10 (relative). The cost matrices are
//! `Q = diag(q)` with `q = [1, 1, 10, 1]` (the pole's angle weighted ten times) and `R = r = 0.1`
//! unless a controller file gives others. The control is `u = -K s`; the tasks take a discrete
//! action, so the controller takes the action whose force is nearest `u` (CartPole: the sign of
//! `u`; the swing-up: -force_mag, 0 or +force_mag).
//!
//! ## Energy-based swing-up
//! With the pole's energy about its pivot `E = J theta_dot^2 / 2 + m g l (cos theta - 1)` (zero
//! upright at rest, `J = 4 m l^2 / 3` for the swing-up's uniform pole of half-length `l`), a
//! force on the cart changes `E` at a rate proportional to `F theta_dot cos theta`; the controller
//! pushes with full force in the direction `sign(theta_dot cos theta)` while `E` is below its
//! target (0) and not at all above it, and hands over to LQR once the pole is within
//! `switch_angle` (0.4 rad) of upright. While it swings, a cart whose position `lookahead` (0.6)
//! seconds ahead at its speed is beyond `track_guard` (0.45) of the half-track is pushed back
//! toward the middle first. These three were chosen by hand on the 50 episodes from seed
//! 1,000,000; the docs report the controller on others.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::eval::Policy;
use crate::store::{CheckpointError, FORMAT_VERSION, check_format, parse_model_json};
use crate::tasks::{Dynamics, Task};

/// The `format` of a controller file.
pub const CONTROLLER_FORMAT: &str = "cartpole-rl/controller";

/// A controller file: which controller, and the task it is designed for (the gains come from
/// its parameters). Like a saved model it names its task, so it plays wherever a model does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerFile {
    pub format: String,
    pub format_version: u32,
    pub controller: ControllerSpec,
    /// How it acts: the discrete action nearest the force it wants (the default), or, on a
    /// task with a continuous action, that force itself, clipped into the action's bounds.
    #[serde(default)]
    pub action: ControllerAction,
    /// The task the controller is designed for, as a config's `[env]` table.
    pub env: Task,
}

/// How a controller acts ([`ControllerFile::action`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerAction {
    /// The task's discrete action nearest the force it wants.
    #[default]
    Discrete,
    /// The task's continuous action.
    Continuous,
}

impl ControllerFile {
    /// Reads a controller file (or a shipped one) and builds its controller.
    pub fn load(path: &Path) -> Result<Controller, CheckpointError> {
        let bytes = crate::store::shipped::read(path).map_err(|source| CheckpointError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let value = parse_model_json(&bytes, path)?;
        check_format(path, &value, CONTROLLER_FORMAT)?;
        let corrupt = |reason: String| CheckpointError::Corrupt {
            path: path.to_path_buf(),
            reason,
        };
        let file: ControllerFile =
            serde_json::from_value(value).map_err(|e| corrupt(e.to_string()))?;
        file.env
            .validate()
            .map_err(|e| corrupt(format!("its task is not valid: {e}")))?;
        Controller::new(file.controller, &file.env)
            .and_then(|c| c.acting(file.action))
            .map_err(|e| corrupt(e.to_string()))
    }

    /// A file of `controller` for `task`.
    pub fn new(controller: ControllerSpec, task: Task) -> ControllerFile {
        ControllerFile {
            format: CONTROLLER_FORMAT.to_string(),
            format_version: FORMAT_VERSION,
            controller,
            action: ControllerAction::Discrete,
            env: task,
        }
    }
}

/// Which controller, with its settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ControllerSpec {
    /// LQR on the linearised task (CartPole, the swing-up near the top).
    Lqr {
        #[serde(default = "default_q")]
        q: [f64; 4],
        #[serde(default = "default_r")]
        r: f64,
    },
    /// The energy-based swing-up with LQR near the top (the swing-up).
    EnergySwingup {
        #[serde(default = "default_q")]
        q: [f64; 4],
        #[serde(default = "default_r")]
        r: f64,
        /// Within this angle of upright (rad), LQR balances.
        #[serde(default = "default_switch")]
        switch_angle: f64,
        /// While swinging, a cart whose position `lookahead` seconds ahead (at its speed) is
        /// beyond this share of the half-track is pushed back toward the middle.
        #[serde(default = "default_guard")]
        track_guard: f64,
        #[serde(default = "default_lookahead")]
        lookahead: f64,
    },
    /// The pendulum's energy-based swing-up with LQR near the top (Pendulum-v1).
    EnergyPendulum {
        /// LQR's state costs on the angle and its speed: by default the task's own reward's
        /// (1 and 0.1).
        #[serde(default = "default_pendulum_q")]
        q: [f64; 2],
        /// LQR's torque cost: by default the reward's 0.001.
        #[serde(default = "default_pendulum_r")]
        r: f64,
        /// Within this angle of upright (rad), LQR balances.
        #[serde(default = "default_pendulum_switch")]
        switch_angle: f64,
    },
}

impl ControllerSpec {
    /// Pendulum's energy-based swing-up with its defaults, as `models/energy-pendulum.json`
    /// has it.
    pub fn energy_pendulum() -> ControllerSpec {
        ControllerSpec::EnergyPendulum {
            q: default_pendulum_q(),
            r: default_pendulum_r(),
            switch_angle: default_pendulum_switch(),
        }
    }
}

fn default_pendulum_q() -> [f64; 2] {
    [1.0, 0.1]
}

fn default_pendulum_r() -> f64 {
    0.001
}

fn default_pendulum_switch() -> f64 {
    0.5
}

fn default_q() -> [f64; 4] {
    [1.0, 1.0, 10.0, 1.0]
}

fn default_r() -> f64 {
    0.1
}

fn default_switch() -> f64 {
    0.4
}

fn default_guard() -> f64 {
    0.45
}

fn default_lookahead() -> f64 {
    0.6
}

/// A controller that cannot be built for a task.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    #[error(
        "the {controller} controller works on {works_on}, not {task}; write a controller file of one of those"
    )]
    Task {
        controller: &'static str,
        works_on: &'static str,
        task: &'static str,
    },
    #[error(
        "the cost matrices must be positive: every q at least 0 and r above 0 (got q {q:?}, r {r})"
    )]
    Costs { q: Vec<f64>, r: f64 },
    #[error(
        "the controller acts with a continuous action, but {task} has discrete actions only; drop `action = \"continuous\"` from the controller file"
    )]
    NotContinuous { task: &'static str },
    #[error(
        "the Riccati iteration did not settle for this task and these costs; is the linearised task controllable?"
    )]
    NoSolution,
}

type Mat<const N: usize> = [[f64; N]; N];

/// `A = df/ds` and `B = df/du` of a step `f(s, u)` at `s = 0`, `u = 0` by central differences
/// with a step of `1e-6`.
fn jacobians<const N: usize>(step: impl Fn([f64; N], f64) -> [f64; N]) -> (Mat<N>, [f64; N]) {
    let h = 1e-6;
    let central = |plus: ([f64; N], f64), minus: ([f64; N], f64)| -> [f64; N] {
        let (fp, fm) = (step(plus.0, plus.1), step(minus.0, minus.1));
        std::array::from_fn(|i| (fp[i] - fm[i]) / (2.0 * h))
    };
    let columns: [[f64; N]; N] = std::array::from_fn(|j| {
        let mut plus = [0.0; N];
        plus[j] = h;
        central((plus, 0.0), (plus.map(|v| -v), 0.0))
    });
    let a = std::array::from_fn(|i| std::array::from_fn(|j| columns[j][i]));
    let b = central(([0.0; N], h), ([0.0; N], -h));
    (a, b)
}

/// The pendulum's step linearised around upright at rest: its state `[theta, theta_dot]` and
/// the torque (as a push, which the task adds in float64).
pub fn linearise_pendulum(p: &crate::tasks::pendulum::Params) -> (Mat<2>, [f64; 2]) {
    jacobians(|s: [f64; 2], u| {
        let next = p.step(&[s[0], s[1], 0.0], 1, u, &mut crate::rng::seeded(0));
        [next[0], next[1]]
    })
}

/// The linearised step around the upright pole at rest, `A` and `B`, of a cart-pole task
/// (`None` for the others).
pub fn linearise(task: &Task) -> Option<(Mat<4>, [f64; 4])> {
    // The step with a force of `f` N on the cart, from the action and push that give it.
    let step: Box<dyn Fn([f64; 4], f64) -> [f64; 4]> = match task {
        Task::CartPole(p) => {
            Box::new(|s, f| p.step(&s, 0, p.force_mag + f, &mut crate::rng::seeded(0)))
        }
        Task::CartPoleSwingUp(p) => Box::new(|s, f| p.step(&s, 1, f, &mut crate::rng::seeded(0))),
        _ => return None,
    };
    Some(jacobians(step))
}

/// The discrete-time LQR gain of `(A, B)` with costs `diag(q)` and `r`.
pub fn lqr_gain<const N: usize>(
    a: &Mat<N>,
    b: &[f64; N],
    q: &[f64; N],
    r: f64,
) -> Result<[f64; N], ControlError> {
    if !(r > 0.0 && q.iter().all(|&v| v >= 0.0 && v.is_finite()) && r.is_finite()) {
        return Err(ControlError::Costs { q: q.to_vec(), r });
    }
    let mut p: Mat<N> = [[0.0; N]; N];
    for i in 0..N {
        p[i][i] = q[i];
    }
    let gain = |p: &Mat<N>| -> [f64; N] {
        // pb = P B, s = R + B'PB, K = (B'PA) / s.
        let pb: [f64; N] = std::array::from_fn(|i| (0..N).map(|k| p[i][k] * b[k]).sum());
        let s = r + (0..N).map(|i| b[i] * pb[i]).sum::<f64>();
        std::array::from_fn(|j| (0..N).map(|i| pb[i] * a[i][j]).sum::<f64>() / s)
    };
    for _ in 0..100_000 {
        let k = gain(&p);
        // P' = Q + K'RK + (A - BK)'P(A - BK), the form that keeps P symmetric and the
        // iteration stable.
        let closed: Mat<N> =
            std::array::from_fn(|i| std::array::from_fn(|j| a[i][j] - b[i] * k[j]));
        let pc: Mat<N> = std::array::from_fn(|i| {
            std::array::from_fn(|j| (0..N).map(|m| p[i][m] * closed[m][j]).sum())
        });
        let raw: Mat<N> = std::array::from_fn(|i| {
            std::array::from_fn(|j| {
                (0..N).map(|m| closed[m][i] * pc[m][j]).sum::<f64>() + r * k[i] * k[j]
            })
        });
        // Symmetric by construction, and kept so against rounding.
        let next: Mat<N> = std::array::from_fn(|i| {
            std::array::from_fn(|j| 0.5 * (raw[i][j] + raw[j][i]) + if i == j { q[i] } else { 0.0 })
        });
        let scale = next.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        let moved = (0..N * N).fold(0.0f64, |m, n| {
            m.max((next[n / N][n % N] - p[n / N][n % N]).abs())
        });
        if !scale.is_finite() {
            return Err(ControlError::NoSolution);
        }
        p = next;
        if moved <= 1e-10 * scale.max(1.0) {
            return Ok(gain(&p));
        }
    }
    Err(ControlError::NoSolution)
}

/// A controller built for its task, ready to act.
#[derive(Debug, Clone)]
pub struct Controller {
    pub spec: ControllerSpec,
    /// The task it was designed for.
    pub task: Task,
    /// The LQR gain (four values on a cart-pole, two on the pendulum).
    pub gain: Vec<f64>,
    /// The forces (or torques) of the task's actions, by index.
    forces: Vec<f64>,
    /// The swing-up's pole: `m g l` and `J`, the switch angle, the track guard and lookahead.
    swing: Option<(f64, f64, f64, f64, f64)>,
    /// The pendulum: `m g l / 2` and `J`, the switch angle.
    pendulum: Option<(f64, f64, f64)>,
    /// Half the track.
    x_threshold: f64,
    /// The continuous action's bounds and the force of one unit of it, when it acts with it.
    continuous: Option<((f32, f32), f64)>,
}

impl Controller {
    /// Builds `spec` for `task`: linearises it and solves for the gain. It acts with the
    /// task's discrete actions until [`Controller::acting`] says otherwise.
    pub fn new(spec: ControllerSpec, task: &Task) -> Result<Controller, ControlError> {
        let refused = |controller, works_on| ControlError::Task {
            controller,
            works_on,
            task: task.name(),
        };
        let mut controller = Controller {
            spec: spec.clone(),
            task: *task,
            gain: Vec::new(),
            forces: Vec::new(),
            swing: None,
            pendulum: None,
            x_threshold: 0.0,
            continuous: None,
        };
        match (&spec, task) {
            (ControllerSpec::Lqr { q, r }, Task::CartPole(_) | Task::CartPoleSwingUp(_)) => {
                controller.cart_pole(task, q, *r)?;
            }
            (
                ControllerSpec::EnergySwingup {
                    q,
                    r,
                    switch_angle,
                    track_guard,
                    lookahead,
                },
                Task::CartPoleSwingUp(p),
            ) => {
                let (m, l) = (p.pole_mass, p.pole_length);
                let pole = (m * p.gravity * l, 4.0 * m * l * l / 3.0);
                controller.swing = Some((pole.0, pole.1, *switch_angle, *track_guard, *lookahead));
                controller.cart_pole(task, q, *r)?;
            }
            (ControllerSpec::EnergyPendulum { q, r, switch_angle }, Task::Pendulum(p)) => {
                let (a, b) = linearise_pendulum(p);
                controller.gain = lqr_gain(&a, &b, q, *r)?.to_vec();
                // Gymnasium's pendulum is a uniform rod about its end: J = m l^2 / 3, its
                // centre of mass at l / 2.
                controller.pendulum =
                    Some((p.m * p.g * p.l / 2.0, p.m * p.l * p.l / 3.0, *switch_angle));
                controller.forces = vec![-p.max_torque, 0.0, p.max_torque];
            }
            (ControllerSpec::Lqr { .. }, _) => {
                return Err(refused("lqr", "cartpole and cartpole-swingup"));
            }
            (ControllerSpec::EnergySwingup { .. }, _) => {
                return Err(refused("energy-swingup", "cartpole-swingup"));
            }
            (ControllerSpec::EnergyPendulum { .. }, _) => {
                return Err(refused("energy-pendulum", "pendulum"));
            }
        }
        Ok(controller)
    }

    /// A cart-pole's LQR gain, action forces and track.
    fn cart_pole(&mut self, task: &Task, q: &[f64; 4], r: f64) -> Result<(), ControlError> {
        let (a, b) = linearise(task).expect("a cart-pole linearises");
        self.gain = lqr_gain(&a, &b, q, r)?.to_vec();
        (self.forces, self.x_threshold) = match task {
            Task::CartPole(p) => (vec![-p.force_mag, p.force_mag], p.x_threshold),
            Task::CartPoleSwingUp(p) => (
                (0..3).map(|i| p.force(i as f32 - 1.0)).collect(),
                p.x_threshold,
            ),
            _ => unreachable!("only cart-poles reach here"),
        };
        Ok(())
    }

    /// The controller acting as `action` says: with the task's continuous action (refused on
    /// a task without one) or its discrete actions.
    pub fn acting(mut self, action: ControllerAction) -> Result<Controller, ControlError> {
        self.continuous = match action {
            ControllerAction::Discrete => None,
            ControllerAction::Continuous => {
                let bounds = self
                    .task
                    .continuous_bounds()
                    .ok_or(ControlError::NotContinuous {
                        task: self.task.name(),
                    })?;
                // The force of one unit of action: the swing-up's force_mag; a torque is itself.
                let unit = match self.task {
                    Task::CartPoleSwingUp(p) => p.force_mag,
                    _ => 1.0,
                };
                Some((bounds, unit))
            }
        };
        Ok(self)
    }

    /// The action whose force is nearest `u` (the first of equals).
    fn nearest(&self, u: f64) -> usize {
        let mut best = 0;
        for (i, f) in self.forces.iter().enumerate() {
            if (f - u).abs() < (self.forces[best] - u).abs() {
                best = i;
            }
        }
        best
    }

    /// The width of the observations it acts on.
    fn width(&self) -> usize {
        self.task.obs_dim()
    }

    /// The force (or torque) the controller wants for observation `obs`.
    pub fn force_of(&self, obs: &[f32]) -> f64 {
        if let Some((mgl, j, switch)) = self.pendulum {
            let (cos, sin, speed) = (f64::from(obs[0]), f64::from(obs[1]), f64::from(obs[2]));
            return self.pendulum_torque(sin.atan2(cos), speed, mgl, j, switch);
        }
        self.force(std::array::from_fn(|i| f64::from(obs[i])))
    }

    /// The pendulum: LQR within the switch angle of upright, else energy pumping, full torque
    /// the way that brings the energy `E = J theta_dot^2 / 2 + m g l / 2 (cos theta - 1)`
    /// toward upright's 0 (`dE/dt = u theta_dot`; at rest it pushes one way to start).
    fn pendulum_torque(&self, theta: f64, speed: f64, mgl: f64, j: f64, switch: f64) -> f64 {
        let most = self.forces[2];
        if theta.abs() < switch {
            let u = -(self.gain[0] * theta + self.gain[1] * speed);
            return u.clamp(-most, most);
        }
        let energy = 0.5 * j * speed * speed + mgl * (theta.cos() - 1.0);
        let way = if speed >= 0.0 { 1.0 } else { -1.0 };
        if energy < 0.0 {
            most * way
        } else {
            -most * way
        }
    }

    /// The force the controller wants in cart-pole state `s`.
    pub fn force(&self, s: [f64; 4]) -> f64 {
        let lqr = || -(0..4).map(|i| self.gain[i] * s[i]).sum::<f64>();
        let Some((mgl, j, switch, guard, lookahead)) = self.swing else {
            return lqr();
        };
        let theta = s[2];
        if theta.abs() < switch {
            return lqr();
        }
        let most = self.forces.iter().fold(0.0f64, |m, f| m.max(f.abs()));
        // Back toward the middle before the end of the track.
        let ahead = s[0] + lookahead * s[1];
        if ahead.abs() > guard * self.x_threshold && s[0] * s[1] > 0.0 {
            return -most * s[0].signum();
        }
        let energy = 0.5 * j * s[3] * s[3] + mgl * (theta.cos() - 1.0);
        if energy < 0.0 {
            most * (s[3] * theta.cos()).signum()
        } else {
            0.0
        }
    }
}

impl Policy for Controller {
    fn act_batch(&mut self, observations: &[f32], actions: &mut [usize]) {
        for (row, a) in observations
            .chunks_exact(self.width())
            .zip(actions.iter_mut())
        {
            *a = self.nearest(self.force_of(row));
        }
    }

    fn continuous(&self) -> Option<(f32, f32)> {
        self.continuous.map(|(bounds, _)| bounds)
    }

    fn act_batch_continuous(
        &mut self,
        observations: &[f32],
        twin: (f32, f32),
        actions: &mut [f32],
    ) {
        let Some(((low, high), unit)) = self.continuous else {
            let mut indices = vec![0usize; actions.len()];
            self.act_batch(observations, &mut indices);
            return crate::eval::twin_values(&indices, twin, actions);
        };
        for (row, a) in observations
            .chunks_exact(self.width())
            .zip(actions.iter_mut())
        {
            *a = ((self.force_of(row) / unit) as f32).clamp(low, high);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cartpoles_linearisation_is_the_analytic_euler_step() {
        let task = Task::named("cartpole").unwrap();
        let Task::CartPole(p) = &task else { panic!() };
        let (a, b) = linearise(&task).unwrap();
        let total = p.masscart + p.masspole;
        let big_l = p.length * (4.0 / 3.0 - p.masspole / total);
        let theta_theta = p.gravity / big_l;
        let theta_f = -1.0 / (total * big_l);
        let ml = p.masspole * p.length / total;
        let expect_a = [
            [1.0, p.tau, 0.0, 0.0],
            [0.0, 1.0, -ml * theta_theta * p.tau, 0.0],
            [0.0, 0.0, 1.0, p.tau],
            [0.0, 0.0, theta_theta * p.tau, 1.0],
        ];
        let expect_b = [
            0.0,
            (1.0 / total - ml * theta_f) * p.tau,
            0.0,
            theta_f * p.tau,
        ];
        for i in 0..4 {
            for j in 0..4 {
                assert!((a[i][j] - expect_a[i][j]).abs() < 1e-8, "A[{i}][{j}]");
            }
            assert!((b[i] - expect_b[i]).abs() < 1e-8, "B[{i}]");
        }
    }

    #[test]
    fn the_gain_solves_the_riccati_equation_and_follows_the_pole() {
        let task = Task::named("cartpole").unwrap();
        let (a, b) = linearise(&task).unwrap();
        let (q, r) = (default_q(), default_r());
        let k = lqr_gain(&a, &b, &q, r).unwrap();
        // The closed loop A - BK is stable: its state shrinks from any start.
        let mut s = [0.1, -0.2, 0.05, 0.1];
        for _ in 0..2000 {
            let u = -(0..4).map(|i| k[i] * s[i]).sum::<f64>();
            s = std::array::from_fn(|i| (0..4).map(|j| a[i][j] * s[j]).sum::<f64>() + b[i] * u);
        }
        assert!(s.iter().all(|v| v.abs() < 1e-6), "{s:?}");
        let longer = task.with_parameter("length", 1.0).unwrap();
        let (a2, b2) = linearise(&longer).unwrap();
        assert_ne!(lqr_gain(&a2, &b2, &q, r).unwrap(), k);
        assert!(matches!(
            lqr_gain(&a, &b, &q, 0.0),
            Err(ControlError::Costs { .. })
        ));
    }

    #[test]
    fn the_shipped_pendulum_controller_is_the_default_one() {
        let bytes = crate::store::shipped::read(Path::new("models/energy-pendulum.json")).unwrap();
        let file: ControllerFile = serde_json::from_slice(&bytes).unwrap();
        assert_eq!(file.controller, ControllerSpec::energy_pendulum());
        assert_eq!(file.action, ControllerAction::Continuous);
    }

    #[test]
    fn a_controller_is_refused_on_a_task_it_cannot_control() {
        let acrobot = Task::named("acrobot").unwrap();
        let spec = ControllerSpec::Lqr {
            q: default_q(),
            r: default_r(),
        };
        let err = Controller::new(spec, &acrobot).unwrap_err().to_string();
        assert!(err.contains("works on cartpole"), "{err}");
        let cartpole = Task::named("cartpole").unwrap();
        let spec = ControllerSpec::EnergySwingup {
            q: default_q(),
            r: default_r(),
            switch_angle: 0.4,
            track_guard: 0.45,
            lookahead: 0.6,
        };
        assert!(Controller::new(spec, &cartpole).is_err());
    }
}
