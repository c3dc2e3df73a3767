//! Scenario files (TOML): parsing, validation and conversion into an `mpc` design.
//! Every error names the file, the field and the reason.

use mpc::cost::StageCost;
use mpc::design::DesignSpec;
use mpc::policy::PolicySpec;
use mpc::sets::{ConvexSet, HPolytope, SampleMode};
use mpc::system::{
    discretize_impulsive, discretize_zoh, double_integrator, hill_impulsive, LinearSystem,
};
use mpc::terminal::TerminalSpec;
use mpc::tightening::{OutputConstraints, SocConstraint, TighteningMethod};
use nalgebra::{DMatrix, DVector};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// An error in a scenario file.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("{file}: cannot read: {reason}")]
    Io { file: PathBuf, reason: String },
    /// An output file (`--plot`, `--log`, …) that cannot be written.
    #[error("{file}: cannot write: {reason}")]
    Write { file: PathBuf, reason: String },
    #[error("{file}: {reason}")]
    Parse { file: PathBuf, reason: String },
    #[error("{file}: field `{field}`: {reason}")]
    Field {
        file: PathBuf,
        field: String,
        reason: String,
    },
    #[error("{file}: the design is not admissible: {reason}")]
    Design { file: PathBuf, reason: String },
}

/// A matrix given as a scalar (× identity), a list (diagonal) or a list of rows.
#[derive(Debug, Clone, Deserialize)]
#[serde(try_from = "toml::Value")]
pub enum MatrixSpec {
    Scalar(f64),
    Diagonal(Vec<f64>),
    Full(Vec<Vec<f64>>),
}

impl TryFrom<toml::Value> for MatrixSpec {
    type Error = String;
    fn try_from(v: toml::Value) -> Result<Self, String> {
        let num = |v: &toml::Value| match v {
            toml::Value::Float(f) => Some(*f),
            toml::Value::Integer(i) => Some(*i as f64),
            _ => None,
        };
        let expected =
            "expected a number (× identity), a list of numbers (diagonal) or a list of rows";
        match &v {
            toml::Value::Array(items) if items.iter().all(|x| num(x).is_some()) => {
                Ok(MatrixSpec::Diagonal(items.iter().filter_map(num).collect()))
            }
            toml::Value::Array(items) => items
                .iter()
                .enumerate()
                .map(|(i, r)| match r {
                    toml::Value::Array(row) => row
                        .iter()
                        .map(|x| num(x).ok_or_else(|| format!("row {i}: entries must be numbers")))
                        .collect(),
                    _ => Err(expected.to_string()),
                })
                .collect::<Result<Vec<Vec<f64>>, String>>()
                .map(MatrixSpec::Full),
            other => num(other)
                .map(MatrixSpec::Scalar)
                .ok_or_else(|| expected.to_string()),
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub horizon: usize,
    pub system: SystemSpec,
    pub constraints: ConstraintSpec,
    pub disturbance: DisturbanceSpec,
    pub policy: PolicyFile,
    pub terminal: TerminalFile,
    pub cost: CostFile,
    #[serde(default)]
    pub tightening: TighteningMethod,
    /// "auto", "condensed", "lifted-terminal" or "sparse" (same optimum, different speed).
    #[serde(default)]
    pub formulation: mpc::problem::Formulation,
    #[serde(default)]
    pub sim: SimFile,
    #[serde(default)]
    pub plot: PlotFile,
    /// Output feedback (Algorithm 3.1): measurements and a finite-memory estimator.
    pub estimator: Option<EstimatorFile>,
    /// A known measurement delay (Algorithm 3.2).
    pub delay: Option<DelayFile>,
    /// Adaptive disturbance bounds (Algorithm 3.3).
    pub adaptive: Option<AdaptiveFile>,
}

/// `[adaptive]`: the initial estimate W(0) is the `[disturbance]` polytope (its rows are
/// the bounding directions E, its offsets q(0)); updates every `update_every` steps with
/// probability `lambda_prime` (3.31); the simulated true disturbance is white Gaussian
/// with `covariance`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveFile {
    pub lambda_prime: f64,
    pub update_every: usize,
    pub covariance: Vec<Vec<f64>>,
}

/// The validated `[adaptive]` settings.
#[derive(Debug, Clone)]
pub struct AdaptiveSetup {
    pub bound: mpc::bounds::VectorBound,
    pub update_every: usize,
    /// Lower-triangular factor of the true disturbance covariance.
    pub covariance_factor: DMatrix<f64>,
}

/// `[delay]`: the state is measured `delay` (in the units of `system.dt`, below one step)
/// before each control instant, with error `|n_i| ≤ noise_i`; `handling` is
/// `"compensate"` (Algorithm 3.2) or `"ignore"` (Algorithm 2.1 on the delayed state).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DelayFile {
    pub delay: f64,
    #[serde(default = "default_handling")]
    pub handling: String,
    pub noise: Option<Vec<f64>>,
}

fn default_handling() -> String {
    "compensate".into()
}

/// The delay parts of a scenario (see [`DelayFile`]).
#[derive(Debug, Clone)]
pub struct DelaySetup {
    pub model: mpc::time_delay::DelayModel,
    pub handling: mpc::time_delay::DelayHandling,
    /// The continuous disturbance held over a step, and the measurement error.
    pub wc: ConvexSet,
    pub noise: ConvexSet,
    pub true_constraints: OutputConstraints,
    pub prediction_correlated: ConvexSet,
}

/// `[estimator]`: `z = F x + v`, `|v_i| ≤ noise_i`, estimate from `memory` measurements
/// (Section 3.2.2); the prediction-error set is `correlated` (3.20) or `simple` (3.7).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatorFile {
    pub kind: String,
    #[serde(rename = "F")]
    pub f: MatrixSpec,
    pub noise: Vec<f64>,
    pub memory: usize,
    #[serde(default = "default_prediction_error")]
    pub prediction_error: String,
}

fn default_prediction_error() -> String {
    "correlated".into()
}

/// The output-feedback parts of a scenario, and the true (untightened) sets.
#[derive(Debug, Clone)]
pub struct OutputFeedback {
    pub estimator: mpc::output_feedback::FiniteMemoryEstimator,
    pub f: DMatrix<f64>,
    pub noise: ConvexSet,
    /// W and Y before the Ch. 3 changes (the plant's disturbance and the true limits).
    pub true_disturbance: ConvexSet,
    pub true_constraints: OutputConstraints,
    pub error_set: ConvexSet,
    pub prediction_simple: ConvexSet,
    pub prediction_correlated: ConvexSet,
    pub correlated: bool,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SystemSpec {
    /// "discrete" (give A, B), "double-integrator" (dt), "hill" (orbit_period, dt;
    /// impulsive ΔV inputs, eq. 2.45), "hill-in-plane" (its radial/in-track part: states
    /// radial, in-track and their rates), "continuous" (Ac, Bc, dt, input).
    #[serde(default = "default_model")]
    pub model: String,
    #[serde(rename = "A")]
    pub a: Option<MatrixSpec>,
    #[serde(rename = "B")]
    pub b: Option<MatrixSpec>,
    #[serde(rename = "Ac")]
    pub ac: Option<MatrixSpec>,
    #[serde(rename = "Bc")]
    pub bc: Option<MatrixSpec>,
    pub dt: Option<f64>,
    pub orbit_period: Option<f64>,
    /// For "continuous": "zoh" (default) or "impulsive".
    pub input: Option<String>,
    #[serde(rename = "C")]
    pub c: MatrixSpec,
    #[serde(rename = "D")]
    pub d: MatrixSpec,
}

fn default_model() -> String {
    "discrete".into()
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstraintSpec {
    /// Symmetric box `|y_i| ≤ bound_i`.
    pub bound: Option<Vec<f64>>,
    pub lower: Option<Vec<f64>>,
    pub upper: Option<Vec<f64>>,
    /// General polytope `P y ≤ q`.
    #[serde(rename = "P")]
    pub p: Option<Vec<Vec<f64>>>,
    pub q: Option<Vec<f64>>,
    /// Second-order cones `‖(y_i)_{i ∈ rows}‖₂ ≤ radius`.
    #[serde(default)]
    pub cone: Vec<ConeFile>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConeFile {
    pub rows: Vec<usize>,
    pub radius: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceSpec {
    /// "box-image" (W = {E z : |z_i| ≤ bound_i}, E defaults to B), "box", "ball",
    /// "polytope".
    pub kind: String,
    #[serde(rename = "E")]
    pub e: Option<MatrixSpec>,
    pub bound: Option<Vec<f64>>,
    pub radius: Option<f64>,
    #[serde(rename = "P")]
    pub p: Option<Vec<Vec<f64>>>,
    pub q: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyFile {
    /// "nilpotent", "lqr", "finite-horizon-lqr", "nilpotent-steps", "gains".
    pub kind: String,
    #[serde(rename = "Q")]
    pub q: Option<MatrixSpec>,
    #[serde(rename = "R")]
    pub r: Option<MatrixSpec>,
    pub steps: Option<usize>,
    pub act_at: Option<Vec<usize>>,
    #[serde(rename = "K")]
    pub k: Option<Vec<Vec<Vec<f64>>>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerminalFile {
    /// "origin", "passive-aperture", "polytope", "mrci" (terminal set I of Section 2.5.3)
    /// or "mroa" (terminal set II; `K` optional: default the candidate policy's gain).
    pub kind: String,
    pub period: Option<usize>,
    /// Iteration cap of the mrci/mroa recursions (default 200).
    pub max_iterations: Option<usize>,
    #[serde(rename = "P")]
    pub p: Option<Vec<Vec<f64>>>,
    pub q: Option<Vec<f64>>,
    #[serde(rename = "K")]
    pub k: Option<Vec<Vec<f64>>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostFile {
    /// "quadratic" or "one-norm".
    pub kind: String,
    #[serde(rename = "Q")]
    pub q: MatrixSpec,
    #[serde(rename = "R")]
    pub r: MatrixSpec,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimFile {
    pub runs: usize,
    pub steps: usize,
    pub seed: u64,
    pub x0: Option<Vec<f64>>,
    /// Several initial states: run `i` starts from entry `i mod len` (replaces x0).
    pub initial_states: Option<Vec<Vec<f64>>>,
    pub disturbance: SampleMode,
    pub time_budget_us: Option<f64>,
}

impl Default for SimFile {
    fn default() -> Self {
        Self {
            runs: 100,
            steps: 100,
            seed: 1,
            x0: None,
            initial_states: None,
            disturbance: SampleMode::Uniform,
            time_budget_us: None,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlotFile {
    /// State plotted against time (Fig. 2-2).
    pub history_state: usize,
    /// Two states for the phase-plane / trajectory plot (Fig. 2-4, 2-11).
    pub phase: [usize; 2],
    pub labels: Vec<String>,
    /// Dashed box drawn on the phase plot: [x_lo, x_hi, y_lo, y_hi].
    pub phase_box: Option<[f64; 4]>,
    /// Runs drawn in the phase plot.
    pub phase_runs: usize,
}

impl Default for PlotFile {
    fn default() -> Self {
        Self {
            history_state: 0,
            phase: [0, 1],
            labels: Vec::new(),
            phase_box: None,
            phase_runs: 4,
        }
    }
}

/// A loaded scenario with its mpc objects.
pub struct Loaded {
    pub file: PathBuf,
    pub scenario: Scenario,
    pub spec: DesignSpec,
    pub cost: StageCost,
    /// Initial states of the runs (one, or several from `sim.initial_states`).
    pub starts: Vec<DVector<f64>>,
    /// Set when the scenario has an `[estimator]`: `spec` then already holds the
    /// effective noise (3.7)/(3.20) and the tightened constraints (3.8).
    pub output_feedback: Option<OutputFeedback>,
    /// Set when the scenario has a `[delay]`; with `compensate`, `spec` holds the
    /// effective noise and the constraints of Algorithm 3.2.
    pub delay: Option<DelaySetup>,
    pub adaptive: Option<AdaptiveSetup>,
}

pub struct Ctx<'a> {
    pub file: &'a Path,
    /// Prepended to field names (e.g. `subsystem[1].` inside a team scenario).
    pub prefix: String,
}

impl<'a> Ctx<'a> {
    pub fn new(file: &'a Path) -> Self {
        Ctx {
            file,
            prefix: String::new(),
        }
    }

    pub fn err(&self, field: &str, reason: impl Into<String>) -> ScenarioError {
        ScenarioError::Field {
            file: self.file.to_path_buf(),
            field: format!("{}{field}", self.prefix),
            reason: reason.into(),
        }
    }

    pub fn full(&self, field: &str, m: &MatrixSpec) -> Result<DMatrix<f64>, ScenarioError> {
        match m {
            MatrixSpec::Full(rows) => self.rows(field, rows),
            _ => Err(self.err(
                field,
                "expected a matrix as a list of rows, e.g. [[1.0, 0.0], [0.0, 1.0]]",
            )),
        }
    }

    pub fn rows(&self, field: &str, rows: &[Vec<f64>]) -> Result<DMatrix<f64>, ScenarioError> {
        if let Some((i, r)) = rows
            .iter()
            .enumerate()
            .find(|(_, r)| r.len() != rows[0].len())
        {
            return Err(self.err(
                field,
                format!(
                    "row {i} has {} entries, row 0 has {}",
                    r.len(),
                    rows[0].len()
                ),
            ));
        }
        if rows.iter().flatten().any(|v| !v.is_finite()) {
            return Err(self.err(field, "entries must be finite numbers"));
        }
        mpc::linalg::from_rows(rows).ok_or_else(|| self.err(field, "ragged matrix"))
    }

    /// Scalar → s·I(n), list → diag, rows → as given (must be `rows_expected × n`).
    pub fn weight(
        &self,
        field: &str,
        m: &MatrixSpec,
        n: usize,
        square: bool,
    ) -> Result<DMatrix<f64>, ScenarioError> {
        let out = match m {
            MatrixSpec::Scalar(s) => DMatrix::identity(n, n) * *s,
            MatrixSpec::Diagonal(d) => {
                if d.len() != n {
                    return Err(self.err(
                        field,
                        format!("diagonal has {} entries, expected {n}", d.len()),
                    ));
                }
                DMatrix::from_diagonal(&DVector::from_vec(d.clone()))
            }
            MatrixSpec::Full(rows) => self.rows(field, rows)?,
        };
        if out.iter().any(|v| !v.is_finite()) {
            return Err(self.err(field, "entries must be finite numbers"));
        }
        if out.ncols() != n || (square && out.nrows() != n) {
            return Err(self.err(
                field,
                format!(
                    "has shape {}x{}, expected {}x{n}",
                    out.nrows(),
                    out.ncols(),
                    if square { n.to_string() } else { "k".into() }
                ),
            ));
        }
        Ok(out)
    }

    /// `{x : P x ≤ q}` from the fields `{section}.P` and `{section}.q`, with `dim` columns
    /// (`what` names that dimension in messages).
    fn polytope(
        &self,
        section: &str,
        p: &Option<Vec<Vec<f64>>>,
        q: &Option<Vec<f64>>,
        dim: usize,
        what: &str,
    ) -> Result<HPolytope, ScenarioError> {
        let (pf, qf) = (format!("{section}.P"), format!("{section}.q"));
        let p = self.rows(&pf, self.need(&pf, p, "a polytope needs P and q")?)?;
        let q = self.need(&qf, q, "a polytope needs P and q")?;
        if p.ncols() != dim {
            return Err(self.err(&pf, format!("has {} columns, {what} {dim}", p.ncols())));
        }
        if q.len() != p.nrows() {
            return Err(self.err(
                &qf,
                format!("has {} entries, P has {} rows", q.len(), p.nrows()),
            ));
        }
        if let Some(i) = q.iter().position(|v| !v.is_finite()) {
            return Err(self.err(&qf, format!("entry {i} must be a finite number")));
        }
        HPolytope::new(p, DVector::from_vec(q.clone()))
            .map_err(|e| self.err(section, e.to_string()))
    }

    /// Fields that do not apply to the chosen kind are errors, not silently ignored:
    /// `given` lists every optional field of the section with whether it is present.
    fn only(
        &self,
        section: &str,
        kind: &str,
        given: &[(&str, bool)],
        allowed: &[&str],
    ) -> Result<(), ScenarioError> {
        match given
            .iter()
            .find(|(name, present)| *present && !allowed.contains(name))
        {
            Some((name, _)) => Err(self.err(
                &format!("{section}.{name}"),
                format!("does not apply to {kind}; remove it"),
            )),
            None => Ok(()),
        }
    }

    fn need<'b, T>(
        &self,
        field: &str,
        v: &'b Option<T>,
        why: &str,
    ) -> Result<&'b T, ScenarioError> {
        v.as_ref()
            .ok_or_else(|| self.err(field, format!("missing: {why}")))
    }
}

/// Reads a scenario file's text.
pub fn read(path: &Path) -> Result<String, ScenarioError> {
    std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
        file: path.to_path_buf(),
        reason: e.to_string(),
    })
}

/// Deserialises TOML text, naming the file (and TOML's line/column) in errors.
pub fn from_toml<T: serde::de::DeserializeOwned>(
    text: &str,
    path: &Path,
) -> Result<T, ScenarioError> {
    toml::from_str(text).map_err(|e| {
        // a key missing from the top level is reported by toml at line 1, column 1 (the
        // document is the table), which points at whatever the file starts with
        let top_level = e.span().is_some_and(|s| s.start == 0);
        let reason = if top_level && e.message().starts_with("missing field") {
            format!(
                "{} at the top level of the file (a key before the first [table])",
                e.message().trim_end()
            )
        } else {
            e.to_string().trim_end().to_string()
        };
        ScenarioError::Parse {
            file: path.to_path_buf(),
            reason,
        }
    })
}

/// Parses scenario text (the path is used in messages).
pub fn parse(text: &str, path: &Path) -> Result<Loaded, ScenarioError> {
    let scenario: Scenario = from_toml(text, path)?;
    let cx = Ctx::new(path);
    let system = build_system(&cx, &scenario.system)?;
    let (nx, nu, ny) = (system.nx(), system.nu(), system.ny());
    let constraints = build_constraints(&cx, &scenario.constraints, ny)?;
    let disturbance = build_disturbance(&cx, &scenario.disturbance, &system)?;
    let policy = build_policy(&cx, &scenario.policy, nx, nu)?;
    let terminal = build_terminal(&cx, &scenario.terminal, nx, nu)?;
    let cost = build_cost(&cx, &scenario.cost, nx, nu)?;
    if scenario.horizon == 0 {
        return Err(cx.err("horizon", "must be >= 1"));
    }
    let starts = match (&scenario.sim.x0, &scenario.sim.initial_states) {
        (Some(_), Some(_)) => {
            return Err(cx.err(
                "sim.initial_states",
                "give either x0 or initial_states, not both",
            ))
        }
        (Some(v), None) if v.len() != nx => {
            return Err(cx.err(
                "sim.x0",
                format!("has {} entries, the system has {nx} states", v.len()),
            ))
        }
        (Some(v), None) => vec![DVector::from_vec(v.clone())],
        (None, Some(list)) => {
            if list.is_empty() {
                return Err(cx.err("sim.initial_states", "must not be empty"));
            }
            if let Some((i, v)) = list.iter().enumerate().find(|(_, v)| v.len() != nx) {
                return Err(cx.err(
                    &format!("sim.initial_states[{i}]"),
                    format!("has {} entries, the system has {nx} states", v.len()),
                ));
            }
            list.iter().map(|v| DVector::from_vec(v.clone())).collect()
        }
        (None, None) => vec![DVector::zeros(nx)],
    };
    if let Some(i) = starts.iter().position(|v| v.iter().any(|x| !x.is_finite())) {
        return Err(cx.err(
            if scenario.sim.x0.is_some() {
                "sim.x0".to_string()
            } else {
                format!("sim.initial_states[{i}]")
            }
            .as_str(),
            "entries must be finite numbers",
        ));
    }
    if let Some(b) = scenario.plot.phase_box {
        if !(b.iter().all(|v| v.is_finite()) && b[0] < b[1] && b[2] < b[3]) {
            return Err(cx.err(
                "plot.phase_box",
                "must be [x_lo, x_hi, y_lo, y_hi] with finite lo < hi",
            ));
        }
    }
    for (k, i) in [
        ("plot.history_state", scenario.plot.history_state),
        (
            "plot.phase",
            scenario.plot.phase[0].max(scenario.plot.phase[1]),
        ),
    ] {
        if i >= nx {
            return Err(cx.err(
                k,
                format!("state index {i} out of range (the system has {nx} states)"),
            ));
        }
    }
    if scenario.sim.steps == 0 {
        return Err(cx.err("sim.steps", "must be >= 1"));
    }
    if let Some(t) = scenario.sim.time_budget_us {
        if !(t.is_finite() && t > 0.0) {
            return Err(cx.err("sim.time_budget_us", "must be > 0"));
        }
    }
    let output_feedback = match &scenario.estimator {
        None => None,
        Some(e) => Some(build_estimator(
            &cx,
            e,
            &system,
            &disturbance,
            &constraints,
        )?),
    };
    let delay = match &scenario.delay {
        None => None,
        Some(d) => {
            if output_feedback.is_some() {
                return Err(cx.err(
                    "delay",
                    "combine [delay] with [estimator] is not supported yet; use one",
                ));
            }
            Some(build_delay(&cx, d, &scenario, &system, &constraints)?)
        }
    };
    let (disturbance, constraints) = match &delay {
        Some(ds) if ds.handling == mpc::time_delay::DelayHandling::Compensate => {
            let e = ds
                .model
                .error_set(&ds.wc, &ds.noise)
                .map_err(|e| cx.err("delay", e.to_string()))?;
            (
                ds.prediction_correlated.clone(),
                mpc::output_feedback::tightened_for_estimation(&constraints, &system.c, &e)
                    .map_err(|e| cx.err("delay", e.to_string()))?,
            )
        }
        _ => (disturbance, constraints),
    };
    let (disturbance, constraints) = match &output_feedback {
        None => (disturbance, constraints),
        Some(of) => (
            if of.correlated {
                of.prediction_correlated.clone()
            } else {
                of.prediction_simple.clone()
            },
            mpc::output_feedback::tightened_for_estimation(&constraints, &system.c, &of.error_set)
                .map_err(|e| cx.err("estimator", e.to_string()))?,
        ),
    };
    let spec = DesignSpec {
        system,
        disturbance,
        constraints,
        horizon: scenario.horizon,
        policy,
        terminal,
        tightening: scenario.tightening,
        robust: true,
    };
    let adaptive = match &scenario.adaptive {
        None => None,
        Some(a) => Some(build_adaptive(&cx, a, &spec.disturbance)?),
    };
    Ok(Loaded {
        output_feedback,
        delay,
        adaptive,
        file: path.to_path_buf(),
        scenario,
        spec,
        cost,
        starts,
    })
}

fn build_adaptive(
    cx: &Ctx,
    a: &AdaptiveFile,
    w: &ConvexSet,
) -> Result<AdaptiveSetup, ScenarioError> {
    let ConvexSet::Polytope(poly) = w else {
        return Err(cx.err("adaptive", "the initial estimate W(0) must be a disturbance of kind \"polytope\" (its rows are the bounding directions)"));
    };
    if a.update_every == 0 {
        return Err(cx.err("adaptive.update_every", "must be >= 1"));
    }
    let bound = mpc::bounds::VectorBound::new(poly.p.clone(), poly.q.clone(), a.lambda_prime)
        .map_err(|e| cx.err("adaptive", e.to_string()))?;
    let cov = cx.rows("adaptive.covariance", &a.covariance)?;
    if cov.nrows() != poly.dim() || cov.ncols() != poly.dim() {
        return Err(cx.err(
            "adaptive.covariance",
            format!("must be {0}x{0}", poly.dim()),
        ));
    }
    let factor = cov
        .clone()
        .cholesky()
        .ok_or_else(|| cx.err("adaptive.covariance", "must be symmetric positive definite"))?
        .l();
    Ok(AdaptiveSetup {
        bound,
        update_every: a.update_every,
        covariance_factor: factor,
    })
}

fn build_delay(
    cx: &Ctx,
    d: &DelayFile,
    scenario: &Scenario,
    system: &LinearSystem,
    y: &OutputConstraints,
) -> Result<DelaySetup, ScenarioError> {
    let cm = continuous_model(cx, &scenario.system)?.ok_or_else(|| {
        cx.err("delay", "a delay needs a continuous-time model: system.model = \"double-integrator\" or \"continuous\" (zoh)")
    })?;
    let dist = &scenario.disturbance;
    if dist.kind != "box-image" || dist.e.is_some() {
        return Err(cx.err(
            "delay",
            "the delay model takes the disturbance as a force held over the step: disturbance.kind = \"box-image\" with E = B (the default)",
        ));
    }
    let bound = dist.bound.clone().unwrap_or_default();
    let wc = ConvexSet::symmetric_box(DVector::from_vec(bound));
    let model = mpc::time_delay::DelayModel::new(&cm.ac, &cm.bc, &cm.bc, cm.dt, d.delay)
        .map_err(|e| cx.err("delay.delay", e.to_string()))?;
    let nx = system.nx();
    let noise = match &d.noise {
        None => ConvexSet::Point(DVector::zeros(nx)),
        Some(v) if v.len() == nx && v.iter().all(|x| x.is_finite() && *x >= 0.0) => {
            ConvexSet::symmetric_box(DVector::from_vec(v.clone()))
        }
        Some(_) => return Err(cx.err("delay.noise", format!("needs {nx} finite bounds >= 0"))),
    };
    let handling = match d.handling.as_str() {
        "compensate" => mpc::time_delay::DelayHandling::Compensate,
        "ignore" => mpc::time_delay::DelayHandling::Ignore,
        other => {
            return Err(cx.err(
                "delay.handling",
                format!("unknown `{other}`; expected \"compensate\" or \"ignore\""),
            ))
        }
    };
    let prediction_correlated = model
        .prediction_error_correlated(&wc, &noise)
        .map_err(|e| cx.err("delay", e.to_string()))?;
    Ok(DelaySetup {
        model,
        handling,
        wc,
        noise,
        true_constraints: y.clone(),
        prediction_correlated,
    })
}

fn build_estimator(
    cx: &Ctx,
    e: &EstimatorFile,
    system: &LinearSystem,
    w: &ConvexSet,
    y: &OutputConstraints,
) -> Result<OutputFeedback, ScenarioError> {
    if e.kind != "finite-memory" {
        return Err(cx.err(
            "estimator.kind",
            format!("unknown estimator `{}`; expected \"finite-memory\"", e.kind),
        ));
    }
    let f = cx.full("estimator.F", &e.f)?;
    if f.ncols() != system.nx() {
        return Err(cx.err(
            "estimator.F",
            format!(
                "has {} columns, the system has {} states",
                f.ncols(),
                system.nx()
            ),
        ));
    }
    if e.noise.len() != f.nrows() || e.noise.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
        return Err(cx.err(
            "estimator.noise",
            format!(
                "needs {} finite bounds >= 0 (one per measurement)",
                f.nrows()
            ),
        ));
    }
    let correlated = match e.prediction_error.as_str() {
        "correlated" => true,
        "simple" => false,
        other => {
            return Err(cx.err(
                "estimator.prediction_error",
                format!("unknown `{other}`; expected \"correlated\" (3.20) or \"simple\" (3.7)"),
            ))
        }
    };
    let estimator =
        mpc::output_feedback::FiniteMemoryEstimator::new(&system.a, &system.b, &f, e.memory)
            .map_err(|err| cx.err("estimator", err.to_string()))?;
    let noise = ConvexSet::symmetric_box(DVector::from_vec(e.noise.clone()));
    let sets = (|| -> mpc::Result<_> {
        Ok((
            estimator.error_set(&noise, w)?,
            estimator.prediction_error_simple(&noise, w)?,
            estimator.prediction_error_correlated(&noise, w)?,
        ))
    })()
    .map_err(|err| cx.err("estimator", err.to_string()))?;
    Ok(OutputFeedback {
        estimator,
        f,
        noise,
        true_disturbance: w.clone(),
        true_constraints: y.clone(),
        error_set: sets.0,
        prediction_simple: sets.1,
        prediction_correlated: sets.2,
        correlated,
    })
}

pub fn build_cost(
    cx: &Ctx,
    c: &CostFile,
    nx: usize,
    nu: usize,
) -> Result<StageCost, ScenarioError> {
    let cost = match c.kind.as_str() {
        "quadratic" => StageCost::Quadratic {
            q: cx.weight("cost.Q", &c.q, nx, true)?,
            r: cx.weight("cost.R", &c.r, nu, true)?,
        },
        "one-norm" => StageCost::OneNorm {
            q: cx.weight("cost.Q", &c.q, nx, false)?,
            r: cx.weight("cost.R", &c.r, nu, false)?,
        },
        other => {
            return Err(cx.err(
                "cost.kind",
                format!("unknown cost `{other}`; expected \"quadratic\" or \"one-norm\""),
            ))
        }
    };
    cost.validate(nx, nu)
        .map_err(|e| cx.err("cost", e.to_string()))?;
    Ok(cost)
}

pub fn build_system(cx: &Ctx, s: &SystemSpec) -> Result<LinearSystem, ScenarioError> {
    let given = [
        ("A", s.a.is_some()),
        ("B", s.b.is_some()),
        ("Ac", s.ac.is_some()),
        ("Bc", s.bc.is_some()),
        ("dt", s.dt.is_some()),
        ("orbit_period", s.orbit_period.is_some()),
        ("input", s.input.is_some()),
    ];
    let impulsive = s.input.as_deref() == Some("impulsive");
    let allowed: &[&str] = match s.model.as_str() {
        "discrete" => &["A", "B"],
        "double-integrator" => &["dt"],
        "hill" | "hill-in-plane" => &["orbit_period", "dt"],
        "continuous" if impulsive => &["Ac", "dt", "input"],
        "continuous" => &["Ac", "Bc", "dt", "input"],
        _ => &["A", "B", "Ac", "Bc", "dt", "orbit_period", "input"],
    };
    cx.only("system", &format!("model \"{}\"", s.model), &given, allowed)?;
    let (a, b) = match s.model.as_str() {
        "discrete" => (
            cx.full("system.A", cx.need("system.A", &s.a, "model \"discrete\" needs A and B")?)?,
            cx.full("system.B", cx.need("system.B", &s.b, "model \"discrete\" needs A and B")?)?,
        ),
        "double-integrator" => {
            let dt = *cx.need("system.dt", &s.dt, "model \"double-integrator\" needs dt")?;
            if !(dt.is_finite() && dt > 0.0) {
                return Err(cx.err("system.dt", "must be finite and > 0"));
            }
            double_integrator(dt)
        }
        "hill" | "hill-in-plane" => {
            let period = *cx.need("system.orbit_period", &s.orbit_period, "model \"hill\" needs orbit_period and dt")?;
            let dt = *cx.need("system.dt", &s.dt, "model \"hill\" needs orbit_period and dt")?;
            if s.model == "hill" {
                hill_impulsive(period, dt)
            } else {
                mpc::system::hill_in_plane_impulsive(period, dt)
            }
            .map_err(|e| cx.err("system", e.to_string()))?
        }
        "continuous" => {
            let ac = cx.full("system.Ac", cx.need("system.Ac", &s.ac, "model \"continuous\" needs Ac, Bc and dt")?)?;
            let dt = *cx.need("system.dt", &s.dt, "model \"continuous\" needs dt")?;
            match s.input.as_deref().unwrap_or("zoh") {
                "zoh" => {
                    let bc = cx.full("system.Bc", cx.need("system.Bc", &s.bc, "model \"continuous\" with zoh input needs Bc")?)?;
                    discretize_zoh(&ac, &bc, dt).map_err(|e| cx.err("system", e.to_string()))?
                }
                "impulsive" => discretize_impulsive(&ac, dt).map_err(|e| cx.err("system", e.to_string()))?,
                other => return Err(cx.err("system.input", format!("unknown input `{other}`; expected \"zoh\" or \"impulsive\""))),
            }
        }
        other => return Err(cx.err("system.model", format!("unknown model `{other}`; expected \"discrete\", \"double-integrator\", \"hill\", \"hill-in-plane\" or \"continuous\""))),
    };
    let c = cx.full("system.C", &s.c)?;
    let d = cx.full("system.D", &s.d)?;
    LinearSystem::new(a, b, c, d).map_err(|e| cx.err("system", e.to_string()))
}

pub fn build_constraints(
    cx: &Ctx,
    c: &ConstraintSpec,
    ny: usize,
) -> Result<OutputConstraints, ScenarioError> {
    let given = [
        c.bound.is_some(),
        c.lower.is_some() || c.upper.is_some(),
        c.p.is_some() || c.q.is_some(),
    ];
    if given.iter().filter(|&&g| g).count() != 1 {
        return Err(cx.err(
            "constraints",
            "give exactly one of: bound (symmetric box), lower+upper (box), P+q (polytope)",
        ));
    }
    let len = |f: &str, v: &[f64]| {
        if v.len() != ny {
            Err(cx.err(
                f,
                format!("has {} entries, C has {ny} rows (outputs)", v.len()),
            ))
        } else {
            Ok(())
        }
    };
    let poly = if let Some(b) = &c.bound {
        len("constraints.bound", b)?;
        if let Some(i) = b.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(cx.err(
                "constraints.bound",
                format!("entry {i} must be finite and > 0"),
            ));
        }
        HPolytope::symmetric_box(&DVector::from_vec(b.clone()))
    } else if c.lower.is_some() || c.upper.is_some() {
        let lo = cx.need(
            "constraints.lower",
            &c.lower,
            "a box needs both lower and upper",
        )?;
        let hi = cx.need(
            "constraints.upper",
            &c.upper,
            "a box needs both lower and upper",
        )?;
        len("constraints.lower", lo)?;
        len("constraints.upper", hi)?;
        if let Some(i) =
            (0..ny).find(|&i| !(lo[i].is_finite() && hi[i].is_finite() && lo[i] < hi[i]))
        {
            return Err(cx.err(
                "constraints",
                format!(
                    "output {i}: need finite lower < upper, got [{}, {}]",
                    lo[i], hi[i]
                ),
            ));
        }
        HPolytope::from_box(
            &DVector::from_vec(lo.clone()),
            &DVector::from_vec(hi.clone()),
        )
    } else {
        Ok(cx.polytope(
            "constraints",
            &c.p,
            &c.q,
            ny,
            "the number of outputs (rows of C) is",
        )?)
    }
    .map_err(|e| cx.err("constraints", e.to_string()))?;
    let mut socs = Vec::new();
    for (k, cone) in c.cone.iter().enumerate() {
        let field = format!("constraints.cone[{k}]");
        if cone.rows.is_empty() || cone.rows.iter().any(|&r| r >= ny) {
            return Err(cx.err(
                &field,
                format!(
                    "rows {:?} must be non-empty output indices below {ny}",
                    cone.rows
                ),
            ));
        }
        let mut sel = DMatrix::zeros(cone.rows.len(), ny);
        for (i, &r) in cone.rows.iter().enumerate() {
            sel[(i, r)] = 1.0;
        }
        socs.push(SocConstraint {
            selector: sel,
            radius: cone.radius,
        });
    }
    let oc = OutputConstraints {
        polytope: poly,
        socs,
    };
    oc.validate(ny)
        .map_err(|e| cx.err("constraints", e.to_string()))?;
    Ok(oc)
}

pub fn build_disturbance(
    cx: &Ctx,
    d: &DisturbanceSpec,
    sys: &LinearSystem,
) -> Result<ConvexSet, ScenarioError> {
    let given = [
        ("E", d.e.is_some()),
        ("bound", d.bound.is_some()),
        ("radius", d.radius.is_some()),
        ("P", d.p.is_some()),
        ("q", d.q.is_some()),
    ];
    let allowed: &[&str] = match d.kind.as_str() {
        "box-image" => &["E", "bound"],
        "box" => &["bound"],
        "ball" => &["radius"],
        "polytope" => &["P", "q"],
        _ => &["E", "bound", "radius", "P", "q"],
    };
    cx.only(
        "disturbance",
        &format!("kind \"{}\"", d.kind),
        &given,
        allowed,
    )?;
    let nx = sys.nx();
    let positive = |f: &str, v: &[f64]| match v.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
        Some(i) => Err(cx.err(f, format!("entry {i} must be finite and >= 0"))),
        None => Ok(()),
    };
    let set = match d.kind.as_str() {
        "box-image" => {
            let e = match &d.e {
                Some(m) => cx.full("disturbance.E", m)?,
                None => sys.b.clone(),
            };
            if e.nrows() != nx {
                return Err(cx.err(
                    "disturbance.E",
                    format!("has {} rows, the system has {nx} states", e.nrows()),
                ));
            }
            let b = cx.need(
                "disturbance.bound",
                &d.bound,
                "W = {E z : |z_i| <= bound_i} needs bound",
            )?;
            if b.len() != e.ncols() {
                return Err(cx.err(
                    "disturbance.bound",
                    format!("has {} entries, E has {} columns", b.len(), e.ncols()),
                ));
            }
            positive("disturbance.bound", b)?;
            ConvexSet::image(e, ConvexSet::symmetric_box(DVector::from_vec(b.clone())))
                .map_err(|x| cx.err("disturbance", x.to_string()))?
        }
        "box" => {
            let b = cx.need(
                "disturbance.bound",
                &d.bound,
                "a box needs bound (half-widths per state)",
            )?;
            if b.len() != nx {
                return Err(cx.err(
                    "disturbance.bound",
                    format!("has {} entries, the system has {nx} states", b.len()),
                ));
            }
            positive("disturbance.bound", b)?;
            ConvexSet::symmetric_box(DVector::from_vec(b.clone()))
        }
        "ball" => {
            let r = *cx.need("disturbance.radius", &d.radius, "a ball needs radius")?;
            if !(r.is_finite() && r >= 0.0) {
                return Err(cx.err("disturbance.radius", "must be finite and >= 0"));
            }
            ConvexSet::Ball {
                center: DVector::zeros(nx),
                radius: r,
            }
        }
        "polytope" => {
            let poly = cx.polytope("disturbance", &d.p, &d.q, nx, "the number of states is")?;
            // must be bounded and non-empty
            let set = ConvexSet::Polytope(poly);
            set.bounding_box()
                .map_err(|e| cx.err("disturbance", format!("W must be a bounded polytope: {e}")))?;
            set
        }
        other => {
            return Err(cx.err(
                "disturbance.kind",
                format!(
                "unknown set `{other}`; expected \"box-image\", \"box\", \"ball\" or \"polytope\""
            ),
            ))
        }
    };
    Ok(set)
}

pub fn build_policy(
    cx: &Ctx,
    p: &PolicyFile,
    nx: usize,
    nu: usize,
) -> Result<PolicySpec, ScenarioError> {
    let given = [
        ("Q", p.q.is_some()),
        ("R", p.r.is_some()),
        ("steps", p.steps.is_some()),
        ("act_at", p.act_at.is_some()),
        ("K", p.k.is_some()),
    ];
    let allowed: &[&str] = match p.kind.as_str() {
        "nilpotent" => &[],
        "lqr" => &["Q", "R"],
        "finite-horizon-lqr" => &["steps", "Q", "R"],
        "nilpotent-steps" => &["steps", "act_at"],
        "gains" => &["K"],
        _ => &["Q", "R", "steps", "act_at", "K"],
    };
    cx.only("policy", &format!("kind \"{}\"", p.kind), &given, allowed)?;
    Ok(match p.kind.as_str() {
        "nilpotent" => PolicySpec::Nilpotent,
        "lqr" => PolicySpec::Lqr {
            q: cx.weight("policy.Q", cx.need("policy.Q", &p.q, "lqr needs Q and R")?, nx, true)?,
            r: cx.weight("policy.R", cx.need("policy.R", &p.r, "lqr needs Q and R")?, nu, true)?,
        },
        "finite-horizon-lqr" => PolicySpec::FiniteHorizonLqr {
            steps: *cx.need("policy.steps", &p.steps, "finite-horizon-lqr needs steps (M)")?,
            q: cx.weight("policy.Q", cx.need("policy.Q", &p.q, "finite-horizon-lqr needs Q and R")?, nx, true)?,
            r: cx.weight("policy.R", cx.need("policy.R", &p.r, "finite-horizon-lqr needs Q and R")?, nu, true)?,
        },
        "nilpotent-steps" => PolicySpec::NilpotentSteps {
            steps: *cx.need("policy.steps", &p.steps, "nilpotent-steps needs steps (M)")?,
            act_at: cx.need("policy.act_at", &p.act_at, "nilpotent-steps needs act_at (the control steps J)")?.clone(),
        },
        "gains" => {
            let ks = cx.need("policy.K", &p.k, "gains needs K (a list of gain matrices)")?;
            let mut out = Vec::new();
            for (j, k) in ks.iter().enumerate() {
                let m = cx.rows(&format!("policy.K[{j}]"), k)?;
                if m.shape() != (nu, nx) {
                    return Err(cx.err(&format!("policy.K[{j}]"), format!("has shape {}x{}, expected {nu}x{nx}", m.nrows(), m.ncols())));
                }
                out.push(m);
            }
            PolicySpec::Gains(out)
        }
        other => return Err(cx.err("policy.kind", format!("unknown policy `{other}`; expected \"nilpotent\", \"lqr\", \"finite-horizon-lqr\", \"nilpotent-steps\" or \"gains\""))),
    })
}

pub fn build_terminal(
    cx: &Ctx,
    t: &TerminalFile,
    nx: usize,
    nu: usize,
) -> Result<TerminalSpec, ScenarioError> {
    let given = [
        ("period", t.period.is_some()),
        ("P", t.p.is_some()),
        ("q", t.q.is_some()),
        ("K", t.k.is_some()),
        ("max_iterations", t.max_iterations.is_some()),
    ];
    let allowed: &[&str] = match t.kind.as_str() {
        "origin" => &[],
        "passive-aperture" => &["period"],
        "polytope" => &["P", "q", "K"],
        "mrci" => &["max_iterations"],
        "mroa" => &["K", "max_iterations"],
        _ => &["period", "P", "q", "K", "max_iterations"],
    };
    let max_iterations = t.max_iterations.unwrap_or(200);
    if max_iterations == 0 {
        return Err(cx.err("terminal.max_iterations", "must be >= 1"));
    }
    let gain = |cx: &Ctx| -> Result<Option<DMatrix<f64>>, ScenarioError> {
        match &t.k {
            Some(k) => {
                let m = cx.rows("terminal.K", k)?;
                if m.shape() != (nu, nx) {
                    return Err(cx.err(
                        "terminal.K",
                        format!("has shape {}x{}, expected {nu}x{nx}", m.nrows(), m.ncols()),
                    ));
                }
                Ok(Some(m))
            }
            None => Ok(None),
        }
    };
    cx.only("terminal", &format!("kind \"{}\"", t.kind), &given, allowed)?;
    Ok(match t.kind.as_str() {
        "origin" => TerminalSpec::Origin,
        "passive-aperture" => TerminalSpec::PassiveAperture { period: *cx.need("terminal.period", &t.period, "passive-aperture needs period (N_R steps)")? },
        "polytope" => {
            let set = cx.polytope("terminal", &t.p, &t.q, nx, "the number of states is")?;
            TerminalSpec::Polytope { set, gain: gain(cx)? }
        }
        "mrci" => TerminalSpec::Mrci { max_iterations },
        "mroa" => TerminalSpec::Mroa { gain: gain(cx)?, max_iterations },
        other => return Err(cx.err("terminal.kind", format!("unknown terminal set `{other}`; expected \"origin\", \"passive-aperture\", \"polytope\", \"mrci\" or \"mroa\""))),
    })
}

/// `ẋ = [[0, 1], [0, 0]] x + [0, 1]ᵀ u`, whose ZOH sampling at dt is [`mpc::system::double_integrator`].
pub(crate) fn double_integrator_continuous() -> (DMatrix<f64>, DMatrix<f64>) {
    (
        DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]),
        DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
    )
}

/// The continuous-time model a `[system]` states (`double-integrator`, or `continuous`
/// with a ZOH input), for late commands and delays; `None` when it states none.
pub fn continuous_model(
    cx: &Ctx,
    s: &SystemSpec,
) -> Result<Option<mpc::system::ContinuousModel>, ScenarioError> {
    Ok(match (s.model.as_str(), s.input.as_deref()) {
        ("double-integrator", _) => {
            let (ac, bc) = double_integrator_continuous();
            s.dt.map(|dt| mpc::system::ContinuousModel { ac, bc, dt })
        }
        ("continuous", None | Some("zoh")) => match (&s.ac, &s.bc, s.dt) {
            (Some(a), Some(b), Some(dt)) => Some(mpc::system::ContinuousModel {
                ac: cx.full("system.Ac", a)?,
                bc: cx.full("system.Bc", b)?,
                dt,
            }),
            _ => None,
        },
        _ => None,
    })
}
