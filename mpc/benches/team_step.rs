//! Per-step computation time of centralized MPC (one P_C solve) against one
//! subproblem P_p of decentralized MPC (Algorithm 4.1 solves P of them in sequence, so
//! a step costs about P times this) for teams of P point masses with pairwise
//! separation limits (Section 4.5, Fig. 4-4), each with the dense active-set solver and
//! with clarabel. The closed loop with the messages is `dmpc-runtime`'s `team_run`.

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use mpc::controller::{ControllerOptions, RobustMpc};
use mpc::dmpc::{
    initial_plans, local_planner, offsets_into, point_masses, simulate_comparison, MassesParams,
    Method, SharedPlan, TeamDesign, TeamSimConfig, TeamSpec,
};
use mpc::sets::SampleMode;
use mpc::solver::{SolverKind, SolverSettings};
use nalgebra::DVector;

fn masses(p: usize) -> TeamSpec {
    point_masses(&MassesParams::section_4_5(p)).unwrap()
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("team_step");
    g.sample_size(10);
    for p in [2usize, 6, 16, 24] {
        let team = TeamDesign::new(&masses(p), &(0..p).collect::<Vec<_>>()).unwrap();
        let x0: Vec<DVector<f64>> = (0..p).map(|_| DVector::zeros(2)).collect();
        // states visited by centralized MPC (the closed loop of Algorithm 4.1 is the
        // runtime's; these states are in every subproblem's feasible set as well)
        let cfg = TeamSimConfig {
            method: Method::Centralized,
            x0: x0.clone(),
            steps: 40,
            mode: SampleMode::Uniform,
            settings: SolverSettings::default(),
            reorder: Vec::new(),
        };
        let run = simulate_comparison(&team, &cfg, 1).unwrap();
        let states: Vec<Vec<DVector<f64>>> = run
            .states
            .iter()
            .map(|s| s.iter().map(|x| DVector::from_vec(x.clone())).collect())
            .collect();
        for kind in [SolverKind::ActiveSet, SolverKind::Clarabel] {
            let settings = SolverSettings {
                kind,
                ..SolverSettings::default()
            };
            let options = ControllerOptions {
                solver: settings,
                ..ControllerOptions::default()
            };
            // P_C of a large team has too many variables for the dense solver's size limit
            // under `auto`, but forcing it is allowed: the bench shows the crossover.
            let mut central = RobustMpc::new(
                team.centralized.clone(),
                team.centralized_cost.clone(),
                options,
            )
            .unwrap();
            let mut i = 0;
            g.bench_with_input(
                BenchmarkId::new(format!("centralized/{kind}"), p),
                &p,
                |b, _| {
                    b.iter(|| {
                        i = (i + 1) % states.len();
                        central
                            .solve(black_box(&TeamDesign::stack(&states[i])))
                            .unwrap()
                    })
                },
            );
            // subsystem 0 plans first, at each visited state, with the others' plans of
            // the centralized solution there as data
            let exchange = team.exchange().unwrap();
            let ny = team.spec.constraints.polytope.dim();
            let cases: Vec<(DVector<f64>, Vec<DVector<f64>>, mpc::problem::Plan)> = states
                .iter()
                .filter_map(|xs| {
                    let plans = initial_plans(&team, xs, settings).ok()?;
                    let shared: Vec<SharedPlan> = (0..p)
                        .map(|q| {
                            SharedPlan::from_plan(
                                team.subproblem(q),
                                &plans[q],
                                &exchange.publish[q],
                            )
                        })
                        .collect();
                    let refs: Vec<&SharedPlan> = shared.iter().collect();
                    let mut offsets = vec![DVector::zeros(ny); team.spec.horizon + 1];
                    offsets_into(0, &refs, &vec![true; p], &mut offsets);
                    Some((xs[0].clone(), offsets, plans[0].clone()))
                })
                .collect();
            let mut planner = local_planner(&team, 0, &exchange, settings).unwrap();
            let mut i = 0;
            g.bench_with_input(
                BenchmarkId::new(format!("subproblem/{kind}"), p),
                &p,
                |b, _| {
                    b.iter(|| {
                        i = (i + 1) % cases.len();
                        let (x, offsets, previous) = &cases[i];
                        planner.solve(black_box(x), offsets, previous).unwrap()
                    })
                },
            );
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
