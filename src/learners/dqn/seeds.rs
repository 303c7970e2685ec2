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
use crate::stats::{Quartiles, SeedRange, parallel_map};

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
    let parts = match population {
        Some(size) => list.len().div_ceil(size.max(1)),
        None => threads,
    }
    .max(1);
    let chunks: Vec<&[u64]> = (0..parts)
        .map(|k| &list[k * list.len() / parts..(k + 1) * list.len() / parts])
        .collect();
    let rows = parallel_map(&chunks, threads, |chunk| {
        let returns = std::cell::RefCell::new(vec![Vec::new(); chunk.len()]);
        let mut rows: Vec<Option<SeedRow>> = vec![None; chunk.len()];
        let result = train_population(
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
                let row = seed_row(chunk[i], r.as_ref(), returns);
                on_done(&row);
                rows[i] = Some(row);
            },
        );
        match result {
            Ok(_) => rows
                .into_iter()
                .map(|r| r.expect("every seed reports"))
                .collect(),
            Err(e) => chunk
                .iter()
                .map(|&seed| {
                    let row = seed_row(seed, Err(&e), Vec::new());
                    on_done(&row);
                    row
                })
                .collect::<Vec<_>>(),
        }
    })
    .into_iter()
    .flatten()
    .collect::<Vec<SeedRow>>();
    let solved: Vec<&SeedRow> = rows.iter().filter(|r| r.solved).collect();
    let (env_steps_all, env_steps_iqm) = crate::stats::to_solve(
        rows.iter()
            .filter(|r| r.error.is_none())
            .map(|r| r.env_steps),
        config.total_timesteps,
    );
    let best: Vec<f64> = rows.iter().filter_map(|r| r.best_mean).collect();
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
        rows,
    })
}

/// A seed's row from its result.
fn seed_row(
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
            best_mean: None,
            interrupted: false,
            error: Some(e.to_string()),
            episode_returns,
            evaluations: Vec::new(),
        },
    }
}
