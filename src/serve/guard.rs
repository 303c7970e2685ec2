//! Who may ask: every request is checked before it reaches the app.
//!
//! - Its `Host` must be the server's own address: `localhost`, `127.0.0.1` or `[::1]` with the
//!   port it listens on, or the address it is bound to (bound to all addresses, `0.0.0.0` or
//!   `[::]`: any IP address with its port). A name that only resolves here, as a site that
//!   rebinds its DNS name to 127.0.0.1 makes its own, is refused with 421, so a page from
//!   another site cannot drive the server from the user's browser.
//! - A `POST` or a WebSocket upgrade that says where it comes from (`Origin`, as browsers do)
//!   must come from one of those addresses; another site's is refused with 403. Programs that
//!   send no `Origin` (curl, scripts) are let through.
//! - A body longer than [`MAX_BODY`] bytes is refused with 413 before it is read.

use std::net::{IpAddr, SocketAddr};

use axum::extract::{Request, State};
use axum::http::{Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::Response;

use super::{MAX_BODY, error};

/// The address a server answers to.
#[derive(Debug, Clone, Copy)]
pub struct Guard {
    bound: SocketAddr,
}

impl Guard {
    pub fn new(bound: SocketAddr) -> Guard {
        Guard { bound }
    }

    /// Whether `authority` (`host[:port]`, as a `Host` header or an origin gives it) names this
    /// server; `default_port` is the port a missing one means. Only well-formed authorities
    /// count: `localhost`, an IPv4 address, or an IPv6 address in one pair of brackets, and a
    /// port in plain digits.
    pub fn names_this_server(&self, authority: &str, default_port: u16) -> bool {
        let Some((host, port)) = split_authority(authority) else {
            return false;
        };
        let port = match port {
            Some(p) => match parse_port(p) {
                Some(p) => p,
                None => return false,
            },
            None => default_port,
        };
        if port != self.bound.port() {
            return false;
        }
        if host.eq_ignore_ascii_case("localhost") {
            return true;
        }
        let ip = match host.strip_prefix('[').and_then(|h| h.strip_suffix(']')) {
            Some(inner) => inner.parse::<std::net::Ipv6Addr>().map(IpAddr::V6),
            None => host.parse::<std::net::Ipv4Addr>().map(IpAddr::V4),
        };
        let Ok(ip) = ip else {
            return false;
        };
        ip.is_loopback() || ip == self.bound.ip() || self.bound.ip().is_unspecified()
    }

    /// Whether an `Origin` header's value is a page of this server.
    pub fn is_own_origin(&self, origin: &str) -> bool {
        origin
            .strip_prefix("http://")
            .is_some_and(|authority| self.names_this_server(authority, 80))
    }
}

/// A port as a URL writes it: 1 to 5 digits, no sign and no leading zero.
fn parse_port(text: &str) -> Option<u16> {
    let plain = !text.is_empty()
        && text.len() <= 5
        && text.bytes().all(|b| b.is_ascii_digit())
        && (text == "0" || !text.starts_with('0'));
    if plain { text.parse().ok() } else { None }
}

/// `host[:port]` as the host (an IPv6 address keeps its brackets) and the port, if any.
fn split_authority(authority: &str) -> Option<(&str, Option<&str>)> {
    if authority.is_empty() || authority.contains(['/', '@', ' ']) {
        return None;
    }
    if authority.starts_with('[') {
        let end = authority.find(']')?;
        let (host, rest) = authority.split_at(end + 1);
        return match rest {
            "" => Some((host, None)),
            _ => Some((host, Some(rest.strip_prefix(':')?))),
        };
    }
    match authority.rsplit_once(':') {
        Some((host, port)) if !host.contains(':') => Some((host, Some(port))),
        Some(_) => None,
        None => Some((authority, None)),
    }
}

/// The check every request passes first.
pub async fn check(State(guard): State<Guard>, request: Request, next: Next) -> Response {
    match refusal(&guard, &request) {
        Some(refused) => refused,
        None => next.run(request).await,
    }
}

/// Why `request` is refused, if it is.
fn refusal(guard: &Guard, request: &Request) -> Option<Response> {
    let header_text = |name: header::HeaderName| {
        request
            .headers()
            .get(name)
            .map(|v| v.to_str().unwrap_or("\u{fffd}").to_string())
    };
    let here = format!("http://{}/", guard.bound);
    match header_text(header::HOST) {
        Some(host) if guard.names_this_server(&host, 80) => {}
        Some(host) => {
            return Some(error(
                StatusCode::MISDIRECTED_REQUEST,
                format!(
                    "Host '{host}' is not this server's address: open {here} (or localhost with its port)"
                ),
            ));
        }
        None => {
            return Some(error(
                StatusCode::MISDIRECTED_REQUEST,
                format!("a request names its Host; open {here}"),
            ));
        }
    }
    let upgrade = request.headers().contains_key(header::UPGRADE);
    let drives = (request.method() != Method::GET && request.method() != Method::HEAD) || upgrade;
    if drives
        && let Some(origin) = header_text(header::ORIGIN)
        && !guard.is_own_origin(&origin)
    {
        return Some(error(
            StatusCode::FORBIDDEN,
            format!("a page from '{origin}' cannot drive this server; open {here}"),
        ));
    }
    let length = header_text(header::CONTENT_LENGTH).map(|v| v.trim().parse::<u64>());
    match length {
        Some(Ok(n)) if n > MAX_BODY as u64 => Some(error(
            StatusCode::PAYLOAD_TOO_LARGE,
            format!("a request body is at most {MAX_BODY} bytes, not {n}"),
        )),
        Some(Err(_)) => Some(error(
            StatusCode::BAD_REQUEST,
            "Content-Length is not a number",
        )),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_this_servers_addresses_are_its_own() {
        let g = Guard::new("127.0.0.1:8080".parse().unwrap());
        for ok in [
            "127.0.0.1:8080",
            "localhost:8080",
            "LOCALHOST:8080",
            "[::1]:8080",
        ] {
            assert!(g.names_this_server(ok, 80), "{ok}");
        }
        for bad in [
            "evil.example:8080",
            "127.0.0.1:8081",
            "127.0.0.1",
            "localhost",
            "localhost.evil.example:8080",
            "127.0.0.1:8080@evil.example",
            "192.168.1.2:8080",
            "[::1]",
            "[::1]:80800",
            "",
            ":8080",
            "127.0.0.1]]]]]:8080",
            "[[[::1]:8080",
            "localhost:08080",
            "localhost:+8080",
            "[127.0.0.1]:8080",
            "::1:8080",
        ] {
            assert!(!g.names_this_server(bad, 80), "{bad}");
        }
        assert!(g.is_own_origin("http://localhost:8080"));
        for bad in [
            "null",
            "https://localhost:8080",
            "http://evil.example:8080",
            "http://localhost:8081",
            "file://",
        ] {
            assert!(!g.is_own_origin(bad), "{bad}");
        }
        let any = Guard::new("0.0.0.0:80".parse().unwrap());
        assert!(any.names_this_server("192.168.1.2", 80));
        assert!(any.names_this_server("192.168.1.2:80", 80));
        assert!(!any.names_this_server("cartpole.evil.example", 80));
        let one = Guard::new("10.0.0.5:9000".parse().unwrap());
        assert!(one.names_this_server("10.0.0.5:9000", 80));
        assert!(!one.names_this_server("10.0.0.6:9000", 80));
    }
}
