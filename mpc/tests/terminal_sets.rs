//! User terminal polytopes X_F = R ∼ L(N)W (2.13): invariance (2.14) verified for a
//! given terminal gain, rejected when it fails, and the implicit terminal law (κ by LP)
//! used by the candidate solution.

use mpc::candidate::{candidate_solution, plan_violation, terminal_control, FEASIBILITY_TOL};
use mpc::controller::{ControllerOptions, RobustMpc};
use mpc::cost::StageCost;
use mpc::design::{DesignSpec, RobustDesign};
use mpc::policy::PolicySpec;
use mpc::sets::{ConvexSet, HPolytope, SampleMode, SetSampler};
use mpc::system::LinearSystem;
use mpc::terminal::{TerminalLaw, TerminalSpec};
use mpc::tightening::{OutputConstraints, TighteningMethod};
use mpc::MpcError;
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use std::sync::Arc;

/// x+ = a x + u + w in 2-D, |x_i| ≤ 2, |u_i| ≤ 1, W = box 0.1, candidate K = 0.
fn spec(a: f64, gain: Option<DMatrix<f64>>, r: f64) -> DesignSpec {
    let sys = LinearSystem::new(
        DMatrix::identity(2, 2) * a,
        DMatrix::identity(2, 2),
        DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0]),
        DMatrix::from_row_slice(4, 2, &[0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0]),
    )
    .unwrap();
    DesignSpec {
        system: sys,
        disturbance: ConvexSet::symmetric_box(DVector::from_element(2, 0.1)),
        constraints: OutputConstraints::polytopic(
            HPolytope::symmetric_box(&DVector::from_vec(vec![2.0, 2.0, 1.0, 1.0])).unwrap(),
        ),
        horizon: 3,
        policy: PolicySpec::Gains(vec![DMatrix::zeros(2, 2)]),
        terminal: TerminalSpec::Polytope {
            set: HPolytope::symmetric_box(&DVector::from_element(2, r)).unwrap(),
            gain,
        },
        tightening: TighteningMethod::Exact,
        robust: true,
    }
}

fn cost() -> StageCost {
    StageCost::Quadratic {
        q: DMatrix::identity(2, 2),
        r: DMatrix::identity(2, 2),
    }
}

#[test]
fn invariant_polytope_with_gain_is_accepted_and_robust() {
    // a = 0.5, K_f = 0: 0.5 r + 0.5³·0.1 ≤ r for r = 1, and |x| ≤ 1 ⊂ Y(N)
    let design = Arc::new(RobustDesign::new(&spec(0.5, Some(DMatrix::zeros(2, 2)), 1.0)).unwrap());
    assert!(matches!(design.terminal.law, TerminalLaw::Linear(_)));
    // X_F = R ∼ L(N) W with L(3) = 0.125 I: offsets 1 − 0.0125
    for &q in design.terminal.polytope.q.iter() {
        assert!((q - (1.0 - 0.0125)).abs() < 1e-9, "{q}");
    }
    let sampler = SetSampler::new(&design.disturbance, SampleMode::Vertices).unwrap();
    let cfg = mpc::simulate::SimConfig {
        x0: DVector::from_vec(vec![1.5, -1.5]),
        steps: 50,
        mode: SampleMode::Vertices,
        options: ControllerOptions::default(),
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let r = mpc::simulate::simulate_run(&design, &cost(), &cfg, &sampler, &mut rng).unwrap();
    assert_eq!(r.infeasible_at, None);
    assert_eq!(r.true_violations, 0);
}

#[test]
fn non_invariant_polytope_is_rejected() {
    // a = 1.5 with K_f = 0 expands R: (2.14a) fails
    match RobustDesign::new(&spec(1.5, Some(DMatrix::zeros(2, 2)), 1.0)) {
        Err(MpcError::Design(msg)) => assert!(msg.contains("not robustly invariant"), "{msg}"),
        Err(MpcError::DisturbanceTooLarge { .. }) => panic!("unexpected: disturbance too large"),
        other => panic!("expected a design error, got {other:?}"),
    }
    // a terminal gain pushing the input out of Y(N) fails (2.14b)
    let k = DMatrix::identity(2, 2) * -1.2;
    match RobustDesign::new(&spec(0.5, Some(k), 1.0)) {
        Err(MpcError::Design(msg)) => assert!(
            msg.contains("not admissible") || msg.contains("invariant"),
            "{msg}"
        ),
        other => panic!("expected a design error, got {other:?}"),
    }
    // a set too small for L(N) W
    match RobustDesign::new(&spec(0.5, None, 0.01)) {
        Err(MpcError::Design(msg)) => assert!(msg.contains("empty"), "{msg}"),
        other => panic!("expected a design error, got {other:?}"),
    }
}

#[test]
fn implicit_terminal_law_keeps_candidates_feasible() {
    // unstable a = 1.2, K = 0, so L(3) = 1.728 I and X_F = R ∼ L(3)W = box 0.827.
    // R = box 1 is robust control invariant within |u| ≤ 1 (for |x| ≤ 1 the input
    // u = −x·(1.2 − 0.827) brings 1.2x + u into X_F), but no gain is given: κ by LP.
    let design = Arc::new(RobustDesign::new(&spec(1.2, None, 1.0)).unwrap());
    assert_eq!(design.terminal.law, TerminalLaw::Implicit);
    let mut ctl = RobustMpc::new(design.clone(), cost(), ControllerOptions::default()).unwrap();
    let sampler = SetSampler::new(&design.disturbance, SampleMode::Vertices).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
    let mut x = DVector::from_vec(vec![1.0, -0.5]);
    for k in 0..40 {
        let plan = ctl
            .step(&x)
            .unwrap()
            .plan
            .unwrap_or_else(|| panic!("infeasible at {k}"));
        let next = design.system.step(&x, &plan.u[0]) + sampler.sample(&mut rng);
        let cand = candidate_solution(&design, &cost(), &plan, &next).unwrap();
        assert!(
            plan_violation(&design, &cand, &next) <= FEASIBILITY_TOL,
            "step {k}"
        );
        x = next;
    }
    // κ(x) for a state outside R does not exist: a clear error, no panic
    assert!(terminal_control(&design, &DVector::from_vec(vec![5.0, 5.0])).is_err());
}
