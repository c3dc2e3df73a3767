//! `dmpc sim` for scenarios with a `[delay]` (Algorithm 3.2, or Algorithm 2.1 ignoring
//! the delay): Monte Carlo runs on the true continuous plant, and a figure like
//! Figs. 3-4 and 3-5 (position histories; prediction errors against their set).

use crate::common::design_error;
use crate::scenario::{Loaded, ScenarioError};
use mpc::controller::{ControllerOptions, RobustMpc};
use mpc::design::RobustDesign;
use mpc::output_feedback::box_half_widths;
use mpc::sets::{SampleMode, SetSampler};
use mpc::time_delay::{simulate_delay, DelayHandling, DelayRun};
use plotters::prelude::*;
use serde_json::json;
use std::path::Path;
use std::sync::Arc;

pub fn sim(
    loaded: &Loaded,
    runs: usize,
    steps: usize,
    seed: u64,
    mode: SampleMode,
    as_json: bool,
    plot: Option<&Path>,
) -> Result<(), ScenarioError> {
    let ds = loaded.delay.as_ref().expect("called for delay scenarios");
    let err = |e| design_error(&loaded.file, e);
    let design = Arc::new(RobustDesign::new(&loaded.spec).map_err(err)?);
    let wc = SetSampler::new(&ds.wc, mode).map_err(err)?;
    let n = SetSampler::new(&ds.noise, mode).map_err(err)?;
    let results: Vec<DelayRun> = mpc::simulate::seeded_runs(runs, seed, |i, rng| {
        let mut ctl = RobustMpc::new(
            design.clone(),
            loaded.cost.clone(),
            ControllerOptions {
                solver: loaded.solver_settings(),
                ..ControllerOptions::default()
            },
        )?;
        let x0 = &loaded.starts[i % loaded.starts.len()];
        simulate_delay(
            &mut ctl,
            &ds.model,
            ds.handling,
            &ds.true_constraints,
            x0,
            steps,
            &wc,
            &n,
            rng,
        )
    })
    .map_err(err)?;
    let infeasible: Vec<usize> = results.iter().filter_map(|r| r.infeasible_at).collect();
    let pbox = box_half_widths(&ds.prediction_correlated).map_err(err)?;
    let nx = pbox.len();
    let pmax: Vec<f64> = (0..nx)
        .map(|i| {
            results
                .iter()
                .flat_map(|r| r.prediction_errors.iter().map(move |e| e[i].abs()))
                .fold(0.0, f64::max)
        })
        .collect();
    let handling = match ds.handling {
        DelayHandling::Compensate => "compensate (Algorithm 3.2)",
        DelayHandling::Ignore => "ignore (Algorithm 2.1 on the delayed state)",
    };
    let v = json!({
        "scenario": loaded.scenario.name,
        "runs": runs,
        "steps": steps,
        "delay": ds.model.delay,
        "handling": handling,
        "infeasible_runs": infeasible.len(),
        "infeasible_at": &infeasible,
        "true_violations": results.iter().map(|r| r.true_violations).sum::<usize>(),
        "max_abs_prediction_error": pmax,
        "prediction_error_box_with_delay": pbox.iter().copied().collect::<Vec<f64>>(),
    });
    if let Some(path) = plot {
        // the first output's limit, when the file gives a box (y_0 is the position here)
        let limit = loaded
            .scenario
            .constraints
            .bound
            .as_ref()
            .and_then(|b| b.first().copied());
        draw(
            path,
            &loaded.scenario.name,
            handling,
            &results,
            &pbox,
            limit,
        )
        .map_err(|e| crate::common::plot_error(path, e))?;
    }
    if as_json {
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
    } else {
        println!(
            "{} (delay {} of a step, {handling}): {runs} runs × {steps} steps",
            loaded.scenario.name,
            ds.model.delay / ds.model.period
        );
        println!(
            "  infeasible runs {}  at steps {infeasible:?}",
            infeasible.len()
        );
        println!("  true violations {}", v["true_violations"]);
        println!(
            "  max |prediction error| {pmax:.4?}; the set with the delay spans {:.4?}",
            pbox.as_slice()
        );
    }
    Ok(())
}

type Plot = Result<(), Box<dyn std::error::Error>>;

/// Left: position of the first run (Fig. 3-4) against its limit; right: prediction errors
/// of all runs with the bounding box of their set (Fig. 3-5).
fn draw(
    path: &Path,
    title: &str,
    handling: &str,
    runs: &[DelayRun],
    pbox: &nalgebra::DVector<f64>,
    limit: Option<f64>,
) -> Plot {
    use crate::plot::CAPTION;
    let root = SVGBackend::new(path, (1500, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(880);
    let first = &runs[0];
    let n = first.states.len().max(1);
    let span = limit.unwrap_or(1.0) * 1.5;
    let mut chart = ChartBuilder::on(&left)
        .caption(
            format!(
                "{title}: run 0 of {}{}; {handling}",
                runs.len(),
                if first.infeasible_at.is_some() {
                    ", red × infeasible"
                } else {
                    ""
                }
            ),
            ("sans-serif", CAPTION - 8),
        )
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(0f64..(n + 1) as f64, -span..span)?;
    crate::plot::draw_axes(
        &mut chart,
        "time step",
        "position x[0] (dashed: its limit)",
        crate::plot::AXIS_TEXT,
    )?;
    if let Some(l) = limit {
        for side in [-l, l] {
            chart.draw_series(DashedLineSeries::new(
                vec![(0.0, side), (n as f64, side)],
                8,
                5,
                RED.stroke_width(1),
            ))?;
        }
    }
    chart.draw_series(LineSeries::new(
        first
            .states
            .iter()
            .enumerate()
            .map(|(k, x)| (k as f64, x[0])),
        BLUE.stroke_width(1),
    ))?;
    if let Some(k) = first.infeasible_at {
        chart.draw_series(std::iter::once(Cross::new(
            (k as f64, 0.0),
            8,
            RED.stroke_width(3),
        )))?;
    }
    // the box and every error (ignoring the delay, errors leave the box)
    let reach = |i: usize| {
        runs.iter()
            .flat_map(|r| r.prediction_errors.iter())
            .map(|e| e[i].abs() * 1.05)
            .fold(pbox[i].max(1e-9) * 1.3, f64::max)
    };
    let (bx, by) = (reach(0), reach(1));
    let mut chart = ChartBuilder::on(&right)
        .caption(
            "prediction errors (●), all runs; blue: their set's box",
            ("sans-serif", CAPTION - 8),
        )
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(-bx..bx, -by..by)?;
    crate::plot::draw_axes(
        &mut chart,
        "error in x[0] (position)",
        "error in x[1] (velocity)",
        crate::plot::AXIS_TEXT,
    )?;
    chart.draw_series(std::iter::once(Rectangle::new(
        [(-pbox[0], -pbox[1]), (pbox[0], pbox[1])],
        RGBColor(200, 210, 235).filled(),
    )))?;
    chart.draw_series(
        runs.iter()
            .flat_map(|r| r.prediction_errors.iter())
            .map(|e| Circle::new((e[0], e[1]), 1, BLACK.filled())),
    )?;
    root.present()?;
    Ok(())
}
