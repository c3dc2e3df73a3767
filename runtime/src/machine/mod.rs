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

pub use crate::message::{
    ms, Command, Commit, Control, Hello, Input, Launched, Msg, Nanos, Peer, Service,
};

use crate::events::Event;
use crate::recorder::{PlanMsg, Record};
use crate::Failure;

/// True when a periodic message is due: never sent yet, or last sent `every` ago.
pub(crate) fn due(last: Option<Nanos>, every: Nanos, now: Nanos) -> bool {
    match last {
        None => true,
        Some(t) => now - t >= every,
    }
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
