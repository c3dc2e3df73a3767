//! The library's integration tests, one module per thesis topic, in one test binary
//! (`cargo test -p mpc --test suite`; one topic: `cargo test -p mpc --test suite dual_mode::`).
//! One binary rather than one per file: each binary links HiGHS and the whole library,
//! and two dozen links were minutes of every cold `make test` on two cores.

mod common;

mod active_set;
mod adaptive;
mod boundary;
mod bounds;
mod cones;
mod convergence;
mod dmpc;
mod dual_mode;
mod explicit;
mod formulations;
mod heavy;
mod invariant_sets;
mod offsets;
mod output_feedback;
mod performance;
mod properties;
mod robust_feasibility;
mod spacecraft;
mod terminal_sets;
mod time_delay;
mod variable_horizon;
