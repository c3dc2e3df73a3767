//! The protocol's machines in the deterministic simulator:
//! - with no faults they run to the numbers of the in-process Algorithm 4.1, bit for
//!   bit (`state_digest`, every state and control), for every team kind;
//! - every schedule that once broke an invariant (`tests/chaos/*.json`, each with what
//!   it found and what fixed it) keeps them now;
//! - random fault schedules of every kind keep them: a fixed seed per kind, and a seed
//!   that changes per run (printed, so a failure is reproducible with
//!   `dmpc chaos SCENARIO --schedules N --seed S`).

use dmpc_runtime::sim::chaos::{chaos, check, ScheduleFile};
use dmpc_runtime::sim::{simulate, Outcome, Schedule, SimConfig};
use dmpc_runtime::{with_team, Result, WithTeam};
use dmpc_scenario::team_scenario::{Clock, RunSettings};
use dmpc_scenario::RunOverrides;
use mpc::team_kind::{TeamKind, TrueTeam};
use std::path::PathBuf;

fn scenario(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/scenarios")
        .join(name)
}

fn team(name: &str, steps: Option<usize>) -> dmpc_scenario::TeamRun {
    let overrides = RunOverrides {
        steps,
        clock: Some(Clock::Lockstep),
        ..RunOverrides::default()
    };
    dmpc_scenario::load_team_run(&scenario(name), &overrides).unwrap()
}

/// One schedule, and the fault-free run beside it.
struct Run(Schedule);
impl WithTeam for Run {
    type Out = (Outcome, Outcome, RunSettings);
    fn run<K: TeamKind, T: TrueTeam>(
        self,
        kind: K,
        world: T,
        run: &RunSettings,
    ) -> Result<Self::Out> {
        let cfg = SimConfig::default();
        let baseline = simulate(&kind, &world, run, &cfg, &Schedule::default());
        let o = simulate(&kind, &world, run, &cfg, &self.0);
        Ok((o, baseline, run.clone()))
    }
}

/// The in-process Algorithm 4.1 without solver time limits (the simulator sets none:
/// under load a wall-clock limit would make either run depend on the machine).
struct InProcess;
impl WithTeam for InProcess {
    type Out = mpc::team_kind::KindRun;
    fn run<K: TeamKind, T: TrueTeam>(
        self,
        mut kind: K,
        mut world: T,
        run: &RunSettings,
    ) -> Result<Self::Out> {
        Ok(mpc::team_kind::run_in_process(
            &mut kind, &mut world, run.steps, run.seed,
        )?)
    }
}

fn equal_to_in_process(name: &str, steps: usize) {
    let team = team(name, Some(steps));
    let reference = with_team(&team, InProcess).unwrap();
    let (o, _, _) = with_team(&team, Run(Schedule::default())).unwrap();
    assert!(o.failures.is_empty(), "{name}: {:?}", o.failures);
    assert!(o.hung.is_none(), "{name}: {:?}", o.hung);
    let plant = o.plant.clone().expect("the plant finished");
    assert_eq!(o.states.len(), reference.states.len(), "{name}: steps");
    for (k, (a, b)) in o.states.iter().zip(&reference.states).enumerate() {
        assert_eq!(
            o.controls[k], reference.controls[k],
            "{name}: the controls of step {k}"
        );
        assert_eq!(a, b, "{name}: the states of step {k}");
    }
    assert_eq!(plant.violations, reference.violations, "{name}");
    assert_eq!(plant.state_digest, reference.digest, "{name}");
    assert_eq!(o.stand_ins + o.continuations + o.skips, 0, "{name}");
}

#[test]
fn six_mass_equals_in_process() {
    equal_to_in_process("six-mass.toml", 20);
}

#[test]
fn six_mass_delays_equals_in_process() {
    equal_to_in_process("six-mass-delays.toml", 20);
}

#[test]
fn uav_team_equals_in_process() {
    equal_to_in_process("uav-team.toml", 12);
}

#[test]
fn uav_team_delays_equals_in_process() {
    equal_to_in_process("uav-team-delays.toml", 12);
}

#[test]
fn rovers_equal_in_process() {
    equal_to_in_process("rovers-2.toml", 12);
}

#[test]
fn every_regression_schedule_keeps_the_invariants() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/chaos");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    files.sort();
    assert!(
        files.len() >= 9,
        "the regression schedules are in {}",
        dir.display()
    );
    for path in files {
        let f = ScheduleFile::parse(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert!(!f.schedule.faults.is_empty(), "{}", path.display());
        let (o, baseline, run) = with_team(&team(&f.scenario, f.steps), Run(f.schedule)).unwrap();
        let problems = check(&o, &baseline, &run);
        assert!(problems.is_empty(), "{}: {problems:?}", path.display());
    }
}

/// `n` schedules of the seed, on the scenario's steps (or `steps`).
struct Chaos(usize, u64);
impl WithTeam for Chaos {
    type Out = dmpc_runtime::sim::chaos::ChaosSummary;
    fn run<K: TeamKind, T: TrueTeam>(
        self,
        kind: K,
        world: T,
        run: &RunSettings,
    ) -> Result<Self::Out> {
        Ok(chaos(
            &kind,
            &world,
            run,
            &SimConfig::default(),
            self.0,
            self.1,
        ))
    }
}

/// A seed that changes per run, printed with how to rerun it.
fn per_run_seed(name: &str, n: usize) -> u64 {
    let seed = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    eprintln!("{name}: per-run seed {seed} (dmpc chaos deploy/scenarios/{name} --schedules {n} --seed {seed})");
    seed
}

fn keeps_invariants(name: &str, fixed_seed: u64, n: usize, steps: Option<usize>) {
    let team = team(name, steps);
    for seed in [fixed_seed, per_run_seed(name, n)] {
        let s = with_team(&team, Chaos(n, seed)).unwrap();
        assert_eq!(s.schedules, n);
        assert!(
            s.faults.values().sum::<usize>() >= n,
            "{name}, seed {seed}: every schedule injects a fault: {:?}",
            s.faults
        );
        assert!(
            s.failures == 0,
            "{name}, seed {seed}: {} failing schedule(s), shrunk: {}",
            s.failures,
            serde_json::to_string_pretty(&s.failing).unwrap()
        );
    }
}

#[test]
fn six_mass_keeps_the_invariants_under_faults() {
    keeps_invariants("six-mass.toml", 34, 150, None);
}

#[test]
fn six_mass_delays_keeps_the_invariants_under_faults() {
    keeps_invariants("six-mass-delays.toml", 34, 150, None);
}

#[test]
fn uav_team_keeps_the_invariants_under_faults() {
    keeps_invariants("uav-team.toml", 34, 15, None);
}

#[test]
fn uav_team_delays_keeps_the_invariants_under_faults() {
    keeps_invariants("uav-team-delays.toml", 34, 15, None);
}

#[test]
fn rovers_keep_the_invariants_under_faults() {
    keeps_invariants("rovers-2.toml", 34, 15, None);
}
