//! One open page's episode: the task stepped in the project's own code at the task's real rate
//! (times the page's speed), acted on by a model's greedy policy or by the person at the page,
//! with pushes, physics changes and observation noise as the page asks. It runs on a thread of
//! its own and sends a frame per step; the page's commands arrive on a channel.

use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use super::catalog::{Catalog, ModelRefused};
use crate::eval::Policy;
use crate::rng::{self, Rng};
use crate::tasks::{Env, Status, Task, TaskError, UnknownTask};

/// Steps a push lasts (a tenth of a second on CartPole).
pub const PUSH_STEPS: u32 = 5;

/// Seconds an ended episode stays on the page before the next starts.
const PAUSE: f64 = 1.0;

/// Fastest and slowest speeds, as multiples of the task's rate.
pub const SPEEDS: (f64, f64) = (0.1, 20.0);

/// What a page asks of its episode (the WebSocket's messages, as JSON with a `cmd` field).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "cmd", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Command {
    /// Start an episode of `task` acted on by `model` (an id of `GET /api/models`; none: the
    /// person at the page acts), from `reset(seed)`.
    Play {
        task: String,
        model: Option<String>,
        #[serde(default)]
        seed: u64,
    },
    /// Push the cart for [`PUSH_STEPS`] steps with `force` newtons (negative: to the left).
    Push { force: f64 },
    /// Set a physics parameter by its reference name, mid-episode.
    Set { param: String, value: f64 },
    /// Observation noise: each observed value gets Gaussian noise of `scale` times the task's
    /// reference scale for it (0: none).
    Noise { scale: f64 },
    /// The action the person at the page holds (without a model).
    Act { action: usize },
    /// The continuous action the person at the page holds (without a model), on a task that
    /// has one: any value within its bounds, until an `act` or another `hold`.
    Hold { value: f64 },
    /// Start the episode again, from `reset(seed)` when given.
    Reset { seed: Option<u64> },
    /// Steps at this multiple of the task's real rate.
    Speed { value: f64 },
}

/// What the page is sent.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Message {
    /// An episode started: its task, parameters, model and seed.
    Episode {
        task: String,
        parameters: serde_json::Value,
        model: Option<String>,
        seed: u64,
        actions: Vec<&'static str>,
        /// The bounds of the task's continuous action, if it has one.
        continuous: Option<(f32, f32)>,
    },
    /// One step: its number, the episode's return so far, what the policy observed, the exact
    /// state, the action (the discrete one nearest, for a continuous action, which `value`
    /// holds), the push and where the episode stands.
    Frame {
        step: u32,
        #[serde(rename = "return")]
        episode_return: f64,
        observation: Vec<f64>,
        state: Vec<f64>,
        action: usize,
        #[serde(skip_serializing_if = "Option::is_none")]
        value: Option<f32>,
        push: f64,
        status: &'static str,
    },
    /// A command that could not be done, and why.
    Error { message: String },
}

/// Why a page's command was not carried out (sent back to the page as an `error` message).
#[derive(Debug, thiserror::Error)]
pub enum CommandError {
    #[error("not a command: {0}")]
    NotACommand(#[from] serde_json::Error),
    #[error(transparent)]
    UnknownTask(#[from] UnknownTask),
    #[error(transparent)]
    Model(#[from] ModelRefused),
    #[error(transparent)]
    Parameter(#[from] TaskError),
    #[error("speed {0} is outside {low} to {high}", low = SPEEDS.0, high = SPEEDS.1)]
    Speed(f64),
    #[error("no episode is playing; send {{\"cmd\": \"play\", \"task\": ...}} first")]
    NoEpisode,
    #[error("a push on {acts_on} is at most {max} {unit} either way, not {force}")]
    Push {
        acts_on: &'static str,
        max: f64,
        unit: &'static str,
        force: f64,
    },
    #[error("noise scale {0} is outside 0 to 10")]
    Noise(f64),
    #[error("action {action} is not one of 0..{actions}")]
    Action { action: usize, actions: usize },
    #[error("{task} has no continuous action to hold; send {{\"cmd\": \"act\", \"action\": N}}")]
    NotContinuous { task: &'static str },
    #[error("a held action on {task} is {low} to {high}, not {value}")]
    Hold {
        task: &'static str,
        low: f32,
        high: f32,
        value: f64,
    },
    #[error("more than {0} commands in a second: this one was refused")]
    TooFast(usize),
}

/// Reads one WebSocket message as a command, or says why it is not one.
pub fn parse(text: &str) -> Result<Command, CommandError> {
    Ok(serde_json::from_str(text)?)
}

fn status_name(status: Status) -> &'static str {
    match status {
        Status::Running => "running",
        Status::Terminated => "terminated",
        Status::Truncated => "truncated",
    }
}

/// An episode in play.
struct Episode {
    env: Env,
    policy: Option<Box<dyn Policy>>,
    model: Option<String>,
    seed: u64,
    episode_return: f64,
    /// The push and the steps it has left.
    push: (f64, u32),
    noise: f64,
    noise_rng: Rng,
    held: usize,
    /// The continuous action held instead, where one is.
    held_value: Option<f32>,
    /// When the ended episode gives way to the next.
    ended_at: Option<Instant>,
}

impl Episode {
    fn start(&mut self, seed: u64) {
        let task = self.env.task();
        self.env = Env::new(&task, seed);
        self.seed = seed;
        self.episode_return = 0.0;
        self.push = (0.0, 0);
        self.ended_at = None;
    }

    fn announce(&self) -> Message {
        let task = self.env.task();
        Message::Episode {
            task: task.name().into(),
            parameters: serde_json::to_value(task).expect("a task serialises"),
            model: self.model.clone(),
            seed: self.seed,
            actions: task.action_names().to_vec(),
            continuous: task.continuous_bounds(),
        }
    }

    /// One step: the action (the policy's on the noisy observation, or the held one), the push.
    fn step(&mut self) -> Message {
        let task = self.env.task();
        let clean = self.env.observation();
        let reference = task.obs_noise_reference();
        let observed: Vec<f64> = clean
            .iter()
            .zip(reference)
            .map(|(&v, &r)| {
                let v = f64::from(v);
                if self.noise > 0.0 {
                    v + self.noise * r * rng::standard_normal(&mut self.noise_rng)
                } else {
                    v
                }
            })
            .collect();
        // A continuous policy's own action, and the discrete action nearest it for the page.
        let (action, value) = match &mut self.policy {
            Some(policy) => {
                let row: Vec<f32> = observed.iter().map(|&v| v as f32).collect();
                match (policy.continuous(), task.continuous_bounds()) {
                    (Some(_), Some(bounds)) => {
                        let mut value = [0f32];
                        policy.act_batch_continuous(&row, bounds, &mut value);
                        (crate::eval::nearest_index(value[0], bounds), Some(value[0]))
                    }
                    _ => {
                        let mut chosen = [0usize];
                        policy.act_batch(&row, &mut chosen);
                        (chosen[0], None)
                    }
                }
            }
            None => match (self.held_value, task.continuous_bounds()) {
                (Some(value), Some(bounds)) => {
                    (crate::eval::nearest_index(value, bounds), Some(value))
                }
                _ => (self.held.min(task.actions() - 1), None),
            },
        };
        let push = if self.push.1 > 0 {
            self.push.1 -= 1;
            self.push.0
        } else {
            0.0
        };
        let result = match value {
            Some(value) => self.env.step_continuous(value, push),
            None => self.env.step_pushed(action, push),
        };
        if let Ok(result) = result {
            self.episode_return += result.reward;
        }
        let status = self.env.status();
        if status != Status::Running {
            self.ended_at = Some(Instant::now());
        }
        Message::Frame {
            step: self.env.steps(),
            episode_return: self.episode_return,
            observation: observed,
            state: self.env.state(),
            action,
            value,
            push,
            status: status_name(status),
        }
    }
}

/// Runs a page's episodes until its commands' channel closes; `send` takes each message and
/// says whether the page still listens.
pub fn run(catalog: &Catalog, commands: Receiver<Command>, send: &mut dyn FnMut(Message) -> bool) {
    let mut episode: Option<Episode> = None;
    let mut speed = 1.0;
    let mut next = Instant::now();
    loop {
        let wait = next.saturating_duration_since(Instant::now());
        let wait = if episode.is_some() {
            wait
        } else {
            Duration::from_secs(3600)
        };
        match commands.recv_timeout(wait) {
            Ok(command) => {
                if let Err(refused) = apply(catalog, &mut episode, &mut speed, command, send)
                    && !send(Message::Error {
                        message: refused.to_string(),
                    })
                {
                    return;
                }
                continue;
            }
            Err(RecvTimeoutError::Disconnected) => return,
            Err(RecvTimeoutError::Timeout) => {}
        }
        let Some(e) = episode.as_mut() else {
            continue;
        };
        let tick = e.env.task().seconds_per_step() / speed;
        next = next.max(Instant::now() - Duration::from_secs_f64(tick))
            + Duration::from_secs_f64(tick);
        if let Some(ended) = e.ended_at {
            if ended.elapsed().as_secs_f64() >= PAUSE / speed {
                let seed = e.seed.wrapping_add(1);
                e.start(seed);
                if !send(e.announce()) {
                    return;
                }
            }
            continue;
        }
        if !send(e.step()) {
            return;
        }
    }
}

/// Carries out one command.
fn apply(
    catalog: &Catalog,
    episode: &mut Option<Episode>,
    speed: &mut f64,
    command: Command,
    send: &mut dyn FnMut(Message) -> bool,
) -> Result<(), CommandError> {
    match command {
        Command::Play { task, model, seed } => {
            let task: Task = Task::named(&task)?;
            let policy = match &model {
                Some(id) => Some(catalog.policy(id, &task)?),
                None => None,
            };
            let mut e = Episode {
                env: Env::new(&task, seed),
                policy,
                model,
                seed,
                episode_return: 0.0,
                push: (0.0, 0),
                noise: 0.0,
                noise_rng: rng::seeded(seed ^ 0x05EE_D0FA_015E),
                held: 0,
                held_value: None,
                ended_at: None,
            };
            e.start(seed);
            send(e.announce());
            *episode = Some(e);
        }
        Command::Speed { value } => {
            if !(value.is_finite() && (SPEEDS.0..=SPEEDS.1).contains(&value)) {
                return Err(CommandError::Speed(value));
            }
            *speed = value;
        }
        other => {
            let e = episode.as_mut().ok_or(CommandError::NoEpisode)?;
            match other {
                Command::Push { force } => {
                    let push = e.env.task().push();
                    if !(force.is_finite() && force.abs() <= push.max) {
                        return Err(CommandError::Push {
                            acts_on: push.acts_on,
                            max: push.max,
                            unit: push.unit,
                            force,
                        });
                    }
                    e.push = (force, PUSH_STEPS);
                }
                Command::Set { param, value } => {
                    let changed = e.env.task().with_parameter(&param, value)?;
                    let _ = e.env.set_task(&changed);
                    send(e.announce());
                }
                Command::Noise { scale } => {
                    if !(scale.is_finite() && (0.0..=10.0).contains(&scale)) {
                        return Err(CommandError::Noise(scale));
                    }
                    e.noise = scale;
                }
                Command::Act { action } => {
                    let actions = e.env.task().actions();
                    if action >= actions {
                        return Err(CommandError::Action { action, actions });
                    }
                    e.held = action;
                    e.held_value = None;
                }
                Command::Hold { value } => {
                    let task = e.env.task();
                    let Some((low, high)) = task.continuous_bounds() else {
                        return Err(CommandError::NotContinuous { task: task.name() });
                    };
                    if !(value.is_finite() && (f64::from(low)..=f64::from(high)).contains(&value)) {
                        return Err(CommandError::Hold {
                            task: task.name(),
                            low,
                            high,
                            value,
                        });
                    }
                    e.held_value = Some(value as f32);
                }
                Command::Reset { seed } => {
                    let seed = seed.unwrap_or(e.seed.wrapping_add(1));
                    e.start(seed);
                    send(e.announce());
                }
                Command::Play { .. } | Command::Speed { .. } => unreachable!("handled above"),
            }
        }
    }
    Ok(())
}
