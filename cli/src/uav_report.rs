//! `dmpc design` / `dmpc sim` / `dmpc study` for UAV-team scenarios (thesis Sections
//! 4.6–4.7): the margins, closed-loop runs of CMPC or DMPC, and the CMPC-vs-DMPC study
//! of Table 4.2 and Fig. 4-9, with trajectory plots like Fig. 4-6.

use crate::common::{design_error, plot_error, SimArgs, SimRun};
use crate::scenario::ScenarioError;
use dmpc_scenario::uav_scenario::{self, UavLoaded};
use mpc::team_kind::uav::UavTeam;
use mpc::team_kind::uav_delayed::TrueUavTeam;
use mpc::team_kind::uav_report::UavSummary;
use mpc::team_kind::{KindReport, TeamKind, TrueTeam};
use mpc::uav_team::{UavMethod, UavRunSettings, UavTeamDesign, UavTeamRun};
use plotters::prelude::*;
use serde_json::json;
use std::path::Path;

fn load(
    path: &Path,
    text: &str,
    count: Option<usize>,
    seed: Option<u64>,
) -> Result<(UavLoaded, UavTeamDesign), ScenarioError> {
    let loaded = uav_scenario::parse(text, path, count, seed)?;
    let design = loaded.design()?;
    Ok((loaded, design))
}

pub fn design(path: &Path, text: &str, as_json: bool) -> Result<(), ScenarioError> {
    let (loaded, d) = load(path, text, None, None)?;
    let delays = d.delays.as_ref().map(|dl| {
        json!({
            "measure": dl.timing.measure,
            "apply": dl.timing.apply,
            "shift": dl.shift,
            "position_error": dl.position_error,
            "position_margins": dl.margins,
        })
    });
    let v = json!({
        "scenario": loaded.scenario.name,
        "uavs": loaded.spec.starts.len(),
        "delays": delays,
        "position_margin": d.margin,
        "axis_speed": d.axis_speed,
        "axis_force": d.axis_force,
        "interval_dip": d.interval_dip(),
        "step_displacement": d.step_displacement(),
        "goals": loaded.spec.goals,
        "prediction_error": loaded.spec.prediction_error,
        "rovers": loaded.rovers.as_ref().map(|r| json!({
            "max_speed": r.motion.limits.max_speed,
            "max_turn_rate_deg": r.motion.limits.max_turn_rate.to_degrees(),
            "max_speed_rate": r.motion.limits.max_speed_rate,
            "conversion": format!("{:?}", r.steering.conversion).to_lowercase(),
        })),
    });
    if as_json {
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
        return Ok(());
    }
    let noun = noun(&loaded);
    println!(
        "scenario   {}  ({}), {} {noun}s",
        loaded.scenario.name,
        loaded.file.display(),
        loaded.spec.starts.len()
    );
    if let Some(r) = &loaded.rovers {
        let l = &r.motion.limits;
        println!(
            "rovers (Section 6.3): unicycles, speed ≤ {} m/s (plans: {} m/s), turn rate ≤ {:.1}°/s, speed rate ≤ {} m/s², {:?} conversion",
            l.max_speed,
            loaded.spec.vehicle.max_speed,
            l.max_turn_rate.to_degrees(),
            l.max_speed_rate,
            r.steering.conversion
        );
    }
    if let Some([er, ev]) = loaded.spec.prediction_error {
        println!("prediction errors W (stated): ±{er} m, ±{ev} m/s per axis");
    }
    println!(
        "position margins a(j) (4.7): {:?}",
        d.margin.iter().take(4).collect::<Vec<_>>()
    );
    if let Some(dl) = &d.delays {
        println!(
            "with delays (Algorithm 4.2): pair rows at the common instant t̄_last = {:.3}",
            dl.timing.apply.last().copied().unwrap_or(0.0)
        );
        for p in 0..dl.shift.len() {
            println!(
                "  {noun} {p}: measured at {:.3}, commanded at {:.3}; Δ_p = {:.3}, ε_p = {:.4}, a_p(1..3) = {:?}",
                dl.timing.measure[p],
                dl.timing.apply[p],
                dl.shift[p],
                dl.position_error[p],
                dl.margins[p].iter().skip(1).take(3).map(|a| (a * 1e4).round() / 1e4).collect::<Vec<_>>()
            );
        }
    }
    println!(
        "separation: L = {}, plans keep L′ = {} at the samples; between samples the dip is at most {:.4}",
        loaded.spec.separation,
        loaded.spec.plan_separation,
        d.interval_dip()
    );
    Ok(())
}

fn method_of(a: &SimArgs, loaded: &UavLoaded) -> Result<UavMethod, ScenarioError> {
    if loaded.timing.is_some() && a.method.as_deref() == Some("centralized") {
        return Err(ScenarioError::Field {
            file: a.scenario.clone(),
            field: "--method".into(),
            reason: "[run.timing] describes each UAV planning in its own slot (Algorithm 4.2): decentralized only"
                .into(),
        });
    }
    if loaded.timing.is_some() {
        return Ok(UavMethod::Decentralized);
    }
    Ok(match a.method.as_deref() {
        None => loaded.scenario.sim.method,
        Some("centralized") => UavMethod::Centralized,
        Some("decentralized") => UavMethod::Decentralized,
        Some(other) => {
            return Err(ScenarioError::Field {
                file: a.scenario.clone(),
                field: "--method".into(),
                reason: format!("unknown method `{other}`; expected centralized or decentralized"),
            })
        }
    })
}

fn run_one(
    loaded: &UavLoaded,
    d: &UavTeamDesign,
    method: UavMethod,
    steps: usize,
    mode: mpc::sets::SampleMode,
    seed: u64,
) -> dmpc_runtime::Result<UavTeamRun> {
    let r = UavRunSettings {
        max_steps: steps,
        mode,
        seed,
        first: loaded.first,
        settings: loaded.settings,
        goal_changes: &loaded.goal_changes,
    };
    let (changes, mode) = (r.goal_changes.to_vec(), r.mode);
    if let Some(rovers) = &loaded.rovers {
        // [rovers]: Algorithm 6.2 on unicycle rovers (with [run.timing])
        let kind = rovers.planners(d.clone(), changes.clone(), r.first, r.settings);
        return decentralized(d, &kind, &rovers.plant(d.clone(), changes, mode)?, &r);
    }
    if method == UavMethod::Centralized && d.delays.is_none() {
        return Ok(mpc::uav_team::simulate_uav_centralized(d, &r)?);
    }
    // decentralized; with [run.timing] Algorithm 4.2 (`method_of` refuses centralized)
    let kind = UavTeam::new(d.clone(), changes.clone(), r.first, r.settings);
    decentralized(d, &kind, &TrueUavTeam::new(d.clone(), changes, mode)?, &r)
}

/// Algorithm 4.1 (4.2, 6.2) for a UAV or rover team: the protocol's machines on the
/// simulator, lockstep, the run read in the UAV team's terms.
fn decentralized<K: TeamKind, T: TrueTeam>(
    d: &UavTeamDesign,
    kind: &K,
    world: &T,
    r: &UavRunSettings<'_>,
) -> dmpc_runtime::Result<UavTeamRun>
where
    T::Report: KindReport<Summary = UavSummary>,
{
    let run = dmpc_runtime::sim::lockstep(kind, world, r.max_steps, r.seed)?;
    Ok(UavTeamRun::from_run(d, run))
}

/// The prediction errors of runs with delays: the largest position and velocity
/// components, and (with a stated W, half-widths (position, velocity)) how many of the
/// errors lie outside it. `null` when the runs have none.
fn prediction_summary(runs: &[UavTeamRun], stated: Option<[f64; 2]>) -> serde_json::Value {
    let errors: Vec<&Vec<f64>> = runs
        .iter()
        .flat_map(|r| r.prediction_errors.iter().map(|(_, _, e)| e))
        .collect();
    if errors.is_empty() {
        return serde_json::Value::Null;
    }
    let amax = |e: &[f64]| e.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let (pos, vel) = errors.iter().fold((0.0f64, 0.0f64), |(p, v), e| {
        (p.max(amax(&e[..2])), v.max(amax(&e[2..])))
    });
    let outside = stated.map(|[wr, wv]| {
        errors
            .iter()
            .filter(|e| amax(&e[..2]) > wr || amax(&e[2..]) > wv)
            .count()
    });
    json!({
        "samples": errors.len(),
        "max_position": pos,
        "max_velocity": vel,
        "outside_w": outside,
    })
}

fn stats(v: &[f64]) -> serde_json::Value {
    if v.is_empty() {
        return json!({"min": null, "mean": null, "max": null, "std": null});
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    json!({
        "min": v.iter().copied().fold(f64::INFINITY, f64::min),
        "mean": mean,
        "max": v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        "std": var.sqrt(),
    })
}

/// The computation time of the second step (Section 4.7.1): the centralized solve, or
/// the sum of the subproblems (solved in sequence).
fn second_step_time(r: &UavTeamRun) -> Option<f64> {
    r.solve_times.get(1).map(|t| t.iter().sum())
}

pub fn sim(a: &SimArgs, text: &str) -> Result<(), ScenarioError> {
    let (loaded, d) = load(&a.scenario, text, None, None)?;
    let method = method_of(a, &loaded)?;
    let s = &loaded.scenario.sim;
    let SimRun {
        runs,
        steps,
        seed,
        mode,
    } = a.resolve(s.runs, s.max_steps, s.seed, s.disturbance)?;
    // random starts (Section 6.3's rovers): every run is its own placement
    let placements = match loaded.scenario.uav_team.start_region {
        Some(_) => (0..runs)
            .map(|i| {
                let base = loaded.scenario.uav_team.instance_seed;
                load(&a.scenario, text, None, Some(base + i as u64))
            })
            .collect::<Result<Vec<_>, _>>()?,
        None => Vec::new(),
    };
    let results: Vec<UavTeamRun> = (0..runs)
        .map(|i| {
            let (l, d) = placements.get(i).map_or((&loaded, &d), |(l, d)| (l, d));
            run_one(l, d, method, steps, mode, mpc::simulate::run_seed(seed, i))
        })
        .collect::<dmpc_runtime::Result<_>>()
        .map_err(|e| design_error(&a.scenario, e))?;
    let np = loaded.spec.starts.len();
    let times: Vec<f64> = results.iter().filter_map(second_step_time).collect();
    let prediction = prediction_summary(&results, loaded.spec.prediction_error);
    let v = json!({
        "scenario": loaded.scenario.name,
        "method": method,
        "uavs": np,
        "runs": runs,
        "infeasible": results.iter().filter(|r| r.infeasible_at.is_some()).count(),
        "reached_goal": results.iter().map(|r| r.arrived_at.iter().filter(|a| a.is_some()).count()).sum::<usize>(),
        "separation_violations": results.iter().map(|r| r.separation_violations).sum::<usize>(),
        "min_sample_separation": results.iter().map(|r| r.min_sample_separation).fold(f64::INFINITY, f64::min),
        "min_continuous_separation": results.iter().map(|r| r.min_continuous_separation).fold(f64::INFINITY, f64::min),
        "true_violations": results.iter().map(|r| r.true_violations).sum::<usize>(),
        "second_step_time_s": stats(&times),
        "flight_steps": results.iter().map(|r| r.arrived_at.clone()).collect::<Vec<_>>(),
        "fallbacks": results.iter().map(|r| r.fallbacks).sum::<usize>(),
        "prediction_error": prediction,
    });
    if let Some(path) = &a.plot {
        if placements.is_empty() {
            write_paths(path, &loaded, &results[0])
        } else {
            write_panels(path, &placements, &results)
        }
        .map_err(|e| plot_error(path, e))?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
        return Ok(());
    }
    println!(
        "scenario   {}  ({method:?} MPC, {np} UAVs), {runs} runs",
        loaded.scenario.name
    );
    println!(
        "reached the goal {} of {}; infeasible runs {}; separation violations {} (min separation {:.3} at the samples, {:.3} between them; L = {}, L′ = {})",
        v["reached_goal"], runs * np, v["infeasible"], v["separation_violations"],
        v["min_sample_separation"].as_f64().unwrap_or(f64::NAN),
        v["min_continuous_separation"].as_f64().unwrap_or(f64::NAN),
        loaded.spec.separation, loaded.spec.plan_separation
    );
    if let Some(w) = loaded.spec.prediction_error {
        let p = &v["prediction_error"];
        println!(
            "prediction errors (Algorithm 4.2): largest {:.3} m, {:.3} m/s against the stated W of {} m, {} m/s; {} of {} outside W",
            p["max_position"].as_f64().unwrap_or(f64::NAN),
            p["max_velocity"].as_f64().unwrap_or(f64::NAN),
            w[0], w[1], p["outside_w"], p["samples"]
        );
    }
    println!(
        "second-step computation time: mean {:.3} s (min {:.3}, max {:.3}); fallbacks {}",
        v["second_step_time_s"]["mean"].as_f64().unwrap_or(f64::NAN),
        v["second_step_time_s"]["min"].as_f64().unwrap_or(f64::NAN),
        v["second_step_time_s"]["max"].as_f64().unwrap_or(f64::NAN),
        v["fallbacks"]
    );
    Ok(())
}

/// Options of `dmpc study` for UAV teams.
pub struct StudyOptions<'a> {
    pub sizes: &'a [usize],
    pub instances: usize,
    /// Largest team solved centrally too (CMPC grows fast; the thesis stopped at 5).
    pub centralized_max: usize,
    pub json: bool,
    pub plot: Option<&'a Path>,
}

/// CMPC vs DMPC on the same instances (Section 4.7): Table 4.2 and Fig. 4-9.
pub fn study(path: &Path, text: &str, o: &StudyOptions) -> Result<(), ScenarioError> {
    let mut rows = Vec::new();
    let mut examples = Vec::new();
    for &size in o.sizes {
        let mut cm_t = Vec::new();
        let mut dm_t = Vec::new();
        let mut diffs = Vec::new();
        let (mut infeasible, mut reached, mut violations) = (0usize, 0usize, 0usize);
        for inst in 0..o.instances {
            let (loaded, d) = load(path, text, Some(size), Some(1 + inst as u64))?;
            let s = &loaded.scenario.sim;
            let seed = mpc::simulate::run_seed(s.seed, inst);
            let dm = run_one(
                &loaded,
                &d,
                UavMethod::Decentralized,
                s.max_steps,
                s.disturbance,
                seed,
            )
            .map_err(|e| design_error(path, e))?;
            infeasible += usize::from(dm.infeasible_at.is_some());
            reached += dm.arrived_at.iter().filter(|a| a.is_some()).count();
            violations += dm.separation_violations;
            dm_t.extend(second_step_time(&dm));
            if size <= o.centralized_max {
                let cm = run_one(
                    &loaded,
                    &d,
                    UavMethod::Centralized,
                    s.max_steps,
                    s.disturbance,
                    seed,
                )
                .map_err(|e| design_error(path, e))?;
                infeasible += usize::from(cm.infeasible_at.is_some());
                violations += cm.separation_violations;
                cm_t.extend(second_step_time(&cm));
                for (a, b) in dm.arrived_at.iter().zip(&cm.arrived_at) {
                    if let (Some(a), Some(b)) = (a, b) {
                        diffs.push(*a as f64 - *b as f64);
                    }
                }
            }
            if inst == 0 {
                examples.push((size, loaded, dm));
            }
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let row = json!({
            "size": size,
            "instances": o.instances,
            "cmpc_time_s": stats(&cm_t),
            "dmpc_time_s": stats(&dm_t),
            "flight_time_diff_steps": if diffs.is_empty() { json!({"mean": null, "min": null, "max": null}) } else { json!({
                "mean": mean(&diffs),
                "min": diffs.iter().copied().fold(f64::INFINITY, f64::min),
                "max": diffs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            })},
            "separation_violations": violations,
            "infeasible": infeasible,
            "reached_goal": reached,
        });
        if !o.json {
            println!(
                "P = {size:>2}: DMPC second step mean {:.3} s (max {:.3}); CMPC mean {}; flight-time difference DMPC − CMPC mean {}; reached {reached} of {}; infeasible {infeasible}; separation violations {violations}",
                row["dmpc_time_s"]["mean"].as_f64().unwrap_or(f64::NAN),
                row["dmpc_time_s"]["max"].as_f64().unwrap_or(f64::NAN),
                row["cmpc_time_s"]["mean"].as_f64().map_or("—".into(), |t| format!("{t:.3} s")),
                row["flight_time_diff_steps"]["mean"].as_f64().map_or("—".into(), |t| format!("{t:.2} steps")),
                size * o.instances,
            );
        }
        rows.push(row);
    }
    if let Some(p) = o.plot {
        write_examples(p, &examples).map_err(|e| plot_error(p, e))?;
    }
    if o.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({"sizes": rows})).expect("json")
        );
    }
    Ok(())
}

type Plot = Result<(), String>;

/// The figure's data from an in-process run (the goals in force at its end, the closest
/// sampled approach the referee found).
/// What the team's vehicles are called in text and legends.
fn noun(loaded: &UavLoaded) -> &'static str {
    if loaded.rovers.is_some() {
        "rover"
    } else {
        "UAV"
    }
}

fn figure(title: String, loaded: &UavLoaded, run: &UavTeamRun) -> crate::plot::PlanarPaths {
    crate::plot::PlanarPaths {
        title,
        noun: noun(loaded),
        positions: run.positions.clone(),
        goals: run.goals.clone(),
        goal_tolerance: Some(loaded.spec.goal_tolerance),
        arrived_at: run.arrived_at.clone(),
        separation: Some(loaded.spec.separation),
        closest: run
            .closest
            .map(|(k, [p, q])| (k, p, q, run.min_sample_separation)),
        min_continuous: Some(run.min_continuous_separation),
    }
}

fn write_paths(path: &Path, loaded: &UavLoaded, run: &UavTeamRun) -> Plot {
    let root = SVGBackend::new(path, (760, 760)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let title = format!(
        "{}: true paths, ● start, ▲ arrival, □ goal box",
        loaded.scenario.name
    );
    crate::plot::draw_paths(&root, &figure(title, loaded, run), true)?;
    root.present().map_err(|e| e.to_string())
}

/// Figs. 6-12 and 6-13: one panel per run, (a), (b), …
fn write_panels(path: &Path, placed: &[(UavLoaded, UavTeamDesign)], runs: &[UavTeamRun]) -> Plot {
    let cols = runs.len().clamp(1, 4);
    let rows = runs.len().div_ceil(cols).max(1);
    let root = SVGBackend::new(path, (360 * cols as u32, 360 * rows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let letters = "abcdefghijklmnopqrstuvwxyz";
    for (i, (area, ((loaded, _), run))) in root
        .split_evenly((rows, cols))
        .iter()
        .zip(placed.iter().zip(runs))
        .enumerate()
    {
        let tag = letters.chars().nth(i % 26).unwrap_or('?');
        crate::plot::draw_paths(area, &figure(format!("({tag})"), loaded, run), false)?;
    }
    root.present().map_err(|e| e.to_string())
}

/// Fig. 4-6: one instance of each size.
fn write_examples(path: &Path, ex: &[(usize, UavLoaded, UavTeamRun)]) -> Plot {
    let cols = ex.len().clamp(1, 3);
    let rows = ex.len().div_ceil(cols).max(1);
    let root = SVGBackend::new(path, (420 * cols as u32, 420 * rows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    for (area, (size, loaded, run)) in root.split_evenly((rows, cols)).iter().zip(ex) {
        crate::plot::draw_paths(
            area,
            &figure(format!("{size} UAVs (DMPC)"), loaded, run),
            false,
        )?;
    }
    root.present().map_err(|e| e.to_string())
}
