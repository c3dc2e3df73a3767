//! One interface for every team kind (`mpc::team_kind`), run by the protocol's machines
//! on the simulator: the digest of a lockstep run is of exactly its numbers, a
//! planning-order change acts from its step on, and Theorem 4.1 holds with the
//! coordinator lost (every subsystem flies its candidate continuation). The processes'
//! lockstep runs equal these runs bit for bit (tests/runtime.rs).

use dmpc_runtime::closed_loop::simulate_team;
use dmpc_runtime::sim::{lockstep, simulate, Action, Fault, Outcome, Schedule, SimConfig, Who};
use dmpc_runtime::Failure;
use dmpc_scenario::run_file::RunSettings;
use mpc::dmpc::{Method, TeamDesign, TeamSimConfig};
use mpc::milp::MilpSettings;
use mpc::sets::SampleMode;
use mpc::solver::SolverSettings;
use mpc::team_kind::masses::{MassTeam, TrueMasses};
use mpc::team_kind::uav::{TrueUavs, UavTeam};
use mpc::team_kind::{StateDigest, TeamKind, TrueTeam};
use nalgebra::DVector;

use crate::common;

fn digest_of(states: &[Vec<Vec<f64>>], controls: &[Vec<Vec<f64>>]) -> String {
    let mut d = StateDigest::default();
    for (s, u) in states.iter().zip(controls) {
        s.iter().for_each(|x| d.add(x));
        u.iter().for_each(|x| d.add(x));
    }
    d.hex()
}

#[test]
fn the_digest_is_of_the_runs_numbers_and_a_reorder_acts_from_its_step() {
    let spec = common::masses(3, 0.1);
    let order = vec![2, 0, 1];
    let x0: Vec<DVector<f64>> = (0..3)
        .map(|p| DVector::from_vec(vec![0.2 - 0.15 * p as f64, 0.0]))
        .collect();
    let steps = 12;
    let world = TrueMasses::new(&spec, &x0, vec![None; 3], None, SampleMode::Uniform).unwrap();
    let kind = |reorder| MassTeam::new(&spec, &order, reorder, None, SolverSettings::default());
    let run = lockstep(&kind(vec![(5, vec![0, 1, 2])]).unwrap(), &world, steps, 11).unwrap();
    let plain = lockstep(&kind(Vec::new()).unwrap(), &world, steps, 11).unwrap();
    assert_eq!(run.infeasible_at, None);
    assert_eq!(run.states.len(), steps);
    assert_eq!(run.violations, 0);
    // the digest is of exactly these numbers: recomputing it agrees, changing one bit
    // changes it
    assert_eq!(digest_of(&run.states, &run.controls), run.digest);
    let mut bent = run.states.clone();
    bent[3][1][0] = f64::from_bits(bent[3][1][0].to_bits() ^ 1);
    assert_ne!(digest_of(&bent, &run.controls), run.digest);
    // the new order plans step 5 on: the steps before are those of the old order
    assert_eq!(run.controls[..5], plain.controls[..5]);
    assert_ne!(run.controls[5..], plain.controls[5..]);
    // every step after the first solved all three subproblems, in the order of the step
    let planned: Vec<Vec<usize>> = run
        .solve_times
        .iter()
        .map(|t| t.iter().map(|(p, _)| *p).collect())
        .collect();
    assert_eq!(planned[0], vec![2, 0, 1]);
    assert_eq!(planned[4], vec![0, 1, 2]);
}

/// The coordinator SIGKILLed at `step` (restarted `restart_ms` later, or never).
fn coordinator_lost(seed: u64, step: u64, restart_ms: Option<f64>) -> Schedule {
    Schedule {
        seed,
        faults: vec![Fault {
            step,
            after_ms: 0.0,
            action: Action::Kill {
                who: Who::Coordinator,
                restart_ms,
            },
        }],
        ..Schedule::default()
    }
}

fn lost_run<K: TeamKind, T: TrueTeam>(
    kind: &K,
    world: &T,
    steps: usize,
    seed: u64,
    schedule: &Schedule,
) -> Outcome {
    // paced, as the conformance tests: a restarted coordinator then finds the run
    // under way (unpaced, continuations fly the rest of a short run in milliseconds)
    let run = RunSettings {
        pace_ms: 10.0,
        ..dmpc_runtime::sim::lockstep_settings(steps, seed)
    };
    simulate(kind, world, &run, &SimConfig::default(), schedule)
}

/// Theorem 4.1 without a coordinator (issue 16, item 4): when no one sequences the team,
/// every subsystem flies its candidate continuation, unchecked against the others'
/// plans; together they keep every true constraint, under random bounded disturbances
/// (vertex sampling: the worst case of the bound), and the team plans again once a
/// coordinator is back.
#[test]
fn candidate_continuations_without_a_coordinator_keep_the_constraints() {
    let spec = common::masses(4, 0.2);
    let order = vec![0, 1, 2, 3];
    let x0: Vec<DVector<f64>> = (0..4)
        .map(|p| DVector::from_vec(vec![0.075 - 0.05 * p as f64, 0.0]))
        .collect();
    let steps = 40;
    let kind = MassTeam::new(&spec, &order, Vec::new(), None, SolverSettings::default()).unwrap();
    // the restarts come after the loss's detection (up to 100 ms)
    let mut planned_again = 0;
    for (seed, step) in [(1u64, 5), (2, 10), (3, 1)] {
        for restart_ms in [None, Some(150.0), Some(200.0)] {
            for mode in [SampleMode::Uniform, SampleMode::Vertices] {
                let world = TrueMasses::new(&spec, &x0, vec![None; 4], None, mode).unwrap();
                let o = lost_run(
                    &kind,
                    &world,
                    steps,
                    seed,
                    &coordinator_lost(seed, step, restart_ms),
                );
                let what = format!("seed {seed}, lost at {step}, restart {restart_ms:?}, {mode:?}");
                assert!(o.completed(), "{what}: {:?} {:?}", o.failures, o.hung);
                assert_eq!(o.infeasible_at, None, "{what}");
                assert_eq!(o.violations, 0, "{what}");
                assert_eq!(o.states.len(), steps, "{what}");
                let last = o.solves.iter().map(|s| s.0).max().unwrap_or(0);
                if restart_ms.is_none() {
                    assert!(o.continuations >= 4, "{what}: {}", o.continuations);
                    assert!(last < step, "{what}: solved step {last}");
                } else if o.continuations > 0 && last == steps as u64 - 1 {
                    planned_again += 1;
                }
            }
        }
    }
    // with a coordinator back after the continuations began, the team solves its
    // subproblems again
    assert!(planned_again >= 3, "{planned_again}");
    // the continuations are not the solves: a run that loses its coordinator differs
    let world = TrueMasses::new(&spec, &x0, vec![None; 4], None, SampleMode::Uniform).unwrap();
    let with = lost_run(&kind, &world, 20, 9, &coordinator_lost(9, 5, Some(3000.0)));
    let without = lockstep(&kind, &world, 20, 9).unwrap();
    assert_eq!(with.states[..6], without.states[..6]);
    assert_ne!(digest_of(&with.states, &with.controls), without.digest);
}

/// The same for a UAV team: continuations of variable-horizon plans arrive (each one
/// step sooner), apart by the planned separation, with no violation.
#[test]
fn uav_continuations_without_a_coordinator_arrive_safely() {
    let d = common::uav_team(3, 2, 0.6);
    let first = MilpSettings {
        first_feasible: true,
        ..MilpSettings::default()
    };
    let kind = UavTeam::new(d.clone(), Vec::new(), first, MilpSettings::default());
    let world = TrueUavs::new(d.clone(), Vec::new(), SampleMode::Vertices).unwrap();
    for (seed, step, restart_ms) in [(3u64, 3, None), (5, 8, Some(3000.0))] {
        let o = lost_run(
            &kind,
            &world,
            60,
            seed,
            &coordinator_lost(seed, step, restart_ms),
        );
        let what = format!("seed {seed}, lost at {step}");
        assert!(o.completed(), "{what}: {:?} {:?}", o.failures, o.hung);
        assert_eq!(o.violations, 0, "{what}");
        assert!(o.continuations > 0, "{what}");
        let summary = o.plant.unwrap().summary;
        assert!(summary.mission_over, "{what}: {summary:?}");
        assert_eq!(summary.kind["separation_violations"], 0, "{what}");
    }
}

/// A reorder the simulation cannot apply is refused, not skipped: step 0 (the initial
/// centralized solve has no order) and an order that is not a permutation.
#[test]
fn unusable_reorders_are_refused() {
    let spec = common::masses(3, 0.1);
    let design = TeamDesign::new(&spec, &[0, 1, 2]).unwrap();
    use mpc::error::InputError;
    use mpc::MpcError;
    for (reorder, expected) in [
        (
            vec![(0, vec![2, 1, 0])],
            MpcError::InvalidInput(InputError::ReorderAtStart),
        ),
        (
            vec![(4, vec![0, 0, 1])],
            MpcError::InvalidInput(InputError::PlanningOrder {
                order: vec![0, 0, 1],
                subsystems: 3,
            }),
        ),
    ] {
        let cfg = TeamSimConfig {
            method: Method::Decentralized,
            x0: vec![DVector::zeros(2); 3],
            steps: 6,
            mode: SampleMode::Uniform,
            settings: SolverSettings::default(),
            reorder,
        };
        match simulate_team(&design, &cfg, 1) {
            Err(Failure::Mpc(e)) => assert_eq!(e, expected),
            other => panic!("expected {expected:?}, got {:?}", other.map(|_| ())),
        }
    }
}
