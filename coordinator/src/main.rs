//! `dmpc-coordinator`: sequences Algorithm 4.1 across the agent processes, for every
//! team kind. Step 0: the initial plans (step 1 of the algorithm, the kind's feasible
//! solution of the centralized problem). Every later step: the token goes to each
//! subsystem the kind schedules, in planning order; an agent that misses its deadline
//! (or died) gets the kind's stand-in, its candidate checked against its subproblem;
//! then the commit tells the plant whose command counts. The coordinator is the single
//! authority on which plan of each subsystem counts. A restarted agent says hello again
//! and gets tokens again; the accepted plans are replayed to it.

use clap::Parser;
use dmpc_protocol::clock::us_between;
use dmpc_protocol::ports::{
    drain, drain_slice, each, names, notify, send, send_slice, wait, Listen, Notif, Pub, SlicePub,
    SliceSub, Sub, WaitMode,
};
use dmpc_protocol::*;
use dmpc_runtime::convert::{plan_len, view, write_plan, PlanCopy, PlanMeta};
use dmpc_runtime::events::{emit, Event, Hop, Role};
use dmpc_runtime::recorder::{PlanMsg, Record, Recorder};
use dmpc_runtime::wire::{send_command, send_commit, Measurement, Token};
use dmpc_runtime::{Common, Failure, Here, Result, WithPlanners};
use dmpc_scenario::team_scenario::{Clock, RunSettings};
use mpc::team_kind::{Held, Others, TeamKind};
use nalgebra::DVector;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// How often the coordinator checks that the agent it waits for is alive.
const LIVENESS_SLICE: Duration = Duration::from_millis(100);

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

/// What the coordinator knows of one subsystem: its agent's process, and the plan that
/// counts (made at `step` by `source`), with its message for replay.
struct Member<K: TeamKind> {
    pid: Option<u32>,
    /// The agent's host, and when it was last heard from (a hello or a plan): the
    /// liveness of an agent on another host, whose pid means nothing here.
    host: u32,
    heard: Instant,
    dead: bool,
    step: u64,
    source: u32,
    held: Option<Held<K::Plan>>,
    shared: Option<K::Shared>,
    msg: Option<PlanCopy>,
}

/// An agent's plan received but not yet taken apart, with its timings: it is decoded
/// after the next token is out, so the bookkeeping overlaps the next agent's solve.
struct Pending {
    p: usize,
    position: usize,
    msg: PlanCopy,
    sent_ns: u64,
    received_ns: u64,
    prev_done_ns: u64,
}

struct Coordinator<K: TeamKind> {
    kind: K,
    members: Vec<Member<K>>,
    plan_subs: Vec<SliceSub<PlanHeader, f64>>,
    plan_pubs: Vec<SlicePub<PlanHeader, f64>>,
    meas_subs: Vec<SliceSub<MeasurementHeader, f64>>,
    measured: Vec<VecDeque<Measurement>>,
    tokens: Vec<SlicePub<TokenHeader, u64>>,
    wakes: Vec<Notif>,
    cmd: SlicePub<CommandHeader, f64>,
    commit: SlicePub<CommitHeader, u32>,
    control: Pub<ControlMsg>,
    hello: Sub<HelloMsg>,
    plant: Notif,
    listener: Listen,
    mode: WaitMode,
    realtime: bool,
    /// A plant-ready event seen while waiting for something else.
    plant_ready: bool,
    step: u64,
    /// The flight recorder: tokens, plans taken or made, commits.
    rec: Recorder,
    /// The plant's pid and host (a resume gives up when the plant is gone: the run is
    /// over).
    plant_pid: u32,
    plant_host: u32,
    here: Here,
}

/// Whether agent `m` is up: its pid, on its host; an agent on another host by what it
/// sent lately.
fn member_alive<K: TeamKind>(here: Here, m: &Member<K>) -> bool {
    let Some(pid) = m.pid else { return false };
    here.alive(m.host, pid)
        .unwrap_or_else(|| m.heard.elapsed() < REMOTE_SILENCE)
}

/// An agent on another host that has sent nothing (its hellos come every 250 ms) for
/// this long is taken for dead (its link is down, or it is): it is stood in for
/// without waiting for its deadline, and rejoins with its next hello.
const REMOTE_SILENCE: Duration = Duration::from_secs(1);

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
        Some((name, pid)) => exited_before_connecting(c, name, *pid, &format!(" ({e})")),
        None => e,
    }
}

/// The startup failure for a launched process that died before it connected;
/// `detail` is added after the reason.
fn exited_before_connecting(c: &Common, name: &str, pid: u32, detail: &str) -> Failure {
    Failure::Startup(format!(
        "{name} (pid {pid}) exited before connecting, so the team cannot start{detail}; its log is {}",
        c.out.join(format!("{name}.stderr")).display()
    ))
}

fn coordinate<K: TeamKind>(cli: &Cli, kind: K, run: &RunSettings, sizes: Sizes) -> Result<()> {
    let c = &cli.common;
    let np = kind.size();
    let cfg = dmpc_runtime::config(c)?;
    let ports = Ports::new(&cfg, "coordinator", sizes)?;
    let open = || -> Result<Coordinator<K>> {
        Ok(Coordinator {
            members: (0..np)
                .map(|_| Member {
                    pid: None,
                    host: dmpc_protocol::this_host(),
                    heard: Instant::now(),
                    dead: false,
                    step: 0,
                    source: SOURCE_NONE,
                    held: None,
                    shared: None,
                    msg: None,
                })
                .collect(),
            plan_subs: each(np, names::plan, |n| ports.slice_subscriber(n))?,
            plan_pubs: each(np, names::plan, |n| ports.slice_publisher(n))?,
            meas_subs: each(np, names::meas, |n| ports.slice_subscriber(n))?,
            measured: (0..np).map(|_| VecDeque::new()).collect(),
            tokens: each(np, names::token, |n| ports.slice_publisher(n))?,
            wakes: each(np, names::wake, |n| ports.notifier(n))?,
            cmd: ports.slice_publisher(names::CMD)?,
            commit: ports.slice_publisher(names::COMMIT)?,
            control: ports.publisher(names::CONTROL)?,
            hello: ports.subscriber(names::HELLO)?,
            plant: ports.notifier(names::PLANT)?,
            listener: ports.listener(names::COORD)?,
            mode: if cli.spin {
                WaitMode::Spin
            } else {
                WaitMode::Event
            },
            realtime: run.clock == Clock::Realtime,
            plant_ready: false,
            step: 0,
            rec: Recorder::open(&c.out, "coordinator").map_err(Failure::RunFolder)?,
            plant_pid: 0,
            plant_host: dmpc_protocol::this_host(),
            here: Here::this(),
            kind,
        })
    };
    let mut co = open().map_err(|e| blame_dead(c, e))?;
    emit(&Event::Ready {
        role: Role::Coordinator,
        subsystem: None,
        pid: std::process::id(),
        kind: co.kind.name().into(),
        clock: dmpc_runtime::clock_name(run.clock).into(),
        seed: run.seed,
        subsystems: np,
    });
    let result = co.drive(c, run);
    let last = *result.as_ref().unwrap_or(&co.step);
    let stopped = co.shutdown(last);
    result.map(|_| ())?;
    stopped
}

impl<K: TeamKind> Coordinator<K> {
    fn np(&self) -> usize {
        self.members.len()
    }

    /// Tells every process to stop after `step`.
    fn shutdown(&self, step: u64) -> Result<()> {
        send(&self.control, |m| {
            m.kind = CONTROL_SHUTDOWN;
            m.step = step;
        })?;
        for w in &self.wakes {
            notify(w, EVENT_CONTROL)?;
        }
        notify(&self.plant, EVENT_CONTROL)?;
        Ok(())
    }

    /// Reads hellos: an agent that says hello from a new process has restarted and
    /// rejoins; the accepted plans are replayed so that it can resume from them.
    fn hellos(&mut self) -> Result<()> {
        let mut seen = Vec::new();
        drain(&self.hello, |h| seen.push(*h))?;
        let mut rejoined = false;
        for h in seen.into_iter().filter(|h| h.role == ROLE_AGENT) {
            let q = h.subsystem as usize;
            let step = self.step;
            let here = self.here;
            if let Some(m) = self.members.get_mut(q) {
                if m.pid == Some(h.pid) && m.host == h.host {
                    m.heard = Instant::now();
                    if m.dead && here.alive(h.host, h.pid).is_none() {
                        // an agent on another host heard again (its link is back)
                        emit(&Event::Rejoined {
                            step,
                            subsystem: q,
                            pid: h.pid,
                        });
                        m.dead = false;
                        rejoined = true;
                    }
                }
                // a heartbeat of the old process (drained late) is not a rejoin
                if (m.pid != Some(h.pid) || m.host != h.host)
                    && here.alive(h.host, h.pid) != Some(false)
                {
                    if m.pid.is_some() {
                        emit(&Event::Rejoined {
                            step,
                            subsystem: q,
                            pid: h.pid,
                        });
                        rejoined = true;
                    }
                    m.pid = Some(h.pid);
                    m.host = h.host;
                    m.heard = Instant::now();
                    m.dead = false;
                }
            }
        }
        if rejoined {
            for (q, m) in self.members.iter().enumerate() {
                if let Some(copy) = &m.msg {
                    send_slice(&self.plan_pubs[q], copy.payload.len(), |h, s| {
                        *h = copy.header;
                        s.copy_from_slice(&copy.payload);
                    })?;
                }
            }
        }
        Ok(())
    }

    /// Waits up to `timeout` for event `id` on `coord`, reading hellos on the way.
    fn wait_for(&mut self, id: usize, timeout: Duration) -> Result<bool> {
        if id == EVENT_PLANT_READY && std::mem::take(&mut self.plant_ready) {
            return Ok(true);
        }
        let end = Instant::now() + timeout;
        let mut ids = Vec::new();
        loop {
            let now = Instant::now();
            if now >= end {
                return Ok(false);
            }
            wait(
                &self.listener,
                self.mode,
                (end - now).min(Duration::from_millis(200)),
                &mut ids,
            )?;
            if ids.contains(&EVENT_HELLO) {
                self.hellos()?;
            }
            if id != EVENT_PLANT_READY && ids.contains(&EVENT_PLANT_READY) {
                self.plant_ready = true;
            }
            if ids.contains(&EVENT_RELAYED) {
                // data from another host: hellos among it, and maybe what we wait for
                // (the caller looks at the data)
                self.hellos()?;
            }
            if ids.contains(&id) || ids.contains(&EVENT_RELAYED) {
                if id == EVENT_PLANT_READY && ids.contains(&id) {
                    self.plant_ready = false;
                }
                return Ok(true);
            }
        }
    }

    /// Takes subsystem q's new measurements; one whose sizes are not q's is an error
    /// (checked here, on arrival, for every use).
    fn drain_measurements(&mut self, q: usize) -> Result<()> {
        let list = &mut self.measured[q];
        let first_new = list.len();
        drain_slice(&self.meas_subs[q], |h, s| {
            list.extend(Measurement::read(h, s))
        })?;
        let dims = self.kind.dims(q);
        if let Some(m) = list
            .iter()
            .skip(first_new)
            .find(|m| (m.z.len(), m.u_in_force.len()) != dims)
        {
            return Err(Failure::Message(format!(
                "the measurement of subsystem {q} at step {} has dimensions {:?}, expected {dims:?}",
                m.step,
                (m.z.len(), m.u_in_force.len())
            )));
        }
        while list.len() > 4 {
            list.pop_front();
        }
        Ok(())
    }

    /// The newest step at least `k` every subsystem has been measured at (the plant may
    /// be further in realtime, after an overrun), and those measurements.
    fn measurements(&mut self, k: u64) -> Result<(u64, Vec<Measurement>)> {
        for q in 0..self.np() {
            self.drain_measurements(q)?;
            self.bypassed(q, k)?;
        }
        let newest = self
            .measured
            .iter()
            .map(|l| l.iter().map(|m| m.step).filter(|&s| s >= k).max())
            .collect::<Option<Vec<u64>>>()
            .and_then(|v| v.into_iter().min())
            .ok_or_else(|| {
                Failure::Message(format!(
                    "no measurement of every subsystem at step {k} or later"
                ))
            })?;
        let xs = self
            .measured
            .iter()
            .enumerate()
            .map(|(q, l)| {
                l.iter().find(|m| m.step == newest).cloned().ok_or_else(|| {
                    Failure::Message(format!("no measurement of subsystem {q} at step {newest}"))
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok((newest, xs))
    }

    /// True when every subsystem has been measured at step k or later.
    /// The first subsystem of the order has its measurement of step k (what a
    /// plant-ready means with offsets in realtime).
    fn measured_first(&mut self, k: u64) -> Result<bool> {
        let first = self.kind.timing().order[0];
        self.drain_measurements(first)?;
        Ok(self.measured[first].iter().any(|m| m.step >= k))
    }

    fn measured_all(&mut self, k: u64) -> Result<bool> {
        for q in 0..self.np() {
            self.drain_measurements(q)?;
        }
        Ok(self.measured.iter().all(|l| l.iter().any(|m| m.step >= k)))
    }

    /// An error when the plant has measured subsystem q after step k without us: it
    /// flew on (the agents' continuations), so the run is to be resumed.
    fn bypassed(&self, q: usize, k: u64) -> Result<()> {
        match self.measured[q]
            .iter()
            .find(|m| m.step > k && !m.coordinated)
        {
            Some(m) => Err(Failure::Bypassed { step: m.step }),
            None => Ok(()),
        }
    }

    /// Subsystem q's measurement of step k, waiting up to `timeout` for it (with delays
    /// it is taken at q's own instant); returns its instant too.
    fn measurement_of(
        &mut self,
        q: usize,
        k: u64,
        timeout: Duration,
    ) -> Result<(u64, DVector<f64>, DVector<f64>)> {
        let end = Instant::now() + timeout;
        loop {
            self.drain_measurements(q)?;
            self.bypassed(q, k)?;
            if let Some(m) = self.measured[q].iter().find(|m| m.step == k) {
                return Ok((m.measured_ns, m.z.clone(), m.u_in_force.clone()));
            }
            if let Some(m) = self.measured[q].iter().find(|m| m.step > k) {
                return Err(Failure::Overrun {
                    what: format!("measured subsystem {q} at step {}", m.step),
                    step: k,
                });
            }
            if Instant::now() >= end {
                return Err(Failure::Message(format!(
                    "no measurement of subsystem {q} at step {k}"
                )));
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }

    /// Publishes `held` as the coordinator's plan for q at step k, with its command.
    fn publish_own(&mut self, q: usize, k: u64, status: u32, held: Held<K::Plan>) -> Result<()> {
        let record = self.kind.encode(q, &held.plan, &held.from);
        let meta = PlanMeta {
            step: k,
            subsystem: q as u32,
            source: SOURCE_COORDINATOR,
            status,
            token_sent_ns: 0,
            woke_ns: 0,
            solve_ns: 0,
        };
        let mut copy = None;
        send_slice(&self.plan_pubs[q], plan_len(&record), |h, s| {
            write_plan(h, s, meta, &record);
            copy = Some(PlanCopy {
                header: *h,
                payload: s.to_vec(),
            });
        })?;
        if let Some(c) = &copy {
            self.rec
                .record(&Record::Plan(PlanMsg::of(&c.header, &c.payload)));
        }
        send_command(
            &self.cmd,
            k,
            q,
            SOURCE_COORDINATOR,
            &self.kind.command(k as usize, q, &held),
            self.kind.leaves(&held.plan),
        )?;
        self.kind.adopted(k as usize, q, &held.plan);
        if self.realtime {
            notify(&self.plant, EVENT_COMMAND)?;
        }
        let m = &mut self.members[q];
        m.step = k;
        m.source = SOURCE_COORDINATOR;
        m.shared = Some(self.kind.share(q, &held.plan));
        m.held = Some(held);
        m.msg = copy;
        Ok(())
    }

    /// Takes an accepted agent plan apart (the members' plans stay current for stand-ins
    /// and replays) and logs the hop.
    fn settle(&mut self, pending: &mut Option<Pending>) -> Result<()> {
        let Some(pd) = pending.take() else {
            return Ok(());
        };
        let p = pd.p;
        let v = view(&pd.msg.header, &pd.msg.payload).ok_or_else(|| {
            Failure::Message(format!(
                "the plan message of subsystem {p} has inconsistent lengths"
            ))
        })?;
        let plan = self.kind.decode(p, &v)?;
        let shared = self.kind.decode_shared(p, &v)?;
        let from = DVector::from_column_slice(v.from);
        self.kind.adopted(pd.msg.header.step as usize, p, &plan);
        let m = &mut self.members[p];
        m.held = Some(Held { plan, from });
        m.shared = Some(shared);
        let msg = &pd.msg.header;
        // stamps of an agent on another host are on its clock: only differences of its own
        // stamps (its busy time) and of ours (the round trip) mean anything here
        let remote = msg.host != self.here.0;
        let local = |us: f64| if remote { f64::NAN } else { us };
        emit(&Event::Hop(Hop {
            step: msg.step,
            subsystem: p,
            position: pd.position,
            stand_in: false,
            dead: false,
            status: msg.status,
            fallback: msg.status == STATUS_FALLBACK,
            hop_us: local(us_between(pd.sent_ns, msg.woke_ns)),
            handoff_us: local(us_between(pd.prev_done_ns, msg.woke_ns)),
            reply_us: local(us_between(msg.published_ns, pd.received_ns)),
            host: msg.host,
            round_trip_us: us_between(pd.sent_ns, pd.received_ns),
            busy_us: us_between(msg.woke_ns, msg.published_ns),
            solve_us: msg.solve_ns as f64 / 1e3,
            arrival: Some(msg.arrival as usize),
        }));
        self.rec
            .record(&Record::Plan(PlanMsg::of(&pd.msg.header, &pd.msg.payload)));
        m.msg = Some(pd.msg);
        Ok(())
    }

    fn send_token(&mut self, k: u64, p: usize, position: usize, order: &[usize]) -> Result<()> {
        let named: Vec<(u64, u32)> = self.members.iter().map(|m| (m.step, m.source)).collect();
        Token::send(&self.tokens[p], k, p, position, order, &named)?;
        notify(&self.wakes[p], EVENT_TOKEN)?;
        self.rec.record(&Record::Token {
            step: k,
            holder: p,
            position,
            order: order.to_vec(),
            named,
        });
        Ok(())
    }

    fn drive(&mut self, c: &Common, run: &RunSettings) -> Result<u64> {
        let np = self.np();
        let Some(joined) =
            wait_connected(&self.listener, &self.hello, np, run.startup_timeout_s, c)?
        else {
            return Ok(0);
        };
        for (m, peer) in self.members.iter_mut().zip(joined.agents) {
            if let Some((pid, host)) = peer {
                (m.pid, m.host, m.heard) = (Some(pid), host, Instant::now());
            }
        }
        // the initial solve has no deadline: the plant waits for it
        let plant_timeout = Duration::from_secs_f64(run.deadline_ms / 1e3 * np as f64 + 600.0);
        (self.plant_pid, self.plant_host) = joined.plant;
        let mut k = if joined.plant_started {
            // a run that flew on without a coordinator: take it over
            self.resume(plant_timeout)?
        } else {
            send(&self.control, |m| {
                m.kind = CONTROL_START;
                m.pid = std::process::id();
                m.host = dmpc_protocol::this_host();
            })?;
            notify(&self.plant, EVENT_CONTROL)?;
            0
        };
        if k == u64::MAX {
            return Ok(self.step);
        }
        while k < run.steps as u64 {
            match self.run_step(c, run, k, plant_timeout) {
                Ok(Some(end)) => return Ok(end),
                Ok(None) => k += 1,
                // paused or slow past the coordinator timeout: the team flew on
                Err(Failure::Bypassed { .. }) => {
                    k = self.resume(plant_timeout)?;
                    if k == u64::MAX {
                        return Ok(self.step);
                    }
                }
                Err(e) => return Err(e),
            }
        }
        emit(&Event::Done {
            steps: run.steps as u64,
            all_arrived: false,
        });
        Ok(run.steps as u64)
    }

    /// Takes over a run that flew on without a coordinator (this one restarted, or
    /// back from a pause): asks every agent for its standing plan, waits for the first
    /// step the plant sequences by it again and returns it (`u64::MAX` when the plant
    /// is gone: the run ended while no coordinator ran). No centralized solve: the
    /// standing plans (candidate continuations) are feasible together (Theorem 4.1).
    fn resume(&mut self, plant_timeout: Duration) -> Result<u64> {
        let np = self.np();
        // what the plant measured before this request is from before: the first step
        // that is ours is one it begins after (a paused coordinator keeps its pid)
        for q in 0..np {
            self.drain_measurements(q)?;
            self.measured[q].clear();
        }
        send(&self.control, |m| {
            m.kind = CONTROL_RESUME;
            m.pid = std::process::id();
            m.host = dmpc_protocol::this_host();
            m.step = self.step;
        })?;
        notify(&self.plant, EVENT_CONTROL)?;
        for w in &self.wakes {
            notify(w, EVENT_CONTROL)?;
        }
        let end = Instant::now() + plant_timeout;
        // the first step the plant measures as ours again
        let k = loop {
            if Instant::now() > end {
                return Err(Failure::Message(
                    "resume: the plant sequenced no step by this coordinator".into(),
                ));
            }
            if self.here.gone(self.plant_host, self.plant_pid) {
                // the run ended (e.g. every UAV arrived) while no coordinator ran
                return Ok(u64::MAX);
            }
            self.wait_for(EVENT_PLANT_READY, Duration::from_millis(100))?;
            for q in 0..np {
                self.drain_measurements(q)?;
            }
            // the first step the plant measures as sequenced by us (one measured as
            // coordinated before the loss names the coordinator then)
            let first = self.kind.timing().order[0];
            let me = std::process::id();
            if let Some(m) = self.measured[first]
                .iter()
                .filter(|m| m.coordinated && m.sequencer == me)
                .min_by_key(|m| m.step)
            {
                break m.step;
            }
        };

        // every agent's newest plan (each publishes its standing plan on the resume;
        // plans go out before their commands, so those of step k − 1 are all out)
        let mut newest: Vec<Option<PlanCopy>> = (0..np).map(|_| None).collect();
        let settle_by = Instant::now() + Duration::from_millis(500);
        loop {
            for (q, slot) in newest.iter_mut().enumerate() {
                drain_slice(&self.plan_subs[q], |h, s| {
                    if slot.as_ref().is_none_or(|c| h.step >= c.header.step) {
                        *slot = Some(PlanCopy {
                            header: *h,
                            payload: s.to_vec(),
                        });
                    }
                })?;
            }
            let current = newest
                .iter()
                .all(|m| m.as_ref().is_some_and(|m| m.header.step + 1 >= k));
            let all = newest.iter().all(Option::is_some);
            if current || (all && Instant::now() > settle_by) {
                break;
            }
            if Instant::now() > end {
                let missing: Vec<usize> = (0..np).filter(|&q| newest[q].is_none()).collect();
                return Err(Failure::Message(format!(
                    "resume at step {k}: no standing plan from subsystem(s) {missing:?}"
                )));
            }
            self.wait_for(usize::MAX, Duration::from_millis(20))?;
        }
        let mut steps = Vec::with_capacity(np);
        for (q, copy) in newest.into_iter().enumerate() {
            let copy = copy.expect("every plan is there");
            let v = view(&copy.header, &copy.payload).ok_or_else(|| {
                Failure::Message(format!(
                    "the standing plan of subsystem {q} has inconsistent lengths"
                ))
            })?;
            let plan = self.kind.decode(q, &v)?;
            let shared = self.kind.decode_shared(q, &v)?;
            let from = DVector::from_column_slice(v.from);
            self.kind.adopted(copy.header.step as usize, q, &plan);
            steps.push(Some(copy.header.step));
            self.rec
                .record(&Record::Plan(PlanMsg::of(&copy.header, &copy.payload)));
            let m = &mut self.members[q];
            m.step = copy.header.step;
            m.source = copy.header.source;
            m.held = Some(Held { plan, from });
            m.shared = Some(shared);
            m.msg = Some(copy);
            m.dead = !member_alive(self.here, m);
        }
        emit(&Event::Resumed {
            step: k,
            plans: steps,
        });
        // the plant-ready of step k has been seen
        self.plant_ready = true;
        self.step = k;
        Ok(k)
    }

    /// Step k of the run; `Some(k)` when the mission is over at k.
    fn run_step(
        &mut self,
        c: &Common,
        run: &RunSettings,
        k: u64,
        plant_timeout: Duration,
    ) -> Result<Option<u64>> {
        let np = self.np();
        let deadline = Duration::from_secs_f64(run.deadline_ms / 1e3);
        let period = Duration::from_secs_f64(run.period_ms / 1e3);
        let timing = self.kind.timing();
        let staggered_realtime = timing.staggered && self.realtime;
        // model time within a step → wall ns
        let wall_ns = |t: f64| (t / timing.period * run.period_ms * 1e6) as u64;
        {
            self.step = k;
            let until = Instant::now() + plant_timeout;
            loop {
                let left = until.saturating_duration_since(Instant::now());
                if !self.wait_for(EVENT_PLANT_READY, left)? {
                    return Err(Failure::Message(format!(
                        "the plant did not publish the measurements of step {k}"
                    )));
                }
                // a plant-ready of an earlier step (seen late, after a resume) is not
                // this step's: every measurement of it is out when it is (with offsets
                // in realtime, the first's only: the step then waits for each)
                if (staggered_realtime && self.measured_first(k)?) || self.measured_all(k)? {
                    break;
                }
            }
            let step_start = now_ns();
            let changes = self.kind.sync_to(k as usize)?;
            if changes.reordered {
                emit(&Event::Reorder {
                    step: k,
                    order: self.kind.schedule(k as usize, None).unwrap_or_default(),
                });
            }
            if !changes.moved.is_empty() {
                emit(&Event::GoalChange {
                    step: k,
                    subsystems: changes.moved.clone(),
                });
            }
            // with offsets (realtime), only the first subsystem in the order is measured
            // by now; the step's wall start follows from that measurement's instant
            let mut step_wall_ns = 0u64;
            let (seen, states) =
                if staggered_realtime && k > 0 && !self.kind.schedule_needs_states() {
                    // none scheduled: the mission is over (the check below says so)
                    if let Some(&first) = self.kind.schedule(k as usize, None)?.first() {
                        let (at, ..) = self.measurement_of(first, k, period)?;
                        step_wall_ns = at.saturating_sub(wall_ns(timing.measure[first]));
                    }
                    (k, None)
                } else {
                    let (s, xs) = self.measurements(k)?;
                    (s, Some(xs))
                };
            if seen > k && !self.realtime {
                // the lockstep plant waits for our commit: one that is ahead began the
                // run without us (we restarted and heard a stale hello)
                return Err(Failure::Bypassed { step: seen });
            }
            if seen > k {
                // realtime: the plant moved on while the team was still planning.
                // Algorithm 4.1 needs every step planned (each plan shifts the previous)
                return Err(Failure::Overrun {
                    what: format!("reached step {seen}"),
                    step: k,
                });
            }
            let zs: Option<Vec<DVector<f64>>> = states
                .as_ref()
                .map(|v| v.iter().map(|m| m.z.clone()).collect());
            let order = self.kind.schedule(k as usize, zs.as_deref())?;
            if order.is_empty() {
                emit(&Event::Done {
                    steps: k,
                    all_arrived: true,
                });
                return Ok(Some(k));
            }
            if k == 0 {
                let states = states.expect("step 0 waits for every measurement");
                // the initial problem plans from the same estimates as the agents
                let estimates: Vec<DVector<f64>> = states
                    .iter()
                    .enumerate()
                    .map(|(q, m)| self.kind.estimate(q, &m.z, &m.u_in_force))
                    .collect();
                let t0 = Instant::now();
                let initial = self.kind.initial_plans(&order, &estimates)?;
                emit(&Event::Initial {
                    solve_us: t0.elapsed().as_secs_f64() * 1e6,
                    binaries: initial.detail.binaries,
                });
                for (q, plan) in initial.plans {
                    let from = estimates[q].clone();
                    self.publish_own(q, k, STATUS_INITIAL, Held { plan, from })?;
                }
            } else if let Some(p) = self.plan_step(
                k,
                &order,
                &changes.moved,
                step_start,
                step_wall_ns,
                deadline,
                period,
                &wall_ns,
                staggered_realtime,
                &timing,
            )? {
                emit(&Event::Step {
                    step: k,
                    wall_us: us_between(step_start, now_ns()),
                    scheduled: order.len(),
                    dead: self.dead(),
                    infeasible: true,
                });
                return Err(Failure::Infeasible {
                    subsystem: p,
                    step: k,
                });
            }
            let sources: Vec<u32> = self
                .members
                .iter()
                .enumerate()
                .map(|(q, m)| {
                    if order.contains(&q) && m.step == k {
                        m.source
                    } else {
                        SOURCE_NONE
                    }
                })
                .collect();
            send_commit(&self.commit, k, &sources)?;
            self.rec.record(&Record::Commit {
                step: k,
                sources: sources.clone(),
            });
            // the plans of the step are what the agents' recordings refer to
            self.rec.flush();
            notify(&self.plant, EVENT_COMMIT)?;
            emit(&Event::Step {
                step: k,
                wall_us: us_between(step_start, now_ns()),
                scheduled: order.len(),
                dead: self.dead(),
                infeasible: false,
            });
            if !dmpc_runtime::watched_alive(c) {
                return Err(Failure::LauncherGone);
            }
        }
        let _ = np;
        Ok(None)
    }

    fn dead(&self) -> Vec<usize> {
        (0..self.np()).filter(|&q| self.members[q].dead).collect()
    }

    /// Step k ≥ 1: the token through `order`; returns the subsystem left with no
    /// feasible plan, if any.
    #[allow(clippy::too_many_arguments)]
    fn plan_step(
        &mut self,
        k: u64,
        order: &[usize],
        moved: &[usize],
        step_start: u64,
        step_wall_ns: u64,
        deadline: Duration,
        period: Duration,
        wall_ns: &dyn Fn(f64) -> u64,
        staggered_realtime: bool,
        timing: &mpc::team_kind::Timing,
    ) -> Result<Option<usize>> {
        let mut pending: Option<Pending> = None;
        let mut prev_done_ns = step_start;
        let here = self.here;
        let mut infeasible = None;
        for (position, &p) in order.iter().enumerate() {
            let sent_ns = now_ns();
            let mut got: Option<PlanCopy> = None;
            if self.members[p].dead {
                self.settle(&mut pending)?;
            } else {
                self.send_token(k, p, position, order)?;
                self.settle(&mut pending)?;
                // the deadline is on the shared monotonic clock: a plan published after
                // it is refused even if it reaches us before we decide (with offsets,
                // realtime: the end of the agent's allowance, kT + t̄_p)
                let deadline_ns = if staggered_realtime {
                    step_wall_ns + wall_ns(timing.apply[p])
                } else {
                    sent_ns + deadline.as_nanos() as u64
                };
                let end =
                    Instant::now() + Duration::from_nanos(deadline_ns.saturating_sub(now_ns()));
                let mut late = false;
                while got.is_none() && !late {
                    let left = end.saturating_duration_since(Instant::now());
                    // in slices, so that a dead agent is noticed within one
                    let replied = self.wait_for(agent_event(p), left.min(LIVENESS_SLICE))?;
                    drain_slice(&self.plan_subs[p], |h, s| {
                        if h.step == k && h.source == SOURCE_AGENT {
                            // judged on this host's clock: a stamp from another
                            // host counts as its arrival
                            if here.stamp(h.host, h.published_ns, now_ns()) <= deadline_ns {
                                got = Some(PlanCopy {
                                    header: *h,
                                    payload: s.to_vec(),
                                });
                            } else {
                                late = true;
                            }
                        }
                    })?;
                    // only a pid on this host can be seen gone while the agent holds
                    // the token: one on another host says nothing while it solves (a
                    // MILP may take longer than the silence that marks it dead), so
                    // it gets its whole deadline
                    let m = &self.members[p];
                    let gone = m.pid.is_none_or(|pid| here.gone(m.host, pid));
                    if got.is_none() && (left <= LIVENESS_SLICE || (!replied && gone)) {
                        break;
                    }
                }
            }
            let received_ns = now_ns();
            match got {
                Some(msg) => {
                    if msg.header.status == STATUS_INFEASIBLE {
                        infeasible = Some(p);
                    }
                    // the next token names this plan
                    self.members[p].step = k;
                    self.members[p].source = SOURCE_AGENT;
                    let published_ns = msg.header.published_ns;
                    pending = Some(Pending {
                        p,
                        position,
                        msg,
                        sent_ns,
                        received_ns,
                        prev_done_ns,
                    });
                    prev_done_ns = published_ns;
                    if infeasible.is_some() {
                        self.settle(&mut pending)?;
                        break;
                    }
                }
                None => {
                    let alive = member_alive(here, &self.members[p]);
                    if !alive && !self.members[p].dead {
                        self.members[p].dead = true;
                        emit(&Event::AgentDead {
                            step: k,
                            subsystem: p,
                        });
                    } else if alive {
                        emit(&Event::DeadlineMissed {
                            step: k,
                            subsystem: p,
                        });
                    }
                    self.settle(&mut pending)?;
                    // the candidate from the accepted plan and the state the agent would
                    // have planned from
                    let (_, z, u) = self.measurement_of(p, k, period)?;
                    let x = self.kind.estimate(p, &z, &u);
                    let cand = {
                        let plans: Vec<Option<&K::Shared>> = self
                            .members
                            .iter()
                            .enumerate()
                            .map(|(q, m)| if q == p { None } else { m.shared.as_ref() })
                            .collect();
                        let others = Others {
                            order,
                            position,
                            plans: &plans,
                        };
                        let previous = self.members[p]
                            .held
                            .as_ref()
                            .filter(|_| !moved.contains(&p));
                        self.kind.stand_in(p, &x, &others, previous)?
                    };
                    let status = if cand.is_some() {
                        STATUS_STAND_IN
                    } else {
                        STATUS_INFEASIBLE
                    };
                    emit(&Event::Hop(Hop {
                        step: k,
                        subsystem: p,
                        position,
                        stand_in: true,
                        dead: self.members[p].dead,
                        status,
                        fallback: true,
                        hop_us: f64::NAN,
                        handoff_us: f64::NAN,
                        reply_us: f64::NAN,
                        host: self.here.0,
                        round_trip_us: f64::NAN,
                        busy_us: f64::NAN,
                        solve_us: f64::NAN,
                        arrival: None,
                    }));
                    let Some(plan) = cand else {
                        infeasible = Some(p);
                        break;
                    };
                    self.publish_own(p, k, STATUS_STAND_IN, Held { plan, from: x })?;
                    // on disk at once: an agent restarted while no coordinator runs
                    // continues from the plan that counted for it, maybe this one
                    self.rec.flush();
                    prev_done_ns = now_ns();
                }
            }
        }
        self.settle(&mut pending)?;
        Ok(infeasible)
    }
}

/// The pids the launcher recorded (`pids.json` in the run folder), read once it exists,
/// and when each process not yet connected was first seen dead.
#[derive(Default)]
struct Launched {
    pids: Option<std::collections::HashMap<String, u32>>,
    dead_since: std::collections::HashMap<String, Instant>,
}

/// How long a process seen dead may still connect (a restart by hand from
/// `commands.json` gets a new pid) before the startup fails.
const DEAD_AT_STARTUP_GRACE: Duration = Duration::from_secs(1);

impl Launched {
    /// The first of `waiting` (names as in `pids.json`) whose process has been dead for
    /// [`DEAD_AT_STARTUP_GRACE`]. Without a `pids.json` (processes started by hand)
    /// nothing is known and nothing is reported.
    fn dead_before_connecting(
        &mut self,
        out: &std::path::Path,
        waiting: &[String],
    ) -> Option<(String, u32)> {
        if self.pids.is_none() {
            self.pids = dmpc_runtime::launched_pids(out);
        }
        let pids = self.pids.as_ref()?;
        let now = Instant::now();
        for name in waiting {
            let Some(&pid) = pids.get(name) else { continue };
            if dmpc_protocol::runs::process_alive(pid) {
                self.dead_since.remove(name);
                continue;
            }
            let since = *self.dead_since.entry(name.clone()).or_insert(now);
            if now.duration_since(since) >= DEAD_AT_STARTUP_GRACE {
                return Some((name.clone(), pid));
            }
        }
        None
    }
}

/// Who is connected: the agents' pids, and whether the plant's run has already begun
/// (a restarted coordinator then resumes it).
struct Joined {
    /// Pid and host of each agent, and of the plant.
    agents: Vec<Option<(u32, u32)>>,
    plant: (u32, u32),
    plant_started: bool,
}

/// True when the plant's log says it finished (`plant_done`).
fn plant_finished(c: &Common) -> bool {
    dmpc_runtime::events::read(&c.out.join("plant.jsonl"))
        .iter()
        .any(|e| matches!(e, Event::PlantDone(_)))
}

/// Waits until the plant and all `np` agents have said hello (or the startup timeout
/// passes, or one of them dies first: an error naming who). `None`: the plant has
/// already finished the run (this coordinator was restarted too late to sequence).
fn wait_connected(
    listener: &Listen,
    hello: &Sub<HelloMsg>,
    np: usize,
    startup_timeout_s: f64,
    c: &Common,
) -> Result<Option<Joined>> {
    let start = Instant::now();
    let startup = Duration::from_secs_f64(startup_timeout_s);
    let mut pids: Vec<Option<(u32, u32)>> = vec![None; np];
    let mut plant_pid = None;
    let mut plant_started = false;
    let mut launched = Launched::default();
    loop {
        let mut ids = Vec::new();
        wait(
            listener,
            WaitMode::Event,
            Duration::from_millis(100),
            &mut ids,
        )?;
        drain(hello, |h| match h.role {
            ROLE_AGENT if (h.subsystem as usize) < np => {
                pids[h.subsystem as usize] = Some((h.pid, h.host))
            }
            ROLE_PLANT => {
                plant_pid = Some((h.pid, h.host));
                plant_started |= h.flags & HELLO_STARTED != 0;
            }
            _ => {}
        })?;
        if plant_pid.is_some() && pids.iter().all(Option::is_some) {
            emit(&Event::Connected {
                agents: np,
                startup_ms: start.elapsed().as_secs_f64() * 1e3,
            });
            return Ok(Some(Joined {
                agents: pids,
                plant: plant_pid.unwrap_or_default(),
                plant_started,
            }));
        }
        // a process that died before connecting is not waited for (issue 16: a SIGKILL
        // right after start used to cost the whole startup timeout)
        let mut waiting: Vec<String> = (0..np)
            .filter(|&q| pids[q].is_none())
            .map(|q| format!("agent-{q}"))
            .collect();
        if plant_pid.is_none() {
            waiting.push("plant".into());
        }
        if let Some((name, pid)) = launched.dead_before_connecting(&c.out, &waiting) {
            if plant_finished(c) {
                // a coordinator restarted after the run flew to its end without one
                // (the agents, which end with it, may be the first seen gone)
                return Ok(None);
            }
            return Err(exited_before_connecting(c, &name, pid, ""));
        }
        if start.elapsed() > startup || !dmpc_runtime::watched_alive(c) {
            let missing: Vec<usize> = (0..np).filter(|&q| pids[q].is_none()).collect();
            return Err(Failure::Startup(format!(
                "after {:.0} s, not connected: {}agents {missing:?}",
                start.elapsed().as_secs_f64(),
                if plant_pid.is_none() { "plant, " } else { "" }
            )));
        }
    }
}
