//! `dmpc predict` (Algorithm 5.2 at one point) and `dmpc study` (1-D or 2-D sweeps of
//! the prediction, optionally beside closed-loop simulation, as Figs. 5-2 … 5-6).

use crate::common::design_error;
use crate::scenario::{self, ScenarioError};
use dmpc_scenario::predict_scenario::{self, PredictLoaded};
use indicatif::{ProgressBar, ProgressStyle};
use mpc::performance::{simulated_rms, Prediction, PredictionSpec, Predictor, Region};
use plotters::prelude::*;
use rayon::prelude::*;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::time::Instant;

fn load(path: &Path) -> Result<PredictLoaded, ScenarioError> {
    let text = scenario::read(path)?;
    if dmpc_scenario::kind_of(&text) != dmpc_scenario::FileKind::Predict {
        return Err(ScenarioError::Field {
            file: path.to_path_buf(),
            field: "predict".into(),
            reason:
                "dmpc predict/study need a performance-prediction scenario with a [predict] table"
                    .into(),
        });
    }
    predict_scenario::parse(&text, path)
}

fn region_name(r: Region) -> &'static str {
    match r {
        Region::NotRobust => "not_robust",
        Region::Infeasible => "infeasible",
        Region::Unconstrained => "unconstrained",
        Region::Transition => "transition",
    }
}

/// A gain's entries as `[a, b, …]` (6 significant digits).
fn gains<'a>(k: impl IntoIterator<Item = &'a f64>) -> String {
    let v: Vec<String> = k.into_iter().map(|x| format!("{x:.6}")).collect();
    format!("[{}]", v.join(", "))
}

/// What a region of Algorithm 5.2 means, for the text output.
fn region_meaning(r: Region) -> &'static str {
    match r {
        Region::NotRobust => "W_a > W_p: the design does not cover the actual disturbance; no prediction",
        Region::Infeasible => "W_p > W_max: the tightened sets are empty; no controller",
        Region::Unconstrained => "W_a ≤ W_C: the constraints never bind, MPC acts as the unconstrained law K_L",
        Region::Transition => {
            "W_C < W_a ≤ W_p: the constraints bind part of the time; RMS = ((1 − λ) G(K_L) + λ G(K_H)) W_a with λ = ((W_a − W_C)/W_a)^power, 0 at W_C and small just past it"
        }
    }
}

#[derive(clap::Args)]
pub struct PredictArgs {
    /// Performance-prediction scenario (TOML with a [predict] table).
    pub scenario: PathBuf,
    /// Actual disturbance level W_a (default: predict.wa).
    #[arg(long)]
    pub wa: Option<f64>,
    /// Predicted disturbance level W_p used by the controller (default: predict.wp).
    #[arg(long)]
    pub wp: Option<f64>,
    #[arg(long)]
    pub json: bool,
}

pub fn predict(a: &PredictArgs) -> Result<(), ScenarioError> {
    let loaded = load(&a.scenario)?;
    let field = |name: &str, v: Option<f64>| {
        v.filter(|x| x.is_finite() && *x >= 0.0)
            .ok_or_else(|| ScenarioError::Field {
                file: a.scenario.clone(),
                field: format!("--{name} / predict.{name}"),
                reason: "give a finite level >= 0".into(),
            })
    };
    let wa = field("wa", a.wa.or(loaded.scenario.predict.wa))?;
    let wp = field("wp", a.wp.or(loaded.scenario.predict.wp))?;
    let p = Predictor::new(&loaded.spec).map_err(|e| design_error(&a.scenario, e))?;
    let t = Instant::now();
    let r = p.predict(wa, wp);
    let us = t.elapsed().as_secs_f64() * 1e6;
    let v = json!({
        "scenario": loaded.scenario.name,
        "wa": wa,
        "wp": wp,
        "region": region_name(r.region),
        "w_max": p.w_max,
        "w_c": if r.w_c.is_nan() { p.w_c(wp.min(p.w_max)) } else { r.w_c },
        "g_kl": p.g_kl,
        "g_kh": p.g_kh,
        "lambda": r.lambda,
        "rms": r.rms,
        "k_l": p.k_l.iter().copied().collect::<Vec<f64>>(),
        "k_h": p.k_h.iter().copied().collect::<Vec<f64>>(),
        "predict_time_us": us,
    });
    if a.json {
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
    } else {
        println!("{} (W_a = {wa}, W_p = {wp})", loaded.scenario.name);
        println!("  region     {}", region_name(r.region));
        println!("             ({})", region_meaning(r.region));
        println!("  W_max      {:.6}   (limit of feasibility, 5.26)", p.w_max);
        println!(
            "  W_C(W_p)   {:.6}   (limit of unconstrained operation, 5.30)",
            v["w_c"].as_f64().unwrap_or(f64::NAN)
        );
        println!("  K_L        {}   (unconstrained law)", gains(&p.k_l));
        println!("  K_H        {}   (nilpotent law)", gains(&p.k_h));
        println!("  G(K_L)     {:.6}   G(K_H) {:.6}", p.g_kl, p.g_kh);
        println!("  λ          {:.3e}", r.lambda);
        println!("  RMS(z)     {:.6}", r.rms);
    }
    Ok(())
}

/// `dmpc design` of a prediction scenario: what Algorithm 5.2 computes before any
/// disturbance level is chosen.
pub fn design(path: &Path, as_json: bool) -> Result<(), ScenarioError> {
    let loaded = load(path)?;
    let p = Predictor::new(&loaded.spec).map_err(|e| design_error(path, e))?;
    let v = json!({
        "scenario": loaded.scenario.name,
        "k_h": p.k_h.iter().copied().collect::<Vec<f64>>(),
        "k_l": p.k_l.iter().copied().collect::<Vec<f64>>(),
        "g_kl": p.g_kl,
        "g_kh": p.g_kh,
        "w_max": p.w_max,
        "tightening_per_unit_wp": p.tightening,
    });
    if as_json {
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
    } else {
        println!("{} (performance prediction, Ch. 5)", loaded.scenario.name);
        println!("  K_H (nilpotent)     {}", gains(&p.k_h));
        println!("  K_L (unconstrained) {}", gains(&p.k_l));
        println!(
            "  G(K_L) {:.6}   G(K_H) {:.6}   W_max {:.6}",
            p.g_kl, p.g_kh, p.w_max
        );
    }
    Ok(())
}

/// A swept variable.
#[derive(Debug, Clone, PartialEq)]
enum Var {
    Wa,
    Wp,
    Horizon,
    /// Symmetric bound of one output row.
    Bound(usize),
    /// Diagonal entry of the estimation error map M.
    M(usize),
}

#[derive(Debug, Clone)]
struct Sweep {
    name: String,
    var: Var,
    values: Vec<f64>,
}

fn parse_sweep(s: &str, file: &Path) -> Result<Sweep, ScenarioError> {
    let bad = |reason: String| ScenarioError::Field {
        file: file.to_path_buf(),
        field: format!("sweep `{s}`"),
        reason,
    };
    let (name, range) = s
        .split_once('=')
        .ok_or_else(|| bad("expected variable=lo:hi:count".into()))?;
    let var = match name {
        "wa" => Var::Wa,
        "wp" => Var::Wp,
        "horizon" => Var::Horizon,
        _ => match name.split_once('.') {
            Some(("bound", i)) => Var::Bound(
                i.parse()
                    .map_err(|_| bad(format!("bad output row `{i}`")))?,
            ),
            Some(("m", i)) => Var::M(
                i.parse()
                    .map_err(|_| bad(format!("bad state index `{i}`")))?,
            ),
            _ => {
                return Err(bad(format!(
                    "unknown variable `{name}`; expected wa, wp, horizon, bound.<row> or m.<state>"
                )))
            }
        },
    };
    let parts: Vec<&str> = range.split(':').collect();
    let [lo, hi, n] = parts[..] else {
        return Err(bad("expected lo:hi:count".into()));
    };
    let (lo, hi): (f64, f64) = (
        lo.parse()
            .map_err(|_| bad(format!("bad lower value `{lo}`")))?,
        hi.parse()
            .map_err(|_| bad(format!("bad upper value `{hi}`")))?,
    );
    let n: usize = n.parse().map_err(|_| bad(format!("bad count `{n}`")))?;
    if !(lo.is_finite() && hi.is_finite()) || hi < lo || n == 0 || (n == 1 && hi != lo) {
        return Err(bad(
            "need finite lo <= hi and count >= 1 (count 1 only when lo = hi)".into(),
        ));
    }
    let values = (0..n)
        .map(|i| {
            if n == 1 {
                lo
            } else {
                lo + (hi - lo) * i as f64 / (n - 1) as f64
            }
        })
        .collect::<Vec<_>>();
    if var == Var::Horizon && values.iter().any(|v| v.fract() != 0.0 || *v < 1.0) {
        return Err(bad("horizon values must be whole numbers >= 1".into()));
    }
    Ok(Sweep {
        name: name.to_string(),
        var,
        values,
    })
}

/// The spec with one variable set (wa/wp are not part of the spec).
fn apply(spec: &mut PredictionSpec, var: &Var, v: f64) -> Result<(), String> {
    match var {
        Var::Wa | Var::Wp => {}
        Var::Horizon => spec.horizon = v as usize,
        Var::Bound(i) => {
            let p = &spec.constraints.p;
            if *i >= p.ncols() {
                return Err(format!("bound.{i}: the output has {} rows", p.ncols()));
            }
            let mut hit = false;
            for r in 0..p.nrows() {
                let only_i = (0..p.ncols()).all(|c| c == *i || p[(r, c)] == 0.0);
                if only_i && p[(r, *i)] != 0.0 {
                    spec.constraints.q[r] = v * p[(r, *i)].abs();
                    hit = true;
                }
            }
            if !hit {
                return Err(format!(
                    "bound.{i}: no constraint row bounds output {i} alone"
                ));
            }
        }
        Var::M(i) => {
            let m = spec
                .estimation
                .as_mut()
                .ok_or("m.<i> needs an estimation error map predict.M".to_string())?;
            if *i >= m.nrows().min(m.ncols()) {
                return Err(format!("m.{i}: M is {}×{}", m.nrows(), m.ncols()));
            }
            m[(*i, *i)] = v;
        }
    }
    Ok(())
}

#[derive(clap::Args)]
pub struct StudyArgs {
    /// Performance-prediction scenario (TOML with a [predict] table), or a UAV-team
    /// scenario ([uav_team]) for the CMPC-vs-DMPC study of Section 4.7.
    pub scenario: PathBuf,
    /// UAV teams: team sizes, `2..7` or `2,3,5`.
    #[arg(long)]
    pub sizes: Option<String>,
    /// UAV teams: random instances per size.
    #[arg(long, default_value_t = 4)]
    pub instances: usize,
    /// UAV teams: the largest size also solved centrally (CMPC).
    #[arg(long, default_value_t = 5)]
    pub centralized_max: usize,
    /// `variable=lo:hi:count`, once or twice (default: the scenario's [study] sweep).
    /// Variables: wa, wp, horizon, bound.<output row>, m.<state>.
    #[arg(long)]
    pub sweep: Vec<String>,
    /// Also simulate robust MPC at every robust, feasible point.
    #[arg(long)]
    pub simulate: bool,
    /// Simulation steps per point (default: study.steps).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Independent simulations per point, averaged (default 1).
    #[arg(long, default_value_t = 1)]
    pub runs: usize,
    #[arg(long)]
    pub json: bool,
    /// Write the figure (SVG): prediction left, simulation right.
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

struct Point {
    coords: Vec<f64>,
    wa: f64,
    wp: f64,
    /// The prediction with W_max, or why there is none at this point.
    result: Result<(Prediction, f64), String>,
    simulated: Option<f64>,
    spec: Option<PredictionSpec>,
}

/// The levels at a point: swept, else fixed by `[study]` (absolute or as fractions of
/// W_max and W_p, Section 5.6.2), else `[predict]`.
fn levels(
    st: &dmpc_scenario::predict_scenario::StudyFile,
    pr: &dmpc_scenario::predict_scenario::PredictFile,
    wa: Option<f64>,
    wp: Option<f64>,
    w_max: f64,
) -> Result<(f64, f64), String> {
    let wp = wp
        .or(st.wp)
        .or(st.wp_fraction.map(|f| f * w_max))
        .or(pr.wp)
        .ok_or("no W_p: sweep it or set study.wp, study.wp_fraction or predict.wp")?;
    let wa = wa
        .or(st.wa)
        .or(st.wa_fraction.map(|f| f * wp))
        .or(pr.wa)
        .ok_or("no W_a: sweep it or set study.wa, study.wa_fraction or predict.wa")?;
    Ok((wa, wp))
}

fn predict_point(
    loaded: &PredictLoaded,
    base: &Predictor,
    sweeps: &[Sweep],
    coords: &[f64],
) -> Point {
    let mut spec = loaded.spec.clone();
    let (mut wa, mut wp) = (None, None);
    let mut changed = false;
    let mut result: Result<(Prediction, f64), String> = Ok((base.predict(0.0, 0.0), 0.0));
    for (s, &v) in sweeps.iter().zip(coords) {
        match s.var {
            Var::Wa => wa = Some(v),
            Var::Wp => wp = Some(v),
            _ => {
                changed = true;
                if let Err(e) = apply(&mut spec, &s.var, v) {
                    result = Err(e);
                }
            }
        }
    }
    let owned = if changed && result.is_ok() {
        match Predictor::new(&spec) {
            Ok(p) => Some(p),
            Err(e) => {
                result = Err(e.to_string());
                None
            }
        }
    } else {
        None
    };
    let p = owned.as_ref().unwrap_or(base);
    let (mut wa_v, mut wp_v) = (f64::NAN, f64::NAN);
    if result.is_ok() {
        result = levels(
            &loaded.scenario.study,
            &loaded.scenario.predict,
            wa,
            wp,
            p.w_max,
        )
        .map(|(a, b)| {
            wa_v = a;
            wp_v = b;
            (p.predict(a, b), p.w_max)
        });
    }
    Point {
        coords: coords.to_vec(),
        wa: wa_v,
        wp: wp_v,
        result,
        simulated: None,
        spec: Some(spec),
    }
}

pub fn study(a: &StudyArgs) -> Result<(), ScenarioError> {
    let text = crate::scenario::read(&a.scenario)?;
    if dmpc_scenario::kind_of(&text) == dmpc_scenario::FileKind::Uav {
        let field = |reason: String| ScenarioError::Field {
            file: a.scenario.clone(),
            field: "--sizes".into(),
            reason,
        };
        let spec = a.sizes.clone().unwrap_or_else(|| "2..5".into());
        let sizes: Vec<usize> = if let Some((lo, hi)) = spec.split_once("..") {
            let (lo, hi): (usize, usize) = (
                lo.trim()
                    .parse()
                    .map_err(|_| field(format!("bad range `{spec}`")))?,
                hi.trim()
                    .parse()
                    .map_err(|_| field(format!("bad range `{spec}`")))?,
            );
            (lo..=hi).collect()
        } else {
            spec.split(',')
                .map(|x| {
                    x.trim()
                        .parse()
                        .map_err(|_| field(format!("bad size `{x}`")))
                })
                .collect::<Result<_, _>>()?
        };
        if sizes.is_empty() || sizes.contains(&0) || a.instances == 0 {
            return Err(field("need sizes >= 1 and --instances >= 1".into()));
        }
        return crate::uav_report::study(
            &a.scenario,
            &text,
            &crate::uav_report::StudyOptions {
                sizes: &sizes,
                instances: a.instances,
                centralized_max: a.centralized_max,
                json: a.json,
                plot: a.plot.as_deref(),
            },
        );
    }
    let loaded = load(&a.scenario)?;
    let st = &loaded.scenario.study;
    let texts = if a.sweep.is_empty() {
        st.sweep.clone()
    } else {
        a.sweep.clone()
    };
    let sweeps = texts
        .iter()
        .map(|s| parse_sweep(s, &a.scenario))
        .collect::<Result<Vec<_>, _>>()?;
    let field_err = |field: &str, reason: String| ScenarioError::Field {
        file: a.scenario.clone(),
        field: field.into(),
        reason,
    };
    if sweeps.is_empty() || sweeps.len() > 2 {
        return Err(field_err(
            "--sweep / study.sweep",
            format!("give one or two sweeps, got {}", sweeps.len()),
        ));
    }
    if a.runs == 0 {
        return Err(field_err("--runs", "must be >= 1".into()));
    }
    let steps = a.steps.unwrap_or(st.steps);
    if a.simulate && steps <= st.burn_in {
        return Err(field_err(
            "--steps",
            format!("must exceed the burn-in of {} steps", st.burn_in),
        ));
    }
    if a.simulate && loaded.spec.estimation.is_some() {
        return Err(field_err(
            "--simulate",
            "simulating with estimation error needs output-feedback MPC (thesis Ch. 3), which is not available yet; run the prediction alone".into(),
        ));
    }
    let grid: Vec<Vec<f64>> = match sweeps.as_slice() {
        [s] => s.values.iter().map(|&v| vec![v]).collect(),
        [s, t] => t
            .values
            .iter()
            .flat_map(|&y| s.values.iter().map(move |&x| vec![x, y]))
            .collect(),
        _ => unreachable!("checked above"),
    };
    let t0 = Instant::now();
    let base = Predictor::new(&loaded.spec).map_err(|e| design_error(&a.scenario, e))?;
    let mut points: Vec<Point> = grid
        .iter()
        .map(|c| predict_point(&loaded, &base, &sweeps, c))
        .collect();
    let prediction_time = t0.elapsed().as_secs_f64();
    let mut simulation_time = None;
    if a.simulate {
        let todo = points
            .iter()
            .filter(|p| matches!(&p.result, Ok((r, _)) if matches!(r.region, Region::Unconstrained | Region::Transition)))
            .count();
        let bar = ProgressBar::new((todo * a.runs) as u64);
        bar.set_style(
            ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} simulations",
            )
            .expect("template"),
        );
        let t1 = Instant::now();
        points.par_iter_mut().enumerate().for_each(|(i, pt)| {
            let ok = matches!(&pt.result, Ok((r, _)) if matches!(r.region, Region::Unconstrained | Region::Transition));
            if !ok {
                return;
            }
            let spec = pt.spec.as_ref().expect("kept");
            let mut sum = 0.0;
            let mut n = 0;
            for run in 0..a.runs {
                let seed = st.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add((i * a.runs + run) as u64);
                if let Ok(v) = simulated_rms(spec, pt.wa, pt.wp, steps, st.burn_in, seed) {
                    sum += v * v;
                    n += 1;
                }
                bar.inc(1);
            }
            pt.simulated = (n > 0).then(|| (sum / n as f64).sqrt());
        });
        bar.finish_and_clear();
        simulation_time = Some(t1.elapsed().as_secs_f64());
    }
    let out = json!({
        "scenario": loaded.scenario.name,
        "variables": sweeps.iter().map(|s| json!({"name": s.name, "values": s.values})).collect::<Vec<_>>(),
        "points": points.iter().map(|p| {
            let mut v = json!({"at": p.coords, "wa": p.wa, "wp": p.wp});
            match &p.result {
                Ok((r, w_max)) => {
                    v["region"] = json!(region_name(r.region));
                    v["rms"] = json!(r.rms);
                    v["w_c"] = json!(r.w_c);
                    v["lambda"] = json!(r.lambda);
                    v["w_max"] = json!(w_max);
                }
                Err(e) => {
                    v["region"] = json!("invalid");
                    v["reason"] = json!(e);
                }
            }
            if a.simulate {
                v["simulated"] = json!(p.simulated);
            }
            v
        }).collect::<Vec<_>>(),
        "prediction_time_s": prediction_time,
        "simulation_time_s": simulation_time,
        "speedup": simulation_time.map(|t| t / prediction_time.max(1e-12)),
        "simulation": {"steps": steps, "burn_in": st.burn_in, "runs": a.runs},
    });
    if let Some(path) = &a.plot {
        plot(path, &loaded.scenario.name, &sweeps, &points, a.simulate)
            .map_err(|e| field_err("--plot", e.to_string()))?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&out).expect("json"));
    } else {
        summary(&out, &points);
    }
    Ok(())
}

fn summary(out: &Value, points: &[Point]) {
    let count = |name: &str| {
        points
            .iter()
            .filter(|p| matches!(&p.result, Ok((r, _)) if region_name(r.region) == name))
            .count()
    };
    println!(
        "{}: {} points",
        out["scenario"].as_str().unwrap_or(""),
        points.len()
    );
    for r in ["unconstrained", "transition", "infeasible", "not_robust"] {
        println!("  {r:<14}{}", count(r));
    }
    let invalid = points.iter().filter(|p| p.result.is_err()).count();
    if invalid > 0 {
        println!("  invalid       {invalid}");
    }
    println!(
        "  prediction    {:.3} ms",
        out["prediction_time_s"].as_f64().unwrap_or(0.0) * 1e3
    );
    if let Some(t) = out["simulation_time_s"].as_f64() {
        println!(
            "  simulation    {t:.2} s ({:.0}× the prediction)",
            out["speedup"].as_f64().unwrap_or(f64::NAN)
        );
        for r in ["unconstrained", "transition"] {
            let errs: Vec<f64> = points
                .iter()
                .filter_map(|p| match (&p.result, p.simulated) {
                    (Ok((pr, _)), Some(s)) if region_name(pr.region) == r && pr.rms > 0.0 => {
                        Some(100.0 * (s - pr.rms).abs() / pr.rms)
                    }
                    _ => None,
                })
                .collect();
            if !errs.is_empty() {
                let mean = errs.iter().sum::<f64>() / errs.len() as f64;
                let max = errs.iter().copied().fold(0.0, f64::max);
                println!(
                    "  |sim − pred| / pred in the {r} region: mean {mean:.1} %, max {max:.1} %"
                );
            }
        }
    }
}

type Plot = Result<(), Box<dyn std::error::Error>>;

/// Colour of a value in `[0, 1]` (dark blue → yellow).
fn colour(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let lerp = |a: f64, b: f64| (a + (b - a) * t) as u8;
    RGBColor(lerp(40.0, 250.0), lerp(30.0, 220.0), lerp(130.0, 40.0))
}

fn plot(path: &Path, title: &str, sweeps: &[Sweep], points: &[Point], simulate: bool) -> Plot {
    let panels = if simulate { 2 } else { 1 };
    let root = SVGBackend::new(path, (620 * panels as u32, 520)).into_drawing_area();
    root.fill(&WHITE)?;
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
                    .x_label_area_size(36)
                    .y_label_area_size(56)
                    .build_cartesian_2d(lo..hi.max(lo + 1e-9), 0.0..vmax * 1.1)?;
                chart
                    .configure_mesh()
                    .x_desc(s.name.as_str())
                    .y_desc("RMS(z)")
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
                    .x_label_area_size(36)
                    .y_label_area_size(56)
                    .build_cartesian_2d(x0..x1, y0..y1)?;
                chart
                    .configure_mesh()
                    .x_desc(s.name.as_str())
                    .y_desc(t.name.as_str())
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
    root.present()?;
    Ok(())
}
