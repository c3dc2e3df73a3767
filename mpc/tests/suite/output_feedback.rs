//! Section 3.2.4: the Section 2.5.1 double integrator with position measurements within
//! ±0.01 and a four-measurement finite-memory estimator (Algorithm 3.1).
//!
//! The disturbance level of this example is not stated. Section 2.5.1's W = {B z :
//! |z| ≤ 0.3} cannot be meant: W alone then spans ±0.3 in velocity, beyond Fig. 3-2(b)'s
//! whole (3.7) set (±0.2 × ±0.25), and the output-feedback design has no feasible set.
//! |z| ≤ 0.05 (5 % of the control authority) reproduces both panels: E's box is ±0.039 ×
//! ±0.083 (Fig. 3-2(a): about ±0.04 × ±0.1) and (3.7)'s is ±0.18 × ±0.22. Sampled
//! estimation errors lie in E (3.19); sampled prediction errors lie in the correlated
//! set (3.20), which is several times smaller than the independent bound (3.7) (Fig.
//! 3-2); robust feasibility and the true constraints hold over a Monte Carlo run.

use mpc::controller::{ControllerOptions, RobustMpc};
use mpc::cost::StageCost;
use mpc::design::{DesignSpec, RobustDesign};
use mpc::error::StructureDefect;
use mpc::output_feedback::{
    box_half_widths, simulate_output_feedback, tightened_for_estimation, FiniteMemoryEstimator,
};
use mpc::policy::PolicySpec;
use mpc::sets::{ConvexSet, HPolytope, SampleMode, SetSampler};
use mpc::system::LinearSystem;
use mpc::terminal::TerminalSpec;
use mpc::tightening::{OutputConstraints, TighteningMethod};
use mpc::MpcError;
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use std::sync::Arc;

struct Setup {
    system: LinearSystem,
    w: ConvexSet,
    v: ConvexSet,
    f: DMatrix<f64>,
    y: OutputConstraints,
    est: FiniteMemoryEstimator,
}

fn setup() -> Setup {
    let system = LinearSystem::new(
        DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0]),
        DMatrix::from_row_slice(2, 1, &[0.5, 1.0]),
        DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]),
        DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.0]),
    )
    .unwrap();
    // W = {B z : |z| ≤ 0.05} (see the module docs)
    let w = ConvexSet::image(
        system.b.clone(),
        ConvexSet::symmetric_box(DVector::from_element(1, 0.05)),
    )
    .unwrap();
    let v = ConvexSet::symmetric_box(DVector::from_element(1, 0.01));
    let f = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
    let est = FiniteMemoryEstimator::new(&system.a, &system.b, &f, 4).unwrap();
    let y = OutputConstraints::polytopic(
        HPolytope::symmetric_box(&DVector::from_element(3, 1.0)).unwrap(),
    );
    Setup {
        system,
        w,
        v,
        f,
        y,
        est,
    }
}

/// (3.18) holds exactly for the estimator's matrices: e = G v + H w on a random run.
#[test]
fn estimation_error_identity_3_18() {
    let s = setup();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let ws = SetSampler::new(&s.w, SampleMode::Uniform).unwrap();
    let vs = SetSampler::new(&s.v, SampleMode::Uniform).unwrap();
    let mut x = DVector::from_vec(vec![0.3, -0.1]);
    let (mut zs, mut us, mut vv, mut wv) = (vec![], vec![], vec![], vec![]);
    for i in 0..4 {
        let v = vs.sample(&mut rng);
        zs.push(&s.f * &x + &v);
        vv.push(v);
        if i < 3 {
            let u = DVector::from_vec(vec![0.2 * i as f64 - 0.1]);
            let w = ws.sample(&mut rng);
            x = s.system.step(&x, &u) + &w;
            us.push(u);
            wv.push(w);
        }
    }
    let xhat = s.est.estimate(&zs, &us).unwrap();
    let vst = DVector::from_iterator(4, vv.iter().flat_map(|v| v.iter().copied()));
    let wst = DVector::from_iterator(6, wv.iter().flat_map(|w| w.iter().copied()));
    let e = &s.est.g * vst + &s.est.h * wst;
    assert!(((&xhat - &x) - e).amax() < 1e-10);
}

fn design(s: &Setup, correlated: bool) -> mpc::Result<RobustDesign> {
    let e = s.est.error_set(&s.v, &s.w)?;
    let wt = if correlated {
        s.est.prediction_error_correlated(&s.v, &s.w)?
    } else {
        s.est.prediction_error_simple(&s.v, &s.w)?
    };
    RobustDesign::new(&DesignSpec {
        system: s.system.clone(),
        disturbance: wt,
        constraints: tightened_for_estimation(&s.y, &s.system.c, &e)?,
        horizon: 10,
        policy: PolicySpec::Nilpotent,
        terminal: TerminalSpec::Origin,
        tightening: TighteningMethod::Exact,
        robust: true,
    })
}

#[test]
fn errors_lie_in_their_sets_and_robust_feasibility_holds() {
    let s = setup();
    let e_set = s.est.error_set(&s.v, &s.w).unwrap();
    let simple = s.est.prediction_error_simple(&s.v, &s.w).unwrap();
    let corr = s.est.prediction_error_correlated(&s.v, &s.w).unwrap();
    let (bs, bc) = (
        box_half_widths(&simple).unwrap(),
        box_half_widths(&corr).unwrap(),
    );
    let be = box_half_widths(&e_set).unwrap();
    // Fig. 3-2: E about ±0.04 × ±0.1, (3.7) about ±0.2 × ±0.25
    assert!(
        (0.03..0.05).contains(&be[0]) && (0.07..0.11).contains(&be[1]),
        "E box {be}"
    );
    assert!(
        (0.15..0.22).contains(&bs[0]) && (0.18..0.26).contains(&bs[1]),
        "(3.7) box {bs}"
    );
    let ratio = (bs[0] * bs[1]) / (bc[0] * bc[1]);
    eprintln!(
        "E box {:?}; (3.7) box {:?}; (3.20) box {:?}; area ratio {ratio:.2}",
        box_half_widths(&e_set).unwrap().as_slice(),
        bs.as_slice(),
        bc.as_slice()
    );
    assert!(
        ratio >= 3.0,
        "(3.20) should be several times smaller than (3.7): ratio {ratio}"
    );
    // (3.20) ⊆ (3.7) along many directions
    for i in 0..16 {
        let th = i as f64 * std::f64::consts::PI / 8.0;
        let d = DVector::from_vec(vec![th.cos(), th.sin()]);
        assert!(corr.support(&d).unwrap() <= simple.support(&d).unwrap() + 1e-9);
    }
    let design = Arc::new(design(&s, true).unwrap());
    let cost = StageCost::Quadratic {
        q: DMatrix::identity(2, 2) * 0.001,
        r: DMatrix::from_element(1, 1, 100.0),
    };
    let ws = SetSampler::new(&s.w, SampleMode::Uniform).unwrap();
    let vs = SetSampler::new(&s.v, SampleMode::Uniform).unwrap();
    let mut checked = 0;
    for run in 0..12 {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(100 + run);
        let mut ctl =
            RobustMpc::new(design.clone(), cost.clone(), ControllerOptions::default()).unwrap();
        let r = simulate_output_feedback(
            &mut ctl,
            &s.est,
            &s.f,
            &s.y,
            &DVector::zeros(2),
            120,
            &ws,
            &vs,
            &mut rng,
        )
        .unwrap();
        assert!(
            r.infeasible_at.is_none(),
            "run {run} infeasible at {:?}",
            r.infeasible_at
        );
        assert_eq!(r.true_violations, 0, "run {run}");
        // membership is an exact conic test: check a subset of the samples
        for e in r.estimation_errors.iter().step_by(10) {
            assert!(
                e_set.contains(e, 1e-9).unwrap(),
                "estimation error {e} outside E"
            );
        }
        for p in r.prediction_errors.iter().step_by(10) {
            assert!(
                corr.contains(p, 1e-9).unwrap(),
                "prediction error {p} outside (3.20)"
            );
            checked += 1;
        }
    }
    assert!(checked > 100);
}

/// With the independent bound (3.7) the design is much more conservative: its δ_max is
/// smaller than with (3.20).
#[test]
fn the_simple_bound_is_more_conservative() {
    let s = setup();
    let corr = design(&s, true).unwrap();
    match design(&s, false) {
        Ok(simple) => assert!(
            simple.delta_max < corr.delta_max,
            "{} vs {}",
            simple.delta_max,
            corr.delta_max
        ),
        Err(e) => eprintln!("(3.7) leaves no feasible design: {e}"),
    }
}

#[test]
fn unobservable_measurements_are_refused() {
    let s = setup();
    // velocity alone does not determine position
    let f = DMatrix::from_row_slice(1, 2, &[0.0, 1.0]);
    let err = FiniteMemoryEstimator::new(&s.system.a, &s.system.b, &f, 4).unwrap_err();
    assert!(
        matches!(
            err,
            MpcError::Structure(StructureDefect::Unobservable {
                measurements: 4,
                ..
            })
        ),
        "{err:?}"
    );
}
