//! The Zenoh session configuration of one host, from the endpoints of the team's hosts
//! file (parsed and checked by `dmpc_runtime::hosts`).

use std::net::SocketAddr;

fn json_list(endpoints: &[SocketAddr]) -> String {
    let items: Vec<String> = endpoints.iter().map(|e| format!("\"tcp/{e}\"")).collect();
    format!("[{}]", items.join(","))
}

/// The Zenoh configuration of one host: peer mode, listening on `listen`, connecting to
/// `connect` (the other hosts), multicast and gossip scouting off, so the session
/// reaches exactly the hosts the team names. Connections are retried for as long as
/// the run lasts: a host that starts later, or a link that comes back, is reconnected.
pub fn zenoh_config(listen: SocketAddr, connect: &[SocketAddr]) -> Result<zenoh::Config, String> {
    let mut cfg = zenoh::Config::default();
    let set = |cfg: &mut zenoh::Config, key: &str, value: &str| {
        cfg.insert_json5(key, value)
            .map_err(|e| format!("zenoh configuration {key} = {value}: {e}"))
    };
    set(&mut cfg, "mode", "\"peer\"")?;
    set(&mut cfg, "listen/endpoints", &json_list(&[listen]))?;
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
    // a host that stops answering (paused, cut off) is dropped after 2 s, not Zenoh's
    // default 10 s; keep-alives every 500 ms
    set(&mut cfg, "transport/link/tx/lease", "2000")?;
    set(&mut cfg, "transport/link/tx/keep_alive", "4")?;
    Ok(cfg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_session_configuration_takes_the_endpoints() {
        let a: SocketAddr = "127.0.0.1:7447".parse().unwrap();
        let b: SocketAddr = "127.0.0.1:7448".parse().unwrap();
        let json = format!("{}", zenoh_config(a, &[b]).unwrap());
        assert!(json.contains("tcp/127.0.0.1:7448"), "{json}");
        assert!(json.contains("tcp/127.0.0.1:7447"), "{json}");
    }
}
