//! A closed-loop run of P point masses with pairwise separation limits (Section 4.5,
//! Fig. 4-4), 20 steps: decentralized MPC (Algorithm 4.1, the protocol's machines on the
//! simulator in lockstep: the P subproblems solved in sequence, plus the messages the
//! processes exchange) against centralized MPC (one P_C solve per step, the library's
//! loop), each with the dense active-set solver and with clarabel. Both include the
//! initial centralized solve; a step is about a twentieth of a run. The solves alone are
//! `mpc`'s `team_step` bench.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use dmpc_runtime::closed_loop::simulate_team;
use mpc::dmpc::{point_masses, MassesParams, Method, TeamDesign, TeamSimConfig};
use mpc::sets::SampleMode;
use mpc::solver::{SolverKind, SolverSettings};
use nalgebra::DVector;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("team_run");
    g.sample_size(10);
    for p in [2usize, 6, 16] {
        let spec = point_masses(&MassesParams::section_4_5(p)).unwrap();
        let team = TeamDesign::new(&spec, &(0..p).collect::<Vec<_>>()).unwrap();
        for kind in [SolverKind::ActiveSet, SolverKind::Clarabel] {
            for method in [Method::Decentralized, Method::Centralized] {
                let cfg = TeamSimConfig {
                    method,
                    x0: vec![DVector::zeros(2); p],
                    steps: 20,
                    mode: SampleMode::Uniform,
                    settings: SolverSettings {
                        kind,
                        ..SolverSettings::default()
                    },
                    reorder: Vec::new(),
                };
                let name = format!("{}/{kind}", format!("{method:?}").to_lowercase());
                g.bench_with_input(BenchmarkId::new(name, p), &p, |b, _| {
                    b.iter(|| simulate_team(&team, &cfg, 1).unwrap())
                });
            }
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
