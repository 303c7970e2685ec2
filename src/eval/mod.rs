//! Evaluating a greedy policy over many episodes of any task, all stepped together in one
//! batch, with optional disturbances ([`disturb`]).
//!
//! Episode `i` starts where the reference's `reset(seed=seed + i)` starts, so an evaluation can
//! be repeated in Gymnasium itself.

pub mod disturb;

use serde::{Deserialize, Serialize};

use crate::tasks::{MAX_OBS, Status, Task, VecEnv};
use disturb::{Disturbance, EpisodeDisturbance};

/// Anything that picks actions for a batch of observations: action indices, or, for a policy
/// whose [`Policy::continuous`] says so, values of the task's continuous action.
pub trait Policy {
    /// Writes one action index per observation row; `observations` is row-major
    /// `[actions.len(), obs]` with the task's observation width. A continuous policy writes the
    /// index of the discrete action nearest its own ([`nearest_index`]).
    fn act_batch(&mut self, observations: &[f32], actions: &mut [usize]);
    /// The bounds of its continuous action, for a policy that acts with the task's continuous
    /// action ([`Policy::act_batch_continuous`]); `None` for one that picks action indices.
    fn continuous(&self) -> Option<(f32, f32)> {
        None
    }
    /// Writes one continuous action per row, inside [`Policy::continuous`]'s bounds. A discrete
    /// policy writes the values its indices stand for (the bounds and 0, `twin`).
    fn act_batch_continuous(
        &mut self,
        observations: &[f32],
        twin: (f32, f32),
        actions: &mut [f32],
    ) {
        let mut indices = vec![0usize; actions.len()];
        self.act_batch(observations, &mut indices);
        twin_values(&indices, twin, actions);
    }
}

/// The continuous actions that discrete actions `indices` stand for on a task whose continuous
/// action has bounds `twin`: the low bound, 0 and the high bound.
pub fn twin_values(indices: &[usize], (low, high): (f32, f32), actions: &mut [f32]) {
    for (a, &i) in actions.iter_mut().zip(indices) {
        *a = [low, 0.0, high][i];
    }
}

/// The index of the discrete action (of a task with a continuous one: `low`, 0, `high`) nearest
/// the continuous action `value`, the first of equals.
pub fn nearest_index(value: f32, (low, high): (f32, f32)) -> usize {
    let mut best = 0;
    for (i, v) in [low, 0.0, high].into_iter().enumerate() {
        if (v - value).abs() < ([low, 0.0, high][best] - value).abs() {
            best = i;
        }
    }
    best
}

/// Several policies acting at once, each on its own rows: a population's networks, whose
/// greedy actions come from one batched forward pass.
pub trait Policies {
    /// Writes one action index per row: `observations` is row-major `[members, rows, obs]`,
    /// `actions` `[members, rows]`, member `m`'s rows acted on by its own policy alone (what a
    /// row gets must not depend on the other rows).
    fn act_members(&mut self, observations: &[f32], rows: usize, actions: &mut [usize]);
    /// Whether the members act with the task's continuous action ([`Policy::continuous`]).
    fn continuous(&self) -> bool {
        false
    }
    /// [`Policies::act_members`] with continuous actions, for members that act with them.
    fn act_members_continuous(
        &mut self,
        observations: &[f32],
        rows: usize,
        twin: (f32, f32),
        actions: &mut [f32],
    ) {
        let mut indices = vec![0usize; actions.len()];
        self.act_members(observations, rows, &mut indices);
        twin_values(&indices, twin, actions);
    }
}

/// One policy as a group of one.
struct One<'a>(&'a mut dyn Policy);

impl Policies for One<'_> {
    fn act_members(&mut self, observations: &[f32], _rows: usize, actions: &mut [usize]) {
        self.0.act_batch(observations, actions);
    }

    fn continuous(&self) -> bool {
        self.0.continuous().is_some()
    }

    fn act_members_continuous(
        &mut self,
        observations: &[f32],
        _rows: usize,
        twin: (f32, f32),
        actions: &mut [f32],
    ) {
        self.0.act_batch_continuous(observations, twin, actions);
    }
}

/// Returns and lengths over an evaluation, summarised.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    /// Episodes run.
    pub episodes: usize,
    /// Mean return (for CartPole, one reward per step: the mean length).
    pub mean: f64,
    /// Population standard deviation of the return.
    pub std: f64,
    /// Lowest return.
    pub min: f64,
    /// Highest return.
    pub max: f64,
    /// Mean episode length in steps.
    pub mean_length: f64,
    /// Share of episodes that reached the step limit (truncated rather than terminated).
    pub share_reaching_limit: f64,
    /// Share of episodes that succeeded by the task's measure (CartPole and the swing-up: lasting
    /// to the limit; Acrobot and the mountain cars: reaching the goal; Pendulum: a return of
    /// -200 or more).
    pub share_succeeded: f64,
    /// Every episode's return, in seed order, for evaluations of at most [`KEEP_EPISODES`].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub returns: Vec<f64>,
    /// Every episode's length, in seed order, for evaluations of at most [`KEEP_EPISODES`].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub lengths: Vec<u32>,
    /// The running figures, for pooling summaries exactly.
    #[serde(skip)]
    tally: Tally,
}

/// Evaluations of up to this many episodes list every episode's return and length; longer
/// ones keep only the running figures, so any number of episodes runs in bounded memory.
pub const KEEP_EPISODES: usize = 100_000;

/// Episodes stepped together: enough lanes to keep a batched policy busy, few enough that an
/// evaluation of any length needs a few megabytes. Results do not depend on it.
pub const CHUNK_EPISODES: usize = 4096;

impl EvalSummary {
    /// Several evaluations as one: every episode of every summary, in order.
    pub fn pooled<'a>(summaries: impl IntoIterator<Item = &'a EvalSummary>) -> EvalSummary {
        let mut all = Tally::keeping(false);
        let mut lists = Some((Vec::new(), Vec::new()));
        for s in summaries {
            all.merge(&s.tally);
            match &mut lists {
                Some((r, l)) if s.returns.len() == s.episodes => {
                    r.extend_from_slice(&s.returns);
                    l.extend_from_slice(&s.lengths);
                }
                _ => lists = None,
            }
        }
        all.kept = lists.filter(|(r, _)| r.len() <= KEEP_EPISODES);
        all.summary()
    }
}

/// The running figures of an evaluation, episode by episode in seed order, so that the result
/// is the same however the episodes were batched. The mean is the sum over the count (exactly
/// as a two-pass mean adds); the spread is Welford's.
#[derive(Debug, Clone, PartialEq, Default)]
struct Tally {
    n: u64,
    sum: f64,
    /// Welford's running mean and sum of squared deviations.
    running_mean: f64,
    m2: f64,
    min: f64,
    max: f64,
    length_sum: u64,
    truncated: u64,
    succeeded: u64,
    /// Per-episode lists while there are at most KEEP_EPISODES (None once dropped).
    kept: Option<(Vec<f64>, Vec<u32>)>,
}

impl Tally {
    fn keeping(keep: bool) -> Tally {
        Tally {
            n: 0,
            // What an empty f64 sum is, so one episode's -0.0 stays -0.0 as a plain sum keeps it.
            sum: std::iter::empty::<f64>().sum(),
            running_mean: 0.0,
            m2: 0.0,
            min: f64::NAN,
            max: f64::NAN,
            length_sum: 0,
            truncated: 0,
            succeeded: 0,
            kept: keep.then(|| (Vec::new(), Vec::new())),
        }
    }

    fn add(&mut self, ret: f64, length: u32, truncated: bool, succeeded: bool) {
        self.n += 1;
        self.sum += ret;
        let delta = ret - self.running_mean;
        self.running_mean += delta / self.n as f64;
        self.m2 += delta * (ret - self.running_mean);
        self.min = self.min.min(ret);
        self.max = self.max.max(ret);
        self.length_sum += u64::from(length);
        self.truncated += u64::from(truncated);
        self.succeeded += u64::from(succeeded);
        if let Some((returns, lengths)) = &mut self.kept {
            returns.push(ret);
            lengths.push(length);
        }
    }

    /// Adds another tally's running figures after this one's (Chan's update for the spread);
    /// per-episode lists are the caller's.
    fn merge(&mut self, other: &Tally) {
        if other.n == 0 {
            return;
        }
        let (na, nb) = (self.n as f64, other.n as f64);
        let n = na + nb;
        let delta = other.running_mean - self.running_mean;
        self.m2 += other.m2 + delta * delta * na * nb / n;
        self.running_mean += delta * nb / n;
        self.n += other.n;
        self.sum += other.sum;
        self.min = self.min.min(other.min);
        self.max = self.max.max(other.max);
        self.length_sum += other.length_sum;
        self.truncated += other.truncated;
        self.succeeded += other.succeeded;
    }

    fn summary(mut self) -> EvalSummary {
        let n = self.n as f64;
        let (mean, std) = if self.n == 0 {
            (f64::NAN, f64::NAN)
        } else {
            (self.sum / n, (self.m2 / n).max(0.0).sqrt())
        };
        // The lists move into the summary; its tally keeps the running figures only.
        let (returns, lengths) = self.kept.take().unwrap_or_default();
        EvalSummary {
            episodes: self.n as usize,
            mean,
            std,
            min: self.min,
            max: self.max,
            mean_length: self.length_sum as f64 / n,
            share_reaching_limit: self.truncated as f64 / n,
            share_succeeded: self.succeeded as f64 / n,
            returns,
            lengths,
            tally: self,
        }
    }
}

/// How a long evaluation runs: in chunks of episodes, with progress, and a way to stop.
pub struct EvalOptions<'a> {
    /// Episodes stepped together ([`CHUNK_EPISODES`] by default); results do not depend on it.
    pub chunk: usize,
    /// When set, the evaluation ends after the chunk under way; the summary covers the episodes
    /// of the finished chunks (the first ones, in seed order).
    pub stop: Option<&'a std::sync::atomic::AtomicBool>,
    /// Hears the number of episodes finished after every chunk.
    pub on_progress: Option<&'a mut dyn FnMut(usize)>,
}

impl Default for EvalOptions<'_> {
    fn default() -> Self {
        EvalOptions {
            chunk: CHUNK_EPISODES,
            stop: None,
            on_progress: None,
        }
    }
}

/// Runs `episodes` greedy episodes of `policy` on `task` (physics changes are part of it),
/// episode `i` seeded with `seed + i`, under `disturbance` ([`Disturbance::NONE`] for a plain
/// evaluation). The disturbance must have been checked against the task.
pub fn evaluate(
    policy: &mut dyn Policy,
    task: &Task,
    disturbance: &Disturbance,
    episodes: usize,
    seed: u64,
) -> EvalSummary {
    evaluate_with(
        policy,
        task,
        disturbance,
        episodes,
        seed,
        EvalOptions::default(),
    )
}

/// [`evaluate`] in chunks of `options.chunk` episodes, in memory that does not grow with
/// `episodes` beyond the per-episode lists of [`KEEP_EPISODES`].
pub fn evaluate_with(
    policy: &mut dyn Policy,
    task: &Task,
    disturbance: &Disturbance,
    episodes: usize,
    seed: u64,
    options: EvalOptions,
) -> EvalSummary {
    let mut one = One(policy);
    evaluate_each(&mut one, 1, task, disturbance, episodes, seed, options)
        .pop()
        .expect("one member, one summary")
}

/// [`evaluate_with`] of each of `members` policies at once, on the same episodes: summary `m`
/// is exactly what [`evaluate_with`] of member `m` alone gives.
pub fn evaluate_each(
    policies: &mut dyn Policies,
    members: usize,
    task: &Task,
    disturbance: &Disturbance,
    episodes: usize,
    seed: u64,
    mut options: EvalOptions,
) -> Vec<EvalSummary> {
    let chunk = options.chunk.max(1);
    let success = task.success();
    let mut tallies: Vec<Tally> = (0..members)
        .map(|_| Tally::keeping(episodes <= KEEP_EPISODES))
        .collect();
    let mut first = 0;
    while first < episodes {
        if options
            .stop
            .is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed))
        {
            break;
        }
        let n = chunk.min(episodes - first);
        let start = seed.wrapping_add(first as u64);
        let batch = run_episodes(
            policies,
            members,
            task,
            disturbance,
            n,
            start,
            Watch::Nothing,
        );
        for (m, tally) in tallies.iter_mut().enumerate() {
            for i in m * n..(m + 1) * n {
                let status = batch.status(i);
                tally.add(
                    batch.episode_return(i),
                    batch.steps(i),
                    status == Status::Truncated,
                    success.of(status, batch.episode_return(i)),
                );
            }
        }
        first += n;
        if let Some(f) = options.on_progress.as_mut() {
            f(first);
        }
    }
    tallies.into_iter().map(Tally::summary).collect()
}

/// Whether each of `members` policies succeeds in every one of `episodes` greedy episodes on
/// `task`, episode `i` seeded with `seed + i`: a member's episodes stop at its first failure, so
/// a policy that fails costs little more than its shortest failing episode.
pub fn succeeds_in_all(
    policies: &mut dyn Policies,
    members: usize,
    task: &Task,
    episodes: usize,
    seed: u64,
) -> Vec<bool> {
    let success = task.success();
    let batch = run_episodes(
        policies,
        members,
        task,
        &Disturbance::NONE,
        episodes,
        seed,
        Watch::StopAtFailure,
    );
    (0..members)
        .map(|m| {
            (m * episodes..(m + 1) * episodes)
                .all(|i| success.of(batch.status(i), batch.episode_return(i)))
        })
        .collect()
}

/// One greedy episode, step by step: what an animation draws.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// The task it ran on.
    pub task: Task,
    /// The start state and the state after every step (one more than `actions`).
    pub states: Vec<Vec<f64>>,
    /// The action taken at each step (for a continuous policy, the discrete action nearest its
    /// own).
    pub actions: Vec<usize>,
    /// The continuous action taken at each step, for a policy that acts with one (empty for
    /// the others).
    pub continuous_actions: Vec<f32>,
    /// The push added at each step (0 for none).
    pub pushes: Vec<f64>,
    /// The reward of each step.
    pub rewards: Vec<f64>,
    /// How the episode ended.
    pub status: Status,
}

/// The episode seeded `seed` of [`evaluate`] (its episode 0), recorded.
pub fn rollout(
    policy: &mut dyn Policy,
    task: &Task,
    disturbance: &Disturbance,
    seed: u64,
) -> Trajectory {
    let mut trajectory = Trajectory {
        task: *task,
        states: Vec::new(),
        actions: Vec::new(),
        continuous_actions: Vec::new(),
        pushes: Vec::new(),
        rewards: Vec::new(),
        status: Status::Running,
    };
    let mut one = One(policy);
    let batch = run_episodes(
        &mut one,
        1,
        task,
        disturbance,
        1,
        seed,
        Watch::Record(&mut trajectory),
    );
    trajectory.states.push(batch.state(0));
    trajectory.status = batch.status(0);
    trajectory
}

/// What [`run_episodes`] does besides stepping.
enum Watch<'a> {
    Nothing,
    /// Records the first episode of the first member.
    Record(&'a mut Trajectory),
    /// Ends all of a member's episodes at the first that fails.
    StopAtFailure,
}

/// Steps every episode of every member to its end, member `m`'s episode `i` in lane
/// `m * episodes + i` seeded `seed + i`; `record` receives lane 0's steps. Members that act
/// with a continuous action step the task's continuous action.
///
/// # Panics
/// If continuous members act on a task without a continuous action (loading a model checks
/// its task first). Each step the members
/// act on their running episodes in seed order, as many rows each as the member with most (rows
/// past a member's own hold earlier observations; their actions are unused, and no row's action
/// depends on another row).
fn run_episodes(
    policies: &mut dyn Policies,
    members: usize,
    task: &Task,
    disturbance: &Disturbance,
    episodes: usize,
    seed: u64,
    watch: Watch,
) -> VecEnv {
    let (mut record, stop_at_failure) = match watch {
        Watch::Nothing => (None, false),
        Watch::Record(trajectory) => (Some(trajectory), false),
        Watch::StopAtFailure => (None, true),
    };
    let success = task.success();
    let width = task.obs_dim();
    let lanes = members * episodes;
    let seed_of = |lane: usize| seed.wrapping_add((lane % episodes.max(1)) as u64);
    let mut batch = VecEnv::new(task, (0..lanes).map(seed_of));
    let mut disturbances: Vec<EpisodeDisturbance> = (0..lanes)
        .map(|lane| EpisodeDisturbance::new(disturbance.clone(), seed_of(lane)))
        .collect();
    // Each member's running lanes, in seed order.
    let mut running: Vec<Vec<usize>> = (0..members)
        .map(|m| (m * episodes..(m + 1) * episodes).collect())
        .collect();
    let mut observations = vec![0f32; width * lanes];
    let continuous = policies.continuous().then(|| {
        task.continuous_bounds()
            .expect("a continuous policy acts on a task with a continuous action")
    });
    let mut chosen = vec![0usize; lanes];
    let mut chosen_values = vec![0f32; if continuous.is_some() { lanes } else { 0 }];
    let mut values_taken = chosen_values.clone();
    let mut actions = vec![0usize; lanes];
    let mut pushes = vec![0f64; lanes];
    let mut values = [0f64; MAX_OBS];
    loop {
        let rows = running.iter().map(Vec::len).max().unwrap_or(0);
        if rows == 0 {
            break;
        }
        for (m, lanes) in running.iter().enumerate() {
            let block = &mut observations[m * rows * width..(m + 1) * rows * width];
            for (row, &lane) in block.chunks_exact_mut(width).zip(lanes) {
                let d = &mut disturbances[lane];
                if d.noisy() {
                    batch.observe_f64(lane, &mut values[..width]);
                    d.observe(&values[..width], row);
                } else {
                    batch.observe(lane, row);
                }
            }
        }
        let acting = &observations[..members * rows * width];
        match continuous {
            Some(bounds) => {
                policies.act_members_continuous(
                    acting,
                    rows,
                    bounds,
                    &mut chosen_values[..members * rows],
                );
                for (c, v) in chosen.iter_mut().zip(&chosen_values[..members * rows]) {
                    *c = nearest_index(*v, bounds);
                }
            }
            None => policies.act_members(acting, rows, &mut chosen[..members * rows]),
        }
        for (m, lanes) in running.iter().enumerate() {
            for (k, &lane) in lanes.iter().enumerate() {
                actions[lane] = chosen[m * rows + k];
                if continuous.is_some() {
                    values_taken[lane] = chosen_values[m * rows + k];
                }
                pushes[lane] = disturbances[lane].push();
            }
        }
        let recording = record.is_some() && running[0].first() == Some(&0);
        if let Some(t) = record.as_deref_mut()
            && recording
        {
            t.states.push(batch.state(0));
            t.actions.push(actions[0]);
            if continuous.is_some() {
                t.continuous_actions.push(values_taken[0]);
            }
            t.pushes.push(pushes[0]);
        }
        // Without a disturbance every push is 0, which leaves each step exactly the plain one.
        match continuous {
            Some(_) => batch
                .step_continuous(&values_taken, Some(&pushes))
                .expect("the task was checked to take a continuous action"),
            None => batch.step_pushed(&actions, &pushes),
        }
        if let Some(t) = record.as_deref_mut()
            && recording
        {
            t.rewards.push(batch.last_reward(0));
        }
        for lanes in &mut running {
            if stop_at_failure
                && lanes.iter().any(|&lane| {
                    let status = batch.status(lane);
                    status != Status::Running && !success.of(status, batch.episode_return(lane))
                })
            {
                lanes.clear();
            }
            lanes.retain(|&lane| batch.status(lane) == Status::Running);
        }
    }
    batch
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tasks::{Episode, cartpole};

    struct AlwaysRight;
    impl Policy for AlwaysRight {
        fn act_batch(&mut self, _: &[f32], actions: &mut [usize]) {
            actions.fill(1);
        }
    }

    struct Balance;
    impl Policy for Balance {
        fn act_batch(&mut self, obs: &[f32], actions: &mut [usize]) {
            for (row, a) in obs.chunks_exact(4).zip(actions.iter_mut()) {
                let u = 0.05 * row[0] + 0.15 * row[1] + row[2] + 0.35 * row[3];
                *a = usize::from(u > 0.0);
            }
        }
    }

    fn cartpole() -> Task {
        Task::default()
    }

    #[test]
    fn batched_evaluation_equals_one_episode_at_a_time() {
        let summary = evaluate(&mut AlwaysRight, &cartpole(), &Disturbance::NONE, 20, 100);
        for (i, &length) in summary.lengths.iter().enumerate() {
            let mut env = Episode::new(cartpole::Params::default(), 100 + i as u64);
            let mut steps = 0;
            while !env.step(1, 0.0).unwrap().done() {
                steps += 1;
            }
            assert_eq!(length, steps + 1, "episode {i}");
            assert_eq!(summary.returns[i], f64::from(length));
        }
        assert_eq!(summary.share_reaching_limit, 0.0);
    }

    #[test]
    fn a_balancing_policy_reaches_the_limit() {
        let s = evaluate(&mut Balance, &cartpole(), &Disturbance::NONE, 10, 0);
        assert_eq!(s.min, 500.0);
        assert_eq!(s.mean, 500.0);
        assert_eq!(s.std, 0.0);
        assert_eq!(s.share_reaching_limit, 1.0);
        assert_eq!(s.share_succeeded, 1.0);
    }

    fn pushed(probability: f64, force: f64) -> Disturbance {
        Disturbance {
            push_probability: probability,
            push_force: force,
            ..Disturbance::NONE
        }
    }

    struct Biased;
    impl Policy for Biased {
        fn act_batch(&mut self, obs: &[f32], actions: &mut [usize]) {
            for (row, a) in obs.chunks_exact(4).zip(actions.iter_mut()) {
                *a = usize::from(row[2] + 0.2 * row[3] > 0.01);
            }
        }
    }

    /// Member 0 balances, member 1 always pushes right, member 2 balances with a bias: each on
    /// its own rows, whatever the rows past its running episodes hold.
    struct Three;
    impl Policies for Three {
        fn act_members(&mut self, obs: &[f32], rows: usize, actions: &mut [usize]) {
            for m in 0..3 {
                let o = &obs[m * rows * 4..(m + 1) * rows * 4];
                let a = &mut actions[m * rows..(m + 1) * rows];
                match m {
                    0 => Balance.act_batch(o, a),
                    1 => AlwaysRight.act_batch(o, a),
                    _ => Biased.act_batch(o, a),
                }
            }
        }
    }

    #[test]
    fn members_evaluated_together_get_what_each_gets_alone() {
        let task = cartpole();
        for disturbance in [Disturbance::NONE, pushed(0.1, 2.0)] {
            let options = EvalOptions::default();
            let together = evaluate_each(&mut Three, 3, &task, &disturbance, 30, 7, options);
            let alone = [
                evaluate(&mut Balance, &task, &disturbance, 30, 7),
                evaluate(&mut AlwaysRight, &task, &disturbance, 30, 7),
                evaluate(&mut Biased, &task, &disturbance, 30, 7),
            ];
            assert_eq!(together, alone);
            // The members' episodes end at different steps, so rows were padded.
            assert_ne!(alone[0].mean_length, alone[1].mean_length);
        }
    }

    #[test]
    fn succeeding_in_all_agrees_with_a_full_evaluation_and_a_failing_member_stops_early() {
        let long = cartpole()
            .with_parameter("max_episode_steps", 3000.0)
            .unwrap();
        for (task, episodes) in [(cartpole(), 30), (long, 12)] {
            let verdicts = succeeds_in_all(&mut Three, 3, &task, episodes, 7);
            let full = [
                evaluate(&mut Balance, &task, &Disturbance::NONE, episodes, 7),
                evaluate(&mut AlwaysRight, &task, &Disturbance::NONE, episodes, 7),
                evaluate(&mut Biased, &task, &Disturbance::NONE, episodes, 7),
            ];
            let expected: Vec<bool> = full.iter().map(|s| s.share_succeeded == 1.0).collect();
            assert_eq!(verdicts, expected);
            assert_eq!(verdicts[..2], [true, false]);
        }
        // A member that fails one episode among many that would last is stopped with it: the
        // batch steps no further than the failing episode's end.
        struct FailsFirst;
        impl Policies for FailsFirst {
            fn act_members(&mut self, obs: &[f32], rows: usize, actions: &mut [usize]) {
                Balance.act_batch(&obs[..rows * 4], &mut actions[..rows]);
                if rows == 4 {
                    // Row 0 is episode 0 while it runs: push it over.
                    actions[0] = 1;
                }
            }
        }
        let batch = run_episodes(
            &mut FailsFirst,
            1,
            &cartpole(),
            &Disturbance::NONE,
            4,
            0,
            Watch::StopAtFailure,
        );
        assert_eq!(batch.status(0), Status::Terminated);
        for lane in 1..4 {
            assert_eq!(batch.status(lane), Status::Running, "lane {lane}");
            assert_eq!(batch.steps(lane), batch.steps(0), "lane {lane}");
        }
    }

    #[test]
    fn pooled_summaries_count_every_episode_once() {
        let a = evaluate(&mut Balance, &cartpole(), &Disturbance::NONE, 2, 0);
        let b = evaluate(&mut AlwaysRight, &cartpole(), &Disturbance::NONE, 3, 0);
        let p = EvalSummary::pooled([&a, &b]);
        assert_eq!(p.episodes, 5);
        assert_eq!(p.lengths[..2], a.lengths[..]);
        assert_eq!(p.lengths[2..], b.lengths[..]);
        assert_eq!(p.share_reaching_limit, 0.4);
        assert!(
            EvalSummary::pooled([]).mean.is_nan(),
            "no episodes: NaN, not 0"
        );
    }

    #[test]
    fn disturbances_that_cannot_act_change_nothing() {
        let plain = evaluate(&mut Balance, &cartpole(), &Disturbance::NONE, 20, 5);
        let never = evaluate(&mut Balance, &cartpole(), &pushed(0.0, 100.0), 20, 5);
        let zero = evaluate(&mut Balance, &cartpole(), &pushed(1.0, 0.0), 20, 5);
        assert_eq!(plain, never);
        assert_eq!(plain, zero);
    }

    #[test]
    fn pushes_and_noise_hurt_and_repeat_episode_by_episode() {
        let strong = pushed(0.3, 30.0);
        let a = evaluate(&mut Balance, &cartpole(), &strong, 12, 40);
        let b = evaluate(&mut Balance, &cartpole(), &strong, 12, 40);
        assert_eq!(a, b);
        assert!(
            a.mean < 500.0,
            "30 N pushes at 30% of steps topple it: {a:?}"
        );
        // Episode i sees the same pushes whatever else is in the batch.
        for i in [0, 5, 11] {
            let alone = evaluate(&mut Balance, &cartpole(), &strong, 1, 40 + i as u64);
            assert_eq!(alone.lengths[0], a.lengths[i], "episode {i}");
        }
        let noisy = Disturbance {
            obs_noise_std: Disturbance::scaled_noise(&cartpole(), 0.5).unwrap(),
            ..Disturbance::NONE
        };
        let n = evaluate(&mut Balance, &cartpole(), &noisy, 12, 40);
        assert!(n.mean < 500.0, "{n:?}");
    }

    fn chunked(
        policy: &mut dyn Policy,
        d: &Disturbance,
        episodes: usize,
        chunk: usize,
    ) -> EvalSummary {
        let options = EvalOptions {
            chunk,
            ..EvalOptions::default()
        };
        evaluate_with(policy, &cartpole(), d, episodes, 3, options)
    }

    #[test]
    fn results_do_not_depend_on_the_chunk_size() {
        let d = Disturbance {
            obs_noise_std: Disturbance::scaled_noise(&cartpole(), 0.3).unwrap(),
            ..pushed(0.1, 20.0)
        };
        let whole = chunked(&mut Balance, &d, 300, 300);
        assert!(
            whole.std > 0.0,
            "the disturbances spread the returns: {whole:?}"
        );
        for chunk in [1, 7, 64, 299, 4096] {
            assert_eq!(
                chunked(&mut Balance, &d, 300, chunk),
                whole,
                "chunk {chunk}"
            );
        }
        // Beyond KEEP_EPISODES only the running figures are kept, and they are the same.
        let n = KEEP_EPISODES + 3;
        let long = chunked(&mut AlwaysRight, &Disturbance::NONE, n, 1000);
        let other = chunked(&mut AlwaysRight, &Disturbance::NONE, n, 4096);
        assert!(long.returns.is_empty() && long.lengths.is_empty());
        assert_eq!(long, other);
        assert_eq!(long.episodes, n);
        // The running figures equal the two-pass ones over the episodes' own lengths.
        let listed = chunked(&mut AlwaysRight, &Disturbance::NONE, KEEP_EPISODES, 4096);
        let (mean, std) = crate::stats::mean_std(&listed.returns);
        assert_eq!(listed.mean, mean);
        assert!(
            (listed.std - std).abs() <= 1e-12 * std,
            "{} vs {std}",
            listed.std
        );
    }

    #[test]
    fn a_stopped_evaluation_summarises_the_chunks_it_finished() {
        let stop = std::sync::atomic::AtomicBool::new(false);
        let mut seen = Vec::new();
        let mut on_progress = |n: usize| {
            seen.push(n);
            if n >= 20 {
                stop.store(true, std::sync::atomic::Ordering::Relaxed);
            }
        };
        let options = EvalOptions {
            chunk: 10,
            stop: Some(&stop),
            on_progress: Some(&mut on_progress),
        };
        let s = evaluate_with(
            &mut AlwaysRight,
            &cartpole(),
            &Disturbance::NONE,
            100,
            3,
            options,
        );
        assert_eq!(seen, [10, 20]);
        assert_eq!(s, chunked(&mut AlwaysRight, &Disturbance::NONE, 20, 4096));
    }

    #[test]
    fn a_rollout_is_episode_zero_of_the_evaluation() {
        let d = pushed(0.2, 15.0);
        let summary = evaluate(&mut Balance, &cartpole(), &d, 3, 9);
        let t = rollout(&mut Balance, &cartpole(), &d, 9);
        assert_eq!(t.actions.len() as u32, summary.lengths[0]);
        assert_eq!(t.states.len(), t.actions.len() + 1);
        assert_eq!(t.rewards.iter().sum::<f64>(), summary.returns[0]);
        let p = cartpole::Params::default();
        for (k, (&a, &push)) in t.actions.iter().zip(&t.pushes).enumerate() {
            let force = cartpole::signed_force(&p, cartpole::Action::from_index(a)) + push;
            let state: [f64; 4] = t.states[k].clone().try_into().unwrap();
            assert_eq!(
                cartpole::step_with_force(&p, &state, force).to_vec(),
                t.states[k + 1]
            );
        }
        assert!(t.pushes.iter().any(|&p| p != 0.0));
        assert_ne!(t.status, Status::Running);
    }
}
