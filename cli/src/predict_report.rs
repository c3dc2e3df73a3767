//! `dmpc predict` (Algorithm 5.2 at one point) and the design summary of a
//! performance-prediction scenario. `dmpc study` sweeps it: see [`crate::study`].

use crate::common::design_error;
use crate::scenario::{self, ScenarioError};
use dmpc_scenario::predict_scenario::{self, PredictLoaded};
use mpc::performance::{Predictor, Region};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;

pub(crate) fn load(path: &Path) -> Result<PredictLoaded, ScenarioError> {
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

pub(crate) fn region_name(r: Region) -> &'static str {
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
    let mut v = serde_json::to_value(mpc::summary::PredictSummary::of(&p, wa, wp, &r))
        .expect("a summary serializes");
    v["scenario"] = json!(loaded.scenario.name);
    v["predict_time_us"] = json!(us);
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
