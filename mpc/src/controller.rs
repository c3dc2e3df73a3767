//! Robustly feasible MPC, Algorithm 2.1, with the anytime fallback of Remark 2.4.

use crate::candidate::{candidate_solution, plan_violation, FEASIBILITY_TOL};
use crate::cost::StageCost;
use crate::design::RobustDesign;
use crate::error::Result;
use crate::problem::{Formulation, MpcProblem, Plan};
use crate::solver::{AnySolver, ConicSolver, SolveStatus, SolverSettings};
use nalgebra::DVector;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Solver accuracy and the per-step time budget.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControllerOptions {
    /// Accuracy, iteration and time limits of the conic solver.
    pub solver: SolverSettings,
    /// If a solve takes longer (or the solver stops on its time limit), the candidate
    /// solution is applied instead (Remark 2.4).
    pub time_budget: Option<Duration>,
    /// How predicted states enter the problem (same optimum, different speed).
    pub formulation: Formulation,
}

/// Why a step used the candidate solution instead of a fresh optimum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FallbackReason {
    /// The solver ended with this status.
    Solver(SolveStatus),
    /// The solve exceeded the time budget.
    OverBudget,
    /// The solver returned a plan that misses a constraint by more than
    /// `FEASIBILITY_TOL` (reduced accuracy).
    Inaccurate,
}

/// Outcome of one controller step.
#[derive(Debug, Clone, PartialEq)]
pub struct StepResult {
    /// The control to apply, `None` when the problem is infeasible.
    pub control: Option<DVector<f64>>,
    /// The plan in force after this step (optimal or candidate).
    pub plan: Option<Plan>,
    /// Status of the solver run (or `Infeasible` when a state-only constraint fails).
    pub status: SolveStatus,
    /// Why the candidate solution was applied instead of the fresh optimum; `None` when the
    /// optimum (or, lacking a candidate, a late optimum) was applied or nothing was feasible.
    pub fallback: Option<FallbackReason>,
    /// Wall-clock time of the solve, from loading the measured state to the solver's return.
    pub solve_time: Duration,
    /// Solver iterations (0 when a state-only constraint already failed).
    pub iterations: u32,
}

impl StepResult {
    /// Whether a control was found (optimal or candidate).
    pub fn is_feasible(&self) -> bool {
        self.control.is_some()
    }
}

/// The robust MPC controller: problem built once, re-solved each step.
pub struct RobustMpc<S: ConicSolver = AnySolver> {
    design: Arc<RobustDesign>,
    cost: StageCost,
    problem: MpcProblem,
    solver: S,
    b: Vec<f64>,
    q: Vec<f64>,
    previous: Option<Plan>,
    options: ControllerOptions,
}

impl RobustMpc<AnySolver> {
    /// Builds the problem P(x, Y, W) once and sets up the solver `options.solver.kind` selects.
    pub fn new(
        design: Arc<RobustDesign>,
        cost: StageCost,
        options: ControllerOptions,
    ) -> Result<Self> {
        let problem = MpcProblem::build_with(&design, &cost, options.formulation)?;
        Self::from_problem(design, cost, problem, options)
    }

    /// Sets up the selected solver on an already built problem (building prunes redundant rows with
    /// one LP each, so runs that share a design should build it once and clone it).
    pub fn from_problem(
        design: Arc<RobustDesign>,
        cost: StageCost,
        problem: MpcProblem,
        options: ControllerOptions,
    ) -> Result<Self> {
        let solver = AnySolver::new(&problem.conic, &options.solver)?;
        Ok(Self::with_solver(design, cost, problem, solver, options))
    }
}

impl RobustMpc<AnySolver> {
    /// The solver running the online problem (`auto` resolved).
    pub fn solver_kind(&self) -> crate::solver::SolverKind {
        self.solver.kind()
    }
}

impl<S: ConicSolver> RobustMpc<S> {
    /// Uses any [`ConicSolver`] set up on `problem.conic`.
    pub fn with_solver(
        design: Arc<RobustDesign>,
        cost: StageCost,
        problem: MpcProblem,
        solver: S,
        options: ControllerOptions,
    ) -> Self {
        let b = vec![0.0; problem.num_rows()];
        let q = vec![0.0; problem.num_vars()];
        Self {
            design,
            cost,
            problem,
            solver,
            b,
            q,
            previous: None,
            options,
        }
    }

    /// The design (tightened sets Y(j), terminal set, candidate policy) the problem was built from.
    pub fn design(&self) -> &Arc<RobustDesign> {
        &self.design
    }
    /// The problem P(x, Y, W) (2.6)–(2.7), built once and re-solved for each measured state.
    pub fn problem(&self) -> &MpcProblem {
        &self.problem
    }
    /// The plan applied at the last step, from which the next candidate (2.15) is built.
    pub fn previous_plan(&self) -> Option<&Plan> {
        self.previous.as_ref()
    }
    /// Forgets the previous plan (no candidate until the next successful solve).
    pub fn reset(&mut self) {
        self.previous = None;
    }

    /// Solves P(x, Y, W) (2.6–2.7) once, without fallback or memory.
    pub fn solve(
        &mut self,
        x: &DVector<f64>,
    ) -> Result<(SolveStatus, Option<Plan>, Duration, u32)> {
        if x.len() != self.design.system.nx() {
            return Err(crate::error::dim_err(
                "measured state",
                self.design.system.nx(),
                x.len(),
            ));
        }
        // The time budget applies only when a candidate exists to fall back on; the
        // initial solve (Algorithm 2.1 needs a feasible start) runs to completion.
        let limit = match (self.options.time_budget, &self.previous) {
            (Some(budget), Some(_)) => budget.as_secs_f64().min(self.options.solver.time_limit),
            _ => self.options.solver.time_limit,
        };
        self.solver.set_time_limit(limit)?;
        let start = Instant::now();
        if self.problem.state_violation(x) > FEASIBILITY_TOL {
            return Ok((SolveStatus::Infeasible, None, start.elapsed(), 0));
        }
        self.problem.rhs_into(x, &mut self.b);
        self.solver.update_b(&self.b)?;
        if self.problem.cost_depends_on_state() {
            self.problem.linear_cost_into(x, &mut self.q);
            self.solver.update_q(&self.q)?;
        }
        let sol = self.solver.solve();
        let elapsed = start.elapsed();
        let plan = sol
            .status
            .is_solved()
            .then(|| Plan::from_inputs(&self.design, &self.cost, x, self.problem.inputs(&sol.x)));
        Ok((sol.status, plan, elapsed, sol.iterations))
    }

    /// One step of Algorithm 2.1 at measured state `x`: solve, or fall back on the
    /// candidate solution (2.15) built from the previous plan when the solver fails or
    /// exceeds its time budget.
    pub fn step(&mut self, x: &DVector<f64>) -> Result<StepResult> {
        let (status, plan, solve_time, iterations) = self.solve(x)?;
        let over_budget =
            self.previous.is_some() && self.options.time_budget.is_some_and(|b| solve_time > b);
        // A returned plan is used only if it meets every constraint to FEASIBILITY_TOL
        // (a reduced-accuracy solution may not, and the guarantee rests on feasibility).
        let plan = plan.filter(|p| plan_violation(&self.design, p, x) <= FEASIBILITY_TOL);
        let inaccurate = plan.is_none() && status.is_solved();
        // Which plan is applied, and why a fallback happened if one did.
        let (applied, fallback) = match plan {
            Some(p) if !over_budget => (Some(p), None),
            late => {
                let reason = if (over_budget && late.is_some()) || status == SolveStatus::MaxTime {
                    FallbackReason::OverBudget
                } else if inaccurate {
                    FallbackReason::Inaccurate
                } else {
                    FallbackReason::Solver(status)
                };
                let candidate = match self.previous.take() {
                    // a candidate that cannot be built (e.g. no terminal input exists for an
                    // implicit κ, as in nominal MPC) is simply not available
                    Some(prev) => candidate_solution(&self.design, &self.cost, &prev, x)
                        .ok()
                        .filter(|c| plan_violation(&self.design, c, x) <= FEASIBILITY_TOL),
                    None => None,
                };
                match (candidate, late) {
                    (Some(c), _) => (Some(c), Some(reason)),
                    // over budget and no usable candidate: the late optimum is the best we have
                    (None, late) => (late, None),
                }
            }
        };
        self.previous = applied.clone();
        Ok(StepResult {
            control: applied.as_ref().map(|p| p.u[0].clone()),
            plan: applied,
            status,
            fallback,
            solve_time,
            iterations,
        })
    }
}
