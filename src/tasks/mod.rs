//! The classic-control tasks, each computed exactly as its reference implementation computes it.
//!
//! | `--env` name | reference | observation | actions | reward | end |
//! |---|---|---|---|---|---|
//! | `cartpole` | Gymnasium 1.4.0 `CartPole-v1` | 4 | push left / right | +1 per step | pole past 12 deg or cart off the track; 500 steps |
//! | `acrobot` | Gymnasium 1.4.0 `Acrobot-v1` | 6 | torque -1 / 0 / +1 | -1 per step, 0 on reaching the goal | tip above the bar; 500 steps |
//! | `mountain-car` | Gymnasium 1.4.0 `MountainCar-v0` | 2 | push left / none / right | -1 per step | car at the flag; 200 steps |
//! | `cartpole-swingup` | `gymnasium-cartpole-swingup` 0.1.8 `CartPoleSwingUp-v0` | 4 | force -1 / 0 / +1 x force_mag | cos(theta) cos(x) | cart off the track; 1000 steps |
//! | `cartpole-physical` | none: CartPole's task on a laboratory rig's physics ([`physical`]) | 4 | motor voltage -/+ | +1 per step | as CartPole |
//! | `pendulum` | Gymnasium 1.4.0 `Pendulum-v1` | 3 | torque -2 / 0 / +2 N m | minus angle, speed and torque costs | 200 steps |
//! | `mountain-car-continuous` | Gymnasium 1.4.0 `MountainCarContinuous-v0` | 2 | force -1 / 0 / +1 | 100 at the flag, minus 0.1 force^2 per step | car at the flag; 999 steps |
//!
//! The swing-up, Pendulum and MountainCarContinuous take a continuous action in their
//! references ([`Dynamics::continuous_bounds`], [`Env::step_continuous`]); their discrete
//! actions are three of its values, the bounds and 0, so a discrete learner acts in the
//! reference itself.
//!
//! Every task has the same parts, the [`Dynamics`] trait: parameters with the reference's
//! defaults and names, a seeded start state, a pure step function, termination, reward and
//! observation. [`Episode`] runs one environment and [`Batch`] many lanes of it; the runtime
//! choice of task is a [`Task`] (its parameters), and [`Env`] and [`VecEnv`] are the single and
//! batched environments of whichever task it names. Everything above this module (learners,
//! evaluation, disturbances, experiments, plots) sees a task only through that shape:
//! observation width, action count, step, reset. The one place that lists the tasks is the
//! [`with_task!`] macro and the enums it matches.

pub mod acrobot;
mod batch;
pub mod cartpole;
mod codegen;
mod episode;
pub mod mountain_car;
pub mod mountain_car_continuous;
pub mod pendulum;
pub mod physical;
pub mod pymath;
pub mod sincos;
pub mod swingup;

pub use batch::{Batch, LaneResults, Lanes};
pub use episode::Episode;

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::rng::Rng;

/// The widest observation of any task (Acrobot's six values); fixed-size buffers use it.
pub const MAX_OBS: usize = 8;

/// What decides whether an episode succeeded, for success rates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Success {
    /// Lasting to the step limit (balancing tasks).
    ReachingTheLimit,
    /// Terminating before it (goal-reaching tasks).
    ReachingTheGoal,
    /// An episode return of at least this much (tasks where nothing ends an episode early).
    ReturnAtLeast(i32),
}

impl Success {
    /// Whether an episode that ended with `status` and return `episode_return` succeeded.
    pub fn of(self, status: Status, episode_return: f64) -> bool {
        match self {
            Success::ReachingTheLimit => status == Status::Truncated,
            Success::ReachingTheGoal => status == Status::Terminated,
            Success::ReturnAtLeast(level) => {
                status != Status::Running && episode_return >= f64::from(level)
            }
        }
    }
}

/// A push: an amount added to the actuation for a few steps (evaluation's random pushes, the
/// app's buttons), in the unit of the task's own actuation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Push {
    /// What it acts on ("the cart").
    pub acts_on: &'static str,
    /// Its unit ("N").
    pub unit: &'static str,
    /// A push that disturbs without overwhelming a good policy: two actions' worth (the app's
    /// default; `robustness` pushes with half of it unless told).
    pub typical: f64,
    /// The largest push the app offers.
    pub max: f64,
}

/// One task's parameters and physics: everything needed to run it, as pure functions.
pub trait Dynamics:
    Copy + std::fmt::Debug + PartialEq + Default + Send + Sync + Serialize + DeserializeOwned + 'static
{
    /// The exact physical state.
    type State: Copy
        + std::fmt::Debug
        + PartialEq
        + Send
        + Sync
        + Serialize
        + DeserializeOwned
        + AsRef<[f64]>
        + for<'a> TryFrom<&'a [f64]>;
    /// The `--env` name.
    const NAME: &'static str;
    /// The reference's id.
    const REFERENCE: &'static str;
    /// Observation width.
    const OBS: usize;
    /// The observed values, in order.
    const OBS_NAMES: &'static [&'static str];
    /// What each action does, in index order.
    const ACTION_NAMES: &'static [&'static str];
    /// The reference's reward threshold for "solved", where it defines one.
    const REWARD_THRESHOLD: Option<f64>;
    /// The scale of each observed value for `--obs-noise-scale` (noise of scale `s` has standard
    /// deviation `s * OBS_NOISE_REFERENCE[i]`).
    const OBS_NOISE_REFERENCE: &'static [f64];
    /// What a push disturbance is on this task: what it acts on and in what unit.
    const PUSH: Push;
    /// The physical parameters a user may sensibly vary mid-episode (the app's sliders), by
    /// their reference names.
    const TUNABLE: &'static [&'static str];
    /// When an episode counts as a success.
    const SUCCESS: Success;
    /// A plausible range of each observed value (for policy maps).
    const OBS_RANGES: &'static [(f64, f64)];
    /// The observation a policy map holds the undrawn values at.
    const REFERENCE_OBS: &'static [f64];
    /// The two observed values a policy map draws by default (x axis, y axis).
    const PLOT_AXES: (usize, usize);
    /// The reference's name of the step limit's parameter; every task's limit also answers to
    /// `max_episode_steps` ([`Task::with_parameter`]).
    const STEP_LIMIT: &'static str = "max_episode_steps";
    /// How many of the state's values, from the first, are the reference's own state
    /// (`env.unwrapped.state`); any after them are what the reference keeps elsewhere but a
    /// pure step needs (the last step's reward where it depends on the action). All of them
    /// unless a task says otherwise.
    const REFERENCE_STATE: Option<usize> = None;
    /// The reference's own part of `state` ([`Dynamics::REFERENCE_STATE`]).
    fn reference_part(state: &Self::State) -> &[f64] {
        let values = state.as_ref();
        &values[..Self::REFERENCE_STATE.map_or(values.len(), |n| n.min(values.len()))]
    }

    /// Checks that every parameter is meaningful.
    fn validate(&self) -> Result<(), ParamsError>;
    /// The step limit (truncation); `None` never truncates.
    fn max_episode_steps(&self) -> Option<u32>;
    /// Seconds of simulated time per step (for animations).
    fn seconds_per_step(&self) -> f64;
    /// The defaults of the reference's two reset options, where its `reset(options=...)` takes
    /// them ([`Dynamics::START_OPTIONS`] names them): for Gymnasium's CartPole, Acrobot and
    /// mountain cars the bounds `low` and `high` every start value is drawn between, for
    /// Pendulum `x_init` and `y_init`, the angle's and the speed's own bounds; `None` where it
    /// takes neither.
    const START_BOUNDS: Option<(f64, f64)>;
    /// The names of the two reset options of [`Dynamics::START_BOUNDS`].
    const START_OPTIONS: (&'static str, &'static str) = ("low", "high");

    /// A start state, drawn from `rng` exactly as the reference's `reset` draws it.
    fn start(&self, rng: &mut Rng) -> Self::State;
    /// A start state drawn as [`Dynamics::start`] draws it but with the two reset options
    /// `low` and `high` ([`Dynamics::START_OPTIONS`]) instead of [`Dynamics::START_BOUNDS`]
    /// (the reference's `reset` with those options). A task without start bounds draws its
    /// usual start.
    fn start_between(&self, rng: &mut Rng, low: f64, high: f64) -> Self::State {
        let _ = (low, high);
        self.start(rng)
    }
    /// The state after taking `action` from `state`, with `push` added to the actuation (0 for
    /// none). `rng` is the environment's own generator (Acrobot's torque noise draws from it, as
    /// Gymnasium's does).
    fn step(&self, state: &Self::State, action: usize, push: f64, rng: &mut Rng) -> Self::State;
    /// Steps every running lane of a batch with its action and push (a lane whose episode has
    /// ended keeps its final state and ignores its action) and, with `out`, writes every lane's
    /// observation, last reward and end flags as they stand afterwards. The default
    /// ([`batch::step_lanes_one_by_one`]) steps lane by lane with [`Dynamics::step`]; a task may
    /// override it to step many lanes at once with the same arithmetic.
    #[inline]
    fn step_lanes(
        &self,
        lanes: Lanes<Self::State>,
        actions: &[usize],
        pushes: Option<&[f64]>,
        out: Option<&mut LaneResults>,
    ) {
        batch::step_lanes_one_by_one(self, lanes, actions, pushes, out)
    }
    /// The bounds of the reference's continuous action, where it takes one: a float32 in
    /// `[low, high]`, Gymnasium's `Box` of shape `(1,)`. Such a task's discrete actions are its
    /// twin's: `low`, 0 and `high` ([`Dynamics::twin_action`]).
    fn continuous_bounds(&self) -> Option<(f32, f32)> {
        None
    }
    /// The value of the continuous action that discrete action `action` stands for in a task
    /// with one ([`Dynamics::continuous_bounds`]): `low`, 0, `high` for actions 0, 1, 2.
    fn twin_action(&self, action: usize) -> f32 {
        let (low, high) = self
            .continuous_bounds()
            .unwrap_or_else(|| panic!("{} has no continuous action", Self::NAME));
        [low, 0.0, high][action]
    }
    /// The state after the continuous action `action` (float32, as the reference's action space
    /// holds it; the step clips it into the bounds as the reference does) from `state`, with
    /// `push` added to the actuation. Called only for a task with
    /// [`Dynamics::continuous_bounds`]; the others have no such step.
    fn step_continuous(
        &self,
        state: &Self::State,
        action: f32,
        push: f64,
        rng: &mut Rng,
    ) -> Self::State {
        let _ = (state, action, push, rng);
        unreachable!("{} has no continuous action; its callers check", Self::NAME)
    }
    /// Whether a state ends the episode.
    fn is_terminal(&self, state: &Self::State) -> bool;
    /// The reward of the step that arrived in `state`.
    fn reward(&self, state: &Self::State, terminated: bool) -> f64;
    /// The observed values of a state in `f64`, before their `f32` cast (noise is added here).
    fn observe_f64(&self, state: &Self::State, out: &mut [f64]);
    /// The observation of a state, as the reference returns it.
    #[inline]
    fn observe(&self, state: &Self::State, out: &mut [f32]) {
        let mut v = [0.0; MAX_OBS];
        self.observe_f64(state, &mut v[..Self::OBS]);
        for (o, v) in out.iter_mut().zip(&v[..Self::OBS]) {
            *o = *v as f32;
        }
    }
    /// The observation right after a reset, where the reference computes it differently.
    #[inline]
    fn observe_start(&self, state: &Self::State, out: &mut [f32]) {
        self.observe(state, out)
    }
    /// What the task looks like in `state`, for renderers.
    fn sketch(&self, state: &Self::State) -> Sketch;
}

/// A parameter set that cannot describe its task.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamsError {
    #[error("parameter `{name}` is {value}; it must be a finite number greater than 0")]
    NotPositive { name: &'static str, value: f64 },
    #[error("parameter `{name}` is {value}; it must be a finite number")]
    NotFinite { name: &'static str, value: f64 },
    #[error("parameter `{name}` is {value}; it must be a finite number of at least 0")]
    Negative { name: &'static str, value: f64 },
    #[error("parameter `{name}` is {value}; {reason}")]
    Range {
        name: &'static str,
        value: f64,
        reason: &'static str,
    },
    #[error("parameter `max_episode_steps` is 0; it must be at least 1 (or absent for no limit)")]
    ZeroStepLimit,
}

/// Checks named values against a rule, for [`Dynamics::validate`].
pub(crate) fn check_positive(values: &[(&'static str, f64)]) -> Result<(), ParamsError> {
    for &(name, value) in values {
        if !(value.is_finite() && value > 0.0) {
            return Err(ParamsError::NotPositive { name, value });
        }
    }
    Ok(())
}

/// Checks that named values are finite, for [`Dynamics::validate`].
pub(crate) fn check_finite(values: &[(&'static str, f64)]) -> Result<(), ParamsError> {
    match values.iter().find(|(_, v)| !v.is_finite()) {
        Some(&(name, value)) => Err(ParamsError::NotFinite { name, value }),
        None => Ok(()),
    }
}

/// Checks that named values are finite and at least 0, for [`Dynamics::validate`].
pub(crate) fn check_non_negative(values: &[(&'static str, f64)]) -> Result<(), ParamsError> {
    for &(name, value) in values {
        if !(value.is_finite() && value >= 0.0) {
            return Err(ParamsError::Negative { name, value });
        }
    }
    Ok(())
}

/// Checks a time step that [`check_positive`] has passed: more than a second is not a
/// simulation of these tasks.
pub(crate) fn check_time_step(dt: f64) -> Result<(), ParamsError> {
    if dt > 1.0 {
        return Err(ParamsError::Range {
            name: "dt",
            value: dt,
            reason: "a step of more than 1 s is not a simulation; use at most 1",
        });
    }
    Ok(())
}

/// Where an episode stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum Status {
    /// The episode goes on.
    Running,
    /// The last step ended the episode (out of bounds, or at the goal).
    Terminated,
    /// The last step reached the step limit without terminating.
    Truncated,
}

/// What one step returned (the observation is read from the environment).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepResult {
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
}

impl StepResult {
    /// The episode is over, either way.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// Misuse of an environment that the caller can recover from.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvError {
    #[error(
        "step called on an episode that is already {status:?} after {steps} steps; call reset first"
    )]
    EpisodeOver { status: Status, steps: u32 },
    #[error("action {action} does not exist in {task}; its actions are 0 to {}", .actions - 1)]
    Action {
        action: usize,
        task: &'static str,
        actions: usize,
    },
    #[error(
        "{task} has discrete actions only; the tasks with a continuous action are cartpole-swingup, pendulum and mountain-car-continuous"
    )]
    NotContinuous { task: &'static str },
}

/// Shapes in world coordinates (x right, y up) that draw a task's state.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Sketch {
    /// The world window to show: `[x_min, x_max, y_min, y_max]`.
    pub view: [f64; 4],
    /// Polylines: ground, track, hill, links, poles.
    pub lines: Vec<Line>,
    /// Filled boxes: carts.
    pub boxes: Vec<[f64; 4]>,
    /// Dots: joints, the car, goal markers.
    pub dots: Vec<(f64, f64)>,
    /// One line of text about the state.
    pub caption: String,
}

/// How a cart-pole picture is laid out: the track's height, the cart's `(half width, bottom,
/// top)` and the view's height range.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CartLayout {
    pub ground: f64,
    pub cart: (f64, f64, f64),
    pub y: (f64, f64),
}

impl CartLayout {
    /// CartPole's picture (and the physical cart-pole's): the track at height 0, a cart 0.5 wide
    /// and 0.3 tall, and room above for a pole of length `pole`.
    pub(crate) fn on_the_ground(pole: f64) -> CartLayout {
        CartLayout {
            ground: 0.0,
            cart: (0.25, 0.0, 0.3),
            y: (-0.2, 0.4 + pole.max(1.0)),
        }
    }
}

/// A cart on a track between its bounds, with a pole of length `pole` from the pivot on the
/// cart's top, leaning `theta` from upright: CartPole's and the swing-up's picture, laid out as
/// `layout` says.
pub(crate) fn cart_and_pole(
    x: f64,
    theta: f64,
    pole: f64,
    x_threshold: f64,
    layout: &CartLayout,
    caption: String,
) -> Sketch {
    let half = x_threshold * 1.15;
    let CartLayout { ground, cart, y } = *layout;
    let (cart_half, bottom, top) = cart;
    let line = |points: Vec<(f64, f64)>, kind| Line { points, kind };
    Sketch {
        view: [-half, half, y.0, y.1],
        lines: vec![
            line(vec![(-half, ground), (half, ground)], LineKind::Ground),
            line(
                vec![(-x_threshold, ground), (-x_threshold, ground + 0.2)],
                LineKind::Marker,
            ),
            line(
                vec![(x_threshold, ground), (x_threshold, ground + 0.2)],
                LineKind::Marker,
            ),
            line(
                vec![(x, top), (x + pole * theta.sin(), top + pole * theta.cos())],
                LineKind::Body,
            ),
        ],
        boxes: vec![[x - cart_half, x + cart_half, bottom, top]],
        dots: vec![(x, top)],
        caption,
    }
}

/// A polyline and what it is.
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    pub points: Vec<(f64, f64)>,
    pub kind: LineKind,
}

/// How a line is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineKind {
    /// The ground, track or hill.
    Ground,
    /// A bound or goal marker.
    Marker,
    /// A pole or link.
    Body,
}

/// A task and its parameters: the runtime choice behind `--env` and a config's `[env]` table.
///
/// In a file it is a table with a `task` key naming it and the task's parameters beside it
/// (`task = "acrobot"`, `dt = 0.2`, ...); [`crate::store::upgrade`] reads older tables that
/// name no task.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "task", rename_all = "kebab-case")]
pub enum Task {
    #[serde(rename = "cartpole")]
    CartPole(cartpole::Params),
    Acrobot(acrobot::Params),
    MountainCar(mountain_car::Params),
    #[serde(rename = "cartpole-swingup")]
    CartPoleSwingUp(swingup::Params),
    /// Not a reference's task: CartPole's task on a laboratory rig's physics.
    #[serde(rename = "cartpole-physical")]
    CartPolePhysical(physical::Params),
    Pendulum(pendulum::Params),
    MountainCarContinuous(mountain_car_continuous::Params),
}

/// Runs `$body` with `$p` bound to the task's concrete parameters; `$D` names their type.
#[macro_export]
macro_rules! with_task {
    ($task:expr, $p:ident : $D:ident => $body:expr) => {
        match $task {
            $crate::tasks::Task::CartPole($p) => {
                #[allow(dead_code)]
                type $D = $crate::tasks::cartpole::Params;
                $body
            }
            $crate::tasks::Task::Acrobot($p) => {
                #[allow(dead_code)]
                type $D = $crate::tasks::acrobot::Params;
                $body
            }
            $crate::tasks::Task::MountainCar($p) => {
                #[allow(dead_code)]
                type $D = $crate::tasks::mountain_car::Params;
                $body
            }
            $crate::tasks::Task::CartPoleSwingUp($p) => {
                #[allow(dead_code)]
                type $D = $crate::tasks::swingup::Params;
                $body
            }
            $crate::tasks::Task::CartPolePhysical($p) => {
                #[allow(dead_code)]
                type $D = $crate::tasks::physical::Params;
                $body
            }
            $crate::tasks::Task::Pendulum($p) => {
                #[allow(dead_code)]
                type $D = $crate::tasks::pendulum::Params;
                $body
            }
            $crate::tasks::Task::MountainCarContinuous($p) => {
                #[allow(dead_code)]
                type $D = $crate::tasks::mountain_car_continuous::Params;
                $body
            }
        }
    };
}
pub use with_task;

/// A task name that is not one of ours.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("unknown task '{0}'; the tasks are: {names}", names = Task::all().map(|t| t.name()).join(", "))]
pub struct UnknownTask(pub String);

/// A change of a task's parameters that cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TaskError {
    #[error("task {task} has no parameter `{name}`; its parameters are: {known}")]
    NoSuchParameter {
        task: &'static str,
        name: String,
        known: String,
    },
    #[error("task {task}: parameter `{name}` cannot be {value}: {reason}")]
    BadValue {
        task: &'static str,
        name: String,
        /// The value as given (`absent` for none).
        value: String,
        reason: String,
    },
    #[error("task {task}: {source}")]
    Params {
        task: &'static str,
        source: ParamsError,
    },
}

impl Default for Task {
    fn default() -> Self {
        Task::CartPole(cartpole::Params::default())
    }
}

impl Task {
    /// The task family the learners are benchmarked on, with its reference parameters: the
    /// four reference tasks with discrete actions as their references define them.
    pub fn benchmark_defaults() -> [Task; 4] {
        [
            Task::CartPole(Default::default()),
            Task::Acrobot(Default::default()),
            Task::MountainCar(Default::default()),
            Task::CartPoleSwingUp(Default::default()),
        ]
    }

    /// Every task a reference defines, with its reference parameters: the benchmark's four,
    /// then the two whose references take only a continuous action.
    pub fn all_defaults() -> [Task; 6] {
        let [a, b, c, d] = Task::benchmark_defaults();
        [
            a,
            b,
            c,
            d,
            Task::Pendulum(Default::default()),
            Task::MountainCarContinuous(Default::default()),
        ]
    }

    /// The reference tasks and the physical cart-pole ([`physical`]), which is CartPole's task
    /// on other physics rather than a reference's.
    pub fn all() -> [Task; 7] {
        let [a, b, c, d, e, f] = Task::all_defaults();
        [a, b, c, d, Task::CartPolePhysical(Default::default()), e, f]
    }

    /// The task named `name` with its reference parameters.
    pub fn named(name: &str) -> Result<Task, UnknownTask> {
        Task::all()
            .into_iter()
            .find(|t| t.name() == name)
            .ok_or_else(|| UnknownTask(name.to_string()))
    }

    /// The `--env` name.
    pub fn name(&self) -> &'static str {
        with_task!(self, _p: D => D::NAME)
    }

    /// The task whose observations and actions this one shares, so that a policy of one acts
    /// in the other: `cartpole` for the physical cart-pole, each task's own name otherwise.
    pub fn family(&self) -> &'static str {
        match self {
            Task::CartPolePhysical(_) => "cartpole",
            other => other.name(),
        }
    }

    /// The reference implementation's id.
    pub fn reference(&self) -> &'static str {
        with_task!(self, _p: D => D::REFERENCE)
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        with_task!(self, _p: D => D::OBS)
    }

    /// Number of actions.
    pub fn actions(&self) -> usize {
        with_task!(self, _p: D => D::ACTION_NAMES.len())
    }

    /// The observed values' names.
    pub fn obs_names(&self) -> &'static [&'static str] {
        with_task!(self, _p: D => D::OBS_NAMES)
    }

    /// What each action does.
    pub fn action_names(&self) -> &'static [&'static str] {
        with_task!(self, _p: D => D::ACTION_NAMES)
    }

    /// The reference's reward threshold, where it defines one.
    pub fn reward_threshold(&self) -> Option<f64> {
        with_task!(self, _p: D => D::REWARD_THRESHOLD)
    }

    /// Per-dimension scale for `--obs-noise-scale`.
    pub fn obs_noise_reference(&self) -> &'static [f64] {
        with_task!(self, _p: D => D::OBS_NOISE_REFERENCE)
    }

    /// What a push is on this task.
    pub fn push(&self) -> Push {
        with_task!(self, _p: D => D::PUSH)
    }

    /// The physical parameters a user may sensibly vary mid-episode.
    pub fn tunable(&self) -> &'static [&'static str] {
        with_task!(self, _p: D => D::TUNABLE)
    }

    /// When an episode counts as a success.
    pub fn success(&self) -> Success {
        with_task!(self, _p: D => D::SUCCESS)
    }

    /// A plausible range of each observed value.
    pub fn obs_ranges(&self) -> &'static [(f64, f64)] {
        with_task!(self, _p: D => D::OBS_RANGES)
    }

    /// The observation a policy map holds the undrawn values at.
    pub fn reference_obs(&self) -> &'static [f64] {
        with_task!(self, _p: D => D::REFERENCE_OBS)
    }

    /// The two observed values a policy map draws by default.
    pub fn plot_axes(&self) -> (usize, usize) {
        with_task!(self, _p: D => D::PLOT_AXES)
    }

    /// The default bounds of the start draw that the reference's reset options `low` and
    /// `high` replace, if it has them.
    pub fn start_bounds(&self) -> Option<(f64, f64)> {
        with_task!(self, _p: D => D::START_BOUNDS)
    }

    /// The names of the reset options whose defaults [`Task::start_bounds`] are (`low` and
    /// `high`, or Pendulum's `x_init` and `y_init`).
    pub fn start_options(&self) -> (&'static str, &'static str) {
        with_task!(self, _p: D => D::START_OPTIONS)
    }

    /// The bounds of the reference's continuous action, for a task that has one.
    pub fn continuous_bounds(&self) -> Option<(f32, f32)> {
        with_task!(self, p: D => p.continuous_bounds())
    }

    /// How many of a state's `state_len` values are the reference's own state (see
    /// [`Dynamics::REFERENCE_STATE`]).
    pub fn reference_state_len(&self, state_len: usize) -> usize {
        with_task!(self, _p: D => D::REFERENCE_STATE.map_or(state_len, |n| n.min(state_len)))
    }

    /// The step limit.
    pub fn max_episode_steps(&self) -> Option<u32> {
        with_task!(self, p: D => p.max_episode_steps())
    }

    /// Simulated seconds per step.
    pub fn seconds_per_step(&self) -> f64 {
        with_task!(self, p: D => p.seconds_per_step())
    }

    /// Checks the parameters, naming the task.
    pub fn validate(&self) -> Result<(), TaskError> {
        let task = self.name();
        with_task!(self, p: D => p.validate()).map_err(|source| TaskError::Params { task, source })
    }

    /// The task with parameter `name` set to `value`, checked.
    pub fn with_parameter(&self, name: &str, value: f64) -> Result<Task, TaskError> {
        self.with_parameter_or_none(name, Some(value))
    }

    /// [`Task::with_parameter`], where `None` removes an optional parameter (a step limit that
    /// may be absent: `max_episode_steps = None` never truncates).
    pub fn with_parameter_or_none(
        &self,
        name: &str,
        value: Option<f64>,
    ) -> Result<Task, TaskError> {
        let task = self.name();
        let name = match name {
            "max_episode_steps" => with_task!(self, _p: D => D::STEP_LIMIT),
            other => other,
        };
        let mut map = match serde_json::to_value(self) {
            Ok(serde_json::Value::Object(m)) => m,
            _ => unreachable!("a task serialises as a table"),
        };
        let known =
            || map_keys(&serde_json::to_value(self).expect("task parameters always serialise"));
        if name == "task" || !map.contains_key(name) {
            return Err(TaskError::NoSuchParameter {
                task,
                name: name.to_string(),
                known: known(),
            });
        }
        let bad = |reason: String| TaskError::BadValue {
            task,
            name: name.to_string(),
            value: value.map_or("absent".to_string(), |v| v.to_string()),
            reason,
        };
        let Some(value) = value else {
            if !map[name].is_u64() && !map[name].is_null() {
                return Err(bad("only a step limit can be absent".into()));
            }
            map.insert(name.to_string(), serde_json::Value::Null);
            let changed: Task = serde_json::from_value(serde_json::Value::Object(map))
                .map_err(|_| bad("this step limit cannot be absent; give a number".into()))?;
            changed.validate()?;
            return Ok(changed);
        };
        // Step limits are the integer parameters (an absent limit is null); they take whole numbers.
        let number = if map[name].is_u64() || map[name].is_null() {
            if !(value.is_finite() && value >= 1.0 && value.fract() == 0.0 && value <= 1e9) {
                return Err(bad("a step limit is a whole number of at least 1".into()));
            }
            serde_json::Value::from(value as u64)
        } else {
            serde_json::Number::from_f64(value)
                .map(serde_json::Value::Number)
                .ok_or_else(|| bad("it must be a finite number".into()))?
        };
        map.insert(name.to_string(), number);
        let changed: Task = serde_json::from_value(serde_json::Value::Object(map))
            .map_err(|e| bad(e.to_string()))?;
        changed.validate()?;
        Ok(changed)
    }
}

fn map_keys(v: &serde_json::Value) -> String {
    v.as_object()
        .map(|o| {
            o.keys()
                .filter(|k| *k != "task")
                .cloned()
                .collect::<Vec<_>>()
                .join(", ")
        })
        .unwrap_or_default()
}

/// An `--env` that names no task and no readable task file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TaskArgError {
    #[error(transparent)]
    Unknown(#[from] UnknownTask),
    #[error(
        "cannot read the task file '{path}': {reason}; a task file holds an [env] table as a config's does (task = \"cartpole-physical\" and its parameters), as `cartpole identify` writes one"
    )]
    File { path: String, reason: String },
}

impl Task {
    /// The task of a task file: a TOML file whose `[env]` table (or, without one, whose top
    /// level) names a task and its parameters, as a config's `[env]` does.
    pub fn from_file(path: &std::path::Path) -> Result<Task, TaskArgError> {
        let fail = |reason: String| TaskArgError::File {
            path: path.display().to_string(),
            reason,
        };
        let text = std::fs::read_to_string(path).map_err(|e| fail(e.to_string()))?;
        let mut table: toml::Table = toml::from_str(&text).map_err(|e| fail(e.to_string()))?;
        let env = match table.remove("env") {
            Some(toml::Value::Table(t)) => t,
            Some(_) => return Err(fail("`env` is not a table".to_string())),
            None => table,
        };
        let value = serde_json::to_value(env).map_err(|e| fail(e.to_string()))?;
        let task = serde_task::deserialize(value).map_err(|e| fail(e.to_string()))?;
        task.validate().map_err(|e| fail(e.to_string()))?;
        Ok(task)
    }
}

/// A task name, or the path of a task file ([`Task::from_file`]).
impl std::str::FromStr for Task {
    type Err = TaskArgError;
    fn from_str(s: &str) -> Result<Task, TaskArgError> {
        match Task::named(s) {
            Ok(task) => Ok(task),
            Err(unknown) => {
                let path = std::path::Path::new(s);
                if path.extension().is_some_and(|e| e == "toml") || path.is_file() {
                    Task::from_file(path)
                } else {
                    Err(unknown.into())
                }
            }
        }
    }
}

/// A [`Task`] in a config, read with messages that name the problem: a missing or unknown
/// `task`, or a parameter that task does not have (`#[serde(with = "crate::tasks::serde_task")]`).
pub mod serde_task {
    use super::Task;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(task: &Task, s: S) -> Result<S::Ok, S::Error> {
        task.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Task, D::Error> {
        let value = serde_json::Value::deserialize(d)?;
        let serde_json::Value::Object(map) = &value else {
            return Err(serde::de::Error::custom(
                "the environment must be a table with a `task` key and the task's parameters",
            ));
        };
        let name = match map.get("task") {
            Some(serde_json::Value::String(s)) => s.clone(),
            None => {
                return Err(serde::de::Error::custom(
                    "the environment names no task; add `task = \"cartpole\"` (or acrobot, mountain-car, cartpole-swingup, cartpole-physical, pendulum, mountain-car-continuous)",
                ));
            }
            Some(other) => {
                return Err(serde::de::Error::custom(format!(
                    "`task` must be a task name such as \"acrobot\", not {other}"
                )));
            }
        };
        if Task::named(&name).is_err() {
            return Err(serde::de::Error::custom(super::UnknownTask(name)));
        }
        serde_json::from_value(value)
            .map_err(|e| serde::de::Error::custom(format!("[env] of task {name}: {e}")))
    }
}

/// One environment of any task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Env {
    #[serde(rename = "cartpole")]
    CartPole(Episode<cartpole::Params>),
    Acrobot(Episode<acrobot::Params>),
    MountainCar(Episode<mountain_car::Params>),
    #[serde(rename = "cartpole-swingup")]
    CartPoleSwingUp(Episode<swingup::Params>),
    #[serde(rename = "cartpole-physical")]
    CartPolePhysical(Episode<physical::Params>),
    Pendulum(Episode<pendulum::Params>),
    MountainCarContinuous(Episode<mountain_car_continuous::Params>),
}

/// Runs `$body` with `$e` bound to the inner value of whichever task variant of enum `$enum`
/// ([`Env`] or [`VecEnv`]) `$v` is.
macro_rules! each_variant {
    ($enum:ident, $v:expr, $e:ident => $body:expr) => {
        match $v {
            $enum::CartPole($e) => $body,
            $enum::Acrobot($e) => $body,
            $enum::MountainCar($e) => $body,
            $enum::CartPoleSwingUp($e) => $body,
            $enum::CartPolePhysical($e) => $body,
            $enum::Pendulum($e) => $body,
            $enum::MountainCarContinuous($e) => $body,
        }
    };
}

impl Env {
    /// The environment whose resets follow the reference's `reset(seed=seed)` and then
    /// `reset()`; the first episode has started.
    pub fn new(task: &Task, seed: u64) -> Env {
        match *task {
            Task::CartPole(p) => Env::CartPole(Episode::new(p, seed)),
            Task::Acrobot(p) => Env::Acrobot(Episode::new(p, seed)),
            Task::MountainCar(p) => Env::MountainCar(Episode::new(p, seed)),
            Task::CartPoleSwingUp(p) => Env::CartPoleSwingUp(Episode::new(p, seed)),
            Task::CartPolePhysical(p) => Env::CartPolePhysical(Episode::new(p, seed)),
            Task::Pendulum(p) => Env::Pendulum(Episode::new(p, seed)),
            Task::MountainCarContinuous(p) => Env::MountainCarContinuous(Episode::new(p, seed)),
        }
    }

    /// The task and its parameters.
    pub fn task(&self) -> Task {
        match self {
            Env::CartPole(e) => Task::CartPole(*e.params()),
            Env::Acrobot(e) => Task::Acrobot(*e.params()),
            Env::MountainCar(e) => Task::MountainCar(*e.params()),
            Env::CartPoleSwingUp(e) => Task::CartPoleSwingUp(*e.params()),
            Env::CartPolePhysical(e) => Task::CartPolePhysical(*e.params()),
            Env::Pendulum(e) => Task::Pendulum(*e.params()),
            Env::MountainCarContinuous(e) => Task::MountainCarContinuous(*e.params()),
        }
    }

    /// Starts a new episode from the environment's generator.
    pub fn reset(&mut self) {
        each_variant!(Env, self, e => e.reset())
    }

    /// Takes action `action` (0-based index) in the running episode.
    pub fn step(&mut self, action: usize) -> Result<StepResult, EnvError> {
        each_variant!(Env, self, e => e.step(action, 0.0))
    }

    /// Takes action `action` with `push` added to the actuation ([`Task::push`] says what it
    /// acts on; tasks without pushes ignore it).
    pub fn step_pushed(&mut self, action: usize, push: f64) -> Result<StepResult, EnvError> {
        each_variant!(Env, self, e => e.step(action, push))
    }

    /// Takes the continuous action `action` (clipped into [`Task::continuous_bounds`] as the
    /// reference clips it) with `push` added to the actuation.
    pub fn step_continuous(&mut self, action: f32, push: f64) -> Result<StepResult, EnvError> {
        each_variant!(Env, self, e => e.step_continuous(action, push))
    }

    /// Changes the physics to `task`'s parameters (the same task); the episode goes on from its
    /// state. Whether it did: a task of another kind changes nothing.
    #[must_use]
    pub fn set_task(&mut self, task: &Task) -> bool {
        match (self, task) {
            (Env::CartPole(e), Task::CartPole(p)) => e.set_params(*p),
            (Env::Acrobot(e), Task::Acrobot(p)) => e.set_params(*p),
            (Env::MountainCar(e), Task::MountainCar(p)) => e.set_params(*p),
            (Env::CartPoleSwingUp(e), Task::CartPoleSwingUp(p)) => e.set_params(*p),
            (Env::CartPolePhysical(e), Task::CartPolePhysical(p)) => e.set_params(*p),
            (Env::Pendulum(e), Task::Pendulum(p)) => e.set_params(*p),
            (Env::MountainCarContinuous(e), Task::MountainCarContinuous(p)) => e.set_params(*p),
            _ => return false,
        }
        true
    }

    /// The current observation.
    pub fn observation(&self) -> Obs {
        each_variant!(Env, self, e => e.observation())
    }

    /// The exact state's values.
    pub fn state(&self) -> Vec<f64> {
        each_variant!(Env, self, e => e.state().as_ref().to_vec())
    }

    /// Where the episode stands.
    pub fn status(&self) -> Status {
        each_variant!(Env, self, e => e.status())
    }

    /// Steps in the current episode.
    pub fn steps(&self) -> u32 {
        each_variant!(Env, self, e => e.steps())
    }

    /// Starts a new episode drawn between `low` and `high` (the reference's
    /// `reset(options={"low": low, "high": high})`); see [`Task::start_bounds`].
    pub fn reset_between(&mut self, low: f64, high: f64) {
        each_variant!(Env, self, e => e.reset_between(low, high))
    }

    /// The environment's generator.
    pub fn rng(&self) -> &Rng {
        each_variant!(Env, self, e => e.rng())
    }

    /// Replaces the environment's generator.
    pub fn set_rng(&mut self, rng: Rng) {
        each_variant!(Env, self, e => e.set_rng(rng))
    }
}

/// Many environments of one task, stepped together.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum VecEnv {
    #[serde(rename = "cartpole")]
    CartPole(Batch<cartpole::Params>),
    Acrobot(Batch<acrobot::Params>),
    MountainCar(Batch<mountain_car::Params>),
    #[serde(rename = "cartpole-swingup")]
    CartPoleSwingUp(Batch<swingup::Params>),
    #[serde(rename = "cartpole-physical")]
    CartPolePhysical(Batch<physical::Params>),
    Pendulum(Batch<pendulum::Params>),
    MountainCarContinuous(Batch<mountain_car_continuous::Params>),
}

impl VecEnv {
    /// One lane per seed, lane `i` started as `Env::new(task, seeds[i])` starts.
    pub fn new(task: &Task, seeds: impl IntoIterator<Item = u64>) -> VecEnv {
        match *task {
            Task::CartPole(p) => VecEnv::CartPole(Batch::new(p, seeds)),
            Task::Acrobot(p) => VecEnv::Acrobot(Batch::new(p, seeds)),
            Task::MountainCar(p) => VecEnv::MountainCar(Batch::new(p, seeds)),
            Task::CartPoleSwingUp(p) => VecEnv::CartPoleSwingUp(Batch::new(p, seeds)),
            Task::CartPolePhysical(p) => VecEnv::CartPolePhysical(Batch::new(p, seeds)),
            Task::Pendulum(p) => VecEnv::Pendulum(Batch::new(p, seeds)),
            Task::MountainCarContinuous(p) => VecEnv::MountainCarContinuous(Batch::new(p, seeds)),
        }
    }

    /// Number of lanes.
    pub fn len(&self) -> usize {
        each_variant!(VecEnv, self, b => b.len())
    }

    /// The continuous step with next-step autoreset (see [`Batch::step_autoreset`]): lane `i`
    /// takes `actions[i]`, clipped as the reference clips it.
    ///
    /// # Panics
    /// If there is not one action per lane (and one result of each kind).
    pub fn step_continuous_autoreset(
        &mut self,
        actions: &[f32],
        autoreset: &mut [bool],
        out: LaneResults,
    ) -> Result<(), EnvError> {
        each_variant!(VecEnv, self, b => b.step_continuous_autoreset(actions, autoreset, out))
    }

    /// Steps every running lane with its continuous action, `pushes` added where given;
    /// finished lanes keep their final state.
    ///
    /// # Panics
    /// If there is not one action (and push) per lane.
    pub fn step_continuous(
        &mut self,
        actions: &[f32],
        pushes: Option<&[f64]>,
    ) -> Result<(), EnvError> {
        each_variant!(VecEnv, self, b => b.step_continuous(actions, pushes))
    }

    /// Whether every lane has each of its parts (see [`Batch::lanes_agree`]).
    pub fn lanes_agree(&self) -> bool {
        each_variant!(VecEnv, self, b => b.lanes_agree())
    }

    /// The task and parameters every lane runs.
    pub fn task(&self) -> Task {
        match self {
            VecEnv::CartPole(b) => Task::CartPole(*b.params()),
            VecEnv::Acrobot(b) => Task::Acrobot(*b.params()),
            VecEnv::MountainCar(b) => Task::MountainCar(*b.params()),
            VecEnv::CartPoleSwingUp(b) => Task::CartPoleSwingUp(*b.params()),
            VecEnv::CartPolePhysical(b) => Task::CartPolePhysical(*b.params()),
            VecEnv::Pendulum(b) => Task::Pendulum(*b.params()),
            VecEnv::MountainCarContinuous(b) => Task::MountainCarContinuous(*b.params()),
        }
    }

    /// Whether there are no lanes.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Steps every running lane with its action; finished lanes keep their final state.
    pub fn step(&mut self, actions: &[usize]) {
        each_variant!(VecEnv, self, b => b.step(actions, None))
    }

    /// [`VecEnv::step`] with a push added to each lane's actuation.
    pub fn step_pushed(&mut self, actions: &[usize], pushes: &[f64]) {
        each_variant!(VecEnv, self, b => b.step(actions, Some(pushes)))
    }

    /// One step with Gymnasium's next-step autoreset ([`Batch::step_autoreset`]).
    pub fn step_autoreset(&mut self, actions: &[usize], autoreset: &mut [bool], out: LaneResults) {
        each_variant!(VecEnv, self, b => b.step_autoreset(actions, autoreset, out))
    }

    /// Starts a new episode in every finished lane; returns how many.
    pub fn reset_done(&mut self) -> usize {
        each_variant!(VecEnv, self, b => b.reset_done())
    }

    /// Starts a new episode in lane `i` from its own generator.
    pub fn reset_lane(&mut self, i: usize) {
        each_variant!(VecEnv, self, b => b.reset_lane(i))
    }

    /// Starts a new episode in lane `i` drawn between `low` and `high`.
    pub fn reset_lane_between(&mut self, i: usize, low: f64, high: f64) {
        each_variant!(VecEnv, self, b => b.reset_lane_between(i, low, high))
    }

    /// Starts a new episode in lane `i` from a generator seeded with `seed`, drawn between
    /// `low` and `high`.
    pub fn reseed_lane_between(&mut self, i: usize, seed: u64, low: f64, high: f64) {
        each_variant!(VecEnv, self, b => b.reseed_lane_between(i, seed, low, high))
    }

    /// Starts a new episode in lane `i` from a generator seeded with `seed`.
    pub fn reseed_lane(&mut self, i: usize, seed: u64) {
        each_variant!(VecEnv, self, b => b.reseed_lane(i, seed))
    }

    /// Lane `i`'s observed values in `f64`, before the `f32` cast.
    pub fn observe_f64(&self, i: usize, out: &mut [f64]) {
        each_variant!(VecEnv, self, b => b.observe_f64(i, out))
    }

    /// Lane `i`'s observation.
    pub fn observe(&self, i: usize, out: &mut [f32]) {
        each_variant!(VecEnv, self, b => b.observe(i, out))
    }

    /// Lane `i`'s exact state values.
    pub fn state(&self, i: usize) -> Vec<f64> {
        each_variant!(VecEnv, self, b => b.state(i).as_ref().to_vec())
    }

    /// Lane `i`'s status.
    pub fn status(&self, i: usize) -> Status {
        each_variant!(VecEnv, self, b => b.status(i))
    }

    /// Steps in lane `i`'s current episode.
    pub fn steps(&self, i: usize) -> u32 {
        each_variant!(VecEnv, self, b => b.steps(i))
    }

    /// The reward of lane `i`'s last step.
    pub fn last_reward(&self, i: usize) -> f64 {
        each_variant!(VecEnv, self, b => b.last_reward(i))
    }

    /// Return of lane `i`'s current episode so far.
    pub fn episode_return(&self, i: usize) -> f64 {
        each_variant!(VecEnv, self, b => b.episode_return(i))
    }
}

impl Task {
    /// What a state (as values, from [`Env::state`] or [`VecEnv::state`]) looks like.
    ///
    /// # Panics
    /// If `state` does not have the task's state width.
    pub fn sketch(&self, state: &[f64]) -> Sketch {
        fn typed<D: Dynamics>(p: &D, state: &[f64]) -> Sketch {
            let Ok(s) = D::State::try_from(state) else {
                panic!("a {} state has its own width, not {}", D::NAME, state.len())
            };
            p.sketch(&s)
        }
        with_task!(self, p: D => typed::<D>(p, state))
    }
}

/// An observation: up to [`MAX_OBS`] values, as many as the task observes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obs {
    values: [f32; MAX_OBS],
    len: usize,
}

impl Obs {
    /// `len` zeros.
    #[inline]
    pub fn zeros(len: usize) -> Obs {
        assert!(len <= MAX_OBS, "observations have at most {MAX_OBS} values");
        Obs {
            values: [0.0; MAX_OBS],
            len,
        }
    }
}

impl std::ops::Deref for Obs {
    type Target = [f32];
    #[inline]
    fn deref(&self) -> &[f32] {
        &self.values[..self.len]
    }
}

impl std::ops::DerefMut for Obs {
    #[inline]
    fn deref_mut(&mut self) -> &mut [f32] {
        &mut self.values[..self.len]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_start_bounds_draw_the_usual_start() {
        fn check<D: Dynamics>(p: &D) {
            let mut a = crate::rng::seeded(5);
            let mut b = crate::rng::seeded(5);
            let usual = p.start(&mut a);
            match D::START_BOUNDS {
                Some((low, high)) => {
                    assert_eq!(p.start_between(&mut b, low, high), usual, "{}", D::NAME);
                    let narrow = p.start_between(&mut crate::rng::seeded(5), 0.25, 0.25);
                    assert!(
                        narrow.as_ref().iter().any(|&v| v.abs() <= 0.25 && v != 0.0),
                        "{}",
                        D::NAME
                    );
                    if D::START_OPTIONS == ("low", "high") {
                        assert!(
                            narrow
                                .as_ref()
                                .iter()
                                .any(|&v| v == 0.25 || v == 0.25f32 as f64)
                        );
                    }
                }
                None => assert_eq!(p.start_between(&mut b, 0.0, 1.0), usual, "{}", D::NAME),
            }
        }
        for task in Task::all_defaults() {
            with_task!(&task, p: D => check::<D>(p));
        }
    }

    #[test]
    fn a_push_is_in_the_unit_of_the_actuation_and_none_changes_nothing() {
        // (task, action, push of one action's worth, the action it then equals)
        fn check<D: Dynamics>(p: &D, action: usize, push: f64, same_as: usize) {
            let mut rng = crate::rng::seeded(3);
            let s = p.start(&mut rng);
            // The physics: the reference's part of the state (the pendulum's cost, kept beside
            // it, charges the action and not the push).
            let stepped = |a: usize, f: f64| {
                D::reference_part(&p.step(&s, a, f, &mut crate::rng::seeded(4))).to_vec()
            };
            assert_eq!(stepped(action, push), stepped(same_as, 0.0), "{}", D::NAME);
            assert_ne!(stepped(action, 0.0), stepped(same_as, 0.0), "{}", D::NAME);
            assert!(push.abs() <= D::PUSH.max && D::PUSH.typical <= D::PUSH.max);
            let defaults = serde_json::to_value(p).unwrap();
            for name in D::TUNABLE {
                assert!(defaults[name].as_f64().is_some_and(|v| v > 0.0), "{name}");
            }
        }
        for task in Task::all_defaults() {
            let (action, push, same_as) = match task.name() {
                "cartpole" => (0, 20.0, 1),
                "cartpole-swingup" => (1, 10.0, 2),
                "pendulum" => (1, 2.0, 2),
                _ => (1, 1.0, 2),
            };
            with_task!(&task, p: D => check::<D>(p, action, push, same_as));
        }
    }

    #[test]
    fn a_step_limit_can_be_removed_and_other_parameters_cannot() {
        let cartpole = Task::named("cartpole").unwrap();
        let unlimited = cartpole
            .with_parameter_or_none("max_episode_steps", None)
            .unwrap();
        assert_eq!(unlimited.max_episode_steps(), None);
        assert_eq!(
            unlimited
                .with_parameter("max_episode_steps", 7.0)
                .unwrap()
                .max_episode_steps(),
            Some(7)
        );
        let err = cartpole
            .with_parameter_or_none("gravity", None)
            .unwrap_err()
            .to_string();
        assert!(err.contains("only a step limit can be absent"), "{err}");
        // The swing-up's limit is its own parameter and always present.
        let swingup = Task::named("cartpole-swingup").unwrap();
        let err = swingup
            .with_parameter_or_none("time_limit", None)
            .unwrap_err()
            .to_string();
        assert!(err.contains("cannot be absent"), "{err}");
        // Its limit answers to the name every other task's does.
        let longer = swingup
            .with_parameter("max_episode_steps", 10_000.0)
            .unwrap();
        assert_eq!(longer.max_episode_steps(), Some(10_000));
        assert_eq!(
            longer,
            swingup.with_parameter("time_limit", 10_000.0).unwrap()
        );
    }
}
