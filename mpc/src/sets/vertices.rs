//! Vertex enumeration of bounded H-polytopes in any dimension.
//!
//! A vertex of `{x : P x ≤ q, E x = f}` in ℝⁿ is a point of the set where the
//! equalities and `n − rank(E)` independent inequality rows hold with equality. After
//! redundant rows are removed, every such basis of active rows is tried: the point it
//! determines is kept when it lies in the set. The number of bases is C(m, n − rank E),
//! so the enumeration is refused above [`MAX_VERTEX_BASES`] (the sets of the thesis have
//! a few dozen rows in at most four dimensions: thousands of bases).

use super::HPolytope;
use crate::error::{MpcError, Result, SetError};
use crate::linalg::{rank, vstack, RANK_TOL};
use nalgebra::{DMatrix, DVector};

/// The most row bases [`HPolytope::vertices`] tries.
pub const MAX_VERTEX_BASES: u128 = 5_000_000;

/// Membership tolerance of a candidate vertex, relative to the largest offset
/// (as in [`HPolytope::vertices_2d`]).
const VERTEX_TOL: f64 = 1e-9;

/// C(m, k), saturating.
fn binomial(m: usize, k: usize) -> u128 {
    let k = k.min(m - k.min(m));
    (0..k).fold(1u128, |acc, i| {
        acc.saturating_mul((m - i) as u128) / (i as u128 + 1)
    })
}

/// Calls `f` on every increasing k-subset of 0..m.
fn for_each_subset(m: usize, k: usize, f: &mut dyn FnMut(&[usize])) {
    let mut idx: Vec<usize> = (0..k).collect();
    if k > m {
        return;
    }
    loop {
        f(&idx);
        // advance to the next subset in lexicographic order
        let mut i = k;
        loop {
            if i == 0 {
                return;
            }
            i -= 1;
            if idx[i] < m - k + i {
                idx[i] += 1;
                for j in i + 1..k {
                    idx[j] = idx[j - 1] + 1;
                }
                break;
            }
        }
    }
}

impl HPolytope {
    /// Vertices of a bounded polytope in any dimension; in 2-D without equalities in
    /// counter-clockwise order ([`HPolytope::vertices_2d`]), otherwise in the order the
    /// row bases are enumerated. An empty set has none. Unbounded sets, and sets with more
    /// than [`MAX_VERTEX_BASES`] row bases, are errors.
    pub fn vertices(&self) -> Result<Vec<DVector<f64>>> {
        let n = self.dim();
        if n == 0 {
            return Err(MpcError::Set(SetError::Other(
                "vertices of a set of dimension 0".into(),
            )));
        }
        if self.is_empty()? {
            return Ok(Vec::new());
        }
        if !self.is_bounded()? {
            return Err(MpcError::Set(SetError::Other(
                "an unbounded polytope has no finite vertex set".into(),
            )));
        }
        let s = self.remove_redundant()?;
        if n == 2 && s.e.nrows() == 0 {
            return s.vertices_2d();
        }
        let r = if s.e.nrows() > 0 { rank(&s.e) } else { 0 };
        let k = n - r;
        let m = s.p.nrows();
        if k > m {
            // a bounded set needs n − rank E independent rows: a single point
            return Ok(s.point_of(&[]).into_iter().collect());
        }
        let bases = binomial(m, k);
        if bases > MAX_VERTEX_BASES {
            return Err(MpcError::Set(SetError::Other(format!(
                "vertex enumeration: {m} rows in {n} dimensions give {bases} row bases, more than the {MAX_VERTEX_BASES} tried"
            ))));
        }
        let scale =
            s.q.iter()
                .chain(s.f.iter())
                .fold(1.0_f64, |a, v| a.max(v.abs()));
        let mut out: Vec<DVector<f64>> = Vec::new();
        for_each_subset(m, k, &mut |rows| {
            if let Some(v) = s.point_of(rows) {
                if !out.iter().any(|p| (p - &v).amax() <= VERTEX_TOL * scale) {
                    out.push(v);
                }
            }
        });
        Ok(out)
    }

    /// The point where the equalities and inequality `rows` hold with equality, if they
    /// determine one (full column rank) and it lies in the set.
    fn point_of(&self, rows: &[usize]) -> Option<DVector<f64>> {
        let n = self.dim();
        let pr = DMatrix::from_fn(rows.len(), n, |i, j| self.p[(rows[i], j)]);
        let qr = DVector::from_iterator(rows.len(), rows.iter().map(|&i| self.q[i]));
        let a = vstack(&[&self.e, &pr]);
        let b = DVector::from_iterator(a.nrows(), self.f.iter().copied().chain(qr.iter().copied()));
        let svd = a.clone().svd(true, true);
        let smax = svd.singular_values.max();
        let smin = svd.singular_values.min();
        if svd.singular_values.len() < n || smax == 0.0 || smin <= RANK_TOL * smax {
            return None;
        }
        let x = svd.solve(&b, RANK_TOL * smax).ok()?;
        let scale = self
            .q
            .iter()
            .chain(self.f.iter())
            .fold(1.0_f64, |a, v| a.max(v.abs()));
        let tol = VERTEX_TOL * scale;
        let eq_ok = (&self.e * &x - &self.f).amax() <= tol * (1.0 + x.amax());
        (eq_ok && self.contains(&x, tol * (1.0 + x.amax()))).then_some(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sorted(mut v: Vec<DVector<f64>>) -> Vec<Vec<f64>> {
        let mut out: Vec<Vec<f64>> = v
            .drain(..)
            .map(|x| x.iter().map(|c| (c * 1e9).round() / 1e9 + 0.0).collect())
            .collect();
        out.sort_by(|a, b| a.partial_cmp(b).unwrap());
        out
    }

    #[test]
    fn the_unit_cube_has_its_eight_corners() {
        let c = HPolytope::symmetric_box(&DVector::from_element(3, 1.0)).unwrap();
        let v = sorted(c.vertices().unwrap());
        assert_eq!(v.len(), 8);
        for x in &v {
            assert!(x.iter().all(|c| c.abs() == 1.0), "{x:?}");
        }
    }

    #[test]
    fn a_simplex_with_redundant_rows_has_its_four_vertices() {
        // x, y, z >= 0, x + y + z <= 1, and the redundant x <= 2
        let p = DMatrix::from_row_slice(
            5,
            3,
            &[
                -1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0,
            ],
        );
        let q = DVector::from_vec(vec![0.0, 0.0, 0.0, 1.0, 2.0]);
        let v = sorted(HPolytope::new(p, q).unwrap().vertices().unwrap());
        assert_eq!(
            v,
            vec![
                vec![0.0, 0.0, 0.0],
                vec![0.0, 0.0, 1.0],
                vec![0.0, 1.0, 0.0],
                vec![1.0, 0.0, 0.0]
            ]
        );
    }

    #[test]
    fn a_square_on_a_plane_of_the_cube_has_four_vertices() {
        let c = HPolytope::symmetric_box(&DVector::from_element(3, 1.0)).unwrap();
        let s = HPolytope::with_equalities(
            c.p.clone(),
            c.q.clone(),
            DMatrix::from_row_slice(1, 3, &[0.0, 0.0, 1.0]),
            DVector::from_vec(vec![0.5]),
        )
        .unwrap();
        let v = sorted(s.vertices().unwrap());
        assert_eq!(v.len(), 4);
        assert!(v.iter().all(|x| x[2] == 0.5 && x[0].abs() == 1.0));
    }

    #[test]
    fn two_dimensions_go_round_counter_clockwise() {
        let b = HPolytope::symmetric_box(&DVector::from_vec(vec![2.0, 1.0])).unwrap();
        let v = b.vertices().unwrap();
        assert_eq!(v.len(), 4);
        let area: f64 = (0..4)
            .map(|i| {
                let (a, c) = (&v[i], &v[(i + 1) % 4]);
                a[0] * c[1] - c[0] * a[1]
            })
            .sum::<f64>()
            / 2.0;
        assert!((area - 8.0).abs() < 1e-9, "{area}");
    }

    #[test]
    fn empty_and_unbounded_sets() {
        let p = DMatrix::from_row_slice(2, 3, &[1.0, 0.0, 0.0, -1.0, 0.0, 0.0]);
        let empty = HPolytope::new(p.clone(), DVector::from_vec(vec![-1.0, -1.0])).unwrap();
        assert!(empty.vertices().unwrap().is_empty());
        let slab = HPolytope::new(p, DVector::from_vec(vec![1.0, 1.0])).unwrap();
        assert!(matches!(slab.vertices(), Err(MpcError::Set(_))));
    }

    #[test]
    fn subsets_and_binomials_agree() {
        for (m, k) in [(5, 2), (6, 3), (4, 4), (7, 0), (3, 1)] {
            let mut count = 0u128;
            for_each_subset(m, k, &mut |s| {
                assert!(s.windows(2).all(|w| w[0] < w[1]));
                count += 1;
            });
            assert_eq!(count, binomial(m, k), "C({m}, {k})");
        }
    }
}
