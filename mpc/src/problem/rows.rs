//! Rows of the MPC problem before assembly, and the pruning of rows that are redundant
//! for every state.

use crate::error::Result;
use crate::linalg::row;
use crate::solver::{solve_lp, OfflineResult};
use nalgebra::{DMatrix, DVector};

/// Rows `g·v ≤ b₀ + b_θ·θ` (or `=`, or one cone's rows) stored as dense vectors before
/// conversion to the solver's sparse form.
#[derive(Default)]
pub(super) struct RowBlock {
    pub(super) g: Vec<DVector<f64>>,
    pub(super) b0: Vec<f64>,
    pub(super) bx: Vec<DVector<f64>>,
}

impl RowBlock {
    pub(super) fn push(&mut self, g: DVector<f64>, b0: f64, bx: DVector<f64>) {
        self.g.push(g);
        self.b0.push(b0);
        self.bx.push(bx);
    }
    pub(super) fn len(&self) -> usize {
        self.g.len()
    }
    pub(super) fn append(&mut self, other: RowBlock) {
        self.g.extend(other.g);
        self.b0.extend(other.b0);
        self.bx.extend(other.bx);
    }
    /// The rows whose `keep` entry is true, in order.
    pub(super) fn select(&self, keep: &[bool]) -> RowBlock {
        let mut out = RowBlock::default();
        for (k, _) in keep.iter().enumerate().filter(|(_, kept)| **kept) {
            out.push(self.g[k].clone(), self.b0[k], self.bx[k].clone());
        }
        out
    }
}

/// Rows of a second-order cone `‖S_v v + S_x x‖₂ ≤ r` in clarabel's form
/// `s = b − A v ∈ SOC` with `s = (r, S_v v + S_x x)`.
pub(super) fn cone_rows(radius: f64, sv: &DMatrix<f64>, sx: &DMatrix<f64>) -> RowBlock {
    let mut blk = RowBlock::default();
    blk.push(
        DVector::zeros(sv.ncols()),
        radius,
        DVector::zeros(sx.ncols()),
    );
    for i in 0..sv.nrows() {
        blk.push(-row(sv, i), 0.0, row(sx, i));
    }
    blk
}

/// Which inequality rows `g·U ≤ b₀ + b_x·x` to keep: a row is dropped when it is
/// implied, for every state `x`, by the other kept rows, the equalities and the
/// state-only rows — one LP per row in the joint space (x, U), maximising the row with
/// itself relaxed. Exact (keeping a redundant row is always safe, so a failed LP keeps
/// it), and done once at build.
pub(super) fn redundant_row_mask(
    ineq: &RowBlock,
    zero: &RowBlock,
    state_rows: &[(DVector<f64>, f64)],
    nuv: usize,
    nx: usize,
) -> Result<Vec<bool>> {
    // only parameter columns that some row uses (a DMPC subproblem's ỹ has many unused)
    let used: Vec<usize> = (0..nx)
        .filter(|&c| {
            ineq.bx.iter().chain(zero.bx.iter()).any(|b| b[c] != 0.0)
                || state_rows.iter().any(|(s, _)| s[c] != 0.0)
        })
        .collect();
    let np = used.len();
    let nz = np + nuv;
    // joint row: [−b_x, g_U] · (θ, U) ≤ b₀
    let joint = |g: &DVector<f64>, bx: &DVector<f64>| {
        let mut r = DVector::zeros(nz);
        for (k, &c) in used.iter().enumerate() {
            r[k] = -bx[c];
        }
        r.rows_mut(np, nuv).copy_from(&g.rows(0, nuv));
        r
    };
    let e = DMatrix::from_fn(zero.len(), nz, |i, c| joint(&zero.g[i], &zero.bx[i])[c]);
    let f: Vec<f64> = zero.b0.clone();
    let mut keep = vec![true; ineq.len()];
    for i in 0..ineq.len() {
        let rows: Vec<usize> = (0..ineq.len()).filter(|&k| keep[k]).collect();
        let m = rows.len() + state_rows.len();
        let mut g = DMatrix::zeros(m, nz);
        let mut h = vec![0.0; m];
        for (r, &k) in rows.iter().enumerate() {
            g.set_row(r, &joint(&ineq.g[k], &ineq.bx[k]).transpose());
            h[r] = ineq.b0[k] + if k == i { 1.0 + ineq.b0[k].abs() } else { 0.0 };
        }
        for (r, (s, o)) in state_rows.iter().enumerate() {
            for (k, &c) in used.iter().enumerate() {
                g[(rows.len() + r, k)] = s[c];
            }
            h[rows.len() + r] = *o;
        }
        let c: Vec<f64> = joint(&ineq.g[i], &ineq.bx[i]).iter().map(|v| -v).collect();
        if let Ok(OfflineResult::Optimal { objective, .. }) =
            solve_lp(&c, &g, &h, &e, &f, "MPC row redundancy")
        {
            if -objective <= ineq.b0[i] + 1e-9 * (1.0 + ineq.b0[i].abs()) {
                keep[i] = false;
            }
        }
    }
    Ok(keep)
}
