//! The deterministic simulator's speed (issue 34): one fault-free run of a team's
//! protocol (every process as its state machine, on virtual time) and one run under a
//! three-fault schedule, per team kind. Schedules per second on all cores are what
//! `dmpc chaos` prints; these are one core's, per schedule.

use criterion::{criterion_group, criterion_main, Criterion};
use dmpc_runtime::sim::chaos::draw;
use dmpc_runtime::sim::{simulate, Schedule, SimConfig};
use dmpc_runtime::{with_team, Result, WithTeam};
use dmpc_scenario::run_file::{Clock, RunSettings};
use dmpc_scenario::RunOverrides;
use mpc::team_kind::{TeamKind, TrueTeam};
use std::path::PathBuf;

struct Bench<'c>(&'c mut Criterion, &'static str);

impl WithTeam for Bench<'_> {
    type Out = ();
    fn run<K: TeamKind, T: TrueTeam>(self, kind: K, world: T, run: &RunSettings) -> Result<()> {
        let cfg = SimConfig::default();
        // the first run builds the subproblems the clones share
        let base = simulate(&kind, &world, run, &cfg, &Schedule::default());
        let length = base.plant.as_ref().map_or(run.steps as u64, |d| d.steps);
        let faulted = draw(1, 3, kind.size(), run, length, &[]);
        let mut g = self.0.benchmark_group(self.1);
        g.sample_size(10);
        g.bench_function("fault-free", |b| {
            b.iter(|| simulate(&kind, &world, run, &cfg, &Schedule::default()))
        });
        g.bench_function("faulted", |b| {
            b.iter(|| simulate(&kind, &world, run, &cfg, &faulted))
        });
        g.finish();
        Ok(())
    }
}

fn kinds(c: &mut Criterion) {
    for name in [
        "six-mass.toml",
        "six-mass-delays.toml",
        "uav-team.toml",
        "uav-team-delays.toml",
        "rovers-2.toml",
    ] {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../deploy/scenarios")
            .join(name);
        let overrides = RunOverrides {
            clock: Some(Clock::Lockstep),
            ..RunOverrides::default()
        };
        let team = dmpc_scenario::load_team_run(&path, &overrides).unwrap();
        with_team(&team, Bench(c, name.trim_end_matches(".toml"))).unwrap();
    }
}

criterion_group!(benches, kinds);
criterion_main!(benches);
