//! Multi-UAV decentralized MPC with collision avoidance (thesis Sections 4.6–4.7): teams
//! from the thesis's instance generator fly to their goals with no infeasible subproblem;
//! at every sample each pair is at least L′ apart (the margins of (4.7) hold against
//! worst-case disturbances), and between samples at least L; an in-flight goal change
//! (Section 4.7.3) keeps every subproblem feasible.

use crate::common;

use crate::simulate_uav_team;
use mpc::milp::MilpSettings;
use mpc::sets::SampleMode;
use mpc::uav_team::{GoalChange, UavMethod, UavRunSettings, UavTeamDesign};

fn team(count: usize, seed: u64) -> UavTeamDesign {
    common::uav_team(count, seed, 0.75)
}

fn first() -> MilpSettings {
    MilpSettings {
        first_feasible: true,
        ..MilpSettings::default()
    }
}

fn online() -> MilpSettings {
    MilpSettings {
        rel_gap: 1e-3,
        ..MilpSettings::default()
    }
}

#[test]
fn position_margins_follow_the_nilpotent_candidate() {
    let d = team(2, 1);
    // a(1) = max |e_xᵀ B w| = T²/2 · 0.035; a(2) adds |e_xᵀ (A + BK) B w|; constant after
    assert!((d.margin[1] - 0.5 * 0.035).abs() < 1e-12, "{:?}", d.margin);
    assert!(d.margin[2] > d.margin[1]);
    assert!((d.margin[3] - d.margin[2]).abs() < 1e-12);
    assert!((d.axis_speed - 0.7).abs() < 1e-6 && (d.axis_force - 0.35).abs() < 1e-6);
}

#[test]
fn decentralized_teams_reach_their_goals_keeping_separation() {
    for (count, seed, mode) in [
        (2usize, 1u64, SampleMode::Uniform),
        (3, 2, SampleMode::Vertices),
        (4, 3, SampleMode::Uniform),
    ] {
        let d = team(count, seed);
        let run = simulate_uav_team(
            &d,
            UavMethod::Decentralized,
            &UavRunSettings {
                max_steps: 45,
                mode,
                seed,
                first: first(),
                settings: online(),
                goal_changes: &[],
            },
        )
        .unwrap();
        assert!(
            run.infeasible_at.is_none(),
            "P = {count}: {:?}",
            run.infeasible_at
        );
        assert!(
            run.arrived_at.iter().all(Option::is_some),
            "P = {count}: {:?}",
            run.arrived_at
        );
        assert_eq!(run.true_violations, 0);
        // at the samples the plans' L′ holds for the true positions
        assert!(
            run.min_sample_separation >= 0.75 - 1e-6,
            "P = {count}: {}",
            run.min_sample_separation
        );
        assert_eq!(
            run.separation_violations, 0,
            "P = {count}: {}",
            run.min_continuous_separation
        );
    }
}

#[test]
fn centralized_and_decentralized_agree_on_a_pair() {
    let d = team(2, 4);
    // the same run, the same disturbances, for both methods
    let settings = UavRunSettings {
        max_steps: 45,
        mode: SampleMode::Uniform,
        seed: 4,
        first: first(),
        settings: online(),
        goal_changes: &[],
    };
    let c = simulate_uav_team(&d, UavMethod::Centralized, &settings).unwrap();
    let dm = simulate_uav_team(&d, UavMethod::Decentralized, &settings).unwrap();
    for r in [&c, &dm] {
        assert!(r.infeasible_at.is_none() && r.arrived_at.iter().all(Option::is_some));
        assert!(r.min_sample_separation >= 0.75 - 1e-6);
    }
    // DMPC solves a more constrained problem: its flights are no shorter than CMPC's by
    // more than the suboptimality of CMPC's own gap (none here)
    let total =
        |r: &mpc::uav_team::UavTeamRun| r.arrived_at.iter().map(|a| a.unwrap()).sum::<usize>();
    assert!(
        total(&dm) + 1 >= total(&c),
        "DMPC {:?} vs CMPC {:?}",
        dm.arrived_at,
        c.arrived_at
    );
}

#[test]
fn in_flight_goal_change_stays_feasible() {
    let d = team(3, 5);
    let change = GoalChange {
        step: 3,
        uav: 2,
        goal: [0.0, 8.0],
    };
    let run = simulate_uav_team(
        &d,
        UavMethod::Decentralized,
        &UavRunSettings {
            max_steps: 50,
            mode: SampleMode::Uniform,
            seed: 5,
            first: first(),
            settings: online(),
            goal_changes: &[change],
        },
    )
    .unwrap();
    assert!(run.infeasible_at.is_none(), "{:?}", run.infeasible_at);
    assert!(
        run.arrived_at.iter().all(Option::is_some),
        "{:?}",
        run.arrived_at
    );
    let k = run.arrived_at[2].unwrap();
    let r = run.positions[k][2];
    assert!(
        (r[0] - 0.0).abs() <= 0.3 + 1e-9 && (r[1] - 8.0).abs() <= 0.3 + 1e-9,
        "{r:?}"
    );
    assert!(run.min_sample_separation >= 0.75 - 1e-6);
}
