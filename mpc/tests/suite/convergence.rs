//! Section 2.5.4 / Theorem 2.2: α, β, X_C and trajectories that enter X_C.

use crate::common;

use mpc::controller::ControllerOptions;
use mpc::convergence::{convergence_bounds, convergence_set_polytope, in_convergence_set};
use mpc::design::RobustDesign;
use mpc::sets::{SampleMode, SetSampler};
use mpc::simulate::{simulate_run, SimConfig};
use nalgebra::DVector;
use rand::SeedableRng;
use std::sync::Arc;

#[test]
fn alpha_beta_and_entry_into_xc() {
    let design = Arc::new(RobustDesign::new(&common::convergence_spec()).unwrap());
    let cost = common::convergence_cost();
    let b = convergence_bounds(&design, &cost).unwrap();
    // Hand computation with K = [-1, -1.5], L(1) = [[.5, .25], [-1, -.5]], L(2) = 0, at
    // the vertex w = (0.1, 0.1): |w|₁ = 0.2, |Kw|/100 = 0.0025, |L(1)w|₁ = 0.225,
    // |K L(1) w|/100 = 0.0015 → α = 0.429; β = 0 for the origin.
    assert!((b.alpha - 0.429).abs() < 1e-12, "{}", b.alpha);
    assert_eq!(b.beta, 0.0);
    let xc = convergence_set_polytope(&cost, &b).unwrap();
    assert_eq!(xc.num_inequalities(), 4);
    // Proposition 2.2: X_C ⊇ W
    assert!(xc.contains(&DVector::from_vec(vec![0.1, 0.1]), 1e-12));

    let sampler = SetSampler::new(&design.disturbance, SampleMode::Uniform).unwrap();
    for (i, x0) in [[-9.0, 0.0], [9.0, 0.0], [-6.0, 1.0], [6.0, -1.0]]
        .iter()
        .enumerate()
    {
        let cfg = SimConfig {
            x0: DVector::from_row_slice(x0),
            steps: 60,
            mode: SampleMode::Uniform,
            options: ControllerOptions::default(),
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(i as u64);
        let r = simulate_run(&design, &cost, &cfg, &sampler, &mut rng).unwrap();
        assert_eq!(r.infeasible_at, None);
        assert_eq!(r.true_violations, 0);
        let entry = r
            .steps
            .iter()
            .position(|s| in_convergence_set(&cost, &b, &DVector::from_vec(s.x.clone())));
        assert!(entry.is_some(), "trajectory from {x0:?} never entered X_C");
    }
}
