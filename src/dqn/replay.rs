//! The experience replay: a ring buffer of fixed capacity, allocated once, sampled uniformly.
//!
//! Each field is its own array (observation, action, reward, next observation, terminated,
//! truncated), so a sampled batch is gathered into one flat buffer per field, ready to become
//! one tensor per field. 100,000 transitions take 3.9 MB.

use std::io::{Read, Write};

use crate::env::{Action, Observation};
use crate::rng::{self, Rng};

/// One transition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    pub observation: Observation,
    pub action: Action,
    pub reward: f32,
    pub next_observation: Observation,
    pub terminated: bool,
    pub truncated: bool,
}

/// A sampled minibatch, flat and row-major, reused between samples.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    /// `[batch, 4]`
    pub observations: Vec<f32>,
    /// `[batch]`, action indices
    pub actions: Vec<i64>,
    /// `[batch]`
    pub rewards: Vec<f32>,
    /// `[batch, 4]`
    pub next_observations: Vec<f32>,
    /// `[batch]`: 0 where the episode terminated, 1 otherwise (truncation still bootstraps).
    pub continues: Vec<f32>,
}

/// The ring buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    observations: Vec<Observation>,
    next_observations: Vec<Observation>,
    actions: Vec<u8>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    /// Where the next transition goes.
    position: usize,
    /// How many slots hold a transition.
    len: usize,
}

const MAGIC: &[u8; 8] = b"CPRLRPL1";

impl ReplayBuffer {
    /// An empty buffer holding at most `capacity` transitions.
    ///
    /// # Panics
    /// If `capacity` is 0 (configs are validated before this is called).
    pub fn new(capacity: usize) -> ReplayBuffer {
        assert!(capacity > 0, "replay capacity must be positive");
        ReplayBuffer {
            observations: vec![[0.0; 4]; capacity],
            next_observations: vec![[0.0; 4]; capacity],
            actions: vec![0; capacity],
            rewards: vec![0.0; capacity],
            terminated: vec![false; capacity],
            truncated: vec![false; capacity],
            position: 0,
            len: 0,
        }
    }

    /// The capacity.
    pub fn capacity(&self) -> usize {
        self.actions.len()
    }

    /// Transitions held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no transition is held.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Bytes of transition storage.
    pub fn bytes(&self) -> usize {
        self.capacity() * (2 * std::mem::size_of::<Observation>() + 1 + 4 + 1 + 1)
    }

    /// Adds a transition, replacing the oldest once full.
    pub fn push(&mut self, t: &Transition) {
        let i = self.position;
        self.observations[i] = t.observation;
        self.next_observations[i] = t.next_observation;
        self.actions[i] = t.action as u8;
        self.rewards[i] = t.reward;
        self.terminated[i] = t.terminated;
        self.truncated[i] = t.truncated;
        self.position = (i + 1) % self.capacity();
        self.len = (self.len + 1).min(self.capacity());
    }

    /// The transition in slot `i`.
    pub fn get(&self, i: usize) -> Transition {
        Transition {
            observation: self.observations[i],
            action: Action::from_index(usize::from(self.actions[i])),
            reward: self.rewards[i],
            next_observation: self.next_observations[i],
            terminated: self.terminated[i],
            truncated: self.truncated[i],
        }
    }

    /// Fills `batch` with `size` transitions drawn uniformly (with replacement).
    ///
    /// # Panics
    /// If the buffer is empty.
    pub fn sample(&self, rng: &mut Rng, size: usize, batch: &mut Batch) {
        assert!(self.len > 0, "cannot sample an empty replay buffer");
        batch.observations.clear();
        batch.next_observations.clear();
        batch.actions.clear();
        batch.rewards.clear();
        batch.continues.clear();
        for _ in 0..size {
            let i = rng::below(rng, self.len);
            batch.observations.extend_from_slice(&self.observations[i]);
            batch
                .next_observations
                .extend_from_slice(&self.next_observations[i]);
            batch.actions.push(i64::from(self.actions[i]));
            batch.rewards.push(self.rewards[i]);
            batch
                .continues
                .push(if self.terminated[i] { 0.0 } else { 1.0 });
        }
    }

    /// Writes the buffer in a small binary format (for resuming a run).
    pub fn write_to(&self, out: &mut impl Write) -> std::io::Result<()> {
        out.write_all(MAGIC)?;
        for v in [self.capacity(), self.len, self.position] {
            out.write_all(&(v as u64).to_le_bytes())?;
        }
        for i in 0..self.len {
            for v in self.observations[i]
                .iter()
                .chain(&self.next_observations[i])
            {
                out.write_all(&v.to_le_bytes())?;
            }
            out.write_all(&self.rewards[i].to_le_bytes())?;
            out.write_all(&[
                self.actions[i],
                u8::from(self.terminated[i]),
                u8::from(self.truncated[i]),
            ])?;
        }
        Ok(())
    }

    /// Reads a buffer written by [`ReplayBuffer::write_to`].
    pub fn read_from(input: &mut impl Read) -> Result<ReplayBuffer, String> {
        let io = |e: std::io::Error| format!("the replay file is truncated or unreadable ({e})");
        let mut magic = [0u8; 8];
        input.read_exact(&mut magic).map_err(io)?;
        if &magic != MAGIC {
            return Err("the replay file does not start with the cartpole-rl replay header".into());
        }
        let mut word = [0u8; 8];
        let mut header = [0usize; 3];
        for h in &mut header {
            input.read_exact(&mut word).map_err(io)?;
            *h = u64::from_le_bytes(word) as usize;
        }
        let [capacity, len, position] = header;
        if capacity == 0 || capacity > 100_000_000 || len > capacity || position >= capacity {
            return Err(format!(
                "the replay header is inconsistent (capacity {capacity}, len {len}, position {position})"
            ));
        }
        let mut buffer = ReplayBuffer::new(capacity);
        let mut record = [0u8; 8 * 4 + 4 + 3];
        for i in 0..len {
            input.read_exact(&mut record).map_err(io)?;
            let f = |k: usize| {
                f32::from_le_bytes(record[4 * k..4 * k + 4].try_into().expect("4 bytes"))
            };
            buffer.observations[i] = [f(0), f(1), f(2), f(3)];
            buffer.next_observations[i] = [f(4), f(5), f(6), f(7)];
            buffer.rewards[i] = f(8);
            buffer.actions[i] = record[36].min(1);
            buffer.terminated[i] = record[37] != 0;
            buffer.truncated[i] = record[38] != 0;
        }
        buffer.len = len;
        buffer.position = position;
        Ok(buffer)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(k: f32, terminated: bool) -> Transition {
        Transition {
            observation: [k; 4],
            action: Action::Right,
            reward: 1.0,
            next_observation: [k + 0.5; 4],
            terminated,
            truncated: !terminated && k > 2.0,
        }
    }

    #[test]
    fn the_ring_overwrites_the_oldest() {
        let mut r = ReplayBuffer::new(3);
        for k in 0..5 {
            r.push(&t(k as f32, false));
        }
        assert_eq!(r.len(), 3);
        let held: Vec<f32> = (0..3).map(|i| r.get(i).observation[0]).collect();
        assert_eq!(held, [3.0, 4.0, 2.0]);
    }

    #[test]
    fn a_batch_has_one_flat_row_per_sample_and_masks_only_termination() {
        let mut r = ReplayBuffer::new(10);
        r.push(&t(1.0, true));
        r.push(&t(3.0, false)); // truncated: still bootstraps
        let mut b = Batch::default();
        r.sample(&mut rng::seeded(0), 64, &mut b);
        assert_eq!(b.observations.len(), 256);
        assert_eq!(b.actions.len(), 64);
        for k in 0..64 {
            let expected = if b.observations[4 * k] == 1.0 {
                0.0
            } else {
                1.0
            };
            assert_eq!(b.continues[k], expected);
            assert_eq!(b.next_observations[4 * k], b.observations[4 * k] + 0.5);
        }
        assert!(b.continues.contains(&0.0) && b.continues.contains(&1.0));
    }

    #[test]
    fn the_default_capacity_fits_in_five_megabytes() {
        assert!(ReplayBuffer::new(100_000).bytes() <= 5_000_000);
    }

    #[test]
    fn the_binary_form_round_trips_and_refuses_truncation() {
        let mut r = ReplayBuffer::new(5);
        for k in 0..7 {
            r.push(&t(k as f32, k % 2 == 0));
        }
        let mut bytes = Vec::new();
        r.write_to(&mut bytes).unwrap();
        assert_eq!(ReplayBuffer::read_from(&mut bytes.as_slice()).unwrap(), r);
        let cut = &bytes[..bytes.len() - 3];
        assert!(
            ReplayBuffer::read_from(&mut &cut[..])
                .unwrap_err()
                .contains("truncated")
        );
    }
}
