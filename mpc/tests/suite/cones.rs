//! Second-order-cone output constraints (Section 6.2: ‖(y3, y4)‖₂ ≤ 0.25 speed and
//! ‖(y5, y6)‖₂ ≤ 0.18 acceleration limits) handled natively by clarabel and tightened by
//! the norm bound of Remark 2.7.

use crate::common;

use mpc::controller::ControllerOptions;
use mpc::design::RobustDesign;
use mpc::sets::SampleMode;
use mpc::simulate::{monte_carlo, SimConfig};
use nalgebra::DVector;
use std::sync::Arc;

#[test]
fn cone_constraints_are_tightened_and_robustly_satisfied() {
    let design = Arc::new(RobustDesign::new(&common::rover_spec()).unwrap());
    // step-0 tightening of the acceleration cone: max ‖K w‖₂ over the vertices of W with
    // the deadbeat gain K = −[I/4, 3I/4] per axis: ‖(0.025 + 0.045)·(1, 1)‖ = 0.0990
    let r1 = design.outputs.soc_radii[1][1];
    assert!((0.18 - r1 - 0.07 * 2f64.sqrt()).abs() < 1e-9, "{r1}");
    assert!(
        design.delta_max > 1.0 && design.delta_max < 1.2,
        "{}",
        design.delta_max
    );
    for mode in [SampleMode::Uniform, SampleMode::Vertices] {
        let cfg = SimConfig {
            x0: DVector::zeros(4),
            steps: 60,
            mode,
            options: ControllerOptions::default(),
        };
        let runs = monte_carlo(&design, &common::rover_cost(), &cfg, 12, 8, &|| {}).unwrap();
        let mut max_acc = 0.0_f64;
        for r in &runs {
            assert_eq!(r.infeasible_at, None);
            assert_eq!(r.true_violations, 0);
            for s in &r.steps {
                let speed = (s.x[2] * s.x[2] + s.x[3] * s.x[3]).sqrt();
                let acc = (s.u[0] * s.u[0] + s.u[1] * s.u[1]).sqrt();
                assert!(speed <= 0.25 + 1e-6 && acc <= 0.18 + 1e-6);
                max_acc = max_acc.max(acc);
            }
        }
        eprintln!("{mode:?}: max |a| = {max_acc:.4}");
        // the first input uses margin the later steps keep in reserve (radius 0.024)
        assert!(
            max_acc > design.outputs.soc_radii[8][1] + 1e-3,
            "max |a| {max_acc}"
        );
    }
}
