//! Random fault schedules, the invariants every schedule must keep, and the shrinking
//! of a failing schedule to a minimal one (`dmpc chaos`).
//!
//! The invariants: the run ends (the plant finishes every step, or the mission, within
//! the simulator's bound of virtual time: no deadlock, no livelock) with no process
//! failing; the referee finds no true-constraint violation (Theorem 4.1: the protocol's
//! faults keep its assumptions — every disturbance in W — so robust feasibility must
//! hold); a run in which no fault touched a plan (no stand-in, continuation, skipped
//! turn or resume) equals the fault-free run bit for bit (`state_digest`); with
//! [`SimConfig::replay`], every plan an agent sent equals a replay of its subproblem
//! from what its flight recorder was given; and the referee finds a disturbance outside
//! W only where a fault put it there.
//!
//! One fault breaks the theorem's assumption on purpose ([`Action::DisturbanceBeyondW`]).
//! A run in which a draw left W says so ([`Outcome::broken_assumption`]): its violations
//! and infeasible subproblems are what the theorem does not cover, reported and counted
//! apart ([`ChaosSummary::assumption_broken`]), not failures; it must still end, and
//! every other invariant holds.

use super::{simulate, Action, Fault, Outcome, Schedule, SimConfig, Who, DISTURBANCE_BEYOND_W};
use dmpc_scenario::run_file::RunSettings;
use mpc::team_kind::{TeamKind, TrueTeam};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;

/// The most faults one drawn schedule holds.
pub const MAX_FAULTS: usize = 3;

/// One drawn fault in this many breaks Theorem 4.1's assumption
/// ([`Action::DisturbanceBeyondW`]).
pub const BEYOND_W_ONE_IN: u32 = 25;

/// What is wrong with a run, one sentence per broken invariant (empty: it passed).
pub fn check(outcome: &Outcome, baseline: &Outcome, run: &RunSettings) -> Vec<String> {
    let mut problems = Vec::new();
    // a disturbance outside W: only where a fault put it (else the referee's check, or
    // the plant's sampler, is wrong), and then the theorem promises nothing
    // the first step the theorem no longer covers: the one whose disturbance left W
    // (with Algorithm 4.2's offsets it acts before the step's later measurements, so
    // from that step on); before it, every invariant
    let outside = outcome.disturbances_outside_w();
    if outside > 0 && !outcome.faults.iter().any(|f| f == DISTURBANCE_BEYOND_W) {
        problems.push(format!(
            "the plant drew {outside} disturbance(s) outside W, and no fault scaled them"
        ));
    }
    let broken_from = if outside > 0 {
        outcome.first_outside_w()
    } else {
        None
    };
    let uncovered = |step: u64| broken_from.is_some_and(|b| step >= b);
    let infeasible_uncovered = outcome.infeasible_at.is_some_and(|(k, _)| uncovered(k));
    for (i, (who, reason)) in outcome.failures.iter().enumerate() {
        if infeasible_uncovered && outcome.infeasible_failures.contains(&i) {
            continue; // a subproblem without a feasible plan after W was left
        }
        problems.push(format!("{who} failed: {reason}"));
    }
    if let Some(h) = &outcome.hung {
        problems.push(format!("hung: {h}"));
    }
    // every plan an agent sent equals a replay of its subproblem (SimConfig::replay)
    problems.extend(outcome.replay_mismatches.iter().cloned());
    match &outcome.plant {
        None => problems.push("the plant never finished".into()),
        Some(d) => {
            // the violations of steps the theorem covers
            let violated = outcome
                .violated_steps
                .iter()
                .filter(|&&k| !uncovered(k))
                .count();
            if violated > 0 {
                problems.push(format!(
                    "{violated} step(s) with a true constraint violated"
                ));
            }
            // the mission may end before the run's steps: every vehicle arrived (the
            // coordinator says so to the plant with its shutdown)
            let arrived = d.all_arrived || d.summary.mission_over;
            if !arrived && d.steps < run.steps as u64 && !infeasible_uncovered {
                problems.push(format!(
                    "the plant ended after {} of {} steps",
                    d.steps, run.steps
                ));
            }
            if outcome.untouched() && problems.is_empty() {
                if let Some(k) = first_difference(outcome, baseline) {
                    problems.push(format!(
                        "no fault touched a plan, but step {k} differs from the fault-free run's"
                    ));
                } else if let Some(b) = &baseline.plant {
                    // (a run whose end came another way — a lost coordinator at the
                    // mission's end — may referee one step more or less)
                    if b.steps == d.steps && b.state_digest != d.state_digest {
                        problems.push(format!(
                            "no fault touched a plan, but the state digest {} differs from the fault-free {}",
                            d.state_digest, b.state_digest
                        ));
                    }
                }
            }
        }
    }
    problems
}

/// The first refereed step whose true states or controls differ between two runs
/// (bit for bit), over the steps both ran.
pub fn first_difference(a: &Outcome, b: &Outcome) -> Option<usize> {
    (0..a.states.len().min(b.states.len()))
        .find(|&k| a.states[k] != b.states[k] || a.controls[k] != b.controls[k])
}

/// A duration drawn log-uniformly from `lo..hi` ms: faults from a fraction of a step to
/// many coordinator timeouts are all likely.
fn log_uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    (lo.ln() + rng.gen::<f64>() * (hi.ln() - lo.ln())).exp()
}

/// A random schedule of 1 to [`MAX_FAULTS`] faults for a team of `np` over `run`,
/// at steps within `length` (the fault-free run's: a mission may end before
/// `run.steps`).
/// Kept out: killing the plant (it is the world: its state is the physics, so a run
/// cannot outlive it) and faults at step 0 (before Algorithm 4.1's initial plans there
/// is nothing to fly on, and the run says so by design). One fault in
/// [`BEYOND_W_ONE_IN`] drives the disturbance beyond W (×1.02 to ×3, 1 to 10 steps):
/// rare, as a schedule with one is not checked against robust feasibility.
/// With the agents on several hosts (`hosts`, [`Schedule::hosts`]), partitions and
/// delays of a host's link are drawn too.
pub fn random_schedule(
    rng: &mut ChaCha8Rng,
    np: usize,
    run: &RunSettings,
    length: u64,
    hosts: &[u32],
) -> Schedule {
    let count = hosts.iter().copied().max().map_or(1, |h| h + 1);
    let steps = length.max(3);
    let timeout = run.coordinator_timeout(np).as_secs_f64() * 1e3;
    let deadline = run.deadline_ms;
    let n = rng.gen_range(1..=MAX_FAULTS);
    let faults = (0..n)
        .map(|_| {
            let step = rng.gen_range(1..steps - 1);
            let after_ms = log_uniform(rng, 0.001, 5.0);
            let agent = Who::Agent(rng.gen_range(0..np));
            let types = if count > 1 { 9 } else { 7 };
            if rng.gen_range(0..BEYOND_W_ONE_IN) == 0 {
                return Fault {
                    step,
                    after_ms,
                    action: Action::DisturbanceBeyondW {
                        scale: log_uniform(rng, 1.02, 3.0),
                        steps: rng.gen_range(1..=10),
                    },
                };
            }
            let action = match rng.gen_range(0..types) {
                0 | 1 => Action::Kill {
                    who: agent,
                    restart_ms: Some(log_uniform(rng, 1.0, 600.0)),
                },
                2 => Action::Pause {
                    who: agent,
                    for_ms: log_uniform(rng, 0.05, 3.0 * deadline),
                },
                3 => Action::Kill {
                    who: Who::Coordinator,
                    restart_ms: Some(log_uniform(rng, 1.0, 2.0 * timeout)),
                },
                4 => Action::Pause {
                    who: Who::Coordinator,
                    for_ms: log_uniform(rng, 0.05, 2.0 * timeout),
                },
                5 => Action::SolverFails {
                    subsystem: rng.gen_range(0..np),
                    steps: rng.gen_range(1..=5),
                },
                7 => Action::Partition {
                    host: rng.gen_range(0..count),
                    for_ms: log_uniform(rng, 0.05, 3.0 * timeout),
                },
                8 => Action::LinkDelay {
                    host: rng.gen_range(0..count),
                    extra_ms: log_uniform(rng, 0.1, 2.0 * deadline),
                    for_ms: log_uniform(rng, 0.05, 3.0 * timeout),
                },
                _ => Action::Late {
                    subsystem: rng.gen_range(0..np),
                    steps: rng.gen_range(1..=5),
                    factor: rng.gen_range(1.2..2.0),
                },
            };
            Fault {
                step,
                after_ms,
                action,
            }
        })
        .collect();
    Schedule {
        seed: rng.gen(),
        faults,
        hosts: hosts.to_vec(),
    }
}

/// The smallest schedule (fewest faults) found by removing faults one at a time from
/// `schedule` while the run still breaks an invariant.
pub fn shrink<K: TeamKind, T: TrueTeam>(
    kind: &K,
    world: &T,
    run: &RunSettings,
    cfg: &SimConfig,
    baseline: &Outcome,
    schedule: &Schedule,
) -> Schedule {
    let mut best = schedule.clone();
    loop {
        let smaller = (0..best.faults.len()).find_map(|i| {
            let mut s = best.clone();
            s.faults.remove(i);
            let o = simulate(kind, world, run, cfg, &s);
            (!check(&o, baseline, run).is_empty()).then_some(s)
        });
        match smaller {
            Some(s) => best = s,
            None => return best,
        }
    }
}

/// A schedule that broke an invariant, shrunk, with what it broke.
#[derive(Debug, Clone, Serialize)]
pub struct Failing {
    /// The shrunk schedule.
    pub schedule: Schedule,
    /// The invariants its run broke, one sentence each.
    pub problems: Vec<String>,
}

/// What `dmpc chaos` reports (its `--json` keys).
#[derive(Debug, Clone, Serialize)]
pub struct ChaosSummary {
    /// Schedules run.
    pub schedules: usize,
    /// Schedules that broke an invariant.
    pub failures: usize,
    /// Faults injected, by type.
    pub faults: BTreeMap<String, usize>,
    /// Steps the plant simulated, over every schedule.
    pub steps: u64,
    /// What the protocol did about the faults, summed.
    pub stand_ins: usize,
    /// Candidate continuations flown without the coordinator, summed.
    pub continuations: usize,
    /// Restarted agents that rejoined, summed.
    pub rejoins: usize,
    /// Runs a coordinator took over, summed.
    pub resumes: usize,
    /// Agent solves and continuations replayed and found identical (with
    /// [`SimConfig::replay`]; 0 without).
    pub replayed: usize,
    /// Schedules whose plant drew a disturbance outside W ([`Action::DisturbanceBeyondW`]):
    /// Theorem 4.1's assumption broken on purpose, so not checked against robust
    /// feasibility; and of those, the ones with a true violation and the ones with an
    /// infeasible subproblem (what the theorem does not cover, seen happening).
    pub assumption_broken: usize,
    /// Of those, the schedules with a true constraint violated.
    pub broken_with_violations: usize,
    /// Of those, the schedules with an infeasible subproblem.
    pub broken_with_infeasible: usize,
    /// Virtual time simulated, s.
    pub virtual_s: f64,
    /// The failing schedules, shrunk (at most [`MAX_REPORTED`]).
    pub failing: Vec<Failing>,
}

/// Failing schedules shrunk and reported in full.
pub const MAX_REPORTED: usize = 5;

/// Runs `n` schedules drawn from `seed` (schedule i from the seed's i-th draw, so any
/// one is reproducible on its own), in parallel over the machine's cores; checks each
/// and shrinks the failing ones.
pub fn chaos<K: TeamKind, T: TrueTeam>(
    kind: &K,
    world: &T,
    run: &RunSettings,
    cfg: &SimConfig,
    n: usize,
    seed: u64,
    hosts: &[u32],
) -> ChaosSummary {
    let np = kind.size();
    let fault_free = Schedule {
        hosts: hosts.to_vec(),
        ..Schedule::default()
    };
    let baseline = simulate(kind, world, run, cfg, &fault_free);
    let length = baseline
        .plant
        .as_ref()
        .map_or(run.steps as u64, |d| d.steps);
    let schedules: Vec<Schedule> = (0..n)
        .map(|i| draw(seed, i as u64, np, run, length, hosts))
        .collect();
    let results: Vec<(Outcome, Vec<String>)> = schedules
        .par_iter()
        .map(|s| {
            let o = simulate(kind, world, run, cfg, s);
            let problems = check(&o, &baseline, run);
            (o, problems)
        })
        .collect();
    let mut summary = ChaosSummary {
        schedules: n,
        failures: 0,
        faults: BTreeMap::new(),
        steps: 0,
        stand_ins: 0,
        continuations: 0,
        rejoins: 0,
        resumes: 0,
        replayed: 0,
        assumption_broken: 0,
        broken_with_violations: 0,
        broken_with_infeasible: 0,
        virtual_s: 0.0,
        failing: Vec::new(),
    };
    let mut failed = Vec::new();
    for (s, (o, problems)) in schedules.iter().zip(&results) {
        for f in &o.faults {
            *summary.faults.entry(f.clone()).or_default() += 1;
        }
        summary.steps += o.plant.as_ref().map_or(0, |d| d.steps);
        summary.stand_ins += o.stand_ins;
        summary.continuations += o.continuations;
        summary.rejoins += o.rejoins;
        summary.resumes += o.resumes;
        summary.replayed += o.replayed - o.replay_mismatches.len().min(o.replayed);
        summary.virtual_s += o.virtual_s;
        if o.broken_assumption().is_some() {
            summary.assumption_broken += 1;
            summary.broken_with_violations += usize::from(o.violations > 0);
            summary.broken_with_infeasible += usize::from(o.infeasible_at.is_some());
        }
        if !problems.is_empty() {
            summary.failures += 1;
            failed.push(s.clone());
        }
    }
    summary.failing = failed
        .iter()
        .take(MAX_REPORTED)
        .map(|s| {
            let schedule = shrink(kind, world, run, cfg, &baseline, s);
            let o = simulate(kind, world, run, cfg, &schedule);
            Failing {
                problems: check(&o, &baseline, run),
                schedule,
            }
        })
        .collect();
    summary
}

/// Schedule `i` of the stream `seed` ([`random_schedule`]).
pub fn draw(
    seed: u64,
    i: u64,
    np: usize,
    run: &RunSettings,
    length: u64,
    hosts: &[u32],
) -> Schedule {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(i);
    random_schedule(&mut rng, np, run, length, hosts)
}

/// A schedule as a file: the one `dmpc chaos` writes for a failing schedule and reads
/// back with `--schedule`, and the regression files under `tests/chaos/`.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct ScheduleFile {
    /// The scenario it was found on (a file name under `deploy/scenarios/`, or a path).
    pub scenario: String,
    /// What it broke (and, for a regression, what was fixed).
    #[serde(default)]
    pub found: String,
    /// Run settings it was found with besides the scenario's: the number of steps.
    #[serde(default)]
    pub steps: Option<usize>,
    /// The schedule.
    pub schedule: Schedule,
}

impl ScheduleFile {
    /// Reads a schedule file: a [`ScheduleFile`], or a bare [`Schedule`] (its scenario
    /// then comes from the command line).
    pub fn parse(text: &str) -> Result<Self, String> {
        if let Ok(f) = serde_json::from_str::<ScheduleFile>(text) {
            return Ok(f);
        }
        serde_json::from_str::<Schedule>(text)
            .map(|schedule| ScheduleFile {
                scenario: String::new(),
                found: String::new(),
                steps: None,
                schedule,
            })
            .map_err(|e| format!("neither a schedule file nor a schedule: {e}"))
    }
}
