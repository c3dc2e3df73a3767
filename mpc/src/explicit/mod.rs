//! Explicit MPC (Section 6.1): the optimal input of the MPC problem as a piecewise
//! affine (PWA) function of the state, computed offline by multi-parametric programming
//! and evaluated online by point location.
//!
//! The thesis's Spheres controller solves its fuel-optimal LP explicitly with the mp-LP
//! of Ref. \[59\] (Bemporad, Borrelli & Morari, IEEE TAC 2002). [`ExplicitLaw::compute`]
//! does the same for any [`MpcProblem`] with polytopic constraints: an mp-LP for
//! one-norm costs (the least-norm optimizer of the optimal face, so dual degeneracy
//! leaves neither gaps nor overlaps, see [`explore`]) and an mp-QP for quadratic costs
//! (the Section 2.5.1 controller made explicit). [`ExplicitLaw::check`] compares the law
//! with the online solve; [`tree::PointLocation`] evaluates it in a few tens of
//! nanoseconds; [`export`] writes it as a dependency-free C header or Rust source.

pub mod explore;
pub mod export;
pub mod region;
pub mod tree;

pub use explore::{ExploreSettings, Ties};
pub use region::Region;
pub use tree::PointLocation;

use crate::error::{MpcError, Result};
use crate::problem::{MpcProblem, ParametricProgram};
use crate::solver::{solve_lp, solve_offline, OfflineResult};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};

/// The explicit law `u(k|k) = F_r x + g_r` on region r.
#[derive(Debug, Clone)]
pub struct ExplicitLaw {
    /// The multi-parametric program it solves.
    pub program: ParametricProgram,
    /// The regions, a partition of the feasible set.
    pub regions: Vec<Region>,
    /// Bounding box of the feasible set (lower corner).
    pub lower: DVector<f64>,
    /// Bounding box of the feasible set (upper corner).
    pub upper: DVector<f64>,
}

/// A sample state the law covers, the online solve, both costs and inputs.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct CheckReport {
    /// Random states drawn in the feasible set's bounding box.
    pub drawn: usize,
    /// Of those, states where the online problem is feasible (the samples compared).
    pub samples: usize,
    /// Largest |cost of the law − cost of the online solve| over the samples.
    pub max_cost_error: f64,
    /// Largest |u of the law − u of the online solve|; non-zero only where the LP has
    /// ties (several optimizers with the same cost).
    pub max_input_difference: f64,
    /// Largest constraint violation of the law's optimizer (≤ 0: feasible).
    pub max_violation: f64,
    /// Feasible samples in no region.
    pub uncovered: usize,
    /// Feasible samples inside more than one region by more than [`CHECK_TOL`] (points on
    /// a shared facet are in both).
    pub overlaps: usize,
    /// Infeasible samples some region claims.
    pub covered_infeasible: usize,
}

/// Membership tolerance of the check: a distance, as region rows have unit norm.
pub const CHECK_TOL: f64 = 1e-9;

/// True when the program has a feasible z at `theta`.
pub fn feasible_at(p: &ParametricProgram, theta: &DVector<f64>) -> Result<bool> {
    if !p.theta_rows_hold(theta) {
        return Ok(false);
    }
    let zero = vec![0.0; p.num_vars()];
    // a solver failure counts as infeasible: the exploration asks this only of points
    // just outside a region, where a breakdown means the set's boundary is at hand
    Ok(matches!(
        solve_lp(
            &zero,
            &p.g,
            p.ineq_rhs(theta).as_slice(),
            &p.e,
            p.eq_rhs(theta).as_slice(),
            "explicit MPC: feasibility",
        ),
        Ok(OfflineResult::Optimal { .. })
    ))
}

impl ExplicitLaw {
    /// Computes the explicit law of `problem` over its feasible set.
    pub fn compute(problem: &MpcProblem, settings: &ExploreSettings) -> Result<Self> {
        let program = problem.parametric()?;
        Self::from_program(program, settings)
    }

    /// Computes the explicit law of a parametric program.
    pub fn from_program(program: ParametricProgram, settings: &ExploreSettings) -> Result<Self> {
        if !program.is_lp() && nalgebra::Cholesky::new(program.h.clone()).is_none() {
            return Err(MpcError::Explicit(crate::error::ExplicitError::Cost(
                "the Hessian is not positive definite".into(),
            )));
        }
        let bbox = explore::feasible_box(&program)?;
        let mut explorer = explore::Explorer::new(&program, *settings, bbox.scale());
        explorer.run(&bbox.inner)?;
        let regions = std::mem::take(&mut explorer.regions);
        Ok(Self {
            program,
            regions,
            lower: bbox.lower,
            upper: bbox.upper,
        })
    }

    /// State dimension.
    pub fn dim(&self) -> usize {
        self.program.dim()
    }
    /// Input dimension.
    pub fn nu(&self) -> usize {
        self.program.nu
    }

    /// The first region containing `x` (sequential search; see [`PointLocation`] for the
    /// fast one).
    pub fn locate(&self, x: &DVector<f64>) -> Option<usize> {
        self.regions.iter().position(|r| r.contains(x, CHECK_TOL))
    }

    /// `u(k|k)` at `x`, or `None` outside the feasible set.
    pub fn evaluate(&self, x: &DVector<f64>) -> Option<DVector<f64>> {
        self.locate(x).map(|r| self.regions[r].input(x, self.nu()))
    }

    /// The cost the law's optimizer achieves at `x` (the conic objective).
    pub fn cost(&self, region: usize, x: &DVector<f64>) -> f64 {
        self.program
            .objective(x, &self.regions[region].optimizer(x))
    }

    /// The input map `(F, g)` of region `r`: `u = F x + g`.
    pub fn input_map(&self, r: usize) -> (DMatrix<f64>, DVector<f64>) {
        let reg = &self.regions[r];
        (
            reg.z_theta.rows(0, self.nu()).into_owned(),
            reg.z0.rows(0, self.nu()).into_owned(),
        )
    }

    /// Compares the law with the online solve of `problem` (clarabel, offline
    /// tolerances) at `samples` random states of the feasible set's bounding box.
    pub fn check(&self, problem: &MpcProblem, samples: usize, seed: u64) -> Result<CheckReport> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let d = self.dim();
        let mut report = CheckReport {
            max_violation: f64::NEG_INFINITY,
            ..CheckReport::default()
        };
        let mut conic = problem.conic.clone();
        let mut b = vec![0.0; conic.b.len()];
        let mut q = vec![0.0; conic.q.len()];
        while report.drawn < samples * 100 && report.samples < samples {
            report.drawn += 1;
            let x = DVector::from_fn(d, |i, _| rng.gen_range(self.lower[i]..=self.upper[i]));
            let inside: Vec<usize> = (0..self.regions.len())
                .filter(|&r| self.regions[r].contains(&x, CHECK_TOL))
                .collect();
            problem.rhs_into(&x, &mut b);
            problem.linear_cost_into(&x, &mut q);
            conic.b.copy_from_slice(&b);
            conic.q.copy_from_slice(&q);
            let online = if problem.state_violation(&x) > 0.0 {
                OfflineResult::Infeasible
            } else {
                solve_offline(&conic, "explicit MPC check: the online problem")?
            };
            match online {
                OfflineResult::Optimal { x: z, objective } => {
                    report.samples += 1;
                    if inside.is_empty() {
                        report.uncovered += 1;
                        continue;
                    }
                    // modulo shared facets: in two regions by more than the tolerance
                    let strictly = inside
                        .iter()
                        .filter(|&&r| self.regions[r].contains(&x, -CHECK_TOL))
                        .count();
                    if strictly > 1 {
                        report.overlaps += 1;
                    }
                    let r = inside[0];
                    let zl = self.regions[r].optimizer(&x);
                    let jl = self.program.objective(&x, &zl);
                    report.max_cost_error = report.max_cost_error.max((jl - objective).abs());
                    let du = (0..self.nu())
                        .map(|i| (zl[i] - z[i]).abs())
                        .fold(0.0, f64::max);
                    report.max_input_difference = report.max_input_difference.max(du);
                    report.max_violation =
                        report.max_violation.max(self.program.violation(&x, &zl));
                }
                OfflineResult::Infeasible => {
                    if !inside.is_empty() {
                        report.covered_infeasible += 1;
                    }
                }
                OfflineResult::Unbounded => {}
            }
        }
        if report.max_violation == f64::NEG_INFINITY {
            report.max_violation = 0.0;
        }
        Ok(report)
    }
}
