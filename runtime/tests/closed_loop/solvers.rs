//! Every shipped mass-team scenario gives the same closed loop of Algorithm 4.1 with the
//! dense active-set solver in its subproblems as with clarabel (issue 18): the same
//! feasibility, trajectories to 1e-5.

use dmpc_runtime::closed_loop::simulate_team;
use dmpc_scenario::{kind_of, mass_scenario, FileKind};
use mpc::dmpc::{Method, TeamDesign, TeamSimConfig};
use mpc::sets::SampleMode;
use mpc::solver::SolverKind;

#[path = "../../../scenario/tests/common/shipped.rs"]
mod shipped;
use shipped::{settings, shipped};

#[test]
fn mass_mass_scenarios_agree_with_clarabel() {
    let mut checked = 0;
    for (path, text) in shipped() {
        if kind_of(&text) != FileKind::MassTeam {
            continue;
        }
        let loaded = mass_scenario::parse(&text, &path).unwrap();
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
                settings: settings(kind),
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
