//! The wire of the dmpc runtime: iceoryx2 service names (one namespace per run), the
//! `#[repr(C)]` messages that travel zero-copy (loan, write in place, send), the limits
//! that size them, and the helpers every process uses to open the services with the same
//! settings. No control math lives here.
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

pub mod clock;
pub mod messages;
pub mod ports;
pub mod runs;

pub use clock::now_ns;
pub use messages::*;
pub use ports::{Ports, ProtocolError};
pub use runs::{ipc_config, remove_stale_runs, RunDir};

/// Largest team.
pub const MAX_AGENTS: usize = 64;
/// Largest horizon N (plans carry N + 2 output steps, N + 1 inputs, N + 2 states).
pub const MAX_HORIZON: usize = 32;
/// Largest number of output rows one subsystem publishes (Remark 4.2).
pub const MAX_ROWS: usize = 48;
/// Largest subsystem state and input dimensions.
pub const MAX_NX: usize = 8;
pub const MAX_NU: usize = 4;

/// Event ids on the `coord` event: `0..MAX_AGENTS` = "agent p is done", then these.
pub const EVENT_PLANT_READY: usize = MAX_AGENTS;
pub const EVENT_HELLO: usize = MAX_AGENTS + 1;
/// Event ids on the `plant` event.
pub const EVENT_COMMIT: usize = 1;
pub const EVENT_COMMAND: usize = 2;
/// Event ids on `wake/{p}`.
pub const EVENT_TOKEN: usize = 1;
pub const EVENT_CONTROL: usize = 2;
/// The plant published this agent's measurement (`[run.timing]` realtime runs, where
/// an agent may hold the token before its measurement instant).
pub const EVENT_MEAS: usize = 3;
/// Largest event id any service uses.
pub const MAX_EVENT_ID: usize = MAX_AGENTS + 8;

/// Checks a team against the message capacities; the error names the limit.
pub fn check_limits(
    agents: usize,
    horizon: usize,
    nx: usize,
    nu: usize,
    rows: usize,
) -> Result<(), String> {
    for (what, v, max) in [
        ("subsystems", agents, MAX_AGENTS),
        ("horizon N", horizon, MAX_HORIZON),
        ("state dimension of a subsystem", nx, MAX_NX),
        ("input dimension of a subsystem", nu, MAX_NU),
        ("output rows one subsystem shares", rows, MAX_ROWS),
    ] {
        if v > max {
            return Err(format!(
                "the runtime's messages hold at most {max} {what}; this team needs {v} \
                 (raise the limit in protocol/src/lib.rs)"
            ));
        }
    }
    Ok(())
}
