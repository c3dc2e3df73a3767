//! Performance-prediction scenarios (thesis Ch. 5): the system (5.1), constraints (5.3),
//! the optimization cost (5.6) and horizon, a `[predict]` table (E, F, G, optional
//! estimation-error map M, interpolation power, σ, default W_a, W_p) and an optional
//! `[study]` table of default sweeps for `dmpc study`.

use crate::scenario::{
    build_constraints, build_system, from_toml, ConstraintSpec, CostFile, Ctx, MatrixSpec,
    ScenarioError, SystemSpec,
};
use mpc::performance::PredictionSpec;
use nalgebra::{DMatrix, DVector};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A performance-prediction scenario file (Ch. 5).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PredictScenario {
    /// The scenario's name.
    pub name: String,
    /// Free-text description (default empty).
    #[serde(default)]
    pub description: String,
    /// Horizon N (steps).
    pub horizon: usize,
    /// `[system]`: the model (5.1).
    pub system: SystemSpec,
    /// `[constraints]`: the output constraints (5.3), a polytope.
    pub constraints: ConstraintSpec,
    /// Must be quadratic (Section 5.3).
    pub cost: CostFile,
    /// `[predict]`: the prediction settings.
    pub predict: PredictFile,
    /// `[study]`: defaults for `dmpc study`.
    #[serde(default)]
    pub study: StudyFile,
}

/// `[predict]`: the disturbance and performance maps and the prediction settings.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PredictFile {
    /// Disturbance input map E (nx × nw): scalar, diagonal list or rows.
    #[serde(rename = "E")]
    pub e: MatrixSpec,
    /// Performance output z = F x + G u (rows).
    #[serde(rename = "F")]
    pub f: MatrixSpec,
    /// G of the performance output z = F x + G u (rows).
    #[serde(rename = "G")]
    pub g: MatrixSpec,
    /// Estimation error map M (nx × ne), Section 5.5.
    #[serde(rename = "M", default)]
    pub m: Option<MatrixSpec>,
    /// Interpolation power r of (5.31).
    #[serde(default = "default_power")]
    pub power: f64,
    /// The (5.27) ellipsoid radius in standard deviations (the thesis: 3).
    #[serde(default = "default_sigma")]
    pub sigma: f64,
    /// Default actual and predicted disturbance levels for `dmpc predict`.
    pub wa: Option<f64>,
    /// Default predicted disturbance level W_p for `dmpc predict`.
    pub wp: Option<f64>,
}

fn default_power() -> f64 {
    4.0
}
fn default_sigma() -> f64 {
    3.0
}

/// `[study]`: defaults for `dmpc study`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StudyFile {
    /// Up to two sweeps `variable=lo:hi:count`; variables `wa`, `wp`, `horizon`,
    /// `bound.<output row>`, `m.<state>` (diagonal entry of M).
    pub sweep: Vec<String>,
    /// Fixed levels when not swept: absolute, or as fractions (W_p of W_max at each
    /// point, W_a of W_p), as in Section 5.6.2.
    pub wa: Option<f64>,
    /// Fixed predicted level W_p.
    pub wp: Option<f64>,
    /// W_p as a fraction of W_max at each point.
    pub wp_fraction: Option<f64>,
    /// W_a as a fraction of W_p.
    pub wa_fraction: Option<f64>,
    /// Simulation settings for `--simulate`.
    pub steps: usize,
    /// Leading steps left out of the simulated RMS (default 50).
    pub burn_in: usize,
    /// Simulation seed (default 1).
    pub seed: u64,
}

impl Default for StudyFile {
    fn default() -> Self {
        Self {
            sweep: Vec::new(),
            wa: None,
            wp: None,
            wp_fraction: None,
            wa_fraction: None,
            steps: 1000,
            burn_in: 50,
            seed: 1,
        }
    }
}

/// A loaded prediction scenario.
pub struct PredictLoaded {
    /// The scenario file's path.
    pub file: PathBuf,
    /// The file as parsed.
    pub scenario: PredictScenario,
    /// The prediction problem and settings.
    pub spec: PredictionSpec,
}

/// True when the TOML text is a prediction scenario (has a `[predict]` table).
pub fn is_predict(text: &str) -> bool {
    toml::from_str::<toml::Table>(text).is_ok_and(|t| t.contains_key("predict"))
}

fn input_map(
    cx: &Ctx,
    field: &str,
    m: &MatrixSpec,
    nx: usize,
) -> Result<DMatrix<f64>, ScenarioError> {
    let out = match m {
        MatrixSpec::Scalar(s) => DMatrix::identity(nx, nx) * *s,
        MatrixSpec::Diagonal(d) if d.len() == nx => {
            DMatrix::from_diagonal(&DVector::from_vec(d.clone()))
        }
        MatrixSpec::Diagonal(d) => {
            return Err(cx.err(
                field,
                format!("diagonal has {} entries, the state has {nx}", d.len()),
            ))
        }
        MatrixSpec::Full(_) => cx.full(field, m)?,
    };
    if out.nrows() != nx {
        return Err(cx.err(
            field,
            format!("has {} rows, the state has {nx}", out.nrows()),
        ));
    }
    if out.iter().any(|v| !v.is_finite()) {
        return Err(cx.err(field, "entries must be finite numbers"));
    }
    Ok(out)
}

/// Parses prediction scenario text (the path is used in messages).
pub fn parse(text: &str, path: &Path) -> Result<PredictLoaded, ScenarioError> {
    let scenario: PredictScenario = from_toml(text, path)?;
    let cx = Ctx::new(path);
    if scenario.horizon == 0 {
        return Err(cx.err("horizon", "must be >= 1"));
    }
    let sys = build_system(&cx, &scenario.system)?;
    let (nx, nu) = (sys.nx(), sys.nu());
    let y = build_constraints(&cx, &scenario.constraints, sys.ny())?;
    if !y.socs.is_empty() {
        return Err(cx.err(
            "constraints.cone",
            "performance prediction needs a polytope Y (5.3)",
        ));
    }
    if scenario.cost.kind != "quadratic" {
        return Err(cx.err(
            "cost.kind",
            "performance prediction needs a quadratic cost (Section 5.3)",
        ));
    }
    let q = cx.weight("cost.Q", &scenario.cost.q, nx, true)?;
    let r = cx.weight("cost.R", &scenario.cost.r, nu, true)?;
    let pr = &scenario.predict;
    let e = input_map(&cx, "predict.E", &pr.e, nx)?;
    let f = cx.full("predict.F", &pr.f)?;
    let g = cx.full("predict.G", &pr.g)?;
    if f.ncols() != nx || g.ncols() != nu || f.nrows() != g.nrows() {
        return Err(cx.err(
            "predict.F/G",
            format!(
                "need F: nz×{nx} and G: nz×{nu} with the same rows, got {}×{} and {}×{}",
                f.nrows(),
                f.ncols(),
                g.nrows(),
                g.ncols()
            ),
        ));
    }
    let estimation =
        pr.m.as_ref()
            .map(|m| input_map(&cx, "predict.M", m, nx))
            .transpose()?;
    for (field, v) in [("predict.wa", pr.wa), ("predict.wp", pr.wp)] {
        if v.is_some_and(|v| !(v.is_finite() && v >= 0.0)) {
            return Err(cx.err(field, "must be finite and >= 0"));
        }
    }
    let spec = PredictionSpec {
        a: sys.a.clone(),
        b: sys.b.clone(),
        c: sys.c.clone(),
        d: sys.d.clone(),
        e,
        f,
        g,
        constraints: y.polytope,
        q,
        r,
        horizon: scenario.horizon,
        power: pr.power,
        sigma: pr.sigma,
        estimation,
    };
    // design-level errors (dimensions, K_H, the unconstrained solution) name the file
    mpc::performance::Predictor::new(&spec).map_err(|e| ScenarioError::Design {
        file: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    Ok(PredictLoaded {
        file: path.to_path_buf(),
        scenario,
        spec,
    })
}
