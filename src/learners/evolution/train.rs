//! A neuroevolution run: generations until an evaluation reaches the threshold or the budget is
//! spent, written to a run folder as a DQN run is (`config.toml`, `metrics.jsonl` with one line
//! per generation, and the `best/` and `last/` checkpoints), and many seeds over the threads.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use rand::Rng as _;
use serde::Serialize;

use super::cmaes::CmaEs;
use super::ga::{Breeding, Ga};
use super::genome::{self, Shape};
use super::{EvolutionConfig, EvolutionConfigError, Method};
use crate::eval::disturb::Disturbance;
use crate::learners::dqn::checkpoint::{
    self, CheckpointInfo, Counters, EvalRecord, Role, TrainingConfig,
};
use crate::learners::dqn::run_folder::{CONFIG_FILE, METRICS_FILE};
use crate::learners::population::greedy::GreedyPolicy;
use crate::learners::population::network::QNetwork;
use crate::rng::{self, Rng};
use crate::stats::aggregate::{Interval, iqm_interval};
use crate::stats::{Quartiles, SeedRange, parallel_map};
use crate::store::{self, CheckpointError, WriteError, write_atomic};

/// Why a run could not go on.
#[derive(Debug, thiserror::Error)]
pub enum EvolutionError {
    #[error("invalid neuroevolution config: {0}")]
    Config(#[from] EvolutionConfigError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// One line of `metrics.jsonl`: a generation as it ended.
#[derive(Debug, Clone, Serialize)]
pub struct Generation {
    /// Generations finished, this one included.
    pub generation: u64,
    pub env_steps: u64,
    pub total_timesteps: u64,
    /// Episodes played by genomes so far.
    pub episodes: u64,
    /// The fittest genome's fitness and the generation's mean and median.
    pub best_fitness: f64,
    pub mean_fitness: f64,
    pub median_fitness: f64,
    /// CMA-ES's step size after the generation.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f64>,
    /// The candidate's evaluation mean, on generations that evaluate.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eval_mean: Option<f64>,
    pub wall_seconds: f64,
}

/// What a run did.
#[derive(Debug, Clone, Serialize)]
pub struct EvolutionReport {
    pub seed: u64,
    pub method: &'static str,
    pub generations: u64,
    pub counters: Counters,
    pub wall_seconds: f64,
    pub solved: bool,
    /// The first evaluation that reached the threshold.
    pub solved_at: Option<EvalRecord>,
    /// The highest evaluation (the `best/` checkpoint's).
    pub best: Option<EvalRecord>,
    /// Every evaluation, in order.
    pub evaluations: Vec<EvalRecord>,
    /// Stopped by the stop flag before solving or spending its budget.
    pub interrupted: bool,
}

/// The search under way.
enum Search {
    Cma(CmaEs),
    Ga(Ga),
}

/// Trains one seed; with `out`, writes its run folder there (which must exist and be the run's
/// own). `on_generation` sees every generation's line. The seed draws the start network, every
/// generation's episodes and every step of the search, so a seed gives the same run every time.
pub fn train(
    config: &EvolutionConfig,
    seed: u64,
    out: Option<&Path>,
    stop: Option<&AtomicBool>,
    on_generation: &mut dyn FnMut(&Generation),
) -> Result<EvolutionReport, EvolutionError> {
    config.validate()?;
    let start = Instant::now();
    let task = &config.env;
    let device = crate::learners::dqn::config::Backend::Flex.device();
    let shape = Shape::new(&config.network, task, config.normalize_observations);
    let mut rng = rng::seeded(seed);
    let draw = |rng: &mut Rng| {
        shape.genome(
            &config
                .network
                .init(task.obs_dim(), task.actions(), rng, &device),
        )
    };
    let mut search = match &config.method {
        Method::CmaEs { sigma } => {
            Search::Cma(CmaEs::new(draw(&mut rng), *sigma, config.population))
        }
        Method::Ga {
            elite,
            tournament,
            crossover,
            mutation_rate,
            mutation_sigma,
        } => Search::Ga(Ga::new(
            (0..config.population).map(|_| draw(&mut rng)).collect(),
            Breeding {
                elite: *elite,
                tournament: *tournament,
                crossover: *crossover,
                mutation_rate: *mutation_rate,
                mutation_sigma: *mutation_sigma,
            },
        )),
    };
    if let Some(out) = out {
        let text = config.to_toml().expect("a valid config serialises");
        write_atomic(&out.join(CONFIG_FILE), text.as_bytes())?;
        write_atomic(&out.join(METRICS_FILE), b"")?;
    }
    let mut metrics = String::new();
    let mut counters = Counters {
        env_steps: 0,
        gradient_steps: 0,
        episodes: 0,
    };
    let mut report = EvolutionReport {
        seed,
        method: config.method.name(),
        generations: 0,
        counters,
        wall_seconds: 0.0,
        solved: false,
        solved_at: None,
        best: None,
        evaluations: Vec::new(),
        interrupted: false,
    };
    let threshold = config.threshold();
    let mut candidate: Vec<f64>;
    loop {
        let genomes = match &search {
            Search::Cma(es) => es.ask(&mut rng),
            Search::Ga(ga) => ga.genomes().to_vec(),
        };
        // Episode seeds below 2^32, as Gymnasium's reset takes any of them.
        let first_seed = rng.next_u64() >> 32;
        let played = genome::fitness(&shape, task, &genomes, config.episodes, first_seed);
        counters.env_steps += played.env_steps;
        counters.episodes += (genomes.len() * config.episodes) as u64;
        report.generations += 1;
        let fittest = (0..genomes.len())
            .reduce(|a, b| {
                if played.fitness[b] > played.fitness[a] {
                    b
                } else {
                    a
                }
            })
            .expect("a population has genomes");
        let sigma = match &mut search {
            Search::Cma(es) => {
                es.tell(&genomes, &played.fitness);
                candidate = es.mean().to_vec();
                Some(es.sigma())
            }
            Search::Ga(ga) => {
                candidate = genomes[fittest].clone();
                ga.tell(&played.fitness, &mut rng);
                None
            }
        };
        let spent = counters.env_steps >= config.total_timesteps;
        let stopped = stop.is_some_and(|s| s.load(Ordering::Relaxed));
        let mut eval_mean = None;
        if report.generations.is_multiple_of(config.eval_interval) || spent || stopped {
            let network = shape.network(&candidate, &device);
            let record = evaluate(config, &network, counters, start.elapsed().as_secs_f64());
            eval_mean = Some(record.mean);
            if report.best.as_ref().is_none_or(|b| record.mean > b.mean) {
                report.best = Some(record.clone());
                if let Some(out) = out {
                    save(out, Role::Best, config, seed, &network, &record)?;
                }
            }
            if !report.solved && threshold.is_some_and(|t| record.mean >= t) {
                report.solved = true;
                report.solved_at = Some(record.clone());
            }
            report.evaluations.push(record);
        }
        let mut sorted = played.fitness.clone();
        sorted.sort_by(f64::total_cmp);
        let line = Generation {
            generation: report.generations,
            env_steps: counters.env_steps,
            total_timesteps: config.total_timesteps,
            episodes: counters.episodes,
            best_fitness: played.fitness[fittest],
            mean_fitness: sorted.iter().sum::<f64>() / sorted.len() as f64,
            median_fitness: crate::stats::aggregate::percentile(&sorted, 0.5),
            sigma,
            eval_mean,
            wall_seconds: start.elapsed().as_secs_f64(),
        };
        on_generation(&line);
        if let Some(out) = out {
            metrics.push_str(&serde_json::to_string(&line).expect("a generation serialises"));
            metrics.push('\n');
            write_atomic(&out.join(METRICS_FILE), metrics.as_bytes())?;
        }
        if report.solved || spent || stopped {
            report.interrupted = stopped && !report.solved && !spent;
            break;
        }
    }
    if let Some(out) = out {
        let last = report
            .evaluations
            .last()
            .expect("the last generation evaluates");
        save(
            out,
            Role::Last,
            config,
            seed,
            &shape.network(&candidate, &device),
            last,
        )?;
    }
    report.counters = counters;
    report.wall_seconds = start.elapsed().as_secs_f64();
    Ok(report)
}

/// The candidate's greedy evaluation, as `evaluate` makes it of its checkpoint.
fn evaluate(
    config: &EvolutionConfig,
    network: &QNetwork,
    counters: Counters,
    wall_seconds: f64,
) -> EvalRecord {
    let mut policy = GreedyPolicy {
        network: network.clone(),
        device: crate::learners::dqn::config::Backend::Flex.device(),
    };
    let summary = crate::eval::evaluate(
        &mut policy,
        &config.env,
        &Disturbance::NONE,
        config.eval_episodes,
        config.eval_seed,
    );
    EvalRecord::new(counters, wall_seconds, &summary)
}

/// Writes `out/best/` or `out/last/`: a DQN-format checkpoint whose config is the run's.
fn save(
    out: &Path,
    role: Role,
    config: &EvolutionConfig,
    seed: u64,
    network: &QNetwork,
    record: &EvalRecord,
) -> Result<(), EvolutionError> {
    let info = CheckpointInfo::evaluated(
        role,
        TrainingConfig::Evolution(config.clone()),
        seed,
        record,
    );
    checkpoint::save(&out.join(role.folder()), network, info)?;
    Ok(())
}

/// One seed of a multi-seed run.
#[derive(Debug, Clone, Serialize)]
pub struct EvolutionRow {
    pub seed: u64,
    pub solved: bool,
    /// Environment steps, generations and wall seconds at the solving evaluation.
    pub env_steps: Option<u64>,
    pub wall_seconds: Option<f64>,
    pub generations: Option<u64>,
    pub best_mean: Option<f64>,
    /// Why the run failed, if it did.
    pub error: Option<String>,
}

/// Many seeds of one config.
#[derive(Debug, Clone, Serialize)]
pub struct EvolutionSeeds {
    pub method: &'static str,
    pub seeds: SeedRange,
    pub threads: usize,
    pub rows: Vec<EvolutionRow>,
    pub solved: usize,
    pub total_wall_seconds: f64,
    /// The environment-step budget, at which seeds that did not solve are counted.
    pub budget: u64,
    /// Over the solved seeds.
    pub env_steps: Option<Quartiles>,
    pub wall_seconds: Option<Quartiles>,
    /// Over every seed that ran, unsolved ones at the budget: quartiles and IQM [95% CI].
    pub env_steps_all: Option<Quartiles>,
    pub env_steps_iqm: Option<Interval>,
    /// Every seed's best evaluation mean: quartiles and IQM [95% CI].
    pub best_eval: Option<Quartiles>,
    pub best_eval_iqm: Option<Interval>,
}

/// Trains every seed on `threads` threads, seed `N` writing `out/seed-N/` (made here).
pub fn train_seeds(
    config: &EvolutionConfig,
    seeds: SeedRange,
    threads: usize,
    out: &Path,
    stop: Option<&AtomicBool>,
    on_done: &(dyn Fn(&EvolutionRow) + Sync),
) -> Result<EvolutionSeeds, EvolutionError> {
    config.validate()?;
    let start = Instant::now();
    let list: Vec<u64> = seeds.seeds().collect();
    let threads = threads.clamp(1, list.len().max(1));
    let rows = parallel_map(&list, threads, |&seed| {
        let dir = out.join(format!("seed-{seed}"));
        let result = store::create_dir_all(&dir)
            .map_err(EvolutionError::from)
            .and_then(|()| train(config, seed, Some(&dir), stop, &mut |_| {}));
        let row = match result {
            Ok(r) => EvolutionRow {
                seed,
                solved: r.solved,
                env_steps: r.solved_at.as_ref().map(|e| e.env_steps),
                wall_seconds: r.solved_at.as_ref().map(|e| e.wall_seconds),
                generations: r.solved.then_some(r.generations),
                best_mean: r.best.as_ref().map(|e| e.mean),
                error: None,
            },
            Err(e) => EvolutionRow {
                seed,
                solved: false,
                env_steps: None,
                wall_seconds: None,
                generations: None,
                best_mean: None,
                error: Some(e.to_string()),
            },
        };
        on_done(&row);
        row
    });
    let solved: Vec<&EvolutionRow> = rows.iter().filter(|r| r.solved).collect();
    let q = |f: &dyn Fn(&EvolutionRow) -> Option<f64>| {
        Quartiles::of(&solved.iter().filter_map(|r| f(r)).collect::<Vec<_>>())
    };
    let (env_steps_all, env_steps_iqm) = crate::stats::to_solve(
        rows.iter()
            .filter(|r| r.error.is_none())
            .map(|r| r.env_steps),
        config.total_timesteps,
    );
    let best: Vec<f64> = rows.iter().filter_map(|r| r.best_mean).collect();
    Ok(EvolutionSeeds {
        method: config.method.name(),
        seeds,
        threads,
        solved: solved.len(),
        total_wall_seconds: start.elapsed().as_secs_f64(),
        budget: config.total_timesteps,
        env_steps: q(&|r| r.env_steps.map(|v| v as f64)),
        wall_seconds: q(&|r| r.wall_seconds),
        env_steps_iqm,
        env_steps_all,
        best_eval_iqm: iqm_interval(&best),
        best_eval: Quartiles::of(&best),
        rows,
    })
}
