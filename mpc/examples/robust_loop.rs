//! Thesis Section 2.5.1: robust MPC of a double integrator by constraint tightening,
//! in a closed loop with a bounded disturbance.
//!
//! `cargo run --release -p mpc --example robust_loop`

use mpc::controller::{ControllerOptions, RobustMpc};
use mpc::cost::StageCost;
use mpc::design::{DesignSpec, RobustDesign};
use mpc::policy::PolicySpec;
use mpc::sets::{ConvexSet, HPolytope};
use mpc::system::{double_integrator, LinearSystem};
use mpc::terminal::TerminalSpec;
use mpc::tightening::{OutputConstraints, TighteningMethod};
use nalgebra::{DMatrix, DVector};
use std::sync::Arc;

fn main() -> mpc::Result<()> {
    // x⁺ = A x + B u + w, outputs y = (position, velocity, force), ‖y‖∞ ≤ 1,
    // W = {B z : |z| ≤ 0.3}, horizon 10, nilpotent candidate, origin terminal set
    let (a, b) = double_integrator(1.0);
    let c = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
    let d = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.0]);
    let w = ConvexSet::image(
        b.clone(),
        ConvexSet::symmetric_box(DVector::from_vec(vec![0.3])),
    )?;
    let design = RobustDesign::new(&DesignSpec {
        system: LinearSystem::new(a.clone(), b.clone(), c, d)?,
        disturbance: w,
        constraints: OutputConstraints::polytopic(HPolytope::symmetric_box(
            &DVector::from_element(3, 1.0),
        )?),
        horizon: 10,
        policy: PolicySpec::Nilpotent,
        terminal: TerminalSpec::Origin,
        tightening: TighteningMethod::Exact,
        robust: true,
    })?;
    // Y(1) = Y ∼ (C + D K(0)) L(0) W (2.8): position loses 0.5·0.3, velocity 0.3 and the
    // force |K(0) B|·0.3 = 2·0.3 with the nilpotent K(0) = −[1 1.5]
    let y1 = &design.outputs.offsets[1];
    println!("Y(1) offsets: {:?}", y1.as_slice());
    for (row, bound) in [0.85, 0.7, 0.4].into_iter().enumerate() {
        assert!(
            (y1[row] - bound).abs() < 1e-9,
            "row {row} of Y(1): {}",
            y1[row]
        );
    }

    // ℓ = xᵀx/1000 + 100 u²
    let cost = StageCost::Quadratic {
        q: DMatrix::identity(2, 2) * 1e-3,
        r: DMatrix::identity(1, 1) * 100.0,
    };
    let mut mpc = RobustMpc::new(Arc::new(design), cost, ControllerOptions::default())?;
    let mut x = DVector::from_vec(vec![0.8, -0.2]);
    for k in 0..30 {
        let step = mpc.step(&x)?;
        let u = step
            .control
            .expect("robust MPC stays feasible (Theorem 2.1)");
        // a disturbance at the edge of W, alternating in sign
        let z = if k % 2 == 0 { 0.3 } else { -0.3 };
        x = &a * &x + &b * &u + &b * DVector::from_vec(vec![z]);
        assert!(x.amax() <= 1.0 + 1e-6 && u.amax() <= 1.0 + 1e-6);
        if k % 10 == 0 {
            println!(
                "k = {k:2}: x = ({:+.3}, {:+.3}), u = {:+.3}",
                x[0], x[1], u[0]
            );
        }
    }
    println!("30 steps: every step feasible, every constraint held");
    Ok(())
}
