//! Section 2.5.4 (Fig. 2-11): robust convergence into X_C and the dual-mode controller.
//!
//! The thesis's K_L places "both closed-loop poles at s = −0.1" on a discrete model.
//! Read as continuous-time poles mapped through the sampling time (z = e^{−0.1} ≈ 0.905,
//! A2 being the double integrator at dt = 1), the loop is so slow that its disturbance
//! response leaves the constraints: X_L is empty, which contradicts Fig. 2-11 (a test
//! below shows it). We therefore read the poles as discrete-time, z = −0.1 (both).
//! X_L is the maximal robust positively invariant set of A + B K_L within |x1| ≤ 10,
//! |x2| ≤ 1.2, |K_L x| ≤ 1 under W = {‖w‖∞ ≤ 0.1}.

use mpc::controller::{ControllerOptions, RobustMpc};
use mpc::convergence::convergence_bounds;
use mpc::cost::StageCost;
use mpc::design::{DesignSpec, RobustDesign};
use mpc::dual_mode::{DualMode, Mode};
use mpc::feasible::feasible_sets;
use mpc::invariant::mroa;
use mpc::policy::{place_poles, PolicySpec};
use mpc::sets::{ConvexSet, HPolytope, SampleMode, SetSampler};
use mpc::system::LinearSystem;
use mpc::terminal::TerminalSpec;
use mpc::tightening::{OutputConstraints, TighteningMethod};
use mpc::MpcError;
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use std::sync::Arc;

fn spec() -> DesignSpec {
    DesignSpec {
        system: LinearSystem::new(
            DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0]),
            DMatrix::from_row_slice(2, 1, &[0.5, 1.0]),
            DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]),
            DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.0]),
        )
        .unwrap(),
        disturbance: ConvexSet::symmetric_box(DVector::from_element(2, 0.1)),
        constraints: OutputConstraints::polytopic(
            HPolytope::symmetric_box(&DVector::from_vec(vec![10.0, 1.2, 1.0])).unwrap(),
        ),
        horizon: 15,
        policy: PolicySpec::Nilpotent,
        terminal: TerminalSpec::Origin,
        tightening: TighteningMethod::Exact,
        robust: true,
    }
}

#[test]
fn dual_mode_reaches_x_l_and_stays_section_2_5_4() {
    let spec = spec();
    let sys = &spec.system;
    let z = -0.1;
    let k_l = place_poles(&sys.a, &sys.b, &[z, z]).unwrap();
    let acl = &sys.a + &sys.b * &k_l;
    assert!((acl.trace() - 2.0 * z).abs() < 1e-12 && (acl.determinant() - z * z).abs() < 1e-12);
    let y = spec.constraints.polytope.clone();
    let x_l = mroa(
        &sys.a,
        &sys.b,
        &sys.c,
        &sys.d,
        &k_l,
        &y,
        &spec.disturbance,
        500,
    )
    .unwrap();
    let design = Arc::new(RobustDesign::new(&spec).unwrap());
    let cost = StageCost::OneNorm {
        q: DMatrix::identity(2, 2),
        r: DMatrix::from_element(1, 1, 0.01),
    };
    // X_C ⊆ X_L: the diamond ‖x‖₁ ≤ α + β has its vertices in X_L
    let b = convergence_bounds(&design, &cost).unwrap();
    let r = b.alpha + b.beta;
    for v in [[r, 0.0], [-r, 0.0], [0.0, r], [0.0, -r]] {
        assert!(
            x_l.set.contains(&DVector::from_vec(v.to_vec()), 1e-9),
            "X_C vertex {v:?} outside X_L"
        );
    }
    // start points spread over X_feas: its vertices pulled 5 % towards the origin, and the
    // four of Fig. 2-11
    let xf = feasible_sets(&design).unwrap().x_feas;
    let mut starts: Vec<DVector<f64>> = xf
        .vertices_2d()
        .unwrap()
        .into_iter()
        .map(|v| v * 0.95)
        .collect();
    for s in [[-9.0, 0.0], [9.0, 0.0], [-6.0, 1.0], [6.0, -1.0]] {
        starts.push(DVector::from_vec(s.to_vec()));
    }
    assert!(starts.len() >= 8);
    let sampler = SetSampler::new(&spec.disturbance, SampleMode::Uniform).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    for x0 in &starts {
        let mut ctl = DualMode {
            mpc: RobustMpc::new(design.clone(), cost.clone(), ControllerOptions::default())
                .unwrap(),
            k_l: k_l.clone(),
            x_l: x_l.set.clone(),
        };
        let mut x = x0.clone();
        let mut entered: Option<usize> = None;
        for k in 0..120 {
            let (u, mode) = ctl.step(&x).unwrap();
            let u = u.unwrap_or_else(|| panic!("MPC infeasible from {x0} at step {k}"));
            let yk = &sys.c * &x + &sys.d * &u;
            assert!(
                y.contains(&yk, 1e-6),
                "constraint violated from {x0} at step {k}"
            );
            if mode == Mode::Linear {
                entered.get_or_insert(k);
            } else {
                assert!(entered.is_none(), "from {x0}: left X_L at step {k}");
            }
            x = sys.step(&x, &u) + sampler.sample(&mut rng);
        }
        assert!(entered.is_some(), "from {x0}: never reached X_L");
    }
}

/// The other reading of "s = −0.1": z = e^{−0.1} leaves no robust positively invariant
/// set within the constraints, reported as an empty set (not a hang or a panic).
#[test]
fn continuous_time_reading_of_the_poles_gives_an_empty_x_l() {
    let spec = spec();
    let sys = &spec.system;
    let z = (-0.1f64).exp();
    let k = place_poles(&sys.a, &sys.b, &[z, z]).unwrap();
    let err = mroa(
        &sys.a,
        &sys.b,
        &sys.c,
        &sys.d,
        &k,
        &spec.constraints.polytope,
        &spec.disturbance,
        500,
    )
    .unwrap_err();
    // the iteration or the redundancy removal inside it finds the set empty
    assert!(
        matches!(&err, MpcError::Set(s) if s.is_empty_set()),
        "{err:?}"
    );
}
