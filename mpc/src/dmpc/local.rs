//! One subsystem's share of Algorithm 4.1, usable on its own: the subproblem P_p (4.11)
//! with its solver, the candidate fallback (4.39), and what the subsystem tells the
//! others about its plan (4.12). The runtime's agents (`team_kind::masses`'s planner)
//! run exactly this code, as processes and on the simulator alike.

use crate::candidate::{candidate_solution, offset_violation, FEASIBILITY_TOL};
use crate::cost::StageCost;
use crate::design::RobustDesign;
use crate::error::{MpcError, Result};
use crate::problem::{Formulation, MpcProblem, Plan};
use crate::solver::{AnySolver, ConicSolver, SolveStatus, SolverSettings};
use crate::terminal::TerminalLaw;
use nalgebra::DVector;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// What one subsystem did in one step.
#[derive(Debug, Clone, PartialEq)]
pub struct SubsystemStep {
    /// Solver status of the subproblem P_p (`Infeasible` when a state-only constraint already
    /// failed and no solve ran).
    pub status: SolveStatus,
    /// True when the candidate solution (shifted plan + K_p L_p w_p) was applied.
    pub fallback: bool,
    /// False when neither the subproblem nor the candidate gave a feasible plan.
    pub feasible: bool,
    /// Wall-clock time of the subproblem solve, from loading the data to the solver's return.
    pub solve_time: Duration,
}

/// The part of subsystem q's plan that the others need (Remark 4.2(b)): its outputs
/// `y_q(k+j|k)` on the published rows for `j = 0..=N`, then at `j = N+1` the κ extension
/// `C_q x + D_q κ_q(x)` at `x = x_q(k+N+1|k)` used by (4.12b).
#[derive(Debug, Clone, PartialEq)]
pub struct SharedPlan {
    /// Team output rows carried, ascending.
    pub rows: Vec<usize>,
    /// `(N + 2) × rows.len()` values, step-major.
    pub values: Vec<f64>,
}

impl SharedPlan {
    /// Extracts the shared part of `plan` for the subsystem with design `design`.
    pub fn from_plan(design: &RobustDesign, plan: &Plan, rows: &[usize]) -> Self {
        let n = design.horizon;
        let sys = &design.system;
        let x = &plan.x[n + 1];
        let mut ext = &sys.c * x;
        if let TerminalLaw::Linear(k) = &design.terminal.law {
            ext += &sys.d * (k * x);
        }
        let mut values = Vec::with_capacity((n + 2) * rows.len());
        for y in plan.y.iter().chain(std::iter::once(&ext)) {
            values.extend(rows.iter().map(|&i| y[i]));
        }
        Self {
            rows: rows.to_vec(),
            values,
        }
    }

    /// Values at prediction step `j` (`0..=N+1`).
    pub fn at(&self, j: usize) -> &[f64] {
        let w = self.rows.len();
        &self.values[j * w..(j + 1) * w]
    }
}

/// ỹ_p(j) of (4.12) for subsystem `p`, `j = 0..=N`: for every other subsystem q in index
/// order, its new plan if it has planned this step (`planned[q]`), else its previous
/// plan shifted one step with the κ extension. `shared[q]` is q's latest shared plan
/// (new or previous, as `planned` says); `shared[p]` is ignored.
pub fn offsets_into(p: usize, shared: &[&SharedPlan], planned: &[bool], out: &mut [DVector<f64>]) {
    for o in out.iter_mut() {
        o.fill(0.0);
    }
    for (q, s) in shared.iter().enumerate().filter(|&(q, _)| q != p) {
        let shift = usize::from(!planned[q]);
        for (j, o) in out.iter_mut().enumerate() {
            for (&i, v) in s.rows.iter().zip(s.at(j + shift)) {
                o[i] += v;
            }
        }
    }
}

/// Subsystem p's planner: its subproblem P_p built once and its solver; the caller
/// passes the previous plan (the candidate's source) to each solve.
pub struct LocalPlanner {
    design: Arc<RobustDesign>,
    cost: StageCost,
    problem: MpcProblem,
    solver: AnySolver,
    b: Vec<f64>,
    q: Vec<f64>,
    publish_rows: Vec<usize>,
}

/// The outcome of one subproblem: the plan to adopt (none if infeasible) and the report.
#[derive(Debug, Clone)]
pub struct LocalOutcome {
    /// The plan to adopt: the optimum of P_p, else the candidate (4.39); `None` if neither is
    /// feasible.
    pub plan: Option<Plan>,
    /// The report of this subsystem's step.
    pub step: SubsystemStep,
}

impl LocalPlanner {
    /// Builds P_p (4.11) for `design` (the subsystem's position in the order fixes its
    /// sets) and `cost`; `publish_rows` are the rows it shares (Remark 4.2).
    pub fn new(
        design: Arc<RobustDesign>,
        cost: StageCost,
        publish_rows: Vec<usize>,
        settings: SolverSettings,
    ) -> Result<Self> {
        let problem = Self::problem(&design, &cost)?;
        Self::with_problem(design, cost, problem, publish_rows, settings)
    }

    /// P_p (4.11) as [`LocalPlanner::new`] builds it: the offline part of a planner
    /// (the redundancy LPs), which [`LocalPlanner::with_problem`] reuses.
    pub fn problem(design: &RobustDesign, cost: &StageCost) -> Result<MpcProblem> {
        MpcProblem::build_with_offsets(design, cost, Formulation::Auto)
    }

    /// The planner of [`LocalPlanner::new`] over a problem already built for `design`
    /// and `cost` by [`LocalPlanner::problem`]: only the solver is set up.
    pub fn with_problem(
        design: Arc<RobustDesign>,
        cost: StageCost,
        problem: MpcProblem,
        publish_rows: Vec<usize>,
        settings: SolverSettings,
    ) -> Result<Self> {
        let solver = AnySolver::new(&problem.conic, &settings)?;
        let (b, q) = (vec![0.0; problem.num_rows()], vec![0.0; problem.num_vars()]);
        Ok(Self {
            design,
            cost,
            problem,
            solver,
            b,
            q,
            publish_rows,
        })
    }

    /// The subsystem's design: its sets `Y_p(j)` (4.7) for its planning position, `Q_p` (4.9)
    /// and candidate policy.
    pub fn design(&self) -> &Arc<RobustDesign> {
        &self.design
    }
    /// The subsystem's stage cost ℓ_p (4.5).
    pub fn cost(&self) -> &StageCost {
        &self.cost
    }
    /// Team output rows whose offsets this subproblem reads.
    pub fn received_rows(&self) -> Vec<usize> {
        self.problem.offset_rows(self.design.system.nx())
    }
    /// Team output rows this subsystem publishes to the others (Remark 4.2(b)), ascending.
    pub fn publish_rows(&self) -> &[usize] {
        &self.publish_rows
    }
    /// The shared part of `plan` (a plan of this subsystem).
    pub fn share(&self, plan: &Plan) -> SharedPlan {
        SharedPlan::from_plan(&self.design, plan, &self.publish_rows)
    }

    /// Step 5 of Algorithm 4.1 for this subsystem at its new state `x`: solves P_p with
    /// the others' data `offsets` (4.12) once; if the solve fails or misses a constraint
    /// it falls back on the candidate (4.39) built from `previous`, which is feasible by
    /// the proof of Theorem 4.1 whatever the others plan.
    pub fn solve(
        &mut self,
        x: &DVector<f64>,
        offsets: &[DVector<f64>],
        previous: &Plan,
    ) -> Result<LocalOutcome> {
        let start = Instant::now();
        let mut status = SolveStatus::Infeasible;
        let mut plan = None;
        if self.problem.state_violation_with_offsets(x, offsets)? <= FEASIBILITY_TOL {
            self.problem
                .rhs_with_offsets_into(x, offsets, &mut self.b)?;
            self.solver.update_b(&self.b)?;
            if self.problem.cost_depends_on_state() {
                self.problem.linear_cost_into(x, &mut self.q);
                self.solver.update_q(&self.q)?;
            }
            let sol = self.solver.solve();
            status = sol.status;
            if status.is_solved() {
                let cand =
                    Plan::from_inputs(&self.design, &self.cost, x, self.problem.inputs(&sol.x));
                if offset_violation(&self.design, &cand, x, offsets) <= FEASIBILITY_TOL {
                    plan = Some(cand);
                }
            }
        }
        let solve_time = start.elapsed();
        let mut fallback = false;
        if plan.is_none() {
            plan = candidate_plan(&self.design, &self.cost, previous, x, Some(offsets));
            fallback = plan.is_some();
        }
        Ok(LocalOutcome {
            step: SubsystemStep {
                status,
                fallback,
                feasible: plan.is_some(),
                solve_time,
            },
            plan,
        })
    }
}

/// The candidate solution (4.39) of a subsystem from its previous plan and new state,
/// checked against (4.11) with `offsets` when given; `None` when it cannot be formed
/// (wrong sizes) or misses a constraint (only possible outside the theorem's
/// assumptions, e.g. a disturbance outside W_p).
pub fn candidate_plan(
    design: &RobustDesign,
    cost: &StageCost,
    previous: &Plan,
    x: &DVector<f64>,
    offsets: Option<&[DVector<f64>]>,
) -> Option<Plan> {
    let cand = candidate_solution(design, cost, previous, x).ok()?;
    match offsets {
        Some(o) if offset_violation(design, &cand, x, o) > FEASIBILITY_TOL => None,
        _ => Some(cand),
    }
}

/// Checks that every row subproblem p reads (`received`) is published by each other
/// subsystem that acts on it, so that the rows exchanged at run time reproduce (4.12)
/// exactly.
pub fn check_exchange(
    p: usize,
    received: &[usize],
    relevant: &[Vec<usize>],
    publish: &[Vec<usize>],
) -> Result<()> {
    for (q, rel) in relevant.iter().enumerate().filter(|&(q, _)| q != p) {
        if let Some(i) = received
            .iter()
            .find(|i| rel.contains(i) && !publish[q].contains(i))
        {
            return Err(MpcError::Design(format!(
                "subproblem {p} reads output row {i} of subsystem {q}, which it does not publish"
            )));
        }
    }
    Ok(())
}
