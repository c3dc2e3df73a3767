//! Near-boundary designs: a disturbance just inside δ_max is accepted and stays robustly
//! feasible (the last input row of Y(N) is then almost a point); just outside, the
//! design is refused with δ_max in the error.

use crate::common;

use mpc::controller::ControllerOptions;
use mpc::design::RobustDesign;
use mpc::sets::{ConvexSet, SampleMode};
use mpc::simulate::{monte_carlo, SimConfig};
use mpc::MpcError;
use nalgebra::{DMatrix, DVector};
use std::sync::Arc;

fn spec_with_bound(z: f64) -> mpc::design::DesignSpec {
    let mut spec = common::section_2_5_1_spec(true);
    let b = DMatrix::from_row_slice(2, 1, &[0.5, 1.0]);
    spec.disturbance =
        ConvexSet::image(b, ConvexSet::symmetric_box(DVector::from_vec(vec![z]))).unwrap();
    spec
}

#[test]
fn just_inside_delta_max_is_robustly_feasible() {
    // δ_max for z = 0.3 is 1/0.9, i.e. the limit is z = 1/3 where |u(j ≥ 2)| ≤ 0.
    let z = (1.0 / 3.0) * (1.0 - 1e-5);
    let design = Arc::new(RobustDesign::new(&spec_with_bound(z)).unwrap());
    assert!(
        (design.delta_max - 1.0 / (1.0 - 1e-5)).abs() < 1e-7,
        "{}",
        design.delta_max
    );
    let u_row = design.outputs.offsets[10][2];
    assert!(u_row > 0.0 && u_row < 1e-4, "{u_row}");
    for mode in [SampleMode::Uniform, SampleMode::Vertices] {
        let cfg = SimConfig {
            x0: DVector::zeros(2),
            steps: 80,
            mode,
            options: ControllerOptions::default(),
        };
        let runs =
            monte_carlo(&design, &common::section_2_5_1_cost(), &cfg, 20, 17, &|| {}).unwrap();
        assert!(
            runs.iter()
                .all(|r| r.infeasible_at.is_none() && r.true_violations == 0),
            "{mode:?}"
        );
    }
}

#[test]
fn just_outside_delta_max_is_refused() {
    let z = (1.0 / 3.0) * (1.0 + 1e-6);
    match RobustDesign::new(&spec_with_bound(z)) {
        Err(MpcError::DisturbanceTooLarge { horizon, delta_max }) => {
            assert_eq!(horizon, 10);
            assert!((delta_max - 1.0 / (1.0 + 1e-6)).abs() < 1e-7, "{delta_max}");
        }
        other => panic!("expected DisturbanceTooLarge, got {other:?}"),
    }
    // the nominal design does not tighten, so it accepts any W
    let mut nominal = spec_with_bound(z);
    nominal.robust = false;
    assert!(RobustDesign::new(&nominal).is_ok());
}
