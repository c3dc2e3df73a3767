//! The lifted description of a convex set, in which images, Minkowski sums and
//! products of polytopes, boxes, balls and points are one conic program.

use super::ConvexSet;
use crate::error::Result;
use crate::solver::{solve_offline, Cone, ConicProblem, OfflineResult, Triplets};
use nalgebra::{DMatrix, DVector};

/// A set as `{T z + t : G z ≤ h, E z = f, (r_k − R_k z) ∈ SOC}` over stacked leaf
/// variables `z` (`T` = `map`, `t` = `offset`; each second-order block stored as
/// `(R_k, r_k)` in `s = r − R z` form), so that membership in images and Minkowski sums
/// becomes one conic program.
pub(super) struct Lifted {
    map: DMatrix<f64>,
    offset: DVector<f64>,
    ineq: DMatrix<f64>,
    ineq_rhs: DVector<f64>,
    eq: DMatrix<f64>,
    eq_rhs: DVector<f64>,
    socs: Vec<(DMatrix<f64>, DVector<f64>)>,
}

impl Lifted {
    /// The lifted description of `set`.
    pub(super) fn of(set: &ConvexSet) -> Lifted {
        match set {
            ConvexSet::Polytope(p) => Lifted::leaf(
                p.dim(),
                p.p.clone(),
                p.q.clone(),
                p.e.clone(),
                p.f.clone(),
                Vec::new(),
            ),
            ConvexSet::Box { lower, upper } => {
                let n = lower.len();
                let i = DMatrix::<f64>::identity(n, n);
                let g = crate::linalg::vstack(&[&i, &(-&i)]);
                let h = DVector::from_iterator(
                    2 * n,
                    upper.iter().copied().chain(lower.iter().map(|v| -v)),
                );
                Lifted::leaf(n, g, h, DMatrix::zeros(0, n), DVector::zeros(0), Vec::new())
            }
            ConvexSet::Ball { center, radius } => {
                // s = (r, z − c) ∈ SOC  ⇔  rows [0; −I] z, rhs [r; −c]
                let n = center.len();
                let mut g = DMatrix::zeros(n + 1, n);
                g.view_mut((1, 0), (n, n))
                    .copy_from(&(-DMatrix::<f64>::identity(n, n)));
                let mut h = DVector::zeros(n + 1);
                h[0] = *radius;
                h.rows_mut(1, n).copy_from(&(-center));
                Lifted::leaf(
                    n,
                    DMatrix::zeros(0, n),
                    DVector::zeros(0),
                    DMatrix::zeros(0, n),
                    DVector::zeros(0),
                    vec![(g, h)],
                )
            }
            ConvexSet::Point(p) => Lifted {
                map: DMatrix::zeros(p.len(), 0),
                offset: p.clone(),
                ineq: DMatrix::zeros(0, 0),
                ineq_rhs: DVector::zeros(0),
                eq: DMatrix::zeros(0, 0),
                eq_rhs: DVector::zeros(0),
                socs: Vec::new(),
            },
            ConvexSet::Image { map, set } => {
                let inner = Lifted::of(set);
                Lifted {
                    map: map * &inner.map,
                    offset: map * &inner.offset,
                    ..inner
                }
            }
            ConvexSet::Sum(parts) => Lifted::combine(parts.iter().map(Lifted::of).collect(), true),
            ConvexSet::Product(parts) => {
                Lifted::combine(parts.iter().map(Lifted::of).collect(), false)
            }
        }
    }

    fn leaf(
        n: usize,
        ineq: DMatrix<f64>,
        ineq_rhs: DVector<f64>,
        eq: DMatrix<f64>,
        eq_rhs: DVector<f64>,
        socs: Vec<(DMatrix<f64>, DVector<f64>)>,
    ) -> Self {
        let eq = if eq.nrows() == 0 {
            DMatrix::zeros(0, n)
        } else {
            eq
        };
        let ineq = if ineq.nrows() == 0 {
            DMatrix::zeros(0, n)
        } else {
            ineq
        };
        Lifted {
            map: DMatrix::identity(n, n),
            offset: DVector::zeros(n),
            ineq,
            ineq_rhs,
            eq,
            eq_rhs,
            socs,
        }
    }

    /// Membership of `x` to absolute tolerance `tol`: one feasibility problem
    /// `∃z: |T z + t − x| ≤ tol` per coordinate, over the lifted constraints on z.
    pub(super) fn contains(&self, x: &DVector<f64>, tol: f64) -> Result<bool> {
        let n = self.map.ncols();
        let d = x.len();
        // rows: |T z + t − x| ≤ tol, then the lifted constraints on z
        let cone_rows: usize = self.socs.iter().map(|(g, _)| g.nrows()).sum();
        let mut a = Triplets::new(2 * d + self.ineq.nrows() + self.eq.nrows() + cone_rows, n);
        let mut b = Vec::new();
        a.add_dense(0, 0, &self.eq);
        b.extend(self.eq_rhs.iter());
        let r0 = self.eq.nrows();
        a.add_dense(r0, 0, &self.map);
        a.add_dense(r0 + d, 0, &(-&self.map));
        b.extend((x - &self.offset).iter().map(|v| v + tol));
        b.extend((x - &self.offset).iter().map(|v| tol - v));
        a.add_dense(r0 + 2 * d, 0, &self.ineq);
        b.extend(self.ineq_rhs.iter());
        let mut cones = vec![
            Cone::Zero(self.eq.nrows()),
            Cone::Nonneg(2 * d + self.ineq.nrows()),
        ];
        let mut rows = r0 + 2 * d + self.ineq.nrows();
        for (g, h) in &self.socs {
            a.add_dense(rows, 0, g);
            b.extend(h.iter());
            cones.push(Cone::SecondOrder(g.nrows()));
            rows += g.nrows();
        }
        let problem = ConicProblem {
            p: Triplets::new(n, n),
            q: vec![0.0; n],
            a,
            b,
            cones,
        };
        Ok(matches!(
            solve_offline(&problem, "set membership")?,
            OfflineResult::Optimal { .. }
        ))
    }

    /// Stacks the parts' variables; `sum` adds their points (Minkowski sum), otherwise
    /// they are concatenated (Cartesian product).
    fn combine(parts: Vec<Lifted>, sum: bool) -> Self {
        let nz: usize = parts.iter().map(|p| p.map.ncols()).sum();
        let dim = if sum {
            parts.first().map_or(0, |p| p.map.nrows())
        } else {
            parts.iter().map(|p| p.map.nrows()).sum()
        };
        let mut out = Lifted {
            map: DMatrix::zeros(dim, nz),
            offset: DVector::zeros(dim),
            ineq: DMatrix::zeros(parts.iter().map(|p| p.ineq.nrows()).sum(), nz),
            ineq_rhs: DVector::zeros(0),
            eq: DMatrix::zeros(parts.iter().map(|p| p.eq.nrows()).sum(), nz),
            eq_rhs: DVector::zeros(0),
            socs: Vec::new(),
        };
        let (mut c0, mut r0, mut gi, mut ge) = (0, 0, 0, 0);
        let (mut hi, mut he) = (Vec::new(), Vec::new());
        for p in parts {
            let (d, n) = p.map.shape();
            let row0 = if sum { 0 } else { r0 };
            let mut blk = out.map.view_mut((row0, c0), (d, n));
            blk += &p.map;
            let mut off = out.offset.rows_mut(row0, d);
            off += &p.offset;
            out.ineq
                .view_mut((gi, c0), (p.ineq.nrows(), n))
                .copy_from(&p.ineq);
            out.eq
                .view_mut((ge, c0), (p.eq.nrows(), n))
                .copy_from(&p.eq);
            hi.extend(p.ineq_rhs.iter());
            he.extend(p.eq_rhs.iter());
            for (g, h) in p.socs {
                let mut wide = DMatrix::zeros(g.nrows(), nz);
                wide.view_mut((0, c0), (g.nrows(), n)).copy_from(&g);
                out.socs.push((wide, h));
            }
            gi += p.ineq.nrows();
            ge += p.eq.nrows();
            c0 += n;
            r0 += d;
        }
        out.ineq_rhs = DVector::from_vec(hi);
        out.eq_rhs = DVector::from_vec(he);
        out
    }
}
