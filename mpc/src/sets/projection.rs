//! Exact polytope operations that change the dimension or the shape of the facets:
//! projection (Fourier–Motzkin elimination, with equalities substituted first and
//! LP redundancy removal after every eliminated variable), linear images, Minkowski
//! sums of H-polytopes, containment and equality tests, and 2-D area.
//!
//! Fourier–Motzkin is exact but can square the number of rows per eliminated variable;
//! normalising rows, dropping duplicates and removing redundant rows by LP after each
//! step keeps the intermediate polytopes minimal, which is what makes it practical for
//! the state dimensions (≤ 4) and horizons of Section 2.5.3.

use super::{ConvexSet, HPolytope, SET_TOL};
use crate::error::{dim_err, MpcError, Result, SetError};
use crate::solver::{solve_lp, OfflineResult};
use nalgebra::{DMatrix, DVector};

/// Largest number of rows Fourier–Motzkin may create in one elimination before the
/// redundancy removal; beyond it the projection is refused (it would take too long).
pub const FM_MAX_ROWS: usize = 20_000;

/// Normalises rows to unit norm, drops all-zero rows (checking `0 ≤ q`) and exact
/// duplicates (keeping the tightest offset).
fn normalise(p: &DMatrix<f64>, q: &DVector<f64>) -> Result<(DMatrix<f64>, DVector<f64>)> {
    let n = p.ncols();
    let mut rows: Vec<(Vec<f64>, f64)> = Vec::with_capacity(p.nrows());
    for i in 0..p.nrows() {
        let nrm = p.row(i).norm();
        if nrm <= SET_TOL {
            if q[i] < -SET_TOL * (1.0 + q[i].abs()) {
                return Err(MpcError::Set(SetError::ProjectionEmptyRow { offset: q[i] }));
            }
            continue;
        }
        rows.push((p.row(i).iter().map(|v| v / nrm).collect(), q[i] / nrm));
    }
    rows.sort_by(|a, b| {
        a.0.iter()
            .zip(&b.0)
            .map(|(x, y)| x.partial_cmp(y).expect("finite"))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(a.1.partial_cmp(&b.1).expect("finite"))
    });
    let mut out: Vec<(Vec<f64>, f64)> = Vec::with_capacity(rows.len());
    for r in rows {
        match out.last_mut() {
            // the same direction (to round-off): keep the tighter offset, whichever
            // sorted first
            Some(last) if last.0.iter().zip(&r.0).all(|(a, b)| (a - b).abs() <= 1e-12) => {
                last.1 = last.1.min(r.1);
            }
            _ => out.push(r),
        }
    }
    let pm = DMatrix::from_fn(out.len(), n, |i, j| out[i].0[j]);
    let qv = DVector::from_iterator(out.len(), out.iter().map(|r| r.1));
    Ok((pm, qv))
}

/// Normalises equality rows to unit norm and drops all-zero ones (an empty set if such
/// a row reads `0 = f` with f ≠ 0).
fn normalise_equalities(
    e: &DMatrix<f64>,
    f: &DVector<f64>,
) -> Result<(DMatrix<f64>, DVector<f64>)> {
    let mut rows = Vec::new();
    for i in 0..e.nrows() {
        let nrm = e.row(i).norm();
        if nrm <= SET_TOL {
            if f[i].abs() > SET_TOL * (1.0 + f[i].abs()) {
                return Err(MpcError::Set(SetError::ProjectionEmptyEquality {
                    offset: f[i],
                }));
            }
            continue;
        }
        rows.push(i);
    }
    let em = DMatrix::from_fn(rows.len(), e.ncols(), |r, c| {
        e[(rows[r], c)] / e.row(rows[r]).norm()
    });
    let fv = DVector::from_iterator(rows.len(), rows.iter().map(|&r| f[r] / e.row(r).norm()));
    Ok((em, fv))
}

/// Removes variable `k` using an equality that contains it (Gaussian substitution).
fn substitute(poly: &HPolytope, k: usize) -> Result<Option<HPolytope>> {
    let e = &poly.e;
    let Some(r) = (0..e.nrows())
        .filter(|&r| e[(r, k)].abs() > SET_TOL)
        .max_by(|&a, &b| {
            e[(a, k)]
                .abs()
                .partial_cmp(&e[(b, k)].abs())
                .expect("finite")
        })
    else {
        return Ok(None);
    };
    let n = poly.dim();
    let keep: Vec<usize> = (0..n).filter(|&c| c != k).collect();
    // x_k = (f_r − Σ_{c≠k} e_rc x_c) / e_rk
    let piv = e[(r, k)];
    let elim = |m: &DMatrix<f64>, rhs: &DVector<f64>, skip: Option<usize>| {
        let rows: Vec<usize> = (0..m.nrows()).filter(|&i| Some(i) != skip).collect();
        let mm = DMatrix::from_fn(rows.len(), keep.len(), |i, j| {
            let ri = rows[i];
            m[(ri, keep[j])] - m[(ri, k)] * e[(r, keep[j])] / piv
        });
        let rr = DVector::from_iterator(
            rows.len(),
            rows.iter()
                .map(|&ri| rhs[ri] - m[(ri, k)] * poly.f[r] / piv),
        );
        (mm, rr)
    };
    let (p, q) = elim(&poly.p, &poly.q, None);
    let (e2, f2) = elim(&poly.e, &poly.f, Some(r));
    Ok(Some(HPolytope::with_equalities(p, q, e2, f2)?))
}

/// One Fourier–Motzkin step: eliminates variable `k` from the inequalities.
fn fourier_motzkin(poly: &HPolytope, k: usize) -> Result<HPolytope> {
    let n = poly.dim();
    let keep: Vec<usize> = (0..n).filter(|&c| c != k).collect();
    let (p, q) = (&poly.p, &poly.q);
    let (mut pos, mut neg, mut zero) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..p.nrows() {
        let a = p[(i, k)];
        if a > SET_TOL {
            pos.push(i);
        } else if a < -SET_TOL {
            neg.push(i);
        } else {
            zero.push(i);
        }
    }
    let count = zero.len() + pos.len() * neg.len();
    if count > FM_MAX_ROWS {
        return Err(MpcError::Set(SetError::Other(format!(
            "projection: eliminating one variable would create {count} rows (limit {FM_MAX_ROWS})"
        ))));
    }
    let mut rows: Vec<Vec<f64>> = Vec::with_capacity(count);
    let mut rhs: Vec<f64> = Vec::with_capacity(count);
    for &i in &zero {
        rows.push(keep.iter().map(|&c| p[(i, c)]).collect());
        rhs.push(q[i]);
    }
    for &i in &pos {
        for &j in &neg {
            // (−a_jk) row_i + a_ik row_j has no x_k
            let (wi, wj) = (-p[(j, k)], p[(i, k)]);
            rows.push(
                keep.iter()
                    .map(|&c| wi * p[(i, c)] + wj * p[(j, c)])
                    .collect(),
            );
            rhs.push(wi * q[i] + wj * q[j]);
        }
    }
    let pm = DMatrix::from_fn(rows.len(), keep.len(), |i, j| rows[i][j]);
    let e = DMatrix::from_fn(poly.e.nrows(), keep.len(), |i, j| poly.e[(i, keep[j])]);
    HPolytope::with_equalities(pm, DVector::from_vec(rhs), e, poly.f.clone())
}

impl HPolytope {
    /// The projection `{x_keep : ∃ x_rest, x ∈ self}` onto the coordinates `keep` (in the
    /// given order), exact: equalities are used to substitute variables first, the rest
    /// are eliminated by Fourier–Motzkin, cheapest first, with redundancy removal after
    /// each. Errors: empty set; too many rows. The result of projecting an unbounded
    /// polytope may be unbounded (see [`HPolytope::is_bounded`]).
    pub fn project(&self, keep: &[usize]) -> Result<HPolytope> {
        let n = self.dim();
        if keep.iter().any(|&k| k >= n) || keep.is_empty() {
            return Err(MpcError::Set(SetError::Other(format!(
                "projection onto {keep:?}: coordinates must be among 0..{n}"
            ))));
        }
        let mut seen = vec![false; n];
        for &k in keep {
            if std::mem::replace(&mut seen[k], true) {
                return Err(MpcError::Set(SetError::Other(format!(
                    "projection onto {keep:?}: repeated coordinate {k}"
                ))));
            }
        }
        // move the kept coordinates first, in order
        let order: Vec<usize> = keep
            .iter()
            .copied()
            .chain((0..n).filter(|c| !keep.contains(c)))
            .collect();
        let perm = |m: &DMatrix<f64>| DMatrix::from_fn(m.nrows(), n, |i, j| m[(i, order[j])]);
        let (p0, q0) = normalise(&perm(&self.p), &self.q)?;
        let (e0, f0) = normalise_equalities(&perm(&self.e), &self.f)?;
        let mut poly = HPolytope::with_equalities(p0, q0, e0, f0)?;
        while poly.dim() > keep.len() {
            let nk = keep.len();
            // substitute through an equality when one holds an eliminated variable
            let mut done = false;
            for k in nk..poly.dim() {
                if let Some(next) = substitute(&poly, k)? {
                    poly = next;
                    done = true;
                    break;
                }
            }
            if !done {
                // cheapest variable: fewest new rows
                let k = (nk..poly.dim())
                    .min_by_key(|&k| {
                        let pos = (0..poly.p.nrows())
                            .filter(|&i| poly.p[(i, k)] > SET_TOL)
                            .count();
                        let neg = (0..poly.p.nrows())
                            .filter(|&i| poly.p[(i, k)] < -SET_TOL)
                            .count();
                        pos * neg
                    })
                    .expect("a variable to eliminate");
                poly = fourier_motzkin(&poly, k)?;
            }
            let (p, q) = normalise(&poly.p, &poly.q)?;
            let (e, f) = normalise_equalities(&poly.e, &poly.f)?;
            poly = HPolytope::with_equalities(p, q, e, f)?.remove_redundant()?;
        }
        Ok(poly)
    }

    /// `{M x : x ∈ self}` for any `M` (by projecting `{(z, x) : z = M x, x ∈ self}`).
    pub fn image(&self, m: &DMatrix<f64>) -> Result<HPolytope> {
        let (nz, n) = (m.nrows(), self.dim());
        if m.ncols() != n {
            return Err(dim_err("image map columns", n, m.ncols()));
        }
        // z − M x = 0
        let mut link = DMatrix::zeros(nz, nz + n);
        link.view_mut((0, 0), (nz, nz)).fill_with_identity();
        link.view_mut((0, nz), (nz, n)).copy_from(&-m);
        let lifted = self.lift(nz, &link)?;
        lifted.project(&(0..nz).collect::<Vec<_>>())
    }

    /// `{(z, x)}` with x ∈ self and the extra equality rows `E' (z, x) = 0`.
    fn lift(&self, nz: usize, ex: &DMatrix<f64>) -> Result<HPolytope> {
        let n = self.dim();
        let mut p = DMatrix::zeros(self.p.nrows(), nz + n);
        p.view_mut((0, nz), (self.p.nrows(), n)).copy_from(&self.p);
        let mut e0 = DMatrix::zeros(self.e.nrows(), nz + n);
        e0.view_mut((0, nz), (self.e.nrows(), n)).copy_from(&self.e);
        let e = crate::linalg::vstack(&[&e0, ex]);
        let f = DVector::from_iterator(
            e.nrows(),
            self.f
                .iter()
                .copied()
                .chain(std::iter::repeat_n(0.0, ex.nrows())),
        );
        HPolytope::with_equalities(p, self.q.clone(), e, f)
    }

    /// The Minkowski sum `self ⊕ other` of two H-polytopes, exact (projection of
    /// `{(s, x) : x ∈ self, s − x ∈ other}` onto s).
    pub fn minkowski_sum(&self, other: &HPolytope) -> Result<HPolytope> {
        let n = self.dim();
        if other.dim() != n {
            return Err(dim_err("Minkowski sum operand", n, other.dim()));
        }
        // rows: self on x; other on (s − x)
        let rows_a = self.p.nrows();
        let rows_b = other.p.nrows();
        let mut p = DMatrix::zeros(rows_a + rows_b, 2 * n);
        p.view_mut((0, n), (rows_a, n)).copy_from(&self.p);
        p.view_mut((rows_a, 0), (rows_b, n)).copy_from(&other.p);
        p.view_mut((rows_a, n), (rows_b, n)).copy_from(&-&other.p);
        let q = DVector::from_iterator(
            rows_a + rows_b,
            self.q.iter().chain(other.q.iter()).copied(),
        );
        let (ea, eb) = (self.e.nrows(), other.e.nrows());
        let mut e = DMatrix::zeros(ea + eb, 2 * n);
        e.view_mut((0, n), (ea, n)).copy_from(&self.e);
        e.view_mut((ea, 0), (eb, n)).copy_from(&other.e);
        e.view_mut((ea, n), (eb, n)).copy_from(&-&other.e);
        let f = DVector::from_iterator(ea + eb, self.f.iter().chain(other.f.iter()).copied());
        HPolytope::with_equalities(p, q, e, f)?.project(&(0..n).collect::<Vec<_>>())
    }

    /// `self ⊕ S` for a support-function set S: `self ⊕ S` is represented by the sum of an
    /// H-polytope of S (boxes, points and polytopes, and linear images of those).
    pub fn minkowski_sum_set(&self, s: &ConvexSet) -> Result<HPolytope> {
        self.minkowski_sum(&s.to_polytope()?)
    }

    /// True when every row direction of the polytope has a finite support (bounded).
    pub fn is_bounded(&self) -> Result<bool> {
        let n = self.dim();
        for i in 0..n {
            for s in [1.0, -1.0] {
                let mut c = DVector::zeros(n);
                c[i] = s;
                match solve_lp(
                    (-&c).as_slice(),
                    &self.p,
                    self.q.as_slice(),
                    &self.e,
                    self.f.as_slice(),
                    "boundedness",
                )? {
                    OfflineResult::Unbounded => return Ok(false),
                    OfflineResult::Infeasible => return Ok(true),
                    OfflineResult::Optimal { .. } => {}
                }
            }
        }
        Ok(true)
    }

    /// `other ⊆ self`, by the support of `other` along every row of `self` (and both
    /// directions of every equality), to tolerance `tol·(‖row‖ + |offset|)` (relative to
    /// the row's scale, since LP supports carry relative round-off). An unbounded
    /// `other` is contained only where `self` is unbounded too.
    pub fn contains_polytope(&self, other: &HPolytope, tol: f64) -> Result<bool> {
        if other.dim() != self.dim() {
            return Err(dim_err("containment operand", self.dim(), other.dim()));
        }
        if other.is_empty()? {
            return Ok(true);
        }
        for i in 0..self.p.nrows() {
            let r = self.p.row(i).transpose();
            let slack = tol * (r.norm() + self.q[i].abs());
            if other.support_extended(&r)? > self.q[i] + slack {
                return Ok(false);
            }
        }
        for i in 0..self.e.nrows() {
            let r = self.e.row(i).transpose();
            let slack = tol * (r.norm() + self.f[i].abs());
            let (hi, lo) = (other.support_extended(&r)?, -other.support_extended(&-&r)?);
            if hi > self.f[i] + slack || lo < self.f[i] - slack {
                return Ok(false);
            }
        }
        Ok(true)
    }

    /// Set equality by containment both ways.
    pub fn equals(&self, other: &HPolytope, tol: f64) -> Result<bool> {
        Ok(self.contains_polytope(other, tol)? && other.contains_polytope(self, tol)?)
    }

    /// Area of a bounded 2-D polytope (shoelace over its vertices); 0 if empty.
    pub fn area_2d(&self) -> Result<f64> {
        let v = self.vertices_2d()?;
        if v.len() < 3 {
            return Ok(0.0);
        }
        let mut a = 0.0;
        for i in 0..v.len() {
            let (p, q) = (&v[i], &v[(i + 1) % v.len()]);
            a += p[0] * q[1] - q[0] * p[1];
        }
        Ok(0.5 * a.abs())
    }
}

impl HPolytope {
    /// Volume of a bounded full-dimensional polytope without equalities, exact: in 1-D
    /// the length, in 2-D the shoelace area, above that the pyramid decomposition
    /// `vol(P) = (1/n) Σ_i h_i vol_{n−1}(F_i)` over the facets F_i, with h_i the distance
    /// of the Chebyshev centre to facet i, each facet measured recursively in an
    /// orthonormal basis of its hyperplane. Redundant rows are removed first.
    pub fn volume(&self) -> Result<f64> {
        if self.e.nrows() > 0 {
            return Ok(0.0);
        }
        let n = self.dim();
        if self.is_empty()? {
            return Ok(0.0);
        }
        if !self.is_bounded()? {
            return Err(MpcError::Set(SetError::Other(
                "volume of an unbounded polytope".into(),
            )));
        }
        let poly = self.remove_redundant()?;
        if let Some(v) = poly.box_volume() {
            return Ok(v);
        }
        if n > MAX_VOLUME_DIM {
            return Err(MpcError::Set(SetError::VolumeDimension {
                dim: n,
                limit: MAX_VOLUME_DIM,
            }));
        }
        match n {
            0 => Ok(0.0),
            1 => {
                let c = DVector::from_element(1, 1.0);
                Ok(poly.support(&c)? + poly.support(&-c)?)
            }
            2 => poly.area_2d(),
            _ => {
                let Some((centre, radius)) = poly.chebyshev_center()? else {
                    return Ok(0.0);
                };
                if radius <= SET_TOL {
                    return Ok(0.0); // flat
                }
                let mut vol = 0.0;
                for i in 0..poly.p.nrows() {
                    let pi = poly.p.row(i).transpose();
                    let nrm = pi.norm();
                    let h = (poly.q[i] - pi.dot(&centre)) / nrm;
                    let basis = hyperplane_basis(&(&pi / nrm));
                    let x0 = &pi * (poly.q[i] / (nrm * nrm));
                    // facet: {y : P (x0 + V y) ≤ q} without row i
                    let rows: Vec<usize> = (0..poly.p.nrows()).filter(|&r| r != i).collect();
                    let pv = DMatrix::from_fn(rows.len(), n - 1, |r, c| {
                        (poly.p.row(rows[r]) * basis.column(c))[(0, 0)]
                    });
                    let qv = DVector::from_iterator(
                        rows.len(),
                        rows.iter()
                            .map(|&r| poly.q[r] - (poly.p.row(r) * &x0)[(0, 0)]),
                    );
                    let facet = HPolytope::new(pv, qv)?;
                    if facet.is_empty()? {
                        continue;
                    }
                    vol += h * facet.volume()?;
                }
                Ok(vol / n as f64)
            }
        }
    }
}

/// The largest dimension [`HPolytope::volume`] recurses in (boxes are exact in any).
pub const MAX_VOLUME_DIM: usize = 6;

impl HPolytope {
    /// The volume when every row bounds a single coordinate (an axis-aligned box, after
    /// redundant rows are removed): the product of the side lengths. `None` otherwise,
    /// or when a coordinate is not bounded on both sides.
    fn box_volume(&self) -> Option<f64> {
        let n = self.dim();
        if n == 0 {
            return None;
        }
        let (mut lo, mut hi) = (vec![f64::NEG_INFINITY; n], vec![f64::INFINITY; n]);
        for (r, row) in self.p.row_iter().enumerate() {
            let mut nz = row.iter().enumerate().filter(|(_, v)| **v != 0.0);
            let (i, &a) = nz.next()?;
            if nz.next().is_some() {
                return None;
            }
            let b = self.q[r] / a;
            if a > 0.0 {
                hi[i] = hi[i].min(b);
            } else {
                lo[i] = lo[i].max(b);
            }
        }
        lo.iter()
            .zip(&hi)
            .map(|(l, h)| (l.is_finite() && h.is_finite()).then(|| (h - l).max(0.0)))
            .product()
    }
}

/// An orthonormal basis (n × (n−1)) of the hyperplane orthogonal to the unit vector `u`
/// (Gram–Schmidt on the coordinate axes, dropping the one most aligned with u).
fn hyperplane_basis(u: &DVector<f64>) -> DMatrix<f64> {
    let n = u.len();
    let skip = (0..n)
        .max_by(|&a, &b| u[a].abs().partial_cmp(&u[b].abs()).expect("finite"))
        .expect("n >= 1");
    let mut basis: Vec<DVector<f64>> = vec![u.clone()];
    for k in (0..n).filter(|&k| k != skip) {
        let mut v = DVector::zeros(n);
        v[k] = 1.0;
        for b in &basis {
            let d = b.dot(&v);
            v -= b * d;
        }
        let nv = v.norm();
        basis.push(v / nv);
    }
    DMatrix::from_columns(&basis[1..])
}

impl ConvexSet {
    /// An H-polytope equal to the set, for boxes, points, polytopes, and images, sums and
    /// products of those (balls have none).
    pub fn to_polytope(&self) -> Result<HPolytope> {
        match self {
            ConvexSet::Polytope(p) => Ok(p.clone()),
            ConvexSet::Box { lower, upper } => HPolytope::from_box(lower, upper),
            ConvexSet::Point(x) => {
                let n = x.len();
                HPolytope::with_equalities(
                    DMatrix::zeros(0, n),
                    DVector::zeros(0),
                    DMatrix::identity(n, n),
                    x.clone(),
                )
            }
            ConvexSet::Image { map, set } => set.to_polytope()?.image(map),
            ConvexSet::Sum(parts) => {
                let mut it = parts.iter();
                let first = it.next().ok_or(MpcError::Set(SetError::EmptyMinkowski))?;
                let mut acc = first.to_polytope()?;
                for s in it {
                    acc = acc.minkowski_sum(&s.to_polytope()?)?;
                }
                Ok(acc)
            }
            ConvexSet::Product(parts) => {
                let polys = parts
                    .iter()
                    .map(|s| s.to_polytope())
                    .collect::<Result<Vec<_>>>()?;
                let n: usize = polys.iter().map(|p| p.dim()).sum();
                let (rows, eqs): (usize, usize) = polys
                    .iter()
                    .fold((0, 0), |(a, b), p| (a + p.p.nrows(), b + p.e.nrows()));
                let (mut p, mut e) = (DMatrix::zeros(rows, n), DMatrix::zeros(eqs, n));
                let (mut q, mut f) = (Vec::new(), Vec::new());
                let (mut r, mut re, mut c) = (0, 0, 0);
                for s in &polys {
                    p.view_mut((r, c), (s.p.nrows(), s.dim())).copy_from(&s.p);
                    e.view_mut((re, c), (s.e.nrows(), s.dim())).copy_from(&s.e);
                    q.extend(s.q.iter());
                    f.extend(s.f.iter());
                    r += s.p.nrows();
                    re += s.e.nrows();
                    c += s.dim();
                }
                HPolytope::with_equalities(p, DVector::from_vec(q), e, DVector::from_vec(f))
            }
            ConvexSet::Ball { .. } => Err(MpcError::Set(SetError::Other(
                "a ball has no H-representation; use a polytope approximation".into(),
            ))),
        }
    }
}
