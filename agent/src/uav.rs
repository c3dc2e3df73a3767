//! One UAV of a team (step 5 of Algorithm 4.1 with the MILP subproblem of Section
//! 4.6.2). On the token: read its measurement and the plans the token names — the new
//! plans of the UAVs before it this step, the previous plans of those after it — solve
//! its own MILP once (`mpc::uav_team::solve_subproblem`, its candidate (2.52) as the
//! start and the anytime fallback), publish plan and command.
//!
//! The MILP's time limit is the smaller of the scenario's `sim.time_limit_s` and
//! [`BUDGET_SHARE`] of `run.deadline_ms`, so that the plan (the candidate at worst) is
//! out before the coordinator's deadline.

use crate::{send_heartbeat, AgentPorts};
use dmpc_protocol::clock::us_between;
use dmpc_protocol::ports::{drain, notify, send, wait, WaitMode};
use dmpc_protocol::*;
use dmpc_runtime::convert::{vh_plan_of, write_vh_plan, PlanMeta};
use dmpc_runtime::{Common, Failure, Result};
use mpc::milp::MilpSettings;
use mpc::uav_team::{solve_subproblem, UavTeamDesign};
use mpc::variable_horizon::VhPlan;
use nalgebra::DVector;
use std::time::Duration;
use tracing::{info, warn};

/// Share of the deadline the MILP may use; the rest covers building the MILP, the
/// messages and scheduling jitter.
pub const BUDGET_SHARE: f64 = 0.8;

/// A plan received from UAV q.
struct Received {
    step: u64,
    source: u32,
    plan: VhPlan,
}

pub fn run(c: &Common, p: usize, spin: bool) -> Result<()> {
    let loaded = dmpc_runtime::load_uav(c)?;
    let np = loaded.spec.starts.len();
    if p >= np {
        return Err(Failure(format!("--subsystem {p}: the team has {np} UAVs")));
    }
    check_limits(np, loaded.spec.horizon, 4, 2, 0)?;
    let mut design = UavTeamDesign::new(&loaded.spec)?;
    let settings = MilpSettings {
        time_limit: loaded
            .settings
            .time_limit
            .min(BUDGET_SHARE * loaded.run.deadline_ms / 1e3),
        ..loaded.settings
    };
    let AgentPorts {
        token,
        meas,
        plans,
        control,
        plan_pub,
        cmd_pub,
        hello,
        coord,
        wake,
        ..
    } = AgentPorts::open(c, p, np)?;
    let heartbeat = || send_heartbeat(&hello, &coord, p);
    heartbeat()?;
    info!(
        event = "ready",
        subsystem = p,
        pid = std::process::id(),
        kind = "uav-team"
    );
    let mode = if spin {
        WaitMode::Spin
    } else {
        WaitMode::Event
    };
    let mut store: Vec<Vec<Received>> = (0..np).map(|_| Vec::new()).collect();
    // our own measurements by step: the candidate needs the state the previous plan
    // was made from
    let mut measured: Vec<(u64, DVector<f64>)> = Vec::new();
    let mut goals_applied_to: Option<u64> = None;
    let mut last_step: Option<u64> = None;
    let mut ids = Vec::new();
    loop {
        wait(&wake, mode, Duration::from_millis(250), &mut ids)?;
        let mut woke_ns = now_ns();
        if ids.is_empty() {
            heartbeat()?;
        }
        let mut stop = false;
        drain(&control, |m| stop |= m.kind == CONTROL_SHUTDOWN)?;
        if stop {
            info!(event = "shutdown", subsystem = p);
            return Ok(());
        }
        if !dmpc_runtime::watched_alive(c) {
            return Err(Failure("the launcher is gone".into()));
        }
        drain(&meas, |m| {
            measured.push((m.step, DVector::from_column_slice(&m.x[..m.nx as usize])));
        })?;
        if measured.len() > 4 {
            measured.drain(..measured.len() - 4);
        }
        let mut tok: Option<TokenMsg> = None;
        drain(&token, |t| {
            if t.holder as usize == p {
                tok = Some(*t);
            }
        })?;
        let Some(tok) = tok else { continue };
        if last_step.is_some_and(|s| tok.step <= s) {
            continue;
        }
        if !ids.contains(&EVENT_TOKEN) {
            woke_ns = now_ns();
        }
        let k = tok.step;
        // the goal changes up to step k, as the coordinator applies them
        let mut moved = false;
        let from = goals_applied_to.map_or(0, |s| s + 1);
        for s in from..=k {
            moved |= design
                .apply_goal_changes(s as usize, &loaded.goal_changes)?
                .contains(&p);
        }
        goals_applied_to = Some(k);
        let state_at = |s: u64| measured.iter().rev().find(|(t, _)| *t == s).map(|(_, x)| x);
        let Some(x) = state_at(k).cloned() else {
            warn!(
                event = "skip",
                step = k,
                subsystem = p,
                reason = "no measurement for this step"
            );
            continue;
        };
        for s in &plans {
            drain(s, |m| {
                let q = m.subsystem as usize;
                if q < np {
                    let list = &mut store[q];
                    list.retain(|r| !(r.step == m.step && r.source == m.source));
                    list.push(Received {
                        step: m.step,
                        source: m.source,
                        plan: vh_plan_of(m),
                    });
                    if list.len() > 4 {
                        list.remove(0);
                    }
                }
            })?;
        }
        let find = |q: usize| -> Result<&VhPlan> {
            let (s, src) = (tok.use_step[q], tok.use_source[q]);
            store[q]
                .iter()
                .find(|r| r.step == s && r.source == src)
                .map(|r| &r.plan)
                .ok_or_else(|| {
                    Failure(format!(
                        "the plan of UAV {q} made at step {s} (source {src}) never arrived"
                    ))
                })
        };
        let flying: Vec<usize> = tok.order[..tok.agents as usize]
            .iter()
            .map(|&q| q as usize)
            .collect();
        let pos = tok.position as usize;
        let named = (|| -> Result<(Vec<&VhPlan>, Vec<&VhPlan>, &VhPlan)> {
            let before = flying[..pos]
                .iter()
                .map(|&q| find(q))
                .collect::<Result<_>>()?;
            let after = flying[pos + 1..]
                .iter()
                .map(|&q| find(q))
                .collect::<Result<_>>()?;
            Ok((before, after, find(p)?))
        })();
        let (before, after, own) = match named {
            Ok(v) => v,
            Err(e) => {
                // e.g. just restarted: the coordinator stands in for this step
                warn!(event = "skip", step = k, subsystem = p, reason = %e);
                continue;
            }
        };
        let previous = state_at(tok.use_step[p])
            .filter(|_| !moved)
            .map(|xp| (own, xp));
        let solved = solve_subproblem(&design, p, &x, &before, &after, previous, &settings);
        let (status, plan, solve_s, binaries) = match solved {
            Ok(s) => (
                if s.fallback {
                    STATUS_FALLBACK
                } else {
                    STATUS_SOLVED
                },
                s.plans.into_iter().next().expect("one plan"),
                s.solve_time,
                s.binaries,
            ),
            Err(e) => {
                warn!(event = "infeasible", step = k, subsystem = p, reason = %e);
                (STATUS_INFEASIBLE, own.clone(), 0.0, 0)
            }
        };
        let meta = PlanMeta {
            step: k,
            subsystem: p as u32,
            source: SOURCE_AGENT,
            status,
            token_sent_ns: tok.sent_ns,
            woke_ns,
            solve_ns: (solve_s * 1e9) as u64,
        };
        send(&cmd_pub, |m| {
            m.step = k;
            m.subsystem = p as u32;
            m.source = SOURCE_AGENT;
            m.nu = plan.u[0].len() as u32;
            m.u[..plan.u[0].len()].copy_from_slice(plan.u[0].as_slice());
            m.sent_ns = now_ns();
        })?;
        send(&plan_pub, |m| write_vh_plan(m, meta, &plan))?;
        notify(&coord, p)?;
        info!(
            event = "step",
            step = k,
            subsystem = p,
            solve_us = solve_s * 1e6,
            binaries = binaries,
            arrival = plan.arrival,
            token_hop_us = us_between(tok.sent_ns, woke_ns),
            busy_us = us_between(woke_ns, now_ns()),
            status = status,
            fallback = status == STATUS_FALLBACK,
        );
        last_step = Some(k);
    }
}
