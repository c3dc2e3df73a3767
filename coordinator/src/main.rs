//! `dmpc-coordinator`: sequences Algorithm 4.1 across the agent processes, for every
//! team kind: the driver of [`dmpc_runtime::machine::Coordinator`] over iceoryx2
//! ([`dmpc_runtime::driver`]). The machine decides everything — the start, the token
//! through the order, deadlines and stand-ins, rejoins and replays, the resume of a run
//! that flew on without it; this file builds it, its ports, and what the launcher's
//! run folder tells it (the pids it started, whether the plant finished).

use clap::Parser;
use dmpc_protocol::ports::WaitMode;
use dmpc_protocol::Sizes;
use dmpc_runtime::driver::{drive, Ports, Role as DriverRole};
use dmpc_runtime::events::{emit, Event, Role};
use dmpc_runtime::machine::{build, Input, Launched, Peer};
use dmpc_runtime::recorder::{Built, Recorder};
use dmpc_runtime::{Common, Failure, Result, WithPlanners};
use dmpc_scenario::run_file::{Clock, RunSettings};
use mpc::team_kind::TeamKind;

#[derive(Parser, Debug)]
#[command(
    name = "dmpc-coordinator",
    about = "Token-passing coordinator of a dmpc team"
)]
struct Cli {
    #[command(flatten)]
    common: Common,
    /// Busy-poll for the agents' replies instead of blocking.
    #[arg(long)]
    spin: bool,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    dmpc_runtime::process_main(&cli.common.out, "coordinator", || {
        let team = dmpc_runtime::load(&cli.common)?;
        dmpc_runtime::with_planners(&team, &cli)
    })
}

impl WithPlanners for &Cli {
    type Out = ();
    fn run<K: TeamKind>(self, kind: K, run: &RunSettings, sizes: Sizes) -> Result<()> {
        coordinate(self, kind, run, sizes)
    }
}

/// A process killed while it created one of the run's services leaves it half made,
/// and opening it fails (`HangsInCreation`) after iceoryx2's creation timeout. Say
/// which process died, with iceoryx2's error beside it.
fn blame_dead(c: &Common, e: Failure) -> Failure {
    let Some(pids) = dmpc_runtime::launched_pids(&c.out) else {
        return e;
    };
    let mut names: Vec<(&String, &u32)> = pids.iter().collect();
    names.sort();
    match names
        .into_iter()
        .find(|(_, &pid)| !dmpc_protocol::runs::process_alive(pid))
    {
        Some((name, pid)) => Failure::Startup(format!(
            "{name} (pid {pid}) exited before connecting, so the team cannot start ({e}); its log is {}",
            c.out.join(format!("{name}.stderr")).display()
        )),
        None => e,
    }
}

/// The processes the launcher started on this host (`pids.json`), when it says.
fn launched(c: &Common, np: usize) -> Option<Launched> {
    let pids = dmpc_runtime::launched_pids(&c.out)?;
    let host = dmpc_protocol::this_host();
    let peer = |name: &str| pids.get(name).map(|&pid| Peer { pid, host });
    Some(Launched {
        plant: peer("plant"),
        agents: (0..np).map(|q| peer(&format!("agent-{q}"))).collect(),
    })
}

/// True when the plant's log says it finished (`plant_done`).
fn plant_finished(c: &Common) -> bool {
    dmpc_runtime::events::read(&c.out.join("plant.jsonl"))
        .iter()
        .any(|e| matches!(e, Event::PlantDone(_)))
}

fn coordinate<K: TeamKind>(cli: &Cli, kind: K, run: &RunSettings, sizes: Sizes) -> Result<()> {
    let c = &cli.common;
    let np = kind.size();
    let me = Peer {
        pid: std::process::id(),
        host: dmpc_protocol::this_host(),
    };
    let realtime = run.clock == Clock::Realtime;
    let staggered = kind.timing().staggered;
    let ports = Ports::open(c, DriverRole::Coordinator, sizes, (realtime, staggered))
        .map_err(|e| blame_dead(c, e))?;
    // a restarted coordinator: the plans that counted, from its predecessor's recording
    let earlier = dmpc_runtime::recorder::last_counted_all(
        &dmpc_runtime::recorder::path(&c.out, "coordinator"),
        np,
    );
    let mut rec = Recorder::open(&c.out, "coordinator").map_err(Failure::RunFolder)?;
    emit(&Event::Ready {
        role: Role::Coordinator,
        subsystem: None,
        pid: me.pid,
        kind: kind.name().into(),
        clock: dmpc_runtime::clock_name(run.clock).into(),
        seed: run.seed,
        subsystems: np,
    });
    let built = Built::Coordinator {
        me,
        launched: launched(c, np),
        earlier,
    };
    let mut machine = build::coordinator(kind, run, &built)?;
    if c.flags.record_inputs {
        rec.record_inputs(built);
    }
    let mode = if cli.spin {
        WaitMode::Spin
    } else {
        WaitMode::Event
    };
    // a peer gone: if the plant's log says it finished, a coordinator restarted after
    // the run flew to its end has nothing to sequence
    let mut gone = |_: Peer| plant_finished(c).then_some(Input::PlantFinished);
    drive(c, &ports, &mut machine, &mut rec, mode, &mut gone)
}
