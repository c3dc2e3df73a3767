//! `dmpc-plant`: the true world and the referee, for every team kind
//! ([`mpc::team_kind::TrueTeam`]). Publishes measurements, applies commands, draws the
//! seeded bounded disturbances in the order the in-process simulations draw them,
//! checks the true constraints and logs every violation and every measurement → command
//! latency. This file only keeps time; the dynamics and the referee are the kind's.
//!
//! Per step k, subsystems are measured in the kind's order; each subsystem's command of
//! step k − 1 is settled just before its measurement of step k: on time, late (it acts
//! from its arrival, the previous command holding until then), or missing (the previous
//! command holds). Without delays every subsystem is measured at `kT`; with
//! `[run.timing]` (Algorithm 4.2) subsystem p at `kT + t_p`, its command applying from
//! `kT + t̄_p`. Step k − 1 is refereed once every interval of it is settled.
//!
//! Clocks: `lockstep` — virtual time, each step waits for the coordinator's commit,
//! every command on time: the numbers of the in-process run for the same seed;
//! `realtime` — wall-clock period, commands act from their arrival. Step 0 (the initial
//! solve of Algorithm 4.1) is always waited for; the realtime clock starts after it.

use clap::Parser;
use dmpc_protocol::clock::us_between;
use dmpc_protocol::ports::{
    deliver_history, drain, drain_slice, each, names, notify, send, wait, Listen, Notif, Pub,
    SlicePub, SliceSub, Sub, WaitMode,
};
use dmpc_protocol::*;
use dmpc_runtime::events::{emit, Event, PlantDone, Refereed, Role};
use dmpc_runtime::recorder::{Record, Recorder};
use dmpc_runtime::wire::Measurement;
use dmpc_runtime::{Common, Failure, Here, Result, WithPlant};
use dmpc_scenario::team_scenario::{Clock, RunSettings};
use mpc::team_kind::{StateDigest, TrueTeam};
use nalgebra::DVector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::time::{Duration, Instant};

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

/// The services of the plant.
struct PlantPorts {
    meas: Vec<SlicePub<MeasurementHeader, f64>>,
    cmd: SliceSub<CommandHeader, f64>,
    commit: SliceSub<CommitHeader, u32>,
    control: Sub<ControlMsg>,
    hello: Pub<HelloMsg>,
    coord: Notif,
    listener: Listen,
    wakes: Vec<Notif>,
}

impl PlantPorts {
    fn open(c: &Common, sizes: Sizes) -> Result<Self> {
        let cfg = dmpc_runtime::config(c)?;
        let ports = Ports::new(&cfg, "plant", sizes)?;
        let np = sizes.agents;
        Ok(Self {
            meas: each(np, names::meas, |n| ports.slice_publisher(n))?,
            cmd: ports.slice_subscriber(names::CMD)?,
            commit: ports.slice_subscriber(names::COMMIT)?,
            control: ports.subscriber(names::CONTROL)?,
            hello: ports.publisher(names::HELLO)?,
            coord: ports.notifier(names::COORD)?,
            listener: ports.listener(names::PLANT)?,
            wakes: each(np, names::wake, |n| ports.notifier(n))?,
        })
    }

    /// "The plant is up"; `step`: where a started run is (a coordinator that connects
    /// then resumes it).
    fn hello(&self, step: Option<u64>) -> Result<()> {
        send(&self.hello, |h| {
            h.sent_ns = now_ns();
            h.role = ROLE_PLANT;
            h.pid = std::process::id();
            h.host = dmpc_protocol::this_host();
            h.flags = if step.is_some() { HELLO_STARTED } else { 0 };
            h.step = step.unwrap_or(0);
        })?;
        notify(&self.coord, EVENT_HELLO)?;
        Ok(())
    }

    /// Heartbeats until the coordinator has everyone connected. `Some(pid)`: start,
    /// sequenced by the coordinator `pid`; `None`: the coordinator said stop first.
    fn handshake(&self, c: &Common, startup_timeout_s: f64) -> Result<Option<(u32, u32)>> {
        let mut ids = Vec::new();
        let startup = Instant::now();
        loop {
            self.hello(None)?;
            wait(
                &self.listener,
                WaitMode::Event,
                Duration::from_millis(200),
                &mut ids,
            )?;
            let (mut start, mut stop) = (None, false);
            drain(&self.control, |m| {
                if m.kind == CONTROL_START {
                    start = Some((m.pid, m.host));
                }
                stop |= m.kind == CONTROL_SHUTDOWN;
            })?;
            if stop {
                emit(&Event::Shutdown { step: Some(0) });
                return Ok(None);
            }
            if start.is_some() {
                return Ok(start);
            }
            if !dmpc_runtime::watched_alive(c)
                || startup.elapsed().as_secs_f64() > startup_timeout_s + 5.0
            {
                return Err(Failure::Startup("no start from the coordinator".into()));
            }
        }
    }
}

/// A command for (step, subsystem) as it reached the plant.
#[derive(Clone)]
struct Arrival {
    step: u64,
    /// The sender's CLOCK_MONOTONIC stamp: the coordinator judges deadlines by the same
    /// clock, so an accepted plan's command is on time.
    at_ns: u64,
    source: u32,
    u: DVector<f64>,
    /// The subsystem's last command.
    leaves: bool,
}

/// What the plant has heard from the team so far.
struct Inbox {
    arrivals: Vec<Vec<Arrival>>,
    /// Committed source per subsystem, by step.
    commits: Vec<(u64, Vec<u32>)>,
    /// The coordinator's shutdown: it committed the steps before this one and no more.
    stop_at: Option<u64>,
    /// The pid of a coordinator that asked to take the run over (`CONTROL_RESUME`).
    /// The pid and host of a coordinator that asks to resume.
    resume: Option<(u32, u32)>,
    /// When the last commit came.
    last_commit: Instant,
}

impl Inbox {
    fn drain(&mut self, io: &PlantPorts) -> Result<()> {
        let np = self.arrivals.len();
        // in the reverse of the order they are sent (command, commit, control), so that
        // whatever is seen first has everything it refers to already queued
        drain(&io.control, |m| {
            if m.kind == CONTROL_SHUTDOWN {
                self.stop_at = Some(self.stop_at.map_or(m.step, |s| s.min(m.step)));
            }
            if m.kind == CONTROL_RESUME {
                self.resume = Some((m.pid, m.host));
            }
        })?;
        drain_slice(&io.commit, |h, s| {
            if s.len() == np {
                self.commits.push((h.step, s.to_vec()));
                self.last_commit = Instant::now();
            }
        })?;
        drain_slice(&io.cmd, |h, s| {
            let q = h.subsystem as usize;
            if q < np {
                self.arrivals[q].push(Arrival {
                    step: h.step,
                    // on this host's clock (a command from another host: on arrival)
                    at_ns: Here::this().stamp(h.host, h.sent_ns, now_ns()),
                    source: h.source,
                    u: DVector::from_column_slice(s),
                    leaves: h.leaves != 0,
                });
            }
        })?;
        Ok(())
    }

    /// True when the coordinator said it stops before committing step k.
    fn stops_before(&self, k: u64) -> bool {
        self.stop_at.is_some_and(|s| s <= k)
    }

    fn committed(&self, k: u64) -> Option<&Vec<u32>> {
        self.commits
            .iter()
            .rev()
            .find(|(s, _)| *s == k)
            .map(|(_, v)| v)
    }

    /// The command of subsystem q for step k: the committed source's; before the commit
    /// is known, the coordinator's stand-in if there is one (it exists only when the
    /// agent's plan was refused), else the agent's. Older arrivals are dropped.
    fn take(&mut self, q: usize, k: u64) -> Option<Arrival> {
        let source = self.committed(k).map(|v| v[q]);
        let list = &mut self.arrivals[q];
        let of_step = |a: &&Arrival| a.step == k;
        let chosen = match source {
            Some(s) => list.iter().filter(of_step).find(|a| a.source == s),
            None => list
                .iter()
                .filter(of_step)
                .find(|a| a.source == SOURCE_COORDINATOR)
                .or_else(|| list.iter().filter(of_step).min_by_key(|a| a.at_ns)),
        }
        .cloned();
        list.retain(|a| a.step > k);
        self.commits.retain(|(s, _)| *s + 4 > k);
        chosen
    }

    /// The subsystems of `expected` with no command for step k yet.
    fn without_command(&self, k: u64, expected: &[usize]) -> Vec<usize> {
        expected
            .iter()
            .copied()
            .filter(|&q| !self.arrivals[q].iter().any(|a| a.step == k))
            .collect()
    }

    /// Sleeps until `until`, draining on wake-ups.
    fn sleep_until(&mut self, io: &PlantPorts, until: Instant) -> Result<()> {
        let mut ids = Vec::new();
        loop {
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return self.drain(io);
            }
            wait(&io.listener, WaitMode::Event, left, &mut ids)?;
            self.drain(io)?;
        }
    }
}

/// Whether the coordinator sequences the run, as the plant sees it. A lost coordinator
/// (its pid gone, or no commit within the coordinator timeout) is flown around: the
/// measurements say so, the agents fly their candidate continuations (Theorem 4.1) and
/// the plant applies them; a coordinator that asks to resume sequences again from the
/// next step the plant begins.
struct Sequencer {
    pid: u32,
    /// The coordinator's host: its pid is checked only there.
    host: u32,
    here: Here,
    coordinated: bool,
    timeout: Duration,
}

impl Sequencer {
    fn lose(&mut self, k: u64, reason: String) {
        self.coordinated = false;
        emit(&Event::CoordinatorLost { step: k, reason });
    }

    /// At the start of step k ≥ 1: notices a lost coordinator, takes a resuming one back.
    fn begin(&mut self, k: u64, inbox: &mut Inbox, realtime: bool) {
        if let Some((pid, host)) = inbox.resume.take() {
            if (!self.coordinated || (pid, host) != (self.pid, self.host))
                && !self.here.gone(host, pid)
            {
                (self.pid, self.host) = (pid, host);
                self.coordinated = true;
                inbox.last_commit = Instant::now();
                emit(&Event::CoordinatorResumed { step: k, pid });
                return;
            }
        }
        if !self.coordinated {
            return;
        }
        if self.here.gone(self.host, self.pid) {
            self.lose(k, format!("the coordinator (pid {}) is gone", self.pid));
        } else if realtime && inbox.last_commit.elapsed() > self.timeout {
            self.lose(
                k,
                format!(
                    "no commit for {:.0} ms (the coordinator timeout)",
                    inbox.last_commit.elapsed().as_secs_f64() * 1e3
                ),
            );
        }
    }

    /// Lockstep: waits until step k can be applied — its commit, or, with the
    /// coordinator lost (before or while waiting), a command from every subsystem of
    /// `expected`. Returns false when the coordinator said stop before committing k.
    fn await_step(
        &mut self,
        k: u64,
        expected: &[usize],
        inbox: &mut Inbox,
        io: &PlantPorts,
        c: &Common,
    ) -> Result<bool> {
        let mut ids = Vec::new();
        let mut since = Instant::now();
        loop {
            if self.coordinated && inbox.committed(k).is_some() {
                return Ok(true);
            }
            if !self.coordinated && inbox.without_command(k, expected).is_empty() {
                return Ok(true);
            }
            wait(
                &io.listener,
                WaitMode::Event,
                Duration::from_millis(100),
                &mut ids,
            )?;
            inbox.drain(io)?;
            // The commit may arrive in the same drain as the coordinator's exit (it
            // commits the last step, says stop and ends): a committed step is applied,
            // whatever the pid says now.
            if self.coordinated && inbox.committed(k).is_some() {
                return Ok(true);
            }
            if inbox.stops_before(k) && inbox.committed(k).is_none() {
                return Ok(false);
            }
            if !dmpc_runtime::watched_alive(c) {
                return Err(Failure::LauncherGone);
            }
            let gone = self.here.gone(self.host, self.pid);
            if k == 0 {
                // no plan exists yet to continue from
                if gone && inbox.committed(0).is_none() {
                    return Err(Failure::Message(format!(
                        "the coordinator (pid {}) died before the initial plans (Algorithm 4.1 step 1): nothing to fly",
                        self.pid
                    )));
                }
                continue;
            }
            if self.coordinated && (gone || since.elapsed() > self.timeout) {
                self.lose(
                    k,
                    if gone {
                        format!("the coordinator (pid {}) is gone", self.pid)
                    } else {
                        format!(
                            "no commit of step {k} within {:.0} ms (the coordinator timeout)",
                            self.timeout.as_secs_f64() * 1e3
                        )
                    },
                );
                since = Instant::now();
            } else if !self.coordinated {
                // an agent restarted meanwhile has missed this step's measurement, and
                // a coordinator restarted meanwhile looks for us
                for &q in &inbox.without_command(k, expected) {
                    deliver_history(&io.meas[q])?;
                    notify(&io.wakes[q], EVENT_MEAS)?;
                }
                io.hello(Some(k))?;
            }
            if !self.coordinated && since.elapsed() > 2 * self.timeout {
                // an agent that cannot see the coordinator's pid (restarted after the
                // start) flies once its own timeout from its measurement has passed
                return Err(Failure::Message(format!(
                    "step {k}: no command from subsystem(s) {:?} within {:.0} ms: the coordinator is lost and their agents sent no continuation",
                    inbox.without_command(k, expected),
                    2.0 * self.timeout.as_secs_f64() * 1e3
                )));
            }
        }
    }
}

/// Running totals of the referee and of the clock.
#[derive(Default)]
struct Totals {
    violations: usize,
    overruns: usize,
    missed: usize,
    digest: StateDigest,
}

fn plant<T: TrueTeam>(c: &Common, mut world: T, run: &RunSettings, sizes: Sizes) -> Result<()> {
    let realtime = run.clock == Clock::Realtime;
    if realtime {
        world
            .supports_late_commands()
            .map_err(|reason| Failure::InScenario {
                file: c.scenario.clone(),
                reason,
            })?;
    }
    let np = world.size();
    let io = PlantPorts::open(c, sizes)?;
    emit(&Event::Ready {
        role: Role::Plant,
        subsystem: None,
        pid: std::process::id(),
        kind: String::new(),
        clock: dmpc_runtime::clock_name(run.clock).into(),
        seed: run.seed,
        subsystems: np,
    });
    let Some((coordinator, coordinator_host)) = io.handshake(c, run.startup_timeout_s)? else {
        return Ok(());
    };
    let mut seq = Sequencer {
        pid: coordinator,
        host: coordinator_host,
        here: Here::this(),
        coordinated: true,
        timeout: run.coordinator_timeout(np),
    };
    let timing = world.timing();
    let staggered_realtime = timing.staggered && realtime;
    let period = Duration::from_secs_f64(run.period_ms / 1e3);
    let pace = if realtime {
        period
    } else {
        Duration::from_secs_f64(run.pace_ms / 1e3)
    };
    // model time → wall time within a step
    let wall = |t: f64| period.mul_f64(t / timing.period);
    // subsystems measured at one instant together; with delays, one at a time
    let groups: Vec<Vec<usize>> = if timing.staggered {
        timing.order.iter().map(|&p| vec![p]).collect()
    } else {
        vec![timing.order.clone()]
    };
    let mut rng = ChaCha8Rng::seed_from_u64(run.seed);
    let mut inbox = Inbox {
        arrivals: vec![Vec::new(); np],
        commits: Vec::new(),
        stop_at: None,
        resume: None,
        last_commit: Instant::now(),
    };
    let mut totals = Totals::default();
    let mut rec = Recorder::open(&c.out, "plant").map_err(Failure::RunFolder)?;
    // the wall instant of step 1's start (set when step 0 is committed)
    let mut t0 = Instant::now();
    let mut t0_ns = now_ns();
    // the instant (CLOCK_MONOTONIC ns) each subsystem's last measurement stands for
    let mut measured_ns = vec![0u64; np];
    // the subsystems that got a command at the step being settled
    let mut commanded: Vec<usize> = Vec::new();
    let steps = run.steps as u64;
    let mut over = false;
    let mut last = 0u64;
    // lockstep: the least wall time of a step is `pace`, counted from the last start
    let mut last_start = Instant::now();
    for k in 0..=steps {
        let start = if realtime {
            t0 + pace * (k.saturating_sub(1) as u32)
        } else {
            last_start + pace
        };
        last_start = start.max(Instant::now());
        let mut latency_us = vec![-1.0; np];
        let mut late_ms = vec![0.0; np];
        let mut expected: Vec<usize> = Vec::new();
        if k > 0 && k < steps {
            inbox.drain(&io)?;
            seq.begin(k, &mut inbox, realtime);
            if !seq.coordinated {
                // a coordinator that restarts connects and resumes from here
                io.hello(Some(k))?;
            }
        }
        for (gi, group) in groups.iter().enumerate() {
            if k > 0 && (realtime || !pace.is_zero()) {
                inbox.sleep_until(&io, start + wall(timing.measure[group[0]]))?;
            } else {
                inbox.drain(&io)?;
            }
            if k > 0 && inbox.stops_before(k - 1) {
                // realtime: step k − 1 was never committed (the run failed or was cut)
                emit(&Event::Shutdown { step: Some(last) });
                return done(&mut world, last, &totals, false);
            }
            if k > 0 {
                for &p in group {
                    let (u, late, leaves) = settle_command(
                        &mut inbox,
                        p,
                        k - 1,
                        commanded.contains(&p) && world.expects_command((k - 1) as usize, p),
                        realtime,
                        measured_ns[p],
                        &timing,
                        &wall,
                        run,
                        &mut totals,
                        (&mut latency_us[p], &mut late_ms[p]),
                    )?;
                    world.settle((k - 1) as usize, p, u.as_ref(), late, leaves)?;
                    rec.record(&Record::Applied {
                        step: k - 1,
                        subsystem: p,
                        u: u.map(|u| u.as_slice().to_vec()),
                        late,
                    });
                }
            }
            if k == steps {
                continue;
            }
            if gi == 0 {
                // empty: the mission is over; the measurements still go out, so that the
                // coordinator sees it too
                expected = world.begin_step(k as usize, &mut rng)?;
                over = expected.is_empty();
            }
            if over && !seq.coordinated {
                // no coordinator to tell: the mission just ends
                break;
            }
            for (pos, &p) in group.iter().enumerate() {
                let s = world.measure(k as usize, p)?;
                // the instant the sample stands for: its scheduled time with delays in
                // realtime (the dynamics take it there; the send is a little later)
                let at = if staggered_realtime && k > 0 {
                    t0_ns + (pace * (k - 1) as u32 + wall(timing.measure[p])).as_nanos() as u64
                } else {
                    now_ns()
                };
                let m = Measurement {
                    step: k,
                    measured_ns: at,
                    z: s.z,
                    u_in_force: s.u_in_force,
                    irregular: s.irregular,
                    coordinated: seq.coordinated,
                    sequencer: seq.pid,
                };
                m.send(&io.meas[p], p)?;
                rec.record(&Record::Measured {
                    step: k,
                    subsystem: p,
                    z: m.z.as_slice().to_vec(),
                    u_in_force: m.u_in_force.as_slice().to_vec(),
                    coordinated: m.coordinated,
                });
                measured_ns[p] = at;
                if !seq.coordinated {
                    // no token will come: the agent flies its continuation now
                    notify(&io.wakes[p], EVENT_MEAS)?;
                } else if staggered_realtime && k > 0 {
                    // the agent may already hold the token and wait for this
                    notify(&io.wakes[p], EVENT_MEAS)?;
                    if gi == 0 && pos == 0 {
                        notify(&io.coord, EVENT_PLANT_READY)?;
                    }
                }
            }
        }
        // the coordinator may plan step k while step k − 1 is refereed
        if k < steps && (over || !staggered_realtime || k == 0) {
            notify(&io.coord, EVENT_PLANT_READY)?;
        }
        if k > 0 {
            let r = world.referee((k - 1) as usize)?;
            totals.digest.add_step(&r);
            if r.violated {
                totals.violations += 1;
                emit(&Event::Violation {
                    step: k - 1,
                    margin: r.margin,
                });
            }
            emit(&Event::Refereed(Refereed {
                step: k - 1,
                margin: r.margin,
                violated: r.violated,
                states: r.states,
                controls: r.controls,
                latency_us,
                late_ms,
                flying: r.flying,
                min_sample_separation: r.min_sample_separation,
                min_continuous_separation: r.min_continuous_separation,
            }));
            last = k;
        }
        if k == steps || over {
            break;
        }
        if inbox.stops_before(k) {
            emit(&Event::Shutdown { step: Some(last) });
            return done(&mut world, last, &totals, false);
        }
        commanded = expected;
        if !realtime || k == 0 {
            // wait for the commit of step k (or, without a coordinator, its commands)
            // those that still take a command: with offsets, a UAV whose last command
            // said it leaves is known only once its interval was settled
            let needed: Vec<usize> = commanded
                .iter()
                .copied()
                .filter(|&q| world.expects_command(k as usize, q))
                .collect();
            if !seq.await_step(k, &needed, &mut inbox, &io, c)? {
                emit(&Event::Shutdown { step: Some(k) });
                return done(&mut world, last, &totals, false);
            }
            if k == 0 {
                t0 = Instant::now();
                // lockstep too: step 1 comes a pace after step 0 is committed, not after
                // the plant started (the initial centralized solve can take longer)
                last_start = t0;
                // the realtime clock starts here; step 0 is on time by definition (its
                // commands act from the first instant, `settle_command`)
                t0_ns = now_ns();
            }
        }
        if !dmpc_runtime::watched_alive(c) {
            return Err(Failure::LauncherGone);
        }
    }
    if over {
        emit(&Event::Shutdown { step: Some(last) });
    }
    done(&mut world, last, &totals, over)
}

/// The command that acts over subsystem p's interval of step `k`, how late (model time
/// after its application instant) and whether it is p's last; logs overruns and missed
/// commands.
#[allow(clippy::too_many_arguments)]
fn settle_command(
    inbox: &mut Inbox,
    p: usize,
    k: u64,
    expected: bool,
    realtime: bool,
    measured_ns: u64,
    timing: &mpc::team_kind::Timing,
    wall: &dyn Fn(f64) -> Duration,
    run: &RunSettings,
    totals: &mut Totals,
    (latency_us, late_ms): (&mut f64, &mut f64),
) -> Result<(Option<DVector<f64>>, f64, bool)> {
    if !expected {
        // not scheduled (a UAV that has arrived): no command
        inbox.take(p, k);
        return Ok((None, 0.0, false));
    }
    let Some(a) = inbox.take(p, k) else {
        if !realtime {
            return Err(Failure::Message(format!(
                "step {k}: no command for subsystem {p} from the committed source"
            )));
        }
        totals.missed += 1;
        emit(&Event::CommandMissed {
            step: k,
            subsystem: p,
        });
        return Ok((None, 0.0, false));
    };
    *latency_us = us_between(measured_ns, a.at_ns);
    if !realtime || k == 0 {
        return Ok((Some(a.u), 0.0, a.leaves));
    }
    let apply_ns = measured_ns + wall(timing.allowance(p)).as_nanos() as u64;
    let period_s = run.period_ms / 1e3;
    let late = a.at_ns.saturating_sub(apply_ns) as f64 / 1e9 / period_s * timing.period;
    if late >= timing.period - timing.allowance(p) {
        // only by timer jitter: it arrived as the next measurement is due
        totals.missed += 1;
        emit(&Event::CommandMissed {
            step: k,
            subsystem: p,
        });
        return Ok((None, 0.0, false));
    }
    *late_ms = late / timing.period * run.period_ms;
    if late > 0.0 && timing.staggered {
        totals.overruns += 1;
        emit(&Event::Overrun {
            step: k,
            subsystem: p,
            late_ms: *late_ms,
            allowance_ms: timing.allowance(p) / timing.period * run.period_ms,
        });
    }
    Ok((Some(a.u), late, a.leaves))
}

fn done<T: TrueTeam>(world: &mut T, steps: u64, totals: &Totals, all_arrived: bool) -> Result<()> {
    emit(&Event::PlantDone(PlantDone {
        steps,
        violations: totals.violations,
        overruns: totals.overruns,
        commands_missed: totals.missed,
        state_digest: totals.digest.hex(),
        all_arrived,
        summary: world.summary(steps as usize),
    }));
    Ok(())
}
