//! The token-passing protocol as sans-IO state machines (the model: quinn-proto and
//! rustls): [`Agent`], [`Coordinator`] and [`Plant`] take inputs — a message received,
//! a peer found gone, a timer that fired, always with `now` as a value — and return
//! outputs: messages to publish, typed events to log, flight-recorder frames, peers to
//! watch, and the end of the process. Nothing in here reads a clock, opens a port,
//! spawns a thread or touches a file, so a machine is a pure function of its input
//! sequence: the deterministic simulator ([`crate::sim`]) runs every process of a team
//! as one of these in one thread, on virtual time.
//!
//! Driving a machine (both drivers do the same):
//! 1. feed every message that arrived since the last wake-up with
//!    [`Machine::input`] (bookkeeping only, in arrival order);
//! 2. call [`Machine::poll`], which acts on what it knows and returns the outputs;
//! 3. publish the [`Output::Send`] messages stamped with the send time
//!    ([`Msg::stamp`]), and wake again at a message or at [`Machine::timer`].
//!
//! Time is CLOCK_MONOTONIC nanoseconds ([`Nanos`]) of the driving process, virtual in
//! the simulator. Peers are named by [`Peer`] (pid and host); a peer's death reaches a
//! machine as [`Input::Gone`] for a peer it asked to watch ([`Output::Watch`]).

pub mod agent;
pub mod build;
pub mod coordinator;
pub mod plant;

pub use agent::Agent;
pub use coordinator::Coordinator;
pub use plant::Plant;

use crate::convert::PlanCopy;
use crate::events::Event;
use crate::recorder::{PlanMsg, Record};
use crate::wire::{Measurement, Token};
use crate::Failure;
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

/// CLOCK_MONOTONIC nanoseconds of the driver (virtual time in the simulator).
pub type Nanos = u64;

/// Milliseconds as [`Nanos`].
pub fn ms(v: f64) -> Nanos {
    (v * 1e6).max(0.0) as Nanos
}

/// A process of the team: its pid on its host.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Peer {
    pub pid: u32,
    pub host: u32,
}

/// A command u_p(k) as the plant receives it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Command {
    pub step: u64,
    pub subsystem: usize,
    /// `SOURCE_AGENT` or `SOURCE_COORDINATOR`.
    pub source: u32,
    #[serde(with = "crate::serde_io::dvec")]
    pub u: DVector<f64>,
    /// It is the subsystem's last ([`mpc::team_kind::TeamKind::leaves`]).
    pub leaves: bool,
    /// The sender's stamp (set by the driver when it sends) and its host.
    pub sent_ns: Nanos,
    pub host: u32,
}

impl Command {
    /// u_p(k) from `source`, unstamped (the driver stamps it when it sends it).
    pub fn new(step: u64, subsystem: usize, source: u32, u: DVector<f64>, leaves: bool) -> Self {
        Self {
            step,
            subsystem,
            source,
            u,
            leaves,
            sent_ns: 0,
            host: 0,
        }
    }
}

/// True when a periodic message is due: never sent yet, or last sent `every` ago.
pub(crate) fn due(last: Option<Nanos>, every: Nanos, now: Nanos) -> bool {
    match last {
        None => true,
        Some(t) => now - t >= every,
    }
}

/// The coordinator's commit of a step: whose command counts, per subsystem
/// (`SOURCE_NONE` for those not scheduled).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Commit {
    pub step: u64,
    pub sources: Vec<u32>,
}

/// "I am up": an agent's heartbeat, or the plant's hello (with the step it is at once
/// its run has begun: a coordinator that connects then resumes it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Hello {
    /// `ROLE_AGENT` or `ROLE_PLANT`.
    pub role: u32,
    pub subsystem: usize,
    pub peer: Peer,
    pub started: Option<u64>,
}

/// The coordinator's control messages.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Control {
    /// Every process is connected: the run starts, sequenced by this coordinator.
    Start { coordinator: Peer },
    /// A coordinator takes a run that flew on without one over (agents publish their
    /// standing plans; the plant sequences by it from the next step it begins).
    Resume { coordinator: Peer, step: u64 },
    /// Stop after `step`: the first step not committed.
    Shutdown { step: u64 },
}

/// One message of the protocol, as it travels (on `meas/{p}`, `token/{p}`, `plan/{p}`,
/// `cmd`, `commit`, `control`, `hello`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Msg {
    Measurement { subsystem: usize, m: Measurement },
    Token(Token),
    Plan(PlanCopy),
    Command(Command),
    Commit(Commit),
    Control(Control),
    Hello(Hello),
}

impl Msg {
    /// Sets the sender's stamps as the driver sends the message: the plan's
    /// `published_ns`, the token's and the command's `sent_ns`, and the host whose clock
    /// made them.
    pub fn stamp(&mut self, now: Nanos, host: u32) {
        match self {
            Msg::Token(t) => {
                t.sent_ns = now;
                t.host = host;
            }
            Msg::Plan(p) => {
                p.header.published_ns = now;
                p.header.host = host;
            }
            Msg::Command(c) => {
                c.sent_ns = now;
                c.host = host;
            }
            Msg::Measurement { .. } | Msg::Commit(_) | Msg::Control(_) | Msg::Hello(_) => {}
        }
    }

    /// The service the message travels on, as `dmpc_protocol::ports::names` spells it.
    pub fn service(&self) -> Service {
        match self {
            Msg::Measurement { subsystem, .. } => Service::Meas(*subsystem),
            Msg::Token(t) => Service::Token(t.holder),
            Msg::Plan(p) => Service::Plan(p.header.subsystem as usize),
            Msg::Command(_) => Service::Cmd,
            Msg::Commit(_) => Service::Commit,
            Msg::Control(_) => Service::Control,
            Msg::Hello(_) => Service::Hello,
        }
    }
}

/// The run's services.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Service {
    Meas(usize),
    Token(usize),
    Plan(usize),
    Cmd,
    Commit,
    Control,
    Hello,
}

/// What a machine is told.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Input {
    /// A message arrived.
    Received(Msg),
    /// A watched peer is gone (its pid no longer exists).
    Gone(Peer),
    /// The plant's log says it finished the run (a coordinator restarted after the run
    /// flew to its end without one has nothing to sequence).
    PlantFinished,
    /// A fault the simulator injects (a process driver never sends it): the agent's
    /// solver fails at step `step` (a numerical failure, its budget spent), so the agent
    /// applies its candidate, as Algorithm 4.1 step 5 prescribes, checked against the
    /// others' plans ([`mpc::team_kind::TeamKind::stand_in`]).
    SolverFails { step: u64 },
    /// A fault the simulator injects: for `steps` steps from the next one it begins,
    /// the plant draws its disturbances from `scale · W` (`scale` > 1 breaks Theorem
    /// 4.1's assumption on purpose; overlapping windows draw from the largest scale).
    /// The referee counts the draws that left W
    /// ([`mpc::team_kind::TrueTeam::scale_disturbance`]).
    ScaleDisturbance { scale: f64, steps: u64 },
}

/// The processes the launcher started, as it recorded them (`pids.json`): a process
/// that dies before it connects fails the start at once, naming it, instead of after
/// the startup timeout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Launched {
    /// `None`: not launched here (another host's, or started by hand).
    pub plant: Option<Peer>,
    pub agents: Vec<Option<Peer>>,
}

/// What a machine asks its driver to do.
#[derive(Debug)]
pub enum Output {
    /// Publish this message (stamped with [`Msg::stamp`]) and wake its receivers.
    Send(Msg),
    /// Publish the last sample of this service again (iceoryx2 history), for a
    /// subscriber that started after it went out.
    Redeliver(Service),
    /// Log this event.
    Log(Event),
    /// Append this frame to the flight recorder.
    Record(Record),
    /// Write the flight recorder's buffer out now.
    Flush,
    /// Keep this plan, the last this agent sent, where a restart of the agent finds it
    /// at once (it continues from it when no coordinator replays its standing plan).
    Keep(PlanMsg),
    /// Tell the machine with [`Input::Gone`] when this peer is gone.
    Watch(Peer),
    /// The process is done: `None` when it finished, else why it failed.
    Stop(Option<Failure>),
}

/// A role of the protocol as its drivers see it.
pub trait Machine {
    /// Takes one input (bookkeeping only: act in [`Machine::poll`]).
    fn input(&mut self, now: Nanos, input: Input);
    /// Acts on everything known at `now` and returns what to do.
    fn poll(&mut self, now: Nanos) -> Vec<Output>;
    /// Work that can wait until the outputs of [`Machine::poll`] are out (the
    /// coordinator takes an accepted plan apart while the next agent solves); the
    /// driver calls it after it carried them out.
    fn idle(&mut self, _now: Nanos) -> Vec<Output> {
        Vec::new()
    }
    /// When to poll next if nothing arrives; `None`: only a message wakes it.
    fn timer(&self) -> Option<Nanos>;
    /// True once the machine has stopped ([`Output::Stop`]).
    fn stopped(&self) -> bool;
}

/// Outputs as a machine collects them while it acts.
#[derive(Debug, Default)]
pub(crate) struct Outbox {
    pub(crate) out: Vec<Output>,
}

impl Outbox {
    pub(crate) fn send(&mut self, m: Msg) {
        self.out.push(Output::Send(m));
    }
    pub(crate) fn log(&mut self, e: Event) {
        self.out.push(Output::Log(e));
    }
    pub(crate) fn record(&mut self, r: Record) {
        self.out.push(Output::Record(r));
    }
    pub(crate) fn take(&mut self) -> Vec<Output> {
        std::mem::take(&mut self.out)
    }
}

/// Which peers are known to be gone, as the watch reports came in.
#[derive(Debug, Default, Clone)]
pub(crate) struct Liveness {
    gone: std::collections::HashSet<Peer>,
    /// The host this machine runs on: pids are meaningful only there.
    pub(crate) here: u32,
}

impl Liveness {
    pub(crate) fn new(here: u32) -> Self {
        Self {
            gone: Default::default(),
            here,
        }
    }
    pub(crate) fn mark_gone(&mut self, p: Peer) {
        self.gone.insert(p);
    }
    /// `Some(alive)` for a peer on this host, `None` for one elsewhere (its pid says
    /// nothing here).
    pub(crate) fn alive(&self, p: Peer) -> Option<bool> {
        (p.host == self.here).then(|| !self.gone.contains(&p))
    }
    /// True when the peer is on this host and gone.
    pub(crate) fn gone(&self, p: Peer) -> bool {
        self.alive(p) == Some(false)
    }
    /// A stamp on `host`'s clock as this host's: its own, or the arrival `now` for one
    /// from another host.
    pub(crate) fn stamp(&self, host: u32, stamp: Nanos, now: Nanos) -> Nanos {
        if host == self.here {
            stamp
        } else {
            now
        }
    }
}
