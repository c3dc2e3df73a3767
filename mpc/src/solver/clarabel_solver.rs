//! [`ConicSolver`] backed by clarabel's interior-point method: LP, QP and SOCP, sparse.

use super::{Cone, ConicProblem, ConicSolution, ConicSolver, SolveStatus, SolverSettings};
use crate::error::{MpcError, Result};
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

/// [`ConicSolver`] backed by clarabel's interior-point method. Presolve is disabled so
/// that data updates keep the factorisation structure.
pub struct ClarabelSolver {
    inner: DefaultSolver<f64>,
    /// Reused buffers: clarabel's update API takes `&Vec`, and the hot path should not allocate.
    b_buf: Vec<f64>,
    q_buf: Vec<f64>,
}

fn clarabel_settings(s: &SolverSettings) -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .tol_feas(s.feasibility_tol)
        .tol_infeas_abs(s.feasibility_tol)
        .tol_infeas_rel(s.feasibility_tol)
        .tol_gap_abs(s.optimality_tol)
        .tol_gap_rel(s.optimality_tol)
        .max_iter(s.max_iter)
        .time_limit(s.time_limit)
        .iterative_refinement_enable(s.iterative_refinement)
        .equilibrate_enable(s.equilibrate)
        .max_step_fraction(s.max_step_fraction)
        .direct_solve_method("qdldl".to_string())
        .build()
        .expect("valid clarabel settings")
}

impl ClarabelSolver {
    /// Sets clarabel up on `problem` (sizes and cones checked); the factorisation structure
    /// is kept for later [`ConicSolver::update_b`] / [`ConicSolver::update_q`] calls.
    pub fn new(problem: &ConicProblem, settings: &SolverSettings) -> Result<Self> {
        let n = problem.num_vars();
        let m = problem.num_rows();
        if problem.a.ncols != n
            || problem.a.nrows != m
            || problem.p.ncols != n
            || problem.p.nrows != n
        {
            return Err(MpcError::Solver {
                context: "conic problem setup".into(),
                status: format!("inconsistent sizes: {n} variables, {m} rows"),
            });
        }
        let cone_rows: usize = problem.cones.iter().map(Cone::size).sum();
        if cone_rows != m {
            return Err(MpcError::Solver {
                context: "conic problem setup".into(),
                status: format!("cones cover {cone_rows} rows, problem has {m}"),
            });
        }
        let p = problem.p.to_csc(true);
        let a = problem.a.to_csc(false);
        let cones: Vec<SupportedConeT<f64>> = problem
            .cones
            .iter()
            .filter(|c| c.size() > 0)
            .map(|c| match *c {
                Cone::Zero(k) => SupportedConeT::ZeroConeT(k),
                Cone::Nonneg(k) => SupportedConeT::NonnegativeConeT(k),
                Cone::SecondOrder(k) => SupportedConeT::SecondOrderConeT(k),
            })
            .collect();
        let inner = DefaultSolver::new(
            &p,
            &problem.q,
            &a,
            &problem.b,
            &cones,
            clarabel_settings(settings),
        )
        .map_err(|e| MpcError::Solver {
            context: "clarabel setup".into(),
            status: e.to_string(),
        })?;
        Ok(Self {
            inner,
            b_buf: problem.b.clone(),
            q_buf: problem.q.clone(),
        })
    }
}

impl ConicSolver for ClarabelSolver {
    fn update_b(&mut self, b: &[f64]) -> Result<()> {
        super::check_length("clarabel update_b", b.len(), self.b_buf.len())?;
        self.b_buf.copy_from_slice(b);
        self.inner
            .update_b(&self.b_buf)
            .map_err(|e| MpcError::Solver {
                context: "clarabel update_b".into(),
                status: format!("{e:?}"),
            })
    }
    fn update_q(&mut self, q: &[f64]) -> Result<()> {
        super::check_length("clarabel update_q", q.len(), self.q_buf.len())?;
        self.q_buf.copy_from_slice(q);
        self.inner
            .update_q(&self.q_buf)
            .map_err(|e| MpcError::Solver {
                context: "clarabel update_q".into(),
                status: format!("{e:?}"),
            })
    }
    fn set_time_limit(&mut self, seconds: f64) -> Result<()> {
        if self.inner.settings().time_limit == seconds {
            return Ok(());
        }
        let mut settings = self.inner.settings().clone();
        settings.time_limit = seconds;
        self.inner
            .update_settings(settings)
            .map_err(|e| MpcError::Solver {
                context: "clarabel time limit".into(),
                status: format!("{e:?}"),
            })
    }
    fn solve(&mut self) -> ConicSolution {
        self.inner.solve();
        let s = &self.inner.solution;
        let status = match s.status {
            SolverStatus::Solved => SolveStatus::Solved,
            SolverStatus::AlmostSolved => SolveStatus::AlmostSolved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                SolveStatus::Infeasible
            }
            SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                SolveStatus::Unbounded
            }
            SolverStatus::MaxIterations => SolveStatus::MaxIterations,
            SolverStatus::MaxTime => SolveStatus::MaxTime,
            _ => SolveStatus::NumericalError,
        };
        ConicSolution {
            x: s.x.clone(),
            status,
            objective: s.obj_val,
            iterations: s.iterations,
            solve_time: s.solve_time,
        }
    }
}
