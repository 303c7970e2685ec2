//! The rig's line protocol, version 1, and the links it runs over (UDP, or a character device
//! such as a USB serial port).
//!
//! Every message is one line of ASCII, fields separated by single spaces, ended by `\n` (over
//! UDP, one message a datagram). The controller speaks first:
//!
//! | from | line | meaning |
//! |---|---|---|
//! | controller | `HELLO 1` | start a connection in protocol version 1; the rig zeroes its motor, resets its clock and sample counter |
//! | rig | `RIG 1 PERIOD_US X_M_PER_COUNT THETA_RAD_PER_COUNT MAX_VOLTS` | the connection's terms, then a sample every period |
//! | rig | `S SEQ T_US X_COUNTS THETA_COUNTS FLAGS` | sample `SEQ` (0, 1, ...) taken at `T_US` microseconds of the connection; flags: 1 the watchdog has the motor off, 2 the command answering the previous sample came late or not at all |
//! | controller | `C SEQ VOLTS` | the armature voltage answering sample `SEQ`; the rig applies it from its next sample on |
//! | controller | `STOP` | motor off, connection over; the rig answers `BYE` |
//! | rig | `ERR TEXT` | a message the rig refused, and why |
//!
//! A command is valid when it answers the latest sample and `|VOLTS| <= MAX_VOLTS`; the rig
//! ignores others (answering `ERR`). Its watchdog switches the motor off as soon as no valid
//! command has arrived for two periods, and keeps it off until one does.

use std::io::{BufRead, Write};
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::Duration;

/// The protocol version this build speaks.
pub const VERSION: u32 = 1;

/// Flag bit: the watchdog has the motor off.
pub const FLAG_WATCHDOG: u32 = 1;
/// Flag bit: the command answering the previous sample did not arrive before this sample.
pub const FLAG_LATE: u32 = 2;

/// One message.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    Hello {
        version: u32,
    },
    Rig {
        version: u32,
        period_us: u64,
        x_resolution: f64,
        theta_resolution: f64,
        max_volts: f64,
    },
    Sample {
        seq: u64,
        t_us: u64,
        x_counts: i64,
        theta_counts: i64,
        flags: u32,
    },
    Command {
        seq: u64,
        volts: f64,
    },
    Stop,
    Bye,
    Err(String),
}

impl Message {
    pub fn to_line(&self) -> String {
        match self {
            Message::Hello { version } => format!("HELLO {version}\n"),
            Message::Rig {
                version,
                period_us,
                x_resolution,
                theta_resolution,
                max_volts,
            } => format!(
                "RIG {version} {period_us} {x_resolution:e} {theta_resolution:e} {max_volts}\n"
            ),
            Message::Sample {
                seq,
                t_us,
                x_counts,
                theta_counts,
                flags,
            } => format!("S {seq} {t_us} {x_counts} {theta_counts} {flags}\n"),
            Message::Command { seq, volts } => format!("C {seq} {volts:.4}\n"),
            Message::Stop => "STOP\n".to_string(),
            Message::Bye => "BYE\n".to_string(),
            Message::Err(text) => format!("ERR {}\n", text.replace('\n', " ")),
        }
    }

    /// Reads one line; the error says what is wrong with it.
    pub fn parse(line: &str) -> Result<Message, ProtocolError> {
        let line = line.trim_end_matches(['\n', '\r']);
        let mut words = line.split(' ');
        let kind = words.next().unwrap_or("");
        let fields: Vec<&str> = words.collect();
        fn num<T: std::str::FromStr>(field: &str, what: &'static str) -> Result<T, ProtocolError> {
            field.parse().map_err(|_| ProtocolError::Number {
                what,
                field: field.to_string(),
            })
        }
        let want = |n: usize| -> Result<(), ProtocolError> {
            if fields.len() == n {
                Ok(())
            } else {
                Err(ProtocolError::Fields {
                    kind: kind.to_string(),
                    want: n,
                    got: fields.len(),
                })
            }
        };
        let finite = |v: f64, what: &'static str| {
            if v.is_finite() {
                Ok(v)
            } else {
                Err(ProtocolError::NotFinite(what))
            }
        };
        match kind {
            "HELLO" => {
                want(1)?;
                Ok(Message::Hello {
                    version: num(fields[0], "the version")?,
                })
            }
            "RIG" => {
                want(5)?;
                Ok(Message::Rig {
                    version: num(fields[0], "the version")?,
                    period_us: num(fields[1], "the period")?,
                    x_resolution: finite(
                        num(fields[2], "the cart's resolution")?,
                        "the resolution",
                    )?,
                    theta_resolution: finite(
                        num(fields[3], "the pole's resolution")?,
                        "the resolution",
                    )?,
                    max_volts: finite(num(fields[4], "the voltage limit")?, "the voltage limit")?,
                })
            }
            "S" => {
                want(5)?;
                Ok(Message::Sample {
                    seq: num(fields[0], "the sample number")?,
                    t_us: num(fields[1], "the time")?,
                    x_counts: num(fields[2], "the cart's counts")?,
                    theta_counts: num(fields[3], "the pole's counts")?,
                    flags: num(fields[4], "the flags")?,
                })
            }
            "C" => {
                want(2)?;
                Ok(Message::Command {
                    seq: num(fields[0], "the sample number")?,
                    volts: finite(num(fields[1], "the voltage")?, "the voltage")?,
                })
            }
            "STOP" => want(0).map(|()| Message::Stop),
            "BYE" => want(0).map(|()| Message::Bye),
            "ERR" => Ok(Message::Err(fields.join(" "))),
            "" => Err(ProtocolError::Empty),
            other => Err(ProtocolError::Unknown(other.to_string())),
        }
    }
}

/// A line that is not a message of the protocol.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProtocolError {
    #[error("{kind} takes {want} fields, this line has {got}")]
    Fields {
        kind: String,
        want: usize,
        got: usize,
    },
    #[error("{what} '{field}' is not a number of the right kind")]
    Number { what: &'static str, field: String },
    #[error("{0} must be finite")]
    NotFinite(&'static str),
    #[error("an empty line")]
    Empty,
    #[error("unknown message '{0}'")]
    Unknown(String),
}

/// Where a rig is: `udp://HOST:PORT`, or the path of a character device (a serial port set to
/// its line speed beforehand, `stty -F PATH 115200 raw`).
#[derive(Debug, Clone, PartialEq)]
pub enum Address {
    Udp(String),
    Device(PathBuf),
}

impl std::str::FromStr for Address {
    type Err = std::convert::Infallible;
    fn from_str(s: &str) -> Result<Address, Self::Err> {
        Ok(match s.strip_prefix("udp://") {
            Some(rest) => Address::Udp(rest.to_string()),
            None => Address::Device(PathBuf::from(s)),
        })
    }
}

impl std::fmt::Display for Address {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Address::Udp(a) => write!(f, "udp://{a}"),
            Address::Device(p) => write!(f, "{}", p.display()),
        }
    }
}

/// A thread reading `reader` line by line into the returned channel (an error or the end of the
/// file ends it), so that a device or terminal can be read with a timeout.
pub(crate) fn spawn_line_reader(reader: std::fs::File) -> mpsc::Receiver<std::io::Result<String>> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut reader = std::io::BufReader::new(reader);
        loop {
            let mut line = String::new();
            match reader.read_line(&mut line) {
                Ok(0) => break,
                Ok(_) => {
                    if tx.send(Ok(line)).is_err() {
                        break;
                    }
                }
                Err(e) => {
                    let _ = tx.send(Err(e));
                    break;
                }
            }
        }
    });
    rx
}

#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("cannot reach the rig at '{address}': {reason}")]
    Open { address: String, reason: String },
    #[error("the link to the rig at '{address}' failed: {source}")]
    Io {
        address: String,
        source: std::io::Error,
    },
}

/// A connected link: lines out, lines in with a timeout.
pub struct Link {
    address: String,
    kind: LinkKind,
}

enum LinkKind {
    Udp(UdpSocket),
    Device {
        writer: std::fs::File,
        lines: mpsc::Receiver<std::io::Result<String>>,
    },
}

impl Link {
    /// Opens a link to the rig at `address`.
    pub fn open(address: &Address) -> Result<Link, LinkError> {
        let name = address.to_string();
        let open_err = |reason: String| LinkError::Open {
            address: name.clone(),
            reason,
        };
        let kind = match address {
            Address::Udp(hostport) => {
                let target: SocketAddr = hostport
                    .to_socket_addrs()
                    .map_err(|e| open_err(format!("{e} (give udp://HOST:PORT)")))?
                    .next()
                    .ok_or_else(|| open_err("the name resolves to no address".to_string()))?;
                let local = if target.is_ipv4() {
                    "0.0.0.0:0"
                } else {
                    "[::]:0"
                };
                let socket = UdpSocket::bind(local).map_err(|e| open_err(e.to_string()))?;
                socket
                    .connect(target)
                    .map_err(|e| open_err(e.to_string()))?;
                LinkKind::Udp(socket)
            }
            Address::Device(path) => {
                let file = std::fs::OpenOptions::new()
                    .read(true)
                    .write(true)
                    .open(path)
                    .map_err(|e| open_err(e.to_string()))?;
                let reader = file.try_clone().map_err(|e| open_err(e.to_string()))?;
                LinkKind::Device {
                    writer: file,
                    lines: spawn_line_reader(reader),
                }
            }
        };
        Ok(Link {
            address: name,
            kind,
        })
    }

    fn io(&self, source: std::io::Error) -> LinkError {
        LinkError::Io {
            address: self.address.clone(),
            source,
        }
    }

    pub fn send(&mut self, message: &Message) -> Result<(), LinkError> {
        let line = message.to_line();
        let result = match &mut self.kind {
            LinkKind::Udp(s) => s.send(line.as_bytes()).map(|_| ()),
            LinkKind::Device { writer, .. } => writer
                .write_all(line.as_bytes())
                .and_then(|()| writer.flush()),
        };
        result.map_err(|e| self.io(e))
    }

    /// The next line, or `None` when none arrives within `timeout`.
    pub fn receive(&mut self, timeout: Duration) -> Result<Option<String>, LinkError> {
        let timeout = timeout.max(Duration::from_micros(1));
        match &mut self.kind {
            LinkKind::Udp(s) => {
                s.set_read_timeout(Some(timeout))
                    .map_err(|e| LinkError::Io {
                        address: self.address.clone(),
                        source: e,
                    })?;
                let mut buf = [0u8; 512];
                match s.recv(&mut buf) {
                    Ok(n) => Ok(Some(String::from_utf8_lossy(&buf[..n]).into_owned())),
                    Err(e)
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                        ) =>
                    {
                        Ok(None)
                    }
                    // A datagram to a port nobody listens on comes back as this on Linux, at
                    // once: sleep a little (at most the timeout) so that callers do not spin.
                    Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {
                        std::thread::sleep(timeout.min(Duration::from_millis(10)));
                        Ok(None)
                    }
                    Err(e) => Err(self.io(e)),
                }
            }
            LinkKind::Device { lines, .. } => match lines.recv_timeout(timeout) {
                Ok(Ok(line)) => Ok(Some(line)),
                Ok(Err(e)) => Err(self.io(e)),
                Err(mpsc::RecvTimeoutError::Timeout) => Ok(None),
                Err(mpsc::RecvTimeoutError::Disconnected) => Err(self.io(std::io::Error::new(
                    std::io::ErrorKind::UnexpectedEof,
                    "the device closed",
                ))),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_message_reads_back_as_written() {
        let messages = [
            Message::Hello { version: 1 },
            Message::Rig {
                version: 1,
                period_us: 20_000,
                x_resolution: 9.7409e-6,
                theta_resolution: 1.5339808e-3,
                max_volts: 6.0,
            },
            Message::Sample {
                seq: 7,
                t_us: 140_000,
                x_counts: -12,
                theta_counts: 2048,
                flags: 3,
            },
            Message::Command {
                seq: 7,
                volts: -5.5,
            },
            Message::Stop,
            Message::Bye,
            Message::Err("no such thing".to_string()),
        ];
        for m in messages {
            assert_eq!(Message::parse(&m.to_line()).unwrap(), m);
        }
        for (line, expected) in [
            ("C 1\n", "C takes 2 fields"),
            ("C 1 nan\n", "must be finite"),
            ("S -1 0 0 0 0\n", "the sample number '-1'"),
            ("JUMP\n", "unknown message 'JUMP'"),
        ] {
            let e = Message::parse(line).unwrap_err().to_string();
            assert!(e.contains(expected), "{e}");
        }
    }
}
