//! `dmpc-plant`: the true world and the referee, for every team kind: the driver of
//! [`dmpc_runtime::machine::Plant`] over iceoryx2 ([`dmpc_runtime::driver`]). The
//! machine keeps the clock (lockstep: each step waits for the coordinator's commit;
//! realtime: a period per step, commands acting from their arrival), measures,
//! settles commands, referees and flies on without a lost coordinator; the dynamics
//! and the referee are the kind's ([`mpc::team_kind::TrueTeam`]).

use clap::Parser;
use dmpc_protocol::ports::WaitMode;
use dmpc_protocol::Sizes;
use dmpc_runtime::driver::{drive, Ports, Role as DriverRole};
use dmpc_runtime::events::{emit, Event, Role};
use dmpc_runtime::machine::{build, Peer};
use dmpc_runtime::recorder::{Built, Recorder};
use dmpc_runtime::{Common, Failure, Result, WithPlant};
use dmpc_scenario::run_file::{Clock, RunSettings};
use mpc::team_kind::TrueTeam;

#[derive(Parser, Debug)]
#[command(name = "dmpc-plant", about = "True plant and referee of a dmpc run")]
struct Cli {
    #[command(flatten)]
    common: Common,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    dmpc_runtime::process_main(&cli.common.out, "plant", || {
        let team = dmpc_runtime::load(&cli.common)?;
        dmpc_runtime::with_plant(&team, &cli)
    })
}

impl WithPlant for &Cli {
    type Out = ();
    fn run<T: TrueTeam>(self, world: T, run: &RunSettings, sizes: Sizes) -> Result<()> {
        plant(&self.common, world, run, sizes)
    }
}

fn plant<T: TrueTeam>(c: &Common, world: T, run: &RunSettings, sizes: Sizes) -> Result<()> {
    let np = world.size();
    let staggered = world.timing().staggered;
    let me = Peer {
        pid: std::process::id(),
        host: dmpc_protocol::this_host(),
    };
    let built = Built::Plant { me };
    let mut machine = build::plant(world, run, &built).map_err(|f| match f {
        Failure::Unsupported(reason) => Failure::InScenario {
            file: c.scenario.clone(),
            reason,
        },
        f => f,
    })?;
    let realtime = run.clock == Clock::Realtime;
    let ports = Ports::open(c, DriverRole::Plant, sizes, (realtime, staggered))?;
    emit(&Event::Ready {
        role: Role::Plant,
        subsystem: None,
        pid: me.pid,
        kind: String::new(),
        clock: dmpc_runtime::clock_name(run.clock).into(),
        seed: run.seed,
        subsystems: np,
    });
    let mut rec = Recorder::open(&c.out, "plant").map_err(Failure::RunFolder)?;
    if c.flags.record_inputs {
        rec.record_inputs(built);
    }
    drive(
        c,
        &ports,
        &mut machine,
        &mut rec,
        WaitMode::Event,
        &mut |_| None,
    )
}
