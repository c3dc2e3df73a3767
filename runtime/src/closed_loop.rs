//! The closed-loop simulations of the masses teams, as the thesis reports them: the
//! Section 4.5 masses under the three methods and the same with the delays of
//! Section 4.8, Monte Carlo included. Decentralized MPC (Algorithm 4.1/4.2) is always the
//! protocol's machines on the simulator ([`crate::sim::lockstep()`]); centralized and
//! decoupled MPC, which are not the protocol, stay the library's own loops
//! ([`mpc::dmpc::simulate_comparison`]). These functions only build the kind and its
//! true team, run them and summarize the run in the kind's terms. Any other kind runs
//! through [`crate::sim::lockstep()`] directly, its run read in its own terms by its own
//! module (a UAV team's: `mpc::uav_team::UavTeamRun::from_run`).

use crate::sim::{lockstep, KindRun};
use crate::{Failure, Result};
use mpc::dmpc::delays::{DelayedTeam, DelayedTeamRun};
use mpc::dmpc::{Method, TeamDesign, TeamRun, TeamSimConfig};
use mpc::sets::SampleMode;
use mpc::solver::SolverSettings;
use mpc::team_kind::masses::{Delays, MassTeam, TrueMasses};

use nalgebra::DVector;
use rayon::prelude::*;

/// Runs `config.steps` steps of `config.method` for the masses team from `config.x0`,
/// each subsystem's disturbance drawn from its own sampler in subsystem order (so every
/// method sees the same sequence for the same seed).
pub fn simulate_team(team: &TeamDesign, config: &TeamSimConfig, seed: u64) -> Result<TeamRun> {
    match config.method {
        Method::Decentralized => {
            let (kind, world) = masses(team, config)?;
            Ok(team_run(lockstep(&kind, &world, config.steps, seed)?))
        }
        _ => Ok(mpc::dmpc::simulate_comparison(team, config, seed)?),
    }
}

/// `runs` independent runs of [`simulate_team`] in parallel (run `i` uses the seed
/// [`mpc::simulate::run_seed`]`(seed, i)`); the team is designed once.
pub fn monte_carlo_team(
    team: &TeamDesign,
    config: &TeamSimConfig,
    runs: usize,
    seed: u64,
) -> Result<Vec<TeamRun>> {
    if runs == 0 {
        return Err(Failure::Mpc(mpc::MpcError::Design(
            "Monte Carlo needs at least one run".into(),
        )));
    }
    let seeds = (0..runs).map(|i| mpc::simulate::run_seed(seed, i));
    match config.method {
        Method::Decentralized => {
            let (kind, world) = masses(team, config)?;
            seeds
                .collect::<Vec<_>>()
                .into_par_iter()
                .map(|s| Ok(team_run(lockstep(&kind, &world, config.steps, s)?)))
                .collect()
        }
        _ => seeds
            .collect::<Vec<_>>()
            .into_par_iter()
            .map(|s| Ok(mpc::dmpc::simulate_comparison(team, config, s)?))
            .collect(),
    }
}

/// The masses kind of `team` and its true team from `config`.
fn masses(team: &TeamDesign, config: &TeamSimConfig) -> Result<(MassTeam, TrueMasses)> {
    let np = team.num_subsystems();
    let kind = MassTeam::from_design(team.clone(), config.reorder.clone(), None, config.settings)?;
    let world = TrueMasses::new(&team.spec, &config.x0, vec![None; np], None, config.mode)?;
    Ok((kind, world))
}

/// A decentralized run of the masses in the terms of [`TeamRun`]. The step time of
/// Algorithm 4.1 is the sum of its subproblems' solve times (they solve in sequence).
fn team_run<S>(run: KindRun<S>) -> TeamRun {
    let steps = run.states.len();
    let np = run.states.first().map_or(0, Vec::len);
    let mut control_energy = vec![0.0; np];
    for us in &run.controls {
        for (e, u) in control_energy.iter_mut().zip(us) {
            *e += u.iter().map(|v| v * v).sum::<f64>();
        }
    }
    // step 0 is the initial centralized solve: no subproblem solved
    let mut solve_time_us = vec![vec![f64::NAN; np]];
    let mut step_time_us = vec![0.0];
    for times in run.solve_times.iter().take(steps.saturating_sub(1)) {
        let mut row = vec![f64::NAN; np];
        for &(p, t) in times {
            row[p] = t * 1e6;
        }
        step_time_us.push(times.iter().map(|(_, t)| t * 1e6).sum());
        solve_time_us.push(row);
    }
    solve_time_us.truncate(steps);
    step_time_us.truncate(steps);
    TeamRun {
        infeasible_at: run.infeasible_at.map(|(k, _)| k),
        control_energy,
        solve_time_us,
        step_time_us,
        fallbacks: run.fallbacks,
        max_coupled: run
            .margins
            .iter()
            .copied()
            .reduce(f64::max)
            .unwrap_or(f64::NAN),
        true_violations: run.violations,
        centralized_solves_after_start: 0,
        states: run.states,
        controls: run.controls,
    }
}

/// Algorithm 4.2 (`compensate`) or Algorithm 4.1 on the raw delayed measurements
/// (`!compensate`) for the masses with delays, on the true plant, from rest at `x0`.
pub fn simulate_delayed_team(
    team: &DelayedTeam,
    compensate: bool,
    x0: &[DVector<f64>],
    steps: usize,
    mode: SampleMode,
    seed: u64,
) -> Result<DelayedTeamRun> {
    let np = team.spec.subsystems.len();
    let kind = MassTeam::new(
        team.design_spec(compensate),
        &team.order,
        Vec::new(),
        Some(Delays {
            team: team.clone(),
            compensate,
        }),
        SolverSettings::default(),
    )?;
    let world = TrueMasses::new(&team.spec, x0, vec![None; np], Some(team), mode)?;
    let run = lockstep(&kind, &world, steps, seed)?;
    let mut prediction_errors = vec![Vec::new(); np];
    for (_, p, e) in run.prediction_errors {
        prediction_errors[p].push(DVector::from_vec(e));
    }
    let vectors = |rows: Vec<Vec<Vec<f64>>>| -> Vec<Vec<DVector<f64>>> {
        rows.into_iter()
            .map(|r| r.into_iter().map(DVector::from_vec).collect())
            .collect()
    };
    Ok(DelayedTeamRun {
        infeasible_at: run.infeasible_at.map(|(k, _)| k),
        true_violations: run.violations,
        max_coupled: run
            .margins
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max),
        prediction_errors,
        states: vectors(run.states),
        controls: vectors(run.controls),
    })
}
