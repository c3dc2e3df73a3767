//! The plant as a state machine: the true world and the referee, for every team kind
//! ([`mpc::team_kind::TrueTeam`]). It publishes measurements, applies commands, draws
//! the seeded bounded disturbances in the order the in-process simulations draw them,
//! checks the true constraints and logs every violation and every measurement →
//! command latency. It only keeps time; the dynamics and the referee are the kind's.
//!
//! Per step k, subsystems are measured in the kind's order; each subsystem's command of
//! step k − 1 is settled just before its measurement of step k: on time, late (it acts
//! from its arrival, the previous command holding until then), or missing (the previous
//! command holds). Without delays every subsystem is measured at `kT`; with
//! `[run.timing]` (Algorithm 4.2) subsystem p at `kT + t_p`, its command applying from
//! `kT + t̄_p`. Step k − 1 is refereed once every interval of it is settled.
//!
//! Clocks: `lockstep` — each step waits for the coordinator's commit (at least
//! `pace_ms` apart), every command on time: the numbers of the in-process run for the
//! same seed; `realtime` — a period per step, commands act from their arrival. Step 0
//! (the initial solve of Algorithm 4.1) is always waited for; the realtime clock starts
//! after it. A lost coordinator (its pid gone, or no commit within the coordinator
//! timeout) is flown around: the measurements say so, the agents fly their candidate
//! continuations (Theorem 4.1) and the plant applies them; a coordinator that asks to
//! resume sequences again from the next step the plant begins.

use super::{Control, Hello, Input, Liveness, Machine, Msg, Nanos, Outbox, Output, Peer, Service};
use crate::events::{Event, PlantDone, Refereed};
use crate::recorder::Record;
use crate::wire::Measurement;
use crate::{Failure, Result};
use dmpc_protocol::clock::us_between;
use dmpc_protocol::{ROLE_PLANT, SOURCE_COORDINATOR};
use dmpc_scenario::run_file::{Clock, RunSettings};
use mpc::team_kind::{StateDigest, Timing, TrueTeam};
use nalgebra::DVector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// How often the plant says hello while it waits for the coordinator's start.
pub const HANDSHAKE_HELLO: Nanos = 200_000_000;
/// How often, without a coordinator, the plant publishes a measurement again for an
/// agent that sent no command (one restarted after it went out).
pub const REDELIVER_EVERY: Nanos = 100_000_000;

/// A command for (step, subsystem) as it reached the plant.
#[derive(Clone)]
struct Arrival {
    step: u64,
    /// The sender's stamp on this host's clock (the coordinator judges deadlines by the
    /// same clock, so an accepted plan's command is on time).
    at_ns: Nanos,
    source: u32,
    u: DVector<f64>,
    /// The subsystem's last command.
    leaves: bool,
}

/// What the plant has heard from the team so far.
struct Inbox {
    arrivals: Vec<Vec<Arrival>>,
    /// Committed source per subsystem, by step.
    commits: Vec<(u64, Vec<u32>)>,
    /// The coordinator's shutdown: it committed the steps before this one and no more.
    stop_at: Option<u64>,
    /// A coordinator that asks to resume.
    resume: Option<Peer>,
    /// When the last commit came.
    last_commit: Nanos,
}

impl Inbox {
    fn stops_before(&self, k: u64) -> bool {
        self.stop_at.is_some_and(|s| s <= k)
    }

    fn committed(&self, k: u64) -> Option<&Vec<u32>> {
        self.commits
            .iter()
            .rev()
            .find(|(s, _)| *s == k)
            .map(|(_, v)| v)
    }

    /// The command of subsystem q for step k: the committed source's; before the commit
    /// is known, the coordinator's stand-in if there is one (it exists only when the
    /// agent's plan was refused), else the agent's. Older arrivals are dropped.
    fn take(&mut self, q: usize, k: u64) -> Option<Arrival> {
        let source = self.committed(k).map(|v| v[q]);
        let list = &mut self.arrivals[q];
        let of_step = |a: &&Arrival| a.step == k;
        let chosen = match source {
            Some(s) => list.iter().filter(of_step).find(|a| a.source == s),
            None => list
                .iter()
                .filter(of_step)
                .find(|a| a.source == SOURCE_COORDINATOR)
                .or_else(|| list.iter().filter(of_step).min_by_key(|a| a.at_ns)),
        }
        .cloned();
        list.retain(|a| a.step > k);
        self.commits.retain(|(s, _)| *s + 4 > k);
        chosen
    }

    /// The subsystems of `expected` with no command for step k yet.
    fn without_command(&self, k: u64, expected: &[usize]) -> Vec<usize> {
        expected
            .iter()
            .copied()
            .filter(|&q| !self.arrivals[q].iter().any(|a| a.step == k))
            .collect()
    }
}

/// Running totals of the referee and of the clock.
#[derive(Default)]
struct Totals {
    violations: usize,
    overruns: usize,
    missed: usize,
    digest: StateDigest,
}

/// Step k between its groups of measurements.
struct Step {
    k: u64,
    /// The wall instant the step starts at.
    start: Nanos,
    latency_us: Vec<f64>,
    late_ms: Vec<f64>,
    expected: Vec<usize>,
}

enum Phase {
    Handshake {
        since: Option<Nanos>,
        last_hello: Option<Nanos>,
    },
    /// Step k's group `gi` of measurements is due at `at`.
    Group {
        step: Box<Step>,
        gi: usize,
        at: Nanos,
    },
    /// Waiting for the commit of step k (or, without a coordinator, its commands).
    Awaiting {
        k: u64,
        needed: Vec<usize>,
        since: Nanos,
        redelivered: Nanos,
    },
    Ended,
}

/// The disturbance scalings a simulator injected ([`Input::ScaleDisturbance`]).
#[derive(Debug)]
struct Scalings {
    /// `(scale, steps)` given and not yet begun.
    pending: Vec<(f64, u64)>,
    /// `(scale, until)`: in force for the steps before `until`.
    active: Vec<(f64, u64)>,
    /// The scale the world draws with.
    current: f64,
}

impl Default for Scalings {
    fn default() -> Self {
        Self {
            pending: Vec::new(),
            active: Vec::new(),
            current: 1.0,
        }
    }
}

impl Scalings {
    /// At the beginning of step `k`: the windows given since begin now, ended ones
    /// end; `Some(scale)` when the world's scale changes (the largest in force, else 1).
    fn begin(&mut self, k: u64) -> Option<f64> {
        if self.pending.is_empty() && self.active.is_empty() {
            return None;
        }
        let now = std::mem::take(&mut self.pending);
        self.active.extend(now.into_iter().map(|(s, n)| (s, k + n)));
        self.active.retain(|&(_, until)| until > k);
        let scale = self
            .active
            .iter()
            .map(|a| a.0)
            .reduce(f64::max)
            .unwrap_or(1.0);
        let changed = scale != self.current;
        self.current = scale;
        changed.then_some(scale)
    }
}

/// The plant (module docs).
pub struct Plant<T: TrueTeam> {
    world: T,
    me: Peer,
    run: RunSettings,
    timing: Timing,
    groups: Vec<Vec<usize>>,
    rng: ChaCha8Rng,
    inbox: Inbox,
    totals: Totals,
    live: Liveness,
    /// The coordinator that sequences the run, and whether it does (else the agents fly
    /// their continuations).
    coordinator: Peer,
    coordinated: bool,
    timeout: Nanos,
    /// The wall instant of step 1's start (set when step 0 is committed).
    t0: Nanos,
    /// The wall instant the last step started at.
    last_start: Nanos,
    /// The instant each subsystem's last measurement stands for.
    measured_ns: Vec<Nanos>,
    /// The subsystems that got a command at the step being settled.
    commanded: Vec<usize>,
    over: bool,
    last: u64,
    phase: Phase,
    out: Outbox,
    stopped: bool,
    /// The disturbance scalings injected ([`Input::ScaleDisturbance`]): `(scale,
    /// steps)` not yet begun, and `(scale, until step)` in force.
    scalings: Scalings,
}

impl<T: TrueTeam> Plant<T> {
    /// The plant of `world`, running as `me`; `Err` when the world cannot run on the
    /// run's clock (realtime needs commands that act part-way through a step).
    pub fn new(world: T, run: &RunSettings, me: Peer) -> std::result::Result<Self, String> {
        if run.clock == Clock::Realtime {
            world.supports_late_commands()?;
        }
        let np = world.size();
        let timing = world.timing();
        // subsystems measured at one instant together; with delays, one at a time
        let groups: Vec<Vec<usize>> = if timing.staggered {
            timing.order.iter().map(|&p| vec![p]).collect()
        } else {
            vec![timing.order.clone()]
        };
        Ok(Self {
            me,
            timeout: run.coordinator_timeout(np).as_nanos() as Nanos,
            rng: ChaCha8Rng::seed_from_u64(run.seed),
            run: run.clone(),
            timing,
            groups,
            inbox: Inbox {
                arrivals: vec![Vec::new(); np],
                commits: Vec::new(),
                stop_at: None,
                resume: None,
                last_commit: 0,
            },
            totals: Totals::default(),
            live: Liveness::new(me.host),
            coordinator: me,
            coordinated: true,
            t0: 0,
            last_start: 0,
            measured_ns: vec![0; np],
            commanded: Vec::new(),
            over: false,
            last: 0,
            phase: Phase::Handshake {
                since: None,
                last_hello: None,
            },
            out: Outbox::default(),
            stopped: false,
            scalings: Scalings::default(),
            world,
        })
    }

    fn realtime(&self) -> bool {
        self.run.clock == Clock::Realtime
    }

    fn pace(&self) -> Nanos {
        if self.realtime() {
            super::ms(self.run.period_ms)
        } else {
            super::ms(self.run.pace_ms)
        }
    }

    /// Model time within a step → wall time.
    fn wall(&self, t: f64) -> Nanos {
        super::ms(self.run.period_ms * t / self.timing.period)
    }

    fn hello(&mut self, step: Option<u64>) {
        self.out.send(Msg::Hello(Hello {
            role: ROLE_PLANT,
            subsystem: 0,
            peer: self.me,
            started: step,
        }));
    }

    fn lose(&mut self, k: u64, reason: String) {
        self.coordinated = false;
        self.out.log(Event::CoordinatorLost { step: k, reason });
    }

    /// The end of the run: the plant's totals.
    fn done(&mut self, all_arrived: bool) {
        let steps = self.last;
        let summary = self.world.summary(steps as usize);
        self.out.log(Event::PlantDone(PlantDone {
            steps,
            violations: self.totals.violations,
            overruns: self.totals.overruns,
            commands_missed: self.totals.missed,
            state_digest: self.totals.digest.hex(),
            all_arrived,
            summary: summary.map(|k| crate::events::kind_object(&k)),
        }));
        self.out.push_stop(None);
        self.phase = Phase::Ended;
        self.stopped = true;
    }

    fn shutdown_done(&mut self, step: u64) {
        self.out.log(Event::Shutdown { step: Some(step) });
        self.done(false);
    }

    fn handshake(&mut self, now: Nanos) -> Result<()> {
        let Phase::Handshake { since, last_hello } = &mut self.phase else {
            return Ok(());
        };
        let since = *since.get_or_insert(now);
        let due = super::due(*last_hello, HANDSHAKE_HELLO, now);
        if due {
            *last_hello = Some(now);
            self.hello(None);
        }
        if self.inbox.stop_at.is_some() {
            self.out.log(Event::Shutdown { step: Some(0) });
            self.out.push_stop(None);
            self.phase = Phase::Ended;
            self.stopped = true;
            return Ok(());
        }
        if let Some(c) = self.inbox.resume.take() {
            // a start (the resume slot holds the start's coordinator until the run begins)
            self.coordinator = c;
            self.out.out.push(Output::Watch(c));
            self.inbox.last_commit = now;
            self.last_start = now;
            self.begin(0, now);
            return Ok(());
        }
        if now - since > super::ms((self.run.startup_timeout_s + 5.0) * 1e3) {
            return Err(Failure::Startup("no start from the coordinator".into()));
        }
        Ok(())
    }

    /// Begins step k: at the start of step k ≥ 1, notices a lost coordinator and takes a
    /// resuming one back.
    fn begin(&mut self, k: u64, now: Nanos) {
        let steps = self.run.steps as u64;
        let start = if self.realtime() {
            self.t0 + self.pace() * k.saturating_sub(1)
        } else {
            self.last_start + self.pace()
        };
        let start = if k == 0 { now } else { start };
        self.last_start = start.max(now);
        let np = self.world.size();
        if k > 0 && k < steps {
            self.sequencer(k, now);
            if !self.coordinated {
                // a coordinator that restarts connects and resumes from here
                self.hello(Some(k));
            }
        }
        let at = self.group_at(k, start, 0);
        self.phase = Phase::Group {
            step: Box::new(Step {
                k,
                start,
                latency_us: vec![-1.0; np],
                late_ms: vec![0.0; np],
                expected: Vec::new(),
            }),
            gi: 0,
            at,
        };
    }

    fn group_at(&self, k: u64, start: Nanos, gi: usize) -> Nanos {
        if k > 0 && (self.realtime() || self.pace() > 0) {
            start + self.wall(self.timing.measure[self.groups[gi][0]])
        } else {
            0
        }
    }

    fn sequencer(&mut self, k: u64, now: Nanos) {
        if let Some(c) = self.inbox.resume.take() {
            if (!self.coordinated || c != self.coordinator) && !self.live.gone(c) {
                self.coordinator = c;
                self.coordinated = true;
                self.inbox.last_commit = now;
                self.out.out.push(Output::Watch(c));
                self.out.log(Event::CoordinatorResumed {
                    step: k,
                    pid: c.pid,
                });
                return;
            }
        }
        if !self.coordinated {
            return;
        }
        if self.live.gone(self.coordinator) {
            let reason = format!("the coordinator (pid {}) is gone", self.coordinator.pid);
            self.lose(k, reason);
        } else if self.realtime() && now - self.inbox.last_commit > self.timeout {
            let reason = format!(
                "no commit for {:.0} ms (the coordinator timeout)",
                (now - self.inbox.last_commit) as f64 / 1e6
            );
            self.lose(k, reason);
        }
    }

    /// Runs the groups of the step that are due.
    fn groups(&mut self, now: Nanos) -> Result<()> {
        loop {
            let Phase::Group { at, .. } = &self.phase else {
                return Ok(());
            };
            if *at > now {
                return Ok(());
            }
            let Phase::Group { mut step, gi, .. } =
                std::mem::replace(&mut self.phase, Phase::Ended)
            else {
                unreachable!("matched above")
            };
            let k = step.k;
            let steps = self.run.steps as u64;
            if k > 0 && self.inbox.stops_before(k - 1) {
                // realtime: step k − 1 was never committed (the run failed or was cut)
                let last = self.last;
                self.shutdown_done(last);
                return Ok(());
            }
            let group = self.groups[gi].clone();
            if k > 0 {
                for &p in &group {
                    let expected = self.commanded.contains(&p)
                        && self.world.expects_command((k - 1) as usize, p);
                    let (u, late, leaves) = self.settle_command(p, k - 1, expected, &mut step)?;
                    self.world
                        .settle((k - 1) as usize, p, u.as_ref(), late, leaves)?;
                    self.out.record(Record::Applied {
                        step: k - 1,
                        subsystem: p,
                        u: u.map(|u| u.as_slice().to_vec()),
                        late,
                    });
                }
            }
            let mut stop_groups = false;
            if k < steps {
                if gi == 0 {
                    if let Some(scale) = self.scalings.begin(k) {
                        self.world.scale_disturbance(scale);
                    }
                    // empty: the mission is over; the measurements still go out, so
                    // that the coordinator sees it too
                    step.expected = self.world.begin_step(k as usize, &mut self.rng)?;
                    self.over = step.expected.is_empty();
                }
                if self.over && !self.coordinated {
                    // no coordinator to tell: the mission just ends
                    stop_groups = true;
                } else {
                    self.measure(k, &group, step.start, now)?;
                }
            }
            if !stop_groups && gi + 1 < self.groups.len() {
                let at = self.group_at(k, step.start, gi + 1);
                self.phase = Phase::Group {
                    step,
                    gi: gi + 1,
                    at,
                };
                continue;
            }
            return self.end_step(*step, now);
        }
    }

    fn measure(&mut self, k: u64, group: &[usize], start: Nanos, now: Nanos) -> Result<()> {
        let staggered_realtime = self.timing.staggered && self.realtime();
        for &p in group {
            let s = self.world.measure(k as usize, p)?;
            // the instant the sample stands for: its scheduled time with delays in
            // realtime (the dynamics take it there; the send is a little later)
            let at = if staggered_realtime && k > 0 {
                start + self.wall(self.timing.measure[p])
            } else {
                now
            };
            let m = Measurement {
                step: k,
                measured_ns: at,
                z: s.z,
                u_in_force: s.u_in_force,
                irregular: s.irregular,
                coordinated: self.coordinated,
                sequencer: if self.coordinated {
                    self.coordinator.pid
                } else {
                    0
                },
            };
            self.out.record(Record::Measured {
                step: k,
                subsystem: p,
                z: m.z.as_slice().to_vec(),
                u_in_force: m.u_in_force.as_slice().to_vec(),
                coordinated: m.coordinated,
            });
            self.out.send(Msg::Measurement { subsystem: p, m });
            self.measured_ns[p] = at;
        }
        Ok(())
    }

    fn end_step(&mut self, step: Step, now: Nanos) -> Result<()> {
        let k = step.k;
        let steps = self.run.steps as u64;
        if k > 0 {
            let r = self.world.referee((k - 1) as usize)?;
            self.totals.digest.add_step(&r);
            if r.violated {
                self.totals.violations += 1;
                self.out.log(Event::Violation {
                    step: k - 1,
                    margin: r.margin,
                });
            }
            self.out.log(Event::Refereed(Refereed {
                step: k - 1,
                margin: r.margin,
                violated: r.violated,
                states: r.states,
                controls: r.controls,
                latency_us: step.latency_us,
                late_ms: step.late_ms,
                kind: crate::events::kind_object(&r.kind),
            }));
            self.last = k;
        }
        if k == steps || self.over {
            if self.over {
                let last = self.last;
                self.out.log(Event::Shutdown { step: Some(last) });
            }
            let over = self.over;
            self.done(over);
            return Ok(());
        }
        if self.inbox.stops_before(k) {
            let last = self.last;
            self.shutdown_done(last);
            return Ok(());
        }
        self.commanded = step.expected;
        if !self.realtime() || k == 0 {
            // those that still take a command: with offsets, a UAV whose last command
            // said it leaves is known only once its interval was settled
            let needed: Vec<usize> = self
                .commanded
                .iter()
                .copied()
                .filter(|&q| self.world.expects_command(k as usize, q))
                .collect();
            self.phase = Phase::Awaiting {
                k,
                needed,
                since: now,
                redelivered: now,
            };
            return self.awaiting(now);
        }
        self.begin(k + 1, now);
        Ok(())
    }

    /// Lockstep (and step 0): waits until step k can be applied — its commit, or, with
    /// the coordinator lost (before or while waiting), a command from every subsystem
    /// that needs one.
    fn awaiting(&mut self, now: Nanos) -> Result<()> {
        let Phase::Awaiting {
            k,
            ref needed,
            since,
            redelivered,
        } = self.phase
        else {
            return Ok(());
        };
        let needed = needed.clone();
        // a committed step is applied, whatever the coordinator's liveness says now
        let ready = if self.coordinated {
            self.inbox.committed(k).is_some()
        } else {
            self.inbox.without_command(k, &needed).is_empty()
        };
        if ready {
            if k == 0 {
                // the realtime clock starts here; step 1 comes a pace after step 0 is
                // committed, not after the plant started
                self.t0 = now;
                self.last_start = now;
            }
            self.begin(k + 1, now);
            return Ok(());
        }
        if self.inbox.stops_before(k) && self.inbox.committed(k).is_none() {
            self.shutdown_done(k);
            return Ok(());
        }
        let gone = self.live.gone(self.coordinator);
        if k == 0 {
            // no plan exists yet to continue from
            if gone {
                return Err(Failure::NothingToFly {
                    pid: self.coordinator.pid,
                });
            }
            return Ok(());
        }
        let mut since = since;
        let mut redelivered = redelivered;
        if self.coordinated && (gone || now - since > self.timeout) {
            let reason = if gone {
                format!("the coordinator (pid {}) is gone", self.coordinator.pid)
            } else {
                format!(
                    "no commit of step {k} within {:.0} ms (the coordinator timeout)",
                    self.timeout as f64 / 1e6
                )
            };
            self.lose(k, reason);
            since = now;
        } else if !self.coordinated && now - redelivered >= REDELIVER_EVERY {
            // an agent restarted meanwhile has missed this step's measurement, and a
            // coordinator restarted meanwhile looks for us
            for q in self.inbox.without_command(k, &needed) {
                self.out.out.push(Output::Redeliver(Service::Meas(q)));
            }
            self.hello(Some(k));
            redelivered = now;
        }
        if !self.coordinated && now - since > 2 * self.timeout {
            // an agent that cannot see the coordinator's pid (restarted after the
            // start) flies once its own timeout from its measurement has passed
            return Err(Failure::NoContinuation {
                step: k,
                subsystems: self.inbox.without_command(k, &needed),
                waited_ms: 2.0 * self.timeout as f64 / 1e6,
            });
        }
        self.phase = Phase::Awaiting {
            k,
            needed,
            since,
            redelivered,
        };
        Ok(())
    }

    /// The command that acts over subsystem p's interval of step `k`, how late (model
    /// time after its application instant) and whether it is p's last; logs overruns
    /// and missed commands.
    fn settle_command(
        &mut self,
        p: usize,
        k: u64,
        expected: bool,
        step: &mut Step,
    ) -> Result<(Option<DVector<f64>>, f64, bool)> {
        if !expected {
            // not scheduled (a UAV that has arrived): no command
            self.inbox.take(p, k);
            return Ok((None, 0.0, false));
        }
        let realtime = self.realtime();
        let Some(a) = self.inbox.take(p, k) else {
            if !realtime {
                return Err(Failure::NoCommand {
                    step: k,
                    subsystem: p,
                });
            }
            self.totals.missed += 1;
            self.out.log(Event::CommandMissed {
                step: k,
                subsystem: p,
            });
            return Ok((None, 0.0, false));
        };
        step.latency_us[p] = us_between(self.measured_ns[p], a.at_ns);
        if !realtime || k == 0 {
            return Ok((Some(a.u), 0.0, a.leaves));
        }
        let timing = &self.timing;
        let apply_ns = self.measured_ns[p] + self.wall(timing.allowance(p));
        let period_s = self.run.period_ms / 1e3;
        let late = a.at_ns.saturating_sub(apply_ns) as f64 / 1e9 / period_s * timing.period;
        if late >= timing.period - timing.allowance(p) {
            // only by timer jitter: it arrived as the next measurement is due
            self.totals.missed += 1;
            self.out.log(Event::CommandMissed {
                step: k,
                subsystem: p,
            });
            return Ok((None, 0.0, false));
        }
        step.late_ms[p] = late / timing.period * self.run.period_ms;
        if late > 0.0 && timing.staggered {
            self.totals.overruns += 1;
            self.out.log(Event::Overrun {
                step: k,
                subsystem: p,
                late_ms: step.late_ms[p],
                allowance_ms: timing.allowance(p) / timing.period * self.run.period_ms,
            });
        }
        Ok((Some(a.u), late, a.leaves))
    }

    fn act(&mut self, now: Nanos) -> Result<()> {
        for _ in 0..3 {
            match self.phase {
                Phase::Handshake { .. } => self.handshake(now)?,
                Phase::Group { .. } => self.groups(now)?,
                Phase::Awaiting { .. } => self.awaiting(now)?,
                Phase::Ended => return Ok(()),
            }
            // a step that begins now runs its first group in this poll
            match &self.phase {
                Phase::Group { at, .. } if *at <= now => continue,
                _ => return Ok(()),
            }
        }
        Ok(())
    }
}

impl<T: TrueTeam> Machine for Plant<T> {
    fn input(&mut self, now: Nanos, input: Input) {
        match input {
            Input::Gone(p) => self.live.mark_gone(p),
            Input::PlantFinished | Input::SolverFails { .. } => {}
            Input::ScaleDisturbance { scale, steps } => self.scalings.pending.push((scale, steps)),
            Input::Received(Msg::Control(c)) => match c {
                Control::Shutdown { step } => {
                    self.inbox.stop_at = Some(self.inbox.stop_at.map_or(step, |s| s.min(step)));
                }
                Control::Start { coordinator } if matches!(self.phase, Phase::Handshake { .. }) => {
                    self.inbox.resume = Some(coordinator);
                }
                Control::Start { .. } => {}
                Control::Resume { coordinator, .. } => self.inbox.resume = Some(coordinator),
            },
            Input::Received(Msg::Commit(c)) => {
                if c.sources.len() == self.world.size() {
                    self.inbox.commits.push((c.step, c.sources));
                    self.inbox.last_commit = now;
                }
            }
            Input::Received(Msg::Command(c)) => {
                let q = c.subsystem;
                if q < self.inbox.arrivals.len() {
                    let at_ns = self.live.stamp(c.host, c.sent_ns, now);
                    self.inbox.arrivals[q].push(Arrival {
                        step: c.step,
                        at_ns,
                        source: c.source,
                        u: c.u,
                        leaves: c.leaves,
                    });
                }
            }
            Input::Received(_) => {}
        }
    }

    fn poll(&mut self, now: Nanos) -> Vec<Output> {
        if self.stopped {
            return Vec::new();
        }
        if let Err(e) = self.act(now) {
            self.out.push_stop(Some(e));
            self.phase = Phase::Ended;
            self.stopped = true;
        }
        self.out.take()
    }

    fn timer(&self) -> Option<Nanos> {
        match &self.phase {
            Phase::Handshake { since, last_hello } => {
                let hello = last_hello.map_or(0, |t| t + HANDSHAKE_HELLO);
                let end = since.map_or(0, |s| {
                    s + super::ms((self.run.startup_timeout_s + 5.0) * 1e3) + 1
                });
                Some(hello.min(end))
            }
            Phase::Group { at, .. } => Some(*at),
            Phase::Awaiting {
                k,
                since,
                redelivered,
                ..
            } => {
                if *k == 0 {
                    return None;
                }
                let t = if self.coordinated {
                    since + self.timeout + 1
                } else {
                    (since + 2 * self.timeout + 1).min(redelivered + REDELIVER_EVERY)
                };
                Some(t)
            }
            Phase::Ended => None,
        }
    }

    fn stopped(&self) -> bool {
        self.stopped
    }
}

#[cfg(test)]
mod tests {
    use super::Scalings;

    #[test]
    fn a_scaling_lasts_its_steps_from_the_next_step_begun_and_overlaps_take_the_largest() {
        let mut s = Scalings::default();
        assert_eq!(s.begin(1), None);
        s.pending.push((2.0, 3));
        // given during step 1: steps 2, 3, 4
        assert_eq!(s.begin(2), Some(2.0));
        assert_eq!(s.begin(3), None);
        s.pending.push((1.5, 4)); // steps 4..=7, under the larger one at 4
        assert_eq!(s.begin(4), None);
        assert_eq!(s.begin(5), Some(1.5));
        assert_eq!(s.begin(7), None);
        assert_eq!(s.begin(8), Some(1.0));
        // one step: in force for that step only
        s.pending.push((3.0, 1));
        assert_eq!(s.begin(9), Some(3.0));
        assert_eq!(s.begin(10), Some(1.0));
    }
}
