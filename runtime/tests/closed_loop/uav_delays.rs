//! UAV teams with delays (Algorithm 4.2 for the MILP subproblems, thesis Section 4.8 and
//! Section 6.3 step 6(c)): each UAV measured and commanded at its own offsets within the
//! step, the others' plans taken to the common instants, the tightening of (4.22).

use crate::common;

use dmpc_runtime::sim::{lockstep, simulate, Action, Fault, Schedule, SimConfig};
use mpc::error::TimingError;
use mpc::milp::MilpSettings;
use mpc::sets::SampleMode;
use mpc::team_kind::uav::UavTeam;
use mpc::team_kind::uav_delayed::TrueDelayedUavs;
use mpc::uav_team::{UavTeamDesign, UavTiming};
use mpc::MpcError;
use nalgebra::DVector;

/// UAV p measured at `p·slot`, commanded `allowance` later.
fn slots(count: usize, slot: f64, allowance: f64, noise: [f64; 4]) -> UavTiming {
    UavTiming {
        measure: (0..count).map(|p| p as f64 * slot).collect(),
        apply: (0..count).map(|p| p as f64 * slot + allowance).collect(),
        noise: DVector::from_row_slice(&noise),
    }
}

fn settings() -> (MilpSettings, MilpSettings) {
    let first = MilpSettings {
        first_feasible: true,
        ..MilpSettings::default()
    };
    let online = MilpSettings {
        rel_gap: 1e-3,
        ..MilpSettings::default()
    };
    (first, online)
}

#[test]
fn delayed_teams_arrive_keeping_every_true_constraint() {
    for (count, seed, mode, noise) in [
        (3usize, 1u64, SampleMode::Uniform, [0.0; 4]),
        (3, 2, SampleMode::Vertices, [0.01, 0.01, 0.005, 0.005]),
        (4, 3, SampleMode::Uniform, [0.01, 0.01, 0.005, 0.005]),
    ] {
        // the thesis instances with room for the larger margins (horizon 30, not 22)
        let spec = mpc::uav_team::UavTeamSpec {
            horizon: 30,
            ..common::uav_spec(count, seed, 0.75)
        };
        let timing = slots(count, 0.22, 0.2, noise);
        let design = UavTeamDesign::with_timing(&spec, &timing).unwrap();
        let (first, online) = settings();
        let kind = UavTeam::new(design.clone(), Vec::new(), first, online);
        let world = TrueDelayedUavs::new(design, Vec::new(), mode).unwrap();
        let run = lockstep(&kind, &world, 60, seed).unwrap();
        let s = run.summary.clone().unwrap();
        assert_eq!(run.infeasible_at, None, "{count} UAVs, seed {seed}");
        assert_eq!(run.violations, 0, "{count} UAVs, seed {seed}: {s:?}");
        assert_eq!(s.kind.left_outside_goal, Some(0), "{s:?}");
        assert!(
            s.kind.arrived_at.iter().all(Option::is_some),
            "{count} UAVs, seed {seed}: {s:?}"
        );
        assert!(s.mission_over, "{s:?}");
        assert!(s.kind.min_continuous_separation >= 0.5, "{s:?}");
    }
}

/// `ε_p` by hand: with exact measurements the estimate error is `−M_D f̃` of the
/// previous interval (position `D²/2 f̃`, velocity `D f̃`); at the common instant `Δ`
/// later it is `e_r + Δ e_v − Δ²/2 f̃'` with an independent `f̃'`, so
/// `ε = (D²/2 + Δ D + Δ²/2)·0.035`.
#[test]
fn position_errors_at_the_common_instants_by_hand() {
    let spec = common::uav_spec(3, 1, 0.75);
    let design = UavTeamDesign::with_timing(&spec, &slots(3, 0.22, 0.2, [0.0; 4])).unwrap();
    let d = design.delays.as_ref().unwrap();
    for (p, delta) in [(0usize, 0.44), (1, 0.22), (2, 0.0)] {
        assert!((d.shift[p] - delta).abs() < 1e-12, "{:?}", d.shift);
        let by_hand = (0.02 + delta * 0.2 + 0.5 * delta * delta) * 0.035;
        assert!(
            (d.position_error[p] - by_hand).abs() < 1e-12,
            "UAV {p}: {} vs {by_hand}",
            d.position_error[p]
        );
    }
    // the speed polygon is tightened by the velocity error D·0.035 along each face
    let speed = &design.vehicles[0].outputs.offsets[0];
    assert!((speed[0] - (0.7 - 0.2 * 0.035)).abs() < 1e-12, "{speed:?}");
    // timing out of order, or past the period, is refused with the reason
    let bad = UavTiming {
        apply: vec![0.2, 0.1, 0.9],
        ..slots(3, 0.22, 0.2, [0.0; 4])
    };
    let err = UavTeamDesign::with_timing(&spec, &bad).unwrap_err();
    assert!(
        matches!(err, MpcError::Timing(TimingError::UavOrder { uav: 1, .. })),
        "{err:?}"
    );
}

/// Theorem 4.1 with delays: from the initial plans on, every UAV's candidate (2.52) is a
/// feasible point of its subproblem at every step (the coordinator's stand-in), so a
/// team that never solves again in time still flies, against extreme disturbances and
/// noise: every agent is late past its deadline at every step, the coordinator stands
/// in for each of them, and the referee finds no violation.
#[test]
fn candidates_stay_feasible_at_every_step() {
    let spec = mpc::uav_team::UavTeamSpec {
        horizon: 30,
        ..common::uav_spec(4, 3, 0.75)
    };
    let timing = slots(4, 0.22, 0.2, [0.01, 0.01, 0.005, 0.005]);
    let design = UavTeamDesign::with_timing(&spec, &timing).unwrap();
    let (first, online) = settings();
    let kind = UavTeam::new(design.clone(), Vec::new(), first, online);
    let world = TrueDelayedUavs::new(design, Vec::new(), SampleMode::Vertices).unwrap();
    let run = dmpc_runtime::sim::lockstep_settings(40, 11);
    let schedule = Schedule {
        seed: 11,
        faults: (0..4)
            .map(|p| Fault {
                step: 1,
                after_ms: 0.0,
                action: Action::Late {
                    subsystem: p,
                    steps: 40,
                    factor: 2.0,
                },
            })
            .collect(),
        ..Schedule::default()
    };
    let o = simulate(&kind, &world, &run, &SimConfig::default(), &schedule);
    assert!(o.completed(), "{:?} {:?}", o.failures, o.hung);
    let done = o.plant.unwrap();
    assert_eq!(done.violations, 0);
    assert!(o.stand_ins > 40, "{}", o.stand_ins);
    let s = done.summary;
    assert!(s.mission_over, "{s:?}");
    assert_eq!(s.kind["left_outside_goal"], 0, "{s:?}");
}
