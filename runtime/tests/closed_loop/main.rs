//! The closed-loop runs of every team kind, Algorithm 4.1/4.2 run by the protocol's
//! machines on the simulator (`dmpc_runtime::closed_loop`, `dmpc_runtime::sim::lockstep`):
//! the thesis's Chapter 4 examples and Theorem 4.1's guarantees, one module per topic, in
//! one test binary (`cargo test --release -p dmpc-runtime --test closed_loop`).

// the library's test fixtures (the thesis's examples), shared with its own suite
#[path = "../../../mpc/tests/suite/common.rs"]
mod common;

mod dmpc;
mod dmpc_delays;
mod highs_quiet;
mod solvers;
mod team_kind;
mod team_methods;
mod uav_delays;
mod uav_team;

/// A UAV team's closed loop by `method` (as `dmpc sim` runs it): CMPC the library's own
/// loop, DMPC the protocol's machines on the simulator, its run in the UAV team's terms.
pub fn simulate_uav_team(
    d: &mpc::uav_team::UavTeamDesign,
    method: mpc::uav_team::UavMethod,
    r: &mpc::uav_team::UavRunSettings<'_>,
) -> dmpc_runtime::Result<mpc::uav_team::UavTeamRun> {
    use mpc::team_kind::{uav::UavTeam, uav_delayed::TrueUavTeam};
    match method {
        mpc::uav_team::UavMethod::Centralized => Ok(mpc::uav_team::simulate_uav_centralized(d, r)?),
        mpc::uav_team::UavMethod::Decentralized => {
            let kind = UavTeam::new(d.clone(), r.goal_changes.to_vec(), r.first, r.settings);
            let world = TrueUavTeam::new(d.clone(), r.goal_changes.to_vec(), r.mode)?;
            let run = dmpc_runtime::sim::lockstep(&kind, &world, r.max_steps, r.seed)?;
            Ok(mpc::uav_team::UavTeamRun::from_run(d, run))
        }
    }
}
