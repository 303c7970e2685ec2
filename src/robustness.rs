//! Robustness sweeps: the share of greedy episodes that reach the step limit as one disturbance
//! grows, for each model given.

use serde::Serialize;

use crate::checkpoint::LoadedModel;
use crate::disturb::{Disturbance, DisturbanceError, PhysicsChange};
use crate::env::Params;
use crate::eval;

/// What a robustness sweep varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Factor {
    /// Push magnitude (N), at the base push probability (0.05 if none is given).
    PushForce,
    /// Push probability per step, at the base push force (10 N if none is given).
    PushProbability,
    /// Observation noise as a multiple of [`crate::disturb::OBS_NOISE_REFERENCE`].
    ObsNoiseScale,
    /// Half the pole's length (m).
    Length,
    /// Pole mass (kg).
    Masspole,
    /// Cart mass (kg).
    Masscart,
    /// Force of one action (N).
    ForceMag,
}

impl Factor {
    pub const ALL: [Factor; 7] = [
        Factor::PushForce,
        Factor::PushProbability,
        Factor::ObsNoiseScale,
        Factor::Length,
        Factor::Masspole,
        Factor::Masscart,
        Factor::ForceMag,
    ];

    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Factor::PushForce => "push-force",
            Factor::PushProbability => "push-probability",
            Factor::ObsNoiseScale => "obs-noise-scale",
            Factor::Length => "length",
            Factor::Masspole => "masspole",
            Factor::Masscart => "masscart",
            Factor::ForceMag => "force-mag",
        }
    }

    /// An axis label with the unit.
    pub fn label(self) -> &'static str {
        match self {
            Factor::PushForce => "push force (N)",
            Factor::PushProbability => "push probability per step",
            Factor::ObsNoiseScale => "observation noise (x reference scale)",
            Factor::Length => "pole half-length (m)",
            Factor::Masspole => "pole mass (kg)",
            Factor::Masscart => "cart mass (kg)",
            Factor::ForceMag => "action force (N)",
        }
    }

    /// The setting at `level` of this factor, the rest as in `base`; checked.
    pub fn apply(self, level: f64, base: &Setting) -> Result<Setting, DisturbanceError> {
        let mut s = *base;
        let mut physics = PhysicsChange::default();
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
                    s.disturbance.push_force = DEFAULT_PUSH_FORCE;
                }
            }
            Factor::ObsNoiseScale => {
                s.disturbance.obs_noise_std = Disturbance::scaled_noise(level)?
            }
            Factor::Length => physics.length = Some(level),
            Factor::Masspole => physics.masspole = Some(level),
            Factor::Masscart => physics.masscart = Some(level),
            Factor::ForceMag => physics.force_mag = Some(level),
        }
        s.params = physics.apply(s.params)?;
        s.disturbance.validate()?;
        Ok(s)
    }
}

/// The push probability a push-force sweep uses when none is given.
pub const DEFAULT_PUSH_PROBABILITY: f64 = 0.05;
/// The push force a push-probability sweep uses when none is given.
pub const DEFAULT_PUSH_FORCE: f64 = 10.0;

impl std::str::FromStr for Factor {
    type Err = String;
    fn from_str(s: &str) -> Result<Factor, String> {
        Factor::ALL
            .into_iter()
            .find(|f| f.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Factor::ALL.iter().map(|f| f.name()).collect();
                format!(
                    "unknown disturbance '{s}'; choose one of: {}",
                    names.join(", ")
                )
            })
    }
}

/// The physics and disturbance of an evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Setting {
    pub params: Params,
    pub disturbance: Disturbance,
}

/// One model's results at one level.
#[derive(Debug, Clone, Serialize)]
pub struct Point {
    pub level: f64,
    /// Share of episodes reaching the step limit.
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
            params: physics.apply(model.params)?,
            disturbance,
        };
        let row: Result<Vec<Setting>, _> = levels.iter().map(|&l| factor.apply(l, &base)).collect();
        settings.push(row?);
    }
    let curves = models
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
                        s.params,
                        &s.disturbance,
                        episodes,
                        seed,
                    );
                    Point {
                        level,
                        success: e.share_reaching_limit,
                        mean: e.mean,
                        std: e.std,
                    }
                })
                .collect(),
        })
        .collect();
    Ok(Report {
        factor,
        episodes,
        seed,
        base_disturbance: disturbance,
        curves,
    })
}

impl Report {
    /// Levels down, models across: share reaching the limit and mean length.
    pub fn markdown(&self) -> String {
        let mut out = format!(
            "{} greedy episodes per level from seed {}; success = share of episodes reaching the step limit\n\n| {} |",
            self.episodes,
            self.seed,
            self.factor.label()
        );
        let mut rule = String::from("|---:|");
        for c in &self.curves {
            out.push_str(&format!(" {} success | {} mean length |", c.label, c.label));
            rule.push_str("---:|---:|");
        }
        out.push('\n');
        out.push_str(&rule);
        out.push('\n');
        let levels = self.curves.first().map_or(0, |c| c.points.len());
        for i in 0..levels {
            out.push_str(&format!("| {} |", self.curves[0].points[i].level));
            for c in &self.curves {
                let p = &c.points[i];
                out.push_str(&format!(
                    " {:.0}% | {:.1} ± {:.1} |",
                    100.0 * p.success,
                    p.mean,
                    p.std
                ));
            }
            out.push('\n');
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base() -> Setting {
        Setting {
            params: Params::default(),
            disturbance: Disturbance::NONE,
        }
    }

    #[test]
    fn factors_parse_by_name_and_refuse_unknown_ones() {
        for f in Factor::ALL {
            assert_eq!(f.name().parse::<Factor>().unwrap(), f);
        }
        let err = "gravity".parse::<Factor>().unwrap_err();
        assert!(err.contains("push-force"), "{err}");
    }

    #[test]
    fn levels_set_one_thing_and_nonsense_is_refused() {
        let s = Factor::PushForce.apply(20.0, &base()).unwrap();
        assert_eq!(s.disturbance.push_force, 20.0);
        assert_eq!(s.disturbance.push_probability, DEFAULT_PUSH_PROBABILITY);
        let s = Factor::Masspole.apply(0.5, &base()).unwrap();
        assert_eq!(s.params.masspole, 0.5);
        assert_eq!(s.disturbance, Disturbance::NONE);
        assert!(Factor::PushProbability.apply(1.2, &base()).is_err());
        assert!(Factor::ObsNoiseScale.apply(-0.1, &base()).is_err());
        assert!(Factor::Length.apply(0.0, &base()).is_err());
        assert!(Factor::Masscart.apply(-1.0, &base()).is_err());
    }
}
