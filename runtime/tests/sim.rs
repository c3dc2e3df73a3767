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
