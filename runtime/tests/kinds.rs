//! The trait-level conformance suite ([`dmpc_runtime::conformance`]) for every kind of
//! the kind table, each from its shipped scenario; the example kind
//! (`runtime/examples/platoon.rs`) runs the same suite.

use dmpc_scenario::{KindScenario, KIND_NAMES};
use std::path::Path;

/// The kind `S` of the shipped scenario `file` (under `deploy/scenarios/`), both sides.
fn from_scenario<S: KindScenario>(file: &str) -> (S::Kind, S::World) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/scenarios")
        .join(file);
    let text = std::fs::read_to_string(&path).unwrap();
    let s = S::load(&text, &path, None).unwrap_or_else(|e| panic!("{e}"));
    (
        s.planners().unwrap_or_else(|e| panic!("{e}")),
        s.plant().unwrap_or_else(|e| panic!("{e}")),
    )
}

dmpc_runtime::kind_conformance!(masses, || from_scenario::<
    dmpc_scenario::mass_scenario::MassLoaded,
>("six-mass.toml"));
dmpc_runtime::kind_conformance!(masses_with_delays, || from_scenario::<
    dmpc_scenario::mass_scenario::MassLoaded,
>("six-mass-delays.toml"));
dmpc_runtime::kind_conformance!(uav_team, || from_scenario::<
    dmpc_scenario::uav_scenario::UavLoaded,
>("uav-team.toml"));
dmpc_runtime::kind_conformance!(uav_team_with_delays, || from_scenario::<
    dmpc_scenario::uav_scenario::UavLoaded,
>("uav-team-delays.toml"));
dmpc_runtime::kind_conformance!(rover_team, || from_scenario::<
    dmpc_scenario::rover_scenario::RoverLoaded,
>("rovers-2.toml"));

/// Every kind of the kind table is instantiated above.
#[test]
fn every_kind_of_the_table_runs_the_suite() {
    let tested = [
        <dmpc_scenario::mass_scenario::MassLoaded as KindScenario>::NAME,
        <dmpc_scenario::uav_scenario::UavLoaded as KindScenario>::NAME,
        <dmpc_scenario::rover_scenario::RoverLoaded as KindScenario>::NAME,
    ];
    for name in KIND_NAMES {
        assert!(
            tested.contains(name),
            "kind {name} has no conformance tests"
        );
    }
}
