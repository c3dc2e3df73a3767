//! Decentralized MPC (thesis Ch. 4): a team of subsystems coupled only through their
//! summed outputs `Σ_p y_p ∈ Y` (4.3–4.4).
//!
//! - [`team`]: the team model, the per-subsystem tightening recursion (4.7), terminal
//!   sets (4.9), the centralized problem P_C (4.6) and the subproblem designs (4.11).
//! - [`algorithm`]: Algorithm 4.1's step 1 (one centralized solve to start) and each
//!   subsystem's planner; the step sequence (each subsystem solves its own subproblem
//!   once per step, in order, with the others' plans (4.12) as data, falling back on
//!   its candidate) is the runtime's machines'.
//! - [`local`]: one subsystem's planner and the shared part of its plan (Remark 4.2),
//!   the unit the distributed runtime runs in each agent process.
//!
//! Scope: terminal sets are the origin (needs nilpotent candidates) or robust invariant
//! polytopes with a terminal gain; every subsystem's stage cost has the same kind.

pub mod algorithm;
pub mod delays;
pub mod families;
pub mod local;
pub mod simulate;
pub mod team;

pub use algorithm::{initial_plans, local_planner};
pub use families::{point_masses, MassesParams, PairCoupling};
pub use local::{
    candidate_plan, offsets_into, LocalOutcome, LocalPlanner, SharedPlan, SubsystemStep,
};
pub use simulate::{
    decoupled_design, referee, simulate_comparison, Method, TeamRun, TeamSimConfig, Verdict,
};
pub use team::{check_order, SubsystemSpec, TeamDesign, TeamSpec};
