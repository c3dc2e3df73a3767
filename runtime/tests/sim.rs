//! The protocol's machines in the deterministic simulator:
//! - with no faults a lockstep run's numbers (every state and control, `state_digest`)
//!   do not depend on the latencies and solve times, for every team kind (the processes'
//!   lockstep runs equal them bit for bit: tests/runtime.rs, tests/conformance.rs);
//! - every schedule that once broke an invariant (`tests/chaos/*.json`, each with what
//!   it found and what fixed it) keeps them now;
//! - random fault schedules of every kind keep them: a fixed seed per kind, and a seed
//!   that changes per run (printed, so a failure is reproducible with
//!   `dmpc chaos SCENARIO --schedules N --seed S`).

use dmpc_runtime::sim::chaos::{chaos, check, ScheduleFile};
use dmpc_runtime::sim::{simulate, Outcome, Schedule, SimConfig};
use dmpc_runtime::{with_team, Result, WithTeam};
use dmpc_scenario::run_file::{Clock, RunSettings};
use dmpc_scenario::RunOverrides;
use mpc::team_kind::{TeamKind, TrueTeam};
use std::path::PathBuf;

fn scenario(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/scenarios")
        .join(name)
}

fn team(name: &str, steps: Option<usize>) -> dmpc_scenario::LoadedTeam {
    let overrides = RunOverrides {
        steps,
        clock: Some(Clock::Lockstep),
        ..RunOverrides::default()
    };
    dmpc_scenario::load_team_run(&scenario(name), &overrides).unwrap()
}

/// One schedule (every agent's plans replayed after it), and the fault-free run beside
/// it.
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
        let fault_free = Schedule {
            hosts: self.0.hosts.clone(),
            ..Schedule::default()
        };
        let baseline = simulate(&kind, &world, run, &cfg, &fault_free);
        let replaying = SimConfig {
            replay: true,
            ..cfg
        };
        let o = simulate(&kind, &world, run, &replaying, &self.0);
        Ok((o, baseline, run.clone()))
    }
}

/// The fault-free run on other latencies and solve times (seed, hop, solve means; the
/// solves stay within the shortest deadline shipped, six-mass-delays' 12 ms).
struct Slower;
impl WithTeam for Slower {
    type Out = (Outcome, dmpc_runtime::sim::AnyKindRun);
    fn run<K: TeamKind, T: TrueTeam>(
        self,
        kind: K,
        world: T,
        run: &RunSettings,
    ) -> Result<Self::Out> {
        let cfg = SimConfig {
            hop_us: 300.0,
            hop_jitter_us: 200.0,
            solve_ms: 3.0,
            ..SimConfig::default()
        };
        let o = simulate(
            &kind,
            &world,
            run,
            &cfg,
            &Schedule {
                seed: 987_654,
                ..Schedule::default()
            },
        );
        Ok((
            o,
            dmpc_runtime::sim::erase(dmpc_runtime::sim::lockstep_with(&kind, &world, run)?),
        ))
    }
}

/// A lockstep run's numbers do not depend on the machine's timing: every state and
/// control bit for bit, and the digest, whatever the latencies and solve times drawn;
/// and [`dmpc_runtime::sim::lockstep`] reports exactly the run the plant refereed.
fn independent_of_timing(name: &str, steps: usize) {
    let team = team(name, Some(steps));
    let (a, _, _) = with_team(&team, Run(Schedule::default())).unwrap();
    let (b, l) = with_team(&team, Slower).unwrap();
    for o in [&a, &b] {
        assert!(o.failures.is_empty(), "{name}: {:?}", o.failures);
        assert!(o.hung.is_none(), "{name}: {:?}", o.hung);
        assert_eq!(o.stand_ins + o.continuations + o.skips, 0, "{name}");
    }
    assert!(a.virtual_s < b.virtual_s, "{name}: the timings differ");
    assert!(!a.states.is_empty(), "{name}");
    assert_eq!(a.states.len(), b.states.len(), "{name}: steps");
    for k in 0..a.states.len() {
        assert_eq!(
            a.controls[k], b.controls[k],
            "{name}: the controls of step {k}"
        );
        assert_eq!(a.states[k], b.states[k], "{name}: the states of step {k}");
    }
    let (pa, pb) = (a.plant.clone().unwrap(), b.plant.clone().unwrap());
    assert_eq!(pa.state_digest, pb.state_digest, "{name}");
    assert_eq!(l.digest, pa.state_digest, "{name}");
    assert_eq!(l.states, a.states, "{name}");
    assert_eq!(l.violations, pa.violations, "{name}");
    assert_eq!(l.margins.len(), l.states.len(), "{name}");
    assert_eq!(l.summary.as_ref(), Some(&pa.summary), "{name}");
}

#[test]
fn six_mass_is_independent_of_timing() {
    independent_of_timing("six-mass.toml", 20);
}

#[test]
fn six_mass_delays_is_independent_of_timing() {
    independent_of_timing("six-mass-delays.toml", 20);
}

#[test]
fn uav_team_is_independent_of_timing() {
    independent_of_timing("uav-team.toml", 12);
}

#[test]
fn uav_team_delays_is_independent_of_timing() {
    independent_of_timing("uav-team-delays.toml", 12);
}

#[test]
fn rovers_are_independent_of_timing() {
    independent_of_timing("rovers-2.toml", 12);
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
        files.len() >= 16,
        "the regression schedules are in {}",
        dir.display()
    );
    for path in files {
        let f = ScheduleFile::parse(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert!(!f.schedule.faults.is_empty(), "{}", path.display());
        let (o, baseline, run) = with_team(&team(&f.scenario, f.steps), Run(f.schedule)).unwrap();
        let problems = check(&o, &baseline, &run);
        assert!(problems.is_empty(), "{}: {problems:?}", path.display());
        // every solve and continuation was replayed (the check found them identical),
        // but those the schedule made fail
        assert_eq!(
            o.replayed,
            o.solves.len() - o.solver_failures + o.continuations,
            "{}",
            path.display()
        );
    }
}

/// `n` schedules of the seed, the agents on the hosts given (empty: one host), every
/// plan replayed or not.
struct Chaos(usize, u64, Vec<u32>, bool);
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
            &SimConfig {
                replay: self.3,
                ..SimConfig::default()
            },
            self.0,
            self.1,
            &self.2,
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

/// `replay`: every agent's plans replayed after each run ([`SimConfig::replay`]; off
/// for the UAV teams in CI, where it doubles the MILP solves: `dmpc chaos` replays).
fn keeps_invariants(name: &str, fixed_seed: u64, n: usize, hosts: &[u32], replay: bool) {
    let team = team(name, None);
    for seed in [fixed_seed, per_run_seed(name, n)] {
        let s = with_team(&team, Chaos(n, seed, hosts.to_vec(), replay)).unwrap();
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
    keeps_invariants("six-mass.toml", 34, 150, &[], true);
}

#[test]
fn six_mass_delays_keeps_the_invariants_under_faults() {
    keeps_invariants("six-mass-delays.toml", 34, 150, &[], true);
}

/// The six masses split 3 + 3 over two hosts (`deploy/hosts/loopback-2.toml`'s
/// placement): samples cross a simulated link, and partitions and link delays are
/// drawn beside the process faults.
#[test]
fn six_mass_on_two_hosts_keeps_the_invariants_under_faults() {
    let hosts = [0, 0, 0, 1, 1, 1];
    keeps_invariants("six-mass.toml", 35, 100, &hosts, true);
    keeps_invariants("six-mass-delays.toml", 35, 100, &hosts, true);
}

#[test]
fn uav_team_keeps_the_invariants_under_faults() {
    keeps_invariants("uav-team.toml", 34, 15, &[], false);
}

#[test]
fn uav_team_delays_keeps_the_invariants_under_faults() {
    keeps_invariants("uav-team-delays.toml", 34, 15, &[], false);
}

#[test]
fn rovers_keep_the_invariants_under_faults() {
    keeps_invariants("rovers-2.toml", 34, 15, &[], true);
}

/// A schedule the simulator cannot run is refused with the reason, not run on
/// something else: hosts not one per agent, a gap in the host numbers, a network fault
/// on a host that does not exist, an agent fault on a subsystem that does not exist.
#[test]
fn unusable_schedules_are_refused() {
    use dmpc_runtime::sim::{check_schedule, Action, Fault, Who};
    let fault = |action| Fault {
        step: 3,
        after_ms: 0.0,
        action,
    };
    let with = |hosts: Vec<u32>, faults: Vec<Fault>| Schedule {
        seed: 1,
        faults,
        hosts,
    };
    assert!(check_schedule(6, &with(vec![0, 0, 0, 1, 1, 1], Vec::new())).is_ok());
    for (s, needle) in [
        (with(vec![0, 1], Vec::new()), "2 entries for a team of 6"),
        (
            with(vec![0, 0, 0, 2, 2, 2], Vec::new()),
            "host 1 runs no agent",
        ),
        (
            with(
                Vec::new(),
                vec![fault(Action::Partition {
                    host: 1,
                    for_ms: 10.0,
                })],
            ),
            "a partition fault on host 1, of 1 host(s)",
        ),
        (
            with(
                Vec::new(),
                vec![fault(Action::Kill {
                    who: Who::Agent(6),
                    restart_ms: None,
                })],
            ),
            "a kill_agent fault on subsystem 6, of 6",
        ),
        (
            with(
                Vec::new(),
                vec![fault(Action::DisturbanceBeyondW {
                    scale: f64::NAN,
                    steps: 3,
                })],
            ),
            "needs a positive finite scale and at least 1 step (got scale NaN, 3 step(s))",
        ),
        (
            with(
                Vec::new(),
                vec![fault(Action::DisturbanceBeyondW {
                    scale: 2.0,
                    steps: 0,
                })],
            ),
            "(got scale 2, 0 step(s))",
        ),
    ] {
        let e = check_schedule(6, &s).unwrap_err();
        assert!(e.contains(needle), "{e}");
    }
    // the simulator says so as a failure of the run
    let (o, _, _) = with_team(
        &team("six-mass.toml", Some(5)),
        Run(with(vec![0, 1], Vec::new())),
    )
    .unwrap();
    assert!(
        o.failures.iter().any(|(_, e)| e.contains("2 entries")),
        "{:?}",
        o.failures
    );
}

/// Theorem 4.1's assumption broken on purpose: the plant draws from 3 W for 20 steps.
/// The referee counts the draws that left W, the run says so, and its consequences are
/// not counted as failures (the theorem promises nothing there); every other invariant
/// still holds. The fault-free run draws nothing outside W, and an outcome that reports
/// draws outside W with no fault to explain them fails the check.
#[test]
fn a_disturbance_beyond_w_is_said_so_rather_than_passed() {
    use dmpc_runtime::sim::{Action, Fault};
    let beyond = |scale: f64| Schedule {
        seed: 4,
        faults: vec![Fault {
            step: 2,
            after_ms: 0.0,
            action: Action::DisturbanceBeyondW { scale, steps: 20 },
        }],
        hosts: Vec::new(),
    };
    let (o, baseline, run) = with_team(&team("six-mass.toml", Some(30)), Run(beyond(3.0))).unwrap();
    assert_eq!(baseline.disturbances_outside_w(), 0);
    assert!(baseline.broken_assumption().is_none());
    // uniform draws of 3 W (W_p = {0} × [−0.2, 0.2]): two in three leave W, six
    // subsystems a step, until the run stops (at step 7 on this seed: a subproblem with
    // no feasible plan, which the coordinator reports as Theorem 4.1's assumptions not
    // holding)
    let outside = o.disturbances_outside_w();
    assert!(outside >= 6, "{outside} draws outside W");
    let said = o.broken_assumption().expect("the run says so");
    assert!(
        said.contains(&format!("{outside} disturbance draw(s) outside W")),
        "{said}"
    );
    assert!(o.hung.is_none(), "{:?}", o.hung);
    // what the theorem does not cover, seen happening: the plans could not absorb 3 W
    assert!(
        o.violations > 0 || o.infeasible_at.is_some() || o.fallbacks > baseline.fallbacks,
        "{said}"
    );
    let problems = check(&o, &baseline, &run);
    assert!(problems.is_empty(), "{problems:?}");
    // scale 1: W itself; nothing leaves it, the run is checked as any other
    let (same, baseline, run) =
        with_team(&team("six-mass.toml", Some(30)), Run(beyond(1.0))).unwrap();
    assert_eq!(same.disturbances_outside_w(), 0);
    assert!(same.broken_assumption().is_none());
    assert_eq!(same.states, baseline.states);
    assert!(check(&same, &baseline, &run).is_empty());
    // draws outside W that no fault explains: the referee's check or the sampler is wrong
    let mut unexplained = baseline.clone();
    if let Some(d) = unexplained.plant.as_mut() {
        d.summary.disturbances_outside_w = 2;
        d.summary.first_outside_w = Some(3);
    }
    let problems = check(&unexplained, &baseline, &run);
    assert!(
        problems
            .iter()
            .any(|p| p.contains("2 disturbance(s) outside W, and no fault scaled them")),
        "{problems:?}"
    );
}
