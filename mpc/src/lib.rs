//! `mpc`: robust constrained Model Predictive Control by constraint tightening,
//! after A. G. Richards, *Robust Constrained Model Predictive Control*, MIT 2005.
//!
//! All control mathematics of dmpc lives here; the crate does no I/O.
//!
//! Map from the thesis to modules:
//! - eq. (2.1), (2.3), (2.44), (2.45), (3.23): [`system`]
//! - sets, Pontryagin difference (2.10): [`sets`]
//! - candidate policies K(j), L(j) (2.9), Remark 2.9, eq. (2.31): [`policy`]
//! - tightened output sets Y(j) (2.8), δ_max (2.30), Remark 2.7: [`tightening`]
//! - terminal sets (2.13), (2.32), (2.46): [`terminal`]
//! - the robust problem P(x, Y, W) (2.6)–(2.7): [`problem`], [`controller`]
//! - candidate solution (2.15) and anytime fallback (Remark 2.4): [`candidate`]
//! - robust convergence α, β, X_C (2.34)–(2.36): [`convergence`]
//! - closed-loop simulation and Monte Carlo: [`simulate`]; their summaries (what `dmpc sim --json`
//!   prints and the Python package returns): [`summary`]
//! - DMPC groundwork: communication requirements (Remark 4.2): [`communication`]
//! - decentralized MPC (Ch. 4): [`dmpc`]
//! - analytical performance prediction (Ch. 5, Algorithm 5.2): [`performance`]
//! - one interface for every kind of team, for the distributed runtime: [`team_kind`]
//! - MILP backend (HiGHS): [`milp`]; variable-horizon MPC, obstacles (2.6, Algorithm 2.2): [`variable_horizon`]
//! - the graphical proof of a design (Section 2.5.3): [`feasible`]
//! - explicit MPC by mp-LP / mp-QP, point location, C and Rust export (Section 6.1): [`explicit`]
//! - the simulated Sphere on its air table (Section 6.1.2): [`spheres`]
//! - the rover chaser on unicycle rovers, Algorithm 6.1 (Section 6.2): [`rovers`]
//!
//! # Examples
//!
//! Each is also in `mpc/examples/` (`cargo run --release -p mpc --example NAME`) and
//! runs as a doctest here, asserting the thesis's numbers.
//!
//! The tightened set `Y ∼ MW` by hand (`tightened_sets`):
//!
//! ```
#![doc = include_str!("../examples/tightened_sets.rs")]
//! ```
//!
//! The Section 2.5.1 robust controller in a closed loop (`robust_loop`):
//!
//! ```
#![doc = include_str!("../examples/robust_loop.rs")]
//! ```
//!
//! A decentralized team's closed loop (Algorithm 4.1) is the protocol's, in
//! `dmpc-runtime` (its example `two_mass_dmpc`).
#![warn(missing_docs)]

pub mod adaptive;
pub mod bounds;
pub mod candidate;
pub mod communication;
pub mod controller;
pub mod convergence;
pub mod cost;
pub mod design;
pub mod dmpc;
pub mod dual_mode;
pub mod error;
pub mod explicit;
pub mod feasible;
pub mod invariant;
pub mod linalg;
pub mod milp;
pub mod output_feedback;
pub mod performance;
pub mod policy;
pub mod problem;
pub mod rovers;
pub mod sets;
pub mod simulate;
pub mod solver;
pub mod spheres;
pub mod summary;
pub mod system;
pub mod team_kind;
pub mod terminal;
pub mod tightening;
pub mod time_delay;
pub mod uav;
pub mod uav_team;
pub mod variable_horizon;

pub use error::{MpcError, Result};
