//! User terminal polytopes X_F = R ∼ L(N)W (2.13): invariance (2.14) verified for a
//! given terminal gain, rejected when it fails, and the implicit terminal law (κ by LP)
//! used by the candidate solution.

use mpc::candidate::{candidate_solution, plan_violation, terminal_control, FEASIBILITY_TOL};
use mpc::controller::{ControllerOptions, RobustMpc};
use mpc::cost::StageCost;
use mpc::design::{DesignSpec, RobustDesign};
use mpc::error::{EmptyTerminal, GivenSet, TerminalCheck};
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

/// Runs the controller under vertex disturbances and checks at every step that the
/// candidate (2.15) for the next state satisfies all constraints.
fn assert_candidates_feasible(
    design: &Arc<RobustDesign>,
    x0: DVector<f64>,
    steps: usize,
    seed: u64,
) {
    let mut ctl = RobustMpc::new(design.clone(), cost(), ControllerOptions::default()).unwrap();
    let sampler = SetSampler::new(&design.disturbance, SampleMode::Vertices).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut x = x0;
    for k in 0..steps {
        let plan = ctl
            .step(&x)
            .unwrap()
            .plan
            .unwrap_or_else(|| panic!("infeasible at {k}"));
        let next = design.system.step(&x, &plan.u[0]) + sampler.sample(&mut rng);
        let cand = candidate_solution(design, &cost(), &plan, &next).unwrap();
        assert!(
            plan_violation(design, &cand, &next) <= FEASIBILITY_TOL,
            "step {k}"
        );
        x = next;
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
        Err(MpcError::TerminalInadmissible(
            TerminalCheck::NotInvariant { .. } | TerminalCheck::NotInvariantEquality { .. },
        )) => {}
        Err(MpcError::DisturbanceTooLarge { .. }) => panic!("unexpected: disturbance too large"),
        other => panic!("expected a design error, got {other:?}"),
    }
    // a terminal gain pushing the input out of Y(N) fails (2.14b)
    let k = DMatrix::identity(2, 2) * -1.2;
    match RobustDesign::new(&spec(0.5, Some(k), 1.0)) {
        Err(MpcError::TerminalInadmissible(
            TerminalCheck::OutputRow { .. }
            | TerminalCheck::Cone { .. }
            | TerminalCheck::NotInvariant { .. }
            | TerminalCheck::NotInvariantEquality { .. },
        )) => {}
        other => panic!("expected a (2.14) error, got {other:?}"),
    }
    // a set too small for L(N) W
    match RobustDesign::new(&spec(0.5, None, 0.01)) {
        Err(MpcError::TerminalSetEmpty(EmptyTerminal::TooSmall)) => {}
        other => panic!("expected an empty X_F, got {other:?}"),
    }
}

#[test]
fn implicit_terminal_law_keeps_candidates_feasible() {
    // unstable a = 1.2, K = 0, so L(3) = 1.728 I and X_F = R ∼ L(3)W = box 0.827.
    // R = box 1 is robust control invariant within |u| ≤ 1 (for |x| ≤ 1 the input
    // u = −x·(1.2 − 0.827) brings 1.2x + u into X_F), but no gain is given: κ by LP.
    let design = Arc::new(RobustDesign::new(&spec(1.2, None, 1.0)).unwrap());
    assert_eq!(design.terminal.law, TerminalLaw::Implicit);
    assert_candidates_feasible(&design, DVector::from_vec(vec![1.0, -0.5]), 40, 8);
    // κ(x) for a state outside R does not exist: a clear error, no panic
    assert!(terminal_control(&design, &DVector::from_vec(vec![5.0, 5.0])).is_err());
}

/// Theorem 2.2, eq. (2.43): along closed-loop runs, J*(x(k+1)) − J*(x(k)) ≤ −‖x(k)‖_Q
/// + α + β. Here L(N) ≠ 0 (K = 0, a = 0.5), so α needs its i = N term with K_f.
#[test]
fn optimal_cost_decrease_bound_holds_with_nonzero_l_n() {
    let design = Arc::new(RobustDesign::new(&spec(0.5, Some(DMatrix::zeros(2, 2)), 1.0)).unwrap());
    let cost = StageCost::OneNorm {
        q: DMatrix::identity(2, 2),
        r: DMatrix::identity(2, 2),
    };
    let b = mpc::convergence::convergence_bounds(&design, &cost).unwrap();
    assert!(b.guaranteed && b.beta_exact);
    // α by hand at the vertex w = (0.1, 0.1): Σ_{i=0}^{3} ‖0.5^i w‖₁ = 0.2 (1 + .5 + .25 + .125)
    assert!((b.alpha - 0.375).abs() < 1e-12, "{}", b.alpha);
    // β = max over X_F = box(1 − 0.0125) of ‖x‖₁ (κ = 0)
    assert!((b.beta - 2.0 * (1.0 - 0.0125)).abs() < 1e-6, "{}", b.beta);
    let mut ctl =
        RobustMpc::new(design.clone(), cost.clone(), ControllerOptions::default()).unwrap();
    let sampler = SetSampler::new(&design.disturbance, SampleMode::Vertices).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
    let mut x = DVector::from_vec(vec![1.9, -1.9]);
    let mut prev: Option<(f64, f64)> = None; // (J*, ‖x‖_Q) of the previous step
    for k in 0..60 {
        let plan = ctl
            .step(&x)
            .unwrap()
            .plan
            .unwrap_or_else(|| panic!("infeasible at {k}"));
        if let Some((j_prev, xq_prev)) = prev {
            assert!(
                plan.cost - j_prev <= -xq_prev + b.alpha + b.beta + 1e-6,
                "step {k}: (2.43) fails"
            );
        }
        prev = Some((plan.cost, x.lp_norm(1)));
        x = design.system.step(&x, &plan.u[0]) + sampler.sample(&mut rng);
    }
}

/// (2.14b) includes the second-order cones of Y(N): a terminal gain whose inputs leave
/// the cone is refused, and the implicit κ respects the cones.
#[test]
fn terminal_checks_include_cones() {
    use mpc::tightening::SocConstraint;
    let with_cone = |gain: Option<DMatrix<f64>>| {
        let mut s = spec(0.5, gain, 1.0);
        let mut sel = DMatrix::zeros(2, 4);
        sel[(0, 2)] = 1.0;
        sel[(1, 3)] = 1.0;
        s.constraints.socs.push(SocConstraint {
            selector: sel,
            radius: 0.9,
        });
        s
    };
    // K_f = −0.5 I: inputs up to ‖0.5 x‖₂ = 0.5·√2 ≈ 0.707 ≤ 0.9 — accepted
    assert!(RobustDesign::new(&with_cone(Some(DMatrix::identity(2, 2) * -0.5))).is_ok());
    // K_f = −0.9 I: ‖0.9 x‖₂ reaches 1.27 > 0.9 at the corners — refused
    match RobustDesign::new(&with_cone(Some(DMatrix::identity(2, 2) * -0.9))) {
        Err(MpcError::TerminalInadmissible(TerminalCheck::Cone { .. })) => {}
        other => panic!("expected a cone error, got {other:?}"),
    }
    // implicit κ: candidates stay feasible including the cone
    let design = Arc::new(RobustDesign::new(&with_cone(None)).unwrap());
    assert_candidates_feasible(&design, DVector::from_vec(vec![1.5, 1.5]), 30, 4);
}

#[test]
fn empty_sets_are_refused() {
    let mut s = spec(0.5, None, 1.0);
    s.disturbance = ConvexSet::Polytope(
        HPolytope::new(
            DMatrix::from_row_slice(2, 2, &[1.0, 0.0, -1.0, 0.0]),
            DVector::from_vec(vec![-1.0, -1.0]),
        )
        .unwrap(),
    );
    assert!(matches!(
        RobustDesign::new(&s),
        Err(MpcError::EmptyGivenSet(GivenSet::Disturbance))
    ));
    let mut s = spec(0.5, None, 1.0);
    s.constraints.polytope.q[0] = -5.0; // y1 <= -5 and y1 >= -2
    assert!(matches!(
        RobustDesign::new(&s),
        Err(MpcError::EmptyGivenSet(GivenSet::OutputConstraints))
    ));
}

/// A candidate that cannot be built (nominal MPC: the shifted terminal state may leave R,
/// so no terminal input exists) means "no fallback", not an aborted simulation.
#[test]
fn unavailable_candidate_does_not_abort_the_run() {
    let mut s = spec(1.2, None, 1.0);
    s.robust = false;
    let design = Arc::new(RobustDesign::new(&s).unwrap());
    let options = ControllerOptions {
        time_budget: Some(std::time::Duration::from_nanos(1)),
        ..Default::default()
    };
    let sampler = SetSampler::new(&design.disturbance, SampleMode::Vertices).unwrap();
    for seed in 0..5 {
        let cfg = mpc::simulate::SimConfig {
            x0: DVector::from_vec(vec![1.8, -1.8]),
            steps: 40,
            mode: SampleMode::Vertices,
            options,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let r = mpc::simulate::simulate_run(&design, &cost(), &cfg, &sampler, &mut rng);
        assert!(r.is_ok(), "seed {seed}: {r:?}");
    }
}
