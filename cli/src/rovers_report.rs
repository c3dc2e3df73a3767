//! `dmpc sim` on a scenario with `[rover]` (Section 6.2, Figs. 6-7 to 6-10): Algorithm
//! 6.1 on simulated unicycle rovers, one run per chaser start.

use crate::plot::CAPTION;
use crate::scenario::{Loaded, ScenarioError};
use mpc::controller::{ControllerOptions, RobustMpc};
use mpc::design::RobustDesign;
use mpc::problem::MpcProblem;
use mpc::rovers::{simulate_chaser, ChaserRun};
use plotters::prelude::*;
use rayon::prelude::*;
use serde_json::json;
use std::path::Path;
use std::sync::Arc;

/// A run "follows the target" when, over its second half, the chaser stays within this
/// of the aim point (m) along both axes of the target frame.
pub const FOLLOW_TOL: f64 = 0.2;

pub fn sim(
    loaded: &Loaded,
    seed: u64,
    nominal: bool,
    as_json: bool,
    plot: Option<&Path>,
) -> Result<(), ScenarioError> {
    let rv = loaded.rover.as_ref().expect("a [rover] scenario");
    let file = &loaded.file;
    let err = |e: mpc::MpcError| crate::common::design_error(file, e);
    let design = Arc::new(RobustDesign::new(&loaded.spec).map_err(err)?);
    let options = ControllerOptions {
        solver: loaded.solver_settings(),
        formulation: loaded.scenario.formulation,
        ..ControllerOptions::default()
    };
    let problem =
        MpcProblem::build_with(&design, &loaded.cost, options.formulation).map_err(err)?;
    let results: Vec<Result<ChaserRun, mpc::MpcError>> = rv
        .chasers
        .par_iter()
        .enumerate()
        .map(|(i, c)| {
            let mut mpc = RobustMpc::from_problem(
                design.clone(),
                loaded.cost.clone(),
                problem.clone(),
                options,
            )?;
            simulate_chaser(
                &mut mpc,
                &rv.setup,
                *c,
                rv.target,
                rv.duration,
                seed.wrapping_add(i as u64),
            )
        })
        .collect();
    let runs: Vec<ChaserRun> = results.into_iter().collect::<Result<_, _>>().map_err(err)?;
    let following = runs
        .iter()
        .filter(|r| r.late_max_offset <= FOLLOW_TOL)
        .count();
    let violations: usize = runs.iter().map(|r| r.box_violations).sum();
    let leaving = runs.iter().filter(|r| r.box_violations > 0).count();
    let infeasible: usize = runs.iter().map(|r| r.infeasible_steps()).sum();
    let saturated: usize = runs.iter().map(|r| r.saturated_steps()).sum();
    let fallbacks: usize = runs
        .iter()
        .map(|r| r.steps.iter().filter(|s| s.fallback).count())
        .sum();
    let max_offset = runs.iter().map(|r| r.max_offset()).fold(0.0, f64::max);
    let late = runs.iter().map(|r| r.late_max_offset).fold(0.0, f64::max);
    let mode = if nominal { "nominal" } else { "robust" };
    if as_json {
        let v = json!({
            "scenario": loaded.scenario.name,
            "mode": mode,
            "runs": runs.len(),
            "duration_s": rv.duration,
            "following": following,
            "follow_tolerance": FOLLOW_TOL,
            "box_half_width": rv.setup.box_half,
            "runs_leaving_box": leaving,
            "box_violations": violations,
            "infeasible_steps": infeasible,
            "fallback_steps": fallbacks,
            "saturated_steps": saturated,
            "max_offset": max_offset,
            "max_offset_second_half": late,
            "per_run": runs.iter().map(|r| json!({
                "max_offset": r.max_offset(),
                "max_offset_second_half": r.late_max_offset,
                "box_violations": r.box_violations,
                "infeasible_steps": r.infeasible_steps(),
            })).collect::<Vec<_>>(),
        });
        println!("{}", serde_json::to_string_pretty(&v).unwrap_or_default());
    } else {
        println!(
            "scenario   {}  ({}), {mode} design",
            loaded.scenario.name,
            file.display()
        );
        println!(
            "rovers     unicycles, delay {} s predicted over (Algorithm 3.2), aim point {} m behind the target{}",
            rv.setup.delay,
            rv.setup.behind,
            rv.setup
                .nudge
                .map(|(t, a)| format!(", target nudged by {:.1} deg at {t} s", a.to_degrees()))
                .unwrap_or_default()
        );
        println!(
            "runs       {} x {:.0} s: {following} follow the target (within {FOLLOW_TOL} m over the second half; worst {late:.3} m)",
            runs.len(),
            rv.duration
        );
        match rv.setup.box_half {
            Some(b) => println!(
                "           box ±{b:.3} m: {leaving} runs left it ({violations} samples outside), max offset {max_offset:.3} m"
            ),
            None => println!("           max offset {max_offset:.3} m (no box refereed)"),
        }
        println!("           {infeasible} infeasible steps, {fallbacks} candidate fallbacks, {saturated} commands clipped to the rover's limits");
    }
    if let Some(p) = plot {
        write_plot(p, loaded, &runs, mode).map_err(|reason| ScenarioError::Field {
            file: file.clone(),
            field: "--plot".into(),
            reason,
        })?;
    }
    Ok(())
}

/// The axes of one small panel: five ticks a side, small labels.
fn small_mesh<DB: DrawingBackend>(
    c: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
) -> Result<(), String> {
    c.configure_mesh()
        .x_labels(5)
        .y_labels(5)
        .label_style(("sans-serif", 13))
        .x_label_formatter(&crate::plot::tick)
        .y_label_formatter(&crate::plot::tick)
        .draw()
        .map_err(|e| e.to_string())
}

/// Figs. 6-7/6-9 (absolute paths: chaser •, target ×) above Figs. 6-8/6-10 (relative
/// position in the target frame: x solid, y dashed), one column per run, four per row.
fn write_plot(path: &Path, loaded: &Loaded, runs: &[ChaserRun], mode: &str) -> Result<(), String> {
    let cols = 4usize;
    let rows = runs.len().div_ceil(cols);
    let (w, h) = (1600u32, 80 + 460 * rows as u32);
    let e = |e: DrawingAreaErrorKind<std::io::Error>| e.to_string();
    let root = SVGBackend::new(path, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let root = root
        .titled(
            &format!(
                "{} ({mode}): {} runs; top: paths (chaser •, target ×), bottom: offset from the aim point (x solid, y dashed)",
                loaded.scenario.name,
                runs.len()
            ),
            ("sans-serif", CAPTION - 4),
        )
        .map_err(e)?;
    let cells = root.split_evenly((rows, cols));
    let bound = loaded.rover.as_ref().and_then(|r| r.setup.box_half);
    for (run, cell) in runs.iter().zip(cells.iter()) {
        let (top, bottom) = cell.split_vertically(240);
        let xs = run.chaser.iter().chain(&run.target).map(|r| r.p[0]);
        let ys = run.chaser.iter().chain(&run.target).map(|r| r.p[1]);
        let (x0, x1) = xs.fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
        let (y0, y1) = ys.fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
        let cy = 0.5 * (y0 + y1);
        let half = (0.5 * (y1 - y0)).max(1.0) + 0.2;
        let mut c = ChartBuilder::on(&top)
            .margin(8)
            .x_label_area_size(28)
            .y_label_area_size(40)
            .build_cartesian_2d(x0 - 0.2..x1 + 0.2, cy - half..cy + half)
            .map_err(|e| e.to_string())?;
        small_mesh(&mut c)?;
        let every = (run.times.len() / 30).max(1);
        c.draw_series(
            run.target
                .iter()
                .step_by(every)
                .map(|r| Cross::new((r.p[0], r.p[1]), 4, BLACK.stroke_width(1))),
        )
        .map_err(|e| e.to_string())?;
        c.draw_series(
            run.chaser
                .iter()
                .step_by(every)
                .map(|r| Circle::new((r.p[0], r.p[1]), 3, BLUE.filled())),
        )
        .map_err(|e| e.to_string())?;
        let t_end = run.times.last().copied().unwrap_or(1.0);
        let lim = bound.unwrap_or(1.0f64.max(run.max_offset() * 1.1));
        let mut c = ChartBuilder::on(&bottom)
            .margin(8)
            .x_label_area_size(28)
            .y_label_area_size(40)
            .build_cartesian_2d(0.0..t_end, -lim..lim)
            .map_err(|e| e.to_string())?;
        small_mesh(&mut c)?;
        c.draw_series(std::iter::once(PathElement::new(
            run.times
                .iter()
                .zip(&run.relative)
                .map(|(t, r)| (*t, r[0]))
                .collect::<Vec<_>>(),
            BLUE.stroke_width(2),
        )))
        .map_err(|e| e.to_string())?;
        // dashed y
        let pts: Vec<(f64, f64)> = run
            .times
            .iter()
            .zip(&run.relative)
            .map(|(t, r)| (*t, r[1]))
            .collect();
        for (k, seg) in pts.chunks(6).enumerate() {
            if k % 2 == 0 && seg.len() > 1 {
                c.draw_series(std::iter::once(PathElement::new(
                    seg.to_vec(),
                    RED.stroke_width(2),
                )))
                .map_err(|e| e.to_string())?;
            }
        }
    }
    root.present().map_err(|e| e.to_string())
}
