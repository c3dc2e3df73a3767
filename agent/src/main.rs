//! `dmpc-agent`: one subsystem of the team (Algorithm 4.1, step 5, for subsystem p),
//! for every team kind: the driver of [`dmpc_runtime::machine::Agent`] over iceoryx2
//! ([`dmpc_runtime::driver`]). Every decision — the turn, the held token, the
//! continuation without a coordinator, the resume — is the machine's; this file
//! builds it and its ports.

use clap::Parser;
use dmpc_protocol::ports::WaitMode;
use dmpc_protocol::Sizes;
use dmpc_runtime::driver::{drive, Ports, Role as DriverRole};
use dmpc_runtime::events::{emit, Event, Role};
use dmpc_runtime::machine::{build, Peer};
use dmpc_runtime::recorder::{last_counted, last_sent, newest, path, Built, Recorder};
use dmpc_runtime::{AgentArgs, Failure, Result, WithPlanners};
use dmpc_scenario::run_file::{Clock, RunSettings};
use mpc::team_kind::TeamKind;

#[derive(Parser, Debug)]
#[command(name = "dmpc-agent", about = "One subsystem of a dmpc team")]
struct Cli {
    #[command(flatten)]
    agent: AgentArgs,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let name = format!("agent-{}", cli.agent.subsystem);
    dmpc_runtime::process_main(&cli.agent.common.out, &name, || {
        let team = dmpc_runtime::load(&cli.agent.common)?;
        dmpc_runtime::with_planners(&team, &cli)
    })
}

impl WithPlanners for &Cli {
    type Out = ();
    fn run<K: TeamKind>(self, kind: K, run: &RunSettings, sizes: Sizes) -> Result<()> {
        agent(self, kind, run, sizes)
    }
}

fn agent<K: TeamKind>(cli: &Cli, kind: K, run: &RunSettings, sizes: Sizes) -> Result<()> {
    let c = &cli.agent.common;
    let p = cli.agent.subsystem;
    let np = kind.size();
    let timing = kind.timing();
    let name = format!("agent-{p}");
    // a restarted agent: the newest plan that counted for it in the run folder's
    // recordings (the one its earlier life sent, or the coordinator's stand-in), to fly
    // on from if no coordinator is there to replay it
    let earlier = newest(
        last_sent(&path(&c.out, &name)),
        last_counted(&path(&c.out, "coordinator"), p),
    );
    // the launcher's pids name the coordinator of a run this agent joins late
    let here = dmpc_protocol::this_host();
    let coordinator = dmpc_runtime::launched_pids(&c.out)
        .and_then(|pids| pids.get("coordinator").copied())
        .map(|pid| Peer { pid, host: here });
    let me = Peer {
        pid: std::process::id(),
        host: here,
    };
    let kind_name = kind.name();
    let built = Built::Agent {
        subsystem: p,
        me,
        coordinator,
        earlier,
    };
    let mut machine = build::agent(kind, run, &built)?;
    let mut rec = Recorder::open(&c.out, &name).map_err(Failure::RunFolder)?;
    if c.flags.record_inputs {
        rec.record_inputs(built);
    }
    let realtime = run.clock == Clock::Realtime;
    let ports = Ports::open(c, DriverRole::Agent(p), sizes, (realtime, timing.staggered))?;
    emit(&Event::Ready {
        role: Role::Agent,
        subsystem: Some(p),
        pid: me.pid,
        kind: kind_name.into(),
        clock: dmpc_runtime::clock_name(run.clock).into(),
        seed: run.seed,
        subsystems: np,
    });
    let mode = if cli.agent.spin {
        WaitMode::Spin
    } else {
        WaitMode::Event
    };
    drive(c, &ports, &mut machine, &mut rec, mode, &mut |_| None)
}
