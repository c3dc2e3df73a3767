//! Algorithm 4.1 (decentralized MPC), in process: one centralized solve to start, then
//! each subsystem, in the planning order, solves its subproblem P_p (4.11) once per step
//! with the other subsystems' plans (4.12) as data. No iteration.

use super::local::{
    check_exchange, idle_step, offsets_into, LocalPlanner, SharedPlan, SubsystemStep,
};
use super::team::TeamDesign;
use crate::communication::Exchange;
use crate::controller::{ControllerOptions, RobustMpc};
use crate::error::{dim_err, MpcError, Result};
use crate::problem::Plan;
use crate::solver::SolverSettings;
use nalgebra::DVector;

/// One step of the team: controls to apply (per subsystem) and what each subsystem did.
#[derive(Debug, Clone, PartialEq)]
pub struct TeamStep {
    /// Controls `u*_p(k|k)` to apply, indexed by subsystem (a subsystem that ended infeasible
    /// repeats the first input of its stale plan).
    pub controls: Vec<DVector<f64>>,
    /// What each subsystem did, indexed by subsystem.
    pub subsystems: Vec<SubsystemStep>,
}

impl TeamStep {
    /// True when every subsystem adopted a feasible plan (optimal or candidate).
    pub fn feasible(&self) -> bool {
        self.subsystems.iter().all(|s| s.feasible)
    }
}

/// Decentralized MPC of a team (Algorithm 4.1), all subsystems in one process.
pub struct Dmpc {
    team: TeamDesign,
    locals: Vec<LocalPlanner>,
    /// Latest plan of every subsystem (indexed by subsystem) and its shared part.
    plans: Vec<Plan>,
    shared: Vec<SharedPlan>,
    offsets: Vec<DVector<f64>>,
    centralized_solves: usize,
}

/// Step 1 of Algorithm 4.1: solves the centralized problem P_C for the initial states
/// (its optimum is one feasible solution; any feasible one would do) and splits it into
/// the subsystems' plans.
pub fn initial_plans(
    team: &TeamDesign,
    states: &[DVector<f64>],
    settings: SolverSettings,
) -> Result<Vec<Plan>> {
    let x = stacked_state(team, states)?;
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
    Ok((0..team.num_subsystems())
        .map(|p| {
            let u = plan
                .u
                .iter()
                .map(|u| team.split(u, &team.input_offsets, p))
                .collect();
            Plan::from_inputs(
                team.subproblem(p),
                &team.spec.subsystems[p].cost,
                &states[p],
                u,
            )
        })
        .collect())
}

/// Builds subsystem p's planner for the team's current order.
pub fn local_planner(
    team: &TeamDesign,
    p: usize,
    exchange: &Exchange,
    settings: SolverSettings,
) -> Result<LocalPlanner> {
    LocalPlanner::new(
        team.subproblem(p).clone(),
        team.spec.subsystems[p].cost.clone(),
        exchange.publish[p].clone(),
        settings,
    )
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

impl Dmpc {
    /// Starts Algorithm 4.1 with [`initial_plans`].
    pub fn start(
        team: TeamDesign,
        states: &[DVector<f64>],
        settings: SolverSettings,
    ) -> Result<Self> {
        let plans = initial_plans(&team, states, settings)?;
        let locals = Self::planners(&team, settings)?;
        let shared = locals.iter().zip(&plans).map(|(l, p)| l.share(p)).collect();
        let ny = team.spec.constraints.polytope.dim();
        let offsets = vec![DVector::zeros(ny); team.spec.horizon + 1];
        Ok(Self {
            team,
            locals,
            plans,
            shared,
            offsets,
            centralized_solves: 1,
        })
    }

    fn planners(team: &TeamDesign, settings: SolverSettings) -> Result<Vec<LocalPlanner>> {
        let exchange = team.exchange()?;
        let locals = (0..team.num_subsystems())
            .map(|p| local_planner(team, p, &exchange, settings))
            .collect::<Result<Vec<_>>>()?;
        let received: Vec<Vec<usize>> = locals.iter().map(|l| l.received_rows()).collect();
        check_exchange(
            &received,
            &team.communication()?.relevant,
            &exchange.publish,
        )?;
        Ok(locals)
    }

    /// The team design: subsystem designs for the current order, sets (4.7) and P_C (4.6).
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
        self.locals = Self::planners(&team, settings)?;
        self.team = team;
        Ok(())
    }

    /// The first inputs `u*_p(k|k)` of the current plans.
    pub fn controls(&self) -> Vec<DVector<f64>> {
        self.plans.iter().map(|p| p.u[0].clone()).collect()
    }

    /// Step 5 of Algorithm 4.1 at the new states `x_p(k)`: every subsystem in order
    /// gathers ỹ_p (4.12) and solves P_p once ([`LocalPlanner::solve`]), falling back on
    /// its candidate solution, which is feasible by the proof of Theorem 4.1.
    ///
    /// If a subsystem ends infeasible (impossible while the theorem's assumptions hold,
    /// e.g. with disturbances outside W_p), the step reports it and that subsystem keeps
    /// its previous, now stale plan: stop, or restart with [`Dmpc::start`].
    pub fn step(&mut self, states: &[DVector<f64>]) -> Result<TeamStep> {
        stacked_state(&self.team, states)?;
        let np = self.team.num_subsystems();
        let mut planned = vec![false; np];
        let mut report = vec![idle_step(); np];
        for k in 0..np {
            let p = self.team.order[k];
            let refs: Vec<&SharedPlan> = self.shared.iter().collect();
            offsets_into(p, &refs, &planned, &mut self.offsets);
            let out = self.locals[p].solve(&states[p], &self.offsets, &self.plans[p])?;
            if let Some(pl) = out.plan {
                self.shared[p] = self.locals[p].share(&pl);
                self.plans[p] = pl;
            }
            planned[p] = true;
            report[p] = out.step;
        }
        Ok(TeamStep {
            controls: self.controls(),
            subsystems: report,
        })
    }
}
