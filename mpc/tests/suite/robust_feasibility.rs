//! Section 2.5.1: nominal MPC becomes infeasible in most random runs (thesis: 98 of
//! 100), robust MPC in none, and no true constraint is ever violated.

use crate::common;

use mpc::controller::ControllerOptions;
use mpc::sets::SampleMode;
use mpc::simulate::{monte_carlo, SimConfig};
use mpc::solver::{SolverKind, SolverSettings};
use nalgebra::DVector;
use std::sync::Arc;

fn run(robust: bool, runs: usize, seed: u64) -> Vec<mpc::simulate::RunRecord> {
    run_with(robust, runs, seed, SolverKind::Auto)
}

fn run_with(
    robust: bool,
    runs: usize,
    seed: u64,
    kind: SolverKind,
) -> Vec<mpc::simulate::RunRecord> {
    let design = Arc::new(common::section_2_5_1(robust));
    let cfg = SimConfig {
        x0: DVector::zeros(2),
        steps: 100,
        mode: SampleMode::Uniform,
        options: ControllerOptions {
            solver: SolverSettings {
                kind,
                ..SolverSettings::default()
            },
            ..ControllerOptions::default()
        },
    };
    monte_carlo(
        &design,
        &common::section_2_5_1_cost(),
        &cfg,
        runs,
        seed,
        &|| {},
    )
    .unwrap()
}

/// With each online solver (the dense active-set one, which `auto` takes here, and
/// clarabel): the thesis's claim holds, and both solvers reach the same verdicts.
#[test]
fn nominal_mpc_fails_robust_mpc_never_does() {
    let mut counts = Vec::new();
    for kind in [SolverKind::ActiveSet, SolverKind::Clarabel] {
        counts.push(claim_holds(kind));
    }
    assert_eq!(
        counts[0], counts[1],
        "infeasible-run counts by solver: {counts:?}"
    );
}

fn claim_holds(kind: SolverKind) -> usize {
    let nominal = run_with(false, 100, 1, kind);
    let robust = run_with(true, 100, 1, kind);
    let nominal_infeasible = nominal.iter().filter(|r| r.infeasible_at.is_some()).count();
    let robust_infeasible = robust.iter().filter(|r| r.infeasible_at.is_some()).count();
    eprintln!("{kind}: nominal infeasible runs: {nominal_infeasible}/100");
    assert!(
        nominal_infeasible >= 80,
        "nominal MPC became infeasible in only {nominal_infeasible} of 100 runs"
    );
    assert_eq!(robust_infeasible, 0);
    assert!(robust
        .iter()
        .all(|r| r.true_violations == 0 && r.steps.len() == 100));
    // the robust controller uses the constraint space: positions reach close to ±1
    let max_pos = robust
        .iter()
        .flat_map(|r| r.steps.iter().map(|s| s.x[0].abs()))
        .fold(0.0, f64::max);
    eprintln!("max |position| robust: {max_pos}");
    assert!(max_pos > 0.8 && max_pos <= 1.0 + 1e-6, "{max_pos}");
    nominal_infeasible
}

/// The true margin and the violation count say the same thing (one definition: bound −
/// value, a violation below −VIOLATION_TOL), also at the state where a nominal run
/// stops infeasible (the margin of the applied steps alone missed those violations).
#[test]
fn min_true_margin_agrees_with_the_violation_count() {
    use mpc::simulate::VIOLATION_TOL;
    let mut violated = 0;
    for r in run(false, 100, 1).iter().chain(run(true, 20, 2).iter()) {
        let margin = r.min_margin();
        assert_eq!(
            r.true_violations > 0,
            margin < -VIOLATION_TOL,
            "{} violations, min margin {margin:e}",
            r.true_violations
        );
        if r.infeasible_at.is_some() {
            assert!(r.stop_margin.is_some());
        }
        violated += usize::from(r.true_violations > 0);
    }
    // the nominal runs do break the true constraints (Fig. 2-2's marks outside ±1)
    assert!(violated > 0);
}
