//! The control loop against a rig: a saved cart-pole policy answering every sample with a
//! command, inside a safety envelope, logging every step in the identify format.
//!
//! The policy sees what it saw in training on `cartpole-physical`: positions from the counts,
//! velocities as their differences over one period (0 at the first sample). Its two actions
//! command `-voltage` and `+voltage`.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use serde::Serialize;

use super::emulator::quantiles_ms;
use super::log::{Log, Row};
use super::protocol::{FLAG_LATE, FLAG_WATCHDOG, Link, LinkError, Message, VERSION};
use crate::eval::Policy;

/// The envelope and the run's length.
#[derive(Debug, Clone, Copy)]
pub struct LoopOptions {
    /// Stop after this many samples answered (none: until stopped or out of the envelope).
    pub steps: Option<u64>,
    /// Stop when the cart is measured beyond this distance from the centre (m) ...
    pub x_limit: f64,
    /// ... or moving faster than this (m/s) ...
    pub velocity_limit: f64,
    /// ... or the pole is further than this from upright (rad).
    pub theta_limit: f64,
    /// The voltage of each action (none: the rig's limit).
    pub voltage: Option<f64>,
}

/// What a run did.
#[derive(Debug, Clone, Serialize)]
pub struct LoopReport {
    /// Samples answered.
    pub steps: u64,
    /// `steps` (the count asked for), `envelope`, `interrupted` or `rig` (the rig stopped
    /// sending).
    pub ended: &'static str,
    /// Why, in words.
    pub reason: String,
    /// The rig's period (s) and voltage per action (V).
    pub period: f64,
    pub voltage: f64,
    /// Samples the rig flagged as answered late or not at all (missed deadlines).
    pub missed_deadlines: u64,
    /// Samples that never arrived (gaps in the sample numbers).
    pub lost_samples: u64,
    /// Samples on which the rig's watchdog had the motor off.
    pub watchdog_samples: u64,
    /// From a sample's arrival to its answer's sending (ms): median, 99th percentile, worst.
    pub latency_ms: [f64; 3],
    /// The largest measured cart distance from the centre (m) and pole angle (rad).
    pub max_abs_x: f64,
    pub max_abs_theta: f64,
    /// Messages the rig refused, as it worded them (the first few).
    pub rig_errors: Vec<String>,
    #[serde(skip)]
    pub log: Log,
}

#[derive(Debug, thiserror::Error)]
pub enum LoopError {
    #[error(transparent)]
    Link(#[from] LinkError),
    #[error(
        "the rig at '{0}' did not answer HELLO within 3 s: is it running, and at this address?"
    )]
    NoAnswer(String),
    #[error("the rig refused the connection: {0}")]
    Refused(String),
    #[error("the rig speaks protocol version {0}; this build speaks version {VERSION}")]
    Version(u32),
    #[error("the rig's terms are unusable: {0}")]
    Terms(String),
    #[error("--voltage {asked} is beyond the rig's limit of {limit} V")]
    Voltage { asked: f64, limit: f64 },
}

/// Runs `policy` against the rig on `link` until the options' steps are done, the envelope is
/// left, `stop` is set or the rig falls silent; the motor is left off in every case.
pub fn run(
    link: &mut Link,
    address: &str,
    policy: &mut dyn Policy,
    options: &LoopOptions,
    stop: &AtomicBool,
) -> Result<LoopReport, LoopError> {
    let (period_us, x_res, theta_res, max_volts) = handshake(link, address)?;
    let period = period_us as f64 * 1e-6;
    let voltage = options.voltage.unwrap_or(max_volts);
    if voltage > max_volts {
        let _ = link.send(&Message::Stop);
        return Err(LoopError::Voltage {
            asked: voltage,
            limit: max_volts,
        });
    }
    let mut report = LoopReport {
        steps: 0,
        ended: "interrupted",
        reason: String::new(),
        period,
        voltage,
        missed_deadlines: 0,
        lost_samples: 0,
        watchdog_samples: 0,
        latency_ms: [0.0; 3],
        max_abs_x: 0.0,
        max_abs_theta: 0.0,
        rig_errors: Vec::new(),
        log: Log::new(period, x_res, theta_res),
    };
    let mut latencies = Vec::new();
    let mut previous: Option<(u64, f64, f64)> = None;
    let silence = Duration::from_secs_f64((10.0 * period).max(0.2));
    let mut last_heard = Instant::now();
    loop {
        if stop.load(Ordering::Relaxed) {
            report.ended = "interrupted";
            report.reason = "stopped by the user (Ctrl-C)".to_string();
            break;
        }
        let Some(line) = link.receive(Duration::from_millis(20))? else {
            if last_heard.elapsed() > silence {
                report.ended = "rig";
                report.reason = format!(
                    "the rig sent nothing for {:.0} ms",
                    silence.as_secs_f64() * 1e3
                );
                break;
            }
            continue;
        };
        let arrived = Instant::now();
        last_heard = arrived;
        let (seq, t_us, xc, tc, flags) = match Message::parse(&line) {
            Ok(Message::Sample {
                seq,
                t_us,
                x_counts,
                theta_counts,
                flags,
            }) => (seq, t_us, x_counts, theta_counts, flags),
            Ok(Message::Err(text)) => {
                if report.rig_errors.len() < 10 {
                    report.rig_errors.push(text);
                }
                continue;
            }
            _ => continue,
        };
        if previous.is_some_and(|(s, _, _)| seq <= s) {
            continue; // a stale or repeated sample
        }
        if flags & FLAG_LATE != 0 && previous.is_some() {
            report.missed_deadlines += 1;
        }
        if flags & FLAG_WATCHDOG != 0 {
            report.watchdog_samples += 1;
        }
        let (x, theta) = (xc as f64 * x_res, tc as f64 * theta_res);
        let (x_dot, theta_dot) = match previous {
            Some((s, px, pt)) => {
                report.lost_samples += seq - s - 1;
                let dt = (seq - s) as f64 * period;
                ((x - px) / dt, (theta - pt) / dt)
            }
            None => (0.0, 0.0),
        };
        previous = Some((seq, x, theta));
        report.max_abs_x = report.max_abs_x.max(x.abs());
        report.max_abs_theta = report.max_abs_theta.max(theta.abs());
        let outside = if x.abs() > options.x_limit {
            Some(format!(
                "the cart at {x:+.3} m is beyond the envelope's {} m",
                options.x_limit
            ))
        } else if x_dot.abs() > options.velocity_limit {
            Some(format!(
                "the cart moving at {x_dot:+.2} m/s is beyond the envelope's {} m/s",
                options.velocity_limit
            ))
        } else if theta.abs() > options.theta_limit {
            Some(format!(
                "the pole at {:+.1} degrees is beyond the envelope's {:.1}",
                theta.to_degrees(),
                options.theta_limit.to_degrees()
            ))
        } else {
            None
        };
        let volts = if outside.is_some() {
            0.0
        } else {
            let obs = [x as f32, x_dot as f32, theta as f32, theta_dot as f32];
            let mut action = [0usize];
            policy.act_batch(&obs, &mut action);
            if action[0] == 1 { voltage } else { -voltage }
        };
        link.send(&Message::Command { seq, volts })?;
        latencies.push(arrived.elapsed().as_secs_f64() * 1e3);
        report.log.rows.push(Row {
            t: t_us as f64 * 1e-6,
            command: volts,
            x_counts: xc,
            theta_counts: tc,
        });
        if let Some(reason) = outside {
            report.ended = "envelope";
            report.reason = reason;
            break;
        }
        report.steps += 1;
        if options.steps.is_some_and(|n| report.steps >= n) {
            report.ended = "steps";
            report.reason = format!("{} samples answered, as asked", report.steps);
            break;
        }
    }
    // Motor off whatever ended the run; the rig's BYE is waited for briefly.
    link.send(&Message::Stop)?;
    let until = Instant::now() + Duration::from_millis(200);
    while let Some(line) = link.receive(until.saturating_duration_since(Instant::now()))? {
        if Message::parse(&line) == Ok(Message::Bye) {
            break;
        }
    }
    report.latency_ms = quantiles_ms(&mut latencies);
    Ok(report)
}

/// `HELLO`, up to three times a second apart, until the rig's terms arrive.
fn handshake(link: &mut Link, address: &str) -> Result<(u64, f64, f64, f64), LoopError> {
    for _ in 0..3 {
        link.send(&Message::Hello { version: VERSION })?;
        let until = Instant::now() + Duration::from_secs(1);
        loop {
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            let Some(line) = link.receive(left)? else {
                continue;
            };
            match Message::parse(&line) {
                Ok(Message::Rig {
                    version: VERSION,
                    period_us,
                    x_resolution,
                    theta_resolution,
                    max_volts,
                }) => {
                    if period_us == 0
                        || !(x_resolution > 0.0 && theta_resolution > 0.0 && max_volts > 0.0)
                    {
                        return Err(LoopError::Terms(line.trim_end().to_string()));
                    }
                    return Ok((period_us, x_resolution, theta_resolution, max_volts));
                }
                Ok(Message::Rig { version, .. }) => return Err(LoopError::Version(version)),
                Ok(Message::Err(text)) => return Err(LoopError::Refused(text)),
                _ => {}
            }
        }
    }
    Err(LoopError::NoAnswer(address.to_string()))
}
