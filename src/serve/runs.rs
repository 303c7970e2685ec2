//! Training runs for the web app: runs started from a page (on threads of their own, at most
//! `max_running` at once, each within the budget cap) and the run folders other processes
//! write under the same folder, all read as curves for the page. Every run is an ordinary run
//! folder under the runs folder, never written over.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use serde::Serialize;

use crate::learners::Learner;
use crate::learners::configs::ConfigSource;
use crate::learners::dqn::config::DqnConfig;
use crate::learners::dqn::train::{self as dqn_train, TrainOptions};
use crate::learners::dqn::{history, run_folder};
use crate::learners::logs::Logs;
use crate::learners::policy_gradient::train as pg_train;
use crate::learners::policy_gradient::{Method, PgConfig};
use crate::learners::tabular::{self, QTableFile};
use crate::tasks::Task;

/// The Q-table a tabular run writes in its folder.
pub const Q_TABLE_FILE: &str = "q-table.json";

/// Episodes a Q-learning run from a page may take at most.
pub const MAX_Q_EPISODES: u64 = 5_000;

/// Environment steps a DQN or on-policy policy-gradient run from a page may take at most, unless
/// `serve --max-budget` says otherwise.
pub const DEFAULT_MAX_BUDGET: u64 = 150_000;

/// Environment steps a SAC or TD3 run from a page may take at most, unless `serve
/// --max-off-policy-budget` says otherwise: the RL Zoo's Pendulum-v1 budget. Each of their steps
/// is a gradient step of an actor and two critics on a minibatch of 256, several times a DQN
/// step's work.
pub const DEFAULT_MAX_OFF_POLICY_BUDGET: u64 = 20_000;

/// A run's budget: the page's, refused above `cap` (`what` names the cap in the refusal), or
/// the config's own cut to `cap`.
fn budget_within(asked: Option<u64>, config: u64, cap: u64, what: &str) -> Result<u64, Refused> {
    match asked {
        Some(n) if n > cap => Err(refused(400, format!("set.budget {n} is over {what}"))),
        Some(n) => Ok(n),
        None => Ok(config.min(cap)),
    }
}

/// The range a page's learning rate must be in: Adam's step size for a DQN and the policy
/// gradients, and for
/// Q-learning the constant rate that replaces its config's schedule (the report's decays from
/// 0.5 to 0.1).
pub fn learning_rates(learner: Learner) -> (f64, f64) {
    match learner {
        Learner::Dqn
        | Learner::Ppo
        | Learner::A2c
        | Learner::Reinforce
        | Learner::Sac
        | Learner::Td3 => (1e-5, 0.1),
        Learner::QLearning => (1e-3, 1.0),
    }
}

/// The range a page's discount factor must be in.
pub const GAMMAS: (f64, f64) = (0.8, 0.9999);

/// What a page asks to train: ids (the task, the learner, a built-in config) and the few
/// settings a page may choose, each in its range. Nothing in it names a path.
#[derive(Debug, Clone, PartialEq)]
pub struct StartRequest {
    pub task: String,
    pub learner: Learner,
    /// A built-in config's name (`cartpole config list`); by default the task's shipped one.
    pub config: Option<String>,
    pub settings: Settings,
    /// The training seed, 0 to 2^32-1.
    pub seed: u64,
}

/// The settings a page may put over a config.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Settings {
    pub learning_rate: Option<f64>,
    pub gamma: Option<f64>,
    /// Environment steps for a DQN or a policy-gradient run, episodes for Q-learning.
    pub budget: Option<u64>,
}

/// The keys a run request has.
const REQUEST_KEYS: &str = "task, learner, config, set and seed";

/// The learners a page may train.
const TRAINED: [Learner; 7] = [
    Learner::Dqn,
    Learner::QLearning,
    Learner::Ppo,
    Learner::A2c,
    Learner::Reinforce,
    Learner::Sac,
    Learner::Td3,
];

/// [`TRAINED`] as a refusal names them.
const LEARNERS: &str = "dqn, q-learning, ppo, a2c, reinforce, sac and td3";

/// The keys `set` may have.
const SETTING_KEYS: &str = "learning_rate, gamma and budget";

/// Why a run request was refused before anything was looked up (HTTP 400): the key at fault
/// and what it must be.
#[derive(Debug, thiserror::Error)]
pub enum RequestError {
    #[error("a run request is JSON with {REQUEST_KEYS}; this is not JSON: {0}")]
    NotJson(#[from] serde_json::Error),
    #[error("a run request is a JSON object with {REQUEST_KEYS}, not {0}")]
    NotAnObject(serde_json::Value),
    #[error("{key} must be a string (an id), not {value}")]
    NotAnId {
        key: String,
        value: serde_json::Value,
    },
    #[error("{key} must be a number from {low} to {high}, not {value}")]
    NotANumber {
        key: String,
        low: f64,
        high: f64,
        value: serde_json::Value,
    },
    #[error("{key} {x} is outside {low} to {high}")]
    OutOfRange {
        key: String,
        x: f64,
        low: f64,
        high: f64,
    },
    #[error("{key} must be a whole number from 0 to {max}, not {value}")]
    NotACount {
        key: String,
        max: u64,
        value: serde_json::Value,
    },
    #[error("learner '{0}' is not one of {LEARNERS}")]
    UnknownLearner(String),
    #[error("unknown key '{0}': a run request has {REQUEST_KEYS}")]
    UnknownKey(String),
    #[error("task is missing: a run request has {REQUEST_KEYS}")]
    NoTask,
    #[error("learner is missing ({LEARNERS}): a run request has {REQUEST_KEYS}")]
    NoLearner,
    #[error("set must be an object with {SETTING_KEYS}, not {0}")]
    SettingsNotAnObject(serde_json::Value),
    #[error(
        "{key} must be a whole number of at least 1 (environment steps for a DQN or a policy-gradient run, episodes for Q-learning), not {value}"
    )]
    NotABudget {
        key: String,
        value: serde_json::Value,
    },
    #[error("unknown key 'set.{0}': a page may set only {SETTING_KEYS}")]
    UnknownSetting(String),
}

fn string_at(value: &serde_json::Value, key: &str) -> Result<String, RequestError> {
    value
        .as_str()
        .map(String::from)
        .ok_or_else(|| RequestError::NotAnId {
            key: key.to_string(),
            value: value.clone(),
        })
}

fn number_in(
    value: &serde_json::Value,
    key: &str,
    (low, high): (f64, f64),
) -> Result<f64, RequestError> {
    let x = value.as_f64().ok_or_else(|| RequestError::NotANumber {
        key: key.to_string(),
        low,
        high,
        value: value.clone(),
    })?;
    if !(x.is_finite() && (low..=high).contains(&x)) {
        return Err(RequestError::OutOfRange {
            key: key.to_string(),
            x,
            low,
            high,
        });
    }
    Ok(x)
}

fn count_at(value: &serde_json::Value, key: &str, max: u64) -> Result<u64, RequestError> {
    match value.as_u64() {
        Some(n) if n <= max => Ok(n),
        _ => Err(RequestError::NotACount {
            key: key.to_string(),
            max,
            value: value.clone(),
        }),
    }
}

impl StartRequest {
    /// Reads a request body, refusing any key it does not know and any value out of its range,
    /// by name. The budget's cap depends on the learner and the server: [`Runs::start`]
    /// checks it.
    pub fn parse(body: &[u8]) -> Result<StartRequest, RequestError> {
        let value: serde_json::Value = serde_json::from_slice(body)?;
        let serde_json::Value::Object(fields) = value else {
            return Err(RequestError::NotAnObject(value));
        };
        let (mut task, mut learner, mut config, mut settings, mut seed) =
            (None, None, None, None, 0);
        for (key, value) in &fields {
            match key.as_str() {
                "task" => task = Some(string_at(value, key)?),
                "learner" => {
                    let name = string_at(value, key)?;
                    learner = Some(
                        TRAINED
                            .into_iter()
                            .find(|l| l.name() == name)
                            .ok_or(RequestError::UnknownLearner(name))?,
                    );
                }
                "config" if !value.is_null() => config = Some(string_at(value, key)?),
                "config" => {}
                "seed" => seed = count_at(value, key, u64::from(u32::MAX))?,
                "set" => settings = Some(value),
                other => return Err(RequestError::UnknownKey(other.to_string())),
            }
        }
        let task = task.ok_or(RequestError::NoTask)?;
        let learner = learner.ok_or(RequestError::NoLearner)?;
        let settings = match settings {
            Some(value) => Settings::parse(value, learner)?,
            None => Settings::default(),
        };
        Ok(StartRequest {
            task,
            learner,
            config,
            settings,
            seed,
        })
    }
}

impl Settings {
    fn parse(value: &serde_json::Value, learner: Learner) -> Result<Settings, RequestError> {
        let serde_json::Value::Object(fields) = value else {
            return Err(RequestError::SettingsNotAnObject(value.clone()));
        };
        let mut settings = Settings::default();
        for (key, value) in fields {
            let name = format!("set.{key}");
            match key.as_str() {
                "learning_rate" => {
                    settings.learning_rate =
                        Some(number_in(value, &name, learning_rates(learner))?);
                }
                "gamma" => settings.gamma = Some(number_in(value, &name, GAMMAS)?),
                "budget" => match value.as_u64() {
                    Some(n) if n > 0 => settings.budget = Some(n),
                    _ => {
                        return Err(RequestError::NotABudget {
                            key: name,
                            value: value.clone(),
                        });
                    }
                },
                other => return Err(RequestError::UnknownSetting(other.to_string())),
            }
        }
        Ok(settings)
    }
}

/// What a run from a page trains with.
#[derive(Debug, Clone)]
pub enum RunConfig {
    Dqn(Box<DqnConfig>),
    Q(Box<tabular::QConfig>),
    PolicyGradient(Box<PgConfig>),
}

/// Why a run did not start: the HTTP status and the message.
#[derive(Debug)]
pub struct Refused {
    pub status: u16,
    pub message: String,
}

fn refused(status: u16, message: impl Into<String>) -> Refused {
    Refused {
        status,
        message: message.into(),
    }
}

/// A run's points as the page draws them.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Curve {
    /// `(environment steps, return, exploration)` at each training episode's end: the
    /// exploration is epsilon for a value learner; for a policy-gradient run, one point per
    /// update with the mean return of its last 100 episodes and the policy's mean entropy over
    /// the most it can have (ln of the number of actions), a Gaussian policy's standard
    /// deviation over its first, SAC's entropy temperature over its first, or TD3's action noise
    /// (1 while its actions are uniformly random).
    pub episodes: Vec<(u64, f64, f64)>,
    /// `(environment steps, mean return)` of each greedy evaluation.
    pub evaluations: Vec<(u64, f64)>,
}

/// One run, as the page lists it.
#[derive(Debug, Clone, Serialize)]
pub struct RunInfo {
    pub id: String,
    pub task: Option<String>,
    pub learner: Learner,
    /// `training` (here or by another process), `finished`, `stopped` or `failed`.
    pub status: String,
    /// Started from a page of this server.
    pub here: bool,
    pub solved: Option<bool>,
    pub error: Option<String>,
    /// The id its model plays under, once it has one.
    pub model: Option<String>,
}

/// A run this server trains.
struct Live {
    learner: Learner,
    task: String,
    curve: Mutex<Curve>,
    /// `training`, `finished`, `stopped` or `failed`.
    status: Mutex<(String, Option<bool>, Option<String>)>,
    /// Set to stop it (from its page or as the server stops).
    stop: AtomicBool,
}

/// A network learner's cap of environment steps, and how a refusal names it.
struct Cap {
    steps: u64,
    what: String,
}

/// The runs folder and the runs trained from pages.
pub struct Runs {
    dir: PathBuf,
    max_running: usize,
    max_budget: u64,
    max_off_policy_budget: u64,
    stop: AtomicBool,
    live: Mutex<BTreeMap<String, Arc<Live>>>,
    threads: Mutex<Vec<JoinHandle<()>>>,
}

impl Runs {
    /// The runs in `dir`; at most `max_running` train at once, each within `max_budget`
    /// environment steps (SAC and TD3: `max_off_policy_budget`; a tabular run: its config's
    /// episodes).
    pub fn new(
        dir: PathBuf,
        max_running: usize,
        max_budget: u64,
        max_off_policy_budget: u64,
    ) -> Runs {
        Runs {
            dir,
            max_running,
            max_budget,
            max_off_policy_budget,
            stop: AtomicBool::new(false),
            live: Mutex::new(BTreeMap::new()),
            threads: Mutex::new(Vec::new()),
        }
    }

    /// The runs folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Starts a run; its id is the name of its new folder under the runs folder.
    pub fn start(self: &Arc<Self>, request: StartRequest) -> Result<String, Refused> {
        if self.stop.load(Ordering::Relaxed) {
            return Err(refused(503, "the server is stopping"));
        }
        let config = self.plan(&request)?;
        let task = match &config {
            RunConfig::Dqn(c) => c.env,
            RunConfig::Q(c) => c.env,
            RunConfig::PolicyGradient(c) => c.env,
        };
        // Counted and claimed under the lock, so two requests cannot both take the last place.
        let mut live_runs = self.live.lock().expect("runs lock");
        let running = live_runs
            .values()
            .filter(|l| l.status.lock().expect("status lock").0 == "training")
            .count();
        if running >= self.max_running {
            return Err(refused(
                409,
                format!(
                    "{} run(s) are training, the most at once; wait for one to finish (serve --max-runs raises the cap)",
                    self.max_running
                ),
            ));
        }
        let (id, dir) = self.claim(&task, request.learner)?;
        let live = Arc::new(Live {
            learner: request.learner,
            task: task.name().into(),
            curve: Mutex::new(Curve::default()),
            status: Mutex::new(("training".into(), None, None)),
            stop: AtomicBool::new(false),
        });
        live_runs.insert(id.clone(), live.clone());
        drop(live_runs);
        let seed = request.seed;
        let handle = std::thread::spawn(move || {
            // Locked as the command line locks its run folders: no other process trains into
            // it meanwhile, and other servers list it as training.
            let outcome = match crate::store::output::lock(&dir, &mut |_| {}) {
                Err(e) => Err(RunFailed::from(e)),
                Ok(_lock) => match config {
                    RunConfig::Dqn(config) => train_dqn(&config, seed, &dir, &live),
                    RunConfig::Q(config) => train_q(&config, seed, &dir, &live),
                    RunConfig::PolicyGradient(config) => train_pg(&config, seed, &dir, &live),
                },
            };
            let mut status = live.status.lock().expect("status lock");
            *status = match outcome {
                Ok(Ended::Stopped) => ("stopped".into(), Some(false), None),
                Ok(Ended::Finished { solved }) => ("finished".into(), Some(solved), None),
                Err(e) => ("failed".into(), None, Some(e.to_string())),
            };
        });
        self.threads.lock().expect("threads lock").push(handle);
        Ok(id)
    }

    /// The config a request trains with: its task's shipped config or the built-in one it
    /// names, its settings put over it, its budget within this server's caps. Nothing is
    /// started or written.
    pub fn plan(&self, request: &StartRequest) -> Result<RunConfig, Refused> {
        let task = Task::named(&request.task).map_err(|e| refused(400, e.to_string()))?;
        let config_path = match &request.config {
            Some(name) => {
                let builtin = crate::config::builtin(Path::new(name))
                    .filter(|(n, _)| n == name)
                    .ok_or_else(|| {
                        refused(
                            400,
                            format!(
                                "no built-in config '{name}'; the configs are: {}",
                                crate::config::builtin_names()
                            ),
                        )
                    })?;
                Some(PathBuf::from(format!("configs/{}.toml", builtin.0)))
            }
            None => None,
        };
        let source = ConfigSource::file(request.learner, config_path.as_deref(), Some(&task));
        let settings = &request.settings;
        Ok(match request.learner {
            Learner::Dqn => {
                let mut c = source
                    .dqn(Some(&task), "task")
                    .map_err(|e| refused(400, e.to_string()))?;
                let (budget, lr, gamma) =
                    (&mut c.total_timesteps, &mut c.learning_rate, &mut c.gamma);
                let cap = self.network_cap("a DQN");
                self.settle(settings, cap, budget, lr, gamma)?;
                source
                    .validate_dqn(&c)
                    .map_err(|e| refused(400, e.to_string()))?;
                RunConfig::Dqn(Box::new(c))
            }
            Learner::QLearning => {
                let mut c = source
                    .q(Some(&task), "task")
                    .map_err(|e| refused(400, e.to_string()))?;
                c.max_episodes = budget_within(
                    settings.budget,
                    c.max_episodes,
                    MAX_Q_EPISODES,
                    &format!("the cap of {MAX_Q_EPISODES} episodes for Q-learning"),
                )?;
                if let Some(lr) = settings.learning_rate {
                    c.learning_rate = crate::learners::schedule::Schedule::Constant { value: lr };
                }
                if let Some(gamma) = settings.gamma {
                    c.gamma = gamma;
                }
                c.validate().map_err(|e| refused(400, e.to_string()))?;
                RunConfig::Q(Box::new(c))
            }
            Learner::Ppo | Learner::A2c | Learner::Reinforce | Learner::Sac | Learner::Td3 => {
                let mut c = source
                    .pg(Some(&task), "task")
                    .map_err(|e| refused(400, e.to_string()))?;
                if c.method.name() != request.learner.name() {
                    return Err(refused(
                        400,
                        format!(
                            "config '{}' trains {}, not {}; name a {} config (`cartpole config list`)",
                            request.config.as_deref().unwrap_or_default(),
                            c.method.name(),
                            request.learner.name(),
                            request.learner.name()
                        ),
                    ));
                }
                let cap = if c.is_off_policy() {
                    Cap {
                        steps: self.max_off_policy_budget,
                        what: format!(
                            "this server's cap of {} environment steps for SAC and TD3 (serve --max-off-policy-budget raises it)",
                            self.max_off_policy_budget
                        ),
                    }
                } else {
                    self.network_cap("a policy-gradient run")
                };
                let (budget, lr, gamma) =
                    (&mut c.total_timesteps, &mut c.learning_rate, &mut c.gamma);
                self.settle(settings, cap, budget, lr, gamma)?;
                source
                    .validate_pg(&c)
                    .map_err(|e| refused(400, e.to_string()))?;
                RunConfig::PolicyGradient(Box::new(c))
            }
        })
    }

    /// The cap of a DQN's or an on-policy learner's (`what`) environment steps.
    fn network_cap(&self, what: &str) -> Cap {
        Cap {
            steps: self.max_budget,
            what: format!(
                "this server's cap of {} environment steps for {what} (serve --max-budget raises it)",
                self.max_budget
            ),
        }
    }

    /// A network learner's budget within `cap`, and the page's learning rate and gamma put
    /// over the config's.
    fn settle(
        &self,
        settings: &Settings,
        cap: Cap,
        total_timesteps: &mut u64,
        learning_rate: &mut f64,
        gamma: &mut f64,
    ) -> Result<(), Refused> {
        *total_timesteps = budget_within(settings.budget, *total_timesteps, cap.steps, &cap.what)?;
        if let Some(lr) = settings.learning_rate {
            *learning_rate = lr;
        }
        if let Some(g) = settings.gamma {
            *gamma = g;
        }
        Ok(())
    }

    /// A new folder for a run of `task`: `TASK-LEARNER-N` with the first free N.
    fn claim(&self, task: &Task, learner: Learner) -> Result<(String, PathBuf), Refused> {
        crate::store::create_dir_all(&self.dir).map_err(|e| refused(500, e.to_string()))?;
        let learner = learner.name();
        for n in 1.. {
            let id = format!("{}-{learner}-{n}", task.name());
            let dir = self.dir.join(&id);
            match std::fs::create_dir(&dir) {
                Ok(()) => return Ok((id, dir)),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => {
                    return Err(refused(
                        500,
                        format!("cannot make '{}': {e}", dir.display()),
                    ));
                }
            }
        }
        unreachable!("some number is free")
    }

    /// Stops run `id`, trained here: it saves what it has (a DQN or a policy-gradient run its
    /// resumable `last/`, a Q-learning run its table as it stands) within a second, is listed as `stopped` and
    /// frees its place.
    pub fn stop_run(&self, id: &str) -> Result<(), Refused> {
        let live = self.live.lock().expect("runs lock");
        let Some(run) = live.get(id) else {
            return Err(if self.on_disk().iter().any(|(n, ..)| n == id) {
                refused(
                    409,
                    format!("run '{id}' was not started from this server, so it cannot stop it"),
                )
            } else {
                refused(404, format!("no run '{id}'; GET /api/runs lists them"))
            });
        };
        if run.status.lock().expect("status lock").0 != "training" {
            return Err(refused(409, format!("run '{id}' is not training")));
        }
        run.stop.store(true, Ordering::Relaxed);
        Ok(())
    }

    /// Every run: those trained here and the folders under the runs folder.
    pub fn list(&self) -> Vec<RunInfo> {
        let mut out = Vec::new();
        let live = self.live.lock().expect("runs lock").clone();
        for (id, run) in &live {
            let (status, solved, error) = run.status.lock().expect("status lock").clone();
            out.push(RunInfo {
                id: id.clone(),
                task: Some(run.task.clone()),
                learner: run.learner,
                status,
                here: true,
                solved,
                error,
                model: self.model_of(id).map(|(m, _)| m),
            });
        }
        for (id, dir, learner) in self.on_disk() {
            if live.contains_key(&id) {
                continue;
            }
            let training = dir.join(crate::store::output::LOCK_FILE).exists();
            // The task from the run's config.toml (a small file, read on every listing).
            let task = match learner {
                Learner::Ppo | Learner::A2c | Learner::Reinforce | Learner::Sac | Learner::Td3 => {
                    pg_config(&dir).ok().map(|c| c.env.name().to_string())
                }
                Learner::Dqn => {
                    crate::config::load_toml::<DqnConfig>(&dir.join(run_folder::CONFIG_FILE))
                        .ok()
                        .map(|c| c.env.name().to_string())
                }
                Learner::QLearning => QTableFile::load(&dir.join(Q_TABLE_FILE))
                    .ok()
                    .map(|f| f.config.env.name().to_string()),
            };
            out.push(RunInfo {
                model: self.model_of(&id).map(|(m, _)| m),
                id,
                task,
                learner,
                status: if training { "training" } else { "finished" }.into(),
                here: false,
                solved: None,
                error: None,
            });
        }
        out
    }

    /// The run folders under the runs folder: `(name, folder, learner)`.
    fn on_disk(&self) -> Vec<(String, PathBuf, Learner)> {
        let mut found = Vec::new();
        for entry in std::fs::read_dir(&self.dir).into_iter().flatten().flatten() {
            let dir = entry.path();
            let Some(name) = dir.file_name().and_then(|n| n.to_str()).map(String::from) else {
                continue;
            };
            if dir.join(run_folder::METRICS_FILE).is_file() {
                // A policy-gradient run's config has a policy network; a DQN's has not.
                let learner = match pg_config(&dir) {
                    Ok(c) => Learner::of_method(&c.method),
                    Err(_) => Learner::Dqn,
                };
                found.push((name, dir, learner));
            } else if dir.join(Q_TABLE_FILE).is_file() {
                found.push((name, dir, Learner::QLearning));
            }
        }
        found.sort_by(|a, b| a.0.cmp(&b.0));
        found
    }

    /// The points of run `id`, if there is one.
    pub fn curve(&self, id: &str) -> Option<Curve> {
        // A policy-gradient run's curve is read from its metrics, which it writes every update.
        if let Some(run) = self.live.lock().expect("runs lock").get(id)
            && !run.learner.is_policy_gradient()
        {
            return Some(run.curve.lock().expect("curve lock").clone());
        }
        let (_, dir, learner) = self.on_disk().into_iter().find(|(n, _, _)| n == id)?;
        Some(match learner {
            Learner::Ppo | Learner::A2c | Learner::Reinforce | Learner::Sac | Learner::Td3 => {
                pg_curve(&dir)?
            }
            Learner::Dqn => {
                let h = history::read(&dir).ok()?;
                Curve {
                    episodes: h
                        .episodes
                        .iter()
                        .map(|e| (e.env_steps, e.episode_return, e.epsilon))
                        .collect(),
                    evaluations: h.evaluations,
                }
            }
            Learner::QLearning => {
                let file = QTableFile::load(&dir.join(Q_TABLE_FILE)).ok()?;
                Curve {
                    episodes: file
                        .result
                        .episodes()
                        .map(|(i, steps, _, ret)| (steps, ret, file.config.exploration.value(i)))
                        .collect(),
                    evaluations: Vec::new(),
                }
            }
        })
    }

    /// The model of run `id` (its `best/` checkpoint, or its Q-table) and its id, once written.
    fn model_of(&self, id: &str) -> Option<(String, PathBuf)> {
        let dir = self.dir.join(id);
        let best = dir.join("best");
        let path = if best.join("checkpoint.json").is_file() {
            best
        } else if dir.join(Q_TABLE_FILE).is_file() {
            dir.join(Q_TABLE_FILE)
        } else {
            return None;
        };
        Some((format!("run:{id}"), path))
    }

    /// The runs' models as the catalog lists them: `(model id, path, task, learner)`, from
    /// what the runs say of themselves (nothing is loaded).
    pub fn models(&self) -> Vec<(String, PathBuf, String, Learner)> {
        self.list()
            .into_iter()
            .filter_map(|run| {
                let (model, path) = self.model_of(&run.id)?;
                Some((model, path, run.task?, run.learner))
            })
            .collect()
    }

    /// Stops the runs training here, each saving its resumable `last/`, and waits for them.
    pub fn shutdown(&self) {
        self.stop.store(true, Ordering::Relaxed);
        for run in self.live.lock().expect("runs lock").values() {
            run.stop.store(true, Ordering::Relaxed);
        }
        let threads = std::mem::take(&mut *self.threads.lock().expect("threads lock"));
        for t in threads {
            let _ = t.join();
        }
    }
}

/// How a run trained here ended.
enum Ended {
    Finished { solved: bool },
    Stopped,
}

/// Why a run trained here failed (the page shows it as the run's error).
#[derive(Debug, thiserror::Error)]
enum RunFailed {
    #[error(transparent)]
    Locked(#[from] crate::store::output::OutputError),
    #[error(transparent)]
    Dqn(#[from] crate::learners::dqn::error::TrainError),
    #[error(transparent)]
    QConfig(#[from] tabular::QConfigError),
    #[error(transparent)]
    QTable(#[from] crate::store::CheckpointError),
    #[error(transparent)]
    PolicyGradient(#[from] pg_train::PgError),
}

/// The config of the policy-gradient run in `dir`, if it is one.
fn pg_config(dir: &Path) -> Result<PgConfig, crate::config::ConfigError> {
    crate::config::load_toml::<PgConfig>(&dir.join(run_folder::CONFIG_FILE))
}

/// A policy-gradient run's curve from its `metrics.jsonl`: a point per update once an episode
/// has ended, and its evaluations.
fn pg_curve(dir: &Path) -> Option<Curve> {
    let config = pg_config(dir).ok()?;
    // A categorical policy's entropy over the most it can have; a Gaussian one's standard
    // deviation over its first.
    let most = (config.env.actions() as f64).ln();
    let first = config.log_std_init.exp();
    let text = std::fs::read_to_string(dir.join(run_folder::METRICS_FILE)).ok()?;
    let mut curve = Curve::default();
    for line in text.lines() {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
            continue;
        };
        let Some(steps) = v["env_steps"].as_u64() else {
            continue;
        };
        let exploration = match config.method {
            // SAC's temperature over its first (the first lines, before any gradient step, have
            // none: it is the first).
            Method::Sac { ent_coef_init, .. } => {
                Some(v["ent_coef"].as_f64().unwrap_or(ent_coef_init) / ent_coef_init)
            }
            // TD3's action noise on its [-1, 1] scale, after its uniformly random first steps.
            Method::Td3 { action_noise, .. } => Some(match v["n_updates"].as_u64() {
                Some(0) => 1.0,
                _ => action_noise,
            }),
            _ if config.continuous() => v["std"].as_f64().map(|s| s / first),
            _ => v["entropy_loss"].as_f64().map(|e| -e / most),
        };
        if let (Some(mean), Some(exploration)) = (v["ep_rew_mean"].as_f64(), exploration) {
            curve.episodes.push((steps, mean, exploration));
        }
        if let Some(mean) = v["eval_mean"].as_f64() {
            curve.evaluations.push((steps, mean));
        }
    }
    Some(curve)
}

fn train_pg(config: &PgConfig, seed: u64, dir: &Path, live: &Live) -> Result<Ended, RunFailed> {
    let report = pg_train::train(config, seed, Some(dir), Logs::NONE, Some(&live.stop))?;
    Ok(if report.interrupted {
        Ended::Stopped
    } else {
        Ended::Finished {
            solved: report.solved,
        }
    })
}

fn train_dqn(config: &DqnConfig, seed: u64, dir: &Path, live: &Live) -> Result<Ended, RunFailed> {
    let options = TrainOptions {
        out: Some(dir.to_path_buf()),
        stop: Some(&live.stop),
        ..TrainOptions::default()
    };
    let report = dqn_train::train(config, seed, &options, &mut |p| {
        let mut curve = live.curve.lock().expect("curve lock");
        curve
            .episodes
            .push((p.env_steps, p.episode_return, p.epsilon));
        // Episodes end after the evaluations they span: each is seen at the first episode
        // end after it, exactly (the step it ran at and its mean).
        if let (Some(at), Some(mean)) = (p.last_eval_steps, p.last_eval_mean)
            && curve.evaluations.last().is_none_or(|&(s, _)| s < at)
        {
            curve.evaluations.push((at, mean));
        }
    })?;
    // Evaluations after the last episode ended, and any two within one episode.
    live.curve.lock().expect("curve lock").evaluations = report
        .evaluations
        .iter()
        .map(|e| (e.env_steps, e.mean))
        .collect();
    Ok(if report.interrupted {
        Ended::Stopped
    } else {
        Ended::Finished {
            solved: report.solved,
        }
    })
}

fn train_q(
    config: &tabular::QConfig,
    seed: u64,
    dir: &Path,
    live: &Live,
) -> Result<Ended, RunFailed> {
    let mut steps = 0u64;
    let (table, result) = tabular::train(config, seed, Some(&live.stop), |e| {
        steps += u64::from(e.length);
        live.curve.lock().expect("curve lock").episodes.push((
            steps,
            e.episode_return,
            e.exploration,
        ));
    })?;
    let ended = if result.interrupted {
        Ended::Stopped
    } else {
        Ended::Finished {
            solved: result.solved,
        }
    };
    QTableFile::new(seed, config.clone(), result, table).save(&dir.join(Q_TABLE_FILE))?;
    Ok(ended)
}
