//! Many environments of one task stepped together.
//!
//! Lane `i` behaves exactly like `Episode::new(params, seeds[i])` given the same actions and a
//! reset after each finished episode: the step is the same function, so results are
//! bit-identical. The batch exists for evaluation and throughput, where it removes per-step call
//! overhead and lays the observations out as the rows of one `[n, obs]` matrix.

use serde::{Deserialize, Serialize};

use super::{Dynamics, EnvError, Status};
use crate::rng::{self, Rng};

/// Where [`Batch::step_autoreset`] writes each lane's results.
#[derive(Debug)]
pub struct LaneResults<'a> {
    /// Row-major `[lanes, obs]` observations.
    pub obs: &'a mut [f32],
    pub rewards: &'a mut [f64],
    pub terminated: &'a mut [bool],
    pub truncated: &'a mut [bool],
}

/// Every lane's episode, for [`Dynamics::step_lanes`]: the batch's own vectors, lent out.
#[derive(Debug)]
pub struct Lanes<'a, S> {
    pub states: &'a mut [S],
    /// Steps taken in each lane's current episode.
    pub steps: &'a mut [u32],
    pub status: &'a mut [Status],
    /// Each lane's reward for its last step (0 before the first).
    pub rewards: &'a mut [f64],
    pub returns: &'a mut [f64],
    pub rngs: &'a mut [Rng],
    /// The step limit (`u32::MAX` for none).
    pub limit: u32,
}

impl<S: Copy> Lanes<'_, S> {
    /// The number of lanes.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether there are no lanes.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// Steps lane `i` with [`Dynamics::step`] if it is running.
    #[inline(always)]
    pub fn step_one<D: Dynamics<State = S>>(
        &mut self,
        params: &D,
        i: usize,
        action: usize,
        push: f64,
    ) {
        if self.status[i] == Status::Running {
            let new = params.step(&self.states[i], action, push, &mut self.rngs[i]);
            let terminated = params.is_terminal(&new);
            self.finish(i, new, params.reward(&new, terminated), terminated);
        }
    }

    /// Records that running lane `i` stepped into `new` with `reward`: its state, step count,
    /// return and status (terminated before truncated, as Gymnasium's `TimeLimit` has it).
    #[inline(always)]
    pub fn finish(&mut self, i: usize, new: S, reward: f64, terminated: bool) {
        self.states[i] = new;
        self.steps[i] += 1;
        self.rewards[i] = reward;
        self.returns[i] += reward;
        self.status[i] = if terminated {
            Status::Terminated
        } else if self.steps[i] >= self.limit {
            Status::Truncated
        } else {
            Status::Running
        };
    }

    /// Writes lane `i`'s observation, last reward and end flags into `out` (the reference's
    /// reset observation before the first step).
    #[inline(always)]
    pub fn report<D: Dynamics<State = S>>(&self, params: &D, i: usize, out: &mut LaneResults) {
        let state = &self.states[i];
        let row = &mut out.obs[i * D::OBS..(i + 1) * D::OBS];
        if self.steps[i] == 0 {
            params.observe_start(state, row);
        } else {
            params.observe(state, row);
        }
        out.rewards[i] = self.rewards[i];
        out.terminated[i] = self.status[i] == Status::Terminated;
        out.truncated[i] = self.status[i] == Status::Truncated;
    }
}

/// [`Dynamics::step_lanes`] one lane at a time with [`Dynamics::step`] (every task's default).
#[inline]
pub fn step_lanes_one_by_one<D: Dynamics>(
    params: &D,
    mut lanes: Lanes<D::State>,
    actions: &[usize],
    pushes: Option<&[f64]>,
    mut out: Option<&mut LaneResults>,
) {
    for i in 0..lanes.len() {
        lanes.step_one(params, i, actions[i], pushes.map_or(0.0, |p| p[i]));
        if let Some(out) = out.as_deref_mut() {
            lanes.report(params, i, out);
        }
    }
}

/// A batch of independent environments sharing one parameter set.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct Batch<D: Dynamics> {
    params: D,
    states: Vec<D::State>,
    steps: Vec<u32>,
    status: Vec<Status>,
    returns: Vec<f64>,
    /// Each lane's reward for its last step (0 before the first).
    rewards: Vec<f64>,
    rngs: Vec<Rng>,
}

impl<D: Dynamics> Batch<D> {
    /// One lane per seed, each started as `Episode::new(params, seed)` starts.
    pub fn new(params: D, seeds: impl IntoIterator<Item = u64>) -> Batch<D> {
        let mut rngs: Vec<Rng> = seeds.into_iter().map(rng::seeded).collect();
        let states: Vec<D::State> = rngs.iter_mut().map(|r| params.start(r)).collect();
        let n = rngs.len();
        Batch {
            params,
            states,
            steps: vec![0; n],
            status: vec![Status::Running; n],
            returns: vec![0.0; n],
            rewards: vec![0.0; n],
            rngs,
        }
    }

    /// The number of lanes.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether the batch has no lanes.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// The parameters shared by every lane.
    pub fn params(&self) -> &D {
        &self.params
    }

    /// Whether every lane has each of its parts (a batch read back from a file or a pickle
    /// might not).
    pub fn lanes_agree(&self) -> bool {
        let n = self.states.len();
        [
            self.steps.len(),
            self.status.len(),
            self.returns.len(),
            self.rewards.len(),
            self.rngs.len(),
        ]
        .iter()
        .all(|&l| l == n)
    }

    /// Steps every running lane with its action and push (none: 0). Lanes whose episode has
    /// ended keep their final state (and ignore their action) until they are reset.
    ///
    /// # Panics
    /// If `actions` (or `pushes`) does not have one entry per lane, or an action does not exist
    /// (a caller's bug, not input).
    pub fn step(&mut self, actions: &[usize], pushes: Option<&[f64]>) {
        self.step_reporting(actions, pushes, None);
    }

    /// [`Batch::step`], then every lane's results into `out`.
    fn step_reporting(
        &mut self,
        actions: &[usize],
        pushes: Option<&[f64]>,
        out: Option<&mut LaneResults>,
    ) {
        let n = self.len();
        assert_eq!(actions.len(), n, "Batch::step needs one action per lane");
        if let Some(p) = pushes {
            assert_eq!(p.len(), n, "Batch::step needs one push per lane");
        }
        let actions_count = D::ACTION_NAMES.len();
        assert!(
            actions.iter().all(|&a| a < actions_count),
            "an action is out of range"
        );
        let params = self.params;
        params.step_lanes(self.lanes(), actions, pushes, out);
    }

    /// One step with Gymnasium's next-step autoreset, writing every lane's results: a lane
    /// marked in `autoreset` (its episode ended at the previous call) starts a new episode from
    /// its generator instead of stepping, ignoring its action, and reports reward 0 and no end;
    /// the others step. `autoreset` is then set for every lane whose episode just ended. `obs`
    /// is row-major `[lanes, OBS]`.
    ///
    /// # Panics
    /// If a slice does not have one entry (one row of `obs`) per lane, or an action does not
    /// exist.
    pub fn step_autoreset(
        &mut self,
        actions: &[usize],
        autoreset: &mut [bool],
        mut out: LaneResults,
    ) {
        self.check_results(autoreset, &out);
        // The lanes due for a reset have ended, so the step leaves them as they are; their
        // results are written again after the reset.
        self.step_reporting(actions, None, Some(&mut out));
        self.autoreset(autoreset, &mut out);
    }

    /// [`Batch::step_autoreset`] with a continuous action per lane
    /// ([`Dynamics::step_continuous`]).
    ///
    /// # Panics
    /// If a slice does not have one entry (one row of `obs`) per lane.
    pub fn step_continuous_autoreset(
        &mut self,
        actions: &[f32],
        autoreset: &mut [bool],
        mut out: LaneResults,
    ) -> Result<(), EnvError> {
        self.check_results(autoreset, &out);
        self.step_continuous_reporting(actions, None, Some(&mut out))?;
        self.autoreset(autoreset, &mut out);
        Ok(())
    }

    /// Steps every running lane with its continuous action ([`Dynamics::step_continuous`])
    /// and push (none: 0); lanes whose episode has ended keep their final state.
    ///
    /// # Panics
    /// If `actions` (or `pushes`) does not have one entry per lane.
    pub fn step_continuous(
        &mut self,
        actions: &[f32],
        pushes: Option<&[f64]>,
    ) -> Result<(), EnvError> {
        self.step_continuous_reporting(actions, pushes, None)
    }

    fn step_continuous_reporting(
        &mut self,
        actions: &[f32],
        pushes: Option<&[f64]>,
        mut out: Option<&mut LaneResults>,
    ) -> Result<(), EnvError> {
        if self.params.continuous_bounds().is_none() {
            return Err(EnvError::NotContinuous { task: D::NAME });
        }
        let n = self.len();
        assert_eq!(
            actions.len(),
            n,
            "Batch::step_continuous needs one action per lane"
        );
        if let Some(p) = pushes {
            assert_eq!(p.len(), n, "Batch::step_continuous needs one push per lane");
        }
        let params = self.params;
        let mut lanes = self.lanes();
        for i in 0..lanes.len() {
            if lanes.status[i] == Status::Running {
                let push = pushes.map_or(0.0, |p| p[i]);
                let new =
                    params.step_continuous(&lanes.states[i], actions[i], push, &mut lanes.rngs[i]);
                let terminated = params.is_terminal(&new);
                lanes.finish(i, new, params.reward(&new, terminated), terminated);
            }
            if let Some(out) = out.as_deref_mut() {
                lanes.report(&params, i, out);
            }
        }
        Ok(())
    }

    /// Every lane's episode, lent out to a step.
    fn lanes(&mut self) -> Lanes<'_, D::State> {
        Lanes {
            states: &mut self.states,
            steps: &mut self.steps,
            status: &mut self.status,
            rewards: &mut self.rewards,
            returns: &mut self.returns,
            rngs: &mut self.rngs,
            limit: self.params.max_episode_steps().unwrap_or(u32::MAX),
        }
    }

    fn check_results(&self, autoreset: &[bool], out: &LaneResults) {
        let n = self.len();
        assert!(
            autoreset.len() == n
                && out.obs.len() == n * D::OBS
                && out.rewards.len() == n
                && out.terminated.len() == n
                && out.truncated.len() == n,
            "Batch::step_autoreset needs one result of each kind per lane"
        );
    }

    /// After a step: the lanes marked in `autoreset` start a new episode and report it (reward
    /// 0, no end); `autoreset` is then set for every lane whose episode just ended.
    fn autoreset(&mut self, autoreset: &mut [bool], out: &mut LaneResults) {
        for (i, due) in autoreset.iter_mut().enumerate() {
            if *due {
                self.reset_lane(i);
                self.observe(i, &mut out.obs[i * D::OBS..(i + 1) * D::OBS]);
                out.rewards[i] = 0.0;
                out.terminated[i] = false;
                out.truncated[i] = false;
                *due = false;
            } else {
                *due = self.status[i] != Status::Running;
            }
        }
    }

    /// Starts a new episode in every lane whose episode has ended; returns how many.
    pub fn reset_done(&mut self) -> usize {
        let mut count = 0;
        for i in 0..self.len() {
            if self.status[i] != Status::Running {
                self.reset_lane(i);
                count += 1;
            }
        }
        count
    }

    /// Starts a new episode in lane `i` from its own generator.
    pub fn reset_lane(&mut self, i: usize) {
        let state = self.params.start(&mut self.rngs[i]);
        self.set_state(i, state);
    }

    /// Starts a new episode in lane `i` drawn between `low` and `high`
    /// ([`Dynamics::start_between`]).
    pub fn reset_lane_between(&mut self, i: usize, low: f64, high: f64) {
        let state = self.params.start_between(&mut self.rngs[i], low, high);
        self.set_state(i, state);
    }

    /// Starts a new episode in lane `i` from a generator seeded with `seed` (as
    /// `reset(seed=seed)` does).
    pub fn reseed_lane(&mut self, i: usize, seed: u64) {
        self.rngs[i] = rng::seeded(seed);
        self.reset_lane(i);
    }

    /// [`Batch::reseed_lane`] with the start drawn between `low` and `high`.
    pub fn reseed_lane_between(&mut self, i: usize, seed: u64, low: f64, high: f64) {
        self.rngs[i] = rng::seeded(seed);
        self.reset_lane_between(i, low, high);
    }

    /// Starts lane `i` from an exact state.
    pub fn set_state(&mut self, i: usize, state: D::State) {
        self.states[i] = state;
        self.steps[i] = 0;
        self.returns[i] = 0.0;
        self.rewards[i] = 0.0;
        self.status[i] = Status::Running;
    }

    /// The exact state of lane `i`.
    pub fn state(&self, i: usize) -> D::State {
        self.states[i]
    }

    /// Lane `i`'s observed values in `f64` (before the `f32` cast).
    pub fn observe_f64(&self, i: usize, out: &mut [f64]) {
        self.params.observe_f64(&self.states[i], out);
    }

    /// The observation of lane `i` (the reference's reset observation before its first step).
    #[inline]
    pub fn observe(&self, i: usize, out: &mut [f32]) {
        if self.steps[i] == 0 {
            self.params.observe_start(&self.states[i], out);
        } else {
            self.params.observe(&self.states[i], out);
        }
    }

    /// Where lane `i`'s episode stands.
    pub fn status(&self, i: usize) -> Status {
        self.status[i]
    }

    /// Steps taken in lane `i`'s current episode.
    pub fn steps(&self, i: usize) -> u32 {
        self.steps[i]
    }

    /// The reward of lane `i`'s last step.
    pub fn last_reward(&self, i: usize) -> f64 {
        self.rewards[i]
    }

    /// The return of lane `i`'s current episode so far.
    pub fn episode_return(&self, i: usize) -> f64 {
        self.returns[i]
    }
}
