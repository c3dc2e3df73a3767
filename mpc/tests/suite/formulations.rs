//! The formulations of P(x, Y, W) — condensed, lifted terminal state, sparse — are the
//! same problem: equal optimal cost (to solver accuracy) and feasible plans, for a
//! quadratic cost (Section 2.5.1), one-norm costs with a large terminal set (Section
//! 2.5.2, passive aperture and origin) and second-order cones (Section 6.2).

use crate::common;

use mpc::candidate::{plan_violation, FEASIBILITY_TOL};
use mpc::controller::{ControllerOptions, RobustMpc};
use mpc::cost::StageCost;
use mpc::design::{DesignSpec, RobustDesign};
use mpc::problem::{Formulation, MpcProblem};
use mpc::sets::{SampleMode, SetSampler};
use mpc::simulate::{simulate_run, SimConfig};
use mpc::terminal::TerminalSpec;
use nalgebra::DVector;
use rand::SeedableRng;
use std::sync::Arc;

fn check(name: &str, spec: DesignSpec, cost: StageCost, steps: usize) {
    let design = Arc::new(RobustDesign::new(&spec).unwrap());
    let sampler = SetSampler::new(&design.disturbance, SampleMode::Vertices).unwrap();
    let cfg = SimConfig {
        x0: DVector::zeros(design.system.nx()),
        steps,
        mode: SampleMode::Vertices,
        options: ControllerOptions::default(),
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
    let states: Vec<DVector<f64>> = simulate_run(&design, &cost, &cfg, &sampler, &mut rng)
        .unwrap()
        .steps
        .iter()
        .map(|s| DVector::from_vec(s.x.clone()))
        .collect();
    assert_eq!(states.len(), steps);
    let mut ctls: Vec<(Formulation, RobustMpc)> = [
        Formulation::Condensed,
        Formulation::LiftedTerminal,
        Formulation::Sparse,
    ]
    .into_iter()
    .map(|f| {
        let p = MpcProblem::build_with(&design, &cost, f).unwrap();
        assert_eq!(p.formulation(), f);
        (
            f,
            RobustMpc::from_problem(
                design.clone(),
                cost.clone(),
                p,
                ControllerOptions::default(),
            )
            .unwrap(),
        )
    })
    .collect();
    for x in &states {
        let costs: Vec<f64> = ctls
            .iter_mut()
            .map(|(f, c)| {
                let plan = c
                    .solve(x)
                    .unwrap()
                    .1
                    .unwrap_or_else(|| panic!("{name} {f:?}: no solution"));
                assert!(
                    plan_violation(&design, &plan, x) <= FEASIBILITY_TOL,
                    "{name} {f:?}: infeasible plan"
                );
                plan.cost
            })
            .collect();
        for (k, c) in costs.iter().enumerate() {
            assert!(
                (c - costs[0]).abs() <= 1e-4 * (1.0 + costs[0].abs()),
                "{name} {:?}: cost {c} vs condensed {}",
                ctls[k].0,
                costs[0]
            );
        }
    }
}

#[test]
fn quadratic_section_2_5_1() {
    check(
        "2.5.1",
        common::section_2_5_1_spec(true),
        common::section_2_5_1_cost(),
        60,
    );
}

#[test]
fn one_norm_spacecraft_ellipse_and_origin() {
    check(
        "ellipse",
        common::spacecraft_spec(TerminalSpec::PassiveAperture { period: 90 }),
        common::fuel_cost(),
        30,
    );
    check(
        "origin",
        common::spacecraft_spec(TerminalSpec::Origin),
        common::fuel_cost(),
        30,
    );
}

#[test]
fn cones_rover() {
    check("rover", common::rover_spec(), common::rover_cost(), 40);
}

#[test]
fn auto_lifts_only_large_terminal_sets() {
    let cost = common::fuel_cost();
    let ell = RobustDesign::new(&common::spacecraft_spec(TerminalSpec::PassiveAperture {
        period: 90,
    }))
    .unwrap();
    assert_eq!(
        MpcProblem::build(&ell, &cost).unwrap().formulation(),
        Formulation::LiftedTerminal
    );
    let org = RobustDesign::new(&common::spacecraft_spec(TerminalSpec::Origin)).unwrap();
    assert_eq!(
        MpcProblem::build(&org, &cost).unwrap().formulation(),
        Formulation::Condensed
    );
}
