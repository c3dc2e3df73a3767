//! Output offsets: the subproblem form `y(k+j|k) + ỹ(j) ∈ Y(j)` of DMPC (4.11e), where
//! `ỹ` is data (the other subsystems' planned outputs).

use crate::common;

use mpc::candidate::{plan_violation, FEASIBILITY_TOL};
use mpc::controller::{ControllerOptions, RobustMpc};
use mpc::problem::{Formulation, MpcProblem, Plan};
use mpc::solver::{ClarabelSolver, ConicSolver, SolverSettings};
use nalgebra::DVector;
use rand::{Rng, SeedableRng};
use std::sync::Arc;

/// Solves the offset problem directly with clarabel.
fn solve(
    p: &MpcProblem,
    design: &mpc::design::RobustDesign,
    cost: &mpc::cost::StageCost,
    x: &DVector<f64>,
    off: &[DVector<f64>],
) -> Option<Plan> {
    let mut s = ClarabelSolver::new(&p.conic, &SolverSettings::default()).unwrap();
    let mut b = vec![0.0; p.num_rows()];
    p.rhs_with_offsets_into(x, off, &mut b).unwrap();
    s.update_b(&b).unwrap();
    let mut q = vec![0.0; p.num_vars()];
    p.linear_cost_into(x, &mut q);
    s.update_q(&q).unwrap();
    if p.state_violation_with_offsets(x, off).unwrap() > FEASIBILITY_TOL {
        return None;
    }
    let sol = s.solve();
    sol.status
        .is_solved()
        .then(|| Plan::from_inputs(design, cost, x, p.inputs(&sol.x)))
}

/// Largest violation of `y(j) + ỹ(j) ∈ Y(j)` and of the terminal set.
fn shifted_violation(design: &mpc::design::RobustDesign, plan: &Plan, off: &[DVector<f64>]) -> f64 {
    let mut v = design.terminal.violation(plan.x.last().unwrap());
    for (j, y) in plan.y.iter().enumerate() {
        v = v.max(design.outputs.violation(j, &(y + &off[j])));
    }
    v
}

#[test]
fn zero_offsets_give_the_plain_problem() {
    let design = Arc::new(common::section_2_5_1(true));
    let cost = common::section_2_5_1_cost();
    let plain = MpcProblem::build(&design, &cost).unwrap();
    let with = MpcProblem::build_with_offsets(&design, &cost, Formulation::Auto).unwrap();
    assert!(!plain.has_output_offsets() && with.has_output_offsets());
    let zeros = vec![DVector::zeros(3); 11];
    let mut ctl = RobustMpc::from_problem(
        design.clone(),
        cost.clone(),
        plain,
        ControllerOptions::default(),
    )
    .unwrap();
    for k in 0..20 {
        let x = DVector::from_vec(vec![
            0.6 * (k as f64 * 0.3).sin(),
            0.3 * (k as f64 * 0.2).cos(),
        ]);
        let a = ctl.solve(&x).unwrap().1.unwrap();
        let b = solve(&with, &design, &cost, &x, &zeros).unwrap();
        assert!(
            (a.cost - b.cost).abs() <= 1e-5 * (1.0 + a.cost),
            "{} vs {}",
            a.cost,
            b.cost
        );
        assert!(plan_violation(&design, &b, &x) <= FEASIBILITY_TOL);
    }
    // a plain problem refuses offsets with a clear error
    let plain = MpcProblem::build(&design, &cost).unwrap();
    let mut b = vec![0.0; plain.num_rows()];
    assert!(plain
        .rhs_with_offsets_into(&DVector::zeros(2), &zeros, &mut b)
        .is_err());
    assert!(with
        .rhs_with_offsets_into(&DVector::zeros(2), &zeros[..3], &mut b)
        .is_err());
}

/// Random offsets: every returned plan satisfies the shifted constraints, including rows
/// that pruning would drop if ỹ were fixed at 0; infeasible data is reported as such.
#[test]
fn random_offsets_shift_the_constraints() {
    // offset sizes well inside each design's tightest margins (6.2: ±0.07 position,
    // 0.024 acceleration radius in Y(N))
    for (name, design, cost, size) in [
        (
            "2.5.1",
            Arc::new(common::section_2_5_1(true)),
            common::section_2_5_1_cost(),
            0.08,
        ),
        (
            "6.2 cones",
            Arc::new(mpc::design::RobustDesign::new(&common::rover_spec()).unwrap()),
            common::rover_cost(),
            0.005,
        ),
    ] {
        let ny = design.system.ny();
        let n = design.horizon;
        for f in [Formulation::Condensed, Formulation::Sparse] {
            let p = MpcProblem::build_with_offsets(&design, &cost, f).unwrap();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
            let (mut solved, mut refused) = (0, 0);
            for _ in 0..60 {
                let off: Vec<DVector<f64>> = (0..=n)
                    .map(|_| DVector::from_fn(ny, |_, _| rng.gen_range(-size..size)))
                    .collect();
                let x = DVector::from_fn(design.system.nx(), |_, _| rng.gen_range(-0.05..0.05));
                match solve(&p, &design, &cost, &x, &off) {
                    Some(plan) => {
                        let v = shifted_violation(&design, &plan, &off);
                        assert!(
                            v <= FEASIBILITY_TOL,
                            "{name} {f:?}: shifted constraints violated by {v:e}"
                        );
                        solved += 1;
                    }
                    None => refused += 1,
                }
            }
            assert!(
                solved > 30,
                "{name} {f:?}: only {solved} solved, {refused} refused"
            );
        }
    }
}

/// Offsets that make rows binding which are redundant at ỹ = 0: in §2.5.1 the position
/// rows near the end of the horizon are implied by x(N+1) = 0 and |u(N)| ≤ 0.1 (so
/// |x1(N)| ≤ 0.05) and are pruned from the plain problem; a position offset of 0.68 at
/// j = N leaves |x1(N)| ≤ 0.02 and must still be enforced.
#[test]
fn offsets_keep_rows_that_are_redundant_without_them() {
    let design = Arc::new(common::section_2_5_1(true));
    let cost = common::section_2_5_1_cost();
    let plain = MpcProblem::build(&design, &cost).unwrap();
    let p = MpcProblem::build_with_offsets(&design, &cost, Formulation::Condensed).unwrap();
    assert!(
        p.num_rows() > plain.num_rows(),
        "{} vs {}",
        p.num_rows(),
        plain.num_rows()
    );
    let n = design.horizon;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut checked = 0;
    for _ in 0..40 {
        let mut off = vec![DVector::zeros(3); n + 1];
        let sign = if rng.gen_bool(0.5) { 1.0 } else { -1.0 };
        off[n][0] = sign * 0.68;
        off[n - 1][0] = sign * 0.6;
        let x = DVector::from_vec(vec![rng.gen_range(-0.6..0.6), rng.gen_range(-0.3..0.3)]);
        if let Some(plan) = solve(&p, &design, &cost, &x, &off) {
            assert!(shifted_violation(&design, &plan, &off) <= FEASIBILITY_TOL);
            checked += 1;
        }
    }
    assert!(checked > 20, "{checked}");
}
