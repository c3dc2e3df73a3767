//! The dense dual active-set QP solver (issue 18) against its own optimality conditions and
//! against clarabel: random strictly convex QPs, infeasible ones (with a checked Farkas
//! certificate), the degenerate cases an active-set method trips on, the §2.5.1 controller
//! along closed-loop trajectories, and the set-up errors.

use crate::common;
use mpc::controller::{ControllerOptions, RobustMpc};
use mpc::problem::MpcProblem;
use mpc::solver::{
    ActiveSetSolver, AnySolver, ClarabelSolver, Cone, ConicProblem, ConicSolver, SolveStatus,
    SolverKind, SolverSettings, Triplets,
};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// `min ½xᵀPx + qᵀx  s.t.  E x = f,  G x ≤ h` in the solvers' standard form.
fn qp(
    p: &DMatrix<f64>,
    q: &[f64],
    e: &DMatrix<f64>,
    f: &[f64],
    g: &DMatrix<f64>,
    h: &[f64],
) -> ConicProblem {
    let n = q.len();
    let mut pt = Triplets::new(n, n);
    pt.add_dense(0, 0, p);
    let mut a = Triplets::new(e.nrows() + g.nrows(), n);
    a.add_dense(0, 0, e);
    a.add_dense(e.nrows(), 0, g);
    let mut b = f.to_vec();
    b.extend_from_slice(h);
    ConicProblem {
        p: pt,
        q: q.to_vec(),
        a,
        b,
        cones: vec![Cone::Zero(e.nrows()), Cone::Nonneg(g.nrows())],
    }
}

fn equality_rows(problem: &ConicProblem) -> usize {
    match problem.cones.first() {
        Some(Cone::Zero(k)) => *k,
        _ => 0,
    }
}

/// The KKT conditions of the active-set result, in the problem's own scaling:
/// stationarity, primal feasibility, λ ≥ 0 on inequalities and complementarity.
fn assert_kkt(problem: &ConicProblem, x: &[f64], lambda: &[f64], tol: f64) {
    let p = problem.p.to_dense();
    let a = problem.a.to_dense();
    let x = DVector::from_column_slice(x);
    let l = DVector::from_column_slice(lambda);
    let grad = &p * &x + DVector::from_column_slice(&problem.q) + a.transpose() * &l;
    let scale = 1.0 + p.amax() * x.amax() + DVector::from_column_slice(&problem.q).amax();
    assert!(
        grad.amax() <= tol * scale,
        "stationarity residual {}",
        grad.amax()
    );
    let ax = &a * &x;
    let me = equality_rows(problem);
    for i in 0..problem.num_rows() {
        let row = a.row(i).amax().max(1.0);
        let slack = problem.b[i] - ax[i];
        if i < me {
            assert!(
                slack.abs() <= tol * row * (1.0 + x.amax()),
                "equality {i}: {slack}"
            );
        } else {
            assert!(
                slack >= -tol * row * (1.0 + x.amax()),
                "row {i} violated by {slack}"
            );
            assert!(l[i] >= 0.0, "multiplier {i} = {}", l[i]);
            // in the scaling of the feasibility test above: a slack is small relative to
            // row·(1 + |x|) (a case with |x| = 1.5e3 and multipliers of 2.6e7 had an
            // active row's slack at 3.8e-9, 2.5e-12 of |x|, which the unscaled test failed)
            assert!(
                l[i] * slack.max(0.0) <= tol * (1.0 + l.amax()) * row * (1.0 + x.amax()),
                "complementarity {i}: multiplier {} slack {}",
                l[i],
                slack
            );
        }
    }
}

/// A Farkas certificate: `Aᵀy = 0`, `y ≥ 0` on inequalities, `bᵀy < 0`.
fn assert_certificate(problem: &ConicProblem, y: &[f64]) {
    let a = problem.a.to_dense();
    let y = DVector::from_column_slice(y);
    let aty = a.transpose() * &y;
    let by: f64 = y.dot(&DVector::from_column_slice(&problem.b));
    let size = y.amax() * a.amax().max(1.0);
    assert!(aty.amax() <= 1e-9 * size, "Aᵀy = {aty}");
    assert!(by < -1e-9 * size.max(1e-300), "bᵀy = {by}");
    for i in equality_rows(problem)..problem.num_rows() {
        assert!(y[i] >= -1e-12 * size, "y[{i}] = {}", y[i]);
    }
}

fn clarabel_tight() -> SolverSettings {
    SolverSettings {
        kind: SolverKind::Clarabel,
        ..SolverSettings::offline()
    }
}

/// A random strictly convex QP; feasible ones contain a known interior-or-boundary point.
fn random_qp(seed: u64, n: usize, me: usize, mi: usize, feasible: bool) -> ConicProblem {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let b = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
    let p = b.transpose() * &b + DMatrix::identity(n, n) * rng.gen_range(0.01..1.0);
    let q: Vec<f64> = (0..n).map(|_| rng.gen_range(-5.0..5.0)).collect();
    let x0 = DVector::from_fn(n, |_, _| rng.gen_range(-1.0..1.0));
    let e = DMatrix::from_fn(me, n, |_, _| rng.gen_range(-1.0..1.0));
    let f: Vec<f64> = (&e * &x0).iter().copied().collect();
    let g = DMatrix::from_fn(mi, n, |_, _| rng.gen_range(-1.0..1.0));
    let mut h: Vec<f64> = (&g * &x0)
        .iter()
        .map(|v| {
            v + if rng.gen_bool(0.3) {
                0.0
            } else {
                rng.gen_range(0.0..0.5)
            }
        })
        .collect();
    if !feasible && mi > 0 {
        // Row 0 and its negation, pulled apart: a x ≤ c and −a x ≤ −c − 0.1.
        let g = g.clone().insert_row(mi, 0.0);
        let mut g = g;
        let r0 = g.row(0).clone_owned();
        g.set_row(mi, &(-r0));
        h.push(-h[0] - 0.1);
        return qp(&p, &q, &e, &f, &g, &h);
    }
    qp(&p, &q, &e, &f, &g, &h)
}

/// The condition number of the (dense, symmetric positive definite) cost matrix P.
fn condition(problem: &ConicProblem) -> f64 {
    let eig = problem.p.to_dense().symmetric_eigen().eigenvalues;
    eig.max() / eig.min()
}

fn active_set(problem: &ConicProblem) -> ActiveSetSolver {
    ActiveSetSolver::new(problem, &SolverSettings::default()).unwrap()
}

/// Solves with both solvers; checks the verdicts agree, the KKT conditions (or the
/// certificate) of the active-set result, and the optimum against clarabel's.
fn compare(problem: &ConicProblem) -> SolveStatus {
    let mut fast = active_set(problem);
    let mine = fast.solve();
    let reference = ClarabelSolver::new(problem, &clarabel_tight())
        .unwrap()
        .solve();
    match reference.status {
        SolveStatus::Solved | SolveStatus::AlmostSolved => {
            assert_eq!(
                mine.status,
                SolveStatus::Solved,
                "clarabel solved, active set: {:?}",
                mine.status
            );
            assert_kkt(problem, &mine.x, &fast.multipliers(), 1e-9);
            // The KKT check above certifies the active-set optimum to 1e-9; clarabel's
            // interior point is accurate to its gap tolerance, so x agrees to ~1e-5
            // (degenerate vertices are where it is least accurate) and the cost closely.
            let size = 1.0 + mine.x.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            for (a, b) in mine.x.iter().zip(&reference.x) {
                assert!((a - b).abs() <= 1e-4 * size, "x differs: {a} vs {b}");
            }
            let obj = (mine.objective - reference.objective).abs();
            assert!(
                obj <= 1e-7 * (1.0 + reference.objective.abs()),
                "objective {obj}"
            );
        }
        SolveStatus::Infeasible => {
            assert_eq!(mine.status, SolveStatus::Infeasible);
            assert_certificate(problem, fast.certificate().expect("a certificate"));
        }
        other => panic!("clarabel reference ended {other:?}"),
    }
    mine.status
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn random_feasible_qps_match_clarabel(seed in any::<u64>(), n in 1usize..9, me in 0usize..3, mi in 0usize..25) {
        let me = me.min(n - 1);
        prop_assert_eq!(compare(&random_qp(seed, n, me, mi, true)), SolveStatus::Solved);
    }

    #[test]
    fn random_infeasible_qps_are_refused_with_a_certificate(seed in any::<u64>(), n in 1usize..9, me in 0usize..3, mi in 1usize..25) {
        let me = me.min(n - 1);
        prop_assert_eq!(compare(&random_qp(seed, n, me, mi, false)), SolveStatus::Infeasible);
    }

    #[test]
    fn warm_starts_give_the_cold_optimum(seed in any::<u64>(), n in 2usize..9, mi in 1usize..30) {
        // One problem, many right-hand sides: each warm solve equals a cold one.
        let problem = random_qp(seed, n, 0, mi, true);
        let mut warm = active_set(&problem);
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
        for _ in 0..10 {
            let b: Vec<f64> = problem.b.iter().map(|v| v + rng.gen_range(-0.3..0.3)).collect();
            let mut cold_problem = problem.clone();
            cold_problem.b = b.clone();
            warm.update_b(&b).unwrap();
            let w = warm.solve();
            let c = active_set(&cold_problem).solve();
            prop_assert_eq!(w.status, c.status);
            if w.status == SolveStatus::Solved {
                assert_kkt(&cold_problem, &w.x, &warm.multipliers(), 1e-9);
                // Both are optima to the KKT tolerance (1e-9, relative); the forward error
                // of such a point is that times the condition number of P, so the two
                // agree to 1e-9 × κ(P). With a fixed 1e-9 on x, a case with κ(P) ≈ 290
                // failed by 2.1e-8 on x = 6.93 (seed 2665146889065631167, n 6, mi 12;
                // kept in proptest-regressions).
                let kappa = condition(&problem);
                for (a, b) in w.x.iter().zip(&c.x) {
                    prop_assert!((a - b).abs() <= 1e-9 * kappa * (1.0 + b.abs()), "{} vs {} (κ(P) = {})", a, b, kappa);
                }
            }
        }
    }
}

/// `min ½‖x − c‖²` over the box |x_i| ≤ 1 in `n` dimensions plus `extra` rows.
fn box_qp(c: &[f64], extra: &[(Vec<f64>, f64)]) -> ConicProblem {
    let n = c.len();
    let mut g = DMatrix::zeros(2 * n + extra.len(), n);
    let mut h = vec![1.0; 2 * n];
    for i in 0..n {
        g[(2 * i, i)] = 1.0;
        g[(2 * i + 1, i)] = -1.0;
    }
    for (k, (row, rhs)) in extra.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            g[(2 * n + k, j)] = *v;
        }
        h.push(*rhs);
    }
    let q: Vec<f64> = c.iter().map(|v| -v).collect();
    qp(
        &DMatrix::identity(n, n),
        &q,
        &DMatrix::zeros(0, n),
        &[],
        &g,
        &h,
    )
}

#[test]
fn a_vertex_optimum_with_more_active_rows_than_variables() {
    // The target (3, 3) is beyond the corner (1, 1) where x ≤ 1, y ≤ 1 and x + y ≤ 2 meet
    // (three active rows in 2-D, a degenerate vertex), plus duplicates of each.
    let extra = vec![
        (vec![1.0, 1.0], 2.0),
        (vec![1.0, 0.0], 1.0),
        (vec![2.0, 2.0], 4.0),
        (vec![0.5, 0.0], 0.5),
    ];
    let problem = box_qp(&[3.0, 3.0], &extra);
    assert_eq!(compare(&problem), SolveStatus::Solved);
    let x = active_set(&problem).solve().x;
    assert!(
        (x[0] - 1.0).abs() < 1e-12 && (x[1] - 1.0).abs() < 1e-12,
        "{x:?}"
    );
}

#[test]
fn parallel_rows_keep_the_tighter_one() {
    // x ≤ 1, x ≤ 0.5, 2x ≤ 0.4 (the tightest), target 3.
    let extra = vec![(vec![1.0], 0.5), (vec![2.0], 0.4)];
    let problem = box_qp(&[3.0], &extra);
    assert_eq!(compare(&problem), SolveStatus::Solved);
    assert!((active_set(&problem).solve().x[0] - 0.2).abs() < 1e-13);
}

#[test]
fn ties_and_an_interior_optimum() {
    // Target inside: nothing active; target on a face exactly: a zero multiplier.
    assert_eq!(
        compare(&box_qp(&[0.3, -0.2, 0.1], &[])),
        SolveStatus::Solved
    );
    let on_face = box_qp(&[1.0, 1.0, 0.0], &[(vec![1.0, 1.0, 0.0], 2.0)]);
    assert_eq!(compare(&on_face), SolveStatus::Solved);
    let x = active_set(&on_face).solve().x;
    assert!((x[0] - 1.0).abs() < 1e-12 && (x[1] - 1.0).abs() < 1e-12 && x[2].abs() < 1e-12);
}

#[test]
fn equalities_with_bounds_redundant_and_contradictory() {
    let p = DMatrix::identity(3, 3);
    let q = [-3.0, 1.0, 2.0];
    let g = DMatrix::from_row_slice(
        6,
        3,
        &[
            1., 0., 0., -1., 0., 0., 0., 1., 0., 0., -1., 0., 0., 0., 1., 0., 0., -1.,
        ],
    );
    let h = [1.0; 6];
    // x + y + z = 0.5 twice (redundant) and 2x + 2y + 2z = 1 (a multiple).
    let e = DMatrix::from_row_slice(3, 3, &[1., 1., 1., 1., 1., 1., 2., 2., 2.]);
    let consistent = qp(&p, &q, &e, &[0.5, 0.5, 1.0], &g, &h);
    assert_eq!(compare(&consistent), SolveStatus::Solved);
    // The multiple disagrees: infeasible, certified.
    let contradictory = qp(&p, &q, &e, &[0.5, 0.5, 1.2], &g, &h);
    assert_eq!(compare(&contradictory), SolveStatus::Infeasible);
    // Equalities that the bounds exclude: x + y + z = 3.5 with |x_i| ≤ 1.
    let beyond = qp(&p, &q, &e.rows(0, 1).into_owned(), &[3.5], &g, &h);
    assert_eq!(compare(&beyond), SolveStatus::Infeasible);
    // As many independent equalities as variables: the point is fixed.
    let fixed = qp(&p, &q, &DMatrix::identity(3, 3), &[0.1, 0.2, 0.3], &g, &h);
    assert_eq!(compare(&fixed), SolveStatus::Solved);
}

#[test]
fn a_row_without_variables_is_checked_by_its_sign() {
    let ok = box_qp(&[2.0], &[(vec![0.0], 0.0)]);
    assert_eq!(compare(&ok), SolveStatus::Solved);
    let bad = box_qp(&[2.0], &[(vec![0.0], -1e-3)]);
    let mut s = active_set(&bad);
    assert_eq!(s.solve().status, SolveStatus::Infeasible);
    assert_certificate(&bad, s.certificate().unwrap());
}

#[test]
fn the_iteration_cap_ends_a_solve() {
    let problem = random_qp(7, 8, 0, 40, true);
    let settings = SolverSettings {
        active_set_max_iter: 1,
        ..SolverSettings::default()
    };
    let mut s = ActiveSetSolver::new(&problem, &settings).unwrap();
    let sol = s.solve();
    // Either the unconstrained optimum was already feasible, or one change was not enough.
    let enough = active_set(&problem).solve().iterations <= 1;
    assert_eq!(sol.status == SolveStatus::MaxIterations, !enough);
}

#[test]
fn set_up_errors_name_the_reason() {
    // Semidefinite Hessian (an LP variable with no quadratic term).
    let p = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.0]);
    let g = DMatrix::from_row_slice(1, 2, &[1.0, 1.0]);
    let semidefinite = qp(&p, &[0.0, 1.0], &DMatrix::zeros(0, 2), &[], &g, &[1.0]);
    let err = ActiveSetSolver::new(&semidefinite, &SolverSettings::default())
        .err()
        .unwrap();
    assert!(err.to_string().contains("not positive definite"), "{err}");
    // Indefinite.
    let p = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -1.0]);
    let indefinite = qp(&p, &[0.0, 0.0], &DMatrix::zeros(0, 2), &[], &g, &[1.0]);
    assert!(ActiveSetSolver::new(&indefinite, &SolverSettings::default()).is_err());
    // A second-order cone.
    let mut soc = box_qp(&[0.0, 0.0], &[]);
    soc.cones = vec![Cone::Nonneg(1), Cone::SecondOrder(3)];
    let err = ActiveSetSolver::new(&soc, &SolverSettings::default())
        .err()
        .unwrap();
    assert!(err.to_string().contains("second-order"), "{err}");
    // Auto falls back to clarabel; forcing the active set reports the reason.
    let auto = AnySolver::new(&semidefinite, &SolverSettings::default()).unwrap();
    assert_eq!(auto.kind(), SolverKind::Clarabel);
    let forced = SolverSettings {
        kind: SolverKind::ActiveSet,
        ..SolverSettings::default()
    };
    assert!(AnySolver::new(&semidefinite, &forced).is_err());
    assert_eq!(
        "active-set".parse::<SolverKind>().unwrap(),
        SolverKind::ActiveSet
    );
    let unknown = "daqp".parse::<SolverKind>().unwrap_err().to_string();
    assert!(
        unknown.contains("daqp") && unknown.contains("active-set"),
        "{unknown}"
    );
}

fn controller(robust: bool, kind: SolverKind, problem: &MpcProblem) -> RobustMpc {
    let design = Arc::new(common::section_2_5_1(robust));
    let base = match kind {
        // The reference at clarabel's tight offline accuracy (gap 1e-9, refinement on).
        SolverKind::Clarabel => SolverSettings::offline(),
        _ => SolverSettings::default(),
    };
    let options = ControllerOptions {
        solver: SolverSettings { kind, ..base },
        ..ControllerOptions::default()
    };
    RobustMpc::from_problem(
        design,
        common::section_2_5_1_cost(),
        problem.clone(),
        options,
    )
    .unwrap()
}

/// The §2.5.1 controller with each solver along closed-loop trajectories from random
/// states: the same verdicts and the same first inputs.
#[test]
fn section_2_5_1_steps_agree_with_clarabel() {
    for robust in [true, false] {
        let design = common::section_2_5_1(robust);
        let problem = MpcProblem::build(&design, &common::section_2_5_1_cost()).unwrap();
        let mut fast = controller(robust, SolverKind::ActiveSet, &problem);
        let mut slow = controller(robust, SolverKind::Clarabel, &problem);
        let mut rng = ChaCha8Rng::seed_from_u64(251);
        let (mut agreed, mut infeasible) = (0, 0);
        for _run in 0..20 {
            let mut x = DVector::from_vec(vec![rng.gen_range(-1.0..1.0), rng.gen_range(-0.3..0.3)]);
            fast.reset();
            slow.reset();
            for _ in 0..15 {
                let a = fast.step(&x).unwrap();
                let b = slow.step(&x).unwrap();
                assert_eq!(a.is_feasible(), b.is_feasible(), "verdicts differ at {x}");
                let (Some(ua), Some(ub)) = (a.control, b.control) else {
                    infeasible += 1;
                    break;
                };
                assert!((&ua - &ub).amax() <= 1e-6, "inputs {ua} vs {ub} at {x}");
                agreed += 1;
                let w = rng.gen_range(-0.3..0.3);
                // W = {B z : |z| ≤ 0.3}: the disturbance enters with the input.
                x = design.system.step(&x, &(&ua + DVector::from_element(1, w)));
            }
        }
        assert!(
            agreed > 100,
            "{agreed} agreeing steps, {infeasible} infeasible"
        );
    }
}
