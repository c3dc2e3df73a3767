//! Multi-UAV robust MPC with collision avoidance (thesis Sections 4.6–4.7): each UAV is
//! the point mass of Section 4.6.1 flying to its goal in minimum time (variable horizon,
//! Section 2.6); every pair keeps `‖r_p − r_q‖∞ ≥ L′` (4.13c) by four binaries per pair
//! and step (one face of the square must separate them). Centralized (CMPC, all UAVs in
//! one MILP) and decentralized (DMPC, Algorithm 4.1: each UAV solves only its own MILP,
//! in order, against the latest plans of earlier UAVs and the shifted plans of later ones).
//!
//! **Margins.** Let `a(j) = Σ_{i<j} h_W(L(i)ᵀ Eᵀ e)` be the tightening of a position row
//! `e = ±e_x, ±e_y` at plan step `j` (the `a_p` of Section 4.6.2; with the nilpotent
//! candidate it is constant from `j = 2`). The goal is the box `‖r − g‖∞ ≤ ε` tightened
//! by (2.51): `‖r(N(k)+1) − g‖∞ ≤ ε − a(N(k)+1)`. The avoidance row between p and q at
//! step `j` needs, by the recursion (4.7) applied to that row, the margin
//! - `a_p(j) + a_q(j)` in the centralized problem and, in p's subproblem, for q planning
//!   before p;
//! - `a_p(j) + a_q(j+1)` in p's subproblem for q planning after p: q's data is its
//!   previous plan, which q's own replanning will still move by up to `a_q(j+1) − a_q(j)`.
//!
//! (Proof sketch, as Theorem 4.1: p's candidate moves p's row by at most
//! `a_p(j+1) − a_p(j)`; the final plans of step k−1 keep `a_p + a_q` between them, so the
//! candidate keeps `a_p(j) + a_q(j+1)` against later q's shifted plans and
//! `a_p(j) + a_q(j)` against earlier q's new plans.) The extracted text's `b_pq` list
//! is this with the step index shifted by one and with `a_q(1)` where (4.7) gives
//! `a_q(2)`; we use (4.7). The constraint at `j = 0` (the current positions) is not a
//! decision and is left out. A UAV that enters its goal box leaves the airspace (it is
//! no longer avoided); a plan's avoidance rows hold up to its arrival step.
//!
//! **Neighbours only.** A pair's row at step `j` is left out when some face is implied
//! by the reachable sets (inputs in their box): then no plan can violate it, so no
//! binaries are needed (this prunes distant pairs and early steps).

use crate::error::{MpcError, Result};
use crate::policy::PolicySpec;
use crate::sets::{ConvexSet, HPolytope, SampleMode, SetSampler};
use crate::uav::PointMass;
use crate::variable_horizon::{VhDesign, VhSpec};
use nalgebra::{DMatrix, DVector};
use tube::{ArrivalTube, TubeData};

pub mod delays;
mod pairs;
mod referee;
mod simulate;
mod solve;
mod tube;

pub use delays::{UavDelays, UavTiming};
pub use pairs::{Indexed, Intent};
pub use referee::{advance, limits_violated, path_at, separation_check, SeparationCheck};
pub use simulate::{simulate_uav_centralized, UavRunSettings, UavTeamRun};
pub use solve::{
    continuation, initial_plans, solve_centralized, solve_subproblem, stand_in, TeamSolve,
};

/// A team of UAVs (Section 4.6.1).
#[derive(Debug, Clone, PartialEq)]
pub struct UavTeamSpec {
    /// The UAV model (Section 4.6.1): step T, speed and force limits, polygon sides.
    pub vehicle: PointMass,
    /// `‖f̃‖∞`: the disturbance force bound per axis.
    pub disturbance: f64,
    /// Start states `(r, v)`, one per UAV.
    pub starts: Vec<DVector<f64>>,
    /// Goal positions `g_p = (x, y)`, one per UAV.
    pub goals: Vec<[f64; 2]>,
    /// `ε`: a UAV has arrived when `‖r − g‖∞ ≤ ε`.
    pub goal_tolerance: f64,
    /// `L`: the true separation every pair must keep.
    pub separation: f64,
    /// `L′ ≥ L`: the separation the plans keep at the samples.
    pub plan_separation: f64,
    /// `N`: the longest arrival a plan considers.
    pub horizon: usize,
    /// The candidate policy of every UAV's variable-horizon design (Section 2.6): the
    /// nilpotent gain of Section 4.6 unless a gentler one is needed (Section 6.3's slow
    /// rovers: the two-step nilpotent gain's tightening empties the force polygon).
    pub policy: PolicySpec,
    /// The prediction-error box `W` as the scenario states it, half-widths (position,
    /// velocity) per axis, instead of the one derived from the disturbance force
    /// (`B·F`, or `W_p` of (3.28) with delays): Section 6.3's measured ±0.2 m and
    /// ±0.04 m/s. `None`: derived.
    pub prediction_error: Option<[f64; 2]>,
}

/// The offline part: one variable-horizon design per UAV and the position margins.
#[derive(Debug, Clone, PartialEq)]
pub struct UavTeamDesign {
    /// The team specification, with the goals as changed so far.
    pub spec: UavTeamSpec,
    /// One variable-horizon design (Section 2.6) per UAV, with its goal box as target set.
    pub vehicles: Vec<VhDesign>,
    /// `a(j)`, `j = 0..N+1`.
    pub margin: Vec<f64>,
    /// The largest velocity and force along an axis the polygons allow.
    pub axis_speed: f64,
    /// The largest force along an axis the force polygon allows.
    pub axis_force: f64,
    /// Algorithm 4.2's data when the UAVs are measured and commanded at their own
    /// offsets ([`delays`]); `None`: every UAV at `kT`.
    pub delays: Option<UavDelays>,
}

/// The four faces of the separation square, in p's view: `s·(r_p − r_q)_axis ≥ …`.
const FACES: [(usize, f64); 4] = [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)];

impl UavTeamDesign {
    /// Designs the team with every UAV measured and commanded at `kT` (no delays); errors
    /// unless `L′ ≥ L` plus the dip between samples.
    pub fn new(spec: &UavTeamSpec) -> Result<Self> {
        Self::build(spec, None)
    }

    /// The team with delays (Algorithm 4.2, [`delays`]): UAV p measured at `t_p` and
    /// commanded from `t̄_p` of each step.
    pub fn with_timing(spec: &UavTeamSpec, timing: &UavTiming) -> Result<Self> {
        Self::build(spec, Some(timing))
    }

    fn build(spec: &UavTeamSpec, timing: Option<&UavTiming>) -> Result<Self> {
        let np = spec.starts.len();
        if np == 0 || spec.goals.len() != np {
            return Err(MpcError::Design(format!(
                "a UAV team needs one start and one goal per UAV ({np} starts, {} goals)",
                spec.goals.len()
            )));
        }
        for (name, v) in [
            ("disturbance", spec.disturbance),
            ("goal tolerance", spec.goal_tolerance),
            ("separation L", spec.separation),
            ("plan separation L′", spec.plan_separation),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(MpcError::OutOfRange {
                    what: format!("UAV team {name}"),
                    requirement: "finite and >= 0",
                    value: v,
                });
            }
        }
        if spec.plan_separation < spec.separation {
            return Err(MpcError::Design(format!(
                "the plan separation L′ = {} must be at least the true separation L = {}",
                spec.plan_separation, spec.separation
            )));
        }
        let sys = spec.vehicle.system()?;
        let w = disturbance_set(spec, &sys)?;
        let mut delays = match timing {
            Some(t) => Some(UavDelays::new(
                &spec.vehicle,
                spec.disturbance,
                np,
                t,
                stated_error(spec)?.as_ref(),
            )?),
            None => None,
        };
        let mut vehicles = Vec::with_capacity(np);
        for (p, (x0, g)) in spec.starts.iter().zip(&spec.goals).enumerate() {
            if x0.len() != 4 {
                return Err(crate::error::dim_err(
                    format!("start of UAV {p}"),
                    4,
                    x0.len(),
                ));
            }
            vehicles.push(vehicle_design(spec, &sys, &w, delays.as_ref(), p, *g)?);
        }
        // a(j) for the four position directions (equal by symmetry; the largest is used)
        let margin = delays::accumulated_margin(
            &vehicles[0],
            &PointMass::position_map(),
            &DMatrix::zeros(2, 2),
            &w,
        )?;
        if let Some(dl) = delays.as_mut() {
            dl.set_margins(&vehicles)?;
        }
        let g = spec.vehicle.polygon();
        let ex = DVector::from_vec(vec![1.0, 0.0]);
        let axis = |limit: f64| -> Result<f64> {
            HPolytope::new(g.clone(), DVector::from_element(g.nrows(), limit))?.support(&ex)
        };
        let d = Self {
            spec: spec.clone(),
            vehicles,
            margin,
            axis_speed: axis(spec.vehicle.max_speed)?,
            axis_force: axis(spec.vehicle.max_force)?,
            delays,
        };
        if spec.plan_separation < spec.separation + d.interval_dip() {
            return Err(MpcError::Design(format!(
                "the plan separation L′ = {} must exceed L = {} by the dip between samples ⅛ a_rel T² = {:.4}",
                spec.plan_separation,
                spec.separation,
                d.interval_dip()
            )));
        }
        Ok(d)
    }

    /// The largest move of one UAV along an axis in one step (speed, force and
    /// disturbance at their limits): `V_ax T + ½ (F_ax + f̃) T²`.
    pub fn step_displacement(&self) -> f64 {
        let t = self.spec.vehicle.dt;
        self.axis_speed * t + 0.5 * (self.axis_force + self.spec.disturbance) * t * t
    }

    /// How far the separation of two UAVs along one axis can dip below the chord
    /// between two samples: `⅛ a_rel T²` with `a_rel = 2 (F_ax + f̃)`.
    pub fn interval_dip(&self) -> f64 {
        let t = self.spec.vehicle.dt;
        0.25 * (self.axis_force + self.spec.disturbance) * t * t
    }

    /// Bounds on `s·r(j)` (position along `axis`, sign `s`) over the plans from `x` that
    /// keep the speed and force limits up to step `j`: `r(j) = r + T v + Σ_{1≤i<j} T v(i)
    /// + ½T² Σ_{i<j} u(i)`. Valid for the avoidance rows, which bind only up to the arrival.
    fn axis_range(&self, x: &DVector<f64>, axis: usize, s: f64, j: usize) -> (f64, f64) {
        let t = self.spec.vehicle.dt;
        let mid = s * (x[axis] + t * x[axis + 2]);
        let spread = (j.saturating_sub(1)) as f64 * self.axis_speed * t
            + 0.5 * t * t * j as f64 * self.axis_force;
        (mid - spread, mid + spread)
    }

    /// Moves UAV `p`'s goal (Section 4.7.3): its design is rebuilt for the new goal box;
    /// the other UAVs' designs do not depend on it.
    pub fn change_goal(&mut self, p: usize, goal: [f64; 2]) -> Result<()> {
        if p >= self.vehicles.len() || !(goal[0].is_finite() && goal[1].is_finite()) {
            return Err(MpcError::Design(format!(
                "goal change: needs a UAV below {} and a finite goal, got UAV {p} and {goal:?}",
                self.vehicles.len()
            )));
        }
        let sys = self.spec.vehicle.system()?;
        let w = disturbance_set(&self.spec, &sys)?;
        self.vehicles[p] = vehicle_design(&self.spec, &sys, &w, self.delays.as_ref(), p, goal)?;
        self.spec.goals[p] = goal;
        // the margins depend on the policy and W_p only, not on the goal
        Ok(())
    }

    /// Applies the goal changes due at step `k`; returns the UAVs whose goal moved
    /// (their previous plans head elsewhere, so they have no candidate this step).
    pub fn apply_goal_changes(&mut self, k: usize, changes: &[GoalChange]) -> Result<Vec<usize>> {
        let mut moved = Vec::new();
        let np = self.vehicles.len();
        for gc in changes.iter().filter(|g| g.step == k && g.uav < np) {
            self.change_goal(gc.uav, gc.goal)?;
            moved.push(gc.uav);
        }
        Ok(moved)
    }

    /// The UAVs still flying at states `xs`: not yet in their goal boxes (in index order).
    /// `arrived_at[p]` is set to `k` for those that arrive now; arrived UAVs stay out.
    pub fn still_flying(
        &self,
        k: usize,
        xs: &[DVector<f64>],
        arrived_at: &mut [Option<usize>],
    ) -> Vec<usize> {
        for (p, x) in xs.iter().enumerate() {
            if arrived_at[p].is_none() && self.arrived(p, x) {
                arrived_at[p] = Some(k);
            }
        }
        (0..xs.len()).filter(|&p| arrived_at[p].is_none()).collect()
    }

    /// The true disturbance force's set, the box `‖f̃‖∞ ≤` disturbance.
    pub fn disturbance_set(&self) -> ConvexSet {
        ConvexSet::symmetric_box(DVector::from_element(2, self.spec.disturbance))
    }

    /// The true disturbance force sampler (of [`Self::disturbance_set`]) by `mode`.
    pub fn disturbance_sampler(&self, mode: SampleMode) -> Result<SetSampler> {
        SetSampler::new(&self.disturbance_set(), mode)
    }

    /// `a_p(j)`: the tightening of UAV p's position rows at plan step j (at the common
    /// instants with delays).
    fn a(&self, p: usize, j: usize) -> f64 {
        let m = match &self.delays {
            Some(d) => &d.margins[p],
            None => &self.margin,
        };
        m[j.min(m.len() - 1)]
    }

    /// `ε_p`: how far p's true position at a common instant can be from its plan's
    /// (0 without delays: the plans start from the true states).
    fn position_error(&self, p: usize) -> f64 {
        self.delays.as_ref().map_or(0.0, |d| d.position_error[p])
    }

    /// `Δ_p`: from p's sample instants to the common instants (0 without delays).
    pub fn shift(&self, p: usize) -> f64 {
        self.delays.as_ref().map_or(0.0, |d| d.shift[p])
    }

    /// How far the position at a common instant can be from the sample's along an axis:
    /// `Δ V_ax + ½ Δ² F_ax`.
    fn shift_reach(&self, p: usize) -> f64 {
        let delta = self.shift(p);
        delta * self.axis_speed + 0.5 * delta * delta * self.axis_force
    }

    /// The state p plans from: its measurement `z` propagated to its application
    /// instant with the control in force `u` (4.14); `z` itself without delays.
    pub fn estimate(&self, p: usize, z: &DVector<f64>, u: &DVector<f64>) -> DVector<f64> {
        match &self.delays {
            Some(d) => d.estimate(p, z, u),
            None => z.clone(),
        }
    }

    /// The tube of UAV `p`'s plans from `x` arriving at step `t + 1` ([`ArrivalTube`]).
    fn arrival_tube(&self, p: usize, x: &DVector<f64>, t: usize) -> Option<ArrivalTube> {
        // the goal box rows of `vehicle_design`: x ≤, −x ≤, y ≤, −y ≤
        let off = &self.vehicles[p].target_offsets[t + 1];
        let normals = self.spec.vehicle.polygon();
        ArrivalTube::new(
            &TubeData {
                normals: &normals,
                dt: self.spec.vehicle.dt,
                max_speed: self.spec.vehicle.max_speed,
                max_force: self.spec.vehicle.max_force,
                goal: [(-off[1], off[0]), (-off[3], off[2])],
            },
            x,
            t,
        )
    }

    /// True when UAV `p` at `x` is in its goal box (it has arrived), to
    /// [`crate::simulate::VIOLATION_TOL`], the tolerance every true constraint is
    /// refereed with. Plans meet the goal box only to the MILP's feasibility (HiGHS's
    /// primal tolerance is 1e-7), and a candidate carries that on: a UAV whose plan
    /// arrived sat 2e-7 outside the box, so a tighter test kept it flying with no
    /// candidate left.
    pub fn arrived(&self, p: usize, x: &DVector<f64>) -> bool {
        self.vehicles[p]
            .spec
            .target
            .contains(x, crate::simulate::VIOLATION_TOL)
    }

    /// True when UAV `p`'s true state `x` is in its goal box `‖r − g‖∞ ≤ ε` (to
    /// [`crate::simulate::VIOLATION_TOL`]): the referee's test. [`UavTeamDesign::arrived`]
    /// tests the design's target, which with delays is the goal box tightened by `E_p`.
    pub fn in_goal_box(&self, p: usize, x: &DVector<f64>) -> bool {
        let g = self.spec.goals[p];
        let e = self.spec.goal_tolerance + crate::simulate::VIOLATION_TOL;
        (x[0] - g[0]).abs() <= e && (x[1] - g[1]).abs() <= e
    }
}

/// `W = B·{‖f̃‖∞ ≤ disturbance}`: the disturbance force enters like the control; or the
/// stated prediction-error box ([`UavTeamSpec::prediction_error`]).
fn disturbance_set(spec: &UavTeamSpec, sys: &crate::system::LinearSystem) -> Result<ConvexSet> {
    if let Some(w) = stated_error(spec)? {
        return Ok(w);
    }
    ConvexSet::image(
        sys.b.clone(),
        ConvexSet::symmetric_box(DVector::from_element(2, spec.disturbance)),
    )
}

/// The stated prediction-error box `{|w_r| ≤ e_r, |w_v| ≤ e_v}` per axis, if any.
fn stated_error(spec: &UavTeamSpec) -> Result<Option<ConvexSet>> {
    let Some([er, ev]) = spec.prediction_error else {
        return Ok(None);
    };
    for (what, v) in [("position", er), ("velocity", ev)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(MpcError::OutOfRange {
                what: format!("UAV team prediction error ({what})"),
                requirement: "finite and >= 0",
                value: v,
            });
        }
    }
    Ok(Some(ConvexSet::symmetric_box(DVector::from_vec(vec![
        er, er, ev, ev,
    ]))))
}

/// UAV `p`'s variable-horizon design: the goal box `‖r − g‖∞ ≤ ε` as its target. With
/// delays the disturbance is p's prediction error `W_p` and the polygons and the goal
/// box hold for the true state: tightened by `(−C)E_p` and `(−I)E_p` ([`delays`]).
fn vehicle_design(
    spec: &UavTeamSpec,
    sys: &crate::system::LinearSystem,
    w: &ConvexSet,
    delays: Option<&UavDelays>,
    p: usize,
    g: [f64; 2],
) -> Result<VhDesign> {
    let e = spec.goal_tolerance;
    let target = HPolytope::new(
        DMatrix::from_row_slice(
            4,
            4,
            &[
                1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0,
            ],
        ),
        DVector::from_vec(vec![g[0] + e, e - g[0], g[1] + e, e - g[1]]),
    )?;
    let mut constraints = spec.vehicle.constraints()?;
    let (mut target, mut w) = (target, w.clone());
    if let Some(d) = delays {
        let err = &d.estimate_error[p];
        let outputs = ConvexSet::image(-&sys.c, err.clone())?;
        constraints = constraints.pontryagin_difference(&outputs)?;
        target = target
            .pontryagin_difference(&ConvexSet::image(-DMatrix::identity(4, 4), err.clone())?)?;
        w = d.prediction_error[p].clone();
    }
    VhDesign::new(&VhSpec {
        system: sys.clone(),
        disturbance: w,
        constraints,
        target,
        horizon: spec.horizon,
        policy: spec.policy.clone(),
        gamma: 0.0,
        obstacles: None,
        robust: true,
    })
    .map_err(|e| MpcError::Design(format!("UAV {p}: {e}")))
}

/// Centralized or decentralized.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum UavMethod {
    /// CMPC: all UAVs in one MILP, solved every step.
    Centralized,
    /// DMPC, Algorithm 4.1: each UAV solves only its own MILP, in order.
    Decentralized,
}

/// A goal change during the flight (Section 4.7.3).
#[derive(Debug, Clone, PartialEq)]
pub struct GoalChange {
    /// The step k before whose plans the goal moves.
    pub step: usize,
    /// The UAV whose goal moves (0-based; changes for a UAV not in the team are ignored).
    pub uav: usize,
    /// The new goal position `g = (x, y)`.
    pub goal: [f64; 2],
}

impl UavTeamSpec {
    /// The model of `deploy/scenarios/uav-team.toml` (unstated in the thesis, chosen to
    /// match its figures): T = 1, V = 0.7, F = 0.35, 8-sided polygons, disturbance 0.035
    /// per axis, goal tolerance 0.3, L = 0.5, horizon 22; with these starts, goals and
    /// plan separation L′.
    pub fn thesis_model(
        starts: Vec<DVector<f64>>,
        goals: Vec<[f64; 2]>,
        plan_separation: f64,
    ) -> Self {
        Self {
            vehicle: PointMass {
                dt: 1.0,
                max_speed: 0.7,
                max_force: 0.35,
                sides: 8,
            },
            disturbance: 0.035,
            starts,
            goals,
            goal_tolerance: 0.3,
            separation: 0.5,
            plan_separation,
            horizon: 22,
            policy: PolicySpec::Nilpotent,
            prediction_error: None,
        }
    }
}

/// Section 4.7's instances: `count` UAVs start evenly spaced on (−5, 5)–(−5, −5)
/// heading +x at `speed`, goals uniformly random on (5, 5)–(5, −5) (seeded).
pub fn thesis_instance(count: usize, speed: f64, seed: u64) -> (Vec<DVector<f64>>, Vec<[f64; 2]>) {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let starts = (0..count)
        .map(|i| {
            let y = if count == 1 {
                0.0
            } else {
                5.0 - 10.0 * i as f64 / (count - 1) as f64
            };
            DVector::from_vec(vec![-5.0, y, speed, 0.0])
        })
        .collect();
    let goals = (0..count)
        .map(|_| [5.0, rng.gen_range(-5.0..=5.0)])
        .collect();
    (starts, goals)
}

/// Random starts in a box, for Section 6.3's experiments (the operator places the rovers
/// by hand): uniform in `region = [x_min, x_max, y_min, y_max]`, every pair at least
/// `gap` apart (Euclidean) and every start at least `gap` from every goal; each vehicle's
/// start velocity points at its own goal with `speed` (the "known alignment" of
/// Algorithm 6.2 step 1). Errors when 10⁴ draws find no such placement.
pub fn random_starts(
    goals: &[[f64; 2]],
    region: [f64; 4],
    speed: f64,
    gap: f64,
    seed: u64,
) -> Result<Vec<DVector<f64>>> {
    use rand::{Rng, SeedableRng};
    let [x0, x1, y0, y1] = region;
    if !(region.iter().all(|v| v.is_finite()) && x0 < x1 && y0 < y1) {
        return Err(MpcError::Design(format!(
            "a start region needs x_min < x_max and y_min < y_max, got {region:?}"
        )));
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let far = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]) >= gap;
    let mut placed: Vec<[f64; 2]> = Vec::with_capacity(goals.len());
    let mut draws = 0;
    while placed.len() < goals.len() {
        draws += 1;
        if draws > 10_000 {
            return Err(MpcError::Design(format!(
                "no placement of {} starts {gap} m apart (and from the goals) in {region:?}",
                goals.len()
            )));
        }
        let r = [rng.gen_range(x0..=x1), rng.gen_range(y0..=y1)];
        if placed.iter().chain(goals).all(|&q| far(r, q)) {
            placed.push(r);
        }
    }
    Ok(placed
        .iter()
        .zip(goals)
        .map(|(r, g)| {
            let (dx, dy) = (g[0] - r[0], g[1] - r[1]);
            let d = dx.hypot(dy).max(f64::MIN_POSITIVE);
            DVector::from_vec(vec![r[0], r[1], speed * dx / d, speed * dy / d])
        })
        .collect())
}
