//! Throughput benchmarks behind `cartpole bench`: environment steps per second, one environment
//! on one core and the batched environment on every core, with random actions and resets.

use std::time::Instant;

use rand::Rng as _;
use serde::Serialize;

use crate::rng;
use crate::tasks::{Batch, Dynamics, Episode, Task, with_task};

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

/// Random actions: for two actions one bit of a generator output each (64 per output), for
/// more an unbiased draw per action.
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

    /// One of `count` actions (a constant of the task, so the branch folds away).
    #[inline(always)]
    fn next(&mut self, count: usize) -> usize {
        if count != 2 {
            return rng::below(&mut self.rng, count);
        }
        if self.left == 0 {
            self.bits = self.rng.next_u64();
            self.left = 64;
        }
        let action = (self.bits & 1) as usize;
        self.bits >>= 1;
        self.left -= 1;
        action
    }
}

/// Steps one environment of `task` `steps` times with random actions, resetting each finished
/// episode.
pub fn env_single(task: &Task, steps: u64, seed: u64) -> Throughput {
    fn run<D: Dynamics>(params: D, steps: u64, seed: u64) -> Throughput {
        let mut env = Episode::new(params, seed);
        let mut actions = RandomActions::new(seed ^ 0x5eed);
        let mut resets = 0;
        let start = Instant::now();
        for _ in 0..steps {
            let result = env
                .step(actions.next(D::ACTION_NAMES.len()), 0.0)
                .expect("the episode is reset as soon as it ends");
            if result.done() {
                env.reset();
                resets += 1;
            }
        }
        Throughput::new(steps, resets, start.elapsed().as_secs_f64())
    }
    with_task!(task, p: D => run::<D>(*p, steps, seed))
}

/// Steps one batch of `lanes` lanes of `task` on each of `threads` threads, `steps_per_lane`
/// times.
pub fn env_batched(
    task: &Task,
    threads: usize,
    lanes: usize,
    steps_per_lane: u64,
    seed: u64,
) -> Throughput {
    fn run<D: Dynamics>(
        params: D,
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
                        let mut batch = Batch::new(params, first..first + lanes as u64);
                        let mut random = RandomActions::new(first ^ 0x5eed);
                        let mut actions = vec![0usize; lanes];
                        let mut resets = 0u64;
                        for _ in 0..steps_per_lane {
                            let count = D::ACTION_NAMES.len();
                            actions.iter_mut().for_each(|a| *a = random.next(count));
                            batch.step(&actions, None);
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
    with_task!(task, p: D => run::<D>(*p, threads, lanes, steps_per_lane, seed))
}
