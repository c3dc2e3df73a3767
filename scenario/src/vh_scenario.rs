//! Variable-horizon scenario files (thesis Sections 2.6–2.7, Algorithm 2.2): a
//! `[variable_horizon]` table with the target set and the control weight γ, optional
//! `[obstacles]`, and either `[system]` + `[constraints]` or a `[vehicle]` (the unit
//! point mass of Section 4.6.1 with polygon speed and force limits).

use crate::scenario::{
    build_constraints, build_disturbance, build_policy, build_system, ConstraintSpec, Ctx,
    DisturbanceSpec, PolicyFile, ScenarioError, SystemSpec,
};
use mpc::milp::MilpSettings;
use mpc::sets::{HPolytope, SampleMode};
use mpc::uav::PointMass;
use mpc::variable_horizon::{Obstacles, VhSpec};
use nalgebra::{DMatrix, DVector};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A variable-horizon scenario file (Sections 2.6–2.7).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VhScenario {
    /// The scenario's name.
    pub name: String,
    /// Free-text description (default empty).
    #[serde(default)]
    pub description: String,
    /// `N`: the longest arrival the MILP considers.
    pub horizon: usize,
    /// `[system]` (with `[constraints]`), or give a `[vehicle]` instead.
    pub system: Option<SystemSpec>,
    /// `[constraints]` (with `[system]`): polytopic output constraints.
    pub constraints: Option<ConstraintSpec>,
    /// `[vehicle]`: the point mass of Section 4.6.1, instead of `[system]` and
    /// `[constraints]`.
    pub vehicle: Option<VehicleFile>,
    /// `[disturbance]`: the disturbance set W.
    pub disturbance: DisturbanceSpec,
    /// `[policy]`: the candidate policy.
    pub policy: PolicyFile,
    /// `[variable_horizon]`: the target set and γ.
    pub variable_horizon: VhFile,
    /// `[obstacles]`: obstacles to avoid (default none).
    pub obstacles: Option<ObstaclesFile>,
    /// `[sim]`: simulation and MILP settings.
    #[serde(default)]
    pub sim: VhSimFile,
}

/// `[vehicle]`: the point mass of Section 4.6.1 (`model = "uav"`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleFile {
    /// Step length T.
    pub dt: f64,
    /// Speed limit V.
    pub max_speed: f64,
    /// Force limit F.
    pub max_force: f64,
    /// Sides of both limit polygons (default 8).
    #[serde(default = "eight")]
    pub sides: usize,
}

fn eight() -> usize {
    8
}

/// `[variable_horizon]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VhFile {
    /// `γ` of (2.47): the weight of `‖u‖₁` against one step of time.
    pub gamma: f64,
    /// The target set Q as a box on some states: `target_states`, `target_lower`,
    /// `target_upper` (the other states are free in Q).
    pub target_states: Option<Vec<usize>>,
    /// Lower corner of the target box, one entry per `target_states` entry.
    pub target_lower: Option<Vec<f64>>,
    /// Upper corner of the target box, one entry per `target_states` entry.
    pub target_upper: Option<Vec<f64>>,
    /// Or a general polytope over the states: `target_P x ≤ target_q`.
    #[serde(rename = "target_P")]
    pub target_p: Option<Vec<Vec<f64>>>,
    /// Offsets of `target_P x ≤ target_q`.
    pub target_q: Option<Vec<f64>>,
}

/// `[obstacles]`: boxes (or polytopes) in the space `z = map · x`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstaclesFile {
    /// Default with `[vehicle]`: the position, `[I 0]`.
    pub map: Option<Vec<Vec<f64>>>,
    /// `[[obstacles.box]]`: box obstacles.
    #[serde(default, rename = "box")]
    pub boxes: Vec<BoxFile>,
    /// A seeded random field of boxes (Fig. 2-15), added to `box`.
    pub random: Option<RandomFieldFile>,
    /// Added to every face of every obstacle: set it to `⅛ |a|_max T²` (the most a
    /// path with constant acceleration over a step leaves its chord) for paths, not
    /// only chords, that clear the obstacles. Default 0.
    #[serde(default)]
    pub path_margin: f64,
}

/// `[obstacles.random]`: `count` axis-aligned boxes with sides in
/// `[min_size, max_size]`, placed uniformly in the region `lower`–`upper` (of the
/// obstacle space), none containing the start or touching the target box (positions:
/// the first two states) within `clearance`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomFieldFile {
    /// Number of boxes.
    pub count: usize,
    /// Seed of the placement.
    pub seed: u64,
    /// Lower corner of the region.
    pub lower: Vec<f64>,
    /// Upper corner of the region.
    pub upper: Vec<f64>,
    /// Smallest side (> 0).
    pub min_size: f64,
    /// Largest side (≥ `min_size`).
    pub max_size: f64,
    /// Least gap to the start and to the target box (default 0).
    #[serde(default)]
    pub clearance: f64,
}

/// `[[obstacles.box]]`: one box obstacle by its corners.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxFile {
    /// Lower corner (in the obstacle space).
    pub lower: Vec<f64>,
    /// Upper corner (in the obstacle space).
    pub upper: Vec<f64>,
}

/// `[sim]` of a variable-horizon scenario.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VhSimFile {
    /// Number of runs (default 20).
    pub runs: usize,
    /// Steps before a run counts as not having reached the target.
    pub max_steps: usize,
    /// Disturbance seed (default 1).
    pub seed: u64,
    /// Start state (required).
    pub x0: Option<Vec<f64>>,
    /// How disturbances are sampled: "uniform" (the default) or "vertices".
    pub disturbance: SampleMode,
    /// Initialise with the first feasible MILP point (as the thesis did with CPLEX).
    pub first_feasible: bool,
    /// Per-solve limit, s.
    pub time_limit_s: Option<f64>,
    /// Relative MILP gap at which a solve stops (default 1e-4).
    pub rel_gap: f64,
}

impl Default for VhSimFile {
    fn default() -> Self {
        Self {
            runs: 20,
            max_steps: 100,
            seed: 1,
            x0: None,
            disturbance: SampleMode::Uniform,
            first_feasible: false,
            time_limit_s: None,
            rel_gap: 1e-4,
        }
    }
}

/// A loaded variable-horizon scenario.
pub struct VhLoaded {
    /// The scenario file's path.
    pub file: PathBuf,
    /// The file as parsed.
    pub scenario: VhScenario,
    /// The variable-horizon design specification.
    pub spec: VhSpec,
    /// The start state.
    pub x0: DVector<f64>,
    /// Settings of the first solve and of the others.
    pub first: MilpSettings,
    /// Settings of the later solves.
    pub settings: MilpSettings,
}

/// True when the TOML text is a variable-horizon scenario.
pub fn is_variable_horizon(text: &str) -> bool {
    toml::from_str::<toml::Table>(text).is_ok_and(|t| t.contains_key("variable_horizon"))
}

/// Parses variable-horizon scenario text (the path is used in messages).
pub fn parse(text: &str, path: &Path) -> Result<VhLoaded, ScenarioError> {
    let sc: VhScenario = crate::scenario::from_toml(text, path)?;
    let cx = Ctx::new(path);
    if sc.horizon == 0 {
        return Err(cx.err("horizon", "must be >= 1"));
    }
    let (system, constraints, default_map) = match (&sc.vehicle, &sc.system, &sc.constraints) {
        (Some(v), None, None) => {
            let m = PointMass {
                dt: v.dt,
                max_speed: v.max_speed,
                max_force: v.max_force,
                sides: v.sides,
            };
            let sys = m.system().map_err(|e| cx.model("vehicle", e))?;
            let y = m.constraints().map_err(|e| cx.model("vehicle", e))?;
            (sys, y, Some(PointMass::position_map()))
        }
        (None, Some(s), Some(c)) => {
            let sys = build_system(&cx, s)?;
            let y = build_constraints(&cx, c, sys.ny())?;
            if !y.socs.is_empty() {
                return Err(cx.err(
                    "constraints.cone",
                    "variable-horizon MPC is a MILP: give polytopic constraints",
                ));
            }
            (sys, y.polytope, None)
        }
        _ => {
            return Err(cx.err(
                "vehicle",
                "give either [vehicle] or [system] with [constraints]",
            ))
        }
    };
    let (nx, nu) = (system.nx(), system.nu());
    let disturbance = build_disturbance(&cx, &sc.disturbance, &system)?;
    let policy = build_policy(&cx, &sc.policy, nx, nu)?;
    let v = &sc.variable_horizon;
    let target = target(&cx, v, nx)?;
    let obstacles = match &sc.obstacles {
        None => None,
        Some(o) => {
            let map = match (&o.map, &default_map) {
                (Some(m), _) => cx.rows("obstacles.map", m)?,
                (None, Some(m)) => m.clone(),
                (None, None) => {
                    return Err(cx.err(
                        "obstacles.map",
                        "missing: the map from the state to the obstacle space",
                    ))
                }
            };
            if map.ncols() != nx {
                return Err(cx.err(
                    "obstacles.map",
                    format!("has {} columns, the system has {nx} states", map.ncols()),
                ));
            }
            let mut list = Vec::new();
            for (k, b) in o.boxes.iter().enumerate() {
                let field = format!("obstacles.box[{k}]");
                list.push(box_polytope(&cx, &field, &b.lower, &b.upper, map.nrows())?);
            }
            if let Some(r) = &o.random {
                let start = sc
                    .sim
                    .x0
                    .as_ref()
                    .map(|x| &map * DVector::from_vec(x.clone()));
                for (lo, hi) in random_field(&cx, r, map.nrows(), start.as_ref(), &target)? {
                    list.push(box_polytope(
                        &cx,
                        "obstacles.random",
                        &lo,
                        &hi,
                        map.nrows(),
                    )?);
                }
            }
            if !(o.path_margin.is_finite() && o.path_margin >= 0.0) {
                return Err(cx.err("obstacles.path_margin", "must be finite and >= 0"));
            }
            Some(Obstacles {
                map,
                list,
                path_margin: o.path_margin,
            })
        }
    };
    let x0 = match &sc.sim.x0 {
        Some(x) if x.len() == nx && x.iter().all(|v| v.is_finite()) => DVector::from_vec(x.clone()),
        Some(_) => return Err(cx.err("sim.x0", format!("needs {nx} finite entries"))),
        None => return Err(cx.err("sim.x0", "missing: the start state")),
    };
    if sc.sim.runs == 0 || sc.sim.max_steps == 0 {
        return Err(cx.err("sim", "runs and max_steps must be >= 1"));
    }
    if !(sc.sim.rel_gap.is_finite() && sc.sim.rel_gap >= 0.0) {
        return Err(cx.err("sim.rel_gap", "must be finite and >= 0"));
    }
    let time_limit = match sc.sim.time_limit_s {
        None => f64::INFINITY,
        Some(t) if t.is_finite() && t > 0.0 => t,
        Some(t) => return Err(cx.err("sim.time_limit_s", format!("must be > 0, got {t}"))),
    };
    let settings = MilpSettings {
        time_limit,
        rel_gap: sc.sim.rel_gap,
        ..MilpSettings::default()
    };
    let first = MilpSettings {
        first_feasible: sc.sim.first_feasible,
        ..settings
    };
    let spec = VhSpec {
        system,
        disturbance,
        constraints,
        target,
        horizon: sc.horizon,
        policy,
        gamma: v.gamma,
        obstacles,
        robust: true,
    };
    Ok(VhLoaded {
        file: path.to_path_buf(),
        scenario: sc,
        spec,
        x0,
        first,
        settings,
    })
}

/// A box by its lower and upper corners.
type Corners = (Vec<f64>, Vec<f64>);

/// The boxes of `[obstacles.random]` (see [`RandomFieldFile`]).
fn random_field(
    cx: &Ctx,
    r: &RandomFieldFile,
    dim: usize,
    start: Option<&DVector<f64>>,
    target: &HPolytope,
) -> Result<Vec<Corners>, ScenarioError> {
    use rand::{Rng, SeedableRng};
    let ok = r.lower.len() == dim
        && r.upper.len() == dim
        && r.lower.iter().zip(&r.upper).all(|(l, u)| l < u)
        && r.min_size > 0.0
        && r.min_size <= r.max_size
        && r.clearance >= 0.0;
    if !ok {
        return Err(cx.err(
            "obstacles.random",
            format!("needs {dim}-entry lower < upper, 0 < min_size <= max_size and clearance >= 0"),
        ));
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(r.seed);
    let mut out = Vec::new();
    let mut tries = 0;
    while out.len() < r.count {
        tries += 1;
        if tries > 10_000 {
            return Err(cx.err(
                "obstacles.random",
                format!(
                    "could not place {} boxes clear of the start and the target",
                    r.count
                ),
            ));
        }
        let size: Vec<f64> = (0..dim)
            .map(|_| rng.gen_range(r.min_size..=r.max_size))
            .collect();
        let lo: Vec<f64> = (0..dim)
            .map(|i| rng.gen_range(r.lower[i]..=(r.upper[i] - size[i]).max(r.lower[i])))
            .collect();
        let hi: Vec<f64> = lo.iter().zip(&size).map(|(l, s)| l + s).collect();
        let c = r.clearance;
        let clear_of_start =
            start.is_none_or(|z| (0..dim).any(|i| z[i] < lo[i] - c || z[i] > hi[i] + c));
        // the target box on the first `dim` states: its support along ±e_i
        let mut clear_of_target = false;
        for i in 0..dim {
            let mut e = DVector::zeros(target.dim());
            e[i] = 1.0;
            let t_hi = target.support_extended(&e).unwrap_or(f64::INFINITY);
            let t_lo = -target.support_extended(&(-&e)).unwrap_or(f64::INFINITY);
            clear_of_target |= hi[i] + c < t_lo || lo[i] - c > t_hi;
        }
        if clear_of_start && clear_of_target {
            out.push((lo, hi));
        }
    }
    Ok(out)
}

fn box_polytope(
    cx: &Ctx,
    field: &str,
    lower: &[f64],
    upper: &[f64],
    dim: usize,
) -> Result<HPolytope, ScenarioError> {
    if lower.len() != dim || upper.len() != dim {
        return Err(cx.err(field, format!("lower and upper need {dim} entries each")));
    }
    if lower
        .iter()
        .zip(upper)
        .any(|(l, u)| !(l.is_finite() && u.is_finite() && l < u))
    {
        return Err(cx.err(field, "needs finite lower < upper in every coordinate"));
    }
    let mut p = DMatrix::zeros(2 * dim, dim);
    let mut q = DVector::zeros(2 * dim);
    for i in 0..dim {
        p[(2 * i, i)] = 1.0;
        q[2 * i] = upper[i];
        p[(2 * i + 1, i)] = -1.0;
        q[2 * i + 1] = -lower[i];
    }
    HPolytope::new(p, q).map_err(|e| cx.model(field, e))
}

fn target(cx: &Ctx, v: &VhFile, nx: usize) -> Result<HPolytope, ScenarioError> {
    match (&v.target_states, &v.target_p) {
        (Some(states), None) => {
            let (lo, hi) = match (&v.target_lower, &v.target_upper) {
                (Some(l), Some(u)) => (l, u),
                _ => {
                    return Err(cx.err(
                        "variable_horizon.target_lower",
                        "target_states needs target_lower and target_upper",
                    ))
                }
            };
            if let Some(s) = states.iter().find(|&&s| s >= nx) {
                return Err(cx.err(
                    "variable_horizon.target_states",
                    format!("state {s} does not exist (the system has {nx})"),
                ));
            }
            let b = box_polytope(cx, "variable_horizon.target_lower", lo, hi, states.len())?;
            // lift the box on the chosen states to the full state
            let mut p = DMatrix::zeros(b.p.nrows(), nx);
            for (col, &s) in states.iter().enumerate() {
                for r in 0..b.p.nrows() {
                    p[(r, s)] = b.p[(r, col)];
                }
            }
            HPolytope::new(p, b.q).map_err(|e| cx.model("variable_horizon", e))
        }
        (None, Some(rows)) => {
            let p = cx.rows("variable_horizon.target_P", rows)?;
            let q = v
                .target_q
                .as_ref()
                .ok_or_else(|| cx.err("variable_horizon.target_q", "target_P needs target_q"))?;
            if p.ncols() != nx || q.len() != p.nrows() {
                return Err(cx.err(
                    "variable_horizon.target_P",
                    format!("needs {nx} columns and one target_q entry per row"),
                ));
            }
            HPolytope::new(p, DVector::from_vec(q.clone()))
                .map_err(|e| cx.model("variable_horizon.target_P", e))
        }
        _ => Err(cx.err(
            "variable_horizon.target_states",
            "give the target as target_states/target_lower/target_upper or as target_P/target_q",
        )),
    }
}
