//! The runtime's log: one typed event per JSON line, written by the processes and read
//! back by `dmpc report` and the tests with the same type. Numbers and arrays are JSON
//! numbers and arrays; a non-finite number is written as `null` and read back as NaN.
//!
//! Each process writes `<out>/<name>.jsonl` straight to the file (no buffer, one `write`
//! per line, append mode), so a killed process loses nothing and a restarted one
//! appends to the log of its earlier life.

use mpc::team_kind::{SolveDetail, TrueSummary};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use std::io::Write;
use std::path::Path;
use std::sync::Mutex;

/// Which process wrote an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// The plant (`dmpc-plant`).
    Plant,
    /// The coordinator (`dmpc-coordinator`).
    Coordinator,
    /// An agent (`dmpc-agent`).
    Agent,
}

/// `f64` fields that may be non-finite: `null` in JSON, NaN when read.
pub mod maybe {
    /// Writes `v`, or `null` when it is not finite (as the kinds' reports do).
    pub use mpc::team_kind::report::infinite_as_null::serialize;
    use serde::{Deserialize, Deserializer};
    /// Reads a number, or NaN for `null`.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

fn nan() -> f64 {
    f64::NAN
}

/// One agent's turn as the coordinator saw it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hop {
    /// The step of the turn.
    pub step: u64,
    /// The agent's subsystem.
    pub subsystem: usize,
    /// Its position in the step's order.
    pub position: usize,
    /// The coordinator's candidate replaced the agent's plan (late or dead agent).
    pub stand_in: bool,
    /// The stand-in replaced a dead agent (not a late one).
    pub dead: bool,
    /// `dmpc_protocol::STATUS_*` of the plan that counts.
    pub status: u32,
    /// The plan that counts is a candidate: the agent's fallback, or a stand-in.
    pub fallback: bool,
    /// Token sent → agent awake; plan of the previous agent published → agent awake;
    /// plan published → coordinator has it; the agent's solve (µs). NaN for stand-ins.
    #[serde(with = "maybe")]
    pub hop_us: f64,
    /// The previous plan published (or the turn begun) → agent awake, µs.
    #[serde(with = "maybe")]
    pub handoff_us: f64,
    /// Plan published → the coordinator has it, µs.
    #[serde(with = "maybe")]
    pub reply_us: f64,
    /// The agent's solve, µs (NaN for stand-ins).
    #[serde(with = "maybe")]
    pub solve_us: f64,
    /// The host whose clock stamped the plan (the agent's, or ours for a stand-in).
    /// From an agent on another host the three latencies above are NaN (its clock is
    /// not ours); the round trip token sent → plan received (our clock) and the agent's
    /// busy time woke → published (its clock) stand for them: one way ≈ (round trip −
    /// busy) / 2.
    #[serde(default)]
    pub host: u32,
    /// Token sent → plan received, µs on the coordinator's clock (NaN for stand-ins).
    #[serde(with = "maybe", default = "nan")]
    pub round_trip_us: f64,
    /// Agent woke → plan published, µs on the agent's clock (NaN for stand-ins).
    #[serde(with = "maybe", default = "nan")]
    pub busy_us: f64,
    /// Variable-horizon plans: the arrival N(k).
    pub arrival: Option<usize>,
}

/// One agent's subproblem, as the agent saw it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Planned {
    /// The step planned.
    pub step: u64,
    /// The agent's subsystem.
    pub subsystem: usize,
    /// The subproblem's solve, µs.
    #[serde(with = "maybe")]
    pub solve_us: f64,
    /// Token sent → agent awake, µs (NaN when the coordinator is on another host).
    #[serde(with = "maybe")]
    pub token_hop_us: f64,
    /// Agent woke → plan published, µs (set by the driver; NaN in the simulator).
    #[serde(with = "maybe")]
    pub busy_us: f64,
    /// Agent woke → its messages taken, µs (set by the driver; NaN in the simulator).
    #[serde(with = "maybe")]
    pub drain_us: f64,
    /// `dmpc_protocol::STATUS_*` of the plan sent.
    pub status: u32,
    /// The agent applied its candidate.
    pub fallback: bool,
    /// What the solver said.
    pub detail: SolveDetail,
    /// `‖x̂(k) − A x̂(k−1) − B u(k−1)‖∞` of the estimates (Algorithm 4.2), NaN if none.
    #[serde(with = "maybe")]
    pub prediction_error: f64,
    /// The prediction error itself, `x̂(k) − A x̂(k−1) − B u(k−1)` (empty if none): what
    /// W must cover.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub prediction_residual: Vec<f64>,
}

/// One refereed step of the true team.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Refereed {
    /// The step refereed.
    pub step: u64,
    /// The referee's margin ([`mpc::team_kind::Refereed::margin`]; NaN if none).
    #[serde(with = "maybe")]
    pub margin: f64,
    /// A true constraint was violated this step.
    pub violated: bool,
    /// The true states the step started from and the controls applied.
    pub states: Vec<Vec<f64>>,
    /// The controls applied over the step, per subsystem.
    pub controls: Vec<Vec<f64>>,
    /// Measurement → command arrival, µs (−1: no command).
    pub latency_us: Vec<f64>,
    /// How late each command acted after its application instant, ms.
    pub late_ms: Vec<f64>,
    /// What the kind's referee adds ([`mpc::team_kind::KindReport::Step`]), as its JSON
    /// object: the runtime carries it without knowing its fields.
    #[serde(flatten)]
    pub kind: Map<String, Value>,
}

/// The plant's totals.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantDone {
    /// Steps refereed.
    pub steps: u64,
    /// Steps with a true constraint violated.
    pub violations: usize,
    /// Commands that acted after their application instant ([`Event::Overrun`]).
    pub overruns: usize,
    /// Commands that did not come by the next measurement ([`Event::CommandMissed`]).
    pub commands_missed: usize,
    /// FNV-1a of every true state and command in step order (bit patterns).
    pub state_digest: String,
    /// The run ended because every vehicle arrived (the mission is over).
    pub all_arrived: bool,
    /// Every kind's totals, and the kind's own ([`mpc::team_kind::KindReport::Summary`])
    /// as its JSON object.
    pub summary: TrueSummary<Map<String, Value>>,
}

/// `value` as the JSON object the logs carry of a kind's report. A kind's
/// [`mpc::team_kind::KindReport`] types are structs, so this is an object; anything
/// else (a kind whose report is not one) is kept under the key `value`.
pub fn kind_object<T: Serialize>(value: &T) -> Map<String, Value> {
    match serde_json::to_value(value) {
        Ok(Value::Object(m)) => m,
        Ok(other) => Map::from_iter([("value".to_string(), other)]),
        Err(e) => Map::from_iter([("unserializable".to_string(), Value::String(e.to_string()))]),
    }
}

/// Every event the runtime logs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    /// A process is up (its kind, clock and seed).
    Ready {
        /// The process's role.
        role: Role,
        /// An agent's subsystem (`None` for the plant and the coordinator).
        subsystem: Option<usize>,
        /// Its pid.
        pid: u32,
        /// The team kind's name (empty for the plant).
        kind: String,
        /// `lockstep` or `realtime`.
        clock: String,
        /// The seed of the disturbance stream.
        seed: u64,
        /// The number of subsystems in the team.
        subsystems: usize,
    },
    /// The coordinator has every process connected.
    Connected {
        /// The number of agents.
        agents: usize,
        /// How long connecting took, ms (from the coordinator's first poll).
        startup_ms: f64,
    },
    /// Algorithm 4.1 step 1, solved by the coordinator.
    Initial {
        /// The initial solve, µs (NaN in the simulator).
        solve_us: f64,
        /// MILP: the number of binaries of the initial problem.
        binaries: Option<usize>,
    },
    /// The planning order changed at this step.
    Reorder {
        /// The step the new order plans from.
        step: u64,
        /// The new order of the subsystems.
        order: Vec<usize>,
    },
    /// Subsystems' goals moved at this step.
    GoalChange {
        /// The step the new goals hold from.
        step: u64,
        /// The subsystems whose goal moved.
        subsystems: Vec<usize>,
    },
    /// A restarted agent said hello: it gets tokens again.
    Rejoined {
        /// The step it rejoined at.
        step: u64,
        /// Its subsystem.
        subsystem: usize,
        /// The restarted agent's pid.
        pid: u32,
    },
    /// The coordinator stood in for an agent whose process is gone.
    AgentDead {
        /// The step of the turn.
        step: u64,
        /// The dead agent's subsystem.
        subsystem: usize,
    },
    /// An agent alive but past its deadline: the coordinator stood in for it.
    DeadlineMissed {
        /// The step of the turn.
        step: u64,
        /// The late agent's subsystem.
        subsystem: usize,
    },
    /// One agent's turn as the coordinator saw it.
    Hop(Hop),
    /// A step of the team as the coordinator ran it.
    Step {
        /// The step run.
        step: u64,
        /// The step's first turn → its commit, µs.
        wall_us: f64,
        /// The number of subsystems in the step's order.
        scheduled: usize,
        /// The subsystems whose agent was dead.
        dead: Vec<usize>,
        /// A subproblem had no feasible plan: the run stops.
        infeasible: bool,
    },
    /// The coordinator's end: every step run, or every UAV arrived.
    Done {
        /// The steps run.
        steps: u64,
        /// Every UAV arrived (the mission is over) before the last step.
        all_arrived: bool,
    },
    /// One agent's subproblem, as the agent saw it.
    Planned(Planned),
    /// An agent could not take its turn (the coordinator stands in).
    Skip {
        /// The step of the turn.
        step: u64,
        /// The agent's subsystem.
        subsystem: usize,
        /// Why it could not.
        reason: String,
    },
    /// The process stops as it was asked to (a shutdown, or the run's end).
    Shutdown {
        /// The plant: the steps it ran; an agent: the last step it planned (`None`: none).
        step: Option<u64>,
    },
    /// One refereed step of the true team.
    Refereed(Refereed),
    /// The referee found a true constraint violated.
    Violation {
        /// The step refereed.
        step: u64,
        /// The referee's margin (NaN if none).
        #[serde(with = "maybe")]
        margin: f64,
    },
    /// A command acted after its application instant (`[run.timing]`, realtime).
    Overrun {
        /// The step.
        step: u64,
        /// The subsystem commanded.
        subsystem: usize,
        /// How late the command acted, ms of wall time.
        late_ms: f64,
        /// The subsystem's computation allowance `t̄_p − t_p`, ms of wall time.
        allowance_ms: f64,
    },
    /// The plant: the coordinator is lost (its pid is gone, or no commit came within
    /// the coordinator timeout); the agents fly their candidate continuations.
    CoordinatorLost {
        /// The step at which it was lost.
        step: u64,
        /// Why it was taken for lost.
        reason: String,
    },
    /// A host's link (`dmpc-link`) reaches every other host of the team, after
    /// `startup_ms`.
    Linked {
        /// The host whose link this is.
        host: String,
        /// The other hosts it reaches.
        peers: Vec<String>,
        /// The link's start → every other host reached, ms.
        startup_ms: f64,
    },
    /// A host's link lost another host (its link process, its machine or the network
    /// between them is gone): its agents are stood in for until it is back.
    LinkLost {
        /// The host whose link noticed.
        host: String,
        /// The host lost.
        peer: String,
    },
    /// A lost host is reachable again; its agents rejoin.
    LinkBack {
        /// The host whose link noticed.
        host: String,
        /// The host back.
        peer: String,
    },
    /// A host's link failed to move `failed` bridges' samples (iceoryx2-link's count
    /// since the last such event; each failure dropped what that bridge was moving);
    /// `ended`: after the run ended.
    LinkFaults {
        /// The host whose link this is.
        host: String,
        /// Bridges that failed since the last such event.
        failed: usize,
        /// The failures came after the run ended.
        ended: bool,
    },
    /// Another host's link went after the run ended (the coordinator's shutdown, or
    /// the last step measured with no coordinator): it finished, it was not lost.
    LinkEnded {
        /// The host whose link noticed.
        host: String,
        /// The host whose link went.
        peer: String,
    },
    /// The plant: a coordinator (pid) sequences the run again from this step.
    CoordinatorResumed {
        /// The first step the coordinator sequences again.
        step: u64,
        /// The coordinator's pid.
        pid: u32,
    },
    /// The coordinator: it took the run over at this step from the agents' standing
    /// plans (a restart, or back from a pause the team flew through).
    Resumed {
        /// The first step it sequences.
        step: u64,
        /// Per subsystem: the step its standing plan was made at.
        plans: Vec<Option<u64>>,
    },
    /// An agent flew its candidate continuation (4.39) without the coordinator.
    Continued {
        /// The step flown.
        step: u64,
        /// The agent's subsystem.
        subsystem: usize,
        /// No continuation (e.g. a UAV whose plan had arrived): nothing sent.
        none: bool,
    },
    /// No command by the next measurement: the previous one held.
    CommandMissed {
        /// The step.
        step: u64,
        /// The subsystem whose command held.
        subsystem: usize,
    },
    /// The plant's totals at the end of the run.
    PlantDone(PlantDone),
    /// The process stopped with a failure (an error or a panic).
    Failure {
        /// What went wrong, as the process printed it.
        reason: String,
    },
}

/// A log line: the event and when it was written (µs of CLOCK_MONOTONIC).
#[derive(Serialize)]
struct Line<'a> {
    t_us: f64,
    #[serde(flatten)]
    event: &'a Event,
}

static LOG: Mutex<Option<std::fs::File>> = Mutex::new(None);

/// Opens `<out>/<name>.jsonl` (appending) as this process's log.
pub fn open(out: &Path, name: &str) -> Result<(), String> {
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let path = out.join(format!("{name}.jsonl"));
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .map_err(|e| format!("cannot open {}: {e}", path.display()))?;
    *LOG.lock().unwrap_or_else(|e| e.into_inner()) = Some(file);
    Ok(())
}

/// Writes one event (a no-op before [`open`]; a failed write is not fatal to a run).
pub fn emit(event: &Event) {
    let line = Line {
        t_us: dmpc_protocol::now_ns() as f64 / 1e3,
        event,
    };
    let Ok(mut text) = serde_json::to_string(&line) else {
        return;
    };
    text.push('\n');
    if let Some(f) = LOG.lock().unwrap_or_else(|e| e.into_inner()).as_mut() {
        let _ = f.write_all(text.as_bytes());
    }
}

/// The events of a log file (lines that are not events are skipped: a line cut short by
/// a kill).
pub fn read(path: &Path) -> Vec<Event> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn events_round_trip_with_arrays_as_arrays_and_non_finite_as_null() {
        let e = Event::Refereed(Refereed {
            step: 3,
            margin: f64::NEG_INFINITY,
            violated: false,
            states: vec![vec![-5.0, 5.0, 0.5, 0.0]],
            controls: vec![vec![0.1, -0.2]],
            latency_us: vec![12.5],
            late_ms: vec![0.0],
            kind: Map::from_iter([
                ("flying".to_string(), serde_json::json!([0])),
                (
                    "min_continuous_separation".to_string(),
                    serde_json::json!(0.7),
                ),
            ]),
        });
        let text = serde_json::to_string(&e).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["event"], "refereed");
        assert_eq!(v["states"][0][1], 5.0);
        assert!(v["margin"].is_null());
        match serde_json::from_str::<Event>(&text).unwrap() {
            Event::Refereed(r) => {
                assert!(r.margin.is_nan());
                assert_eq!(r.states, vec![vec![-5.0, 5.0, 0.5, 0.0]]);
                assert_eq!(r.kind["flying"], serde_json::json!([0]));
                assert_eq!(r.kind["min_continuous_separation"], 0.7);
                assert_eq!(r.kind.len(), 2, "{:?}", r.kind);
            }
            other => panic!("{other:?}"),
        }
    }
}
