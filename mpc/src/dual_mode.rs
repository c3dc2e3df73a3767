//! The dual-mode controller of Section 2.5.4 (after Ref. \[16\] of the thesis): inside
//! X_L — the maximal robust positively invariant set of `A + B K_L` within the
//! constraints — the linear law `u = K_L x`, which keeps the state in X_L; outside it,
//! robust MPC, which by Theorem 2.2 drives the state into X_C ⊆ X_L.

use crate::controller::RobustMpc;
use crate::error::Result;
use crate::sets::HPolytope;
use nalgebra::{DMatrix, DVector};

/// Which law acted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Robust MPC acted (the state was outside X_L).
    Mpc,
    /// The linear law `u = K_L x` acted (the state was inside X_L).
    Linear,
}

/// Dual-mode control (Section 2.5.4): `u = K_L x` inside X_L, robust MPC outside.
pub struct DualMode {
    /// The robust MPC that steers the state into X_C ⊆ X_L from outside X_L.
    pub mpc: RobustMpc,
    /// The linear gain `K_L` (`Nu × Nx`) used inside X_L.
    pub k_l: DMatrix<f64>,
    /// X_L (see [`crate::invariant::mroa`]).
    pub x_l: HPolytope,
}

impl DualMode {
    /// Membership tolerance of X_L on its (normalised) rows.
    pub const TOL: f64 = 1e-9;

    /// The control for state `x`; `None` when MPC has no feasible plan.
    pub fn step(&mut self, x: &DVector<f64>) -> Result<(Option<DVector<f64>>, Mode)> {
        if self.x_l.contains(x, Self::TOL) {
            return Ok((Some(&self.k_l * x), Mode::Linear));
        }
        Ok((self.mpc.step(x)?.control, Mode::Mpc))
    }
}
