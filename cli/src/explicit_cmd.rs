//! `dmpc explicit`: the MPC problem of a single-system scenario solved explicitly
//! (Section 6.1): the regions, the law, the comparison with the online solve, the
//! point-location time, Fig. 6-2, and the law exported as C or Rust.

use crate::common::design_error;
use crate::plot::{draw_axes, AxisText, CAPTION};
use crate::scenario::{self, ScenarioError};
use dmpc_scenario::FileKind;
use mpc::design::RobustDesign;
use mpc::explicit::{export, CheckReport, ExplicitLaw, ExploreSettings, PointLocation, Ties};
use mpc::problem::{Formulation, MpcProblem};
use nalgebra::DVector;
use plotters::prelude::*;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args)]
pub struct ExplicitArgs {
    /// Single-system scenario (TOML) with polytopic constraints, e.g.
    /// deploy/scenarios/spheres.toml.
    pub scenario: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Write Fig. 6-2 (the regions coloured by the kind of input, and the law as a heat
    /// map) as SVG; two-state systems only.
    #[arg(long, value_name = "FILE.svg")]
    pub plot: Option<PathBuf>,
    /// Write the law as a dependency-free C99 header.
    #[arg(long, value_name = "FILE.h")]
    pub export_c: Option<PathBuf>,
    /// Write the law as a dependency-free Rust module.
    #[arg(long, value_name = "FILE.rs")]
    pub export_rust: Option<PathBuf>,
    /// Random feasible states at which the law is compared with the online solve.
    #[arg(long, default_value_t = 10_000)]
    pub samples: usize,
    /// Stop with an error beyond this many regions.
    #[arg(long, default_value_t = 20_000)]
    pub max_regions: usize,
    /// Which optimal plan an LP with ties applies: `latest` (of equal-fuel plans, the
    /// one that fires latest) or `least-norm` (the plain least Euclidean norm).
    #[arg(long, value_enum, default_value_t = TiesArg::Latest)]
    pub ties: TiesArg,
}

/// `--ties`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum TiesArg {
    Latest,
    LeastNorm,
}

/// What an input of a region is, as Fig. 6-2 colours it (one-input laws).
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Kind {
    Max,
    Min,
    Zero,
    Intermediate,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Max => "+Umax",
            Kind::Min => "-Umax",
            Kind::Zero => "zero",
            Kind::Intermediate => "intermediate",
        }
    }
    fn colour(self) -> RGBColor {
        match self {
            Kind::Max => RGBColor(214, 39, 40),
            Kind::Min => RGBColor(31, 119, 180),
            Kind::Zero => RGBColor(235, 235, 235),
            Kind::Intermediate => RGBColor(255, 187, 120),
        }
    }
}

/// The kind of each region's first input: constant at the largest magnitude the law
/// applies anywhere (±Umax), constant zero, or anything else.
fn kinds(law: &ExplicitLaw, umax: f64) -> Vec<Kind> {
    (0..law.regions.len())
        .map(|r| {
            let (f, g) = law.input_map(r);
            let tol = 1e-9 * umax.max(1e-12);
            if f.row(0).amax() > tol {
                Kind::Intermediate
            } else if (g[0] - umax).abs() <= tol {
                Kind::Max
            } else if (g[0] + umax).abs() <= tol {
                Kind::Min
            } else if g[0].abs() <= tol {
                Kind::Zero
            } else {
                Kind::Intermediate
            }
        })
        .collect()
}

/// Median time of one point location over `states`, in nanoseconds (21 passes).
fn eval_ns(tree: &PointLocation, states: &[Vec<f64>]) -> f64 {
    let mut u = vec![0.0; tree.nu];
    let mut per_pass = Vec::with_capacity(21);
    let reps = (200_000 / states.len().max(1)).max(1);
    for _ in 0..21 {
        let t = Instant::now();
        for _ in 0..reps {
            for x in states {
                std::hint::black_box(tree.evaluate(std::hint::black_box(x), &mut u));
            }
        }
        per_pass.push(t.elapsed().as_nanos() as f64 / (reps * states.len()) as f64);
    }
    per_pass.sort_by(f64::total_cmp);
    per_pass[per_pass.len() / 2]
}

/// Median time of the online solve (the controller's solver) over `states`, in µs.
fn online_us(
    problem: &MpcProblem,
    settings: &mpc::solver::SolverSettings,
    states: &[Vec<f64>],
) -> Result<f64, String> {
    let mut solver =
        mpc::solver::AnySolver::new(&problem.conic, settings).map_err(|e| e.to_string())?;
    let mut b = vec![0.0; problem.num_rows()];
    let mut q = vec![0.0; problem.num_vars()];
    let mut times = Vec::with_capacity(states.len());
    use mpc::solver::ConicSolver;
    for x in states {
        let x = DVector::from_column_slice(x);
        let t = Instant::now();
        problem.rhs_into(&x, &mut b);
        problem.linear_cost_into(&x, &mut q);
        solver.update_b(&b).map_err(|e| e.to_string())?;
        solver.update_q(&q).map_err(|e| e.to_string())?;
        std::hint::black_box(solver.solve());
        times.push(t.elapsed().as_secs_f64() * 1e6);
    }
    times.sort_by(f64::total_cmp);
    Ok(times.get(times.len() / 2).copied().unwrap_or(f64::NAN))
}

/// The explicit law of a loaded single-system scenario, and the problem it solves (the
/// condensed one: its variables are the inputs and one-norm slacks). Design errors name
/// the file as design errors; the exploration's errors name it with their own text.
pub(crate) fn scenario_law(
    loaded: &scenario::Loaded,
    settings: &ExploreSettings,
) -> Result<(MpcProblem, ExplicitLaw), ScenarioError> {
    let design = RobustDesign::new(&loaded.spec).map_err(|e| design_error(&loaded.file, e))?;
    let problem = MpcProblem::build_with(&design, &loaded.cost, Formulation::Condensed)
        .map_err(|e| design_error(&loaded.file, e))?;
    let law = ExplicitLaw::compute(&problem, settings).map_err(|e| ScenarioError::Explicit {
        file: loaded.file.clone(),
        reason: e.to_string(),
    })?;
    Ok((problem, law))
}

pub fn run(a: &ExplicitArgs) -> Result<(), String> {
    let path = &a.scenario;
    let text = scenario::read(path).map_err(|e| e.to_string())?;
    if dmpc_scenario::kind_of(&text) != FileKind::Single {
        return Err(format!(
            "{}: dmpc explicit takes a single-system scenario (a [system] with one controller), not a team, UAV or prediction scenario",
            path.display()
        ));
    }
    let loaded = scenario::parse(&text, path).map_err(|e| e.to_string())?;
    if a.samples == 0 {
        return Err("--samples must be at least 1".into());
    }
    let settings = ExploreSettings {
        max_regions: a.max_regions,
        ties: match a.ties {
            TiesArg::Latest => Ties::Latest,
            TiesArg::LeastNorm => Ties::LeastNorm,
        },
        ..ExploreSettings::default()
    };
    let started = Instant::now();
    let (problem, law) = scenario_law(&loaded, &settings).map_err(|e| e.to_string())?;
    let compute_ms = started.elapsed().as_secs_f64() * 1e3;
    let check = law
        .check(&problem, a.samples, 1)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let tree = PointLocation::new(&law);
    // the states of the timing: feasible samples of the box
    let states: Vec<Vec<f64>> = {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let mut out = Vec::new();
        let mut u = vec![0.0; tree.nu];
        while out.len() < 1000 {
            let x: Vec<f64> = (0..law.dim())
                .map(|i| rng.gen_range(law.lower[i]..=law.upper[i]))
                .collect();
            if tree.evaluate(&x, &mut u).is_some() {
                out.push(x);
            }
        }
        out
    };
    let eval = eval_ns(&tree, &states);
    let online = online_us(
        &problem,
        &loaded.solver_settings(),
        &states[..200.min(states.len())],
    )?;
    let umax = law
        .regions
        .iter()
        .enumerate()
        .filter_map(|(r, _)| {
            let (f, g) = law.input_map(r);
            (f.row(0).amax() < 1e-12).then_some(g[0].abs())
        })
        .fold(0.0, f64::max);
    let kinds = if law.nu() == 1 {
        Some(kinds(&law, umax))
    } else {
        None
    };
    let title = format!("{} ({})", loaded.scenario.name, path.display());
    if let Some(p) = &a.export_c {
        std::fs::write(p, export::c_header(&tree, &title))
            .map_err(|e| format!("{}: {e}", p.display()))?;
    }
    if let Some(p) = &a.export_rust {
        std::fs::write(p, export::rust_source(&tree, &title))
            .map_err(|e| format!("{}: {e}", p.display()))?;
    }
    if let Some(p) = &a.plot {
        plot(p, &law, &tree, kinds.as_deref(), &loaded.scenario, &check)?;
    }
    let kind = if law.program.is_lp() {
        "mp-LP"
    } else {
        "mp-QP"
    };
    if a.json {
        let regions: Vec<_> = (0..law.regions.len())
            .map(|r| {
                let reg = &law.regions[r];
                let (f, g) = law.input_map(r);
                json!({
                    "h": (0..reg.h.nrows()).map(|i| reg.h.row(i).iter().copied().collect::<Vec<_>>()).collect::<Vec<_>>(),
                    "k": reg.k.as_slice(),
                    "f": (0..f.nrows()).map(|i| f.row(i).iter().copied().collect::<Vec<_>>()).collect::<Vec<_>>(),
                    "g": g.as_slice(),
                    "kind": kinds.as_ref().map(|k| k[r].name()),
                })
            })
            .collect();
        let v = json!({
            "scenario": loaded.scenario.name,
            "method": kind,
            "regions": law.regions.len(),
            "check": check_json(&check),
            "eval_ns": eval,
            "online_solve_us": online,
            "compute_ms": compute_ms,
            "tree_depth": tree.depth(),
            "feasible_box": {"lower": law.lower.as_slice(), "upper": law.upper.as_slice()},
            "law": regions,
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&v).map_err(|e| e.to_string())?
        );
        return Ok(());
    }
    println!("scenario   {}  ({})", loaded.scenario.name, path.display());
    println!(
        "explicit   {kind}: {} regions over the feasible set, computed in {compute_ms:.0} ms",
        law.regions.len()
    );
    println!(
        "           feasible set within [{}] .. [{}]",
        fmt(law.lower.as_slice()),
        fmt(law.upper.as_slice())
    );
    if let Some(k) = &kinds {
        let count = |w: Kind| k.iter().filter(|&&x| x == w).count();
        println!(
            "           regions by input (Fig. 6-2): +Umax {}, -Umax {}, zero {}, intermediate {} (Umax = {umax:.4})",
            count(Kind::Max),
            count(Kind::Min),
            count(Kind::Zero),
            count(Kind::Intermediate)
        );
    }
    println!(
        "check      {} random feasible states: max |cost - online| = {:.1e}, max |u - online| = {:.1e}{}, max violation {:.1e}",
        check.samples,
        check.max_cost_error,
        check.max_input_difference,
        if law.program.is_lp() { " (where the LP has ties)" } else { "" },
        check.max_violation
    );
    println!(
        "           uncovered {}, overlaps {}, infeasible states claimed {}",
        check.uncovered, check.overlaps, check.covered_infeasible
    );
    println!(
        "speed      point location {eval:.0} ns (search tree of depth {}), online solve {online:.1} µs",
        tree.depth()
    );
    println!("law        u = F x + g on {{x : H x <= k}} (first 12 regions; --json for all)");
    for r in 0..law.regions.len().min(12) {
        let (f, g) = law.input_map(r);
        println!(
            "  {r:>3}  F = [{}]  g = [{}]  ({} facets){}",
            fmt(f.as_slice()),
            fmt(g.as_slice()),
            law.regions[r].h.nrows(),
            kinds
                .as_ref()
                .map(|k| format!("  {}", k[r].name()))
                .unwrap_or_default()
        );
    }
    for (what, p) in [
        ("C header", &a.export_c),
        ("Rust module", &a.export_rust),
        ("plot", &a.plot),
    ] {
        if let Some(p) = p {
            println!("wrote      {what} {}", p.display());
        }
    }
    Ok(())
}

fn check_json(c: &CheckReport) -> serde_json::Value {
    json!({
        "samples": c.samples,
        "drawn": c.drawn,
        "max_cost_error": c.max_cost_error,
        "max_input_difference": c.max_input_difference,
        "max_violation": c.max_violation,
        "uncovered": c.uncovered,
        "overlaps": c.overlaps,
        "covered_infeasible": c.covered_infeasible,
    })
}

fn fmt(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:.4}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Fig. 6-2: (a) the regions in the x1–x2 plane coloured by the kind of input, (b) the
/// law as a heat map.
fn plot(
    path: &Path,
    law: &ExplicitLaw,
    tree: &PointLocation,
    kinds: Option<&[Kind]>,
    sc: &scenario::Scenario,
    check: &CheckReport,
) -> Result<(), String> {
    if law.dim() != 2 {
        return Err(format!(
            "--plot draws the x1-x2 plane: this system has {} states",
            law.dim()
        ));
    }
    let e = |e: DrawingAreaErrorKind<std::io::Error>| e.to_string();
    let root = SVGBackend::new(path, (1500, 680)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let root = root
        .titled(
            &format!(
                "{}: explicit law, {} regions (equal to the online solve at {} states)",
                sc.name,
                law.regions.len(),
                check.samples
            ),
            ("sans-serif", CAPTION),
        )
        .map_err(e)?;
    let (left, right) = root.split_horizontally(760);
    let label = |i: usize| crate::plot::state_label(sc, i);
    let pad = |lo: f64, hi: f64| (lo - 0.04 * (hi - lo), hi + 0.04 * (hi - lo));
    let (x0, x1) = pad(law.lower[0], law.upper[0]);
    let (y0, y1) = pad(law.lower[1], law.upper[1]);
    let text = AxisText {
        labels: 17,
        names: 20,
    };
    // (a) regions
    let mut chart = ChartBuilder::on(&left)
        .caption("(a) regions, by input", ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(55)
        .y_label_area_size(75)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| e.to_string())?;
    draw_axes(&mut chart, &label(0), &label(1), text)?;
    let mut seen = [false; 4];
    for (r, reg) in law.regions.iter().enumerate() {
        let verts = reg
            .polytope()
            .and_then(|p| p.vertices_2d())
            .map_err(|e| e.to_string())?;
        let pts: Vec<(f64, f64)> = verts.iter().map(|v| (v[0], v[1])).collect();
        let kind = kinds.map(|k| k[r]).unwrap_or(Kind::Intermediate);
        let colour = kind.colour();
        let idx = kind as usize;
        let series = chart
            .draw_series(std::iter::once(Polygon::new(pts.clone(), colour.filled())))
            .map_err(|e| e.to_string())?;
        if kinds.is_some() && !seen[idx] {
            seen[idx] = true;
            series.label(kind.name()).legend(move |(x, y)| {
                Rectangle::new([(x, y - 7), (x + 18, y + 7)], colour.filled())
            });
        }
        let mut ring = pts;
        if let Some(first) = ring.first().copied() {
            ring.push(first);
        }
        chart
            .draw_series(std::iter::once(PathElement::new(
                ring,
                BLACK.stroke_width(1),
            )))
            .map_err(|e| e.to_string())?;
    }
    if kinds.is_some() {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 18))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    // (b) heat map of the first input
    let (map_area, bar) = right.split_horizontally(640);
    let mut chart = ChartBuilder::on(&map_area)
        .caption("(b) the law u(x), first input", ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(55)
        .y_label_area_size(75)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| e.to_string())?;
    draw_axes(&mut chart, &label(0), &label(1), text)?;
    let n = 220;
    let (dx, dy) = ((x1 - x0) / n as f64, (y1 - y0) / n as f64);
    let mut u = vec![0.0; tree.nu];
    let mut cells = Vec::with_capacity(n * n);
    let mut umax: f64 = 1e-12;
    for i in 0..n {
        for j in 0..n {
            let x = [x0 + (i as f64 + 0.5) * dx, y0 + (j as f64 + 0.5) * dy];
            if tree.evaluate(&x, &mut u).is_some() {
                umax = umax.max(u[0].abs());
                cells.push((i, j, Some(u[0])));
            } else {
                cells.push((i, j, None));
            }
        }
    }
    let colour = |v: f64| {
        let t = (v / umax).clamp(-1.0, 1.0);
        // blue (−) – white (0) – red (+)
        if t >= 0.0 {
            RGBColor(255, (255.0 * (1.0 - t)) as u8, (255.0 * (1.0 - t)) as u8)
        } else {
            RGBColor((255.0 * (1.0 + t)) as u8, (255.0 * (1.0 + t)) as u8, 255)
        }
    };
    chart
        .draw_series(cells.iter().map(|&(i, j, v)| {
            let c = v.map(colour).unwrap_or(RGBColor(190, 190, 190));
            let (xa, ya) = (x0 + i as f64 * dx, y0 + j as f64 * dy);
            Rectangle::new([(xa, ya), (xa + dx, ya + dy)], c.filled())
        }))
        .map_err(|e| e.to_string())?;
    // colour bar
    let mut bar_chart = ChartBuilder::on(&bar)
        .margin_top(60)
        .margin_bottom(70)
        .margin_left(5)
        .margin_right(10)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..1.0, -umax..umax)
        .map_err(|e| e.to_string())?;
    bar_chart
        .configure_mesh()
        .disable_x_mesh()
        .disable_x_axis()
        .y_label_style(("sans-serif", 15))
        .y_label_formatter(&crate::plot::tick)
        .y_desc("u (grey: infeasible)")
        .axis_desc_style(("sans-serif", 17))
        .draw()
        .map_err(|e| e.to_string())?;
    let steps = 100;
    bar_chart
        .draw_series((0..steps).map(|k| {
            let v0 = -umax + 2.0 * umax * k as f64 / steps as f64;
            let v1 = -umax + 2.0 * umax * (k + 1) as f64 / steps as f64;
            Rectangle::new([(0.0, v0), (1.0, v1)], colour(0.5 * (v0 + v1)).filled())
        }))
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}
