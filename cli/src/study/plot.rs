//! The figure of `dmpc study`: the predicted RMS over the sweep, beside the simulated
//! one (Figs. 5-2 … 5-6).

use super::sweep::Sweep;
use super::Point;
use mpc::performance::Region;
use plotters::prelude::*;
use std::path::Path;

pub(super) type Plot = Result<(), Box<dyn std::error::Error>>;

/// Colour of a value in `[0, 1]` (dark blue → yellow).
fn colour(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let lerp = |a: f64, b: f64| (a + (b - a) * t) as u8;
    RGBColor(lerp(40.0, 250.0), lerp(30.0, 220.0), lerp(130.0, 40.0))
}

pub(super) fn plot(
    path: &Path,
    title: &str,
    sweeps: &[Sweep],
    points: &[Point],
    simulate: bool,
) -> Plot {
    let panels = if simulate { 2 } else { 1 };
    let map = sweeps.len() == 2;
    // a 2-D sweep is a colour map: a strip below it says what the colours mean
    let height = if map { 600 } else { 520 };
    let root = SVGBackend::new(path, (620 * panels as u32, height)).into_drawing_area();
    root.fill(&WHITE)?;
    let (root, strip) = if map {
        let (a, b) = root.split_vertically(520);
        (a, Some(b))
    } else {
        (root, None)
    };
    let areas = root.split_evenly((1, panels));
    let rms = |p: &Point, sim: bool| -> Option<f64> {
        if sim {
            p.simulated
        } else {
            p.result
                .as_ref()
                .ok()
                .map(|(r, _)| r.rms)
                .filter(|v| v.is_finite())
        }
    };
    let vmax = points
        .iter()
        .flat_map(|p| [rms(p, false), rms(p, true)])
        .flatten()
        .fold(1e-12, f64::max);
    for (k, area) in areas.iter().enumerate() {
        let sim = k == 1;
        let label = if sim { "simulation" } else { "prediction" };
        match sweeps {
            [s] => {
                let (lo, hi) = (s.values[0], *s.values.last().expect("values"));
                let mut chart = ChartBuilder::on(area)
                    .caption(format!("{title}: {label}"), ("sans-serif", 18))
                    .margin(12)
                    .x_label_area_size(44)
                    .y_label_area_size(64)
                    .build_cartesian_2d(lo..hi.max(lo + 1e-9), 0.0..vmax * 1.1)?;
                chart
                    .configure_mesh()
                    .x_desc(s.axis())
                    .y_desc("RMS(z)")
                    .x_label_formatter(&crate::plot::tick)
                    .y_label_formatter(&crate::plot::tick)
                    .label_style(("sans-serif", 15))
                    .axis_desc_style(("sans-serif", 17))
                    .draw()?;
                chart.draw_series(LineSeries::new(
                    points
                        .iter()
                        .filter_map(|p| rms(p, false).map(|v| (p.coords[0], v))),
                    BLUE.stroke_width(2),
                ))?;
                if sim {
                    chart.draw_series(points.iter().filter_map(|p| {
                        rms(p, true).map(|v| Circle::new((p.coords[0], v), 3, RED.filled()))
                    }))?;
                }
            }
            [s, t] => {
                let step = |v: &[f64]| if v.len() > 1 { v[1] - v[0] } else { 1.0 };
                let (dx, dy) = (step(&s.values), step(&t.values));
                let x0 = s.values[0] - dx / 2.0;
                let x1 = *s.values.last().expect("values") + dx / 2.0;
                let y0 = t.values[0] - dy / 2.0;
                let y1 = *t.values.last().expect("values") + dy / 2.0;
                let mut chart = ChartBuilder::on(area)
                    .caption(format!("{title}: {label} of RMS(z)"), ("sans-serif", 18))
                    .margin(12)
                    .x_label_area_size(44)
                    .y_label_area_size(64)
                    .build_cartesian_2d(x0..x1, y0..y1)?;
                chart
                    .configure_mesh()
                    .x_desc(s.axis())
                    .y_desc(t.axis())
                    .x_label_formatter(&crate::plot::tick)
                    .y_label_formatter(&crate::plot::tick)
                    .label_style(("sans-serif", 15))
                    .axis_desc_style(("sans-serif", 17))
                    .draw()?;
                chart.draw_series(points.iter().map(|p| {
                    let (x, y) = (p.coords[0], p.coords[1]);
                    let fill = match (&p.result, rms(p, sim)) {
                        (Ok((r, _)), Some(v)) => {
                            let c = colour(v / vmax);
                            // the unconstrained region is drawn pale, as the thesis's white
                            if !sim && r.region == Region::Unconstrained {
                                let pale = |v: u8| (0.35 * v as f64 + 0.65 * 255.0) as u8;
                                RGBColor(pale(c.0), pale(c.1), pale(c.2)).filled()
                            } else {
                                c.filled()
                            }
                        }
                        _ => RGBColor(225, 225, 225).filled(),
                    };
                    Rectangle::new(
                        [(x - dx / 2.0, y - dy / 2.0), (x + dx / 2.0, y + dy / 2.0)],
                        fill,
                    )
                }))?;
            }
            _ => {}
        }
    }
    if let Some(strip) = strip {
        colour_key(&strip, vmax)?;
    }
    root.present()?;
    Ok(())
}

/// The key of the colour map: the RMS scale, and what pale and grey cells are.
fn colour_key(area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>, vmax: f64) -> Plot {
    let mut chart = ChartBuilder::on(area)
        .margin_left(68)
        .margin_right(24)
        .margin_top(4)
        .x_label_area_size(40)
        .build_cartesian_2d(0.0..vmax, 0.0..1.0)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_y_axis()
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 13))
        .x_desc(
            "RMS(z); pale: unconstrained region (the law K_L); grey: no prediction (W_a > W_p or W_p > W_max)",
        )
        .draw()?;
    let bins = 60;
    chart.draw_series((0..bins).map(|i| {
        let (a, b) = (i as f64 / bins as f64, (i + 1) as f64 / bins as f64);
        Rectangle::new([(a * vmax, 0.0), (b * vmax, 1.0)], colour(a).filled())
    }))?;
    Ok(())
}
