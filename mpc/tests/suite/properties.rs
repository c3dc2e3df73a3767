//! Property tests of Theorem 2.1 (robust feasibility) and of the candidate solution
//! (2.15) that backs the anytime fallback (Remark 2.4).

use crate::common;

use mpc::candidate::{candidate_solution, plan_violation, FEASIBILITY_TOL};
use mpc::controller::{ControllerOptions, FallbackReason, RobustMpc};
use mpc::design::{DesignSpec, RobustDesign};
use mpc::policy::PolicySpec;
use mpc::problem::MpcProblem;
use mpc::sets::{ConvexSet, HPolytope, SampleMode, SetSampler};
use mpc::simulate::{simulate_run, SimConfig};
use mpc::solver::{ClarabelSolver, ConicSolution, ConicSolver, SolveStatus, SolverSettings};
use mpc::system::LinearSystem;
use mpc::terminal::TerminalSpec;
use mpc::tightening::{OutputConstraints, TighteningMethod};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use rand::SeedableRng;
use std::sync::Arc;
use std::time::Duration;

fn rng(seed: u64) -> rand_chacha::ChaCha8Rng {
    rand_chacha::ChaCha8Rng::seed_from_u64(seed)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, .. ProptestConfig::default() })]

    /// Theorem 2.1 on the Section 2.5.1 design: from any feasible initial state, under
    /// uniform or vertex disturbances, no step is infeasible and no true constraint is
    /// violated.
    #[test]
    fn section_2_5_1_is_robustly_feasible(x1 in -1.0f64..1.0, x2 in -1.0f64..1.0, seed in any::<u64>(), vertices in any::<bool>()) {
        let design = Arc::new(common::section_2_5_1(true));
        let cost = common::section_2_5_1_cost();
        let mut ctl = RobustMpc::new(design.clone(), cost.clone(), ControllerOptions::default()).unwrap();
        let x0 = DVector::from_vec(vec![x1, x2]);
        let (status, _, _, _) = ctl.solve(&x0).unwrap();
        prop_assume!(status.is_solved());
        let mode = if vertices { SampleMode::Vertices } else { SampleMode::Uniform };
        let sampler = SetSampler::new(&design.disturbance, mode).unwrap();
        let cfg = SimConfig { x0, steps: 40, mode, options: ControllerOptions::default() };
        let r = simulate_run(&design, &cost, &cfg, &sampler, &mut rng(seed)).unwrap();
        prop_assert_eq!(r.infeasible_at, None);
        prop_assert_eq!(r.true_violations, 0);
    }

    /// Theorem 2.1 on random controllable 2-state systems with a random nilpotent
    /// candidate (constant, finite-horizon LQR, or M-step at chosen steps), a random cost
    /// (quadratic or one-norm) and formulation, a box W scaled to a random fraction of
    /// δ_max, and worst-case (vertex) disturbances.
    #[test]
    fn random_systems_are_robustly_feasible(
        a in proptest::collection::vec(-1.2f64..1.2, 4),
        b in proptest::collection::vec(-1.0f64..1.0, 2),
        frac in 0.2f64..0.9,
        seed in any::<u64>(),
        policy_kind in 0usize..3,
        one_norm in any::<bool>(),
        sparse in any::<bool>(),
    ) {
        let policy = match policy_kind {
            0 => PolicySpec::Nilpotent,
            1 => PolicySpec::FiniteHorizonLqr { steps: 3, q: DMatrix::identity(2, 2), r: DMatrix::identity(1, 1) },
            _ => PolicySpec::NilpotentSteps { steps: 2, act_at: vec![0, 1] },
        };
        let am = DMatrix::from_row_slice(2, 2, &a);
        let bm = DMatrix::from_row_slice(2, 1, &b);
        let c = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
        let d = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.0]);
        let sys = LinearSystem::new(am, bm, c, d).unwrap();
        prop_assume!(mpc::linalg::rank(&mpc::system::controllability_matrix(&sys.a, &sys.b)) == 2);
        let cm = mpc::system::controllability_matrix(&sys.a, &sys.b);
        prop_assume!(mpc::linalg::singular_values(&cm).min() > 0.2);
        let unit = ConvexSet::symmetric_box(DVector::from_element(2, 1.0));
        let mut spec = DesignSpec {
            system: sys,
            disturbance: unit.clone(),
            constraints: OutputConstraints::polytopic(HPolytope::symmetric_box(&DVector::from_vec(vec![1.0, 1.0, 2.0])).unwrap()),
            horizon: 6,
            policy,
            terminal: TerminalSpec::Origin,
            tightening: TighteningMethod::Exact,
            robust: true,
        };
        // δ_max for the unit box, then scale W below it
        let dm = match RobustDesign::new(&spec) {
            Err(mpc::MpcError::DisturbanceTooLarge { delta_max, .. }) => delta_max,
            Ok(d) => d.delta_max,
            Err(e) => return Err(TestCaseError::fail(e.to_string())),
        };
        prop_assume!(dm > 1e-3 && dm.is_finite());
        let scale = frac * dm;
        spec.disturbance = ConvexSet::symmetric_box(DVector::from_element(2, scale));
        let design = Arc::new(RobustDesign::new(&spec).unwrap());
        let cost = if one_norm { common::convergence_cost() } else { common::section_2_5_1_cost() };
        let x0 = DVector::zeros(2);
        let sampler = SetSampler::new(&design.disturbance, SampleMode::Vertices).unwrap();
        let formulation = if sparse { mpc::problem::Formulation::Sparse } else { mpc::problem::Formulation::Condensed };
        let options = ControllerOptions { formulation, ..Default::default() };
        let cfg = SimConfig { x0, steps: 30, mode: SampleMode::Vertices, options };
        let r = simulate_run(&design, &cost, &cfg, &sampler, &mut rng(seed)).unwrap();
        prop_assert_eq!(r.infeasible_at, None, "δ_max {}, scale {}", dm, scale);
        prop_assert_eq!(r.true_violations, 0);
    }
}

/// The candidate (2.15) built from an optimal plan and a random disturbance satisfies
/// every constraint of the next problem (to tolerance), over many random steps.
#[test]
fn candidate_solution_is_feasible() {
    for (name, design, cost) in [
        (
            "2.5.1",
            Arc::new(common::section_2_5_1(true)),
            common::section_2_5_1_cost(),
        ),
        (
            "2.5.4",
            Arc::new(RobustDesign::new(&common::convergence_spec()).unwrap()),
            common::convergence_cost(),
        ),
        (
            "6.2 cones",
            Arc::new(RobustDesign::new(&common::rover_spec()).unwrap()),
            common::rover_cost(),
        ),
    ] {
        let mut ctl =
            RobustMpc::new(design.clone(), cost.clone(), ControllerOptions::default()).unwrap();
        let mut r = rng(11);
        let sampler = SetSampler::new(&design.disturbance, SampleMode::Uniform).unwrap();
        let vsampler = SetSampler::new(&design.disturbance, SampleMode::Vertices).unwrap();
        let mut x = DVector::zeros(design.system.nx());
        let mut checked = 0;
        for k in 0..400 {
            let res = ctl.step(&x).unwrap();
            let plan = res.plan.expect("robust design stays feasible");
            assert!(res.fallback.is_none());
            let w = if k % 2 == 0 {
                sampler.sample(&mut r)
            } else {
                vsampler.sample(&mut r)
            };
            let next = design.system.step(&x, &plan.u[0]) + w;
            let cand = candidate_solution(&design, &cost, &plan, &next).unwrap();
            let v = plan_violation(&design, &cand, &next);
            assert!(
                v <= FEASIBILITY_TOL,
                "{name} step {k}: candidate violates by {v:e}"
            );
            checked += 1;
            x = next;
        }
        assert_eq!(checked, 400);
    }
}

/// What a [`FaultySolver`] does on a faulty call.
#[derive(Clone, Copy)]
enum Fault {
    /// Report a numerical error.
    Fail,
    /// Report `Solved` but move the first input by 0.5 (what a reduced-accuracy result
    /// can look like: |u| bounds are 1, 0.4 and 0.1, so the plan is far off).
    Sloppy,
}

/// Wraps clarabel and injects a fault on the calls marked in `faulty`.
struct FaultySolver {
    inner: ClarabelSolver,
    faulty: Vec<bool>,
    fault: Fault,
    call: usize,
}

impl FaultySolver {
    fn new(problem: &MpcProblem, faulty: Vec<bool>, fault: Fault) -> Self {
        Self {
            inner: ClarabelSolver::new(&problem.conic, &SolverSettings::default()).unwrap(),
            faulty,
            fault,
            call: 0,
        }
    }
}

impl ConicSolver for FaultySolver {
    fn update_b(&mut self, b: &[f64]) -> mpc::Result<()> {
        self.inner.update_b(b)
    }
    fn update_q(&mut self, q: &[f64]) -> mpc::Result<()> {
        self.inner.update_q(q)
    }
    fn set_time_limit(&mut self, seconds: f64) -> mpc::Result<()> {
        self.inner.set_time_limit(seconds)
    }
    fn solve(&mut self) -> ConicSolution {
        let faulty = self.faulty.get(self.call).copied().unwrap_or(false);
        self.call += 1;
        let mut s = self.inner.solve();
        if faulty {
            match self.fault {
                Fault::Fail => s.status = SolveStatus::NumericalError,
                Fault::Sloppy => s.x[0] += 0.5,
            }
        }
        s
    }
}

/// Forced solver failures at random steps (up to several in a row): the controller
/// applies the candidate, reports it, and the true constraints still hold.
#[test]
fn forced_failures_fall_back_and_stay_feasible() {
    let design = Arc::new(common::section_2_5_1(true));
    let cost = common::section_2_5_1_cost();
    let mut r = rng(5);
    use rand::Rng;
    for trial in 0..10 {
        let steps = 120;
        let fail: Vec<bool> = (0..steps).map(|k| k > 0 && r.gen_bool(0.3)).collect();
        let problem = MpcProblem::build(&design, &cost).unwrap();
        let solver = FaultySolver::new(&problem, fail.clone(), Fault::Fail);
        let mut ctl = RobustMpc::with_solver(
            design.clone(),
            cost.clone(),
            problem,
            solver,
            ControllerOptions::default(),
        );
        let sampler = SetSampler::new(&design.disturbance, SampleMode::Vertices).unwrap();
        let mut x = DVector::zeros(2);
        let mut fallbacks = 0;
        for (k, &f) in fail.iter().enumerate() {
            let res = ctl.step(&x).unwrap();
            let u = res
                .control
                .clone()
                .unwrap_or_else(|| panic!("trial {trial} step {k}: infeasible"));
            assert_eq!(res.fallback.is_some(), f, "trial {trial} step {k}");
            if f {
                assert_eq!(
                    res.fallback,
                    Some(FallbackReason::Solver(SolveStatus::NumericalError))
                );
                fallbacks += 1;
            }
            let y = design.system.output(&x, &u);
            assert!(
                design.outputs_violation_true(&y) <= 1e-6,
                "trial {trial} step {k}: true violation"
            );
            x = design.system.step(&x, &u) + sampler.sample(&mut r);
        }
        assert_eq!(fallbacks, fail.iter().filter(|&&f| f).count());
    }
}

/// A time budget no solve can meet: every step after the first applies the candidate,
/// so the controller runs purely on the recursion of Theorem 2.1, and stays feasible.
/// The same with each online solver (Remark 2.4 does not depend on which one runs).
#[test]
fn impossible_time_budget_runs_on_candidates() {
    for kind in [
        mpc::solver::SolverKind::ActiveSet,
        mpc::solver::SolverKind::Clarabel,
    ] {
        budget_runs_on_candidates(kind);
    }
}

fn budget_runs_on_candidates(kind: mpc::solver::SolverKind) {
    let design = Arc::new(common::section_2_5_1(true));
    let cost = common::section_2_5_1_cost();
    let options = ControllerOptions {
        time_budget: Some(Duration::from_nanos(1)),
        solver: SolverSettings {
            kind,
            ..SolverSettings::default()
        },
        ..Default::default()
    };
    let sampler = SetSampler::new(&design.disturbance, SampleMode::Uniform).unwrap();
    let cfg = SimConfig {
        x0: DVector::from_vec(vec![0.5, -0.2]),
        steps: 100,
        mode: SampleMode::Uniform,
        options,
    };
    let r = simulate_run(&design, &cost, &cfg, &sampler, &mut rng(9)).unwrap();
    assert_eq!(r.infeasible_at, None);
    assert_eq!(r.true_violations, 0);
    assert_eq!(r.fallbacks, 99);
    // the budget stops the solver itself (its own time limit), not just the clock check
    assert_eq!(r.steps[0].status, SolveStatus::Solved);
    assert!(
        r.steps[1..]
            .iter()
            .all(|s| s.status == SolveStatus::MaxTime),
        "statuses: {:?}",
        r.steps.iter().map(|s| s.status).collect::<Vec<_>>()
    );
}

/// Plans that come back "solved" but violate the constraints are not applied: the
/// candidate is used and the fallback says why.
#[test]
fn inaccurate_solutions_are_caught() {
    let design = Arc::new(common::section_2_5_1(true));
    let cost = common::section_2_5_1_cost();
    let problem = MpcProblem::build(&design, &cost).unwrap();
    let every_third = (0..60).map(|k| (k + 1) % 3 == 0).collect();
    let solver = FaultySolver::new(&problem, every_third, Fault::Sloppy);
    let mut ctl = RobustMpc::with_solver(
        design.clone(),
        cost.clone(),
        problem,
        solver,
        ControllerOptions::default(),
    );
    let sampler = SetSampler::new(&design.disturbance, SampleMode::Vertices).unwrap();
    let mut r = rng(30);
    let mut x = DVector::zeros(2);
    let mut caught = 0;
    for k in 0..60 {
        let res = ctl.step(&x).unwrap();
        let u = res
            .control
            .clone()
            .unwrap_or_else(|| panic!("step {k}: infeasible"));
        if res.fallback == Some(FallbackReason::Inaccurate) {
            caught += 1;
        }
        assert!(
            design.outputs_violation_true(&design.system.output(&x, &u)) <= 1e-6,
            "step {k}"
        );
        x = design.system.step(&x, &u) + sampler.sample(&mut r);
    }
    assert!(caught >= 15, "caught {caught}");
}
