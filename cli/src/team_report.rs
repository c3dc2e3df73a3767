//! `dmpc design` / `dmpc sim` for team scenarios (decentralized MPC, thesis Ch. 4).

use crate::common::{design_error, SimArgs, SimRun};
use crate::mass_scenario::{self, MassLoaded};
use crate::scenario::ScenarioError;
use dmpc_runtime::closed_loop::monte_carlo_team;
use indicatif::{ProgressBar, ProgressStyle};
use mpc::dmpc::{Method, TeamDesign, TeamSimConfig};
use mpc::sets::SampleMode;
use mpc::summary::percentile;
use serde_json::json;
use std::path::Path;

fn load(path: &Path, text: &str) -> Result<(MassLoaded, TeamDesign), ScenarioError> {
    let loaded = mass_scenario::parse(text, path)?;
    let team = TeamDesign::new(&loaded.spec, &loaded.order).map_err(|e| design_error(path, e))?;
    Ok((loaded, team))
}

pub fn design(path: &Path, text: &str, as_json: bool) -> Result<(), ScenarioError> {
    let (loaded, team) = load(path, text)?;
    let comm = team.communication().map_err(|e| design_error(path, e))?;
    let sets: Vec<serde_json::Value> = team
        .order
        .iter()
        .enumerate()
        .map(|(k, &p)| {
            let o = &team.subproblem(p).outputs;
            json!({"position": k, "subsystem": p, "offsets": o.offsets.iter().map(|q| q.iter().copied().collect::<Vec<f64>>()).collect::<Vec<_>>()})
        })
        .collect();
    if as_json {
        let v = json!({
            "scenario": loaded.scenario.name,
            "subsystems": team.num_subsystems(),
            "order": team.order,
            "rows": team.spec.constraints.polytope.p.row_iter().map(|r| r.iter().copied().collect::<Vec<f64>>()).collect::<Vec<_>>(),
            "sets": sets,
            "centralized_offsets": team.centralized.outputs.offsets.iter().map(|q| q.iter().copied().collect::<Vec<f64>>()).collect::<Vec<_>>(),
            "communication": {"relevant": comm.relevant, "shared": comm.shared},
        });
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
        return Ok(());
    }
    println!(
        "scenario   {}  ({}), team of {}",
        loaded.scenario.name,
        loaded.file.display(),
        team.num_subsystems()
    );
    if !loaded.scenario.description.is_empty() {
        println!("           {}", loaded.scenario.description);
    }
    println!(
        "planning order {:?}; horizon N = {}",
        team.order, team.spec.horizon
    );
    let label = |p: usize| match loaded.scenario.subsystem.get(p).map(|s| s.name.as_str()) {
        Some(n) if !n.is_empty() => format!("{p} ({n})"),
        _ => p.to_string(),
    };
    let fmt = |v: &nalgebra::DVector<f64>| {
        format!(
            "[{}]",
            v.iter()
                .map(|x| format!("{:.4}", x + 0.0))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    for (k, &p) in team.order.iter().enumerate() {
        println!(
            "\nY_{}(j) for subsystem {} (position {k}, eq. 4.7): offsets q(j) of the shared rows P",
            k + 1,
            label(p)
        );
        let o = &team.subproblem(p).outputs;
        for (j, q) in o.offsets.iter().enumerate() {
            if j > 0 && *q == o.offsets[j - 1] {
                continue;
            }
            println!("  q({j:>2}) = {}", fmt(q));
        }
    }
    println!("\ncommunication (Remark 4.2): rows each subsystem sends and receives");
    for (p, rows) in comm.shared.iter().enumerate() {
        println!(
            "  subsystem {}: uses rows {:?}, exchanges rows {rows:?}",
            label(p),
            comm.relevant[p]
        );
    }
    Ok(())
}

pub fn sim(a: &SimArgs, text: &str) -> Result<(), ScenarioError> {
    let (mut loaded, team) = load(&a.scenario, text)?;
    if let Some(kind) = a.solver {
        loaded.scenario.solver.kind = kind;
    }
    if a.nominal {
        return Err(ScenarioError::Field {
            file: a.scenario.clone(),
            field: "--nominal".into(),
            reason: "applies to single-system scenarios only".into(),
        });
    }
    if let Some(t) = &loaded.timed {
        return sim_timed(a, &loaded, t);
    }
    let method = match a.method.as_deref() {
        None => loaded.scenario.sim.method,
        Some(m) => m.parse::<Method>().map_err(|reason| ScenarioError::Field {
            file: a.scenario.clone(),
            field: "--method".into(),
            reason,
        })?,
    };
    let sim = &loaded.scenario.sim;
    let SimRun {
        runs,
        steps,
        seed,
        mode,
    } = a.resolve(sim.runs, sim.steps, sim.seed, sim.disturbance)?;
    let cfg = TeamSimConfig {
        method,
        x0: loaded.x0.clone(),
        steps,
        mode,
        settings: loaded.solver_settings(),
        reorder: loaded.run.reorder.clone(),
    };
    let bar = ProgressBar::new(runs as u64);
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] running {len} team runs")
            .expect("template"),
    );
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let results =
        monte_carlo_team(&team, &cfg, runs, seed).map_err(|e| design_error(&a.scenario, e))?;
    bar.finish_and_clear();
    let v = serde_json::to_value(mpc::summary::TeamSummary::of(
        &results,
        team.num_subsystems(),
        method,
        steps,
    ))
    .expect("a summary serializes");
    if let Some(path) = &a.plot {
        // a [masses] family's pairwise limit |x_a − x_b| ≤ separation (Section 4.5)
        let limit = loaded.scenario.masses.as_ref().map(|m| m.separation);
        crate::plot::write_team(path, &loaded.scenario.name, &results, limit)
            .map_err(|e| crate::common::plot_error(path, e))?;
    }
    if let Some(path) = &a.log {
        let text: String = results
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let mut v = serde_json::to_value(r).expect("serialisable");
                v["run"] = json!(i);
                format!("{}\n", serde_json::to_string(&v).expect("json"))
            })
            .collect();
        std::fs::write(path, text).map_err(|e| ScenarioError::Write {
            file: path.clone(),
            reason: e.to_string(),
        })?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
    } else {
        println!(
            "scenario   {}  ({} MPC, team of {})",
            loaded.scenario.name,
            json_str(&v["method"]),
            team.num_subsystems()
        );
        println!("runs       {} x {} steps", v["runs"], v["steps"]);
        println!("infeasible {} runs; {} true-constraint violations; max coupled output {:.4} of its bound", v["infeasible_runs"], v["true_violations"], v["max_coupled"].as_f64().unwrap_or(f64::NAN));
        println!(
            "fallbacks  {}; centralized solves after the start {}",
            v["fallbacks"], v["centralized_solves_after_start"]
        );
        println!(
            "energy     total Σu² mean per run {:.4}",
            v["control_energy"]["mean_per_run"]
                .as_f64()
                .unwrap_or(f64::NAN)
        );
        for (p, s) in v["per_subsystem"]
            .as_array()
            .expect("array")
            .iter()
            .enumerate()
        {
            println!(
                "  subsystem {p}: energy {:.4}, RMS(u) {:.4}, solve time median {:.1} us, p99 {:.1} us",
                s["control_energy"].as_f64().unwrap_or(f64::NAN),
                s["rms_u"].as_f64().unwrap_or(f64::NAN),
                s["solve_time_us"]["median"].as_f64().unwrap_or(f64::NAN),
                s["solve_time_us"]["p99"].as_f64().unwrap_or(f64::NAN)
            );
        }
    }
    Ok(())
}

fn json_str(v: &serde_json::Value) -> String {
    v.as_str().unwrap_or_default().to_string()
}

#[derive(clap::Args)]
pub struct ScaleArgs {
    /// A team scenario with a `[masses]` family (its `count` is replaced by each size).
    pub scenario: std::path::PathBuf,
    /// Team sizes, comma separated.
    #[arg(long, value_delimiter = ',', default_values_t = vec![2usize, 4, 6, 8, 12, 16])]
    pub sizes: Vec<usize>,
    #[arg(long, default_value_t = 40)]
    pub steps: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long)]
    pub json: bool,
    /// Write the time and RMS(u) plots to this SVG file.
    #[arg(long)]
    pub plot: Option<std::path::PathBuf>,
}

/// Median of finite values.
fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    v.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
    percentile(&v, 0.5)
}

pub fn scale(a: &ScaleArgs) -> Result<(), ScenarioError> {
    let text = crate::scenario::read(&a.scenario)?;
    // fails early, with the file and field, on a scenario without [masses]
    crate::mass_scenario::with_vehicles(&text, &a.scenario, 1)?;
    if a.sizes.is_empty() || a.steps < 2 {
        return Err(ScenarioError::Field {
            file: a.scenario.clone(),
            field: "--sizes/--steps".into(),
            reason: "need at least one size and 2 steps".into(),
        });
    }
    let mut rows = Vec::new();
    for &p in &a.sizes {
        let text = crate::mass_scenario::with_vehicles(&text, &a.scenario, p)?;
        let (loaded, team) = load(&a.scenario, &text)?;
        let mut entry = json!({"subsystems": p});
        for method in [Method::Centralized, Method::Decentralized] {
            let cfg = TeamSimConfig {
                method,
                x0: loaded.x0.clone(),
                steps: a.steps,
                mode: SampleMode::Uniform,
                settings: loaded.solver_settings(),
                reorder: loaded.run.reorder.clone(),
            };
            let run = dmpc_runtime::closed_loop::simulate_team(&team, &cfg, a.seed)
                .map_err(|e| design_error(&a.scenario, e))?;
            // per-step time: the one centralized solve, or the sum of the subproblems (solved in sequence)
            let per_step: Vec<f64> = run
                .solve_time_us
                .iter()
                .skip(1)
                .map(|t| {
                    if method == Method::Centralized {
                        t[0]
                    } else {
                        t.iter().sum()
                    }
                })
                .collect();
            let steps = run.controls.len().max(1) as f64;
            let rms: Vec<f64> = run
                .control_energy
                .iter()
                .map(|e| (e / steps).sqrt())
                .collect();
            let key = if method == Method::Centralized {
                "centralized"
            } else {
                "decentralized"
            };
            entry[key] = json!({
                "step_time_us_median": median(per_step),
                "rms_u": rms,
                "infeasible": run.infeasible_at.is_some(),
                "true_violations": run.true_violations,
            });
        }
        if !a.json {
            println!(
                "P = {p:>2}: step time centralized {:>9.1} us, decentralized {:>9.1} us (ratio {:.2}); mean RMS(u) {:.4} vs {:.4}",
                entry["centralized"]["step_time_us_median"].as_f64().unwrap_or(f64::NAN),
                entry["decentralized"]["step_time_us_median"].as_f64().unwrap_or(f64::NAN),
                entry["decentralized"]["step_time_us_median"].as_f64().unwrap_or(f64::NAN) / entry["centralized"]["step_time_us_median"].as_f64().unwrap_or(f64::NAN),
                mean(&entry["centralized"]["rms_u"]),
                mean(&entry["decentralized"]["rms_u"]),
            );
        }
        rows.push(entry);
    }
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({"sizes": rows})).expect("json")
        );
    }
    if let Some(path) = &a.plot {
        crate::plot::write_scale(path, &rows).map_err(|e| crate::common::plot_error(path, e))?;
    }
    Ok(())
}

fn mean(v: &serde_json::Value) -> f64 {
    let xs: Vec<f64> = v
        .as_array()
        .map(|a| a.iter().filter_map(|x| x.as_f64()).collect())
        .unwrap_or_default();
    xs.iter().sum::<f64>() / xs.len().max(1) as f64
}

/// `dmpc sim` of a `[run.timing]` team: Algorithm 4.2 and, on the same seeds, the
/// baseline that ignores the delays (thesis Section 4.8).
fn sim_timed(
    a: &SimArgs,
    loaded: &MassLoaded,
    t: &mass_scenario::Timed,
) -> Result<(), ScenarioError> {
    use rayon::prelude::*;
    if a.method.as_deref().is_some_and(|m| m != "decentralized") {
        return Err(ScenarioError::Field {
            file: a.scenario.clone(),
            field: "--method".into(),
            reason: "a [run.timing] team runs decentralized MPC (Algorithm 4.2)".into(),
        });
    }
    let sim = &loaded.scenario.sim;
    let SimRun {
        runs,
        steps,
        seed,
        mode,
    } = a.resolve(sim.runs, sim.steps, sim.seed, sim.disturbance)?;
    let mut out = serde_json::Map::new();
    for (key, compensate) in [("algorithm_4_2", true), ("delay_ignored", false)] {
        let results: Vec<mpc::dmpc::delays::DelayedTeamRun> = (0..runs)
            .into_par_iter()
            .map(|i| {
                dmpc_runtime::closed_loop::simulate_delayed_team(
                    &t.team,
                    compensate,
                    &loaded.x0,
                    steps,
                    mode,
                    mpc::simulate::run_seed(seed, i),
                )
            })
            .collect::<dmpc_runtime::Result<_>>()
            .map_err(|e| design_error(&a.scenario, e))?;
        out.insert(
            key.into(),
            json!({
                "infeasible_runs": results.iter().filter(|r| r.infeasible_at.is_some()).count(),
                "first_infeasible_step": results.iter().filter_map(|r| r.infeasible_at).min(),
                "true_violations": results.iter().map(|r| r.true_violations).sum::<usize>(),
                "max_coupled": results.iter().map(|r| r.max_coupled).fold(f64::NEG_INFINITY, f64::max),
                "max_prediction_error": results.iter().map(|r| r.max_prediction_error()).fold(0.0, f64::max),
            }),
        );
    }
    let tm = &t.team.timing;
    let v = json!({
        "scenario": loaded.scenario.name,
        "runs": runs,
        "steps": steps,
        "measure": tm.measure,
        "apply": tm.apply,
        "compensate": t.compensate,
        "results": out,
    });
    if a.json {
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
        return Ok(());
    }
    println!(
        "scenario   {}  (Algorithm 4.2, team of {}), {runs} runs x {steps} steps",
        loaded.scenario.name,
        tm.measure.len()
    );
    println!(
        "timing     measure t_p {:?}, apply t̄_p {:?} (fractions of the step)",
        tm.measure, tm.apply
    );
    for (key, label) in [
        ("algorithm_4_2", "Algorithm 4.2 "),
        ("delay_ignored", "delay ignored "),
    ] {
        let r = &v["results"][key];
        println!(
            "{label} infeasible runs {}{}, true violations {}, max coupled {:.4}, max prediction error {:.4}",
            r["infeasible_runs"],
            r["first_infeasible_step"]
                .as_u64()
                .map(|k| format!(" (first at step {k})"))
                .unwrap_or_default(),
            r["true_violations"],
            r["max_coupled"].as_f64().unwrap_or(f64::NAN),
            r["max_prediction_error"].as_f64().unwrap_or(f64::NAN)
        );
    }
    Ok(())
}
