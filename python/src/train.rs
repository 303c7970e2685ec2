//! Training from Python: the command line's `train-dqn --seeds` and a multi-seed `train-q`,
//! run by the main crate's own trainers on threads of their own while the calling thread, the
//! GIL released between calls, reports progress to a callback and watches for Ctrl-C. A
//! KeyboardInterrupt (or an exception from the callback) sets the trainers' stop flag; the
//! seeds save their checkpoints and the exception is raised once they have.
//!
//! The request comes as JSON text from `cartpole_rl.train` (task, config name or path or
//! table, overrides, seeds, output folder, threads); the result goes back as JSON text of the
//! command line's `--json` summary, each row with its run folder, episode returns and
//! evaluations added.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::{Duration, Instant};

use cartpole_rl::learners::Learner;
use cartpole_rl::learners::configs::ConfigSource;
use cartpole_rl::learners::dqn::seeds::{self, SeedsOptions};
use cartpole_rl::learners::logs::Logs;
use cartpole_rl::learners::policy_gradient::train as pg_train;
use cartpole_rl::learners::tabular::seeds as q_seeds;
use cartpole_rl::stats::SeedRange;
use cartpole_rl::store::output::{self, OutputError};
use cartpole_rl::tasks::Task;
use pyo3::exceptions::{PyFileExistsError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// What `cartpole_rl.train_dqn` and `train_q` ask for.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Request {
    task: Option<String>,
    /// A built-in config's name or a file.
    config: Option<PathBuf>,
    /// The config as a table (a Python dict), instead of `config`.
    table: Option<toml::Table>,
    overrides: Option<toml::Table>,
    /// `START..END`, as `--seeds` takes it.
    seeds: String,
    out: PathBuf,
    threads: Option<usize>,
    population: Option<usize>,
    overwrite: bool,
    /// `--log`'s formats, comma-separated.
    log: Option<String>,
    /// Seconds between progress reports.
    interval: f64,
}

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn output_error(e: OutputError) -> PyErr {
    match e {
        OutputError::FileExists { .. } | OutputError::FolderInUse { .. } => {
            PyFileExistsError::new_err(e.to_string())
        }
        e => PyRuntimeError::new_err(e.to_string()),
    }
}

impl Request {
    fn parse(text: &str) -> PyResult<Request> {
        let r: Request = serde_json::from_str(text).map_err(value_error)?;
        if r.threads == Some(0) {
            return Err(value_error("threads must be at least 1"));
        }
        if r.population == Some(0) {
            return Err(value_error("population must be at least 1"));
        }
        if !(r.interval.is_finite() && r.interval > 0.0) {
            return Err(value_error(
                "progress_interval must be a number of seconds greater than 0",
            ));
        }
        Ok(r)
    }

    fn logs(&self) -> PyResult<Logs> {
        self.log
            .as_deref()
            .map_or(Ok(Logs::NONE), str::parse)
            .map_err(value_error)
    }

    fn task(&self) -> PyResult<Option<Task>> {
        self.task
            .as_deref()
            .map(Task::named)
            .transpose()
            .map_err(value_error)
    }

    fn source(&self, learner: Learner, task: Option<&Task>) -> ConfigSource {
        let mut source = ConfigSource::file(learner, self.config.as_deref(), task);
        if self.table.is_some() {
            source.path = PathBuf::from("<dict>");
            source.table = self.table.clone();
        }
        source.overrides = self.overrides.clone();
        source
    }

    fn seeds(&self) -> PyResult<SeedRange> {
        self.seeds.parse().map_err(value_error)
    }

    fn threads(&self) -> usize {
        self.threads
            .unwrap_or_else(cartpole_rl::stats::available_threads)
    }

    /// The output folder, refused when it holds an earlier result, then locked for the run.
    fn lock_out(&self) -> PyResult<output::RunLock> {
        output::claim_folder(&self.out, self.overwrite, &mut |m| eprintln!("{m}"))
            .map_err(output_error)
    }
}

/// What the training threads tell the calling thread.
#[derive(Default)]
struct Shared {
    stop: AtomicBool,
    /// Set, and the condition notified, when the work has returned.
    finished: Mutex<bool>,
    wake: Condvar,
    episodes: AtomicU64,
    /// The most environment steps any seed has taken.
    env_steps: AtomicU64,
    /// Rows of seeds finished since the last report, as JSON.
    done: Mutex<Vec<Value>>,
}

impl Shared {
    /// Waits up to `timeout` for the work to return; whether it has.
    fn wait(&self, timeout: Duration) -> bool {
        let finished = self.finished.lock().expect("no thread panics holding it");
        *self
            .wake
            .wait_timeout_while(finished, timeout, |f| !*f)
            .expect("no thread panics holding it")
            .0
    }

    fn finish_seed(&self, row: Value) {
        self.done
            .lock()
            .expect("no thread panics holding it")
            .push(row);
    }
}

/// Runs `work` on a thread of its own while this one, the GIL released between reports, calls
/// `callback` every `interval` seconds (and with every finished seed's row) and checks for
/// signals. An exception from either sets the stop flag; it is raised when `work` has returned.
fn supervise<T: Send>(
    py: Python<'_>,
    shared: &Shared,
    callback: Option<&Bound<'_, PyAny>>,
    interval: f64,
    seeds_total: usize,
    work: impl FnOnce() -> T + Send,
) -> PyResult<T> {
    let started = Instant::now();
    let interval = Duration::from_secs_f64(interval);
    let mut raised: Option<PyErr> = None;
    let (mut seeds_done, mut solved) = (0usize, 0usize);
    let result = std::thread::scope(|s| {
        let worker = s.spawn(|| {
            let result = work();
            *shared.finished.lock().expect("no thread panics holding it") = true;
            shared.wake.notify_all();
            result
        });
        loop {
            let over = py.detach(|| shared.wait(interval));
            let rows =
                std::mem::take(&mut *shared.done.lock().expect("no thread panics holding it"));
            if raised.is_none()
                && let Err(e) = py.check_signals()
            {
                raised = Some(e);
            }
            for row in rows {
                seeds_done += 1;
                solved += usize::from(row["solved"].as_bool() == Some(true));
                if let (None, Some(cb)) = (&raised, callback) {
                    let event = serde_json::json!({"kind": "seed", "row": row});
                    if let Err(e) = call(py, cb, &event) {
                        raised = Some(e);
                    }
                }
            }
            if let (None, Some(cb)) = (&raised, callback) {
                let event = serde_json::json!({
                    "kind": "progress",
                    "seeds_done": seeds_done,
                    "seeds_total": seeds_total,
                    "solved": solved,
                    "episodes": shared.episodes.load(Ordering::Relaxed),
                    "env_steps": shared.env_steps.load(Ordering::Relaxed),
                    "elapsed": started.elapsed().as_secs_f64(),
                    "finished": over,
                });
                if let Err(e) = call(py, cb, &event) {
                    raised = Some(e);
                }
            }
            if raised.is_some() {
                shared.stop.store(true, Ordering::Relaxed);
            }
            if over {
                break;
            }
        }
        worker.join()
    });
    let result = result.map_err(|_| PyRuntimeError::new_err("the training thread panicked"))?;
    match raised {
        Some(e) => Err(e),
        None => Ok(result),
    }
}

fn call(py: Python<'_>, callback: &Bound<'_, PyAny>, event: &Value) -> PyResult<()> {
    let json = py.import("json")?;
    let event = json.call_method1("loads", (event.to_string(),))?;
    callback.call1((event,))?;
    Ok(())
}

fn seed_folder(out: &Path, seed: u64) -> String {
    out.join(format!("seed-{seed}")).display().to_string()
}

/// What `train_dqn` and `train_q` return: the command line's `--json` summary with the task,
/// every key of the config and the folder, row `i` with the fields `extra(i)` gives added.
fn result_json(
    summary: &impl Serialize,
    task: &Task,
    config: &impl Serialize,
    out: &Path,
    extra: impl Fn(usize) -> serde_json::Result<Vec<(&'static str, Value)>>,
) -> PyResult<String> {
    let mut value = serde_json::to_value(summary).map_err(value_error)?;
    let rows = value["rows"].as_array_mut().expect("rows are a list");
    for (i, row) in rows.iter_mut().enumerate() {
        for (key, field) in extra(i).map_err(value_error)? {
            row[key] = field;
        }
    }
    value["env"] = task.name().into();
    value["config"] = serde_json::to_value(config).map_err(value_error)?;
    value["out"] = out.display().to_string().into();
    Ok(value.to_string())
}

/// `train_dqn`: many seeds of a DQN config in populations, as `train-dqn --seeds` trains them.
#[pyfunction]
#[pyo3(signature = (request, callback=None))]
pub fn train_dqn(
    py: Python<'_>,
    request: &str,
    callback: Option<Bound<'_, PyAny>>,
) -> PyResult<String> {
    let request = Request::parse(request)?;
    let task = request.task()?;
    let source = request.source(Learner::Dqn, task.as_ref());
    let config = source.dqn(task.as_ref(), "task").map_err(value_error)?;
    source.validate_dqn(&config).map_err(value_error)?;
    let seeds = request.seeds()?;
    let _lock = request.lock_out()?;
    let shared = Shared::default();
    let options = SeedsOptions {
        threads: request.threads(),
        population: request.population,
        out: &request.out,
        logs: request.logs()?,
        stop: Some(&shared.stop),
    };
    let on_episode = |_: u64, p: &cartpole_rl::learners::dqn::run_folder::Progress| {
        shared.episodes.fetch_add(1, Ordering::Relaxed);
        shared.env_steps.fetch_max(p.env_steps, Ordering::Relaxed);
    };
    let on_done = |row: &seeds::SeedRow| {
        shared.finish_seed(serde_json::to_value(row).expect("a row serialises"));
    };
    let summary = supervise(
        py,
        &shared,
        callback.as_ref(),
        request.interval,
        seeds.len(),
        || seeds::train_seeds(&config, seeds, &options, &on_episode, &on_done),
    )?
    .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    result_json(&summary, &config.env, &config, &request.out, |i| {
        let row = &summary.rows[i];
        Ok(vec![
            ("out", seed_folder(&request.out, row.seed).into()),
            (
                "episode_returns",
                serde_json::to_value(&row.episode_returns)?,
            ),
            ("evaluations", serde_json::to_value(&row.evaluations)?),
        ])
    })
}

/// `train_q`: many seeds of a tabular config, each table saved as `seed-N.json`.
#[pyfunction]
#[pyo3(signature = (request, callback=None))]
pub fn train_q(
    py: Python<'_>,
    request: &str,
    callback: Option<Bound<'_, PyAny>>,
) -> PyResult<String> {
    let request = Request::parse(request)?;
    if request.population.is_some() {
        return Err(value_error(
            "population is a DQN setting (tabular seeds train one per thread); drop it",
        ));
    }
    let task = request.task()?;
    let source = request.source(Learner::QLearning, task.as_ref());
    let config = source.q(task.as_ref(), "task").map_err(value_error)?;
    let seeds = request.seeds()?;
    let _lock = request.lock_out()?;
    let shared = Shared::default();
    let threads = request.threads();
    let logs = request.logs()?;
    let on_done = |row: &q_seeds::QSeedRow| {
        shared.episodes.fetch_add(row.episodes, Ordering::Relaxed);
        shared.env_steps.fetch_max(row.steps, Ordering::Relaxed);
        shared.finish_seed(serde_json::to_value(row).expect("a row serialises"));
    };
    let summary = supervise(
        py,
        &shared,
        callback.as_ref(),
        request.interval,
        seeds.len(),
        || {
            q_seeds::train_seeds(
                &config,
                seeds,
                threads,
                &request.out,
                logs,
                Some(&shared.stop),
                &on_done,
            )
        },
    )?
    .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    result_json(&summary, &config.env, &config, &request.out, |i| {
        let row = &summary.rows[i];
        Ok(vec![
            (
                "out",
                format!("{}.json", seed_folder(&request.out, row.seed)).into(),
            ),
            (
                "episode_returns",
                serde_json::to_value(&row.episode_returns)?,
            ),
            (
                "episode_lengths",
                serde_json::to_value(&row.episode_lengths)?,
            ),
        ])
    })
}

/// `train_pg`: many seeds of a policy-gradient config (`learner` names the method: `ppo`, `a2c`,
/// `reinforce`, `sac` or `td3`) in populations, as `train-pg --seeds` trains them.
#[pyfunction]
#[pyo3(signature = (learner, request, callback=None))]
pub fn train_pg(
    py: Python<'_>,
    learner: &str,
    request: &str,
    callback: Option<Bound<'_, PyAny>>,
) -> PyResult<String> {
    let learner = match learner {
        "ppo" => Learner::Ppo,
        "a2c" => Learner::A2c,
        "reinforce" => Learner::Reinforce,
        "sac" => Learner::Sac,
        "td3" => Learner::Td3,
        other => {
            return Err(value_error(format!(
                "method '{other}' is not one of ppo, a2c, reinforce, sac and td3"
            )));
        }
    };
    let request = Request::parse(request)?;
    let task = request.task()?;
    let source = request.source(learner, task.as_ref());
    let config = source.pg(task.as_ref(), "task").map_err(value_error)?;
    source.validate_pg(&config).map_err(value_error)?;
    if Learner::of_method(&config.method) != learner {
        return Err(value_error(format!(
            "the config's [method] is {}, not {}; call train_{} or give a {} config",
            config.method.name(),
            learner.name(),
            config.method.name(),
            learner.name()
        )));
    }
    let seeds = request.seeds()?;
    let logs = request.logs()?;
    let _lock = request.lock_out()?;
    let shared = Shared::default();
    let on_done = |row: &pg_train::PgRow| {
        shared
            .env_steps
            .fetch_max(row.env_steps.unwrap_or(0), Ordering::Relaxed);
        shared.finish_seed(serde_json::to_value(row).expect("a row serialises"));
    };
    let summary = supervise(
        py,
        &shared,
        callback.as_ref(),
        request.interval,
        seeds.len(),
        || {
            let options = SeedsOptions {
                threads: request.threads(),
                population: request.population,
                out: &request.out,
                logs,
                stop: Some(&shared.stop),
            };
            pg_train::train_seeds(&config, seeds, &options, &on_done)
        },
    )?
    .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    result_json(&summary, &config.env, &config, &request.out, |i| {
        Ok(vec![(
            "out",
            seed_folder(&request.out, summary.rows[i].seed).into(),
        )])
    })
}
