//! `dmpc-plant`: the true world and the referee. Integrates every subsystem's true
//! dynamics with seeded bounded disturbances from its W_p, publishes measurements,
//! applies commands (zero-order hold), checks the team constraints on the true states
//! and logs every violation and every measurement → command-applied latency.
//!
//! Clocks: `lockstep` — virtual time, each step waits for the coordinator's commit,
//! deterministic (the same disturbance sequence as `mpc::dmpc::simulate_team` for the
//! same seed); `realtime` — wall-clock period T: a command acts from the moment it
//! arrives (the previous one holds until then), exactly integrated on the continuous
//! model, and its lateness is logged.
//!
//! A `[run.timing]` team (Algorithm 4.2) runs in [`timed`]: each subsystem measured at
//! its own offset, its command applied after its computation allowance, overruns logged.

use clap::Parser;
use dmpc_protocol::clock::us_between;
use dmpc_protocol::ports::{self, drain, names, notify, send, wait, Pub, Sub, WaitMode};
use dmpc_protocol::*;
use dmpc_runtime::{Common, Failure, Result};
use dmpc_scenario::team_scenario::Clock;
use mpc::dmpc::referee;
use mpc::sets::SetSampler;
use mpc::system::propagate_piecewise;
use nalgebra::DVector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::time::{Duration, Instant};
use tracing::{info, warn};

mod timed;
mod uav;

#[derive(Parser, Debug)]
#[command(name = "dmpc-plant", about = "True plant and referee of a dmpc run")]
struct Cli {
    #[command(flatten)]
    common: Common,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    if let Err(e) = dmpc_runtime::init_logging(&cli.common.out, "plant") {
        eprintln!("plant: {e}");
        return std::process::ExitCode::FAILURE;
    }
    match run(&cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!(event = "failure", reason = %e);
            eprintln!("plant: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// A command seen by the plant: when it arrived and what it says.
#[derive(Clone)]
struct Arrival {
    at_ns: u64,
    source: u32,
    u: DVector<f64>,
}

/// The services of the plant (the same for every kind of team); `ports` opens more.
struct PlantPorts {
    ports: Ports,
    meas: Vec<Pub<MeasurementMsg>>,
    cmd: Sub<CommandMsg>,
    commit: Sub<CommitMsg>,
    control: Sub<ControlMsg>,
    hello: Pub<HelloMsg>,
    coord: ports::Notif,
    listener: ports::Listen,
}

impl PlantPorts {
    fn open(c: &Common, np: usize) -> Result<Self> {
        let cfg = dmpc_runtime::config(c)?;
        let ports = Ports::new(&cfg, "plant", np)?;
        Ok(Self {
            meas: (0..np)
                .map(|q| ports.publisher(&names::meas(q)))
                .collect::<std::result::Result<_, _>>()?,
            cmd: ports.subscriber(names::CMD)?,
            commit: ports.subscriber(names::COMMIT)?,
            control: ports.subscriber(names::CONTROL)?,
            hello: ports.publisher(names::HELLO)?,
            coord: ports.notifier(names::COORD)?,
            listener: ports.listener(names::PLANT)?,
            ports,
        })
    }
}

/// The plant's side of startup: heartbeats until the coordinator has everyone
/// connected. True: start; false: the coordinator said stop first.
fn handshake(
    c: &Common,
    hello: &Pub<HelloMsg>,
    coord: &ports::Notif,
    listener: &ports::Listen,
    control: &Sub<ControlMsg>,
    startup_timeout_s: f64,
) -> Result<bool> {
    let mut ids = Vec::new();
    let startup = Instant::now();
    loop {
        send(hello, |h| {
            h.sent_ns = now_ns();
            h.role = ROLE_PLANT;
            h.pid = std::process::id();
        })?;
        notify(coord, EVENT_HELLO)?;
        wait(
            listener,
            WaitMode::Event,
            Duration::from_millis(200),
            &mut ids,
        )?;
        let (mut start, mut stop) = (false, false);
        drain(control, |m| {
            start |= m.kind == CONTROL_START;
            stop |= m.kind == CONTROL_SHUTDOWN;
        })?;
        if stop {
            info!(event = "shutdown", step = 0);
            return Ok(false);
        }
        if start {
            return Ok(true);
        }
        if !dmpc_runtime::watched_alive(c)
            || startup.elapsed().as_secs_f64() > startup_timeout_s + 5.0
        {
            return Err(Failure("startup: no start from the coordinator".into()));
        }
    }
}

fn run(cli: &Cli) -> Result<()> {
    let c = &cli.common;
    if dmpc_runtime::is_uav_file(&c.scenario) {
        return uav::run(c);
    }
    let loaded = dmpc_runtime::load_team(c)?;
    let spec = &loaded.spec;
    let np = spec.subsystems.len();
    let run = &loaded.run;
    if run.clock == Clock::Realtime {
        if let Some(q) = loaded.continuous.iter().position(Option::is_none) {
            return Err(Failure(format!(
                "{}: the realtime clock applies late commands part-way through a step, which needs \
                 a continuous-time model; subsystem {q} has none (use model = \"double-integrator\" \
                 or \"continuous\", or the lockstep clock)",
                c.scenario.display()
            )));
        }
    }
    let samplers = spec
        .subsystems
        .iter()
        .map(|s| SetSampler::new(&s.disturbance, loaded.scenario.sim.disturbance))
        .collect::<mpc::Result<Vec<_>>>()?;
    let mut rng = ChaCha8Rng::seed_from_u64(run.seed);
    let PlantPorts {
        ports,
        meas,
        cmd,
        commit,
        control,
        hello,
        coord,
        listener,
    } = PlantPorts::open(c, np)?;
    info!(event = "ready", pid = std::process::id(), clock = ?run.clock, seed = run.seed);
    if !handshake(
        c,
        &hello,
        &coord,
        &listener,
        &control,
        run.startup_timeout_s,
    )? {
        return Ok(());
    }
    let mut ids = Vec::new();
    if let Some(t) = &loaded.timed {
        let wakes = (0..np)
            .map(|q| ports.notifier(&names::wake(q)))
            .collect::<std::result::Result<Vec<_>, _>>()?;
        let io = timed::Io {
            meas: &meas,
            cmd: &cmd,
            commit: &commit,
            control: &control,
            coord: &coord,
            listener: &listener,
            wakes: &wakes,
        };
        return timed::run(c, &loaded, t, &io);
    }
    let mut xs = loaded.x0.clone();
    let mut u_held: Vec<DVector<f64>> = spec
        .subsystems
        .iter()
        .map(|s| DVector::zeros(s.system.nu()))
        .collect();
    let period = Duration::from_secs_f64(run.period_ms / 1e3);
    // the realtime clock starts once step 0 (the initial centralized solve of Algorithm
    // 4.1, which may take longer than a period) is committed
    let mut t0 = Instant::now();
    let mut violations = 0usize;
    // set when the coordinator said stop; a step it committed first is still applied
    let mut stopping = false;
    for k in 0..run.steps as u64 {
        let pace = match run.clock {
            Clock::Realtime => period,
            Clock::Lockstep => Duration::from_secs_f64(run.pace_ms / 1e3),
        };
        if k > 0 {
            std::thread::sleep(
                (t0 + pace * (k - 1) as u32).saturating_duration_since(Instant::now()),
            );
        }
        // step 0 is always waited for, like lockstep
        let clock = if k == 0 { Clock::Lockstep } else { run.clock };
        let step_ns = now_ns();
        for (q, x) in xs.iter().enumerate() {
            send(&meas[q], |m| {
                m.step = k;
                m.subsystem = q as u32;
                m.nx = x.len() as u32;
                m.x[..x.len()].copy_from_slice(x.as_slice());
                m.measured_ns = step_ns;
            })?;
        }
        notify(&coord, EVENT_PLANT_READY)?;
        // collect commands until the commit (lockstep) or the end of the period (realtime)
        let mut arrivals: Vec<Vec<Arrival>> = vec![Vec::new(); np];
        let mut committed: Option<CommitMsg> = None;
        let end = Instant::now() + period;
        loop {
            let timeout = match clock {
                Clock::Lockstep => Duration::from_millis(500),
                Clock::Realtime => end.saturating_duration_since(Instant::now()),
            };
            wait(&listener, WaitMode::Event, timeout, &mut ids)?;
            let now = now_ns();
            // in the reverse of the order they are sent (command, commit, control), so
            // that whatever we see first has everything it refers to already queued
            drain(&control, |m| stopping |= m.kind == CONTROL_SHUTDOWN)?;
            drain(&commit, |m| {
                if m.step == k {
                    committed = Some(*m);
                }
            })?;
            drain(&cmd, |m| {
                let q = m.subsystem as usize;
                if m.step == k && q < np {
                    arrivals[q].push(Arrival {
                        // lockstep: the agent's send time (the plant waits for the commit)
                        at_ns: if run.clock == Clock::Lockstep {
                            m.sent_ns
                        } else {
                            now
                        },
                        source: m.source,
                        u: DVector::from_column_slice(&m.u[..m.nu as usize]),
                    });
                }
            })?;
            if stopping && committed.is_none() {
                info!(event = "shutdown", step = k);
                return Ok(());
            }
            if !dmpc_runtime::watched_alive(c) {
                return Err(Failure("the launcher is gone".into()));
            }
            match clock {
                Clock::Lockstep if committed.is_some() => break,
                Clock::Realtime if Instant::now() >= end => break,
                _ => {}
            }
        }
        // the commands in force: the committed source's (lockstep), or each in arrival order
        let mut applied = Vec::with_capacity(np);
        let mut latency_us = Vec::with_capacity(np);
        let mut next = Vec::with_capacity(np);
        for q in 0..np {
            let chosen: Vec<&Arrival> = match &committed {
                Some(cm) => arrivals[q]
                    .iter()
                    .filter(|a| a.source == cm.source[q])
                    .take(1)
                    .collect(),
                None => arrivals[q].iter().collect(),
            };
            let sys = &spec.subsystems[q].system;
            let x_next = match clock {
                Clock::Lockstep => {
                    let a = chosen.first().ok_or_else(|| {
                        Failure(format!(
                            "step {k}: no command for subsystem {q} from the committed source"
                        ))
                    })?;
                    latency_us.push(us_between(step_ns, a.at_ns));
                    applied.push(a.u.clone());
                    sys.step(&xs[q], &a.u)
                }
                Clock::Realtime => {
                    let m = loaded.continuous[q].as_ref().expect("checked at start");
                    let tp = period.as_nanos() as f64;
                    let mut segs: Vec<(f64, &DVector<f64>)> = Vec::new();
                    let mut t = 0.0;
                    let mut u = &u_held[q];
                    for a in &chosen {
                        let at = (a.at_ns.saturating_sub(step_ns) as f64).min(tp);
                        segs.push(((at - t) / tp * m.dt, u));
                        t = at;
                        u = &a.u;
                    }
                    segs.push(((tp - t) / tp * m.dt, u));
                    match chosen.first() {
                        Some(a) => latency_us.push(us_between(step_ns, a.at_ns)),
                        None => {
                            latency_us.push(-1.0);
                            warn!(event = "command_missed", step = k, subsystem = q);
                        }
                    }
                    applied.push(u.clone());
                    let xn = propagate_piecewise(&m.ac, &m.bc, &xs[q], &segs)?;
                    u_held[q] = u.clone();
                    xn
                }
            };
            next.push(x_next);
        }
        let verdict = referee(spec, &xs, &applied);
        if verdict.violated {
            violations += 1;
            warn!(event = "violation", step = k, margin = verdict.margin);
        }
        info!(
            event = "step",
            step = k,
            margin = verdict.margin,
            violated = verdict.violated,
            states = ?xs.iter().map(|x| x.as_slice().to_vec()).collect::<Vec<_>>(),
            controls = ?applied.iter().map(|u| u.as_slice().to_vec()).collect::<Vec<_>>(),
            latency_us = ?latency_us,
        );
        // disturbances in subsystem order, as the in-process simulation draws them
        for (q, x) in next.into_iter().enumerate() {
            xs[q] = x + samplers[q].sample(&mut rng);
        }
        if stopping {
            info!(event = "shutdown", step = k);
            break;
        }
        if k == 0 {
            t0 = Instant::now();
        }
    }
    info!(event = "done", steps = run.steps, violations);
    Ok(())
}
