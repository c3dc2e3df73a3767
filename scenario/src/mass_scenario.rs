//! Team scenario files (decentralized MPC, thesis Ch. 4): explicit `[[subsystem]]`
//! tables sharing the team-wide output constraints, or a generated `[masses]` family
//! (Section 4.5: P double integrators, pairwise separation limits).

use crate::run_file::{run_settings, RunFile, RunSettings, TimingFile};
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

/// A team scenario file (Ch. 4): `[[subsystem]]` tables or a `[masses]` family.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MassScenario {
    /// The scenario's name.
    pub name: String,
    /// Free-text description (default empty).
    #[serde(default)]
    pub description: String,
    /// Horizon N of every subsystem's plan (steps).
    pub horizon: usize,
    /// Constraints on the summed outputs Σ_p y_p (4.4); generated for `[masses]`.
    pub constraints: Option<ConstraintSpec>,
    /// `[[subsystem]]` tables, one per subsystem (none with `[masses]`).
    #[serde(default)]
    pub subsystem: Vec<SubsystemFile>,
    /// `[masses]`: a generated family of point masses (Section 4.5).
    pub masses: Option<MassesFamily>,
    /// Constraint tightening: "exact" (the default) or "norm-bound".
    #[serde(default)]
    pub tightening: TighteningMethod,
    /// Planning order (subsystem indices); default 0, 1, …
    pub order: Option<Vec<usize>>,
    /// `[sim]`: simulation settings.
    #[serde(default)]
    pub sim: TeamSimFile,
    /// Which solver runs the subproblems (`[solver] kind`, as in single-system scenarios).
    #[serde(default)]
    pub solver: crate::schema::SolverFile,
    /// Settings of the distributed runtime (`dmpc run`).
    #[serde(default)]
    pub run: RunFile,
}

/// The team of Algorithm 4.2 that `[run.timing]` describes.
#[derive(Debug, Clone)]
pub struct Timed {
    /// The team with its offsets and modified design specification.
    pub team: DelayedTeam,
    /// `run.timing.compensate`: Algorithm 4.2, or the baseline that ignores the delays.
    pub compensate: bool,
}

pub use mpc::system::ContinuousModel;

/// `[[subsystem]]`: one subsystem's model, disturbance, candidate policy, terminal set
/// and cost.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubsystemFile {
    /// Subsystem name (default empty).
    #[serde(default)]
    pub name: String,
    /// The subsystem's model (every subsystem has the same number of outputs).
    pub system: SystemSpec,
    /// The subsystem's disturbance set W_p.
    pub disturbance: DisturbanceSpec,
    /// The subsystem's candidate policy.
    pub policy: PolicyFile,
    /// The subsystem's terminal set.
    pub terminal: TerminalFile,
    /// The subsystem's stage cost.
    pub cost: CostFile,
}

/// `count` point masses with the Section 2.5.1 dynamics: |pos| ≤ position_bound,
/// |u| ≤ input_bound, every pair within `separation`, velocity kicks up to `kick`,
/// control-energy cost, nilpotent candidates, origin terminal sets.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MassesFamily {
    /// Number of masses P (≥ 1).
    pub count: usize,
    /// Position limit `|pos| ≤ position_bound` (default 1).
    #[serde(default = "one")]
    pub position_bound: f64,
    /// Input limit `|u| ≤ input_bound` (default 1).
    #[serde(default = "one")]
    pub input_bound: f64,
    /// Every pair of positions within this distance.
    pub separation: f64,
    /// Velocity kick of at most this per step (W_p = {0} × [−kick, kick]); default 0.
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

/// `[sim]` of a team scenario.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TeamSimFile {
    /// Number of runs (default 4).
    pub runs: usize,
    /// Steps per run (default 100).
    pub steps: usize,
    /// Disturbance seed (default 1).
    pub seed: u64,
    /// One initial state per subsystem (default: all zero).
    pub x0: Option<Vec<Vec<f64>>>,
    /// How disturbances are sampled: "uniform" (the default) or "vertices".
    pub disturbance: SampleMode,
    /// "decentralized" (Algorithm 4.1, the default), "centralized" or "decoupled".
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
pub struct MassLoaded {
    /// The scenario file's path.
    pub file: PathBuf,
    /// The file as parsed.
    pub scenario: MassScenario,
    /// The team's design specification.
    pub spec: TeamSpec,
    /// Planning order (subsystem indices).
    pub order: Vec<usize>,
    /// Initial state of each subsystem.
    pub x0: Vec<DVector<f64>>,
    /// Per subsystem, its continuous-time model when the file gives one.
    pub continuous: Vec<Option<ContinuousModel>>,
    /// `[run]`, validated.
    pub run: RunSettings,
    /// Set by `[run.timing]`; then `spec` is its design specification.
    pub timed: Option<Timed>,
}

impl MassLoaded {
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

/// Parses team scenario text (the path is used in messages).
pub fn parse(text: &str, path: &Path) -> Result<MassLoaded, ScenarioError> {
    let scenario: MassScenario = crate::scenario::from_toml(text, path)?;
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
    Ok(MassLoaded {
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
    let mut spec = mpc::dmpc::point_masses(&params).map_err(|e| cx.model("masses", e))?;
    spec.tightening = tightening;
    Ok(spec)
}

/// Builds the team of Algorithm 4.2 from `[run.timing]`.
fn timed(
    cx: &Ctx,
    scenario: &MassScenario,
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
        .map_err(|e| cx.model("run.timing", e))?;
    Ok(Timed {
        team,
        compensate: t.compensate,
    })
}

impl crate::kind_scenario::LoadedKind for MassLoaded {
    fn name(&self) -> &str {
        &self.scenario.name
    }
    fn run(&self) -> &RunSettings {
        &self.run
    }
    fn run_mut(&mut self) -> &mut RunSettings {
        &mut self.run
    }
    fn size(&self) -> usize {
        self.spec.subsystems.len()
    }
    fn capacity(&self) -> mpc::Result<mpc::team_kind::Capacity> {
        mpc::team_kind::masses::capacity(&self.spec)
    }
    fn offsets_ms(&self) -> Option<crate::kind_scenario::Offsets> {
        self.timed.as_ref().map(|x| {
            let tm = &x.team.timing;
            crate::kind_scenario::Offsets::from_model(
                &tm.measure,
                &tm.apply,
                tm.period,
                self.run.period_ms,
                false,
            )
        })
    }
    fn staggered(&self) -> bool {
        self.timed.is_some()
    }
    fn set_solver(&mut self, kind: mpc::solver::SolverKind) -> Result<(), String> {
        self.scenario.solver.kind = kind;
        Ok(())
    }
}

impl crate::kind_scenario::KindScenario for MassLoaded {
    const NAME: &'static str = "masses";
    type Kind = mpc::team_kind::masses::MassTeam;
    type World = mpc::team_kind::masses::TrueMasses;

    fn recognizes(text: &str) -> bool {
        is_team(text)
    }
    fn load(text: &str, path: &Path, vehicles: Option<usize>) -> Result<Self, ScenarioError> {
        match vehicles {
            Some(n) => parse(&with_vehicles(text, path, n)?, path),
            None => parse(text, path),
        }
    }
    fn planners(&self) -> Result<Self::Kind, crate::kind_scenario::BuildError> {
        let delays = self.timed.as_ref().map(|x| mpc::team_kind::masses::Delays {
            team: x.team.clone(),
            compensate: x.compensate,
        });
        Ok(mpc::team_kind::masses::MassTeam::new(
            &self.spec,
            &self.order,
            self.run.reorder.clone(),
            delays,
            self.solver_settings(),
        )?)
    }
    fn plant(&self) -> Result<Self::World, crate::kind_scenario::BuildError> {
        Ok(mpc::team_kind::masses::TrueMasses::new(
            &self.spec,
            &self.x0,
            self.continuous.clone(),
            self.timed.as_ref().map(|x| &x.team),
            self.scenario.sim.disturbance,
        )?)
    }
}
