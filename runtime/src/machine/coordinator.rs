//! The coordinator as a state machine: it sequences Algorithm 4.1 across the agents for
//! every team kind. Step 0: the kind's initial plans (the algorithm's step 1). Every
//! later step: the token goes to each subsystem the kind schedules, in planning order;
//! an agent that misses its deadline (or is gone) gets the kind's stand-in, its
//! candidate checked against its subproblem; then the commit tells the plant whose
//! command counts. It is the single authority on which plan of each subsystem counts.
//! A restarted agent says hello again and gets tokens again; the accepted plans are
//! replayed to it. A coordinator that finds the run begun without it (a restart, or
//! back from a pause the team flew through) resumes it from the agents' standing plans.

use super::{
    Command, Control, Hello, Input, Launched, Liveness, Machine, Msg, Nanos, Outbox, Output, Peer,
};
use crate::convert::{plan_copy, view, PlanCopy, PlanMeta};
use crate::events::{Event, Hop};
use crate::recorder::{PlanMsg, Record};
use crate::wire::{Measurement, Token};
use crate::{Failure, Result};
use dmpc_protocol::clock::us_between;
use dmpc_protocol::{
    ROLE_AGENT, ROLE_PLANT, SOURCE_AGENT, SOURCE_COORDINATOR, SOURCE_NONE, STATUS_CONTINUATION,
    STATUS_FALLBACK, STATUS_INFEASIBLE, STATUS_INITIAL, STATUS_STAND_IN,
};
use dmpc_scenario::run_file::{Clock, RunSettings};
use mpc::team_kind::{Held, Others, TeamKind};
use nalgebra::DVector;
use std::collections::VecDeque;

/// An agent on another host that has sent nothing (its hellos come every 250 ms) for
/// this long is taken for dead: it is stood in for without waiting for its deadline,
/// and rejoins with its next hello.
pub const REMOTE_SILENCE: Nanos = 1_000_000_000;

/// How long a resume waits for standing plans newer than the step before the one it
/// takes over, once it has one plan of every subsystem.
pub const RESUME_SETTLE: Nanos = 500_000_000;

/// How long a launched process seen dead may still connect (a restart by hand gets a
/// new pid) before the start fails.
pub const DEAD_AT_STARTUP_GRACE: Nanos = 1_000_000_000;

/// Plans kept per subsystem until a turn or a resume takes them (the service's buffer).
const PLAN_BUFFER: usize = 8;
/// Measurements kept per subsystem.
const MEASUREMENTS: usize = 4;

/// What the coordinator knows of one subsystem: its agent's process, and the plan that
/// counts (made at `step` by `source`), with its message for replay.
struct Member<K: TeamKind> {
    peer: Option<Peer>,
    /// When the agent was last heard from (a hello or a plan): the liveness of an
    /// agent on another host, whose pid means nothing here.
    heard: Nanos,
    dead: bool,
    step: u64,
    source: u32,
    /// The plan (decoded from `msg` only when a stand-in needs it, or at once when the
    /// kind follows the plans, [`Scheduling::adopts_plans`]: `None` with a `msg` until
    /// then) and what the others read of it (decoded on arrival).
    held: Option<Held<K::Plan>>,
    shared: Option<K::Shared>,
    msg: Option<PlanCopy>,
}

/// An agent's plan received but not yet taken apart: decoded after the next token is
/// out, so the bookkeeping overlaps the next agent's solve.
struct Pending {
    p: usize,
    position: usize,
    msg: PlanCopy,
    sent_ns: Nanos,
    received_ns: Nanos,
    prev_done_ns: Nanos,
}

/// One step k ≥ 1 in progress: the token at `order[position]`.
struct Turn {
    k: u64,
    order: Vec<usize>,
    moved: Vec<usize>,
    position: usize,
    start_ns: Nanos,
    /// The token of `order[position]` is out (sent at `sent_ns`, due by `deadline_ns`).
    waiting: bool,
    sent_ns: Nanos,
    deadline_ns: Nanos,
    prev_done_ns: Nanos,
    pending: Option<Pending>,
    /// With offsets in realtime: the wall instant of kT (from the first subsystem's
    /// measurement), each agent's plan due at kT + t̄_p.
    step_wall: Option<Nanos>,
    /// A stand-in waiting for its subsystem's measurement (with offsets in realtime it
    /// is taken at the subsystem's own instant), since when.
    stand_in_wait: Option<Nanos>,
}

impl Turn {
    /// Step k's turn at the first of `order`, begun at `now`.
    fn begin(
        k: u64,
        order: Vec<usize>,
        moved: Vec<usize>,
        now: Nanos,
        step_wall: Option<Nanos>,
    ) -> Box<Self> {
        Box::new(Turn {
            k,
            order,
            moved,
            position: 0,
            start_ns: now,
            waiting: false,
            sent_ns: now,
            deadline_ns: now,
            prev_done_ns: now,
            pending: None,
            step_wall,
            stand_in_wait: None,
        })
    }
}

enum Phase {
    /// Waiting for the plant's and every agent's hello.
    Connecting {
        since: Option<Nanos>,
    },
    /// Taking over a run: first the step the plant sequences by us again, then every
    /// subsystem's standing plan.
    Resume {
        since: Nanos,
        k: Option<u64>,
        settle_by: Nanos,
    },
    /// Waiting for the measurements of step k.
    Measure {
        k: u64,
        since: Nanos,
    },
    Turn(Box<Turn>),
    Ended,
}

/// The coordinator (module docs).
pub struct Coordinator<K: TeamKind> {
    kind: K,
    me: Peer,
    run: RunSettings,
    members: Vec<Member<K>>,
    measured: Vec<VecDeque<Measurement>>,
    plans: Vec<VecDeque<PlanCopy>>,
    hellos: Vec<Hello>,
    live: Liveness,
    plant: Option<Peer>,
    plant_started: bool,
    phase: Phase,
    step: u64,
    /// A malformed input that stops the run at the next poll.
    fault: Option<Failure>,
    /// The launcher's processes, and when each was seen gone before it connected.
    launched: Option<Launched>,
    dead_since: Vec<(Peer, Nanos)>,
    plant_finished: bool,
    /// When it was last polled.
    polled: Nanos,
    /// It sequenced the run (started it, or resumed it): only then does its end stop
    /// the team (a coordinator restarted into a run it never took over must not cut
    /// the run the agents fly without it).
    sequenced: bool,
    out: Outbox,
    stopped: bool,
    /// A restarted coordinator: the newest plan that counted for each subsystem, from
    /// its predecessor's flight recording; published again when it resumes the run.
    earlier: Vec<Option<PlanMsg>>,
    /// Resuming without some agents (silent: not connected, or not heard from for
    /// [`REMOTE_SILENCE`], cut off from this host):
    /// their plans that counted, to fly their candidate continuations from while the
    /// plant waits for their commands, and the last step flown so.
    silent: Vec<(usize, PlanCopy, Option<u64>)>,
}

impl<K: TeamKind> Coordinator<K> {
    /// A restarted coordinator: `earlier[q]` is the newest plan that counted for
    /// subsystem q in its predecessor's flight recording ([`crate::recorder::last_counted`]).
    /// It publishes them again when it resumes the run: an agent that was cut off from
    /// the team while the predecessor stood in for it has not had them, and a
    /// continuation flies on from the plan of the step before only.
    pub fn with_earlier(mut self, earlier: Vec<Option<PlanMsg>>) -> Self {
        self.earlier = earlier;
        self
    }

    /// A coordinator for `kind` (the planners' side of the team), running as `me`;
    /// `launched`: the processes the launcher started, when it says (it watches them
    /// while they connect).
    pub fn new(kind: K, run: &RunSettings, me: Peer, launched: Option<Launched>) -> Self {
        let np = kind.size();
        let mut out = Outbox::default();
        if let Some(l) = &launched {
            for p in std::iter::once(&l.plant).chain(&l.agents).flatten() {
                out.out.push(Output::Watch(*p));
            }
        }
        Self {
            launched,
            dead_since: Vec::new(),
            plant_finished: false,
            polled: 0,
            sequenced: false,
            members: (0..np)
                .map(|_| Member {
                    peer: None,
                    heard: 0,
                    dead: false,
                    step: 0,
                    source: SOURCE_NONE,
                    held: None,
                    shared: None,
                    msg: None,
                })
                .collect(),
            measured: (0..np).map(|_| VecDeque::new()).collect(),
            plans: (0..np).map(|_| VecDeque::new()).collect(),
            hellos: Vec::new(),
            live: Liveness::new(me.host),
            plant: None,
            plant_started: false,
            phase: Phase::Connecting { since: None },
            step: 0,
            fault: None,
            out,
            stopped: false,
            earlier: Vec::new(),
            silent: Vec::new(),
            run: run.clone(),
            me,
            kind,
        }
    }

    fn np(&self) -> usize {
        self.members.len()
    }

    fn deadline(&self) -> Nanos {
        super::ms(self.run.deadline_ms)
    }

    /// The initial solve has no deadline: the plant waits for it.
    fn plant_timeout(&self) -> Nanos {
        super::ms(self.run.deadline_ms * self.np() as f64 + 600_000.0)
    }

    fn member_alive(&self, q: usize, now: Nanos) -> bool {
        let m = &self.members[q];
        let Some(peer) = m.peer else { return false };
        self.live
            .alive(peer)
            .unwrap_or_else(|| now.saturating_sub(m.heard) < REMOTE_SILENCE)
    }

    fn dead(&self) -> Vec<usize> {
        (0..self.np()).filter(|&q| self.members[q].dead).collect()
    }

    /// Tells every process to stop after `step`.
    fn shutdown(&mut self, step: u64) {
        self.out.send(Msg::Control(Control::Shutdown { step }));
    }

    fn stop(&mut self, failure: Option<Failure>) {
        let step = self.step;
        if self.sequenced || !self.plant_started {
            self.shutdown(step);
        }
        self.out.push_stop(failure);
        self.phase = Phase::Ended;
        self.stopped = true;
    }

    /// Reads hellos: an agent that says hello from a new process has restarted and
    /// rejoins; the accepted plans are replayed so that it can resume from them.
    fn rejoins(&mut self, now: Nanos) {
        let seen = std::mem::take(&mut self.hellos);
        let mut rejoined = false;
        for h in seen.into_iter().filter(|h| h.role == ROLE_AGENT) {
            let q = h.subsystem;
            let step = self.step;
            let live = &self.live;
            let Some(m) = self.members.get_mut(q) else {
                continue;
            };
            if m.peer == Some(h.peer) {
                m.heard = now;
                if m.dead && live.alive(h.peer).is_none() {
                    // an agent on another host heard again (its link is back)
                    self.out.log(Event::Rejoined {
                        step,
                        subsystem: q,
                        pid: h.peer.pid,
                    });
                    m.dead = false;
                    rejoined = true;
                }
            } else if !live.gone(h.peer) {
                // a heartbeat of the old process (received late) is not a rejoin; an
                // agent a resume went on without (silent, stood in for) rejoins
                if m.peer.is_some() || m.dead {
                    self.out.log(Event::Rejoined {
                        step,
                        subsystem: q,
                        pid: h.peer.pid,
                    });
                    rejoined = true;
                }
                m.peer = Some(h.peer);
                m.heard = now;
                m.dead = false;
                self.out.out.push(Output::Watch(h.peer));
            }
        }
        if rejoined {
            let copies: Vec<PlanCopy> = self.members.iter().filter_map(|m| m.msg.clone()).collect();
            for c in copies {
                self.out.send(Msg::Plan(c));
            }
        }
    }

    fn connecting(&mut self, now: Nanos) -> Result<()> {
        let Phase::Connecting { since } = &mut self.phase else {
            return Ok(());
        };
        let since = *since.get_or_insert(now);
        if self.plant_finished {
            // a coordinator restarted after the run flew to its end without one: the
            // agents have gone too, and there is nothing to sequence
            self.stop(None);
            return Ok(());
        }
        for h in std::mem::take(&mut self.hellos) {
            match h.role {
                ROLE_AGENT if h.subsystem < self.members.len() => {
                    let m = &mut self.members[h.subsystem];
                    if m.peer != Some(h.peer) {
                        self.out.out.push(Output::Watch(h.peer));
                    }
                    m.peer = Some(h.peer);
                    m.heard = now;
                }
                ROLE_PLANT => {
                    self.plant = Some(h.peer);
                    self.plant_started |= h.started.is_some();
                }
                _ => {}
            }
        }
        // a run under way: an agent silent since this coordinator began to connect
        // (hellos come every 250 ms) whose plan that counted is in the predecessor's
        // recording is not waited for: the resume flies its candidate continuation and
        // stands in for it until it is heard (a partition must not stall the resume)
        let without_silent = self.plant_started
            && now - since > REMOTE_SILENCE
            && self.earlier.len() == self.np()
            && self
                .members
                .iter()
                .zip(&self.earlier)
                .all(|(m, e)| m.peer.is_some() || e.is_some());
        if self.plant.is_some() && (self.members.iter().all(|m| m.peer.is_some()) || without_silent)
        {
            self.out.log(Event::Connected {
                agents: self.np(),
                startup_ms: (now - since) as f64 / 1e6,
            });
            if let Some(plant) = self.plant {
                self.out.out.push(Output::Watch(plant));
            }
            if self.plant_started {
                self.begin_resume(now);
            } else {
                self.out.send(Msg::Control(Control::Start {
                    coordinator: self.me,
                }));
                self.sequenced = true;
                self.phase = Phase::Measure { k: 0, since: now };
            }
            return Ok(());
        }
        // (a run under way outlives the processes that end with it: a restarted
        // coordinator waits for the plant, or its end)
        let dead = if self.plant_started {
            None
        } else {
            self.dead_before_connecting(now)
        };
        if let Some((name, peer)) = dead {
            return Err(Failure::Startup(format!(
                "{name} (pid {}) exited before connecting, so the team cannot start",
                peer.pid
            )));
        }
        if now - since > super::ms(self.run.startup_timeout_s * 1e3) {
            let missing: Vec<usize> = (0..self.np())
                .filter(|&q| self.members[q].peer.is_none())
                .collect();
            return Err(Failure::Startup(format!(
                "after {:.0} s, not connected: {}agents {missing:?}",
                (now - since) as f64 / 1e9,
                if self.plant.is_none() { "plant, " } else { "" }
            )));
        }
        Ok(())
    }

    /// The first launched process not connected yet that has been gone for
    /// [`DEAD_AT_STARTUP_GRACE`], by name (`plant`, `agent-<p>`).
    fn dead_before_connecting(&mut self, now: Nanos) -> Option<(String, Peer)> {
        let l = self.launched.as_ref()?;
        let mut waiting: Vec<(String, Peer)> = l
            .agents
            .iter()
            .enumerate()
            .filter(|(q, _)| self.members.get(*q).is_some_and(|m| m.peer.is_none()))
            .filter_map(|(q, p)| p.map(|p| (format!("agent-{q}"), p)))
            .collect();
        if let (None, Some(plant)) = (self.plant, l.plant) {
            waiting.push(("plant".into(), plant));
        }
        for (name, peer) in waiting {
            if !self.live.gone(peer) {
                continue;
            }
            let since = match self.dead_since.iter().find(|(p, _)| *p == peer) {
                Some((_, t)) => *t,
                None => {
                    self.dead_since.push((peer, now));
                    now
                }
            };
            if now - since >= DEAD_AT_STARTUP_GRACE {
                return Some((name, peer));
            }
        }
        None
    }

    fn begin_resume(&mut self, now: Nanos) {
        let mut earlier: Vec<Option<PlanCopy>> = vec![None; self.np()];
        for (q, m) in std::mem::take(&mut self.earlier).into_iter().enumerate() {
            let Some(m) = m else { continue };
            let copy = PlanCopy {
                header: m.header(),
                payload: m.payload,
            };
            self.out.send(Msg::Plan(copy.clone()));
            if let Some(e) = earlier.get_mut(q) {
                *e = Some(copy);
            }
        }
        // the silent ones (not connected, or on another host and not heard from
        // since): their newest plan, the one that counted or one they flew since
        for (q, e) in earlier.into_iter().enumerate() {
            if self.member_alive(q, now) {
                continue;
            }
            let flown = self.plans[q].iter().max_by_key(|c| c.header.step).cloned();
            let newest = match (e, flown) {
                (Some(a), Some(b)) => Some(if b.header.step > a.header.step { b } else { a }),
                (a, b) => a.or(b),
            };
            if let Some(copy) = newest {
                self.silent.push((q, copy, None));
            }
        }
        // what the plant measured before it got this request is from before: the first
        // step that is ours is one it begins after (a paused coordinator keeps its pid,
        // so its measurements from before the loss name it too)
        for l in &mut self.measured {
            l.clear();
        }
        self.out.send(Msg::Control(Control::Resume {
            coordinator: self.me,
            step: self.step,
        }));
        self.phase = Phase::Resume {
            since: now,
            k: None,
            settle_by: 0,
        };
    }

    /// Takes over a run that flew on without a coordinator. No centralized solve: the
    /// standing plans (candidate continuations) are feasible together (Theorem 4.1).
    /// `Ok(true)`: the run ended while no coordinator ran.
    fn resuming(&mut self, now: Nanos) -> Result<bool> {
        let Phase::Resume { since, k, .. } = self.phase else {
            return Ok(false);
        };
        if now - since > self.plant_timeout() {
            let missing: Vec<usize> = match k {
                None => Vec::new(),
                Some(_) => (0..self.np())
                    .filter(|&q| self.plans[q].is_empty())
                    .collect(),
            };
            return Err(Failure::ResumeFailed { step: k, missing });
        }
        let k = match k {
            Some(k) => k,
            None => {
                if self.plant.is_some_and(|p| self.live.gone(p)) {
                    // the run ended (e.g. every UAV arrived) while no coordinator ran
                    return Ok(true);
                }
                self.fly_silent()?;
                // the first step the plant measures as sequenced by us (a coordinated
                // measurement from before the loss names the coordinator then; the
                // plant may have lost it after that measurement, flying that step)
                let first = self.kind.timing().order[0];
                let me = self.me.pid;
                let Some(k) = self.measured[first]
                    .iter()
                    .filter(|m| m.coordinated && m.sequencer == me)
                    .map(|m| m.step)
                    .min()
                else {
                    return Ok(false);
                };
                self.phase = Phase::Resume {
                    since,
                    k: Some(k),
                    settle_by: now + RESUME_SETTLE,
                };
                k
            }
        };
        // every agent's newest plan (each publishes its standing plan on the resume;
        // plans go out before their commands, so those of step k − 1 are all out)
        let newest: Vec<Option<&PlanCopy>> = self
            .plans
            .iter()
            .map(|l| l.iter().max_by_key(|c| c.header.step))
            .collect();
        let current = newest
            .iter()
            .all(|m| m.is_some_and(|m| m.header.step + 1 >= k));
        let all = newest.iter().all(Option::is_some);
        let settle_by = match self.phase {
            Phase::Resume { settle_by, .. } => settle_by,
            _ => now,
        };
        if !(current || (all && now > settle_by)) {
            return Ok(false);
        }
        let newest: Vec<PlanCopy> = newest.into_iter().flatten().cloned().collect();
        let mut steps = Vec::with_capacity(self.np());
        for (q, copy) in newest.into_iter().enumerate() {
            let v = view(&copy.header, &copy.payload).ok_or_else(|| Failure::InconsistentPlan {
                which: "the standing plan of subsystem",
                subsystem: q,
            })?;
            let plan = self.kind.decode(q, &v)?;
            let shared = self.kind.decode_shared(q, &v)?;
            let from = DVector::from_column_slice(v.from);
            self.kind.adopted(copy.header.step as usize, q, &plan);
            steps.push(Some(copy.header.step));
            self.out
                .record(Record::Plan(PlanMsg::of(&copy.header, &copy.payload)));
            self.plans[q].clear();
            let alive = {
                let m = &mut self.members[q];
                m.step = copy.header.step;
                m.source = copy.header.source;
                m.held = Some(Held { plan, from });
                m.shared = Some(shared);
                m.msg = Some(copy);
                self.member_alive(q, now)
            };
            self.members[q].dead = !alive;
        }
        // the silent ones are stood in for from here until they are heard
        self.silent.clear();
        self.out.log(Event::Resumed {
            step: k,
            plans: steps,
        });
        self.sequenced = true;
        self.step = k;
        self.phase = Phase::Measure { k, since: now };
        Ok(false)
    }

    /// Resuming without some agents ([`Coordinator::silent`]): while the plant waits for
    /// the commands of a step it flies without a coordinator, the candidate
    /// continuation (4.39) of each silent one from its plan that counted, as its agent
    /// would fly it (Theorem 4.1: with the others' continuations, feasible together).
    /// The plant takes a coordinator's command first; the plan goes out before it and
    /// is the standing plan the resume takes.
    fn fly_silent(&mut self) -> Result<()> {
        for i in 0..self.silent.len() {
            let (q, standing, last) = self.silent[i].clone();
            let k = standing.header.step + 1;
            if last == Some(k) {
                continue;
            }
            // (measured before the loss it names the lost coordinator; after it, none)
            let me = self.me.pid;
            let Some(m) = self.measured[q]
                .iter()
                .find(|m| m.step == k && !(m.coordinated && m.sequencer == me))
                .cloned()
            else {
                continue;
            };
            self.silent[i].2 = Some(k);
            let v = view(&standing.header, &standing.payload).ok_or_else(|| {
                Failure::InconsistentPlan {
                    which: "the plan that counted for subsystem",
                    subsystem: q,
                }
            })?;
            let previous = Held {
                plan: self.kind.decode(q, &v)?,
                from: DVector::from_column_slice(v.from),
            };
            let x = self.kind.estimate(q, &m.z, &m.u_in_force);
            let Some(plan) = self.kind.continuation(q, &x, &previous)? else {
                continue;
            };
            let held = Held { plan, from: x };
            let msg = PlanMsg::of_plan(
                &self.kind,
                q,
                (k, SOURCE_COORDINATOR, STATUS_CONTINUATION),
                &held.plan,
                &held.from,
            );
            let copy = PlanCopy {
                header: msg.header(),
                payload: msg.payload.clone(),
            };
            self.out.record(Record::Plan(msg));
            self.out.send(Msg::Plan(copy.clone()));
            self.plans[q].push_back(copy.clone());
            if self.plans[q].len() > PLAN_BUFFER {
                self.plans[q].pop_front();
            }
            let u = self.kind.command(k as usize, q, &held);
            let leaves = self.kind.leaves(&held.plan);
            self.out.send(Msg::Command(Command::new(
                k,
                q,
                SOURCE_COORDINATOR,
                u,
                leaves,
            )));
            self.silent[i].1 = copy;
        }
        Ok(())
    }

    /// An error when the plant has measured a subsystem after step k without us: it
    /// flew on (the agents' continuations), so the run is to be resumed.
    fn bypassed(&self, k: u64) -> Option<u64> {
        self.measured
            .iter()
            .flat_map(|l| l.iter())
            .find(|m| m.step > k && !m.coordinated)
            .map(|m| m.step)
    }

    /// The newest step at least `k` every subsystem has been measured at, and those
    /// measurements; `None` while one is missing.
    fn measurements(&self, k: u64) -> Option<(u64, Vec<Measurement>)> {
        let newest = self
            .measured
            .iter()
            .map(|l| l.iter().map(|m| m.step).filter(|&s| s >= k).max())
            .collect::<Option<Vec<u64>>>()?
            .into_iter()
            .min()?;
        let xs = self
            .measured
            .iter()
            .map(|l| l.iter().find(|m| m.step == newest).cloned())
            .collect::<Option<Vec<_>>>()?;
        Some((newest, xs))
    }

    /// Waits for the measurements of step k, then begins it.
    /// True with offsets on the realtime clock: subsystems are measured one at a time
    /// through the step, so a step begins with the first's measurement only.
    fn staggered_realtime(&self) -> bool {
        self.run.clock == Clock::Realtime && self.kind.timing().staggered
    }

    /// Model time within a step as wall ns.
    fn wall(&self, t: f64) -> Nanos {
        super::ms(t / self.kind.timing().period * self.run.period_ms)
    }

    fn measuring(&mut self, now: Nanos) -> Result<()> {
        let Phase::Measure { k, since } = self.phase else {
            return Ok(());
        };
        if self.bypassed(k).is_some() {
            // paused or slow past the coordinator timeout: the team flew on
            self.begin_resume(now);
            return Ok(());
        }
        if self.staggered_realtime() && k > 0 && !self.kind.schedule_needs_states() {
            return self.measuring_staggered(k, since, now);
        }
        let Some((seen, states)) = self.measurements(k) else {
            return self.plant_late(k, since, now);
        };
        let changes = self.begin_step(k)?;
        if seen > k && self.run.clock == Clock::Lockstep {
            // the lockstep plant waits for our commit: one that is ahead began the run
            // without us (a restarted coordinator that heard a stale hello)
            self.begin_resume(now);
            return Ok(());
        }
        if seen > k {
            // realtime: the plant moved on while the team was still planning:
            // Algorithm 4.1 needs every step planned (each plan shifts the previous)
            return Err(Failure::Overrun {
                what: format!("reached step {seen}"),
                step: k,
            });
        }
        let zs: Vec<DVector<f64>> = states.iter().map(|m| m.z.clone()).collect();
        let order = self.kind.schedule(k as usize, Some(&zs))?;
        if order.is_empty() {
            self.out.log(Event::Done {
                steps: k,
                all_arrived: true,
            });
            self.stop(None);
            return Ok(());
        }
        if k == 0 {
            // the initial problem plans from the same estimates as the agents
            let estimates: Vec<DVector<f64>> = states
                .iter()
                .enumerate()
                .map(|(q, m)| self.kind.estimate(q, &m.z, &m.u_in_force))
                .collect();
            let initial = self.kind.initial_plans(&order, &estimates)?;
            self.out.log(Event::Initial {
                solve_us: f64::NAN,
                binaries: initial.detail.binaries,
            });
            for (q, plan) in initial.plans {
                let from = estimates[q].clone();
                self.publish_own(q, k, STATUS_INITIAL, Held { plan, from });
            }
            return self.commit(k, &order, now, now, None);
        }
        self.phase = Phase::Turn(Turn::begin(k, order, changes.moved, now, None));
        Ok(())
    }

    /// Still waiting for step k's measurements: an error once the plant is later than
    /// any step may take.
    fn plant_late(&self, k: u64, since: Nanos, now: Nanos) -> Result<()> {
        if now - since > self.plant_timeout() {
            return Err(Failure::PlantSilent { step: k });
        }
        Ok(())
    }

    /// Step k begins: the scenario's changes due by it (reorders, goal changes), logged.
    fn begin_step(&mut self, k: u64) -> Result<mpc::team_kind::Changes> {
        self.step = k;
        let changes = self.kind.sync_to(k as usize)?;
        if changes.reordered {
            let order = self.kind.schedule(k as usize, None).unwrap_or_default();
            self.out.log(Event::Reorder { step: k, order });
        }
        if !changes.moved.is_empty() {
            self.out.log(Event::GoalChange {
                step: k,
                subsystems: changes.moved.clone(),
            });
        }
        Ok(changes)
    }

    /// Step k with offsets in realtime: it begins when the first subsystem of the order
    /// is measured; the step's wall instant kT follows from that measurement's.
    fn measuring_staggered(&mut self, k: u64, since: Nanos, now: Nanos) -> Result<()> {
        let timing = self.kind.timing();
        let first = timing.order[0];
        if !self.measured[first].iter().any(|m| m.step >= k) {
            return self.plant_late(k, since, now);
        }
        let changes = self.begin_step(k)?;
        let order = self.kind.schedule(k as usize, None)?;
        let Some(&head) = order.first() else {
            self.out.log(Event::Done {
                steps: k,
                all_arrived: true,
            });
            self.stop(None);
            return Ok(());
        };
        let Some(at) = self.measured[head]
            .iter()
            .find(|m| m.step == k)
            .map(|m| m.measured_ns)
        else {
            if let Some(m) = self.measured[head].iter().find(|m| m.step > k) {
                return Err(Failure::Overrun {
                    what: format!("measured subsystem {head} at step {}", m.step),
                    step: k,
                });
            }
            return Ok(());
        };
        let step_wall = at.saturating_sub(self.wall(timing.measure[head]));
        self.phase = Phase::Turn(Turn::begin(k, order, changes.moved, now, Some(step_wall)));
        Ok(())
    }

    /// Publishes `held` as the coordinator's plan for q at step k, with its command.
    fn publish_own(&mut self, q: usize, k: u64, status: u32, held: Held<K::Plan>) {
        let record = self.kind.encode(q, &held.plan, &held.from);
        let meta = PlanMeta {
            step: k,
            subsystem: q as u32,
            source: SOURCE_COORDINATOR,
            status,
            token_sent_ns: 0,
            woke_ns: 0,
            solve_ns: 0,
        };
        let copy = plan_copy(meta, &record);
        self.out.send(Msg::Plan(copy.clone()));
        self.out
            .record(Record::Plan(PlanMsg::of(&copy.header, &copy.payload)));
        let u = self.kind.command(k as usize, q, &held);
        let leaves = self.kind.leaves(&held.plan);
        self.out.send(Msg::Command(Command::new(
            k,
            q,
            SOURCE_COORDINATOR,
            u,
            leaves,
        )));
        self.kind.adopted(k as usize, q, &held.plan);
        let m = &mut self.members[q];
        m.step = k;
        m.source = SOURCE_COORDINATOR;
        m.shared = Some(self.kind.share(q, &held.plan));
        m.held = Some(held);
        m.msg = Some(copy);
    }

    /// Decodes member q's accepted plan if that has not been done yet.
    fn decode(&mut self, q: usize) -> Result<()> {
        let m = &self.members[q];
        let Some(msg) = m.msg.as_ref().filter(|_| m.held.is_none()) else {
            return Ok(());
        };
        let v = view(&msg.header, &msg.payload).ok_or_else(|| Failure::InconsistentPlan {
            which: "the plan message of subsystem",
            subsystem: q,
        })?;
        let plan = self.kind.decode(q, &v)?;
        let from = DVector::from_column_slice(v.from);
        self.members[q].held = Some(Held { plan, from });
        Ok(())
    }

    /// Files an accepted agent plan (decoded when a stand-in needs it, or at once for
    /// a kind that follows the plans) and logs the hop.
    fn settle(&mut self, pending: Option<Pending>) -> Result<()> {
        let Some(pd) = pending else { return Ok(()) };
        let p = pd.p;
        // what the others read of it at once (checks its rows); the plan itself when a
        // stand-in needs it
        let shared = {
            let v =
                view(&pd.msg.header, &pd.msg.payload).ok_or_else(|| Failure::InconsistentPlan {
                    which: "the plan message of subsystem",
                    subsystem: p,
                })?;
            self.kind.decode_shared(p, &v)?
        };
        let h = &pd.msg.header;
        // stamps of an agent on another host are on its clock: only differences of its
        // own stamps (its busy time) and of ours (the round trip) mean anything here
        let remote = h.host != self.me.host;
        let local = |us: f64| if remote { f64::NAN } else { us };
        self.out.log(Event::Hop(Hop {
            step: h.step,
            subsystem: p,
            position: pd.position,
            stand_in: false,
            dead: false,
            status: h.status,
            fallback: h.status == STATUS_FALLBACK,
            hop_us: local(us_between(pd.sent_ns, h.woke_ns)),
            handoff_us: local(us_between(pd.prev_done_ns, h.woke_ns)),
            reply_us: local(us_between(h.published_ns, pd.received_ns)),
            host: h.host,
            round_trip_us: us_between(pd.sent_ns, pd.received_ns),
            busy_us: us_between(h.woke_ns, h.published_ns),
            solve_us: h.solve_ns as f64 / 1e3,
            arrival: Some(h.arrival as usize),
        }));
        self.out
            .record(Record::Plan(PlanMsg::of(&pd.msg.header, &pd.msg.payload)));
        let step = pd.msg.header.step as usize;
        let m = &mut self.members[p];
        m.held = None;
        m.shared = Some(shared);
        m.msg = Some(pd.msg);
        if self.kind.adopts_plans() {
            self.decode(p)?;
            if let Some(h) = &self.members[p].held {
                self.kind.adopted(step, p, &h.plan);
            }
        }
        Ok(())
    }

    fn send_token(&mut self, k: u64, p: usize, position: usize, order: &[usize]) {
        let named: Vec<(u64, u32)> = self.members.iter().map(|m| (m.step, m.source)).collect();
        self.out.send(Msg::Token(Token {
            step: k,
            sent_ns: 0,
            host: 0,
            holder: p,
            position,
            order: order.to_vec(),
            use_step: named.iter().map(|n| n.0).collect(),
            use_source: named.iter().map(|n| n.1).collect(),
        }));
        self.out.record(Record::Token {
            step: k,
            holder: p,
            position,
            order: order.to_vec(),
            named,
        });
    }

    /// Advances the token through the step's order as far as it can now.
    fn turning(&mut self, now: Nanos) -> Result<()> {
        let Phase::Turn(mut t) = std::mem::replace(&mut self.phase, Phase::Ended) else {
            return Ok(());
        };
        let result = self.turn(now, &mut t);
        if matches!(self.phase, Phase::Ended) && !self.stopped {
            self.phase = Phase::Turn(t);
        }
        result
    }

    fn turn(&mut self, now: Nanos, t: &mut Turn) -> Result<()> {
        loop {
            if self.bypassed(t.k).is_some() {
                // paused past the coordinator timeout: the team flew on without us
                let pending = t.pending.take();
                self.settle(pending)?;
                self.begin_resume(now);
                return Ok(());
            }
            if t.position == t.order.len() {
                let pending = t.pending.take();
                self.settle(pending)?;
                let (k, order, start) = (t.k, t.order.clone(), t.start_ns);
                return self.commit(k, &order, start, now, None);
            }
            let p = t.order[t.position];
            if !t.waiting {
                t.sent_ns = now;
                if self.members[p].dead {
                    let pending = t.pending.take();
                    self.settle(pending)?;
                    if let Some(stop) = self.stand_in(now, t, p)? {
                        return stop;
                    }
                    continue;
                }
                let order = t.order.clone();
                self.send_token(t.k, p, t.position, &order);
                // the plan before is taken apart in `idle`, once the token is out: the
                // bookkeeping overlaps the next agent's solve
                // the deadline is on the shared monotonic clock: a plan published after
                // it is refused even if it reaches us before we decide (with offsets in
                // realtime: the end of the agent's allowance, kT + t̄_p)
                t.deadline_ns = match t.step_wall {
                    Some(w) => w + self.wall(self.kind.timing().apply[p]),
                    None => now + self.deadline(),
                };
                t.waiting = true;
            }
            let mut got = None;
            let mut late = false;
            let (k, deadline) = (t.k, t.deadline_ns);
            let live = &self.live;
            self.plans[p].retain(|c| {
                let h = &c.header;
                if h.step != k || h.source != SOURCE_AGENT {
                    return true;
                }
                // judged on this host's clock: a stamp from another host counts as
                // its arrival
                if live.stamp(h.host, h.published_ns, now) <= deadline && got.is_none() {
                    got = Some(c.clone());
                } else {
                    late = true;
                }
                false
            });
            if let Some(msg) = got {
                let earlier = t.pending.take();
                self.settle(earlier)?;
                self.members[p].heard = now;
                let infeasible = msg.header.status == STATUS_INFEASIBLE;
                // the next token names this plan
                self.members[p].step = t.k;
                self.members[p].source = SOURCE_AGENT;
                let published = msg.header.published_ns;
                t.pending = Some(Pending {
                    p,
                    position: t.position,
                    msg,
                    sent_ns: t.sent_ns,
                    received_ns: now,
                    prev_done_ns: t.prev_done_ns,
                });
                t.prev_done_ns = published;
                t.waiting = false;
                t.position += 1;
                if infeasible {
                    let pending = t.pending.take();
                    self.settle(pending)?;
                    let (k, order, start) = (t.k, t.order.clone(), t.start_ns);
                    return self.commit(k, &order, start, now, Some(p));
                }
                continue;
            }
            // only a pid on this host can be seen gone while the agent holds the token:
            // one on another host says nothing while it solves, so it gets its whole
            // deadline
            let gone = match self.members[p].peer {
                None => true,
                Some(peer) => self.live.gone(peer),
            };
            if late || now >= t.deadline_ns || gone {
                let pending = t.pending.take();
                self.settle(pending)?;
                if let Some(stop) = self.stand_in(now, t, p)? {
                    return stop;
                }
                continue;
            }
            return Ok(());
        }
    }

    /// p's plan did not come: its stand-in, the candidate from its accepted plan and
    /// the state it would have planned from. `Some(result)` ends the step (no feasible
    /// stand-in).
    fn stand_in(&mut self, now: Nanos, t: &mut Turn, p: usize) -> Result<Option<Result<()>>> {
        let k = t.k;
        let Some(m) = self.measured[p].iter().find(|m| m.step == k).cloned() else {
            // with offsets in realtime it is taken at p's own instant: wait for it, a
            // period at most
            if let Some(m) = self.measured[p].iter().find(|m| m.step > k) {
                return Err(Failure::Overrun {
                    what: format!("measured subsystem {p} at step {}", m.step),
                    step: k,
                });
            }
            let since = *t.stand_in_wait.get_or_insert(now);
            if t.step_wall.is_none() || now - since > super::ms(self.run.period_ms) {
                return Err(Failure::NoMeasurement {
                    subsystem: p,
                    step: k,
                });
            }
            return Ok(Some(Ok(())));
        };
        t.stand_in_wait = None;
        let alive = self.member_alive(p, now);
        if !alive && !self.members[p].dead {
            self.members[p].dead = true;
            self.out.log(Event::AgentDead {
                step: k,
                subsystem: p,
            });
        } else if alive {
            self.out.log(Event::DeadlineMissed {
                step: k,
                subsystem: p,
            });
        }
        let x = self.kind.estimate(p, &m.z, &m.u_in_force);
        for q in 0..self.np() {
            self.decode(q)?;
        }
        let cand = {
            let plans: Vec<Option<&K::Shared>> = self
                .members
                .iter()
                .enumerate()
                .map(|(q, m)| if q == p { None } else { m.shared.as_ref() })
                .collect();
            let others = Others {
                order: &t.order,
                position: t.position,
                plans: &plans,
            };
            let previous = self.members[p]
                .held
                .as_ref()
                .filter(|_| !t.moved.contains(&p));
            self.kind.stand_in(p, &x, &others, previous)?
        };
        let status = if cand.is_some() {
            STATUS_STAND_IN
        } else {
            STATUS_INFEASIBLE
        };
        self.out.log(Event::Hop(Hop {
            step: k,
            subsystem: p,
            position: t.position,
            stand_in: true,
            dead: self.members[p].dead,
            status,
            fallback: true,
            hop_us: f64::NAN,
            handoff_us: f64::NAN,
            reply_us: f64::NAN,
            host: self.me.host,
            round_trip_us: f64::NAN,
            busy_us: f64::NAN,
            solve_us: f64::NAN,
            arrival: None,
        }));
        t.waiting = false;
        t.position += 1;
        let Some(plan) = cand else {
            let (order, start) = (t.order.clone(), t.start_ns);
            return Ok(Some(self.commit(k, &order, start, now, Some(p))));
        };
        self.publish_own(p, k, STATUS_STAND_IN, Held { plan, from: x });
        // on disk at once: an agent restarted while no coordinator runs continues from
        // the plan that counted for it, and that may be this one
        self.out.out.push(Output::Flush);
        t.prev_done_ns = now;
        Ok(None)
    }

    /// Ends step k: the commit (whose command counts), or with `infeasible` the stop.
    fn commit(
        &mut self,
        k: u64,
        order: &[usize],
        start: Nanos,
        now: Nanos,
        infeasible: Option<usize>,
    ) -> Result<()> {
        if let Some(p) = infeasible {
            self.out.log(Event::Step {
                step: k,
                wall_us: us_between(start, now),
                scheduled: order.len(),
                dead: self.dead(),
                infeasible: true,
            });
            return Err(Failure::Infeasible {
                subsystem: p,
                step: k,
            });
        }
        let sources: Vec<u32> = self
            .members
            .iter()
            .enumerate()
            .map(|(q, m)| {
                if order.contains(&q) && m.step == k {
                    m.source
                } else {
                    SOURCE_NONE
                }
            })
            .collect();
        self.out.send(Msg::Commit(super::Commit {
            step: k,
            sources: sources.clone(),
        }));
        self.out.record(Record::Commit { step: k, sources });
        // the plans of the step are what the agents' recordings refer to
        self.out.out.push(Output::Flush);
        self.out.log(Event::Step {
            step: k,
            wall_us: us_between(start, now),
            scheduled: order.len(),
            dead: self.dead(),
            infeasible: false,
        });
        let steps = self.run.steps as u64;
        if k + 1 >= steps {
            self.out.log(Event::Done {
                steps,
                all_arrived: false,
            });
            self.step = steps;
            self.stop(None);
        } else {
            self.phase = Phase::Measure {
                k: k + 1,
                since: now,
            };
        }
        Ok(())
    }

    fn act(&mut self, now: Nanos) -> Result<()> {
        if let Some(f) = self.fault.take() {
            return Err(f);
        }
        if matches!(self.phase, Phase::Connecting { .. }) {
            return self.connecting(now);
        }
        self.rejoins(now);
        // each phase may hand over to the next within one poll
        for _ in 0..4 {
            let before = std::mem::discriminant(&self.phase);
            match self.phase {
                Phase::Connecting { .. } | Phase::Ended => return Ok(()),
                Phase::Resume { .. } => {
                    if self.resuming(now)? {
                        self.stop(None);
                        return Ok(());
                    }
                }
                Phase::Measure { .. } => self.measuring(now)?,
                Phase::Turn(_) => self.turning(now)?,
            }
            if std::mem::discriminant(&self.phase) == before {
                return Ok(());
            }
        }
        Ok(())
    }
}

impl Outbox {
    pub(crate) fn push_stop(&mut self, failure: Option<Failure>) {
        self.out.push(Output::Stop(failure));
    }
}

impl<K: TeamKind> Machine for Coordinator<K> {
    fn input(&mut self, now: Nanos, input: Input) {
        match input {
            Input::Gone(p) => self.live.mark_gone(p),
            Input::PlantFinished => self.plant_finished = true,
            Input::SolverFails { .. } | Input::ScaleDisturbance { .. } => {}
            Input::Received(Msg::Hello(h)) => self.hellos.push(h),
            Input::Received(Msg::Measurement { subsystem: q, m }) => {
                let Some(list) = self.measured.get_mut(q) else {
                    return;
                };
                let dims = self.kind.dims(q);
                if (m.z.len(), m.u_in_force.len()) != dims {
                    self.fault = Some(Failure::MeasurementDims {
                        subsystem: q,
                        step: m.step,
                        got: (m.z.len(), m.u_in_force.len()),
                        expected: dims,
                    });
                    return;
                }
                list.push_back(m);
                while list.len() > MEASUREMENTS {
                    list.pop_front();
                }
            }
            Input::Received(Msg::Plan(c)) => {
                let q = c.header.subsystem as usize;
                if let Some(list) = self.plans.get_mut(q) {
                    if c.header.source == SOURCE_AGENT {
                        self.members[q].heard = now;
                    }
                    list.push_back(c);
                    while list.len() > PLAN_BUFFER {
                        list.pop_front();
                    }
                }
            }
            Input::Received(_) => {}
        }
    }

    fn poll(&mut self, now: Nanos) -> Vec<Output> {
        if self.stopped {
            return Vec::new();
        }
        self.polled = now;
        if let Err(e) = self.act(now) {
            self.stop(Some(e));
        }
        self.out.take()
    }

    fn timer(&self) -> Option<Nanos> {
        match &self.phase {
            Phase::Connecting { since } => {
                let end = since.map(|s| s + super::ms(self.run.startup_timeout_s * 1e3) + 1);
                // (an entry whose grace has passed is of a process that connected
                // after all, with a new pid)
                let grace = self
                    .dead_since
                    .iter()
                    .map(|(_, t)| t + DEAD_AT_STARTUP_GRACE)
                    .filter(|&t| t > self.polled)
                    .min();
                match (end, grace) {
                    (Some(a), Some(b)) => Some(a.min(b)),
                    (a, b) => a.or(b),
                }
            }
            Phase::Resume {
                since,
                k,
                settle_by,
            } => {
                let end = since + self.plant_timeout() + 1;
                // once the settle time has passed, only a plan (a message) or the end
                // can change anything
                let settle = (k.is_some() && settle_by + 1 > self.polled).then_some(settle_by + 1);
                Some(settle.map_or(end, |s| s.min(end)))
            }
            Phase::Measure { since, .. } => Some(since + self.plant_timeout() + 1),
            Phase::Turn(t) => match t.stand_in_wait {
                Some(since) => Some(since + super::ms(self.run.period_ms) + 1),
                None => t.waiting.then_some(t.deadline_ns),
            },
            Phase::Ended => None,
        }
    }

    fn idle(&mut self, _now: Nanos) -> Vec<Output> {
        let pending = match &mut self.phase {
            Phase::Turn(t) => t.pending.take(),
            _ => None,
        };
        if let Err(e) = self.settle(pending) {
            self.stop(Some(e));
        }
        self.out.take()
    }

    fn stopped(&self) -> bool {
        self.stopped
    }
}
