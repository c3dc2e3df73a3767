//! The run folder's plots, drawn from the processes' event logs.

use crate::summary::RunLogs;
use dmpc_runtime::events::Hop;
use mpc::summary::percentile;
use plotters::prelude::*;
use std::path::Path;

type Plot = Result<(), Box<dyn std::error::Error>>;

/// The run folder's plots from its logs: trajectories.svg (first state of every
/// subsystem), latency.svg (token-hop histogram), solve_time.svg (per agent per step)
/// and, for UAV and rover teams, paths.svg.
pub fn write_run(out: &Path) -> Plot {
    let logs = RunLogs::read(out);
    let states: Vec<Vec<Vec<f64>>> = logs.refereed().map(|r| r.states.clone()).collect();
    if let Some(first) = states.first() {
        let np = first.len();
        let (lo, hi) = states
            .iter()
            .flatten()
            .filter_map(|x| x.first())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let pad = 0.1 * (hi - lo).max(1e-9);
        let path = out.join("trajectories.svg");
        let root = SVGBackend::new(&path, (900, 480)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption("true first state of each subsystem", ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(0f64..states.len() as f64, (lo - pad)..(hi + pad))?;
        chart
            .configure_mesh()
            .x_desc("step")
            .y_desc("x[0] (true)")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .draw()?;
        for p in 0..np {
            let color = Palette99::pick(p).to_rgba();
            let series = chart.draw_series(LineSeries::new(
                states
                    .iter()
                    .enumerate()
                    .filter_map(|(k, s)| s.get(p).and_then(|x| x.first()).map(|&v| (k as f64, v))),
                color.stroke_width(2),
            ))?;
            if np <= LEGEND_MAX {
                series
                    .label(format!("subsystem {p}"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
            }
        }
        if np <= LEGEND_MAX {
            chart
                .configure_series_labels()
                .label_font(("sans-serif", 13))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()?;
        }
        root.present()?;
    }
    kind_paths(out, &logs)?;
    let hops: Vec<&Hop> = logs.hops().filter(|h| !h.stand_in).collect();
    // hops on the coordinator's host, and (a split team) one-way hops to agents on
    // other hosts, from round trips less the agent's busy time (never two hosts' stamps)
    let local: Vec<f64> = hops
        .iter()
        .map(|h| h.hop_us)
        .filter(|v| v.is_finite())
        .collect();
    let cross: Vec<f64> = hops
        .iter()
        .filter(|h| !h.hop_us.is_finite())
        .map(|h| (h.round_trip_us - h.busy_us) / 2.0)
        .filter(|v| v.is_finite())
        .collect();
    if !local.is_empty() || !cross.is_empty() {
        let mut sorted: Vec<f64> = local.iter().chain(&cross).copied().collect();
        sorted.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
        let top = percentile(&sorted, 0.99).max(1.0) * 1.2;
        let bins = 40usize;
        let histogram = |lat: &[f64]| {
            let mut counts = vec![0u32; bins];
            for v in lat {
                let b = ((v / top) * bins as f64)
                    .floor()
                    .clamp(0.0, (bins - 1) as f64) as usize;
                counts[b] += 1;
            }
            counts
        };
        let (cl, cc) = (histogram(&local), histogram(&cross));
        let highest = cl.iter().chain(&cc).copied().max().unwrap_or(1) + 1;
        let path = out.join("latency.svg");
        let root = SVGBackend::new(&path, (900, 420)).into_drawing_area();
        root.fill(&WHITE)?;
        let caption = if cross.is_empty() {
            "token hop latency (coordinator sent → agent awake); last bin holds the tail"
        } else {
            "token hop latency: on the coordinator's host, and one way to other hosts ((round trip − agent busy) / 2); last bin holds the tail"
        };
        let mut chart = ChartBuilder::on(&root)
            .caption(caption, ("sans-serif", 15))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(0f64..top, 0u32..highest)?;
        chart
            .configure_mesh()
            .x_desc("latency (µs)")
            .y_desc("token hops")
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .draw()?;
        let w = top / bins as f64;
        for (counts, color, label) in [
            (&cl, BLUE, format!("local ({} hops)", local.len())),
            (&cc, RED, format!("cross-host ({} hops)", cross.len())),
        ] {
            if counts.iter().all(|&c| c == 0) {
                continue;
            }
            chart
                .draw_series(counts.iter().enumerate().map(|(i, &c)| {
                    Rectangle::new(
                        [(i as f64 * w, 0), ((i + 1) as f64 * w, c)],
                        color.mix(0.5).filled(),
                    )
                }))?
                .label(label)
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 14, y + 5)], color.mix(0.5).filled())
                });
        }
        if !cross.is_empty() {
            chart
                .configure_series_labels()
                .label_font(("sans-serif", 13))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()?;
        }
        root.present()?;
        solve_times(out, &hops)?;
    }
    Ok(())
}

/// Most agents named in a plot's legend (a 100-mass team would fill the plot).
const LEGEND_MAX: usize = 12;

/// solve_time.svg: each agent's solve time per step on a log scale (solves range over
/// three decades: a UAV's first MILP against one near its goal), in ms when any passes
/// 10 ms. A UAV's line ends with its last plan (an arrived UAV no longer plans).
fn solve_times(out: &Path, hops: &[&Hop]) -> Plot {
    let solved: Vec<&&Hop> = hops
        .iter()
        .filter(|h| h.solve_us.is_finite() && h.solve_us > 0.0)
        .collect();
    let largest = solved.iter().map(|h| h.solve_us).fold(1.0, f64::max);
    let smallest = solved
        .iter()
        .map(|h| h.solve_us)
        .fold(largest, f64::min)
        .min(largest / 10.0);
    let (scale, unit) = if largest > 1e4 {
        (1e-3, "solve time (ms)")
    } else {
        (1.0, "solve time (µs)")
    };
    let path = out.join("solve_time.svg");
    let root = SVGBackend::new(&path, (900, 460)).into_drawing_area();
    root.fill(&WHITE)?;
    let steps = hops.iter().map(|h| h.step as f64).fold(1.0, f64::max) + 1.0;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "solve time per agent per step (log scale)",
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(
            0f64..steps,
            (smallest * scale * 0.8..largest * scale * 1.25).log_scale(),
        )?;
    chart
        .configure_mesh()
        .x_desc("step")
        .y_desc(unit)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .draw()?;
    let np = hops.iter().map(|h| h.subsystem).max().map_or(0, |m| m + 1);
    for p in 0..np {
        let color = Palette99::pick(p).to_rgba();
        let series = chart.draw_series(LineSeries::new(
            solved
                .iter()
                .filter(|h| h.subsystem == p)
                .map(|h| (h.step as f64, h.solve_us * scale)),
            color.stroke_width(2),
        ))?;
        if np <= LEGEND_MAX {
            series
                .label(format!("agent {p}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
        }
    }
    if np <= LEGEND_MAX {
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
    }
    root.present()?;
    Ok(())
}

/// paths.svg for a planar team (the kind's report draws one): each vehicle's true path
/// in the plane (as Fig. 4-6), its goal box (the goal it ended with).
fn kind_paths(out: &Path, logs: &RunLogs) -> Plot {
    let Some(figure) = logs.kind_paths() else {
        return Ok(());
    };
    let file = out.join("paths.svg");
    let root = SVGBackend::new(&file, (760, 760)).into_drawing_area();
    root.fill(&WHITE)?;
    super::draw_paths(&root, &figure, true)?;
    root.present()?;
    Ok(())
}
