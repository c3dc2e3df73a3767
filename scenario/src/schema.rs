//! The raw TOML schema of a single-system scenario: the serde types of its tables, as
//! the file spells them (validated and converted by [`crate::scenario`] and
//! [`crate::builders`]).

use mpc::sets::SampleMode;
use mpc::tightening::TighteningMethod;
use serde::Deserialize;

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
    pub solver: SolverFile,
    #[serde(default)]
    pub plot: PlotFile,
    /// Output feedback (Algorithm 3.1): measurements and a finite-memory estimator.
    pub estimator: Option<EstimatorFile>,
    /// A known measurement delay (Algorithm 3.2).
    pub delay: Option<DelayFile>,
    /// Adaptive disturbance bounds (Algorithm 3.3).
    pub adaptive: Option<AdaptiveFile>,
    /// The simulated Sphere of Section 6.1.2 (a one-axis design applied to both axes of
    /// an air table): `dmpc sim` then runs the explicit law on it.
    pub sphere: Option<SphereFile>,
    /// The rover chaser of Section 6.2 (Algorithm 6.1 on unicycle rovers): `dmpc sim`
    /// then runs it from each start.
    pub rover: Option<RoverFile>,
}

/// `[rover]`: the simulated chaser and target of Section 6.2 (see `mpc::rovers`): the
/// aim point `behind` the target (m), the delay (s), measurement noise bounds (position m,
/// velocity m/s), the rovers' speed (m/s), turn-rate (deg/s) and speed-rate (m/s²)
/// limits, the target's speed (m/s), the run length (s), an optional nudge
/// `[time s, angle deg]` of the target's heading, whether the tracking box (the position
/// bound of `[constraints]`) is refereed, the target's start `[x, y, heading deg]`, and
/// the chaser's starts `[[dx, dy, heading deg], …]` relative to the aim point and the
/// target's heading.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoverFile {
    pub behind: f64,
    pub delay: f64,
    pub noise: Vec<f64>,
    pub max_speed: f64,
    pub max_turn_rate_deg: f64,
    pub max_speed_rate: f64,
    pub target_speed: f64,
    pub duration: f64,
    #[serde(default)]
    pub nudge: Option<Vec<f64>>,
    #[serde(default)]
    pub referee_box: bool,
    pub target_start: Vec<f64>,
    pub starts: Vec<Vec<f64>>,
}

/// `[sphere]`: the true vehicle of Section 6.1.2 (see `mpc::spheres`): table slope
/// (m/s², x and y), relative thrust error bound, minimum ΔV fired (m/s), measurement noise
/// bounds (position m, velocity m/s), measurement-to-firing delay (s), run length (s),
/// initial state (x, y, vx, vy) relative to the box centre, and where the box centre is
/// on the table (for the plots).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereFile {
    pub slope: Vec<f64>,
    pub thrust_error: f64,
    pub min_impulse: f64,
    pub noise: Vec<f64>,
    pub delay: f64,
    pub duration: f64,
    pub initial: Vec<f64>,
    #[serde(default)]
    pub center: Option<Vec<f64>>,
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

/// `[solver]`: which solver runs the online QPs. `kind = "auto"` (the default) takes the
/// dense active-set solver for small strictly convex QPs and clarabel otherwise;
/// `"active-set"` or `"clarabel"` forces one (`--solver` on the command line overrides).
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverFile {
    pub kind: mpc::solver::SolverKind,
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
