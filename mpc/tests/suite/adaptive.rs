//! Section 3.3.3 (Figs. 3-6, 3-7): adaptive MPC with error-set updates every 1000 of
//! 6000 steps, a white Gaussian disturbance with covariance
//! [[0.0156, −0.0115], [−0.0115, 0.0289]] (a 2-by-1 ellipse rotated by 30°), eight
//! bounding directions at 45° and the unit box as the initial estimate.
//!
//! The example's constraints are not restated; the double integrator with |position|
//! ≤ 1 cannot tolerate the stated initial estimate ‖w‖∞ ≤ 1 (its Y(2) would be empty),
//! so we keep |x1| ≤ 2 and |u| ≤ 5, for which Remark 2.6's δ_max exceeds 1 for the unit
//! box, as the thesis requires of its initial estimate.

use mpc::adaptive::{simulate_adaptive, AdaptiveConfig};
use mpc::bounds::VectorBound;
use mpc::cost::StageCost;
use mpc::design::{DesignSpec, RobustDesign};
use mpc::policy::PolicySpec;
use mpc::sets::{ConvexSet, HPolytope};
use mpc::system::LinearSystem;
use mpc::terminal::TerminalSpec;
use mpc::tightening::{OutputConstraints, TighteningMethod};
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;

fn setup() -> (DesignSpec, StageCost, VectorBound) {
    let e = DMatrix::from_row_slice(
        8,
        2,
        &[
            1., 0., -1., 0., 0., 1., 0., -1., 1., 1., 1., -1., -1., 1., -1., -1.,
        ],
    );
    let q0 = DVector::from_vec(vec![1., 1., 1., 1., 2., 2., 2., 2.]);
    let spec = DesignSpec {
        system: LinearSystem::new(
            DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0]),
            DMatrix::from_row_slice(2, 1, &[0.5, 1.0]),
            DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.0]),
            DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
        )
        .unwrap(),
        disturbance: ConvexSet::Polytope(HPolytope::new(e.clone(), q0.clone()).unwrap()),
        constraints: OutputConstraints::polytopic(
            HPolytope::symmetric_box(&DVector::from_vec(vec![2.0, 5.0])).unwrap(),
        ),
        horizon: 10,
        policy: PolicySpec::Nilpotent,
        terminal: TerminalSpec::Origin,
        tightening: TighteningMethod::Exact,
        robust: true,
    };
    let cost = StageCost::Quadratic {
        q: DMatrix::identity(2, 2) * 0.001,
        r: DMatrix::from_element(1, 1, 100.0),
    };
    (spec, cost, VectorBound::new(e, q0, 0.99).unwrap())
}

fn run(seed: u64) -> mpc::adaptive::AdaptiveRun {
    let (spec, cost, bound) = setup();
    let cov = DMatrix::from_row_slice(2, 2, &[0.0156, -0.0115, -0.0115, 0.0289]);
    let l = cov.cholesky().unwrap().l();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let config = AdaptiveConfig {
        steps: 6000,
        update_every: 1000,
    };
    simulate_adaptive(
        &spec,
        &cost,
        bound,
        &DVector::zeros(2),
        &config,
        move || &l * DVector::from_fn(2, |_, _| mpc::bounds::standard_normal(&mut rng)),
    )
    .unwrap()
}

#[test]
fn initial_estimate_is_tolerable() {
    let (spec, _, _) = setup();
    let d = RobustDesign::new(&spec).unwrap();
    assert!(d.delta_max >= 1.0, "δ_max {}", d.delta_max);
}

#[test]
fn updates_shrink_the_set_relax_the_constraints_and_stay_feasible() {
    let r = run(1);
    assert!(r.infeasible_at.is_none());
    assert_eq!(r.true_violations, 0);
    assert!(r.bounds.len() >= 3, "updates: {}", r.bounds.len());
    for w in r.bounds.windows(2) {
        assert!(
            w[1].1.iter().zip(w[0].1.iter()).all(|(n, p)| n <= p),
            "the set grew at step {}",
            w[1].0
        );
    }
    // every update relaxes Y(1); the first most
    for w in r.y1.windows(2) {
        assert!(w[1]
            .1
            .iter()
            .zip(w[0].1.iter())
            .all(|(n, p)| n >= &(p - 1e-12)));
    }
    let first = (&r.y1[1].1 - &r.y1[0].1).amax();
    let later =
        r.y1.windows(2)
            .skip(1)
            .map(|w| (&w[1].1 - &w[0].1).amax())
            .fold(0.0, f64::max);
    assert!(first > later, "first relaxation {first} vs later {later}");
    eprintln!(
        "q after updates: {:?}",
        r.bounds
            .iter()
            .map(|(k, q)| (k, q[0], q[2]))
            .collect::<Vec<_>>()
    );
}

/// With λ′ = 0.99 no run becomes infeasible (the thesis: 1000 of 1000).
#[test]
fn many_runs_stay_feasible() {
    let runs = std::env::var("ADAPTIVE_RUNS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(6);
    for seed in 0..runs {
        let r = run(100 + seed);
        assert!(
            r.infeasible_at.is_none(),
            "seed {seed}: infeasible at {:?}",
            r.infeasible_at
        );
        assert_eq!(r.true_violations, 0, "seed {seed}");
    }
}

/// The thesis's 1000 runs: `cargo test --release -p mpc --test suite adaptive:: -- --ignored`.
#[test]
#[ignore]
fn thousand_runs_stay_feasible() {
    use rayon::prelude::*;
    let infeasible = (0..1000u64)
        .into_par_iter()
        .filter(|s| run(10_000 + s).infeasible_at.is_some())
        .count();
    assert_eq!(infeasible, 0);
}
