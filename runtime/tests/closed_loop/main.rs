//! The closed-loop runs of every team kind, Algorithm 4.1/4.2 run by the protocol's
//! machines on the simulator (`dmpc_runtime::closed_loop`, `dmpc_runtime::sim::lockstep`):
//! the thesis's Chapter 4 examples and Theorem 4.1's guarantees, one module per topic, in
//! one test binary (`cargo test --release -p dmpc-runtime --test closed_loop`).

// the library's test fixtures (the thesis's examples), shared with its own suite
#[path = "../../../mpc/tests/suite/common.rs"]
mod common;

mod dmpc;
mod dmpc_delays;
mod highs_quiet;
mod solvers;
mod team_kind;
mod team_methods;
mod uav_delays;
mod uav_team;
