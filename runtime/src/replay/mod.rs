//! `dmpc replay`: an agent's subproblems rebuilt from its flight recording
//! ([`crate::recorder`]) and solved again, step by step in the order it solved them (so
//! the solver's warm starts are the agent's), each result compared with the plan the
//! agent published, bit for bit. [`machine`]: a whole process's machine run again on
//! its recorded inputs (`--record-inputs`).

pub mod machine;

use crate::recorder::{self, Continuation, PlanMsg, Record, Turn};
use crate::{agent_outcome, AgentArgs, Failure, Result, WithPlanners};
use clap::Parser;
use dmpc_scenario::run_file::RunSettings;
use mpc::team_kind::{Held, Others, Subproblem, TeamKind};
use nalgebra::DVector;
use serde::Serialize;
use std::collections::HashMap;
use std::path::Path;

/// What one solve said.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Outcome {
    /// `dmpc_protocol::STATUS_*` of the plan.
    pub status: u32,
    /// The candidate was applied (solver failure, time limit or a missed constraint).
    pub fallback: bool,
    /// The solver's status.
    pub solver: String,
    /// Why there was no plan, if there was none.
    pub reason: Option<String>,
}

/// One step replayed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Replayed {
    /// The step replayed.
    pub step: u64,
    /// `turn` (a subproblem solve) or `continuation` (flown without the coordinator).
    pub what: &'static str,
    /// The replayed plan equals the recorded one bit for bit (and so does its status).
    pub identical: bool,
    /// The largest difference over the plan message's numbers (NaN when their lengths
    /// differ, 0 when identical).
    pub max_abs_diff: f64,
    /// What the recorded solve said.
    pub recorded: Outcome,
    /// What the replayed solve said.
    pub replayed: Outcome,
    /// Not identical, and a time limit ended the recorded or the replayed solve: wall
    /// time is not reproducible (the replay runs on another clock), so such a step
    /// is reported, not counted as a failure of the replay.
    pub time_limited: bool,
}

impl Outcome {
    /// A time limit ended this solve (MILP: not proven optimal in time; QP: `MaxTime`).
    pub fn time_limited(&self) -> bool {
        time_limited(&self.solver)
    }
}

/// The solver's status `solver` says a time limit ended the solve.
pub(crate) fn time_limited(solver: &str) -> bool {
    solver.to_ascii_lowercase().contains("time")
}

/// The command line of an agent process, as its recording's `Start` frame holds it.
#[derive(Parser, Debug)]
struct AgentLine {
    #[command(flatten)]
    agent: AgentArgs,
}

/// The plans the coordinator took or made, by (subsystem, step, source): what tokens
/// name.
pub type Taken = HashMap<(u32, u64, u32), PlanMsg>;

/// The plans tokens can name, from run folder `out`: the coordinator's recording (what
/// it took and made), and where that lacks one (a coordinator killed before it wrote
/// the frames of its last step), the plan the agent itself sent.
pub fn named_plans(out: &Path) -> Result<Taken> {
    let mut taken = Taken::new();
    for q in 0.. {
        let file = recorder::path(out, &format!("agent-{q}"));
        if !file.is_file() {
            break;
        }
        for r in recorder::read(&file).map_err(Failure::RecordingUnreadable)? {
            let sent = match r {
                Record::Turn(t) => Some(t.sent),
                Record::Continued(c) => c.sent,
                _ => None,
            };
            if let Some(m) = sent {
                taken.insert((m.subsystem, m.step, m.source), m);
            }
        }
    }
    let coordinator = recorder::path(out, "coordinator");
    for r in recorder::read(&coordinator).map_err(Failure::RecordingUnreadable)? {
        if let Record::Plan(m) = r {
            taken.insert((m.subsystem, m.step, m.source), m);
        }
    }
    Ok(taken)
}

/// The recording `file` split into process lives: each one's command line (its
/// [`Record::Start`] frame) and its frames.
pub(crate) fn lives(file: &Path) -> Result<Vec<(Vec<String>, Vec<Record>)>> {
    let mut lives: Vec<(Vec<String>, Vec<Record>)> = Vec::new();
    for r in recorder::read(file).map_err(Failure::RecordingUnreadable)? {
        match r {
            Record::Start { args, .. } => lives.push((args, Vec::new())),
            other => match lives.last_mut() {
                Some(l) => l.1.push(other),
                None => {
                    return Err(Failure::Recording {
                        file: file.to_path_buf(),
                        why: crate::RecordingFault::NoStartFrame,
                    })
                }
            },
        }
    }
    Ok(lives)
}

/// Replays every step agent p recorded in run folder `out`, the plans its tokens named
/// taken from `taken` ([`named_plans`]).
pub fn replay_agent(out: &Path, p: usize, taken: &Taken) -> Result<Vec<Replayed>> {
    let file = recorder::path(out, &format!("agent-{p}"));
    // the plans this agent sent, by step (a token names our own by its step)
    let mut sent: HashMap<u64, PlanMsg> = HashMap::new();
    let mut done = Vec::new();
    // one segment per process life (a restarted agent starts afresh)
    let segments = lives(&file)?;
    for (args, records) in segments {
        let a = AgentLine::try_parse_from(&args)
            .map(|l| l.agent)
            .map_err(|e| Failure::Recording {
                file: file.to_path_buf(),
                why: crate::RecordingFault::CommandLine(e.to_string()),
            })?;
        if a.subsystem != p {
            return Err(Failure::Recording {
                file: file.to_path_buf(),
                why: crate::RecordingFault::OtherAgent {
                    recorded: a.subsystem,
                    wanted: p,
                },
            });
        }
        let team = crate::load(&a.common)?;
        done.extend(crate::with_planners(
            &team,
            Segment {
                p,
                records: &records,
                taken,
                sent: &mut sent,
            },
        )?);
    }
    Ok(done)
}

/// One process life of an agent, replayed over the kind the scenario describes.
struct Segment<'a> {
    p: usize,
    records: &'a [Record],
    taken: &'a Taken,
    sent: &'a mut HashMap<u64, PlanMsg>,
}

impl WithPlanners for Segment<'_> {
    type Out = Vec<Replayed>;
    fn run<K: TeamKind>(
        self,
        mut kind: K,
        run: &RunSettings,
        _: dmpc_protocol::Sizes,
    ) -> Result<Vec<Replayed>> {
        kind.set_deadline(crate::agent_deadline_s(&kind.timing(), run, self.p));
        replay_life(kind, self.p, self.records, self.taken, self.sent)
    }
}

/// Replays one process life of agent p (its `records`, in the order it made them, with
/// a fresh planner: the solver's warm starts are the agent's), the plans its tokens
/// named taken from `taken`, its own earlier plans from `sent` (which this life's add
/// to). A solve the simulator made fail ([`crate::machine::Input::SolverFails`]) is
/// not replayed.
pub fn replay_life<K: TeamKind>(
    mut kind: K,
    p: usize,
    records: &[Record],
    taken: &Taken,
    sent: &mut HashMap<u64, PlanMsg>,
) -> Result<Vec<Replayed>> {
    let mut planner = kind.planner(p)?;
    let mut out = Vec::new();
    for r in records {
        let step = match r {
            Record::Turn(t) => t.step,
            Record::Continued(c) => c.step,
            _ => continue,
        };
        let changes = kind.sync_to(step as usize)?;
        if changes.reordered {
            planner = kind.planner(p)?;
        }
        let moved = changes.moved.contains(&p);
        match r {
            // a solve the simulator made fail: the agent did not solve, nor does the
            // replay (its solver's warm start stays the agent's)
            Record::Turn(t) if t.detail.solver == crate::machine::agent::INJECTED_FAILURE => {
                sent.insert(t.step, t.sent.clone());
            }
            Record::Turn(t) => {
                let own = match &t.own {
                    Some(m) => m,
                    None => sent.get(&t.use_step[p]).ok_or_else(|| {
                        Failure::NotRecorded(crate::NotRecorded::Sent {
                            step: t.step,
                            subsystem: p,
                            sent_at: t.use_step[p],
                        })
                    })?,
                };
                let own = held(&kind, p, own)?;
                let named = |q: usize| {
                    let key = (q as u32, t.use_step[q], t.use_source[q]);
                    taken.get(&key).ok_or_else(|| {
                        Failure::NotRecorded(crate::NotRecorded::Taken {
                            step: t.step,
                            subsystem: key.0,
                            made_at: key.1,
                            source_id: key.2,
                        })
                    })
                };
                let others = t
                    .order
                    .iter()
                    .filter(|&&q| q != p)
                    .map(|&q| named(q))
                    .collect::<Result<Vec<&PlanMsg>>>()?;
                out.push(turn(&kind, &mut planner, p, t, own, &others, moved)?);
                sent.insert(t.step, t.sent.clone());
            }
            Record::Continued(c) => {
                out.push(continuation(&kind, p, c, moved)?);
                if let Some(m) = &c.sent {
                    sent.insert(c.step, m.clone());
                }
            }
            _ => {}
        }
    }
    Ok(out)
}

fn held<K: TeamKind>(kind: &K, p: usize, m: &PlanMsg) -> Result<Held<K::Plan>> {
    let v = m.view().ok_or_else(|| Failure::InconsistentPlan {
        which: "a recorded plan of subsystem",
        subsystem: p,
    })?;
    Ok(Held {
        plan: kind.decode(p, &v)?,
        from: DVector::from_column_slice(v.from),
    })
}

/// Compares two plan messages: identical bit for bit, else the largest difference.
fn compare(a: &PlanMsg, b: &PlanMsg) -> (bool, f64) {
    let same_header = PlanMsg {
        payload: Vec::new(),
        ..a.clone()
    } == PlanMsg {
        payload: Vec::new(),
        ..b.clone()
    };
    if a.payload.len() != b.payload.len() {
        return (false, f64::NAN);
    }
    let bits = a
        .payload
        .iter()
        .zip(&b.payload)
        .all(|(x, y)| x.to_bits() == y.to_bits());
    let diff = a
        .payload
        .iter()
        .zip(&b.payload)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    (
        same_header && bits && a.cost.to_bits() == b.cost.to_bits(),
        diff,
    )
}

fn turn<K: TeamKind>(
    kind: &K,
    planner: &mut K::Planner,
    p: usize,
    t: &Turn,
    own: Held<K::Plan>,
    named: &[&PlanMsg],
    moved: bool,
) -> Result<Replayed> {
    let np = kind.size();
    let mut shared: Vec<Option<K::Shared>> = (0..np).map(|_| None).collect();
    for m in named {
        let q = m.subsystem as usize;
        if q >= np {
            return Err(Failure::NotRecorded(crate::NotRecorded::Subsystem(q)));
        }
        let v = m.view().ok_or_else(|| Failure::InconsistentPlan {
            which: "a recorded plan of subsystem",
            subsystem: q,
        })?;
        shared[q] = Some(kind.decode_shared(q, &v)?);
    }
    let plans: Vec<Option<&K::Shared>> = shared.iter().map(Option::as_ref).collect();
    let others = Others {
        order: &t.order,
        position: t.position,
        plans: &plans,
    };
    let z = DVector::from_column_slice(&t.z);
    let u = DVector::from_column_slice(&t.u_in_force);
    let x = kind.estimate(p, &z, &u);
    let solved = planner.solve(kind, &x, &others, (!moved).then_some(&own))?;
    let (fallback, detail) = (solved.fallback, solved.detail);
    let (status, held) = agent_outcome(solved.plan, fallback, &x, own);
    let again = PlanMsg::of_plan(
        kind,
        p,
        (t.step, t.sent.source, status),
        &held.plan,
        &held.from,
    );
    let (identical, max_abs_diff) = compare(&again, &t.sent);
    let recorded = Outcome {
        status: t.sent.status,
        fallback: t.fallback,
        solver: t.detail.solver.clone(),
        reason: t.detail.reason.clone(),
    };
    let replayed = Outcome {
        status,
        fallback,
        solver: detail.solver,
        reason: detail.reason,
    };
    Ok(Replayed {
        step: t.step,
        what: "turn",
        identical,
        max_abs_diff,
        time_limited: !identical && (recorded.time_limited() || replayed.time_limited()),
        recorded,
        replayed,
    })
}

fn continuation<K: TeamKind>(
    kind: &K,
    p: usize,
    c: &Continuation,
    moved: bool,
) -> Result<Replayed> {
    let z = DVector::from_column_slice(&c.z);
    let u = DVector::from_column_slice(&c.u_in_force);
    let x = kind.estimate(p, &z, &u);
    let standing = match &c.standing {
        Some(m) if !moved => Some(held(kind, p, m)?),
        _ => None,
    };
    let cont = match &standing {
        Some(h) => kind.continuation(p, &x, h)?,
        None => None,
    };
    let again = cont.map(|plan| {
        PlanMsg::of_plan(
            kind,
            p,
            (
                c.step,
                dmpc_protocol::SOURCE_AGENT,
                dmpc_protocol::STATUS_CONTINUATION,
            ),
            &plan,
            &x,
        )
    });
    let (identical, max_abs_diff) = match (&again, &c.sent) {
        (Some(a), Some(b)) => compare(a, b),
        (None, None) => (true, 0.0),
        _ => (false, f64::NAN),
    };
    let outcome = |m: &Option<PlanMsg>| Outcome {
        status: m
            .as_ref()
            .map_or(dmpc_protocol::STATUS_INFEASIBLE, |m| m.status),
        fallback: true,
        solver: "candidate continuation".into(),
        reason: m.is_none().then(|| "no candidate to continue".to_string()),
    };
    Ok(Replayed {
        step: c.step,
        what: "continuation",
        identical,
        max_abs_diff,
        recorded: outcome(&c.sent),
        replayed: outcome(&again),
        time_limited: false,
    })
}
