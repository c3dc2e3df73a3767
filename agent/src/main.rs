//! `dmpc-agent`: one subsystem of the team (Algorithm 4.1, step 5, for subsystem p),
//! for every team kind. Waits for the token, reads its measurement and the plans the
//! token names — the new plans of the subsystems before it this step, the previous plans
//! of those after it — solves its own subproblem once (the kind's
//! [`mpc::team_kind::Subproblem`]), publishes its plan and command, and tells the
//! coordinator it is done. A restarted agent resumes from the plans the coordinator
//! replays to it.

use clap::Parser;
use dmpc_protocol::clock::us_between;
use dmpc_protocol::ports::{
    drain, drain_slice, each, names, notify, send, send_slice, wait, Listen, Notif, Pub, SlicePub,
    SliceSub, Sub, WaitMode,
};
use dmpc_protocol::*;
use dmpc_runtime::convert::{plan_len, view, write_plan, PlanMeta};
use dmpc_runtime::events::{emit, Event, Planned, Role};
use dmpc_runtime::recorder::{Continuation, PlanMsg, Record, Recorder, Turn};
use dmpc_runtime::wire::{send_command, Measurement, Token};
use dmpc_runtime::{AgentArgs, Common, Failure, Here, Result, WithPlanners};
use dmpc_scenario::team_scenario::{Clock, RunSettings};
use mpc::team_kind::{Held, Others, Subproblem, TeamKind};
use nalgebra::DVector;
use std::time::{Duration, Instant};

#[derive(Parser, Debug)]
#[command(name = "dmpc-agent", about = "One subsystem of a dmpc team")]
struct Cli {
    #[command(flatten)]
    agent: AgentArgs,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let name = format!("agent-{}", cli.agent.subsystem);
    dmpc_runtime::process_main(&cli.agent.common.out, &name, || {
        let team = dmpc_runtime::load(&cli.agent.common)?;
        dmpc_runtime::with_planners(&team, &cli)
    })
}

/// The services of agent p.
struct AgentPorts {
    token: SliceSub<TokenHeader, u64>,
    meas: SliceSub<MeasurementHeader, f64>,
    plans: Vec<SliceSub<PlanHeader, f64>>,
    control: Sub<ControlMsg>,
    plan_pub: SlicePub<PlanHeader, f64>,
    cmd_pub: SlicePub<CommandHeader, f64>,
    hello: Pub<HelloMsg>,
    coord: Notif,
    plant: Notif,
    wake: Listen,
}

impl AgentPorts {
    fn open(c: &Common, p: usize, sizes: Sizes) -> Result<Self> {
        let cfg = dmpc_runtime::config(c)?;
        let ports = Ports::new(&cfg, &format!("agent-{p}"), sizes)?;
        Ok(Self {
            token: ports.slice_subscriber(&names::token(p))?,
            meas: ports.slice_subscriber(&names::meas(p))?,
            plans: each(sizes.agents, names::plan, |n| ports.slice_subscriber(n))?,
            control: ports.subscriber(names::CONTROL)?,
            plan_pub: ports.slice_publisher(&names::plan(p))?,
            cmd_pub: ports.slice_publisher(names::CMD)?,
            hello: ports.publisher(names::HELLO)?,
            coord: ports.notifier(names::COORD)?,
            plant: ports.notifier(names::PLANT)?,
            wake: ports.listener(&names::wake(p))?,
        })
    }

    /// "Agent p is up" (pid included: a new pid means a restart), the coordinator woken.
    fn heartbeat(&self, p: usize) -> Result<()> {
        send(&self.hello, |h| {
            h.sent_ns = now_ns();
            h.role = ROLE_AGENT;
            h.subsystem = p as u32;
            h.pid = std::process::id();
            h.host = dmpc_protocol::this_host();
        })?;
        notify(&self.coord, EVENT_HELLO)?;
        Ok(())
    }

    /// Reads the control messages: a shutdown, and the pid of a coordinator that
    /// started or resumed the run.
    fn control(&self) -> Result<Control> {
        let mut c = Control::default();
        drain(&self.control, |m| match m.kind {
            CONTROL_SHUTDOWN => c.shutdown = true,
            CONTROL_START => c.coordinator = Some((m.pid, m.host)),
            CONTROL_RESUME => {
                c.coordinator = Some((m.pid, m.host));
                c.resume = true;
            }
            _ => {}
        })?;
        Ok(c)
    }
}

/// What the control messages said.
#[derive(Default)]
struct Control {
    shutdown: bool,
    /// The pid and host of the coordinator that sequences the run (from its start or
    /// resume).
    coordinator: Option<(u32, u32)>,
    /// A coordinator takes the run over: publish the standing plan.
    resume: bool,
}

/// A plan received from subsystem q: what the others read of it, and for our own
/// subsystem the full plan (to resume from a stand-in or after a restart).
struct Received<K: TeamKind> {
    step: u64,
    source: u32,
    shared: K::Shared,
    own: Option<Held<K::Plan>>,
}

/// Plans received, per subsystem, newest last.
struct Store<K: TeamKind> {
    p: usize,
    lists: Vec<Vec<Received<K>>>,
}

impl<K: TeamKind> Store<K> {
    fn remember(&mut self, kind: &K, m: &PlanHeader, payload: &[f64]) {
        let q = m.subsystem as usize;
        if q >= self.lists.len() {
            return;
        }
        let Some(v) = view(m, payload) else {
            return;
        };
        let Ok(shared) = kind.decode_shared(q, &v) else {
            return;
        };
        let own = if q == self.p {
            match kind.decode(q, &v) {
                Ok(plan) => Some(Held {
                    plan,
                    from: DVector::from_column_slice(v.from),
                }),
                Err(_) => return,
            }
        } else {
            None
        };
        let list = &mut self.lists[q];
        list.retain(|r| !(r.step == m.step && r.source == m.source));
        list.push(Received {
            step: m.step,
            source: m.source,
            shared,
            own,
        });
        if list.len() > 6 {
            list.remove(0);
        }
    }

    /// Our own newest plan that the coordinator made (an initial plan or a stand-in),
    /// with its step.
    fn coordinators_own(&self) -> Option<(u64, &Held<K::Plan>)> {
        self.lists[self.p]
            .iter()
            .filter(|r| r.source == SOURCE_COORDINATOR)
            .filter_map(|r| r.own.as_ref().map(|h| (r.step, h)))
            .max_by_key(|(s, _)| *s)
    }

    fn find(&self, q: usize, step: u64, source: u32) -> Result<&Received<K>> {
        self.lists[q]
            .iter()
            .find(|r| r.step == step && r.source == source)
            .ok_or_else(|| {
                Failure::Message(format!(
                    "the plan of subsystem {q} made at step {step} (source {source}) never arrived"
                ))
            })
    }
}

/// How often an agent says hello when nothing else happens (so a coordinator that
/// restarts finds it).
const HEARTBEAT: Duration = Duration::from_millis(250);

/// When the agent flies without its coordinator (issue 16): the plant says the step is
/// not coordinated, or the coordinator's pid is gone, or no token came within the
/// coordinator timeout of the measurement.
struct Lost {
    /// The coordinator's pid and host (its pid is checked only there).
    coordinator: Option<(u32, u32)>,
    timeout: Duration,
    /// The newest measured step not planned yet, and when it was first seen.
    waiting: Option<(u64, Instant)>,
}

impl Lost {
    /// The measurement to fly a continuation from now, if any; `planned`: the last
    /// step a plan of ours counts for (none before the initial plans: nothing to
    /// continue from).
    fn due<'m>(
        &mut self,
        measured: &'m [Measurement],
        planned: Option<u64>,
    ) -> Option<&'m Measurement> {
        let last = planned?;
        let m = measured
            .iter()
            .filter(|m| m.step > last)
            .max_by_key(|m| m.step)?;
        if !m.coordinated {
            return Some(m);
        }
        let since = match self.waiting {
            Some((s, t)) if s == m.step => t,
            _ => {
                self.waiting = Some((m.step, Instant::now()));
                Instant::now()
            }
        };
        let gone = self
            .coordinator
            .is_some_and(|(pid, host)| Here::this().gone(host, pid));
        (gone || since.elapsed() > self.timeout).then_some(m)
    }

    /// An agent started after the coordinator's start message (a restart) learns its
    /// pid from the launcher's `pids.json`, where a restarted coordinator's pid is too.
    fn learn_coordinator(&mut self, out: &std::path::Path) {
        if let Some(pid) =
            dmpc_runtime::launched_pids(out).and_then(|p| p.get("coordinator").copied())
        {
            // the launcher's pids are of this host
            self.coordinator = Some((pid, dmpc_protocol::this_host()));
        }
    }
}

/// The plan that counts for us: our own newest, or the coordinator's for us (a
/// stand-in that replaced a late plan, an initial plan) when it is as new.
fn standing<'a, K: TeamKind>(
    own: &'a Option<(u64, Held<K::Plan>)>,
    store: &'a Store<K>,
) -> Option<(u64, &'a Held<K::Plan>)> {
    let mine = own.as_ref().map(|(s, h)| (*s, h));
    match (mine, store.coordinators_own()) {
        (Some(a), Some(b)) => Some(if b.0 >= a.0 { b } else { a }),
        (a, b) => a.or(b),
    }
}

/// Publishes `msg` as our plan (no token: a continuation, or the standing plan a
/// resuming coordinator asks for).
fn publish_plan(ports: &AgentPorts, msg: &PlanMsg) -> Result<()> {
    send_slice(&ports.plan_pub, msg.payload.len(), |h, s| {
        *h = msg.header();
        s.copy_from_slice(&msg.payload);
        h.published_ns = now_ns();
        h.host = dmpc_protocol::this_host();
    })?;
    Ok(())
}

impl WithPlanners for &Cli {
    type Out = ();
    fn run<K: TeamKind>(self, kind: K, run: &RunSettings, sizes: Sizes) -> Result<()> {
        agent(self, kind, run, sizes)
    }
}

fn agent<K: TeamKind>(cli: &Cli, mut kind: K, run: &RunSettings, sizes: Sizes) -> Result<()> {
    let c = &cli.agent.common;
    let p = cli.agent.subsystem;
    let np = kind.size();
    if p >= np {
        return Err(Failure::Argument(format!(
            "--subsystem {p}: the team has {np} subsystems"
        )));
    }
    let timing = kind.timing();
    let staggered_realtime = timing.staggered && run.clock == Clock::Realtime;
    // with offsets in realtime the plan is due at p's application instant: the budget is
    // its allowance t̄_p − t_p (from its measurement), not run.deadline_ms
    kind.set_deadline(dmpc_runtime::agent_deadline_s(&timing, run, p));
    // only subsystem p's subproblem is built
    let mut planner = kind.planner(p)?;
    // a restarted agent: the last plan its earlier life sent (continuations are
    // flushed at once), to fly on from if no coordinator is there to replay it
    // (or the coordinator's for it, a stand-in, if that is newer: the plan that counted)
    let earlier = dmpc_runtime::recorder::newest(
        dmpc_runtime::recorder::last_sent(&dmpc_runtime::recorder::path(
            &c.out,
            &format!("agent-{p}"),
        )),
        dmpc_runtime::recorder::last_counted(
            &dmpc_runtime::recorder::path(&c.out, "coordinator"),
            p,
        ),
    )
    .and_then(|m| {
        let v = m.view()?;
        let plan = kind.decode(p, &v).ok()?;
        Some((
            m.step,
            Held {
                plan,
                from: DVector::from_column_slice(v.from),
            },
        ))
    });
    let mut rec = Recorder::open(&c.out, &format!("agent-{p}")).map_err(Failure::RunFolder)?;
    let ports = AgentPorts::open(c, p, sizes)?;
    ports.heartbeat(p)?;
    emit(&Event::Ready {
        role: Role::Agent,
        subsystem: Some(p),
        pid: std::process::id(),
        kind: kind.name().into(),
        clock: dmpc_runtime::clock_name(run.clock).into(),
        seed: run.seed,
        subsystems: np,
    });
    let mode = if cli.agent.spin {
        WaitMode::Spin
    } else {
        WaitMode::Event
    };
    let period = Duration::from_secs_f64(run.period_ms / 1e3);
    let mut store: Store<K> = Store {
        p,
        lists: (0..np).map(|_| Vec::new()).collect(),
    };
    let mut measured: Vec<Measurement> = Vec::new();
    let take_measurements = |measured: &mut Vec<Measurement>| -> Result<()> {
        drain_slice(&ports.meas, |h, s| measured.extend(Measurement::read(h, s)))?;
        if measured.len() > 4 {
            measured.drain(..measured.len() - 4);
        }
        Ok(())
    };
    // our own latest plan (it need not come back through the service)
    let mut own_is_sent = earlier.is_some();
    let mut last_step: Option<u64> = earlier.as_ref().map(|(s, _)| *s);
    let mut own: Option<(u64, Held<K::Plan>)> = earlier;
    // `own_is_sent`: `own` is the plan we sent at its step (not a standing plan
    // re-published on a resume)
    let mut last_estimate: Option<(u64, DVector<f64>)> = None;
    let mut ids = Vec::new();
    let mut lost = Lost {
        coordinator: None,
        timeout: run.coordinator_timeout(np),
        waiting: None,
    };
    let mut last_hello = Instant::now();
    // a token whose measurement or named plans have not arrived yet, and since when:
    // from another host they may come after it (each sample crosses on its own); the
    // link wakes us when they land. Given up after the deadline (the coordinator
    // stands in by then), or for a newer token.
    // (with what changed at its step: `sync_to` reports a step's changes once)
    let mut pending: Option<(Token, Instant, mpc::team_kind::Changes)> = None;
    let patience = Duration::from_secs_f64(run.deadline_ms / 1e3);
    loop {
        wait(&ports.wake, mode, Duration::from_millis(100), &mut ids)?;
        // the token hop ends when the token's event wakes us; a token found after a
        // timeout is stamped when found
        let mut woke_ns = now_ns();
        if last_hello.elapsed() >= HEARTBEAT {
            ports.heartbeat(p)?;
            last_hello = Instant::now();
        }
        let ctl = ports.control()?;
        if ctl.shutdown {
            emit(&Event::Shutdown { step: last_step });
            return Ok(());
        }
        if ctl.coordinator.is_some() {
            lost.coordinator = ctl.coordinator;
        }
        if ctl.resume {
            // a coordinator takes the run over from everyone's standing plan
            for s in &ports.plans {
                drain_slice(s, |h, v| store.remember(&kind, h, v))?;
            }
            if let Some((step, held)) = standing(&own, &store) {
                let (step, held) = (step, held.clone());
                let msg = PlanMsg::of_plan(
                    &kind,
                    p,
                    (step, SOURCE_AGENT, STATUS_CONTINUATION),
                    &held.plan,
                    &held.from,
                );
                publish_plan(&ports, &msg)?;
                notify(&ports.coord, agent_event(p))?;
                own = Some((step, held));
                own_is_sent = false;
            }
            lost.waiting = None;
        }
        if !dmpc_runtime::watched_alive(c) {
            return Err(Failure::LauncherGone);
        }
        take_measurements(&mut measured)?;
        let mut tok: Option<Token> = None;
        drain_slice(&ports.token, |h, s| {
            if let Some(t) = Token::read(h, s).filter(|t| t.holder == p && t.use_step.len() == np) {
                tok = Some(t);
            }
        })?;
        let mut waited = None;
        let tok = match (tok, pending.take()) {
            (Some(t), _) => Some(t),
            (None, Some((t, since, changes))) => {
                waited = Some((since, changes));
                Some(t)
            }
            (None, None) => None,
        };
        let since = waited.as_ref().map_or_else(Instant::now, |(s, _)| *s);
        // keep the token for a later wake-up, or give up on it (then `skip`)
        let mut hold = |tok: &Token, changes: &mpc::team_kind::Changes| -> bool {
            if since.elapsed() < patience {
                pending = Some((tok.clone(), since, changes.clone()));
                true
            } else {
                false
            }
        };
        let Some(tok) = tok else {
            // no token: without a coordinator, fly the candidate continuation
            for s in &ports.plans {
                drain_slice(s, |h, v| store.remember(&kind, h, v))?;
            }
            // the last step planned: ours, or the coordinator's initial plan (step 0)
            let planned = last_step.or_else(|| store.coordinators_own().map(|(s, _)| s));
            if lost.coordinator.is_none()
                && planned.is_some_and(|s| measured.iter().any(|m| m.step > s))
            {
                lost.learn_coordinator(&c.out);
            }
            let Some(m) = lost.due(&measured, planned) else {
                continue;
            };
            let k = m.step;
            let changes = kind.sync_to(k as usize)?;
            if changes.reordered {
                planner = kind.planner(p)?;
            }
            let x = kind.estimate(p, &m.z, &m.u_in_force);
            // a candidate continues the plan of the step before, and only that one (a
            // restarted agent may know an older one only)
            let previous = standing(&own, &store)
                .filter(|(s, _)| *s + 1 == k && !changes.moved.contains(&p))
                .map(|(_, h)| h.clone());
            let cont = match &previous {
                Some(h) => kind.continuation(p, &x, h)?,
                None => None,
            };
            emit(&Event::Continued {
                step: k,
                subsystem: p,
                none: cont.is_none(),
            });
            let mut record = Continuation {
                step: k,
                z: m.z.as_slice().to_vec(),
                u_in_force: m.u_in_force.as_slice().to_vec(),
                standing: previous.as_ref().map(|h| {
                    PlanMsg::of_plan(&kind, p, (k - 1, SOURCE_AGENT, 0), &h.plan, &h.from)
                }),
                sent: None,
            };
            if let Some(plan) = cont {
                let held = Held {
                    plan,
                    from: x.clone(),
                };
                // recorded and flushed before it is sent: a restart of this agent
                // continues from the last plan it sent, which no coordinator replays
                let msg = PlanMsg::of_plan(
                    &kind,
                    p,
                    (k, SOURCE_AGENT, STATUS_CONTINUATION),
                    &held.plan,
                    &held.from,
                );
                record.sent = Some(msg.clone());
                rec.record(&Record::Continued(Box::new(record.clone())));
                rec.flush();
                // the plan before the command: when the plant moves on, every plan of
                // the step is out (a resuming coordinator reads them)
                publish_plan(&ports, &msg)?;
                send_command(
                    &ports.cmd_pub,
                    k,
                    p,
                    SOURCE_AGENT,
                    &kind.command(k as usize, p, &held),
                    kind.leaves(&held.plan),
                )?;
                notify(&ports.plant, EVENT_COMMAND)?;
                own = Some((k, held));
                own_is_sent = true;
                last_estimate = Some((k, x));
            } else {
                rec.record(&Record::Continued(Box::new(record)));
                rec.flush();
            }
            last_step = Some(k);
            lost.waiting = None;
            if k + 1 >= run.steps as u64 {
                // the plant ends after this step and nobody is left to say so
                emit(&Event::Shutdown { step: last_step });
                return Ok(());
            }
            continue;
        };
        lost.waiting = None;
        if last_step.is_some_and(|s| tok.step <= s) {
            continue;
        }
        if !ids.contains(&EVENT_TOKEN) {
            woke_ns = now_ns();
        }
        let k = tok.step;
        let skip = |reason: String| {
            emit(&Event::Skip {
                step: k,
                subsystem: p,
                reason,
            })
        };
        let changes = match waited.take() {
            Some((_, changes)) => changes,
            None => kind.sync_to(k as usize)?,
        };
        if changes.reordered {
            // Remark 4.3: a new planning order changes the sets (4.7) of our position
            planner = kind.planner(p)?;
        }
        if staggered_realtime {
            // with offsets the token may come before our measurement instant kT + t_p
            let until = Instant::now() + period;
            let mut more = Vec::new();
            while !measured.iter().any(|m| m.step == k) && Instant::now() < until {
                wait(
                    &ports.wake,
                    mode,
                    until.saturating_duration_since(Instant::now()),
                    &mut more,
                )?;
                if ports.control()?.shutdown {
                    emit(&Event::Shutdown { step: last_step });
                    return Ok(());
                }
                take_measurements(&mut measured)?;
            }
        }
        let Some(meas) = measured.iter().find(|m| m.step == k) else {
            if hold(&tok, &changes) {
                continue;
            }
            // e.g. just restarted mid-step: the coordinator stands in for this step
            skip("no measurement for this step".into());
            continue;
        };
        if (meas.z.len(), meas.u_in_force.len()) != kind.dims(p) {
            skip(format!(
                "a measurement of dimensions {:?}, expected {:?}",
                (meas.z.len(), meas.u_in_force.len()),
                kind.dims(p)
            ));
            continue;
        }
        let drain_start = now_ns();
        for s in &ports.plans {
            drain_slice(s, |h, v| store.remember(&kind, h, v))?;
        }
        let drain_us = us_between(drain_start, now_ns());
        let order = tok.order.clone();
        let position = tok.position;
        if order.get(position) != Some(&p) || order.iter().any(|&q| q >= np) {
            skip(format!(
                "a token with order {order:?} at position {position}"
            ));
            continue;
        }
        // our own plan the token names: kept locally, or rebuilt from the message (the
        // coordinator's stand-in, or after a restart)
        let local = matches!(&own, Some((s, _)) if *s == tok.use_step[p] && tok.use_source[p] == SOURCE_AGENT);
        let named_own = match &own {
            Some((_, h)) if local => Some(h.clone()),
            _ => store
                .find(p, tok.use_step[p], tok.use_source[p])
                .ok()
                .and_then(|r| r.own.clone()),
        };
        // the recorder keeps the named plan unless it is the one we sent at that step
        let record_own = !(local && own_is_sent);
        let Some(named_own) = named_own else {
            if hold(&tok, &changes) {
                continue;
            }
            skip(format!(
                "our plan of step {} (source {}) never arrived",
                tok.use_step[p], tok.use_source[p]
            ));
            continue;
        };
        let mut plans: Vec<Option<&K::Shared>> = (0..np).map(|_| None).collect();
        let mut missing = None;
        for &q in order.iter().filter(|&&q| q != p) {
            match store.find(q, tok.use_step[q], tok.use_source[q]) {
                Ok(r) => plans[q] = Some(&r.shared),
                Err(e) => {
                    missing = Some(e);
                    break;
                }
            }
        }
        if let Some(e) = missing {
            if hold(&tok, &changes) {
                continue;
            }
            // a plan this token names has not reached us (e.g. just restarted): the
            // coordinator stands in for this step
            skip(e.to_string());
            continue;
        }
        let others = Others {
            order: &order,
            position,
            plans: &plans,
        };
        let estimate = kind.estimate(p, &meas.z, &meas.u_in_force);
        // Algorithm 4.2's prediction error x̂(k) − A x̂(k−1) − B u(k−1), with the control
        // the plant says was in force; an interval whose control came late or not at all
        // is outside the model
        let before = match &last_estimate {
            Some((s, xp)) if s + 1 == k => Some(xp.clone()),
            _ => measured
                .iter()
                .find(|m| m.step + 1 == k)
                .map(|m| kind.estimate(p, &m.z, &m.u_in_force)),
        };
        let prediction_error = match before {
            Some(xp) if !meas.irregular => kind
                .predict(p, &xp, &meas.u_in_force)
                .map_or(f64::NAN, |pred| (&estimate - pred).amax()),
            _ => f64::NAN,
        };
        let previous = (!changes.moved.contains(&p)).then_some(&named_own);
        let solved = planner.solve(&kind, &estimate, &others, previous)?;
        // what the recorder keeps of this turn's inputs (before they move)
        let named_msg = record_own.then(|| {
            PlanMsg::of_plan(
                &kind,
                p,
                (tok.use_step[p], tok.use_source[p], 0),
                &named_own.plan,
                &named_own.from,
            )
        });
        let (status, held) =
            dmpc_runtime::agent_outcome(solved.plan, solved.fallback, &estimate, named_own);
        let record = kind.encode(p, &held.plan, &held.from);
        let meta = PlanMeta {
            step: k,
            subsystem: p as u32,
            source: SOURCE_AGENT,
            status,
            token_sent_ns: tok.sent_ns,
            woke_ns,
            solve_ns: solved.solve_time.as_nanos() as u64,
        };
        let u0 = kind.command(k as usize, p, &held);
        // the command first: a plan the coordinator accepts always has its command sent
        // (none for an infeasible subproblem: the run stops, and the stale plan's first
        // input must not act)
        if status != STATUS_INFEASIBLE {
            send_command(
                &ports.cmd_pub,
                k,
                p,
                SOURCE_AGENT,
                &u0,
                kind.leaves(&held.plan),
            )?;
        }
        let mut sent = None;
        send_slice(&ports.plan_pub, plan_len(&record), |h, s| {
            write_plan(h, s, meta, &record);
            sent = Some(PlanMsg::of(h, s));
        })?;
        notify(&ports.coord, agent_event(p))?;
        if run.clock == Clock::Realtime {
            // the realtime plant applies a command the moment it arrives
            notify(&ports.plant, EVENT_COMMAND)?;
        }
        emit(&Event::Planned(Planned {
            step: k,
            subsystem: p,
            solve_us: solved.solve_time.as_secs_f64() * 1e6,
            // the token's stamp is on the coordinator's clock: comparable only on its host
            token_hop_us: if tok.host == dmpc_protocol::this_host() {
                us_between(tok.sent_ns, woke_ns)
            } else {
                f64::NAN
            },
            busy_us: us_between(woke_ns, now_ns()),
            drain_us,
            status,
            fallback: solved.fallback,
            detail: solved.detail.clone(),
            prediction_error,
        }));
        if let Some(sent) = sent {
            rec.record(&Record::Turn(Box::new(Turn {
                step: k,
                order: order.clone(),
                position,
                use_step: tok.use_step.clone(),
                use_source: tok.use_source.clone(),
                z: meas.z.as_slice().to_vec(),
                u_in_force: meas.u_in_force.as_slice().to_vec(),
                own: named_msg,
                sent,
                command: (status != STATUS_INFEASIBLE).then(|| u0.as_slice().to_vec()),
                fallback: solved.fallback,
                detail: solved.detail,
            })));
            // on disk at once: a restart of this agent while no coordinator runs
            // continues from this plan, which may be the one that counted for it
            rec.flush();
        }
        last_estimate = Some((k, estimate));
        own = Some((k, held));
        own_is_sent = true;
        last_step = Some(k);
    }
}
