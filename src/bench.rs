//! Throughput benchmarks behind `cartpole bench`: environment steps per second, one environment
//! on one core and the batched environment on every core, with random actions and resets.

use std::time::Instant;

use rand::Rng as _;
use serde::Serialize;

use crate::env::{Action, CartPole, Environment, Params, VecCartPole};
use crate::rng;

/// Gymnasium 1.4's single `CartPole-v1` on this kind of machine (steps per second).
pub const GYMNASIUM_SINGLE_STEPS_PER_SEC: f64 = 166e3;
/// Gymnasium's vectorized CartPole with 256 environments on this kind of machine.
pub const GYMNASIUM_VECTOR_STEPS_PER_SEC: f64 = 5.9e6;

/// How many steps were taken in how long.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Throughput {
    /// Environment steps taken.
    pub steps: u64,
    /// Episodes started anew after ending.
    pub resets: u64,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// Steps per second.
    pub steps_per_sec: f64,
}

impl Throughput {
    fn new(steps: u64, resets: u64, seconds: f64) -> Throughput {
        Throughput {
            steps,
            resets,
            seconds,
            steps_per_sec: steps as f64 / seconds,
        }
    }
}

/// Random actions drawn 64 at a time from one generator output.
struct RandomActions {
    rng: rng::Rng,
    bits: u64,
    left: u32,
}

impl RandomActions {
    fn new(seed: u64) -> RandomActions {
        RandomActions {
            rng: rng::seeded(seed),
            bits: 0,
            left: 0,
        }
    }

    #[inline]
    fn next(&mut self) -> Action {
        if self.left == 0 {
            self.bits = self.rng.next_u64();
            self.left = 64;
        }
        let action = Action::from_index((self.bits & 1) as usize);
        self.bits >>= 1;
        self.left -= 1;
        action
    }
}

/// Steps one `CartPole` `steps` times with random actions, resetting each finished episode.
pub fn env_single(params: Params, steps: u64, seed: u64) -> Throughput {
    let mut env = CartPole::new(params, seed);
    let mut actions = RandomActions::new(seed ^ 0x5eed);
    let mut resets = 0;
    let start = Instant::now();
    for _ in 0..steps {
        let result = env
            .step(actions.next())
            .expect("the episode is reset as soon as it ends");
        if result.done() {
            env.reset();
            resets += 1;
        }
    }
    Throughput::new(steps, resets, start.elapsed().as_secs_f64())
}

/// Steps one `VecCartPole` of `lanes` lanes on each of `threads` threads, `steps_per_lane` times.
pub fn env_batched(
    params: Params,
    threads: usize,
    lanes: usize,
    steps_per_lane: u64,
    seed: u64,
) -> Throughput {
    let start = Instant::now();
    let resets: u64 = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                scope.spawn(move || {
                    let first = seed + (t * lanes) as u64;
                    let mut batch = VecCartPole::new(params, first..first + lanes as u64);
                    let mut random = RandomActions::new(first ^ 0x5eed);
                    let mut actions = vec![Action::Left; lanes];
                    let mut resets = 0u64;
                    for _ in 0..steps_per_lane {
                        actions.iter_mut().for_each(|a| *a = random.next());
                        batch.step(&actions);
                        resets += batch.reset_done() as u64;
                    }
                    resets
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("benchmark thread panicked"))
            .sum()
    });
    let steps = (threads * lanes) as u64 * steps_per_lane;
    Throughput::new(steps, resets, start.elapsed().as_secs_f64())
}
