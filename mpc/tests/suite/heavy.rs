//! Long Monte Carlo checks of Theorem 2.1, run with `make test-heavy`
//! (`cargo test --release -- --ignored`). Each takes from tens of seconds to minutes.

use crate::common;

use mpc::controller::ControllerOptions;
use mpc::design::RobustDesign;
use mpc::sets::SampleMode;
use mpc::simulate::{monte_carlo, SimConfig};
use mpc::terminal::TerminalSpec;
use nalgebra::DVector;
use std::sync::Arc;

#[test]
#[ignore]
fn section_2_5_1_thousand_runs_each_mode() {
    let design = Arc::new(common::section_2_5_1(true));
    for mode in [SampleMode::Uniform, SampleMode::Vertices] {
        let cfg = SimConfig {
            x0: DVector::zeros(2),
            steps: 200,
            mode,
            options: ControllerOptions::default(),
        };
        let runs = monte_carlo(
            &design,
            &common::section_2_5_1_cost(),
            &cfg,
            1000,
            2026,
            &|| {},
        )
        .unwrap();
        assert!(
            runs.iter()
                .all(|r| r.infeasible_at.is_none() && r.true_violations == 0 && r.fallbacks == 0),
            "{mode:?}"
        );
    }
}

#[test]
#[ignore]
fn nominal_failure_rate_over_thousand_runs() {
    let design = Arc::new(common::section_2_5_1(false));
    let cfg = SimConfig {
        x0: DVector::zeros(2),
        steps: 100,
        mode: SampleMode::Uniform,
        options: ControllerOptions::default(),
    };
    let runs = monte_carlo(
        &design,
        &common::section_2_5_1_cost(),
        &cfg,
        1000,
        2026,
        &|| {},
    )
    .unwrap();
    let bad = runs.iter().filter(|r| r.infeasible_at.is_some()).count();
    eprintln!("nominal MPC infeasible in {bad} of 1000 runs (thesis: 98 of 100)");
    assert!(bad >= 900);
}

#[test]
#[ignore]
fn spacecraft_both_terminal_sets_several_seeds() {
    for terminal in [
        TerminalSpec::Origin,
        TerminalSpec::PassiveAperture { period: 90 },
    ] {
        let design = Arc::new(RobustDesign::new(&common::spacecraft_spec(terminal)).unwrap());
        for mode in [SampleMode::Uniform, SampleMode::Vertices] {
            let cfg = SimConfig {
                x0: DVector::zeros(6),
                steps: 3000,
                mode,
                options: ControllerOptions::default(),
            };
            let runs = monte_carlo(&design, &common::fuel_cost(), &cfg, 4, 99, &|| {}).unwrap();
            assert!(
                runs.iter()
                    .all(|r| r.infeasible_at.is_none() && r.true_violations == 0),
                "{mode:?}"
            );
        }
    }
}

#[test]
#[ignore]
fn rover_cones_many_runs() {
    let design = Arc::new(RobustDesign::new(&common::rover_spec()).unwrap());
    let cfg = SimConfig {
        x0: DVector::zeros(4),
        steps: 200,
        mode: SampleMode::Vertices,
        options: ControllerOptions::default(),
    };
    let runs = monte_carlo(&design, &common::rover_cost(), &cfg, 200, 5, &|| {}).unwrap();
    assert!(runs
        .iter()
        .all(|r| r.infeasible_at.is_none() && r.true_violations == 0));
}
