//! `dmpc-agent`: one subsystem of the team (Algorithm 4.1, step 5, for subsystem p).
//! Waits for the token, reads its measurement and the plans the token names, solves its
//! own subproblem P_p once through `mpc::dmpc::LocalPlanner`, publishes its plan and
//! command, and tells the coordinator it is done.

use clap::Parser;
use dmpc_protocol::ports::{drain, names, notify, send, wait, Listen, Notif, Pub, Sub, WaitMode};
use dmpc_protocol::*;
use dmpc_runtime::convert::{plan_of, shared_of, write_plan, PlanMeta};
use dmpc_runtime::{Common, Failure, Result};
use mpc::dmpc::{local_planner, offsets_into, LocalPlanner, SharedPlan, TeamDesign, TeamSpec};
use mpc::problem::Plan;
use mpc::solver::SolverSettings;
use nalgebra::DVector;
use std::time::Duration;
use tracing::info;

mod uav;

#[derive(Parser, Debug)]
#[command(name = "dmpc-agent", about = "One subsystem of a dmpc team")]
struct Cli {
    #[command(flatten)]
    common: Common,
    /// The subsystem this agent plans for.
    #[arg(long)]
    subsystem: usize,
    /// Busy-poll for the token instead of blocking (lowest latency, one core busy).
    #[arg(long)]
    spin: bool,
}

/// A plan received from subsystem q: its step, source, shared part and (for our own
/// subsystem) the message for rebuilding the full plan.
struct Received {
    step: u64,
    source: u32,
    shared: SharedPlan,
    own: Option<Box<PlanMsg>>,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let name = format!("agent-{}", cli.subsystem);
    if let Err(e) = dmpc_runtime::init_logging(&cli.common.out, &name) {
        eprintln!("{name}: {e}");
        return std::process::ExitCode::FAILURE;
    }
    match run(&cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!(event = "failure", reason = %e);
            eprintln!("{name}: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// The services of agent p (the same for every kind of team).
struct AgentPorts {
    token: Sub<TokenMsg>,
    meas: Sub<MeasurementMsg>,
    plans: Vec<Sub<PlanMsg>>,
    control: Sub<ControlMsg>,
    plan_pub: Pub<PlanMsg>,
    cmd_pub: Pub<CommandMsg>,
    hello: Pub<HelloMsg>,
    coord: Notif,
    plant: Notif,
    wake: Listen,
}

impl AgentPorts {
    fn open(c: &Common, p: usize, np: usize) -> Result<Self> {
        let cfg = dmpc_runtime::config(c)?;
        let ports = Ports::new(&cfg, &format!("agent-{p}"), np)?;
        Ok(Self {
            token: ports.subscriber(&names::token(p))?,
            meas: ports.subscriber(&names::meas(p))?,
            plans: (0..np)
                .map(|q| ports.subscriber(&names::plan(q)))
                .collect::<std::result::Result<_, _>>()?,
            control: ports.subscriber(names::CONTROL)?,
            plan_pub: ports.publisher(&names::plan(p))?,
            cmd_pub: ports.publisher(names::CMD)?,
            hello: ports.publisher(names::HELLO)?,
            coord: ports.notifier(names::COORD)?,
            plant: ports.notifier(names::PLANT)?,
            wake: ports.listener(&names::wake(p))?,
        })
    }
}

/// "Agent p is up" (pid included: a new pid means a restart), and the coordinator woken.
fn send_heartbeat(hello: &Pub<HelloMsg>, coord: &Notif, p: usize) -> Result<()> {
    send(hello, |h| {
        h.sent_ns = now_ns();
        h.role = ROLE_AGENT;
        h.subsystem = p as u32;
        h.pid = std::process::id();
    })?;
    notify(coord, EVENT_HELLO)?;
    Ok(())
}

struct Agent {
    p: usize,
    spec: TeamSpec,
    order: Vec<usize>,
    planner: LocalPlanner,
    /// Our own latest plan by (step, source).
    own: Option<(u64, u32, Plan)>,
    store: Vec<Vec<Received>>,
}

impl Agent {
    fn design(spec: &TeamSpec, order: &[usize], p: usize) -> Result<LocalPlanner> {
        let team = TeamDesign::new(spec, order)?;
        let exchange = team.exchange()?;
        let rows = exchange.publish[p].len();
        let sys = &spec.subsystems[p].system;
        check_limits(
            spec.subsystems.len(),
            spec.horizon,
            sys.nx(),
            sys.nu(),
            rows,
        )?;
        // only subsystem p's subproblem is kept; the rest of the design is dropped here
        Ok(local_planner(
            &team,
            p,
            &exchange,
            SolverSettings::default(),
        )?)
    }

    fn remember(&mut self, m: &PlanMsg) {
        let q = m.subsystem as usize;
        if q >= self.store.len() {
            return;
        }
        let list = &mut self.store[q];
        list.retain(|r| !(r.step == m.step && r.source == m.source));
        list.push(Received {
            step: m.step,
            source: m.source,
            shared: shared_of(m),
            own: (q == self.p).then(|| Box::new(*m)),
        });
        if list.len() > 6 {
            list.remove(0);
        }
    }

    fn find(&self, q: usize, step: u64, source: u32) -> Result<&Received> {
        self.store[q]
            .iter()
            .find(|r| r.step == step && r.source == source)
            .ok_or_else(|| {
                Failure(format!(
                    "the plan of subsystem {q} made at step {step} (source {source}) never arrived"
                ))
            })
    }

    /// Our previous plan as the token names it: kept locally, or rebuilt from the
    /// message (the coordinator's stand-in, or after a restart).
    fn previous(&self, step: u64, source: u32) -> Result<Plan> {
        if let Some((s, src, plan)) = &self.own {
            if *s == step && *src == source {
                return Ok(plan.clone());
            }
        }
        let r = self.find(self.p, step, source)?;
        let msg = r.own.as_ref().expect("own plans keep their message");
        Ok(plan_of(msg, self.planner.design(), self.planner.cost()))
    }
}

fn run(cli: &Cli) -> Result<()> {
    let c = &cli.common;
    if dmpc_runtime::is_uav_file(&c.scenario) {
        return uav::run(c, cli.subsystem, cli.spin);
    }
    let loaded = dmpc_runtime::load_team(c)?;
    let np = loaded.spec.subsystems.len();
    let p = cli.subsystem;
    if p >= np {
        return Err(Failure(format!(
            "--subsystem {p}: the team has {np} subsystems"
        )));
    }
    let planner = Agent::design(&loaded.spec, &loaded.order, p)?;
    let ny = loaded.spec.constraints.polytope.dim();
    let realtime = loaded.run.clock == dmpc_scenario::team_scenario::Clock::Realtime;
    let n = loaded.spec.horizon;
    let mut agent = Agent {
        p,
        spec: loaded.spec,
        order: loaded.order,
        planner,
        own: None,
        store: (0..np).map(|_| Vec::new()).collect(),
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
        plant,
        wake,
    } = AgentPorts::open(c, p, np)?;
    let heartbeat = || send_heartbeat(&hello, &coord, p);
    heartbeat()?;
    info!(event = "ready", subsystem = p, pid = std::process::id());
    let mode = if cli.spin {
        WaitMode::Spin
    } else {
        WaitMode::Event
    };
    let mut ids = Vec::new();
    let mut last_step: Option<u64> = None;
    let mut offsets = vec![DVector::zeros(ny); n + 1];
    let mut x = DVector::zeros(agent.planner.design().system.nx());
    let period = Duration::from_secs_f64(loaded.run.period_ms / 1e3);
    // Algorithm 4.2: the estimate x̂_p(k−1), for the prediction error
    // x̂(k) − A x̂(k−1) − B u(k−1) with the control the plant says was in force
    let timed = loaded.timed;
    let mut last_estimate: Option<(u64, DVector<f64>)> = None;
    let nu = agent.planner.design().system.nu();
    let mut u_in_force = DVector::zeros(nu);
    let mut irregular = false;
    loop {
        wait(&wake, mode, Duration::from_millis(250), &mut ids)?;
        // the token hop ends when the token's event wakes us; a token found after a
        // timeout is stamped when found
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
        // the measurement of step k; that of step k − 1 seeds the first prediction error
        let mut earlier: Option<(DVector<f64>, DVector<f64>)> = None;
        let mut take =
            |x: &mut DVector<f64>, u: &mut DVector<f64>, irr: &mut bool| -> Result<bool> {
                let mut have = false;
                drain(&meas, |m| {
                    let mu =
                        DVector::from_column_slice(&m.u_in_force[..(m.nu as usize).min(MAX_NU)]);
                    if m.step == k {
                        x.copy_from_slice(&m.x[..m.nx as usize]);
                        if mu.len() == u.len() {
                            u.copy_from(&mu);
                        }
                        *irr = m.irregular != 0;
                        have = true;
                    } else if m.step + 1 == k {
                        earlier = Some((DVector::from_column_slice(&m.x[..m.nx as usize]), mu));
                    }
                })?;
                Ok(have)
            };
        let mut have = take(&mut x, &mut u_in_force, &mut irregular)?;
        if timed.is_some() && realtime {
            // with offsets the token may come before our measurement instant kT + t_p
            let until = std::time::Instant::now() + period;
            let mut more = Vec::new();
            while !have && std::time::Instant::now() < until {
                wait(
                    &wake,
                    mode,
                    until.saturating_duration_since(std::time::Instant::now()),
                    &mut more,
                )?;
                let mut stop = false;
                drain(&control, |m| stop |= m.kind == CONTROL_SHUTDOWN)?;
                if stop {
                    info!(event = "shutdown", subsystem = p);
                    return Ok(());
                }
                have = take(&mut x, &mut u_in_force, &mut irregular)?;
            }
        }
        if !have {
            // e.g. just restarted mid-step: the coordinator stands in for this step
            tracing::warn!(
                event = "skip",
                step = k,
                subsystem = p,
                reason = "no measurement for this step"
            );
            continue;
        }
        let drain_start = now_ns();
        for s in &plans {
            drain(s, |m| agent.remember(m))?;
        }
        let drain_us = us_between(drain_start, now_ns());
        let order: Vec<usize> = tok.order[..np].iter().map(|&q| q as usize).collect();
        if order != agent.order {
            // Remark 4.3: a new planning order changes the sets (4.7) of our position
            agent.planner = Agent::design(&agent.spec, &order, p)?;
            agent.order = order;
            info!(event = "reorder", subsystem = p, step = k);
        }
        let planned: Vec<bool> = (0..np).map(|q| tok.use_step[q] == k).collect();
        let previous = match agent.previous(tok.use_step[p], tok.use_source[p]) {
            Ok(pl) => pl,
            Err(e) => {
                tracing::warn!(event = "skip", step = k, subsystem = p, reason = %e);
                continue;
            }
        };
        let refs: Result<Vec<&SharedPlan>> = (0..np)
            .map(|q| {
                if q == p {
                    Ok(&EMPTY) // offsets_into skips the subsystem itself
                } else {
                    agent
                        .find(q, tok.use_step[q], tok.use_source[q])
                        .map(|r| &r.shared)
                }
            })
            .collect();
        let refs = match refs {
            Ok(r) => r,
            Err(e) => {
                // a plan this token names has not reached us (e.g. just restarted):
                // the coordinator stands in for this step
                tracing::warn!(event = "skip", step = k, subsystem = p, reason = %e);
                continue;
            }
        };
        offsets_into(p, &refs, &planned, &mut offsets);
        let mut prediction_error = f64::NAN;
        let estimate = match &timed {
            Some(t) => {
                // (4.14): the measurement of kT + t_p carried to kT + t̄_p with the
                // control in force, as the plant reports it
                let xh = t.team.estimate(p, &x, &u_in_force, t.compensate);
                let before = match (&last_estimate, &earlier) {
                    (Some((s, xp)), _) if s + 1 == k => Some(xp.clone()),
                    (_, Some((z, u))) => Some(t.team.estimate(p, z, u, t.compensate)),
                    _ => None,
                };
                // an interval whose control came late or not at all is outside the model
                if let (Some(xp), false) = (before, irregular) {
                    let md = &t.team.models[p];
                    prediction_error = (&xh - &md.a * xp - &md.b * &u_in_force).amax();
                }
                xh
            }
            None => x.clone(),
        };
        let out = agent.planner.solve(&estimate, &offsets, &previous)?;
        let status = match (&out.plan, out.step.fallback) {
            (None, _) => STATUS_INFEASIBLE,
            (Some(_), true) => STATUS_FALLBACK,
            (Some(_), false) => STATUS_SOLVED,
        };
        let plan = out.plan.unwrap_or(previous);
        let shared = agent.planner.share(&plan);
        let meta = PlanMeta {
            step: k,
            subsystem: p as u32,
            source: SOURCE_AGENT,
            status,
            token_sent_ns: tok.sent_ns,
            woke_ns,
            solve_ns: out.step.solve_time.as_nanos() as u64,
        };
        // the command first: a plan the coordinator accepts always has its command sent
        send(&cmd_pub, |m| {
            m.step = k;
            m.subsystem = p as u32;
            m.source = SOURCE_AGENT;
            m.nu = plan.u[0].len() as u32;
            m.u[..plan.u[0].len()].copy_from_slice(plan.u[0].as_slice());
            m.sent_ns = now_ns();
        })?;
        send(&plan_pub, |m| write_plan(m, meta, &plan, &shared))?;
        notify(&coord, p)?;
        if realtime {
            // the realtime plant applies a command the moment it arrives
            notify(&plant, EVENT_COMMAND)?;
        }
        info!(
            event = "step",
            step = k,
            subsystem = p,
            solve_us = out.step.solve_time.as_secs_f64() * 1e6,
            token_hop_us = us_between(tok.sent_ns, woke_ns),
            busy_us = us_between(woke_ns, now_ns()),
            drain_us = drain_us,
            status = status,
            fallback = out.step.fallback,
            solver = ?out.step.status,
            prediction_error = prediction_error,
        );
        if timed.is_some() {
            last_estimate = Some((k, estimate));
        }
        agent.own = Some((k, SOURCE_AGENT, plan));
        last_step = Some(k);
    }
}

static EMPTY: SharedPlan = SharedPlan {
    rows: Vec::new(),
    values: Vec::new(),
};

use dmpc_protocol::clock::us_between;
