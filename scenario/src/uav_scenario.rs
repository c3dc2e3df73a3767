//! UAV-team scenario files (thesis Sections 4.6–4.7): a `[vehicle]` (the point mass
//! of Section 4.6.1), a `[uav_team]` table (team size, disturbance, separations, the
//! thesis's start line and random goal line, or explicit starts and goals), optional
//! `[[goal_change]]` entries (Section 4.7.3) and `[sim]`.

use crate::run_file::{run_settings, RunFile, RunSettings};
use crate::scenario::{Ctx, ScenarioError};
use crate::vh_scenario::VehicleFile;
use mpc::milp::MilpSettings;
use mpc::rovers::{Conversion, RoverLimits, TeamSteering};
use mpc::sets::SampleMode;
use mpc::team_kind::rover_team::{RoverTeam, UnicycleMotion};
use mpc::uav::PointMass;
use mpc::uav_team::{
    thesis_instance, GoalChange, UavMethod, UavTeamDesign, UavTeamSpec, UavTiming,
};
use nalgebra::DVector;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A UAV-team scenario file (Sections 4.6–4.7).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UavScenario {
    /// The scenario's name.
    pub name: String,
    /// Free-text description (default empty).
    #[serde(default)]
    pub description: String,
    /// `N`: the longest arrival a plan considers.
    pub horizon: usize,
    /// `[vehicle]`: every UAV's point-mass model.
    pub vehicle: VehicleFile,
    /// `[uav_team]`: the team, its disturbance, separations, starts and goals.
    pub uav_team: UavTeamFile,
    /// `[[goal_change]]`: goal changes during the flight (Section 4.7.3).
    #[serde(default)]
    pub goal_change: Vec<GoalChangeFile>,
    /// `[sim]`: simulation settings.
    #[serde(default)]
    pub sim: UavSimFile,
    /// Settings of the distributed runtime (`dmpc run`: one process per UAV).
    #[serde(default)]
    pub run: RunFile,
    /// The candidate policy of every vehicle's design (default: nilpotent).
    pub policy: Option<crate::schema::PolicyFile>,
    /// Section 6.3: the vehicles are unicycle rovers steered by Algorithm 6.1's
    /// conversion.
    pub rovers: Option<RoversFile>,
}

/// `[rovers]`: the team's vehicles are unicycle rovers (thesis Section 6.3). The planners
/// keep the point-mass model of `[vehicle]`; each command is converted to a speed and a
/// turn rate (Algorithm 6.1 step 6) and the plant drives unicycles.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoversFile {
    /// The rovers' turn-rate limit (deg/s).
    pub max_turn_rate_deg: f64,
    /// The rovers' speed limit (m/s); default `[vehicle] max_speed`.
    pub max_speed: Option<f64>,
    /// How fast a rover's speed follows its command (m/s²).
    pub max_speed_rate: f64,
    /// Wheel slip: each step a rover's speed is off its command by up to this fraction.
    #[serde(default)]
    pub speed_error: f64,
    /// Each step a rover's turn rate is off its command by up to this much (deg/s).
    #[serde(default)]
    pub turn_error_deg: f64,
    /// "thesis" (Algorithm 6.1 step 6, the default) or "chord" (the arc that ends at
    /// the plan's next position).
    #[serde(default)]
    pub conversion: Option<String>,
}

/// `[uav_team]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UavTeamFile {
    /// Number of UAVs (≥ 1).
    pub count: usize,
    /// `‖f̃‖∞` per axis.
    pub disturbance: f64,
    /// ε: a UAV has arrived when `‖r − g‖∞ ≤ ε`.
    pub goal_tolerance: f64,
    /// `L`: the true separation.
    pub separation: f64,
    /// `L′`: the separation of the plans at the samples.
    pub plan_separation: f64,
    /// Section 4.7's instances: starts on (−5, 5)–(−5, −5) heading +x at this speed,
    /// goals random on (5, 5)–(5, −5) from `instance_seed`.
    #[serde(default = "half")]
    pub start_speed: f64,
    /// Seed of the random goals (or of the random starts); default 1.
    #[serde(default = "one")]
    pub instance_seed: u64,
    /// Or explicit start states `(x, y, vx, vy)` and goals `(x, y)`.
    pub starts: Option<Vec<Vec<f64>>>,
    /// Goal positions `(x, y)`, one per UAV (with `starts` or `start_region`).
    pub goals: Option<Vec<Vec<f64>>>,
    /// Or random starts in `[x_min, x_max, y_min, y_max]` (from `instance_seed`) for
    /// the explicit `goals`, heading for them at `start_speed`: Section 6.3's rovers.
    pub start_region: Option<[f64; 4]>,
    /// The least distance between random starts, and from a start to any goal (m;
    /// default 1.5).
    pub start_gap: Option<f64>,
    /// The prediction-error box W as stated, half-widths (position, velocity) per axis,
    /// instead of the one derived from `disturbance` (Section 6.3: [0.2, 0.04]).
    pub prediction_error: Option<Vec<f64>>,
}

fn half() -> f64 {
    0.5
}
fn one() -> u64 {
    1
}

/// `[[goal_change]]`: a UAV's goal moves during the flight (Section 4.7.3).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalChangeFile {
    /// The step before whose plans the goal moves.
    pub step: usize,
    /// The UAV whose goal moves (0-based).
    pub uav: usize,
    /// The new goal `(x, y)`.
    pub goal: [f64; 2],
}

/// `[sim]` of a UAV-team scenario.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UavSimFile {
    /// Number of runs (default 4).
    pub runs: usize,
    /// Most steps of a run (default 50).
    pub max_steps: usize,
    /// Disturbance seed (default 1).
    pub seed: u64,
    /// "decentralized" (Algorithm 4.1, the default) or "centralized".
    pub method: UavMethod,
    /// How disturbances are sampled: "uniform" (the default) or "vertices".
    pub disturbance: SampleMode,
    /// Wall-clock limit of each online MILP (a subproblem, or the centralized problem),
    /// after which the best plan found (at worst the candidate) is used. The initial
    /// solution (step 1 of Algorithm 4.1) is not limited: it is found before the flight.
    pub time_limit_s: Option<f64>,
    /// Relative MILP gap at which a solve stops (default 1e-3).
    pub rel_gap: f64,
}

impl Default for UavSimFile {
    fn default() -> Self {
        Self {
            runs: 4,
            max_steps: 50,
            seed: 1,
            method: UavMethod::Decentralized,
            disturbance: SampleMode::Uniform,
            time_limit_s: None,
            rel_gap: 1e-3,
        }
    }
}

/// A loaded UAV-team scenario.
pub struct UavLoaded {
    /// The scenario file's path.
    pub file: PathBuf,
    /// The file as parsed.
    pub scenario: UavScenario,
    /// The team specification.
    pub spec: UavTeamSpec,
    /// The goal changes, validated.
    pub goal_changes: Vec<GoalChange>,
    /// Settings of the initial solve (first feasible) and of the others.
    pub first: MilpSettings,
    /// Settings of the online solves.
    pub settings: MilpSettings,
    /// `[run]`, validated (steps default to `sim.max_steps`, the seed to `sim.seed`).
    pub run: RunSettings,
    /// `[run.timing]`: each UAV measured and commanded at its own offsets (Algorithm 4.2,
    /// [`mpc::uav_team::delays`]), in model time.
    pub timing: Option<UavTiming>,
    /// `[rovers]`: the vehicles are unicycle rovers (Section 6.3).
    pub rovers: Option<RoverTeam>,
}

impl UavLoaded {
    /// The offline design: with delays when `[run.timing]` gives them.
    pub fn design(&self) -> Result<UavTeamDesign, ScenarioError> {
        let d = match &self.timing {
            Some(t) => UavTeamDesign::with_timing(&self.spec, t),
            None => UavTeamDesign::new(&self.spec),
        };
        d.map_err(|e| {
            Ctx::new(&self.file).model(
                if self.timing.is_some() {
                    "run.timing"
                } else {
                    "uav_team"
                },
                e,
            )
        })
    }
}

/// True when the TOML text is a UAV-team scenario.
pub fn is_uav_team(text: &str) -> bool {
    toml::from_str::<toml::Table>(text).is_ok_and(|t| t.contains_key("uav_team"))
}

/// True when the TOML text has a `[rovers]` table (a rover team, Section 6.3).
pub fn has_rovers(text: &str) -> bool {
    toml::from_str::<toml::Table>(text).is_ok_and(|t| t.contains_key("rovers"))
}

/// Parses the scenario; `count` and `instance_seed` override the file's (for studies).
pub fn parse(
    text: &str,
    path: &Path,
    count: Option<usize>,
    instance_seed: Option<u64>,
) -> Result<UavLoaded, ScenarioError> {
    let sc: UavScenario = crate::scenario::from_toml(text, path)?;
    let cx = Ctx::new(path);
    if sc.horizon == 0 {
        return Err(cx.err("horizon", "must be >= 1"));
    }
    let t = &sc.uav_team;
    let n = count.unwrap_or(t.count);
    if n == 0 {
        return Err(cx.err("uav_team.count", "must be >= 1"));
    }
    let vehicle = PointMass {
        dt: sc.vehicle.dt,
        max_speed: sc.vehicle.max_speed,
        max_force: sc.vehicle.max_force,
        sides: sc.vehicle.sides,
    };
    if t.start_region.is_some() && t.starts.is_some() {
        return Err(cx.err(
            "uav_team.start_region",
            "give explicit starts or a start region, not both",
        ));
    }
    let (starts, goals) = match (&t.starts, &t.goals) {
        (None, Some(g)) if t.start_region.is_some() => {
            let region = t.start_region.expect("checked");
            let gap = t.start_gap.unwrap_or(1.5);
            if !(gap.is_finite() && gap >= 0.0) {
                return Err(cx.err("uav_team.start_gap", "must be finite and >= 0"));
            }
            if !(t.start_speed.is_finite() && t.start_speed >= 0.0) {
                return Err(cx.err("uav_team.start_speed", "must be finite and >= 0"));
            }
            if g.len() != n
                || g.iter()
                    .any(|b| b.len() != 2 || b.iter().any(|v| !v.is_finite()))
            {
                return Err(cx.err(
                    "uav_team.goals",
                    format!("need count = {n} goals (x, y), all finite; got {}", g.len()),
                ));
            }
            let goals: Vec<[f64; 2]> = g.iter().map(|b| [b[0], b[1]]).collect();
            let starts = mpc::uav_team::random_starts(
                &goals,
                region,
                t.start_speed,
                gap,
                instance_seed.unwrap_or(t.instance_seed),
            )
            .map_err(|e| cx.model("uav_team.start_region", e))?;
            (starts, goals)
        }
        (None, None) => {
            if !(t.start_speed.is_finite() && t.start_speed >= 0.0) {
                return Err(cx.err("uav_team.start_speed", "must be finite and >= 0"));
            }
            thesis_instance(n, t.start_speed, instance_seed.unwrap_or(t.instance_seed))
        }
        (Some(s), Some(g)) => {
            if count.is_some_and(|c| c != s.len()) {
                return Err(cx.err(
                    "uav_team.starts",
                    "explicit starts fix the team size; remove them to resize the team",
                ));
            }
            if s.len() != g.len() || s.len() != n {
                return Err(cx.err(
                    "uav_team.starts",
                    format!(
                        "need count = {n} starts and goals, got {} and {}",
                        s.len(),
                        g.len()
                    ),
                ));
            }
            let mut st = Vec::new();
            let mut gl = Vec::new();
            for (k, (a, b)) in s.iter().zip(g).enumerate() {
                if a.len() != 4 || b.len() != 2 || a.iter().chain(b).any(|v| !v.is_finite()) {
                    return Err(cx.err(
                        &format!("uav_team.starts[{k}]"),
                        "a start is (x, y, vx, vy) and a goal (x, y), all finite",
                    ));
                }
                st.push(DVector::from_vec(a.clone()));
                gl.push([b[0], b[1]]);
            }
            (st, gl)
        }
        _ => {
            return Err(cx.err(
                "uav_team.starts",
                "give both starts and goals, or neither (the thesis's instance generator)",
            ))
        }
    };
    let prediction_error = match &t.prediction_error {
        None => None,
        Some(v) if v.len() == 2 && v.iter().all(|x| x.is_finite() && *x >= 0.0) => {
            Some([v[0], v[1]])
        }
        Some(_) => {
            return Err(cx.err(
                "uav_team.prediction_error",
                "needs 2 finite half-widths >= 0 (position, velocity; each axis)",
            ))
        }
    };
    let policy = match &sc.policy {
        None => mpc::policy::PolicySpec::Nilpotent,
        Some(p) => crate::builders::build_policy(&cx, p, 4, 2)?,
    };
    let spec = UavTeamSpec {
        vehicle,
        disturbance: t.disturbance,
        starts,
        goals,
        goal_tolerance: t.goal_tolerance,
        separation: t.separation,
        plan_separation: t.plan_separation,
        horizon: sc.horizon,
        policy,
        prediction_error,
    };
    let mut goal_changes = Vec::new();
    for (k, g) in sc.goal_change.iter().enumerate() {
        if g.uav >= n || !(g.goal[0].is_finite() && g.goal[1].is_finite()) {
            return Err(cx.err(
                &format!("goal_change[{k}]"),
                format!("needs a UAV below {n} and a finite goal"),
            ));
        }
        goal_changes.push(GoalChange {
            step: g.step,
            uav: g.uav,
            goal: g.goal,
        });
    }
    let s = &sc.sim;
    if s.runs == 0 || s.max_steps == 0 {
        return Err(cx.err("sim", "runs and max_steps must be >= 1"));
    }
    let time_limit = match s.time_limit_s {
        None => f64::INFINITY,
        Some(t) if t.is_finite() && t > 0.0 => t,
        Some(t) => return Err(cx.err("sim.time_limit_s", format!("must be > 0, got {t}"))),
    };
    let settings = MilpSettings {
        time_limit,
        rel_gap: s.rel_gap,
        ..MilpSettings::default()
    };
    let first = MilpSettings {
        first_feasible: true,
        time_limit: f64::INFINITY,
        ..settings
    };
    let run = run_settings(&cx, &sc.run, s.max_steps, s.seed, n)?;
    let timing = match &sc.run.timing {
        Some(t) => Some(uav_timing(&cx, t, n, sc.vehicle.dt, &run)?),
        None => None,
    };
    if !run.reorder.is_empty() {
        return Err(cx.err(
            "run.reorder",
            "UAV teams plan in index order among the UAVs still flying; reorders are for [masses] teams",
        ));
    }
    let rovers = match &sc.rovers {
        None => None,
        Some(r) => Some(rover_team(&cx, r, &sc, timing.as_ref())?),
    };
    Ok(UavLoaded {
        run,
        timing,
        rovers,
        file: path.to_path_buf(),
        scenario: sc,
        spec,
        goal_changes,
        first,
        settings,
    })
}

/// `[rovers]`: the rovers' limits and slip, and the planners' steering (Algorithm 6.1
/// step 6 with each rover's delay from `[run.timing]`, which a rover team needs).
fn rover_team(
    cx: &Ctx,
    r: &RoversFile,
    sc: &UavScenario,
    timing: Option<&UavTiming>,
) -> Result<RoverTeam, ScenarioError> {
    let timing = timing.ok_or_else(|| {
        cx.err(
            "rovers",
            "a rover team needs [run.timing] (Section 6.3: each rover's measurement delay)",
        )
    })?;
    let max_speed = r.max_speed.unwrap_or(sc.vehicle.max_speed);
    for (field, v, strict) in [
        ("rovers.max_turn_rate_deg", r.max_turn_rate_deg, true),
        ("rovers.max_speed", max_speed, true),
        ("rovers.max_speed_rate", r.max_speed_rate, true),
        ("rovers.speed_error", r.speed_error, false),
        ("rovers.turn_error_deg", r.turn_error_deg, false),
    ] {
        if !(v.is_finite() && (v > 0.0 || (!strict && v == 0.0))) {
            let need = if strict { "> 0" } else { ">= 0" };
            return Err(cx.err(field, format!("must be finite and {need}, got {v}")));
        }
    }
    if r.speed_error >= 1.0 {
        return Err(cx.err(
            "rovers.speed_error",
            format!(
                "is a fraction of the command, below 1; got {}",
                r.speed_error
            ),
        ));
    }
    let motion = UnicycleMotion {
        limits: RoverLimits {
            max_speed,
            max_turn_rate: r.max_turn_rate_deg.to_radians(),
            max_speed_rate: r.max_speed_rate,
        },
        speed_error: r.speed_error,
        turn_error: r.turn_error_deg.to_radians(),
    };
    let steering = TeamSteering {
        dt: sc.vehicle.dt,
        delay: timing
            .apply
            .iter()
            .zip(&timing.measure)
            .map(|(a, m)| a - m)
            .collect(),
        stationary_start: true,
        limits: motion.limits,
        conversion: match r.conversion.as_deref() {
            None | Some("thesis") => Conversion::Thesis,
            Some("chord") => Conversion::Chord,
            Some(other) => {
                return Err(cx.err(
                    "rovers.conversion",
                    format!("unknown conversion `{other}`; expected \"thesis\" or \"chord\""),
                ))
            }
        },
    };
    Ok(RoverTeam { motion, steering })
}

/// The realtime clock's layout for a UAV team without `[run.timing]`: the token passes
/// UAV by UAV, so UAV p plans in its own slot of `run.deadline_ms`, measured at its
/// start and commanded at its end: `t_p = p·deadline`, `t̄_p = (p+1)·deadline`, exact
/// measurements. The team is then designed for those offsets (Algorithm 4.2): without
/// it a later UAV's command would act up to `P·deadline` late, a delay no margin covers.
pub fn slot_timing(n: usize, dt: f64, run: &RunSettings) -> UavTiming {
    let scale = dt / run.period_ms;
    let slot = run.deadline_ms * scale;
    UavTiming {
        measure: (0..n).map(|p| p as f64 * slot).collect(),
        apply: (0..n).map(|p| (p + 1) as f64 * slot).collect(),
        noise: DVector::zeros(4),
    }
}

/// `[run.timing]` of a UAV team: offsets in ms of `run.period_ms` (one model step),
/// UAVs in index order (the planning order), noise half-widths (position, velocity) per
/// axis.
fn uav_timing(
    cx: &Ctx,
    t: &crate::run_file::TimingFile,
    n: usize,
    dt: f64,
    run: &RunSettings,
) -> Result<UavTiming, ScenarioError> {
    let order: Vec<usize> = (0..n).collect();
    t.check_offsets(cx, n, &order, run.period_ms, "UAV")?;
    if !t.compensate {
        return Err(cx.err(
            "run.timing.compensate",
            "UAV teams always compensate (Algorithm 4.2); the delay-ignoring baseline is for [masses] teams",
        ));
    }
    let noise = match &t.noise {
        None => [0.0, 0.0],
        Some(v) if v.len() == 2 && v.iter().all(|x| x.is_finite() && *x >= 0.0) => [v[0], v[1]],
        Some(_) => {
            return Err(cx.err(
                "run.timing.noise",
                "needs 2 finite half-widths >= 0 (position, velocity; each axis)",
            ))
        }
    };
    let scale = dt / run.period_ms;
    Ok(UavTiming {
        measure: t.measure_ms.iter().map(|x| x * scale).collect(),
        apply: t
            .measure_ms
            .iter()
            .zip(&t.allowance_ms)
            .map(|(a, b)| (a + b) * scale)
            .collect(),
        noise: DVector::from_vec(vec![noise[0], noise[0], noise[1], noise[1]]),
    })
}

impl crate::kind_scenario::LoadedKind for UavLoaded {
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
        self.spec.starts.len()
    }
    fn capacity(&self) -> mpc::Result<mpc::team_kind::Capacity> {
        Ok(mpc::team_kind::uav::capacity(&self.spec))
    }
    fn offsets_ms(&self) -> Option<crate::kind_scenario::Offsets> {
        self.timing.as_ref().map(|tm| {
            crate::kind_scenario::Offsets::from_model(
                &tm.measure,
                &tm.apply,
                self.spec.vehicle.dt,
                self.run.period_ms,
                self.scenario.run.timing.is_none(),
            )
        })
    }
    fn staggered(&self) -> bool {
        self.timing.is_some()
    }
    fn set_solver(&mut self, _: mpc::solver::SolverKind) -> Result<(), String> {
        Err(
            "UAV teams solve mixed-integer programs with HiGHS; --solver chooses \
             the QP solver of mass teams and single systems"
                .into(),
        )
    }
    fn for_realtime(&mut self) {
        if self.timing.is_none() {
            let np = self.spec.starts.len();
            self.timing = Some(slot_timing(np, self.spec.vehicle.dt, &self.run));
        }
    }
}

impl crate::kind_scenario::KindScenario for UavLoaded {
    const NAME: &'static str = "uav-team";
    type Kind = mpc::team_kind::uav::UavTeam;
    type World = mpc::team_kind::uav_delayed::TrueUavTeam;

    fn recognizes(text: &str) -> bool {
        is_uav_team(text) && !has_rovers(text)
    }
    fn load(text: &str, path: &Path, vehicles: Option<usize>) -> Result<Self, ScenarioError> {
        parse(text, path, vehicles, None)
    }
    fn planners(&self) -> Result<Self::Kind, crate::kind_scenario::BuildError> {
        Ok(mpc::team_kind::uav::UavTeam::new(
            self.design()?,
            self.goal_changes.clone(),
            self.first,
            self.settings,
        ))
    }
    fn plant(&self) -> Result<Self::World, crate::kind_scenario::BuildError> {
        Ok(mpc::team_kind::uav_delayed::TrueUavTeam::new(
            self.design()?,
            self.goal_changes.clone(),
            self.scenario.sim.disturbance,
        )?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn large() -> (String, PathBuf) {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/uav-team-large.toml");
        (std::fs::read_to_string(&path).expect("shipped"), path)
    }

    /// The online limit (`sim.time_limit_s`) bounds every subproblem; the initial
    /// solution, found before the flight, is not limited by it.
    #[test]
    fn the_online_time_limit_leaves_the_initial_solution_unlimited() {
        let (text, path) = large();
        let l = parse(&text, &path, None, None).expect("parses");
        assert_eq!(l.spec.starts.len(), 15);
        assert_eq!(l.spec.horizon, 30);
        assert_eq!(l.settings.time_limit, 0.048);
        assert!(!l.settings.first_feasible);
        assert!(l.first.first_feasible && l.first.time_limit == f64::INFINITY);
        let ten = parse(&text, &path, Some(10), None).expect("parses");
        assert_eq!(ten.spec.starts.len(), 10);
    }

    /// `[run.timing]` of a UAV team: out-of-order offsets, an allowance past the period,
    /// a wrong count, bad noise and the baseline are refused naming the field.
    #[test]
    fn bad_uav_timing_names_its_field() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/uav-team-delays.toml");
        let text = std::fs::read_to_string(&path).expect("shipped");
        let ok = parse(&text, &path, None, None).expect("parses");
        let t = ok.timing.as_ref().expect("timing");
        assert_eq!(t.measure.len(), 5);
        assert!((t.apply[4] - 0.93).abs() < 1e-12, "{:?}", t.apply);
        assert_eq!(t.noise.as_slice(), &[0.01, 0.01, 0.005, 0.005]);
        for (from, to, field) in [
            (
                "allowance_ms = [170.0, 170.0, 170.0, 170.0, 170.0]",
                "allowance_ms = [170.0, 200.0, 170.0, 170.0, 170.0]",
                "run.timing.measure_ms[2]",
            ),
            (
                "allowance_ms = [170.0, 170.0, 170.0, 170.0, 170.0]",
                "allowance_ms = [170.0, 170.0, 170.0, 170.0, 270.0]",
                "run.timing.allowance_ms[4]",
            ),
            (
                "measure_ms = [0.0, 190.0, 380.0, 570.0, 760.0]",
                "measure_ms = [0.0, 190.0]",
                "run.timing.measure_ms",
            ),
            (
                "noise = [0.01, 0.005]",
                "noise = [0.01]",
                "run.timing.noise",
            ),
            (
                "noise = [0.01, 0.005]",
                "noise = [0.01, 0.005]\ncompensate = false",
                "run.timing.compensate",
            ),
        ] {
            let bad = text.replace(from, to);
            assert_ne!(bad, text);
            let err = parse(&bad, &path, None, None)
                .err()
                .expect("refused")
                .to_string();
            assert!(
                err.contains(field) && err.contains("uav-team-delays.toml"),
                "{field}: {err}"
            );
        }
    }

    #[test]
    fn a_bad_time_limit_names_its_field() {
        let (text, path) = large();
        let bad = text.replace("time_limit_s = 0.048", "time_limit_s = -1.0");
        let err = parse(&bad, &path, None, None)
            .err()
            .expect("refused")
            .to_string();
        assert!(
            err.contains("sim.time_limit_s") && err.contains("uav-team-large.toml"),
            "{err}"
        );
    }
}
