//! `dmpc study`: 1-D or 2-D sweeps of the performance prediction (Algorithm 5.2),
//! optionally beside closed-loop simulation, as Figs. 5-2 … 5-6; for a UAV-team
//! scenario, the CMPC-vs-DMPC study of Section 4.7.

mod plot;
mod sweep;

use crate::common::design_error;
use crate::predict_report::{load, region_name};
use crate::scenario::ScenarioError;
use dmpc_scenario::predict_scenario::PredictLoaded;
use indicatif::{ProgressBar, ProgressStyle};
use mpc::performance::{simulated_rms, Prediction, PredictionSpec, Predictor, Region};
use plot::plot;
use rayon::prelude::*;
use serde_json::{json, Value};
use std::path::PathBuf;
use std::time::Instant;
use sweep::{apply, parse_sweep, Sweep, Var};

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

/// One point of the sweep.
pub(super) struct Point {
    pub(super) coords: Vec<f64>,
    pub(super) wa: f64,
    pub(super) wp: f64,
    /// The prediction with W_max, or why there is none at this point.
    pub(super) result: Result<(Prediction, f64), String>,
    pub(super) simulated: Option<f64>,
    pub(super) spec: Option<PredictionSpec>,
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
