//! The plant of a `[run.timing]` team (thesis Section 4.8, Algorithm 4.2): subsystem p
//! is measured at `kT + t_p` and its command of step k applies from `kT + t̄_p`. The
//! true state of p is kept at its own application instants; the coupled constraints
//! are refereed at the common instant `kT + t̄_last` (4.19). The dynamics are
//! `mpc::dmpc::delays::DelayedTeam::advance`; this module only keeps time.
//!
//! Per step k, along the planning order (so `t_p` ascends): at `kT + t_p` the command
//! subsystem p sent for step k − 1 is settled — on time (applied exactly at
//! `(k−1)T + t̄_p`), an *overrun* (arrived after it: applied from its arrival, the
//! previous control holding until then; logged against the allowance `t̄_p − t_p`) or
//! missing (not there by this measurement: the previous control holds for the whole
//! interval) — the interval is integrated, and the measurement of step k is published.
//! Step k − 1 is logged and refereed once every subsystem's interval is settled.
//!
//! Lockstep: virtual time, every command on time, each step waits for the commit —
//! the same numbers, in the same order, as `simulate_delayed_team` for the same seed.
//! Realtime: wall-clock period; step 0 (the initial centralized solve) is waited for
//! and the clock starts after it.

use dmpc_protocol::clock::us_between;
use dmpc_protocol::ports::{drain, notify, send, wait, Listen, Notif, Pub, Sub, WaitMode};
use dmpc_protocol::*;
use dmpc_runtime::{Common, Failure, Result};
use dmpc_scenario::team_scenario::{Clock, TeamLoaded, Timed};
use mpc::dmpc::referee;
use mpc::sets::SetSampler;
use nalgebra::DVector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::time::{Duration, Instant};
use tracing::{info, warn};

/// The plant's ports.
pub struct Io<'a> {
    pub meas: &'a [Pub<MeasurementMsg>],
    pub cmd: &'a Sub<CommandMsg>,
    pub commit: &'a Sub<CommitMsg>,
    pub control: &'a Sub<ControlMsg>,
    pub coord: &'a Notif,
    pub listener: &'a Listen,
    pub wakes: &'a [Notif],
}

/// A command for (step, subsystem) as it reached the plant.
#[derive(Clone)]
struct Arrival {
    step: u64,
    at_ns: u64,
    source: u32,
    u: DVector<f64>,
}

/// What the plant has heard from the team so far.
struct Inbox {
    arrivals: Vec<Vec<Arrival>>,
    /// Committed source per subsystem, by step.
    commits: Vec<(u64, Vec<u32>)>,
    stopping: bool,
}

impl Inbox {
    fn drain(&mut self, io: &Io) -> Result<()> {
        let np = self.arrivals.len();
        // in the reverse of the order they are sent (command, commit, control)
        drain(io.control, |m| self.stopping |= m.kind == CONTROL_SHUTDOWN)?;
        drain(io.commit, |m| {
            self.commits.push((m.step, m.source[..np].to_vec()));
        })?;
        drain(io.cmd, |m| {
            let q = m.subsystem as usize;
            if q < np {
                self.arrivals[q].push(Arrival {
                    step: m.step,
                    // the sender's CLOCK_MONOTONIC stamp: the coordinator judges the
                    // deadline by the same clock, so an accepted plan's command is on time
                    at_ns: m.sent_ns,
                    source: m.source,
                    u: DVector::from_column_slice(&m.u[..m.nu as usize]),
                });
            }
        })?;
        Ok(())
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
}

/// Sleeps until `until`, draining the inbox on wake-ups.
fn sleep_until(io: &Io, inbox: &mut Inbox, until: Instant) -> Result<()> {
    let mut ids = Vec::new();
    loop {
        let left = until.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return inbox.drain(io);
        }
        wait(io.listener, WaitMode::Event, left, &mut ids)?;
        inbox.drain(io)?;
    }
}

pub fn run(c: &Common, loaded: &TeamLoaded, timed: &Timed, io: &Io) -> Result<()> {
    let team = &timed.team;
    let tm = &team.timing;
    let np = team.spec.subsystems.len();
    let run = &loaded.run;
    let lockstep = run.clock == Clock::Lockstep;
    let mode = loaded.scenario.sim.disturbance;
    let samplers = |sets: Vec<&mpc::sets::ConvexSet>| {
        sets.into_iter()
            .map(|s| SetSampler::new(s, mode))
            .collect::<mpc::Result<Vec<_>>>()
    };
    let noises = samplers(team.subsystems.iter().map(|s| &s.noise).collect())?;
    let forces = samplers(team.subsystems.iter().map(|s| &s.force).collect())?;
    let mut rng = ChaCha8Rng::seed_from_u64(run.seed);
    let period = Duration::from_secs_f64(run.period_ms / 1e3);
    // model time → wall time within a step
    let wall = |t: f64| period.mul_f64(t / tm.period);
    let mut x = loaded.x0.clone();
    let mut u_prev: Vec<DVector<f64>> = team
        .spec
        .subsystems
        .iter()
        .map(|s| DVector::zeros(s.system.nu()))
        .collect();
    let mut w_prev: Vec<DVector<f64>> = Vec::new();
    let mut inbox = Inbox {
        arrivals: vec![Vec::new(); np],
        commits: Vec::new(),
        stopping: false,
    };
    let (mut violations, mut overruns, mut missed) = (0usize, 0usize, 0usize);
    // realtime: the wall instant of step 1's start (set when step 0 is committed)
    let mut t0 = Instant::now();
    let mut t0_ns = now_ns();
    // the wall instant (CLOCK_MONOTONIC ns) each subsystem's last measurement was sent
    let mut measured_ns = vec![0u64; np];
    let steps = run.steps as u64;
    for k in 0..=steps {
        // the numbers simulate_delayed_team draws for step k, in its order
        let ns: Vec<DVector<f64>> = noises.iter().map(|s| s.sample(&mut rng)).collect();
        let ws: Vec<DVector<f64>> = forces.iter().map(|s| s.sample(&mut rng)).collect();
        let start = t0 + period * (k.saturating_sub(1) as u32);
        let mut common = vec![DVector::zeros(0); np];
        let mut applied = vec![DVector::zeros(0); np];
        let mut lateness_ms = vec![0.0; np];
        let mut latency_us = vec![-1.0; np];
        let mut common_u = vec![DVector::zeros(0); np];
        // per subsystem: did the control of the interval just settled act all of it?
        let mut irregular = vec![false; np];
        let states = x.clone();
        for (pos, &p) in loaded.order.iter().enumerate() {
            let z = if k == 0 {
                team.initial_measurement(p, &x[p])?
            } else {
                if !lockstep {
                    sleep_until(io, &mut inbox, start + wall(tm.measure[p]))?;
                } else {
                    inbox.drain(io)?;
                }
                // settle p's command of step k − 1
                let apply_ns = measured_ns[p] + wall(team.allowance(p)).as_nanos() as u64;
                let window = tm.period - team.models[p].delay;
                let (u, late) = match inbox.take(p, k - 1) {
                    Some(a) => {
                        latency_us[p] = us_between(measured_ns[p], a.at_ns);
                        let late = if lockstep || k == 1 {
                            0.0
                        } else {
                            a.at_ns.saturating_sub(apply_ns) as f64 / 1e9 / period.as_secs_f64()
                                * tm.period
                        };
                        if late < window {
                            (a.u, late)
                        } else {
                            // only by timer jitter: it arrived as this measurement is due
                            missed += 1;
                            irregular[p] = true;
                            warn!(event = "command_missed", step = k - 1, subsystem = p);
                            (u_prev[p].clone(), 0.0)
                        }
                    }
                    None => {
                        missed += 1;
                        irregular[p] = true;
                        warn!(event = "command_missed", step = k - 1, subsystem = p);
                        (u_prev[p].clone(), 0.0)
                    }
                };
                if late > 0.0 {
                    overruns += 1;
                    irregular[p] = true;
                    lateness_ms[p] = late / tm.period * run.period_ms;
                    warn!(
                        event = "overrun",
                        step = k - 1,
                        subsystem = p,
                        late_ms = lateness_ms[p],
                        allowance_ms = team.allowance(p) / tm.period * run.period_ms,
                    );
                }
                let adv = team.advance(p, &x[p], &u_prev[p], &u, late, &w_prev[p])?;
                common[p] = adv.common;
                common_u[p] = adv.common_control;
                x[p] = adv.next;
                applied[p] = u.clone();
                u_prev[p] = u;
                adv.measured
            };
            if k == steps {
                continue;
            }
            let z = z + &ns[p];
            // the instant the sample stands for: its scheduled time in realtime (the
            // dynamics take it there; the send is a little later), else the send time
            let sent = if !lockstep && k > 0 {
                t0_ns + (period * (k - 1) as u32 + wall(tm.measure[p])).as_nanos() as u64
            } else {
                now_ns()
            };
            send(&io.meas[p], |m| {
                m.step = k;
                m.subsystem = p as u32;
                m.nx = z.len() as u32;
                m.x[..z.len()].copy_from_slice(z.as_slice());
                m.measured_ns = sent;
                let u = &u_prev[p];
                m.nu = u.len() as u32;
                m.u_in_force[..u.len()].copy_from_slice(u.as_slice());
                m.irregular = u32::from(irregular[p]);
            })?;
            measured_ns[p] = sent;
            if !lockstep && k > 0 {
                // the agent may already hold the token and wait for this
                notify(&io.wakes[p], EVENT_MEAS)?;
                if pos == 0 {
                    notify(io.coord, EVENT_PLANT_READY)?;
                }
            }
        }
        if k > 0 {
            let verdict = referee(team.design_spec(false), &common, &common_u);
            if verdict.violated {
                violations += 1;
                warn!(event = "violation", step = k - 1, margin = verdict.margin);
            }
            info!(
                event = "step",
                step = k - 1,
                margin = verdict.margin,
                violated = verdict.violated,
                states = ?states.iter().map(|x| x.as_slice().to_vec()).collect::<Vec<_>>(),
                controls = ?applied.iter().map(|u| u.as_slice().to_vec()).collect::<Vec<_>>(),
                latency_us = ?latency_us,
                late_ms = ?lateness_ms,
            );
        }
        w_prev = ws;
        if k == steps || inbox.stopping {
            info!(event = "shutdown", step = k);
            break;
        }
        if lockstep || k == 0 {
            notify(io.coord, EVENT_PLANT_READY)?;
            // wait for the commit of step k
            let mut ids = Vec::new();
            while inbox.committed(k).is_none() {
                wait(
                    io.listener,
                    WaitMode::Event,
                    Duration::from_millis(500),
                    &mut ids,
                )?;
                inbox.drain(io)?;
                if inbox.stopping && inbox.committed(k).is_none() {
                    info!(event = "shutdown", step = k);
                    return done(steps, violations, overruns, missed);
                }
                if !dmpc_runtime::watched_alive(c) {
                    return Err(Failure("the launcher is gone".into()));
                }
            }
            if k == 0 {
                t0 = Instant::now();
                t0_ns = now_ns();
                // step 0 is on time by definition: its measurements count as sent now
                measured_ns.fill(t0_ns);
            }
        }
        if !dmpc_runtime::watched_alive(c) {
            return Err(Failure("the launcher is gone".into()));
        }
    }
    done(steps, violations, overruns, missed)
}

fn done(steps: u64, violations: usize, overruns: usize, missed: usize) -> Result<()> {
    info!(
        event = "done",
        steps,
        violations,
        overruns,
        commands_missed = missed
    );
    Ok(())
}
