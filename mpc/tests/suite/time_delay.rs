//! Section 3.2.6 (Figs. 3-4, 3-5): the Section 2.5.1 double integrator with a 0.4 s
//! measurement delay (T = 1 s), cost 5x₁² + x₂² + u². Ignoring the delay (Algorithm 2.1
//! on the delayed measurement) loses feasibility; Algorithm 3.2 (propagate over the
//! delay, tighten for the residual) stays feasible and within the true constraints.
//!
//! The thesis says the parameters are those of Section 2.5.1, a disturbance force of up
//! to 30 % of the control. With it, Algorithm 3.2's exact tightening leaves no feasible
//! design (the 2.5.1 design keeps only 0.1 of the input bound at Y(N), and the delay's
//! residual needs more). Fig. 3-5's axes (±0.2 × ±0.25) also fit a smaller set than the
//! 30 % one (±0.27 × ±0.3). We use 20 %: the compensated set is then ±0.18 × ±0.2.
//! Measured over 8 seeds of 500 steps: ignoring the delay, 7 runs become infeasible
//! (between steps 84 and 397); at 15 %, 1 of 8 does, at step 391, near the thesis's
//! "about 400". Algorithm 3.2 never does.

use mpc::controller::{ControllerOptions, RobustMpc};
use mpc::cost::StageCost;
use mpc::design::{DesignSpec, RobustDesign};
use mpc::output_feedback::tightened_for_estimation;
use mpc::policy::PolicySpec;
use mpc::sets::{ConvexSet, HPolytope, SampleMode, SetSampler};
use mpc::system::LinearSystem;
use mpc::terminal::TerminalSpec;
use mpc::tightening::{OutputConstraints, TighteningMethod};
use mpc::time_delay::{simulate_delay, DelayHandling, DelayModel};
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use std::sync::Arc;

struct Case {
    model: DelayModel,
    wc: ConvexSet,
    n: ConvexSet,
    y: OutputConstraints,
    c: DMatrix<f64>,
    d: DMatrix<f64>,
}

fn case() -> Case {
    let ac = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
    let bc = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
    Case {
        model: DelayModel::new(&ac, &bc, &bc, 1.0, 0.4).unwrap(),
        // a force held over the step: 20 % of the control (see the module docs)
        wc: ConvexSet::symmetric_box(DVector::from_element(1, 0.2)),
        // perfect (but delayed) state information
        n: ConvexSet::Point(DVector::zeros(2)),
        y: OutputConstraints::polytopic(
            HPolytope::symmetric_box(&DVector::from_element(3, 1.0)).unwrap(),
        ),
        c: DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]),
        d: DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.0]),
    }
}

fn controller(k: &Case, handling: DelayHandling) -> RobustMpc {
    let sys = LinearSystem::new(
        k.model.a.clone(),
        k.model.b.clone(),
        k.c.clone(),
        k.d.clone(),
    )
    .unwrap();
    let (w, y) = match handling {
        DelayHandling::Ignore => (k.model.disturbance(&k.wc).unwrap(), k.y.clone()),
        DelayHandling::Compensate => {
            let e = k.model.error_set(&k.wc, &k.n).unwrap();
            (
                k.model.prediction_error_correlated(&k.wc, &k.n).unwrap(),
                tightened_for_estimation(&k.y, &k.c, &e).unwrap(),
            )
        }
    };
    let design = RobustDesign::new(&DesignSpec {
        system: sys,
        disturbance: w,
        constraints: y,
        horizon: 10,
        policy: PolicySpec::Nilpotent,
        terminal: TerminalSpec::Origin,
        tightening: TighteningMethod::Exact,
        robust: true,
    })
    .unwrap();
    let cost = StageCost::Quadratic {
        q: DMatrix::from_diagonal(&DVector::from_vec(vec![5.0, 1.0])),
        r: DMatrix::identity(1, 1),
    };
    RobustMpc::new(Arc::new(design), cost, ControllerOptions::default()).unwrap()
}

#[test]
fn the_discrete_model_is_section_2_5_1() {
    let k = case();
    let (a, b) = mpc::system::double_integrator(1.0);
    assert!((&k.model.a - a).amax() < 1e-12 && (&k.model.b - &b).amax() < 1e-12);
    assert!((&k.model.g_t - b).amax() < 1e-12, "W = B·[−0.3, 0.3]");
    assert!(DelayModel::new(&k.model.ac, &k.model.bc, &k.model.ec, 1.0, 1.0).is_err());
}

#[test]
fn ignoring_the_delay_fails_and_algorithm_3_2_holds() {
    let k = case();
    let wc = SetSampler::new(&k.wc, SampleMode::Uniform).unwrap();
    let n = SetSampler::new(&k.n, SampleMode::Uniform).unwrap();
    let corr = k.model.prediction_error_correlated(&k.wc, &k.n).unwrap();
    let (mut failed, mut fail_steps) = (0, Vec::new());
    let runs = std::env::var("DELAY_RUNS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(8);
    for seed in 0..runs {
        let x0 = DVector::zeros(2);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut ignore = controller(&k, DelayHandling::Ignore);
        let r = simulate_delay(
            &mut ignore,
            &k.model,
            DelayHandling::Ignore,
            &k.y,
            &x0,
            500,
            &wc,
            &n,
            &mut rng,
        )
        .unwrap();
        if let Some(s) = r.infeasible_at {
            failed += 1;
            fail_steps.push(s);
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut comp = controller(&k, DelayHandling::Compensate);
        let r = simulate_delay(
            &mut comp,
            &k.model,
            DelayHandling::Compensate,
            &k.y,
            &x0,
            500,
            &wc,
            &n,
            &mut rng,
        )
        .unwrap();
        assert!(
            r.infeasible_at.is_none(),
            "Algorithm 3.2 infeasible at {:?} (seed {seed})",
            r.infeasible_at
        );
        assert_eq!(r.true_violations, 0, "seed {seed}");
        for p in r.prediction_errors.iter().step_by(25) {
            assert!(
                corr.contains(p, 1e-9).unwrap(),
                "prediction error {p} outside its set"
            );
        }
    }
    eprintln!(
        "ignoring the delay: {failed} of {runs} runs became infeasible, at steps {fail_steps:?}"
    );
    assert!(
        failed > 0,
        "ignoring a 40 % delay should lose feasibility in some of {runs} runs of 500 steps"
    );
}
