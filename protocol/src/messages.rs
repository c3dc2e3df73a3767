//! The messages. Each is `#[repr(C)]`, `Copy`, made only of integers and `f64` (so all
//! zero bytes are a valid value), and is written in place in a loaned shared-memory
//! sample: no serialization on the hot path.

use crate::{MAX_AGENTS, MAX_HORIZON, MAX_NU, MAX_NX, MAX_ROWS};
use iceoryx2::prelude::*;

/// Who made a plan or a command.
pub const SOURCE_AGENT: u32 = 0;
/// The coordinator: the initial centralized plans, or a stand-in candidate (4.39).
pub const SOURCE_COORDINATOR: u32 = 1;
/// In a commit: no command for this subsystem (a UAV that has arrived holds still).
pub const SOURCE_NONE: u32 = 2;

/// Plan status: the subproblem P_p was solved.
pub const STATUS_SOLVED: u32 = 0;
/// The agent applied its candidate (the solver failed or missed a constraint).
pub const STATUS_FALLBACK: u32 = 1;
/// Neither the subproblem nor the candidate was feasible.
pub const STATUS_INFEASIBLE: u32 = 2;
/// The coordinator's candidate for an agent that missed its deadline or died.
pub const STATUS_STAND_IN: u32 = 3;
/// Split of the initial centralized solution (Algorithm 4.1 step 1).
pub const STATUS_INITIAL: u32 = 4;

/// A subsystem's plan made at `step`: the rows it shares of its outputs over the horizon
/// and the κ extension (Remark 4.2, (4.12)), and its inputs and states (so that the
/// coordinator can form the candidate (4.39) and a restarted agent can resume).
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("dmpc::Plan")]
#[repr(C)]
pub struct PlanMsg {
    pub step: u64,
    pub subsystem: u32,
    pub source: u32,
    pub status: u32,
    pub horizon: u32,
    pub nx: u32,
    pub nu: u32,
    pub nrows: u32,
    /// A variable-horizon plan's arrival step N(k) (UAV teams); 0 otherwise.
    pub arrival: u32,
    /// How many states, inputs and shared output values the plan carries.
    pub nstates: u32,
    pub ninputs: u32,
    pub nshared: u32,
    pub _pad: u32,
    /// When the coordinator sent the token, the agent woke, the plan was sent (ns,
    /// CLOCK_MONOTONIC), and how long the solve took.
    pub token_sent_ns: u64,
    pub woke_ns: u64,
    pub published_ns: u64,
    pub solve_ns: u64,
    pub cost: f64,
    /// The state (estimate) the plan was made from.
    pub from: [f64; MAX_NX],
    pub rows: [u32; MAX_ROWS],
    /// `(N + 2) × nrows`, step-major: y(k+j|k) on `rows` for j = 0..=N, then the κ
    /// extension.
    pub y: [f64; (MAX_HORIZON + 2) * MAX_ROWS],
    /// `(N + 1) × nu`, step-major.
    pub u: [f64; (MAX_HORIZON + 1) * MAX_NU],
    /// `(N + 2) × nx`, step-major.
    pub x: [f64; (MAX_HORIZON + 2) * MAX_NX],
}


/// The token for one agent: the step, where the holder is in the order, and which plan
/// of every subsystem to use — the coordinator is the one authority on that, so a late
/// plan that it replaced by a stand-in is never used by anyone.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("dmpc::Token")]
#[repr(C)]
pub struct TokenMsg {
    pub step: u64,
    pub sent_ns: u64,
    pub holder: u32,
    pub position: u32,
    pub agents: u32,
    pub _pad: u32,
    pub order: [u32; MAX_AGENTS],
    /// For each subsystem q: the step and source of the plan of q to use (this step's
    /// for those that planned already, else the previous step's; for the holder, its
    /// own previous plan).
    pub use_step: [u64; MAX_AGENTS],
    pub use_source: [u32; MAX_AGENTS],
}

/// The plant's measurement of subsystem `subsystem` at `step`.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("dmpc::Measurement")]
#[repr(C)]
pub struct MeasurementMsg {
    pub step: u64,
    /// CLOCK_MONOTONIC instant the sample stands for (with `[run.timing]` under the
    /// realtime clock: its scheduled instant `kT + t_p`).
    pub measured_ns: u64,
    pub subsystem: u32,
    pub nx: u32,
    pub x: [f64; MAX_NX],
    /// The control in force when the sample was taken (`[run.timing]`: the one applied
    /// over the previous interval, which the estimate (4.14) propagates with).
    pub nu: u32,
    /// 1 when that control did not act for the whole interval (late or missed), so the
    /// interval's prediction error is not the model's.
    pub irregular: u32,
    pub u_in_force: [f64; MAX_NU],
}

/// A control command u_p(k) for the plant.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("dmpc::Command")]
#[repr(C)]
pub struct CommandMsg {
    pub step: u64,
    pub sent_ns: u64,
    pub subsystem: u32,
    pub source: u32,
    pub nu: u32,
    pub _pad: u32,
    pub u: [f64; MAX_NU],
}

/// The coordinator's word that step `step` is planned, and whose command to apply.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("dmpc::Commit")]
#[repr(C)]
pub struct CommitMsg {
    pub step: u64,
    pub agents: u32,
    pub _pad: u32,
    pub source: [u32; MAX_AGENTS],
}

pub const ROLE_PLANT: u32 = 0;
pub const ROLE_COORDINATOR: u32 = 1;
pub const ROLE_AGENT: u32 = 2;

/// Heartbeat: "I am up and connected", sent at start and then whenever the process has
/// been idle for a while; a new pid for a subsystem means its agent restarted (rejoin).
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("dmpc::Hello")]
#[repr(C)]
pub struct HelloMsg {
    pub sent_ns: u64,
    pub role: u32,
    pub subsystem: u32,
    pub pid: u32,
    pub _pad: u32,
}

/// Stop after `step` (the run is over, or failed).
pub const CONTROL_SHUTDOWN: u32 = 1;
/// Every process is connected: the plant may publish the first measurements.
pub const CONTROL_START: u32 = 2;

#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("dmpc::Control")]
#[repr(C)]
pub struct ControlMsg {
    pub step: u64,
    pub kind: u32,
    pub _pad: u32,
}

/// Messages that may be written starting from all-zero bytes.
///
/// # Safety
/// Every field of the type must be an integer or a float (or an array of them), so that
/// the all-zero bit pattern is a valid value.
pub unsafe trait Zeroable: Copy {}
unsafe impl Zeroable for PlanMsg {}
unsafe impl Zeroable for TokenMsg {}
unsafe impl Zeroable for MeasurementMsg {}
unsafe impl Zeroable for CommandMsg {}
unsafe impl Zeroable for CommitMsg {}
unsafe impl Zeroable for HelloMsg {}
unsafe impl Zeroable for ControlMsg {}
