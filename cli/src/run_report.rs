//! The run folder's summary and plots, computed from the processes' typed event logs
//! (`dmpc_runtime::events`; `dmpc run` writes them, `dmpc report RUN_DIR` recomputes
//! them).

use dmpc_protocol::{STATUS_FALLBACK, STATUS_INFEASIBLE};
use dmpc_runtime::events::{self, Event, Hop, PlantDone, Refereed};
use mpc::summary::percentile;
use plotters::prelude::*;
use serde_json::{json, Value};
use std::path::Path;

/// The logs of one run folder.
struct RunLogs {
    coord: Vec<Event>,
    plant: Vec<Event>,
    agents: Vec<Vec<Event>>,
    /// The links of a multi-host run (`link-<host>.jsonl`), by host.
    links: Vec<(String, Vec<Event>)>,
}

impl RunLogs {
    fn read(out: &Path) -> Self {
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
    fn hops(&self) -> impl Iterator<Item = &Hop> {
        self.coord.iter().filter_map(|e| match e {
            Event::Hop(h) => Some(h),
            _ => None,
        })
    }
    fn refereed(&self) -> impl Iterator<Item = &Refereed> {
        self.plant.iter().filter_map(|e| match e {
            Event::Refereed(r) => Some(r),
            _ => None,
        })
    }
    fn plant_done(&self) -> Option<&PlantDone> {
        self.plant.iter().rev().find_map(|e| match e {
            Event::PlantDone(d) => Some(d),
            _ => None,
        })
    }
    fn kind(&self) -> Option<&str> {
        self.coord.iter().find_map(|e| match e {
            Event::Ready { kind, .. } => Some(kind.as_str()),
            _ => None,
        })
    }
}

fn stats(mut v: Vec<f64>) -> Value {
    v.retain(|x| x.is_finite());
    v.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
    json!({
        "median": percentile(&v, 0.5),
        "p99": percentile(&v, 0.99),
        "max": v.last().copied().unwrap_or(f64::NAN),
        "count": v.len(),
    })
}

pub fn summarize(out: &Path) -> Result<Value, String> {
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
    let mut per_agent = serde_json::Map::new();
    for p in 0..logs.agents.len() {
        let v: Vec<f64> = agent_hops
            .iter()
            .filter(|h| h.subsystem == p)
            .map(|h| h.solve_us)
            .collect();
        per_agent.insert(p.to_string(), stats(v));
    }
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
    let lost = coordinator["lost"].as_array().map_or(0, Vec::len);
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
    if lost > 0 {
        degraded.push(format!(
            "the coordinator was lost {lost} time(s) (first at step {}); the agents flew their candidate continuations for {} step(s){}",
            coordinator["lost"][0]["step"],
            coordinator["uncoordinated_steps"],
            match coordinator["resumed"].as_array().map_or(0, Vec::len) {
                0 => String::new(),
                n => format!("; a coordinator resumed the run {n} time(s)"),
            }
        ));
    }
    let hosts = hosts_summary(&logs);
    let lost_links: Vec<String> = hosts["link_lost"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|l| {
            Some(format!(
                "{} from {}",
                l["peer"].as_str()?,
                l["host"].as_str()?
            ))
        })
        .collect();
    if !lost_links.is_empty() {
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
    let dropped: u64 = hosts["link_faults"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|f| f["ended"] == false)
        .filter_map(|f| f["failed"].as_u64())
        .sum();
    if dropped > 0 {
        degraded.push(format!(
            "the host links failed to move samples {dropped} time(s) (hosts.link_faults; the protocol treats them as lost messages)"
        ));
    }
    let status = match &failure {
        Some(f) => f.clone(),
        None if !done && !flown_around => "incomplete: the coordinator did not finish".into(),
        None if degraded.is_empty() => "ok".into(),
        None => format!("ok, degraded: {}", degraded.join("; ")),
    };
    let count = |f: &dyn Fn(&Event) -> bool, log: &[Event]| log.iter().filter(|e| f(e)).count();
    // [run.timing] teams: the planners' prediction errors (Algorithm 4.2's (4.17))
    let prediction_errors: Vec<f64> = logs
        .agents
        .iter()
        .flatten()
        .filter_map(|e| match e {
            Event::Planned(p) => Some(p.prediction_error),
            _ => None,
        })
        .filter(|x| x.is_finite())
        .collect();
    // each agent fallback: who, when, and what the solver said (Remark 2.4's anytime
    // fallback: the subproblem did not finish or missed a constraint, the candidate flew)
    let fallback_steps: Vec<Value> = logs
        .agents
        .iter()
        .flatten()
        .filter_map(|e| match e {
            Event::Planned(p) if p.fallback => Some(json!({
                "agent": p.subsystem,
                "step": p.step,
                "solver": p.detail.solver,
            })),
            _ => None,
        })
        .collect();
    let margin = refereed
        .iter()
        .map(|r| r.margin)
        .filter(|m| m.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    let plant_done = logs.plant_done();
    let clock = logs.plant.iter().find_map(|e| match e {
        Event::Ready { clock, .. } => Some(clock.clone()),
        _ => None,
    });
    Ok(json!({
        "kind": logs.kind(),
        "uav_team": uav_summary(&logs),
        "steps": refereed.len(),
        "agents": logs.agents.len(),
        "clock": clock,
        "infeasible_subproblems": infeasible,
        "true_violations": refereed.iter().filter(|r| r.violated).count(),
        "max_true_margin": margin,
        "fallbacks": agent_fallbacks + stand_ins,
        "agent_fallbacks": agent_fallbacks,
        "fallback_steps": fallback_steps,
        "stand_in_steps": stand_ins,
        "dead_agents": dead,
        "coordinator": coordinator,
        "rejoined_agents": rejoined,
        "deadline_misses": count(&|e| matches!(e, Event::DeadlineMissed { .. }), &logs.coord),
        "hop_latency_us": stats(agent_hops.iter().map(|h| h.hop_us).collect()),
        "handoff_latency_us": stats(agent_hops.iter().map(|h| h.handoff_us).collect()),
        "reply_latency_us": stats(agent_hops.iter().map(|h| h.reply_us).collect()),
        "solve_time_us": stats(agent_hops.iter().map(|h| h.solve_us).collect()),
        "solve_time_per_agent_us": per_agent,
        "step_wall_time_us": stats(
            logs.coord
                .iter()
                .filter_map(|e| match e {
                    Event::Step { step, wall_us, .. } if *step > 0 => Some(*wall_us),
                    _ => None,
                })
                .collect()
        ),
        "command_latency_us": stats(latencies),
        // [run.timing]: commands that arrived after their application instant kT + t̄_p,
        // and those that had not arrived by the next measurement
        "overruns": count(&|e| matches!(e, Event::Overrun { .. }), &logs.plant),
        "commands_missed": count(&|e| matches!(e, Event::CommandMissed { .. }), &logs.plant),
        "prediction_error": stats(prediction_errors),
        // equal for runs equal bit for bit (every true state and command, in order)
        "state_digest": plant_done.map(|d| d.state_digest.clone()),
        "hosts": hosts,
        "status": status,
    }))
}

/// A multi-host run (`null` on one host): the links' startup and losses, and the token
/// hops by where the agent ran. Hops on the coordinator's host are its own clock's
/// (`hop_us`); hops to another host come from round trips on the coordinator's clock
/// less the agent's busy time on its own: one way ≈ (round trip − busy) / 2. No stamp
/// of one host is compared with another's.
fn hosts_summary(logs: &RunLogs) -> Value {
    if logs.links.is_empty() {
        return Value::Null;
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
    let one_way: Vec<f64> = cross
        .iter()
        .map(|h| (h.round_trip_us - h.busy_us) / 2.0)
        .collect();
    let mut per_host = serde_json::Map::new();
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
            json!({
                "cross_host": remote,
                "subsystems": subsystems,
                "hop_latency_us": stats(if remote {
                    of.iter().map(|h| (h.round_trip_us - h.busy_us) / 2.0).collect()
                } else {
                    of.iter().map(|h| h.hop_us).collect()
                }),
                "round_trip_us": stats(of.iter().map(|h| h.round_trip_us).collect()),
            }),
        );
    }
    let mut linked = Vec::new();
    let mut lost = Vec::new();
    let mut back = Vec::new();
    let mut ended = Vec::new();
    let mut faults = Vec::new();
    for (_, log) in &logs.links {
        for e in log {
            match e {
                Event::Linked {
                    host, startup_ms, ..
                } => linked.push(json!({"host": host, "startup_ms": startup_ms})),
                Event::LinkLost { host, peer } => lost.push(json!({"host": host, "peer": peer})),
                Event::LinkBack { host, peer } => back.push(json!({"host": host, "peer": peer})),
                Event::LinkEnded { host, peer } => ended.push(json!({"host": host, "peer": peer})),
                Event::LinkFaults {
                    host,
                    failed,
                    ended,
                } => faults.push(json!({"host": host, "failed": failed, "ended": ended})),
                _ => {}
            }
        }
    }
    json!({
        "links": linked,
        "link_lost": lost,
        "link_back": back,
        // hosts that went after the run ended: finished, not lost
        "link_ended": ended,
        // bridge propagations that failed (each dropped what it was moving)
        "link_faults": faults,
        "local_hop_latency_us": stats(local),
        "cross_host_hop_latency_us": stats(one_way),
        "cross_host_round_trip_us": stats(cross.iter().map(|h| h.round_trip_us).collect()),
        "per_host": per_host,
    })
}

/// What became of the coordinator: when the plant lost it (and why), when one
/// resumed the run, how many steps the team flew without it, and the agents'
/// continuations (issue 16: Theorem 4.1 keeps the candidates feasible together).
fn coordinator_summary(logs: &RunLogs, steps: u64) -> Value {
    let mut lost = Vec::new();
    let mut resumed = Vec::new();
    // (step, true = lost / false = resumed), in the plant's order
    let mut changes = Vec::new();
    for e in &logs.plant {
        match e {
            Event::CoordinatorLost { step, reason } => {
                lost.push(json!({"step": step, "reason": reason}));
                changes.push((*step, true));
            }
            Event::CoordinatorResumed { step, pid } => {
                resumed.push(json!({"step": step, "pid": pid}));
                changes.push((*step, false));
            }
            _ => {}
        }
    }
    let mut uncoordinated = 0;
    let mut since: Option<u64> = None;
    for (step, is_lost) in changes {
        match (is_lost, since) {
            (true, None) => since = Some(step),
            (false, Some(s)) => {
                uncoordinated += step.saturating_sub(s);
                since = None;
            }
            _ => {}
        }
    }
    if let Some(s) = since {
        uncoordinated += steps.saturating_sub(s);
    }
    let continuations = logs
        .agents
        .iter()
        .flatten()
        .filter(|e| matches!(e, Event::Continued { none: false, .. }))
        .count();
    json!({
        "lost": lost,
        "resumed": resumed,
        "uncoordinated_steps": uncoordinated,
        "continuations": continuations,
    })
}

/// UAV teams (the plant's `plant_done` event carries the referee's totals): arrivals,
/// the smallest separations at the samples and between them, the violations of `L` and
/// of the speed/force polygons, and the initial centralized solve. `null` for others.
fn uav_summary(logs: &RunLogs) -> Value {
    let Some(done) = logs.plant_done() else {
        return Value::Null;
    };
    let Some(arrived_at) = &done.summary.arrived_at else {
        return Value::Null;
    };
    let initial = logs.coord.iter().find_map(|e| match e {
        Event::Initial { solve_us, binaries } => Some((*solve_us, *binaries)),
        _ => None,
    });
    let last = arrived_at.iter().flatten().max();
    json!({
        "uavs": arrived_at.len(),
        "reached_goal": arrived_at.iter().filter(|a| a.is_some()).count(),
        "arrived_at": arrived_at,
        "last_arrival": last,
        "min_sample_separation": done.summary.min_sample_separation,
        "min_continuous_separation": done.summary.min_continuous_separation,
        "separation": done.summary.separation,
        "plan_separation": done.summary.plan_separation,
        "separation_violations": done.summary.separation_violations,
        "limit_violations": done.summary.limit_violations,
        "left_outside_goal": done.summary.left_outside_goal,
        "initial_solve_us": initial.map(|i| i.0),
        "initial_binaries": initial.and_then(|i| i.1),
    })
}

pub fn write(out: &Path, summary: &Value) -> Result<(), String> {
    std::fs::write(
        out.join("summary.json"),
        serde_json::to_string_pretty(summary).expect("json"),
    )
    .map_err(|e| format!("cannot write {}: {e}", out.join("summary.json").display()))?;
    plots(out).map_err(|e| format!("plots: {e}"))
}

pub fn print_table(out: &Path, s: &Value) {
    let g = |k: &str, m: &str| s[k][m].as_f64().unwrap_or(f64::NAN);
    println!("run folder            {}", out.display());
    println!(
        "status                {}",
        s["status"].as_str().unwrap_or("?")
    );
    println!("steps × agents        {} × {}", s["steps"], s["agents"]);
    println!(
        "infeasible / true violations / fallbacks   {} / {} / {}",
        s["infeasible_subproblems"], s["true_violations"], s["fallbacks"]
    );
    if let Some(list) = s["fallback_steps"].as_array().filter(|l| !l.is_empty()) {
        let each: Vec<String> = list
            .iter()
            .map(|f| {
                format!(
                    "agent {} at step {} (solver: {})",
                    f["agent"],
                    f["step"],
                    f["solver"].as_str().unwrap_or("?")
                )
            })
            .collect();
        println!(
            "agent fallbacks       {}: the subproblem did not finish in its budget or missed a constraint, so the agent flew its candidate plan (Remark 2.4)",
            each.join(", ")
        );
    }
    if s["stand_in_steps"].as_u64().unwrap_or(0) > 0 {
        println!(
            "stand-ins             {} subsystem-steps flew the coordinator's candidate (an agent late or dead; coordinator.jsonl has each hop)",
            s["stand_in_steps"]
        );
    }
    if let Some(t) = s["timing"].as_object() {
        let list = |k: &str| {
            t[k].as_array()
                .map(|v| {
                    v.iter()
                        .map(|x| format!("{:.0}", x.as_f64().unwrap_or(f64::NAN)))
                        .collect::<Vec<_>>()
                        .join(", ")
                })
                .unwrap_or_default()
        };
        println!(
            "timing (Alg. 4.2)     measured at [{}] ms, commanded at [{}] ms of each step{}",
            list("measure_ms"),
            list("apply_ms"),
            if t["derived"] == true {
                " (realtime: one deadline-long slot per UAV; set [run.timing] to choose)"
            } else {
                ""
            }
        );
    }
    if s["overruns"].as_u64().unwrap_or(0) + s["commands_missed"].as_u64().unwrap_or(0) > 0
        || s["prediction_error"]["count"].as_u64().unwrap_or(0) > 0
    {
        println!(
            "[run.timing] overruns / commands missed   {} / {}; prediction error max {:.4}",
            s["overruns"],
            s["commands_missed"],
            s["prediction_error"]["max"].as_f64().unwrap_or(f64::NAN)
        );
    }
    let u = &s["uav_team"];
    if !u.is_null() {
        println!(
            "UAVs reached goal     {} of {} (last at step {})",
            u["reached_goal"], u["uavs"], u["last_arrival"]
        );
        let f = |k: &str| u[k].as_f64().unwrap_or(f64::NAN);
        println!(
            "min separation        {:.3} at samples (plans keep L′ = {:.3}), {:.3} along the paths (limit L = {:.3})",
            f("min_sample_separation"),
            f("plan_separation"),
            f("min_continuous_separation"),
            f("separation"),
        );
        println!(
            "violations            of L {}, of the speed/force polygons {}",
            u["separation_violations"], u["limit_violations"]
        );
        if !u["left_outside_goal"].is_null() {
            println!(
                "left outside goal     {} (with delays a UAV leaves when its plan arrives)",
                u["left_outside_goal"]
            );
        }
    }
    for (k, label) in [
        ("hop_latency_us", "token hop (µs)"),
        ("handoff_latency_us", "agent→next agent (µs)"),
        ("solve_time_us", "solve time (µs)"),
        ("step_wall_time_us", "step wall time (µs)"),
        ("command_latency_us", "measure→command (µs)"),
    ] {
        println!(
            "{label:<22}median {:>9.1}   p99 {:>9.1}   max {:>9.1}",
            g(k, "median"),
            g(k, "p99"),
            g(k, "max")
        );
    }
    println!("plots (SVG, in the run folder):");
    for (file, what) in [
        (
            "paths.svg",
            "UAV teams: each UAV's true path from its start to its arrival, the goal boxes, the closest sampled approach",
        ),
        (
            "trajectories.svg",
            "the true first state of each subsystem over the steps",
        ),
        (
            "latency.svg",
            "histogram of the token hops (coordinator sent → agent awake)",
        ),
        (
            "solve_time.svg",
            "each agent's solve time per step (log scale)",
        ),
    ] {
        if out.join(file).is_file() {
            println!("  {file:<18}{what}");
        }
    }
}

type Plot = Result<(), Box<dyn std::error::Error>>;

/// trajectories.svg (first state of every subsystem), latency.svg (token-hop
/// histogram), solve_time.svg (per agent per step).
fn plots(out: &Path) -> Plot {
    let logs = RunLogs::read(out);
    let states: Vec<Vec<Vec<f64>>> = logs.refereed().map(|r| r.states.clone()).collect();
    if let Some(first) = states.first() {
        let np = first.len();
        let (lo, hi) = states
            .iter()
            .flatten()
            .filter_map(|x| x.first())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let pad = 0.1 * (hi - lo).max(1e-9);
        let path = out.join("trajectories.svg");
        let root = SVGBackend::new(&path, (900, 480)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption("true first state of each subsystem", ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(0f64..states.len() as f64, (lo - pad)..(hi + pad))?;
        chart
            .configure_mesh()
            .x_desc("step")
            .y_desc("x[0] (true)")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .draw()?;
        for p in 0..np {
            let color = Palette99::pick(p).to_rgba();
            let series = chart.draw_series(LineSeries::new(
                states
                    .iter()
                    .enumerate()
                    .filter_map(|(k, s)| s.get(p).and_then(|x| x.first()).map(|&v| (k as f64, v))),
                color.stroke_width(2),
            ))?;
            if np <= LEGEND_MAX {
                series
                    .label(format!("subsystem {p}"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
            }
        }
        if np <= LEGEND_MAX {
            chart
                .configure_series_labels()
                .label_font(("sans-serif", 13))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()?;
        }
        root.present()?;
    }
    uav_paths(out, &logs, &states)?;
    let hops: Vec<&Hop> = logs.hops().filter(|h| !h.stand_in).collect();
    // hops on the coordinator's host, and (a split team) one-way hops to agents on
    // other hosts, from round trips less the agent's busy time (never two hosts' stamps)
    let local: Vec<f64> = hops
        .iter()
        .map(|h| h.hop_us)
        .filter(|v| v.is_finite())
        .collect();
    let cross: Vec<f64> = hops
        .iter()
        .filter(|h| !h.hop_us.is_finite())
        .map(|h| (h.round_trip_us - h.busy_us) / 2.0)
        .filter(|v| v.is_finite())
        .collect();
    if !local.is_empty() || !cross.is_empty() {
        let mut sorted: Vec<f64> = local.iter().chain(&cross).copied().collect();
        sorted.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
        let top = percentile(&sorted, 0.99).max(1.0) * 1.2;
        let bins = 40usize;
        let histogram = |lat: &[f64]| {
            let mut counts = vec![0u32; bins];
            for v in lat {
                let b = ((v / top) * bins as f64)
                    .floor()
                    .clamp(0.0, (bins - 1) as f64) as usize;
                counts[b] += 1;
            }
            counts
        };
        let (cl, cc) = (histogram(&local), histogram(&cross));
        let highest = cl.iter().chain(&cc).copied().max().unwrap_or(1) + 1;
        let path = out.join("latency.svg");
        let root = SVGBackend::new(&path, (900, 420)).into_drawing_area();
        root.fill(&WHITE)?;
        let caption = if cross.is_empty() {
            "token hop latency (coordinator sent → agent awake); last bin holds the tail"
        } else {
            "token hop latency: on the coordinator's host, and one way to other hosts ((round trip − agent busy) / 2); last bin holds the tail"
        };
        let mut chart = ChartBuilder::on(&root)
            .caption(caption, ("sans-serif", 15))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(0f64..top, 0u32..highest)?;
        chart
            .configure_mesh()
            .x_desc("latency (µs)")
            .y_desc("token hops")
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .draw()?;
        let w = top / bins as f64;
        for (counts, color, label) in [
            (&cl, BLUE, format!("local ({} hops)", local.len())),
            (&cc, RED, format!("cross-host ({} hops)", cross.len())),
        ] {
            if counts.iter().all(|&c| c == 0) {
                continue;
            }
            chart
                .draw_series(counts.iter().enumerate().map(|(i, &c)| {
                    Rectangle::new(
                        [(i as f64 * w, 0), ((i + 1) as f64 * w, c)],
                        color.mix(0.5).filled(),
                    )
                }))?
                .label(label)
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 14, y + 5)], color.mix(0.5).filled())
                });
        }
        if !cross.is_empty() {
            chart
                .configure_series_labels()
                .label_font(("sans-serif", 13))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()?;
        }
        root.present()?;
        solve_times(out, &hops)?;
    }
    Ok(())
}

/// Most agents named in a plot's legend (a 100-mass team would fill the plot).
const LEGEND_MAX: usize = 12;

/// solve_time.svg: each agent's solve time per step on a log scale (solves range over
/// three decades: a UAV's first MILP against one near its goal), in ms when any passes
/// 10 ms. A UAV's line ends with its last plan (an arrived UAV no longer plans).
fn solve_times(out: &Path, hops: &[&Hop]) -> Plot {
    let solved: Vec<&&Hop> = hops
        .iter()
        .filter(|h| h.solve_us.is_finite() && h.solve_us > 0.0)
        .collect();
    let largest = solved.iter().map(|h| h.solve_us).fold(1.0, f64::max);
    let smallest = solved
        .iter()
        .map(|h| h.solve_us)
        .fold(largest, f64::min)
        .min(largest / 10.0);
    let (scale, unit) = if largest > 1e4 {
        (1e-3, "solve time (ms)")
    } else {
        (1.0, "solve time (µs)")
    };
    let path = out.join("solve_time.svg");
    let root = SVGBackend::new(&path, (900, 460)).into_drawing_area();
    root.fill(&WHITE)?;
    let steps = hops.iter().map(|h| h.step as f64).fold(1.0, f64::max) + 1.0;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "solve time per agent per step (log scale)",
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(
            0f64..steps,
            (smallest * scale * 0.8..largest * scale * 1.25).log_scale(),
        )?;
    chart
        .configure_mesh()
        .x_desc("step")
        .y_desc(unit)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .draw()?;
    let np = hops.iter().map(|h| h.subsystem).max().map_or(0, |m| m + 1);
    for p in 0..np {
        let color = Palette99::pick(p).to_rgba();
        let series = chart.draw_series(LineSeries::new(
            solved
                .iter()
                .filter(|h| h.subsystem == p)
                .map(|h| (h.step as f64, h.solve_us * scale)),
            color.stroke_width(2),
        ))?;
        if np <= LEGEND_MAX {
            series
                .label(format!("agent {p}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
        }
    }
    if np <= LEGEND_MAX {
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
    }
    root.present()?;
    Ok(())
}

/// The closest sampled approach, as the plant's referee measured it: the step whose
/// `min_sample_separation` (over the UAVs still flying) is smallest, that value, and
/// the flying pair at that step it belongs to (for drawing): (step, p, q, distance).
fn closest_sample(logs: &RunLogs) -> Option<(usize, usize, usize, f64)> {
    let (k, r, d) = logs
        .refereed()
        .filter_map(|r| r.min_sample_separation.map(|d| (r.step as usize, r, d)))
        .filter(|(_, _, d)| d.is_finite())
        .min_by(|a, b| a.2.total_cmp(&b.2))?;
    let up = r.flying.clone()?;
    let pos = |p: usize| r.states.get(p).filter(|x| x.len() >= 2);
    let gap = |p: usize, q: usize| match (pos(p), pos(q)) {
        (Some(a), Some(b)) => (a[0] - b[0]).abs().max((a[1] - b[1]).abs()),
        _ => f64::INFINITY,
    };
    let (p, q) = up
        .iter()
        .enumerate()
        .flat_map(|(i, &p)| up[i + 1..].iter().map(move |&q| (p, q)))
        .min_by(|a, b| gap(a.0, a.1).total_cmp(&gap(b.0, b.1)))?;
    Some((k, p, q, d))
}

/// paths.svg for UAV teams: each UAV's true path in the plane (as Fig. 4-6), its goal
/// circled (the goal it ended with, after any goal change).
fn uav_paths(out: &Path, logs: &RunLogs, states: &[Vec<Vec<f64>>]) -> Plot {
    let Some(done) = logs.plant_done() else {
        return Ok(());
    };
    let Some(goals) = done.summary.goals.clone() else {
        return Ok(());
    };
    let mut path: Vec<Vec<Vec<f64>>> = states.to_vec();
    if let Some(x) = &done.summary.final_states {
        path.push(x.clone());
    }
    let Some(first) = path.first() else {
        return Ok(());
    };
    let np = first.len();
    let positions: Vec<Vec<[f64; 2]>> = path
        .iter()
        .map(|s| {
            (0..np)
                .map(|p| match s.get(p) {
                    Some(x) if x.len() >= 2 => [x[0], x[1]],
                    _ => [f64::NAN, f64::NAN],
                })
                .collect()
        })
        .collect();
    let summary = &done.summary;
    let noun = if logs.kind() == Some("rover-team") {
        "rover"
    } else {
        "UAV"
    };
    let figure = crate::plot::UavPaths {
        title: format!("true {noun} paths: ● start, ▲ arrival, □ goal box"),
        noun,
        positions,
        goals,
        goal_tolerance: summary.goal_tolerance,
        arrived_at: summary.arrived_at.clone().unwrap_or_default(),
        separation: summary.separation,
        closest: closest_sample(logs),
        min_continuous: summary.min_continuous_separation,
    };
    let file = out.join("paths.svg");
    let root = SVGBackend::new(&file, (760, 760)).into_drawing_area();
    root.fill(&WHITE)?;
    crate::plot::draw_uav_paths(&root, &figure, true)?;
    root.present()?;
    Ok(())
}

/// `dmpc report RUN_DIR`.
pub fn report(dir: &Path, as_json: bool) -> Result<(), String> {
    let mut s = summarize(dir)?;
    // keep what only the launcher knew
    if let Ok(old) = std::fs::read_to_string(dir.join("summary.json")) {
        if let Ok(old) = serde_json::from_str::<Value>(&old) {
            for k in ["processes_failed", "stale_runs_removed", "status"] {
                if !old[k].is_null() {
                    s[k] = old[k].clone();
                }
            }
        }
    }
    write(dir, &s)?;
    if as_json {
        println!("{}", serde_json::to_string_pretty(&s).expect("json"));
    } else {
        print_table(dir, &s);
    }
    Ok(())
}
