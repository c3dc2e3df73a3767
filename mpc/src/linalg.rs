//! Small dense linear-algebra helpers on top of nalgebra.

use nalgebra::{DMatrix, DVector};

/// Relative tolerance used for rank decisions (singular values below
/// `RANK_TOL * sigma_max` count as zero).
pub const RANK_TOL: f64 = 1e-9;

/// A thin singular value decomposition `M = U diag(s) Vᵀ`, singular values descending.
#[derive(Debug, Clone, PartialEq)]
pub struct Svd {
    /// Left singular vectors, `m × r` with `r = min(m, n)` (a column is zero where `s` is zero).
    pub u: DMatrix<f64>,
    /// Singular values, `r` of them, descending.
    pub s: DVector<f64>,
    /// Right singular vectors, `n × r`, orthonormal columns.
    pub v: DMatrix<f64>,
}

/// Singular value decomposition by one-sided (Hestenes) Jacobi rotations.
///
/// nalgebra 0.33's `svd(true, true)` returns wrong singular values for some inputs
/// (dimforge/nalgebra#1172, still open; here e.g. a nilpotent 2×2 closed-loop matrix gave
/// a 1.7e-2 reconstruction error), which broke rank decisions and pseudo-inverses. The
/// matrices here are small, where Jacobi SVD is simple, accurate to round-off and fast.
pub fn svd(m: &DMatrix<f64>) -> Svd {
    if m.nrows() < m.ncols() {
        let t = svd(&m.transpose());
        return Svd {
            u: t.v,
            s: t.s,
            v: t.u,
        };
    }
    let (rows, n) = m.shape();
    let mut w = m.clone();
    let mut v = DMatrix::<f64>::identity(n, n);
    for _sweep in 0..80 {
        let mut rotated = false;
        for p in 0..n {
            for q in (p + 1)..n {
                let (mut alpha, mut beta, mut gamma) = (0.0, 0.0, 0.0);
                for i in 0..rows {
                    alpha += w[(i, p)] * w[(i, p)];
                    beta += w[(i, q)] * w[(i, q)];
                    gamma += w[(i, p)] * w[(i, q)];
                }
                if gamma == 0.0 || gamma.abs() <= f64::EPSILON * (alpha * beta).sqrt() {
                    continue;
                }
                rotated = true;
                let zeta = (beta - alpha) / (2.0 * gamma);
                let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
                let c = 1.0 / (1.0 + t * t).sqrt();
                let s = c * t;
                for i in 0..rows {
                    let (wp, wq) = (w[(i, p)], w[(i, q)]);
                    w[(i, p)] = c * wp - s * wq;
                    w[(i, q)] = s * wp + c * wq;
                }
                for i in 0..n {
                    let (vp, vq) = (v[(i, p)], v[(i, q)]);
                    v[(i, p)] = c * vp - s * vq;
                    v[(i, q)] = s * vp + c * vq;
                }
            }
        }
        if !rotated {
            break;
        }
    }
    let norms: Vec<f64> = (0..n).map(|j| w.column(j).norm()).collect();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| {
        norms[b]
            .partial_cmp(&norms[a])
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let mut u = DMatrix::zeros(rows, n);
    let mut vs = DMatrix::zeros(n, n);
    let mut s = DVector::zeros(n);
    for (k, &j) in order.iter().enumerate() {
        s[k] = norms[j];
        if norms[j] > 0.0 {
            u.set_column(k, &(w.column(j) / norms[j]));
        }
        vs.set_column(k, &v.column(j));
    }
    Svd { u, s, v: vs }
}

/// Singular values of `m`, descending.
pub fn singular_values(m: &DMatrix<f64>) -> DVector<f64> {
    if m.nrows() == 0 || m.ncols() == 0 {
        return DVector::zeros(0);
    }
    svd(m).s
}

/// Numerical rank of `m` with the relative tolerance [`RANK_TOL`].
pub fn rank(m: &DMatrix<f64>) -> usize {
    let s = singular_values(m);
    let smax = s.iter().fold(0.0_f64, |a, &v| a.max(v));
    if smax == 0.0 {
        return 0;
    }
    s.iter().filter(|&&v| v > RANK_TOL * smax).count()
}

/// Moore–Penrose pseudo-inverse with a relative singular-value cut-off.
pub fn pinv(m: &DMatrix<f64>) -> DMatrix<f64> {
    if m.nrows() == 0 || m.ncols() == 0 {
        return DMatrix::zeros(m.ncols(), m.nrows());
    }
    let d = svd(m);
    let smax = d.s.iter().fold(0.0_f64, |a, &v| a.max(v));
    let mut out = DMatrix::zeros(m.ncols(), m.nrows());
    for k in 0..d.s.len() {
        if smax > 0.0 && d.s[k] > RANK_TOL * smax {
            out += d.v.column(k) * d.u.column(k).transpose() / d.s[k];
        }
    }
    out
}

/// Orthonormal basis of the row space of `m` (rows of the result), i.e. a
/// well-conditioned replacement for the equality system `m x = 0`.
pub fn row_space_basis(m: &DMatrix<f64>, rel_tol: f64) -> DMatrix<f64> {
    if m.nrows() == 0 {
        return DMatrix::zeros(0, m.ncols());
    }
    let d = svd(m);
    let smax = d.s.iter().fold(0.0_f64, |a, &v| a.max(v));
    let keep: Vec<usize> = (0..d.s.len())
        .filter(|&k| smax > 0.0 && d.s[k] > rel_tol * smax)
        .collect();
    DMatrix::from_fn(keep.len(), m.ncols(), |r, c| d.v[(c, keep[r])])
}

/// `a^k` by repeated multiplication (k is small in every use here).
pub fn mat_pow(a: &DMatrix<f64>, k: usize) -> DMatrix<f64> {
    let mut r = DMatrix::identity(a.nrows(), a.ncols());
    for _ in 0..k {
        r = a * &r;
    }
    r
}

/// Largest absolute entry (max norm), 0 for an empty matrix.
pub fn max_abs(m: &DMatrix<f64>) -> f64 {
    m.iter().fold(0.0_f64, |acc, v| acc.max(v.abs()))
}

/// Row `i` of `m` as a column vector.
pub fn row(m: &DMatrix<f64>, i: usize) -> DVector<f64> {
    m.row(i).transpose()
}

/// Build a matrix from nested rows, checking that every row has the same length.
pub fn from_rows(rows: &[Vec<f64>]) -> Option<DMatrix<f64>> {
    let n = rows.first().map_or(0, |r| r.len());
    if rows.iter().any(|r| r.len() != n) {
        return None;
    }
    Some(DMatrix::from_fn(rows.len(), n, |i, j| rows[i][j]))
}

/// Stack matrices vertically (all must have the same column count).
pub fn vstack(blocks: &[&DMatrix<f64>]) -> DMatrix<f64> {
    let ncols = blocks.first().map_or(0, |b| b.ncols());
    let nrows: usize = blocks.iter().map(|b| b.nrows()).sum();
    let mut out = DMatrix::zeros(nrows, ncols);
    let mut r = 0;
    for b in blocks {
        out.view_mut((r, 0), (b.nrows(), ncols)).copy_from(b);
        r += b.nrows();
    }
    out
}

/// Stack matrices side by side (all must have the same row count).
pub fn hstack(blocks: &[&DMatrix<f64>]) -> DMatrix<f64> {
    let nrows = blocks.first().map_or(0, |b| b.nrows());
    let ncols: usize = blocks.iter().map(|b| b.ncols()).sum();
    let mut out = DMatrix::zeros(nrows, ncols);
    let mut c = 0;
    for b in blocks {
        out.view_mut((0, c), (nrows, b.ncols())).copy_from(b);
        c += b.ncols();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reconstruct(d: &Svd) -> DMatrix<f64> {
        &d.u * DMatrix::from_diagonal(&d.s) * d.v.transpose()
    }

    #[test]
    fn svd_of_the_matrix_nalgebra_gets_wrong() {
        // nilpotent closed loop A + B H(0) of a 2-step deadbeat policy (see `svd`)
        let m = DMatrix::from_row_slice(
            2,
            2,
            &[
                0.08252021977801785,
                0.2897271687872301,
                -0.023503445330021133,
                -0.08252021977801806,
            ],
        );
        let d = svd(&m);
        assert!((reconstruct(&d) - &m).amax() < 1e-15);
        assert!((d.s[0] - 0.31323061411725095).abs() < 1e-14 && d.s[1] < 1e-15);
        assert_eq!(rank(&m), 1);
        // pinv(M) M is the orthogonal projector onto the row space
        let p = pinv(&m) * &m;
        assert!((&p * &p - &p).amax() < 1e-14 && (p.trace() - 1.0).abs() < 1e-14);
    }

    #[test]
    fn svd_reconstructs_and_is_orthonormal() {
        for k in 0..200 {
            let (r, c) = (1 + k % 5, 1 + (k / 5) % 6);
            let m = DMatrix::from_fn(r, c, |i, j| {
                ((k * 31 + i * 7 + j * 13) as f64 * 0.71).sin()
                    * if (i + j) % 3 == 0 { 1e-3 } else { 1.0 }
            });
            let d = svd(&m);
            assert!((reconstruct(&d) - &m).amax() < 1e-13, "{m}");
            let kk = d.s.len();
            let utu = d.u.transpose() * &d.u;
            for i in 0..kk {
                if d.s[i] > 0.0 {
                    assert!((utu[(i, i)] - 1.0).abs() < 1e-12);
                }
            }
            assert!((d.v.transpose() * &d.v - DMatrix::<f64>::identity(kk, kk)).amax() < 1e-12);
            assert!(d.s.iter().zip(d.s.iter().skip(1)).all(|(a, b)| a >= b));
        }
        // rank-deficient and zero matrices
        let z = DMatrix::<f64>::zeros(3, 2);
        assert_eq!(rank(&z), 0);
        let r1 = DMatrix::from_row_slice(3, 2, &[1.0, 2.0, 2.0, 4.0, 3.0, 6.0]);
        assert_eq!(rank(&r1), 1);
        assert!((&r1 * pinv(&r1) * &r1 - &r1).amax() < 1e-13);
    }
}

/// A matrix's nonzeros by rows (compressed sparse rows), for products that most entries
/// would waste.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct RowNonzeros {
    start: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
}

impl RowNonzeros {
    /// The nonzeros of `m`.
    pub(crate) fn of(m: &DMatrix<f64>) -> Self {
        let mut r = RowNonzeros {
            start: Vec::with_capacity(m.nrows() + 1),
            ..Default::default()
        };
        r.start.push(0);
        for i in 0..m.nrows() {
            for c in 0..m.ncols() {
                let v = m[(i, c)];
                if v != 0.0 {
                    r.cols.push(c);
                    r.vals.push(v);
                }
            }
            r.start.push(r.cols.len());
        }
        r
    }

    /// Row `i` times `x`, in ascending column order.
    pub(crate) fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        let (a, b) = (self.start[i], self.start[i + 1]);
        self.cols[a..b]
            .iter()
            .zip(&self.vals[a..b])
            .map(|(&c, v)| v * x[c])
            .sum()
    }
}
