//! Many seeds of one configuration: trained in populations of consecutive seeds over the
//! threads, each writing its own `seed-N/` folder, and summarised as plain data (the report
//! layer draws its table).

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use serde::Serialize;

use super::checkpoint::EvalRecord;
use super::config::DqnConfig;
use super::error::TrainError;
use super::replay::ReplayBuffer;
use super::run_folder::Progress;
use super::train::{TrainReport, train_population};
use crate::learners::logs::Logs;
use crate::stats::aggregate::{Interval, iqm_interval};
use crate::stats::{Quartiles, SeedRange};

/// One seed of a multi-seed run.
#[derive(Debug, Clone, Serialize)]
pub struct SeedRow {
    pub seed: u64,
    pub solved: bool,
    /// Environment steps, gradient steps and wall seconds at the solving evaluation.
    pub env_steps: Option<u64>,
    pub gradient_steps: Option<u64>,
    pub wall_seconds: Option<f64>,
    /// Training episodes finished by the solving evaluation.
    pub episodes: Option<u64>,
    /// Wall seconds of the whole run (to the solving evaluation when solved).
    pub run_wall_seconds: f64,
    /// Environment steps and wall seconds at the first evaluation reaching the threshold (the
    /// solving one unless a stable check came after it).
    pub first_pass_env_steps: Option<u64>,
    pub first_pass_wall_seconds: Option<f64>,
    /// Whether the run stayed at or above the threshold after its first passing evaluation.
    pub stability: Option<Stability>,
    pub best_mean: Option<f64>,
    /// Stopped by the stop flag (Ctrl-C) before solving or using its budget; its `last`
    /// checkpoint resumes it.
    pub interrupted: bool,
    /// Why the run failed, if it did.
    pub error: Option<String>,
    /// The return of every training episode (for learning curves; not printed).
    #[serde(skip)]
    pub episode_returns: Vec<f64>,
    /// Every evaluation of the run, in order (also in its `metrics.jsonl`; not printed).
    #[serde(skip)]
    pub evaluations: Vec<EvalRecord>,
}

/// How a run's evaluations after its first at or above the threshold went.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stability {
    /// Evaluations after the first passing one ...
    pub later: usize,
    /// ... and the share of them at or above the threshold (1 when there are none).
    pub share_at_threshold: f64,
    /// Whether each of the run's last 10 evaluations is at or above it.
    pub last_ten: bool,
}

impl Stability {
    /// Of `evaluations` against `threshold`; `None` when none reaches it.
    pub fn of(evaluations: &[EvalRecord], threshold: f64) -> Option<Stability> {
        let passes: Vec<bool> = evaluations.iter().map(|e| e.mean >= threshold).collect();
        let first = passes.iter().position(|&p| p)?;
        let later = &passes[first + 1..];
        let held = later.iter().filter(|&&p| p).count();
        let tail = &passes[passes.len().saturating_sub(10)..];
        Some(Stability {
            later: later.len(),
            share_at_threshold: if later.is_empty() {
                1.0
            } else {
                held as f64 / later.len() as f64
            },
            last_ten: passes.len() >= 10 && tail.iter().all(|&p| p),
        })
    }
}

/// How a multi-seed run is laid out, and what may stop it.
#[derive(Debug, Clone, Copy)]
pub struct SeedsOptions<'a> {
    /// Threads the populations run on.
    pub threads: usize,
    /// Seeds per population [default: the seeds split evenly over the threads].
    pub population: Option<usize>,
    /// Seed `N` writes `out/seed-N`.
    pub out: &'a Path,
    /// The logs each seed writes besides its `metrics.jsonl`.
    pub logs: Logs,
    /// Set to stop every seed cleanly: each saves its `last` checkpoint and reports itself
    /// interrupted.
    pub stop: Option<&'a AtomicBool>,
}

/// Many seeds of one configuration.
#[derive(Debug, Clone, Serialize)]
pub struct SeedsSummary {
    pub seeds: SeedRange,
    pub threads: usize,
    pub rows: Vec<SeedRow>,
    pub solved: usize,
    pub share_solved: f64,
    /// Over the solved seeds.
    pub env_steps: Option<Quartiles>,
    pub wall_seconds: Option<Quartiles>,
    pub gradient_steps: Option<Quartiles>,
    pub total_wall_seconds: f64,
    /// The process's peak resident memory when the seeds were done (Linux's VmHWM), replay
    /// buffers included; absent where the system does not report it.
    pub peak_memory_bytes: Option<u64>,
    /// Replay storage each seed allocates (`buffer_size` transitions of the task's width).
    pub replay_bytes_per_seed: usize,
    /// The environment-step budget, at which the seeds that did not solve are counted.
    pub budget: u64,
    /// Over every seed that trained (errors left out), unsolved ones counted at the budget:
    /// environment steps to solve, quartiles and the IQM with its 95% interval.
    pub env_steps_all: Option<Quartiles>,
    pub env_steps_iqm: Option<Interval>,
    /// Over every seed with an evaluation: its best evaluation's mean return, quartiles and the
    /// IQM with its 95% interval.
    pub best_eval: Option<Quartiles>,
    pub best_eval_iqm: Option<Interval>,
    /// Over the seeds that reached the threshold: environment steps and wall seconds to the
    /// first evaluation that did.
    pub first_pass_env_steps: Option<Quartiles>,
    pub first_pass_wall_seconds: Option<Quartiles>,
    /// Over the seeds that reached it: the share of their later evaluations at or above it ...
    pub share_at_threshold: Option<Quartiles>,
    /// ... and how many were at or above it at each of their last 10 evaluations, of `passed`
    /// (telling only where the runs train on after solving).
    pub last_ten: usize,
    pub passed: usize,
    /// The config's `stop_when_solved`.
    pub stop_when_solved: bool,
}

/// Trains every seed, each writing to `out/seed-N`, in populations of consecutive seeds run on
/// `threads` threads: populations of `population` seeds, or by default one population per
/// thread. A seed's results do not depend on its population. `on_episode(seed, p)` sees every
/// training episode's end, `on_done` every seed's row as the seed finishes (both are called from
/// the training threads).
pub fn train_seeds(
    config: &DqnConfig,
    seeds: SeedRange,
    options: &SeedsOptions,
    on_episode: &(dyn Fn(u64, &Progress) + Sync),
    on_done: &(dyn Fn(&SeedRow) + Sync),
) -> Result<SeedsSummary, TrainError> {
    config.validate()?;
    let (threads, population, out) = (options.threads, options.population, options.out);
    let start = Instant::now();
    let list: Vec<u64> = seeds.seeds().collect();
    let threads = threads.clamp(1, list.len().max(1));
    let rows = crate::learners::population::train_in_populations(
        &list,
        threads,
        population,
        |chunk, leave| {
            let returns = std::cell::RefCell::new(vec![Vec::new(); chunk.len()]);
            train_population(
                config,
                chunk,
                &|seed| Some(out.join(format!("seed-{seed}"))),
                options.logs,
                options.stop,
                &mut |i, p| {
                    returns.borrow_mut()[i].push(p.episode_return);
                    on_episode(chunk[i], p);
                },
                &mut |i, r| {
                    let returns = std::mem::take(&mut returns.borrow_mut()[i]);
                    leave(chunk[i], seed_row(config, chunk[i], r.as_ref(), returns));
                },
            )
            .map(|_| ())
        },
        |seed, e| seed_row(config, seed, Err(e), Vec::new()),
        on_done,
    );
    let solved: Vec<&SeedRow> = rows.iter().filter(|r| r.solved).collect();
    let (env_steps_all, env_steps_iqm) = crate::stats::to_solve(
        rows.iter()
            .filter(|r| r.error.is_none())
            .map(|r| r.env_steps),
        config.total_timesteps,
    );
    let best: Vec<f64> = rows.iter().filter_map(|r| r.best_mean).collect();
    let stable: Vec<Stability> = rows.iter().filter_map(|r| r.stability).collect();
    let passed: Vec<&SeedRow> = rows
        .iter()
        .filter(|r| r.first_pass_env_steps.is_some())
        .collect();
    let over_passed = |f: &dyn Fn(&SeedRow) -> Option<f64>| {
        Quartiles::of(&passed.iter().filter_map(|r| f(r)).collect::<Vec<_>>())
    };
    let q = |f: &dyn Fn(&SeedRow) -> Option<f64>| {
        Quartiles::of(&solved.iter().filter_map(|r| f(r)).collect::<Vec<_>>())
    };
    Ok(SeedsSummary {
        seeds,
        threads,
        solved: solved.len(),
        share_solved: solved.len() as f64 / rows.len().max(1) as f64,
        env_steps: q(&|r| r.env_steps.map(|v| v as f64)),
        wall_seconds: q(&|r| r.wall_seconds),
        gradient_steps: q(&|r| r.gradient_steps.map(|v| v as f64)),
        total_wall_seconds: start.elapsed().as_secs_f64(),
        peak_memory_bytes: crate::stats::peak_memory_bytes(),
        replay_bytes_per_seed: ReplayBuffer::new(config.buffer_size, config.env.obs_dim()).bytes(),
        budget: config.total_timesteps,
        env_steps_iqm,
        env_steps_all,
        best_eval_iqm: iqm_interval(&best),
        best_eval: Quartiles::of(&best),
        first_pass_env_steps: over_passed(&|r| r.first_pass_env_steps.map(|v| v as f64)),
        first_pass_wall_seconds: over_passed(&|r| r.first_pass_wall_seconds),
        share_at_threshold: Quartiles::of(
            &stable
                .iter()
                .map(|s| s.share_at_threshold)
                .collect::<Vec<_>>(),
        ),
        last_ten: stable.iter().filter(|s| s.last_ten).count(),
        passed: passed.len(),
        stop_when_solved: config.stop_when_solved,
        rows,
    })
}

/// A seed's row from its result.
fn seed_row(
    config: &DqnConfig,
    seed: u64,
    result: Result<&TrainReport, &TrainError>,
    episode_returns: Vec<f64>,
) -> SeedRow {
    match result {
        Ok(r) => SeedRow {
            seed,
            solved: r.solved,
            env_steps: r.solved_at.as_ref().map(|e| e.env_steps),
            gradient_steps: r.solved_at.as_ref().map(|e| e.gradient_steps),
            wall_seconds: r.solved_at.as_ref().map(|e| e.wall_seconds),
            episodes: r.solved_at.as_ref().map(|e| e.episodes),
            run_wall_seconds: r
                .solved_at
                .as_ref()
                .map_or(r.wall_seconds, |e| e.wall_seconds),
            first_pass_env_steps: r.first_passed.as_ref().map(|e| e.env_steps),
            first_pass_wall_seconds: r.first_passed.as_ref().map(|e| e.wall_seconds),
            stability: config
                .solved_threshold()
                .and_then(|t| Stability::of(&r.evaluations, t)),
            best_mean: r.best.as_ref().map(|e| e.mean),
            interrupted: r.interrupted,
            error: None,
            episode_returns,
            evaluations: r.evaluations.clone(),
        },
        Err(e) => SeedRow {
            seed,
            solved: false,
            env_steps: None,
            gradient_steps: None,
            wall_seconds: None,
            episodes: None,
            run_wall_seconds: f64::NAN,
            first_pass_env_steps: None,
            first_pass_wall_seconds: None,
            stability: None,
            best_mean: None,
            interrupted: false,
            error: Some(e.to_string()),
            episode_returns,
            evaluations: Vec::new(),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn evaluations(means: &[f64]) -> Vec<EvalRecord> {
        means
            .iter()
            .enumerate()
            .map(|(i, &mean)| EvalRecord {
                env_steps: 500 * (i as u64 + 1),
                episodes: 0,
                gradient_steps: 0,
                wall_seconds: 0.0,
                mean,
                std: 0.0,
                min: mean,
                max: mean,
                share_reaching_limit: 0.0,
                share_succeeded: None,
                stable_passed: None,
            })
            .collect()
    }

    #[test]
    fn stability_counts_the_evaluations_after_the_first_passing_one_and_the_last_ten() {
        assert_eq!(Stability::of(&evaluations(&[10.0, 400.0]), 475.0), None);
        let mut means = vec![100.0, 475.0, 300.0, 480.0, 490.0];
        let s = Stability::of(&evaluations(&means), 475.0).unwrap();
        assert_eq!(s.later, 3);
        assert!((s.share_at_threshold - 2.0 / 3.0).abs() < 1e-12);
        // Fewer than 10 evaluations cannot all be at the threshold in their last 10.
        assert!(!s.last_ten);
        means.extend([500.0; 7]);
        let s = Stability::of(&evaluations(&means), 475.0).unwrap();
        assert!(!s.last_ten, "the tenth from last is 300: {s:?}");
        means.push(476.0);
        let s = Stability::of(&evaluations(&means), 475.0).unwrap();
        assert!(s.last_ten, "{s:?}");
        means.push(474.9);
        assert!(!Stability::of(&evaluations(&means), 475.0).unwrap().last_ten);
        let solved_last = Stability::of(&evaluations(&[1.0, 500.0]), 475.0).unwrap();
        assert_eq!(
            (solved_last.later, solved_last.share_at_threshold),
            (0, 1.0)
        );
    }
}
