//! Evaluating a greedy policy over many episodes, all stepped together in one batch.
//!
//! Episode `i` starts where `gym.make("CartPole-v1").reset(seed=seed + i)` starts, so an
//! evaluation can be repeated in Gymnasium itself.

use serde::{Deserialize, Serialize};

use crate::env::{Action, Params, Status, VecCartPole};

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

/// Runs `episodes` greedy episodes of `policy`, episode `i` seeded with `seed + i`.
pub fn evaluate(
    policy: &mut dyn Policy,
    params: Params,
    episodes: usize,
    seed: u64,
) -> EvalSummary {
    let mut batch = VecCartPole::new(params, (0..episodes as u64).map(|i| seed.wrapping_add(i)));
    let mut running: Vec<usize> = (0..episodes).collect();
    let mut observations = vec![0f32; 4 * episodes];
    let mut chosen = vec![Action::Left; episodes];
    let mut actions = vec![Action::Left; episodes];
    while !running.is_empty() {
        let n = running.len();
        for (row, &lane) in observations.chunks_exact_mut(4).zip(&running) {
            row.copy_from_slice(&batch.observation(lane));
        }
        policy.act_batch(&observations[..4 * n], &mut chosen[..n]);
        for (&lane, &action) in running.iter().zip(&chosen) {
            actions[lane] = action;
        }
        batch.step(&actions);
        running.retain(|&lane| batch.status(lane) == Status::Running);
    }
    let lengths: Vec<u32> = (0..episodes).map(|i| batch.steps(i)).collect();
    let reached = (0..episodes)
        .filter(|&i| batch.status(i) == Status::Truncated)
        .count();
    EvalSummary::from_episodes(lengths, reached)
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
        let summary = evaluate(&mut AlwaysRight, Params::default(), 20, 100);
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
        let s = evaluate(&mut Balance, Params::default(), 10, 0);
        assert_eq!(s.min, 500);
        assert_eq!(s.mean, 500.0);
        assert_eq!(s.std, 0.0);
        assert_eq!(s.share_reaching_limit, 1.0);
    }
}
