//! The rig log: what a rig reported and what it was commanded, one row per control step, as
//! `cartpole rig` writes it, `cartpole identify --simulate` makes it and `cartpole identify`
//! reads it.
//!
//! A text file (CSV with `#` header lines):
//!
//! ```text
//! # cartpole-rl rig log, version 1
//! # tau 0.02
//! # x_resolution 9.7409091e-6
//! # theta_resolution 1.5339808e-3
//! t,command,x_counts,theta_counts
//! 0.000000,1.250000,0,2048
//! 0.020000,-0.500000,3,2047
//! ```
//!
//! `tau` is the control period (s) and the resolutions the encoders' metres and radians per
//! count. Each row is one sample: `t` the rig's timestamp (s), `x_counts` and `theta_counts` the
//! encoders' counts at that instant (the cart from the track's centre, positive to the right;
//! the pole from upright, positive as the model's angle, so hanging down is half a revolution),
//! and `command` the armature voltage (V) the controller answered that sample with, applied by
//! the rig from the next sample on. Rows a period apart form one stretch; a longer gap (a lost
//! sample) starts another.

use std::io::Write;
use std::path::{Path, PathBuf};

/// The first line of every log.
pub const MAGIC: &str = "# cartpole-rl rig log, version 1";

/// A model's encoder resolution as a log records it: exact readings (resolution 0) are logged
/// in counts of a micrometre or a microradian.
pub fn resolution_of(resolution: f64) -> f64 {
    if resolution > 0.0 { resolution } else { 1e-6 }
}

/// A reading in counts of `resolution` ([`resolution_of`]).
pub fn counts(value: f64, resolution: f64) -> i64 {
    (value / resolution_of(resolution)).round() as i64
}

/// One sample and its command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    pub t: f64,
    pub command: f64,
    pub x_counts: i64,
    pub theta_counts: i64,
}

/// A whole log.
#[derive(Debug, Clone, PartialEq)]
pub struct Log {
    /// The control period (s).
    pub tau: f64,
    /// Metres per count of the cart's encoder.
    pub x_resolution: f64,
    /// Radians per count of the pole's encoder.
    pub theta_resolution: f64,
    pub rows: Vec<Row>,
}

#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("cannot read the log '{path}': {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("'{path}' is not a rig log: its first line must be '{MAGIC}'")]
    NotALog { path: PathBuf },
    #[error("'{path}', line {line}: {reason}")]
    Line {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    #[error("'{path}' lacks the header line '# {key} VALUE' ({what})")]
    MissingHeader {
        path: PathBuf,
        key: &'static str,
        what: &'static str,
    },
    #[error("'{path}' has no samples")]
    Empty { path: PathBuf },
    #[error(transparent)]
    Write(#[from] crate::store::WriteError),
}

impl Log {
    /// An empty log of a rig with this period and these encoders.
    pub fn new(tau: f64, x_resolution: f64, theta_resolution: f64) -> Log {
        Log {
            tau,
            x_resolution,
            theta_resolution,
            rows: Vec::new(),
        }
    }

    /// The log as its file's text.
    pub fn to_text(&self) -> String {
        let mut out = Vec::new();
        writeln!(out, "{MAGIC}").unwrap();
        writeln!(out, "# tau {:e}", self.tau).unwrap();
        writeln!(out, "# x_resolution {:e}", self.x_resolution).unwrap();
        writeln!(out, "# theta_resolution {:e}", self.theta_resolution).unwrap();
        writeln!(out, "t,command,x_counts,theta_counts").unwrap();
        for r in &self.rows {
            writeln!(
                out,
                "{:.6},{:.6},{},{}",
                r.t, r.command, r.x_counts, r.theta_counts
            )
            .unwrap();
        }
        String::from_utf8(out).expect("the log is ASCII")
    }

    /// Writes the log to `path` whole or not at all.
    pub fn save(&self, path: &Path) -> Result<(), LogError> {
        crate::store::write_atomic(path, self.to_text().as_bytes())?;
        Ok(())
    }

    pub fn load(path: &Path) -> Result<Log, LogError> {
        let text = std::fs::read_to_string(path).map_err(|source| LogError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Log::parse(&text, path)
    }

    /// Reads a log's text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Log, LogError> {
        let mut lines = text.lines().enumerate();
        if lines.next().map(|(_, l)| l.trim_end()) != Some(MAGIC) {
            return Err(LogError::NotALog {
                path: path.to_path_buf(),
            });
        }
        let bad = |line: usize, reason: String| LogError::Line {
            path: path.to_path_buf(),
            line: line + 1,
            reason,
        };
        let (mut tau, mut x_res, mut theta_res) = (None, None, None);
        let mut rows = Vec::new();
        let mut columns = false;
        for (i, line) in lines {
            let line = line.trim();
            if line.is_empty() {
                continue;
            }
            if let Some(header) = line.strip_prefix('#') {
                let mut words = header.split_whitespace();
                let (Some(key), Some(value), None) = (words.next(), words.next(), words.next())
                else {
                    continue;
                };
                let slot = match key {
                    "tau" => &mut tau,
                    "x_resolution" => &mut x_res,
                    "theta_resolution" => &mut theta_res,
                    _ => continue,
                };
                let v: f64 = value
                    .parse()
                    .ok()
                    .filter(|v: &f64| v.is_finite() && *v > 0.0)
                    .ok_or_else(|| {
                        bad(i, format!("{key} must be a positive number, not '{value}'"))
                    })?;
                *slot = Some(v);
                continue;
            }
            if !columns {
                if line != "t,command,x_counts,theta_counts" {
                    return Err(bad(
                        i,
                        format!(
                            "expected the column line 't,command,x_counts,theta_counts', found '{line}'"
                        ),
                    ));
                }
                columns = true;
                continue;
            }
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            let [t, command, x, theta] = fields[..] else {
                return Err(bad(
                    i,
                    format!(
                        "a row has 4 fields (t,command,x_counts,theta_counts), this one {}",
                        fields.len()
                    ),
                ));
            };
            let number = |name: &str, v: &str| {
                v.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| bad(i, format!("{name} must be a finite number, not '{v}'")))
            };
            let count = |name: &str, v: &str| {
                v.parse::<i64>().map_err(|_| {
                    bad(
                        i,
                        format!("{name} must be a whole number of counts, not '{v}'"),
                    )
                })
            };
            let row = Row {
                t: number("t", t)?,
                command: number("command", command)?,
                x_counts: count("x_counts", x)?,
                theta_counts: count("theta_counts", theta)?,
            };
            if let Some(prev) = rows.last().map(|r: &Row| r.t)
                && row.t <= prev
            {
                return Err(bad(
                    i,
                    format!("t goes back or stands still ({} after {prev})", row.t),
                ));
            }
            rows.push(row);
        }
        let need = |v: Option<f64>, key: &'static str, what: &'static str| {
            v.ok_or_else(|| LogError::MissingHeader {
                path: path.to_path_buf(),
                key,
                what,
            })
        };
        let log = Log {
            tau: need(tau, "tau", "the control period in seconds")?,
            x_resolution: need(
                x_res,
                "x_resolution",
                "metres per count of the cart's encoder",
            )?,
            theta_resolution: need(
                theta_res,
                "theta_resolution",
                "radians per count of the pole's encoder",
            )?,
            rows,
        };
        if log.rows.is_empty() {
            return Err(LogError::Empty {
                path: path.to_path_buf(),
            });
        }
        Ok(log)
    }

    /// The index ranges of rows a period apart: a gap longer than one and a half periods (a lost
    /// sample) ends a stretch.
    pub fn stretches(&self) -> Vec<std::ops::Range<usize>> {
        let mut out = Vec::new();
        let mut start = 0;
        for i in 1..=self.rows.len() {
            if i == self.rows.len() || self.rows[i].t - self.rows[i - 1].t > 1.5 * self.tau {
                out.push(start..i);
                start = i;
            }
        }
        out
    }

    /// The cart's measured position (m) at row `i`.
    pub fn x(&self, i: usize) -> f64 {
        self.rows[i].x_counts as f64 * self.x_resolution
    }

    /// The pole's measured angle (rad) at row `i`.
    pub fn theta(&self, i: usize) -> f64 {
        self.rows[i].theta_counts as f64 * self.theta_resolution
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_log_reads_back_what_was_written_and_splits_at_gaps() {
        let mut log = Log::new(0.02, 1e-5, 1.5e-3);
        for (i, t) in [0.0, 0.02, 0.04, 0.10, 0.12].into_iter().enumerate() {
            log.rows.push(Row {
                t,
                command: i as f64 - 2.5,
                x_counts: i as i64 * 3,
                theta_counts: 2048 - i as i64,
            });
        }
        let back = Log::parse(&log.to_text(), Path::new("l.csv")).unwrap();
        assert_eq!(back, log);
        assert_eq!(back.stretches(), vec![0..3, 3..5]);
    }

    #[test]
    fn bad_logs_are_refused_by_line() {
        let p = Path::new("l.csv");
        let head = format!("{MAGIC}\n# tau 0.02\n# x_resolution 1e-5\n# theta_resolution 1e-3\n");
        let cases = [
            ("t,command\n".to_string(), "not a rig log"),
            (
                format!("{head}t,command,x_counts,theta_counts\n0,1,2\n"),
                "line 6: a row has 4 fields",
            ),
            (
                format!("{head}t,command,x_counts,theta_counts\n0,1,2.5,3\n"),
                "x_counts must be a whole number",
            ),
            (
                format!("{head}t,command,x_counts,theta_counts\n0,nan,2,3\n"),
                "command must be a finite",
            ),
            (
                format!("{head}t,command,x_counts,theta_counts\n0,1,2,3\n0,1,2,3\n"),
                "t goes back",
            ),
            (
                format!("{head}t,command,x_counts,theta_counts\n"),
                "has no samples",
            ),
            (
                format!("{MAGIC}\n# tau 0.02\nt,command,x_counts,theta_counts\n0,1,2,3\n"),
                "x_resolution",
            ),
            (
                format!("{MAGIC}\n# tau -1\n"),
                "tau must be a positive number",
            ),
        ];
        for (text, expected) in cases {
            let e = Log::parse(&text, p).unwrap_err().to_string();
            assert!(e.contains(expected), "{e:?} lacks {expected:?}");
        }
    }
}
