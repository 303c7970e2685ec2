//! Timings of the training loop, measured through the loop's own code: its two hot operations
//! (a population's gradient step, sampling included, and its batched greedy action), and where
//! a whole population's training spends its time, phase by phase.

use std::time::Instant;

use serde::Serialize;

use super::config::DqnConfig;
use super::error::TrainError;
use super::replay::Transition;
use super::train::{PhaseSeconds, Seed, Trainer};
use crate::learners::population::greedy::greedy_population_actions;
use crate::rng;

/// Per-seed costs of a population's hot operations.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct StepTimings {
    /// Seeds in the population timed.
    pub seeds: usize,
    /// Microseconds per gradient step of the whole population (sample, targets, loss, backward,
    /// Adam), divided by its seeds.
    pub gradient_step_us: f64,
    /// Microseconds per greedy action (one observation per seed), divided by the seeds.
    pub greedy_action_us: f64,
}

/// Times `iters` gradient steps and `iters` greedy actions of a population of `seeds` seeds for
/// `config` (its network, batch size, backend and update rules), each seed's replay buffer
/// filled with random transitions.
pub fn time_steps(config: &DqnConfig, iters: u32, seeds: usize) -> Result<StepTimings, TrainError> {
    config.validate()?;
    let device = config.backend.device().autodiff();
    let weights = super::train::initial_weights(config, &device)?;
    let actions = config.env.actions();
    let mut population = Vec::with_capacity(seeds);
    let mut observations = Vec::with_capacity(seeds * config.env.obs_dim());
    for seed in 0..seeds as u64 {
        let mut s = Seed::fresh(
            &DqnConfig {
                buffer_size: config.buffer_size.min(10_000),
                ..config.clone()
            },
            seed,
            &device,
            None,
            weights.as_ref(),
        );
        for _ in 0..s.replay.capacity() {
            let a = rng::below(&mut s.rng, actions);
            let before = s.env.observation();
            let r = s.env.step(a).expect("reset after every finished episode");
            s.replay.push(&Transition {
                observation: &before,
                action: a,
                reward: r.reward as f32,
                next_observation: &s.env.observation(),
                terminated: r.terminated,
                truncated: r.truncated,
            });
            if r.done() {
                s.env.reset();
            }
        }
        observations.extend_from_slice(&s.env.observation());
        population.push(s);
    }
    let mut trainer = Trainer::new(config, population)?;
    for _ in 0..10 {
        trainer.gradient_step();
    }
    let start = Instant::now();
    for _ in 0..iters {
        trainer.gradient_step();
    }
    let per = f64::from(iters) * seeds as f64;
    let gradient_step_us = start.elapsed().as_secs_f64() * 1e6 / per;
    let policy = trainer.current_policy();
    let plain = config.backend.device();
    let mut greedy = vec![0usize; seeds];
    let start = Instant::now();
    for _ in 0..iters {
        greedy_population_actions(&policy, &observations, &plain, &mut greedy);
    }
    let greedy_action_us = start.elapsed().as_secs_f64() * 1e6 / per;
    Ok(StepTimings {
        seeds,
        gradient_step_us,
        greedy_action_us,
    })
}

/// Where one population's training spent its time.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Breakdown {
    pub seeds: usize,
    /// Environment steps of all its seeds together.
    pub env_steps: u64,
    pub wall_seconds: f64,
    pub phases: PhaseSeconds,
}

/// Trains `seeds` as one population with `config` (writing nothing) and says where the time
/// went.
pub fn breakdown(config: &DqnConfig, seeds: &[u64]) -> Result<Breakdown, TrainError> {
    config.validate()?;
    let device = config.backend.device().autodiff();
    let weights = super::train::initial_weights(config, &device)?;
    let population = seeds
        .iter()
        .map(|&seed| Seed::fresh(config, seed, &device, None, weights.as_ref()))
        .collect();
    let start = Instant::now();
    let (results, phases) =
        Trainer::new(config, population)?.run_timed(None, &mut |_, _| {}, &mut |_, _| {});
    let wall_seconds = start.elapsed().as_secs_f64();
    let mut env_steps = 0;
    for r in results {
        env_steps += r?.counters.env_steps;
    }
    Ok(Breakdown {
        seeds: seeds.len(),
        env_steps,
        wall_seconds,
        phases,
    })
}
