//! SVG plots: state histories with infeasibility markers (as Fig. 2-2) and phase-plane
//! or trajectory plots (as Fig. 2-4 and Fig. 2-11).

use crate::scenario::Scenario;
use mpc::simulate::RunRecord;
use plotters::prelude::*;
use std::path::Path;

// the figures' font sizes and tick labels, shared with the run folder's plots
pub(crate) use dmpc_launch::plots::draw_paths;
pub(crate) use dmpc_launch::plots::{tick, PlanarPaths, AXIS_DESC, CAPTION, LABELS};

/// Text sizes of a chart's axes: tick labels and axis names.
#[derive(Clone, Copy)]
pub(crate) struct AxisText {
    pub labels: u32,
    pub names: u32,
}

/// The axis text of the wide figures (read at 1000 px).
pub(crate) const AXIS_TEXT: AxisText = AxisText {
    labels: LABELS,
    names: AXIS_DESC,
};

/// Draws a chart's axes as every figure does: the axis names (none when empty), ticks
/// without a trailing ".0", the given text sizes.
pub(crate) fn draw_axes<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    x: &str,
    y: &str,
    text: AxisText,
) -> Result<(), String> {
    let mut mesh = chart.configure_mesh();
    mesh.x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .label_style(("sans-serif", text.labels))
        .axis_desc_style(("sans-serif", text.names));
    if !x.is_empty() {
        mesh.x_desc(x);
    }
    if !y.is_empty() {
        mesh.y_desc(y);
    }
    mesh.draw().map_err(|e| e.to_string())
}

/// The name of state `i` on plots: the scenario's `[plot] labels`, else `x{i+1}`.
pub(crate) fn state_label(sc: &Scenario, i: usize) -> String {
    sc.plot
        .labels
        .get(i)
        .cloned()
        .unwrap_or_else(|| format!("x{}", i + 1))
}

/// `xc`: vertices of the convergence set X_C to outline on the phase plot (Fig. 2-11);
/// `mode`: "robust" or "nominal", named in the title.
pub fn write(
    path: &Path,
    sc: &Scenario,
    runs: &[RunRecord],
    xc: Option<&[(f64, f64)]>,
    mode: &str,
) -> Result<(), String> {
    let root = SVGBackend::new(path, (1680, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let infeasible = runs.iter().filter(|r| r.infeasible_at.is_some()).count();
    // the title doubles as the legend of the markers
    let root = root
        .titled(
            &format!(
                "{} ({mode} MPC): {} runs, {infeasible} infeasible{}",
                sc.name,
                runs.len(),
                if infeasible > 0 {
                    " (red ○: the state where a run found no feasible plan and stopped)"
                } else {
                    ""
                }
            ),
            ("sans-serif", CAPTION),
        )
        .map_err(|e| e.to_string())?;
    let (left, rest) = root.split_horizontally(620);
    let (right, fuel_area) = rest.split_horizontally(560);
    let hs = sc.plot.history_state;
    let [px, py] = sc.plot.phase;
    let label = |i: usize| state_label(sc, i);

    // history
    let steps = runs.iter().map(|r| r.steps.len()).max().unwrap_or(1).max(1);
    let ext = |f: &dyn Fn(&mpc::simulate::StepRecord) -> f64| {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for r in runs {
            for s in &r.steps {
                lo = lo.min(f(s));
                hi = hi.max(f(s));
            }
        }
        if !lo.is_finite() {
            return (-1.0, 1.0);
        }
        let pad = 0.1 * (hi - lo).max(1e-9);
        (lo - pad, hi + pad)
    };
    let (ylo, yhi) = ext(&|s| s.x[hs]);
    let mut chart = ChartBuilder::on(&left)
        .caption(format!("{} over time", label(hs)), ("sans-serif", CAPTION))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(0f64..steps as f64, ylo..yhi)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("time step")
        .y_desc(label(hs))
        .x_label_formatter(&|v| format!("{v:.0}"))
        .label_style(("sans-serif", LABELS))
        .axis_desc_style(("sans-serif", AXIS_DESC))
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, r) in runs.iter().enumerate() {
        let color = Palette99::pick(i).mix(0.6);
        chart
            .draw_series(LineSeries::new(
                r.steps.iter().map(|s| (s.k as f64, s.x[hs])),
                color.stroke_width(1),
            ))
            .map_err(|e| e.to_string())?;
    }
    // the infeasible runs' last states (named in the title)
    chart
        .draw_series(runs.iter().filter_map(|r| {
            r.infeasible_at
                .map(|k| Circle::new((k as f64, r.final_state[hs]), 5, RED.stroke_width(2)))
        }))
        .map_err(|e| e.to_string())?;

    // phase plane
    let (xlo, xhi) = ext(&|s| s.x[px]);
    let (plo, phi) = ext(&|s| s.x[py]);
    let (xlo, xhi, plo, phi) = match sc.plot.phase_box {
        Some([a, b, c, d]) => (
            xlo.min(a * 1.1),
            xhi.max(b * 1.1),
            plo.min(c * 1.1),
            phi.max(d * 1.1),
        ),
        None => (xlo, xhi, plo, phi),
    };
    let mut chart = ChartBuilder::on(&right)
        .caption(
            format!(
                "{} vs {}{}",
                label(py),
                label(px),
                if sc.plot.phase_box.is_some() {
                    " (dashed: Y)"
                } else {
                    ""
                }
            ),
            ("sans-serif", CAPTION),
        )
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(xlo..xhi, plo..phi)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(label(px))
        .y_desc(label(py))
        .label_style(("sans-serif", LABELS))
        .axis_desc_style(("sans-serif", AXIS_DESC))
        .draw()
        .map_err(|e| e.to_string())?;
    if let Some([a, b, c, d]) = sc.plot.phase_box {
        let pts = vec![(a, c), (b, c), (b, d), (a, d), (a, c)];
        chart
            .draw_series(DashedLineSeries::new(pts, 6, 4, BLACK.stroke_width(1)))
            .map_err(|e| e.to_string())?;
    }
    if let Some(v) = xc.filter(|v| v.len() >= 3) {
        let mut pts = v.to_vec();
        pts.push(v[0]);
        chart
            .draw_series(DashedLineSeries::new(pts, 3, 3, BLUE.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label("X_C (2.34)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLUE));
        chart
            .configure_series_labels()
            .label_font(("sans-serif", LABELS))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    for (i, r) in runs.iter().take(sc.plot.phase_runs.max(1)).enumerate() {
        let color = Palette99::pick(i);
        chart
            .draw_series(LineSeries::new(
                r.steps.iter().map(|s| (s.x[px], s.x[py])),
                color.stroke_width(1),
            ))
            .map_err(|e| e.to_string())?;
    }
    // cumulative fuel Σ‖u‖₁ (Fig. 2-3)
    let cumulative: Vec<Vec<(f64, f64)>> = runs
        .iter()
        .map(|r| {
            let mut acc = 0.0;
            r.steps
                .iter()
                .map(|s| {
                    acc += s.u.iter().map(|v| v.abs()).sum::<f64>();
                    (s.k as f64, acc)
                })
                .collect()
        })
        .collect();
    let fmax = cumulative
        .iter()
        .filter_map(|c| c.last().map(|p| p.1))
        .fold(0.0, f64::max)
        .max(1e-9)
        * 1.05;
    let mut chart = ChartBuilder::on(&fuel_area)
        .caption("cumulative fuel Σ ‖u‖₁", ("sans-serif", CAPTION))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(0f64..steps as f64, 0f64..fmax)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("time step")
        .y_desc("fuel")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .label_style(("sans-serif", LABELS))
        .axis_desc_style(("sans-serif", AXIS_DESC))
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, c) in cumulative.into_iter().enumerate() {
        chart
            .draw_series(LineSeries::new(
                c,
                Palette99::pick(i).mix(0.6).stroke_width(1),
            ))
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())?;
    Ok(())
}

/// Team plots (Figs. 4-2, 4-3): the first state of every subsystem over time (run 0),
/// the largest pairwise difference of those states over time (all runs), and subsystem
/// 0's against subsystem 1's first state (leader–follower, all runs).
/// `limit`: the pairwise separation limit, drawn on the middle panel when known.
pub fn write_team(
    path: &Path,
    name: &str,
    runs: &[mpc::dmpc::TeamRun],
    limit: Option<f64>,
) -> Result<(), String> {
    let root = SVGBackend::new(path, (1680, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let (left, rest) = root.split_horizontally(620);
    let (middle, right) = rest.split_horizontally(560);
    let steps = runs
        .iter()
        .map(|r| r.states.len())
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    let first = |r: &mpc::dmpc::TeamRun, k: usize, p: usize| r.states[k][p][0];
    let np = runs
        .first()
        .and_then(|r| r.states.first())
        .map_or(0, |s| s.len());
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for r in runs {
        for s in &r.states {
            for x in s {
                lo = lo.min(x[0]);
                hi = hi.max(x[0]);
            }
        }
    }
    if !lo.is_finite() {
        lo = -1.0;
        hi = 1.0;
    }
    let pad = 0.1 * (hi - lo).max(1e-9);
    let (lo, hi) = (lo - pad, hi + pad);
    let mut chart = ChartBuilder::on(&left)
        .caption(
            format!("{name}: x[0] of each subsystem (run 0)"),
            ("sans-serif", CAPTION),
        )
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(0f64..steps, lo..hi)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .y_label_formatter(&tick)
        .x_desc("time step")
        .y_desc("x[0]")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .label_style(("sans-serif", LABELS))
        .axis_desc_style(("sans-serif", AXIS_DESC))
        .draw()
        .map_err(|e| e.to_string())?;
    if let Some(r) = runs.first() {
        for p in 0..np {
            let color = Palette99::pick(p).to_rgba();
            let series = chart
                .draw_series(LineSeries::new(
                    (0..r.states.len()).map(|k| (k as f64, first(r, k, p))),
                    color.stroke_width(2),
                ))
                .map_err(|e| e.to_string())?;
            if np <= 12 {
                series
                    .label(format!("subsystem {p}"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
            }
        }
        if np <= 12 {
            chart
                .configure_series_labels()
                .label_font(("sans-serif", LABELS))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(|e| e.to_string())?;
        }
    }
    let spread: Vec<Vec<(f64, f64)>> = runs
        .iter()
        .map(|r| {
            (0..r.states.len())
                .map(|k| {
                    let v: Vec<f64> = (0..np).map(|p| first(r, k, p)).collect();
                    let (mn, mx) = v
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                            (a.min(x), b.max(x))
                        });
                    (k as f64, mx - mn)
                })
                .collect()
        })
        .collect();
    let smax = spread
        .iter()
        .flatten()
        .map(|p| p.1)
        .fold(limit.unwrap_or(1e-9), f64::max)
        * 1.1;
    let mut chart = ChartBuilder::on(&middle)
        .caption(
            match limit {
                Some(_) => "largest pairwise |x_a[0] − x_b[0]|; red: its limit",
                None => "largest pairwise |x_a[0] − x_b[0]|",
            },
            ("sans-serif", CAPTION - 4),
        )
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(0f64..steps, 0f64..smax)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .y_label_formatter(&tick)
        .x_desc("time step (one colour per run)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .label_style(("sans-serif", LABELS))
        .axis_desc_style(("sans-serif", AXIS_DESC))
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, s) in spread.into_iter().enumerate() {
        chart
            .draw_series(LineSeries::new(
                s,
                Palette99::pick(i).mix(0.7).stroke_width(1),
            ))
            .map_err(|e| e.to_string())?;
    }
    if let Some(l) = limit {
        chart
            .draw_series(DashedLineSeries::new(
                vec![(0.0, l), (steps, l)],
                8,
                5,
                RED.stroke_width(2),
            ))
            .map_err(|e| e.to_string())?;
    }
    let mut chart = ChartBuilder::on(&right)
        .caption("subsystem 1 vs subsystem 0 (x[0])", ("sans-serif", CAPTION))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(lo..hi, lo..hi)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .y_label_formatter(&tick)
        .x_desc("subsystem 0")
        .x_label_formatter(&tick)
        .y_desc("subsystem 1")
        .label_style(("sans-serif", LABELS))
        .axis_desc_style(("sans-serif", AXIS_DESC))
        .draw()
        .map_err(|e| e.to_string())?;
    if np >= 2 {
        for (i, r) in runs.iter().enumerate() {
            chart
                .draw_series(LineSeries::new(
                    (0..r.states.len()).map(|k| (first(r, k, 0), first(r, k, 1))),
                    Palette99::pick(i).stroke_width(1),
                ))
                .map_err(|e| e.to_string())?;
        }
    }
    root.present().map_err(|e| e.to_string())
}

/// Figs. 4-4 and 4-5: per-step time and mean RMS(u) against team size for centralized
/// and decentralized MPC.
pub fn write_scale(path: &Path, rows: &[serde_json::Value]) -> Result<(), String> {
    let root = SVGBackend::new(path, (1200, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let (left, right) = root.split_horizontally(600);
    let get = |r: &serde_json::Value, m: &str, k: &str| -> f64 {
        let v = &r[m][k];
        match v.as_array() {
            Some(a) => a.iter().filter_map(|x| x.as_f64()).sum::<f64>() / a.len().max(1) as f64,
            None => v.as_f64().unwrap_or(f64::NAN),
        }
    };
    let pmax = rows
        .iter()
        .filter_map(|r| r["subsystems"].as_f64())
        .fold(1.0, f64::max)
        + 1.0;
    for (area, key, title, scale) in [
        (&left, "step_time_us_median", "per-step time (ms)", 1e-3),
        (&right, "rms_u", "mean RMS(u)", 1.0),
    ] {
        let ymax = rows
            .iter()
            .flat_map(|r| [get(r, "centralized", key), get(r, "decentralized", key)])
            .filter(|v| v.is_finite())
            .fold(1e-9, f64::max)
            * scale
            * 1.1;
        let mut chart = ChartBuilder::on(area)
            .caption(title, ("sans-serif", CAPTION - 4))
            .margin(12)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d(0f64..pmax, 0f64..ymax)
            .map_err(|e| e.to_string())?;
        draw_axes(&mut chart, "subsystems P", "", AXIS_TEXT)?;
        for (m, color) in [("centralized", RED), ("decentralized", BLUE)] {
            let pts: Vec<(f64, f64)> = rows
                .iter()
                .map(|r| {
                    (
                        r["subsystems"].as_f64().unwrap_or(0.0),
                        get(r, m, key) * scale,
                    )
                })
                .collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
                .map_err(|e| e.to_string())?
                .label(m)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
            chart
                .draw_series(pts.into_iter().map(|p| Circle::new(p, 3, color.filled())))
                .map_err(|e| e.to_string())?;
        }
        chart
            .configure_series_labels()
            .label_font(("sans-serif", LABELS))
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}
