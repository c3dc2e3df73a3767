//! The messages. Each is a `#[repr(C)]` header of integers and `f64`, most followed by
//! a slice whose length is chosen per sample and whose maximum is fixed per run when
//! the services are created ([`crate::Sizes`], from the team). The header and the slice
//! are written in place in a loaned shared-memory sample: no serialization on the hot
//! path, and no compile-time limit on team size, horizon or dimensions.

use iceoryx2::prelude::*;

/// Who made a plan or a command (the `source` of a [`PlanHeader`] or a
/// [`CommandHeader`], and an entry of a commit's slice). This one: the subsystem's agent.
pub const SOURCE_AGENT: u32 = 0;
/// The coordinator: the initial centralized plans, or a stand-in candidate (4.39).
pub const SOURCE_COORDINATOR: u32 = 1;
/// In a commit: no command for this subsystem (a UAV that has arrived holds still).
pub const SOURCE_NONE: u32 = 2;

/// Plan status (the `status` of a [`PlanHeader`]): the subproblem P_p was solved.
pub const STATUS_SOLVED: u32 = 0;
/// The agent applied its candidate (the solver failed or missed a constraint).
pub const STATUS_FALLBACK: u32 = 1;
/// Neither the subproblem nor the candidate was feasible.
pub const STATUS_INFEASIBLE: u32 = 2;
/// The coordinator's candidate for an agent that missed its deadline or died.
pub const STATUS_STAND_IN: u32 = 3;
/// Split of the initial centralized solution (Algorithm 4.1 step 1).
pub const STATUS_INITIAL: u32 = 4;
/// The agent's candidate continuation (4.39), flown while the coordinator is lost: by
/// Theorem 4.1 the candidates of all subsystems stay feasible together.
pub const STATUS_CONTINUATION: u32 = 5;

/// A subsystem's plan made at `step` (`plan/{p}`). The `f64` slice holds, in order:
/// the state it was made from (`nx`), the states (`nstates × nx`, step-major), the
/// inputs (`ninputs × nu`), the indices of the output rows it shares (`nrows`, exact
/// integers) and the shared values (`nshared`: y(k+j|k) on those rows for j = 0..=N,
/// then the κ extension, Remark 4.2 and (4.12)).
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("dmpc::PlanHeader")]
#[repr(C)]
pub struct PlanHeader {
    /// The step the plan was made at.
    pub step: u64,
    /// The subsystem the plan is for.
    pub subsystem: u32,
    /// Who made it: [`SOURCE_AGENT`] or [`SOURCE_COORDINATOR`].
    pub source: u32,
    /// How it was made: one of the `STATUS_*` constants.
    pub status: u32,
    /// State dimension: the length of the state it was made from and of each state.
    pub nx: u32,
    /// Input dimension: the length of each input.
    pub nu: u32,
    /// Number of states in the slice.
    pub nstates: u32,
    /// Number of inputs in the slice.
    pub ninputs: u32,
    /// Number of shared output rows (their indices are in the slice).
    pub nrows: u32,
    /// Number of shared values in the slice.
    pub nshared: u32,
    /// A variable-horizon plan's arrival step N(k) (UAV teams); 0 otherwise.
    pub arrival: u32,
    /// The host whose clock made the stamps below (its index in the hosts file).
    pub host: u32,
    /// When the coordinator sent the token, the agent woke, the plan was sent (ns,
    /// CLOCK_MONOTONIC), and how long the solve took.
    pub token_sent_ns: u64,
    /// When the agent woke for the token (ns, CLOCK_MONOTONIC).
    pub woke_ns: u64,
    /// When the plan was sent (ns, CLOCK_MONOTONIC).
    pub published_ns: u64,
    /// How long the solve took (ns).
    pub solve_ns: u64,
    /// The plan's cost.
    pub cost: f64,
}

impl PlanHeader {
    /// The slice length this header describes (`None` if it overflows: a corrupt header).
    pub fn payload_len(&self) -> Option<usize> {
        let (nx, nu) = (self.nx as usize, self.nu as usize);
        nx.checked_add((self.nstates as usize).checked_mul(nx)?)?
            .checked_add((self.ninputs as usize).checked_mul(nu)?)?
            .checked_add(self.nrows as usize)?
            .checked_add(self.nshared as usize)
    }
}

/// The token for one agent (`token/{p}`): the step, where the holder is in the order,
/// and which plan of every subsystem to use — the coordinator is the one authority on
/// that, so a late plan that it replaced by a stand-in is never used by anyone. The
/// `u64` slice holds the order (`agents`), then per subsystem the step of the plan to
/// use (`subsystems`), then its source (`subsystems`).
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("dmpc::TokenHeader")]
#[repr(C)]
pub struct TokenHeader {
    /// The step to plan.
    pub step: u64,
    /// When the coordinator sent the token (ns, CLOCK_MONOTONIC).
    pub sent_ns: u64,
    /// The subsystem whose agent holds the token.
    pub holder: u32,
    /// The holder's position in the order.
    pub position: u32,
    /// How many subsystems plan this step (the order's length).
    pub agents: u32,
    /// How many subsystems the slice names a plan for (the length of each of its two
    /// per-subsystem parts).
    pub subsystems: u32,
    /// The coordinator's host (whose clock made `sent_ns`).
    pub host: u32,
}

/// The plant's measurement of one subsystem (`meas/{p}`); the `f64` slice holds the
/// state (`nx`) and the control in force when it was taken (`nu`).
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("dmpc::MeasurementHeader")]
#[repr(C)]
pub struct MeasurementHeader {
    /// The step measured.
    pub step: u64,
    /// CLOCK_MONOTONIC instant the sample stands for (with `[run.timing]` under the
    /// realtime clock: its scheduled instant `kT + t_p`).
    pub measured_ns: u64,
    /// The subsystem measured.
    pub subsystem: u32,
    /// Length of the state in the slice.
    pub nx: u32,
    /// Length of the control in the slice.
    pub nu: u32,
    /// 1 when the control in force did not act for the whole interval (late or
    /// missed), so the interval's prediction error is not the model's.
    pub irregular: u32,
    /// The pid of the coordinator the plant expects to sequence this step (a token will
    /// come; a resuming coordinator knows the first step that is its own by it); 0 when
    /// the coordinator is lost: the agent flies its candidate continuation.
    pub coordinated: u32,
    /// The plant's host (whose clock made `measured_ns`).
    pub host: u32,
}

/// A control command u_p(k) for the plant (`cmd`); the `f64` slice is u.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("dmpc::CommandHeader")]
#[repr(C)]
pub struct CommandHeader {
    /// The step k of u_p(k).
    pub step: u64,
    /// When the command was sent (ns, CLOCK_MONOTONIC).
    pub sent_ns: u64,
    /// The subsystem p the command is for.
    pub subsystem: u32,
    /// Who made it: [`SOURCE_AGENT`] or [`SOURCE_COORDINATOR`].
    pub source: u32,
    /// 1: the subsystem's last command (its plan arrives: it leaves the team after it).
    pub leaves: u32,
    /// The sender's host (whose clock made `sent_ns`).
    pub host: u32,
}

/// The coordinator's word that step `step` is planned (`commit`); the `u32` slice is,
/// per subsystem, whose command to apply.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("dmpc::CommitHeader")]
#[repr(C)]
pub struct CommitHeader {
    /// The step that is planned.
    pub step: u64,
}

/// The `role` of a [`HelloMsg`]: the plant.
pub const ROLE_PLANT: u32 = 0;
/// The `role` of a [`HelloMsg`]: the coordinator.
pub const ROLE_COORDINATOR: u32 = 1;
/// The `role` of a [`HelloMsg`]: an agent.
pub const ROLE_AGENT: u32 = 2;

/// Heartbeat: "I am up and connected", sent at start and then whenever the process has
/// been idle for a while; a new pid for a subsystem means its agent restarted (rejoin).
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("dmpc::Hello")]
#[repr(C)]
pub struct HelloMsg {
    /// When the hello was sent (ns, CLOCK_MONOTONIC).
    pub sent_ns: u64,
    /// The sender's role: one of the `ROLE_*` constants.
    pub role: u32,
    /// An agent: its subsystem (0 from the plant).
    pub subsystem: u32,
    /// The sender's pid.
    pub pid: u32,
    /// [`HELLO_STARTED`] from a plant whose run has begun.
    pub flags: u32,
    /// The plant: the step it is at.
    pub step: u64,
    /// The sender's host: its pid means something only there.
    pub host: u32,
}

/// A plant's hello flag: the run has started, so a coordinator that connects now
/// resumes it from the agents' standing plans instead of starting it.
pub const HELLO_STARTED: u32 = 1;

/// Stop after `step` (the run is over, or failed).
pub const CONTROL_SHUTDOWN: u32 = 1;
/// Every process is connected: the plant may publish the first measurements.
pub const CONTROL_START: u32 = 2;
/// A coordinator (restarted, or back from a pause) takes the run over: the plant
/// sequences by it again from its next step, the agents publish their standing plans.
pub const CONTROL_RESUME: u32 = 3;

/// The coordinator's control message (`control`): start, resume or shut down the run.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("dmpc::Control")]
#[repr(C)]
pub struct ControlMsg {
    /// [`CONTROL_SHUTDOWN`]: stop after this step; [`CONTROL_RESUME`]: the
    /// coordinator's step when it takes over; 0 with [`CONTROL_START`].
    pub step: u64,
    /// What the message says: one of the `CONTROL_*` constants.
    pub kind: u32,
    /// The coordinator's pid (its death is noticed by the others on its host).
    pub pid: u32,
    /// The coordinator's host.
    pub host: u32,
}

/// Values that may be written starting from all-zero bytes.
///
/// # Safety
/// The type must be an integer or a float, or a struct of them, so that the all-zero
/// bit pattern is a valid value.
pub unsafe trait Zeroable: Copy {}
unsafe impl Zeroable for f64 {}
unsafe impl Zeroable for u64 {}
unsafe impl Zeroable for u32 {}
unsafe impl Zeroable for HelloMsg {}
unsafe impl Zeroable for ControlMsg {}
