//! One subsystem's agent as a state machine (Algorithm 4.1, step 5, for subsystem p),
//! for every team kind. It waits for the token, reads its measurement and the plans
//! the token names — the new plans of the subsystems before it this step, the previous
//! plans of those after it — solves its own subproblem once (the kind's
//! [`mpc::team_kind::Subproblem`]) and publishes its plan and command. Without a
//! coordinator (the plant's measurements say the step is not coordinated, or the
//! coordinator is gone, or no token comes within the coordinator timeout) it flies its
//! candidate continuation (4.39). A restarted agent resumes from the plans the
//! coordinator replays to it, or from the last plan its earlier life sent.

use super::{Command, Control, Hello, Input, Liveness, Machine, Msg, Nanos, Outbox, Output, Peer};
use crate::convert::{plan_copy, view, PlanCopy, PlanMeta};
use crate::events::{Event, Planned};
use crate::recorder::{Continuation, PlanMsg, Record, Turn};
use crate::wire::{Measurement, Token};
use crate::{Failure, Result};
use dmpc_protocol::clock::us_between;
use dmpc_protocol::{
    PlanHeader, ROLE_AGENT, SOURCE_AGENT, SOURCE_COORDINATOR, STATUS_CONTINUATION,
    STATUS_INFEASIBLE,
};
use dmpc_scenario::run_file::{Clock, RunSettings};
use mpc::team_kind::{Changes, Held, Others, SolveDetail, Solved, Subproblem, TeamKind};
use nalgebra::DVector;

/// How often an agent says hello when nothing else happens (so a coordinator that
/// restarts finds it).
pub const HEARTBEAT: Nanos = 250_000_000;

/// Plans kept per subsystem.
const KEPT: usize = 6;
/// Measurements kept.
const MEASUREMENTS: usize = 4;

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
        let Some(v) = view(m, payload) else { return };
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
        if list.len() > KEPT {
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
            .ok_or_else(|| Failure::PlanNeverArrived {
                subsystem: q,
                step,
                source_id: source,
            })
    }
}

/// A token whose measurement or named plans have not arrived yet, since when, and what
/// changed at its step (`sync_to` reports a step's changes once).
struct HeldToken {
    token: Token,
    since: Nanos,
    changes: Changes,
}

/// The agent of subsystem p (module docs).
pub struct Agent<K: TeamKind> {
    kind: K,
    p: usize,
    me: Peer,
    run: RunSettings,
    planner: K::Planner,
    store: Store<K>,
    measured: Vec<Measurement>,
    /// Our own latest plan (it need not come back through the service), and whether it
    /// is the plan we sent at its step (not a standing plan re-published on a resume).
    own: Option<(u64, Held<K::Plan>)>,
    own_is_sent: bool,
    last_step: Option<u64>,
    last_estimate: Option<(u64, DVector<f64>)>,
    /// The coordinator that sequences the run (its start or resume, or the launcher's
    /// word for a restarted agent).
    coordinator: Option<Peer>,
    timeout: Nanos,
    /// The newest measured step not planned yet, and when it was first seen.
    waiting: Option<(u64, Nanos)>,
    pending: Option<HeldToken>,
    tokens: Vec<Token>,
    controls: Vec<Control>,
    last_hello: Option<Nanos>,
    live: Liveness,
    out: Outbox,
    stopped: bool,
    /// Steps whose solve fails ([`Input::SolverFails`]).
    solver_fails: Vec<u64>,
    /// A step that had no continuation, and the step of the standing plan it had then:
    /// tried again once a newer plan that counts for us arrives (a restarted
    /// coordinator publishes the ones its predecessor made).
    no_continuation: Option<(u64, Option<u64>)>,
    /// The coordinator that last asked to resume the run.
    resumed_by: Option<Peer>,
}

/// The solver status of a solve replaced by its candidate on an injected failure
/// ([`Input::SolverFails`]).
pub const INJECTED_FAILURE: &str = "failed (injected)";

impl<K: TeamKind> Agent<K> {
    /// Agent `p` of `kind`, running as `me`. `coordinator`: the coordinator's process
    /// when known at the start (a restarted agent learns it from the launcher);
    /// `earlier`: the last plan an earlier life of this agent sent (its flight
    /// recorder's), to fly on from if no coordinator is there to replay it. The
    /// solver's wall-clock budget ([`mpc::team_kind::Team::set_deadline`]) is the driver's to set on
    /// `kind`: a process sets its deadline's; the simulator none, so that its runs do
    /// not depend on the machine they run on.
    pub fn new(
        kind: K,
        p: usize,
        run: &RunSettings,
        me: Peer,
        coordinator: Option<Peer>,
        earlier: Option<PlanMsg>,
    ) -> Result<Self> {
        let np = kind.size();
        if p >= np {
            return Err(Failure::Argument(format!(
                "--subsystem {p}: the team has {np} subsystems"
            )));
        }
        // only subsystem p's subproblem is built
        let planner = kind.planner(p)?;
        let earlier = earlier.and_then(|m| {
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
        let mut out = Outbox::default();
        if let Some(c) = coordinator {
            out.out.push(Output::Watch(c));
        }
        Ok(Self {
            p,
            me,
            run: run.clone(),
            planner,
            store: Store {
                p,
                lists: (0..np).map(|_| Vec::new()).collect(),
            },
            measured: Vec::new(),
            own_is_sent: earlier.is_some(),
            last_step: earlier.as_ref().map(|(s, _)| *s),
            own: earlier,
            last_estimate: None,
            coordinator,
            timeout: run.coordinator_timeout(np).as_nanos() as Nanos,
            waiting: None,
            pending: None,
            tokens: Vec::new(),
            controls: Vec::new(),
            last_hello: None,
            live: Liveness::new(me.host),
            out,
            stopped: false,
            solver_fails: Vec::new(),
            no_continuation: None,
            resumed_by: None,
            kind,
        })
    }

    fn np(&self) -> usize {
        self.store.lists.len()
    }

    /// The plan that counts for us: our own newest, or the coordinator's for us (a
    /// stand-in that replaced a late plan, an initial plan) when it is as new.
    fn standing(&self) -> Option<(u64, &Held<K::Plan>)> {
        let mine = self.own.as_ref().map(|(s, h)| (*s, h));
        match (mine, self.store.coordinators_own()) {
            (Some(a), Some(b)) => Some(if b.0 >= a.0 { b } else { a }),
            (a, b) => a.or(b),
        }
    }

    fn stop(&mut self, failure: Option<Failure>) {
        if failure.is_none() {
            self.out.log(Event::Shutdown {
                step: self.last_step,
            });
        }
        self.out.push_stop(failure);
        self.stopped = true;
    }

    fn hello(&mut self, now: Nanos) {
        self.out.send(Msg::Hello(Hello {
            role: ROLE_AGENT,
            subsystem: self.p,
            peer: self.me,
            started: None,
        }));
        self.last_hello = Some(now);
    }

    fn publish(&mut self, msg: &PlanMsg) {
        self.out.send(Msg::Plan(PlanCopy {
            header: msg.header(),
            payload: msg.payload.clone(),
        }));
    }

    /// The measurement to fly a continuation from now, if any; `planned`: the last
    /// step a plan of ours counts for (none before the initial plans: nothing to
    /// continue from).
    fn due(&mut self, now: Nanos, planned: Option<u64>) -> Option<Measurement> {
        let last = planned?;
        let m = self
            .measured
            .iter()
            .filter(|m| m.step > last)
            .max_by_key(|m| m.step)?
            .clone();
        if !m.coordinated {
            return Some(m);
        }
        let since = match self.waiting {
            Some((s, t)) if s == m.step => t,
            _ => {
                self.waiting = Some((m.step, now));
                now
            }
        };
        // the coordinator that sequenced this step is gone: its pid is, or another
        // coordinator has since asked to resume the run (one restarted while its
        // predecessor's pid meant nothing here, on another host)
        let superseded = self.resumed_by.is_some_and(|c| c.pid != m.sequencer);
        let gone = superseded || self.coordinator.is_some_and(|c| self.live.gone(c));
        (gone || now - since > self.timeout).then_some(m)
    }

    fn act(&mut self, now: Nanos) -> Result<()> {
        if super::due(self.last_hello, HEARTBEAT, now) {
            self.hello(now);
        }
        for c in std::mem::take(&mut self.controls) {
            match c {
                Control::Shutdown { .. } => {
                    self.stop(None);
                    return Ok(());
                }
                Control::Start { coordinator } => self.follow(coordinator),
                Control::Resume { coordinator, .. } => {
                    self.follow(coordinator);
                    self.resumed_by = Some(coordinator);
                    // a coordinator takes the run over from everyone's standing plan
                    if let Some((step, held)) = self.standing() {
                        let (step, held) = (step, held.clone());
                        let msg = PlanMsg::of_plan(
                            &self.kind,
                            self.p,
                            (step, SOURCE_AGENT, STATUS_CONTINUATION),
                            &held.plan,
                            &held.from,
                        );
                        self.publish(&msg);
                        self.own = Some((step, held));
                        self.own_is_sent = false;
                    }
                    self.waiting = None;
                }
            }
        }
        let np = self.np();
        let p = self.p;
        let tok = std::mem::take(&mut self.tokens)
            .into_iter()
            .rev()
            .find(|t| t.holder == p && t.use_step.len() == np);
        let (tok, waited) = match (tok, self.pending.take()) {
            (Some(t), _) => (t, None),
            (None, Some(h)) => (h.token, Some((h.since, h.changes))),
            (None, None) => return self.without_token(now),
        };
        self.waiting = None;
        if self.last_step.is_some_and(|s| tok.step <= s) {
            return Ok(());
        }
        self.take_turn(now, tok, waited)
    }

    fn follow(&mut self, coordinator: Peer) {
        if self.coordinator != Some(coordinator) {
            self.out.out.push(Output::Watch(coordinator));
        }
        self.coordinator = Some(coordinator);
    }

    /// No token: without a coordinator, fly the candidate continuation.
    fn without_token(&mut self, now: Nanos) -> Result<()> {
        let p = self.p;
        // the last step planned: ours, or the coordinator's initial plan (step 0)
        let planned = self
            .last_step
            .or_else(|| self.store.coordinators_own().map(|(s, _)| s));
        let Some(m) = self.due(now, planned) else {
            return Ok(());
        };
        let k = m.step;
        let standing_step = self.standing().map(|(s, _)| s);
        if self.no_continuation == Some((k, standing_step)) {
            return Ok(());
        }
        let changes = self.kind.sync_to(k as usize)?;
        if changes.reordered {
            self.planner = self.kind.planner(p)?;
        }
        let x = self.kind.estimate(p, &m.z, &m.u_in_force);
        // a candidate continues the plan of the step before, and only that one (a
        // restarted agent may know an older one only)
        let previous = self
            .standing()
            .filter(|(s, _)| *s + 1 == k && !changes.moved.contains(&p))
            .map(|(_, h)| h.clone());
        let cont = match &previous {
            Some(h) => self.kind.continuation(p, &x, h)?,
            None => None,
        };
        self.out.log(Event::Continued {
            step: k,
            subsystem: p,
            none: cont.is_none(),
        });
        let mut record = Continuation {
            step: k,
            z: m.z.as_slice().to_vec(),
            u_in_force: m.u_in_force.as_slice().to_vec(),
            standing: previous.as_ref().map(|h| {
                PlanMsg::of_plan(&self.kind, p, (k - 1, SOURCE_AGENT, 0), &h.plan, &h.from)
            }),
            sent: None,
        };
        if let Some(plan) = cont {
            let held = Held {
                plan,
                from: x.clone(),
            };
            // recorded and kept before it is sent: a restart of this agent continues
            // from the last plan it sent, which no coordinator replays
            let msg = PlanMsg::of_plan(
                &self.kind,
                p,
                (k, SOURCE_AGENT, STATUS_CONTINUATION),
                &held.plan,
                &held.from,
            );
            record.sent = Some(msg.clone());
            self.out.record(Record::Continued(Box::new(record)));
            self.out.out.push(Output::Keep(msg.clone()));
            // the plan before the command: when the plant moves on, every plan of the
            // step is out (a resuming coordinator reads them)
            self.publish(&msg);
            let u = self.kind.command(k as usize, p, &held);
            let leaves = self.kind.leaves(&held.plan);
            self.out
                .send(Msg::Command(Command::new(k, p, SOURCE_AGENT, u, leaves)));
            self.own = Some((k, held));
            self.own_is_sent = true;
            self.last_estimate = Some((k, x));
            self.last_step = Some(k);
        } else {
            self.out.record(Record::Continued(Box::new(record)));
            self.no_continuation = Some((k, standing_step));
        }
        self.waiting = None;
        if k + 1 >= self.run.steps as u64 {
            // the plant ends after this step and nobody is left to say so
            self.stop(None);
        }
        Ok(())
    }

    fn take_turn(
        &mut self,
        now: Nanos,
        tok: Token,
        waited: Option<(Nanos, Changes)>,
    ) -> Result<()> {
        let p = self.p;
        let np = self.np();
        let k = tok.step;
        // the token hop ends when the token was first seen (a held token then waited for
        // its measurement or named plans)
        let since = waited.as_ref().map_or(now, |(s, _)| *s);
        let changes = match waited {
            Some((_, changes)) => changes,
            None => self.kind.sync_to(k as usize)?,
        };
        if changes.reordered {
            // Remark 4.3: a new planning order changes the sets (4.7) of our position
            self.planner = self.kind.planner(p)?;
        }
        let patience = self.patience();
        // keep the token for a later wake-up, or give up on it (then skip the turn)
        let hold = |me: &mut Self, tok: Token, changes: Changes, reason: String| {
            if now - since < patience {
                me.pending = Some(HeldToken {
                    token: tok,
                    since,
                    changes,
                });
            } else {
                me.skip(k, reason);
            }
        };
        let Some(meas) = self.measured.iter().find(|m| m.step == k).cloned() else {
            // e.g. just restarted mid-step: the coordinator stands in for this step
            hold(self, tok, changes, "no measurement for this step".into());
            return Ok(());
        };
        if (meas.z.len(), meas.u_in_force.len()) != self.kind.dims(p) {
            let reason = format!(
                "a measurement of dimensions {:?}, expected {:?}",
                (meas.z.len(), meas.u_in_force.len()),
                self.kind.dims(p)
            );
            self.skip(k, reason);
            return Ok(());
        }
        let order = tok.order.clone();
        let position = tok.position;
        if order.get(position) != Some(&p) || order.iter().any(|&q| q >= np) {
            self.skip(
                k,
                format!("a token with order {order:?} at position {position}"),
            );
            return Ok(());
        }
        // our own plan the token names: kept locally, or rebuilt from the message (the
        // coordinator's stand-in, or after a restart)
        let local = matches!(&self.own, Some((s, _)) if *s == tok.use_step[p] && tok.use_source[p] == SOURCE_AGENT);
        let named_own = match &self.own {
            Some((_, h)) if local => Some(h.clone()),
            _ => self
                .store
                .find(p, tok.use_step[p], tok.use_source[p])
                .ok()
                .and_then(|r| r.own.clone()),
        };
        // the recorder keeps the named plan unless it is the one we sent at that step
        let record_own = !(local && self.own_is_sent);
        let Some(named_own) = named_own else {
            let reason = format!(
                "our plan of step {} (source {}) never arrived",
                tok.use_step[p], tok.use_source[p]
            );
            hold(self, tok, changes, reason);
            return Ok(());
        };
        let mut missing = None;
        for &q in order.iter().filter(|&&q| q != p) {
            if let Err(e) = self.store.find(q, tok.use_step[q], tok.use_source[q]) {
                missing = Some(e);
                break;
            }
        }
        if let Some(e) = missing {
            // a plan this token names has not reached us (e.g. just restarted): the
            // coordinator stands in for this step
            hold(self, tok, changes, e.to_string());
            return Ok(());
        }
        let plans: Vec<Option<&K::Shared>> = (0..np)
            .map(|q| {
                if q == p || !order.contains(&q) {
                    None
                } else {
                    self.store
                        .find(q, tok.use_step[q], tok.use_source[q])
                        .ok()
                        .map(|r| &r.shared)
                }
            })
            .collect();
        let others = Others {
            order: &order,
            position,
            plans: &plans,
        };
        let estimate = self.kind.estimate(p, &meas.z, &meas.u_in_force);
        // Algorithm 4.2's prediction error x̂(k) − A x̂(k−1) − B u(k−1), with the control
        // the plant says was in force; an interval whose control came late or not at
        // all is outside the model
        let before = match &self.last_estimate {
            Some((s, xp)) if s + 1 == k => Some(xp.clone()),
            _ => self
                .measured
                .iter()
                .find(|m| m.step + 1 == k)
                .map(|m| self.kind.estimate(p, &m.z, &m.u_in_force)),
        };
        let residual = match before {
            Some(xp) if !meas.irregular => self
                .kind
                .predict(p, &xp, &meas.u_in_force)
                .map(|pred| &estimate - pred),
            _ => None,
        };
        let prediction_error = residual.as_ref().map_or(f64::NAN, |e| e.amax());
        let previous = (!changes.moved.contains(&p)).then_some(&named_own);
        let solved = if self.solver_fails.contains(&k) {
            // an injected solver failure: the candidate, as the planner's own fallback
            let plan = self.kind.stand_in(p, &estimate, &others, previous)?;
            let reason = plan
                .is_none()
                .then(|| "the solver failed (injected) and no candidate is feasible".into());
            Solved {
                fallback: plan.is_some(),
                plan,
                solve_time: std::time::Duration::ZERO,
                detail: SolveDetail {
                    solver: INJECTED_FAILURE.into(),
                    reason,
                    ..SolveDetail::default()
                },
            }
        } else {
            self.planner
                .solve(&self.kind, &estimate, &others, previous)?
        };
        drop(plans);
        // what the recorder keeps of this turn's inputs (before they move)
        let named_msg = record_own.then(|| {
            PlanMsg::of_plan(
                &self.kind,
                p,
                (tok.use_step[p], tok.use_source[p], 0),
                &named_own.plan,
                &named_own.from,
            )
        });
        let (status, held) =
            crate::agent_outcome(solved.plan, solved.fallback, &estimate, named_own);
        let record = self.kind.encode(p, &held.plan, &held.from);
        let meta = PlanMeta {
            step: k,
            subsystem: p as u32,
            source: SOURCE_AGENT,
            status,
            token_sent_ns: tok.sent_ns,
            woke_ns: since,
            solve_ns: solved.solve_time.as_nanos() as u64,
        };
        let u0 = self.kind.command(k as usize, p, &held);
        // the command first: a plan the coordinator accepts always has its command sent
        // (none for an infeasible subproblem: the run stops, and the stale plan's first
        // input must not act)
        if status != STATUS_INFEASIBLE {
            let leaves = self.kind.leaves(&held.plan);
            self.out.send(Msg::Command(Command::new(
                k,
                p,
                SOURCE_AGENT,
                u0.clone(),
                leaves,
            )));
        }
        let copy = plan_copy(meta, &record);
        let sent = PlanMsg::of(&copy.header, &copy.payload);
        // kept at once (not within the recorder's 100 ms): a restart of this agent
        // while no coordinator runs continues from this plan, which may be the one
        // that counted for it
        let keep = (status != STATUS_INFEASIBLE).then(|| sent.clone());
        self.out.send(Msg::Plan(copy));
        self.out.log(Event::Planned(Planned {
            step: k,
            subsystem: p,
            solve_us: solved.solve_time.as_secs_f64() * 1e6,
            // the token's stamp is on the coordinator's clock: comparable only on its host
            token_hop_us: if tok.host == self.me.host {
                us_between(tok.sent_ns, since)
            } else {
                f64::NAN
            },
            busy_us: f64::NAN,
            drain_us: f64::NAN,
            status,
            fallback: solved.fallback,
            detail: solved.detail.clone(),
            prediction_error,
            prediction_residual: residual.map_or_else(Vec::new, |e| e.as_slice().to_vec()),
        }));
        self.out.record(Record::Turn(Box::new(Turn {
            step: k,
            order,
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
        if let Some(m) = keep {
            self.out.out.push(Output::Keep(m));
        }
        self.last_estimate = Some((k, estimate));
        self.own = Some((k, held));
        self.own_is_sent = true;
        self.last_step = Some(k);
        Ok(())
    }

    /// How long a token waits for its measurement and named plans: the deadline; with
    /// offsets in realtime at least a period (the token may come before the
    /// measurement instant kT + t_p).
    fn patience(&self) -> Nanos {
        let deadline = super::ms(self.run.deadline_ms);
        if self.run.clock == Clock::Realtime && self.kind.timing().staggered {
            deadline.max(super::ms(self.run.period_ms))
        } else {
            deadline
        }
    }

    fn skip(&mut self, step: u64, reason: String) {
        self.out.log(Event::Skip {
            step,
            subsystem: self.p,
            reason,
        });
    }
}

impl<K: TeamKind> Machine for Agent<K> {
    fn input(&mut self, _now: Nanos, input: Input) {
        match input {
            Input::Gone(p) => self.live.mark_gone(p),
            Input::PlantFinished => {}
            Input::SolverFails { step } => self.solver_fails.push(step),
            Input::ScaleDisturbance { .. } => {}
            Input::Received(Msg::Control(c)) => self.controls.push(c),
            Input::Received(Msg::Token(t)) => self.tokens.push(t),
            Input::Received(Msg::Measurement { subsystem, m }) if subsystem == self.p => {
                self.measured.push(m);
                if self.measured.len() > MEASUREMENTS {
                    self.measured.remove(0);
                }
            }
            Input::Received(Msg::Plan(c)) => {
                self.store.remember(&self.kind, &c.header, &c.payload);
            }
            Input::Received(_) => {}
        }
    }

    fn poll(&mut self, now: Nanos) -> Vec<Output> {
        if self.stopped {
            return Vec::new();
        }
        if let Err(e) = self.act(now) {
            self.stop(Some(e));
        }
        self.out.take()
    }

    fn timer(&self) -> Option<Nanos> {
        if self.stopped {
            return None;
        }
        let mut t = self.last_hello.map_or(0, |h| h + HEARTBEAT);
        if let Some((_, since)) = self.waiting {
            t = t.min(since + self.timeout + 1);
        }
        if let Some(h) = &self.pending {
            t = t.min(h.since + self.patience());
        }
        Some(t)
    }

    fn stopped(&self) -> bool {
        self.stopped
    }
}
