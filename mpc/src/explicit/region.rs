//! Critical regions: where one working set of the parametric program stays optimal.
//!
//! With the working set `W` (equality rows and the inequality rows held active, linearly
//! independent) the KKT conditions
//!
//! ```text
//! [ H   M_Wᵀ ] [ z ]   [ −(f₀ + F θ)    ]
//! [ M_W  0   ] [ ξ ] = [ r_W₀ + R_W θ  ]
//! ```
//!
//! are linear in θ, so `z(θ) = Z θ + z₀` and `ξ(θ) = Ξ θ + ξ₀`. The region is where that
//! point stays optimal: the rows off `W` hold (primal feasibility) and the multipliers of
//! the inequality rows in `W` stay non-negative (dual feasibility), together with the
//! rows on θ alone (Bemporad, Morari, Dua & Pistikopoulos, Automatica 2002, Theorem 2;
//! for the mp-LP's selection, see [`super::explore`]).

use crate::error::{ExplicitError, MpcError, Result};
use crate::problem::ParametricProgram;
use crate::sets::HPolytope;
use nalgebra::{DMatrix, DVector};

/// A row of the region whose coefficients are below this norm (relative to 1 + its
/// offset) holds no parameter: it is dropped when satisfied, and empties the region
/// when violated by more than [`ZERO_ROW_TOL`].
pub const ZERO_ROW_TOL: f64 = 1e-10;

/// One piece of the explicit law: `z(θ) = Z θ + z₀` on `{θ : H θ ≤ k}` (rows of unit
/// norm, redundant rows removed).
#[derive(Debug, Clone, PartialEq)]
pub struct Region {
    /// Facet normals, one unit row per facet (rows × d).
    pub h: DMatrix<f64>,
    /// Facet offsets.
    pub k: DVector<f64>,
    /// Optimizer map Z (n × d).
    pub z_theta: DMatrix<f64>,
    /// Optimizer at θ = 0 of the affine piece.
    pub z0: DVector<f64>,
    /// The inequality rows of the program in the working set.
    pub active: Vec<usize>,
    /// For an mp-LP, the piece of the optimal cost on the region (the law is the
    /// least-norm point of the optimal face; `active` may then hold the value row,
    /// index = the program's number of inequality rows).
    pub value: Option<ValuePiece>,
}

impl Region {
    /// True when every facet row holds within `tol` (a distance: rows have unit norm).
    pub fn contains(&self, theta: &DVector<f64>, tol: f64) -> bool {
        (0..self.h.nrows()).all(|i| self.h.row(i).transpose().dot(theta) <= self.k[i] + tol)
    }
    /// The optimizer `Z θ + z₀` of the piece.
    pub fn optimizer(&self, theta: &DVector<f64>) -> DVector<f64> {
        &self.z_theta * theta + &self.z0
    }
    /// The input `u(k|k)`: the first `nu` entries of the optimizer.
    pub fn input(&self, theta: &DVector<f64>, nu: usize) -> DVector<f64> {
        self.optimizer(theta).rows(0, nu).into_owned()
    }
    /// The region as a polytope.
    pub fn polytope(&self) -> Result<HPolytope> {
        HPolytope::new(self.h.clone(), self.k.clone())
    }
}

/// An affine piece `J(θ) = aᵀθ + b` of an mp-LP's optimal cost (convex and piecewise
/// affine, so every piece is a lower bound of it, equal to it on the piece's region).
#[derive(Debug, Clone, PartialEq)]
pub struct ValuePiece {
    /// Gradient a.
    pub a: DVector<f64>,
    /// Offset b.
    pub b: f64,
}

/// The quadratic program whose working sets give the regions: the program's own cost,
/// or `½ zᵀ diag(ties) z` (the least weighted-norm selection of an mp-LP's optimal
/// face, see [`super::Ties`]). The rows are the
/// program's, some inequality rows held as equalities (`promoted`), and, with `value`,
/// one more inequality row `f₀ᵀz ≤ aᵀθ + b` (index `g.nrows()`): with the cost bounded by
/// a piece of the optimal cost, the feasible set is the optimal face wherever that piece
/// is the optimal cost, and empty elsewhere.
pub(crate) struct Kkt<'a> {
    pub prog: &'a ParametricProgram,
    pub ties: Option<DVector<f64>>,
    pub promoted: Vec<usize>,
    pub value: Option<ValuePiece>,
}

impl Kkt<'_> {
    /// Number of inequality rows: the program's, and the value row.
    pub fn num_rows(&self) -> usize {
        self.prog.g.nrows() + usize::from(self.value.is_some())
    }

    /// Inequality row i: coefficients, offset at θ = 0, θ-part (`row·z ≤ w + s·θ`).
    pub fn row(&self, i: usize) -> (DVector<f64>, f64, DVector<f64>) {
        let p = self.prog;
        if i < p.g.nrows() {
            (p.g.row(i).transpose(), p.w[i], p.s.row(i).transpose())
        } else {
            let v = self.value.as_ref().expect("the value row exists");
            (p.f0.clone(), v.b, v.a.clone())
        }
    }

    fn hessian(&self) -> DMatrix<f64> {
        if let Some(w) = &self.ties {
            DMatrix::from_diagonal(w)
        } else {
            self.prog.h.clone()
        }
    }

    /// The region of working set `active` (inequality rows, disjoint from `promoted`),
    /// found at `theta`. `None` when the region has no interior (thinner than
    /// `radius_tol`).
    pub fn region(
        &self,
        active: &[usize],
        theta: &DVector<f64>,
        radius_tol: f64,
    ) -> Result<Option<Region>> {
        let p = self.prog;
        let n = p.num_vars();
        let d = p.dim();
        let ne = p.e.nrows();
        // rows of M_W: equalities, promoted rows, active rows
        let held: Vec<usize> = self.promoted.iter().chain(active).copied().collect();
        let nw = ne + held.len();
        let mut kkt = DMatrix::zeros(n + nw, n + nw);
        kkt.view_mut((0, 0), (n, n)).copy_from(&self.hessian());
        let mut rhs = DMatrix::zeros(n + nw, d + 1);
        if self.ties.is_none() {
            rhs.view_mut((0, 0), (n, d)).copy_from(&(-&p.f_theta));
            rhs.view_mut((0, d), (n, 1)).copy_from(&(-&p.f0));
        }
        for r in 0..nw {
            let (row, r0, rt) = if r < ne {
                (
                    p.e.row(r).transpose(),
                    p.e0[r],
                    p.e_theta.row(r).transpose(),
                )
            } else {
                self.row(held[r - ne])
            };
            for c in 0..n {
                kkt[(n + r, c)] = row[c];
                kkt[(c, n + r)] = row[c];
            }
            for c in 0..d {
                rhs[(n + r, c)] = rt[c];
            }
            rhs[(n + r, d)] = r0;
        }
        let sol = kkt.lu().solve(&rhs).ok_or_else(|| {
            MpcError::Explicit(ExplicitError::Singular {
                rows: held.clone(),
                point: theta.iter().copied().collect(),
            })
        })?;
        if sol.iter().any(|v| !v.is_finite()) {
            return Err(MpcError::Explicit(ExplicitError::Singular {
                rows: held,
                point: theta.iter().copied().collect(),
            }));
        }
        let z_theta = sol.view((0, 0), (n, d)).into_owned();
        let z0 = sol.view((0, d), (n, 1)).column(0).into_owned();
        let mut rows: Vec<(DVector<f64>, f64)> = Vec::new();
        // primal feasibility of the rows off the working set
        let mut in_w = vec![false; self.num_rows()];
        for &i in &held {
            in_w[i] = true;
        }
        for i in (0..self.num_rows()).filter(|&i| !in_w[i]) {
            let (g, w, s) = self.row(i);
            let gz = z_theta.transpose() * &g - s;
            rows.push((gz, w - g.dot(&z0)));
        }
        // dual feasibility of the active rows: ξ = Ξ θ + ξ₀ ≥ 0
        for (a, _) in active.iter().enumerate() {
            let r = n + ne + self.promoted.len() + a;
            let xi = DVector::from_fn(d, |c, _| sol[(r, c)]);
            rows.push((-xi, sol[(r, d)]));
        }
        for i in 0..p.theta_rows.nrows() {
            rows.push((p.theta_rows.row(i).transpose(), p.theta_offsets[i]));
        }
        let Some(poly) = normalized(&rows, d)? else {
            return Ok(None);
        };
        let poly = match poly.remove_redundant() {
            Ok(poly) => poly,
            Err(MpcError::Set(_)) => return Ok(None),
            Err(e) => return Err(e),
        };
        match poly.chebyshev_center() {
            Ok(Some((_, r))) if r > radius_tol => {}
            Ok(_) | Err(MpcError::Solver { .. }) => return Ok(None),
            Err(MpcError::Set(_)) => {
                return Err(MpcError::Explicit(ExplicitError::Unbounded {
                    axis: unbounded_axis(&poly)?,
                }))
            }
            Err(e) => return Err(e),
        }
        Ok(Some(Region {
            h: poly.p,
            k: poly.q,
            z_theta,
            z0,
            active: active.to_vec(),
            value: self.value.clone(),
        }))
    }
}

/// Rows scaled to unit norm; rows without coefficients checked and dropped. `None` when
/// a row without coefficients is violated (the region is empty).
pub(crate) fn normalized(rows: &[(DVector<f64>, f64)], d: usize) -> Result<Option<HPolytope>> {
    let mut kept: Vec<(DVector<f64>, f64)> = Vec::with_capacity(rows.len());
    for (a, b) in rows {
        let nrm = a.norm();
        if nrm <= ZERO_ROW_TOL * (1.0 + b.abs()) {
            if *b < -ZERO_ROW_TOL {
                return Ok(None);
            }
            continue;
        }
        kept.push((a / nrm, b / nrm));
    }
    let h = DMatrix::from_fn(kept.len(), d, |r, c| kept[r].0[c]);
    let k = DVector::from_iterator(kept.len(), kept.iter().map(|r| r.1));
    Ok(Some(HPolytope::new(h, k)?))
}

/// The first axis along which `poly` is unbounded (for the error message).
pub(crate) fn unbounded_axis(poly: &HPolytope) -> Result<usize> {
    for axis in 0..poly.dim() {
        for sign in [1.0, -1.0] {
            let mut c = DVector::zeros(poly.dim());
            c[axis] = sign;
            if poly.support_extended(&c)? == f64::INFINITY {
                return Ok(axis);
            }
        }
    }
    Ok(0)
}
