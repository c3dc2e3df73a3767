//! The simulator with no faults runs the protocol's machines to the numbers of the
//! in-process Algorithm 4.1 (bit for bit, `state_digest`), for every team kind.

use dmpc_runtime::sim::{simulate, Schedule, SimConfig};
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

struct FaultFree;
impl WithTeam for FaultFree {
    type Out = dmpc_runtime::sim::Outcome;
    fn run<K: TeamKind, T: TrueTeam>(
        self,
        kind: K,
        world: T,
        run: &RunSettings,
    ) -> Result<Self::Out> {
        Ok(simulate(
            &kind,
            &world,
            run,
            &SimConfig::default(),
            &Schedule::default(),
        ))
    }
}

fn equal_to_in_process(name: &str, steps: usize) {
    let overrides = RunOverrides {
        steps: Some(steps),
        clock: Some(Clock::Lockstep),
        ..RunOverrides::default()
    };
    let team = dmpc_scenario::load_team_run(&scenario(name), &overrides).unwrap();
    let reference = dmpc_runtime::in_process(&team).unwrap();
    let o = with_team(&team, FaultFree).unwrap();
    assert!(o.failures.is_empty(), "{name}: {:?}", o.failures);
    assert!(o.hung.is_none(), "{name}: {:?}", o.hung);
    let plant = o.plant.clone().expect("the plant finished");
    for (k, (a, b)) in o.states.iter().zip(&reference.states).enumerate() {
        assert_eq!(
            o.controls[k], reference.controls[k],
            "{name}: the controls of step {k}"
        );
        assert_eq!(a, b, "{name}: the states of step {k}");
    }
    assert_eq!(plant.violations, reference.violations, "{name}");
    assert_eq!(plant.state_digest, reference.digest, "{name}");
    assert_eq!(plant.steps as usize, reference.states.len(), "{name}");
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

struct Chaos(usize, u64);
impl WithTeam for Chaos {
    type Out = dmpc_runtime::sim::chaos::ChaosSummary;
    fn run<K: TeamKind, T: TrueTeam>(
        self,
        kind: K,
        world: T,
        run: &RunSettings,
    ) -> Result<Self::Out> {
        Ok(dmpc_runtime::sim::chaos::chaos(
            &kind,
            &world,
            run,
            &SimConfig::default(),
            self.0,
            self.1,
        ))
    }
}

#[test]
#[ignore]
fn explore() {
    let name = std::env::var("SCEN").unwrap_or("six-mass.toml".into());
    let n: usize = std::env::var("N").map(|v| v.parse().unwrap()).unwrap_or(50);
    let overrides = RunOverrides {
        clock: Some(Clock::Lockstep),
        ..RunOverrides::default()
    };
    let team = dmpc_scenario::load_team_run(&scenario(&name), &overrides).unwrap();
    let t = std::time::Instant::now();
    let s = with_team(&team, Chaos(n, 7)).unwrap();
    eprintln!("{:.2} s", t.elapsed().as_secs_f64());
    eprintln!("{}", serde_json::to_string_pretty(&s).unwrap());
}

struct One(dmpc_runtime::sim::Schedule);
impl WithTeam for One {
    type Out = dmpc_runtime::sim::Outcome;
    fn run<K: TeamKind, T: TrueTeam>(
        self,
        kind: K,
        world: T,
        run: &RunSettings,
    ) -> Result<Self::Out> {
        let cfg = SimConfig {
            trace: true,
            ..SimConfig::default()
        };
        Ok(simulate(&kind, &world, run, &cfg, &self.0))
    }
}

#[test]
#[ignore]
fn trace_one() {
    let name = std::env::var("SCEN").unwrap_or("six-mass.toml".into());
    let schedule: dmpc_runtime::sim::Schedule =
        serde_json::from_str(&std::fs::read_to_string(std::env::var("SCHEDULE").unwrap()).unwrap())
            .unwrap();
    let overrides = RunOverrides {
        clock: Some(Clock::Lockstep),
        ..RunOverrides::default()
    };
    let team = dmpc_scenario::load_team_run(&scenario(&name), &overrides).unwrap();
    let o = with_team(&team, One(schedule)).unwrap();
    let filter = std::env::var("WHO").unwrap_or_default();
    for (t, who, e) in &o.trace {
        if matches!(
            e,
            dmpc_runtime::events::Event::Refereed(_) | dmpc_runtime::events::Event::Hop(_)
        ) && filter.is_empty()
        {
            continue;
        }
        if !filter.is_empty() && !who.to_string().contains(&filter) && who.to_string() != "plant" {
            continue;
        }
        eprintln!("{t:10.6} {who:12} {}", serde_json::to_string(e).unwrap());
    }
    eprintln!("failures {:?} hung {:?}", o.failures, o.hung);
}

struct Each(usize, u64);
impl WithTeam for Each {
    type Out = ();
    fn run<K: TeamKind, T: TrueTeam>(self, kind: K, world: T, run: &RunSettings) -> Result<()> {
        for i in 0..self.0 {
            let s = dmpc_runtime::sim::chaos::draw(self.1, i as u64, kind.size(), run);
            let t = std::time::Instant::now();
            let o = simulate(&kind, &world, run, &SimConfig::default(), &s);
            eprintln!(
                "{i:4} {:7.3}s polls {:8} resumes {:6} stand-ins {:4} cont {:4} fail {} {}",
                t.elapsed().as_secs_f64(),
                o.polls,
                o.resumes,
                o.stand_ins,
                o.continuations,
                !o.completed(),
                serde_json::to_string(&s).unwrap()
            );
        }
        Ok(())
    }
}

#[test]
#[ignore]
fn each() {
    let name = std::env::var("SCEN").unwrap_or("six-mass.toml".into());
    let n: usize = std::env::var("N").map(|v| v.parse().unwrap()).unwrap_or(50);
    let overrides = RunOverrides {
        clock: Some(Clock::Lockstep),
        ..RunOverrides::default()
    };
    let team = dmpc_scenario::load_team_run(&scenario(&name), &overrides).unwrap();
    with_team(&team, Each(n, 7)).unwrap();
}

#[test]
#[ignore]
fn timing() {
    let name = std::env::var("SCEN").unwrap_or("six-mass.toml".into());
    let overrides = RunOverrides {
        clock: Some(Clock::Lockstep),
        ..RunOverrides::default()
    };
    let team = dmpc_scenario::load_team_run(&scenario(&name), &overrides).unwrap();
    let t = std::time::Instant::now();
    dmpc_runtime::in_process(&team).unwrap();
    eprintln!("in process {:.3}", t.elapsed().as_secs_f64());
    struct Planners;
    impl WithTeam for Planners {
        type Out = ();
        fn run<K: TeamKind, T: TrueTeam>(self, kind: K, world: T, run: &RunSettings) -> Result<()> {
            let t = std::time::Instant::now();
            for p in 0..kind.size() {
                kind.clone().planner(p).unwrap();
            }
            eprintln!("planners {:.3}", t.elapsed().as_secs_f64());
            let t = std::time::Instant::now();
            let k2 = kind.clone();
            eprintln!("clone {:.6}", t.elapsed().as_secs_f64());
            let t = std::time::Instant::now();
            simulate(
                &k2,
                &world,
                run,
                &SimConfig::default(),
                &dmpc_runtime::sim::Schedule::default(),
            );
            eprintln!("sim {:.3}", t.elapsed().as_secs_f64());
            Ok(())
        }
    }
    with_team(&team, Planners).unwrap();
}
