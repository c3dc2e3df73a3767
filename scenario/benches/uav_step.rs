//! The second step of `uav-team.toml` (Section 4.7.1 compares it, Table 4.2): DMPC (all
//! subproblems in sequence) at 5 and 7 UAVs and CMPC at 5 UAVs, from the state after the
//! initial plans' first move (no disturbance), warm-started from those plans. Like the
//! thesis's means over instances, one iteration solves the second step of each of
//! `INSTANCES` instances (instance seeds 1, 2, …): divide the time by `INSTANCES` for the
//! mean per instance. (One instance alone is a poor measure: its initial plans, a first
//! feasible point, change with any change of the solver, and with them how hard the
//! second step is.)

use criterion::{criterion_group, criterion_main, Criterion};
use dmpc_scenario::uav_scenario;
use mpc::uav_team::{initial_plans, solve_centralized, solve_subproblem, UavTeamDesign};
use mpc::variable_horizon::VhPlan;
use nalgebra::DVector;
use std::path::Path;
use std::time::Duration;

struct Setup {
    d: UavTeamDesign,
    settings: mpc::milp::MilpSettings,
    x0: Vec<DVector<f64>>,
    x1: Vec<DVector<f64>>,
    plans: Vec<VhPlan>,
}

/// Instances per iteration.
const INSTANCES: u64 = 3;

fn setup(count: usize, seed: u64) -> Setup {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/uav-team.toml");
    let text = std::fs::read_to_string(&path).expect("scenario");
    let loaded = uav_scenario::parse(&text, &path, Some(count), Some(seed)).expect("parses");
    let d = UavTeamDesign::new(&loaded.spec).expect("designs");
    let x0 = loaded.spec.starts.clone();
    let all: Vec<usize> = (0..count).collect();
    let plans = initial_plans(&d, &all, &x0, &loaded.first)
        .expect("initial plans")
        .plans;
    let sys = &d.vehicles[0].spec.system;
    let x1 = x0
        .iter()
        .zip(&plans)
        .map(|(x, p)| &sys.a * x + &sys.b * &p.u[0])
        .collect();
    Setup {
        d,
        settings: loaded.settings,
        x0,
        x1,
        plans,
    }
}

fn dmpc_step(s: &Setup) -> Vec<VhPlan> {
    let mut new: Vec<VhPlan> = Vec::new();
    for p in 0..s.x1.len() {
        let before: Vec<(usize, &VhPlan)> = new.iter().enumerate().collect();
        let after: Vec<(usize, &VhPlan)> = s.plans.iter().enumerate().skip(p + 1).collect();
        let r = solve_subproblem(
            &s.d,
            p,
            &s.x1[p],
            &before,
            &after,
            Some((&s.plans[p], &s.x0[p])),
            &s.settings,
        )
        .expect("feasible");
        new.extend(r.plans);
    }
    new
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("uav_team_second_step");
    g.sample_size(10).measurement_time(Duration::from_secs(30));
    for count in [5usize, 7] {
        let all: Vec<Setup> = (1..=INSTANCES).map(|seed| setup(count, seed)).collect();
        g.bench_function(format!("dmpc_{count}_x{INSTANCES}"), |b| {
            b.iter(|| all.iter().map(dmpc_step).count())
        });
    }
    let all: Vec<Setup> = (1..=INSTANCES).map(|seed| setup(5, seed)).collect();
    let team: Vec<usize> = (0..5).collect();
    g.bench_function(format!("cmpc_5_x{INSTANCES}"), |b| {
        b.iter(|| {
            for s in &all {
                solve_centralized(&s.d, &team, &s.x1, Some((&s.plans, &s.x0)), &s.settings)
                    .expect("feasible");
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
