//! Team scenario files (decentralized MPC, thesis Ch. 4): explicit `[[subsystem]]`
//! tables sharing the team-wide output constraints, or a generated `[masses]` family
//! (Section 4.5: P double integrators, pairwise separation limits).

use crate::scenario::{
    build_constraints, build_cost, build_disturbance, build_policy, build_system, build_terminal,
    ConstraintSpec, CostFile, Ctx, DisturbanceSpec, PolicyFile, ScenarioError, SystemSpec,
    TerminalFile,
};
use mpc::dmpc::delays::{ContinuousSubsystem, DelayedTeam, TeamTiming};
use mpc::dmpc::{Method, SubsystemSpec, TeamSpec};
use mpc::sets::SampleMode;
use mpc::tightening::TighteningMethod;
use nalgebra::DVector;
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeamScenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub horizon: usize,
    /// Constraints on the summed outputs Σ_p y_p (4.4); generated for `[masses]`.
    pub constraints: Option<ConstraintSpec>,
    #[serde(default)]
    pub subsystem: Vec<SubsystemFile>,
    pub masses: Option<MassesFamily>,
    #[serde(default)]
    pub tightening: TighteningMethod,
    /// Planning order (subsystem indices); default 0, 1, …
    pub order: Option<Vec<usize>>,
    #[serde(default)]
    pub sim: TeamSimFile,
    /// Which solver runs the subproblems (`[solver] kind`, as in single-system scenarios).
    #[serde(default)]
    pub solver: crate::schema::SolverFile,
    /// Settings of the distributed runtime (`dmpc run`).
    #[serde(default)]
    pub run: RunFile,
}

/// `[run]`: how `dmpc run` drives the team as separate processes.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunFile {
    /// "lockstep" (virtual time, each step waits for every command) or "realtime".
    pub clock: Clock,
    /// Steps to run (default: `sim.steps`).
    pub steps: Option<usize>,
    /// Disturbance seed (default: `sim.seed`).
    pub seed: Option<u64>,
    /// Wall-clock length of one step in the realtime clock, ms (one model step `dt`).
    pub period_ms: f64,
    /// Time an agent has from the token to its plan, ms; after it the coordinator
    /// applies the agent's candidate plan (4.39).
    pub deadline_ms: f64,
    /// How long the processes may take to design and connect, s.
    pub startup_timeout_s: f64,
    /// Planning-order changes between steps (Remark 4.3).
    pub reorder: Vec<ReorderFile>,
    /// Lockstep only: the least wall time of one step, ms (0: as fast as possible). For
    /// demos and fault-injection; the result does not depend on it.
    pub pace_ms: f64,
    /// Algorithm 4.2 (thesis Section 4.8): when each subsystem measures and how long it
    /// may compute before its control applies.
    pub timing: Option<TimingFile>,
    /// How long agents and the plant wait for the coordinator before they fly the
    /// candidate continuation without it, ms (default: see `RunSettings::coordinator_timeout`).
    pub coordinator_timeout_ms: Option<f64>,
}

/// `[run.timing]`: per subsystem, the measurement offset `t_p` and the computation
/// allowance `t̄_p − t_p` within the period (both in ms of `run.period_ms`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimingFile {
    /// `t_p`, ms after the step start, one per subsystem.
    pub measure_ms: Vec<f64>,
    /// `t̄_p − t_p`, ms: the control applies from `t_p` plus this.
    pub allowance_ms: Vec<f64>,
    /// Measurement error half-widths per state (default: exact measurements).
    pub noise: Option<Vec<f64>>,
    /// true: Algorithm 4.2 (propagate each measurement over its allowance, (4.14), and
    /// tighten by the errors (4.22)); false: the baseline that plans on the raw delayed
    /// measurement with the undelayed design.
    #[serde(default = "yes")]
    pub compensate: bool,
}

impl TimingFile {
    /// Checks the offsets for a team of `np` members whose planning order is `order`
    /// (`noun`: what the members are called in messages): one entry per member, finite and >= 0,
    /// allowances > 0, and Section 4.8's layout: each measured after the one planning
    /// before it has applied its control, all applying within the period.
    pub fn check_offsets(
        &self,
        cx: &Ctx,
        np: usize,
        order: &[usize],
        period_ms: f64,
        noun: &str,
    ) -> Result<(), ScenarioError> {
        for (field, v) in [
            ("run.timing.measure_ms", &self.measure_ms),
            ("run.timing.allowance_ms", &self.allowance_ms),
        ] {
            if v.len() != np {
                return Err(cx.err(
                    field,
                    format!("has {} entries, the team has {np} {noun}s", v.len()),
                ));
            }
            if let Some(x) = v.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
                return Err(cx.err(field, format!("entries must be finite and >= 0, got {x}")));
            }
        }
        if let Some(x) = self.allowance_ms.iter().find(|x| **x <= 0.0) {
            return Err(cx.err(
                "run.timing.allowance_ms",
                format!("entries must be > 0, got {x}"),
            ));
        }
        let mut prev_apply = 0.0;
        for &q in order.iter().filter(|&&q| q < np) {
            let (t0, t1) = (
                self.measure_ms[q],
                self.measure_ms[q] + self.allowance_ms[q],
            );
            if t0 < prev_apply {
                return Err(cx.err(
                    &format!("run.timing.measure_ms[{q}]"),
                    format!(
                        "{noun} {q} measures at {t0} ms, before the {noun} planning before it applies its control ({prev_apply} ms)"
                    ),
                ));
            }
            if t1 >= period_ms {
                return Err(cx.err(
                    &format!("run.timing.allowance_ms[{q}]"),
                    format!(
                        "{noun} {q} would apply its control at {t1} ms, not within the period of {period_ms} ms"
                    ),
                ));
            }
            prev_apply = t1;
        }
        Ok(())
    }
}

fn yes() -> bool {
    true
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Clock {
    Lockstep,
    Realtime,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReorderFile {
    /// The new order applies from this step on.
    pub at: usize,
    pub order: Vec<usize>,
}

impl Default for RunFile {
    fn default() -> Self {
        Self {
            clock: Clock::Lockstep,
            steps: None,
            seed: None,
            period_ms: 100.0,
            deadline_ms: 2000.0,
            startup_timeout_s: 120.0,
            reorder: Vec::new(),
            pace_ms: 0.0,
            timing: None,
            coordinator_timeout_ms: None,
        }
    }
}

/// The validated `[run]` settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSettings {
    pub clock: Clock,
    pub steps: usize,
    pub seed: u64,
    pub period_ms: f64,
    pub deadline_ms: f64,
    pub startup_timeout_s: f64,
    /// `(step, order)`, ascending in step.
    pub reorder: Vec<(usize, Vec<usize>)>,
    pub pace_ms: f64,
    /// How long agents and the plant wait for the coordinator before they call it lost
    /// and fly the candidate continuation (ms); `None`: [`RunSettings::coordinator_timeout`].
    pub coordinator_timeout_ms: Option<f64>,
}

impl RunSettings {
    /// How long the agents and the plant wait for a token or a commit before they call
    /// the coordinator lost (a dead coordinator's pid is noticed sooner): the setting,
    /// else 1 s or twice the longest a step can take with every agent at its deadline,
    /// whichever is longer, so that slow agents never look like a lost coordinator.
    pub fn coordinator_timeout(&self, subsystems: usize) -> std::time::Duration {
        let ms = self
            .coordinator_timeout_ms
            .unwrap_or_else(|| (2.0 * self.deadline_ms * subsystems as f64).max(1000.0));
        std::time::Duration::from_secs_f64(ms.min(MAX_DURATION_MS) / 1e3)
    }
}

/// The team of Algorithm 4.2 that `[run.timing]` describes.
#[derive(Debug, Clone)]
pub struct Timed {
    pub team: DelayedTeam,
    pub compensate: bool,
}

pub use mpc::system::ContinuousModel;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubsystemFile {
    #[serde(default)]
    pub name: String,
    pub system: SystemSpec,
    pub disturbance: DisturbanceSpec,
    pub policy: PolicyFile,
    pub terminal: TerminalFile,
    pub cost: CostFile,
}

/// `count` point masses with the Section 2.5.1 dynamics: |pos| ≤ position_bound,
/// |u| ≤ input_bound, every pair within `separation`, velocity kicks up to `kick`,
/// control-energy cost, nilpotent candidates, origin terminal sets.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MassesFamily {
    pub count: usize,
    #[serde(default = "one")]
    pub position_bound: f64,
    #[serde(default = "one")]
    pub input_bound: f64,
    pub separation: f64,
    #[serde(default)]
    pub kick: f64,
    /// A force of up to this held over each step (W_p = B·[−force, force]); the
    /// disturbance `[run.timing]` needs.
    #[serde(default)]
    pub force: f64,
    /// `"outputs"` (Section 4.5's form: a team output per pair) or `"rows"` (the pairs
    /// as rows of the team polytope over the masses' own outputs: for large teams).
    #[serde(default)]
    pub pairs: mpc::dmpc::PairCoupling,
}

fn one() -> f64 {
    1.0
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TeamSimFile {
    pub runs: usize,
    pub steps: usize,
    pub seed: u64,
    /// One initial state per subsystem (default: all zero).
    pub x0: Option<Vec<Vec<f64>>>,
    pub disturbance: SampleMode,
    pub method: Method,
}

impl Default for TeamSimFile {
    fn default() -> Self {
        Self {
            runs: 4,
            steps: 100,
            seed: 1,
            x0: None,
            disturbance: SampleMode::Uniform,
            method: Method::Decentralized,
        }
    }
}

/// A loaded team scenario.
pub struct TeamLoaded {
    pub file: PathBuf,
    pub scenario: TeamScenario,
    pub spec: TeamSpec,
    pub order: Vec<usize>,
    pub x0: Vec<DVector<f64>>,
    /// Per subsystem, its continuous-time model when the file gives one.
    pub continuous: Vec<Option<ContinuousModel>>,
    pub run: RunSettings,
    /// Set by `[run.timing]`; then `spec` is its design specification.
    pub timed: Option<Timed>,
}

impl TeamLoaded {
    /// The subproblems' solver settings: the defaults with `[solver] kind`.
    pub fn solver_settings(&self) -> mpc::solver::SolverSettings {
        mpc::solver::SolverSettings {
            kind: self.scenario.solver.kind,
            ..Default::default()
        }
    }
}

/// The scenario text with the `[masses]` family resized to `count` subsystems (for
/// `dmpc scale` and `dmpc run --vehicles`).
pub fn with_vehicles(text: &str, path: &Path, count: usize) -> Result<String, ScenarioError> {
    let mut table: toml::Table = toml::from_str(text).map_err(|e| ScenarioError::Parse {
        file: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    match table.get_mut("masses") {
        Some(toml::Value::Table(m)) => {
            m.insert("count".into(), toml::Value::Integer(count as i64));
        }
        _ => {
            return Err(ScenarioError::Field {
                file: path.to_path_buf(),
                field: "masses".into(),
                reason: "changing the number of vehicles needs a [masses] family scenario".into(),
            })
        }
    }
    if let Some(toml::Value::Table(sim)) = table.get_mut("sim") {
        // per-subsystem initial states no longer fit a resized team
        sim.remove("x0");
    }
    Ok(toml::to_string(&table).expect("a parsed table serialises"))
}

/// True when the TOML text is a team scenario (has `[[subsystem]]` or `[masses]`).
pub fn is_team(text: &str) -> bool {
    toml::from_str::<toml::Table>(text)
        .is_ok_and(|t| t.contains_key("subsystem") || t.contains_key("masses"))
}

pub fn parse(text: &str, path: &Path) -> Result<TeamLoaded, ScenarioError> {
    let scenario: TeamScenario = crate::scenario::from_toml(text, path)?;
    let cx = Ctx::new(path);
    if scenario.horizon == 0 {
        return Err(cx.err("horizon", "must be >= 1"));
    }
    let mut continuous = Vec::new();
    let spec = match (&scenario.masses, scenario.subsystem.is_empty()) {
        (Some(_), false) => {
            return Err(cx.err(
                "masses",
                "give either [masses] or [[subsystem]] tables, not both",
            ))
        }
        (Some(m), true) => {
            if scenario.constraints.is_some() {
                return Err(cx.err("constraints", "are generated by [masses]; remove them"));
            }
            let spec = masses(&cx, m, scenario.horizon, scenario.tightening)?;
            let (ac, bc) = crate::scenario::double_integrator_continuous();
            continuous = vec![Some(ContinuousModel { ac, bc, dt: 1.0 }); m.count];
            spec
        }
        (None, true) => {
            return Err(cx.err(
                "subsystem",
                "a team scenario needs [[subsystem]] tables or a [masses] family",
            ))
        }
        (None, false) => {
            let mut subsystems = Vec::new();
            let mut ny = None;
            for (k, s) in scenario.subsystem.iter().enumerate() {
                let sc = Ctx {
                    file: path,
                    prefix: format!("subsystem[{k}]."),
                };
                let system = build_system(&sc, &s.system)?;
                continuous.push(crate::scenario::continuous_model(&sc, &s.system)?);
                if let Some(n) = ny {
                    if system.ny() != n {
                        return Err(sc.err("system.C", format!("has {} rows, subsystem[0] has {n} (all act on the same team outputs)", system.ny())));
                    }
                }
                ny = Some(system.ny());
                let (nx, nu) = (system.nx(), system.nu());
                let disturbance = build_disturbance(&sc, &s.disturbance, &system)?;
                let policy = build_policy(&sc, &s.policy, nx, nu)?;
                let terminal = build_terminal(&sc, &s.terminal, nx, nu)?;
                let cost = build_cost(&sc, &s.cost, nx, nu)?;
                subsystems.push(SubsystemSpec {
                    system,
                    disturbance,
                    policy,
                    terminal,
                    cost,
                });
            }
            let c = scenario.constraints.as_ref().ok_or_else(|| {
                cx.err("constraints", "missing: the team-wide output constraints Y")
            })?;
            let constraints = build_constraints(&cx, c, ny.unwrap_or(0))?;
            TeamSpec {
                subsystems,
                constraints,
                horizon: scenario.horizon,
                tightening: scenario.tightening,
            }
        }
    };
    let np = spec.subsystems.len();
    let order = scenario.order.clone().unwrap_or_else(|| (0..np).collect());
    let x0 = match &scenario.sim.x0 {
        None => spec
            .subsystems
            .iter()
            .map(|s| DVector::zeros(s.system.nx()))
            .collect(),
        Some(list) => {
            if list.len() != np {
                return Err(cx.err(
                    "sim.x0",
                    format!("has {} states, the team has {np} subsystems", list.len()),
                ));
            }
            let mut out = Vec::new();
            for (k, (v, s)) in list.iter().zip(&spec.subsystems).enumerate() {
                if v.len() != s.system.nx() || v.iter().any(|x| !x.is_finite()) {
                    return Err(cx.err(
                        &format!("sim.x0[{k}]"),
                        format!("needs {} finite entries", s.system.nx()),
                    ));
                }
                out.push(DVector::from_vec(v.clone()));
            }
            out
        }
    };
    if scenario.sim.steps == 0 || scenario.sim.runs == 0 {
        return Err(cx.err("sim", "runs and steps must be >= 1"));
    }
    let run = run_settings(
        &cx,
        &scenario.run,
        scenario.sim.steps,
        scenario.sim.seed,
        np,
    )?;
    let timed = match &scenario.run.timing {
        None => None,
        Some(t) => Some(timed(&cx, &scenario, t, &spec, &order, &continuous, &run)?),
    };
    let spec = match &timed {
        Some(t) => t.team.design_spec(t.compensate).clone(),
        None => spec,
    };
    Ok(TeamLoaded {
        file: path.to_path_buf(),
        scenario,
        spec,
        order,
        x0,
        continuous,
        run,
        timed,
    })
}

fn masses(
    cx: &Ctx,
    m: &MassesFamily,
    horizon: usize,
    tightening: TighteningMethod,
) -> Result<TeamSpec, ScenarioError> {
    if m.count == 0 {
        return Err(cx.err("masses.count", "must be >= 1"));
    }
    let params = mpc::dmpc::MassesParams {
        count: m.count,
        position_bound: m.position_bound,
        input_bound: m.input_bound,
        separation: m.separation,
        kick: m.kick,
        force: m.force,
        horizon,
        pairs: m.pairs,
    };
    let mut spec = mpc::dmpc::point_masses(&params).map_err(|e| cx.err("masses", e.to_string()))?;
    spec.tightening = tightening;
    Ok(spec)
}

/// Builds the team of Algorithm 4.2 from `[run.timing]`.
fn timed(
    cx: &Ctx,
    scenario: &TeamScenario,
    t: &TimingFile,
    spec: &TeamSpec,
    order: &[usize],
    continuous: &[Option<ContinuousModel>],
    run: &RunSettings,
) -> Result<Timed, ScenarioError> {
    let np = spec.subsystems.len();
    let m = scenario.masses.as_ref().ok_or_else(|| {
        cx.err(
            "run.timing",
            "needs a [masses] family: Algorithm 4.2 models the disturbance as a held force \
             (masses.force), which [[subsystem]] tables cannot state yet",
        )
    })?;
    if m.force <= 0.0 || m.kick != 0.0 {
        return Err(cx.err(
            "masses.force",
            "run.timing models the disturbance as a held force: set masses.force > 0 and \
             masses.kick = 0",
        ));
    }
    if !run.reorder.is_empty() {
        return Err(cx.err(
            "run.reorder",
            "cannot be combined with run.timing (the offsets are laid out along one \
             planning order)",
        ));
    }
    t.check_offsets(cx, np, order, run.period_ms, "subsystem")?;
    let noise = match &t.noise {
        None => mpc::sets::ConvexSet::Point(DVector::zeros(2)),
        Some(v) => {
            if v.len() != 2 || v.iter().any(|x| !(x.is_finite() && *x >= 0.0)) {
                return Err(cx.err(
                    "run.timing.noise",
                    "needs 2 finite half-widths >= 0 (position, velocity)",
                ));
            }
            mpc::sets::ConvexSet::symmetric_box(DVector::from_vec(v.clone()))
        }
    };
    let mut subsystems = Vec::with_capacity(np);
    for (q, c) in continuous.iter().enumerate() {
        let c = c.as_ref().ok_or_else(|| {
            cx.err(
                "run.timing",
                format!("subsystem {q} has no continuous-time model"),
            )
        })?;
        subsystems.push(ContinuousSubsystem {
            ac: c.ac.clone(),
            bc: c.bc.clone(),
            force: mpc::sets::ConvexSet::symmetric_box(DVector::from_element(
                c.bc.ncols(),
                m.force,
            )),
            noise: noise.clone(),
        });
    }
    // the model step is 1 (the masses' dt); offsets are fractions of the period
    let dt = continuous[0].as_ref().map_or(1.0, |c| c.dt);
    let scale = dt / run.period_ms;
    let timing = TeamTiming {
        period: dt,
        measure: t.measure_ms.iter().map(|x| x * scale).collect(),
        apply: t
            .measure_ms
            .iter()
            .zip(&t.allowance_ms)
            .map(|(a, b)| (a + b) * scale)
            .collect(),
    };
    let team = DelayedTeam::new(spec, &subsystems, &timing, order)
        .map_err(|e| cx.err("run.timing", e.to_string()))?;
    Ok(Timed {
        team,
        compensate: t.compensate,
    })
}

/// Validates `[run]`; `steps` and `seed` default to the scenario's `[sim]` values.
pub(crate) fn run_settings(
    cx: &Ctx,
    r: &RunFile,
    default_steps: usize,
    default_seed: u64,
    np: usize,
) -> Result<RunSettings, ScenarioError> {
    for (field, v, max) in [
        ("run.period_ms", r.period_ms, MAX_DURATION_MS),
        ("run.deadline_ms", r.deadline_ms, MAX_DURATION_MS),
        (
            "run.startup_timeout_s",
            r.startup_timeout_s,
            MAX_DURATION_MS / 1e3,
        ),
    ] {
        check_duration(v, false, max).map_err(|reason| cx.err(field, reason))?;
    }
    check_duration(r.pace_ms, true, MAX_DURATION_MS)
        .map_err(|reason| cx.err("run.pace_ms", reason))?;
    if let Some(t) = r.coordinator_timeout_ms {
        check_duration(t, false, MAX_DURATION_MS)
            .map_err(|reason| cx.err("run.coordinator_timeout_ms", reason))?;
    }
    let steps = r.steps.unwrap_or(default_steps);
    if steps == 0 {
        return Err(cx.err("run.steps", "must be >= 1"));
    }
    let mut reorder = Vec::new();
    let mut last = 0;
    for (k, o) in r.reorder.iter().enumerate() {
        let field = format!("run.reorder[{k}]");
        if o.at == 0 || o.at <= last {
            return Err(cx.err(
                &format!("{field}.at"),
                "must be >= 1 and increase from one entry to the next",
            ));
        }
        if mpc::dmpc::check_order(&o.order, np).is_err() {
            return Err(cx.err(
                &format!("{field}.order"),
                format!("must be a permutation of 0..{np}"),
            ));
        }
        last = o.at;
        reorder.push((o.at, o.order.clone()));
    }
    Ok(RunSettings {
        clock: r.clock,
        steps,
        seed: r.seed.unwrap_or(default_seed),
        period_ms: r.period_ms,
        deadline_ms: r.deadline_ms,
        startup_timeout_s: r.startup_timeout_s,
        reorder,
        pace_ms: r.pace_ms,
        coordinator_timeout_ms: r.coordinator_timeout_ms,
    })
}

/// The longest wall time a `[run]` setting may ask for (one day, in ms): longer ones
/// are mistakes, and durations near the limits of the clock types would overflow.
pub const MAX_DURATION_MS: f64 = 86_400_000.0;

/// A number as a person reads it back: `1e300`, not three hundred digits.
fn readable(v: f64) -> String {
    if v.is_finite() && v.abs() >= 1e12 {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

/// A duration setting: finite, > 0 (or >= 0 when `zero_ok`) and at most `max`; the
/// reason when it is not.
pub fn check_duration(v: f64, zero_ok: bool, max: f64) -> Result<(), String> {
    let low_ok = if zero_ok { v >= 0.0 } else { v > 0.0 };
    if !(v.is_finite() && low_ok) {
        return Err(format!(
            "must be finite and {} 0, got {}",
            if zero_ok { ">=" } else { ">" },
            readable(v)
        ));
    }
    if v > max {
        return Err(format!(
            "must be at most {max} (one day), got {}",
            readable(v)
        ));
    }
    Ok(())
}
