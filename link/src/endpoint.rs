//! Zenoh endpoints of a team's hosts and the Zenoh session configuration built from them.

use std::fmt;
use std::net::SocketAddr;

/// A Zenoh TCP endpoint `tcp/ADDR:PORT` (ADDR an IPv4 or bracketed IPv6 address).
/// Host names are refused: an endpoint must not depend on a resolver at run time.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoint {
    pub addr: SocketAddr,
}

impl Endpoint {
    /// Parses `tcp/ADDR:PORT`; the error says what is wrong with it.
    pub fn parse(s: &str) -> Result<Self, String> {
        let Some(rest) = s.strip_prefix("tcp/") else {
            return Err(format!(
                "`{s}` is not a Zenoh TCP endpoint: expected tcp/ADDR:PORT, e.g. tcp/192.168.1.20:7447"
            ));
        };
        let addr: SocketAddr = rest.parse().map_err(|_| {
            format!("`{s}`: `{rest}` is not ADDR:PORT with a numeric IP address and a port")
        })?;
        if addr.port() == 0 {
            return Err(format!("`{s}`: port 0 is not a fixed port"));
        }
        Ok(Self { addr })
    }
}

impl fmt::Display for Endpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "tcp/{}", self.addr)
    }
}

fn json_list(endpoints: &[Endpoint]) -> String {
    let items: Vec<String> = endpoints.iter().map(|e| format!("\"{e}\"")).collect();
    format!("[{}]", items.join(","))
}

/// The Zenoh configuration of one host: peer mode, listening on `listen`, connecting to
/// `connect` (the other hosts), multicast and gossip scouting off, so the session
/// reaches exactly the hosts the team names. Connections are retried for as long as
/// the run lasts: a host that starts later, or a link that comes back, is reconnected.
pub fn zenoh_config(listen: &Endpoint, connect: &[Endpoint]) -> Result<zenoh::Config, String> {
    let mut cfg = zenoh::Config::default();
    let set = |cfg: &mut zenoh::Config, key: &str, value: &str| {
        cfg.insert_json5(key, value)
            .map_err(|e| format!("zenoh configuration {key} = {value}: {e}"))
    };
    set(&mut cfg, "mode", "\"peer\"")?;
    set(
        &mut cfg,
        "listen/endpoints",
        &json_list(std::slice::from_ref(listen)),
    )?;
    set(&mut cfg, "connect/endpoints", &json_list(connect))?;
    set(&mut cfg, "scouting/multicast/enabled", "false")?;
    set(&mut cfg, "scouting/gossip/enabled", "false")?;
    // keep trying the other hosts (the default gives up on a peer after its first
    // failures at start); a retry every 100 ms to 1 s
    set(&mut cfg, "connect/timeout_ms", "-1")?;
    set(&mut cfg, "connect/exit_on_failure", "false")?;
    set(
        &mut cfg,
        "connect/retry",
        "{period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2}",
    )?;
    set(&mut cfg, "listen/exit_on_failure", "true")?;
    Ok(cfg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_parse_and_print_back() {
        let e = Endpoint::parse("tcp/127.0.0.1:7447").unwrap();
        assert_eq!(e.to_string(), "tcp/127.0.0.1:7447");
        let e = Endpoint::parse("tcp/[::1]:7000").unwrap();
        assert_eq!(e.to_string(), "tcp/[::1]:7000");
    }

    #[test]
    fn malformed_endpoints_say_why() {
        for (s, says) in [
            ("udp/127.0.0.1:7447", "not a Zenoh TCP endpoint"),
            ("127.0.0.1:7447", "not a Zenoh TCP endpoint"),
            ("tcp/localhost:7447", "numeric IP"),
            ("tcp/127.0.0.1", "ADDR:PORT"),
            ("tcp/127.0.0.1:99999", "ADDR:PORT"),
            ("tcp/127.0.0.1:0", "port 0"),
        ] {
            let e = Endpoint::parse(s).unwrap_err();
            assert!(e.contains(says), "{s}: {e}");
        }
    }

    #[test]
    fn the_session_configuration_takes_the_endpoints() {
        let a = Endpoint::parse("tcp/127.0.0.1:7447").unwrap();
        let b = Endpoint::parse("tcp/127.0.0.1:7448").unwrap();
        let cfg = zenoh_config(&a, &[b]).unwrap();
        let json = format!("{cfg}");
        assert!(json.contains("tcp/127.0.0.1:7448"), "{json}");
    }
}
