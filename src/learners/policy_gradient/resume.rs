//! Resuming a policy-gradient run from its `last/` checkpoint, which every evaluation and a stop
//! write ([`super::train`]): both networks, both Adam states, the lanes, the generators and the
//! counters read back and trained on as a population of one, exactly as the run would have gone
//! on.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use burn::module::Module as _;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;

use super::config::PgConfig;
use super::members::{
    self as parts, LOG_STD_ADAM_FILE, LOG_STD_FILE, LogStd, Networks, POLICY_ADAM_FILE,
    POLICY_FILE, PROGRESS_FILE, PgError, PgReport, SavedSeed, Seed, VALUE_ADAM_FILE, VALUE_FILE,
    init_networks, log_std_head,
};
use super::train::run;
use crate::learners::dqn::checkpoint::{Role, TrainingConfig};
use crate::learners::dqn::error::ResumeError;
use crate::learners::dqn::replay::ReplayBuffer;
use crate::learners::dqn::resume::{Resumable, last_state};
use crate::learners::dqn::run_folder::{CONFIG_FILE, METRICS_FILE};
use crate::learners::logs::{Logs, RunLogs};
use crate::learners::population::Population;
use crate::learners::population::adam::PopulationAdam;
use crate::learners::population::network::QNetwork;
use crate::rng;
use crate::store::write_atomic;

/// A policy-gradient run's checkpoints.
const PG: Resumable = Resumable {
    command: "train-pg",
    learner: "a policy-gradient run",
    is_own: |c| matches!(c, TrainingConfig::PolicyGradient(_)),
    written: |c| match c {
        Some(TrainingConfig::PolicyGradient(c)) => format!(
            "at every evaluation (every {} environment steps)",
            c.eval_interval
        ),
        _ => "at every evaluation (every eval_interval environment steps)".to_string(),
    },
};

/// A saved run read back: its config (with the new budget), its seed and networks, and its
/// run folder.
struct SavedRun {
    config: PgConfig,
    member: Seed,
    nets: Networks,
    dir: PathBuf,
}

/// Checks, reading only, that the run in `dir` can be resumed with `total_timesteps`: what
/// [`resume`] would refuse, it refuses here before anything is written.
pub fn check(dir: &Path, total_timesteps: Option<u64>) -> Result<(), PgError> {
    saved_run(dir, total_timesteps).map(drop)
}

/// Resumes the run in `dir` (a `train-pg` output folder or its `last/`) from its `last/`
/// checkpoint, the run's folder going on with its metrics and the logs it has (and `logs`).
/// `total_timesteps`, if given, is the run's new environment-step budget, which must exceed the
/// steps done; everything else continues as saved, so a run stopped and resumed ends exactly
/// where it would have ended unstopped.
pub fn resume(
    dir: &Path,
    total_timesteps: Option<u64>,
    logs: Logs,
    stop: Option<&AtomicBool>,
) -> Result<(PgConfig, PgReport), PgError> {
    let SavedRun {
        config,
        mut member,
        nets,
        dir,
    } = saved_run(dir, total_timesteps)?;
    let text = config.to_toml().expect("a valid config serialises");
    write_atomic(&dir.join(CONFIG_FILE), text.as_bytes())?;
    // The metrics of the updates the checkpoint had seen; later lines are trained again.
    let metrics = std::fs::read_to_string(dir.join(METRICS_FILE)).unwrap_or_default();
    member.metrics = metrics
        .lines()
        .take(member.report.updates as usize)
        .map(|l| format!("{l}\n"))
        .collect();
    write_atomic(&dir.join(METRICS_FILE), member.metrics.as_bytes())?;
    let logs = logs.with_those_in(&dir);
    if logs != Logs::NONE {
        let at = member.counters.env_steps;
        member.logs = Some(RunLogs::open_with(
            &dir,
            logs,
            Some((at, &[])),
            config.log_columns(),
        )?);
    }
    member.dir = Some(dir);
    let mut result = None;
    run(&config, vec![member], nets, stop, &mut |r| result = Some(r))?;
    let report = result
        .expect("the seed leaves before the population ends")
        .map_err(|(_, e)| e)?;
    Ok((config, report))
}

/// The saved run in `dir`, read and checked, writing nowhere.
fn saved_run(dir: &Path, total_timesteps: Option<u64>) -> Result<SavedRun, PgError> {
    let (last, meta, state) =
        last_state(dir, &PG).map_err(|(path, reason)| PgError::Resume { path, reason })?;
    let refuse = |reason: ResumeError| PgError::Resume {
        path: last.clone(),
        reason,
    };
    let TrainingConfig::PolicyGradient(mut config) = meta.config.clone() else {
        unreachable!("last_state reads only a policy-gradient run's checkpoints")
    };
    let done = meta.counters.env_steps;
    match total_timesteps {
        Some(budget) if budget <= done => {
            return Err(refuse(ResumeError::BudgetNotLarger { budget, done }));
        }
        Some(budget) => config.total_timesteps = budget,
        None if done >= config.total_timesteps => {
            return Err(refuse(ResumeError::Finished(done)));
        }
        None => {}
    }
    config.validate()?;
    let read = |file: &'static str| {
        std::fs::read(state.join(file)).map_err(|source| refuse(ResumeError::Read { file, source }))
    };
    let damaged = |file: &'static str| {
        let refuse = &refuse;
        move |e: String| refuse(ResumeError::Damaged { file, reason: e })
    };
    let saved: SavedSeed = serde_json::from_slice(&read(PROGRESS_FILE)?)
        .map_err(|e| damaged(PROGRESS_FILE)(e.to_string()))?;
    if saved.counters != meta.counters {
        return Err(refuse(ResumeError::CountersDisagree));
    }
    if saved.env.task() != config.env {
        return Err(refuse(ResumeError::TaskMismatch));
    }
    if saved.env.len() != config.n_envs || saved.starts.len() != config.n_envs {
        return Err(damaged(PROGRESS_FILE)(format!(
            "it holds {} lanes where the config has n_envs = {}",
            saved.env.len(),
            config.n_envs
        )));
    }
    if let Some(solved) = saved.solved_at.as_ref().filter(|_| config.stop_when_solved) {
        return Err(refuse(ResumeError::AlreadySolved(solved.env_steps)));
    }
    let plain = crate::learners::dqn::config::Backend::Flex.device();
    let device = plain.clone().autodiff();
    let (policy, values) = init_networks(&config, &mut rng::seeded(0), &device);
    let load = |skeleton: QNetwork, file: &'static str| -> Result<QNetwork, PgError> {
        let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(read(file)?))
            .map_err(|e| damaged(file)(e.to_string()))?;
        skeleton
            .try_load_record(record)
            .map_err(|e| damaged(file)(e.to_string()))
    };
    let actor = policy.clone();
    let policy = Population::stack(&[load(policy, POLICY_FILE)?], &device);
    // A SAC seed's second critic is a file of its own.
    let value_files = [
        (VALUE_FILE, VALUE_ADAM_FILE, parts::TARGET_FILE),
        (
            parts::CRITIC_2_FILE,
            parts::CRITIC_2_ADAM_FILE,
            parts::TARGET_2_FILE,
        ),
    ];
    let mut critics = Vec::new();
    for (skeleton, (file, _, _)) in values.iter().zip(value_files) {
        critics.push(load(skeleton.clone(), file)?);
    }
    let value = Population::stack(&critics, &device);
    let epsilon = config.adam_epsilon as f32;
    let adam =
        |files: &[&'static str], population: &Population| -> Result<PopulationAdam, PgError> {
            let records = files
                .iter()
                .map(|&file| read(file).map(Bytes::from_bytes_vec))
                .collect::<Result<Vec<_>, _>>()?;
            PopulationAdam::from_seed_records(epsilon, records, population)
                .map_err(|e| damaged(files[0])(e.to_string()))
        };
    let log_std = if config.gaussian() {
        let heads = Population::stack(&[load(log_std_head(0.0, &device), LOG_STD_FILE)?], &device);
        Some(LogStd {
            adam: adam(&[LOG_STD_ADAM_FILE], &heads)?,
            heads,
        })
    } else {
        None
    };
    let value_adam_files: Vec<&'static str> =
        value_files[..critics.len()].iter().map(|f| f.1).collect();
    let mut replay = None;
    let off_policy = if config.is_off_policy() {
        let mut targets = Vec::new();
        for (skeleton, (_, _, file)) in values.iter().zip(value_files) {
            targets.push(load(skeleton.clone(), file)?);
        }
        let log_ent_coef = if config.is_sac() {
            let heads = Population::stack(
                &[load(log_std_head(0.0, &device), parts::ENT_COEF_FILE)?],
                &device,
            );
            Some(LogStd {
                adam: adam(&[parts::ENT_COEF_ADAM_FILE], &heads)?,
                heads,
            })
        } else {
            None
        };
        let target_actor = if config.is_sac() {
            None
        } else {
            Some(Population::stack(
                &[load(actor, parts::TARGET_ACTOR_FILE)?],
                &plain,
            ))
        };
        let expected = parts::replay_of(&config);
        let buffer = ReplayBuffer::read_from(
            &mut read(parts::REPLAY_FILE)?.as_slice(),
            expected.capacity(),
            expected.width(),
        )
        .map_err(|e| damaged(parts::REPLAY_FILE)(e.to_string()))?;
        if !buffer.is_continuous() {
            return Err(damaged(parts::REPLAY_FILE)(
                "it holds discrete actions, and this method's are continuous".to_string(),
            ));
        }
        replay = Some(buffer);
        Some(parts::OffPolicyParts {
            target: Population::stack(&targets, &plain),
            target_actor,
            log_ent_coef,
        })
    } else {
        None
    };
    let nets = Networks {
        policy_adam: adam(&[POLICY_ADAM_FILE], &policy)?,
        value_adam: adam(&value_adam_files, &value)?,
        policy,
        value,
        log_std,
        off_policy,
        plain,
        device,
    };
    let report = PgReport {
        seed: saved.seed,
        method: config.method.name(),
        updates: saved.updates,
        counters: saved.counters,
        wall_seconds: saved.wall_seconds,
        solved: saved.solved_at.is_some(),
        solved_at: saved.solved_at,
        best: saved.best,
        evaluations: saved.evaluations,
        interrupted: false,
        best_network: None,
    };
    let mut member = Seed::new(
        &config,
        saved.rng,
        saved.env,
        saved.starts,
        report,
        None,
        saved.wall_seconds,
    );
    member.next_eval = saved.next_eval;
    member.recent = VecDeque::from(saved.recent);
    member.replay = replay;
    member.window = saved.window.unwrap_or_default();
    // The run's folder: `dir`, or the folder `dir` is the `last/` of.
    let dir = if last == dir.join(Role::Last.folder()) {
        dir.to_path_buf()
    } else {
        last.parent()
            .map_or_else(|| dir.to_path_buf(), Path::to_path_buf)
    };
    Ok(SavedRun {
        config,
        member,
        nets,
        dir,
    })
}
