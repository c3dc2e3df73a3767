//! Algorithm 4.1 (decentralized MPC), in process: one centralized solve to start, then
//! each subsystem, in the planning order, solves its subproblem P_p (4.11) once per step
//! with the other subsystems' plans (4.12) as data. No iteration.

use super::team::TeamDesign;
use crate::candidate::{candidate_solution, FEASIBILITY_TOL};
use crate::controller::{ControllerOptions, RobustMpc};
use crate::design::RobustDesign;
use crate::error::{dim_err, MpcError, Result};
use crate::problem::{Formulation, MpcProblem, Plan};
use crate::solver::{ClarabelSolver, ConicSolver, SolveStatus, SolverSettings};
use nalgebra::DVector;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// What one subsystem did in one step.
#[derive(Debug, Clone, PartialEq)]
pub struct SubsystemStep {
    pub status: SolveStatus,
    /// True when the candidate solution (shifted plan + K_p L_p w_p) was applied.
    pub fallback: bool,
    /// False when neither the subproblem nor the candidate gave a feasible plan.
    pub feasible: bool,
    pub solve_time: Duration,
}

/// One step of the team: controls to apply (per subsystem) and what each subsystem did.
#[derive(Debug, Clone, PartialEq)]
pub struct TeamStep {
    pub controls: Vec<DVector<f64>>,
    pub subsystems: Vec<SubsystemStep>,
}

impl TeamStep {
    pub fn feasible(&self) -> bool {
        self.subsystems.iter().all(|s| s.feasible)
    }
}

struct Subproblem {
    design: Arc<RobustDesign>,
    cost: crate::cost::StageCost,
    problem: MpcProblem,
    solver: ClarabelSolver,
    b: Vec<f64>,
    q: Vec<f64>,
}

/// Decentralized MPC of a team (Algorithm 4.1).
pub struct Dmpc {
    team: TeamDesign,
    subs: Vec<Subproblem>,
    /// Latest plan of every subsystem (indexed by subsystem).
    plans: Vec<Plan>,
    centralized_solves: usize,
}

impl Dmpc {
    /// Step 1 of Algorithm 4.1: solves the centralized problem P_C for the initial
    /// states (its optimum is one feasible solution; any feasible one would do) and splits
    /// it into the subsystems' plans.
    pub fn start(
        team: TeamDesign,
        states: &[DVector<f64>],
        settings: SolverSettings,
    ) -> Result<Self> {
        let x = Self::stacked_state(&team, states)?;
        let mut central = RobustMpc::new(
            team.centralized.clone(),
            team.centralized_cost.clone(),
            ControllerOptions {
                solver: settings,
                ..Default::default()
            },
        )?;
        let (status, plan, _, _) = central.solve(&x)?;
        let plan = plan.ok_or_else(|| MpcError::Design(format!("the initial centralized problem P_C is not feasible ({status:?}); Algorithm 4.1 cannot start")))?;
        let plans = (0..team.num_subsystems())
            .map(|p| {
                let u = plan
                    .u
                    .iter()
                    .map(|u| team.split(u, &team.input_offsets, p))
                    .collect();
                Plan::from_inputs(
                    &team.subproblems[p],
                    &team.spec.subsystems[p].cost,
                    &states[p],
                    u,
                )
            })
            .collect();
        let subs = Self::subproblems(&team, settings)?;
        Ok(Self {
            team,
            subs,
            plans,
            centralized_solves: 1,
        })
    }

    fn subproblems(team: &TeamDesign, settings: SolverSettings) -> Result<Vec<Subproblem>> {
        team.subproblems
            .iter()
            .zip(&team.spec.subsystems)
            .map(|(design, spec)| {
                let problem =
                    MpcProblem::build_with_offsets(design, &spec.cost, Formulation::Auto)?;
                let solver = ClarabelSolver::new(&problem.conic, &settings)?;
                let (b, q) = (vec![0.0; problem.num_rows()], vec![0.0; problem.num_vars()]);
                Ok(Subproblem {
                    design: design.clone(),
                    cost: spec.cost.clone(),
                    problem,
                    solver,
                    b,
                    q,
                })
            })
            .collect()
    }

    fn stacked_state(team: &TeamDesign, states: &[DVector<f64>]) -> Result<DVector<f64>> {
        if states.len() != team.num_subsystems() {
            return Err(dim_err(
                "number of subsystem states",
                team.num_subsystems(),
                states.len(),
            ));
        }
        for (p, (x, s)) in states.iter().zip(&team.spec.subsystems).enumerate() {
            if x.len() != s.system.nx() {
                return Err(dim_err(
                    format!("state of subsystem {p}"),
                    s.system.nx(),
                    x.len(),
                ));
            }
        }
        Ok(TeamDesign::stack(states))
    }

    pub fn team(&self) -> &TeamDesign {
        &self.team
    }
    /// Latest plans, indexed by subsystem.
    pub fn plans(&self) -> &[Plan] {
        &self.plans
    }
    /// Centralized solves so far: 1 (the start) — Algorithm 4.1 never solves P_C again.
    pub fn centralized_solves(&self) -> usize {
        self.centralized_solves
    }
    /// Changes the planning order between steps (Remark 4.3): the sets (4.7) are reformed
    /// for the new order and the subproblems rebuilt; the current plans are kept. They
    /// satisfy the centralized constraints, which do not depend on the order, so the
    /// proof of Theorem 4.1 carries on.
    pub fn set_order(&mut self, order: &[usize], settings: SolverSettings) -> Result<()> {
        let team = TeamDesign::new(&self.team.spec, order)?;
        self.subs = Self::subproblems(&team, settings)?;
        self.team = team;
        Ok(())
    }

    /// The first inputs `u*_p(k|k)` of the current plans.
    pub fn controls(&self) -> Vec<DVector<f64>> {
        self.plans.iter().map(|p| p.u[0].clone()).collect()
    }

    /// Step 5 of Algorithm 4.1 at the new states `x_p(k)`: every subsystem in order
    /// gathers ỹ_p (4.12) and solves P_p once; if the solve fails or misses a constraint,
    /// it applies its candidate solution (the shifted plan plus K_p L_p w_p), which is
    /// feasible by the proof of Theorem 4.1.
    ///
    /// If a subsystem ends infeasible (impossible while the theorem's assumptions hold,
    /// e.g. with disturbances outside W_p), the step reports it and that subsystem keeps
    /// its previous, now stale plan: stop, or restart with [`Dmpc::start`].
    pub fn step(&mut self, states: &[DVector<f64>]) -> Result<TeamStep> {
        Self::stacked_state(&self.team, states)?;
        let n = self.team.spec.horizon;
        let previous = self.plans.clone();
        let np = self.team.num_subsystems();
        let mut done = vec![false; np];
        let mut report = vec![
            SubsystemStep {
                status: SolveStatus::Infeasible,
                fallback: false,
                feasible: false,
                solve_time: Duration::ZERO
            };
            np
        ];
        for k in 0..np {
            let p = self.team.order[k];
            let offsets = self.others(p, &done, &previous, n);
            let sub = &mut self.subs[p];
            let start = Instant::now();
            let mut status = SolveStatus::Infeasible;
            let mut plan = None;
            if sub
                .problem
                .state_violation_with_offsets(&states[p], &offsets)?
                <= FEASIBILITY_TOL
            {
                sub.problem
                    .rhs_with_offsets_into(&states[p], &offsets, &mut sub.b)?;
                sub.solver.update_b(&sub.b)?;
                if sub.problem.cost_depends_on_state() {
                    sub.problem.linear_cost_into(&states[p], &mut sub.q);
                    sub.solver.update_q(&sub.q)?;
                }
                let sol = sub.solver.solve();
                status = sol.status;
                if status.is_solved() {
                    let cand = Plan::from_inputs(
                        &sub.design,
                        &sub.cost,
                        &states[p],
                        sub.problem.inputs(&sol.x),
                    );
                    if offset_violation(&sub.design, &cand, &states[p], &offsets) <= FEASIBILITY_TOL
                    {
                        plan = Some(cand);
                    }
                }
            }
            let solve_time = start.elapsed();
            let mut fallback = false;
            if plan.is_none() {
                let cand =
                    candidate_solution(&sub.design, &sub.cost, &previous[p], &states[p]).ok();
                plan = cand.filter(|c| {
                    offset_violation(&sub.design, c, &states[p], &offsets) <= FEASIBILITY_TOL
                });
                fallback = plan.is_some();
            }
            let feasible = plan.is_some();
            if let Some(pl) = plan {
                self.plans[p] = pl;
            }
            done[p] = true;
            report[p] = SubsystemStep {
                status,
                fallback,
                feasible,
                solve_time,
            };
        }
        Ok(TeamStep {
            controls: self.controls(),
            subsystems: report,
        })
    }

    /// ỹ_p(j) of (4.12): the new plans of subsystems that planned already this step, and
    /// for the others their previous plan shifted by one step plus one step of κ_q = 0.
    fn others(&self, p: usize, done: &[bool], previous: &[Plan], n: usize) -> Vec<DVector<f64>> {
        let ny = self.team.spec.constraints.polytope.dim();
        let mut off = vec![DVector::zeros(ny); n + 1];
        for q in (0..self.team.num_subsystems()).filter(|&q| q != p) {
            for (j, o) in off.iter_mut().enumerate() {
                if done[q] {
                    *o += &self.plans[q].y[j];
                } else if j < n {
                    *o += &previous[q].y[j + 1];
                } else {
                    // C_q x + D_q κ_q(x) at x = x*_q(k+N|k−1) (4.12b)
                    let sys = &self.team.spec.subsystems[q].system;
                    let x = &previous[q].x[n + 1];
                    *o += &sys.c * x;
                    if let crate::terminal::TerminalLaw::Linear(k) =
                        &self.team.subproblems[q].terminal.law
                    {
                        *o += &sys.d * (k * x);
                    }
                }
            }
        }
        off
    }
}

/// Largest violation of subproblem (4.11): initial state, `y_p(j) + ỹ_p(j) ∈ Y_p(j)`,
/// terminal set.
pub fn offset_violation(
    design: &RobustDesign,
    plan: &Plan,
    x: &DVector<f64>,
    offsets: &[DVector<f64>],
) -> f64 {
    let mut v = (&plan.x[0] - x).amax();
    for (j, y) in plan.y.iter().enumerate() {
        v = v.max(design.outputs.violation(j, &(y + &offsets[j])));
    }
    v.max(
        design
            .terminal
            .violation(plan.x.last().expect("terminal state")),
    )
}
