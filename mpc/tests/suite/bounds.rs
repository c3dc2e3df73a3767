//! Section 3.A (Figs. 3-8, 3-10): the bound function G_NM(z, λ) for σ ∈ [1, 3],
//! N = M = 100, and its calibration by simulation; the vector bound's monotone update
//! (3.33).

use mpc::bounds::{BoundFunction, VectorBound};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};

#[test]
fn g_nm_is_monotone_and_levels_off_at_3_sigma() {
    let f = BoundFunction::new(100, 100, 1.0, 3.0).unwrap();
    let zs: Vec<f64> = (0..=18).map(|i| 1.0 + 0.5 * i as f64).collect();
    for lambda in [0.66, 0.95, 0.99] {
        let g: Vec<f64> = zs.iter().map(|&z| f.g(z, lambda).unwrap()).collect();
        assert!(
            g.windows(2).all(|w| w[1] >= w[0] - 1e-9),
            "λ = {lambda}: {g:?}"
        );
    }
    for &z in &zs {
        let (a, b, c) = (
            f.g(z, 0.66).unwrap(),
            f.g(z, 0.95).unwrap(),
            f.g(z, 0.99).unwrap(),
        );
        assert!(a < b && b < c, "z = {z}");
    }
    // λ = 0.95 levels off near 3σ_min at low z and near 3σ_max at high z (Fig. 3-8)
    let low = f.g(1.0, 0.95).unwrap();
    let high = f.g(20.0, 0.95).unwrap();
    assert!((3.0..3.7).contains(&low), "low end {low}");
    assert!((9.0..10.2).contains(&high), "high end {high}");
    assert!((f.g(30.0, 0.95).unwrap() - high).abs() < 0.3 * high / 9.0);
    // F_{Y|Z} is a CDF in y
    assert!(f.cdf(-50.0, 5.0) < 1e-12 && (f.cdf(100.0, 5.0) - 1.0).abs() < 1e-12);
}

/// Fig. 3-10's point: over many trials (σ drawn from its prior), the fraction whose next
/// M-sample maximum exceeds G(z, λ) is 1 − λ, within sampling error.
#[test]
fn g_nm_is_calibrated() {
    let f = BoundFunction::new(100, 100, 1.0, 3.0).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(10);
    let trials = 2000;
    for lambda in [0.8, 0.95] {
        let mut exceed = 0;
        for _ in 0..trials {
            let s = rng.gen_range(1.0..3.0);
            let z = (0..100)
                .map(|_| s * mpc::bounds::standard_normal(&mut rng))
                .fold(f64::NEG_INFINITY, f64::max);
            let y = (0..100)
                .map(|_| s * mpc::bounds::standard_normal(&mut rng))
                .fold(f64::NEG_INFINITY, f64::max);
            if y > f.g(z, lambda).unwrap() {
                exceed += 1;
            }
        }
        let rate = exceed as f64 / trials as f64;
        let sd = ((1.0 - lambda) * lambda / trials as f64).sqrt();
        eprintln!(
            "λ = {lambda}: exceeded in {rate:.4} of trials (expected {:.4} ± {:.4})",
            1.0 - lambda,
            3.0 * sd
        );
        assert!(
            (rate - (1.0 - lambda)).abs() <= 3.5 * sd,
            "λ = {lambda}: rate {rate}"
        );
    }
}

#[test]
fn vector_bound_only_shrinks() {
    // eight directions at 45°, the unit box as the prior (Section 3.3.3)
    let e = DMatrix::from_row_slice(
        8,
        2,
        &[
            1., 0., -1., 0., 0., 1., 0., -1., 1., 1., 1., -1., -1., 1., -1., -1.,
        ],
    );
    let q0 = DVector::from_vec(vec![1., 1., 1., 1., 2., 2., 2., 2.]);
    let mut b = VectorBound::new(e, q0.clone(), 0.99).unwrap();
    assert!((b.lambda() - (1.0 - 0.01 / 8.0)).abs() < 1e-15);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut samples = Vec::new();
    let mut prev = q0;
    for round in 0..5 {
        for _ in 0..1000 {
            samples.push(DVector::from_vec(vec![
                0.15 * mpc::bounds::standard_normal(&mut rng),
                0.08 * mpc::bounds::standard_normal(&mut rng),
            ]));
        }
        b.update(&samples, 6000 - samples.len()).unwrap();
        assert!(
            b.q.iter().zip(prev.iter()).all(|(n, p)| n <= p),
            "round {round}: grew"
        );
        let set = b.set().unwrap();
        let old = mpc::sets::HPolytope::new(b.directions.clone(), prev.clone()).unwrap();
        assert!(old.contains_polytope(&set, 1e-12).unwrap());
        prev = b.q.clone();
    }
    // it closes in on the samples but still covers them
    assert!(b.q[0] < 1.0 && b.q[0] > samples.iter().map(|w| w[0]).fold(0.0, f64::max));
    assert!(VectorBound::new(
        DMatrix::identity(2, 2),
        DVector::from_vec(vec![1.0, 1.0]),
        1.0
    )
    .is_err());
}
