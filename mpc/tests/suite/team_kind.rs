//! One interface for every team kind (`mpc::team_kind`): Algorithm 4.1 run over the
//! traits in process reproduces, bit for bit, the per-kind simulations — the Section 4.5
//! masses (`simulate_team`), the same with the delays of Section 4.8
//! (`simulate_delayed_team`), and the UAV team of Sections 4.6–4.7 with a goal change
//! (`simulate_uav_team`). The distributed runtime's lockstep runs are checked against
//! the same runner (tests/runtime.rs), so all three agree.

use mpc::dmpc::delays::{simulate_delayed_team, ContinuousSubsystem, DelayedTeam, TeamTiming};
use mpc::dmpc::{simulate_team, Method, TeamDesign, TeamSimConfig};
use mpc::milp::MilpSettings;
use mpc::sets::{ConvexSet, SampleMode};
use mpc::solver::SolverSettings;
use mpc::team_kind::masses::{Delays, MassTeam, TrueMasses};
use mpc::team_kind::uav::{TrueUavs, UavTeam};
use mpc::team_kind::{run_in_process, run_without_coordinator, StateDigest};
use mpc::uav_team::{simulate_uav_team, GoalChange, UavMethod};
use nalgebra::{DMatrix, DVector};

use crate::common;

fn as_vecs(v: &[Vec<f64>]) -> Vec<Vec<f64>> {
    v.to_vec()
}

#[test]
fn masses_through_the_traits_reproduce_simulate_team() {
    let spec = common::masses(3, 0.1);
    let order = vec![2, 0, 1];
    let reorder = vec![(5, vec![0, 1, 2])];
    let x0: Vec<DVector<f64>> = (0..3)
        .map(|p| DVector::from_vec(vec![0.2 - 0.15 * p as f64, 0.0]))
        .collect();
    let steps = 12;
    let reference = simulate_team(
        &TeamDesign::new(&spec, &order).unwrap(),
        &TeamSimConfig {
            method: Method::Decentralized,
            x0: x0.clone(),
            steps,
            mode: SampleMode::Uniform,
            settings: SolverSettings::default(),
            reorder: reorder.clone(),
        },
        11,
    )
    .unwrap();
    let mut kind = MassTeam::new(&spec, &order, reorder, None, SolverSettings::default()).unwrap();
    let mut world = TrueMasses::new(&spec, &x0, vec![None; 3], None, SampleMode::Uniform).unwrap();
    let run = run_in_process(&mut kind, &mut world, steps, 11).unwrap();
    assert_eq!(run.infeasible_at, None);
    assert_eq!(run.states.len(), steps);
    assert_eq!(run.states, reference.states, "states bit for bit");
    assert_eq!(run.controls, reference.controls, "controls bit for bit");
    assert_eq!(run.violations, reference.true_violations);
    assert_eq!(run.fallbacks, reference.fallbacks);
    // the digest is of exactly these numbers: recomputing it agrees, changing one bit
    // changes it
    let mut d = StateDigest::default();
    for (s, u) in run.states.iter().zip(&run.controls) {
        s.iter().for_each(|x| d.add(x));
        u.iter().for_each(|x| d.add(x));
    }
    assert_eq!(d.hex(), run.digest);
    let mut bent = run.states.clone();
    bent[3][1][0] = f64::from_bits(bent[3][1][0].to_bits() ^ 1);
    let mut e = StateDigest::default();
    for (s, u) in bent.iter().zip(&run.controls) {
        s.iter().for_each(|x| e.add(x));
        u.iter().for_each(|x| e.add(x));
    }
    assert_ne!(e.hex(), run.digest);
}

fn delayed_two_masses(force: f64) -> DelayedTeam {
    let spec = common::masses(2, 0.0);
    let sub = ContinuousSubsystem {
        ac: DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]),
        bc: DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
        force: ConvexSet::symmetric_box(DVector::from_element(1, force)),
        noise: ConvexSet::symmetric_box(DVector::from_element(2, 0.002)),
    };
    let timing = TeamTiming {
        period: 1.0,
        measure: vec![0.0, 0.35],
        apply: vec![0.3, 0.65],
    };
    DelayedTeam::new(&spec, &[sub.clone(), sub], &timing, &[0, 1]).unwrap()
}

#[test]
fn delayed_masses_through_the_traits_reproduce_simulate_delayed_team() {
    let team = delayed_two_masses(0.05);
    let x0 = vec![
        DVector::from_vec(vec![0.2, 0.0]),
        DVector::from_vec(vec![-0.05, 0.0]),
    ];
    let steps = 15;
    for compensate in [true, false] {
        let reference =
            simulate_delayed_team(&team, compensate, &x0, steps, SampleMode::Uniform, 5).unwrap();
        let mut kind = MassTeam::new(
            team.design_spec(compensate),
            &team.order,
            Vec::new(),
            Some(Delays {
                team: team.clone(),
                compensate,
            }),
            SolverSettings::default(),
        )
        .unwrap();
        let mut world = TrueMasses::new(
            &team.spec,
            &x0,
            vec![None; 2],
            Some(&team),
            SampleMode::Uniform,
        )
        .unwrap();
        let run = run_in_process(&mut kind, &mut world, steps, 5).unwrap();
        assert_eq!(run.infeasible_at, reference.infeasible_at.map(|k| (k, 0)));
        let states: Vec<Vec<Vec<f64>>> = reference
            .states
            .iter()
            .map(|s| as_vecs(&s.iter().map(|x| x.as_slice().to_vec()).collect::<Vec<_>>()))
            .collect();
        let controls: Vec<Vec<Vec<f64>>> = reference
            .controls
            .iter()
            .map(|s| s.iter().map(|x| x.as_slice().to_vec()).collect())
            .collect();
        assert_eq!(run.states, states, "compensate {compensate}: states");
        assert_eq!(run.controls, controls, "compensate {compensate}: controls");
        assert_eq!(run.violations, reference.true_violations);
    }
}

#[test]
fn uavs_through_the_traits_reproduce_simulate_uav_team_with_a_goal_change() {
    let d = common::uav_team(3, 2, 0.6);
    let first = MilpSettings {
        first_feasible: true,
        ..MilpSettings::default()
    };
    let online = MilpSettings::default();
    let changes = vec![GoalChange {
        step: 4,
        uav: 1,
        goal: [5.0, 2.0],
    }];
    let reference = simulate_uav_team(
        &d,
        UavMethod::Decentralized,
        40,
        SampleMode::Uniform,
        3,
        first,
        online,
        &changes,
    )
    .unwrap();
    let mut kind = UavTeam::new(d.clone(), changes.clone(), first, online);
    let mut world = TrueUavs::new(d.clone(), changes, SampleMode::Uniform).unwrap();
    let run = run_in_process(&mut kind, &mut world, 40, 3).unwrap();
    assert_eq!(run.infeasible_at, None);
    let positions: Vec<Vec<[f64; 2]>> = run
        .states
        .iter()
        .map(|s| s.iter().map(|x| [x[0], x[1]]).collect())
        .collect();
    // the reference lists the start and every state after a step
    assert_eq!(positions[..], reference.positions[..positions.len()]);
    assert_eq!(positions.len() + 1, reference.positions.len());
    let summary = mpc::team_kind::TrueTeam::summary(&mut world, run.states.len());
    assert_eq!(summary.arrived_at.unwrap(), reference.arrived_at);
    assert_eq!(
        summary.min_continuous_separation.unwrap(),
        reference.min_continuous_separation
    );
    assert_eq!(summary.separation_violations, Some(0));
    assert_eq!(run.violations, 0);
}

/// Theorem 4.1 without a coordinator (issue 16, item 4): when no one sequences the team,
/// every subsystem flies its candidate continuation, unchecked against the others'
/// plans; together they keep every true constraint, under random bounded disturbances
/// (vertex sampling: the worst case of the bound), and the team plans again afterwards.
#[test]
fn candidate_continuations_without_a_coordinator_keep_the_constraints() {
    let spec = common::masses(4, 0.2);
    let order = vec![0, 1, 2, 3];
    let x0: Vec<DVector<f64>> = (0..4)
        .map(|p| DVector::from_vec(vec![0.075 - 0.05 * p as f64, 0.0]))
        .collect();
    let steps = 40;
    for (seed, lost) in [(1u64, 5..40), (2, 10..25), (3, 1..40), (4, 15..16)] {
        for mode in [SampleMode::Uniform, SampleMode::Vertices] {
            let mut kind =
                MassTeam::new(&spec, &order, Vec::new(), None, SolverSettings::default()).unwrap();
            let mut world = TrueMasses::new(&spec, &x0, vec![None; 4], None, mode).unwrap();
            let run =
                run_without_coordinator(&mut kind, &mut world, steps, seed, lost.clone()).unwrap();
            assert_eq!(run.infeasible_at, None, "seed {seed}, lost {lost:?}");
            assert_eq!(run.violations, 0, "seed {seed}, lost {lost:?}");
            assert_eq!(run.states.len(), steps);
            // exactly the lost steps flew continuations (each counts as a fallback of
            // every subsystem); the solves after them planned again
            assert!(run.fallbacks >= 4 * lost.len(), "{}", run.fallbacks);
            assert!(run.solve_times[lost.end.min(steps - 1) - 1..]
                .iter()
                .skip(1)
                .all(|t| t.len() == 4));
        }
    }
    // the continuations are not the solves: a run that loses its coordinator differs
    let mut a = MassTeam::new(&spec, &order, Vec::new(), None, SolverSettings::default()).unwrap();
    let mut wa = TrueMasses::new(&spec, &x0, vec![None; 4], None, SampleMode::Uniform).unwrap();
    let mut b = MassTeam::new(&spec, &order, Vec::new(), None, SolverSettings::default()).unwrap();
    let mut wb = TrueMasses::new(&spec, &x0, vec![None; 4], None, SampleMode::Uniform).unwrap();
    let with = run_without_coordinator(&mut a, &mut wa, 20, 9, 5..12).unwrap();
    let without = run_in_process(&mut b, &mut wb, 20, 9).unwrap();
    assert_eq!(with.states[..6], without.states[..6]);
    assert_ne!(with.digest, without.digest);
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
    for (seed, lost) in [(3u64, 3..60), (5, 8..14)] {
        let mut kind = UavTeam::new(d.clone(), Vec::new(), first, MilpSettings::default());
        let mut world = TrueUavs::new(d.clone(), Vec::new(), SampleMode::Vertices).unwrap();
        let run = run_without_coordinator(&mut kind, &mut world, 60, seed, lost.clone()).unwrap();
        assert_eq!(run.infeasible_at, None, "seed {seed}, lost {lost:?}");
        assert_eq!(run.violations, 0, "seed {seed}, lost {lost:?}");
        let summary = mpc::team_kind::TrueTeam::summary(&mut world, run.states.len());
        assert!(
            summary
                .arrived_at
                .as_ref()
                .unwrap()
                .iter()
                .all(Option::is_some),
            "{summary:?}"
        );
        assert_eq!(summary.separation_violations, Some(0));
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
        assert_eq!(simulate_team(&design, &cfg, 1).unwrap_err(), expected);
    }
}
