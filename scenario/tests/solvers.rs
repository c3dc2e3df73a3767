//! Every shipped QP scenario gives the same closed loop with the dense active-set solver
//! as with clarabel (issue 18): single systems step by step from their start states with
//! random bounded disturbances (the same verdicts, first inputs to 1e-6). The mass teams
//! (Algorithm 4.1, run by the runtime) are checked in runtime/tests/closed_loop.

use dmpc_scenario::{kind_of, scenario, FileKind};
use mpc::controller::{ControllerOptions, RobustMpc};
use mpc::design::RobustDesign;
use mpc::problem::MpcProblem;
use mpc::sets::{SampleMode, SetSampler};
use mpc::solver::{ActiveSetSolver, SolverKind, SolverSettings};
use rand::SeedableRng;
use std::sync::Arc;

#[path = "common/shipped.rs"]
mod common;
use common::{settings, shipped};

fn options(kind: SolverKind) -> ControllerOptions {
    ControllerOptions {
        solver: settings(kind),
        ..ControllerOptions::default()
    }
}

#[test]
fn single_system_scenarios_agree_with_clarabel() {
    let mut checked = Vec::new();
    for (path, text) in shipped() {
        if kind_of(&text) != FileKind::Single {
            continue;
        }
        let loaded = scenario::parse(&text, &path).unwrap();
        let design = Arc::new(RobustDesign::new(&loaded.spec).unwrap());
        let problem =
            MpcProblem::build_with(&design, &loaded.cost, loaded.scenario.formulation).unwrap();
        // LPs (one-norm costs) and semidefinite QPs stay with clarabel.
        if ActiveSetSolver::new(&problem.conic, &SolverSettings::default()).is_err() {
            continue;
        }
        let make = |kind| {
            RobustMpc::from_problem(
                design.clone(),
                loaded.cost.clone(),
                problem.clone(),
                options(kind),
            )
            .unwrap()
        };
        let (mut fast, mut slow) = (make(SolverKind::ActiveSet), make(SolverKind::Clarabel));
        let sampler = SetSampler::new(&design.disturbance, SampleMode::Uniform).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(18);
        let mut steps = 0;
        for start in loaded.starts.iter().take(5) {
            fast.reset();
            slow.reset();
            let mut x = start.clone();
            for _ in 0..40 {
                let a = fast.step(&x).unwrap();
                let b = slow.step(&x).unwrap();
                let name = path.display();
                assert_eq!(a.is_feasible(), b.is_feasible(), "{name}: verdicts at {x}");
                let (Some(ua), Some(ub)) = (a.control, b.control) else {
                    break;
                };
                let scale = 1.0 + ub.amax();
                assert!(
                    (&ua - &ub).amax() <= 1e-6 * scale,
                    "{name}: inputs {ua} vs {ub} at {x}"
                );
                steps += 1;
                x = design.system.step(&x, &ua) + sampler.sample(&mut rng);
            }
        }
        checked.push((path.file_name().unwrap().to_owned(), steps));
    }
    eprintln!("{checked:?}");
    // robust-feasibility, robust-convergence, output-feedback, time-delay(-ignore),
    // adaptive, rover-tracking… at least these QP scenarios are checked.
    assert!(checked.len() >= 5, "only {checked:?}");
    assert!(checked.iter().all(|(_, s)| *s > 0), "{checked:?}");
}
