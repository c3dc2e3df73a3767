//! UAV teams with delays (Algorithm 4.2 for the MILP subproblems, thesis Section 4.8 and
//! Section 6.3 step 6(c)): each UAV measured and commanded at its own offsets within the
//! step, the others' plans taken to the common instants, the tightening of (4.22).

use crate::common;

use mpc::error::TimingError;
use mpc::milp::MilpSettings;
use mpc::sets::SampleMode;
use mpc::team_kind::uav::UavTeam;
use mpc::team_kind::uav_delayed::TrueDelayedUavs;
use mpc::team_kind::{run_in_process, TrueTeam};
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
        let mut kind = UavTeam::new(design.clone(), Vec::new(), first, online);
        let mut world = TrueDelayedUavs::new(design, Vec::new(), mode).unwrap();
        let run = run_in_process(&mut kind, &mut world, 60, seed).unwrap();
        let s = world.summary(run.states.len());
        assert_eq!(run.infeasible_at, None, "{count} UAVs, seed {seed}");
        assert_eq!(run.violations, 0, "{count} UAVs, seed {seed}: {s:?}");
        assert_eq!(s.left_outside_goal, Some(0), "{s:?}");
        assert!(
            s.arrived_at.as_ref().unwrap().iter().all(Option::is_some),
            "{count} UAVs, seed {seed}: {s:?}"
        );
        assert!(s.min_continuous_separation.unwrap() >= 0.5, "{s:?}");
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
/// team that never solves again still flies, against extreme disturbances and noise.
#[test]
fn candidates_stay_feasible_at_every_step() {
    use mpc::team_kind::{Held, Others, TeamKind};
    let spec = mpc::uav_team::UavTeamSpec {
        horizon: 30,
        ..common::uav_spec(4, 3, 0.75)
    };
    let timing = slots(4, 0.22, 0.2, [0.01, 0.01, 0.005, 0.005]);
    let design = UavTeamDesign::with_timing(&spec, &timing).unwrap();
    let (first, online) = settings();
    let mut kind = UavTeam::new(design.clone(), Vec::new(), first, online);
    let mut world = TrueDelayedUavs::new(design, Vec::new(), SampleMode::Vertices).unwrap();
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let np = 4;
    let mut held: Vec<Option<Held<mpc::variable_horizon::VhPlan>>> = vec![None; np];
    let mut commands: Vec<Option<(DVector<f64>, bool)>> = vec![None; np];
    let mut stand_ins = 0;
    for k in 0..40 {
        if k > 0 {
            for (p, c) in commands.iter().enumerate() {
                let (u, leaves) = c.as_ref().map_or((None, false), |(u, l)| (Some(u), *l));
                world.settle(k - 1, p, u, 0.0, leaves).unwrap();
            }
            let r = world.referee(k - 1).unwrap();
            assert!(!r.violated, "step {}: {r:?}", k - 1);
        }
        if world.begin_step(k, &mut rng).unwrap().is_empty() {
            break;
        }
        let est: Vec<DVector<f64>> = (0..np)
            .map(|p| {
                let s = world.measure(k, p).unwrap();
                kind.estimate(p, &s.z, &s.u_in_force)
            })
            .collect();
        let order = kind.schedule(k, None).unwrap();
        if k == 0 {
            for (p, plan) in kind.initial_plans(&order, &est).unwrap().plans {
                kind.adopted(k, p, &plan);
                held[p] = Some(Held {
                    plan,
                    from: est[p].clone(),
                });
            }
        } else {
            for (position, &p) in order.iter().enumerate() {
                let plans: Vec<Option<&mpc::variable_horizon::VhPlan>> = (0..np)
                    .map(|q| held[q].as_ref().filter(|_| q != p).map(|h| &h.plan))
                    .collect();
                let others = Others {
                    order: &order,
                    position,
                    plans: &plans,
                };
                let plan = kind
                    .stand_in(p, &est[p], &others, held[p].as_ref())
                    .unwrap()
                    .unwrap_or_else(|| panic!("step {k}: UAV {p}'s candidate is infeasible"));
                stand_ins += 1;
                kind.adopted(k, p, &plan);
                held[p] = Some(Held {
                    plan,
                    from: est[p].clone(),
                });
            }
        }
        for (p, c) in commands.iter_mut().enumerate() {
            *c = held[p]
                .as_ref()
                .filter(|_| order.contains(&p))
                .map(|h| (h.plan.u[0].clone(), kind.leaves(&h.plan)));
        }
    }
    let s = world.summary(40);
    assert!(stand_ins > 40, "{stand_ins}");
    assert!(s.arrived_at.unwrap().iter().all(Option::is_some));
    assert_eq!(s.left_outside_goal, Some(0));
}
