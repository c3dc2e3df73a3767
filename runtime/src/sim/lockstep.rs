//! Algorithm 4.1 (4.2 for a timed team) closed loop, in one process: the team's
//! processes — the coordinator, one agent per subsystem, the plant as referee — as their
//! state machines on the simulator, lockstep, with no fault. This is the one place the
//! step sequence of Algorithm 4.1 is written (the machines); `dmpc sim`, the per-kind
//! simulations ([`crate::closed_loop`]), Python and the benches all run it here, and a
//! lockstep run of the processes equals it bit for bit.

use super::{simulate_typed, Schedule, SimConfig};
use crate::{Failure, Result};
use dmpc_scenario::run_file::{Clock, RunSettings};
pub use mpc::team_kind::KindRun;
use mpc::team_kind::{KindReport, StateDigest, SummaryOf, TeamKind, TrueSummary, TrueTeam};

/// A [`KindRun`] whose kind's summary is its JSON object: the same type for every kind.
pub type AnyKindRun = KindRun<serde_json::Map<String, serde_json::Value>>;

/// `run` with the kind's summary as its JSON object ([`AnyKindRun`]).
pub fn erase<S: serde::Serialize>(run: KindRun<S>) -> AnyKindRun {
    {
        let summary = run
            .summary
            .map(|s| s.map(|k| crate::events::kind_object(&k)));
        KindRun {
            states: run.states,
            controls: run.controls,
            margins: run.margins,
            violations: run.violations,
            fallbacks: run.fallbacks,
            solve_times: run.solve_times,
            infeasible_at: run.infeasible_at,
            digest: run.digest,
            prediction_errors: run.prediction_errors,
            summary,
        }
    }
}

/// The kind's summary of a [`KindRun`] of the true team `T`.
pub type RunOf<T> = KindRun<<<T as TrueTeam>::Report as KindReport>::Summary>;

/// The run settings of a lockstep run of `steps` steps with disturbance seed `seed`: no
/// pacing, and a deadline the simulated solves never reach (the solver limits are the
/// kind's own, [`mpc::team_kind::Team::set_deadline`] is not called).
pub fn lockstep_settings(steps: usize, seed: u64) -> RunSettings {
    RunSettings {
        clock: Clock::Lockstep,
        steps,
        seed,
        period_ms: 100.0,
        deadline_ms: 1000.0,
        startup_timeout_s: 10.0,
        reorder: Vec::new(),
        pace_ms: 0.0,
        coordinator_timeout_ms: None,
    }
}

/// Runs `steps` steps (fewer if the mission ends or a subproblem is infeasible) of
/// Algorithm 4.1 for `kind` on the true team `world`, the disturbances drawn from the
/// seeded stream `seed` by the plant. An infeasible subproblem ends the run and is
/// reported in [`KindRun::infeasible_at`]; any other failure of a process is the error.
pub fn lockstep<K: TeamKind, T: TrueTeam>(
    kind: &K,
    world: &T,
    steps: usize,
    seed: u64,
) -> Result<RunOf<T>> {
    lockstep_with(kind, world, &lockstep_settings(steps, seed))
}

/// [`lockstep`] with the run settings given (a scenario's, with its clock lockstep).
pub fn lockstep_with<K: TeamKind, T: TrueTeam>(
    kind: &K,
    world: &T,
    run: &RunSettings,
) -> Result<RunOf<T>> {
    if run.clock != Clock::Lockstep {
        return Err(Failure::Argument(
            "an in-process run is lockstep: the simulator has no wall clock".into(),
        ));
    }
    let (o, failure) = simulate_typed(
        kind,
        world,
        run,
        &SimConfig::default(),
        &Schedule::default(),
    );
    match failure {
        None | Some(Failure::Infeasible { .. }) => {}
        Some(f) => return Err(f),
    }
    if let Some(h) = o.hung {
        return Err(Failure::Hung(h));
    }
    let mut digest = StateDigest::default();
    for (xs, us) in o.states.iter().zip(&o.controls) {
        xs.iter().for_each(|x| digest.add(x));
        us.iter().for_each(|u| digest.add(u));
    }
    // one entry per step planned after the initial plans: every refereed step but the
    // last, and the infeasible one
    let last = o.solves.iter().map(|s| s.0).max().unwrap_or(0) as usize;
    let mut solve_times = vec![Vec::new(); o.states.len().saturating_sub(1).max(last)];
    for &(k, p, t) in &o.solves {
        if k > 0 {
            solve_times[k as usize - 1].push((p, t));
        }
    }
    let mut prediction_errors: Vec<(usize, usize, Vec<f64>)> = o
        .prediction_errors
        .into_iter()
        .map(|(k, p, e)| (k as usize, p, e))
        .collect();
    prediction_errors.sort_by_key(|(k, p, _)| (*k, *p));
    Ok(KindRun {
        states: o.states,
        controls: o.controls,
        margins: o.margins,
        violations: o.violations,
        fallbacks: o.fallbacks,
        solve_times,
        infeasible_at: o.infeasible_at.map(|(k, p)| (k as usize, p)),
        digest: digest.hex(),
        prediction_errors,
        summary: o.plant.map(|d| typed_summary::<T>(d.summary)).transpose()?,
    })
}

/// The plant's summary as the logs carry it, read back as the kind's own type.
fn typed_summary<T: TrueTeam>(
    s: TrueSummary<serde_json::Map<String, serde_json::Value>>,
) -> Result<SummaryOf<T>> {
    s.try_map(|m| serde_json::from_value(serde_json::Value::Object(m)))
        .map_err(|e| Failure::SummaryUnreadable(e.to_string()))
}
