//! Evaluating a greedy policy over many episodes, all stepped together in one batch.
//!
//! Episode `i` starts where `gym.make("CartPole-v1").reset(seed=seed + i)` starts, so an
//! evaluation can be repeated in Gymnasium itself.

use serde::{Deserialize, Serialize};

use crate::disturb::{Disturbance, EpisodeDisturbance};
use crate::env::{Action, Params, State, Status, VecCartPole, signed_force};

/// Anything that picks actions for a batch of observations.
pub trait Policy {
    /// Writes one action per observation; `observations` is row-major `[actions.len(), 4]`.
    fn act_batch(&mut self, observations: &[f32], actions: &mut [Action]);
}

impl Policy for crate::tabular::QTable {
    fn act_batch(&mut self, observations: &[f32], actions: &mut [Action]) {
        for (row, action) in observations.chunks_exact(4).zip(actions.iter_mut()) {
            *action = self.act(&[row[0], row[1], row[2], row[3]]);
        }
    }
}

/// Episode lengths over an evaluation, summarised.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    /// Episodes run.
    pub episodes: usize,
    /// Mean episode length (= mean return, one reward per step).
    pub mean: f64,
    /// Population standard deviation of the episode length.
    pub std: f64,
    /// Shortest episode.
    pub min: u32,
    /// Longest episode.
    pub max: u32,
    /// Share of episodes that reached the step limit (truncated rather than terminated).
    pub share_reaching_limit: f64,
    /// Every episode's length, in seed order.
    pub lengths: Vec<u32>,
}

impl EvalSummary {
    /// Several evaluations as one: every episode of every summary.
    pub fn pooled<'a>(summaries: impl IntoIterator<Item = &'a EvalSummary>) -> EvalSummary {
        let (mut lengths, mut reached) = (Vec::new(), 0);
        for s in summaries {
            lengths.extend_from_slice(&s.lengths);
            reached += (s.share_reaching_limit * s.episodes as f64).round() as usize;
        }
        EvalSummary::from_episodes(lengths, reached)
    }

    fn from_episodes(lengths: Vec<u32>, reached_limit: usize) -> EvalSummary {
        let n = lengths.len().max(1) as f64;
        let mean = lengths.iter().map(|&l| f64::from(l)).sum::<f64>() / n;
        let var = lengths
            .iter()
            .map(|&l| (f64::from(l) - mean).powi(2))
            .sum::<f64>()
            / n;
        EvalSummary {
            episodes: lengths.len(),
            mean,
            std: var.sqrt(),
            min: lengths.iter().copied().min().unwrap_or(0),
            max: lengths.iter().copied().max().unwrap_or(0),
            share_reaching_limit: reached_limit as f64 / n,
            lengths,
        }
    }
}

/// Runs `episodes` greedy episodes of `policy`, episode `i` seeded with `seed + i`, under
/// `disturbance` ([`Disturbance::NONE`] for a plain evaluation). Physics changes are part of
/// `params`.
pub fn evaluate(
    policy: &mut dyn Policy,
    params: Params,
    disturbance: &Disturbance,
    episodes: usize,
    seed: u64,
) -> EvalSummary {
    let batch = run_episodes(policy, params, disturbance, episodes, seed, None);
    let lengths: Vec<u32> = (0..episodes).map(|i| batch.steps(i)).collect();
    let reached = (0..episodes)
        .filter(|&i| batch.status(i) == Status::Truncated)
        .count();
    EvalSummary::from_episodes(lengths, reached)
}

/// One greedy episode, step by step: what an animation draws.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// The start state and the state after every step (one more than `actions`).
    pub states: Vec<State>,
    /// The action taken at each step.
    pub actions: Vec<Action>,
    /// The push added at each step (N, 0 for none).
    pub pushes: Vec<f64>,
    /// How the episode ended.
    pub status: Status,
}

/// The episode seeded `seed` of [`evaluate`] (its episode 0), recorded.
pub fn rollout(
    policy: &mut dyn Policy,
    params: Params,
    disturbance: &Disturbance,
    seed: u64,
) -> Trajectory {
    let mut trajectory = Trajectory {
        states: Vec::new(),
        actions: Vec::new(),
        pushes: Vec::new(),
        status: Status::Running,
    };
    let batch = run_episodes(policy, params, disturbance, 1, seed, Some(&mut trajectory));
    trajectory.states.push(batch.state(0));
    trajectory.status = batch.status(0);
    trajectory
}

/// Steps every episode to its end; `record` receives lane 0's steps.
fn run_episodes(
    policy: &mut dyn Policy,
    params: Params,
    disturbance: &Disturbance,
    episodes: usize,
    seed: u64,
    mut record: Option<&mut Trajectory>,
) -> VecCartPole {
    let seeds = (0..episodes as u64).map(|i| seed.wrapping_add(i));
    let mut batch = VecCartPole::new(params, seeds.clone());
    let mut disturbances: Vec<EpisodeDisturbance> = seeds
        .map(|s| EpisodeDisturbance::new(*disturbance, s))
        .collect();
    let mut running: Vec<usize> = (0..episodes).collect();
    let mut observations = vec![0f32; 4 * episodes];
    let mut chosen = vec![Action::Left; episodes];
    let mut forces = vec![0f64; episodes];
    while !running.is_empty() {
        let n = running.len();
        for (row, &lane) in observations.chunks_exact_mut(4).zip(&running) {
            row.copy_from_slice(&disturbances[lane].observe(&batch.state(lane)));
        }
        policy.act_batch(&observations[..4 * n], &mut chosen[..n]);
        for (&lane, &action) in running.iter().zip(&chosen) {
            let push = disturbances[lane].push();
            // Without a push this adds 0.0, which leaves the force exactly +-force_mag.
            forces[lane] = signed_force(&params, action) + push;
            if lane == 0
                && let Some(t) = record.as_deref_mut()
            {
                t.states.push(batch.state(0));
                t.actions.push(action);
                t.pushes.push(push);
            }
        }
        batch.step_forces(&forces);
        running.retain(|&lane| batch.status(lane) == Status::Running);
    }
    batch
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{CartPole, Environment};

    struct AlwaysRight;
    impl Policy for AlwaysRight {
        fn act_batch(&mut self, _: &[f32], actions: &mut [Action]) {
            actions.fill(Action::Right);
        }
    }

    struct Balance;
    impl Policy for Balance {
        fn act_batch(&mut self, obs: &[f32], actions: &mut [Action]) {
            for (row, a) in obs.chunks_exact(4).zip(actions.iter_mut()) {
                let u = 0.05 * row[0] + 0.15 * row[1] + row[2] + 0.35 * row[3];
                *a = if u > 0.0 { Action::Right } else { Action::Left };
            }
        }
    }

    #[test]
    fn batched_evaluation_equals_one_episode_at_a_time() {
        let summary = evaluate(
            &mut AlwaysRight,
            Params::default(),
            &Disturbance::NONE,
            20,
            100,
        );
        for (i, &length) in summary.lengths.iter().enumerate() {
            let mut env = CartPole::new(Params::default(), 100 + i as u64);
            let mut steps = 0;
            while !env.step(Action::Right).unwrap().done() {
                steps += 1;
            }
            assert_eq!(length, steps + 1, "episode {i}");
        }
        assert_eq!(summary.share_reaching_limit, 0.0);
    }

    #[test]
    fn a_balancing_policy_reaches_the_limit() {
        let s = evaluate(&mut Balance, Params::default(), &Disturbance::NONE, 10, 0);
        assert_eq!(s.min, 500);
        assert_eq!(s.mean, 500.0);
        assert_eq!(s.std, 0.0);
        assert_eq!(s.share_reaching_limit, 1.0);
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
        let a = EvalSummary::from_episodes(vec![500, 100], 1);
        let b = EvalSummary::from_episodes(vec![500, 500, 300], 2);
        let p = EvalSummary::pooled([&a, &b]);
        assert_eq!(p.lengths, [500, 100, 500, 500, 300]);
        assert_eq!(p.mean, 380.0);
        assert_eq!(p.share_reaching_limit, 0.6);
        assert_eq!(
            p,
            EvalSummary::from_episodes(vec![500, 100, 500, 500, 300], 3)
        );
    }

    #[test]
    fn disturbances_that_cannot_act_change_nothing() {
        let plain = evaluate(&mut Balance, Params::default(), &Disturbance::NONE, 20, 5);
        let never = evaluate(&mut Balance, Params::default(), &pushed(0.0, 100.0), 20, 5);
        let zero = evaluate(&mut Balance, Params::default(), &pushed(1.0, 0.0), 20, 5);
        assert_eq!(plain, never);
        assert_eq!(plain, zero);
    }

    #[test]
    fn pushes_and_noise_hurt_and_repeat_episode_by_episode() {
        let strong = pushed(0.3, 30.0);
        let a = evaluate(&mut Balance, Params::default(), &strong, 12, 40);
        let b = evaluate(&mut Balance, Params::default(), &strong, 12, 40);
        assert_eq!(a, b);
        assert!(
            a.mean < 500.0,
            "30 N pushes at 30% of steps topple it: {a:?}"
        );
        // Episode i sees the same pushes whatever else is in the batch.
        for i in [0, 5, 11] {
            let alone = evaluate(&mut Balance, Params::default(), &strong, 1, 40 + i as u64);
            assert_eq!(alone.lengths[0], a.lengths[i], "episode {i}");
        }
        let noisy = Disturbance {
            obs_noise_std: Disturbance::scaled_noise(0.5).unwrap(),
            ..Disturbance::NONE
        };
        let n = evaluate(&mut Balance, Params::default(), &noisy, 12, 40);
        assert!(n.mean < 500.0, "{n:?}");
    }

    #[test]
    fn a_rollout_is_episode_zero_of_the_evaluation() {
        let d = pushed(0.2, 15.0);
        let summary = evaluate(&mut Balance, Params::default(), &d, 3, 9);
        let t = rollout(&mut Balance, Params::default(), &d, 9);
        assert_eq!(t.actions.len() as u32, summary.lengths[0]);
        assert_eq!(t.states.len(), t.actions.len() + 1);
        let p = Params::default();
        for (k, (&a, &push)) in t.actions.iter().zip(&t.pushes).enumerate() {
            let force = signed_force(&p, a) + push;
            assert_eq!(
                crate::env::step_with_force(&p, &t.states[k], force),
                t.states[k + 1]
            );
        }
        assert!(t.pushes.iter().any(|&p| p != 0.0));
        assert_ne!(t.status, Status::Running);
    }
}
