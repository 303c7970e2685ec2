//! `cartpole_rl._core`: the project's tasks, batched tasks, saved policies and trainers for
//! Python.
//!
//! This is the Rust half of the `cartpole_rl` Python package; the Python half
//! (`python/cartpole_rl/`) wraps these classes in Gymnasium's `Env` and `VectorEnv` and
//! registers the ids. Everything here runs the main crate's own code: the tasks are
//! `cartpole_rl::tasks`, the policies `cartpole_rl::learners::load_model`. Misuse from Python
//! (an unknown task or parameter, an action out of range, a step before reset or after the end,
//! a damaged model) raises an exception with the reason; nothing here panics on input.

mod train;

use std::hash::{BuildHasher, Hasher};
use std::path::PathBuf;

use cartpole_rl::learners::dqn::checkpoint;
use cartpole_rl::learners::dqn::config::Backend;
use cartpole_rl::learners::population::greedy::GreedyPolicy;
use cartpole_rl::learners::{LoadedModel, ModelKind, load_model};
use cartpole_rl::report::{plot, render};
use cartpole_rl::rng;
use cartpole_rl::tasks::{self, Task};
use numpy::ndarray::Array3;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2,
    PyReadwriteArray1, PyReadwriteArray2, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyFileNotFoundError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

/// A task by name with parameters changed from a dict (`None` removes a step limit).
fn task_from(name: &str, params: Option<&Bound<'_, PyDict>>) -> PyResult<Task> {
    let mut task = Task::named(name).map_err(|e| PyValueError::new_err(e.to_string()))?;
    if let Some(params) = params {
        for (key, value) in params.iter() {
            let key: String = key.extract().map_err(|_| {
                PyValueError::new_err(format!("parameter names are strings, not {key}"))
            })?;
            let value: Option<f64> = if value.is_none() {
                None
            } else {
                Some(value.extract().map_err(|_| {
                    PyValueError::new_err(format!(
                        "parameter `{key}` of {name} must be a number (or None for no step limit), not {value}"
                    ))
                })?)
            };
            task = task
                .with_parameter_or_none(&key, value)
                .map_err(|e| PyValueError::new_err(e.to_string()))?;
        }
    }
    Ok(task)
}

/// A seed from the process's hashing entropy, for `reset(seed=None)` before any seed was given
/// (Gymnasium then seeds from the operating system's entropy too).
fn fresh_seed() -> u64 {
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u128(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos()),
    );
    h.finish()
}

/// The task's parameters as JSON text (every parameter, with `task` naming it).
fn task_json(task: &Task) -> PyResult<String> {
    serde_json::to_string(task).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// The tasks: one dict each with its name, reference, observation width, names and plausible
/// ranges, actions, reward threshold, step limit and seconds per step.
#[pyfunction]
#[pyo3(name = "tasks")]
fn task_list(py: Python<'_>) -> PyResult<Vec<Bound<'_, PyDict>>> {
    Task::all_defaults()
        .iter()
        .map(|t| {
            let d = PyDict::new(py);
            d.set_item("name", t.name())?;
            d.set_item("reference", t.reference())?;
            d.set_item("obs_dim", t.obs_dim())?;
            d.set_item("obs_names", t.obs_names().to_vec())?;
            d.set_item("obs_ranges", t.obs_ranges().to_vec())?;
            d.set_item("actions", t.actions())?;
            d.set_item("action_names", t.action_names().to_vec())?;
            d.set_item("reward_threshold", t.reward_threshold())?;
            d.set_item("max_episode_steps", t.max_episode_steps())?;
            d.set_item("seconds_per_step", t.seconds_per_step())?;
            d.set_item("start_bounds", t.start_bounds())?;
            d.set_item("start_options", t.start_options())?;
            d.set_item("continuous_bounds", t.continuous_bounds())?;
            Ok(d)
        })
        .collect()
}

fn reset_needed(what: &str) -> PyErr {
    PyRuntimeError::new_err(format!("{what} called before reset; call reset first"))
}

fn action_error(action: i64, task: &Task) -> PyErr {
    PyValueError::new_err(format!(
        "action {action} does not exist in {}; its actions are 0 to {} ({})",
        task.name(),
        task.actions() - 1,
        task.action_names().join(", ")
    ))
}

/// Reset bounds are for tasks whose reference takes them, finite and in order.
fn check_bounds(task: &Task, bounds: Option<(f64, f64)>) -> PyResult<()> {
    let Some((low, high)) = bounds else {
        return Ok(());
    };
    if task.start_bounds().is_none() {
        return Err(PyValueError::new_err(format!(
            "{} draws its start without bounds; its reset takes no low or high",
            task.name()
        )));
    }
    let (first, second) = task.start_options();
    if !(low.is_finite() && high.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "reset options must be finite, not {first} {low}, {second} {high}"
        )));
    }
    if (first, second) == ("low", "high") && low > high {
        return Err(PyValueError::new_err(format!(
            "reset bounds must be finite with low <= high, not low {low}, high {high}"
        )));
    }
    Ok(())
}

fn check_action(action: i64, task: &Task) -> PyResult<usize> {
    usize::try_from(action)
        .ok()
        .filter(|&a| a < task.actions())
        .ok_or_else(|| action_error(action, task))
}

/// A continuous action `action` of `task` (`lane` names its lane in a message), refused with
/// the reason when the task has no continuous action or the action lies outside its bounds.
fn check_continuous(action: f32, task: &Task, lane: &str) -> PyResult<f32> {
    let Some((low, high)) = task.continuous_bounds() else {
        return Err(PyValueError::new_err(
            tasks::EnvError::NotContinuous { task: task.name() }.to_string(),
        ));
    };
    if (low..=high).contains(&action) {
        Ok(action)
    } else {
        Err(PyValueError::new_err(format!(
            "{lane}action {action} is outside the action space [{low}, {high}]"
        )))
    }
}

/// The reference's own part of a state (`env.unwrapped.state`).
fn reference_state(task: &Task, state: Vec<f64>) -> Vec<f64> {
    let n = task.reference_state_len(state.len());
    state[..n].to_vec()
}

/// One environment of a task, as the reference steps it.
#[pyclass(module = "cartpole_rl._core")]
struct Env {
    env: tasks::Env,
    task: Task,
    /// An episode has started (a step is allowed once it has).
    started: bool,
    /// The generator was seeded or set (a reset without a seed draws from it).
    seeded: bool,
}

impl Env {
    fn observation<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, &self.env.observation())
    }

    fn finish<'py>(
        &self,
        py: Python<'py>,
        step: Result<tasks::StepResult, tasks::EnvError>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, f64, bool, bool)> {
        let r = step.map_err(|e| match e {
            tasks::EnvError::EpisodeOver { .. } => PyRuntimeError::new_err(e.to_string()),
            tasks::EnvError::Action { .. } | tasks::EnvError::NotContinuous { .. } => {
                PyValueError::new_err(e.to_string())
            }
        })?;
        Ok((self.observation(py), r.reward, r.terminated, r.truncated))
    }
}

#[pymethods]
impl Env {
    #[new]
    #[pyo3(signature = (task, params=None))]
    fn new(task: &str, params: Option<&Bound<'_, PyDict>>) -> PyResult<Env> {
        let task = task_from(task, params)?;
        Ok(Env {
            env: tasks::Env::new(&task, 0),
            task,
            started: false,
            seeded: false,
        })
    }

    /// Starts an episode: from a generator seeded with `seed` (as the reference's
    /// `reset(seed=seed)`), or from the environment's own generator; with `bounds`, drawn
    /// between them (the reference's `reset(options={"low": ..., "high": ...})`). Returns the
    /// observation.
    #[pyo3(signature = (seed=None, bounds=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        bounds: Option<(f64, f64)>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        check_bounds(&self.task, bounds)?;
        let seed = match seed {
            None if !self.seeded => Some(fresh_seed()),
            seed => seed,
        };
        match (seed, bounds) {
            (Some(seed), None) => self.env = tasks::Env::new(&self.task, seed),
            (Some(seed), Some((low, high))) => {
                // A new environment draws its usual start: draw again, from the freshly
                // seeded generator, between the bounds.
                self.env = tasks::Env::new(&self.task, seed);
                self.env.set_rng(rng::seeded(seed));
                self.env.reset_between(low, high);
            }
            (None, None) => self.env.reset(),
            (None, Some((low, high))) => self.env.reset_between(low, high),
        }
        self.started = true;
        self.seeded = true;
        Ok(self.observation(py))
    }

    /// Takes action index `action`: `(observation, reward, terminated, truncated)`.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: i64,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, f64, bool, bool)> {
        if !self.started {
            return Err(reset_needed("step"));
        }
        let action = check_action(action, &self.task)?;
        let result = self.env.step(action);
        self.finish(py, result)
    }

    /// The continuous action of a task that has one (cast to float32, as its action space
    /// holds it), inside the action space's bounds.
    fn step_continuous<'py>(
        &mut self,
        py: Python<'py>,
        action: f64,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, f64, bool, bool)> {
        if !self.started {
            return Err(reset_needed("step"));
        }
        let action = check_continuous(action as f32, &self.task, "")?;
        let result = self.env.step_continuous(action, 0.0);
        self.finish(py, result)
    }

    /// The exact state, as the reference's `env.unwrapped.state` holds it (float64).
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, reference_state(&self.task, self.env.state()))
    }

    /// The task's name.
    #[getter]
    fn task(&self) -> &'static str {
        self.task.name()
    }

    /// Every parameter as JSON text.
    #[getter]
    fn parameters(&self) -> PyResult<String> {
        task_json(&self.task)
    }

    /// Pickling and copying: the whole state (parameters, physical state, step count, episode
    /// status, the generator's exact state) as bytes, which `_restore_env` turns back into an
    /// env that goes on bit for bit as this one would.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Reduced<'py>> {
        let this = slf.borrow();
        let bytes = serde_json::to_vec(&(&this.env, this.started, this.seeded))
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        reduced(slf.py(), &RESTORE_ENV, "_restore_env", &bytes)
    }

    /// The generator as NumPy's `PCG64` state names it: `(state, inc)`.
    fn rng_state(&self) -> (u128, u128) {
        rng::pcg_state(self.env.rng())
    }

    /// Replaces the generator with NumPy's `PCG64` in state `(state, inc)`.
    fn set_rng_state(&mut self, state: u128, inc: u128) -> PyResult<()> {
        let rng = rng::from_pcg_state(state, inc).ok_or_else(|| {
            PyValueError::new_err(format!("{inc} is not a PCG64 increment (they are odd)"))
        })?;
        self.env.set_rng(rng);
        self.seeded = true;
        Ok(())
    }

    /// The state drawn as an RGB image, `[height, width, 3]` bytes.
    fn render_rgb<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let caption = self.task.reference();
        let (w, h, rgb) = plot::frame_rgb(
            &self.task,
            &self.env.state(),
            self.env.steps() as usize,
            caption,
        )
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        let image = Array3::from_shape_vec((h as usize, w as usize, 3), rgb)
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        Ok(image.into_pyarray(py))
    }

    /// The state drawn in text, as `cartpole evaluate --render` draws it.
    fn render_text(&self) -> String {
        render::frame(
            &self.task.sketch(&self.env.state()),
            self.env.steps(),
            self.task.max_episode_steps(),
            0.0,
        )
    }
}

/// Lanes per part at least: below this, a thread's share is not worth handing over
/// (CartPole's vector step measured 2,048 lanes in two parts slower than in one, 4,096 faster;
/// docs/performance.md, "The Python vector env").
const MIN_PART: usize = 2048;

/// What `__reduce__` returns: the function that rebuilds the object, and its state's bytes.
type Reduced<'py> = (Bound<'py, PyAny>, (Bound<'py, PyBytes>,));

/// `__reduce__`'s answer: the module's own function `name` (pickle checks that it is the
/// module's), looked up once into `cell`, with `state`.
fn reduced<'py>(
    py: Python<'py>,
    cell: &'static pyo3::sync::PyOnceLock<Py<PyAny>>,
    name: &str,
    state: &[u8],
) -> PyResult<Reduced<'py>> {
    let restore = cell.get_or_try_init(py, || {
        PyResult::Ok(py.import("cartpole_rl._core")?.getattr(name)?.unbind())
    })?;
    Ok((restore.bind(py).clone(), (PyBytes::new(py, state),)))
}

/// `Env.__reduce__`'s function, looked up once.
static RESTORE_ENV: pyo3::sync::PyOnceLock<Py<PyAny>> = pyo3::sync::PyOnceLock::new();

/// The env a pickle's bytes hold, checked.
#[pyfunction(name = "_restore_env")]
fn restore_env(state: &[u8]) -> PyResult<Env> {
    Env::from_state(state)
}

impl Env {
    fn from_state(state: &[u8]) -> PyResult<Env> {
        let (env, started, seeded): (tasks::Env, bool, bool) = serde_json::from_slice(state)
            .map_err(|e| PyValueError::new_err(format!("not a pickled environment: {e}")))?;
        let task = env.task();
        task.validate()
            .map_err(|e| PyValueError::new_err(format!("not a pickled environment: {e}")))?;
        Ok(Env {
            env,
            task,
            started,
            seeded,
        })
    }
}

/// Many lanes of one task, with Gymnasium's next-step autoreset: a lane whose episode ended
/// is reset by the following `step`, which ignores its action and reports reward 0 and no end.
///
/// The lanes are split into contiguous parts, one per thread of the pool (each of at least
/// [`MIN_PART`] lanes), stepped in parallel. Lanes share nothing, so the results do not depend
/// on the split.
#[pyclass(module = "cartpole_rl._core")]
struct VecEnv {
    parts: Vec<tasks::VecEnv>,
    /// Lanes of every part but the last (which may have fewer).
    part_len: usize,
    lanes: usize,
    task: Task,
    started: bool,
    /// Lanes to reset at the next step.
    autoreset: Vec<bool>,
    /// Scratch: the actions as indices.
    actions: Vec<usize>,
}

impl VecEnv {
    /// A step is allowed (an episode has started) and has one action per lane.
    fn check_step(&self, actions: usize) -> PyResult<()> {
        if !self.started {
            return Err(reset_needed("step"));
        }
        if actions != self.lanes {
            return Err(PyValueError::new_err(format!(
                "{actions} actions for {} lanes; give one per lane",
                self.lanes
            )));
        }
        Ok(())
    }

    /// Steps every part in parallel with `step(part, its first lane, its autoreset flags, its
    /// results)`, after checking the result buffers' shapes.
    fn step_parts(
        &mut self,
        py: Python<'_>,
        obs: &mut PyReadwriteArray2<'_, f32>,
        rewards: &mut PyReadwriteArray1<'_, f64>,
        terminated: &mut PyReadwriteArray1<'_, bool>,
        truncated: &mut PyReadwriteArray1<'_, bool>,
        step: impl Fn(&mut tasks::VecEnv, usize, &mut [bool], tasks::LaneResults) + Sync,
    ) -> PyResult<()> {
        let n = self.lanes;
        let width = self.task.obs_dim();
        if obs.shape() != [n, width] {
            return Err(PyValueError::new_err(format!(
                "the observation buffer must have shape ({n}, {width})"
            )));
        }
        let obs = contiguous(obs.as_slice_mut(), "the observation buffer")?;
        let rewards = contiguous(rewards.as_slice_mut(), "the rewards")?;
        let terminated = contiguous(terminated.as_slice_mut(), "the terminated flags")?;
        let truncated = contiguous(truncated.as_slice_mut(), "the truncated flags")?;
        if rewards.len() != n || terminated.len() != n || truncated.len() != n {
            return Err(PyValueError::new_err(format!(
                "rewards and flags need {n} values each"
            )));
        }
        let len = self.part_len;
        py.detach(|| {
            use rayon::prelude::*;
            self.parts
                .par_iter_mut()
                .enumerate()
                .zip(self.autoreset.par_chunks_mut(len))
                .zip(obs.par_chunks_mut(len * width))
                .zip(rewards.par_chunks_mut(len))
                .zip(terminated.par_chunks_mut(len))
                .zip(truncated.par_chunks_mut(len))
                .for_each(
                    |((((((k, part), due), obs), rewards), terminated), truncated)| {
                        let out = tasks::LaneResults {
                            obs,
                            rewards,
                            terminated,
                            truncated,
                        };
                        step(part, k * len, due, out);
                    },
                );
        });
        Ok(())
    }

    /// The part holding lane `i`, and the lane's index in it.
    fn lane(&mut self, i: usize) -> (&mut tasks::VecEnv, usize) {
        (&mut self.parts[i / self.part_len], i % self.part_len)
    }

    fn check_lane(&self, i: usize) -> PyResult<()> {
        if i >= self.lanes {
            return Err(PyValueError::new_err(format!(
                "lane {i} does not exist; there are {}",
                self.lanes
            )));
        }
        Ok(())
    }
}

/// `VecEnv.__reduce__`'s function, the module's own, looked up once.
static RESTORE_VEC_ENV: pyo3::sync::PyOnceLock<Py<PyAny>> = pyo3::sync::PyOnceLock::new();

/// The vector env a pickle's bytes hold, checked.
#[pyfunction(name = "_restore_vec_env")]
fn restore_vec_env(state: &[u8]) -> PyResult<VecEnv> {
    VecEnv::from_state(state)
}

impl VecEnv {
    fn from_state(state: &[u8]) -> PyResult<VecEnv> {
        type State = (Task, Vec<tasks::VecEnv>, usize, bool, Vec<bool>);
        let bad = |why: String| PyValueError::new_err(format!("not a pickled vector env: {why}"));
        let (task, parts, part_len, started, autoreset): State =
            serde_json::from_slice(state).map_err(|e| bad(e.to_string()))?;
        task.validate().map_err(|e| bad(e.to_string()))?;
        let lanes: usize = parts.iter().map(tasks::VecEnv::len).sum();
        let sound = lanes > 0
            && autoreset.len() == lanes
            && part_len > 0
            && parts.iter().enumerate().all(|(i, p)| {
                p.lanes_agree()
                    && p.task() == task
                    && (p.len() == part_len || (i + 1 == parts.len() && p.len() < part_len))
            });
        if !sound {
            return Err(bad("its lanes do not fit together".to_string()));
        }
        Ok(VecEnv {
            parts,
            part_len,
            lanes,
            task,
            started,
            autoreset,
            actions: vec![0; lanes],
        })
    }
}

fn contiguous<T>(slice: Result<T, numpy::AsSliceError>, what: &str) -> PyResult<T> {
    slice.map_err(|_| PyValueError::new_err(format!("{what} must be a C-contiguous array")))
}

#[pymethods]
impl VecEnv {
    #[new]
    #[pyo3(signature = (task, num_envs, params=None, threads=None))]
    fn new(
        task: &str,
        num_envs: usize,
        params: Option<&Bound<'_, PyDict>>,
        threads: Option<usize>,
    ) -> PyResult<VecEnv> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs must be at least 1"));
        }
        if threads == Some(0) {
            return Err(PyValueError::new_err("threads must be at least 1"));
        }
        let task = task_from(task, params)?;
        let threads = threads.unwrap_or_else(rayon::current_num_threads);
        let parts = threads.min(num_envs / MIN_PART).max(1);
        let part_len = num_envs.div_ceil(parts);
        let parts = (0..num_envs)
            .step_by(part_len)
            .map(|first| {
                let last = (first + part_len).min(num_envs);
                tasks::VecEnv::new(&task, first as u64..last as u64)
            })
            .collect();
        Ok(VecEnv {
            parts,
            part_len,
            lanes: num_envs,
            task,
            started: false,
            autoreset: vec![false; num_envs],
            actions: vec![0; num_envs],
        })
    }

    /// Pickling and copying: every lane's whole state and the pending autoresets as bytes,
    /// which `_restore_vec_env` turns back into a vector env.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Reduced<'py>> {
        let this = slf.borrow();
        let state = (
            &this.task,
            &this.parts,
            this.part_len,
            this.started,
            &this.autoreset,
        );
        let bytes =
            serde_json::to_vec(&state).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        reduced(slf.py(), &RESTORE_VEC_ENV, "_restore_vec_env", &bytes)
    }

    /// Resets lanes: lane `i` from a generator seeded with `seeds[i]`, or from its own
    /// generator where that is `None` (a fresh seed if it never had one). With `mask`, only the
    /// lanes it selects. Writes their observations into `obs` (`[num_envs, obs_dim]`).
    #[pyo3(signature = (seeds, obs, mask=None, bounds=None))]
    fn reset(
        &mut self,
        seeds: Vec<Option<u64>>,
        mut obs: PyReadwriteArray2<'_, f32>,
        mask: Option<Vec<bool>>,
        bounds: Option<(f64, f64)>,
    ) -> PyResult<()> {
        check_bounds(&self.task, bounds)?;
        let n = self.lanes;
        if seeds.len() != n {
            return Err(PyValueError::new_err(format!(
                "{} seeds for {n} lanes; give one per lane",
                seeds.len()
            )));
        }
        if mask.as_ref().is_some_and(|m| m.len() != n) {
            return Err(PyValueError::new_err(format!(
                "the reset mask needs {n} values"
            )));
        }
        let width = self.task.obs_dim();
        if obs.shape() != [n, width] {
            return Err(PyValueError::new_err(format!(
                "the observation buffer must have shape ({n}, {width})"
            )));
        }
        if !self.started && mask.is_some() {
            return Err(reset_needed("a masked reset"));
        }
        let out = contiguous(obs.as_slice_mut(), "the observation buffer")?;
        let started = self.started;
        for i in 0..n {
            if mask.as_ref().is_some_and(|m| !m[i]) {
                continue;
            }
            let (part, k) = self.lane(i);
            let seed = match seeds[i] {
                None if !started => Some(fresh_seed()),
                seed => seed,
            };
            match (seed, bounds) {
                (Some(seed), None) => part.reseed_lane(k, seed),
                (Some(seed), Some((low, high))) => part.reseed_lane_between(k, seed, low, high),
                (None, None) => part.reset_lane(k),
                (None, Some((low, high))) => part.reset_lane_between(k, low, high),
            }
            part.observe(k, &mut out[i * width..(i + 1) * width]);
            self.autoreset[i] = false;
        }
        self.started = true;
        Ok(())
    }

    /// Steps every lane with its action (lanes due for an autoreset are reset instead) and
    /// writes the observations, rewards and end flags into the given arrays.
    fn step(
        &mut self,
        py: Python<'_>,
        actions: PyReadonlyArray1<'_, i64>,
        mut obs: PyReadwriteArray2<'_, f32>,
        mut rewards: PyReadwriteArray1<'_, f64>,
        mut terminated: PyReadwriteArray1<'_, bool>,
        mut truncated: PyReadwriteArray1<'_, bool>,
    ) -> PyResult<()> {
        let actions = contiguous(actions.as_slice(), "the actions")?;
        self.check_step(actions.len())?;
        let count = self.task.actions() as u64;
        if let Some(i) = actions.iter().position(|&a| a as u64 >= count) {
            let e = action_error(actions[i], &self.task);
            return Err(PyValueError::new_err(format!("lane {i}: {}", e.value(py))));
        }
        for (to, &a) in self.actions.iter_mut().zip(actions) {
            *to = a as usize;
        }
        // Lent out for the step: the parts are stepped through `self`.
        let actions = std::mem::take(&mut self.actions);
        let stepped = self.step_parts(
            py,
            &mut obs,
            &mut rewards,
            &mut terminated,
            &mut truncated,
            |part, first, due, out| {
                part.step_autoreset(&actions[first..first + due.len()], due, out);
            },
        );
        self.actions = actions;
        stepped
    }

    /// The continuous actions of a task that has them, one per lane inside the action space's
    /// bounds, with next-step autoreset; results go where `step` writes them.
    fn step_continuous(
        &mut self,
        py: Python<'_>,
        actions: PyReadonlyArray1<'_, f32>,
        mut obs: PyReadwriteArray2<'_, f32>,
        mut rewards: PyReadwriteArray1<'_, f64>,
        mut terminated: PyReadwriteArray1<'_, bool>,
        mut truncated: PyReadwriteArray1<'_, bool>,
    ) -> PyResult<()> {
        if self.task.continuous_bounds().is_none() {
            let task = self.task.name();
            return Err(PyValueError::new_err(
                tasks::EnvError::NotContinuous { task }.to_string(),
            ));
        }
        let actions = contiguous(actions.as_slice(), "the actions")?;
        self.check_step(actions.len())?;
        for (i, &a) in actions.iter().enumerate() {
            check_continuous(a, &self.task, &format!("lane {i}: "))?;
        }
        self.step_parts(
            py,
            &mut obs,
            &mut rewards,
            &mut terminated,
            &mut truncated,
            |part, first, due, out| {
                part.step_continuous_autoreset(&actions[first..first + due.len()], due, out)
                    .expect("the task was checked to take a continuous action");
            },
        )
    }

    /// Lane `i`'s exact state (float64).
    fn state<'py>(&mut self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.check_lane(i)?;
        let task = self.task;
        let (part, k) = self.lane(i);
        Ok(PyArray1::from_vec(
            py,
            reference_state(&task, part.state(k)),
        ))
    }

    /// The number of lanes.
    #[getter]
    fn num_envs(&self) -> usize {
        self.lanes
    }

    /// How many parts the lanes are stepped in (in parallel).
    #[getter]
    fn parts(&self) -> usize {
        self.parts.len()
    }

    /// The task's name.
    #[getter]
    fn task(&self) -> &'static str {
        self.task.name()
    }

    /// Every parameter as JSON text.
    #[getter]
    fn parameters(&self) -> PyResult<String> {
        task_json(&self.task)
    }
}

/// A saved model's greedy policy, run by the project's own code.
#[pyclass(module = "cartpole_rl._core", unsendable)]
struct Policy {
    model: LoadedModel,
    /// A network model's network, for its outputs.
    network: Option<GreedyPolicy>,
    actions: Vec<usize>,
}

impl Policy {
    /// A batch of observations (`[n, obs_dim]`, float32) checked to be of the task's width and
    /// finite.
    fn observations<'a>(&self, observations: &'a PyReadonlyArray2<'_, f32>) -> PyResult<&'a [f32]> {
        let width = self.model.task.obs_dim();
        let [_, w] = observations.shape() else {
            unreachable!("a two-dimensional array has two lengths")
        };
        if *w != width {
            return Err(PyValueError::new_err(format!(
                "observations of {} have {width} values, not {w}; pass an array of shape (n, {width})",
                self.model.task.name()
            )));
        }
        let obs = contiguous(observations.as_slice(), "the observations")?;
        if let Some(bad) = obs.iter().position(|v| !v.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "observation {} holds {}; observations must be finite",
                bad / width,
                obs[bad]
            )));
        }
        Ok(obs)
    }
}

#[pymethods]
impl Policy {
    /// The greedy actions of a batch of observations (`[n, obs_dim]`, float32).
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        observations: PyReadonlyArray2<'_, f32>,
    ) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let obs = self.observations(&observations)?;
        self.actions
            .resize(obs.len() / self.model.task.obs_dim(), 0);
        self.model.policy.act_batch(obs, &mut self.actions);
        Ok(PyArray1::from_iter(
            py,
            self.actions.iter().map(|&a| a as i64),
        ))
    }

    /// The continuous actions of a batch of observations (`[n, obs_dim]`, float32), as float32
    /// `[n]`: a continuous policy's own (`evaluate` steps the task with these), a discrete
    /// one's the values its actions stand for (the bounds and 0). Only on a task with a
    /// continuous action.
    fn act_continuous<'py>(
        &mut self,
        py: Python<'py>,
        observations: PyReadonlyArray2<'_, f32>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let task = self.model.task;
        let Some(bounds) = task.continuous_bounds() else {
            return Err(PyValueError::new_err(
                tasks::EnvError::NotContinuous { task: task.name() }.to_string(),
            ));
        };
        let obs = self.observations(&observations)?;
        let mut values = vec![0f32; obs.len() / task.obs_dim()];
        self.model
            .policy
            .act_batch_continuous(obs, bounds, &mut values);
        Ok(PyArray1::from_vec(py, values))
    }

    /// The bounds of the continuous action the policy acts with, or `None` for a policy of
    /// discrete actions.
    #[getter]
    fn continuous(&self) -> Option<(f32, f32)> {
        self.model.policy.continuous()
    }

    /// A network model's outputs for a batch of observations (`[n, obs_dim]`, float32), as
    /// float32 `[n, actions]`: its action values or scores, the greedy action the largest (for a
    /// Gaussian policy `[n, 1]`, its mean, which clipped to the bounds is its action).
    fn outputs<'py>(
        &self,
        py: Python<'py>,
        observations: PyReadonlyArray2<'_, f32>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let Some(net) = &self.network else {
            return Err(PyValueError::new_err(format!(
                "a {} has no outputs: outputs() is a network model's (its action values or scores)",
                self.model.kind.name()
            )));
        };
        let obs = self.observations(&observations)?;
        let (width, actions) = (self.model.task.obs_dim(), net.network.outputs());
        let mut values = Vec::with_capacity(obs.len() / width * actions);
        // In batches, so that a million observations do not hold every layer's activations at
        // once; each row's outputs are the same in any batch.
        for chunk in obs.chunks(10_000 * width) {
            let input = net
                .network
                .input(chunk.to_vec(), chunk.len() / width, &net.device);
            let out = net.network.forward(input).into_data();
            values.extend(
                out.try_to_vec::<f32>()
                    .map_err(|e| PyRuntimeError::new_err(format!("{e:?}")))?,
            );
        }
        let rows = values.len() / actions;
        numpy::ndarray::Array2::from_shape_vec((rows, actions), values)
            .map(|a| a.into_pyarray(py))
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// The task the model was trained on (its `--env` name).
    #[getter]
    fn task(&self) -> &'static str {
        self.model.task.name()
    }

    /// The task's parameters as JSON text.
    #[getter]
    fn parameters(&self) -> PyResult<String> {
        task_json(&self.model.task)
    }

    /// `"Q-table"`, `"DQN"` or `"controller"`.
    #[getter]
    fn kind(&self) -> &'static str {
        self.model.kind.name()
    }

    /// What made the model: `"Q-table"`, `"controller"`, or a network checkpoint's learner
    /// (`"DQN"`, `"CMA-ES"`, `"GA"`, `"BC"`, `"DAgger"`, `"PPO"`, `"A2C"`, `"REINFORCE"`).
    #[getter]
    fn learner(&self) -> &'static str {
        self.model.label
    }

    /// Observation width.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.model.task.obs_dim()
    }

    /// Number of actions.
    #[getter]
    fn actions(&self) -> usize {
        self.model.task.actions()
    }
}

/// The names of the shipped models built into the package, each loadable by `load_policy`.
#[pyfunction]
fn models() -> Vec<&'static str> {
    cartpole_rl::store::shipped::names()
}

/// Loads a Q-table file, a DQN checkpoint (its folder or metadata file) or a controller file; a
/// shipped model's
/// name (or `models/NAME`) with nothing on disk there is the copy built into the package.
#[pyfunction]
fn load_policy(path: PathBuf) -> PyResult<Policy> {
    use cartpole_rl::store::shipped;
    if !(path.exists() || shipped::is_dir(&path) || shipped::is_file(&path)) {
        return Err(PyFileNotFoundError::new_err(format!(
            "no model at {}: give a Q-table file, a DQN checkpoint folder or a controller file",
            path.display()
        )));
    }
    let model = load_model(&path).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let network = match model.kind {
        ModelKind::Dqn => {
            let device = Backend::Flex.device();
            let loaded = checkpoint::load(&path, &device)
                .map_err(|e| PyValueError::new_err(e.to_string()))?;
            Some(GreedyPolicy {
                network: loaded.network,
                device,
            })
        }
        ModelKind::QTable | ModelKind::Controller => None,
    };
    Ok(Policy {
        model,
        network,
        actions: Vec::new(),
    })
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Env>()?;
    m.add_class::<VecEnv>()?;
    m.add_class::<Policy>()?;
    m.add_function(wrap_pyfunction!(task_list, m)?)?;
    m.add_function(wrap_pyfunction!(load_policy, m)?)?;
    m.add_function(wrap_pyfunction!(models, m)?)?;
    m.add_function(wrap_pyfunction!(restore_env, m)?)?;
    m.add_function(wrap_pyfunction!(restore_vec_env, m)?)?;
    m.add_function(wrap_pyfunction!(train::train_dqn, m)?)?;
    m.add_function(wrap_pyfunction!(train::train_q, m)?)?;
    m.add_function(wrap_pyfunction!(train::train_pg, m)?)?;
    Ok(())
}
