//! Robustness sweeps: the share of greedy episodes that reach the step limit as one disturbance
//! grows, for each model given.

use serde::Serialize;

use crate::eval;
use crate::eval::disturb::{Disturbance, DisturbanceError, PhysicsChange};
use crate::learners::LoadedModel;
use crate::stats::Quartiles;
use crate::stats::aggregate::{Interval, iqm_interval};
use crate::tasks::Task;

/// What a robustness sweep varies.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Factor {
    /// Push magnitude (in the task's unit), at the base push probability (0.05 if none is given).
    PushForce,
    /// Push probability per step, at the base push force (if none is given, one action's worth:
    /// half the task's typical push, 10 N on CartPole).
    PushProbability,
    /// Observation noise as a multiple of the task's reference scale.
    ObsNoiseScale,
    /// One of the task's parameters, by its reference name (`length`, `masspole`,
    /// `torque_noise_max`, `link_mass_2`, `gravity`, ...).
    Param(String),
}

impl Factor {
    /// The disturbances that are not parameters.
    pub const DISTURBANCES: [&'static str; 3] =
        ["push-force", "push-probability", "obs-noise-scale"];

    /// The name used on the command line.
    pub fn name(&self) -> String {
        match self {
            Factor::PushForce => "push-force".into(),
            Factor::PushProbability => "push-probability".into(),
            Factor::ObsNoiseScale => "obs-noise-scale".into(),
            Factor::Param(p) => p.clone(),
        }
    }

    /// An axis label with the unit.
    pub fn label(&self) -> String {
        match self {
            Factor::PushForce => "push force (N)".into(),
            Factor::PushProbability => "push probability per step".into(),
            Factor::ObsNoiseScale => "observation noise (x reference scale)".into(),
            Factor::Param(p) => match p.as_str() {
                "length" => "pole half-length (m)".into(),
                "masspole" => "pole mass (kg)".into(),
                "masscart" => "cart mass (kg)".into(),
                "force_mag" => "action force (N)".into(),
                "torque_noise_max" => "torque noise, max (N m)".into(),
                other => format!("parameter {other}"),
            },
        }
    }

    /// The setting at `level` of this factor, the rest as in `base`; checked.
    pub fn apply(&self, level: f64, base: &Setting) -> Result<Setting, DisturbanceError> {
        let mut s = base.clone();
        match self {
            Factor::PushForce => {
                s.disturbance.push_force = level;
                if s.disturbance.push_probability == 0.0 {
                    s.disturbance.push_probability = DEFAULT_PUSH_PROBABILITY;
                }
            }
            Factor::PushProbability => {
                s.disturbance.push_probability = level;
                if s.disturbance.push_force == 0.0 {
                    s.disturbance.push_force = s.task.push().typical / 2.0;
                }
            }
            Factor::ObsNoiseScale => {
                s.disturbance.obs_noise_std = Disturbance::scaled_noise(&s.task, level)?
            }
            Factor::Param(name) => s.task = PhysicsChange::one(name, level).apply(&s.task)?,
        }
        s.disturbance.validate(&s.task)?;
        Ok(s)
    }
}

/// The push probability a push-force sweep uses when none is given.
pub const DEFAULT_PUSH_PROBABILITY: f64 = 0.05;

/// An empty `--vary`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("name what to vary: one of {} or a parameter of the task", Factor::DISTURBANCES.join(", "))]
pub struct NoFactor;

impl std::str::FromStr for Factor {
    type Err = NoFactor;
    /// A disturbance name, or a task parameter (hyphens read as underscores, so `force-mag` is
    /// `force_mag`; `torque-noise` is Acrobot's `torque_noise_max`). Whether the parameter exists
    /// is checked against each model's task.
    fn from_str(s: &str) -> Result<Factor, NoFactor> {
        Ok(match s {
            "push-force" => Factor::PushForce,
            "push-probability" => Factor::PushProbability,
            "obs-noise-scale" => Factor::ObsNoiseScale,
            "torque-noise" => Factor::Param("torque_noise_max".into()),
            "" => return Err(NoFactor),
            other => Factor::Param(other.replace('-', "_")),
        })
    }
}

/// The task (with its physics) and the disturbance of an evaluation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Setting {
    pub task: Task,
    pub disturbance: Disturbance,
}

/// One model's results at one level.
#[derive(Debug, Clone, Serialize)]
pub struct Point {
    pub level: f64,
    /// Share of episodes that succeeded by the task's measure (CartPole: reaching the step
    /// limit).
    pub success: f64,
    pub mean: f64,
    pub std: f64,
}

/// One model's curve.
#[derive(Debug, Clone, Serialize)]
pub struct Curve {
    pub label: String,
    pub points: Vec<Point>,
}

/// A finished robustness sweep.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub factor: Factor,
    pub episodes: usize,
    pub seed: u64,
    pub base_disturbance: Disturbance,
    pub curves: Vec<Curve>,
    /// With several models, each level's spread across them (empty for one model).
    pub across_models: Vec<AcrossModels>,
}

/// The models' mean returns at one level: their median and quartiles, and their IQM with its
/// 95% interval.
#[derive(Debug, Clone, Serialize)]
pub struct AcrossModels {
    pub level: f64,
    pub mean_return: Option<Quartiles>,
    pub mean_return_iqm: Option<Interval>,
}

/// Evaluates every model at every level of `factor`, each on its own training physics changed
/// by `physics`, with `disturbance` as the base. Every setting is checked before any runs.
pub fn run(
    models: &mut [(String, LoadedModel)],
    factor: Factor,
    levels: &[f64],
    disturbance: Disturbance,
    physics: PhysicsChange,
    episodes: usize,
    seed: u64,
) -> Result<Report, DisturbanceError> {
    let mut settings = Vec::new();
    for (_, model) in models.iter() {
        let base = Setting {
            task: physics.apply(&model.task)?,
            disturbance: disturbance.clone(),
        };
        let row: Result<Vec<Setting>, _> = levels.iter().map(|&l| factor.apply(l, &base)).collect();
        settings.push(row?);
    }
    let curves: Vec<Curve> = models
        .iter_mut()
        .zip(settings)
        .map(|((label, model), row)| Curve {
            label: label.clone(),
            points: levels
                .iter()
                .zip(row)
                .map(|(&level, s)| {
                    let e = eval::evaluate(
                        model.policy.as_mut(),
                        &s.task,
                        &s.disturbance,
                        episodes,
                        seed,
                    );
                    Point {
                        level,
                        success: e.share_succeeded,
                        mean: e.mean,
                        std: e.std,
                    }
                })
                .collect(),
        })
        .collect();
    let across_models = if curves.len() < 2 {
        Vec::new()
    } else {
        levels
            .iter()
            .enumerate()
            .map(|(i, &level)| {
                let means: Vec<f64> = curves.iter().map(|c: &Curve| c.points[i].mean).collect();
                AcrossModels {
                    level,
                    mean_return: Quartiles::of(&means),
                    mean_return_iqm: iqm_interval(&means),
                }
            })
            .collect()
    };
    Ok(Report {
        factor,
        episodes,
        seed,
        base_disturbance: disturbance,
        curves,
        across_models,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base() -> Setting {
        Setting {
            task: Task::default(),
            disturbance: Disturbance::NONE,
        }
    }

    #[test]
    fn factors_parse_by_name() {
        for f in [
            Factor::PushForce,
            Factor::PushProbability,
            Factor::ObsNoiseScale,
        ] {
            assert_eq!(f.name().parse::<Factor>().unwrap(), f);
        }
        assert_eq!(
            "force-mag".parse::<Factor>().unwrap(),
            Factor::Param("force_mag".into())
        );
        assert_eq!(
            "torque-noise".parse::<Factor>().unwrap(),
            Factor::Param("torque_noise_max".into())
        );
    }

    #[test]
    fn levels_set_one_thing_and_nonsense_is_refused() {
        let s = Factor::PushForce.apply(20.0, &base()).unwrap();
        assert_eq!(s.disturbance.push_force, 20.0);
        assert_eq!(s.disturbance.push_probability, DEFAULT_PUSH_PROBABILITY);
        let s = Factor::Param("masspole".into())
            .apply(0.5, &base())
            .unwrap();
        let Task::CartPole(p) = s.task else {
            panic!("still CartPole")
        };
        assert_eq!(p.masspole, 0.5);
        assert_eq!(s.disturbance, Disturbance::NONE);
        assert!(Factor::PushProbability.apply(1.2, &base()).is_err());
        assert!(Factor::ObsNoiseScale.apply(-0.1, &base()).is_err());
        assert!(Factor::Param("length".into()).apply(0.0, &base()).is_err());
        assert!(
            Factor::Param("masscart".into())
                .apply(-1.0, &base())
                .is_err()
        );
        let err = Factor::Param("gravityy".into())
            .apply(1.0, &base())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("no parameter `gravityy`") && err.contains("masspole"),
            "{err}"
        );
        let car = Setting {
            task: Task::named("mountain-car").unwrap(),
            disturbance: Disturbance::NONE,
        };
        assert!(Factor::PushForce.apply(-5.0, &car).is_err());
        // Every task takes pushes, in its own unit.
        assert!(Factor::PushForce.apply(5.0, &car).is_ok());
    }
}
