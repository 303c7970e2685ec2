//! One environment of one task: its parameters, state, step count and generator.

use serde::{Deserialize, Serialize};

use super::{Dynamics, EnvError, Obs, Status, StepResult};
use crate::rng::{self, Rng};

/// One environment whose resets follow the reference's `reset(seed=seed)` and then `reset()`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct Episode<D: Dynamics> {
    params: D,
    state: D::State,
    steps: u32,
    status: Status,
    rng: Rng,
}

impl<D: Dynamics> Episode<D> {
    /// A new environment; the first episode has started, as if `reset` had been called.
    pub fn new(params: D, seed: u64) -> Episode<D> {
        let mut rng = rng::seeded(seed);
        let state = params.start(&mut rng);
        Episode {
            params,
            state,
            steps: 0,
            status: Status::Running,
            rng,
        }
    }

    /// An environment started from an exact state (later resets seeded by `seed`).
    pub fn from_state(params: D, state: D::State, seed: u64) -> Episode<D> {
        Episode {
            params,
            state,
            steps: 0,
            status: Status::Running,
            rng: rng::seeded(seed),
        }
    }

    /// Starts a new episode from the environment's generator.
    pub fn reset(&mut self) {
        let state = self.params.start(&mut self.rng);
        self.reset_to(state);
    }

    /// Starts a new episode drawn between `low` and `high` ([`Dynamics::start_between`]).
    pub fn reset_between(&mut self, low: f64, high: f64) {
        let state = self.params.start_between(&mut self.rng, low, high);
        self.reset_to(state);
    }

    /// Restarts the episode from an exact state.
    pub fn reset_to(&mut self, state: D::State) {
        self.state = state;
        self.steps = 0;
        self.status = Status::Running;
    }

    /// The environment's generator (resets and any noise draw from it).
    pub fn rng(&self) -> &Rng {
        &self.rng
    }

    /// Replaces the environment's generator; the episode goes on from its state.
    pub fn set_rng(&mut self, rng: Rng) {
        self.rng = rng;
    }

    /// The parameters.
    pub fn params(&self) -> &D {
        &self.params
    }

    /// Changes the parameters; the episode goes on from its state with the new physics.
    pub fn set_params(&mut self, params: D) {
        self.params = params;
    }

    /// The exact state.
    pub fn state(&self) -> D::State {
        self.state
    }

    /// Steps taken in this episode.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// Where the episode stands.
    pub fn status(&self) -> Status {
        self.status
    }

    /// The current observation (the reference's reset observation before the first step).
    pub fn observation(&self) -> Obs {
        let mut obs = Obs::zeros(D::OBS);
        if self.steps == 0 {
            self.params.observe_start(&self.state, &mut obs);
        } else {
            self.params.observe(&self.state, &mut obs);
        }
        obs
    }

    /// Takes action `action` with `push` added to the actuation (0 for none).
    #[inline]
    pub fn step(&mut self, action: usize, push: f64) -> Result<StepResult, EnvError> {
        if action >= D::ACTION_NAMES.len() {
            return Err(EnvError::Action {
                action,
                task: D::NAME,
                actions: D::ACTION_NAMES.len(),
            });
        }
        self.step_by(|p, s, rng| p.step(s, action, push, rng))
    }

    /// Takes the continuous action `action` ([`Dynamics::step_continuous`]) with `push` added
    /// to the actuation.
    #[inline]
    pub fn step_continuous(&mut self, action: f32, push: f64) -> Result<StepResult, EnvError> {
        if self.params.continuous_bounds().is_none() {
            return Err(EnvError::NotContinuous { task: D::NAME });
        }
        self.step_by(|p, s, rng| p.step_continuous(s, action, push, rng))
    }

    /// Takes a step to the state `next` computes from the parameters, the state and the
    /// environment's generator, in place of an action index. Counting, termination and
    /// truncation are [`Episode::step`]'s.
    ///
    /// `#[inline]`, not `#[inline(always)]`: forced inlining into `bench env`'s loop of single
    /// CartPole steps makes that loop slower though it runs fewer instructions, because the
    /// dependency chain from one step to the next gets longer.
    #[inline]
    fn step_by(
        &mut self,
        next: impl FnOnce(&D, &D::State, &mut Rng) -> D::State,
    ) -> Result<StepResult, EnvError> {
        if self.status != Status::Running {
            return Err(EnvError::EpisodeOver {
                status: self.status,
                steps: self.steps,
            });
        }
        self.state = next(&self.params, &self.state, &mut self.rng);
        self.steps += 1;
        let terminated = self.params.is_terminal(&self.state);
        let truncated = !terminated
            && self
                .params
                .max_episode_steps()
                .is_some_and(|m| self.steps >= m);
        self.status = if terminated {
            Status::Terminated
        } else if truncated {
            Status::Truncated
        } else {
            Status::Running
        };
        Ok(StepResult {
            reward: self.params.reward(&self.state, terminated),
            terminated,
            truncated,
        })
    }
}
