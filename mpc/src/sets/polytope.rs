//! H-polytopes `{x : P x ≤ q, E x = f}`.

use super::{ConvexSet, SET_TOL};
use crate::error::{dim_err, MpcError, Result, SetError};
use crate::linalg::{row, vstack};
use crate::solver::{solve_lp, OfflineResult};
use nalgebra::{DMatrix, DVector};

/// `{x : P x ≤ q, E x = f}`. `E` may have no rows.
#[derive(Debug, Clone, PartialEq)]
pub struct HPolytope {
    /// Inequality rows P, `m × n`.
    pub p: DMatrix<f64>,
    /// Inequality offsets q, one per row of P.
    pub q: DVector<f64>,
    /// Equality rows E, `k × n` (k may be 0).
    pub e: DMatrix<f64>,
    /// Equality right-hand side f, one per row of E.
    pub f: DVector<f64>,
}

impl HPolytope {
    /// `{x : P x ≤ q}`.
    pub fn new(p: DMatrix<f64>, q: DVector<f64>) -> Result<Self> {
        let n = p.ncols();
        Self::with_equalities(p, q, DMatrix::zeros(0, n), DVector::zeros(0))
    }

    /// `{x : P x ≤ q, E x = f}`.
    pub fn with_equalities(
        p: DMatrix<f64>,
        q: DVector<f64>,
        e: DMatrix<f64>,
        f: DVector<f64>,
    ) -> Result<Self> {
        if p.nrows() != q.len() {
            return Err(dim_err(
                "polytope offsets q (one per row of P)",
                p.nrows(),
                q.len(),
            ));
        }
        if e.nrows() != f.len() {
            return Err(dim_err(
                "polytope equality right-hand side (one per row of E)",
                e.nrows(),
                f.len(),
            ));
        }
        if e.nrows() > 0 && e.ncols() != p.ncols() {
            return Err(dim_err("polytope equality columns", p.ncols(), e.ncols()));
        }
        if p.iter()
            .chain(q.iter())
            .chain(e.iter())
            .chain(f.iter())
            .any(|v| v.is_nan())
        {
            return Err(MpcError::Set(SetError::Other(
                "polytope data contains NaN".into(),
            )));
        }
        let e = if e.nrows() == 0 {
            DMatrix::zeros(0, p.ncols())
        } else {
            e
        };
        Ok(Self { p, q, e, f })
    }

    /// Axis-aligned box `{x : lower ≤ x ≤ upper}` as rows `[I; -I]`.
    pub fn from_box(lower: &DVector<f64>, upper: &DVector<f64>) -> Result<Self> {
        if lower.len() != upper.len() {
            return Err(dim_err("box bounds", lower.len(), upper.len()));
        }
        let n = lower.len();
        let i = DMatrix::<f64>::identity(n, n);
        let p = vstack(&[&i, &(-&i)]);
        let mut q = DVector::zeros(2 * n);
        q.rows_mut(0, n).copy_from(upper);
        q.rows_mut(n, n).copy_from(&(-lower));
        Self::new(p, q)
    }

    /// `{x : |x_i| ≤ h_i}`.
    pub fn symmetric_box(half_widths: &DVector<f64>) -> Result<Self> {
        Self::from_box(&(-half_widths), half_widths)
    }

    /// Dimension n of the space (columns of P).
    pub fn dim(&self) -> usize {
        self.p.ncols()
    }
    /// Number of inequality rows of P.
    pub fn num_inequalities(&self) -> usize {
        self.p.nrows()
    }

    /// Membership with absolute tolerance `tol` on every row.
    pub fn contains(&self, x: &DVector<f64>, tol: f64) -> bool {
        x.len() == self.dim()
            && (&self.p * x - &self.q).iter().all(|&v| v <= tol)
            && (&self.e * x - &self.f).iter().all(|&v| v.abs() <= tol)
    }

    /// Largest violation `max_i (P x − q)_i` and `|E x − f|` (≤ 0 means inside).
    pub fn violation(&self, x: &DVector<f64>) -> f64 {
        let a = (&self.p * x - &self.q)
            .iter()
            .fold(f64::NEG_INFINITY, |m, &v| m.max(v));
        let b = (&self.e * x - &self.f)
            .iter()
            .fold(f64::NEG_INFINITY, |m, &v| m.max(v.abs()));
        a.max(b)
    }

    /// Support function `h(c) = max {cᵀx : x ∈ P}` by LP; `-inf` if empty, error if unbounded.
    pub fn support(&self, c: &DVector<f64>) -> Result<f64> {
        let h = self.support_extended(c)?;
        if h == f64::INFINITY {
            return Err(MpcError::Set(SetError::Other(format!(
                "polytope is unbounded in direction {:?}",
                c.as_slice()
            ))));
        }
        Ok(h)
    }

    /// As [`HPolytope::support`], with `+inf` for a direction in which P is unbounded.
    pub fn support_extended(&self, c: &DVector<f64>) -> Result<f64> {
        if c.len() != self.dim() {
            return Err(dim_err("support direction", self.dim(), c.len()));
        }
        if c.iter().all(|&v| v == 0.0) {
            return Ok(if self.is_empty()? {
                f64::NEG_INFINITY
            } else {
                0.0
            });
        }
        let neg: Vec<f64> = c.iter().map(|v| -v).collect();
        match solve_lp(
            &neg,
            &self.p,
            self.q.as_slice(),
            &self.e,
            self.f.as_slice(),
            "polytope support function",
        )? {
            OfflineResult::Optimal { objective, .. } => Ok(-objective),
            OfflineResult::Infeasible => Ok(f64::NEG_INFINITY),
            OfflineResult::Unbounded => Ok(f64::INFINITY),
        }
    }

    /// True when no point satisfies the constraints.
    pub fn is_empty(&self) -> Result<bool> {
        let zero = vec![0.0; self.dim()];
        Ok(matches!(
            solve_lp(
                &zero,
                &self.p,
                self.q.as_slice(),
                &self.e,
                self.f.as_slice(),
                "polytope emptiness"
            )?,
            OfflineResult::Infeasible
        ))
    }

    /// Chebyshev centre and radius (largest inscribed ball within the affine hull given by
    /// the equalities, rows measured with their Euclidean norms); `None` if empty.
    pub fn chebyshev_center(&self) -> Result<Option<(DVector<f64>, f64)>> {
        let n = self.dim();
        let m = self.p.nrows();
        let mut g = DMatrix::zeros(m + 1, n + 1);
        g.view_mut((0, 0), (m, n)).copy_from(&self.p);
        for i in 0..m {
            g[(i, n)] = self.p.row(i).norm();
        }
        g[(m, n)] = -1.0; // r >= 0
        let mut h = self.q.as_slice().to_vec();
        h.push(0.0);
        let mut e = DMatrix::zeros(self.e.nrows(), n + 1);
        e.view_mut((0, 0), (self.e.nrows(), n)).copy_from(&self.e);
        let mut c = vec![0.0; n + 1];
        c[n] = -1.0;
        match solve_lp(&c, &g, &h, &e, self.f.as_slice(), "Chebyshev centre")? {
            OfflineResult::Optimal { x, .. } => {
                Ok(Some((DVector::from_column_slice(&x[..n]), x[n])))
            }
            OfflineResult::Infeasible => Ok(None),
            OfflineResult::Unbounded => Err(MpcError::Set(SetError::Other(
                "Chebyshev ball is unbounded (set is unbounded)".into(),
            ))),
        }
    }

    /// Pontryagin difference `self ∼ S = {x : x + s ∈ self ∀ s ∈ S}` (eq. 2.10), exact:
    /// every offset is reduced by the support function of `S` along its row, so the
    /// number of inequalities never grows. Equalities survive only if `S` is flat along
    /// them; otherwise the difference is empty and an error says so.
    pub fn pontryagin_difference(&self, s: &ConvexSet) -> Result<HPolytope> {
        if s.dim() != self.dim() {
            return Err(dim_err(
                "Pontryagin difference operand",
                self.dim(),
                s.dim(),
            ));
        }
        let mut q = self.q.clone();
        for i in 0..self.p.nrows() {
            q[i] -= s.support(&row(&self.p, i))?;
        }
        let mut f = self.f.clone();
        for i in 0..self.e.nrows() {
            let r = row(&self.e, i);
            let hi = s.support(&r)?;
            let lo = -s.support(&(-&r))?;
            if hi - lo > SET_TOL * (1.0 + r.norm()) {
                return Err(MpcError::Set(SetError::PontryaginEmpty {
                    spread: hi - lo,
                    row: i,
                }));
            }
            f[i] -= 0.5 * (hi + lo);
        }
        HPolytope::with_equalities(self.p.clone(), q, self.e.clone(), f)
    }

    /// Intersection (rows stacked).
    pub fn intersect(&self, other: &HPolytope) -> Result<HPolytope> {
        if other.dim() != self.dim() {
            return Err(dim_err("polytope intersection", self.dim(), other.dim()));
        }
        let p = vstack(&[&self.p, &other.p]);
        let e = vstack(&[&self.e, &other.e]);
        let q = DVector::from_iterator(p.nrows(), self.q.iter().chain(other.q.iter()).copied());
        let f = DVector::from_iterator(e.nrows(), self.f.iter().chain(other.f.iter()).copied());
        HPolytope::with_equalities(p, q, e, f)
    }

    /// Preimage `{x : M x ∈ self}`.
    pub fn preimage(&self, m: &DMatrix<f64>) -> Result<HPolytope> {
        if m.nrows() != self.dim() {
            return Err(dim_err("preimage map rows", self.dim(), m.nrows()));
        }
        HPolytope::with_equalities(&self.p * m, self.q.clone(), &self.e * m, self.f.clone())
    }

    /// Removes rows that are all zero (after checking they are satisfied) and rows that
    /// are implied by the others (one LP per row). Returns an error if a zero row is
    /// violated, i.e. the set is empty.
    pub fn remove_redundant(&self) -> Result<HPolytope> {
        let n = self.dim();
        let mut keep: Vec<usize> = Vec::new();
        for i in 0..self.p.nrows() {
            let nrm = self.p.row(i).norm();
            if nrm <= SET_TOL {
                if self.q[i] < -SET_TOL {
                    return Err(MpcError::Set(SetError::EmptyRow {
                        row: i,
                        offset: self.q[i],
                    }));
                }
            } else {
                keep.push(i);
            }
        }
        // Candidate rows in order; drop row i if max P_i x over the others (with row i
        // relaxed by 1) stays below q_i.
        let mut active = keep.clone();
        let mut idx = 0;
        while idx < active.len() {
            let i = active[idx];
            let g = DMatrix::from_fn(active.len(), n, |r, c| self.p[(active[r], c)]);
            let mut h: Vec<f64> = active.iter().map(|&r| self.q[r]).collect();
            let scale = self.p.row(i).norm();
            h[idx] += scale;
            let c: Vec<f64> = self.p.row(i).iter().map(|v| -v).collect();
            // a failed LP keeps the row (keeping a redundant row is always safe)
            let res = solve_lp(&c, &g, &h, &self.e, self.f.as_slice(), "redundancy removal");
            match res.unwrap_or(OfflineResult::Unbounded) {
                OfflineResult::Optimal { objective, .. }
                    if -objective <= self.q[i] + SET_TOL * scale.max(1.0) =>
                {
                    active.remove(idx);
                }
                OfflineResult::Infeasible => {
                    return Err(MpcError::Set(SetError::EmptyAfterRedundancy));
                }
                _ => idx += 1,
            }
        }
        let p = DMatrix::from_fn(active.len(), n, |r, c| self.p[(active[r], c)]);
        let q = DVector::from_iterator(active.len(), active.iter().map(|&r| self.q[r]));
        HPolytope::with_equalities(p, q, self.e.clone(), self.f.clone())
    }

    /// Vertices of a bounded 2-D polytope without equalities, in counter-clockwise order
    /// (for plots). Empty vector if the set is empty.
    pub fn vertices_2d(&self) -> Result<Vec<DVector<f64>>> {
        if self.dim() != 2 || self.e.nrows() > 0 {
            return Err(MpcError::Set(SetError::Other(format!(
                "2-D vertex enumeration needs a 2-D polytope without equalities (dimension {}, {} equalities)",
                self.dim(),
                self.e.nrows()
            ))));
        }
        let m = self.p.nrows();
        let scale = self.q.iter().fold(1.0_f64, |a, v| a.max(v.abs()));
        let tol = 1e-9 * scale;
        let mut pts: Vec<DVector<f64>> = Vec::new();
        for i in 0..m {
            for j in (i + 1)..m {
                let (a, b, c, d) = (
                    self.p[(i, 0)],
                    self.p[(i, 1)],
                    self.p[(j, 0)],
                    self.p[(j, 1)],
                );
                let det = a * d - b * c;
                let ni = (a * a + b * b).sqrt();
                let nj = (c * c + d * d).sqrt();
                if det.abs() <= 1e-12 * ni * nj {
                    continue;
                }
                let x = (self.q[i] * d - b * self.q[j]) / det;
                let y = (a * self.q[j] - c * self.q[i]) / det;
                let v = DVector::from_vec(vec![x, y]);
                if self.contains(&v, tol) && !pts.iter().any(|p| (p - &v).norm() <= 1e-9 * scale) {
                    pts.push(v);
                }
            }
        }
        if pts.is_empty() {
            return Ok(pts);
        }
        let cx = pts.iter().map(|p| p[0]).sum::<f64>() / pts.len() as f64;
        let cy = pts.iter().map(|p| p[1]).sum::<f64>() / pts.len() as f64;
        pts.sort_by(|p, q| {
            let ap = (p[1] - cy).atan2(p[0] - cx);
            let aq = (q[1] - cy).atan2(q[0] - cx);
            ap.partial_cmp(&aq).unwrap_or(std::cmp::Ordering::Equal)
        });
        Ok(pts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_box() -> HPolytope {
        HPolytope::symmetric_box(&DVector::from_vec(vec![1.0, 1.0])).unwrap()
    }

    #[test]
    fn support_membership_and_chebyshev() {
        let b = unit_box();
        assert!((b.support(&DVector::from_vec(vec![1.0, 2.0])).unwrap() - 3.0).abs() < 1e-7);
        assert!(b.contains(&DVector::from_vec(vec![1.0, -1.0]), 1e-12));
        assert!(!b.contains(&DVector::from_vec(vec![1.01, 0.0]), 1e-12));
        let (c, r) = b.chebyshev_center().unwrap().unwrap();
        assert!(c.norm() < 1e-6 && (r - 1.0).abs() < 1e-6);
        let empty = HPolytope::new(
            DMatrix::from_row_slice(2, 1, &[1.0, -1.0]),
            DVector::from_vec(vec![-1.0, -1.0]),
        )
        .unwrap();
        assert!(empty.is_empty().unwrap());
        assert!(empty.chebyshev_center().unwrap().is_none());
    }

    #[test]
    fn pontryagin_difference_of_boxes_is_exact() {
        let b = unit_box();
        let small = ConvexSet::symmetric_box(DVector::from_vec(vec![0.25, 0.5]));
        let d = b.pontryagin_difference(&small).unwrap();
        assert_eq!(d.num_inequalities(), 4);
        let expect = [0.75, 0.5, 0.75, 0.5];
        for (v, e) in d.q.iter().zip(expect) {
            assert!((v - e).abs() < 1e-7, "{v} vs {e}");
        }
        // property (2.11): a ∈ A∼B, b ∈ B ⇒ a + b ∈ A
        let a = DVector::from_vec(vec![0.75, -0.5]);
        let bb = DVector::from_vec(vec![0.25, -0.5]);
        assert!(d.contains(&a, 1e-7) && b.contains(&(a + bb), 1e-7));
    }

    #[test]
    fn redundancy_removal_keeps_the_set() {
        let b = unit_box();
        let extra = HPolytope::new(
            DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 0.0]),
            DVector::from_vec(vec![5.0, 1.0]),
        )
        .unwrap();
        let r = b.intersect(&extra).unwrap().remove_redundant().unwrap();
        assert_eq!(r.num_inequalities(), 4);
        let cut = HPolytope::new(
            DMatrix::from_row_slice(1, 2, &[1.0, 1.0]),
            DVector::from_vec(vec![1.0]),
        )
        .unwrap();
        assert_eq!(
            b.intersect(&cut)
                .unwrap()
                .remove_redundant()
                .unwrap()
                .num_inequalities(),
            5
        );
    }

    #[test]
    fn vertices_of_a_cut_square() {
        let cut = HPolytope::new(
            DMatrix::from_row_slice(1, 2, &[1.0, 1.0]),
            DVector::from_vec(vec![1.0]),
        )
        .unwrap();
        let v = unit_box().intersect(&cut).unwrap().vertices_2d().unwrap();
        assert_eq!(v.len(), 5);
    }
}
