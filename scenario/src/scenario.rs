//! Single-system scenario files (TOML, Ch. 2–3): parsing, validation and conversion
//! into an `mpc` design. Every error names the file, the field and the reason. The
//! pieces every kind shares live beside it and are re-exported here: [`crate::error`],
//! [`crate::schema`], [`crate::context`], [`crate::builders`].

pub use crate::builders::*;
pub use crate::context::*;
pub use crate::error::ScenarioError;
pub use crate::schema::*;
use mpc::cost::StageCost;
use mpc::design::DesignSpec;
use mpc::sets::ConvexSet;
use mpc::system::LinearSystem;
use mpc::tightening::OutputConstraints;
use nalgebra::{DMatrix, DVector};
use std::path::{Path, PathBuf};

/// The validated `[adaptive]` settings.
#[derive(Debug, Clone)]
pub struct AdaptiveSetup {
    /// The bound estimate W(k), starting from the `[disturbance]` polytope W(0).
    pub bound: mpc::bounds::VectorBound,
    /// Steps between updates of the bound.
    pub update_every: usize,
    /// Lower-triangular factor of the true disturbance covariance.
    pub covariance_factor: DMatrix<f64>,
}

/// The delay parts of a scenario (see [`DelayFile`]).
#[derive(Debug, Clone)]
pub struct DelaySetup {
    /// The delayed-measurement model (step and delay).
    pub model: mpc::time_delay::DelayModel,
    /// Whether the delay is compensated (Algorithm 3.2) or ignored.
    pub handling: mpc::time_delay::DelayHandling,
    /// The continuous disturbance held over a step, and the measurement error.
    pub wc: ConvexSet,
    /// The measurement error set.
    pub noise: ConvexSet,
    /// The true (untightened) output constraints.
    pub true_constraints: OutputConstraints,
    /// The effective noise of the delay-compensated estimate (the correlated bound).
    pub prediction_correlated: ConvexSet,
}

/// The output-feedback parts of a scenario, and the true (untightened) sets.
#[derive(Debug, Clone)]
pub struct OutputFeedback {
    /// The finite-memory estimator (Section 3.2.2).
    pub estimator: mpc::output_feedback::FiniteMemoryEstimator,
    /// Measurement matrix F.
    pub f: DMatrix<f64>,
    /// The measurement noise set `{v : |v_i| ≤ noise_i}`.
    pub noise: ConvexSet,
    /// W and Y before the Ch. 3 changes (the plant's disturbance and the true limits).
    pub true_disturbance: ConvexSet,
    /// The true (untightened) output constraints.
    pub true_constraints: OutputConstraints,
    /// The estimation error set.
    pub error_set: ConvexSet,
    /// The effective noise with its terms taken as independent (3.7).
    pub prediction_simple: ConvexSet,
    /// The effective noise over its independent terms (3.20).
    pub prediction_correlated: ConvexSet,
    /// True when `spec` uses `prediction_correlated`, false for `prediction_simple`.
    pub correlated: bool,
}

/// A loaded scenario with its mpc objects.
pub struct Loaded {
    /// The scenario file's path.
    pub file: PathBuf,
    /// The file as parsed.
    pub scenario: Scenario,
    /// The design specification.
    pub spec: DesignSpec,
    /// The stage cost.
    pub cost: StageCost,
    /// Initial states of the runs (one, or several from `sim.initial_states`).
    pub starts: Vec<DVector<f64>>,
    /// Set when the scenario has an `[estimator]`: `spec` then already holds the
    /// effective noise (3.7)/(3.20) and the tightened constraints (3.8).
    pub output_feedback: Option<OutputFeedback>,
    /// Set when the scenario has a `[delay]`; with `compensate`, `spec` holds the
    /// effective noise and the constraints of Algorithm 3.2.
    pub delay: Option<DelaySetup>,
    /// Set when the scenario has an `[adaptive]` (Algorithm 3.3).
    pub adaptive: Option<AdaptiveSetup>,
    /// Set when the scenario has a `[sphere]` (Section 6.1.2).
    pub sphere: Option<SphereSetup>,
    /// Set when the scenario has a `[rover]` (Section 6.2).
    pub rover: Option<RoverSetup>,
}

/// The simulated rovers of a scenario's `[rover]`.
#[derive(Debug, Clone, PartialEq)]
pub struct RoverSetup {
    /// The experiment.
    pub setup: mpc::rovers::ChaserSetup,
    /// Run length (s).
    pub duration: f64,
    /// The target's start.
    pub target: mpc::rovers::Unicycle,
    /// The chaser's starts, one run each.
    pub chasers: Vec<mpc::rovers::Unicycle>,
}

/// The simulated Sphere of a scenario's `[sphere]`.
#[derive(Debug, Clone, PartialEq)]
pub struct SphereSetup {
    /// The air table (its `half_box` is the scenario's position bound).
    pub table: mpc::spheres::AirTable,
    /// Run length (s).
    pub duration: f64,
    /// Initial state (x, y, vx, vy) relative to the box centre.
    pub initial: [f64; 4],
    /// The box centre on the table (m), for the plots.
    pub center: [f64; 2],
}

impl Loaded {
    /// The online solver settings: the defaults with `[solver] kind`.
    pub fn solver_settings(&self) -> mpc::solver::SolverSettings {
        mpc::solver::SolverSettings {
            kind: self.scenario.solver.kind,
            ..Default::default()
        }
    }

    /// The controller's options: the solver settings, `formulation` and
    /// `sim.time_budget_us` (Remark 2.4's budget).
    pub fn controller_options(&self) -> mpc::controller::ControllerOptions {
        mpc::controller::ControllerOptions {
            solver: self.solver_settings(),
            formulation: self.scenario.formulation,
            time_budget: self
                .scenario
                .sim
                .time_budget_us
                .map(|us| std::time::Duration::from_secs_f64(us * 1e-6)),
        }
    }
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
                .map_err(|e| cx.model("delay", e))?;
            (
                ds.prediction_correlated.clone(),
                mpc::output_feedback::tightened_for_estimation(&constraints, &system.c, &e)
                    .map_err(|e| cx.model("delay", e))?,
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
                .map_err(|e| cx.model("estimator", e))?,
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
    let sphere = match &scenario.sphere {
        None => None,
        Some(f) => Some(build_sphere(&cx, f, &scenario, &spec)?),
    };
    let rover = match &scenario.rover {
        None => None,
        Some(f) => Some(build_rover(&cx, f, &scenario, &spec)?),
    };
    Ok(Loaded {
        output_feedback,
        delay,
        adaptive,
        sphere,
        rover,
        file: path.to_path_buf(),
        scenario,
        spec,
        cost,
        starts,
    })
}

/// The bound of `[constraints]` on the first output (the position the plant's referee
/// checks): the support of Y along y1; `field` is named when it is unbounded.
fn position_bound(cx: &Ctx, spec: &DesignSpec, field: &str) -> Result<f64, ScenarioError> {
    let y = &spec.constraints.polytope;
    let mut e0 = DVector::zeros(y.dim());
    e0[0] = 1.0;
    let b = y.support(&e0).map_err(|e| cx.model("constraints", e))?;
    if b.is_finite() {
        Ok(b)
    } else {
        Err(cx.err(
            field,
            "[constraints] bound no position (the first output y1)",
        ))
    }
}

fn build_sphere(
    cx: &Ctx,
    f: &crate::schema::SphereFile,
    scenario: &Scenario,
    spec: &DesignSpec,
) -> Result<SphereSetup, ScenarioError> {
    let sys = &spec.system;
    if sys.nx() != 2 || sys.nu() != 1 {
        return Err(cx.err(
            "sphere",
            format!(
                "the Sphere applies a one-axis law (2 states: position, velocity; 1 input: ΔV) to both axes; this system has {} states and {} inputs",
                sys.nx(),
                sys.nu()
            ),
        ));
    }
    if scenario.delay.is_some() || scenario.estimator.is_some() || scenario.adaptive.is_some() {
        return Err(cx.err(
            "sphere",
            "the Sphere predicts over its own [sphere] delay; remove [delay], [estimator] and [adaptive]",
        ));
    }
    let pair = |field: &str, v: &[f64]| -> Result<[f64; 2], ScenarioError> {
        match v {
            [a, b] if a.is_finite() && b.is_finite() => Ok([*a, *b]),
            _ => Err(cx.err(
                &format!("sphere.{field}"),
                format!("needs 2 finite numbers, got {v:?}"),
            )),
        }
    };
    let nonneg = |field: &str, v: f64| -> Result<f64, ScenarioError> {
        if v.is_finite() && v >= 0.0 {
            Ok(v)
        } else {
            Err(cx.err(
                &format!("sphere.{field}"),
                format!("must be finite and >= 0, got {v}"),
            ))
        }
    };
    let slope = pair("slope", &f.slope)?;
    let noise = pair("noise", &f.noise)?;
    for (i, n) in noise.iter().enumerate() {
        nonneg(if i == 0 { "noise[0]" } else { "noise[1]" }, *n)?;
    }
    let thrust_error = nonneg("thrust_error", f.thrust_error)?;
    if thrust_error >= 1.0 {
        return Err(cx.err(
            "sphere.thrust_error",
            format!("must be < 1 (a relative error), got {thrust_error}"),
        ));
    }
    let min_impulse = nonneg("min_impulse", f.min_impulse)?;
    let dt = scenario.system.dt.unwrap_or(1.0);
    let delay = nonneg("delay", f.delay)?;
    if delay >= dt {
        return Err(cx.err(
            "sphere.delay",
            format!("must be shorter than the step dt = {dt} s, got {delay}"),
        ));
    }
    if !(f.duration.is_finite() && f.duration > dt) {
        return Err(cx.err(
            "sphere.duration",
            format!(
                "must be finite and longer than one step ({dt} s), got {}",
                f.duration
            ),
        ));
    }
    let initial: [f64; 4] = match f.initial.as_slice() {
        [a, b, c, d] if [a, b, c, d].iter().all(|v| v.is_finite()) => [*a, *b, *c, *d],
        v => {
            return Err(cx.err(
                "sphere.initial",
                format!("needs 4 finite numbers (x, y, vx, vy), got {v:?}"),
            ))
        }
    };
    let center = match &f.center {
        None => [0.0, 0.0],
        Some(c) => pair("center", c)?,
    };
    // the error box: the scenario's bound on the position output (row 0 of C)
    let half_box = position_bound(cx, spec, "constraints")?;
    Ok(SphereSetup {
        table: mpc::spheres::AirTable {
            slope,
            thrust_error,
            min_impulse,
            noise,
            delay,
            dt,
            half_box,
        },
        duration: f.duration,
        initial,
        center,
    })
}

fn build_rover(
    cx: &Ctx,
    f: &crate::schema::RoverFile,
    scenario: &Scenario,
    spec: &DesignSpec,
) -> Result<RoverSetup, ScenarioError> {
    let sys = &spec.system;
    if sys.nx() != 4 || sys.nu() != 2 {
        return Err(cx.err(
            "rover",
            format!(
                "the chaser's model is the relative double integrator of Section 6.2.1 (4 states: x, y, vx, vy in the target frame; 2 inputs); this system has {} states and {} inputs",
                sys.nx(),
                sys.nu()
            ),
        ));
    }
    if scenario.delay.is_some()
        || scenario.estimator.is_some()
        || scenario.adaptive.is_some()
        || scenario.sphere.is_some()
    {
        return Err(cx.err(
            "rover",
            "the chaser predicts over its own [rover] delay; remove [delay], [estimator], [adaptive] and [sphere]",
        ));
    }
    let num = |field: &str, v: f64, positive: bool| -> Result<f64, ScenarioError> {
        if v.is_finite() && (v > 0.0 || (!positive && v >= 0.0)) {
            Ok(v)
        } else {
            Err(cx.err(
                &format!("rover.{field}"),
                format!(
                    "must be finite and {} 0, got {v}",
                    if positive { ">" } else { ">=" }
                ),
            ))
        }
    };
    // the control period: the discrete model's step, from B = [Δt I; Δt I]
    let dt = sys.b[(2, 0)];
    if !(dt.is_finite() && dt > 0.0) {
        return Err(cx.err(
            "system.B",
            "the chaser's model needs B(3,1) = Δt > 0 (the velocity gain of the acceleration)",
        ));
    }
    let delay = num("delay", f.delay, false)?;
    if delay >= dt {
        return Err(cx.err(
            "rover.delay",
            format!("must be shorter than the step Δt = {dt} s, got {delay}"),
        ));
    }
    let noise = match f.noise.as_slice() {
        [a, b] => [num("noise[0]", *a, false)?, num("noise[1]", *b, false)?],
        v => {
            return Err(cx.err(
                "rover.noise",
                format!("needs 2 numbers (position m, velocity m/s), got {v:?}"),
            ))
        }
    };
    let limits = mpc::rovers::RoverLimits {
        max_speed: num("max_speed", f.max_speed, true)?,
        max_turn_rate: num("max_turn_rate_deg", f.max_turn_rate_deg, true)?.to_radians(),
        max_speed_rate: num("max_speed_rate", f.max_speed_rate, true)?,
    };
    let target_speed = num("target_speed", f.target_speed, true)?;
    if target_speed > limits.max_speed {
        return Err(cx.err(
            "rover.target_speed",
            format!("{target_speed} exceeds max_speed {}", limits.max_speed),
        ));
    }
    let duration = num("duration", f.duration, true)?;
    if duration < dt {
        return Err(cx.err(
            "rover.duration",
            format!("must be at least one step ({dt} s), got {duration}"),
        ));
    }
    let nudge = match f.nudge.as_deref() {
        None => None,
        Some([t, deg]) if t.is_finite() && deg.is_finite() && *t >= 0.0 => {
            Some((*t, deg.to_radians()))
        }
        Some(v) => {
            return Err(cx.err(
                "rover.nudge",
                format!("needs [time s >= 0, angle deg], got {v:?}"),
            ))
        }
    };
    let box_half = if f.referee_box {
        Some(position_bound(cx, spec, "rover.referee_box")?)
    } else {
        None
    };
    let behind = num("behind", f.behind, false)?;
    let target = match f.target_start.as_slice() {
        [x, y, h] if [x, y, h].iter().all(|v| v.is_finite()) => mpc::rovers::Unicycle {
            p: [*x, *y],
            heading: h.to_radians(),
            speed: target_speed,
        },
        v => {
            return Err(cx.err(
                "rover.target_start",
                format!("needs [x, y, heading deg], got {v:?}"),
            ))
        }
    };
    if f.starts.is_empty() {
        return Err(cx.err("rover.starts", "needs at least one chaser start"));
    }
    let (e1, e2) = (target.e1(), target.e2());
    let mut chasers = Vec::with_capacity(f.starts.len());
    for (i, s) in f.starts.iter().enumerate() {
        let [dx, dy, h] = s.as_slice() else {
            return Err(cx.err(
                &format!("rover.starts[{i}]"),
                format!("needs [dx, dy, heading deg], got {s:?}"),
            ));
        };
        if ![dx, dy, h].iter().all(|v| v.is_finite()) {
            return Err(cx.err(&format!("rover.starts[{i}]"), "must be finite"));
        }
        // relative to the aim point, behind the target
        let (ax, ay) = (-behind + dx, *dy);
        chasers.push(mpc::rovers::Unicycle {
            p: [
                target.p[0] + ax * e1[0] + ay * e2[0],
                target.p[1] + ax * e1[1] + ay * e2[1],
            ],
            heading: target.heading + h.to_radians(),
            speed: target_speed,
        });
    }
    Ok(RoverSetup {
        setup: mpc::rovers::ChaserSetup {
            dt,
            delay,
            behind,
            noise,
            limits,
            target_speed,
            nudge,
            box_half,
        },
        duration,
        target,
        chasers,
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
        .map_err(|e| cx.model("adaptive", e))?;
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
        .map_err(|e| cx.model("delay.delay", e))?;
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
        .map_err(|e| cx.model("delay", e))?;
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

/// The most steps (runs × steps) one simulation (`dmpc sim`, the Python package's `simulate`) records: each recorded step keeps its
/// state, input and plan data (about 100 bytes and more), so 10⁸ steps is some 10 GB.
/// Past it the simulation is refused instead of running out of memory (or, for an absurd
/// `--steps`, failing to allocate).
pub const MAX_SIM_STEPS: u128 = 100_000_000;

/// Checks a simulation's size: at least one run and one step, and at most
/// [`MAX_SIM_STEPS`] recorded steps in all.
pub fn check_sim_size(file: &Path, runs: usize, steps: usize) -> Result<(), ScenarioError> {
    let field = |f: &str, r: String| ScenarioError::Field {
        file: file.to_path_buf(),
        field: f.into(),
        reason: r,
    };
    if runs == 0 {
        return Err(field("sim.runs / --runs", "must be >= 1".into()));
    }
    if steps == 0 {
        return Err(field("sim.steps / --steps", "must be >= 1".into()));
    }
    let total = runs as u128 * steps as u128;
    if total > MAX_SIM_STEPS {
        return Err(field(
            "sim.steps / --steps",
            format!(
                "{runs} runs × {steps} steps = {total} recorded steps, more than the {MAX_SIM_STEPS} one simulation keeps (about 10 GB)"
            ),
        ));
    }
    Ok(())
}
