//! Scenario files (TOML) for every dmpc program: the `dmpc` command and the runtime's
//! plant, coordinator and agent processes all read the same file through this crate, so
//! they build the same models and designs.
//!
//! - [`kind`]: what a file describes ([`kind::kind_of`]) and the runtime's one loader
//!   of team scenarios ([`kind::load_team_run`]).
//! - [`scenario`]: single-system scenarios (Ch. 2–3); beside it what every kind shares:
//!   [`error`] (the error type), [`schema`] (the raw TOML tables), [`context`] (reading a
//!   file, the field-naming readers) and [`builders`] (system, constraints, disturbance,
//!   policy, terminal set, cost, continuous model).
//! - [`predict_scenario`]: performance-prediction scenarios (Ch. 5) with `[predict]`
//!   and `[study]` tables.
//! - [`team_scenario`]: team scenarios (Ch. 4): `[[subsystem]]` tables or a `[masses]`
//!   family, plus the `[run]` settings of the distributed runtime.
//! - [`uav_scenario`]: UAV teams (Sections 4.6–4.7) with a `[uav_team]` table.
//! - [`vh_scenario`]: variable-horizon scenarios (Sections 2.6–2.7, MILP) with a
//!   `[variable_horizon]` table and optional `[obstacles]`.

pub mod builders;
pub mod context;
pub mod error;
pub mod kind;
pub mod predict_scenario;
pub mod scenario;
pub mod schema;
pub mod team_scenario;
pub mod uav_scenario;
pub mod vh_scenario;

pub use kind::{kind_of, load_team_run, FileKind, RunOverrides, TeamRun};
