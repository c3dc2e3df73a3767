//! The layout of each message's slice, written and read in one place: tokens,
//! measurements, commands and commits as the processes use them, sent with
//! [`send_slice`] (written in place in the loaned sample) and read where they lie.

use dmpc_protocol::ports::{send_slice, SlicePub};
use dmpc_protocol::{CommandHeader, CommitHeader, MeasurementHeader, ProtocolError, TokenHeader};
use nalgebra::DVector;

/// A token as the agent reads it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Token {
    /// The step to plan.
    pub step: u64,
    /// When the coordinator sent it (ns, CLOCK_MONOTONIC of its host).
    pub sent_ns: u64,
    /// The coordinator's host (whose clock made `sent_ns`).
    pub host: u32,
    /// The subsystem whose agent holds it.
    pub holder: usize,
    /// The holder's position in the order.
    pub position: usize,
    /// The subsystems that plan this step, in order.
    pub order: Vec<usize>,
    /// Per subsystem: the step and source of the plan to use.
    pub use_step: Vec<u64>,
    /// Per subsystem: the source of the plan to use (`SOURCE_*`).
    pub use_source: Vec<u32>,
}

impl Token {
    /// Sends a token; `named[q]` is the (step, source) of q's plan to use.
    pub fn send(
        publisher: &SlicePub<TokenHeader, u64>,
        step: u64,
        holder: usize,
        position: usize,
        order: &[usize],
        named: &[(u64, u32)],
    ) -> Result<(), ProtocolError> {
        let n = named.len();
        send_slice(publisher, order.len() + 2 * n, |h, s| {
            h.step = step;
            h.holder = holder as u32;
            h.position = position as u32;
            h.agents = order.len() as u32;
            h.subsystems = n as u32;
            for (d, &q) in s.iter_mut().zip(order) {
                *d = q as u64;
            }
            let rest = &mut s[order.len()..];
            for (q, &(st, src)) in named.iter().enumerate() {
                rest[q] = st;
                rest[n + q] = u64::from(src);
            }
            h.sent_ns = dmpc_protocol::now_ns();
            h.host = dmpc_protocol::this_host();
        })
    }

    /// The token of a message; `None` when the lengths do not match.
    pub fn read(h: &TokenHeader, s: &[u64]) -> Option<Self> {
        let (a, n) = (h.agents as usize, h.subsystems as usize);
        if s.len() != a + 2 * n {
            return None;
        }
        Some(Self {
            step: h.step,
            sent_ns: h.sent_ns,
            host: h.host,
            holder: h.holder as usize,
            position: h.position as usize,
            order: s[..a].iter().map(|&q| q as usize).collect(),
            use_step: s[a..a + n].to_vec(),
            use_source: s[a + n..].iter().map(|&v| v as u32).collect(),
        })
    }
}

/// A measurement as the agents and the coordinator read it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Measurement {
    /// The step measured.
    pub step: u64,
    /// The instant the sample stands for (ns, CLOCK_MONOTONIC of the plant's host).
    pub measured_ns: u64,
    /// The measurement.
    #[serde(with = "crate::serde_io::dvec")]
    pub z: DVector<f64>,
    /// The control in force when it was taken.
    #[serde(with = "crate::serde_io::dvec")]
    pub u_in_force: DVector<f64>,
    /// The control in force did not act for the whole interval (late or missed).
    pub irregular: bool,
    /// The coordinator sequences this step (else: fly the candidate continuation).
    pub coordinated: bool,
    /// The pid of the coordinator that sequences it (0 when none does).
    pub sequencer: u32,
}

impl Measurement {
    /// Sends the measurement of `subsystem`, the header naming this process's host.
    pub fn send(
        &self,
        publisher: &SlicePub<MeasurementHeader, f64>,
        subsystem: usize,
    ) -> Result<(), ProtocolError> {
        let (nx, nu) = (self.z.len(), self.u_in_force.len());
        send_slice(publisher, nx + nu, |h, s| {
            h.step = self.step;
            h.measured_ns = self.measured_ns;
            h.host = dmpc_protocol::this_host();
            h.subsystem = subsystem as u32;
            h.nx = nx as u32;
            h.nu = nu as u32;
            h.irregular = u32::from(self.irregular);
            h.coordinated = if self.coordinated {
                self.sequencer.max(1)
            } else {
                0
            };
            s[..nx].copy_from_slice(self.z.as_slice());
            s[nx..].copy_from_slice(self.u_in_force.as_slice());
        })
    }

    /// The measurement of a message; `None` when the lengths do not match.
    pub fn read(h: &MeasurementHeader, s: &[f64]) -> Option<Self> {
        let (nx, nu) = (h.nx as usize, h.nu as usize);
        if s.len() != nx + nu {
            return None;
        }
        Some(Self {
            step: h.step,
            measured_ns: h.measured_ns,
            z: DVector::from_column_slice(&s[..nx]),
            u_in_force: DVector::from_column_slice(&s[nx..]),
            irregular: h.irregular != 0,
            coordinated: h.coordinated != 0,
            sequencer: h.coordinated,
        })
    }
}

/// Sends a command u_p(k); `leaves`: it is the subsystem's last
/// ([`mpc::team_kind::Scheduling::leaves`]).
pub fn send_command(
    publisher: &SlicePub<CommandHeader, f64>,
    step: u64,
    subsystem: usize,
    source: u32,
    u: &DVector<f64>,
    leaves: bool,
) -> Result<(), ProtocolError> {
    send_slice(publisher, u.len(), |h, s| {
        h.step = step;
        h.subsystem = subsystem as u32;
        h.source = source;
        h.leaves = u32::from(leaves);
        s.copy_from_slice(u.as_slice());
        h.sent_ns = dmpc_protocol::now_ns();
        h.host = dmpc_protocol::this_host();
    })
}

/// Sends the commit of step `step`: whose command counts, per subsystem.
pub fn send_commit(
    publisher: &SlicePub<CommitHeader, u32>,
    step: u64,
    sources: &[u32],
) -> Result<(), ProtocolError> {
    send_slice(publisher, sources.len(), |h, s| {
        h.step = step;
        s.copy_from_slice(sources);
    })
}
