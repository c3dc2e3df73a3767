//! Section 2.5.3, the graphical proof of robustness (Figs. 2-5 … 2-10): X_next ⊆ X_feas
//! for the stable, neutrally stable and unstable systems with terminal sets I (C∞ of
//! Y(N) under L(N)W) and II (maximal robust output admissible set of the LQR gain);
//! terminal set I gives the larger feasible set, which fills C∞ for A1 and A2.
//! Plus random checks of projection, Minkowski sums and Pontryagin differences (2.11),
//! and of the robust control invariance of C∞.

use mpc::design::{DesignSpec, RobustDesign};
use mpc::feasible::feasible_sets;
use mpc::invariant::mrci;
use mpc::policy::PolicySpec;
use mpc::sets::{ConvexSet, HPolytope};
use mpc::system::LinearSystem;
use mpc::terminal::TerminalSpec;
use mpc::tightening::{OutputConstraints, TighteningMethod};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};

fn system(which: usize) -> DMatrix<f64> {
    match which {
        1 => DMatrix::from_row_slice(2, 2, &[0.9, 0.2, 0.0, 0.8]),
        2 => DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0]),
        _ => DMatrix::from_row_slice(2, 2, &[1.1, 1.0, 0.0, 1.3]),
    }
}

/// |x_i| ≤ 10, |u| ≤ 1 as ‖y‖∞ ≤ 1 with C = [0.1 0; 0 0.1; 0 0], D = [0; 0; 1];
/// W = {‖w‖∞ ≤ 0.1}; N = 4; K = steady-state LQR (Q = I, R = 5).
fn spec(which: usize, terminal_i: bool) -> DesignSpec {
    let terminal = if terminal_i {
        TerminalSpec::Mrci {
            max_iterations: 200,
        }
    } else {
        TerminalSpec::Mroa {
            gain: None,
            max_iterations: 200,
        }
    };
    DesignSpec {
        system: LinearSystem::new(
            system(which),
            DMatrix::from_row_slice(2, 1, &[0.5, 1.0]),
            DMatrix::from_row_slice(3, 2, &[0.1, 0.0, 0.0, 0.1, 0.0, 0.0]),
            DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.0]),
        )
        .unwrap(),
        disturbance: ConvexSet::symmetric_box(DVector::from_element(2, 0.1)),
        constraints: OutputConstraints::polytopic(
            HPolytope::symmetric_box(&DVector::from_element(3, 1.0)).unwrap(),
        ),
        horizon: 4,
        policy: PolicySpec::Lqr {
            q: DMatrix::identity(2, 2),
            r: DMatrix::from_element(1, 1, 5.0),
        },
        terminal,
        tightening: TighteningMethod::Exact,
        robust: true,
    }
}

fn c_inf(which: usize) -> HPolytope {
    let s = spec(which, true);
    let y = s.constraints.polytope.clone();
    mrci(
        &s.system.a,
        &s.system.b,
        &s.system.c,
        &s.system.d,
        &y,
        &s.disturbance,
        200,
    )
    .unwrap()
    .set
}

#[test]
fn graphical_proof_of_robustness_section_2_5_3() {
    for which in 1..=3 {
        let cinf = c_inf(which);
        let a_cinf = cinf.area_2d().unwrap();
        let mut areas = Vec::new();
        let mut feas = Vec::new();
        for terminal_i in [true, false] {
            let design = RobustDesign::new(&spec(which, terminal_i)).unwrap();
            let sets = feasible_sets(&design).unwrap();
            assert!(
                sets.next_subset_feasible().unwrap(),
                "A{which} terminal {}: X_next ⊄ X_feas",
                if terminal_i { "I" } else { "II" }
            );
            // any robustly feasible MPC's feasible set lies inside C∞
            assert!(cinf.contains_polytope(&sets.x_feas, 1e-7).unwrap());
            let a = sets.x_feas.area_2d().unwrap();
            eprintln!(
                "A{which} terminal {}: area X_feas {a:.3}, X_next {:.3}, X_F {:.3}, C∞ {a_cinf:.3} (ratio {:.4}); facets X_feas {}",
                if terminal_i { "I" } else { "II" },
                sets.x_next.area_2d().unwrap(),
                design.terminal.polytope.area_2d().unwrap_or(0.0),
                a / a_cinf,
                sets.x_feas.num_inequalities()
            );
            areas.push(a);
            feas.push(sets.x_feas);
        }
        assert!(
            feas[0].contains_polytope(&feas[1], 1e-7).unwrap(),
            "A{which}: X_feas(I) ⊉ X_feas(II)"
        );
        assert!(
            areas[0] > areas[1] * 1.001,
            "A{which}: X_feas(I) {} not larger than X_feas(II) {}",
            areas[0],
            areas[1]
        );
        let ratio = areas[0] / a_cinf;
        if which < 3 {
            assert!(
                ratio >= 0.99,
                "A{which}: X_feas(I) fills only {ratio:.4} of C∞"
            );
        } else {
            assert!(ratio >= 0.8, "A3: X_feas(I) covers only {ratio:.4} of C∞");
        }
    }
}

/// C∞ is robustly control invariant: from sampled points of C∞ some admissible u keeps
/// every disturbed successor in C∞ (checked at the box's vertices, enough for a
/// polytope), by LP.
#[test]
fn c_inf_is_robustly_control_invariant() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    for which in 1..=3 {
        let s = spec(which, true);
        let cinf = c_inf(which);
        let (lo, hi) = (
            -DVector::from_element(2, 10.0),
            DVector::from_element(2, 10.0),
        );
        let shrunk = cinf.pontryagin_difference(&s.disturbance).unwrap();
        let mut checked = 0;
        while checked < 40 {
            let x = DVector::from_fn(2, |i, _| rng.gen_range(lo[i]..hi[i]));
            if !cinf.contains(&x, 0.0) {
                continue;
            }
            // {u : C x + D u ∈ Y, A x + B u ∈ C∞ ∼ W} must be non-empty
            let y = &s.constraints.polytope;
            let pu = crate_rows(&(&y.p * &s.system.d), &(&shrunk.p * &s.system.b));
            let qu = DVector::from_iterator(
                pu.nrows(),
                (&y.q - &y.p * &s.system.c * &x)
                    .iter()
                    .chain((&shrunk.q - &shrunk.p * &s.system.a * &x).iter())
                    .copied(),
            );
            let us = HPolytope::new(pu, qu).unwrap();
            assert!(!us.is_empty().unwrap(), "A{which}: no admissible u at {x}");
            checked += 1;
        }
    }
}

fn crate_rows(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    mpc::linalg::vstack(&[a, b])
}

fn random_polytope(rng: &mut impl Rng, n: usize, m: usize) -> HPolytope {
    // random directions around a box so the set is bounded and contains the origin
    let mut p = DMatrix::zeros(m + 2 * n, n);
    let mut q = DVector::zeros(m + 2 * n);
    for i in 0..m {
        let r = DVector::from_fn(n, |_, _| rng.gen_range(-1.0..1.0));
        p.row_mut(i).copy_from(&r.transpose());
        q[i] = rng.gen_range(0.2..1.0);
    }
    for j in 0..n {
        p[(m + 2 * j, j)] = 1.0;
        p[(m + 2 * j + 1, j)] = -1.0;
        q[m + 2 * j] = rng.gen_range(0.5..2.0);
        q[m + 2 * j + 1] = rng.gen_range(0.5..2.0);
    }
    HPolytope::new(p, q).unwrap()
}

/// Projection agrees with the definition on samples: a point is in the projection iff
/// an LP finds a lift into the original polytope.
#[test]
fn projection_agrees_with_lifting_on_random_polytopes() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
    for case in 0..12 {
        let n = 3 + case % 2; // 3-D and 4-D
        let poly = random_polytope(&mut rng, n, 6);
        let proj = poly.project(&[0, 1]).unwrap();
        for _ in 0..40 {
            let x = DVector::from_fn(2, |_, _| rng.gen_range(-2.2..2.2));
            // lift: {z : P [x; z] ≤ q} non-empty?
            let pz = poly.p.columns(2, n - 2).into_owned();
            let qz = &poly.q - poly.p.columns(0, 2) * &x;
            let liftable = !HPolytope::new(pz, qz).unwrap().is_empty().unwrap();
            let margin = proj.violation(&x);
            if margin.abs() > 1e-6 {
                assert_eq!(
                    margin <= 0.0,
                    liftable,
                    "case {case}: x {x} margin {margin}"
                );
            }
        }
    }
}

/// (2.11): (A ∼ B) ⊕ B ⊆ A and sampled points of A ⊕ B are sums of points.
#[test]
fn pontryagin_difference_and_minkowski_sum_satisfy_2_11() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(23);
    for _ in 0..10 {
        let a = random_polytope(&mut rng, 2, 5);
        let b = HPolytope::symmetric_box(&DVector::from_fn(2, |_, _| rng.gen_range(0.05..0.2)))
            .unwrap();
        let diff = a
            .pontryagin_difference(&ConvexSet::Polytope(b.clone()))
            .unwrap();
        if diff.is_empty().unwrap() {
            continue;
        }
        let back = diff.minkowski_sum(&b).unwrap();
        assert!(a.contains_polytope(&back, 1e-7).unwrap());
        let sum = a.minkowski_sum(&b).unwrap();
        assert!(sum.contains_polytope(&a, 1e-7).unwrap());
        // the sum's support is the sum of supports
        for _ in 0..10 {
            let d = DVector::from_fn(2, |_, _| rng.gen_range(-1.0..1.0));
            let lhs = sum.support(&d).unwrap();
            let rhs = a.support(&d).unwrap() + b.support(&d).unwrap();
            assert!(
                (lhs - rhs).abs() < 1e-6 * (1.0 + rhs.abs()),
                "{lhs} vs {rhs}"
            );
        }
    }
}

/// X_feas agrees with its definition: a sampled state lies in the projected X_feas iff
/// an LP finds inputs satisfying (2.7a)–(2.7e) from it. (This caught a projection bug:
/// near-duplicate rows after normalisation kept the looser offset.)
#[test]
fn x_feas_agrees_with_lifting_for_all_six_designs() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(29);
    for which in 1..=3 {
        for terminal_i in [true, false] {
            let design = RobustDesign::new(&spec(which, terminal_i)).unwrap();
            let sets = feasible_sets(&design).unwrap();
            let c = &sets.constraints;
            let n = c.dim();
            for _ in 0..60 {
                let x = DVector::from_fn(2, |_, _| rng.gen_range(-10.0..10.0));
                let pz = c.p.columns(2, n - 2).into_owned();
                let qz = &c.q - c.p.columns(0, 2) * &x;
                let liftable = !HPolytope::with_equalities(
                    pz,
                    qz,
                    c.e.columns(2, n - 2).into_owned(),
                    &c.f - c.e.columns(0, 2) * &x,
                )
                .unwrap()
                .is_empty()
                .unwrap();
                let margin = sets.x_feas.violation(&x);
                if margin.abs() > 1e-6 {
                    assert_eq!(
                        margin <= 0.0,
                        liftable,
                        "A{which} terminal {}: x {x} margin {margin}",
                        if terminal_i { "I" } else { "II" }
                    );
                }
            }
        }
    }
}

/// Volumes: boxes, simplices (1/n!), and a rotated, scaled cube (|det M|), in 2-D to 4-D;
/// containment and equality by LP.
#[test]
fn volumes_and_containment() {
    let cube = |n: usize| HPolytope::symmetric_box(&DVector::from_element(n, 0.5)).unwrap();
    for n in 1..=4 {
        assert!((cube(n).volume().unwrap() - 1.0).abs() < 1e-7, "cube {n}");
        // simplex {x >= 0, Σ x <= 1}
        let mut p = -DMatrix::identity(n, n);
        p = p.insert_row(n, 1.0);
        let mut q = DVector::zeros(n + 1);
        q[n] = 1.0;
        let simplex = HPolytope::new(p, q).unwrap();
        let fact: f64 = (1..=n).map(|k| k as f64).product();
        assert!(
            (simplex.volume().unwrap() - 1.0 / fact).abs() < 1e-7,
            "simplex {n}"
        );
        assert!(cube(n).contains_polytope(&cube(n), 1e-9).unwrap());
    }
    let m = DMatrix::from_row_slice(3, 3, &[1.0, 0.5, 0.0, 0.0, 2.0, 0.3, 0.2, 0.0, 1.5]);
    let img = cube(3).image(&m).unwrap();
    assert!((img.volume().unwrap() - m.determinant().abs()).abs() < 1e-6);
    let big = HPolytope::symmetric_box(&DVector::from_element(3, 0.6)).unwrap();
    assert!(big.contains_polytope(&cube(3), 1e-9).unwrap());
    assert!(!cube(3).contains_polytope(&big, 1e-9).unwrap());
    let same = cube(3).intersect(&big).unwrap().remove_redundant().unwrap();
    assert!(same.equals(&cube(3), 1e-9).unwrap());
}

/// State dimension 4 and input dimension 2: a random 6-D polytope of (x, u) projected
/// onto x agrees with lifting on samples.
#[test]
fn projection_of_six_dimensional_polytopes_onto_four() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(41);
    for case in 0..4 {
        let poly = random_polytope(&mut rng, 6, 8);
        let proj = poly.project(&[0, 1, 2, 3]).unwrap();
        for _ in 0..30 {
            let x = DVector::from_fn(4, |_, _| rng.gen_range(-2.2..2.2));
            let pz = poly.p.columns(4, 2).into_owned();
            let qz = &poly.q - poly.p.columns(0, 4) * &x;
            let liftable = !HPolytope::new(pz, qz).unwrap().is_empty().unwrap();
            let margin = proj.violation(&x);
            if margin.abs() > 1e-6 {
                assert_eq!(
                    margin <= 0.0,
                    liftable,
                    "case {case}: x {x} margin {margin}"
                );
            }
        }
    }
}

/// Review finding: an admissible set unbounded in some state (only position and input
/// limited) must not break the convergence test — C∞ is then bounded by the dynamics.
#[test]
fn c_inf_with_an_unbounded_admissible_set() {
    let a = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0]);
    let b = DMatrix::from_row_slice(2, 1, &[0.5, 1.0]);
    let c = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.0]);
    let d = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
    let y = HPolytope::symmetric_box(&DVector::from_element(2, 1.0)).unwrap();
    let w = ConvexSet::symmetric_box(DVector::from_element(2, 0.01));
    let r = mrci(&a, &b, &c, &d, &y, &w, 200).unwrap();
    assert!(r.set.is_bounded().unwrap());
    assert!(r.set.contains(&DVector::zeros(2), 0.0));
}
