//! Decay schedules for learning and exploration rates, shared by both learners.

use serde::{Deserialize, Serialize};

/// A rate that changes with the episode or step index `t` (0-based).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Schedule {
    /// Always the same value.
    Constant { value: f64 },
    /// The report's schedule: `max(min, min(cap, 1 - log10((t + 1) / divisor)))`.
    Log10 { min: f64, cap: f64, divisor: f64 },
    /// `max(min, start * factor^t)`: the report's DQN epsilon decay with factor 0.995.
    Multiplicative { start: f64, factor: f64, min: f64 },
    /// From `start` to `end` linearly over `duration` indices, then `end`.
    Linear { start: f64, end: f64, duration: u64 },
}

/// A schedule whose values are not in the allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {problem}")]
pub struct ScheduleError {
    pub field: String,
    pub problem: String,
}

impl Schedule {
    /// The report's log10 schedule with divisor 25.
    pub fn report_log10(min: f64, cap: f64) -> Schedule {
        Schedule::Log10 {
            min,
            cap,
            divisor: 25.0,
        }
    }

    /// The value at index `t`.
    #[inline]
    pub fn value(&self, t: u64) -> f64 {
        match *self {
            Schedule::Constant { value } => value,
            Schedule::Log10 { min, cap, divisor } => {
                min.max(cap.min(1.0 - ((t as f64 + 1.0) / divisor).log10()))
            }
            Schedule::Multiplicative { start, factor, min } => {
                let exponent = i32::try_from(t).unwrap_or(i32::MAX);
                min.max(start * factor.powi(exponent))
            }
            Schedule::Linear {
                start,
                end,
                duration,
            } => {
                if duration == 0 || t >= duration {
                    end
                } else {
                    start + (end - start) * (t as f64 / duration as f64)
                }
            }
        }
    }

    /// Checks that every value the schedule can produce lies in `[0, 1]`; `field` names the
    /// schedule in the error.
    pub fn validate_unit(&self, field: &str) -> Result<(), ScheduleError> {
        let err = |problem: String| {
            Err(ScheduleError {
                field: field.to_string(),
                problem,
            })
        };
        let unit = |v: f64| v.is_finite() && (0.0..=1.0).contains(&v);
        match *self {
            Schedule::Constant { value } if !unit(value) => {
                err(format!("value {value} must be in [0, 1]"))
            }
            Schedule::Log10 { min, cap, divisor } => {
                if !unit(min) || !unit(cap) {
                    err(format!("min {min} and cap {cap} must be in [0, 1]"))
                } else if min > cap {
                    err(format!("min {min} is above cap {cap}"))
                } else if !(divisor.is_finite() && divisor > 0.0) {
                    err(format!("divisor {divisor} must be greater than 0"))
                } else {
                    Ok(())
                }
            }
            Schedule::Multiplicative { start, factor, min } => {
                if !unit(start) || !unit(min) {
                    err(format!("start {start} and min {min} must be in [0, 1]"))
                } else if !(factor.is_finite() && factor > 0.0 && factor <= 1.0) {
                    err(format!("factor {factor} must be in (0, 1]"))
                } else {
                    Ok(())
                }
            }
            Schedule::Linear { start, end, .. } if !unit(start) || !unit(end) => {
                err(format!("start {start} and end {end} must be in [0, 1]"))
            }
            _ => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log10_follows_the_report() {
        let lr = Schedule::report_log10(0.1, 0.5);
        let eps = Schedule::report_log10(0.01, 1.0);
        assert_eq!(lr.value(0), 0.5);
        assert_eq!(eps.value(0), 1.0);
        assert_eq!(eps.value(24), 1.0);
        // 1 - log10(100 / 25) = 1 - log10(4)
        assert_eq!(eps.value(99), 1.0 - 4f64.log10());
        assert_eq!(lr.value(1000), 0.1);
        assert_eq!(eps.value(1000), 0.01);
    }

    #[test]
    fn multiplicative_and_linear() {
        let m = Schedule::Multiplicative {
            start: 1.0,
            factor: 0.995,
            min: 0.01,
        };
        assert_eq!(m.value(0), 1.0);
        assert!((m.value(100) - 0.995f64.powi(100)).abs() < 1e-15);
        assert_eq!(m.value(100_000), 0.01);
        let l = Schedule::Linear {
            start: 1.0,
            end: 0.05,
            duration: 100,
        };
        assert_eq!(l.value(0), 1.0);
        assert!((l.value(50) - 0.525).abs() < 1e-12);
        assert_eq!(l.value(100), 0.05);
    }

    #[test]
    fn validation_names_the_field() {
        let bad = Schedule::Log10 {
            min: 0.6,
            cap: 0.5,
            divisor: 25.0,
        };
        let e = bad.validate_unit("learning_rate").unwrap_err();
        assert!(e.to_string().starts_with("learning_rate:"), "{e}");
        assert!(
            Schedule::Constant { value: 1.5 }
                .validate_unit("x")
                .is_err()
        );
    }
}
