//! Thesis example designs shared by the integration tests.
#![allow(dead_code)]

use mpc::cost::StageCost;
use mpc::design::{DesignSpec, RobustDesign};
use mpc::dmpc::{SubsystemSpec, TeamSpec};
use mpc::policy::PolicySpec;
use mpc::sets::{ConvexSet, HPolytope};
use mpc::system::{double_integrator, hill_impulsive, LinearSystem};
use mpc::terminal::TerminalSpec;
use mpc::tightening::{OutputConstraints, TighteningMethod};
use nalgebra::{DMatrix, DVector};

/// Section 2.5.1: double integrator, W = {Bz : |z| ≤ 0.3}, Y = {‖y‖∞ ≤ 1}, N = 10.
pub fn section_2_5_1_spec(robust: bool) -> DesignSpec {
    let (a, b) = double_integrator(1.0);
    let c = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
    let d = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.0]);
    let w = ConvexSet::image(
        b.clone(),
        ConvexSet::symmetric_box(DVector::from_vec(vec![0.3])),
    )
    .unwrap();
    DesignSpec {
        system: LinearSystem::new(a, b, c, d).unwrap(),
        disturbance: w,
        constraints: OutputConstraints::polytopic(
            HPolytope::symmetric_box(&DVector::from_element(3, 1.0)).unwrap(),
        ),
        horizon: 10,
        policy: PolicySpec::Nilpotent,
        terminal: TerminalSpec::Origin,
        tightening: TighteningMethod::Exact,
        robust,
    }
}

/// ℓ = xᵀx/1000 + 100u² (Section 2.5.1).
pub fn section_2_5_1_cost() -> StageCost {
    StageCost::Quadratic {
        q: DMatrix::identity(2, 2) * 1e-3,
        r: DMatrix::identity(1, 1) * 100.0,
    }
}

pub fn section_2_5_1(robust: bool) -> RobustDesign {
    RobustDesign::new(&section_2_5_1_spec(robust)).unwrap()
}

/// Section 2.5.2: Hill's equations, 90-minute orbit, Δt = 1 min, N = 15, ±10 box,
/// |u| ≤ 1, W = {Bz : ‖z‖∞ ≤ 0.015}, bang-off-bang nilpotent candidate at steps 0, 2.
pub fn spacecraft_spec(terminal: TerminalSpec) -> DesignSpec {
    let (a, b) = hill_impulsive(90.0, 1.0).unwrap();
    let mut c = DMatrix::zeros(6, 6);
    let mut d = DMatrix::zeros(6, 3);
    for i in 0..3 {
        c[(i, i)] = 1.0 / 10.0;
        d[(3 + i, i)] = 1.0;
    }
    let w = ConvexSet::image(
        b.clone(),
        ConvexSet::symmetric_box(DVector::from_element(3, 0.015)),
    )
    .unwrap();
    DesignSpec {
        system: LinearSystem::new(a, b, c, d).unwrap(),
        disturbance: w,
        constraints: OutputConstraints::polytopic(
            HPolytope::symmetric_box(&DVector::from_element(6, 1.0)).unwrap(),
        ),
        horizon: 15,
        policy: PolicySpec::NilpotentSteps {
            steps: 3,
            act_at: vec![0, 2],
        },
        terminal,
        tightening: TighteningMethod::Exact,
        robust: true,
    }
}

pub fn fuel_cost() -> StageCost {
    StageCost::OneNorm {
        q: DMatrix::zeros(0, 6),
        r: DMatrix::identity(3, 3),
    }
}

/// Section 2.5.4: A2 (double integrator), W = {‖w‖∞ ≤ 0.1}, |x1| ≤ 10, |x2| ≤ 1.2,
/// |u| ≤ 1, X_F = {0}, ℓ = |x|₁ + |u|/100. The thesis does not state the candidate
/// policy or the horizon; the origin terminal set needs a nilpotent policy, so the
/// constant nilpotent gain is used, with N = 15 (long enough to cross the box at
/// |x2| ≤ 1.2).
pub fn convergence_spec() -> DesignSpec {
    let (a, b) = double_integrator(1.0);
    let c = DMatrix::from_row_slice(3, 2, &[0.1, 0.0, 0.0, 1.0 / 1.2, 0.0, 0.0]);
    let d = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.0]);
    DesignSpec {
        system: LinearSystem::new(a, b, c, d).unwrap(),
        disturbance: ConvexSet::symmetric_box(DVector::from_element(2, 0.1)),
        constraints: OutputConstraints::polytopic(
            HPolytope::symmetric_box(&DVector::from_element(3, 1.0)).unwrap(),
        ),
        horizon: 15,
        policy: PolicySpec::Nilpotent,
        terminal: TerminalSpec::Origin,
        tightening: TighteningMethod::Exact,
        robust: true,
    }
}

pub fn convergence_cost() -> StageCost {
    StageCost::OneNorm {
        q: DMatrix::identity(2, 2),
        r: DMatrix::identity(1, 1) * 0.01,
    }
}

/// Section 6.2 tracking control (in simulation): 2 s double integrator in the plane,
/// ‖v‖₂ ≤ 0.25 and ‖a‖₂ ≤ 0.18 as second-order cones, 50 cm error box. N = 8 and the
/// nilpotent candidate are choices (the thesis does not state them).
pub fn rover_spec() -> DesignSpec {
    use mpc::tightening::SocConstraint;
    let a = DMatrix::from_row_slice(
        4,
        4,
        &[
            1.0, 0.0, 2.0, 0.0, 0.0, 1.0, 0.0, 2.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ],
    );
    let b = DMatrix::from_row_slice(4, 2, &[2.0, 0.0, 0.0, 2.0, 2.0, 0.0, 0.0, 2.0]);
    let mut c = DMatrix::zeros(6, 4);
    let mut d = DMatrix::zeros(6, 2);
    for i in 0..4 {
        c[(i, i)] = 1.0;
    }
    d[(4, 0)] = 1.0;
    d[(5, 1)] = 1.0;
    let sel = |i: usize| {
        let mut s = DMatrix::zeros(2, 6);
        s[(0, i)] = 1.0;
        s[(1, i + 1)] = 1.0;
        s
    };
    DesignSpec {
        system: LinearSystem::new(a, b, c, d).unwrap(),
        disturbance: ConvexSet::symmetric_box(DVector::from_vec(vec![0.1, 0.1, 0.06, 0.06])),
        constraints: OutputConstraints {
            polytope: HPolytope::symmetric_box(&DVector::from_vec(vec![
                0.25, 0.25, 10.0, 10.0, 10.0, 10.0,
            ]))
            .unwrap(),
            socs: vec![
                SocConstraint {
                    selector: sel(2),
                    radius: 0.25,
                },
                SocConstraint {
                    selector: sel(4),
                    radius: 0.18,
                },
            ],
        },
        horizon: 8,
        policy: PolicySpec::Nilpotent,
        terminal: TerminalSpec::Origin,
        tightening: TighteningMethod::Exact,
        robust: true,
    }
}

pub fn rover_cost() -> StageCost {
    StageCost::OneNorm {
        q: DMatrix::from_diagonal(&DVector::from_vec(vec![0.1, 0.1, 0.01, 0.01])),
        r: DMatrix::identity(2, 2) * 100.0,
    }
}

/// The uav-team.toml model (T = 1, V = 0.7, F = 0.35, 8-sided polygons, disturbance
/// 0.035, L = 0.5, N = 22) for `count` UAVs of the thesis's instance `seed`, the plans
/// keeping `plan_separation` at the samples.
pub fn uav_team(count: usize, seed: u64, plan_separation: f64) -> mpc::uav_team::UavTeamDesign {
    mpc::uav_team::UavTeamDesign::new(&uav_spec(count, seed, plan_separation)).unwrap()
}

/// The spec of [`uav_team`]: the uav-team.toml model on a thesis instance.
pub fn uav_spec(count: usize, seed: u64, plan_separation: f64) -> mpc::uav_team::UavTeamSpec {
    let (starts, goals) = mpc::uav_team::thesis_instance(count, 0.5, seed);
    mpc::uav_team::UavTeamSpec::thesis_model(starts, goals, plan_separation)
}

/// P masses (Section 2.5.1 dynamics), outputs: per mass (position, input), then one row
/// per pair (pos_a − pos_b)/0.3; ‖y‖∞ ≤ 1. The disturbance is a velocity kick of up to
/// `kick` per step (the literal force reading of §4.5 leaves Y(N) empty: δ_max = 0.75).
pub fn masses(p: usize, kick: f64) -> mpc::dmpc::TeamSpec {
    masses_with(p, kick, mpc::dmpc::PairCoupling::Outputs)
}

/// [`masses`] with the pairs written as `pairs` says.
pub fn masses_with(p: usize, kick: f64, pairs: mpc::dmpc::PairCoupling) -> mpc::dmpc::TeamSpec {
    mpc::dmpc::point_masses(&mpc::dmpc::MassesParams {
        count: p,
        position_bound: 1.0,
        input_bound: 1.0,
        separation: 0.3,
        kick,
        force: 0.0,
        horizon: 10,
        pairs,
    })
    .unwrap()
}

/// Section 6.1: one axis of the Sphere, a double integrator with impulsive ΔV every 5 s,
/// |x1| ≤ 0.1 m, |ΔV| ≤ 0.028 m/s, W = ±1 cm × ±5 mm/s, N = 5
/// (as `deploy/scenarios/spheres.toml`).
pub fn spheres_axis_spec() -> DesignSpec {
    let ac = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
    let (a, b) = mpc::system::discretize_impulsive(&ac, 5.0).unwrap();
    let c = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.0]);
    let d = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
    DesignSpec {
        system: LinearSystem::new(a, b, c, d).unwrap(),
        disturbance: ConvexSet::symmetric_box(DVector::from_vec(vec![0.01, 0.005])),
        constraints: OutputConstraints::polytopic(
            HPolytope::symmetric_box(&DVector::from_vec(vec![0.1, 0.028])).unwrap(),
        ),
        horizon: 5,
        policy: PolicySpec::Nilpotent,
        terminal: TerminalSpec::Origin,
        tightening: TighteningMethod::Exact,
        robust: true,
    }
}

/// Fuel: ℓ = |ΔV| (Section 6.1).
pub fn spheres_fuel_cost() -> StageCost {
    StageCost::OneNorm {
        q: DMatrix::zeros(0, 2),
        r: DMatrix::from_element(1, 1, 1.0),
    }
}

/// Two stable scalar subsystems x+ = 0.5x + u + w (|w| ≤ 0.1) with |x_p| ≤ 1, |u_p| ≤ 1,
/// |x1 − x2| ≤ 1, candidate K = 0 (so L(N) = 0.5^N ≠ 0), and terminal polytopes
/// R_p = [−r, r] with terminal gain K_f: Q_p = R_p ∼ L(N)W_p (4.9), joint admissibility
/// (4.10b), κ_p in (4.12b) and K_p(N) = K_f in (4.7b).
pub fn scalar_pair(r: f64, kf: f64) -> TeamSpec {
    let sub = |i: usize| {
        let mut c = DMatrix::zeros(5, 1);
        let mut d = DMatrix::zeros(5, 1);
        c[(2 * i, 0)] = 1.0;
        d[(2 * i + 1, 0)] = 1.0;
        c[(4, 0)] = if i == 0 { 1.0 } else { -1.0 };
        SubsystemSpec {
            system: LinearSystem::new(
                DMatrix::from_element(1, 1, 0.5),
                DMatrix::from_element(1, 1, 1.0),
                c,
                d,
            )
            .unwrap(),
            disturbance: ConvexSet::symmetric_box(DVector::from_element(1, 0.1)),
            policy: PolicySpec::Gains(vec![DMatrix::zeros(1, 1)]),
            terminal: TerminalSpec::Polytope {
                set: HPolytope::symmetric_box(&DVector::from_element(1, r)).unwrap(),
                gain: Some(DMatrix::from_element(1, 1, kf)),
            },
            cost: StageCost::Quadratic {
                q: DMatrix::identity(1, 1),
                r: DMatrix::identity(1, 1),
            },
        }
    };
    TeamSpec {
        subsystems: vec![sub(0), sub(1)],
        constraints: OutputConstraints::polytopic(
            HPolytope::symmetric_box(&DVector::from_element(5, 1.0)).unwrap(),
        ),
        horizon: 4,
        tightening: TighteningMethod::Exact,
    }
}
