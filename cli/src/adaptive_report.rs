//! `dmpc sim` for scenarios with `[adaptive]` (Algorithm 3.3): Monte Carlo runs with a
//! white Gaussian true disturbance, the successive error-set estimates, and a figure
//! like Figs. 3-6 and 3-7.

use crate::common::design_error;
use crate::scenario::{Loaded, ScenarioError};
use mpc::adaptive::{simulate_adaptive, AdaptiveConfig, AdaptiveRun};
use nalgebra::DVector;
use plotters::prelude::*;
use serde_json::json;
use std::path::Path;

pub fn sim(
    loaded: &Loaded,
    runs: usize,
    steps: usize,
    seed: u64,
    as_json: bool,
    plot: Option<&Path>,
) -> Result<(), ScenarioError> {
    let ad = loaded
        .adaptive
        .as_ref()
        .expect("called for adaptive scenarios");
    let err = |e| design_error(&loaded.file, e);
    let config = AdaptiveConfig {
        steps,
        update_every: ad.update_every,
    };
    let nw = ad.covariance_factor.nrows();
    let results: Vec<AdaptiveRun> = mpc::simulate::seeded_runs(runs, seed, |i, rng| {
        let l = ad.covariance_factor.clone();
        let x0 = &loaded.starts[i % loaded.starts.len()];
        simulate_adaptive(
            &loaded.spec,
            &loaded.cost,
            ad.bound.clone(),
            x0,
            &config,
            move || &l * DVector::from_fn(nw, |_, _| mpc::bounds::standard_normal(&mut *rng)),
        )
    })
    .map_err(err)?;
    let first = &results[0];
    let v = json!({
        "scenario": loaded.scenario.name,
        "runs": runs,
        "steps": steps,
        "update_every": ad.update_every,
        "lambda_prime": ad.bound.lambda_prime,
        "infeasible_runs": results.iter().filter(|r| r.infeasible_at.is_some()).count(),
        "true_violations": results.iter().map(|r| r.true_violations).sum::<usize>(),
        "updates_first_run": first.bounds.iter().map(|(k, q)| json!({"step": k, "q": q.iter().copied().collect::<Vec<f64>>()})).collect::<Vec<_>>(),
        "y1_first_run": first.y1.iter().map(|(k, q)| json!({"step": k, "q": q.iter().copied().collect::<Vec<f64>>()})).collect::<Vec<_>>(),
        "control_energy_mean": results.iter().map(|r| r.control_energy).sum::<f64>() / runs as f64,
    });
    if let Some(path) = plot {
        draw(path, &loaded.scenario.name, first, &ad.bound.directions)
            .map_err(|e| crate::common::plot_error(path, e))?;
    }
    if as_json {
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
    } else {
        println!(
            "{} (adaptive MPC, Algorithm 3.3): {runs} runs × {steps} steps, updates every {}",
            loaded.scenario.name, ad.update_every
        );
        println!(
            "  infeasible runs {}   true violations {}",
            v["infeasible_runs"], v["true_violations"]
        );
        for (k, q) in &first.bounds {
            println!("  step {k:>6}: q = {:.4?}", q.as_slice());
        }
    }
    Ok(())
}

type Plot = Result<(), Box<dyn std::error::Error>>;

/// Fig. 3-6 (position with the Y(1) position limit, the first prediction-error component
/// with its bound, cumulative control energy) beside Fig. 3-7 (errors and the successive
/// sets, 2-D).
fn draw(path: &Path, title: &str, r: &AdaptiveRun, e: &nalgebra::DMatrix<f64>) -> Plot {
    use crate::plot::{AXIS_DESC, LABELS};
    // the figure is 1500 px wide: these sizes read when it is viewed at 1000 px
    let (cap, lab, desc) = (20, LABELS - 1, AXIS_DESC - 2);
    let root = SVGBackend::new(path, (1500, 860)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(880);
    let panels = left.split_evenly((3, 1));
    let n = r.states.len().max(1) as f64;
    let limit_at = |series: &[(usize, DVector<f64>)], k: usize, row: usize| {
        series
            .iter()
            .rev()
            .find(|(s, _)| *s <= k)
            .map(|(_, q)| q[row])
            .unwrap_or(f64::NAN)
    };
    let pos_max = r.states.iter().map(|x| x[0].abs()).fold(1e-9, f64::max) * 1.2;
    let mut c = ChartBuilder::on(&panels[0])
        .caption(
            format!("{title}: position (blue) and its limit in Y(1) (black)"),
            ("sans-serif", cap),
        )
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(64)
        .build_cartesian_2d(0f64..n, -pos_max..pos_max)?;
    crate::plot::draw_axes(
        &mut c,
        "",
        "position",
        crate::plot::AxisText {
            labels: lab,
            names: desc,
        },
    )?;
    c.draw_series(LineSeries::new(
        r.states.iter().enumerate().map(|(k, x)| (k as f64, x[0])),
        BLUE,
    ))?;
    for sign in [1.0, -1.0] {
        c.draw_series(LineSeries::new(
            (0..r.states.len())
                .step_by(10)
                .map(|k| (k as f64, sign * limit_at(&r.y1, k, 0))),
            BLACK.stroke_width(1),
        ))?;
    }
    let w_max = r
        .prediction_errors
        .iter()
        .map(|w| w[0].abs())
        .fold(1e-9, f64::max)
        .max(r.bounds[0].1[0])
        * 1.1;
    let mut c = ChartBuilder::on(&panels[1])
        .caption(
            "prediction error w1 (blue) and its estimated bound (red)",
            ("sans-serif", cap),
        )
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(64)
        .build_cartesian_2d(0f64..n, -w_max..w_max)?;
    crate::plot::draw_axes(
        &mut c,
        "",
        "w1",
        crate::plot::AxisText {
            labels: lab,
            names: desc,
        },
    )?;
    c.draw_series(
        r.prediction_errors
            .iter()
            .enumerate()
            .map(|(k, w)| Circle::new((k as f64, w[0]), 1, BLUE.filled())),
    )?;
    // row 0 of E is the +x1 direction in the thesis's choice; draw ± its offset
    for sign in [1.0, -1.0] {
        c.draw_series(LineSeries::new(
            (0..r.states.len())
                .step_by(10)
                .map(|k| (k as f64, sign * limit_at(&r.bounds, k, 0))),
            RED.stroke_width(2),
        ))?;
    }
    let mut energy = 0.0;
    let cum: Vec<(f64, f64)> = r
        .controls
        .iter()
        .enumerate()
        .map(|(k, u)| {
            energy += u.norm_squared();
            (k as f64, energy)
        })
        .collect();
    let mut c = ChartBuilder::on(&panels[2])
        .caption("cumulative control energy Σ‖u‖²", ("sans-serif", cap))
        .margin(8)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(0f64..n, 0f64..energy.max(1e-9) * 1.05)?;
    crate::plot::draw_axes(
        &mut c,
        "time step",
        "energy",
        crate::plot::AxisText {
            labels: lab,
            names: desc,
        },
    )?;
    c.draw_series(LineSeries::new(cum, BLACK))?;
    if e.ncols() == 2 {
        let ext = r.bounds[0].1.iter().copied().fold(0.0, f64::max) * 1.1;
        let mut c = ChartBuilder::on(&right)
            .caption(
                "prediction errors (blue), estimated sets: W(0) light grey … latest black",
                ("sans-serif", cap - 2),
            )
            .margin(12)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d(-ext..ext, -ext..ext)?;
        crate::plot::draw_axes(
            &mut c,
            "prediction error w1",
            "prediction error w2",
            crate::plot::AxisText {
                labels: lab,
                names: desc,
            },
        )?;
        c.draw_series(
            r.prediction_errors
                .iter()
                .map(|w| Circle::new((w[0], w[1]), 1, BLUE.filled())),
        )?;
        for (i, (_, q)) in r.bounds.iter().enumerate() {
            let poly = mpc::sets::HPolytope::new(e.clone(), q.clone())?;
            let mut pts: Vec<(f64, f64)> =
                poly.vertices_2d()?.iter().map(|p| (p[0], p[1])).collect();
            if let Some(f) = pts.first().copied() {
                pts.push(f);
            }
            let shade = (200.0 * (1.0 - i as f64 / r.bounds.len() as f64)) as u8;
            c.draw_series(std::iter::once(PathElement::new(
                pts,
                RGBColor(shade, shade, shade).stroke_width(2),
            )))?;
        }
    }
    root.present()?;
    Ok(())
}
