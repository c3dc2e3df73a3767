//! `dmpc design` / `dmpc sim` for variable-horizon scenarios (thesis Sections 2.6–2.7,
//! Algorithm 2.2): the tightened target and obstacle sets, λ and N_max of Theorem 2.4,
//! and Monte Carlo runs (Figs. 2-12 to 2-14).

use crate::common::{design_error, plot_error, SimArgs, SimRun};
use crate::scenario::ScenarioError;
use dmpc_scenario::vh_scenario::{self, VhLoaded};
use indicatif::{ProgressBar, ProgressStyle};
use mpc::sets::SampleMode;
use mpc::summary::percentile;
use mpc::variable_horizon::{simulate_vh, VhController, VhDesign, VhRun};
use plotters::prelude::*;
use serde_json::json;
use std::path::Path;

fn load(path: &Path, text: &str) -> Result<(VhLoaded, VhDesign), ScenarioError> {
    let loaded = vh_scenario::parse(text, path)?;
    let design = VhDesign::new(&loaded.spec).map_err(|e| design_error(path, e))?;
    Ok((loaded, design))
}

fn vec(v: &nalgebra::DVector<f64>) -> Vec<f64> {
    v.iter().copied().collect()
}

pub fn design(path: &Path, text: &str, as_json: bool) -> Result<(), ScenarioError> {
    let (loaded, design) = load(path, text)?;
    let mut ctl = VhController::new(design.clone(), loaded.first);
    let first = ctl.step(&loaded.x0).map_err(|e| ScenarioError::Design {
        file: path.to_path_buf(),
        reason: format!("no feasible plan from sim.x0 (Theorem 2.3 needs a feasible start): {e}"),
    })?;
    let n = design.spec.horizon;
    let v = json!({
        "scenario": loaded.scenario.name,
        "horizon": n,
        "gamma": design.spec.gamma,
        "lambda": design.lambda,
        "input_box": {"lower": vec(&design.input_box.0), "upper": vec(&design.input_box.1)},
        "constraint_offsets": design.outputs.offsets.iter().map(vec).collect::<Vec<_>>(),
        "target_offsets": design.target_offsets.iter().map(vec).collect::<Vec<_>>(),
        "obstacle_offsets": design.obstacle_offsets.iter().map(|o| o.iter().map(vec).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "first_cost": first.plan.cost,
        "first_arrival": first.plan.arrival,
        "n_max": design.completion_bound(first.plan.cost),
        "binaries": first.binaries,
        "first_solve_ms": first.solve_time * 1e3,
    });
    if as_json {
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
        return Ok(());
    }
    println!(
        "scenario   {}  ({})",
        loaded.scenario.name,
        loaded.file.display()
    );
    if !loaded.scenario.description.is_empty() {
        println!("           {}", loaded.scenario.description);
    }
    println!(
        "variable-horizon MPC (Algorithm 2.2): N ≤ {n}, γ = {}, λ (2.56) = {:.4}",
        design.spec.gamma, design.lambda
    );
    println!(
        "input box  {:?} … {:?}",
        design.input_box.0.as_slice(),
        design.input_box.1.as_slice()
    );
    println!(
        "Y(0) → Y(N) offsets  {:?} → {:?}",
        design.outputs.offsets[0].as_slice(),
        design.outputs.offsets[n].as_slice()
    );
    println!(
        "Q(0) → Q(N+1) offsets {:?} → {:?}",
        design.target_offsets[0].as_slice(),
        design.target_offsets[n + 1].as_slice()
    );
    for (k, o) in design.obstacle_offsets.iter().enumerate() {
        println!(
            "obstacle {k}: faces {:?} enlarged to {:?} at step N",
            o[0].as_slice(),
            o[n].as_slice()
        );
    }
    println!(
        "from x0: J* = {:.4}, arrival N(0) = {}, N_max (Theorem 2.4) = {:?}; {} binaries, solved in {:.1} ms",
        first.plan.cost,
        first.plan.arrival,
        design.completion_bound(first.plan.cost),
        first.binaries,
        first.solve_time * 1e3
    );
    Ok(())
}

pub fn sim(a: &SimArgs, text: &str) -> Result<(), ScenarioError> {
    let (mut loaded, _) = load(&a.scenario, text)?;
    if a.method.is_some() {
        return Err(ScenarioError::Field {
            file: a.scenario.clone(),
            field: "--method".into(),
            reason: "applies to team scenarios only".into(),
        });
    }
    loaded.spec.robust = !a.nominal;
    let design = VhDesign::new(&loaded.spec).map_err(|e| design_error(&a.scenario, e))?;
    let sim = &loaded.scenario.sim;
    let SimRun {
        runs,
        steps,
        seed,
        mode,
    } = a.resolve(sim.runs, sim.max_steps, sim.seed, sim.disturbance)?;
    let bar = ProgressBar::new(runs as u64);
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {pos}/{len} runs")
            .expect("template"),
    );
    let results = monte_carlo(&design, &loaded, runs, steps, mode, seed, &bar)
        .map_err(|e| design_error(&a.scenario, e))?;
    bar.finish_and_clear();
    let v = summarize(&design, &results);
    if let Some(path) = &a.plot {
        write_plot(path, &loaded, &design, &results).map_err(|e| plot_error(path, e))?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
        return Ok(());
    }
    println!(
        "scenario   {}  ({} variable-horizon MPC), {runs} runs, at most {steps} steps",
        loaded.scenario.name,
        if a.nominal { "nominal" } else { "robust" }
    );
    println!(
        "reached the target {} of {runs} (within N_max: {}); infeasible {}; true-constraint violations {}; obstacle violations {} (paths between samples: {})",
        v["reached"], v["reached_within_n_max"], v["infeasible_runs"], v["true_violations"], v["obstacle_violations"], v["path_incursions"]
    );
    println!(
        "cost decrease: worst J*(k+1) − J*(k) = {:.4} (λ = {:.4}: every step fell by at least λ: {})",
        v["worst_cost_change"].as_f64().unwrap_or(f64::NAN),
        design.lambda,
        v["cost_fell_by_lambda"]
    );
    println!(
        "arrival step median {} (min {}, max {}); solve time median {:.2} ms, p99 {:.2} ms; fallbacks {}",
        v["arrival_steps"]["median"],
        v["arrival_steps"]["min"],
        v["arrival_steps"]["max"],
        v["solve_time_ms"]["median"].as_f64().unwrap_or(f64::NAN),
        v["solve_time_ms"]["p99"].as_f64().unwrap_or(f64::NAN),
        v["fallbacks"]
    );
    Ok(())
}

/// Runs in parallel, run `i` on disturbance stream `run_seed(seed, i)`.
pub fn monte_carlo(
    design: &VhDesign,
    loaded: &VhLoaded,
    runs: usize,
    steps: usize,
    mode: SampleMode,
    seed: u64,
    bar: &ProgressBar,
) -> mpc::Result<Vec<VhRun>> {
    use rayon::prelude::*;
    // every run starts from the same state: solve the first step once
    let first = if VhController::new(design.clone(), loaded.first).reached(&loaded.x0) {
        None
    } else {
        VhController::new(design.clone(), loaded.first)
            .step(&loaded.x0)
            .ok()
    };
    (0..runs)
        .into_par_iter()
        .map(|i| {
            let r = simulate_vh(
                design,
                &loaded.x0,
                steps,
                mode,
                mpc::simulate::run_seed(seed, i),
                loaded.first,
                loaded.settings,
                first.as_ref(),
            );
            bar.inc(1);
            r
        })
        .collect()
}

pub fn summarize(design: &VhDesign, results: &[VhRun]) -> serde_json::Value {
    let mut arrivals: Vec<f64> = results
        .iter()
        .filter_map(|r| r.reached_at.map(|k| k as f64))
        .collect();
    arrivals.sort_by(f64::total_cmp);
    let mut times: Vec<f64> = results
        .iter()
        .flat_map(|r| r.solve_times.iter().map(|t| t * 1e3))
        .collect();
    times.sort_by(f64::total_cmp);
    let worst = results
        .iter()
        .map(|r| r.worst_cost_decrease(0.0))
        .fold(f64::NEG_INFINITY, f64::max);
    let within = results
        .iter()
        .filter(|r| {
            r.reached_at.is_some_and(|k| {
                r.costs
                    .first()
                    .and_then(|c| design.completion_bound(*c))
                    .is_some_and(|n| k <= n)
            })
        })
        .count();
    json!({
        "runs": results.len(),
        "reached": results.iter().filter(|r| r.reached_at.is_some()).count(),
        "reached_within_n_max": within,
        "infeasible_runs": results.iter().filter(|r| r.infeasible_at.is_some()).count(),
        "true_violations": results.iter().map(|r| r.true_violations).sum::<usize>(),
        "obstacle_violations": results.iter().map(|r| r.obstacle_violations).sum::<usize>(),
        // the straight path between samples entering an obstacle
        "path_incursions": results.iter().map(|r| r.path_incursions).sum::<usize>(),
        "lambda": design.lambda,
        // largest J*(k+1) − J*(k) over all runs and steps; ≤ −λ is Theorem 2.4's (2.58)
        "worst_cost_change": worst,
        "cost_fell_by_lambda": worst <= -design.lambda + 1e-9,
        "arrival_steps": {
            "median": percentile(&arrivals, 0.5),
            "min": arrivals.first().copied().unwrap_or(f64::NAN),
            "max": arrivals.last().copied().unwrap_or(f64::NAN),
        },
        "solve_time_ms": {"median": percentile(&times, 0.5), "p99": percentile(&times, 0.99), "max": times.last().copied().unwrap_or(f64::NAN)},
        "fallbacks": results.iter().map(|r| r.fallbacks).sum::<usize>(),
    })
}

/// What the first two states are, for the axes of the path plot.
fn plane_names(loaded: &VhLoaded) -> [&'static str; 2] {
    match loaded.scenario.system.as_ref().map(|s| s.model.as_str()) {
        Some("hill" | "hill-in-plane") => ["x[0]: radial position", "x[1]: in-track position"],
        _ if loaded.scenario.vehicle.is_some() => ["x[0]: position x", "x[1]: position y"],
        _ => ["x[0]", "x[1]"],
    }
}

/// Figs. 2-12/2-14 (paths, with target and obstacles) and 2-13 (cost change per step).
fn write_plot(
    path: &Path,
    loaded: &VhLoaded,
    design: &VhDesign,
    runs: &[VhRun],
) -> Result<(), String> {
    let root = SVGBackend::new(path, (1200, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let (left, right) = root.split_horizontally(620);
    // the plane of the first two states (positions)
    let pts: Vec<(f64, f64)> = runs
        .iter()
        .flat_map(|r| r.states.iter().map(|x| (x[0], x[1])))
        .collect();
    let (mut x0, mut x1, mut y0, mut y1) = pts.iter().fold(
        (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ),
        |(a, b, c, d), &(x, y)| (a.min(x), b.max(x), c.min(y), d.max(y)),
    );
    if let Some(o) = &design.spec.obstacles {
        for p in &o.list {
            if let Ok(v) = p.vertices_2d() {
                for q in v {
                    x0 = x0.min(q[0]);
                    x1 = x1.max(q[0]);
                    y0 = y0.min(q[1]);
                    y1 = y1.max(q[1]);
                }
            }
        }
    }
    let pad = 0.08 * (x1 - x0).max(y1 - y0).max(1e-6);
    use crate::plot::CAPTION;
    let has_obstacles = design
        .spec
        .obstacles
        .as_ref()
        .is_some_and(|o| !o.list.is_empty());
    let mut chart = ChartBuilder::on(&left)
        .caption(
            format!(
                "{}: {} paths from ● to the green target{}, × end",
                loaded.scenario.name,
                runs.len(),
                if has_obstacles {
                    ", grey obstacles"
                } else {
                    ""
                }
            ),
            ("sans-serif", CAPTION - 6),
        )
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d((x0 - pad)..(x1 + pad), (y0 - pad)..(y1 + pad))
        .map_err(|e| e.to_string())?;
    let [xd, yd] = plane_names(loaded);
    crate::plot::draw_axes(&mut chart, xd, yd, crate::plot::AXIS_TEXT)?;
    let target2d = design.spec.target.p.columns(0, 2).into_owned();
    if let Ok(t) = mpc::sets::HPolytope::new(target2d, design.spec.target.q.clone()) {
        if let Ok(v) = t.vertices_2d() {
            chart
                .draw_series(std::iter::once(Polygon::new(
                    v.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>(),
                    GREEN.mix(0.25),
                )))
                .map_err(|e| e.to_string())?;
        }
    }
    if let Some(o) = &design.spec.obstacles {
        for p in &o.list {
            if let Ok(v) = p.vertices_2d() {
                chart
                    .draw_series(std::iter::once(Polygon::new(
                        v.iter().map(|q| (q[0], q[1])).collect::<Vec<_>>(),
                        BLACK.mix(0.35),
                    )))
                    .map_err(|e| e.to_string())?;
            }
        }
    }
    for (i, r) in runs.iter().enumerate() {
        chart
            .draw_series(LineSeries::new(
                r.states.iter().map(|x| (x[0], x[1])),
                Palette99::pick(i).mix(0.6).stroke_width(1),
            ))
            .map_err(|e| e.to_string())?;
        if let Some(x) = r.states.last() {
            chart
                .draw_series(std::iter::once(Cross::new((x[0], x[1]), 4, RED)))
                .map_err(|e| e.to_string())?;
        }
    }
    if let Some(x) = runs.first().and_then(|r| r.states.first()) {
        chart
            .draw_series(std::iter::once(Circle::new(
                (x[0], x[1]),
                6,
                BLACK.filled(),
            )))
            .map_err(|e| e.to_string())?;
    }
    // Fig. 2-13: J*(k+1) − J*(k) against the bound −λ
    let changes: Vec<Vec<(f64, f64)>> = runs
        .iter()
        .map(|r| {
            r.costs
                .windows(2)
                .enumerate()
                .map(|(k, c)| (k as f64, c[1] - c[0]))
                .collect()
        })
        .collect();
    let kmax = changes.iter().map(Vec::len).max().unwrap_or(1).max(1) as f64;
    let lo = changes
        .iter()
        .flatten()
        .map(|p| p.1)
        .fold(-design.lambda, f64::min)
        * 1.1;
    let mut chart = ChartBuilder::on(&right)
        .caption(
            format!(
                "cost change per step; dashed: −λ = {:.3} (eq. 2.56)",
                -design.lambda
            ),
            ("sans-serif", CAPTION - 6),
        )
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(0f64..kmax, lo..0.0)
        .map_err(|e| e.to_string())?;
    crate::plot::draw_axes(
        &mut chart,
        "step k (each ● one step of one run)",
        "J*(k+1) − J*(k)",
        crate::plot::AXIS_TEXT,
    )?;
    // the bound first, so that the points (often exactly on it: −1 per step when the
    // cost is the arrival time alone) stay visible
    chart
        .draw_series(DashedLineSeries::new(
            vec![(0.0, -design.lambda), (kmax, -design.lambda)],
            6,
            4,
            BLACK.stroke_width(1),
        ))
        .map_err(|e| e.to_string())?;
    for (i, c) in changes.into_iter().enumerate() {
        chart
            .draw_series(PointSeries::of_element(
                c,
                4,
                Palette99::pick(i),
                &|p, s, st| Circle::new(p, s, st.filled()),
            ))
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}
