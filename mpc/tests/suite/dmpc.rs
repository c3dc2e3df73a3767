//! Decentralized MPC's design (Chapter 4) on the Section 4.5 masses and small teams:
//! the tightening recursion (4.7), terminal sets (4.9)–(4.10), the exchanged rows
//! (Remark 4.2), set approximations (Remark 4.4), and one subproblem's fallback on its
//! candidate. The closed loop of Algorithm 4.1 (Theorem 4.1 over random teams, orders,
//! reorderings and failures) is the protocol's machines on the simulator: its tests are
//! `dmpc-runtime`'s (`runtime/tests/closed_loop/dmpc.rs`).

use crate::common;

use mpc::dmpc::{initial_plans, local_planner, offsets_into, SharedPlan, TeamDesign, TeamSpec};
use mpc::error::{TerminalCheck, TightenedSet};
use mpc::sets::ConvexSet;
use mpc::solver::{SolveStatus, SolverSettings};
use mpc::tightening::TighteningMethod;
use mpc::MpcError;
use nalgebra::{DMatrix, DVector};

fn masses(p: usize, kick: f64) -> TeamSpec {
    common::masses(p, kick)
}

/// The literal reading of Section 4.5's "disturbance force of up to 0.2" (a force
/// through B, held over the step) tightens the separation row by more than its bound:
/// the design must be refused with a clear error, not run on empty sets.
#[test]
fn literal_force_reading_of_section_4_5_is_refused() {
    let spec = mpc::dmpc::point_masses(&mpc::dmpc::MassesParams {
        count: 2,
        position_bound: 1.0,
        input_bound: 1.0,
        separation: 0.3,
        kick: 0.0,
        force: 0.2,
        horizon: 10,
        pairs: mpc::dmpc::PairCoupling::Outputs,
    })
    .unwrap();
    match TeamDesign::new(&spec, &[0, 1]) {
        Err(MpcError::TightenedSetEmpty(TightenedSet::Team { .. })) => {}
        Err(e) => panic!("expected an empty tightened set Y_k(j) of (4.7), got {e:?}"),
        Ok(_) => panic!("a design with empty tightened sets was accepted"),
    }
}

#[test]
fn the_literal_force_reading_is_refused() {
    // force through B: the separation row loses 2 × 0.667 of its bound (see masses())
    let mut spec = masses(2, 0.2);
    for s in &mut spec.subsystems {
        s.disturbance = ConvexSet::image(
            s.system.b.clone(),
            ConvexSet::symmetric_box(DVector::from_vec(vec![0.2])),
        )
        .unwrap();
    }
    match TeamDesign::new(&spec, &[0, 1]) {
        Err(MpcError::TightenedSetEmpty(TightenedSet::Team { .. })) => {}
        other => panic!("expected an empty-set error, got {:?}", other.map(|_| ())),
    }
}

/// Remark 4.2 on the §4.5 matrices: only the separation row is exchanged.
#[test]
fn two_mass_communication() {
    let team = TeamDesign::new(&masses(2, 0.2), &[0, 1]).unwrap();
    let c = team.communication().unwrap();
    assert_eq!(c.shared, vec![vec![4], vec![4]]);
    assert_eq!(c.relevant, vec![vec![0, 1, 4], vec![2, 3, 4]]);
}

/// Remark 4.4: norm-bound set approximations are conservative (offsets no larger than
/// exact). (That they keep Algorithm 4.1 feasible: the runtime's closed-loop tests.)
#[test]
fn norm_bound_sets_are_conservative() {
    let exact = TeamDesign::new(&masses(2, 0.2), &[0, 1]).unwrap();
    let mut spec = masses(2, 0.2);
    spec.tightening = TighteningMethod::NormBound;
    let approx = TeamDesign::new(&spec, &[0, 1]).unwrap();
    for p in 0..2 {
        for j in 0..=10 {
            let (a, e) = (
                &approx.subproblem(p).outputs.offsets[j],
                &exact.subproblem(p).outputs.offsets[j],
            );
            assert!(a.iter().zip(e.iter()).all(|(x, y)| x <= &(y + 1e-12)));
        }
    }
}

/// Algorithm 4.1 step 5 for one subsystem whose solver cannot finish (one iteration
/// allowed): the subproblem reports the solver's status and adopts its candidate
/// (the shifted plan plus K L w, eq. (4.39)), which is feasible by Theorem 4.1.
#[test]
fn a_failing_subproblem_falls_back_on_its_candidate() {
    let team = TeamDesign::new(&masses(2, 0.2), &[1, 0]).unwrap();
    let xs = vec![
        DVector::from_vec(vec![0.1, 0.0]),
        DVector::from_vec(vec![-0.1, 0.0]),
    ];
    let plans = initial_plans(&team, &xs, SolverSettings::default()).unwrap();
    let exchange = team.exchange().unwrap();
    let failing = SolverSettings {
        max_iter: 1,
        active_set_max_iter: 0,
        ..Default::default()
    };
    let shared: Vec<SharedPlan> = (0..2)
        .map(|q| SharedPlan::from_plan(team.subproblem(q), &plans[q], &exchange.publish[q]))
        .collect();
    let refs: Vec<&SharedPlan> = shared.iter().collect();
    // the first in the order plans against the other's plan of the last step
    let p = team.order[0];
    let ny = team.spec.constraints.polytope.dim();
    let mut offsets = vec![DVector::zeros(ny); team.spec.horizon + 1];
    offsets_into(p, &refs, &[false, false], &mut offsets);
    // the next state, moved by a disturbance at the edge of W_p (a velocity kick of 0.2)
    let u0 = plans[p].u[0].clone();
    let sys = &team.spec.subsystems[p].system;
    let x1 = sys.step(&xs[p], &u0) + DVector::from_vec(vec![0.0, 0.2]);
    let mut planner = local_planner(&team, p, &exchange, failing).unwrap();
    let out = planner.solve(&x1, &offsets, &plans[p]).unwrap();
    assert!(out.step.fallback && out.step.feasible, "{:?}", out.step);
    assert_eq!(out.step.status, SolveStatus::MaxIterations);
    let candidate = out.plan.expect("the candidate is feasible");
    // the candidate keeps the rest of the previous plan: u(k+j|k+1) = u(k+j|k) + K L w
    let mut working = local_planner(&team, p, &exchange, SolverSettings::default()).unwrap();
    let solved = working.solve(&x1, &offsets, &plans[p]).unwrap();
    assert!(!solved.step.fallback && solved.step.feasible);
    assert_ne!(
        candidate.u,
        solved.plan.unwrap().u,
        "the fallback is not the optimum"
    );
}

#[test]
fn terminal_polytopes_with_gains_for_teams_are_designed() {
    let team = TeamDesign::new(&common::scalar_pair(0.25, -0.25), &[1, 0]).unwrap();
    // Q_p = R_p ∼ L(4) W_p = [−(0.25 − 0.5⁴·0.1), …]
    let q = &team.subproblem(0).terminal.polytope.q;
    assert!((q[0] - (0.25 - 0.00625)).abs() < 1e-9, "{q}");
    // R_p too large for the coupled row at step N: |x1 − x2| could reach 1.2 (4.10b)
    match TeamDesign::new(&common::scalar_pair(0.6, 0.0), &[0, 1]) {
        Err(MpcError::TerminalInadmissible(TerminalCheck::JointRow { .. })) => {}
        other => panic!(
            "expected a joint-admissibility error, got {:?}",
            other.map(|_| ())
        ),
    }
    // an R_p that is not invariant under its gain (4.10a)
    assert!(TeamDesign::new(&common::scalar_pair(0.25, -3.0), &[0, 1]).is_err());
}

/// (4.10b) covers second-order cones too: the terminal inputs κ_p = K_f x_p of both
/// subsystems reach ‖(u1, u2)‖ = √2 · 0.0625 ≈ 0.088 over R_1 × R_2.
#[test]
fn joint_terminal_check_includes_cones() {
    use mpc::tightening::SocConstraint;
    let with_cone = |radius: f64| {
        let mut s = common::scalar_pair(0.25, -0.25);
        let mut sel = DMatrix::zeros(2, 5);
        sel[(0, 1)] = 1.0;
        sel[(1, 3)] = 1.0;
        s.constraints.socs.push(SocConstraint {
            selector: sel,
            radius,
        });
        s
    };
    assert!(TeamDesign::new(&with_cone(0.2), &[0, 1]).is_ok());
    match TeamDesign::new(&with_cone(0.05), &[0, 1]) {
        Err(MpcError::TerminalInadmissible(TerminalCheck::JointCone { .. })) => {}
        other => panic!(
            "expected a cone admissibility error, got {:?}",
            other.map(|_| ())
        ),
    }
}
