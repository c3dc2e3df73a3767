//! The protocol's messages and a machine's inputs, as the machines, their drivers and
//! the flight recorder see them (below [`crate::machine`] and [`crate::recorder`], so
//! the recorder can record inputs without depending on the machines). Re-exported by
//! [`crate::machine`].

use crate::convert::PlanCopy;
use crate::wire::{Measurement, Token};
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
    /// Its pid (meaningful on its host only).
    pub pid: u32,
    /// Its host: the index in the run's hosts file (0 on a single host).
    pub host: u32,
}

/// A command u_p(k) as the plant receives it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Command {
    /// The step k.
    pub step: u64,
    /// The subsystem p.
    pub subsystem: usize,
    /// `SOURCE_AGENT` or `SOURCE_COORDINATOR`.
    pub source: u32,
    /// The control u_p(k).
    #[serde(with = "crate::serde_io::dvec")]
    pub u: DVector<f64>,
    /// It is the subsystem's last ([`mpc::team_kind::Scheduling::leaves`]).
    pub leaves: bool,
    /// The sender's stamp (set by the driver when it sends) and its host.
    pub sent_ns: Nanos,
    /// The sender's host (whose clock made `sent_ns`).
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

/// The coordinator's commit of a step: whose command counts, per subsystem
/// (`SOURCE_NONE` for those not scheduled).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Commit {
    /// The step committed.
    pub step: u64,
    /// Per subsystem: the source whose command counts (`SOURCE_*`).
    pub sources: Vec<u32>,
}

/// "I am up": an agent's heartbeat, or the plant's hello (with the step it is at once
/// its run has begun: a coordinator that connects then resumes it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Hello {
    /// `ROLE_AGENT` or `ROLE_PLANT`.
    pub role: u32,
    /// An agent's subsystem (0 for the plant).
    pub subsystem: usize,
    /// The sender.
    pub peer: Peer,
    /// The plant: the step it is at once its run has begun (`None` before, and for agents).
    pub started: Option<u64>,
}

/// The coordinator's control messages.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Control {
    /// Every process is connected: the run starts, sequenced by this coordinator.
    Start {
        /// The coordinator that sequences the run.
        coordinator: Peer,
    },
    /// A coordinator takes a run that flew on without one over (agents publish their
    /// standing plans; the plant sequences by it from the next step it begins).
    Resume {
        /// The coordinator taking over.
        coordinator: Peer,
        /// The step the coordinator was at when it asked.
        step: u64,
    },
    /// Stop after `step`: the first step not committed.
    Shutdown {
        /// The first step not committed.
        step: u64,
    },
}

/// One message of the protocol, as it travels (on `meas/{p}`, `token/{p}`, `plan/{p}`,
/// `cmd`, `commit`, `control`, `hello`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Msg {
    /// The plant's measurement of a subsystem (`meas/{p}`).
    Measurement {
        /// The subsystem measured.
        subsystem: usize,
        /// The measurement.
        m: Measurement,
    },
    /// A token for an agent (`token/{p}`).
    Token(Token),
    /// A plan (`plan/{p}`).
    Plan(PlanCopy),
    /// A command for the plant (`cmd`).
    Command(Command),
    /// The commit of a step (`commit`).
    Commit(Commit),
    /// A control message of the coordinator (`control`).
    Control(Control),
    /// A hello or heartbeat (`hello`).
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
    /// `meas/{p}`: subsystem p's measurements.
    Meas(usize),
    /// `token/{p}`: agent p's tokens.
    Token(usize),
    /// `plan/{p}`: subsystem p's plans.
    Plan(usize),
    /// `cmd`: the commands.
    Cmd,
    /// `commit`: the commits.
    Commit,
    /// `control`: the coordinator's control messages.
    Control,
    /// `hello`: hellos and heartbeats.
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
    /// others' plans ([`mpc::team_kind::StandIns::stand_in`]).
    SolverFails {
        /// The step whose solve fails.
        step: u64,
    },
    /// A fault the simulator injects: for `steps` steps from the next one it begins,
    /// the plant draws its disturbances from `scale · W` (`scale` > 1 breaks Theorem
    /// 4.1's assumption on purpose; overlapping windows draw from the largest scale).
    /// The referee counts the draws that left W
    /// ([`mpc::team_kind::TrueTeam::scale_disturbance`]).
    ScaleDisturbance {
        /// The factor W is scaled by.
        scale: f64,
        /// How many steps the scaled draws last.
        steps: u64,
    },
}

/// The processes the launcher started, as it recorded them (`pids.json`): a process
/// that dies before it connects fails the start at once, naming it, instead of after
/// the startup timeout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Launched {
    /// `None`: not launched here (another host's, or started by hand).
    pub plant: Option<Peer>,
    /// Per subsystem: its agent (`None`: not launched here).
    pub agents: Vec<Option<Peer>>,
}
