//! Identifying the physical cart-pole from a rig's logs: the parameter groups its equations can
//! tell apart, fitted by least squares on simulated trajectories.
//!
//! ## What can be told apart
//! In [`physical::Params::accelerations`] the masses, lengths and motor constants enter only as
//! groups, and every force and inertia together only up to one common scale: the motion with
//! every group below and the moving mass multiplied by one factor is the same motion (but for
//! the Coulomb friction's normal force, through the weight on the track, a weak handle). The
//! scale is pinned by the moving mass, from the cart's and the pole's weighed masses and the
//! rotor's datasheet inertia, and these groups are fitted:
//! - `pole_moment`: the pole's mass times its pivot-to-centre-of-mass distance, `m l` (kg m);
//! - `pivot_inertia`: the pole's inertia about the pivot, `I + m l^2` (kg m^2);
//! - `force_gain`: newtons on a cart at rest per volt (N/V);
//! - `viscous`: the cart's viscous damping with the motor's back EMF (N s/m);
//! - `coulomb`: the cart's Coulomb friction coefficient;
//! - `pivot_friction`: viscous friction at the pivot (N m s/rad);
//! - `lag`: the armature voltage's time constant (s);
//!
//! and the delay (0 or 1 steps), which is discrete: both are fitted and the better kept.
//!
//! ## The fit
//! Each stretch of the log is cut into windows (2 s by default). Every window's first state
//! (position, velocity, angle, angular velocity) is unknown and fitted beside the groups, and the
//! model is simulated across the window from it with the logged commands, through the very
//! integration the task steps ([`physical::Params::integrate`]); the residuals are the predicted
//! positions and angles against the logged ones, each channel scaled by its residuals' spread.
//! Short windows keep the fit well posed on an unstable plant and from far starting values;
//! Levenberg-Marquardt minimises the sum of squares. The uncertainty of each group is the square
//! root of its diagonal element of `s^2 (J^T J)^-1` at the optimum (`J` the Jacobian of the
//! scaled residuals in every unknown, `s^2` their mean square), and the condition of the
//! column-normalised Jacobian says whether the log excites every group: a rank-deficient fit is
//! refused, naming the groups the log cannot tell.

use serde::Serialize;

use super::log::{Log, counts, resolution_of};
use crate::linalg::{invert_spd, solve_spd, symmetric_eigen};
use crate::rng;
use crate::tasks::physical::Params;

/// The groups fitted, with their units and what they are.
pub const GROUPS: [(&str, &str, &str); 7] = [
    (
        "pole_moment",
        "kg m",
        "pole mass times pivot to centre of mass",
    ),
    ("pivot_inertia", "kg m^2", "pole inertia about the pivot"),
    ("force_gain", "N/V", "force on a cart at rest per volt"),
    ("viscous", "N s/m", "cart viscous damping with back EMF"),
    ("coulomb", "", "cart Coulomb friction coefficient"),
    (
        "pivot_friction",
        "N m s/rad",
        "viscous friction at the pivot",
    ),
    ("lag", "s", "armature voltage time constant"),
];

const G: usize = GROUPS.len();

/// The groups of a parameter set, in [`GROUPS`]' order.
pub fn groups(p: &Params) -> [f64; G] {
    [
        p.masspole * p.length,
        p.pole_inertia + p.masspole * p.length * p.length,
        p.force_per_volt(),
        p.back_emf_damping() + p.cart_damping,
        p.cart_friction,
        p.pole_friction,
        p.actuator_lag,
    ]
}

/// The moving mass that pins the groups' scale: the cart, the rotor's reflected inertia and the
/// pole (kg).
pub fn moving_mass(p: &Params) -> f64 {
    p.cart_inertia() + p.masspole
}

#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    #[error(
        "the fit's {group} ({value:.6}) leaves no room for {what}; check the cart's and the pole's masses (--masscart, --masspole)"
    )]
    Unphysical {
        group: &'static str,
        value: f64,
        what: &'static str,
    },
    #[error(
        "the logs differ in {what} ({a} and {b}); identify logs of one rig with one period and one pair of encoders"
    )]
    Mismatch { what: &'static str, a: f64, b: f64 },
    #[error(
        "the logs hold {rows} samples in stretches long enough to fit; at least {need} are needed (a window is {window} samples)"
    )]
    TooShort {
        rows: usize,
        need: usize,
        window: usize,
    },
    #[error(
        "the logs do not tell {groups} apart (the fit's Jacobian has rank below its {unknowns} unknowns, condition {condition:.3e}): excite the rig more (the pole swinging, the cart moving both ways at several speeds) or log longer"
    )]
    RankDeficient {
        groups: String,
        unknowns: usize,
        condition: f64,
    },
    #[error("the fit diverged (a non-finite residual): the logs may not be of this model")]
    Diverged,
}

/// A parameter set with `g` as its groups: the masses of the cart and the pole, the rotor's
/// inertia, the gearbox, the pinion, the armature's resistance and the back-EMF constant from
/// `base` (weighed and datasheet values), the rest solved for.
pub fn with_groups(base: &Params, g: &[f64; G]) -> Result<Params, IdentifyError> {
    let [moment, pivot, gain, viscous, coulomb, pivot_friction, lag] = *g;
    let m = base.masspole;
    let length = moment / m;
    let pole_inertia = pivot - moment * length;
    let unphysical = |group, value, what| IdentifyError::Unphysical { group, value, what };
    if moment.is_nan() || moment <= 0.0 {
        return Err(unphysical("pole_moment", moment, "a pole beyond its pivot"));
    }
    if pole_inertia.is_nan() || pole_inertia <= 0.0 {
        return Err(unphysical(
            "pivot_inertia",
            pivot,
            "the pole's own inertia about its centre of mass",
        ));
    }
    if gain.is_nan() || gain <= 0.0 {
        return Err(unphysical("force_gain", gain, "a motor that pushes"));
    }
    let (gr, r, res) = (
        base.gear_ratio,
        base.pinion_radius,
        base.armature_resistance,
    );
    let torque_constant = gain * res * r / gr;
    let mut p = Params {
        length,
        pole_inertia,
        torque_constant,
        cart_friction: coulomb,
        pole_friction: pivot_friction,
        actuator_lag: lag,
        ..*base
    };
    let emf = p.back_emf_damping();
    if viscous >= emf {
        p.cart_damping = viscous - emf;
    } else {
        // Less damping than the datasheet's back EMF alone: the back-EMF constant takes it all.
        p.cart_damping = 0.0;
        p.back_emf_constant = viscous.max(0.0) * res * r * r / (gr * gr * torque_constant);
    }
    Ok(p)
}

/// How a log is made by [`simulate`]: the pole hanging, the cart held near the middle by a
/// proportional controller while a random command (new levels at random instants) drives it.
/// Hanging, the plant is stable and lightly damped, so a long open-loop log stays bounded and a
/// model can predict it open loop; the rig's balancing logs can be fitted too.
pub fn simulate(p: &Params, seconds: f64, seed: u64) -> Log {
    let mut rng = rng::seeded(seed);
    let steps = (seconds / p.tau).round().max(1.0) as usize;
    let mut log = Log::new(
        p.tau,
        resolution_of(p.x_resolution),
        resolution_of(p.theta_resolution),
    );
    let mut s = [
        0.0,
        0.0,
        std::f64::consts::PI + 0.2 * rng::uniform(&mut rng, -1.0, 1.0),
        0.0,
    ];
    let (mut voltage, mut previous) = (0.0, 0.0);
    let mut level = 0.0;
    for k in 0..steps {
        let x = Params::measure(s[0], p.x_noise, p.x_resolution, &mut rng);
        let theta = Params::measure(s[2], p.theta_noise, p.theta_resolution, &mut rng);
        if rng::uniform(&mut rng, 0.0, 1.0) < 0.15 {
            level = p.voltage * rng::uniform(&mut rng, -1.0, 1.0);
        }
        let command = (level - 20.0 * x).clamp(-p.voltage, p.voltage);
        log.rows.push(super::log::Row {
            t: k as f64 * p.tau,
            command,
            x_counts: counts(x, p.x_resolution),
            theta_counts: counts(theta, p.theta_resolution),
        });
        let applied = if p.delay_steps == 0 {
            command
        } else {
            previous
        };
        (s, voltage) = p.integrate(s, voltage, applied, 0.0);
        previous = command;
    }
    log
}

/// One fitted group.
#[derive(Debug, Clone, Serialize)]
pub struct Fitted {
    pub name: &'static str,
    pub unit: &'static str,
    pub value: f64,
    /// One standard deviation.
    pub std: f64,
    /// The value the fit started from (the base parameters').
    pub start: f64,
    /// Not seen in the logs (a change of its own size would move the predicted readings by
    /// less than a hundredth of a count), so held at the base's value and not fitted.
    pub fixed: bool,
}

/// What [`identify`] found.
#[derive(Debug, Clone, Serialize)]
pub struct Identified {
    pub groups: Vec<Fitted>,
    /// The moving mass the scale was pinned by (kg): the base's cart, rotor and pole.
    pub moving_mass: f64,
    /// The delay (steps) that fitted better.
    pub delay_steps: u32,
    /// The root mean square of the residuals, in counts: cart, pole.
    pub rms_counts: [f64; 2],
    /// The other delay's, for comparison.
    pub other_delay_rms_counts: [f64; 2],
    /// Samples fitted and windows.
    pub samples: usize,
    pub windows: usize,
    /// The column-normalised Jacobian's condition number.
    pub condition: f64,
    /// Levenberg-Marquardt iterations.
    pub iterations: usize,
    /// The whole parameter set: `base` with the fitted groups and the delay, and the logs'
    /// period and encoder resolutions.
    #[serde(skip)]
    pub params: Params,
}

/// Options of a fit.
#[derive(Debug, Clone, Copy)]
pub struct FitOptions {
    /// Samples per window.
    pub window: usize,
    /// Levenberg-Marquardt iterations at most, per delay.
    pub max_iterations: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            window: 100,
            max_iterations: 200,
        }
    }
}

/// A window: a log, its rows, and the command applied before its first row.
#[derive(Debug, Clone, Copy)]
struct Window {
    log: usize,
    start: usize,
    len: usize,
}

/// The logs, with the parameters that do not change in the fit.
#[derive(Clone)]
struct Problem<'a> {
    logs: &'a [Log],
    windows: Vec<Window>,
    base: Params,
    delay: u32,
    /// Residual scale per channel (m, rad).
    scale: [f64; 2],
    /// Groups held at their values, not fitted.
    fixed: [bool; G],
}

impl Problem<'_> {
    /// The command applied from row `i` of log `l` to its next (0 before the first).
    fn applied(&self, l: usize, i: usize) -> f64 {
        let rows = &self.logs[l].rows;
        if self.delay == 0 {
            rows[i].command
        } else if i > 0 {
            rows[i - 1].command
        } else {
            0.0
        }
    }

    /// The armature voltage at every row of every log, from 0 at each log's first row.
    fn voltages(&self, p: &Params) -> Vec<Vec<f64>> {
        let decay = p.lag_decay();
        (0..self.logs.len())
            .map(|l| {
                let mut v = 0.0;
                (0..self.logs[l].rows.len())
                    .map(|i| {
                        let now = v;
                        let c = self.applied(l, i);
                        for _ in 0..p.substeps {
                            v = c + (v - c) * decay;
                        }
                        now
                    })
                    .collect()
            })
            .collect()
    }

    /// Writes window `w`'s scaled residuals (cart, pole per row) from first state `start`.
    fn window_residuals(
        &self,
        p: &Params,
        volts: &[Vec<f64>],
        w: usize,
        start: [f64; 4],
        out: &mut [f64],
    ) {
        let win = self.windows[w];
        let log = &self.logs[win.log];
        let mut s = start;
        let mut v = volts[win.log][win.start];
        for j in 0..win.len {
            let i = win.start + j;
            out[2 * j] = (s[0] - log.x(i)) / self.scale[0];
            out[2 * j + 1] = (s[2] - log.theta(i)) / self.scale[1];
            if j + 1 < win.len {
                (s, v) = p.integrate(s, v, self.applied(win.log, i), 0.0);
            }
        }
    }

    fn offsets(&self) -> Vec<usize> {
        let mut at = 0;
        self.windows
            .iter()
            .map(|w| {
                let o = at;
                at += 2 * w.len;
                o
            })
            .collect()
    }

    fn residual_count(&self) -> usize {
        self.windows.iter().map(|w| 2 * w.len).sum()
    }

    /// All residuals at unknowns `u` (the groups, then four per window), or `None` where the
    /// groups are unphysical.
    fn residuals(&self, u: &[f64]) -> Option<Vec<f64>> {
        let g: [f64; G] = u[..G].try_into().unwrap();
        let p = with_groups(&self.base, &g).ok()?;
        let volts = self.voltages(&p);
        let mut r = vec![0.0; self.residual_count()];
        for (w, o) in self.offsets().into_iter().enumerate() {
            let len = 2 * self.windows[w].len;
            let start = u[G + 4 * w..G + 4 * w + 4].try_into().unwrap();
            self.window_residuals(&p, &volts, w, start, &mut r[o..o + len]);
        }
        r.iter().all(|v| v.is_finite()).then_some(r)
    }

    /// The Jacobian by forward differences, as `J^T J` and `J^T r`, exploiting that a window's
    /// state touches its own rows alone. Also the column norms (for the condition).
    fn normal_equations(&self, u: &[f64], r: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
        let n = u.len();
        let rows = r.len();
        let offsets = self.offsets();
        let step = |i: usize| {
            let floor = if i < G {
                GROUP_FLOORS[i]
            } else {
                STATE_FLOORS[(i - G) % 4]
            };
            1e-6 * u[i].abs().max(floor)
        };
        // Group columns: dense over every row.
        let mut dg = vec![vec![0.0; rows]; G];
        for (i, col) in dg.iter_mut().enumerate() {
            if self.fixed[i] {
                continue;
            }
            let mut v = u.to_vec();
            let h = step(i);
            v[i] += h;
            let rv = self.residuals(&v)?;
            for (c, (a, b)) in col.iter_mut().zip(rv.iter().zip(r)) {
                *c = (a - b) / h;
            }
        }
        let g: [f64; G] = u[..G].try_into().unwrap();
        let p = with_groups(&self.base, &g).ok()?;
        let volts = self.voltages(&p);
        let mut a = vec![0.0; n * n];
        let mut b = vec![0.0; n];
        // Group-group block and gradient over every row.
        for i in 0..G {
            for j in 0..=i {
                let s: f64 = dg[i].iter().zip(&dg[j]).map(|(x, y)| x * y).sum();
                a[i * n + j] = s;
                a[j * n + i] = s;
            }
            b[i] = dg[i].iter().zip(r).map(|(x, y)| x * y).sum();
        }
        for (w, &o) in offsets.iter().enumerate() {
            let len = 2 * self.windows[w].len;
            let base: [f64; 4] = u[G + 4 * w..G + 4 * w + 4].try_into().unwrap();
            let mut cols = [const { Vec::new() }; 4];
            for (k, col) in cols.iter_mut().enumerate() {
                let idx = G + 4 * w + k;
                let h = step(idx);
                let mut start = base;
                start[k] += h;
                let mut rv = vec![0.0; len];
                self.window_residuals(&p, &volts, w, start, &mut rv);
                *col = rv
                    .iter()
                    .zip(&r[o..o + len])
                    .map(|(a, b)| (a - b) / h)
                    .collect::<Vec<f64>>();
            }
            for k in 0..4 {
                let ik = G + 4 * w + k;
                for m in 0..=k {
                    let im = G + 4 * w + m;
                    let s: f64 = cols[k].iter().zip(&cols[m]).map(|(x, y)| x * y).sum();
                    a[ik * n + im] = s;
                    a[im * n + ik] = s;
                }
                for (gi, dgi) in dg.iter().enumerate() {
                    let s: f64 = cols[k]
                        .iter()
                        .zip(&dgi[o..o + len])
                        .map(|(x, y)| x * y)
                        .sum();
                    a[ik * n + gi] = s;
                    a[gi * n + ik] = s;
                }
                b[ik] = cols[k].iter().zip(&r[o..o + len]).map(|(x, y)| x * y).sum();
            }
        }
        // A held group's column is zero: a unit diagonal keeps the system regular, and its
        // step is 0.
        for i in (0..G).filter(|&i| self.fixed[i]) {
            a[i * n + i] = 1.0;
        }
        a.iter().chain(&b).all(|v| v.is_finite()).then_some((a, b))
    }

    /// The groups bounded below by 0: the frictions and the lag.
    const BOUNDED: [usize; 3] = [4, 5, 6];

    /// Keeps the groups in their physical ranges: frictions and lag not negative.
    fn project(u: &mut [f64]) {
        for i in Self::BOUNDED {
            u[i] = u[i].max(0.0);
        }
    }

    /// Levenberg-Marquardt from `u`; returns the unknowns, the final residuals, the normal
    /// matrix there and the iterations taken.
    fn minimise(&self, mut u: Vec<f64>, max_iterations: usize) -> Result<Fit, IdentifyError> {
        let mut r = self.residuals(&u).ok_or(IdentifyError::Diverged)?;
        let mut cost: f64 = r.iter().map(|v| v * v).sum();
        let mut lambda = 1e-3;
        let n = u.len();
        let mut iterations = 0;
        let (mut a, mut b) = self
            .normal_equations(&u, &r)
            .ok_or(IdentifyError::Diverged)?;
        while iterations < max_iterations {
            iterations += 1;
            let mut improved = false;
            for _ in 0..30 {
                let mut m = a.clone();
                let top = (0..n).map(|i| a[i * n + i]).fold(0.0, f64::max);
                for i in 0..n {
                    m[i * n + i] += lambda * (a[i * n + i] + 1e-12 * top);
                }
                let Some(mut delta) = solve_spd(&m, &b, n) else {
                    lambda *= 10.0;
                    continue;
                };
                // A group at its bound that the step would push past it is held for this step
                // (the step solved again without it), so that the fit does not crawl along
                // the bound.
                let held: Vec<usize> = Self::BOUNDED
                    .into_iter()
                    .filter(|&i| u[i] <= 0.0 && u[i] - delta[i] < 0.0)
                    .collect();
                if !held.is_empty() {
                    let (mut m, mut b) = (m.clone(), b.clone());
                    for &i in &held {
                        for j in 0..n {
                            m[i * n + j] = 0.0;
                            m[j * n + i] = 0.0;
                        }
                        m[i * n + i] = 1.0;
                        b[i] = 0.0;
                    }
                    let Some(d) = solve_spd(&m, &b, n) else {
                        lambda *= 10.0;
                        continue;
                    };
                    delta = d;
                }
                let mut v: Vec<f64> = u.iter().zip(&delta).map(|(x, d)| x - d).collect();
                Self::project(&mut v);
                // A step is taken where the residuals fall and the Jacobian there is finite (a
                // wild trial can reach parameters whose simulation blows up).
                if let Some(rv) = self.residuals(&v) {
                    let c: f64 = rv.iter().map(|x| x * x).sum();
                    if c < cost
                        && let Some((na, nb)) = self.normal_equations(&v, &rv)
                    {
                        let gain = (cost - c) / cost.max(f64::MIN_POSITIVE);
                        (u, r, cost, a, b) = (v, rv, c, na, nb);
                        lambda = (lambda / 3.0).max(1e-12);
                        improved = gain > 1e-9;
                        break;
                    }
                }
                lambda *= 4.0;
            }
            if !improved {
                break;
            }
        }
        Ok(Fit {
            u,
            r,
            a,
            iterations,
        })
    }
}

struct Fit {
    u: Vec<f64>,
    r: Vec<f64>,
    a: Vec<f64>,
    iterations: usize,
}

/// Levenberg-Marquardt iterations for each delay before the better one is chosen.
const SCREEN_ITERATIONS: usize = 30;

/// Finite-difference step floors: a group's typical size where its value is near 0.
const GROUP_FLOORS: [f64; G] = [0.01, 1e-3, 0.1, 0.1, 1e-3, 1e-4, 1e-4];
/// And a window's first state's (m, m/s, rad, rad/s).
const STATE_FLOORS: [f64; 4] = [1e-2, 1e-2, 1e-2, 1e-2];

/// The first state of rows `start..start + len` guessed from the measurements: positions as
/// read, velocities by a central difference (forward at a stretch's first row).
fn guess_state(log: &Log, start: usize, len: usize) -> [f64; 4] {
    let (a, b) = if len > 2 {
        (start, start + 2)
    } else {
        (start, start + 1)
    };
    let dt = log.rows[b].t - log.rows[a].t;
    [
        log.x(start),
        (log.x(b) - log.x(a)) / dt,
        log.theta(start),
        (log.theta(b) - log.theta(a)) / dt,
    ]
}

/// Fits the groups to `logs` from `base` (whose masses of cart and pole are taken as weighed,
/// whose other values are the datasheet's and the starting point), the logs' period and
/// resolutions replacing `base`'s.
pub fn identify(
    logs: &[Log],
    base: &Params,
    options: FitOptions,
) -> Result<Identified, IdentifyError> {
    let first = &logs[0];
    for l in &logs[1..] {
        for (what, a, b) in [
            ("period", first.tau, l.tau),
            (
                "cart encoder resolution",
                first.x_resolution,
                l.x_resolution,
            ),
            (
                "pole encoder resolution",
                first.theta_resolution,
                l.theta_resolution,
            ),
        ] {
            if (a - b).abs() > 1e-9 * a.abs() {
                return Err(IdentifyError::Mismatch { what, a, b });
            }
        }
    }
    let base = Params {
        tau: first.tau,
        x_resolution: first.x_resolution,
        theta_resolution: first.theta_resolution,
        ..*base
    };
    let window = options.window.max(10);
    let mut windows = Vec::new();
    for (l, log) in logs.iter().enumerate() {
        for stretch in log.stretches() {
            let mut at = stretch.start;
            while stretch.end - at >= window / 2 {
                let len = if stretch.end - at < window + window / 2 {
                    stretch.end - at
                } else {
                    window
                };
                windows.push(Window {
                    log: l,
                    start: at,
                    len,
                });
                at += len;
            }
        }
    }
    let samples: usize = windows.iter().map(|w| w.len).sum();
    let unknowns = G + 4 * windows.len();
    if windows.is_empty() || 2 * samples < 4 * unknowns {
        return Err(IdentifyError::TooShort {
            rows: samples,
            need: (2 * unknowns).max(window),
            window,
        });
    }
    let base_groups = groups(&base);
    let mut fixed = [false; G];
    loop {
        let mut start: Vec<f64> = base_groups.to_vec();
        // A lag far below one integration substep does nothing the fit could see; start it at
        // one substep so its column is not zero (held, it stays the base's).
        if !fixed[6] {
            start[6] = start[6].max(base.tau / f64::from(base.substeps));
        }
        for w in &windows {
            start.extend(guess_state(&logs[w.log], w.start, w.len));
        }
        // Each delay fitted for a few iterations with the encoders' resolutions as scales (a
        // wrong delay is off by orders of magnitude by then); the better one to convergence,
        // then again with each channel's own residual spread as its scale, so that neither
        // channel's units weigh it.
        let mut fits = Vec::new();
        for delay in [0, 1] {
            let problem = Problem {
                logs,
                windows: windows.clone(),
                base: Params {
                    delay_steps: delay,
                    ..base
                },
                delay,
                scale: [base.x_resolution.max(1e-6), base.theta_resolution.max(1e-6)],
                fixed,
            };
            let fit = problem.minimise(start.clone(), SCREEN_ITERATIONS)?;
            fits.push((problem, fit));
        }
        let in_counts = |p: &Problem, f: &Fit| {
            let rms = channel_rms(&f.r);
            [
                rms[0] * p.scale[0] / base.x_resolution.max(1e-6),
                rms[1] * p.scale[1] / base.theta_resolution.max(1e-6),
            ]
        };
        let c: Vec<[f64; 2]> = fits.iter().map(|(p, f)| in_counts(p, f)).collect();
        let better = if total(&c[0]) <= total(&c[1]) { 0 } else { 1 };
        let other = c[1 - better];
        let (mut problem, screened) = fits.swap_remove(better);
        let first_fit = problem.minimise(screened.u.clone(), options.max_iterations)?;
        let spread = channel_rms(&first_fit.r);
        problem.scale = [problem.scale[0] * spread[0], problem.scale[1] * spread[1]];
        let again = problem.minimise(first_fit.u.clone(), options.max_iterations)?;
        let fit = Fit {
            iterations: screened.iterations + first_fit.iterations + again.iterations,
            ..again
        };
        let rms_counts = in_counts(&problem, &fit);
        let (delay, fitted_base) = (problem.delay, problem.base);
        let n = unknowns;
        // Groups the logs do not see: a change of their own size moves the predicted readings
        // by less than a hundredth of a count (root mean square; the first fit's residuals are
        // in counts).
        let rows = first_fit.r.len() as f64;
        let unseen: Vec<usize> = (0..G)
            .filter(|&i| !fixed[i])
            .filter(|&i| {
                let size = first_fit.u[i]
                    .abs()
                    .max(base_groups[i].abs())
                    .max(GROUP_FLOORS[i]);
                (first_fit.a[i * n + i] / rows).sqrt() * size < 1e-2
            })
            .collect();
        if !unseen.is_empty() {
            for &i in &unseen {
                fixed[i] = true;
            }
            // The pole's and the motor's groups are the model; only the frictions and the lag
            // may be held.
            let core: Vec<&str> = unseen
                .iter()
                .filter(|&&i| i < 4)
                .map(|&i| GROUPS[i].0)
                .collect();
            if !core.is_empty() {
                return Err(IdentifyError::RankDeficient {
                    groups: core.join(", "),
                    unknowns: n,
                    condition: f64::INFINITY,
                });
            }
            continue;
        }
        let condition = normalised_condition(&fit.a, n);
        let inverse = invert_spd(&fit.a, n);
        let dof = (fit.r.len() as f64 - n as f64).max(1.0);
        let s2 = fit.r.iter().map(|v| v * v).sum::<f64>() / dof;
        let Some(inverse) = inverse.filter(|_| condition < 1e12) else {
            return Err(IdentifyError::RankDeficient {
                groups: weakest_groups(&fit.a, n),
                unknowns: n,
                condition,
            });
        };
        let mut g: [f64; G] = fit.u[..G].try_into().unwrap();
        for i in (0..G).filter(|&i| fixed[i]) {
            g[i] = base_groups[i];
        }
        let params = with_groups(&fitted_base, &g)?;
        return Ok(Identified {
            groups: (0..G)
                .map(|i| Fitted {
                    name: GROUPS[i].0,
                    unit: GROUPS[i].1,
                    value: g[i],
                    std: if fixed[i] {
                        0.0
                    } else {
                        (s2 * inverse[i * n + i]).max(0.0).sqrt()
                    },
                    start: base_groups[i],
                    fixed: fixed[i],
                })
                .collect(),
            moving_mass: moving_mass(&fitted_base),
            delay_steps: delay,
            rms_counts,
            other_delay_rms_counts: other,
            samples,
            windows: windows.len(),
            condition,
            iterations: fit.iterations,
            params,
        });
    }
}

fn total(c: &[f64; 2]) -> f64 {
    c[0] * c[0] + c[1] * c[1]
}

/// The residuals' root mean square per channel (they alternate cart, pole).
fn channel_rms(r: &[f64]) -> [f64; 2] {
    let half = (r.len() / 2).max(1) as f64;
    let mut s = [0.0; 2];
    for (i, v) in r.iter().enumerate() {
        s[i % 2] += v * v;
    }
    [
        (s[0] / half).sqrt().max(1e-12),
        (s[1] / half).sqrt().max(1e-12),
    ]
}

/// How well `model` predicts `log` open loop: each stretch cut into blocks of `estimate` samples
/// (from which the block's first state is fitted, the model fixed) followed by `predict` samples
/// simulated on from there with the logged commands alone.
#[derive(Debug, Clone, Serialize)]
pub struct Prediction {
    /// Blocks predicted.
    pub blocks: usize,
    /// Seconds predicted per block.
    pub seconds: f64,
    /// The root mean square over every predicted sample of the angle's error (rad) and the
    /// position's (m): the model's state against the logged readings.
    pub rms_theta: f64,
    pub rms_x: f64,
    /// The worst block's angle error (rad).
    pub worst_block_rms_theta: f64,
}

/// Predicts `log` open loop with `model` ([`Prediction`]).
pub fn predict(model: &Params, log: &Log, estimate: usize, predict: usize) -> Prediction {
    let logs = std::slice::from_ref(log);
    let mut windows = Vec::new();
    for stretch in log.stretches() {
        let mut at = stretch.start;
        while at + estimate + predict <= stretch.end {
            windows.push(Window {
                log: 0,
                start: at,
                len: estimate + predict,
            });
            at += estimate + predict;
        }
    }
    let problem = Problem {
        logs,
        windows: Vec::new(),
        base: *model,
        delay: model.delay_steps,
        scale: [log.x_resolution.max(1e-6), log.theta_resolution.max(1e-6)],
        fixed: [true; G],
    };
    let volts = problem.voltages(model);
    let (mut sq_theta, mut sq_x, mut count, mut worst) = (0.0, 0.0, 0usize, 0.0f64);
    for w in &windows {
        // The first state from the estimate samples alone, every group held.
        let est = Problem {
            windows: vec![Window {
                len: estimate,
                ..*w
            }],
            ..problem.clone()
        };
        let mut u = groups(model).to_vec();
        u.extend(guess_state(log, w.start, estimate));
        let state: [f64; 4] = match est.minimise(u.clone(), 100) {
            Ok(fit) => fit.u[G..].try_into().unwrap(),
            Err(_) => u[G..].try_into().unwrap(),
        };
        let whole = Problem {
            windows: vec![*w],
            ..problem.clone()
        };
        let mut r = vec![0.0; 2 * w.len];
        whole.window_residuals(model, &volts, 0, state, &mut r);
        let mut block = 0.0;
        for j in estimate..w.len {
            let (ex, et) = (r[2 * j] * whole.scale[0], r[2 * j + 1] * whole.scale[1]);
            sq_x += ex * ex;
            sq_theta += et * et;
            block += et * et;
        }
        count += predict;
        worst = worst.max((block / predict as f64).sqrt());
    }
    let n = count.max(1) as f64;
    Prediction {
        blocks: windows.len(),
        seconds: predict as f64 * log.tau,
        rms_theta: (sq_theta / n).sqrt(),
        rms_x: (sq_x / n).sqrt(),
        worst_block_rms_theta: worst,
    }
}

/// `m` scaled to a unit diagonal: `D^-1/2 m D^-1/2` (zero columns left zero).
fn normalised(m: &[f64], n: usize) -> Vec<f64> {
    let d: Vec<f64> = (0..n)
        .map(|i| {
            let v = m[i * n + i];
            if v > 0.0 { 1.0 / v.sqrt() } else { 0.0 }
        })
        .collect();
    let mut out = m.to_vec();
    for i in 0..n {
        for j in 0..n {
            out[i * n + j] *= d[i] * d[j];
        }
    }
    out
}

/// The condition number of the column-normalised Jacobian whose normal matrix is `a`: the
/// square root of the ratio of `D^-1/2 a D^-1/2`'s extreme eigenvalues (infinite at a zero one).
pub fn normalised_condition(a: &[f64], n: usize) -> f64 {
    let (values, _) = symmetric_eigen(&normalised(a, n), n);
    let max = values.iter().copied().fold(0.0, f64::max);
    let min = values.iter().copied().fold(f64::INFINITY, f64::min);
    if min > 0.0 {
        (max / min).sqrt()
    } else {
        f64::INFINITY
    }
}

/// The groups that weigh most in the normalised normal matrix's weakest direction.
fn weakest_groups(a: &[f64], n: usize) -> String {
    let (values, vectors) = symmetric_eigen(&normalised(a, n), n);
    let weakest = (0..n)
        .min_by(|&i, &j| values[i].total_cmp(&values[j]))
        .unwrap_or(0);
    let mut names: Vec<(f64, &str)> = (0..G)
        .map(|i| (vectors[i * n + weakest].abs(), GROUPS[i].0))
        .filter(|(w, _)| *w > 0.2)
        .collect();
    names.sort_by(|a, b| b.0.total_cmp(&a.0));
    if names.is_empty() {
        "the windows' first states from the groups".to_string()
    } else {
        names
            .into_iter()
            .map(|(_, n)| n)
            .collect::<Vec<_>>()
            .join(" and ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn groups_map_back_to_the_same_groups() {
        let p = Params::default();
        let g = groups(&p);
        let q = with_groups(&p, &g).unwrap();
        for (a, b) in groups(&q).iter().zip(&g) {
            assert!((a - b).abs() <= 1e-12 * b.abs().max(1e-9), "{a} vs {b}");
        }
        assert_eq!(moving_mass(&q), moving_mass(&p));
        let mut h = g;
        h[3] = 1.0; // less than the datasheet back EMF alone
        let q = with_groups(&p, &h).unwrap();
        assert_eq!(q.cart_damping, 0.0);
        assert!((groups(&q)[3] - 1.0).abs() < 1e-12);
        h[1] = 0.5 * h[0] * h[0] / p.masspole;
        assert!(matches!(
            with_groups(&p, &h),
            Err(IdentifyError::Unphysical {
                group: "pivot_inertia",
                ..
            })
        ));
    }

    /// Why the moving mass is not fitted: every force and inertia scaled together moves the
    /// rig the same way (without Coulomb friction, exactly up to rounding).
    #[test]
    fn every_force_and_inertia_scaled_together_is_the_same_motion() {
        let p = Params {
            x_noise: 0.0,
            theta_noise: 0.0,
            ..Params::default()
        };
        let k = 1.37;
        let scaled = Params {
            masscart: p.masscart * k,
            masspole: p.masspole * k,
            motor_inertia: p.motor_inertia * k,
            pole_inertia: p.pole_inertia * k,
            torque_constant: p.torque_constant * k,
            cart_damping: p.cart_damping * k,
            pole_friction: p.pole_friction * k,
            ..p
        };
        assert!((moving_mass(&scaled) / moving_mass(&p) - k).abs() < 1e-12);
        let (a, b) = (simulate(&p, 10.0, 3), simulate(&scaled, 10.0, 3));
        assert_eq!(a.rows.len(), 500);
        for (x, y) in a.rows.iter().zip(&b.rows) {
            assert!((x.x_counts - y.x_counts).abs() <= 1, "{x:?} {y:?}");
            assert!((x.theta_counts - y.theta_counts).abs() <= 1, "{x:?} {y:?}");
        }
    }
}
