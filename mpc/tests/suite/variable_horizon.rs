//! Robust variable-horizon MPC (thesis Section 2.6, Algorithm 2.2) on a double
//! integrator: the MILP's arrival and cost equal a brute-force search over fixed
//! horizons (so the big-M relaxation neither cuts off nor admits plans), the candidate
//! (2.52) alone keeps the loop feasible (the anytime fallback), and random starts under
//! worst-case disturbances stay feasible and reach the target (Theorems 2.3, 2.4).

use mpc::error::{InputError, TightenedSet};
use mpc::milp::{solve_milp, Milp, MilpSettings, MilpStatus};
use mpc::policy::PolicySpec;
use mpc::sets::{ConvexSet, HPolytope, SampleMode};
use mpc::system::{double_integrator, LinearSystem};
use mpc::variable_horizon::{simulate_vh, VhController, VhDesign, VhSpec};
use mpc::MpcError;
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

/// Position and velocity; |v| ≤ 2, |u| ≤ 1; target |pos − 5| ≤ 0.5; force kicks of
/// up to `w` through B.
fn spec(gamma: f64, w: f64) -> VhSpec {
    let (a, b) = double_integrator(1.0);
    let c = DMatrix::from_row_slice(2, 2, &[0.0, 0.5, 0.0, 0.0]);
    let d = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
    VhSpec {
        system: LinearSystem::new(a, b.clone(), c, d).unwrap(),
        disturbance: ConvexSet::image(b, ConvexSet::symmetric_box(DVector::from_element(1, w)))
            .unwrap(),
        constraints: HPolytope::symmetric_box(&DVector::from_element(2, 1.0)).unwrap(),
        target: HPolytope::new(
            DMatrix::from_row_slice(2, 2, &[1.0, 0.0, -1.0, 0.0]),
            DVector::from_vec(vec![5.5, -4.5]),
        )
        .unwrap(),
        horizon: 12,
        policy: PolicySpec::Nilpotent,
        gamma,
        obstacles: None,
        robust: true,
    }
}

/// The best plan with arrival fixed at `j` (an LP: no binaries), or None if infeasible.
fn fixed_arrival(d: &VhDesign, x0: &DVector<f64>, j: usize) -> Option<f64> {
    let sys = &d.spec.system;
    let (nx, nu) = (sys.nx(), sys.nu());
    let mut m = Milp::new();
    let xs: Vec<Vec<usize>> = (0..=j + 1)
        .map(|k| {
            (0..nx)
                .map(|i| {
                    if k == 0 {
                        m.var(0.0, x0[i], x0[i])
                    } else {
                        m.var(0.0, f64::NEG_INFINITY, f64::INFINITY)
                    }
                })
                .collect()
        })
        .collect();
    let us: Vec<Vec<usize>> = (0..=j)
        .map(|_| (0..nu).map(|_| m.var(0.0, -10.0, 10.0)).collect())
        .collect();
    for k in 0..=j {
        for &u in &us[k] {
            let s = m.var(d.spec.gamma, 0.0, f64::INFINITY);
            m.ge(&[(s, 1.0), (u, -1.0)], 0.0);
            m.ge(&[(s, 1.0), (u, 1.0)], 0.0);
        }
        for r in 0..nx {
            let mut t = vec![(xs[k + 1][r], 1.0)];
            t.extend((0..nx).map(|c| (xs[k][c], -sys.a[(r, c)])));
            t.extend((0..nu).map(|c| (us[k][c], -sys.b[(r, c)])));
            m.equal(&t, 0.0);
        }
        let p = &d.spec.constraints.p;
        let (pc, pd) = (p * &sys.c, p * &sys.d);
        for i in 0..p.nrows() {
            let mut t: Vec<(usize, f64)> = (0..nx).map(|c| (xs[k][c], pc[(i, c)])).collect();
            t.extend((0..nu).map(|c| (us[k][c], pd[(i, c)])));
            m.le(&t, d.outputs.offsets[k][i]);
        }
    }
    let tp = &d.spec.target.p;
    for i in 0..tp.nrows() {
        let t: Vec<(usize, f64)> = (0..nx).map(|c| (xs[j + 1][c], tp[(i, c)])).collect();
        m.le(&t, d.target_offsets[j + 1][i]);
    }
    m.offset = (j + 1) as f64;
    let s = solve_milp(&m, &MilpSettings::default()).unwrap();
    (s.status == MilpStatus::Optimal).then_some(s.objective)
}

#[test]
fn milp_arrival_and_cost_equal_the_best_fixed_horizon() {
    for gamma in [0.0, 0.5] {
        let d = VhDesign::new(&spec(gamma, 0.05)).unwrap();
        for x0 in [
            DVector::from_vec(vec![0.0, 0.0]),
            DVector::from_vec(vec![-3.0, 1.5]),
            DVector::from_vec(vec![8.0, 1.0]),
        ] {
            let best = (0..=d.spec.horizon)
                .filter_map(|j| fixed_arrival(&d, &x0, j).map(|c| (j, c)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .expect("some horizon is feasible");
            let mut ctl = VhController::new(
                d.clone(),
                MilpSettings {
                    rel_gap: 1e-9,
                    ..MilpSettings::default()
                },
            );
            let step = ctl.step(&x0).unwrap();
            assert!(
                (step.plan.cost - best.1).abs() < 1e-6,
                "γ = {gamma}, x0 = {x0}: MILP cost {} vs best fixed horizon {best:?}",
                step.plan.cost
            );
            if gamma == 0.0 {
                assert_eq!(step.plan.arrival, best.0, "x0 = {x0}");
            }
        }
    }
}

/// With a time limit too short for HiGHS to find anything, every step after the first
/// runs on the candidate (2.52): still feasible, into the target, and each cost at
/// least λ below the last (2.57).
#[test]
fn the_candidate_alone_keeps_the_loop_feasible() {
    let d = VhDesign::new(&spec(0.5, 0.05)).unwrap();
    assert!(d.lambda > 0.0 && d.lambda < 1.0, "λ = {}", d.lambda);
    let x0 = DVector::from_vec(vec![-2.0, 0.0]);
    let starved = MilpSettings {
        time_limit: 1e-9,
        ..MilpSettings::default()
    };
    for seed in 0..4 {
        let run = simulate_vh(
            &d,
            &x0,
            30,
            SampleMode::Vertices,
            seed,
            MilpSettings::default(),
            starved,
            None,
        )
        .unwrap();
        assert!(
            run.infeasible_at.is_none(),
            "seed {seed}: {:?}",
            run.infeasible_at
        );
        assert!(run.reached_at.is_some(), "seed {seed}");
        assert_eq!(run.true_violations, 0);
        assert_eq!(
            run.candidate_steps,
            run.costs.len() - 1,
            "seed {seed}: every later step on the candidate"
        );
        // mostly because time ran out; HiGHS may prove a candidate optimal first
        assert!(
            run.fallbacks >= 1 && run.fallbacks <= run.candidate_steps,
            "seed {seed}"
        );
        assert!(run.worst_cost_decrease(d.lambda) <= 1e-9, "seed {seed}");
    }
}

#[test]
fn designs_that_cannot_work_are_refused() {
    // a target narrower than the disturbance's spread
    let mut s = spec(0.0, 0.05);
    s.target = HPolytope::new(s.target.p.clone(), DVector::from_vec(vec![5.001, -4.999])).unwrap();
    let e = VhDesign::new(&s).unwrap_err();
    assert!(
        matches!(e, MpcError::TightenedSetEmpty(TightenedSet::Target { .. })),
        "{e:?}"
    );
    // no input limits: no big-M
    let mut s = spec(0.0, 0.05);
    s.constraints = HPolytope::new(
        DMatrix::from_row_slice(2, 2, &[1.0, 0.0, -1.0, 0.0]),
        DVector::from_vec(vec![1.0, 1.0]),
    )
    .unwrap();
    let e = VhDesign::new(&s).unwrap_err();
    assert!(
        matches!(
            e,
            MpcError::InvalidInput(InputError::BigMUnbounded { input: 0 })
        ),
        "{e:?}"
    );
    // γ so large that the cost need not fall (λ ≤ 0): no completion bound
    let d = VhDesign::new(&spec(1e3, 0.05)).unwrap();
    assert!(d.lambda <= 0.0 && d.completion_bound(10.0).is_none());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, .. ProptestConfig::default() })]
    /// Theorems 2.3 and 2.4: from any start with a feasible first plan, worst-case
    /// disturbances never make a later problem infeasible, no true constraint is
    /// violated, and the target is reached within N_max = ⌊J*(0)/λ⌋ steps.
    #[test]
    fn robust_feasibility_and_completion(pos in -6.0f64..3.0, vel in -1.5f64..1.5, seed in 0u64..1000) {
        let d = VhDesign::new(&spec(0.5, 0.05)).unwrap();
        let x0 = DVector::from_vec(vec![pos, vel]);
        let mut ctl = VhController::new(d.clone(), MilpSettings::default());
        if ctl.reached(&x0) {
            return Ok(());
        }
        let Ok(first) = ctl.step(&x0) else { return Ok(()) };
        let run = simulate_vh(&d, &x0, 40, SampleMode::Vertices, seed, MilpSettings::default(), MilpSettings::default(), Some(&first)).unwrap();
        prop_assert!(run.infeasible_at.is_none());
        prop_assert_eq!(run.true_violations, 0);
        let reached = run.reached_at.expect("reached");
        prop_assert!(reached <= d.completion_bound(first.plan.cost).unwrap());
        prop_assert!(run.worst_cost_decrease(d.lambda) <= 1e-9);
    }
}
