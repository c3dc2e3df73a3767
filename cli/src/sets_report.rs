//! `dmpc sets`: the sets of the graphical proof of robustness (Section 2.5.3): C∞,
//! X_F, X_feas, X_next, their sizes, the inclusion X_next ⊆ X_feas, and a figure like
//! Figs. 2-5 … 2-10.

use crate::common::design_error;
use crate::scenario::{self, ScenarioError};
use mpc::design::RobustDesign;
use mpc::feasible::{control_invariant, feasible_sets};
use mpc::sets::HPolytope;
use plotters::prelude::*;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args)]
pub struct SetsArgs {
    /// Single-system scenario with polytopic constraints.
    pub scenario: PathBuf,
    #[arg(long)]
    pub json: bool,
    /// Figure (SVG): X_feas light, X_next dark, X_F dash-dot, C∞ solid (2-D states).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Iteration cap of the C∞ recursion.
    #[arg(long, default_value_t = 200)]
    pub max_iterations: usize,
}

/// A set as JSON: H-representation, facet count, area and vertices in 2-D.
pub fn set_json(s: &HPolytope) -> Value {
    let rows: Vec<Vec<f64>> = (0..s.p.nrows())
        .map(|i| s.p.row(i).iter().copied().collect())
        .collect();
    let mut v = json!({
        "P": rows,
        "q": s.q.iter().copied().collect::<Vec<f64>>(),
        "facets": s.p.nrows(),
    });
    if s.e.nrows() > 0 {
        v["E"] = json!((0..s.e.nrows())
            .map(|i| s.e.row(i).iter().copied().collect::<Vec<f64>>())
            .collect::<Vec<_>>());
        v["f"] = json!(s.f.iter().copied().collect::<Vec<f64>>());
    }
    // an unbounded set says so (its area is not 0 and its vertices are not its corners)
    let bounded = s.is_bounded().ok();
    if let Some(b) = bounded {
        v["bounded"] = json!(b);
    }
    if s.dim() == 2 {
        if bounded == Some(false) {
            v["area"] = json!(f64::INFINITY.to_string());
        } else if s.e.nrows() > 0 {
            v["area"] = json!(0.0);
        } else if let (Ok(a), Ok(vs)) = (s.area_2d(), s.vertices_2d()) {
            v["area"] = json!(a);
            v["vertices"] = json!(vs.iter().map(|p| vec![p[0], p[1]]).collect::<Vec<_>>());
        }
    }
    v
}

pub fn sets(a: &SetsArgs) -> Result<(), ScenarioError> {
    let text = scenario::read(&a.scenario)?;
    if matches!(
        dmpc_scenario::kind_of(&text),
        dmpc_scenario::FileKind::MassTeam | dmpc_scenario::FileKind::Predict
    ) {
        return Err(ScenarioError::Field {
            file: a.scenario.clone(),
            field: "(scenario kind)".into(),
            reason: "dmpc sets needs a single-system scenario".into(),
        });
    }
    let loaded = scenario::parse(&text, &a.scenario)?;
    let err = |e| design_error(&a.scenario, e);
    let t0 = Instant::now();
    let design = RobustDesign::new(&loaded.spec).map_err(err)?;
    let design_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let cinf = control_invariant(&design, a.max_iterations).map_err(err)?;
    let cinf_s = t1.elapsed().as_secs_f64();
    let t2 = Instant::now();
    let fs = feasible_sets(&design).map_err(err)?;
    let feas_s = t2.elapsed().as_secs_f64();
    let inside = fs.next_subset_feasible().map_err(err)?;
    let in_cinf = fs.feasible_within(&cinf.set).map_err(err)?;
    let area = |s: &HPolytope| {
        if s.dim() == 2 && s.e.nrows() == 0 {
            s.area_2d().ok()
        } else {
            None
        }
    };
    let fill = match (area(&fs.x_feas), area(&cinf.set)) {
        (Some(x), Some(c)) if c > 0.0 => Some(x / c),
        _ => None,
    };
    let v = json!({
        "scenario": loaded.scenario.name,
        "c_inf": set_json(&cinf.set),
        "c_inf_iterations": cinf.iterations,
        "x_f": set_json(&design.terminal.polytope),
        "x_feas": set_json(&fs.x_feas),
        "x_next": set_json(&fs.x_next),
        "x_next_subset_x_feas": inside,
        "x_feas_subset_c_inf": in_cinf,
        "x_feas_fills_c_inf": fill,
        "time_s": {"design": design_s, "c_inf": cinf_s, "feasible_sets": feas_s},
    });
    if let Some(path) = &a.plot {
        plot(
            path,
            &loaded.scenario.name,
            &cinf.set,
            &design.terminal.polytope,
            &fs.x_feas,
            &fs.x_next,
        )
        .map_err(|e| crate::common::plot_error(path, e))?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
    } else {
        println!("{}", loaded.scenario.name);
        for (k, label) in [
            ("c_inf", "C∞"),
            ("x_f", "X_F"),
            ("x_feas", "X_feas"),
            ("x_next", "X_next"),
        ] {
            println!(
                "  {label:<7} facets {:>3}   area {}",
                v[k]["facets"],
                v[k]["area"]
                    .as_f64()
                    .map_or("-".into(), |x| format!("{x:.4}"))
            );
        }
        println!(
            "  C∞ found in {} iterations ({:.1} ms); feasible sets {:.1} ms",
            cinf.iterations,
            cinf_s * 1e3,
            feas_s * 1e3
        );
        println!("  X_next ⊆ X_feas: {inside}   X_feas ⊆ C∞: {in_cinf}");
        if let Some(f) = fill {
            println!("  X_feas / C∞ area: {f:.4}");
        }
    }
    Ok(())
}

type Plot = Result<(), Box<dyn std::error::Error>>;

fn outline(s: &HPolytope) -> Vec<(f64, f64)> {
    if s.e.nrows() > 0 {
        // a point (the origin terminal set) or a flat set: mark its least-norm point
        return Vec::new();
    }
    s.vertices_2d()
        .map(|v| v.iter().map(|p| (p[0], p[1])).collect())
        .unwrap_or_default()
}

fn plot(
    path: &Path,
    title: &str,
    cinf: &HPolytope,
    xf: &HPolytope,
    xfeas: &HPolytope,
    xnext: &HPolytope,
) -> Plot {
    if cinf.dim() != 2 {
        return Err("the figure needs a 2-D state".into());
    }
    let sets = [outline(cinf), outline(xf), outline(xfeas), outline(xnext)];
    let (mut lo, mut hi) = (
        (f64::INFINITY, f64::INFINITY),
        (f64::NEG_INFINITY, f64::NEG_INFINITY),
    );
    for p in sets.iter().flatten() {
        lo = (lo.0.min(p.0), lo.1.min(p.1));
        hi = (hi.0.max(p.0), hi.1.max(p.1));
    }
    if !lo.0.is_finite() {
        return Err("no bounded set to draw".into());
    }
    let pad = 0.05 * (hi.0 - lo.0).max(hi.1 - lo.1);
    let root = SVGBackend::new(path, (640, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{title}: X_feas (light), X_next (dark), X_F (dash-dot), C∞ (solid)"),
            ("sans-serif", 15),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(48)
        .build_cartesian_2d((lo.0 - pad)..(hi.0 + pad), (lo.1 - pad)..(hi.1 + pad))?;
    chart.configure_mesh().x_desc("x1").y_desc("x2").draw()?;
    let close = |v: &Vec<(f64, f64)>| {
        let mut v = v.clone();
        if let Some(f) = v.first().copied() {
            v.push(f);
        }
        v
    };
    chart.draw_series(std::iter::once(Polygon::new(
        sets[2].clone(),
        RGBColor(200, 210, 235).filled(),
    )))?;
    chart.draw_series(std::iter::once(Polygon::new(
        sets[3].clone(),
        RGBColor(110, 130, 190).filled(),
    )))?;
    // dash-dot X_F: alternate long and short segments along its boundary
    let xf_line = close(&sets[1]);
    for w in xf_line.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let unit = 0.02 * (hi.0 - lo.0).max(1e-9);
        let mut t = 0.0;
        let mut long = true;
        while t < len {
            let seg = if long { 3.0 * unit } else { unit };
            let t1 = (t + seg).min(len);
            let at = |s: f64| (a.0 + (b.0 - a.0) * s / len, a.1 + (b.1 - a.1) * s / len);
            chart.draw_series(std::iter::once(PathElement::new(
                vec![at(t), at(t1)],
                BLACK.stroke_width(2),
            )))?;
            t = t1 + unit;
            long = !long;
        }
    }
    if sets[1].is_empty() && xf.e.nrows() > 0 {
        chart.draw_series(std::iter::once(Circle::new((0.0, 0.0), 4, BLACK.filled())))?;
    }
    chart.draw_series(std::iter::once(PathElement::new(
        close(&sets[0]),
        BLACK.stroke_width(2),
    )))?;
    root.present()?;
    Ok(())
}
