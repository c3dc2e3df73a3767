//! The run folder's summary and plots, computed from the processes' JSON-lines logs
//! (`dmpc run` writes them; `dmpc report RUN_DIR` recomputes them).

use crate::report::percentile;
use plotters::prelude::*;
use serde_json::{json, Value};
use std::path::Path;

/// Status codes of `dmpc_protocol` plan messages.
const STATUS_FALLBACK: u64 = 1;
const STATUS_INFEASIBLE: u64 = 2;

fn lines(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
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

/// A field that the logger wrote as a JSON text (Debug of a Vec).
fn nested(v: &Value) -> Value {
    v.as_str()
        .and_then(|s| serde_json::from_str(s).ok())
        .unwrap_or(Value::Null)
}

pub fn summarize(out: &Path) -> Result<Value, String> {
    let coord = lines(&out.join("coordinator.jsonl"));
    let plant = lines(&out.join("plant.jsonl"));
    if coord.is_empty() && plant.is_empty() {
        return Err(format!(
            "{}: no coordinator.jsonl or plant.jsonl logs",
            out.display()
        ));
    }
    let ev = |v: &Value, e: &str| v["event"] == e;
    let hops: Vec<&Value> = coord.iter().filter(|v| ev(v, "hop")).collect();
    let f = |v: &Value, k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    let agents = std::fs::read_dir(out)
        .map(|d| {
            d.flatten()
                .filter(|e| {
                    let n = e.file_name().to_string_lossy().to_string();
                    n.starts_with("agent-") && n.ends_with(".jsonl")
                })
                .count()
        })
        .unwrap_or(0);
    let plant_steps: Vec<&Value> = plant.iter().filter(|v| ev(v, "step")).collect();
    let agent_hops: Vec<&&Value> = hops.iter().filter(|h| h["stand_in"] == false).collect();
    let infeasible = hops
        .iter()
        .filter(|h| h["status"].as_u64() == Some(STATUS_INFEASIBLE))
        .count();
    let agent_fallbacks = agent_hops
        .iter()
        .filter(|h| h["status"].as_u64() == Some(STATUS_FALLBACK))
        .count();
    let stand_ins: Vec<&&Value> = hops.iter().filter(|h| h["stand_in"] == true).collect();
    let mut dead: Vec<u64> = coord
        .iter()
        .filter(|v| ev(v, "agent_dead"))
        .filter_map(|v| v["subsystem"].as_u64())
        .collect();
    dead.sort_unstable();
    dead.dedup();
    let mut per_agent = serde_json::Map::new();
    for p in 0..agents {
        let v: Vec<f64> = agent_hops
            .iter()
            .filter(|h| h["subsystem"].as_u64() == Some(p as u64))
            .map(|h| f(h, "solve_us"))
            .collect();
        per_agent.insert(p.to_string(), stats(v));
    }
    let latencies: Vec<f64> = plant_steps
        .iter()
        .flat_map(|s| {
            nested(&s["latency_us"])
                .as_array()
                .map(|a| {
                    a.iter()
                        .filter_map(Value::as_f64)
                        .filter(|x| *x >= 0.0)
                        .collect::<Vec<_>>()
                })
                .unwrap_or_default()
        })
        .collect();
    let failure = coord
        .iter()
        .chain(plant.iter())
        .find(|v| ev(v, "failure"))
        .and_then(|v| v["reason"].as_str().map(String::from));
    let done = coord.iter().any(|v| ev(v, "done"));
    let status = match (&failure, dead.is_empty()) {
        (Some(f), _) => f.clone(),
        (None, _) if !done => "incomplete: the coordinator did not finish".into(),
        (None, true) => "ok".into(),
        (None, false) => format!(
            "ok, degraded: agent(s) {dead:?} died; {} subsystem-steps ran on the coordinator's candidate plans",
            stand_ins.len()
        ),
    };
    let violations = plant_steps.iter().filter(|s| s["violated"] == true).count();
    // [run.timing] teams: the planners' prediction errors (Algorithm 4.2's (4.17))
    let prediction_errors: Vec<f64> = (0..agents)
        .flat_map(|p| lines(&out.join(format!("agent-{p}.jsonl"))))
        .filter(|v| ev(v, "step"))
        .filter_map(|v| v["prediction_error"].as_f64())
        .filter(|x| x.is_finite())
        .collect();
    let margin = plant_steps
        .iter()
        .map(|s| f(s, "margin"))
        .fold(f64::NEG_INFINITY, f64::max);
    let uav_team = uav_summary(&plant, &coord);
    Ok(json!({
        "uav_team": uav_team,
        "steps": plant_steps.len(),
        "agents": agents,
        "clock": plant.iter().find(|v| ev(v, "ready")).map(|v| v["clock"].clone()).unwrap_or(Value::Null),
        "infeasible_subproblems": infeasible,
        "true_violations": violations,
        "max_true_margin": margin,
        "fallbacks": agent_fallbacks + stand_ins.len(),
        "agent_fallbacks": agent_fallbacks,
        "stand_in_steps": stand_ins.len(),
        "dead_agents": dead,
        "deadline_misses": coord.iter().filter(|v| ev(v, "deadline_missed")).count(),
        "hop_latency_us": stats(agent_hops.iter().map(|h| f(h, "hop_us")).collect()),
        "handoff_latency_us": stats(agent_hops.iter().map(|h| f(h, "handoff_us")).collect()),
        "reply_latency_us": stats(agent_hops.iter().map(|h| f(h, "reply_us")).collect()),
        "solve_time_us": stats(agent_hops.iter().map(|h| f(h, "solve_us")).collect()),
        "solve_time_per_agent_us": per_agent,
        "step_wall_time_us": stats(
            coord.iter().filter(|v| ev(v, "step")).skip(1).map(|v| f(v, "wall_us")).collect()
        ),
        "command_latency_us": stats(latencies),
        // [run.timing]: commands that arrived after their application instant kT + t̄_p,
        // and those that had not arrived by the next measurement
        "overruns": plant.iter().filter(|v| ev(v, "overrun")).count(),
        "commands_missed": plant.iter().filter(|v| ev(v, "command_missed")).count(),
        "prediction_error": stats(prediction_errors),
        "status": status,
    }))
}

/// UAV teams (the plant's `done` event carries the referee's totals): arrivals, the
/// smallest separations at the samples and between them, the violations of `L` and of
/// the speed/force polygons, and the initial centralized solve. `null` for other teams.
fn uav_summary(plant: &[Value], coord: &[Value]) -> Value {
    let is_uav = plant
        .iter()
        .any(|v| v["event"] == "ready" && v["kind"] == "uav-team");
    let Some(done) = plant.iter().rev().find(|v| v["event"] == "done") else {
        return Value::Null;
    };
    if !is_uav {
        return Value::Null;
    }
    let arrived_at = nested(&done["arrived_at"]);
    let initial = coord.iter().find(|v| v["event"] == "initial");
    let flight: Vec<f64> = arrived_at
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(Value::as_f64)
                .filter(|s| *s >= 0.0)
                .collect()
        })
        .unwrap_or_default();
    json!({
        "uavs": arrived_at.as_array().map_or(0, Vec::len),
        "reached_goal": done["arrived"],
        "arrived_at": arrived_at,
        "last_arrival": flight.iter().copied().fold(f64::NAN, f64::max),
        "min_sample_separation": done["min_sample_separation"],
        "min_continuous_separation": done["min_continuous_separation"],
        "separation_violations": done["separation_violations"],
        "limit_violations": done["limit_violations"],
        "initial_solve_us": initial.map_or(Value::Null, |v| v["solve_us"].clone()),
        "initial_binaries": initial.map_or(Value::Null, |v| v["binaries"].clone()),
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
        println!(
            "min separation        {:.3} at samples, {:.3} between them; violations of L {}, of the polygons {}",
            u["min_sample_separation"].as_f64().unwrap_or(f64::NAN),
            u["min_continuous_separation"].as_f64().unwrap_or(f64::NAN),
            u["separation_violations"],
            u["limit_violations"]
        );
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
}

type Plot = Result<(), Box<dyn std::error::Error>>;

/// trajectories.svg (first state of every subsystem), latency.svg (token-hop
/// histogram), solve_time.svg (per agent per step).
fn plots(out: &Path) -> Plot {
    let plant = lines(&out.join("plant.jsonl"));
    let coord = lines(&out.join("coordinator.jsonl"));
    let states: Vec<Vec<Vec<f64>>> = plant
        .iter()
        .filter(|v| v["event"] == "step")
        .filter_map(|v| serde_json::from_value(nested(&v["states"])).ok())
        .collect();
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
            .caption("true first state of each subsystem", ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(0f64..states.len() as f64, (lo - pad)..(hi + pad))?;
        chart.configure_mesh().x_desc("step").draw()?;
        for p in 0..np {
            let color = Palette99::pick(p).to_rgba();
            chart.draw_series(LineSeries::new(
                states
                    .iter()
                    .enumerate()
                    .filter_map(|(k, s)| s.get(p).and_then(|x| x.first()).map(|&v| (k as f64, v))),
                color.stroke_width(2),
            ))?;
        }
        root.present()?;
    }
    uav_paths(out, &plant, &states)?;
    let hops: Vec<&Value> = coord
        .iter()
        .filter(|v| v["event"] == "hop" && v["stand_in"] == false)
        .collect();
    let lat: Vec<f64> = hops.iter().filter_map(|h| h["hop_us"].as_f64()).collect();
    if !lat.is_empty() {
        let mut sorted = lat.clone();
        sorted.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
        let top = percentile(&sorted, 0.99).max(1.0) * 1.2;
        let bins = 40usize;
        let mut counts = vec![0u32; bins];
        for v in &lat {
            let b = ((v / top) * bins as f64)
                .floor()
                .clamp(0.0, (bins - 1) as f64) as usize;
            counts[b] += 1;
        }
        let path = out.join("latency.svg");
        let root = SVGBackend::new(&path, (900, 420)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "token hop latency (coordinator sent → agent awake); last bin holds the tail",
                ("sans-serif", 16),
            )
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(
                0f64..top,
                0u32..counts.iter().copied().max().unwrap_or(1) + 1,
            )?;
        chart.configure_mesh().x_desc("µs").draw()?;
        let w = top / bins as f64;
        chart.draw_series(counts.iter().enumerate().map(|(i, &c)| {
            Rectangle::new(
                [(i as f64 * w, 0), ((i + 1) as f64 * w, c)],
                BLUE.mix(0.6).filled(),
            )
        }))?;
        root.present()?;
        let path = out.join("solve_time.svg");
        let root = SVGBackend::new(&path, (900, 420)).into_drawing_area();
        root.fill(&WHITE)?;
        let steps = hops
            .iter()
            .filter_map(|h| h["step"].as_f64())
            .fold(1.0, f64::max)
            + 1.0;
        let smax = hops
            .iter()
            .filter_map(|h| h["solve_us"].as_f64())
            .fold(1.0, f64::max)
            * 1.1;
        let mut chart = ChartBuilder::on(&root)
            .caption("solve time per agent per step", ("sans-serif", 16))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(0f64..steps, 0f64..smax)?;
        chart.configure_mesh().x_desc("step").y_desc("µs").draw()?;
        let np = hops
            .iter()
            .filter_map(|h| h["subsystem"].as_u64())
            .max()
            .map_or(0, |m| m + 1);
        for p in 0..np {
            let color = Palette99::pick(p as usize).to_rgba();
            chart.draw_series(LineSeries::new(
                hops.iter()
                    .filter(|h| h["subsystem"].as_u64() == Some(p))
                    .filter_map(|h| Some((h["step"].as_f64()?, h["solve_us"].as_f64()?))),
                color.stroke_width(1),
            ))?;
        }
        root.present()?;
    }
    Ok(())
}

/// paths.svg for UAV teams: each UAV's true path in the plane (as Fig. 4-6), its goal
/// circled (the goal it ended with, after any goal change).
fn uav_paths(out: &Path, plant: &[Value], states: &[Vec<Vec<f64>>]) -> Plot {
    let Some(ready) = plant
        .iter()
        .find(|v| v["event"] == "ready" && v["kind"] == "uav-team")
    else {
        return Ok(());
    };
    let mut goals: Vec<[f64; 2]> =
        serde_json::from_value(nested(&ready["goals"])).unwrap_or_default();
    let mut path: Vec<Vec<Vec<f64>>> = states.to_vec();
    if let Some(last) = plant.iter().rev().find(|v| v["event"] == "final") {
        if let Ok(x) = serde_json::from_value(nested(&last["states"])) {
            path.push(x);
        }
        if let Ok(g) = serde_json::from_value(nested(&last["goals"])) {
            goals = g;
        }
    }
    let Some(first) = path.first() else {
        return Ok(());
    };
    let np = first.len();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in path
        .iter()
        .flatten()
        .flat_map(|x| x.iter().take(2))
        .chain(goals.iter().flatten())
    {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    let pad = 0.05 * (hi - lo).max(1e-9) + 0.5;
    let file = out.join("paths.svg");
    let root = SVGBackend::new(&file, (640, 640)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption("true UAV paths (goals circled)", ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d((lo - pad)..(hi + pad), (lo - pad)..(hi + pad))?;
    chart.configure_mesh().draw()?;
    for p in 0..np {
        let color = Palette99::pick(p).to_rgba();
        chart.draw_series(LineSeries::new(
            path.iter()
                .filter_map(|s| s.get(p).filter(|x| x.len() >= 2).map(|x| (x[0], x[1]))),
            color.stroke_width(2),
        ))?;
        if let Some(g) = goals.get(p) {
            chart.draw_series(std::iter::once(Circle::new(
                (g[0], g[1]),
                5,
                color.stroke_width(2),
            )))?;
        }
    }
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
