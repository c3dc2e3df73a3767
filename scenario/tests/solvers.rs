//! Every shipped QP scenario gives the same closed loop with the dense active-set solver
//! as with clarabel (issue 18): single systems step by step from their start states with
//! random bounded disturbances (the same verdicts, first inputs to 1e-6), and mass teams
//! (decentralized, Algorithm 4.1) to the same trajectories.

use dmpc_scenario::{kind_of, scenario, team_scenario, FileKind};
use mpc::controller::{ControllerOptions, RobustMpc};
use mpc::design::RobustDesign;
use mpc::dmpc::{simulate_team, Method, TeamDesign, TeamSimConfig};
use mpc::problem::MpcProblem;
use mpc::sets::{SampleMode, SetSampler};
use mpc::solver::{ActiveSetSolver, SolverKind, SolverSettings};
use rand::SeedableRng;
use std::path::{Path, PathBuf};
use std::sync::Arc;

fn shipped() -> Vec<(PathBuf, String)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let text = std::fs::read_to_string(&p).unwrap();
            (p, text)
        })
        .collect()
}

fn options(kind: SolverKind) -> ControllerOptions {
    let solver = match kind {
        // the reference at clarabel's tight accuracy
        SolverKind::Clarabel => SolverSettings {
            kind,
            ..SolverSettings::offline()
        },
        _ => SolverSettings {
            kind,
            ..SolverSettings::default()
        },
    };
    ControllerOptions {
        solver,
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

#[test]
fn mass_team_scenarios_agree_with_clarabel() {
    let mut checked = 0;
    for (path, text) in shipped() {
        if kind_of(&text) != FileKind::Team {
            continue;
        }
        let loaded = team_scenario::parse(&text, &path).unwrap();
        if loaded.timed.is_some() {
            continue; // Algorithm 4.2 teams: the same subproblems, covered by the others
        }
        let team = TeamDesign::new(&loaded.spec, &loaded.order).unwrap();
        let run = |kind| {
            let cfg = TeamSimConfig {
                method: Method::Decentralized,
                x0: loaded.x0.clone(),
                steps: 30,
                mode: SampleMode::Uniform,
                settings: options(kind).solver,
                reorder: loaded.run.reorder.clone(),
            };
            simulate_team(&team, &cfg, 4).unwrap()
        };
        let (a, b) = (run(SolverKind::ActiveSet), run(SolverKind::Clarabel));
        assert_eq!(a.infeasible_at, b.infeasible_at, "{}", path.display());
        assert_eq!(a.true_violations, 0);
        for (sa, sb) in a.states.iter().flatten().zip(b.states.iter().flatten()) {
            for (va, vb) in sa.iter().zip(sb) {
                assert!((va - vb).abs() <= 1e-5, "{}: {va} vs {vb}", path.display());
            }
        }
        checked += 1;
    }
    assert!(checked >= 2, "{checked} team scenarios checked");
}
