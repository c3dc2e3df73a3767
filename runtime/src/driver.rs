//! The process driver of a protocol machine ([`crate::machine`]) over iceoryx2: one
//! loop for every role. It waits on the role's event service (for a wake-up or the
//! machine's timer, and at most [`LIVENESS_SLICE`] so watched pids are looked at), feeds
//! every message that arrived to the machine as an input, polls it, and carries the
//! outputs out: publishes messages (stamped with this host's monotonic clock) and wakes
//! their receivers, logs events, writes the flight recorder. Every protocol decision is
//! the machine's; this file only moves bytes and keeps time.

use crate::convert::PlanCopy;
use crate::events::{emit, Event};
use crate::machine::{
    Command, Commit, Control, Hello, Input, Machine, Msg, Nanos, Output, Peer, Service,
};
use crate::recorder::{Record, Recorder};
use crate::wire::{send_command, send_commit, Measurement, Token};
use crate::{Common, Failure, Result};
use dmpc_protocol::ports::{
    deliver_history, drain, drain_slice, each, names, notify, send, send_slice, wait, Listen,
    Notif, Pub, SlicePub, SliceSub, Sub, WaitMode,
};
use dmpc_protocol::*;
use std::time::Duration;

/// The longest a driver waits without looking at the pids it watches.
pub const LIVENESS_SLICE: Duration = Duration::from_millis(100);

/// The role a driver runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The plant (`dmpc-plant`).
    Plant,
    /// The coordinator (`dmpc-coordinator`).
    Coordinator,
    /// The agent of a subsystem (`dmpc-agent`).
    Agent(usize),
}

/// The role's iceoryx2 ports: what it publishes, what it reads, whom it wakes.
pub struct Ports {
    role: Role,
    np: usize,
    realtime: bool,
    staggered: bool,
    listener: Listen,
    meas_pubs: Vec<SlicePub<MeasurementHeader, f64>>,
    meas_subs: Vec<(usize, SliceSub<MeasurementHeader, f64>)>,
    token_pubs: Vec<SlicePub<TokenHeader, u64>>,
    token_sub: Option<SliceSub<TokenHeader, u64>>,
    plan_pubs: Vec<(usize, SlicePub<PlanHeader, f64>)>,
    plan_subs: Vec<SliceSub<PlanHeader, f64>>,
    cmd_pub: Option<SlicePub<CommandHeader, f64>>,
    cmd_sub: Option<SliceSub<CommandHeader, f64>>,
    commit_pub: Option<SlicePub<CommitHeader, u32>>,
    commit_sub: Option<SliceSub<CommitHeader, u32>>,
    control_pub: Option<Pub<ControlMsg>>,
    control_sub: Option<Sub<ControlMsg>>,
    hello_pub: Option<Pub<HelloMsg>>,
    hello_sub: Option<Sub<HelloMsg>>,
    coord: Option<Notif>,
    plant: Option<Notif>,
    wakes: Vec<Notif>,
}

impl Ports {
    /// Opens the ports of `role` for a team of `np` subsystems.
    pub fn open(c: &Common, role: Role, sizes: Sizes, timing: (bool, bool)) -> Result<Self> {
        let (realtime, staggered) = timing;
        let np = sizes.agents;
        let cfg = crate::config(c)?;
        let name = match role {
            Role::Plant => "plant".to_string(),
            Role::Coordinator => "coordinator".to_string(),
            Role::Agent(p) => format!("agent-{p}"),
        };
        let ports = dmpc_protocol::Ports::new(&cfg, &name, sizes)?;
        let mut p = Self {
            role,
            np,
            realtime,
            staggered,
            listener: ports.listener(
                match role {
                    Role::Plant => names::PLANT.to_string(),
                    Role::Coordinator => names::COORD.to_string(),
                    Role::Agent(q) => names::wake(q),
                }
                .as_str(),
            )?,
            meas_pubs: Vec::new(),
            meas_subs: Vec::new(),
            token_pubs: Vec::new(),
            token_sub: None,
            plan_pubs: Vec::new(),
            plan_subs: Vec::new(),
            cmd_pub: None,
            cmd_sub: None,
            commit_pub: None,
            commit_sub: None,
            control_pub: None,
            control_sub: None,
            hello_pub: None,
            hello_sub: None,
            coord: None,
            plant: None,
            wakes: Vec::new(),
        };
        match role {
            Role::Plant => {
                p.meas_pubs = each(np, names::meas, |n| ports.slice_publisher(n))?;
                p.cmd_sub = Some(ports.slice_subscriber(names::CMD)?);
                p.commit_sub = Some(ports.slice_subscriber(names::COMMIT)?);
                p.control_sub = Some(ports.subscriber(names::CONTROL)?);
                p.hello_pub = Some(ports.publisher(names::HELLO)?);
                p.coord = Some(ports.notifier(names::COORD)?);
                p.wakes = each(np, names::wake, |n| ports.notifier(n))?;
            }
            Role::Coordinator => {
                p.plan_subs = each(np, names::plan, |n| ports.slice_subscriber(n))?;
                p.plan_pubs = each(np, names::plan, |n| ports.slice_publisher(n))?
                    .into_iter()
                    .enumerate()
                    .collect();
                p.meas_subs = each(np, names::meas, |n| ports.slice_subscriber(n))?
                    .into_iter()
                    .enumerate()
                    .collect();
                p.token_pubs = each(np, names::token, |n| ports.slice_publisher(n))?;
                p.wakes = each(np, names::wake, |n| ports.notifier(n))?;
                p.cmd_pub = Some(ports.slice_publisher(names::CMD)?);
                p.commit_pub = Some(ports.slice_publisher(names::COMMIT)?);
                p.control_pub = Some(ports.publisher(names::CONTROL)?);
                p.hello_sub = Some(ports.subscriber(names::HELLO)?);
                p.plant = Some(ports.notifier(names::PLANT)?);
            }
            Role::Agent(q) => {
                p.token_sub = Some(ports.slice_subscriber(&names::token(q))?);
                p.meas_subs = vec![(q, ports.slice_subscriber(&names::meas(q))?)];
                p.plan_subs = each(np, names::plan, |n| ports.slice_subscriber(n))?;
                p.control_sub = Some(ports.subscriber(names::CONTROL)?);
                p.plan_pubs = vec![(q, ports.slice_publisher(&names::plan(q))?)];
                p.cmd_pub = Some(ports.slice_publisher(names::CMD)?);
                p.hello_pub = Some(ports.publisher(names::HELLO)?);
                p.coord = Some(ports.notifier(names::COORD)?);
                p.plant = Some(ports.notifier(names::PLANT)?);
            }
        }
        Ok(p)
    }

    /// Every message that arrived, in the order the machine should see them: controls,
    /// commits, commands (the reverse of the order they are sent, so that whatever is
    /// seen first has what it refers to queued), then hellos, measurements, plans,
    /// tokens.
    fn drain(&self, into: &mut Vec<Msg>) -> Result<()> {
        let np = self.np;
        if let Some(s) = &self.control_sub {
            drain(s, |m| {
                let peer = Peer {
                    pid: m.pid,
                    host: m.host,
                };
                match m.kind {
                    CONTROL_SHUTDOWN => into.push(Msg::Control(Control::Shutdown { step: m.step })),
                    CONTROL_START => into.push(Msg::Control(Control::Start { coordinator: peer })),
                    CONTROL_RESUME => into.push(Msg::Control(Control::Resume {
                        coordinator: peer,
                        step: m.step,
                    })),
                    _ => {}
                }
            })?;
        }
        if let Some(s) = &self.commit_sub {
            drain_slice(s, |h, v| {
                into.push(Msg::Commit(Commit {
                    step: h.step,
                    sources: v.to_vec(),
                }))
            })?;
        }
        if let Some(s) = &self.cmd_sub {
            drain_slice(s, |h, v| {
                into.push(Msg::Command(Command {
                    step: h.step,
                    subsystem: h.subsystem as usize,
                    source: h.source,
                    u: nalgebra::DVector::from_column_slice(v),
                    leaves: h.leaves != 0,
                    sent_ns: h.sent_ns,
                    host: h.host,
                }))
            })?;
        }
        if let Some(s) = &self.hello_sub {
            drain(s, |h| {
                into.push(Msg::Hello(Hello {
                    role: h.role,
                    subsystem: h.subsystem as usize,
                    peer: Peer {
                        pid: h.pid,
                        host: h.host,
                    },
                    started: (h.flags & HELLO_STARTED != 0).then_some(h.step),
                }))
            })?;
        }
        for (q, s) in &self.meas_subs {
            drain_slice(s, |h, v| {
                if let Some(m) = Measurement::read(h, v) {
                    into.push(Msg::Measurement { subsystem: *q, m });
                }
            })?;
        }
        for s in &self.plan_subs {
            drain_slice(s, |h, v| {
                if (h.subsystem as usize) < np {
                    into.push(Msg::Plan(PlanCopy {
                        header: *h,
                        payload: v.to_vec(),
                    }));
                }
            })?;
        }
        if let Some(s) = &self.token_sub {
            drain_slice(s, |h, v| {
                if let Some(t) = Token::read(h, v) {
                    into.push(Msg::Token(t));
                }
            })?;
        }
        Ok(())
    }

    /// Publishes `m` (stamped now, on this host) and wakes its receivers.
    fn publish(&self, m: &Msg, wake_plant: bool) -> Result<()> {
        let host = dmpc_protocol::this_host();
        match m {
            Msg::Measurement { subsystem, m } => {
                let Some(publisher) = self.meas_pubs.get(*subsystem) else {
                    return Ok(());
                };
                m.send(publisher, *subsystem)?;
                // no token will come without a coordinator, and with offsets in
                // realtime the agent may hold the token already
                if !m.coordinated || (self.staggered && self.realtime && m.step > 0) {
                    notify(&self.wakes[*subsystem], EVENT_MEAS)?;
                }
            }
            Msg::Token(t) => {
                let named: Vec<(u64, u32)> = t
                    .use_step
                    .iter()
                    .copied()
                    .zip(t.use_source.iter().copied())
                    .collect();
                Token::send(
                    &self.token_pubs[t.holder],
                    t.step,
                    t.holder,
                    t.position,
                    &t.order,
                    &named,
                )?;
                notify(&self.wakes[t.holder], EVENT_TOKEN)?;
            }
            Msg::Plan(c) => {
                let q = c.header.subsystem as usize;
                let Some((_, publisher)) = self.plan_pubs.iter().find(|(p, _)| *p == q) else {
                    return Ok(());
                };
                send_slice(publisher, c.payload.len(), |h, s| {
                    *h = c.header;
                    s.copy_from_slice(&c.payload);
                    h.published_ns = now_ns();
                    h.host = host;
                })?;
                if let (Role::Agent(p), Some(coord)) = (self.role, &self.coord) {
                    notify(coord, agent_event(p))?;
                }
            }
            Msg::Command(c) => {
                if let Some(publisher) = &self.cmd_pub {
                    send_command(publisher, c.step, c.subsystem, c.source, &c.u, c.leaves)?;
                }
                if wake_plant || self.realtime {
                    if let Some(plant) = &self.plant {
                        notify(plant, EVENT_COMMAND)?;
                    }
                }
            }
            Msg::Commit(c) => {
                if let Some(publisher) = &self.commit_pub {
                    send_commit(publisher, c.step, &c.sources)?;
                }
                if let Some(plant) = &self.plant {
                    notify(plant, EVENT_COMMIT)?;
                }
            }
            Msg::Control(c) => {
                if let Some(publisher) = &self.control_pub {
                    send(publisher, |m| match *c {
                        Control::Shutdown { step } => {
                            m.kind = CONTROL_SHUTDOWN;
                            m.step = step;
                        }
                        Control::Start { coordinator } => {
                            m.kind = CONTROL_START;
                            m.pid = coordinator.pid;
                            m.host = coordinator.host;
                        }
                        Control::Resume { coordinator, step } => {
                            m.kind = CONTROL_RESUME;
                            m.pid = coordinator.pid;
                            m.host = coordinator.host;
                            m.step = step;
                        }
                    })?;
                }
                for w in &self.wakes {
                    notify(w, EVENT_CONTROL)?;
                }
                if let Some(plant) = &self.plant {
                    notify(plant, EVENT_CONTROL)?;
                }
            }
            Msg::Hello(h) => {
                if let Some(publisher) = &self.hello_pub {
                    send(publisher, |m| {
                        m.sent_ns = now_ns();
                        m.role = h.role;
                        m.subsystem = h.subsystem as u32;
                        m.pid = h.peer.pid;
                        m.host = h.peer.host;
                        m.flags = if h.started.is_some() {
                            HELLO_STARTED
                        } else {
                            0
                        };
                        m.step = h.started.unwrap_or(0);
                    })?;
                }
                if let Some(coord) = &self.coord {
                    notify(coord, EVENT_HELLO)?;
                }
            }
        }
        Ok(())
    }

    /// Publishes the last measurement of subsystem q again, for an agent that started
    /// after it went out.
    fn redeliver(&self, s: Service) -> Result<()> {
        if let Service::Meas(q) = s {
            if let Some(publisher) = self.meas_pubs.get(q) {
                deliver_history(publisher)?;
                notify(&self.wakes[q], EVENT_MEAS)?;
            }
        }
        Ok(())
    }
}

/// The times only the driver knows, for an agent's `planned` event: how long it was
/// busy (woken → its plan published) and how long taking the messages took.
fn patch(e: &mut Event, woke: u64, drained: u64) {
    match e {
        Event::Planned(p) => {
            p.busy_us = dmpc_protocol::clock::us_between(woke, now_ns());
            p.drain_us = dmpc_protocol::clock::us_between(woke, drained);
        }
        // the poll that made the initial plans is their solve, nearly all of it
        Event::Initial { solve_us, .. } => {
            *solve_us = dmpc_protocol::clock::us_between(drained, now_ns())
        }
        _ => {}
    }
}

/// Gives the machine an input, recorded first when the recorder records inputs.
fn give(machine: &mut dyn Machine, rec: &mut Recorder, now: Nanos, input: Input) {
    if rec.records_inputs() {
        rec.record(&Record::Input {
            now,
            input: input.clone(),
        });
    }
    machine.input(now, input);
}

/// Runs `machine` over `ports` until it stops: `Ok` when it finished, else why not.
/// `rec` records what the machine asks; `mode`: block on events or busy-poll;
/// `gone`: what else to tell the machine when a watched peer is gone (the coordinator
/// learns from the plant's log whether the plant finished).
pub fn drive(
    c: &Common,
    ports: &Ports,
    machine: &mut dyn Machine,
    rec: &mut Recorder,
    mode: WaitMode,
    gone: &mut dyn FnMut(Peer) -> Option<Input>,
) -> Result<()> {
    let mut watched: Vec<Peer> = Vec::new();
    let mut reported: Vec<Peer> = Vec::new();
    let here = dmpc_protocol::this_host();
    let mut ids = Vec::new();
    let mut inbox = Vec::new();
    loop {
        let woke = now_ns();
        inbox.clear();
        ports.drain(&mut inbox)?;
        let drained = now_ns();
        for m in inbox.drain(..) {
            give(machine, rec, woke, Input::Received(m));
        }
        for &p in &watched {
            if p.host == here
                && !reported.contains(&p)
                && !dmpc_protocol::runs::process_alive(p.pid)
            {
                reported.push(p);
                give(machine, rec, woke, Input::Gone(p));
                if let Some(more) = gone(p) {
                    give(machine, rec, woke, more);
                }
            }
        }
        if rec.records_inputs() {
            rec.record(&Record::Poll { now: woke });
        }
        let mut outs = machine.poll(woke);
        // a continuation's command wakes the plant (no commit will)
        let continuation = outs.iter().any(
            |o| matches!(o, Output::Send(Msg::Plan(p)) if p.header.status == STATUS_CONTINUATION),
        );
        let mut stop = None;
        let mut measured = false;
        let mut idled = false;
        while !outs.is_empty() {
            for o in std::mem::take(&mut outs) {
                match o {
                    Output::Send(m) => {
                        measured |= matches!(m, Msg::Measurement { .. });
                        ports.publish(&m, continuation)?
                    }
                    Output::Redeliver(s) => ports.redeliver(s)?,
                    Output::Log(mut e) => {
                        patch(&mut e, woke, drained);
                        emit(&e);
                    }
                    Output::Record(r) => rec.record(&r),
                    Output::Flush => rec.flush(),
                    Output::Keep(m) => rec.keep(&m),
                    Output::Watch(p) => {
                        if !watched.contains(&p) {
                            watched.push(p);
                        }
                    }
                    Output::Stop(f) => stop = Some(f),
                }
            }
            // what can wait until the messages are out
            if !idled && stop.is_none() {
                idled = true;
                let now = now_ns();
                if rec.records_inputs() {
                    rec.record(&Record::Idle { now });
                }
                outs = machine.idle(now);
            }
        }
        if measured {
            // the coordinator may plan the step (it looks at what it has)
            if let Some(coord) = &ports.coord {
                notify(coord, EVENT_PLANT_READY)?;
            }
        }
        if let Some(f) = stop {
            rec.flush();
            return f.map_or(Ok(()), Err);
        }
        if !crate::watched_alive(c) {
            return Err(Failure::LauncherGone);
        }
        let now = now_ns();
        let wait_for = match machine.timer() {
            Some(t) => Duration::from_nanos(t.saturating_sub(now)).min(LIVENESS_SLICE),
            None => LIVENESS_SLICE,
        };
        if !wait_for.is_zero() {
            wait(&ports.listener, mode, wait_for, &mut ids)?;
        }
    }
}
