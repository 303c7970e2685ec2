//! Evaluating a greedy policy over many episodes of any task, all stepped together in one
//! batch, with optional disturbances ([`disturb`]).
//!
//! Episode `i` starts where the reference's `reset(seed=seed + i)` starts, so an evaluation can
//! be repeated in Gymnasium itself.

pub mod disturb;

use serde::{Deserialize, Serialize};

use crate::tasks::{MAX_OBS, Status, Success, Task, VecEnv};
use disturb::{Disturbance, EpisodeDisturbance};

/// Anything that picks actions for a batch of observations.
pub trait Policy {
    /// Writes one action index per observation row; `observations` is row-major
    /// `[actions.len(), obs]` with the task's observation width.
    fn act_batch(&mut self, observations: &[f32], actions: &mut [usize]);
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
    /// to the limit; Acrobot and MountainCar: reaching the goal).
    pub share_succeeded: f64,
    /// Every episode's return, in seed order.
    pub returns: Vec<f64>,
    /// Every episode's length, in seed order.
    pub lengths: Vec<u32>,
    /// Whether each episode succeeded, in seed order.
    #[serde(skip)]
    pub succeeded: Vec<bool>,
    /// Whether each episode was truncated, in seed order.
    #[serde(skip)]
    pub truncated: Vec<bool>,
}

impl EvalSummary {
    /// Several evaluations as one: every episode of every summary.
    pub fn pooled<'a>(summaries: impl IntoIterator<Item = &'a EvalSummary>) -> EvalSummary {
        let mut all = Episodes::default();
        for s in summaries {
            all.returns.extend_from_slice(&s.returns);
            all.lengths.extend_from_slice(&s.lengths);
            all.succeeded.extend_from_slice(&s.succeeded);
            all.truncated.extend_from_slice(&s.truncated);
        }
        all.summary()
    }
}

/// Per-episode outcomes, before they are summarised.
#[derive(Debug, Clone, Default)]
struct Episodes {
    returns: Vec<f64>,
    lengths: Vec<u32>,
    succeeded: Vec<bool>,
    truncated: Vec<bool>,
}

impl Episodes {
    fn summary(self) -> EvalSummary {
        let (mean, std) = crate::stats::mean_std(&self.returns);
        let n = self.returns.len();
        let share = |flags: &[bool]| flags.iter().filter(|&&f| f).count() as f64 / n as f64;
        let lengths: Vec<f64> = self.lengths.iter().map(|&l| f64::from(l)).collect();
        EvalSummary {
            episodes: n,
            mean,
            std,
            min: self.returns.iter().copied().fold(f64::NAN, f64::min),
            max: self.returns.iter().copied().fold(f64::NAN, f64::max),
            mean_length: crate::stats::mean_std(&lengths).0,
            share_reaching_limit: share(&self.truncated),
            share_succeeded: share(&self.succeeded),
            returns: self.returns,
            lengths: self.lengths,
            succeeded: self.succeeded,
            truncated: self.truncated,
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
    let batch = run_episodes(policy, task, disturbance, episodes, seed, None);
    let success = task.success();
    let mut out = Episodes::default();
    for i in 0..episodes {
        let status = batch.status(i);
        let ret = batch.episode_return(i);
        out.returns.push(ret);
        out.lengths.push(batch.steps(i));
        out.truncated.push(status == Status::Truncated);
        out.succeeded.push(match success {
            Success::ReachingTheLimit => status == Status::Truncated,
            Success::ReachingTheGoal => status == Status::Terminated,
        });
    }
    out.summary()
}

/// One greedy episode, step by step: what an animation draws.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// The task it ran on.
    pub task: Task,
    /// The start state and the state after every step (one more than `actions`).
    pub states: Vec<Vec<f64>>,
    /// The action taken at each step.
    pub actions: Vec<usize>,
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
        pushes: Vec::new(),
        rewards: Vec::new(),
        status: Status::Running,
    };
    let batch = run_episodes(policy, task, disturbance, 1, seed, Some(&mut trajectory));
    trajectory.states.push(batch.state(0));
    trajectory.status = batch.status(0);
    trajectory
}

/// Steps every episode to its end; `record` receives lane 0's steps.
fn run_episodes(
    policy: &mut dyn Policy,
    task: &Task,
    disturbance: &Disturbance,
    episodes: usize,
    seed: u64,
    mut record: Option<&mut Trajectory>,
) -> VecEnv {
    let width = task.obs_dim();
    let seeds = (0..episodes as u64).map(|i| seed.wrapping_add(i));
    let mut batch = VecEnv::new(task, seeds.clone());
    let mut disturbances: Vec<EpisodeDisturbance> = seeds
        .map(|s| EpisodeDisturbance::new(disturbance.clone(), s))
        .collect();
    let mut running: Vec<usize> = (0..episodes).collect();
    let mut observations = vec![0f32; width * episodes];
    let mut chosen = vec![0usize; episodes];
    let mut actions = vec![0usize; episodes];
    let mut pushes = vec![0f64; episodes];
    let mut values = [0f64; MAX_OBS];
    while !running.is_empty() {
        let n = running.len();
        for (row, &lane) in observations.chunks_exact_mut(width).zip(&running) {
            let d = &mut disturbances[lane];
            if d.noisy() {
                batch.observe_f64(lane, &mut values[..width]);
                d.observe(&values[..width], row);
            } else {
                batch.observe(lane, row);
            }
        }
        policy.act_batch(&observations[..width * n], &mut chosen[..n]);
        for (&lane, &action) in running.iter().zip(&chosen) {
            actions[lane] = action;
            pushes[lane] = disturbances[lane].push();
        }
        let recording = record.is_some() && running.first() == Some(&0);
        if let Some(t) = record.as_deref_mut()
            && recording
        {
            t.states.push(batch.state(0));
            t.actions.push(actions[0]);
            t.pushes.push(pushes[0]);
        }
        // Without a disturbance every push is 0, which leaves each step exactly the plain one.
        batch.step_pushed(&actions, &pushes);
        if let Some(t) = record.as_deref_mut()
            && recording
        {
            t.rewards.push(batch.last_reward(0));
        }
        running.retain(|&lane| batch.status(lane) == Status::Running);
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
