//! Algorithm 4.1's parts that are the library's: step 1 (one centralized solve for the
//! initial plans) and each subsystem's planner for step 5 (its subproblem P_p (4.11),
//! solved once per step with the others' plans (4.12) as data). The step sequence — who
//! solves when, with which plans — is the protocol's, written once in the runtime's
//! machines (`dmpc_runtime::machine`), run as processes or on the simulator.

use super::local::LocalPlanner;
use super::team::TeamDesign;
use crate::communication::Exchange;
use crate::controller::{ControllerOptions, RobustMpc};
use crate::error::{dim_err, MpcError, Result};
use crate::problem::Plan;
use crate::solver::SolverSettings;
use nalgebra::DVector;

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
