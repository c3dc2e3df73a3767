//! Scenario files (TOML) for every dmpc program: the `dmpc` command and the runtime's
//! plant, coordinator and agent processes all read the same file through this crate, so
//! they build the same models and designs.
//!
//! - [`kind`]: what a file describes ([`kind::kind_of`]), the kind table of the team
//!   kinds the runtime runs ([`kind::LoadedTeam`], [`kind::KindScenario`]) and the
//!   runtime's one loader of team scenarios ([`kind::load_team_run`]).
//! - [`scenario`]: single-system scenarios (Ch. 2–3); beside it what every kind shares:
//!   [`error`] (the error type), [`schema`] (the raw TOML tables), [`context`] (reading a
//!   file, the field-naming readers) and [`builders`] (system, constraints, disturbance,
//!   policy, terminal set, cost, continuous model).
//! - [`predict_scenario`]: performance-prediction scenarios (Ch. 5) with `[predict]`
//!   and `[study]` tables.
//! - [`mass_scenario`]: teams of linear subsystems coupled through their outputs
//!   (Ch. 4, the masses of Section 4.5 and any other): `[[subsystem]]` tables or a
//!   `[masses]` family.
//! - [`run_file`]: the `[run]` settings of the distributed runtime, for every team kind.
//! - [`uav_scenario`]: UAV teams (Sections 4.6–4.7) with a `[uav_team]` table.
//! - [`rover_scenario`]: rover teams (Section 6.3): a `[uav_team]` with `[rovers]`.
//! - [`vh_scenario`]: variable-horizon scenarios (Sections 2.6–2.7, MILP) with a
//!   `[variable_horizon]` table and optional `[obstacles]`.

#![warn(missing_docs)]

pub mod builders;
pub mod context;
pub mod error;
pub mod kind;
pub mod kind_scenario;
pub mod mass_scenario;
pub mod predict_scenario;
pub mod rover_scenario;
pub mod run_file;
pub mod scenario;
pub mod schema;
pub mod uav_scenario;
pub mod vh_scenario;

pub use kind::{
    kind_of, load_team_run, report_of, BuildError, FileKind, KindScenario, KindVisitor, LoadedKind,
    LoadedTeam, Offsets, RunOverrides, ShowReport, KIND_NAMES,
};
