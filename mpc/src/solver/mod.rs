//! A small conic-solver interface (LP, QP, SOCP) and its clarabel implementation.
//!
//! Controllers depend on [`ConicSolver`] only. Problems use clarabel's standard form
//! `min ½ xᵀPx + qᵀx  s.t.  A x + s = b,  s ∈ K` with `K` a product of zero,
//! non-negative and second-order cones.

use crate::error::{MpcError, Result};
use clarabel::algebra::CscMatrix;
use nalgebra::DMatrix;

mod active_set;
mod choice;
mod clarabel_solver;
mod working_set;

pub use active_set::ActiveSetSolver;
pub use choice::{AnySolver, SolverKind};
pub use clarabel_solver::ClarabelSolver;

/// One block of the cone product `K`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cone {
    /// `s = 0` (equalities), of the given size.
    Zero(usize),
    /// `s ≥ 0` (inequalities).
    Nonneg(usize),
    /// `s_0 ≥ ‖s_{1..}‖₂`, of the given total size.
    SecondOrder(usize),
}

impl Cone {
    /// Number of rows (slack entries) the block covers.
    pub fn size(&self) -> usize {
        match *self {
            Cone::Zero(n) | Cone::Nonneg(n) | Cone::SecondOrder(n) => n,
        }
    }
}

/// Sparse matrix in triplet form (row, column, value).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Triplets {
    /// Number of rows.
    pub nrows: usize,
    /// Number of columns.
    pub ncols: usize,
    /// `(row, column, value)` entries, 0-based; duplicates are summed on conversion.
    pub entries: Vec<(usize, usize, f64)>,
}

impl Triplets {
    /// An empty `nrows × ncols` matrix.
    pub fn new(nrows: usize, ncols: usize) -> Self {
        Self {
            nrows,
            ncols,
            entries: Vec::new(),
        }
    }
    /// Appends a dense block at (r0, c0), dropping exact zeros (the structure of the
    /// constraint matrices never changes after setup, so dropped zeros stay zero).
    pub fn add_dense(&mut self, r0: usize, c0: usize, m: &DMatrix<f64>) {
        for j in 0..m.ncols() {
            for i in 0..m.nrows() {
                let v = m[(i, j)];
                if v != 0.0 {
                    self.entries.push((r0 + i, c0 + j, v));
                }
            }
        }
    }
    /// Appends one entry (dropped if it is exactly zero).
    pub fn push(&mut self, r: usize, c: usize, v: f64) {
        if v != 0.0 {
            self.entries.push((r, c, v));
        }
    }
    /// Compressed-sparse-column arrays `(colptr, rowval, nzval)` with duplicates merged;
    /// `upper_only` keeps the upper triangle (the form QP solvers expect for Hessians).
    pub fn csc_parts(&self, upper_only: bool) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
        let m = self.to_csc(upper_only);
        (m.colptr, m.rowval, m.nzval)
    }

    /// The dense matrix (duplicates summed).
    pub fn to_dense(&self) -> DMatrix<f64> {
        let mut d = DMatrix::zeros(self.nrows, self.ncols);
        for &(r, c, v) in &self.entries {
            d[(r, c)] += v;
        }
        d
    }

    pub(crate) fn to_csc(&self, upper_only: bool) -> CscMatrix<f64> {
        let mut e: Vec<(usize, usize, f64)> = self
            .entries
            .iter()
            .copied()
            .filter(|&(r, c, _)| !upper_only || r <= c)
            .collect();
        e.sort_by_key(|&(r, c, _)| (c, r));
        // merge duplicates
        let mut merged: Vec<(usize, usize, f64)> = Vec::with_capacity(e.len());
        for (r, c, v) in e {
            match merged.last_mut() {
                Some(last) if last.0 == r && last.1 == c => last.2 += v,
                _ => merged.push((r, c, v)),
            }
        }
        let mut colptr = vec![0usize; self.ncols + 1];
        for &(_, c, _) in &merged {
            colptr[c + 1] += 1;
        }
        for j in 0..self.ncols {
            colptr[j + 1] += colptr[j];
        }
        let rowval = merged.iter().map(|t| t.0).collect();
        let nzval = merged.iter().map(|t| t.2).collect();
        CscMatrix::new(self.nrows, self.ncols, colptr, rowval, nzval)
    }
}

/// The error of a data update whose length does not fit the problem set up.
pub(crate) fn check_length(context: &str, got: usize, want: usize) -> Result<()> {
    if got == want {
        return Ok(());
    }
    Err(MpcError::Solver {
        context: context.into(),
        status: format!("length {got} != {want}"),
    })
}

/// A conic program in the standard form above. `p` holds the full symmetric Hessian
/// (only its upper triangle is passed on).
#[derive(Debug, Clone, PartialEq)]
pub struct ConicProblem {
    /// Hessian P of `½ xᵀPx`, `n × n`, full symmetric (empty for an LP).
    pub p: Triplets,
    /// Linear cost q, length n.
    pub q: Vec<f64>,
    /// Constraint matrix A of `A x + s = b`, `m × n`.
    pub a: Triplets,
    /// Right-hand side b, length m.
    pub b: Vec<f64>,
    /// The cone blocks of K, in row order; their sizes sum to m.
    pub cones: Vec<Cone>,
}

impl ConicProblem {
    /// Number of decision variables n.
    pub fn num_vars(&self) -> usize {
        self.q.len()
    }
    /// Number of constraint rows m (all cone blocks together).
    pub fn num_rows(&self) -> usize {
        self.b.len()
    }
}

/// Outcome class of a solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolveStatus {
    /// Solved to the requested accuracy.
    Solved,
    /// Solved to the solver's reduced accuracy.
    AlmostSolved,
    /// Primal infeasible (also to reduced accuracy): no plan satisfies the constraints.
    Infeasible,
    /// Dual infeasible (also to reduced accuracy): the cost is unbounded below.
    Unbounded,
    /// Stopped at the iteration limit.
    MaxIterations,
    /// Stopped at the wall-clock limit.
    MaxTime,
    /// Any other solver outcome (numerical breakdown, insufficient progress).
    NumericalError,
}

impl SolveStatus {
    /// True when the returned point can be used as a (near-)optimal solution.
    pub fn is_solved(self) -> bool {
        matches!(self, SolveStatus::Solved | SolveStatus::AlmostSolved)
    }
}

/// Primal solution and statistics of one solve.
#[derive(Debug, Clone, PartialEq)]
pub struct ConicSolution {
    /// Primal solution x (the solver's last iterate when not solved).
    pub x: Vec<f64>,
    /// How the solve ended.
    pub status: SolveStatus,
    /// Objective `½ xᵀPx + qᵀx` at x (without the constant terms of the MPC cost).
    pub objective: f64,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Solver-reported solve time, seconds.
    pub solve_time: f64,
}

/// Accuracy and limits of an interior-point solve.
///
/// Robust feasibility (Theorem 2.1) needs only *feasible* plans, so the online
/// defaults ask for tight primal feasibility and a looser optimality gap. The defaults
/// also turn off iterative refinement and equilibration: on the small, output-normalised
/// condensed problems here they cost more than they give (measured in `cargo bench -p
/// mpc`, see README); the offline solves in [`solve_offline`] keep both on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverSettings {
    /// Primal/dual residual tolerance (clarabel `tol_feas`, `tol_infeas_*`).
    pub feasibility_tol: f64,
    /// Duality-gap tolerance, absolute and relative (clarabel `tol_gap_*`).
    pub optimality_tol: f64,
    /// Interior-point iteration limit (clarabel `max_iter`).
    pub max_iter: u32,
    /// Wall-clock limit per solve in seconds (`f64::INFINITY` for none).
    pub time_limit: f64,
    /// Run iterative refinement of the KKT solves (clarabel `iterative_refinement_enable`).
    pub iterative_refinement: bool,
    /// Equilibrate (scale) the problem data first (clarabel `equilibrate_enable`).
    pub equilibrate: bool,
    /// Fraction of the step to the cone boundary (clarabel `max_step_fraction`).
    pub max_step_fraction: f64,
    /// Which solver runs the online problems (offline work always uses clarabel).
    pub kind: SolverKind,
    /// Working-set changes allowed in one active-set solve; reaching it ends the solve
    /// with [`SolveStatus::MaxIterations`] (the controller then applies its candidate,
    /// Remark 2.4); 0 ends every solve at once (fault injection in tests).
    pub active_set_max_iter: u32,
}

impl Default for SolverSettings {
    fn default() -> Self {
        Self {
            feasibility_tol: 1e-8,
            optimality_tol: 1e-6,
            max_iter: 100,
            time_limit: f64::INFINITY,
            iterative_refinement: false,
            equilibrate: false,
            max_step_fraction: 0.99,
            kind: SolverKind::Auto,
            active_set_max_iter: 1000,
        }
    }
}

impl SolverSettings {
    /// Tight, robust settings for offline set computations.
    pub fn offline() -> Self {
        Self {
            feasibility_tol: 1e-9,
            optimality_tol: 1e-9,
            max_iter: 200,
            time_limit: f64::INFINITY,
            iterative_refinement: true,
            equilibrate: true,
            max_step_fraction: 0.99,
            kind: SolverKind::Auto,
            active_set_max_iter: 1000,
        }
    }
}

/// A solver that is set up once and then re-solved with new `b` and `q` data.
pub trait ConicSolver {
    /// Replaces the whole right-hand side `b`.
    fn update_b(&mut self, b: &[f64]) -> Result<()>;
    /// Replaces the whole linear cost `q`.
    fn update_q(&mut self, q: &[f64]) -> Result<()>;
    /// Changes the wall-clock limit of later solves (seconds, `f64::INFINITY` for none).
    fn set_time_limit(&mut self, seconds: f64) -> Result<()>;
    /// Solves with the current data.
    fn solve(&mut self) -> ConicSolution;
}

/// Result of an offline linear/conic program.
#[derive(Debug, Clone, PartialEq)]
pub enum OfflineResult {
    /// Solved to full accuracy.
    Optimal {
        /// The minimiser.
        x: Vec<f64>,
        /// The optimal objective value.
        objective: f64,
    },
    /// No point satisfies the constraints.
    Infeasible,
    /// The objective is unbounded below on the feasible set.
    Unbounded,
}

/// Solves a one-off conic program (used by set operations and design computations)
/// with tight default tolerances. Solver breakdowns become errors naming `context`.
pub fn solve_offline(problem: &ConicProblem, context: &str) -> Result<OfflineResult> {
    let mut s = ClarabelSolver::new(problem, &SolverSettings::offline())?;
    let sol = s.solve();
    match sol.status {
        // Reduced accuracy is not good enough offline: support functions and
        // redundancy decisions set the safety margins.
        SolveStatus::Solved => Ok(OfflineResult::Optimal {
            x: sol.x,
            objective: sol.objective,
        }),
        SolveStatus::Infeasible => Ok(OfflineResult::Infeasible),
        SolveStatus::Unbounded => Ok(OfflineResult::Unbounded),
        other => Err(MpcError::Solver {
            context: context.into(),
            status: format!("{other:?}"),
        }),
    }
}

/// Linear program `min cᵀx s.t. G x ≤ h, E x = f` (offline use).
pub fn solve_lp(
    c: &[f64],
    g: &DMatrix<f64>,
    h: &[f64],
    e: &DMatrix<f64>,
    f: &[f64],
    context: &str,
) -> Result<OfflineResult> {
    let n = c.len();
    let mut a = Triplets::new(e.nrows() + g.nrows(), n);
    a.add_dense(0, 0, e);
    a.add_dense(e.nrows(), 0, g);
    let mut b = f.to_vec();
    b.extend_from_slice(h);
    let problem = ConicProblem {
        p: Triplets::new(n, n),
        q: c.to_vec(),
        a,
        b,
        cones: vec![Cone::Zero(e.nrows()), Cone::Nonneg(g.nrows())],
    };
    solve_offline(&problem, context)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lp_box_maximum() {
        // max x + 2y s.t. |x| <= 1, |y| <= 2  → 5
        let g = DMatrix::from_row_slice(4, 2, &[1.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, -1.0]);
        let h = [1.0, 1.0, 2.0, 2.0];
        let r = solve_lp(&[-1.0, -2.0], &g, &h, &DMatrix::zeros(0, 2), &[], "test").unwrap();
        match r {
            OfflineResult::Optimal { objective, .. } => assert!((objective + 5.0).abs() < 1e-7),
            _ => panic!("expected optimum"),
        }
    }

    #[test]
    fn lp_infeasible_and_unbounded() {
        let g = DMatrix::from_row_slice(2, 1, &[1.0, -1.0]);
        let r = solve_lp(&[0.0], &g, &[-1.0, -1.0], &DMatrix::zeros(0, 1), &[], "t").unwrap();
        assert_eq!(r, OfflineResult::Infeasible);
        let g = DMatrix::from_row_slice(1, 1, &[1.0]);
        let r = solve_lp(&[1.0], &g, &[1.0], &DMatrix::zeros(0, 1), &[], "t").unwrap();
        assert_eq!(r, OfflineResult::Unbounded);
    }
}
