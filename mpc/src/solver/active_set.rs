//! A dense dual active-set solver for strictly convex QPs, of the Goldfarb–Idnani / DAQP
//! family (Arnström, Bemporad & Axehill, "A dual active-set solver for embedded quadratic
//! programming using recursive LDLᵀ updates", IEEE TAC 2022), written from the method.
//!
//! The problem `min ½xᵀPx + qᵀx  s.t.  A_E x = b_E,  A_I x ≤ b_I` (clarabel's standard form
//! restricted to zero and non-negative cones) becomes, with `P = RᵀR`, `u = Rx`,
//! `M = A R⁻¹` and `v = R⁻ᵀq`, the least-distance problem `min ½‖u + v‖²  s.t.  M u ≤ b`.
//! Its dual is the bound-constrained QP
//!
//! ```text
//! min_λ  ½ λᵀ M Mᵀ λ + dᵀλ,   d = b + M v,   λ_I ≥ 0 (λ_E free),
//! ```
//!
//! with gradient `M Mᵀλ + d = b − M u(λ)`, the primal slack, at `u(λ) = −v − Mᵀλ`.
//! A primal active-set method on the dual moves a working set `W` of free multipliers:
//! it minimises over `λ_W` with the rest at zero (a solve with the LDLᵀ factors of
//! `M_W M_Wᵀ`), steps back to the dual feasible set when a multiplier would turn negative
//! (dropping that row), and otherwise adds the most violated primal row. A row that is a
//! combination of the working set gives a dual direction along which the dual cost falls
//! linearly: blocked, it swaps a row out; unblocked, it is a Farkas certificate of primal
//! infeasibility ([`ActiveSetSolver::certificate`]).
//!
//! Everything that depends only on `P` and `A` is computed once at set-up: the Cholesky
//! factor, `M` with unit-norm rows (each row of `A` and `b` scaled by `1/‖a_i R⁻¹‖`, so
//! primal tolerances are distances in `u`), and the row norms. Each solve starts from the
//! previous solve's final working set (warm start) and costs `O(nm)` per working-set change.

// Triangular solves and working-set sweeps read best with explicit indices.
#![allow(clippy::needless_range_loop)]

use super::working_set::{Append, WorkingSet};
use super::{Cone, ConicProblem, ConicSolution, ConicSolver, SolveStatus, SolverSettings};
use crate::error::{MpcError, Result};
use nalgebra::DMatrix;
use std::time::Instant;

/// A row is satisfied when its normalised slack `(b_i − a_i x)/‖a_i R⁻¹‖ ≥ −PRIMAL_TOL`.
/// The optimum is then exact on the working set (up to rounding) and within 1e-9 of every
/// other row, in the metric of the cost.
pub const PRIMAL_TOL: f64 = 1e-9;

/// A multiplier counts as negative below `−DUAL_TOL · (1 + max |λ|)`. Smaller magnitudes
/// are rounding in a tie (two rows active at a vertex) and are taken as zero, so a tie
/// does not make the method cycle between two working sets.
pub const DUAL_TOL: f64 = 1e-12;

/// A row whose `‖a_i R⁻¹‖` is below this (relative to the largest) holds no variable:
/// it is kept out of the working set and only its sign `b_i ≥ 0` is checked.
const ZERO_ROW_TOL: f64 = 1e-14;

/// [`ConicSolver`] for dense, strictly convex QPs with equality and inequality rows.
pub struct ActiveSetSolver {
    n: usize,
    /// Lower Cholesky factor `L` of `P = L Lᵀ` (so `R = Lᵀ`).
    chol: DMatrix<f64>,
    /// `Mᵀ` (n × m): column i is the normalised row `m_i = a_i R⁻¹ / ‖a_i R⁻¹‖`.
    mt: DMatrix<f64>,
    /// `1/‖a_i R⁻¹‖` (1 for rows that hold no variable).
    scale: Vec<f64>,
    /// Rows that hold no variable.
    zero_row: Vec<bool>,
    /// Equality rows (`Cone::Zero`), in row order.
    equalities: Vec<usize>,
    is_equality: Vec<bool>,
    /// Scaled right-hand side `b_i · scale_i`.
    b: Vec<f64>,
    q: Vec<f64>,
    time_limit: f64,
    max_iter: u32,
    // Workspace, reused by every solve.
    v: Vec<f64>,
    u: Vec<f64>,
    /// `d_i = b_i + m_i·v`, the dual linear cost, once per solve.
    d: Vec<f64>,
    x: Vec<f64>,
    lambda: Vec<f64>,
    in_set: Vec<bool>,
    work: WorkingSet,
    step: Vec<f64>,
    gram: Vec<f64>,
    /// The final working set of the last solve: the next solve starts from it.
    warm: Vec<usize>,
    certificate: Option<Vec<f64>>,
}

impl ActiveSetSolver {
    /// Sets the solver up on `problem`: only zero and non-negative cones, `P` positive
    /// definite (checked by its Cholesky factorisation: a QP that is not strictly convex
    /// is an error naming the reason, not a solve that goes wrong later).
    pub fn new(problem: &ConicProblem, settings: &SolverSettings) -> Result<Self> {
        let n = problem.num_vars();
        let m = problem.num_rows();
        let setup_error = |status: String| MpcError::Solver {
            context: "active-set QP setup".into(),
            status,
        };
        if problem.a.ncols != n
            || problem.a.nrows != m
            || problem.p.ncols != n
            || problem.p.nrows != n
        {
            return Err(setup_error(format!(
                "inconsistent sizes: {n} variables, {m} rows"
            )));
        }
        let mut is_equality = Vec::with_capacity(m);
        for cone in &problem.cones {
            match *cone {
                Cone::Zero(k) => is_equality.extend(std::iter::repeat_n(true, k)),
                Cone::Nonneg(k) => is_equality.extend(std::iter::repeat_n(false, k)),
                Cone::SecondOrder(_) => {
                    return Err(setup_error(
                        "a second-order cone: the active-set solver takes linear rows only \
                         (use clarabel)"
                            .into(),
                    ))
                }
            }
        }
        if is_equality.len() != m {
            return Err(setup_error(format!(
                "cones cover {} rows, problem has {m}",
                is_equality.len()
            )));
        }
        let p = problem.p.to_dense();
        let chol = nalgebra::Cholesky::new(p)
            .ok_or_else(|| {
                setup_error(
                    "the Hessian P is not positive definite, so the QP is not strictly \
                     convex (the active-set solver needs that; clarabel does not)"
                        .into(),
                )
            })?
            .l();
        if (0..n)
            .any(|i| chol[(i, i)].is_nan() || chol[(i, i)] <= 0.0 || chol[(i, i)].is_infinite())
        {
            return Err(setup_error(
                "the Hessian P is not positive definite (a zero or non-finite pivot)".into(),
            ));
        }
        // Mᵀ = L⁻¹ Aᵀ, then unit-norm columns.
        let at = problem.a.to_dense().transpose();
        let mut mt = chol
            .solve_lower_triangular(&at)
            .ok_or_else(|| setup_error("singular Cholesky factor".into()))?;
        let norms: Vec<f64> = (0..m).map(|i| mt.column(i).norm()).collect();
        let largest = norms.iter().copied().fold(0.0, f64::max);
        let zero_row: Vec<bool> = norms
            .iter()
            .map(|&r| r.is_nan() || r <= ZERO_ROW_TOL * largest.max(1.0))
            .collect();
        let scale: Vec<f64> = (0..m)
            .map(|i| if zero_row[i] { 1.0 } else { 1.0 / norms[i] })
            .collect();
        for i in 0..m {
            if zero_row[i] {
                mt.column_mut(i).fill(0.0);
            } else {
                mt.column_mut(i).scale_mut(scale[i]);
            }
        }
        let equalities = (0..m).filter(|&i| is_equality[i]).collect();
        let mut solver = Self {
            n,
            chol,
            mt,
            scale,
            zero_row,
            equalities,
            is_equality,
            b: vec![0.0; m],
            q: problem.q.clone(),
            time_limit: settings.time_limit,
            max_iter: settings.active_set_max_iter,
            v: vec![0.0; n],
            u: vec![0.0; n],
            d: vec![0.0; m],
            x: vec![0.0; n],
            lambda: vec![0.0; m],
            in_set: vec![false; m],
            work: WorkingSet::new(n),
            step: vec![0.0; n],
            gram: Vec::with_capacity(n),
            warm: Vec::new(),
            certificate: None,
        };
        solver.update_b(&problem.b)?;
        Ok(solver)
    }

    /// After an `Infeasible` solve: `y` with `Aᵀy = 0`, `y_i ≥ 0` on inequality rows and
    /// `bᵀy < 0` (in the problem's own scaling), proving that no `x` satisfies the rows.
    pub fn certificate(&self) -> Option<&[f64]> {
        self.certificate.as_deref()
    }

    /// The multipliers of the last solve in the problem's own scaling:
    /// `P x + q + Aᵀλ = 0`, `λ_i ≥ 0` on inequality rows, zero off the working set.
    pub fn multipliers(&self) -> Vec<f64> {
        self.lambda
            .iter()
            .zip(&self.scale)
            .map(|(l, s)| l * s)
            .collect()
    }

    /// The rows of the final working set of the last successful solve (equality rows
    /// and the inequality rows held active; linearly independent, multipliers of the
    /// inequality rows ≥ 0). The explicit solution (`crate::explicit`) reads its
    /// critical region from it.
    pub fn working_set(&self) -> &[usize] {
        &self.warm
    }

    fn m(&self) -> usize {
        self.b.len()
    }

    /// The normalised row `m_i` (a contiguous column of `Mᵀ`).
    #[inline]
    fn row(&self, i: usize) -> &[f64] {
        &self.mt.as_slice()[i * self.n..(i + 1) * self.n]
    }

    /// Gram entries of row `j` with the working set, into `self.gram`.
    fn gram_with_set(&mut self, j: usize) {
        self.gram.clear();
        for idx in 0..self.work.rows.len() {
            let g = dot(self.row(self.work.rows[idx]), self.row(j));
            self.gram.push(g);
        }
    }

    /// Tries to append row `j` to the working set's factors.
    fn try_append(&mut self, j: usize) -> Append {
        self.gram_with_set(j);
        self.work.append(j, &self.gram, 1.0)
    }

    /// `λ*_W = argmin` of the dual over the working set (`G_W λ* = −d_W`), into
    /// `step[..k]`; returns k.
    fn subspace_minimizer(&mut self) -> usize {
        let k = self.work.len();
        for pos in 0..k {
            self.step[pos] = -self.d[self.work.rows[pos]];
        }
        self.work.solve(&mut self.step[..k]);
        k
    }

    /// The Farkas certificate of a row `j` that depends on the working set (the
    /// coefficients `c` of the last [`Append::Dependent`]): `sign · (e_j − Σ c_i e_i)`,
    /// in the problem's own scaling.
    fn store_dependency_certificate(&mut self, j: usize, sign: f64) {
        let mut y = vec![0.0; self.m()];
        for p in 0..self.work.len() {
            let r = self.work.rows[p];
            y[r] = -sign * self.work.coefficients[p] * self.scale[r];
        }
        y[j] = sign * self.scale[j];
        self.certificate = Some(y);
    }

    /// `u = −v − Σ_W λ_i m_i`.
    fn primal(&mut self) {
        for (u, v) in self.u.iter_mut().zip(&self.v) {
            *u = -v;
        }
        let n = self.n;
        let mt = self.mt.as_slice();
        for &r in &self.work.rows {
            let l = self.lambda[r];
            for (u, m) in self.u.iter_mut().zip(&mt[r * n..(r + 1) * n]) {
                *u -= l * m;
            }
        }
    }

    /// Normalised slack `b_i − m_i·u` of row i.
    #[inline]
    fn slack(&self, i: usize) -> f64 {
        self.b[i] - dot(self.row(i), &self.u)
    }

    /// Tries to put row j in the working set. A dependent row first moves the multipliers
    /// along the dual direction `(−c, 1)` and swaps out the row that blocks it; `None`
    /// means nothing blocks: the primal rows are infeasible (certificate stored).
    fn enter(&mut self, j: usize) -> Option<()> {
        let mut lambda_j = 0.0;
        loop {
            if matches!(self.try_append(j), Append::Added) {
                self.lambda[j] = lambda_j;
                self.in_set[j] = true;
                return Some(());
            }
            // Δλ_W = −c, Δλ_j = +1; inequality multipliers with c_i > 0 fall.
            let k = self.work.len();
            let mut blocking: Option<(f64, usize)> = None;
            for pos in 0..k {
                let r = self.work.rows[pos];
                let c = self.work.coefficients[pos];
                if !self.is_equality[r] && c > 0.0 {
                    let t = self.lambda[r].max(0.0) / c;
                    if blocking.is_none_or(|(best, _)| t < best) {
                        blocking = Some((t, pos));
                    }
                }
            }
            let Some((t, pos)) = blocking else {
                self.store_dependency_certificate(j, 1.0);
                return None;
            };
            for p in 0..k {
                let r = self.work.rows[p];
                self.lambda[r] -= t * self.work.coefficients[p];
            }
            lambda_j += t;
            self.leave(pos);
        }
    }

    fn leave(&mut self, pos: usize) {
        let r = self.work.rows[pos];
        self.lambda[r] = 0.0;
        self.in_set[r] = false;
        self.work.remove(pos);
    }

    fn finish(&mut self, status: SolveStatus, iterations: u32, start: Instant) -> ConicSolution {
        // x = R⁻¹ u = L⁻ᵀ u (back substitution); objective ½‖u‖² + uᵀv = ½xᵀPx + qᵀx.
        let n = self.n;
        let l = self.chol.as_slice();
        self.x.copy_from_slice(&self.u);
        for i in (0..n).rev() {
            let xi = self.x[i] / l[i * n + i];
            self.x[i] = xi;
            // column i of L below the diagonal is row i of Lᵀ right of it.
            for r in 0..i {
                self.x[r] -= l[r * n + i] * xi;
            }
        }
        let objective = 0.5 * dot(&self.u, &self.u) + dot(&self.u, &self.v);
        if status.is_solved() {
            self.warm.clear();
            self.warm.extend_from_slice(&self.work.rows);
        }
        ConicSolution {
            x: self.x.clone(),
            status,
            objective,
            iterations,
            solve_time: start.elapsed().as_secs_f64(),
        }
    }

    fn run(&mut self, start: Instant) -> ConicSolution {
        let m = self.m();
        self.certificate = None;
        // v = R⁻ᵀ q = L⁻¹ q (forward substitution), then d = b + M v.
        let n = self.n;
        {
            let l = self.chol.as_slice();
            for i in 0..n {
                let mut vi = self.q[i];
                for c in 0..i {
                    vi -= l[c * n + i] * self.v[c];
                }
                self.v[i] = vi / l[i * n + i];
            }
        }
        for i in 0..m {
            self.d[i] = self.b[i] + dot(self.row(i), &self.v);
        }
        self.lambda.fill(0.0);
        self.in_set.fill(false);
        self.work.clear();
        // Rows that hold no variable: only their sign matters.
        for i in 0..m {
            let holds = if self.is_equality[i] {
                self.b[i].abs() <= PRIMAL_TOL
            } else {
                self.b[i] >= -PRIMAL_TOL
            };
            if self.zero_row[i] && !holds {
                let mut y = vec![0.0; m];
                y[i] = if self.b[i] < 0.0 { 1.0 } else { -1.0 };
                self.certificate = Some(y);
                self.primal();
                return self.finish(SolveStatus::Infeasible, 0, start);
            }
        }
        // Equalities always in the set; dependent ones are checked once λ_E is known.
        let mut dependent_equalities = Vec::new();
        for idx in 0..self.equalities.len() {
            let e = self.equalities[idx];
            if self.zero_row[e] {
                continue;
            }
            match self.try_append(e) {
                Append::Added => self.in_set[e] = true,
                Append::Dependent => dependent_equalities.push(e),
            }
        }
        if !dependent_equalities.is_empty() {
            // A dependent equality is fixed by the others: it holds, or nothing can.
            let k = self.subspace_minimizer();
            for pos in 0..k {
                self.lambda[self.work.rows[pos]] = self.step[pos];
            }
            self.primal();
            for &e in &dependent_equalities {
                let slack = self.slack(e);
                if slack.abs() > PRIMAL_TOL {
                    // recomputes its coefficients over the equalities
                    let _ = self.try_append(e);
                    self.store_dependency_certificate(e, if slack < 0.0 { 1.0 } else { -1.0 });
                    return self.finish(SolveStatus::Infeasible, 0, start);
                }
            }
            self.lambda.fill(0.0);
        }
        // Warm start: λ = 0 with the previous working set free is dual feasible.
        for idx in 0..self.warm.len() {
            let r = self.warm[idx];
            if self.in_set[r] || self.is_equality[r] || self.zero_row[r] {
                continue;
            }
            if matches!(self.try_append(r), Append::Added) {
                self.in_set[r] = true;
            }
        }
        let mut iterations = 0u32;
        loop {
            if iterations >= self.max_iter {
                self.primal();
                return self.finish(SolveStatus::MaxIterations, iterations, start);
            }
            if self.time_limit.is_finite() && start.elapsed().as_secs_f64() > self.time_limit {
                self.primal();
                return self.finish(SolveStatus::MaxTime, iterations, start);
            }
            iterations += 1;
            // λ* = argmin over λ_W: G_W λ* = −d_W with d_i = b_i + m_i·v.
            let k = self.subspace_minimizer();
            let size = self.step[..k].iter().fold(0.0f64, |a, s| a.max(s.abs()));
            let negative = -DUAL_TOL * (1.0 + size);
            // Step back towards λ* until the first inequality multiplier reaches zero.
            let mut blocking: Option<(f64, usize)> = None;
            for pos in 0..k {
                let r = self.work.rows[pos];
                let target = self.step[pos];
                if !self.is_equality[r] && target < negative {
                    let now = self.lambda[r].max(0.0);
                    let t = now / (now - target);
                    if blocking.is_none_or(|(best, _)| t < best) {
                        blocking = Some((t, pos));
                    }
                }
            }
            if let Some((t, pos)) = blocking {
                for p in 0..k {
                    let r = self.work.rows[p];
                    self.lambda[r] += t * (self.step[p] - self.lambda[r]);
                }
                self.leave(pos);
                continue;
            }
            for pos in 0..k {
                let r = self.work.rows[pos];
                self.lambda[r] = if self.is_equality[r] {
                    self.step[pos]
                } else {
                    self.step[pos].max(0.0)
                };
            }
            self.primal();
            // The most violated inequality row.
            let mut worst: Option<(f64, usize)> = None;
            for i in 0..m {
                if self.in_set[i] || self.is_equality[i] || self.zero_row[i] {
                    continue;
                }
                let s = self.slack(i);
                if s < -PRIMAL_TOL && worst.is_none_or(|(w, _)| s < w) {
                    worst = Some((s, i));
                }
            }
            let Some((_, j)) = worst else {
                return self.finish(SolveStatus::Solved, iterations, start);
            };
            if self.enter(j).is_none() {
                self.primal();
                return self.finish(SolveStatus::Infeasible, iterations, start);
            }
        }
    }
}

/// `a·b` with four partial sums (vectorises; a fixed order, so results are reproducible).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

impl ConicSolver for ActiveSetSolver {
    fn update_b(&mut self, b: &[f64]) -> Result<()> {
        super::check_length("active-set update_b", b.len(), self.b.len())?;
        for ((dst, &src), &s) in self.b.iter_mut().zip(b).zip(&self.scale) {
            *dst = src * s;
        }
        Ok(())
    }
    fn update_q(&mut self, q: &[f64]) -> Result<()> {
        super::check_length("active-set update_q", q.len(), self.q.len())?;
        self.q.copy_from_slice(q);
        Ok(())
    }
    fn set_time_limit(&mut self, seconds: f64) -> Result<()> {
        self.time_limit = seconds;
        Ok(())
    }
    fn solve(&mut self) -> ConicSolution {
        let start = Instant::now();
        self.run(start)
    }
}
