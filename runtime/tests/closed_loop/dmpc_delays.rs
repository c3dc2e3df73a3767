//! Algorithm 4.2 (thesis Section 4.8) on the two masses of Section 4.5: each mass
//! measures and acts at its own offset within the step, the coupled separation limit is
//! enforced at the common instant after the last computation. With the delays accounted
//! for, every subproblem stays feasible and the true constraints hold; ignoring them (the
//! raw delayed measurement as the current state) gives larger prediction errors.

use dmpc_runtime::closed_loop::simulate_delayed_team;
use mpc::dmpc::delays::{ContinuousSubsystem, DelayedTeam, TeamTiming};
use mpc::dmpc::{point_masses, MassesParams};
use mpc::error::TimingError;
use mpc::sets::{ConvexSet, SampleMode};
use mpc::MpcError;
use nalgebra::{DMatrix, DVector};

/// The two masses as double integrators pushed by a force of up to `force`, with
/// measurement instants `measure` and application instants `apply` in a 1 s step.
fn team_with(force: f64, measure: [f64; 2], apply: [f64; 2]) -> mpc::Result<DelayedTeam> {
    let spec = point_masses(&MassesParams {
        count: 2,
        position_bound: 1.0,
        input_bound: 1.0,
        separation: 0.3,
        kick: 0.0,
        force: 0.0,
        horizon: 10,
        pairs: mpc::dmpc::PairCoupling::Outputs,
    })?;
    let sub = ContinuousSubsystem {
        ac: DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]),
        bc: DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
        force: ConvexSet::symmetric_box(DVector::from_element(1, force)),
        noise: ConvexSet::Point(DVector::zeros(2)),
    };
    let timing = TeamTiming {
        period: 1.0,
        measure: measure.to_vec(),
        apply: apply.to_vec(),
    };
    DelayedTeam::new(&spec, &[sub.clone(), sub], &timing, &[0, 1])
}

fn team(force: f64) -> DelayedTeam {
    team_with(force, [0.0, 0.35], [0.3, 0.65]).unwrap()
}

#[test]
fn algorithm_4_2_keeps_feasibility_and_the_true_constraints() {
    let t = team(0.05);
    let x0 = vec![
        DVector::from_vec(vec![0.2, 0.0]),
        DVector::from_vec(vec![-0.05, 0.0]),
    ];
    let mut worst_comp = 0.0f64;
    let mut worst_ign = 0.0f64;
    for seed in 0..4 {
        let r = simulate_delayed_team(&t, true, &x0, 80, SampleMode::Uniform, seed).unwrap();
        assert!(
            r.infeasible_at.is_none(),
            "seed {seed}: infeasible at {:?}",
            r.infeasible_at
        );
        assert_eq!(r.true_violations, 0, "seed {seed}");
        assert!(r.max_coupled <= 1.0 + 1e-6);
        // the planners' prediction errors lie in their effective-noise sets (4.17)
        for (p, errs) in r.prediction_errors.iter().enumerate() {
            for e in errs.iter().step_by(8) {
                assert!(
                    t.spec.subsystems[p].disturbance.contains(e, 1e-9).unwrap(),
                    "subsystem {p}: {e}"
                );
            }
        }
        worst_comp = worst_comp.max(
            r.prediction_errors
                .iter()
                .flatten()
                .map(|e| e.amax())
                .fold(0.0, f64::max),
        );
        let r = simulate_delayed_team(&t, false, &x0, 80, SampleMode::Uniform, seed).unwrap();
        let n = r.prediction_errors.iter().map(Vec::len).sum::<usize>();
        if n > 0 {
            worst_ign = worst_ign.max(
                r.prediction_errors
                    .iter()
                    .flatten()
                    .map(|e| e.amax())
                    .fold(0.0, f64::max),
            );
        }
    }
    eprintln!(
        "largest prediction error: compensated {worst_comp:.4}, delay ignored {worst_ign:.4}"
    );
    assert!(
        worst_ign > worst_comp,
        "ignoring the delay should give larger prediction errors"
    );
}

#[test]
fn bad_timing_is_refused() {
    // subsystem 1 measures before subsystem 0 has applied its control
    let err = team_with(0.05, [0.0, 0.2], [0.3, 0.65]).unwrap_err();
    assert!(
        matches!(
            err,
            MpcError::Timing(TimingError::SubsystemOrder { subsystem: 1, .. })
        ),
        "{err:?}"
    );
}

/// The plant's late-command integration: a command that changes nothing (u = u_prev) or
/// arrives a hair late gives the on-time states; a late command moves them by the
/// control difference held over the lateness.
#[test]
fn late_commands_integrate_piecewise() {
    let t = team(0.05);
    let x = DVector::from_vec(vec![0.1, -0.2]);
    let (u0, u1) = (
        DVector::from_element(1, 0.3),
        DVector::from_element(1, -0.4),
    );
    let w = DVector::from_element(1, 0.02);
    let on = t.advance(0, &x, &u0, &u1, 0.0, &w).unwrap();
    let same = t.advance(0, &x, &u1, &u1, 0.2, &w).unwrap();
    let hair = t.advance(0, &x, &u0, &u1, 1e-9, &w).unwrap();
    for (a, b) in [(&on, &same), (&on, &hair)] {
        assert!((&a.next - &b.next).amax() < 1e-8);
        assert!((&a.measured - &b.measured).amax() < 1e-8);
        assert!((&a.common - &b.common).amax() < 1e-8);
    }
    // late by τ: the velocity at the end of the interval differs by (u0 − u1)·τ
    let tau = 0.25;
    let late = t.advance(0, &x, &u0, &u1, tau, &w).unwrap();
    assert!((late.next[1] - on.next[1] - (u0[0] - u1[0]) * tau).abs() < 1e-12);
    // beyond the step is refused
    assert!(t.advance(0, &x, &u0, &u1, 1.5, &w).is_err());
}
