//! The working set of the dual active-set method and the LDLᵀ factors of its Gram matrix
//! `G_W = M_W M_Wᵀ`, kept up to date by appending a row (a forward substitution) and by
//! deleting one (a stable rank-one update of the trailing block), as in Arnström, Bemporad
//! & Axehill (IEEE TAC 2022), Sec. IV. Nothing is refactored from scratch during a solve.

// Triangular factor updates read best with explicit indices.
#![allow(clippy::needless_range_loop)]

/// `d_new ≤ DEPENDENT_TOL · g_jj` marks a row as linearly dependent on the working set.
/// Rows are normalised (`g_jj = 1`), so this is the squared sine of the smallest angle
/// between the new row and the span of the working set: 1e-11 ≈ (3e-6 rad)².
pub(super) const DEPENDENT_TOL: f64 = 1e-11;

/// Outcome of trying to append a row.
pub(super) enum Append {
    /// Appended; the factors now include the row.
    Added,
    /// The row is (numerically) a combination `m_j = Σ c_i m_i` of the working set; `c` is
    /// in working-set order, left in [`WorkingSet::coefficients`]. Nothing changed.
    Dependent,
}

/// Indices of the rows in the working set, in factor order, with `G_W = L D Lᵀ`
/// (`L` unit lower triangular, stored densely by rows with a fixed capacity).
pub(super) struct WorkingSet {
    cap: usize,
    /// Row indices of the constraints in the working set.
    pub rows: Vec<usize>,
    l: Vec<f64>,
    d: Vec<f64>,
    /// Scratch: `L⁻¹ g` of the last append attempt, then the dependency coefficients.
    y: Vec<f64>,
    /// The coefficients `c` of the last [`Append::Dependent`].
    pub coefficients: Vec<f64>,
}

impl WorkingSet {
    /// An empty working set holding at most `cap` rows (the number of variables: more rows
    /// than that cannot be independent).
    pub fn new(cap: usize) -> Self {
        Self {
            cap,
            rows: Vec::with_capacity(cap),
            l: vec![0.0; cap * cap],
            d: Vec::with_capacity(cap),
            y: vec![0.0; cap],
            coefficients: vec![0.0; cap],
        }
    }

    /// Number of rows in the working set.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Empties the working set.
    pub fn clear(&mut self) {
        self.rows.clear();
        self.d.clear();
    }

    /// Appends row `j`, whose Gram entries with the working set are `g[i] = m_{rows[i]}·m_j`
    /// and `g_jj = ‖m_j‖²`.
    pub fn append(&mut self, j: usize, g: &[f64], g_jj: f64) -> Append {
        let k = self.len();
        debug_assert_eq!(g.len(), k);
        // L y = g (unit lower), then l = D⁻¹ y and d_new = g_jj − lᵀ D l.
        let mut d_new = g_jj;
        for i in 0..k {
            let row = &self.l[i * self.cap..i * self.cap + i];
            let mut yi = g[i];
            for (lv, yv) in row.iter().zip(&self.y[..i]) {
                yi -= lv * yv;
            }
            self.y[i] = yi;
            d_new -= yi * yi / self.d[i];
        }
        if k == self.cap || d_new <= DEPENDENT_TOL * g_jj.max(f64::MIN_POSITIVE) {
            // c = G_W⁻¹ g = L⁻ᵀ D⁻¹ y.
            for i in 0..k {
                self.coefficients[i] = self.y[i] / self.d[i];
            }
            for i in (0..k).rev() {
                let ci = self.coefficients[i];
                for r in 0..i {
                    self.coefficients[r] -= self.l[i * self.cap + r] * ci;
                }
            }
            return Append::Dependent;
        }
        for i in 0..k {
            self.l[k * self.cap + i] = self.y[i] / self.d[i];
        }
        self.l[k * self.cap + k] = 1.0;
        self.d.push(d_new);
        self.rows.push(j);
        Append::Added
    }

    /// Deletes the row at position `pos`. The trailing block becomes
    /// `L₃₃ D₃ L₃₃ᵀ + d₂ l₃₂ l₃₂ᵀ`, refactored by the rank-one update of Gill, Golub,
    /// Murray & Saunders (1974, method C1), which is stable for a positive update.
    pub fn remove(&mut self, pos: usize) {
        let k = self.len();
        let cap = self.cap;
        let mut alpha = self.d[pos];
        // w = l₃₂ (column pos below the diagonal), kept in y.
        for r in pos + 1..k {
            self.y[r] = self.l[r * cap + pos];
        }
        for i in pos + 1..k {
            let p = self.y[i];
            let d_old = self.d[i];
            let d_new = d_old + alpha * p * p;
            let beta = p * alpha / d_new;
            alpha *= d_old / d_new;
            self.d[i] = d_new;
            for r in i + 1..k {
                self.y[r] -= p * self.l[r * cap + i];
                self.l[r * cap + i] += beta * self.y[r];
            }
        }
        // Drop row and column pos.
        for r in pos + 1..k {
            for c in 0..pos {
                self.l[(r - 1) * cap + c] = self.l[r * cap + c];
            }
            for c in pos + 1..=r {
                self.l[(r - 1) * cap + c - 1] = self.l[r * cap + c];
            }
        }
        self.d.remove(pos);
        self.rows.remove(pos);
    }

    /// Solves `G_W x = rhs` in place (`rhs` in working-set order).
    pub fn solve(&self, rhs: &mut [f64]) {
        let k = self.len();
        for i in 0..k {
            let row = &self.l[i * self.cap..i * self.cap + i];
            let mut v = rhs[i];
            for (lv, xv) in row.iter().zip(&rhs[..i]) {
                v -= lv * xv;
            }
            rhs[i] = v;
        }
        for i in 0..k {
            rhs[i] /= self.d[i];
        }
        for i in (0..k).rev() {
            let xi = rhs[i];
            for r in 0..i {
                rhs[r] -= self.l[i * self.cap + r] * xi;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    fn gram(m: &DMatrix<f64>, rows: &[usize]) -> DMatrix<f64> {
        DMatrix::from_fn(rows.len(), rows.len(), |a, b| {
            m.row(rows[a]).dot(&m.row(rows[b]))
        })
    }

    fn append(ws: &mut WorkingSet, m: &DMatrix<f64>, j: usize) -> bool {
        let g: Vec<f64> = ws.rows.iter().map(|&r| m.row(r).dot(&m.row(j))).collect();
        matches!(ws.append(j, &g, m.row(j).norm_squared()), Append::Added)
    }

    fn check_solve(ws: &WorkingSet, m: &DMatrix<f64>) {
        let g = gram(m, &ws.rows);
        let rhs: Vec<f64> = (0..ws.len()).map(|i| 1.0 + i as f64).collect();
        let mut x = rhs.clone();
        ws.solve(&mut x);
        let back = &g * DMatrix::from_column_slice(ws.len(), 1, &x);
        for i in 0..ws.len() {
            assert!((back[i] - rhs[i]).abs() < 1e-10, "{back} vs {rhs:?}");
        }
    }

    #[test]
    fn appends_and_removals_keep_the_factors_of_the_gram_matrix() {
        let m = DMatrix::from_fn(7, 5, |i, j| {
            ((i * 5 + j) as f64 * 0.7).sin() + (i == j) as u8 as f64
        });
        let mut ws = WorkingSet::new(5);
        for j in [0, 3, 1, 4, 2] {
            assert!(append(&mut ws, &m, j));
            check_solve(&ws, &m);
        }
        // A sixth row in 5-D is dependent.
        assert!(!append(&mut ws, &m, 5));
        for pos in [2, 0, 2] {
            ws.remove(pos);
            check_solve(&ws, &m);
        }
        assert_eq!(ws.rows, vec![3, 4]);
        assert!(append(&mut ws, &m, 6));
        check_solve(&ws, &m);
    }

    #[test]
    fn a_dependent_row_reports_its_coefficients() {
        let mut m = DMatrix::from_fn(3, 4, |i, j| {
            ((i * 4 + j) as f64 * 1.3).sin() + (i == j) as u8 as f64
        });
        let combo = m.row(0) * 2.0 - m.row(1) * 0.5;
        m = m.insert_row(3, 0.0);
        m.set_row(3, &combo);
        let mut ws = WorkingSet::new(4);
        assert!(append(&mut ws, &m, 0));
        assert!(append(&mut ws, &m, 1));
        assert!(append(&mut ws, &m, 2));
        assert!(!append(&mut ws, &m, 3));
        let c = &ws.coefficients[..3];
        assert!(
            (c[0] - 2.0).abs() < 1e-9 && (c[1] + 0.5).abs() < 1e-9 && c[2].abs() < 1e-9,
            "{c:?}"
        );
        assert_eq!(ws.len(), 3);
    }
}
