//! The `design` and `sim` commands: run the library and present its results.

use crate::common::{check_sim_size, design_error, SimArgs};
use crate::plot;
use crate::scenario::{self, ScenarioError};
use dmpc_scenario::FileKind;
use indicatif::{ProgressBar, ProgressStyle};
use mpc::convergence::convergence_bounds;
use mpc::design::RobustDesign;
use mpc::linalg::max_abs;
use mpc::sets::SampleMode;
use mpc::simulate::{monte_carlo_from, RunRecord, SimConfig};
use nalgebra::DMatrix;
use serde_json::json;
use std::path::Path;
use std::sync::Arc;

fn matrix_json(m: &DMatrix<f64>) -> serde_json::Value {
    json!((0..m.nrows())
        .map(|i| m.row(i).iter().copied().collect::<Vec<f64>>())
        .collect::<Vec<_>>())
}

pub fn design(path: &Path, as_json: bool) -> Result<(), ScenarioError> {
    let text = scenario::read(path)?;
    match dmpc_scenario::kind_of(&text) {
        FileKind::MassTeam => return crate::team_report::design(path, &text, as_json),
        FileKind::VariableHorizon => return crate::vh_report::design(path, &text, as_json),
        FileKind::Uav => return crate::uav_report::design(path, &text, as_json),
        FileKind::Predict => return crate::predict_report::design(path, as_json),
        FileKind::Single => {}
    }
    let loaded = scenario::parse(&text, path)?;
    let design = RobustDesign::new(&loaded.spec).map_err(|e| design_error(path, e))?;
    let conv = convergence_bounds(&design, &loaded.cost);
    let (alpha, beta, beta_exact, conv_note) = match &conv {
        Ok(b) => (Some(b.alpha), Some(b.beta), Some(b.beta_exact), None),
        Err(e) => (None, None, None, Some(e.to_string())),
    };
    let tf = &design.terminal;
    let lnorm = max_abs(design.transitions.last().expect("L(N)"));
    let boxes = match &loaded.output_feedback {
        None => None,
        Some(of) => {
            let b = |s: &mpc::sets::ConvexSet| {
                mpc::output_feedback::box_half_widths(s)
                    .map(|v| v.iter().copied().collect::<Vec<f64>>())
                    .map_err(|e| design_error(path, e))
            };
            Some((
                b(&of.error_set)?,
                b(&of.prediction_simple)?,
                b(&of.prediction_correlated)?,
            ))
        }
    };
    if as_json {
        let mut v = json!({
            "scenario": loaded.scenario.name,
            "horizon": design.horizon,
            "K": design.policy.gains.iter().map(matrix_json).collect::<Vec<_>>(),
            "L": design.transitions.iter().map(matrix_json).collect::<Vec<_>>(),
            "rows": matrix_json(&design.outputs.rows),
            "offsets": design.outputs.offsets.iter().map(|q| q.iter().copied().collect::<Vec<f64>>()).collect::<Vec<_>>(),
            "cone_radii": design.outputs.soc_radii,
            "terminal": {
                "inequalities": tf.polytope.num_inequalities(),
                "equalities": tf.polytope.e.nrows(),
                "cones": tf.cones.len(),
                "P": matrix_json(&tf.polytope.p),
                "q": tf.polytope.q.iter().copied().collect::<Vec<f64>>(),
                "E": matrix_json(&tf.polytope.e),
                "f": tf.polytope.f.iter().copied().collect::<Vec<f64>>(),
            },
            "L_N_max_abs": lnorm,
            "delta_max": design.delta_max,
            "alpha": alpha,
            "beta": beta,
            "beta_exact": beta_exact,
            "convergence_guaranteed": conv.as_ref().ok().map(|b| b.guaranteed),
            "convergence_note": conv_note,
        });
        if let Some((e, simple, corr)) = &boxes {
            v["estimation_error_box"] = json!(e);
            v["prediction_error_box_simple"] = json!(simple);
            v["prediction_error_box_correlated"] = json!(corr);
        }
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
        return Ok(());
    }
    if let Some((e, simple, corr)) = &boxes {
        println!("output feedback (Section 3.2): half-widths of the bounding boxes");
        println!("  estimation error E (3.19)        {e:.4?}");
        println!("  prediction error, simple (3.7)   {simple:.4?}");
        println!("  prediction error, correlated (3.20) {corr:.4?}");
    }
    println!(
        "scenario   {}  ({})",
        loaded.scenario.name,
        loaded.file.display()
    );
    if !loaded.scenario.description.is_empty() {
        println!("           {}", loaded.scenario.description);
    }
    let sys = &design.system;
    println!(
        "system     nx = {}, nu = {}, ny = {}, horizon N = {}",
        sys.nx(),
        sys.nu(),
        sys.ny(),
        design.horizon
    );
    println!("\ncandidate policy K(j)  (eq. 2.9; distinct gains shown)");
    let mut last: Option<&DMatrix<f64>> = None;
    for (j, k) in design.policy.gains.iter().enumerate() {
        if last != Some(k) {
            println!("  K({j:>2}) = {}", fmt_matrix(k));
        }
        last = Some(k);
    }
    println!(
        "  max |L(N)| = {lnorm:.3e}{}",
        if lnorm <= mpc::policy::NILPOTENT_TOL {
            "  (nilpotent: L(N) = 0)"
        } else {
            ""
        }
    );
    println!("\ntightened output sets Y(j) = {{y : P y <= q(j)}}  (eq. 2.8)");
    println!("  P = {}", fmt_matrix(&design.outputs.rows));
    for (j, q) in design.outputs.offsets.iter().enumerate() {
        if j > 0 && *q == design.outputs.offsets[j - 1] {
            continue;
        }
        let radii = &design.outputs.soc_radii[j];
        let cones = if radii.is_empty() {
            String::new()
        } else {
            format!("   cone radii {}", fmt_vec(radii))
        };
        println!("  q({j:>2}) = {}{cones}", fmt_vec(q.as_slice()));
    }
    println!("  (rows not shown repeat the previous set)");
    println!("\nterminal set X_F  (eq. 2.13)");
    println!(
        "  {} inequalities, {} equalities, {} cones; terminal law {}",
        tf.polytope.num_inequalities(),
        tf.polytope.e.nrows(),
        tf.cones.len(),
        law_name(&tf.law)
    );
    println!(
        "\ndelta_max = {:.6}  (largest scaling of W with non-empty Y(N), Remark 2.6)",
        design.delta_max
    );
    match conv {
        Ok(b) => println!(
            "alpha = {:.6}, beta = {:.6}{}  →  X_C = {{x : ||x||_Q <= {:.6}}}  (Theorem 2.2){}",
            b.alpha,
            b.beta,
            if b.beta_exact { "" } else { " (upper bound)" },
            b.alpha + b.beta,
            if b.guaranteed {
                ""
            } else {
                "\n           (weighted 2-norms; Theorem 2.2 needs a norm stage cost, so with this quadratic cost X_C is indicative, not guaranteed)"
            }
        ),
        Err(e) => println!("alpha, beta: n/a ({e})"),
    }
    Ok(())
}

fn law_name(l: &mpc::terminal::TerminalLaw) -> &'static str {
    match l {
        mpc::terminal::TerminalLaw::Zero => "kappa = 0",
        mpc::terminal::TerminalLaw::Linear(_) => "kappa = K_f x",
        mpc::terminal::TerminalLaw::Implicit => "kappa by LP",
    }
}

fn fmt_vec(v: &[f64]) -> String {
    format!(
        "[{}]",
        v.iter()
            .map(|x| format!("{:.4}", x + 0.0))
            .collect::<Vec<_>>()
            .join(", ")
    )
}

fn fmt_matrix(m: &DMatrix<f64>) -> String {
    if m.nrows() > 8 {
        return format!("({}x{} matrix)", m.nrows(), m.ncols());
    }
    format!(
        "[{}]",
        (0..m.nrows())
            .map(|i| fmt_vec(&m.row(i).iter().copied().collect::<Vec<_>>()))
            .collect::<Vec<_>>()
            .join("; ")
    )
}

pub fn sim(a: &SimArgs) -> Result<(), ScenarioError> {
    let text = scenario::read(&a.scenario)?;
    let kind = dmpc_scenario::kind_of(&text);
    if a.solver.is_some() && matches!(kind, FileKind::Uav | FileKind::VariableHorizon) {
        return Err(ScenarioError::Field {
            file: a.scenario.clone(),
            field: "--solver".into(),
            reason: "this scenario solves mixed-integer programs with HiGHS; --solver chooses \
                     the QP solver of single systems and mass teams"
                .into(),
        });
    }
    match kind {
        FileKind::MassTeam => return crate::team_report::sim(a, &text),
        FileKind::VariableHorizon => return crate::vh_report::sim(a, &text),
        FileKind::Uav => return crate::uav_report::sim(a, &text),
        FileKind::Predict | FileKind::Single => {}
    }
    if a.method.is_some() {
        return Err(ScenarioError::Field {
            file: a.scenario.clone(),
            field: "--method".into(),
            reason: "applies to team scenarios only".into(),
        });
    }
    let mut loaded = scenario::parse(&text, &a.scenario)?;
    loaded.spec.robust = !a.nominal;
    if let Some(kind) = a.solver {
        loaded.scenario.solver.kind = kind;
    }
    let sim = &loaded.scenario.sim;
    let runs = a.runs.unwrap_or(sim.runs);
    let steps = a.steps.unwrap_or(sim.steps);
    let seed = a.seed.unwrap_or(sim.seed);
    let field = |f: &str, r: &str| ScenarioError::Field {
        file: a.scenario.clone(),
        field: f.into(),
        reason: r.into(),
    };
    check_sim_size(&a.scenario, runs, steps)?;
    let mode = if a.vertices {
        SampleMode::Vertices
    } else {
        sim.disturbance
    };
    if loaded.rover.is_some() {
        if a.log.is_some() || a.vertices || a.runs.is_some() || a.steps.is_some() {
            return Err(field(
                "--log/--vertices/--runs/--steps",
                "not available for rover scenarios (one run per [rover] start, for rover.duration)",
            ));
        }
        return crate::rovers_report::sim(&loaded, seed, a.nominal, a.json, a.plot.as_deref());
    }
    if loaded.sphere.is_some() {
        if a.log.is_some() || a.vertices {
            return Err(field(
                "--log/--vertices",
                "not available for Sphere scenarios (the disturbance comes from the simulated vehicle)",
            ));
        }
        return crate::spheres_report::sim(
            &loaded,
            runs,
            a.steps,
            seed,
            a.nominal,
            a.json,
            a.plot.as_deref(),
        );
    }
    if loaded.adaptive.is_some() {
        if a.log.is_some() || a.nominal || a.vertices {
            return Err(field(
                "--log/--nominal/--vertices",
                "not available for adaptive scenarios",
            ));
        }
        return crate::adaptive_report::sim(&loaded, runs, steps, seed, a.json, a.plot.as_deref());
    }
    if loaded.delay.is_some() {
        if a.log.is_some() || a.nominal {
            return Err(field(
                "--log/--nominal",
                "not available for delay scenarios yet",
            ));
        }
        return crate::delay_report::sim(
            &loaded,
            runs,
            steps,
            seed,
            mode,
            a.json,
            a.plot.as_deref(),
        );
    }
    if loaded.output_feedback.is_some() {
        if a.plot.is_some() || a.log.is_some() || a.nominal {
            return Err(field(
                "--plot/--log/--nominal",
                "not available for output-feedback scenarios yet",
            ));
        }
        return crate::output_feedback_report::sim(&loaded, runs, steps, seed, mode, a.json);
    }
    let design =
        Arc::new(RobustDesign::new(&loaded.spec).map_err(|e| design_error(&a.scenario, e))?);
    let options = loaded.controller_options();
    let cfg = SimConfig {
        x0: loaded.starts[0].clone(),
        steps,
        mode,
        options,
    };
    let bar = ProgressBar::new(runs as u64);
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} runs")
            .expect("template"),
    );
    let results = monte_carlo_from(
        &design,
        &loaded.cost,
        &cfg,
        &loaded.starts,
        runs,
        seed,
        &|| bar.inc(1),
    )
    .map_err(|e| design_error(&a.scenario, e))?;
    bar.finish_and_clear();
    let summary = serde_json::to_value(mpc::summary::SimSummary::of(&results, steps))
        .expect("a summary serializes");
    if a.json {
        let mut v = summary.clone();
        v["scenario"] = json!(loaded.scenario.name);
        v["mode"] = json!(if a.nominal { "nominal" } else { "robust" });
        v["seed"] = json!(seed);
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
    } else {
        print_summary(&loaded.scenario.name, a.nominal, &summary);
    }
    if let Some(path) = &a.log {
        write_log(path, &results).map_err(|e| ScenarioError::Write {
            file: path.clone(),
            reason: e.to_string(),
        })?;
        if !a.json {
            println!("log        {}", path.display());
        }
    }
    if let Some(path) = &a.plot {
        let xc = convergence_region(&design, &loaded.cost);
        plot::write(
            path,
            &loaded.scenario,
            &results,
            xc.as_deref(),
            if a.nominal { "nominal" } else { "robust" },
        )
        .map_err(|e| crate::common::plot_error(path, e))?;
        if !a.json {
            println!("plot       {}", path.display());
        }
    }
    Ok(())
}

/// Vertices of X_C (2.34) for a 2-state system with a one-norm cost, for the phase plot.
fn convergence_region(
    design: &RobustDesign,
    cost: &mpc::cost::StageCost,
) -> Option<Vec<(f64, f64)>> {
    if design.system.nx() != 2 {
        return None;
    }
    let b = convergence_bounds(design, cost).ok()?;
    let poly = mpc::convergence::convergence_set_polytope(cost, &b).ok()?;
    Some(
        poly.vertices_2d()
            .ok()?
            .iter()
            .map(|v| (v[0], v[1]))
            .collect(),
    )
}

/// One line per run: `{"run": i, ...RunRecord}`.
fn write_log(path: &Path, results: &[RunRecord]) -> std::io::Result<()> {
    use std::io::Write;
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    for (i, r) in results.iter().enumerate() {
        let mut v = serde_json::to_value(r).map_err(std::io::Error::other)?;
        v["run"] = json!(i);
        writeln!(
            out,
            "{}",
            serde_json::to_string(&v).map_err(std::io::Error::other)?
        )?;
    }
    out.flush()
}

fn print_summary(name: &str, nominal: bool, s: &serde_json::Value) {
    println!(
        "scenario   {name}  ({} MPC)",
        if nominal { "nominal" } else { "robust" }
    );
    println!("runs       {} x {} steps", s["runs"], s["steps"]);
    let inf = s["infeasible_steps"].as_array().expect("array");
    print!("infeasible {} runs", s["infeasible_runs"]);
    if !inf.is_empty() {
        let steps: Vec<String> = inf
            .iter()
            .take(12)
            .map(|v| format!("{}@{}", v["run"], v["step"]))
            .collect();
        print!(
            "  (run@step: {}{})",
            steps.join(", "),
            if inf.len() > 12 { ", ..." } else { "" }
        );
    }
    println!();
    println!(
        "violations {} true-constraint violations (min true margin {:.3e}: bound − value, a violation below −{:.0e})",
        s["true_violations"],
        s["min_true_margin"].as_f64().unwrap_or(f64::NAN),
        mpc::simulate::VIOLATION_TOL
    );
    println!(
        "fallbacks  {} steps used the candidate solution",
        s["fallbacks"]
    );
    let at_start = s["infeasible_at_start"].as_u64().unwrap_or(0);
    if at_start > 0 {
        println!(
            "note       {at_start} runs were infeasible at step 0: the initial state is outside the feasible set of \
             P(x, Y, W), and Theorem 2.1 needs a feasible start (check sim.x0 / sim.initial_states)"
        );
    }
    println!(
        "cost       mean {:.4}   fuel (sum |u|_1) mean {:.4}",
        s["mean_cost"].as_f64().unwrap_or(f64::NAN),
        s["mean_fuel"].as_f64().unwrap_or(f64::NAN)
    );
    println!(
        "solve time median {:.1} us, p99 {:.1} us ({} solver)",
        s["solve_time_us"]["median"].as_f64().unwrap_or(f64::NAN),
        s["solve_time_us"]["p99"].as_f64().unwrap_or(f64::NAN),
        s["solver"].as_str().unwrap_or("?")
    );
}
