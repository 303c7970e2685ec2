//! The experience replay: a ring buffer of fixed capacity, allocated once, sampled uniformly.
//!
//! Each field is its own array (observation, action, reward, next observation, terminated,
//! truncated), observations flat with the task's width, so a sampled batch is gathered into one
//! flat buffer per field, ready to become one tensor per field. 100,000 CartPole transitions
//! take 3.9 MB.

use std::io::{Read, Write};

use crate::rng::{self, Rng};

/// One transition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition<'a> {
    pub observation: &'a [f32],
    pub action: usize,
    pub reward: f32,
    pub next_observation: &'a [f32],
    pub terminated: bool,
    pub truncated: bool,
}

/// A sampled minibatch, flat and row-major, reused between samples.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    /// `[batch, width]`
    pub observations: Vec<f32>,
    /// `[batch]`, action indices
    pub actions: Vec<i64>,
    /// `[batch]`
    pub rewards: Vec<f32>,
    /// `[batch, width]`
    pub next_observations: Vec<f32>,
    /// `[batch]`: 0 where the episode terminated, 1 otherwise (truncation still bootstraps).
    pub continues: Vec<f32>,
    /// `[batch]`, n-step sampling only: `gamma^(m - 1)` for a target bootstrapped `m` steps
    /// on, which multiplies the one-step discount `gamma` (empty for one-step sampling).
    pub extra_discounts: Vec<f32>,
    /// `[batch]`, a buffer of continuous actions only: the actions (empty otherwise).
    pub continuous_actions: Vec<f32>,
}

impl Batch {
    /// Empties the batch, with room for `rows` samples of `width` observed values (a
    /// population's minibatches, sampled one seed after another onto it).
    pub fn reset(&mut self, rows: usize, width: usize) {
        for v in [&mut self.observations, &mut self.next_observations] {
            v.clear();
            v.reserve(rows * width);
        }
        for v in [
            &mut self.rewards,
            &mut self.continues,
            &mut self.extra_discounts,
            &mut self.continuous_actions,
        ] {
            v.clear();
            v.reserve(rows);
        }
        self.actions.clear();
        self.actions.reserve(rows);
    }
}

/// The most transitions a seed's replay buffer may hold (the DQN's, SAC's and TD3's
/// `buffer_size`), so that a mistyped size is refused by name rather than ending the process
/// when it is allocated.
pub const MAX_CAPACITY: usize = 50_000_000;

/// The ring buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    width: usize,
    observations: Vec<f32>,
    next_observations: Vec<f32>,
    actions: Vec<u8>,
    /// A buffer of continuous actions' actions, one per slot (empty for discrete actions).
    continuous_actions: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    /// Where the next transition goes.
    position: usize,
    /// How many slots hold a transition.
    len: usize,
}

/// The header of `replay.bin`, which records the row width after it (older headers are read by
/// [`crate::store::upgrade::replay_width`]).
const MAGIC: &[u8; 8] = b"CPRLRPL2";
/// The header of a buffer of continuous actions, each record followed by its action (f32).
const MAGIC_CONTINUOUS: &[u8; 8] = b"CPRLRPC1";

impl ReplayBuffer {
    /// An empty buffer holding at most `capacity` transitions of `width` observed values.
    ///
    /// # Panics
    /// If `capacity` or `width` is 0 (configs are validated before this is called).
    pub fn new(capacity: usize, width: usize) -> ReplayBuffer {
        assert!(capacity > 0, "replay capacity must be positive");
        assert!(width > 0, "observations have at least one value");
        ReplayBuffer {
            width,
            observations: vec![0.0; capacity * width],
            next_observations: vec![0.0; capacity * width],
            actions: vec![0; capacity],
            continuous_actions: Vec::new(),
            rewards: vec![0.0; capacity],
            terminated: vec![false; capacity],
            truncated: vec![false; capacity],
            position: 0,
            len: 0,
        }
    }

    /// [`ReplayBuffer::new`] for a task's continuous action, which
    /// [`ReplayBuffer::push_continuous`] stores and a sample returns in
    /// [`Batch::continuous_actions`].
    pub fn continuous(capacity: usize, width: usize) -> ReplayBuffer {
        let mut buffer = ReplayBuffer::new(capacity, width);
        buffer.continuous_actions = vec![0.0; capacity];
        buffer
    }

    /// Whether it holds continuous actions.
    pub fn is_continuous(&self) -> bool {
        !self.continuous_actions.is_empty()
    }

    /// Adds a transition whose action is the continuous `action` (the transition's own action
    /// index is not kept).
    ///
    /// # Panics
    /// If the buffer holds discrete actions.
    pub fn push_continuous(&mut self, t: &Transition, action: f32) {
        assert!(self.is_continuous(), "a buffer of continuous actions");
        self.continuous_actions[self.position] = action;
        self.push(&Transition { action: 0, ..*t });
    }

    /// The capacity.
    pub fn capacity(&self) -> usize {
        self.actions.len()
    }

    /// Observed values per observation.
    pub fn width(&self) -> usize {
        self.width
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
        self.capacity() * (2 * 4 * self.width + 1 + 4 + 1 + 1) + 4 * self.continuous_actions.len()
    }

    fn row(&self, i: usize) -> std::ops::Range<usize> {
        i * self.width..(i + 1) * self.width
    }

    /// Adds a transition, replacing the oldest once full.
    ///
    /// # Panics
    /// If an observation does not have the buffer's width or the action does not fit a byte.
    pub fn push(&mut self, t: &Transition) {
        let i = self.position;
        let row = self.row(i);
        self.observations[row.clone()].copy_from_slice(t.observation);
        self.next_observations[row].copy_from_slice(t.next_observation);
        self.actions[i] = u8::try_from(t.action).expect("at most 256 actions");
        self.rewards[i] = t.reward;
        self.terminated[i] = t.terminated;
        self.truncated[i] = t.truncated;
        self.position = (i + 1) % self.capacity();
        self.len = (self.len + 1).min(self.capacity());
    }

    /// The transition in slot `i`.
    pub fn get(&self, i: usize) -> Transition<'_> {
        Transition {
            observation: &self.observations[self.row(i)],
            action: usize::from(self.actions[i]),
            reward: self.rewards[i],
            next_observation: &self.next_observations[self.row(i)],
            terminated: self.terminated[i],
            truncated: self.truncated[i],
        }
    }

    /// Appends to `batch` `size` transitions drawn uniformly (with replacement), with `n`-step
    /// returns: for each slot drawn, the rewards of up to `n` consecutive transitions are summed
    /// with discount `gamma` (in f64, then rounded to f32) until one ends its episode or the
    /// newest transition is reached, and the next observation and termination flag are those
    /// of the last transition summed, `m` of them, with `gamma^(m - 1)` in `extra_discounts`.
    /// With `n = 1` each sample is its slot's own transition and `extra_discounts` stays empty;
    /// the slots drawn do not depend on `n`.
    ///
    /// # Panics
    /// If the buffer is empty or `n` is 0.
    pub fn sample(&self, rng: &mut Rng, size: usize, n: usize, gamma: f64, batch: &mut Batch) {
        assert!(n > 0, "n-step returns need n >= 1");
        assert!(self.len > 0, "cannot sample an empty replay buffer");
        // The tasks' widths as constants, so a row is copied by a few moves, not a call.
        match self.width {
            2 => self.sample_rows::<2>(rng, size, n, gamma, batch),
            4 => self.sample_rows::<4>(rng, size, n, gamma, batch),
            5 => self.sample_rows::<5>(rng, size, n, gamma, batch),
            6 => self.sample_rows::<6>(rng, size, n, gamma, batch),
            _ => self.sample_rows::<0>(rng, size, n, gamma, batch),
        }
    }

    /// [`ReplayBuffer::sample`] for rows of `W` values (`W = 0`: the buffer's width).
    fn sample_rows<const W: usize>(
        &self,
        rng: &mut Rng,
        size: usize,
        n: usize,
        gamma: f64,
        batch: &mut Batch,
    ) {
        let w = if W == 0 { self.width } else { W };
        for _ in 0..size {
            let first = rng::below(rng, self.len);
            let (last, sum, discount) = self.n_step_from(first, n, gamma);
            batch
                .observations
                .extend_from_slice(&self.observations[first * w..first * w + w]);
            batch
                .next_observations
                .extend_from_slice(&self.next_observations[last * w..last * w + w]);
            batch.actions.push(i64::from(self.actions[first]));
            if let Some(&a) = self.continuous_actions.get(first) {
                batch.continuous_actions.push(a);
            }
            // One reward widened to f64 and back is the same f32.
            batch.rewards.push(sum as f32);
            batch
                .continues
                .push(if self.terminated[last] { 0.0 } else { 1.0 });
            if n > 1 {
                batch.extra_discounts.push(discount as f32);
            }
        }
    }

    /// From slot `first`: the slot of the last of up to `n` transitions summed, the discounted
    /// sum of their rewards, and `gamma^(m - 1)` for the `m` summed.
    fn n_step_from(&self, first: usize, n: usize, gamma: f64) -> (usize, f64, f64) {
        let capacity = self.capacity();
        let newest = (self.position + capacity - 1) % capacity;
        let mut last = first;
        let mut sum = 0.0f64;
        let mut discount = 1.0f64;
        for k in 0..n {
            if k > 0 {
                discount *= gamma;
            }
            sum += discount * f64::from(self.rewards[last]);
            let ends = self.terminated[last] || self.truncated[last];
            if k + 1 == n || ends || last == newest {
                break;
            }
            last = (last + 1) % capacity;
        }
        (last, sum, discount)
    }

    /// Writes the buffer in a small binary format (for resuming a run).
    pub fn write_to(&self, out: &mut impl Write) -> std::io::Result<()> {
        out.write_all(if self.is_continuous() {
            MAGIC_CONTINUOUS
        } else {
            MAGIC
        })?;
        for v in [self.width, self.capacity(), self.len, self.position] {
            out.write_all(&(v as u64).to_le_bytes())?;
        }
        for i in 0..self.len {
            for v in self.observations[self.row(i)]
                .iter()
                .chain(&self.next_observations[self.row(i)])
            {
                out.write_all(&v.to_le_bytes())?;
            }
            out.write_all(&self.rewards[i].to_le_bytes())?;
            out.write_all(&[
                self.actions[i],
                u8::from(self.terminated[i]),
                u8::from(self.truncated[i]),
            ])?;
            if let Some(a) = self.continuous_actions.get(i) {
                out.write_all(&a.to_le_bytes())?;
            }
        }
        Ok(())
    }

    /// Reads a buffer written by [`ReplayBuffer::write_to`] (or in an older layout).
    /// `capacity` and `width` are what the run's config says; a file claiming others is refused
    /// before its buffer is allocated.
    pub fn read_from(
        input: &mut impl Read,
        expected_capacity: usize,
        expected_width: usize,
    ) -> Result<ReplayBuffer, ReplayFileError> {
        let io = ReplayFileError::Truncated;
        let mut magic = [0u8; 8];
        input.read_exact(&mut magic).map_err(io)?;
        let mut word = [0u8; 8];
        let mut next_word = |input: &mut dyn Read| -> Result<usize, ReplayFileError> {
            input.read_exact(&mut word).map_err(io)?;
            Ok(u64::from_le_bytes(word) as usize)
        };
        let continuous = &magic == MAGIC_CONTINUOUS;
        let width = if &magic == MAGIC || continuous {
            next_word(input)?
        } else {
            crate::store::upgrade::replay_width(&magic).ok_or(ReplayFileError::Header)?
        };
        let capacity = next_word(input)?;
        let len = next_word(input)?;
        let position = next_word(input)?;
        if width == 0
            || width > crate::tasks::MAX_OBS
            || capacity == 0
            || capacity > 100_000_000
            || len > capacity
            || position >= capacity
        {
            return Err(ReplayFileError::Inconsistent {
                width,
                capacity,
                len,
                position,
            });
        }
        if (capacity, width) != (expected_capacity, expected_width) {
            return Err(ReplayFileError::NotTheConfigs {
                capacity,
                width,
                expected_capacity,
                expected_width,
            });
        }
        let mut buffer = if continuous {
            ReplayBuffer::continuous(capacity, width)
        } else {
            ReplayBuffer::new(capacity, width)
        };
        let mut record = vec![0u8; 8 * width + 4 + 3 + if continuous { 4 } else { 0 }];
        for i in 0..len {
            input.read_exact(&mut record).map_err(io)?;
            let f = |k: usize| {
                f32::from_le_bytes(record[4 * k..4 * k + 4].try_into().expect("4 bytes"))
            };
            let row = buffer.row(i);
            for (j, slot) in row.clone().enumerate() {
                buffer.observations[slot] = f(j);
                buffer.next_observations[slot] = f(width + j);
            }
            buffer.rewards[i] = f(2 * width);
            buffer.actions[i] = record[8 * width + 4];
            buffer.terminated[i] = record[8 * width + 5] != 0;
            buffer.truncated[i] = record[8 * width + 6] != 0;
            if continuous {
                let at = 8 * width + 7;
                buffer.continuous_actions[i] =
                    f32::from_le_bytes(record[at..at + 4].try_into().expect("4 bytes"));
            }
        }
        buffer.len = len;
        buffer.position = position;
        Ok(buffer)
    }
}

/// A replay file that cannot be read back as the run's buffer.
#[derive(Debug, thiserror::Error)]
pub enum ReplayFileError {
    #[error("the replay file is truncated or unreadable ({0})")]
    Truncated(std::io::Error),
    #[error("the replay file does not start with the cartpole-rl replay header")]
    Header,
    #[error(
        "the replay header is inconsistent (width {width}, capacity {capacity}, len {len}, position {position})"
    )]
    Inconsistent {
        width: usize,
        capacity: usize,
        len: usize,
        position: usize,
    },
    #[error(
        "it holds a buffer of {capacity} transitions of {width} observed values, but the run's config has buffer_size {expected_capacity} and its task observes {expected_width}"
    )]
    NotTheConfigs {
        capacity: usize,
        width: usize,
        expected_capacity: usize,
        expected_width: usize,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    fn push(r: &mut ReplayBuffer, k: f32, terminated: bool) {
        let (o, n) = ([k; 4], [k + 0.5; 4]);
        r.push(&Transition {
            observation: &o,
            action: 1,
            reward: 1.0,
            next_observation: &n,
            terminated,
            truncated: !terminated && k > 2.0,
        });
    }

    #[test]
    fn the_ring_overwrites_the_oldest() {
        let mut r = ReplayBuffer::new(3, 4);
        for k in 0..5 {
            push(&mut r, k as f32, false);
        }
        assert_eq!(r.len(), 3);
        let held: Vec<f32> = (0..3).map(|i| r.get(i).observation[0]).collect();
        assert_eq!(held, [3.0, 4.0, 2.0]);
    }

    #[test]
    fn a_batch_has_one_flat_row_per_sample_and_masks_only_termination() {
        let mut r = ReplayBuffer::new(10, 4);
        push(&mut r, 1.0, true);
        push(&mut r, 3.0, false); // truncated: still bootstraps
        let mut b = Batch::default();
        r.sample(&mut rng::seeded(0), 64, 1, 0.99, &mut b);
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

    /// A transition at time `t` with reward `t`, observation `t` and next observation `t + 0.5`.
    fn push_at(r: &mut ReplayBuffer, t: u32, terminated: bool, truncated: bool) {
        let (o, n) = ([t as f32; 2], [t as f32 + 0.5; 2]);
        r.push(&Transition {
            observation: &o,
            action: 0,
            reward: t as f32,
            next_observation: &n,
            terminated,
            truncated,
        });
    }

    #[test]
    fn n_step_sums_stop_at_the_episode_end_and_at_the_newest_transition() {
        let g = 0.5;
        let mut r = ReplayBuffer::new(10, 2);
        push_at(&mut r, 1, false, false);
        push_at(&mut r, 2, false, false);
        push_at(&mut r, 3, true, false); // terminated
        push_at(&mut r, 4, false, true); // truncated: ends the sum but still bootstraps
        push_at(&mut r, 5, false, false);
        push_at(&mut r, 6, false, false); // the newest
        assert_eq!(
            r.n_step_from(0, 3, g),
            (2, 1.0 + 0.5 * 2.0 + 0.25 * 3.0, 0.25)
        );
        assert_eq!(r.n_step_from(1, 3, g), (2, 2.0 + 0.5 * 3.0, 0.5));
        assert_eq!(r.n_step_from(2, 3, g), (2, 3.0, 1.0));
        assert_eq!(r.n_step_from(3, 3, g), (3, 4.0, 1.0));
        assert_eq!(r.n_step_from(4, 3, g), (5, 5.0 + 0.5 * 6.0, 0.5));
        assert_eq!(r.n_step_from(5, 3, g), (5, 6.0, 1.0));
        assert_eq!(r.n_step_from(0, 1, g), (0, 1.0, 1.0));
    }

    #[test]
    fn n_step_sums_follow_time_across_the_rings_end() {
        let mut r = ReplayBuffer::new(4, 2);
        for t in 0..6 {
            push_at(&mut r, t, false, false);
        }
        // Slots 2, 3, 0, 1 hold times 2, 3, 4, 5; slot 1 is the newest.
        assert_eq!(r.n_step_from(3, 3, 1.0), (1, 3.0 + 4.0 + 5.0, 1.0));
        assert_eq!(r.n_step_from(1, 3, 1.0), (1, 5.0, 1.0));
        assert_eq!(r.n_step_from(2, 2, 1.0), (3, 2.0 + 3.0, 1.0));
    }

    #[test]
    fn one_step_samples_are_their_slots_and_n_step_samples_draw_the_same_slots() {
        let mut r = ReplayBuffer::new(8, 2);
        for t in 0..11 {
            push_at(&mut r, t, t % 4 == 3, t % 5 == 4);
        }
        let mut one = Batch::default();
        r.sample(&mut rng::seeded(7), 32, 1, 0.9, &mut one);
        assert!(one.extra_discounts.is_empty());
        for k in 0..32 {
            let t = one.observations[2 * k];
            assert_eq!(one.rewards[k], t);
            assert_eq!(one.next_observations[2 * k], t + 0.5);
            let terminated = (t as u32) % 4 == 3;
            assert_eq!(one.continues[k], if terminated { 0.0 } else { 1.0 });
        }
        // With n = 3 the same slots are drawn; a sample's next observation is up to two steps
        // later, and it is masked exactly when the last transition summed terminated.
        let mut three = Batch::default();
        r.sample(&mut rng::seeded(7), 32, 3, 0.9, &mut three);
        assert_eq!(three.observations, one.observations);
        assert_eq!(three.actions, one.actions);
        assert_eq!(three.extra_discounts.len(), 32);
        for k in 0..32 {
            let t = three.observations[2 * k];
            let last = three.next_observations[2 * k] - 0.5;
            assert!((t..=t + 2.0).contains(&last), "{t} -> {last}");
            let terminated = (last as u32) % 4 == 3;
            assert_eq!(three.continues[k], if terminated { 0.0 } else { 1.0 });
        }
    }

    #[test]
    fn the_default_capacity_fits_in_five_megabytes() {
        assert!(ReplayBuffer::new(100_000, 4).bytes() <= 5_000_000);
    }

    #[test]
    fn the_binary_form_round_trips_and_refuses_truncation() {
        let mut r = ReplayBuffer::new(5, 4);
        for k in 0..7 {
            push(&mut r, k as f32, k % 2 == 0);
        }
        let mut bytes = Vec::new();
        r.write_to(&mut bytes).unwrap();
        assert_eq!(
            ReplayBuffer::read_from(&mut bytes.as_slice(), 5, 4).unwrap(),
            r
        );
        let cut = &bytes[..bytes.len() - 3];
        assert!(
            ReplayBuffer::read_from(&mut &cut[..], 5, 4)
                .unwrap_err()
                .to_string()
                .contains("truncated")
        );
        // The older layout: CartPole's width implied, not recorded.
        let mut old = b"CPRLRPL1".to_vec();
        old.extend_from_slice(&bytes[16..]);
        assert_eq!(
            ReplayBuffer::read_from(&mut old.as_slice(), 5, 4).unwrap(),
            r
        );
        // A header claiming another buffer than the config's is refused before allocating.
        let mut huge = bytes.clone();
        huge[16..24].copy_from_slice(&90_000_000u64.to_le_bytes());
        let err = ReplayBuffer::read_from(&mut huge.as_slice(), 5, 4)
            .unwrap_err()
            .to_string();
        assert!(err.contains("90000000 transitions"), "{err}");
    }

    #[test]
    fn continuous_actions_are_sampled_with_their_slots_and_round_trip() {
        let mut r = ReplayBuffer::continuous(5, 2);
        for k in 0..7 {
            let (obs, next) = ([k as f32, 0.0], [k as f32 + 0.5, 0.0]);
            let t = Transition {
                observation: &obs,
                action: 0,
                reward: 1.0,
                next_observation: &next,
                terminated: k == 3,
                truncated: false,
            };
            r.push_continuous(&t, -(k as f32) / 10.0);
        }
        let mut batch = Batch::default();
        r.sample(&mut rng::seeded(3), 16, 1, 0.9, &mut batch);
        assert_eq!(batch.continuous_actions.len(), 16);
        for (k, &a) in batch.continuous_actions.iter().enumerate() {
            assert_eq!(
                a,
                -batch.observations[2 * k] / 10.0,
                "the slot's own action"
            );
        }
        let mut bytes = Vec::new();
        r.write_to(&mut bytes).unwrap();
        let back = ReplayBuffer::read_from(&mut bytes.as_slice(), 5, 2).unwrap();
        assert!(back.is_continuous());
        assert_eq!(back, r);
        assert!(
            ReplayBuffer::read_from(&mut &bytes[..bytes.len() - 2], 5, 2)
                .unwrap_err()
                .to_string()
                .contains("truncated")
        );
    }
}
