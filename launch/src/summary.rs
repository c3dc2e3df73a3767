//! The run's summary (`summary.json`), typed, computed from the processes' event logs
//! (`dmpc_runtime::events`): `dmpc run` and Python's `dmpc.run()` write it, `dmpc
//! report RUN_DIR` computes it again.

use dmpc_protocol::{STATUS_FALLBACK, STATUS_INFEASIBLE};
use dmpc_runtime::events::{self, Event, Hop, PlantDone, Refereed};
use dmpc_scenario::kind::Offsets;
use dmpc_scenario::report_of;
use mpc::summary::percentile;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The logs of one run folder.
pub(crate) struct RunLogs {
    pub(crate) coord: Vec<Event>,
    pub(crate) plant: Vec<Event>,
    pub(crate) agents: Vec<Vec<Event>>,
    /// The links of a multi-host run (`link-<host>.jsonl`), by host.
    pub(crate) links: Vec<(String, Vec<Event>)>,
}

impl RunLogs {
    pub(crate) fn read(out: &Path) -> Self {
        let mut agents = Vec::new();
        while out.join(format!("agent-{}.jsonl", agents.len())).is_file() {
            agents.push(events::read(
                &out.join(format!("agent-{}.jsonl", agents.len())),
            ));
        }
        let mut links: Vec<(String, Vec<Event>)> = std::fs::read_dir(out)
            .into_iter()
            .flatten()
            .flatten()
            .filter_map(|e| {
                let name = e.file_name().to_string_lossy().to_string();
                let host = name
                    .strip_prefix("link-")?
                    .strip_suffix(".jsonl")?
                    .to_string();
                Some((host, events::read(&e.path())))
            })
            .collect();
        links.sort_by(|a, b| a.0.cmp(&b.0));
        Self {
            links,
            coord: events::read(&out.join("coordinator.jsonl")),
            plant: events::read(&out.join("plant.jsonl")),
            agents,
        }
    }
    pub(crate) fn hops(&self) -> impl Iterator<Item = &Hop> {
        self.coord.iter().filter_map(|e| match e {
            Event::Hop(h) => Some(h),
            _ => None,
        })
    }
    pub(crate) fn refereed(&self) -> impl Iterator<Item = &Refereed> {
        self.plant.iter().filter_map(|e| match e {
            Event::Refereed(r) => Some(r),
            _ => None,
        })
    }
    pub(crate) fn plant_done(&self) -> Option<&PlantDone> {
        self.plant.iter().rev().find_map(|e| match e {
            Event::PlantDone(d) => Some(d),
            _ => None,
        })
    }
    /// The kind's own totals, as the plant logged them (`None`: no totals, or the kind
    /// reports nothing of its own).
    pub(crate) fn kind_summary(&self) -> Option<&serde_json::Map<String, serde_json::Value>> {
        self.plant_done()
            .map(|d| &d.summary.kind)
            .filter(|m| !m.is_empty())
    }
    /// The kind's figure of the true paths, when it draws one.
    pub(crate) fn kind_paths(&self) -> Option<mpc::team_kind::PlanarPaths> {
        let report = self.kind().and_then(report_of)?;
        let summary = self.kind_summary()?;
        let steps: Vec<mpc::team_kind::Refereed<_>> = self
            .refereed()
            .map(|r| mpc::team_kind::Refereed {
                margin: r.margin,
                violated: r.violated,
                states: r.states.clone(),
                controls: r.controls.clone(),
                kind: r.kind.clone(),
            })
            .collect();
        report.paths(summary, &steps).ok().flatten()
    }
    pub(crate) fn kind(&self) -> Option<&str> {
        self.coord.iter().find_map(|e| match e {
            Event::Ready { kind, .. } => Some(kind.as_str()),
            _ => None,
        })
    }
}

/// Median, 99th percentile, largest value and count of a sample (non-finite values
/// left out; the statistics of an empty sample are NaN, `null` in JSON).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    pub median: f64,
    pub p99: f64,
    pub max: f64,
    pub count: usize,
}

impl Stats {
    pub fn of(mut v: Vec<f64>) -> Self {
        v.retain(|x| x.is_finite());
        v.sort_by(f64::total_cmp);
        Self {
            median: percentile(&v, 0.5),
            p99: percentile(&v, 0.99),
            max: v.last().copied().unwrap_or(f64::NAN),
            count: v.len(),
        }
    }
}

/// A run's summary: what the referee (the plant) counted, the protocol's events and
/// the measured latencies. Serialized, it is `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSummary {
    /// The team kind (`masses`, `uav-team`, …) the coordinator announced.
    pub kind: Option<String>,
    /// The kind's own totals from the referee ([`mpc::team_kind::KindReport::Summary`]:
    /// a UAV or rover team's arrivals, separations, limit violations); `None` for a
    /// kind with nothing of its own.
    pub team: Option<serde_json::Map<String, serde_json::Value>>,
    /// The initial centralized solve (Algorithm 4.1 step 1), as the coordinator logged it.
    pub initial_solve: Option<InitialSolve>,
    /// Steps the plant refereed.
    pub steps: usize,
    pub agents: usize,
    /// `lockstep` or `realtime`.
    pub clock: Option<String>,
    pub infeasible_subproblems: usize,
    /// Steps at which the true state left the true constraints (the referee's count).
    pub true_violations: usize,
    /// The largest true constraint value over the run (≤ 0: inside).
    pub max_true_margin: f64,
    /// Disturbances the plant drew outside the design's W (the referee checks every
    /// draw): 0, or Theorem 4.1's assumption did not hold.
    pub disturbances_outside_w: usize,
    /// Agent fallbacks plus stand-ins.
    pub fallbacks: usize,
    pub agent_fallbacks: usize,
    pub fallback_steps: Vec<FallbackStep>,
    pub stand_in_steps: usize,
    pub dead_agents: Vec<usize>,
    pub coordinator: CoordinatorSummary,
    pub rejoined_agents: Vec<usize>,
    pub deadline_misses: usize,
    pub hop_latency_us: Stats,
    pub handoff_latency_us: Stats,
    pub reply_latency_us: Stats,
    pub solve_time_us: Stats,
    /// By subsystem index (as text, the JSON object's keys).
    pub solve_time_per_agent_us: BTreeMap<String, Stats>,
    pub step_wall_time_us: Stats,
    pub command_latency_us: Stats,
    /// `[run.timing]`: commands that arrived after their application instant kT + t̄_p.
    pub overruns: usize,
    /// `[run.timing]`: commands that had not arrived by the next measurement.
    pub commands_missed: usize,
    /// The planners' prediction errors (Algorithm 4.2's (4.17)).
    pub prediction_error: Stats,
    /// Equal for runs equal bit for bit (every true state and command, in order).
    pub state_digest: Option<String>,
    /// A multi-host run's links and hops by host (`null` on one host).
    pub hosts: Option<HostsSummary>,
    /// `ok`, `ok, degraded: …`, or what went wrong.
    pub status: String,
    /// What only the launcher knows (absent when the logs alone were summarized).
    #[serde(flatten)]
    pub launched: Option<Launched>,
}

/// What the launcher adds to a run's summary.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Launched {
    /// Shared memory of earlier runs whose launcher had died, removed at the start.
    pub stale_runs_removed: usize,
    /// Algorithm 4.2's measurement and application offsets (`None`: all at the step start).
    pub timing: Option<Offsets>,
    /// Agents that failed on their own (not stopped by the launcher).
    pub processes_failed: Vec<String>,
    /// Every restart of `--restart`.
    pub restarts: Vec<Restarted>,
}

/// A process the launcher started again (`--restart`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Restarted {
    pub process: String,
    /// Seconds since the supervision began.
    pub at_s: f64,
    pub pid: u32,
}

/// An agent's fallback (Remark 2.4: its subproblem did not finish or missed a
/// constraint, so it flew its candidate).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FallbackStep {
    pub agent: usize,
    pub step: u64,
    pub solver: String,
}

/// What became of the coordinator: when the plant lost it (and why), when one resumed
/// the run, how many steps the team flew without it, and the agents' continuations.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct CoordinatorSummary {
    pub lost: Vec<CoordinatorLost>,
    pub resumed: Vec<CoordinatorResumed>,
    pub uncoordinated_steps: u64,
    pub continuations: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CoordinatorLost {
    pub step: u64,
    pub reason: String,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CoordinatorResumed {
    pub step: u64,
    pub pid: u32,
}

/// The initial centralized solve: its time and, for MILP kinds, its binaries.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InitialSolve {
    pub solve_us: f64,
    pub binaries: Option<usize>,
}

/// A multi-host run: the links' startup and losses, and the token hops by where the
/// agent ran.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HostsSummary {
    pub links: Vec<LinkStarted>,
    pub link_lost: Vec<LinkPeer>,
    pub link_back: Vec<LinkPeer>,
    /// Hosts that went after the run ended: finished, not lost.
    pub link_ended: Vec<LinkPeer>,
    /// Bridge propagations that failed (each dropped what it was moving).
    pub link_faults: Vec<LinkFault>,
    pub local_hop_latency_us: Stats,
    pub cross_host_hop_latency_us: Stats,
    pub cross_host_round_trip_us: Stats,
    /// By host index (as text).
    pub per_host: BTreeMap<String, HostHops>,
    /// The hosts file's hosts (the launcher adds them).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub names: Option<Vec<HostEntry>>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinkStarted {
    pub host: String,
    pub startup_ms: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinkPeer {
    pub host: String,
    pub peer: String,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinkFault {
    pub host: String,
    pub failed: usize,
    pub ended: bool,
}

/// The token hops to one host's agents.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HostHops {
    pub cross_host: bool,
    pub subsystems: Vec<usize>,
    pub hop_latency_us: Stats,
    pub round_trip_us: Stats,
}

/// One host of the hosts file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HostEntry {
    pub name: String,
    pub endpoint: String,
    pub processes: Vec<String>,
}

impl RunSummary {
    /// Ok, or ok but degraded (dead agents stood in for, a lost coordinator flown
    /// around); anything else (e.g. incomplete, a failed process) fails the run.
    pub fn is_ok(&self) -> bool {
        self.status == "ok" || self.status.starts_with("ok,")
    }
}

/// The summary of the run folder `out` from its logs alone.
pub fn summarize(out: &Path) -> Result<RunSummary, String> {
    let logs = RunLogs::read(out);
    if logs.coord.is_empty() && logs.plant.is_empty() {
        return Err(format!(
            "{}: no coordinator.jsonl or plant.jsonl logs",
            out.display()
        ));
    }
    let hops: Vec<&Hop> = logs.hops().collect();
    let agent_hops: Vec<&&Hop> = hops.iter().filter(|h| !h.stand_in).collect();
    let stand_ins = hops.iter().filter(|h| h.stand_in).count();
    let infeasible = hops
        .iter()
        .filter(|h| h.status == STATUS_INFEASIBLE)
        .count();
    let agent_fallbacks = agent_hops
        .iter()
        .filter(|h| h.status == STATUS_FALLBACK)
        .count();
    let mut dead: Vec<usize> = logs
        .coord
        .iter()
        .filter_map(|e| match e {
            Event::AgentDead { subsystem, .. } => Some(*subsystem),
            _ => None,
        })
        .collect();
    dead.sort_unstable();
    dead.dedup();
    let rejoined: Vec<usize> = logs
        .coord
        .iter()
        .filter_map(|e| match e {
            Event::Rejoined { subsystem, .. } => Some(*subsystem),
            _ => None,
        })
        .collect();
    let per_agent = (0..logs.agents.len())
        .map(|p| {
            let v = agent_hops
                .iter()
                .filter(|h| h.subsystem == p)
                .map(|h| h.solve_us)
                .collect();
            (p.to_string(), Stats::of(v))
        })
        .collect();
    let refereed: Vec<&Refereed> = logs.refereed().collect();
    // step 0 waits for the initial centralized solve by design (plant.jsonl has it);
    // the statistic is of the steps the clock runs
    let latencies: Vec<f64> = refereed
        .iter()
        .filter(|r| r.step > 0)
        .flat_map(|r| r.latency_us.iter().copied().filter(|x| *x >= 0.0))
        .collect();
    let failure = logs
        .coord
        .iter()
        .chain(logs.plant.iter())
        .find_map(|e| match e {
            Event::Failure { reason } => Some(reason.clone()),
            _ => None,
        });
    let done = logs.coord.iter().any(|e| matches!(e, Event::Done { .. }));
    let coordinator = coordinator_summary(&logs, refereed.len() as u64);
    let lost = coordinator.lost.len();
    let flown_around = logs.plant_done().is_some() && lost > 0;
    let mut degraded = Vec::new();
    // an agent on another host that fell silent (its link was lost) was cut off, not
    // known dead: its hops were reported from round trips (no local clock stamps)
    let remote: std::collections::BTreeSet<usize> = logs
        .hops()
        .filter(|h| !h.stand_in && !h.hop_us.is_finite() && h.round_trip_us.is_finite())
        .map(|h| h.subsystem)
        .collect();
    let (cut_off, died): (Vec<usize>, Vec<usize>) = dead.iter().partition(|p| remote.contains(p));
    if !died.is_empty() || !cut_off.is_empty() {
        let mut who = Vec::new();
        if !died.is_empty() {
            who.push(format!("agent(s) {died:?} died"));
        }
        if !cut_off.is_empty() {
            who.push(format!("agent(s) {cut_off:?} on another host were cut off"));
        }
        degraded.push(format!(
            "{}; {stand_ins} subsystem-steps ran on the coordinator's candidate plans",
            who.join(", ")
        ));
    }
    if let Some(first) = coordinator.lost.first() {
        degraded.push(format!(
            "the coordinator was lost {lost} time(s) (first at step {}); the agents flew their candidate continuations for {} step(s){}",
            first.step,
            coordinator.uncoordinated_steps,
            match coordinator.resumed.len() {
                0 => String::new(),
                n => format!("; a coordinator resumed the run {n} time(s)"),
            }
        ));
    }
    let hosts = hosts_summary(&logs);
    if let Some(h) = &hosts {
        if !h.link_lost.is_empty() {
            let lost_links: Vec<String> = h
                .link_lost
                .iter()
                .map(|l| format!("{} from {}", l.peer, l.host))
                .collect();
            degraded.push(format!(
                "host link lost {} time(s): {} ({})",
                lost_links.len(),
                lost_links.join(", "),
                match stand_ins {
                    0 => "no agent was stood in for".to_string(),
                    n => format!("{n} subsystem-steps stood in for in the run"),
                }
            ));
        }
        let dropped: usize = h
            .link_faults
            .iter()
            .filter(|f| !f.ended)
            .map(|f| f.failed)
            .sum();
        if dropped > 0 {
            degraded.push(format!(
                "the host links failed to move samples {dropped} time(s) (hosts.link_faults; the protocol treats them as lost messages)"
            ));
        }
    }
    let outside_w = logs
        .plant_done()
        .map_or(0, |d| d.summary.disturbances_outside_w);
    if outside_w > 0 {
        degraded.push(format!(
            "the plant drew {outside_w} disturbance(s) outside W: Theorem 4.1's assumption did not hold"
        ));
    }
    let status = match &failure {
        Some(f) => f.clone(),
        None if !done && !flown_around => "incomplete: the coordinator did not finish".into(),
        None if degraded.is_empty() => "ok".into(),
        None => format!("ok, degraded: {}", degraded.join("; ")),
    };
    let count = |f: &dyn Fn(&Event) -> bool, log: &[Event]| log.iter().filter(|e| f(e)).count();
    let prediction_errors: Vec<f64> = logs
        .agents
        .iter()
        .flatten()
        .filter_map(|e| match e {
            Event::Planned(p) => Some(p.prediction_error),
            _ => None,
        })
        .collect();
    let fallback_steps = logs
        .agents
        .iter()
        .flatten()
        .filter_map(|e| match e {
            Event::Planned(p) if p.fallback => Some(FallbackStep {
                agent: p.subsystem,
                step: p.step,
                solver: p.detail.solver.clone(),
            }),
            _ => None,
        })
        .collect();
    let margin = refereed
        .iter()
        .map(|r| r.margin)
        .filter(|m| m.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    let clock = logs.plant.iter().find_map(|e| match e {
        Event::Ready { clock, .. } => Some(clock.clone()),
        _ => None,
    });
    Ok(RunSummary {
        kind: logs.kind().map(str::to_string),
        team: logs.kind_summary().cloned(),
        initial_solve: logs.coord.iter().find_map(|e| match e {
            Event::Initial { solve_us, binaries } => Some(InitialSolve {
                solve_us: *solve_us,
                binaries: *binaries,
            }),
            _ => None,
        }),
        steps: refereed.len(),
        agents: logs.agents.len(),
        clock,
        infeasible_subproblems: infeasible,
        true_violations: refereed.iter().filter(|r| r.violated).count(),
        max_true_margin: margin,
        disturbances_outside_w: outside_w,
        fallbacks: agent_fallbacks + stand_ins,
        agent_fallbacks,
        fallback_steps,
        stand_in_steps: stand_ins,
        dead_agents: dead,
        coordinator,
        rejoined_agents: rejoined,
        deadline_misses: count(&|e| matches!(e, Event::DeadlineMissed { .. }), &logs.coord),
        hop_latency_us: Stats::of(agent_hops.iter().map(|h| h.hop_us).collect()),
        handoff_latency_us: Stats::of(agent_hops.iter().map(|h| h.handoff_us).collect()),
        reply_latency_us: Stats::of(agent_hops.iter().map(|h| h.reply_us).collect()),
        solve_time_us: Stats::of(agent_hops.iter().map(|h| h.solve_us).collect()),
        solve_time_per_agent_us: per_agent,
        step_wall_time_us: Stats::of(
            logs.coord
                .iter()
                .filter_map(|e| match e {
                    Event::Step { step, wall_us, .. } if *step > 0 => Some(*wall_us),
                    _ => None,
                })
                .collect(),
        ),
        command_latency_us: Stats::of(latencies),
        overruns: count(&|e| matches!(e, Event::Overrun { .. }), &logs.plant),
        commands_missed: count(&|e| matches!(e, Event::CommandMissed { .. }), &logs.plant),
        prediction_error: Stats::of(prediction_errors),
        state_digest: logs.plant_done().map(|d| d.state_digest.clone()),
        hosts,
        status,
        launched: None,
    })
}

/// A multi-host run (`None` on one host): the links' startup and losses, and the token
/// hops by where the agent ran. Hops on the coordinator's host are its own clock's
/// (`hop_us`); hops to another host come from round trips on the coordinator's clock
/// less the agent's busy time on its own: one way ≈ (round trip − busy) / 2. No stamp
/// of one host is compared with another's.
fn hosts_summary(logs: &RunLogs) -> Option<HostsSummary> {
    if logs.links.is_empty() {
        return None;
    }
    let agent_hops: Vec<&Hop> = logs.hops().filter(|h| !h.stand_in).collect();
    let local: Vec<f64> = agent_hops
        .iter()
        .filter(|h| h.hop_us.is_finite())
        .map(|h| h.hop_us)
        .collect();
    let cross: Vec<&&Hop> = agent_hops
        .iter()
        .filter(|h| !h.hop_us.is_finite())
        .collect();
    let one_way = |h: &Hop| (h.round_trip_us - h.busy_us) / 2.0;
    let mut per_host = BTreeMap::new();
    let mut hosts_seen: Vec<u32> = agent_hops.iter().map(|h| h.host).collect();
    hosts_seen.sort_unstable();
    hosts_seen.dedup();
    for host in hosts_seen {
        let of: Vec<&&Hop> = agent_hops.iter().filter(|h| h.host == host).collect();
        let remote = of.iter().any(|h| !h.hop_us.is_finite());
        let mut subsystems: Vec<usize> = of.iter().map(|h| h.subsystem).collect();
        subsystems.sort_unstable();
        subsystems.dedup();
        per_host.insert(
            host.to_string(),
            HostHops {
                cross_host: remote,
                subsystems,
                hop_latency_us: Stats::of(if remote {
                    of.iter().map(|h| one_way(h)).collect()
                } else {
                    of.iter().map(|h| h.hop_us).collect()
                }),
                round_trip_us: Stats::of(of.iter().map(|h| h.round_trip_us).collect()),
            },
        );
    }
    let mut s = HostsSummary {
        links: Vec::new(),
        link_lost: Vec::new(),
        link_back: Vec::new(),
        link_ended: Vec::new(),
        link_faults: Vec::new(),
        local_hop_latency_us: Stats::of(local),
        cross_host_hop_latency_us: Stats::of(cross.iter().map(|h| one_way(h)).collect()),
        cross_host_round_trip_us: Stats::of(cross.iter().map(|h| h.round_trip_us).collect()),
        per_host,
        names: None,
    };
    let peer = |host: &String, peer: &String| LinkPeer {
        host: host.clone(),
        peer: peer.clone(),
    };
    for e in logs.links.iter().flat_map(|(_, log)| log) {
        match e {
            Event::Linked {
                host, startup_ms, ..
            } => s.links.push(LinkStarted {
                host: host.clone(),
                startup_ms: *startup_ms,
            }),
            Event::LinkLost { host, peer: p } => s.link_lost.push(peer(host, p)),
            Event::LinkBack { host, peer: p } => s.link_back.push(peer(host, p)),
            Event::LinkEnded { host, peer: p } => s.link_ended.push(peer(host, p)),
            Event::LinkFaults {
                host,
                failed,
                ended,
            } => s.link_faults.push(LinkFault {
                host: host.clone(),
                failed: *failed,
                ended: *ended,
            }),
            _ => {}
        }
    }
    Some(s)
}

/// The coordinator's losses and resumptions in the plant's order, the steps flown
/// without one, and the agents' continuations (issue 16: Theorem 4.1 keeps the
/// candidates feasible together).
fn coordinator_summary(logs: &RunLogs, steps: u64) -> CoordinatorSummary {
    let mut s = CoordinatorSummary::default();
    let mut since: Option<u64> = None;
    for e in &logs.plant {
        match e {
            Event::CoordinatorLost { step, reason } => {
                s.lost.push(CoordinatorLost {
                    step: *step,
                    reason: reason.clone(),
                });
                since.get_or_insert(*step);
            }
            Event::CoordinatorResumed { step, pid } => {
                s.resumed.push(CoordinatorResumed {
                    step: *step,
                    pid: *pid,
                });
                if let Some(from) = since.take() {
                    s.uncoordinated_steps += step.saturating_sub(from);
                }
            }
            _ => {}
        }
    }
    if let Some(from) = since {
        s.uncoordinated_steps += steps.saturating_sub(from);
    }
    s.continuations = logs
        .agents
        .iter()
        .flatten()
        .filter(|e| matches!(e, Event::Continued { none: false, .. }))
        .count();
    s
}

/// What an earlier `summary.json` knew that the logs do not: the launcher's part, its
/// status (a launcher-side failure) and the hosts' names.
#[derive(Deserialize)]
struct Earlier {
    status: Option<String>,
    #[serde(flatten)]
    launched: Option<Launched>,
    hosts: Option<EarlierHosts>,
}

#[derive(Deserialize)]
struct EarlierHosts {
    names: Option<Vec<HostEntry>>,
}

/// The run folder's summary computed again from its logs (`dmpc report RUN_DIR`),
/// keeping what only the launcher knew from the `summary.json` there.
pub fn recompute(dir: &Path) -> Result<RunSummary, String> {
    let mut s = summarize(dir)?;
    let earlier = std::fs::read_to_string(dir.join(SUMMARY_FILE))
        .ok()
        .and_then(|t| serde_json::from_str::<Earlier>(&t).ok());
    if let Some(old) = earlier {
        if let Some(status) = old.status {
            s.status = status;
        }
        s.launched = old.launched;
        if let (Some(h), Some(names)) = (&mut s.hosts, old.hosts.and_then(|h| h.names)) {
            h.names = Some(names);
        }
    }
    Ok(s)
}

/// The summary's file in the run folder.
pub const SUMMARY_FILE: &str = "summary.json";

/// Writes `<out>/summary.json` and the run's plots ([`crate::plots::write_run`]).
pub fn write(out: &Path, summary: &RunSummary) -> Result<(), String> {
    let path = out.join(SUMMARY_FILE);
    let text = serde_json::to_string_pretty(summary)
        .map_err(|e| format!("cannot encode {}: {e}", path.display()))?;
    std::fs::write(&path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    crate::plots::write_run(out).map_err(|e| format!("plots: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn logs(plant: Vec<Event>) -> RunLogs {
        RunLogs {
            coord: Vec::new(),
            plant,
            agents: Vec::new(),
            links: Vec::new(),
        }
    }

    fn lost(step: u64) -> Event {
        Event::CoordinatorLost {
            step,
            reason: "silent".into(),
        }
    }

    #[test]
    fn uncoordinated_steps_count_from_the_first_loss_to_the_resumption() {
        // lost at 3 (reported again at 4), resumed at 7, lost at 10 to the end (12)
        let l = logs(vec![
            lost(3),
            lost(4),
            Event::CoordinatorResumed { step: 7, pid: 9 },
            lost(10),
        ]);
        let s = coordinator_summary(&l, 12);
        assert_eq!(s.uncoordinated_steps, (7 - 3) + (12 - 10));
        assert_eq!((s.lost.len(), s.resumed.len()), (3, 1));
        // a resumption without a loss before it counts nothing
        let s = coordinator_summary(
            &logs(vec![Event::CoordinatorResumed { step: 2, pid: 1 }]),
            5,
        );
        assert_eq!(s.uncoordinated_steps, 0);
    }

    #[test]
    fn stats_leave_out_non_finite_values_and_are_nan_when_empty() {
        let s = Stats::of(vec![3.0, f64::NAN, 1.0, f64::INFINITY, 2.0]);
        assert_eq!((s.median, s.max, s.count), (2.0, 3.0, 3));
        let e = Stats::of(vec![f64::NAN]);
        assert!(e.median.is_nan() && e.max.is_nan() && e.count == 0);
        // NaN is null in summary.json, as the statistics of an empty sample
        let text = serde_json::to_string(&e).expect("json");
        assert_eq!(text, r#"{"median":null,"p99":null,"max":null,"count":0}"#);
    }

    #[test]
    fn a_folder_without_logs_is_an_error_naming_it() {
        let dir = std::env::temp_dir().join(format!("dmpc-launch-empty-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let e = summarize(&dir).expect_err("no logs");
        assert!(e.contains("no coordinator.jsonl or plant.jsonl"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn recompute_keeps_what_only_the_launcher_knew() {
        let dir = std::env::temp_dir().join(format!("dmpc-launch-keep-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let line = |e: &Event| serde_json::to_string(e).expect("json") + "\n";
        let coord = line(&Event::Done {
            steps: 0,
            all_arrived: false,
        });
        std::fs::write(dir.join("coordinator.jsonl"), coord).expect("log");
        let from_logs = summarize(&dir).expect("summary");
        assert_eq!(from_logs.status, "ok");
        assert!(from_logs.launched.is_none());
        let mut earlier = from_logs.clone();
        earlier.status = "plant failed (exit status: 1)".into();
        earlier.launched = Some(Launched {
            stale_runs_removed: 2,
            timing: None,
            processes_failed: vec!["agent-1".into()],
            restarts: vec![Restarted {
                process: "agent-1".into(),
                at_s: 0.5,
                pid: 42,
            }],
        });
        let text = serde_json::to_string_pretty(&earlier).expect("json");
        // flattened: the launcher's keys sit beside the others
        let v: serde_json::Value = serde_json::from_str(&text).expect("json");
        assert_eq!(v["stale_runs_removed"], 2);
        assert_eq!(v["restarts"][0]["pid"], 42);
        std::fs::write(dir.join(SUMMARY_FILE), text).expect("summary");
        let again = recompute(&dir).expect("summary");
        // as JSON: the statistics of the empty samples are NaN, which equals nothing
        let json = |s: &RunSummary| serde_json::to_value(s).expect("json");
        assert_eq!(json(&again), json(&earlier));
        assert_eq!(again.launched, earlier.launched);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
