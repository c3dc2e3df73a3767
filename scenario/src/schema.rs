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
    /// A number s: s × identity.
    Scalar(f64),
    /// A list of numbers: the diagonal.
    Diagonal(Vec<f64>),
    /// A list of rows: the full matrix.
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

/// A single-system scenario file (Ch. 2–3): its top-level keys and tables.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// The scenario's name.
    pub name: String,
    /// Free-text description (default empty).
    #[serde(default)]
    pub description: String,
    /// Horizon N (steps).
    pub horizon: usize,
    /// `[system]`: the model.
    pub system: SystemSpec,
    /// `[constraints]`: the output constraints Y.
    pub constraints: ConstraintSpec,
    /// `[disturbance]`: the disturbance set W.
    pub disturbance: DisturbanceSpec,
    /// `[policy]`: the candidate policy.
    pub policy: PolicyFile,
    /// `[terminal]`: the terminal set.
    pub terminal: TerminalFile,
    /// `[cost]`: the stage cost.
    pub cost: CostFile,
    /// Constraint tightening: "exact" (the default) or "norm-bound".
    #[serde(default)]
    pub tightening: TighteningMethod,
    /// "auto", "condensed", "lifted-terminal" or "sparse" (same optimum, different speed).
    #[serde(default)]
    pub formulation: mpc::problem::Formulation,
    /// `[sim]`: simulation settings.
    #[serde(default)]
    pub sim: SimFile,
    /// `[solver]`: the online QP solver.
    #[serde(default)]
    pub solver: SolverFile,
    /// `[plot]`: plot settings.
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
    /// Distance of the aim point behind the target (m).
    pub behind: f64,
    /// Measurement delay (s), shorter than one step.
    pub delay: f64,
    /// Measurement noise bounds `[position m, velocity m/s]`.
    pub noise: Vec<f64>,
    /// The rovers' speed limit (m/s).
    pub max_speed: f64,
    /// The rovers' turn-rate limit (deg/s).
    pub max_turn_rate_deg: f64,
    /// The rovers' speed-rate limit (m/s²).
    pub max_speed_rate: f64,
    /// The target's speed (m/s), at most `max_speed`.
    pub target_speed: f64,
    /// Run length (s).
    pub duration: f64,
    /// Optional nudge `[time s, angle deg]` of the target's heading (default none).
    #[serde(default)]
    pub nudge: Option<Vec<f64>>,
    /// Whether the tracking box (the position bound of `[constraints]`) is refereed
    /// (default false).
    #[serde(default)]
    pub referee_box: bool,
    /// The target's start `[x, y, heading deg]`.
    pub target_start: Vec<f64>,
    /// The chaser's starts `[[dx, dy, heading deg], …]`, relative to the aim point and the
    /// target's heading; one run each.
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
    /// Table slope `[x, y]` (m/s²).
    pub slope: Vec<f64>,
    /// Relative thrust error bound (below 1).
    pub thrust_error: f64,
    /// Minimum ΔV fired (m/s).
    pub min_impulse: f64,
    /// Measurement noise bounds `[position m, velocity m/s]`.
    pub noise: Vec<f64>,
    /// Measurement-to-firing delay (s), shorter than the step `system.dt`.
    pub delay: f64,
    /// Run length (s), longer than one step.
    pub duration: f64,
    /// Initial state `[x, y, vx, vy]` relative to the box centre.
    pub initial: Vec<f64>,
    /// Where the box centre is on the table `[x, y]` (m), for the plots (default the origin).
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
    /// λ′: the probability that all of the next samples lie in the updated bound (3.31).
    pub lambda_prime: f64,
    /// Steps between updates of the bound (≥ 1).
    pub update_every: usize,
    /// Covariance of the simulated true disturbance (rows; symmetric positive definite).
    pub covariance: Vec<Vec<f64>>,
}

/// `[delay]`: the state is measured `delay` (in the units of `system.dt`, below one step)
/// before each control instant, with error `|n_i| ≤ noise_i`; `handling` is
/// `"compensate"` (Algorithm 3.2) or `"ignore"` (Algorithm 2.1 on the delayed state).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DelayFile {
    /// Time from measurement to control instant (units of `system.dt`, below one step).
    pub delay: f64,
    /// "compensate" (Algorithm 3.2, the default) or "ignore" (Algorithm 2.1 on the
    /// delayed state).
    #[serde(default = "default_handling")]
    pub handling: String,
    /// Measurement error bounds per state, `|n_i| ≤ noise_i` (default: exact measurements).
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
    /// Estimator kind: "finite-memory" (the only one).
    pub kind: String,
    /// Measurement matrix F of `z = F x + v` (rows, one column per state).
    #[serde(rename = "F")]
    pub f: MatrixSpec,
    /// Measurement noise bounds `|v_i| ≤ noise_i`, one per row of F.
    pub noise: Vec<f64>,
    /// Number of measurements the estimate uses.
    pub memory: usize,
    /// Prediction-error set: "correlated" (3.20, the default) or "simple" (3.7).
    #[serde(default = "default_prediction_error")]
    pub prediction_error: String,
}

fn default_prediction_error() -> String {
    "correlated".into()
}

/// `[system]`: the linear model `x(k+1) = A x(k) + B u(k) + w(k)`, `y = C x + D u`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SystemSpec {
    /// "discrete" (give A, B), "double-integrator" (dt), "hill" (orbit_period, dt;
    /// impulsive ΔV inputs, eq. 2.45), "hill-in-plane" (its radial/in-track part: states
    /// radial, in-track and their rates), "continuous" (Ac, Bc, dt, input).
    #[serde(default = "default_model")]
    pub model: String,
    /// A (rows), for "discrete".
    #[serde(rename = "A")]
    pub a: Option<MatrixSpec>,
    /// B (rows), for "discrete".
    #[serde(rename = "B")]
    pub b: Option<MatrixSpec>,
    /// Continuous-time state matrix A_c (rows), for "continuous".
    #[serde(rename = "Ac")]
    pub ac: Option<MatrixSpec>,
    /// Continuous-time input matrix B_c (rows), for "continuous" with a "zoh" input.
    #[serde(rename = "Bc")]
    pub bc: Option<MatrixSpec>,
    /// Step length dt, for "double-integrator", "hill", "hill-in-plane" and "continuous".
    pub dt: Option<f64>,
    /// Orbit period (same time unit as `dt`), for "hill" and "hill-in-plane".
    pub orbit_period: Option<f64>,
    /// For "continuous": "zoh" (default) or "impulsive".
    pub input: Option<String>,
    /// Output matrix C (rows).
    #[serde(rename = "C")]
    pub c: MatrixSpec,
    /// Feedthrough matrix D (rows).
    #[serde(rename = "D")]
    pub d: MatrixSpec,
}

fn default_model() -> String {
    "discrete".into()
}

/// `[constraints]`: the output constraints `y ∈ Y`: exactly one of `bound`,
/// `lower` + `upper` or `P` + `q`, and optional cones.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstraintSpec {
    /// Symmetric box `|y_i| ≤ bound_i`.
    pub bound: Option<Vec<f64>>,
    /// Box lower corner (with `upper`), one entry per output.
    pub lower: Option<Vec<f64>>,
    /// Box upper corner (with `lower`), one entry per output.
    pub upper: Option<Vec<f64>>,
    /// General polytope `P y ≤ q`.
    #[serde(rename = "P")]
    pub p: Option<Vec<Vec<f64>>>,
    /// Offsets q of the polytope `P y ≤ q`.
    pub q: Option<Vec<f64>>,
    /// Second-order cones `‖(y_i)_{i ∈ rows}‖₂ ≤ radius`.
    #[serde(default)]
    pub cone: Vec<ConeFile>,
}

/// `[[constraints.cone]]`: one second-order cone on some outputs.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConeFile {
    /// The outputs (0-based indices) whose 2-norm is bounded.
    pub rows: Vec<usize>,
    /// The bound on that 2-norm.
    pub radius: f64,
}

/// `[disturbance]`: the disturbance set W.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceSpec {
    /// "box-image" (W = {E z : |z_i| ≤ bound_i}, E defaults to B), "box", "ball",
    /// "polytope".
    pub kind: String,
    /// E of "box-image" (rows; default B).
    #[serde(rename = "E")]
    pub e: Option<MatrixSpec>,
    /// Half-widths: of z for "box-image", of the state for "box".
    pub bound: Option<Vec<f64>>,
    /// Radius of "ball" (centred at the origin).
    pub radius: Option<f64>,
    /// P of "polytope" `{w : P w ≤ q}` (rows, one column per state).
    #[serde(rename = "P")]
    pub p: Option<Vec<Vec<f64>>>,
    /// q of "polytope".
    pub q: Option<Vec<f64>>,
}

/// `[policy]`: the candidate policy.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyFile {
    /// "nilpotent", "lqr", "finite-horizon-lqr", "nilpotent-steps", "gains".
    pub kind: String,
    /// State weight Q, for "lqr" and "finite-horizon-lqr".
    #[serde(rename = "Q")]
    pub q: Option<MatrixSpec>,
    /// Input weight R, for "lqr" and "finite-horizon-lqr".
    #[serde(rename = "R")]
    pub r: Option<MatrixSpec>,
    /// M: the policy's number of steps, for "finite-horizon-lqr" and "nilpotent-steps".
    pub steps: Option<usize>,
    /// J: the steps in `0..M` at which the policy acts, for "nilpotent-steps".
    pub act_at: Option<Vec<usize>>,
    /// Gains K(j) (each `nu × nx`, rows), for "gains": one constant gain or one per step.
    #[serde(rename = "K")]
    pub k: Option<Vec<Vec<Vec<f64>>>>,
}

/// `[terminal]`: the terminal set.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerminalFile {
    /// "origin", "passive-aperture", "polytope", "mrci" (terminal set I of Section 2.5.3)
    /// or "mroa" (terminal set II; `K` optional: default the candidate policy's gain).
    pub kind: String,
    /// N_R: steps per period of the free motion, for "passive-aperture".
    pub period: Option<usize>,
    /// Iteration cap of the mrci/mroa recursions (default 200).
    pub max_iterations: Option<usize>,
    /// P of the invariant set `R = {x : P x ≤ q}`, for "polytope".
    #[serde(rename = "P")]
    pub p: Option<Vec<Vec<f64>>>,
    /// q of the invariant set R, for "polytope".
    pub q: Option<Vec<f64>>,
    /// Terminal gain K_f (`nu × nx`, rows), optional, for "polytope" and "mroa".
    #[serde(rename = "K")]
    pub k: Option<Vec<Vec<f64>>>,
}

/// `[cost]`: the stage cost.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostFile {
    /// "quadratic" or "one-norm".
    pub kind: String,
    /// State weight Q (a number, a diagonal list or rows).
    #[serde(rename = "Q")]
    pub q: MatrixSpec,
    /// Input weight R (a number, a diagonal list or rows).
    #[serde(rename = "R")]
    pub r: MatrixSpec,
}

/// `[solver]`: which solver runs the online QPs. `kind = "auto"` (the default) takes the
/// dense active-set solver for small strictly convex QPs and clarabel otherwise;
/// `"active-set"` or `"clarabel"` forces one (`--solver` on the command line overrides).
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverFile {
    /// "auto" (the default), "active-set" or "clarabel".
    pub kind: mpc::solver::SolverKind,
}

/// `[sim]`: closed-loop simulation settings.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimFile {
    /// Number of runs (default 100).
    pub runs: usize,
    /// Steps per run (default 100).
    pub steps: usize,
    /// Disturbance seed (default 1).
    pub seed: u64,
    /// Initial state (default: the origin).
    pub x0: Option<Vec<f64>>,
    /// Several initial states: run `i` starts from entry `i mod len` (replaces x0).
    pub initial_states: Option<Vec<Vec<f64>>>,
    /// How disturbances are sampled: "uniform" (the default) or "vertices".
    pub disturbance: SampleMode,
    /// Time budget of each solve (µs): past it the candidate solution is applied
    /// (Remark 2.4); default none.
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

/// `[plot]`: what the plots show.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlotFile {
    /// State plotted against time (Fig. 2-2).
    pub history_state: usize,
    /// Two states for the phase-plane / trajectory plot (Fig. 2-4, 2-11).
    pub phase: [usize; 2],
    /// State names on the plots (default `x1`, `x2`, …).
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
