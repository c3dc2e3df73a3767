//! Thesis Section 4.5: two masses that must stay within 0.3 of each other, controlled
//! by decentralized MPC (Algorithm 4.1): each mass solves only its own subproblem, once
//! per step, in order, with the other's latest plan as data. The team runs as the
//! protocol's processes would (coordinator, one agent per mass, the plant as referee),
//! their state machines on the simulator in lockstep, disturbances at the vertices of W.
//!
//! `cargo run --release -p dmpc-runtime --example two_mass_dmpc`

use dmpc_runtime::closed_loop::simulate_team;
use mpc::dmpc::{point_masses, MassesParams, Method, TeamDesign, TeamSimConfig};
use mpc::sets::SampleMode;
use mpc::solver::SolverSettings;
use nalgebra::DVector;

fn main() -> dmpc_runtime::Result<()> {
    let spec = point_masses(&MassesParams::section_4_5(2))?;
    let team = TeamDesign::new(&spec, &[0, 1])?;
    let config = TeamSimConfig {
        method: Method::Decentralized,
        x0: vec![
            DVector::from_vec(vec![0.1, 0.0]),
            DVector::from_vec(vec![-0.1, 0.0]),
        ],
        steps: 40,
        mode: SampleMode::Vertices,
        settings: SolverSettings::default(),
        reorder: Vec::new(),
    };
    // step 1 of Algorithm 4.1 (one centralized solve), then 39 decentralized steps
    let run = simulate_team(&team, &config, 7)?;
    assert_eq!(
        run.infeasible_at, None,
        "Theorem 4.1: every subproblem stays feasible"
    );
    let worst = run
        .states
        .iter()
        .map(|x| (x[0][0] - x[1][0]).abs())
        .fold(0.0, f64::max);
    println!(
        "largest |pos₁ − pos₂| over {} steps: {worst:.4} (bound 0.3); true violations {}",
        run.states.len(),
        run.true_violations
    );
    assert!(worst <= 0.3 + 1e-6 && run.true_violations == 0);
    Ok(())
}
