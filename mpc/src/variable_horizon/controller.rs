//! Algorithm 2.2's controller: one MILP per step, warm-started from the candidate (2.52),
//! the candidate kept when a limit stops the solver first (Remark 2.4).

use super::{add_vehicle, bound_arrival, candidate_into, plan_of, VhDesign, VhPlan};
use crate::error::{MpcError, Result};
use crate::milp::{solve_milp_from, Milp, MilpSettings, MilpStatus};
use nalgebra::DVector;

/// Outcome of one step of Algorithm 2.2.
#[derive(Debug, Clone, PartialEq)]
pub struct VhStep {
    /// The plan adopted at this step.
    pub plan: VhPlan,
    /// The MILP's status (`Optimal` or `Feasible`).
    pub status: MilpStatus,
    /// The anytime fallback: a limit was reached before anything better than the
    /// candidate (2.52) was found, so the candidate is used. A candidate the solver
    /// proved optimal is not a fallback.
    pub fallback: bool,
    /// The plan is the candidate (2.52): a fallback, or proven optimal.
    pub candidate: bool,
    /// HiGHS wall time of the solve, seconds.
    pub solve_time: f64,
    /// Number of binaries in the MILP.
    pub binaries: usize,
    /// Simplex iterations HiGHS spent (all nodes).
    pub lp_iterations: i64,
}

/// The online part of Algorithm 2.2: builds and solves `P_VH(x(k))` each step.
pub struct VhController {
    /// The design the MILPs are built from.
    pub design: VhDesign,
    /// Limits and modes of each MILP solve (may be changed between steps).
    pub settings: MilpSettings,
    previous: Option<(VhPlan, DVector<f64>)>,
    /// A first step solved elsewhere for this start state (Monte Carlo runs share it).
    first: Option<(DVector<f64>, VhStep)>,
}

impl VhController {
    /// A controller with no previous plan (its first step has no candidate).
    pub fn new(design: VhDesign, settings: MilpSettings) -> Self {
        Self {
            design,
            settings,
            previous: None,
            first: None,
        }
    }

    /// As [`VhController::new`], with the first step from `x0` already solved (runs
    /// from the same start share the deterministic first solve).
    pub fn with_first(
        design: VhDesign,
        settings: MilpSettings,
        x0: DVector<f64>,
        first: VhStep,
    ) -> Self {
        Self {
            first: Some((x0, first)),
            ..Self::new(design, settings)
        }
    }

    /// True when `x` is in the target `Q` (Algorithm 2.2 step 1).
    pub fn reached(&self, x: &DVector<f64>) -> bool {
        self.design.spec.target.contains(x, 1e-9)
    }

    /// Steps 2–3: solves from `x`; the first step uses the first feasible point when
    /// `first_feasible` is set in the settings. Errors if the problem is infeasible
    /// (at the first step: no robustly feasible start; later, only by numerics).
    pub fn step(&mut self, x: &DVector<f64>) -> Result<VhStep> {
        if let Some((x0, first)) = self.first.take() {
            if self.previous.is_none() && &x0 == x {
                self.previous = Some((first.plan.clone(), x.clone()));
                return Ok(first);
            }
        }
        let mut milp = Milp::new();
        let lay = add_vehicle(&mut milp, &self.design, x)?;
        let start = match &self.previous {
            Some((plan, x_prev)) => {
                let mut pt = vec![0.0; milp.num_vars()];
                candidate_into(&self.design, &lay, plan, x_prev, x, &mut pt).then_some(pt)
            }
            None => None,
        };
        if let Some(pt) = &start {
            let cost = milp.objective(pt);
            bound_arrival(&mut milp, &lay, cost);
        }
        let sol = solve_milp_from(&milp, &self.settings, start.as_deref())?;
        if !sol.status.has_solution() {
            return Err(MpcError::Solver {
                context: "variable-horizon MPC".into(),
                status: format!("{:?} ({})", sol.status, sol.detail),
            });
        }
        let plan = plan_of(&self.design, &lay, &sol.x);
        self.previous = Some((plan.clone(), x.clone()));
        Ok(VhStep {
            plan,
            status: sol.status,
            fallback: sol.fell_back(),
            candidate: sol.start_kept,
            solve_time: sol.solve_time,
            binaries: milp.num_integers(),
            lp_iterations: sol.lp_iterations,
        })
    }
}
