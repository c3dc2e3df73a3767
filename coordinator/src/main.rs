//! `dmpc-coordinator`: sequences Algorithm 4.1 across the agent processes. Solves the
//! initial centralized problem (step 1), then each step passes the token through the
//! planning order, enforces each agent's deadline, stands in for an agent that misses it
//! or died with that subsystem's candidate plan (4.39), and tells the plant which
//! commands to apply. It is the single authority on which plan of each subsystem counts.

use clap::Parser;
use dmpc_protocol::clock::us_between;
use dmpc_protocol::ports::{drain, names, notify, send, wait, Listen, Notif, Pub, Sub, WaitMode};
use dmpc_protocol::*;
use dmpc_runtime::convert::{plan_of, shared_of, write_plan, PlanMeta};
use dmpc_runtime::{Common, Failure, Result};
use mpc::dmpc::{candidate_plan, initial_plans, offsets_into, SharedPlan, TeamDesign};
use mpc::problem::Plan;
use mpc::solver::SolverSettings;
use nalgebra::DVector;
use std::time::{Duration, Instant};
use tracing::{info, warn};

mod uav;

/// A measurement as drained: step, measured_ns, x, the control in force.
type Measured = (u64, u64, DVector<f64>, DVector<f64>);

#[derive(Parser, Debug)]
#[command(
    name = "dmpc-coordinator",
    about = "Token-passing coordinator of a dmpc team"
)]
struct Cli {
    #[command(flatten)]
    common: Common,
    /// Busy-poll for the agents' replies instead of blocking.
    #[arg(long)]
    spin: bool,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    if let Err(e) = dmpc_runtime::init_logging(&cli.common.out, "coordinator") {
        eprintln!("coordinator: {e}");
        return std::process::ExitCode::FAILURE;
    }
    match run(&cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!(event = "failure", reason = %e);
            eprintln!("coordinator: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// An agent's plan received but not yet accepted, with its timings.
struct Pending {
    p: usize,
    pos: usize,
    msg: Box<PlanMsg>,
    sent_ns: u64,
    received_ns: u64,
    prev_done_ns: u64,
}

/// What the coordinator knows of one subsystem.
struct Member {
    pid: Option<u32>,
    dead: bool,
    /// Accepted plan: step, source, full plan, shared part, and its message (for replay).
    step: u64,
    source: u32,
    plan: Plan,
    shared: SharedPlan,
    msg: Box<PlanMsg>,
}

struct Coordinator {
    team: TeamDesign,
    members: Vec<Member>,
    plan_subs: Vec<Sub<PlanMsg>>,
    plan_pubs: Vec<Pub<PlanMsg>>,
    meas_subs: Vec<Sub<MeasurementMsg>>,
    /// Per subsystem, the newest measurement drained so far: (step, measured_ns, x,
    /// the control in force).
    latest: Vec<Option<Measured>>,
    hello: Sub<HelloMsg>,
    cmd: Pub<CommandMsg>,
    listener: Listen,
    mode: WaitMode,
    plant_pid: Option<u32>,
    /// A plant-ready event seen while waiting for something else.
    plant_ready: bool,
    /// Notifier of the plant's event (stand-in commands wake it in realtime).
    plant_notifier: Notif,
}

impl Coordinator {
    /// Reads hellos: records pids; an agent that says hello again has restarted and
    /// rejoins (we replay the accepted plans so it can resume from them).
    fn hellos(&mut self) -> Result<Vec<usize>> {
        let mut rejoined = Vec::new();
        let mut seen = Vec::new();
        drain(&self.hello, |h| seen.push(*h))?;
        for h in seen {
            match h.role {
                ROLE_PLANT => self.plant_pid = Some(h.pid),
                ROLE_AGENT => {
                    let q = h.subsystem as usize;
                    if let Some(m) = self.members.get_mut(q) {
                        // a heartbeat of the old process (drained late) is not a rejoin
                        let new_process = m.pid != Some(h.pid) && runs::process_alive(h.pid);
                        if new_process {
                            rejoined.push(q);
                            m.pid = Some(h.pid);
                            m.dead = false;
                        } else if m.pid.is_none() {
                            m.pid = Some(h.pid);
                        }
                    }
                }
                _ => {}
            }
        }
        if !rejoined.is_empty() {
            for (q, m) in self.members.iter().enumerate() {
                let msg = *m.msg;
                send(&self.plan_pubs[q], |d| *d = msg)?;
            }
        }
        Ok(rejoined)
    }

    /// The measurements of step `k`, or of the newest step all subsystems have been
    /// measured at if the plant is already further (realtime, after an overrun).
    fn measurements(&self, k: u64) -> Result<(u64, Vec<DVector<f64>>)> {
        let mut got: Vec<Vec<(u64, DVector<f64>)>> = Vec::with_capacity(self.meas_subs.len());
        for s in &self.meas_subs {
            let mut list = Vec::new();
            drain(s, |m| {
                if m.step >= k {
                    list.push((m.step, DVector::from_column_slice(&m.x[..m.nx as usize])));
                }
            })?;
            got.push(list);
        }
        let newest = got
            .iter()
            .map(|l| l.iter().map(|(s, _)| *s).max())
            .collect::<Option<Vec<u64>>>()
            .and_then(|v| v.into_iter().min())
            .ok_or_else(|| {
                Failure(format!(
                    "no measurement of every subsystem at step {k} or later"
                ))
            })?;
        let xs = got
            .into_iter()
            .enumerate()
            .map(|(q, l)| {
                l.into_iter()
                    .find(|(s, _)| *s == newest)
                    .map(|(_, x)| x)
                    .ok_or_else(|| {
                        Failure(format!("no measurement of subsystem {q} at step {newest}"))
                    })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok((newest, xs))
    }

    /// The newest step subsystem `q` has been measured at (at least `k`); the other
    /// measurement queues are emptied.
    /// Drains subsystem q's measurements into `latest`.
    fn drain_measurements(&mut self, q: usize) -> Result<()> {
        let latest = &mut self.latest[q];
        drain(&self.meas_subs[q], |m| {
            if latest.as_ref().is_none_or(|(s, ..)| m.step >= *s) {
                *latest = Some((
                    m.step,
                    m.measured_ns,
                    DVector::from_column_slice(&m.x[..m.nx as usize]),
                    DVector::from_column_slice(&m.u_in_force[..(m.nu as usize).min(MAX_NU)]),
                ));
            }
        })?;
        Ok(())
    }

    /// The newest step subsystem `q` has been measured at (at least `k`), and when.
    fn newest_step(&mut self, q: usize, k: u64) -> Result<(u64, u64)> {
        self.drain_measurements(q)?;
        match &self.latest[q] {
            Some((s, ns, ..)) if *s >= k => Ok((*s, *ns)),
            _ => Err(Failure(format!(
                "no measurement of subsystem {q} at step {k} or later"
            ))),
        }
    }

    /// Subsystem q's measurement of step k (realtime with offsets). It is due at
    /// kT + t_p, before the deadline kT + t̄_p; for an allowance shorter than the plant's
    /// send jitter it may come a little after, so this polls for up to `patience`.
    fn measurement_of(
        &mut self,
        q: usize,
        k: u64,
        patience: Duration,
    ) -> Result<(DVector<f64>, DVector<f64>)> {
        let until = Instant::now() + patience;
        loop {
            self.drain_measurements(q)?;
            match &self.latest[q] {
                Some((s, _, x, u)) if *s == k => return Ok((x.clone(), u.clone())),
                Some((s, ..)) if *s > k => break,
                _ if Instant::now() >= until => break,
                _ => std::thread::sleep(Duration::from_micros(100)),
            }
        }
        Err(Failure(format!(
            "no measurement of subsystem {q} at step {k}"
        )))
    }

    fn accept(&mut self, q: usize, msg: &PlanMsg, plan: Plan) {
        let m = &mut self.members[q];
        m.step = msg.step;
        m.source = msg.source;
        m.shared = shared_of(msg);
        m.plan = plan;
        *m.msg = *msg;
    }

    /// Publishes `plan` as the coordinator's plan for subsystem q at step k, with its
    /// first input as q's command, and accepts it.
    fn publish_own(&mut self, q: usize, k: u64, status: u32, plan: Plan) -> Result<()> {
        let shared = mpc::dmpc::SharedPlan::from_plan(
            &self.team.subproblems[q],
            &plan,
            &self.team.exchange()?.publish[q],
        );
        let meta = PlanMeta {
            step: k,
            subsystem: q as u32,
            source: SOURCE_COORDINATOR,
            status,
            token_sent_ns: 0,
            woke_ns: 0,
            solve_ns: 0,
        };
        let mut copy: Option<PlanMsg> = None;
        send(&self.plan_pubs[q], |m| {
            write_plan(m, meta, &plan, &shared);
            copy = Some(*m);
        })?;
        let u0 = plan.u[0].clone();
        send(&self.cmd, |m| {
            m.step = k;
            m.subsystem = q as u32;
            m.source = SOURCE_COORDINATOR;
            m.nu = u0.len() as u32;
            m.u[..u0.len()].copy_from_slice(u0.as_slice());
            m.sent_ns = now_ns();
        })?;
        notify(&self.plant_notifier, EVENT_COMMAND)?;
        let msg = copy.expect("sent");
        self.accept(q, &msg, plan);
        Ok(())
    }

    /// Accepts a pending agent plan and logs its hop.
    fn settle(
        &mut self,
        pending: &mut Option<Pending>,
        loaded: &dmpc_scenario::team_scenario::TeamLoaded,
    ) {
        let Some(d) = pending.take() else { return };
        let (p, msg) = (d.p, &*d.msg);
        let plan = plan_of(
            msg,
            &self.team.subproblems[p],
            &loaded.spec.subsystems[p].cost,
        );
        info!(
            event = "hop",
            step = msg.step,
            subsystem = p,
            position = d.pos,
            hop_us = us_between(d.sent_ns, msg.woke_ns),
            handoff_us = us_between(d.prev_done_ns, msg.woke_ns),
            reply_us = us_between(msg.published_ns, d.received_ns),
            solve_us = msg.solve_ns as f64 / 1e3,
            status = msg.status,
            fallback = msg.status == STATUS_FALLBACK,
            stand_in = false,
        );
        self.accept(p, msg, plan);
    }

    /// Waits up to `timeout` for event `id`, handling hellos meanwhile.
    fn wait_for(&mut self, id: usize, timeout: Duration) -> Result<bool> {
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
                self.hellos()?;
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
}

fn run(cli: &Cli) -> Result<()> {
    let c = &cli.common;
    if dmpc_runtime::is_uav_file(&c.scenario) {
        return uav::run(c, cli.spin);
    }
    let loaded = dmpc_runtime::load_team(c)?;
    let settings = SolverSettings::default();
    let spec = loaded.spec.clone();
    let np = spec.subsystems.len();
    let mut order = loaded.order.clone();
    let team = TeamDesign::new(&spec, &order)?;
    let exchange = team.exchange()?;
    let max_rows = exchange.publish.iter().map(Vec::len).max().unwrap_or(0);
    let (nx, nu) = spec.subsystems.iter().fold((0, 0), |(a, b), s| {
        (a.max(s.system.nx()), b.max(s.system.nu()))
    });
    check_limits(np, spec.horizon, nx, nu, max_rows)?;
    let run = &loaded.run;
    let cfg = dmpc_runtime::config(c)?;
    let ports = Ports::new(&cfg, "coordinator", np)?;
    let plan_subs = (0..np)
        .map(|q| ports.subscriber(&names::plan(q)))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let plan_pubs = (0..np)
        .map(|q| ports.publisher(&names::plan(q)))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let meas_subs = (0..np)
        .map(|q| ports.subscriber(&names::meas(q)))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let tokens: Vec<Pub<TokenMsg>> = (0..np)
        .map(|q| ports.publisher(&names::token(q)))
        .collect::<std::result::Result<_, _>>()?;
    let wakes: Vec<Notif> = (0..np)
        .map(|q| ports.notifier(&names::wake(q)))
        .collect::<std::result::Result<_, _>>()?;
    let commit: Pub<CommitMsg> = ports.publisher(names::COMMIT)?;
    let control: Pub<ControlMsg> = ports.publisher(names::CONTROL)?;
    let plant = ports.notifier(names::PLANT)?;
    let mut co = Coordinator {
        members: Vec::new(),
        plan_subs,
        plan_pubs,
        meas_subs,
        latest: vec![None; np],
        hello: ports.subscriber(names::HELLO)?,
        cmd: ports.publisher(names::CMD)?,
        listener: ports.listener(names::COORD)?,
        mode: if cli.spin {
            WaitMode::Spin
        } else {
            WaitMode::Event
        },
        plant_pid: None,
        plant_ready: false,
        plant_notifier: ports.notifier(names::PLANT)?,
        team,
    };
    let shutdown = |step: u64| -> Result<()> {
        send(&control, |m| {
            m.kind = CONTROL_SHUTDOWN;
            m.step = step;
        })?;
        for w in &wakes {
            notify(w, EVENT_CONTROL)?;
        }
        notify(&plant, EVENT_CONTROL)?;
        Ok(())
    };
    let result = drive(
        &mut co, cli, &loaded, &mut order, settings, run, &tokens, &wakes, &commit, &plant,
        &control,
    );
    let last = match &result {
        Ok(k) => *k,
        Err(_) => 0,
    };
    let stopped = shutdown(last);
    result.map(|_| ())?;
    stopped
}

#[allow(clippy::too_many_arguments)]
fn drive(
    co: &mut Coordinator,
    cli: &Cli,
    loaded: &dmpc_scenario::team_scenario::TeamLoaded,
    order: &mut Vec<usize>,
    settings: SolverSettings,
    run: &dmpc_scenario::team_scenario::RunSettings,
    tokens: &[Pub<TokenMsg>],
    wakes: &[Notif],
    commit: &Pub<CommitMsg>,
    plant: &Notif,
    control: &Pub<ControlMsg>,
) -> Result<u64> {
    let c = &cli.common;
    let np = loaded.spec.subsystems.len();
    let (pids, plant_pid) = wait_connected(&co.listener, &co.hello, np, run.startup_timeout_s, c)?;
    co.plant_pid = Some(plant_pid);
    send(control, |m| m.kind = CONTROL_START)?;
    notify(plant, EVENT_CONTROL)?;
    if run.clock == dmpc_scenario::team_scenario::Clock::Realtime
        && loaded.timed.is_none()
        && run.deadline_ms * np as f64 >= run.period_ms
    {
        return Err(Failure(format!(
            "realtime clock: {np} agents × deadline {} ms must fit in the period of {} ms (set run.deadline_ms or run.period_ms)",
            run.deadline_ms, run.period_ms
        )));
    }
    let deadline = Duration::from_secs_f64(run.deadline_ms / 1e3);
    let period = Duration::from_secs_f64(run.period_ms / 1e3);
    // model time within a step → wall ns ([run.timing])
    let model_period = loaded.timed.as_ref().map_or(1.0, |t| t.team.timing.period);
    let wall_ns = |t: f64| (t / model_period * run.period_ms * 1e6) as u64;
    let plant_timeout = Duration::from_secs_f64(run.deadline_ms / 1e3 * np as f64 + 10.0);
    let mut next = 0u64;
    while next < run.steps as u64 {
        // the plant has measured x(k)
        if !co.wait_for(EVENT_PLANT_READY, plant_timeout)? {
            return Err(Failure(format!(
                "the plant did not publish the measurements of step {next}"
            )));
        }
        let step_start = now_ns();
        let timed_realtime =
            loaded.timed.is_some() && run.clock == dmpc_scenario::team_scenario::Clock::Realtime;
        // with offsets (realtime), only the first subsystem in the order is measured by
        // now; the step's wall start follows from that measurement's instant
        let mut step_wall_ns = 0u64;
        let (k, xs) = if timed_realtime && next > 0 {
            let (k, at) = co.newest_step(order[0], next)?;
            let t = &loaded.timed.as_ref().expect("timed").team;
            step_wall_ns = at.saturating_sub(wall_ns(t.timing.measure[order[0]]));
            (k, Vec::new())
        } else {
            co.measurements(next)?
        };
        if k > next {
            // realtime: the plant moved on while the team was still planning. Algorithm
            // 4.1 needs every step planned (each plan shifts the previous one), so stop
            warn!(event = "steps_skipped", from = next, to = k);
            return Err(Failure(format!(
                "realtime overrun: the plant reached step {k} while the team was planning step {next}; lengthen run.period_ms or shorten the deadline"
            )));
        }
        next = k + 1;
        // the last agent plan received, accepted only after the next token is out (the
        // bookkeeping and logging then overlap the next agent's solve)
        let mut pending: Option<Pending> = None;
        if co.members.is_empty() {
            // Algorithm 4.1 step 1: the centralized problem for the initial states
            let t0 = Instant::now();
            let xs: Vec<DVector<f64>> = match &loaded.timed {
                // Algorithm 4.2: the initial problem uses the same estimates (4.14) as
                // the agents, with no control in force before the start
                Some(t) => xs
                    .iter()
                    .enumerate()
                    .map(|(q, z)| {
                        let nu = loaded.spec.subsystems[q].system.nu();
                        t.team.estimate(q, z, &DVector::zeros(nu), t.compensate)
                    })
                    .collect(),
                None => xs,
            };
            let plans = initial_plans(&co.team, &xs, settings)?;
            info!(
                event = "initial",
                solve_us = t0.elapsed().as_secs_f64() * 1e3 * 1e3
            );
            for (q, plan) in plans.into_iter().enumerate() {
                let shared = SharedPlan {
                    rows: vec![],
                    values: vec![],
                };
                co.members.push(Member {
                    pid: pids[q],
                    dead: false,
                    step: k,
                    source: SOURCE_COORDINATOR,
                    plan: plan.clone(),
                    shared,
                    msg: Box::new(unsafe_zeroed_plan()),
                });
                co.publish_own(q, k, STATUS_INITIAL, plan)?;
            }
        } else {
            if let Some((_, new)) = run.reorder.iter().find(|(at, _)| *at as u64 == k) {
                *order = new.clone();
                co.team = TeamDesign::new(&loaded.spec, order)?;
                info!(event = "reorder", step = k, order = ?order);
            }
            let mut planned = vec![false; np];
            let mut offsets = vec![
                DVector::zeros(loaded.spec.constraints.polytope.dim());
                loaded.spec.horizon + 1
            ];
            let mut infeasible = false;
            let mut prev_done_ns = step_start;
            for (pos, &p) in order.iter().enumerate() {
                let sent_ns = now_ns();
                let mut got: Option<PlanMsg> = None;
                if co.members[p].dead {
                    co.settle(&mut pending, loaded);
                } else {
                    send(&tokens[p], |t| {
                        t.step = k;
                        t.holder = p as u32;
                        t.position = pos as u32;
                        t.agents = np as u32;
                        for (i, &q) in order.iter().enumerate() {
                            t.order[i] = q as u32;
                        }
                        for (q, m) in co.members.iter().enumerate() {
                            t.use_step[q] = m.step;
                            t.use_source[q] = m.source;
                        }
                        t.sent_ns = now_ns();
                    })?;
                    notify(&wakes[p], EVENT_TOKEN)?;
                    co.settle(&mut pending, loaded);
                    // the deadline is on the shared monotonic clock: a plan published after
                    // it is refused even if it reaches us before we decide
                    // (with offsets, realtime: the end of the agent's allowance, kT + t̄_p)
                    let deadline_ns = match &loaded.timed {
                        Some(t) if timed_realtime => step_wall_ns + wall_ns(t.team.timing.apply[p]),
                        _ => sent_ns + deadline.as_nanos() as u64,
                    };
                    let end =
                        Instant::now() + Duration::from_nanos(deadline_ns.saturating_sub(now_ns()));
                    let mut late = false;
                    while got.is_none() && !late {
                        let left = end.saturating_duration_since(Instant::now());
                        let replied = co.wait_for(p, left)?;
                        drain(&co.plan_subs[p], |m| {
                            if m.step == k && m.source == SOURCE_AGENT {
                                if m.published_ns <= deadline_ns {
                                    got = Some(*m);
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
                        if msg.status == STATUS_INFEASIBLE {
                            infeasible = true;
                        }
                        // the next token names this plan
                        co.members[p].step = k;
                        co.members[p].source = SOURCE_AGENT;
                        pending = Some(Pending {
                            p,
                            pos,
                            msg: Box::new(msg),
                            sent_ns,
                            received_ns,
                            prev_done_ns,
                        });
                        prev_done_ns = msg.published_ns;
                    }
                    None => {
                        let alive = co.members[p].pid.is_some_and(runs::process_alive);
                        if !alive && !co.members[p].dead {
                            co.members[p].dead = true;
                            warn!(event = "agent_dead", step = k, subsystem = p);
                        } else if alive {
                            warn!(event = "deadline_missed", step = k, subsystem = p);
                        }
                        // the candidate (4.39) from the accepted plan and the new state
                        let refs: Vec<&SharedPlan> = co.members.iter().map(|m| &m.shared).collect();
                        offsets_into(p, &refs, &planned, &mut offsets);
                        let design = co.team.subproblems[p].clone();
                        let cost = &loaded.spec.subsystems[p].cost;
                        // the state the agent would have planned from
                        // (and the control in force: the plant's word in realtime, the
                        // committed command in lockstep)
                        let (z, u_in_force) = if timed_realtime {
                            co.measurement_of(p, k, period)?
                        } else {
                            (xs[p].clone(), co.members[p].plan.u[0].clone())
                        };
                        let x = match &loaded.timed {
                            Some(t) => t.team.estimate(p, &z, &u_in_force, t.compensate),
                            None => z,
                        };
                        let cand =
                            candidate_plan(&design, cost, &co.members[p].plan, &x, Some(&offsets));
                        let ok = cand.is_some();
                        let plan = cand.unwrap_or_else(|| co.members[p].plan.clone());
                        if !ok {
                            infeasible = true;
                        }
                        co.publish_own(
                            p,
                            k,
                            if ok {
                                STATUS_STAND_IN
                            } else {
                                STATUS_INFEASIBLE
                            },
                            plan,
                        )?;
                        info!(
                            event = "hop",
                            step = k,
                            subsystem = p,
                            position = pos,
                            stand_in = true,
                            dead = co.members[p].dead,
                            status = if ok {
                                STATUS_STAND_IN
                            } else {
                                STATUS_INFEASIBLE
                            },
                            fallback = true,
                        );
                        prev_done_ns = now_ns();
                    }
                }
                planned[p] = true;
            }
            if infeasible {
                send_commit(co, commit, plant, k)?;
                co.settle(&mut pending, loaded);
                info!(
                    event = "step",
                    step = k,
                    wall_us = us_between(step_start, now_ns()),
                    infeasible = true
                );
                return Err(Failure(format!("infeasible subproblem at step {k}: the run stops (Theorem 4.1's assumptions do not hold)")));
            }
        }
        send_commit(co, commit, plant, k)?;
        co.settle(&mut pending, loaded);
        let dead: Vec<usize> = (0..np).filter(|&q| co.members[q].dead).collect();
        info!(event = "step", step = k, wall_us = us_between(step_start, now_ns()), dead = ?dead);
        if !dmpc_runtime::watched_alive(c) {
            return Err(Failure("the launcher is gone".into()));
        }
    }
    info!(event = "done", steps = run.steps);
    Ok(run.steps as u64)
}

/// Waits until the plant and all `np` agents have said hello (or the startup timeout
/// passes: an error naming who is missing); returns the agents' pids and the plant's.
pub(crate) fn wait_connected(
    listener: &Listen,
    hello: &Sub<HelloMsg>,
    np: usize,
    startup_timeout_s: f64,
    c: &Common,
) -> Result<(Vec<Option<u32>>, u32)> {
    let start = Instant::now();
    let startup = Duration::from_secs_f64(startup_timeout_s);
    let mut pids: Vec<Option<u32>> = vec![None; np];
    let mut plant_pid = None;
    loop {
        let mut ids = Vec::new();
        wait(
            listener,
            WaitMode::Event,
            Duration::from_millis(100),
            &mut ids,
        )?;
        drain(hello, |h| match h.role {
            ROLE_AGENT if (h.subsystem as usize) < np => pids[h.subsystem as usize] = Some(h.pid),
            ROLE_PLANT => plant_pid = Some(h.pid),
            _ => {}
        })?;
        if let (Some(pp), true) = (plant_pid, pids.iter().all(Option::is_some)) {
            info!(
                event = "connected",
                agents = np,
                startup_ms = start.elapsed().as_secs_f64() * 1e3
            );
            return Ok((pids, pp));
        }
        if start.elapsed() > startup || !dmpc_runtime::watched_alive(c) {
            let missing: Vec<usize> = (0..np).filter(|&q| pids[q].is_none()).collect();
            return Err(Failure(format!(
                "startup: after {:.0} s, not connected: {}agents {missing:?}",
                start.elapsed().as_secs_f64(),
                if plant_pid.is_none() { "plant, " } else { "" }
            )));
        }
    }
}

/// Tells the plant that step k is planned and whose command counts for each subsystem.
fn send_commit(co: &Coordinator, commit: &Pub<CommitMsg>, plant: &Notif, k: u64) -> Result<()> {
    send(commit, |m| {
        m.step = k;
        m.agents = co.members.len() as u32;
        for (q, mm) in co.members.iter().enumerate() {
            m.source[q] = mm.source;
        }
    })?;
    notify(plant, EVENT_COMMIT)?;
    Ok(())
}

fn unsafe_zeroed_plan() -> PlanMsg {
    // SAFETY: PlanMsg is Zeroable (integers and floats only).
    unsafe { std::mem::zeroed() }
}
