//! Analytical performance prediction (thesis Ch. 5) checked against independent
//! computations: brute-force vertex enumeration for W_max (5.26), the engine's own
//! tightening and δ_max, the Riccati recursion for K_L, a Cholesky form of (5.30), Monte
//! Carlo of the linear loop for G(K), and closed-loop simulation of robust MPC for the
//! prediction itself (Section 5.6).

use mpc::design::RobustDesign;
use mpc::performance::{simulated_rms, PredictionSpec, Predictor, Region};
use mpc::sets::HPolytope;
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};

/// Section 5.6: A1 (neutrally stable) or A2 (unstable), B = [0.5, 1]ᵀ, y = (x1, x2, 0.5u),
/// ‖y‖∞ ≤ 1, E = diag(0.5, 1), Q = I, R = 100, N = 6, r = 4; `position` picks the
/// metric z = x1 (else z = u).
fn section_5_6(a2: bool, position: bool) -> PredictionSpec {
    let a = if a2 {
        DMatrix::from_row_slice(2, 2, &[0.9, 0.6, 0.2, 0.5])
    } else {
        DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0])
    };
    let (f, g) = if position {
        (
            DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
            DMatrix::zeros(1, 1),
        )
    } else {
        (DMatrix::zeros(1, 2), DMatrix::identity(1, 1))
    };
    PredictionSpec {
        a,
        b: DMatrix::from_row_slice(2, 1, &[0.5, 1.0]),
        c: DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]),
        d: DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 0.5]),
        e: DMatrix::from_diagonal(&DVector::from_vec(vec![0.5, 1.0])),
        f,
        g,
        constraints: HPolytope::symmetric_box(&DVector::from_element(3, 1.0)).unwrap(),
        q: DMatrix::identity(2, 2),
        r: DMatrix::from_element(1, 1, 100.0),
        horizon: 6,
        power: 4.0,
        sigma: 3.0,
        estimation: None,
    }
}

/// (5.26) as written (all 2^(N·N_w) vertex combinations) equals the support-function
/// form, which is linear in N; and both equal the engine's δ_max (Remark 2.6).
#[test]
fn w_max_support_form_equals_vertex_enumeration_and_delta_max() {
    for a2 in [false, true] {
        for n in [2, 4, 6] {
            let mut spec = section_5_6(a2, false);
            spec.horizon = n;
            let p = Predictor::new(&spec).unwrap();
            let brute = p.w_max_by_enumeration().unwrap();
            assert!(
                (p.w_max - brute).abs() <= 1e-12 * brute,
                "A{} N={n}: {} vs {brute}",
                1 + a2 as u8,
                p.w_max
            );
            // δ_max scales the design's W = E·B∞(0.01)
            let design =
                RobustDesign::new(&mpc::performance::design_spec(&spec, 0.01).unwrap()).unwrap();
            let dmax = 0.01 * design.delta_max;
            assert!(
                (p.w_max - dmax).abs() <= 1e-6 * dmax,
                "δ_max {dmax} vs {}",
                p.w_max
            );
        }
    }
    // Fig. 5-2's axes end at the limits of feasibility: about 0.5 (A1) and 0.6 (A2)
    let w1 = Predictor::new(&section_5_6(false, false)).unwrap().w_max;
    let w2 = Predictor::new(&section_5_6(true, false)).unwrap().w_max;
    assert!(
        (0.4..0.6).contains(&w1) && (0.5..0.75).contains(&w2),
        "{w1} {w2}"
    );
}

/// q_n(j; W_p) of (5.9) equals the engine's tightened sets Y(j) for W = E·B∞(W_p).
#[test]
fn tightened_limits_match_the_engine() {
    let spec = section_5_6(true, false);
    let p = Predictor::new(&spec).unwrap();
    let wp = 0.3;
    let design = RobustDesign::new(&mpc::performance::design_spec(&spec, wp).unwrap()).unwrap();
    for j in 0..=spec.horizon {
        for n in 0..spec.constraints.p.nrows() {
            let ours = p.tightened_limit(n, j, wp);
            let engine = design.outputs.offsets[j][n];
            assert!(
                (ours - engine).abs() < 1e-9,
                "row {n} step {j}: {ours} vs {engine}"
            );
        }
    }
}

/// K_L from the exact equality-constrained solution equals the Riccati recursion
/// (5.16)–(5.19) with a large terminal weight standing for ∞.
#[test]
fn k_l_equals_the_riccati_recursion() {
    for a2 in [false, true] {
        let spec = section_5_6(a2, false);
        let p = Predictor::new(&spec).unwrap();
        let riccati =
            mpc::policy::finite_horizon_lqr(&spec.a, &spec.b, &spec.q, &spec.r, spec.horizon + 1)
                .unwrap();
        let diff = (&p.k_l - &riccati[0]).amax();
        assert!(
            diff < 1e-6 * (1.0 + riccati[0].amax()),
            "{} vs {}",
            p.k_l,
            riccati[0]
        );
        // H(0) = C + D K_L
        assert!((&p.h[0] - (&spec.c + &spec.d * &p.k_l)).amax() < 1e-12);
    }
}

/// G(K) of (5.13)–(5.15) against a long Monte Carlo run of the linear loop with w
/// uniform on the unit box.
#[test]
fn gain_matches_monte_carlo_of_the_linear_loop() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    for (a2, position) in [(false, false), (false, true), (true, false), (true, true)] {
        let spec = section_5_6(a2, position);
        let p = Predictor::new(&spec).unwrap();
        for (k, g) in [(&p.k_l, p.g_kl), (&p.k_h, p.g_kh)] {
            let acl = &spec.a + &spec.b * k;
            let cz = &spec.f + &spec.g * k;
            let mut x = DVector::zeros(2);
            let (mut sum, steps) = (0.0, 200_000);
            for i in 0..steps + 100 {
                let w = DVector::from_fn(2, |_, _| rng.gen_range(-1.0..=1.0));
                x = &acl * &x + &spec.e * w;
                if i >= 100 {
                    sum += (&cz * &x).norm_squared();
                }
            }
            let mc = (sum / steps as f64).sqrt();
            assert!(
                (mc - g).abs() <= 0.02 * g,
                "A{} pos={position}: G {g} vs MC {mc}",
                1 + a2 as u8
            );
        }
    }
}

/// (5.30) as the thesis writes it, with a Cholesky factor `YᵀY = X⁻¹`, equals ours.
#[test]
fn w_c_matches_the_cholesky_form() {
    let spec = section_5_6(false, false);
    let p = Predictor::new(&spec).unwrap();
    let acl = &spec.a + &spec.b * &p.k_l;
    let x = mpc::performance::dlyap(&acl, &(&spec.e * spec.e.transpose() / 3.0)).unwrap();
    let y = x
        .clone()
        .try_inverse()
        .unwrap()
        .cholesky()
        .unwrap()
        .l()
        .transpose(); // YᵀY = X⁻¹
    let yinv_t = y.try_inverse().unwrap().transpose();
    for wp in [0.0, 0.1, 0.3, 0.45] {
        let mut w = f64::INFINITY;
        for n in 0..3 {
            let pn = spec.constraints.p.row(n).transpose();
            for j in 0..=spec.horizon {
                let d = 3.0 * (&yinv_t * p.h[j].transpose() * &pn).norm();
                if d > 0.0 {
                    w = w.min(p.tightened_limit(n, j, wp) / d);
                }
            }
        }
        assert!(
            (w - p.w_c(wp)).abs() < 1e-9 * w.max(1.0),
            "wp {wp}: {w} vs {}",
            p.w_c(wp)
        );
    }
    // W_C shrinks as the constraints are tightened and vanishes at W_max
    assert!(p.w_c(0.1) > p.w_c(0.3));
    assert!(p.w_c(p.w_max) < 1e-9);
}

#[test]
fn regions_follow_algorithm_5_2() {
    let p = Predictor::new(&section_5_6(false, false)).unwrap();
    assert_eq!(p.predict(0.3, 0.2).region, Region::NotRobust);
    assert_eq!(p.predict(0.1, p.w_max * 1.01).region, Region::Infeasible);
    let wp = 0.4;
    let wc = p.w_c(wp);
    assert!(
        wc < wp,
        "a transition region exists at W_p = {wp}: W_C = {wc}"
    );
    let low = p.predict(0.5 * wc, wp);
    assert_eq!(low.region, Region::Unconstrained);
    assert!((low.rms - p.g_kl * 0.5 * wc).abs() < 1e-12);
    let mid = p.predict(0.5 * (wc + wp), wp);
    assert_eq!(mid.region, Region::Transition);
    assert!(mid.lambda > 0.0 && mid.lambda < 1.0);
    // continuous at the edge of the unconstrained region
    let edge_c = p.predict(wc * (1.0 + 1e-9), wp);
    assert!((edge_c.rms - p.g_kl * wc).abs() < 1e-6 * p.g_kl * wc);
    // at the limit of feasibility the MPC acts as the nilpotent candidate (λ = 1)
    let edge = p.predict(0.2, p.w_max);
    assert!((edge.lambda - 1.0).abs() < 1e-9);
    assert!((edge.rms - p.g_kh * 0.2).abs() < 1e-9);
}

/// Prediction vs closed-loop simulation of robust MPC (Section 5.6, 1000 steps): within
/// 15 % in the unconstrained region and at the feasibility limit, for both systems and
/// both metrics; position RMS falls as W_p grows at high W_a (Section 5.6.1).
#[test]
fn prediction_matches_simulation_in_the_unconstrained_region_and_at_the_limit() {
    for a2 in [false, true] {
        for position in [false, true] {
            let spec = section_5_6(a2, position);
            let p = Predictor::new(&spec).unwrap();
            let wp_lo = 0.5 * p.w_max;
            let wa = 0.5 * p.w_c(wp_lo);
            let pred = p.predict(wa, wp_lo);
            assert_eq!(pred.region, Region::Unconstrained);
            let sim = simulated_rms(&spec, wa, wp_lo, 1000, 50, 11).unwrap();
            let err = (sim - pred.rms).abs() / pred.rms;
            eprintln!(
                "A{} pos={position}: W_max {:.4}, W_C({wp_lo:.4}) {:.4}; unconstrained W_a {wa:.4}: predicted {:.5} simulated {sim:.5} ({:+.1} %)",
                1 + a2 as u8, p.w_max, p.w_c(wp_lo), pred.rms, 100.0 * (sim - pred.rms) / pred.rms
            );
            assert!(
                err <= 0.15,
                "A{} pos={position} unconstrained: predicted {} simulated {sim}",
                1 + a2 as u8,
                pred.rms
            );
            // at the limit of feasibility, with W_a = W_p
            let wp = 0.999 * p.w_max;
            let wa = wp;
            let pred = p.predict(wa, wp);
            let sim = simulated_rms(&spec, wa, wp, 1000, 50, 12).unwrap();
            let err = (sim - pred.rms).abs() / pred.rms;
            eprintln!(
                "A{} pos={position}: limit W_a = W_p = {wp:.4}: predicted {:.5} simulated {sim:.5} ({:+.1} %)",
                1 + a2 as u8, pred.rms, 100.0 * (sim - pred.rms) / pred.rms
            );
            assert!(
                err <= 0.15,
                "A{} pos={position} limit: predicted {} simulated {sim}",
                1 + a2 as u8,
                pred.rms
            );
        }
    }
}

#[test]
fn bad_specs_are_refused() {
    let mut spec = section_5_6(false, false);
    spec.e = DMatrix::zeros(3, 2);
    assert!(Predictor::new(&spec).is_err());
    let mut spec = section_5_6(false, false);
    spec.horizon = 1; // K_H needs 2 steps
    assert!(Predictor::new(&spec).is_err());
    let mut spec = section_5_6(false, false);
    spec.power = 0.0;
    assert!(Predictor::new(&spec).is_err());
}

/// Section 5.6.1: at a high actual disturbance, the RMS position error falls as the
/// predicted level grows, because MPC acts more like the nilpotent regulator and less
/// like the control-saving LQR — in the prediction and in simulation.
#[test]
fn position_rms_falls_as_w_p_grows_at_high_w_a() {
    let spec = section_5_6(false, true);
    let p = Predictor::new(&spec).unwrap();
    let wa = 0.4;
    let wps = [0.4, 0.45, 0.499];
    let pred: Vec<f64> = wps.iter().map(|&wp| p.predict(wa, wp).rms).collect();
    assert!(pred.windows(2).all(|w| w[1] < w[0]), "predicted {pred:?}");
    let sim: Vec<f64> = wps
        .iter()
        .map(|&wp| simulated_rms(&spec, wa, wp, 1000, 50, 21).unwrap())
        .collect();
    assert!(sim[2] < sim[0], "simulated {sim:?}");
    // the transition region's error, reported rather than bounded
    for ((wp, pr), si) in wps.iter().zip(&pred).zip(&sim) {
        eprintln!(
            "A1 position, W_a {wa}, W_p {wp}: predicted {pr:.4}, simulated {si:.4} ({:+.1} %)",
            100.0 * (si - pr) / pr
        );
    }
}

/// Section 5.5: with M = 0 the estimation-error variant is the perfect-information one;
/// with M ≠ 0 its G(K) matches Monte Carlo of the loop `u = K x̂`, `x̂ = x + M e`, and its
/// W_max equals the engine's δ_max for the effective noise Ẽ = [E | M | −AM].
#[test]
fn estimation_error_variant() {
    let plain = Predictor::new(&section_5_6(false, false)).unwrap();
    let mut spec = section_5_6(false, false);
    spec.estimation = Some(DMatrix::zeros(2, 2));
    let zero = Predictor::new(&spec).unwrap();
    assert!((zero.g_kl - plain.g_kl).abs() < 1e-12 && (zero.w_max - plain.w_max).abs() < 1e-12);
    assert!((zero.w_c(0.2) - plain.w_c(0.2)).abs() < 1e-12);

    let m = DMatrix::from_diagonal(&DVector::from_vec(vec![0.3, 0.5]));
    spec.estimation = Some(m.clone());
    let p = Predictor::new(&spec).unwrap();
    assert!(
        p.w_max < plain.w_max,
        "estimation error must cost feasibility"
    );
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    for k in [&p.k_l, &p.k_h] {
        let g = mpc::performance::gain(&spec, k).unwrap();
        let mut x = DVector::zeros(2);
        let (mut sum, steps) = (0.0, 200_000);
        for i in 0..steps + 100 {
            let e = DVector::from_fn(2, |_, _| rng.gen_range(-1.0..=1.0));
            let w = DVector::from_fn(2, |_, _| rng.gen_range(-1.0..=1.0));
            let xhat = &x + &m * &e;
            let u = k * &xhat;
            if i >= 100 {
                sum += (&spec.f * &x + &spec.g * &u).norm_squared();
            }
            x = &spec.a * &x + &spec.b * &u + &spec.e * w;
        }
        let mc = (sum / steps as f64).sqrt();
        assert!((mc - g).abs() <= 0.02 * g, "G {g} vs MC {mc}");
    }
    // W_max against the engine with W = Ẽ·B∞(0.01)
    let am = -&spec.a * &m;
    let mut et = DMatrix::zeros(2, 6);
    et.view_mut((0, 0), (2, 2)).copy_from(&spec.e);
    et.view_mut((0, 2), (2, 2)).copy_from(&m);
    et.view_mut((0, 4), (2, 2)).copy_from(&am);
    let mut plain_spec = section_5_6(false, false);
    plain_spec.e = et;
    let design =
        RobustDesign::new(&mpc::performance::design_spec(&plain_spec, 0.01).unwrap()).unwrap();
    assert!((0.01 * design.delta_max - p.w_max).abs() < 1e-6 * p.w_max);
}

/// The same comparison on a grid over W_a ≤ W_p ≤ W_max for both systems and metrics:
/// every unconstrained point and every point at the feasibility limit within 15 %; the
/// transition region's error is measured and reported (the thesis reports a visual
/// match only).
#[test]
fn prediction_matches_simulation_over_a_grid() {
    for a2 in [false, true] {
        for position in [false, true] {
            let spec = section_5_6(a2, position);
            let p = Predictor::new(&spec).unwrap();
            let mut transition = Vec::new();
            for fp in [0.25, 0.5, 0.75, 0.999] {
                let wp = fp * p.w_max;
                for fa in [0.2, 0.5, 0.8, 1.0] {
                    let wa = fa * wp;
                    let pred = p.predict(wa, wp);
                    let sim =
                        simulated_rms(&spec, wa, wp, 1000, 50, 100 + (fp * 1000.0) as u64).unwrap();
                    let err = (sim - pred.rms).abs() / pred.rms;
                    let limit = fp > 0.99;
                    match pred.region {
                        Region::Unconstrained => assert!(
                            err <= 0.15,
                            "A{} pos={position} ({wa:.3}, {wp:.3}) unconstrained: {} vs {sim}",
                            1 + a2 as u8,
                            pred.rms
                        ),
                        Region::Transition if limit => assert!(
                            err <= 0.15,
                            "A{} pos={position} ({wa:.3}, {wp:.3}) at the limit: {} vs {sim}",
                            1 + a2 as u8,
                            pred.rms
                        ),
                        Region::Transition => transition.push(100.0 * err),
                        r => panic!("unexpected region {r:?}"),
                    }
                }
            }
            if !transition.is_empty() {
                let mean = transition.iter().sum::<f64>() / transition.len() as f64;
                let max = transition.iter().copied().fold(0.0, f64::max);
                eprintln!("A{} pos={position}: transition-region error mean {mean:.1} %, max {max:.1} % over {} points", 1 + a2 as u8, transition.len());
            }
        }
    }
}

/// Review finding: a stable loop with its spectral radius just under 1 has a covariance.
#[test]
fn lyapunov_accepts_slow_stable_loops() {
    let a = DMatrix::identity(2, 2) * 0.9997;
    let x = mpc::performance::dlyap(&a, &DMatrix::identity(2, 2)).unwrap();
    assert!((x[(0, 0)] - 1.0 / (1.0 - 0.9997f64.powi(2))).abs() < 1e-6 * x[(0, 0)]);
    assert!(mpc::performance::dlyap(&DMatrix::identity(2, 2), &DMatrix::identity(2, 2)).is_err());
}
