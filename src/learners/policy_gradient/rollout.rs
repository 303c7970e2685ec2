//! A rollout's advantages and returns: generalised advantage estimation (Schulman et al. 2016)
//! exactly as Stable-Baselines3's `RolloutBuffer.compute_returns_and_advantage` computes them,
//! in float32 in its order of operations, so that a learner built on them sees SB3's numbers bit
//! for bit (tests/data/sb3_gae_fixtures.json, made by SB3 itself).

/// One rollout of `steps` steps of `lanes` environments, every array `[steps, lanes]` row-major
/// (step `t` of lane `l` at `t * lanes + l`).
#[derive(Debug, Clone, Copy)]
pub struct Rollout<'a> {
    pub lanes: usize,
    /// The reward of each step (with a truncated episode's bootstrap already added, as SB3 adds
    /// `gamma` times the value of the observation it was cut off at).
    pub rewards: &'a [f32],
    /// The value estimate of each step's observation.
    pub values: &'a [f32],
    /// Whether each step's observation starts an episode.
    pub episode_starts: &'a [bool],
    /// The value estimate of each lane's observation after the last step.
    pub last_values: &'a [f32],
    /// Whether each lane's last step ended its episode.
    pub dones: &'a [bool],
}

/// A rollout's shapes do not agree.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RolloutError {
    #[error("a rollout needs at least one lane")]
    NoLanes,
    #[error(
        "{field} holds {found} values; a rollout of {steps} steps of {lanes} lanes needs {expected}"
    )]
    Shape {
        field: &'static str,
        found: usize,
        expected: usize,
        steps: usize,
        lanes: usize,
    },
}

impl Rollout<'_> {
    /// Its steps, with every array checked against them.
    pub fn steps(&self) -> Result<usize, RolloutError> {
        if self.lanes == 0 {
            return Err(RolloutError::NoLanes);
        }
        let steps = self.rewards.len() / self.lanes;
        let check = |field, found: usize, expected: usize| {
            if found == expected {
                Ok(())
            } else {
                Err(RolloutError::Shape {
                    field,
                    found,
                    expected,
                    steps,
                    lanes: self.lanes,
                })
            }
        };
        check("rewards", self.rewards.len(), steps * self.lanes)?;
        check("values", self.values.len(), steps * self.lanes)?;
        check(
            "episode_starts",
            self.episode_starts.len(),
            steps * self.lanes,
        )?;
        check("last_values", self.last_values.len(), self.lanes)?;
        check("dones", self.dones.len(), self.lanes)?;
        Ok(steps)
    }
}

/// The advantages and returns (`advantages + values`) of every step, `[steps, lanes]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Advantages {
    pub advantages: Vec<f32>,
    pub returns: Vec<f32>,
}

/// GAE(`gae_lambda`) with discount `gamma`: lambda 1 gives Monte Carlo returns with the last
/// value bootstrapped, lambda 0 one-step TD errors. SB3's arithmetic: numpy float32 arrays with
/// Python floats as weak scalars, so `gamma` is rounded to f32 and `gamma * gae_lambda` is
/// multiplied in f64 and then rounded.
pub fn advantages(
    rollout: &Rollout,
    gamma: f64,
    gae_lambda: f64,
) -> Result<Advantages, RolloutError> {
    let steps = rollout.steps()?;
    let lanes = rollout.lanes;
    let g = gamma as f32;
    let gl = (gamma * gae_lambda) as f32;
    let mut advantages = vec![0.0f32; steps * lanes];
    for lane in 0..lanes {
        let mut last = 0.0f32;
        for t in (0..steps).rev() {
            let (next_non_terminal, next_value) = if t + 1 == steps {
                (
                    1.0 - f32::from(u8::from(rollout.dones[lane])),
                    rollout.last_values[lane],
                )
            } else {
                let next = (t + 1) * lanes + lane;
                (
                    1.0 - f32::from(u8::from(rollout.episode_starts[next])),
                    rollout.values[next],
                )
            };
            let i = t * lanes + lane;
            let delta = rollout.rewards[i] + g * next_value * next_non_terminal - rollout.values[i];
            last = delta + gl * next_non_terminal * last;
            advantages[i] = last;
        }
    }
    let returns = advantages
        .iter()
        .zip(rollout.values)
        .map(|(a, v)| a + v)
        .collect();
    Ok(Advantages {
        advantages,
        returns,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_that_disagree_are_named() {
        let r = Rollout {
            lanes: 2,
            rewards: &[1.0; 6],
            values: &[0.0; 4],
            episode_starts: &[false; 6],
            last_values: &[0.0; 2],
            dones: &[false; 2],
        };
        assert_eq!(
            advantages(&r, 0.99, 0.95).unwrap_err().to_string(),
            "values holds 4 values; a rollout of 3 steps of 2 lanes needs 6"
        );
        let none = Rollout { lanes: 0, ..r };
        assert_eq!(advantages(&none, 0.99, 0.95), Err(RolloutError::NoLanes));
    }

    #[test]
    fn an_episode_ending_cuts_the_sum_and_lambda_one_is_the_discounted_return() {
        // One lane: an episode of two steps ends, the next is cut off by the rollout's end.
        let r = Rollout {
            lanes: 1,
            rewards: &[1.0, 1.0, 1.0],
            values: &[0.0, 0.0, 0.0],
            episode_starts: &[true, false, true],
            last_values: &[10.0],
            dones: &[false],
        };
        let a = advantages(&r, 0.5, 1.0).unwrap();
        assert_eq!(a.advantages, vec![1.5, 1.0, 6.0]);
        assert_eq!(a.returns, a.advantages);
    }
}
