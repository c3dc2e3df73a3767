//! The plant of a UAV team (thesis Sections 4.6–4.7): the true point masses, each
//! pushed by a seeded bounded disturbance force held over the step, and the referee of
//! the true constraints: the speed and force polygons and the separation `L` between
//! every pair still flying, at the samples and along the exact paths between them.
//!
//! Lockstep: each step waits for the coordinator's commit. The disturbance stream and
//! the dynamics are those of `mpc::uav_team::simulate_uav_team` (the same library
//! functions), so a run equals the in-process DMPC run for the same seed.

use crate::{handshake, PlantPorts};
use dmpc_protocol::clock::us_between;
use dmpc_protocol::ports::{drain, notify, send, wait, WaitMode};
use dmpc_protocol::*;
use dmpc_runtime::{Common, Failure, Result};
use mpc::uav_team::{advance, limits_violated, separation_check, UavTeamDesign};
use nalgebra::DVector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::time::{Duration, Instant};
use tracing::{info, warn};

pub fn run(c: &Common) -> Result<()> {
    let loaded = dmpc_runtime::load_uav(c)?;
    let mut design = UavTeamDesign::new(&loaded.spec)?;
    let np = loaded.spec.starts.len();
    let run = &loaded.run;
    let force = design.disturbance_sampler(loaded.scenario.sim.disturbance)?;
    let mut rng = ChaCha8Rng::seed_from_u64(run.seed);
    let PlantPorts {
        meas,
        cmd,
        commit,
        control,
        hello,
        coord,
        listener,
        ..
    } = PlantPorts::open(c, np)?;
    info!(
        event = "ready",
        pid = std::process::id(),
        clock = "lockstep",
        seed = run.seed,
        kind = "uav-team",
        separation = loaded.spec.separation,
        goals = ?loaded.spec.goals,
    );
    if !handshake(
        c,
        &hello,
        &coord,
        &listener,
        &control,
        run.startup_timeout_s,
    )? {
        return Ok(());
    }
    let mut xs = loaded.spec.starts.clone();
    let mut arrived_at: Vec<Option<usize>> = vec![None; np];
    let (mut min_sample, mut min_continuous) = (f64::INFINITY, f64::INFINITY);
    let (mut separation_violations, mut limit_violations) = (0usize, 0usize);
    let mut ids = Vec::new();
    let pace = Duration::from_secs_f64(run.pace_ms / 1e3);
    let t0 = Instant::now();
    let mut steps = 0usize;
    for k in 0..run.steps {
        if k > 0 {
            std::thread::sleep((t0 + pace * k as u32).saturating_duration_since(Instant::now()));
        }
        // the referee's own view of who is flying (the coordinator decides the same
        // from the same measurements and goal changes)
        design.apply_goal_changes(k, &loaded.goal_changes)?;
        let flying = design.still_flying(k, &xs, &mut arrived_at);
        let step_ns = now_ns();
        for (q, x) in xs.iter().enumerate() {
            send(&meas[q], |m| {
                m.step = k as u64;
                m.subsystem = q as u32;
                m.nx = x.len() as u32;
                m.x[..x.len()].copy_from_slice(x.as_slice());
                m.measured_ns = step_ns;
            })?;
        }
        notify(&coord, EVENT_PLANT_READY)?;
        if flying.is_empty() {
            info!(event = "all_arrived", step = k);
            break;
        }
        let mut arrivals: Vec<Vec<(u64, u32, DVector<f64>)>> = vec![Vec::new(); np];
        let mut committed: Option<CommitMsg> = None;
        let mut stopping = false;
        loop {
            wait(
                &listener,
                WaitMode::Event,
                Duration::from_millis(500),
                &mut ids,
            )?;
            // reverse of the send order (command, commit, control): whatever is seen
            // first has everything it refers to already queued
            drain(&control, |m| stopping |= m.kind == CONTROL_SHUTDOWN)?;
            drain(&commit, |m| {
                if m.step == k as u64 {
                    committed = Some(*m);
                }
            })?;
            drain(&cmd, |m| {
                let q = m.subsystem as usize;
                if m.step == k as u64 && q < np {
                    arrivals[q].push((
                        m.sent_ns,
                        m.source,
                        DVector::from_column_slice(&m.u[..m.nu as usize]),
                    ));
                }
            })?;
            if committed.is_some() {
                break;
            }
            if stopping {
                info!(event = "shutdown", step = k);
                return finish(
                    k,
                    &arrived_at,
                    min_sample,
                    min_continuous,
                    separation_violations,
                    limit_violations,
                );
            }
            if !dmpc_runtime::watched_alive(c) {
                return Err(Failure("the launcher is gone".into()));
            }
        }
        let cm = committed.expect("committed");
        let mut controls: Vec<Option<DVector<f64>>> = vec![None; np];
        let mut latency_us = vec![-1.0; np];
        for q in 0..np {
            let says_flying = cm.source[q] != SOURCE_NONE;
            if says_flying != flying.contains(&q) {
                warn!(
                    event = "arrival_mismatch",
                    step = k,
                    uav = q,
                    coordinator_flying = says_flying
                );
            }
            if !flying.contains(&q) {
                continue;
            }
            let (at, _, u) = arrivals[q]
                .iter()
                .find(|(_, s, _)| *s == cm.source[q])
                .ok_or_else(|| {
                    Failure(format!(
                        "step {k}: no command for UAV {q} from the committed source"
                    ))
                })?;
            latency_us[q] = us_between(step_ns, *at);
            controls[q] = Some(u.clone());
        }
        let mut limits = 0;
        for &q in &flying {
            if let Some(u) = &controls[q] {
                limits += usize::from(limits_violated(&design, &xs[q], u)?);
            }
        }
        // one disturbance draw per UAV, in index order, flying or not (as the
        // in-process simulation)
        let forces: Vec<DVector<f64>> = (0..np).map(|_| force.sample(&mut rng)).collect();
        let (next, acc) = advance(&design, &xs, &flying, &controls, &forces);
        let sep = separation_check(&design, &xs, &acc, &flying);
        min_sample = min_sample.min(sep.at_sample);
        min_continuous = min_continuous.min(sep.continuous);
        separation_violations += sep.violations;
        limit_violations += limits;
        let violated = sep.violations > 0 || limits > 0;
        if violated {
            warn!(
                event = "violation",
                step = k,
                separation = sep.continuous,
                separation_instants = sep.violations,
                limits = limits
            );
        }
        info!(
            event = "step",
            step = k,
            // ≤ 0: every pair at least L apart along the whole step
            margin = if sep.continuous.is_finite() {
                loaded.spec.separation - sep.continuous
            } else {
                f64::NEG_INFINITY
            },
            violated = violated,
            flying = ?flying,
            min_sample_separation = sep.at_sample,
            min_continuous_separation = sep.continuous,
            states = ?xs.iter().map(|x| x.as_slice().to_vec()).collect::<Vec<_>>(),
            controls = ?controls
                .iter()
                .map(|u| u.as_ref().map_or_else(|| vec![0.0, 0.0], |u| u.as_slice().to_vec()))
                .collect::<Vec<_>>(),
            latency_us = ?latency_us,
        );
        xs = next;
        steps = k + 1;
        if stopping {
            info!(event = "shutdown", step = k);
            break;
        }
    }
    // a UAV that arrives with the last step counts at that step
    let _ = design.still_flying(steps, &xs, &mut arrived_at);
    info!(
        event = "final",
        step = steps,
        goals = ?design.spec.goals,
        states = ?xs.iter().map(|x| x.as_slice().to_vec()).collect::<Vec<_>>(),
    );
    finish(
        steps,
        &arrived_at,
        min_sample,
        min_continuous,
        separation_violations,
        limit_violations,
    )
}

fn finish(
    steps: usize,
    arrived_at: &[Option<usize>],
    min_sample: f64,
    min_continuous: f64,
    separation_violations: usize,
    limit_violations: usize,
) -> Result<()> {
    info!(
        event = "done",
        steps = steps,
        arrived = arrived_at.iter().filter(|a| a.is_some()).count(),
        arrived_at = ?arrived_at.iter().map(|a| a.map_or(-1, |s| s as i64)).collect::<Vec<_>>(),
        min_sample_separation = min_sample,
        min_continuous_separation = min_continuous,
        separation_violations = separation_violations,
        limit_violations = limit_violations,
        violations = separation_violations + limit_violations,
    );
    Ok(())
}
