//! A rig in software: the physical cart-pole served in real time over the line protocol (on a
//! UDP socket or a pseudo-terminal), as a rig's firmware would serve its hardware, watchdog and
//! all.
//!
//! Each connection (begun by a controller's `HELLO`) starts the plant where the task's episodes
//! start (or hanging, for identification), then every period: integrates the last period with
//! the command in force, switching the motor off at the instant the watchdog runs out; samples
//! the encoders (with the parameters' noise and resolutions); sends the sample; and takes the
//! answer that arrives before the next period as the command from then on. The plant's delay
//! is the protocol's: a command answering sample `k` acts from sample `k + 1`, as
//! `delay_steps = 1` has it.

use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use serde::Serialize;

use super::log::{Log, Row, counts, resolution_of};
use super::protocol::{FLAG_LATE, FLAG_WATCHDOG, Message, VERSION, spawn_line_reader};
use crate::rng::{self, Rng};
use crate::tasks::Dynamics;
use crate::tasks::physical::Params;

/// How the emulator runs.
#[derive(Debug, Clone, Copy)]
pub struct EmulatorOptions {
    pub params: Params,
    /// Connection `i` draws its start and its sensor noise from `seed + i`.
    pub seed: u64,
    /// Start with the pole hanging (for identification logs) instead of near upright.
    pub hanging: bool,
    /// A connection whose motor the watchdog has had off this long ends.
    pub idle: Duration,
    /// Serve this many connections, then return (none: until stopped).
    pub connections: Option<usize>,
}

/// What happened in one connection.
#[derive(Debug, Clone, Serialize)]
pub struct ConnectionReport {
    pub connection: usize,
    pub peer: String,
    /// Samples sent.
    pub samples: u64,
    /// Samples whose answer came late or not at all.
    pub late: u64,
    /// Commands refused (not answering the latest sample, or beyond the voltage limit) and
    /// lines not understood.
    pub refused: u64,
    /// Times the watchdog switched the motor off.
    pub watchdog_trips: u64,
    /// Wall-clock times (microseconds since the Unix epoch) of the last valid command before
    /// each trip and of the trip itself.
    pub watchdog_last_command_unix_us: Vec<u64>,
    pub watchdog_off_unix_us: Vec<u64>,
    /// Periods at which the emulator itself ran late (a tick handled more than half a period
    /// after its time): the host, not the controller.
    pub overruns: u64,
    /// From a sample's sending to its answer's arrival (ms): median, 99th percentile, worst.
    pub round_trip_ms: [f64; 3],
    /// How it ended: `stop` (the controller's STOP), `idle` (the watchdog's motor off for the
    /// idle time), `track` (the cart hit the end of the track), `hello` (a new connection began),
    /// or `interrupted`.
    pub ended: &'static str,
    /// The connection's samples and the commands it applied, in the identify format.
    #[serde(skip)]
    pub log: Log,
}

#[derive(Debug, thiserror::Error)]
pub enum EmulatorError {
    #[error("the emulator's port failed: {0}")]
    Io(#[from] std::io::Error),
}

/// Where the emulator serves: a UDP socket (a controller at any address, one at a time) or a
/// pseudo-terminal (the controller at its other end, as at a rig's serial port).
pub enum Port {
    Udp(UdpSocket),
    Pty(Pty),
}

/// Who a line came from.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Peer {
    Udp(SocketAddr),
    Pty,
}

impl std::fmt::Display for Peer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Peer::Udp(a) => write!(f, "udp://{a}"),
            Peer::Pty => write!(f, "the pseudo-terminal"),
        }
    }
}

/// A pseudo-terminal in raw mode: the emulator at its master side, the controller opening
/// [`Pty::path`] as it would a rig's serial device.
pub struct Pty {
    /// The terminal's path (`/dev/pts/N`), for the controller.
    pub path: PathBuf,
    master: std::fs::File,
    lines: mpsc::Receiver<std::io::Result<String>>,
    /// The terminal's own end, held open so that the master reads no hang-up between
    /// controllers.
    _slave: std::fs::File,
}

impl Pty {
    /// A new pseudo-terminal, raw (no echo, no line editing, no newline translation).
    pub fn open() -> std::io::Result<Pty> {
        use std::os::fd::FromRawFd;
        let check = |r: libc::c_int| {
            if r < 0 {
                Err(std::io::Error::last_os_error())
            } else {
                Ok(r)
            }
        };
        // SAFETY: posix_openpt returns a new descriptor or -1; grantpt, unlockpt and ptsname_r
        // take that descriptor and a buffer of the length given.
        let (master, path) = unsafe {
            let fd = check(libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY))?;
            let master = std::fs::File::from_raw_fd(fd);
            check(libc::grantpt(fd))?;
            check(libc::unlockpt(fd))?;
            let mut name = [0 as libc::c_char; 128];
            let r = libc::ptsname_r(fd, name.as_mut_ptr(), name.len());
            if r != 0 {
                return Err(std::io::Error::from_raw_os_error(r));
            }
            let path = std::ffi::CStr::from_ptr(name.as_ptr())
                .to_string_lossy()
                .into_owned();
            (master, PathBuf::from(path))
        };
        let slave = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&path)?;
        {
            use std::os::fd::AsRawFd;
            let fd = slave.as_raw_fd();
            // SAFETY: termios is plain data filled by tcgetattr on a descriptor we own.
            unsafe {
                let mut t: libc::termios = std::mem::zeroed();
                check(libc::tcgetattr(fd, &mut t))?;
                libc::cfmakeraw(&mut t);
                check(libc::tcsetattr(fd, libc::TCSANOW, &t))?;
            }
        }
        let lines = spawn_line_reader(master.try_clone()?);
        Ok(Pty {
            path,
            master,
            lines,
            _slave: slave,
        })
    }
}

impl Port {
    /// The next line and who sent it, or `None` when none arrives within `timeout`.
    fn receive(&mut self, timeout: Duration) -> std::io::Result<Option<(String, Peer)>> {
        let timeout = timeout.max(Duration::from_micros(1));
        match self {
            Port::Udp(socket) => {
                socket.set_read_timeout(Some(timeout))?;
                let mut buf = [0u8; 512];
                match socket.recv_from(&mut buf) {
                    Ok((n, from)) => Ok(Some((
                        String::from_utf8_lossy(&buf[..n]).into_owned(),
                        Peer::Udp(from),
                    ))),
                    Err(e) if is_timeout(&e) => Ok(None),
                    Err(e) => Err(e),
                }
            }
            Port::Pty(pty) => match pty.lines.recv_timeout(timeout) {
                Ok(Ok(line)) => Ok(Some((line, Peer::Pty))),
                Ok(Err(e)) => Err(e),
                Err(mpsc::RecvTimeoutError::Timeout) => Ok(None),
                Err(mpsc::RecvTimeoutError::Disconnected) => Err(std::io::Error::new(
                    std::io::ErrorKind::UnexpectedEof,
                    "the pseudo-terminal closed",
                )),
            },
        }
    }

    fn send(&mut self, message: &Message, to: Peer) -> std::io::Result<()> {
        let line = message.to_line();
        match (self, to) {
            (Port::Udp(socket), Peer::Udp(addr)) => {
                socket.send_to(line.as_bytes(), addr).map(|_| ())
            }
            (Port::Pty(pty), _) => {
                use std::io::Write;
                pty.master.write_all(line.as_bytes())?;
                pty.master.flush()
            }
            (Port::Udp(_), Peer::Pty) => Ok(()),
        }
    }
}

fn unix_us(t: SystemTime) -> u64 {
    t.duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

/// Quantiles (0.5, 0.99, 1.0) of `values` in milliseconds.
pub fn quantiles_ms(values: &mut [f64]) -> [f64; 3] {
    if values.is_empty() {
        return [0.0; 3];
    }
    values.sort_by(f64::total_cmp);
    let at =
        |q: f64| values[((q * (values.len() - 1) as f64).round() as usize).min(values.len() - 1)];
    [at(0.5), at(0.99), values[values.len() - 1]]
}

/// Serves connections on `port` until `stop` is set or the options' connections are done; each
/// ended connection is handed to `on_connection`.
pub fn serve(
    port: &mut Port,
    options: &EmulatorOptions,
    stop: &AtomicBool,
    on_connection: &mut dyn FnMut(&ConnectionReport),
) -> Result<(), EmulatorError> {
    let mut connection = 0;
    let mut waiting: Option<Peer> = None;
    while options.connections.is_none_or(|n| connection < n) {
        if stop.load(Ordering::Relaxed) {
            return Ok(());
        }
        let peer = match waiting.take() {
            Some(peer) => peer,
            None => {
                let Some((line, peer)) = port.receive(Duration::from_millis(100))? else {
                    continue;
                };
                match Message::parse(&line) {
                    Ok(Message::Hello { version: VERSION }) => peer,
                    Ok(Message::Hello { version }) => {
                        let text =
                            format!("this rig speaks protocol version {VERSION}, not {version}");
                        port.send(&Message::Err(text), peer)?;
                        continue;
                    }
                    Ok(_) => {
                        let text = "no connection: send HELLO 1 first".to_string();
                        port.send(&Message::Err(text), peer)?;
                        continue;
                    }
                    Err(e) => {
                        port.send(&Message::Err(e.to_string()), peer)?;
                        continue;
                    }
                }
            }
        };
        let report = run_connection(port, options, connection, peer, stop, &mut waiting)?;
        on_connection(&report);
        connection += 1;
    }
    Ok(())
}

fn is_timeout(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
    )
}

/// Integrates one period of `p` from `s`, `v` with `command`, the motor switched off after
/// `on_substeps` of its substeps (all: never).
fn integrate_with_cut(
    p: &Params,
    s: [f64; 4],
    v: f64,
    command: f64,
    on_substeps: u32,
) -> ([f64; 4], f64) {
    if on_substeps >= p.substeps {
        return p.integrate(s, v, command, 0.0);
    }
    let one = Params {
        tau: p.tau / f64::from(p.substeps),
        substeps: 1,
        ..*p
    };
    let (mut s, mut v) = (s, v);
    for j in 0..p.substeps {
        let c = if j < on_substeps { command } else { 0.0 };
        (s, v) = one.integrate(s, v, c, 0.0);
    }
    (s, v)
}

fn run_connection(
    port: &mut Port,
    options: &EmulatorOptions,
    connection: usize,
    peer: Peer,
    stop: &AtomicBool,
    next_hello: &mut Option<Peer>,
) -> Result<ConnectionReport, EmulatorError> {
    let p = &options.params;
    let period = Duration::from_secs_f64(p.tau);
    let period_us = (p.tau * 1e6).round() as u64;
    let mut rng: Rng = rng::seeded(options.seed.wrapping_add(connection as u64));
    let start = p.start(&mut rng);
    let mut s = [start[0], start[1], start[2], start[3]];
    if options.hanging {
        s = [0.0, 0.0, std::f64::consts::PI + start[2], 0.0];
    }
    let mut v = 0.0;
    port.send(
        &Message::Rig {
            version: VERSION,
            period_us,
            x_resolution: resolution_of(p.x_resolution),
            theta_resolution: resolution_of(p.theta_resolution),
            max_volts: p.voltage,
        },
        peer,
    )?;
    let mut report = ConnectionReport {
        connection,
        peer: peer.to_string(),
        samples: 0,
        late: 0,
        refused: 0,
        watchdog_trips: 0,
        watchdog_last_command_unix_us: Vec::new(),
        watchdog_off_unix_us: Vec::new(),
        overruns: 0,
        round_trip_ms: [0.0; 3],
        ended: "interrupted",
        log: Log::new(
            p.tau,
            resolution_of(p.x_resolution),
            resolution_of(p.theta_resolution),
        ),
    };
    let (t0, wall0) = (Instant::now(), SystemTime::now());
    // The connection's start counts as a valid command of 0 V for the watchdog.
    let mut last_valid = t0;
    let mut watchdog_off = false;
    let mut command = 0.0;
    let mut pending: Option<f64> = None;
    let mut round_trips = Vec::new();
    let mut k: u64 = 0;
    let wall = |i: Instant| unix_us(wall0 + (i - t0));
    'connection: loop {
        let tick = t0 + period * k as u32;
        if k > 0 {
            // The period before this sample, with the command in force, cut where the
            // watchdog ran out.
            let mut on = p.substeps;
            let deadline = last_valid + 2 * period;
            if !watchdog_off && deadline < tick {
                let begun = tick - period;
                let into = deadline.saturating_duration_since(begun).as_secs_f64();
                on = ((into / (p.tau / f64::from(p.substeps))).ceil() as u32).min(p.substeps);
                watchdog_off = true;
                report.watchdog_trips += 1;
                report.watchdog_last_command_unix_us.push(wall(last_valid));
                report.watchdog_off_unix_us.push(wall(deadline));
            }
            let applied = if watchdog_off && on == p.substeps {
                0.0
            } else {
                command
            };
            (s, v) = integrate_with_cut(p, s, v, applied, on);
        }
        if Instant::now().saturating_duration_since(tick) > period / 2 {
            report.overruns += 1;
        }
        if s[0].abs() > p.x_threshold {
            report.ended = "track";
            break 'connection;
        }
        let x = Params::measure(s[0], p.x_noise, p.x_resolution, &mut rng);
        let theta = Params::measure(s[2], p.theta_noise, p.theta_resolution, &mut rng);
        let (x_counts, theta_counts) =
            (counts(x, p.x_resolution), counts(theta, p.theta_resolution));
        let mut flags = 0;
        if watchdog_off {
            flags |= FLAG_WATCHDOG;
        }
        if k > 0 && pending.is_none() {
            flags |= FLAG_LATE;
            report.late += 1;
        }
        // The command from this sample on: the answer to the previous one, if it came.
        if let Some(c) = pending.take() {
            command = c;
            watchdog_off = false;
        } else if watchdog_off {
            command = 0.0;
        }
        // The previous sample's row: the command the rig applies from this sample on.
        if let Some(row) = report.log.rows.last_mut() {
            row.command = command;
        }
        let sample = Message::Sample {
            seq: k,
            t_us: k * period_us,
            x_counts,
            theta_counts,
            flags,
        };
        let sent = Instant::now();
        port.send(&sample, peer)?;
        report.samples += 1;
        report.log.rows.push(Row {
            t: k as f64 * p.tau,
            command: 0.0,
            x_counts,
            theta_counts,
        });
        let next = tick + period;
        loop {
            let now = Instant::now();
            if now >= next {
                break;
            }
            let Some((line, from)) = port.receive(next - now)? else {
                break;
            };
            let arrived = Instant::now();
            if from != peer {
                let text = "another controller has this rig".to_string();
                port.send(&Message::Err(text), from)?;
                continue;
            }
            match Message::parse(&line) {
                Ok(Message::Command { seq, volts }) if seq == k && volts.abs() <= p.voltage => {
                    if pending.is_none() {
                        round_trips.push((arrived - sent).as_secs_f64() * 1e3);
                    }
                    pending = Some(volts);
                    last_valid = arrived;
                }
                Ok(Message::Command { seq, volts }) => {
                    report.refused += 1;
                    let text = if seq != k {
                        format!("command for sample {seq}, but the latest is {k}")
                    } else {
                        format!("{volts} V is beyond the rig's {} V", p.voltage)
                    };
                    port.send(&Message::Err(text), peer)?;
                }
                Ok(Message::Stop) => {
                    port.send(&Message::Bye, peer)?;
                    report.ended = "stop";
                    break 'connection;
                }
                Ok(Message::Hello { .. }) => {
                    *next_hello = Some(peer);
                    report.ended = "hello";
                    break 'connection;
                }
                Ok(other) => {
                    report.refused += 1;
                    let text = format!(
                        "a rig takes C, STOP and HELLO, not {}",
                        other.to_line().trim_end()
                    );
                    port.send(&Message::Err(text), peer)?;
                }
                Err(e) => {
                    report.refused += 1;
                    port.send(&Message::Err(e.to_string()), peer)?;
                }
            }
        }
        if watchdog_off && last_valid.elapsed() > options.idle {
            report.ended = "idle";
            break 'connection;
        }
        if stop.load(Ordering::Relaxed) {
            report.ended = "interrupted";
            break 'connection;
        }
        k += 1;
    }
    report.round_trip_ms = quantiles_ms(&mut round_trips);
    Ok(report)
}
