//! `dmpc-link`: one host's end of a team's link, started by the launcher (`dmpc run
//! --hosts`, `dmpc host`) before the host's other processes. It waits until every
//! other host of the hosts file is reachable (or fails within the startup timeout,
//! naming who is not), then carries the run's samples until the launcher is gone.

use clap::Parser;
use dmpc_link::{zenoh_config, Faults, HostLink, PeerChange, Peers};
use dmpc_runtime::events::{emit, Event};
use dmpc_runtime::hosts::Hosts;
use dmpc_runtime::{Common, Failure, Result};
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Parser, Debug)]
#[command(
    name = "dmpc-link",
    about = "One host's end of a dmpc team's iceoryx2 link over Zenoh"
)]
struct Cli {
    #[command(flatten)]
    common: Common,
    /// The team's hosts file.
    #[arg(long)]
    hosts: PathBuf,
    /// This host's name in it.
    #[arg(long)]
    name: String,
}

/// Zenoh's runtime threads for a link: one tokio worker that the network, transmit,
/// receive and accept runtimes hand over to, unless `ZENOH_RUNTIME` says otherwise.
/// Zenoh's default (a runtime each, several workers) put a dozen threads per link on a
/// 2-core machine already running the team: the six-mass step split 3 + 3 took
/// 2.6–3.0 ms with it, 2.2–2.8 ms with this (median of 100 steps, three runs each).
const LEAN_RUNTIME: &str =
    "(app:(worker_threads:1),acc:(handover:app),tx:(handover:app),rx:(handover:app),net:(handover:app))";

fn main() -> std::process::ExitCode {
    if std::env::var("ZENOH_RUNTIME").map_or(true, |v| v.trim().is_empty()) {
        // single-threaded here: nothing else runs yet
        std::env::set_var("ZENOH_RUNTIME", LEAN_RUNTIME);
    }
    let cli = Cli::parse();
    let log = format!("link-{}", cli.name);
    dmpc_runtime::process_main(&cli.common.out, &log, || run(&cli))
}

fn run(cli: &Cli) -> Result<()> {
    let c = &cli.common;
    let team = dmpc_runtime::load(c)?;
    let np = team.size();
    let hosts = Hosts::load(&cli.hosts, np).map_err(Failure::Argument)?;
    let me = hosts.index(&cli.name).map_err(Failure::Argument)?;
    let listen = hosts.hosts[me].endpoint.addr;
    let others: Vec<_> = hosts
        .hosts
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != me)
        .map(|(_, h)| h)
        .collect();
    let connect: Vec<_> = others.iter().map(|h| h.endpoint.addr).collect();
    let zenoh = zenoh_config(listen, &connect).map_err(Failure::Argument)?;
    let cfg = dmpc_runtime::config(c)?;
    let sizes = dmpc_runtime::sizes(&team.capacity()?);
    let ports = dmpc_protocol::Ports::new(&cfg, &format!("link-{}", cli.name), sizes)?;
    let started = Instant::now();
    let mut link = HostLink::open(
        ports,
        &cfg,
        zenoh,
        &hosts.team,
        &cli.name,
        team.run().steps as u64,
    )
    .map_err(|e| Failure::Link(format!("host {}: {e}", cli.name)))?;
    let mut peers = Peers::new(others.iter().map(|h| h.name.clone()).collect());
    let startup = Duration::from_secs_f64(team.run().startup_timeout_s);
    let mut failure = None;
    let host = || cli.name.clone();
    let mut faults = Faults::new(Duration::from_secs(1));
    let mut ended = false;
    let report_faults = |failed: Option<usize>, ended: bool| {
        if let Some(failed) = failed {
            emit(&Event::LinkFaults {
                host: host(),
                failed,
                ended,
            });
        }
    };
    link.run(Duration::from_millis(50), |pass, now| {
        ended = pass.ended;
        report_faults(faults.add(pass.failed_bridges, Instant::now(), false), ended);
        for change in peers.observe(now, pass.ended) {
            emit(&match change {
                PeerChange::Linked => Event::Linked {
                    host: host(),
                    peers: others.iter().map(|h| h.name.clone()).collect(),
                    startup_ms: started.elapsed().as_secs_f64() * 1e3,
                },
                PeerChange::Lost(p) => Event::LinkLost {
                    host: host(),
                    peer: p,
                },
                PeerChange::Back(p) => Event::LinkBack {
                    host: host(),
                    peer: p,
                },
                PeerChange::Left(p) => Event::LinkEnded {
                    host: host(),
                    peer: p,
                },
            });
        }
        if !peers.linked() && started.elapsed() > startup {
            let missing = peers.missing();
            let missing: Vec<String> = others
                .iter()
                .filter(|h| missing.contains(&h.name))
                .map(|h| format!("host {} at {}", h.name, h.endpoint))
                .collect();
            failure = Some(format!(
                "host {} (listening on {}) reached no link of {} within the startup timeout ({:.0} s): is it started, and is its port open?",
                cli.name,
                hosts.hosts[me].endpoint,
                missing.join(", "),
                startup.as_secs_f64()
            ));
            return ControlFlow::Break(());
        }
        if !dmpc_runtime::watched_alive(c) {
            return ControlFlow::Break(());
        }
        ControlFlow::Continue(())
    })
    .map_err(|e| Failure::Link(format!("host {}: {e}", cli.name)))?;
    report_faults(faults.add(0, Instant::now(), true), ended);
    match failure {
        Some(f) => Err(Failure::Link(f)),
        None => Ok(()),
    }
}
