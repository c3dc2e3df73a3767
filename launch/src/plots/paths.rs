//! The path figure of a planar team (as Fig. 4-6), [`PlanarPaths`]: the run folder's
//! `paths.svg` (any kind whose report draws one) and `dmpc sim --plot` of a UAV or rover
//! scenario draw it from their own records.

use super::{tick, AXIS_DESC, CAPTION, LABELS};
use mpc::team_kind::PlanarPaths;
use plotters::prelude::*;

/// Most vehicles named one by one in a path figure's legend.
pub const PATHS_LEGEND_MAX: usize = 12;

/// Draws [`PlanarPaths`] on `area`: each true path from ● its start to ▲ its arrival, its
/// goal box, and the closest sampled approach with the square `‖r − r_p‖∞ < L` the other
/// vehicle stays out of; a legend when `legend` (and at most [`PATHS_LEGEND_MAX`] vehicles).
pub fn draw_paths<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    d: &PlanarPaths,
    legend: bool,
) -> Result<(), String> {
    let e = |e: plotters::drawing::DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let np = d.positions.first().map_or(0, Vec::len);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in d
        .positions
        .iter()
        .flatten()
        .chain(d.goals.iter())
        .flat_map(|r| r.iter())
    {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    if !lo.is_finite() {
        (lo, hi) = (-1.0, 1.0);
    }
    let pad = 0.05 * (hi - lo).max(1e-9) + 0.5;
    let size = if legend {
        (CAPTION - 6, LABELS - 3, AXIS_DESC - 4)
    } else {
        (16, 12, 13)
    };
    let mut chart = ChartBuilder::on(area)
        .caption(&d.title, ("sans-serif", size.0))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(48)
        .build_cartesian_2d((lo - pad)..(hi + pad), (lo - pad)..(hi + pad))
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("x position")
        .y_desc("y position")
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .label_style(("sans-serif", size.1))
        .axis_desc_style(("sans-serif", size.2))
        .draw()
        .map_err(e)?;
    let steps = d.positions.len();
    let at = |p: usize, k: usize| d.positions.get(k).and_then(|s| s.get(p));
    let named = legend && np <= PATHS_LEGEND_MAX;
    for p in 0..np {
        let color = Palette99::pick(p).to_rgba();
        let reached = d.arrived_at.get(p).copied().flatten();
        let end = reached.unwrap_or(steps).min(steps.saturating_sub(1));
        let series = chart
            .draw_series(LineSeries::new(
                (0..=end).filter_map(|k| at(p, k).map(|r| (r[0], r[1]))),
                color.stroke_width(2),
            ))
            .map_err(e)?;
        if named {
            let label = match reached {
                Some(k) => format!("{} {p}: arrived at step {k}", d.noun),
                None => format!("{} {p}: not arrived", d.noun),
            };
            series
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
        }
        if let Some(r) = at(p, 0) {
            chart
                .draw_series(std::iter::once(Circle::new(
                    (r[0], r[1]),
                    4,
                    color.filled(),
                )))
                .map_err(e)?;
        }
        if let Some(r) = reached.and_then(|k| at(p, k)) {
            chart
                .draw_series(std::iter::once(TriangleMarker::new(
                    (r[0], r[1]),
                    7,
                    color.filled(),
                )))
                .map_err(e)?;
        }
        if let Some(g) = d.goals.get(p) {
            match d.goal_tolerance {
                Some(t) => chart.draw_series(std::iter::once(Rectangle::new(
                    [(g[0] - t, g[1] - t), (g[0] + t, g[1] + t)],
                    color.stroke_width(2),
                ))),
                None => chart.draw_series(std::iter::once(Circle::new(
                    (g[0], g[1]),
                    7,
                    color.stroke_width(2),
                ))),
            }
            .map_err(e)?;
        }
    }
    if let (Some((k, p, q, dist)), Some(l)) = (d.closest, d.separation) {
        if let (Some(a), Some(b)) = (at(p, k), at(q, k)) {
            let square = vec![
                (a[0] - l, a[1] - l),
                (a[0] + l, a[1] - l),
                (a[0] + l, a[1] + l),
                (a[0] - l, a[1] + l),
                (a[0] - l, a[1] - l),
            ];
            let between = d
                .min_continuous
                .map(|c| format!("; between samples {c:.3}"))
                .unwrap_or_default();
            let drawn = chart
                .draw_series(DashedLineSeries::new(square, 4, 3, BLACK.stroke_width(1)))
                .map_err(e)?;
            if legend {
                drawn
                    .label(format!(
                        "closest: {}s {p}, {q} at step {k}, ‖Δr‖∞ = {dist:.3} ≥ L = {l}{between}",
                        d.noun
                    ))
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK));
            }
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(a[0], a[1]), (b[0], b[1])],
                    BLACK.stroke_width(1),
                )))
                .map_err(e)?;
        }
    }
    if legend {
        chart
            .configure_series_labels()
            .label_font(("sans-serif", LABELS - 4))
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(e)?;
    }
    Ok(())
}
