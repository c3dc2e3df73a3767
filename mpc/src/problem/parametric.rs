//! The MPC problem as a multi-parametric program in the state (Section 6.1; Bemporad,
//! Borrelli & Morari, "Model predictive control based on linear programming — the
//! explicit solution", IEEE TAC 2002, the thesis's Ref. [59]).
//!
//! P(x) of (2.6)–(2.7) is built once with `b = b₀ + B_x x` and `q = q₀ + Q_x x`
//! ([`MpcProblem`]); read densely, that is
//!
//! ```text
//! min_z ½ zᵀHz + (f₀ + F x)ᵀz   s.t.   G z ≤ w + S x,   E z = e₀ + T x,   S₀ x ≤ s₀,
//! ```
//!
//! an mp-LP when `H = 0` and `F = 0` (one-norm costs), an mp-QP otherwise. The last rows
//! hold no decision variable (e.g. `y(k|k) ∈ Y(0)` on the state itself).

use super::MpcProblem;
use crate::error::{ExplicitError, MpcError, Result};
use crate::solver::Cone;
use nalgebra::{DMatrix, DVector};

/// `min ½ zᵀHz + (f₀ + F θ)ᵀz  s.t.  G z ≤ w + S θ,  E z = e₀ + T θ,  S₀ θ ≤ s₀`.
#[derive(Debug, Clone, PartialEq)]
pub struct ParametricProgram {
    /// Hessian H (n × n); zero for an LP.
    pub h: DMatrix<f64>,
    /// Linear cost at θ = 0.
    pub f0: DVector<f64>,
    /// θ-part of the linear cost (n × d).
    pub f_theta: DMatrix<f64>,
    /// Inequality rows G (m × n).
    pub g: DMatrix<f64>,
    /// Their offsets at θ = 0.
    pub w: DVector<f64>,
    /// Their θ-part S (m × d).
    pub s: DMatrix<f64>,
    /// Equality rows E (k × n).
    pub e: DMatrix<f64>,
    /// Their right-hand side at θ = 0.
    pub e0: DVector<f64>,
    /// Their θ-part T (k × d).
    pub e_theta: DMatrix<f64>,
    /// Rows on θ alone, `S₀ θ ≤ s₀`.
    pub theta_rows: DMatrix<f64>,
    /// Their offsets.
    pub theta_offsets: DVector<f64>,
    /// Input dimension: the law is the first `nu` entries of z, `u(k|k)`.
    pub nu: usize,
    /// Input steps in z: its first `nu · steps` entries are `u(k|k) … u(k+N|k)`.
    pub steps: usize,
}

impl ParametricProgram {
    /// Parameter dimension d (the state dimension).
    pub fn dim(&self) -> usize {
        self.s.ncols()
    }
    /// Number of decision variables n.
    pub fn num_vars(&self) -> usize {
        self.g.ncols()
    }
    /// True for an mp-LP: no quadratic term and a cost that does not depend on θ.
    pub fn is_lp(&self) -> bool {
        self.h.amax() == 0.0 && self.f_theta.amax() == 0.0
    }
    /// Right-hand side `w + S θ` of the inequality rows.
    pub fn ineq_rhs(&self, theta: &DVector<f64>) -> DVector<f64> {
        &self.w + &self.s * theta
    }
    /// Right-hand side `e₀ + T θ` of the equality rows.
    pub fn eq_rhs(&self, theta: &DVector<f64>) -> DVector<f64> {
        &self.e0 + &self.e_theta * theta
    }
    /// Linear cost `f₀ + F θ`.
    pub fn linear_cost(&self, theta: &DVector<f64>) -> DVector<f64> {
        &self.f0 + &self.f_theta * theta
    }
    /// The objective `½ zᵀHz + (f₀ + F θ)ᵀz` (the conic objective, without the constant
    /// terms of the MPC cost).
    pub fn objective(&self, theta: &DVector<f64>, z: &DVector<f64>) -> f64 {
        0.5 * z.dot(&(&self.h * z)) + self.linear_cost(theta).dot(z)
    }
    /// True when `θ` satisfies the rows on θ alone (`S₀ θ ≤ s₀`, exactly).
    pub fn theta_rows_hold(&self, theta: &DVector<f64>) -> bool {
        self.theta_rows.nrows() == 0
            || (&self.theta_rows * theta - &self.theta_offsets).max() <= 0.0
    }

    /// Largest violation of the constraints by `z` at `θ` (≤ 0 when all hold; equalities
    /// count by their absolute residual).
    pub fn violation(&self, theta: &DVector<f64>, z: &DVector<f64>) -> f64 {
        let mut v = f64::NEG_INFINITY;
        if self.g.nrows() > 0 {
            v = v.max((&self.g * z - self.ineq_rhs(theta)).max());
        }
        if self.e.nrows() > 0 {
            v = v.max((&self.e * z - self.eq_rhs(theta)).amax());
        }
        if self.theta_rows.nrows() > 0 {
            v = v.max((&self.theta_rows * theta - &self.theta_offsets).max());
        }
        v
    }
}

impl MpcProblem {
    /// The problem as a multi-parametric program in the state, for the explicit
    /// solution. Refused for problems with second-order cones (the explicit law is
    /// piecewise affine for polytopic constraints) and for DMPC subproblems.
    pub fn parametric(&self) -> Result<ParametricProgram> {
        if self.has_output_offsets() {
            return Err(MpcError::Explicit(ExplicitError::Offsets));
        }
        let cones = self
            .conic
            .cones
            .iter()
            .filter(|c| matches!(c, Cone::SecondOrder(_)))
            .count()
            + self.state_cones.len();
        if cones > 0 {
            return Err(MpcError::Explicit(ExplicitError::NotLinear { cones }));
        }
        let a = self.conic.a.to_dense();
        let n = self.conic.num_vars();
        let d = self.bx.ncols();
        let mut eq = Vec::new();
        let mut ineq = Vec::new();
        let mut row = 0;
        for cone in &self.conic.cones {
            let k = cone.size();
            match cone {
                Cone::Zero(_) => eq.extend(row..row + k),
                _ => ineq.extend(row..row + k),
            }
            row += k;
        }
        let pick = |rows: &[usize], m: &DMatrix<f64>| {
            DMatrix::from_fn(rows.len(), m.ncols(), |r, c| m[(rows[r], c)])
        };
        let pick_v =
            |rows: &[usize]| DVector::from_iterator(rows.len(), rows.iter().map(|&r| self.b0[r]));
        let h = self.conic.p.to_dense();
        let f_theta = self.qx.columns(0, d).into_owned();
        let f0 = self.qx.column(d).into_owned();
        Ok(ParametricProgram {
            h: if h.nrows() == n {
                h
            } else {
                DMatrix::zeros(n, n)
            },
            f0,
            f_theta,
            g: pick(&ineq, &a),
            w: pick_v(&ineq),
            s: pick(&ineq, &self.bx),
            e: pick(&eq, &a),
            e0: pick_v(&eq),
            e_theta: pick(&eq, &self.bx),
            theta_rows: self.state_rows.clone(),
            theta_offsets: self.state_offsets.clone(),
            nu: self.nu,
            steps: self.horizon + 1,
        })
    }
}
