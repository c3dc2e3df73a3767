//! Stage costs ℓ(u, x) of eq. (2.6).

use crate::error::{dim_err, Result};
use nalgebra::{DMatrix, DVector};

/// Stage cost over the plan steps `j = 0..N`.
#[derive(Debug, Clone, PartialEq)]
pub enum StageCost {
    /// `xᵀQx + uᵀRu` (a QP).
    Quadratic {
        /// State weight Q, `Nx × Nx`, symmetric positive semidefinite.
        q: DMatrix<f64>,
        /// Input weight R, `Nu × Nu`, symmetric positive semidefinite.
        r: DMatrix<f64>,
    },
    /// Weighted one-norms `‖Q x‖₁ + ‖R u‖₁` (an LP with slack variables); `R = I`,
    /// `Q = 0` is the fuel cost Σ‖u‖₁ of Section 2.5.2.
    OneNorm {
        /// State weight Q, `k × Nx` (any number of rows k).
        q: DMatrix<f64>,
        /// Input weight R, `k × Nu` (any number of rows k).
        r: DMatrix<f64>,
    },
}

impl StageCost {
    /// Checks the weights against `nx` states and `nu` inputs (quadratic weights must also be
    /// symmetric positive semidefinite).
    pub fn validate(&self, nx: usize, nu: usize) -> Result<()> {
        let (q, r, quad) = match self {
            StageCost::Quadratic { q, r } => (q, r, true),
            StageCost::OneNorm { q, r } => (q, r, false),
        };
        if q.ncols() != nx || (quad && q.nrows() != nx) {
            return Err(dim_err(
                "cost state weight Q",
                format!("{}x{nx}", if quad { nx.to_string() } else { "k".into() }),
                format!("{}x{}", q.nrows(), q.ncols()),
            ));
        }
        if r.ncols() != nu || (quad && r.nrows() != nu) {
            return Err(dim_err(
                "cost input weight R",
                format!("{}x{nu}", if quad { nu.to_string() } else { "k".into() }),
                format!("{}x{}", r.nrows(), r.ncols()),
            ));
        }
        if quad {
            let sym = |m: &DMatrix<f64>| (m - m.transpose()).amax() <= 1e-12 * (1.0 + m.amax());
            let psd = |m: &DMatrix<f64>| {
                sym(m)
                    && m.clone()
                        .symmetric_eigen()
                        .eigenvalues
                        .iter()
                        .all(|&e| e >= -1e-12 * (1.0 + m.amax()))
            };
            if !psd(q) {
                return Err(crate::MpcError::Design(
                    "quadratic cost: Q must be symmetric positive semidefinite".into(),
                ));
            }
            if !psd(r) {
                return Err(crate::MpcError::Design(
                    "quadratic cost: R must be symmetric positive semidefinite".into(),
                ));
            }
        }
        Ok(())
    }

    /// ℓ(u, x).
    pub fn stage(&self, x: &DVector<f64>, u: &DVector<f64>) -> f64 {
        match self {
            StageCost::Quadratic { q, r } => {
                (x.transpose() * q * x)[0] + (u.transpose() * r * u)[0]
            }
            StageCost::OneNorm { q, r } => (q * x).lp_norm(1) + (r * u).lp_norm(1),
        }
    }
}
