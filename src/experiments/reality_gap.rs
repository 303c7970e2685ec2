//! The report's last piece of future work, "train the network and then retrain it on a physical
//! model; observe the challenges of crossing the reality gap", as one experiment: DQNs trained
//! on Gymnasium's CartPole (the simulation) are evaluated on the physical cart-pole
//! ([`crate::tasks::physical`], the "real" system) and then fine-tuned there on a small budget;
//! beside them, DQNs trained with domain randomisation over the simulation's parameters, DQNs
//! trained on the physical model from scratch on the fine-tuning's budget, and the LQR
//! controller designed on the simulation.

use std::path::PathBuf;

use serde::Serialize;

use crate::eval::disturb::Disturbance;
use crate::eval::{self, EvalSummary};
use crate::learners::dqn::config::DqnConfig;
use crate::learners::dqn::error::TrainError;
use crate::learners::dqn::seeds::{SeedsOptions, train_seeds};
use crate::learners::dqn::train::{self as dqn_train, TrainOptions};
use crate::learners::load_model;
use crate::learners::logs::Logs;
use crate::learners::schedule::Schedule;
use crate::stats::aggregate::{Interval, improvement_interval, iqm_interval};
use crate::stats::{SeedRange, parallel_map};
use crate::store::CheckpointError;
use crate::tasks::Task;

/// Why an arm lacks one seed's model: its training failed, or its file does not load.
#[derive(Debug, Clone, thiserror::Error)]
pub enum NoModel {
    #[error("seed {seed}: {reason}")]
    Training { seed: u64, reason: String },
    #[error("'{}': {reason}", path.display())]
    Unreadable { path: PathBuf, reason: String },
}

/// An experiment that could not run.
#[derive(Debug, thiserror::Error)]
pub enum GapError {
    #[error(transparent)]
    Train(#[from] TrainError),
    #[error(transparent)]
    Model(#[from] CheckpointError),
    #[error(transparent)]
    Write(#[from] crate::store::WriteError),
    #[error(
        "the simulation config trains on {0}; the reality gap is measured from CartPole (give a config of task cartpole)"
    )]
    NotCartPole(&'static str),
    #[error(
        "the randomised config does not randomise anything; give it a `randomize` table (as configs/dqn-randomized.toml)"
    )]
    NothingRandomised,
}

/// What to run.
#[derive(Debug, Clone)]
pub struct GapSpec {
    /// The DQN trained on the simulation (and, on the physical model, from scratch).
    pub dqn: DqnConfig,
    /// The same with domain randomisation.
    pub randomized: DqnConfig,
    /// The physical model.
    pub physical: Task,
    pub seeds: SeedRange,
    pub threads: usize,
    /// Environment steps of fine-tuning (and of training from scratch) on the physical model.
    pub finetune_steps: u64,
    /// Fine-tuning's constant exploration rate.
    pub finetune_epsilon: f64,
    /// The LQR controller (designed on the simulation), if it takes part.
    pub controller: Option<PathBuf>,
    /// Greedy episodes per model and system, episode `i` from `reset(seed = eval_seed + i)`.
    pub episodes: usize,
    pub eval_seed: u64,
    /// Where the models go: `plain/`, `randomized/`, `fine-tuned/`, `scratch/`.
    pub out: PathBuf,
}

/// One arm's models on both systems.
#[derive(Debug, Clone, Serialize)]
pub struct Arm {
    pub arm: String,
    /// What the arm is, in a phrase.
    pub what: String,
    pub models: usize,
    /// Each model's mean return on the simulation and on the physical model, in seed order.
    pub simulation: Vec<f64>,
    pub physical: Vec<f64>,
    pub simulation_iqm: Option<Interval>,
    pub physical_iqm: Option<Interval>,
    /// Share of all physical evaluation episodes lasting to the step limit.
    pub physical_success: f64,
    /// Environment steps on the physical model, per model (fine-tuning and from scratch: to
    /// the first evaluation reaching the threshold there, or the budget).
    pub physical_steps: Vec<u64>,
    /// Of those, the runs that reached the threshold on the physical model.
    pub physical_solved: usize,
    /// Every model's evaluations on the physical model during training, `(env steps, mean)`
    /// (fine-tuning and from scratch).
    #[serde(skip)]
    pub curves: Vec<Vec<(u64, f64)>>,
    /// Models that could not be trained or loaded, with why.
    pub errors: Vec<String>,
}

/// A finished experiment.
#[derive(Debug, Clone, Serialize)]
pub struct GapReport {
    pub seeds: SeedRange,
    pub episodes: usize,
    pub eval_seed: u64,
    pub finetune_steps: u64,
    pub randomized: Vec<(String, [f64; 2])>,
    pub arms: Vec<Arm>,
    /// P(a fine-tuned model beats a plain one on the physical model), and the same for the
    /// randomised models, with 95% intervals.
    pub finetuned_beats_plain: Option<Interval>,
    pub randomized_beats_plain: Option<Interval>,
    pub wall_seconds: f64,
}

impl GapSpec {
    /// Checks what can be checked before anything trains.
    pub fn check(&self) -> Result<(), GapError> {
        if self.dqn.env.name() != "cartpole" {
            return Err(GapError::NotCartPole(self.dqn.env.name()));
        }
        if self.randomized.randomize.is_empty() {
            return Err(GapError::NothingRandomised);
        }
        self.dqn.validate().map_err(TrainError::from)?;
        self.randomized.validate().map_err(TrainError::from)?;
        self.finetune_config(PathBuf::new())
            .validate()
            .map_err(TrainError::from)?;
        if let Some(c) = &self.controller {
            load_model(c)?;
        }
        Ok(())
    }

    /// Fine-tuning from `weights`: the simulation's config on the physical model, for the
    /// fine-tuning budget, exploring at a constant rate.
    fn finetune_config(&self, weights: PathBuf) -> DqnConfig {
        DqnConfig {
            env: self.physical,
            total_timesteps: self.finetune_steps,
            learning_starts: self.dqn.learning_starts.min(self.finetune_steps / 4),
            exploration: Schedule::Linear {
                start: self.finetune_epsilon,
                end: self.finetune_epsilon,
                duration: 1,
            },
            init_weights: Some(weights),
            ..self.dqn.clone()
        }
    }

    /// Every model of an arm evaluated on both systems.
    fn evaluate(&self, arm: &str, what: &str, models: &[Result<PathBuf, NoModel>]) -> Arm {
        let mut out = Arm {
            arm: arm.into(),
            what: what.into(),
            models: 0,
            simulation: Vec::new(),
            physical: Vec::new(),
            simulation_iqm: None,
            physical_iqm: None,
            physical_success: f64::NAN,
            physical_steps: Vec::new(),
            physical_solved: 0,
            curves: Vec::new(),
            errors: Vec::new(),
        };
        let results = parallel_map(
            models,
            self.threads,
            |m| -> Result<(EvalSummary, EvalSummary), NoModel> {
                let path = m.clone()?;
                let mut model = load_model(&path).map_err(|e| NoModel::Unreadable {
                    path: path.clone(),
                    reason: e.to_string(),
                })?;
                let mut run = |task: &Task| {
                    eval::evaluate(
                        model.policy.as_mut(),
                        task,
                        &Disturbance::NONE,
                        self.episodes,
                        self.eval_seed,
                    )
                };
                let simulation = run(&self.dqn.env);
                Ok((simulation, run(&self.physical)))
            },
        );
        let mut physical = Vec::new();
        for r in results {
            match r {
                Ok((s, p)) => {
                    out.simulation.push(s.mean);
                    out.physical.push(p.mean);
                    physical.push(p);
                }
                Err(e) => out.errors.push(e.to_string()),
            }
        }
        out.models = out.physical.len();
        out.simulation_iqm = iqm_interval(&out.simulation);
        out.physical_iqm = iqm_interval(&out.physical);
        out.physical_success = EvalSummary::pooled(physical.iter()).share_reaching_limit;
        out
    }
}

/// Runs every arm and evaluates every model (checked first, [`GapSpec::check`]).
pub fn run(spec: &GapSpec, on_stage: &(dyn Fn(&str) + Sync)) -> Result<GapReport, GapError> {
    let start = std::time::Instant::now();
    spec.check()?;
    let seeds: Vec<u64> = spec.seeds.seeds().collect();
    let trained =
        |config: &DqnConfig, folder: &str| -> Result<Vec<Result<PathBuf, NoModel>>, GapError> {
            let dir = spec.out.join(folder);
            let options = SeedsOptions {
                threads: spec.threads,
                population: None,
                out: &dir,
                logs: Logs::NONE,
                stop: None,
            };
            let summary = train_seeds(config, spec.seeds, &options, &|_, _| {}, &|_| {})?;
            Ok(summary
                .rows
                .into_iter()
                .map(|r| match r.error {
                    Some(e) => Err(NoModel::Training {
                        seed: r.seed,
                        reason: e.to_string(),
                    }),
                    None => Ok(dir.join(format!("seed-{}", r.seed)).join("best")),
                })
                .collect())
        };
    on_stage("training on the simulation");
    let plain_models = trained(&spec.dqn, "plain")?;
    on_stage("training on the simulation with domain randomisation");
    let randomized_models = trained(&spec.randomized, "randomized")?;
    on_stage("fine-tuning on the physical model, and training there from scratch");
    let physical_run = |config: DqnConfig, dir: PathBuf, seed: u64| {
        dqn_train::train(
            &config,
            seed,
            &TrainOptions {
                out: Some(dir.clone()),
                stop: None,
                logs: Logs::NONE,
            },
            &mut |_| {},
        )
        .map(|r| (dir.join("best"), r))
        .map_err(|e| NoModel::Training {
            seed,
            reason: e.to_string(),
        })
    };
    let folder_for = |dir: &PathBuf, seed: u64| {
        crate::store::create_dir_all(dir).map_err(|e| NoModel::Training {
            seed,
            reason: e.to_string(),
        })
    };
    let finetuned = parallel_map(&seeds, spec.threads, |&seed| {
        let from = spec
            .out
            .join("plain")
            .join(format!("seed-{seed}"))
            .join("best");
        let dir = spec.out.join("fine-tuned").join(format!("seed-{seed}"));
        folder_for(&dir, seed)?;
        physical_run(spec.finetune_config(from), dir, seed)
    });
    let scratch_config = DqnConfig {
        env: spec.physical,
        total_timesteps: spec.finetune_steps,
        ..spec.dqn.clone()
    };
    let scratch = parallel_map(&seeds, spec.threads, |&seed| {
        let dir = spec.out.join("scratch").join(format!("seed-{seed}"));
        folder_for(&dir, seed)?;
        physical_run(scratch_config.clone(), dir, seed)
    });
    on_stage("evaluating every model on both systems");
    let mut arms = vec![
        spec.evaluate("plain", "trained on the simulation", &plain_models),
        spec.evaluate(
            "randomized",
            "trained on the simulation with domain randomisation",
            &randomized_models,
        ),
    ];
    for (arm, what, runs) in [
        (
            "fine-tuned",
            format!(
                "the plain models fine-tuned on the physical model for {} steps",
                spec.finetune_steps
            ),
            finetuned,
        ),
        (
            "scratch",
            format!(
                "trained on the physical model from scratch for {} steps",
                spec.finetune_steps
            ),
            scratch,
        ),
    ] {
        let models: Vec<Result<PathBuf, NoModel>> = runs
            .iter()
            .map(|r| r.as_ref().map(|(p, _)| p.clone()).map_err(Clone::clone))
            .collect();
        let mut a = spec.evaluate(arm, &what, &models);
        for (_, r) in runs.iter().flatten() {
            a.physical_steps.push(
                r.solved_at
                    .as_ref()
                    .map_or(spec.finetune_steps, |e| e.env_steps),
            );
            a.physical_solved += usize::from(r.solved);
            a.curves.push(
                r.evaluations
                    .iter()
                    .map(|e| (e.env_steps, e.mean))
                    .collect(),
            );
        }
        arms.push(a);
    }
    if let Some(c) = &spec.controller {
        arms.push(spec.evaluate(
            "LQR",
            "the LQR controller designed on the simulation",
            &[Ok(c.clone())],
        ));
    }
    let physical = |name: &str| {
        arms.iter()
            .find(|a| a.arm == name)
            .map(|a| a.physical.clone())
            .unwrap_or_default()
    };
    Ok(GapReport {
        seeds: spec.seeds,
        episodes: spec.episodes,
        eval_seed: spec.eval_seed,
        finetune_steps: spec.finetune_steps,
        randomized: spec
            .randomized
            .randomize
            .iter()
            .map(|(k, v)| (k.clone(), *v))
            .collect(),
        finetuned_beats_plain: improvement_interval(&physical("fine-tuned"), &physical("plain")),
        randomized_beats_plain: improvement_interval(&physical("randomized"), &physical("plain")),
        arms,
        wall_seconds: start.elapsed().as_secs_f64(),
    })
}
