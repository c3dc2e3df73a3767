//! The coordinator of a UAV team (Algorithm 4.1 with the MILP subproblems of Section
//! 4.6.2). Step 0: a feasible solution of the centralized problem, found UAV by UAV
//! (`mpc::uav_team::initial_plans`). Every later step: the token goes to each UAV still
//! flying, in index order; UAV p plans against the new plans of those before it and the
//! previous plans of those after it, as the token names them. An agent that misses its
//! deadline (or died) gets its candidate (2.52), checked against its subproblem
//! (`mpc::uav_team::stand_in`), as the coordinator's stand-in. UAVs in their goal boxes
//! leave the airspace: they get no token and no command (`SOURCE_NONE` in the commit).

use crate::wait_connected;
use dmpc_protocol::clock::us_between;
use dmpc_protocol::ports::{drain, names, notify, send, wait, Listen, Notif, Pub, Sub, WaitMode};
use dmpc_protocol::*;
use dmpc_runtime::convert::{vh_plan_of, write_vh_plan, PlanMeta};
use dmpc_runtime::{Common, Failure, Result};
use dmpc_scenario::uav_scenario::UavLoaded;
use mpc::uav_team::{initial_plans, stand_in, UavTeamDesign};
use mpc::variable_horizon::VhPlan;
use nalgebra::DVector;
use std::time::{Duration, Instant};
use tracing::{info, warn};

/// The plan of a UAV that counts: made at `step` by `source`.
struct Accepted {
    step: u64,
    source: u32,
    plan: VhPlan,
}

struct Io {
    plan_subs: Vec<Sub<PlanMsg>>,
    plan_pubs: Vec<Pub<PlanMsg>>,
    meas_subs: Vec<Sub<MeasurementMsg>>,
    tokens: Vec<Pub<TokenMsg>>,
    wakes: Vec<Notif>,
    cmd: Pub<CommandMsg>,
    commit: Pub<CommitMsg>,
    control: Pub<ControlMsg>,
    hello: Sub<HelloMsg>,
    plant: Notif,
    listener: Listen,
    mode: WaitMode,
    /// A plant-ready event seen while waiting for an agent.
    plant_ready: bool,
}

impl Io {
    /// Waits up to `timeout` for event `id` on `coord`, keeping agents' pids current.
    fn wait_for(&mut self, id: usize, timeout: Duration, pids: &mut [Option<u32>]) -> Result<bool> {
        if id == EVENT_PLANT_READY && std::mem::take(&mut self.plant_ready) {
            return Ok(true);
        }
        let end = Instant::now() + timeout;
        let mut ids = Vec::new();
        loop {
            let now = Instant::now();
            if now >= end {
                return Ok(false);
            }
            wait(
                &self.listener,
                self.mode,
                (end - now).min(Duration::from_millis(200)),
                &mut ids,
            )?;
            if ids.contains(&EVENT_HELLO) {
                drain(&self.hello, |h| {
                    if h.role == ROLE_AGENT {
                        if let Some(p) = pids.get_mut(h.subsystem as usize) {
                            *p = Some(h.pid);
                        }
                    }
                })?;
            }
            if id != EVENT_PLANT_READY && ids.contains(&EVENT_PLANT_READY) {
                self.plant_ready = true;
            }
            if ids.contains(&id) {
                if id == EVENT_PLANT_READY {
                    self.plant_ready = false;
                }
                return Ok(true);
            }
        }
    }

    /// The measurements of step `k` of every UAV.
    fn measurements(&self, k: u64) -> Result<Vec<DVector<f64>>> {
        self.meas_subs
            .iter()
            .enumerate()
            .map(|(q, s)| {
                let mut x = None;
                drain(s, |m| {
                    if m.step == k {
                        x = Some(DVector::from_column_slice(&m.x[..m.nx as usize]));
                    }
                })?;
                x.ok_or_else(|| Failure(format!("no measurement of UAV {q} at step {k}")))
            })
            .collect()
    }

    /// Publishes `plan` as the coordinator's for UAV q at step k, with its command.
    fn publish_own(&self, q: usize, k: u64, status: u32, plan: &VhPlan) -> Result<()> {
        let meta = PlanMeta {
            step: k,
            subsystem: q as u32,
            source: SOURCE_COORDINATOR,
            status,
            token_sent_ns: 0,
            woke_ns: 0,
            solve_ns: 0,
        };
        send(&self.plan_pubs[q], |m| write_vh_plan(m, meta, plan))?;
        let u0 = &plan.u[0];
        send(&self.cmd, |m| {
            m.step = k;
            m.subsystem = q as u32;
            m.source = SOURCE_COORDINATOR;
            m.nu = u0.len() as u32;
            m.u[..u0.len()].copy_from_slice(u0.as_slice());
            m.sent_ns = now_ns();
        })?;
        Ok(())
    }
}

pub fn run(c: &Common, spin: bool) -> Result<()> {
    let loaded = dmpc_runtime::load_uav(c)?;
    let design = UavTeamDesign::new(&loaded.spec)?;
    let np = loaded.spec.starts.len();
    check_limits(np, loaded.spec.horizon, 4, 2, 0)?;
    let cfg = dmpc_runtime::config(c)?;
    let ports = Ports::new(&cfg, "coordinator", np)?;
    let plan_names: Vec<String> = (0..np).map(names::plan).collect();
    let mut io = Io {
        plan_subs: plan_names
            .iter()
            .map(|n| ports.subscriber(n))
            .collect::<std::result::Result<_, _>>()?,
        plan_pubs: plan_names
            .iter()
            .map(|n| ports.publisher(n))
            .collect::<std::result::Result<_, _>>()?,
        meas_subs: (0..np)
            .map(|q| ports.subscriber(&names::meas(q)))
            .collect::<std::result::Result<_, _>>()?,
        tokens: (0..np)
            .map(|q| ports.publisher(&names::token(q)))
            .collect::<std::result::Result<_, _>>()?,
        wakes: (0..np)
            .map(|q| ports.notifier(&names::wake(q)))
            .collect::<std::result::Result<_, _>>()?,
        cmd: ports.publisher(names::CMD)?,
        commit: ports.publisher(names::COMMIT)?,
        control: ports.publisher(names::CONTROL)?,
        hello: ports.subscriber(names::HELLO)?,
        plant: ports.notifier(names::PLANT)?,
        listener: ports.listener(names::COORD)?,
        mode: if spin {
            WaitMode::Spin
        } else {
            WaitMode::Event
        },
        plant_ready: false,
    };
    let (mut pids, _) =
        wait_connected(&io.listener, &io.hello, np, loaded.run.startup_timeout_s, c)?;
    send(&io.control, |m| m.kind = CONTROL_START)?;
    notify(&io.plant, EVENT_CONTROL)?;
    let result = drive(c, &loaded, design, &mut io, &mut pids);
    let last = *result.as_ref().unwrap_or(&0);
    send(&io.control, |m| {
        m.kind = CONTROL_SHUTDOWN;
        m.step = last;
    })?;
    for w in &io.wakes {
        notify(w, EVENT_CONTROL)?;
    }
    notify(&io.plant, EVENT_CONTROL)?;
    result.map(|_| ())
}

fn drive(
    c: &Common,
    loaded: &UavLoaded,
    mut design: UavTeamDesign,
    io: &mut Io,
    pids: &mut [Option<u32>],
) -> Result<u64> {
    let np = loaded.spec.starts.len();
    let run = &loaded.run;
    let deadline = Duration::from_secs_f64(run.deadline_ms / 1e3);
    let mut members: Vec<Option<Accepted>> = (0..np).map(|_| None).collect();
    let mut prev_x: Vec<DVector<f64>> = loaded.spec.starts.clone();
    let mut arrived_at = vec![None; np];
    let mut dead = vec![false; np];
    // the initial solve has no deadline; later steps at most every agent's deadline
    let plant_timeout = Duration::from_secs_f64(run.deadline_ms / 1e3 * np as f64 + 600.0);
    for k in 0..run.steps as u64 {
        if !io.wait_for(EVENT_PLANT_READY, plant_timeout, pids)? {
            return Err(Failure(format!(
                "the plant did not publish the measurements of step {k}"
            )));
        }
        let step_start = now_ns();
        let xs = io.measurements(k)?;
        let moved = design.apply_goal_changes(k as usize, &loaded.goal_changes)?;
        for &p in &moved {
            info!(event = "goal_change", step = k, uav = p, goal = ?design.spec.goals[p]);
        }
        let flying = design.still_flying(k as usize, &xs, &mut arrived_at);
        if flying.is_empty() {
            info!(event = "done", steps = k, all_arrived = true);
            return Ok(k);
        }
        let mut infeasible = None;
        if k == 0 {
            let t0 = Instant::now();
            let s = initial_plans(&design, &flying, &xs, &loaded.first).map_err(|e| {
                Failure(format!(
                    "no feasible initial solution of the centralized problem: {e}"
                ))
            })?;
            info!(
                event = "initial",
                solve_us = t0.elapsed().as_secs_f64() * 1e6,
                binaries = s.binaries,
            );
            for (&p, plan) in flying.iter().zip(s.plans) {
                io.publish_own(p, k, STATUS_INITIAL, &plan)?;
                members[p] = Some(Accepted {
                    step: k,
                    source: SOURCE_COORDINATOR,
                    plan,
                });
            }
        } else {
            let mut prev_done_ns = step_start;
            for (pos, &p) in flying.iter().enumerate() {
                let sent_ns = now_ns();
                let mut got: Option<Box<PlanMsg>> = None;
                if !dead[p] {
                    send(&io.tokens[p], |t| {
                        t.step = k;
                        t.holder = p as u32;
                        t.position = pos as u32;
                        t.agents = flying.len() as u32;
                        for (i, &q) in flying.iter().enumerate() {
                            t.order[i] = q as u32;
                        }
                        for (q, m) in members.iter().enumerate() {
                            if let Some(m) = m {
                                t.use_step[q] = m.step;
                                t.use_source[q] = m.source;
                            }
                        }
                        t.sent_ns = now_ns();
                    })?;
                    notify(&io.wakes[p], EVENT_TOKEN)?;
                    // a plan published after the deadline (shared monotonic clock) is refused
                    let deadline_ns = sent_ns + deadline.as_nanos() as u64;
                    let end = Instant::now() + deadline;
                    let mut late = false;
                    while got.is_none() && !late {
                        let left = end.saturating_duration_since(Instant::now());
                        let replied = io.wait_for(p, left, pids)?;
                        drain(&io.plan_subs[p], |m| {
                            if m.step == k && m.source == SOURCE_AGENT {
                                if m.published_ns <= deadline_ns {
                                    got = Some(Box::new(*m));
                                } else {
                                    late = true;
                                }
                            }
                        })?;
                        if !replied && got.is_none() {
                            break;
                        }
                    }
                }
                let received_ns = now_ns();
                match got {
                    Some(msg) => {
                        info!(
                            event = "hop",
                            step = k,
                            subsystem = p,
                            position = pos,
                            hop_us = us_between(sent_ns, msg.woke_ns),
                            handoff_us = us_between(prev_done_ns, msg.woke_ns),
                            reply_us = us_between(msg.published_ns, received_ns),
                            solve_us = msg.solve_ns as f64 / 1e3,
                            status = msg.status,
                            fallback = msg.status == STATUS_FALLBACK,
                            stand_in = false,
                            arrival = msg.arrival,
                        );
                        if msg.status == STATUS_INFEASIBLE {
                            infeasible = Some(p);
                        }
                        prev_done_ns = msg.published_ns;
                        members[p] = Some(Accepted {
                            step: k,
                            source: SOURCE_AGENT,
                            plan: vh_plan_of(&msg),
                        });
                    }
                    None => {
                        let alive = pids[p].is_some_and(runs::process_alive);
                        if !alive && !dead[p] {
                            dead[p] = true;
                            warn!(event = "agent_dead", step = k, subsystem = p);
                        } else if alive {
                            warn!(event = "deadline_missed", step = k, subsystem = p);
                        }
                        let plan_of = |q: usize| members[q].as_ref().map(|m| &m.plan);
                        let before: Vec<&VhPlan> =
                            flying[..pos].iter().filter_map(|&q| plan_of(q)).collect();
                        let after: Vec<&VhPlan> = flying[pos + 1..]
                            .iter()
                            .filter_map(|&q| plan_of(q))
                            .collect();
                        let cand = match (&members[p], moved.contains(&p)) {
                            (Some(m), false) => stand_in(
                                &design,
                                p,
                                &xs[p],
                                &before,
                                &after,
                                (&m.plan, &prev_x[p]),
                            )?,
                            _ => None,
                        };
                        let status = if cand.is_some() {
                            STATUS_STAND_IN
                        } else {
                            STATUS_INFEASIBLE
                        };
                        info!(
                            event = "hop",
                            step = k,
                            subsystem = p,
                            position = pos,
                            stand_in = true,
                            dead = dead[p],
                            status = status,
                            fallback = true,
                        );
                        let Some(plan) = cand else {
                            infeasible = Some(p);
                            break;
                        };
                        io.publish_own(p, k, status, &plan)?;
                        members[p] = Some(Accepted {
                            step: k,
                            source: SOURCE_COORDINATOR,
                            plan,
                        });
                        prev_done_ns = now_ns();
                    }
                }
                if infeasible.is_some() {
                    break;
                }
            }
        }
        if let Some(p) = infeasible {
            info!(
                event = "step",
                step = k,
                wall_us = us_between(step_start, now_ns()),
                infeasible = true
            );
            return Err(Failure(format!(
                "infeasible subproblem of UAV {p} at step {k}: the run stops (Theorem 4.1's assumptions do not hold)"
            )));
        }
        send(&io.commit, |m| {
            m.step = k;
            m.agents = np as u32;
            for (q, a) in members.iter().enumerate() {
                m.source[q] = match (a, flying.contains(&q)) {
                    (Some(a), true) => a.source,
                    _ => SOURCE_NONE,
                };
            }
        })?;
        notify(&io.plant, EVENT_COMMIT)?;
        prev_x = xs;
        let gone: Vec<usize> = (0..np).filter(|&q| dead[q]).collect();
        info!(
            event = "step",
            step = k,
            wall_us = us_between(step_start, now_ns()),
            flying = flying.len(),
            dead = ?gone,
        );
        if !dmpc_runtime::watched_alive(c) {
            return Err(Failure("the launcher is gone".into()));
        }
    }
    info!(event = "done", steps = run.steps);
    Ok(run.steps as u64)
}
