//! Thesis Section 4.5: two masses that must stay within 0.3 of each other, controlled
//! by decentralized MPC (Algorithm 4.1): each mass solves only its own subproblem, once
//! per step, in order, with the other's latest plan as data.
//!
//! `cargo run --release -p mpc --example two_mass_dmpc`

use mpc::dmpc::{point_masses, Dmpc, MassesParams, PairCoupling, TeamDesign};
use mpc::solver::SolverSettings;
use nalgebra::DVector;

fn main() -> mpc::Result<()> {
    let spec = point_masses(&MassesParams {
        count: 2,
        position_bound: 1.0,
        input_bound: 1.0,
        separation: 0.3,
        kick: 0.2,
        force: 0.0,
        horizon: 10,
        pairs: PairCoupling::Outputs,
    })?;
    let team = TeamDesign::new(&spec, &[0, 1])?;
    let mut x = vec![
        DVector::from_vec(vec![0.1, 0.0]),
        DVector::from_vec(vec![-0.1, 0.0]),
    ];
    // step 1 of Algorithm 4.1: one centralized solve for the initial plans
    let mut dmpc = Dmpc::start(team, &x, SolverSettings::default())?;
    let mut u = dmpc.controls();
    let mut worst: f64 = 0.0;
    for k in 0..40 {
        // a velocity kick of ±0.2 (the edge of W), opposite on the two masses
        let kick = if (k / 3) % 2 == 0 { 0.2 } else { -0.2 };
        for (p, xp) in x.iter_mut().enumerate() {
            let sign = if p == 0 { 1.0 } else { -1.0 };
            let next = DVector::from_vec(vec![
                xp[0] + xp[1] + 0.5 * u[p][0],
                xp[1] + u[p][0] + sign * kick,
            ]);
            *xp = next;
        }
        worst = worst.max((x[0][0] - x[1][0]).abs());
        let step = dmpc.step(&x)?;
        assert!(
            step.feasible(),
            "Theorem 4.1: every subproblem stays feasible"
        );
        u = step.controls;
    }
    println!("largest |pos₁ − pos₂| over 40 steps: {worst:.4} (bound 0.3)");
    assert!(worst <= 0.3 + 1e-6);
    Ok(())
}
