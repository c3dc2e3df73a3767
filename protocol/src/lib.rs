//! The wire of the dmpc runtime: iceoryx2 service names (one namespace per run), the
//! `#[repr(C)]` messages that travel zero-copy (loan, write in place, send), the message
//! sizes fixed per run ([`Sizes`]), and the helpers every process uses to open the
//! services with the same settings. No control math lives here.
//!
//! Services of one run (all inside the run's iceoryx2 namespace, see [`ipc_config`]):
//!
//! | service        | pattern   | publishers / notifiers     | subscribers / listeners |
//! |----------------|-----------|----------------------------|-------------------------|
//! | `plan/{p}`     | pub/sub   | agent p, coordinator       | every agent, coordinator|
//! | `meas/{p}`     | pub/sub   | plant                      | agent p, coordinator    |
//! | `token/{p}`    | pub/sub   | coordinator                | agent p                 |
//! | `wake/{p}`     | event     | coordinator                | agent p                 |
//! | `cmd`          | pub/sub   | every agent, coordinator   | plant                   |
//! | `commit`       | pub/sub   | coordinator                | plant                   |
//! | `coord`        | event     | agents, plant              | coordinator             |
//! | `plant`        | event     | coordinator, agents        | plant                   |
//! | `hello`        | pub/sub   | every process              | coordinator             |
//! | `control`      | pub/sub   | coordinator                | agents, plant           |

#![warn(missing_docs)]

pub mod clock;
pub mod messages;
pub mod ports;
pub mod runs;

pub use clock::{now_ns, set_this_host, this_host};
pub use messages::*;
pub use ports::{Ports, ProtocolError};
pub use runs::{ipc_config, remove_stale_runs, RunDir};

/// Event ids on the `coord` event: these, then `AGENT_EVENT_BASE + p` = "agent p is
/// done". This one: the plant published measurements.
pub const EVENT_PLANT_READY: usize = 0;
/// On `coord`: a process sent a hello (`hello`).
pub const EVENT_HELLO: usize = 1;
/// On `coord`: the id of "agent 0 is done"; agent p's is this + p (see [`agent_event`]).
pub const AGENT_EVENT_BASE: usize = 8;
/// The `coord` event id of "agent p is done".
pub fn agent_event(p: usize) -> usize {
    AGENT_EVENT_BASE + p
}
/// Event ids on the `plant` event. This one: the coordinator published a commit
/// (`commit`).
pub const EVENT_COMMIT: usize = 1;
/// On `plant`: a command was published (`cmd`).
pub const EVENT_COMMAND: usize = 2;
/// Event ids on `wake/{p}`. This one: the coordinator published agent p's token
/// (`token/{p}`).
pub const EVENT_TOKEN: usize = 1;
/// On `wake/{p}` and on `plant`: the coordinator published a control message
/// (`control`).
pub const EVENT_CONTROL: usize = 2;
/// The plant published this agent's measurement (`[run.timing]` realtime runs, where
/// an agent may hold the token before its measurement instant).
pub const EVENT_MEAS: usize = 3;
/// On every event service: the link of a multi-host run published samples that came
/// from another host ("look again"; see `dmpc-link`). Notifications themselves never
/// cross hosts, so a process must not rely on an id alone when its peers may be remote:
/// it reads the data this wakes it for.
pub const EVENT_RELAYED: usize = 7;

/// The sizes of one run's messages, fixed when its services are created: every process
/// computes them from the same team, so all ask for the same services.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sizes {
    /// Number of subsystems (agents) in the team.
    pub agents: usize,
    /// Longest plan slice: `from` + states + inputs + shared rows and values.
    pub plan: usize,
    /// Longest measurement slice: state + control in force.
    pub measurement: usize,
    /// Longest command slice.
    pub command: usize,
}

impl Sizes {
    /// For a team of `agents` subsystems, horizon `horizon`, largest state and input
    /// dimensions `nx`, `nu` and at most `rows` shared output rows per subsystem. A
    /// plan carries at most N + 2 states and inputs and N + 2 shared values per row.
    pub fn new(agents: usize, horizon: usize, nx: usize, nu: usize, rows: usize) -> Self {
        let steps = horizon + 2;
        Self {
            agents,
            plan: nx + steps * nx + steps * nu + rows + steps * rows,
            measurement: nx + nu,
            command: nu,
        }
    }
    /// Largest event id any service uses.
    pub fn max_event_id(&self) -> usize {
        AGENT_EVENT_BASE + self.agents
    }
}
