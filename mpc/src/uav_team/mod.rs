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
use crate::milp::{solve_milp_from, Milp, MilpSettings, MilpStatus, POINT_TOL};
use crate::policy::PolicySpec;
use crate::sets::{ConvexSet, HPolytope, SampleMode, SetSampler};
use crate::tightening::OutputConstraints;
use crate::uav::PointMass;
use crate::variable_horizon::{
    add_vehicle, big_m, bound_arrival, candidate_into, plan_of, Layout, VhDesign, VhPlan, VhSpec,
};
use nalgebra::{DMatrix, DVector};
use tube::{ArrivalTube, TubeData};

pub mod delays;
mod tube;

pub use delays::{UavDelays, UavTiming};

/// A team of UAVs (Section 4.6.1).
#[derive(Debug, Clone, PartialEq)]
pub struct UavTeamSpec {
    pub vehicle: PointMass,
    /// `‖f̃‖∞`: the disturbance force bound per axis.
    pub disturbance: f64,
    /// Start states `(r, v)`, one per UAV.
    pub starts: Vec<DVector<f64>>,
    pub goals: Vec<[f64; 2]>,
    /// `ε`: a UAV has arrived when `‖r − g‖∞ ≤ ε`.
    pub goal_tolerance: f64,
    /// `L`: the true separation every pair must keep.
    pub separation: f64,
    /// `L′ ≥ L`: the separation the plans keep at the samples.
    pub plan_separation: f64,
    /// `N`: the longest arrival a plan considers.
    pub horizon: usize,
}

/// The offline part: one variable-horizon design per UAV and the position margins.
#[derive(Debug, Clone, PartialEq)]
pub struct UavTeamDesign {
    pub spec: UavTeamSpec,
    pub vehicles: Vec<VhDesign>,
    /// `a(j)`, `j = 0..N+1`.
    pub margin: Vec<f64>,
    /// The largest velocity and force along an axis the polygons allow.
    pub axis_speed: f64,
    pub axis_force: f64,
    /// Algorithm 4.2's data when the UAVs are measured and commanded at their own
    /// offsets ([`delays`]); `None`: every UAV at `kT`.
    pub delays: Option<UavDelays>,
}

/// The four faces of the separation square, in p's view: `s·(r_p − r_q)_axis ≥ …`.
const FACES: [(usize, f64); 4] = [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)];

impl UavTeamDesign {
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
                return Err(MpcError::Design(format!(
                    "UAV team {name} must be finite and >= 0, got {v}"
                )));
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
            Some(t) => Some(UavDelays::new(&spec.vehicle, spec.disturbance, np, t)?),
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

    /// The true disturbance force sampler (a box `‖f̃‖∞ ≤` disturbance) by `mode`.
    pub fn disturbance_sampler(&self, mode: SampleMode) -> Result<SetSampler> {
        SetSampler::new(
            &ConvexSet::symmetric_box(DVector::from_element(2, self.spec.disturbance)),
            mode,
        )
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

    /// True when UAV `p` at `x` is in its goal box (it has arrived).
    pub fn arrived(&self, p: usize, x: &DVector<f64>) -> bool {
        self.vehicles[p].spec.target.contains(x, 1e-9)
    }
}

/// `W = B·{‖f̃‖∞ ≤ disturbance}`: the disturbance force enters like the control.
fn disturbance_set(spec: &UavTeamSpec, sys: &crate::system::LinearSystem) -> Result<ConvexSet> {
    ConvexSet::image(
        sys.b.clone(),
        ConvexSet::symmetric_box(DVector::from_element(2, spec.disturbance)),
    )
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
        policy: PolicySpec::Nilpotent,
        gamma: 0.0,
        obstacles: None,
        robust: true,
    })
    .map_err(|e| MpcError::Design(format!("UAV {p}: {e}")))
}

/// Another UAV's plan with its index.
pub type Indexed<'a> = (usize, &'a VhPlan);

/// Another UAV's plan as data: its positions `r(0..=N)` and its arrival step.
#[derive(Debug, Clone, PartialEq)]
pub struct Intent {
    pub positions: Vec<[f64; 2]>,
    pub arrival: usize,
}

impl Intent {
    /// The plan as made (a UAV before p in this step's order); positions `0..=N+1`,
    /// at the common instants `Δ` after the plan's samples ([`delays`]).
    pub fn current(plan: &VhPlan, delta: f64) -> Self {
        Self {
            positions: common_positions(plan, 0, delta),
            arrival: plan.arrival,
        }
    }

    /// The previous plan shifted by one step (a UAV after p), arrival one sooner.
    pub fn shifted(plan: &VhPlan, delta: f64) -> Self {
        Self {
            positions: common_positions(plan, 1, delta),
            arrival: plan.arrival.saturating_sub(1),
        }
    }
}

/// A plan's positions from step `skip` on, at `Δ` after its samples:
/// `r(j) + Δ v(j) + ½ Δ² u(j)` (the force of step j acts over the shift; past the last
/// input none). `Δ = 0`: the sampled positions.
fn common_positions(plan: &VhPlan, skip: usize, delta: f64) -> Vec<[f64; 2]> {
    let h = 0.5 * delta * delta;
    plan.x
        .iter()
        .enumerate()
        .skip(skip)
        .map(|(j, x)| {
            if delta == 0.0 {
                return [x[0], x[1]];
            }
            let u = plan.u.get(j);
            let at = |ax: usize| x[ax] + delta * x[2 + ax] + u.map_or(0.0, |u| h * u[ax]);
            [at(0), at(1)]
        })
        .collect()
}

/// The columns and coefficients of `s·r̃_axis(j)`, the position at the common instant
/// `Δ` after sample `j` of a vehicle at `lay`: `s (r(j) + Δ v(j) + ½ Δ² u(j))`.
fn common_terms(lay: &Layout, j: usize, ax: usize, s: f64, delta: f64) -> Vec<(usize, f64)> {
    let mut t = vec![(lay.x(j, ax), s)];
    if delta != 0.0 {
        t.push((lay.x(j, 2 + ax), s * delta));
        if j <= lay.n {
            t.push((lay.u(j, ax), s * 0.5 * delta * delta));
        }
    }
    t
}

/// Pair rows of one MILP: vehicle `p` (columns at `lp`) against `q` (free columns at
/// `lq`, or fixed `data`), with margins `margin(j)`.
struct Pair<'a> {
    team: &'a UavTeamDesign,
    /// Vehicle p: its index, columns, design and state.
    p: usize,
    lp: &'a Layout,
    dp: &'a VhDesign,
    xp: &'a DVector<f64>,
    other: Other<'a>,
}

enum Other<'a> {
    Free {
        q: usize,
        lq: &'a Layout,
        dq: &'a VhDesign,
        xq: &'a DVector<f64>,
    },
    /// The other's positions, already at the common instants.
    Fixed(&'a Intent),
}

fn e_axis(axis: usize, s: f64) -> DVector<f64> {
    let mut e = DVector::zeros(4);
    e[axis] = s;
    e
}

/// The four (binary column, row) of one pair step.
type FaceGroup = [(usize, usize); 4];

/// The pair rows of one MILP: the face groups, and the continuous "shared face"
/// columns `o_f(j) ≤ c_f(j), c_f(j+1)` (with the two binaries) for the candidate.
#[derive(Default)]
struct PairRows {
    groups: Vec<FaceGroup>,
    shared: Vec<(usize, usize, usize)>,
    /// With delays: `(n_f, c_f(1), row)`: the binary "face f of step 1 holds at step 0",
    /// its face binary and its row.
    now: Vec<(usize, usize, usize)>,
}

impl PairRows {
    fn extend(&mut self, other: PairRows) {
        self.groups.extend(other.groups);
        self.shared.extend(other.shared);
        self.now.extend(other.now);
    }
}

/// Adds the avoidance rows of a pair for steps `1..=N` with `margin(j)`.
///
/// Between samples: the plans keep one face of the separation square at consecutive
/// steps (`Σ_f o_f(j) ≥ 1`, `o_f(j) ≤ c_f(j), c_f(j+1)`), and the face of step 1 must
/// already hold at step 0 for the current positions, by `margin(0)` (for a later UAV
/// `a_q(1)`: its shifted plan is where it was to be, up to `a_q(1)` from where its
/// next plan puts it; with delays also `ε_p + ε_q`). Along one
/// face the separation between samples dips below the chord by at most
/// `⅛ a_rel T²` ([`UavTeamDesign::interval_dip`]), which `L′ − L` covers. A step is
/// left out only when some face holds for every reachable plan with room
/// `D` = the largest relative move in a step to spare: then both neighbouring
/// intervals are safe whatever the other endpoint does (1-Lipschitz ∞-norm).
fn add_pair(
    m: &mut Milp,
    pair: &Pair,
    sep: f64,
    margin: &dyn Fn(usize) -> f64,
    tube: Option<&ArrivalTube>,
) -> PairRows {
    let n = pair.dp.spec.horizon;
    let d = pair.team;
    let spare = 2.0 * d.step_displacement();
    // with delays, the rows are on the positions at the common instants, up to
    // `shift_reach` from the samples the reachable sets and the tube bound
    let (shift_p, reach_p) = (d.shift(pair.p), d.shift_reach(pair.p));
    let (shift_q, reach_q) = match &pair.other {
        Other::Free { q, .. } => (d.shift(*q), d.shift_reach(*q)),
        Other::Fixed(_) => (0.0, 0.0),
    };
    let widen = reach_p + reach_q;
    let mut out = PairRows::default();
    let mut prev: Option<FaceGroup> = None;
    let last_j = match &pair.other {
        Other::Fixed(i) => (i.arrival + 1).min(i.positions.len().saturating_sub(1)),
        Other::Free { .. } => n + 1,
    };
    for j in 1..=(n + 1).min(last_j) {
        let need = sep + margin(j);
        // with the arrival fixed, the rows bind only up to it and only over the tube
        let in_tube = |ax: usize, s: f64| tube.map(|t| t.signed_range(j, ax, s));
        if in_tube(0, 1.0) == Some(None) {
            break;
        }
        // min over the reachable sets of s·(r_p − r_q) for each face
        let lows: Vec<f64> = FACES
            .iter()
            .map(|&(ax, s)| {
                let e = e_axis(ax, s);
                let mut low_p = -pair.dp.reach_max(pair.xp, &(-&e), None, j);
                if let Some(Some((lo, _))) = in_tube(ax, s) {
                    low_p = low_p.max(lo);
                }
                let high_q = match &pair.other {
                    Other::Free { dq, xq, .. } => dq.reach_max(xq, &e, None, j),
                    Other::Fixed(i) => s * i.positions[j][ax],
                };
                low_p - high_q - widen
            })
            .collect();
        // the same with the speed limits (valid up to the arrival, where the rows bind)
        let speed_low = |ax: usize, s: f64| {
            let low_p = d.axis_range(pair.xp, ax, s, j).0;
            let high_q = match &pair.other {
                Other::Free { xq, .. } => d.axis_range(xq, ax, s, j).1,
                Other::Fixed(i) => s * i.positions[j][ax],
            };
            low_p - high_q - widen
        };
        let far = FACES
            .iter()
            .enumerate()
            .any(|(f, &(ax, s))| lows[f].max(speed_low(ax, s)) >= need + spare);
        // over the tube: a face that holds at j and at both neighbours keeps both
        // intervals next to j on that face, whatever the neighbours' binaries choose
        let clear = match (tube, &pair.other) {
            (Some(tube), Other::Fixed(i)) => FACES.iter().any(|&(ax, s)| {
                (j - 1..=j + 1).all(|k| {
                    if k == 0 {
                        return now_low(pair, ax, s) - s * i.positions[0][ax] >= sep + margin(0);
                    }
                    match tube.signed_range(k, ax, s) {
                        Some((lo, _)) if k <= last_j => {
                            lo - reach_p - s * i.positions[k][ax] >= sep + margin(k)
                        }
                        _ => true, // one of the two has left by step k
                    }
                })
            }),
            _ => false,
        };
        if far || clear {
            prev = None;
            continue; // no reachable plan comes near: no binaries needed
        }
        let mut group = [(0, 0); 4];
        let mut pick = Vec::with_capacity(4);
        for (f, &(ax, s)) in FACES.iter().enumerate() {
            let big = big_m(-lows[f], -need);
            let c = m.binary(0.0);
            pick.push((c, 1.0));
            // a face no position of the tube meets is ruled out
            if let (Some(Some((_, hi))), Other::Fixed(i)) = (in_tube(ax, s), &pair.other) {
                if hi + reach_p - s * i.positions[j][ax] < need {
                    m.set_upper(c, 0.0);
                }
            }
            // s·(r_p − r_q) ≥ need − M(1 − c) − M·(arrived before j)
            // (the rows hold through the arrival step N + 1, so that the last
            // interval before a UAV leaves is protected too)
            let mut t = common_terms(pair.lp, j, ax, s, shift_p);
            t.push((c, -big));
            t.extend((0..j.saturating_sub(1)).map(|k| (pair.lp.b(k), big)));
            let mut rhs = need - big;
            match &pair.other {
                Other::Free { lq, .. } => {
                    t.extend(common_terms(lq, j, ax, -s, shift_q));
                    t.extend((0..j.saturating_sub(1)).map(|k| (lq.b(k), big)));
                }
                Other::Fixed(i) => rhs += s * i.positions[j][ax],
            }
            group[f] = (c, m.num_rows());
            m.ge(&t, rhs);
        }
        m.ge(&pick, 1.0);
        if j == 1 {
            out.now
                .extend(face_holds_now(m, pair, &group, sep + margin(0)));
        }
        if let Some(pg) = prev {
            let mut any = Vec::with_capacity(4);
            for f in 0..4 {
                let o = m.var(0.0, 0.0, 1.0);
                m.le(&[(o, 1.0), (pg[f].0, -1.0)], 0.0);
                m.le(&[(o, 1.0), (group[f].0, -1.0)], 0.0);
                any.push((o, 1.0));
                out.shared.push((o, pg[f].0, group[f].0));
            }
            m.ge(&any, 1.0);
        }
        prev = Some(group);
        out.groups.push(group);
    }
    out
}

/// The least `s·r̃_p(0)` along `ax`: p's position at the common instant of step 0,
/// `r + Δ v + ½ Δ² u(0)`, for any force within the limits (the position itself
/// without delays).
fn now_low(pair: &Pair, ax: usize, s: f64) -> f64 {
    let delta = pair.team.shift(pair.p);
    if delta == 0.0 {
        return s * pair.xp[ax];
    }
    s * (pair.xp[ax] + delta * pair.xp[2 + ax]) - 0.5 * delta * delta * pair.team.axis_force
}

/// A face picked at step 1 must hold already at step 0, by `need`. Without delays the
/// positions at step 0 are data: one of the faces that hold must be picked. With delays
/// the common instant of step 0 comes after p's control applies, so its position
/// depends on `u(0)`: a binary `n_f ≤ c_f(1)` per face implies the face's row at step 0,
/// and one must be set.
fn face_holds_now(
    m: &mut Milp,
    pair: &Pair,
    group: &FaceGroup,
    need: f64,
) -> Vec<(usize, usize, usize)> {
    let d = pair.team;
    let shift_p = d.shift(pair.p);
    let shift_q = match &pair.other {
        Other::Free { q, .. } => d.shift(*q),
        Other::Fixed(_) => 0.0,
    };
    let other_now = |ax: usize| match &pair.other {
        Other::Free { xq, .. } => xq[ax],
        Other::Fixed(i) => i.positions[0][ax],
    };
    if shift_p == 0.0 && shift_q == 0.0 {
        let now: Vec<(usize, f64)> = FACES
            .iter()
            .enumerate()
            .filter(|&(_, &(ax, s))| s * (pair.xp[ax] - other_now(ax)) >= need - 1e-9)
            .map(|(f, _)| (group[f].0, 1.0))
            .collect();
        m.ge(&now, 1.0);
        return Vec::new();
    }
    let mut rows = Vec::with_capacity(4);
    for (f, &(ax, s)) in FACES.iter().enumerate() {
        // s·(r̃_p(0) − r̃_q(0)) ≥ need − M(1 − c_f(1)), M from the force limits
        let mut low = now_low(pair, ax, s);
        let mut t = common_terms(pair.lp, 0, ax, s, shift_p);
        let mut rhs = need;
        match &pair.other {
            Other::Free { lq, xq, .. } => {
                let force = 0.5 * shift_q * shift_q * d.axis_force;
                low -= s * (xq[ax] + shift_q * xq[2 + ax]) + force;
                t.extend(common_terms(lq, 0, ax, -s, shift_q));
            }
            Other::Fixed(i) => {
                low -= s * i.positions[0][ax];
                rhs += s * i.positions[0][ax];
            }
        }
        let big = big_m(-low, -need);
        let n = m.binary(0.0);
        m.le(&[(n, 1.0), (group[f].0, -1.0)], 0.0);
        t.push((n, -big));
        rows.push((n, group[f].0, m.num_rows()));
        m.ge(&t, rhs - big);
    }
    let any: Vec<(usize, f64)> = rows.iter().map(|&(n, ..)| (n, 1.0)).collect();
    m.ge(&any, 1.0);
    rows
}

/// Sets the face binaries of the pair rows in a candidate point: every face whose row
/// the candidate positions meet (the proof says the shifted plan's faces do, shared
/// between consecutive steps), and the shared-face columns accordingly.
fn faces_of_candidate(m: &Milp, pt: &mut [f64], rows: &PairRows) {
    for g in &rows.groups {
        for &(c, r) in g {
            pt[c] = 1.0;
            if m.row_violation(r, pt) > 1e-9 {
                pt[c] = 0.0;
            }
        }
    }
    for &(n, c, r) in &rows.now {
        pt[n] = pt[c];
        if pt[n] > 0.5 && m.row_violation(r, pt) > 1e-9 {
            pt[n] = 0.0;
        }
    }
    for &(o, a, b) in &rows.shared {
        pt[o] = pt[a].min(pt[b]);
    }
}

/// One solve's result for a set of UAVs.
#[derive(Debug, Clone, PartialEq)]
pub struct TeamSolve {
    pub plans: Vec<VhPlan>,
    pub fallback: bool,
    pub solve_time: f64,
    pub binaries: usize,
}

/// The centralized problem (CMPC) over the UAVs `active` (indices into the team) from
/// states `xs` (all UAVs), warm-started from `previous` (plans and states of step k−1).
pub fn solve_centralized(
    d: &UavTeamDesign,
    active: &[usize],
    xs: &[DVector<f64>],
    previous: Option<(&[VhPlan], &[DVector<f64>])>,
    settings: &MilpSettings,
) -> Result<TeamSolve> {
    let mut m = Milp::new();
    let mut lays = Vec::with_capacity(active.len());
    for &p in active {
        lays.push(add_vehicle(&mut m, &d.vehicles[p], &xs[p])?);
    }
    let mut groups = PairRows::default();
    for a in 0..active.len() {
        for b in (a + 1)..active.len() {
            let (p, q) = (active[a], active[b]);
            let pair = Pair {
                team: d,
                p,
                lp: &lays[a],
                dp: &d.vehicles[p],
                xp: &xs[p],
                other: Other::Free {
                    q,
                    lq: &lays[b],
                    dq: &d.vehicles[q],
                    xq: &xs[q],
                },
            };
            let errors = d.position_error(p) + d.position_error(q);
            let r = add_pair(
                &mut m,
                &pair,
                d.spec.plan_separation,
                &|j| d.a(p, j) + d.a(q, j) + errors,
                None,
            );
            groups.extend(r);
        }
    }
    let start = previous.and_then(|(plans, xprev)| {
        let mut pt = vec![0.0; m.num_vars()];
        for (a, &p) in active.iter().enumerate() {
            if !candidate_into(
                &d.vehicles[p],
                &lays[a],
                &plans[p],
                &xprev[p],
                &xs[p],
                &mut pt,
            ) {
                return None;
            }
        }
        faces_of_candidate(&m, &mut pt, &groups);
        Some(pt)
    });
    finish(
        d,
        &m,
        &lays,
        active,
        start,
        settings,
        "centralized UAV problem",
    )
}

/// UAV `p`'s subproblem MILP: its own columns and rows, and the pair rows against the
/// fixed intents of the others (`before`: current plans; `after`: previous plans,
/// shifted). With `arrival = (t, tube)` the arrival is fixed at `t` and the pair rows
/// use the tube of that arrival ([`ArrivalTube`]).
struct Subproblem {
    m: Milp,
    lay: Layout,
    rows: PairRows,
}

fn subproblem_milp(
    d: &UavTeamDesign,
    p: usize,
    x: &DVector<f64>,
    before: &[Indexed],
    after: &[Indexed],
    arrival: Option<(usize, &ArrivalTube)>,
) -> Result<Subproblem> {
    let mut m = Milp::new();
    let lay = add_vehicle(&mut m, &d.vehicles[p], x)?;
    if let Some((t, tube)) = arrival {
        for j in 0..=lay.n {
            m.fix(lay.b(j), if j == t { 1.0 } else { 0.0 });
        }
        // bounds the rows imply, stated for presolve: positions in the tube, and up to
        // the arrival the velocity in the speed polygon (|v_axis| ≤ V_ax)
        for j in 1..=t + 1 {
            for ax in 0..2 {
                if let Some((lo, hi)) = tube.signed_range(j, ax, 1.0) {
                    m.tighten(lay.x(j, ax), lo, hi);
                }
                if j <= t {
                    m.tighten(lay.x(j, 2 + ax), -d.axis_speed, d.axis_speed);
                }
            }
        }
    }
    let mut rows = PairRows::default();
    let intents: Vec<(usize, Intent, bool)> = before
        .iter()
        .map(|&(q, plan)| (q, Intent::current(plan, d.shift(q)), true))
        .chain(
            after
                .iter()
                .map(|&(q, plan)| (q, Intent::shifted(plan, d.shift(q)), false)),
        )
        .collect();
    for (q, intent, earlier) in &intents {
        let pair = Pair {
            team: d,
            p,
            lp: &lay,
            dp: &d.vehicles[p],
            xp: x,
            other: Other::Fixed(intent),
        };
        let (q, earlier) = (*q, *earlier);
        let errors = d.position_error(p) + d.position_error(q);
        let r = add_pair(
            &mut m,
            &pair,
            d.spec.plan_separation,
            &|j| {
                let theirs = if earlier { d.a(q, j) } else { d.a(q, j + 1) };
                d.a(p, j) + theirs + errors
            },
            arrival.map(|(_, tube)| tube),
        );
        rows.extend(r);
    }
    Ok(Subproblem { m, lay, rows })
}

impl Subproblem {
    /// The candidate (2.52) of `plan` (made from `x_prev`) as a point of this MILP.
    fn candidate(
        &self,
        d: &VhDesign,
        plan: &VhPlan,
        x_prev: &DVector<f64>,
        x: &DVector<f64>,
    ) -> Option<Vec<f64>> {
        let mut pt = vec![0.0; self.m.num_vars()];
        candidate_into(d, &self.lay, plan, x_prev, x, &mut pt).then(|| {
            faces_of_candidate(&self.m, &mut pt, &self.rows);
            pt
        })
    }
}

/// UAV `p`'s decentralized subproblem (step 5 of Algorithm 4.1): `before` are the
/// current plans of the UAVs planning earlier this step, `after` the previous plans of
/// those planning later (shifted here).
#[allow(clippy::too_many_arguments)]
pub fn solve_subproblem(
    d: &UavTeamDesign,
    p: usize,
    x: &DVector<f64>,
    before: &[Indexed],
    after: &[Indexed],
    previous: Option<(&VhPlan, &DVector<f64>)>,
    settings: &MilpSettings,
) -> Result<TeamSolve> {
    let mut sub = subproblem_milp(d, p, x, before, after, None)?;
    let start = previous.and_then(|(plan, xprev)| sub.candidate(&d.vehicles[p], plan, xprev, x));
    if let Some(pt) = &start {
        let cost = sub.m.objective(pt);
        bound_arrival(&mut sub.m, &sub.lay, cost);
    }
    if d.vehicles[p].spec.gamma == 0.0 {
        return ascend(d, p, x, (before, after), &sub, start, settings);
    }
    finish(
        d,
        &sub.m,
        &[sub.lay],
        &[p],
        start,
        settings,
        "UAV subproblem",
    )
}

/// Minimum time by ascent (the cost is the arrival step alone, γ = 0): for arrivals
/// `t` from the earliest the reachable set allows up to one before the candidate's,
/// ask whether a plan arrives at `t`. First for the UAV alone, by its tube
/// ([`ArrivalTube`]): if no position sequence of the UAV alone arrives at `t`, neither
/// does one with the others (the subproblem only adds rows). Then the MILP with the
/// arrival fixed, so no arrival binary and no big-M of the arrival is left, only the
/// separation faces over the tube (faces the tube rules out fixed, faces it implies
/// dropped, big-M from the tube); it stops at its first feasible point. The first "yes"
/// is optimal (every earlier arrival was proven impossible); if every answer is "no",
/// the candidate is. (Descending from the candidate would not be exact: an earlier
/// arrival can be possible when a later one is not, as another UAV may cross the goal
/// box after the earlier arrival.)
fn ascend(
    d: &UavTeamDesign,
    p: usize,
    x: &DVector<f64>,
    (before, after): (&[Indexed], &[Indexed]),
    sub: &Subproblem,
    candidate: Option<Vec<f64>>,
    settings: &MilpSettings,
) -> Result<TeamSolve> {
    let lay = &sub.lay;
    let n = lay.n;
    // without a candidate (the initial problem, a moved goal) every arrival is asked
    let a = candidate
        .as_ref()
        .map_or(n + 1, |c| (0..=n).find(|&j| c[lay.b(j)] > 0.5).unwrap_or(n));
    let mut best = candidate;
    let mut proven = true;
    let mut time = 0.0;
    let clock = std::time::Instant::now();
    for t in (0..a).filter(|&t| sub.m.upper(lay.b(t)) > 0.5) {
        let left = settings.time_limit - clock.elapsed().as_secs_f64();
        if left <= 0.0 {
            proven = false;
            break;
        }
        // the UAV alone: most earlier arrivals fail already on the tube
        let Some(tube) = d.arrival_tube(p, x, t) else {
            continue;
        };
        let fixed = subproblem_milp(d, p, x, before, after, Some((t, &tube)))?;
        let sol = solve_milp_from(
            &fixed.m,
            &MilpSettings {
                time_limit: left,
                first_feasible: true,
                // presolve removes the fixed arrival and ruled-out faces and probes the
                // rest: the infeasibility proofs, where the time goes, became 5–10× faster
                // (second 7-UAV step 1.2 s → 0.27 s)
                presolve: true,
                ..*settings
            },
            None,
        )?;
        time += sol.solve_time;
        match sol.status {
            MilpStatus::Optimal | MilpStatus::Feasible => {
                best = Some(sol.x);
                break;
            }
            MilpStatus::Infeasible => {}
            _ => {
                // a limit before the question was settled: keep the candidate
                proven = false;
                break;
            }
        }
    }
    let Some(best) = best else {
        return Err(MpcError::Solver {
            context: "UAV subproblem".into(),
            status: if proven {
                "Infeasible (no arrival at any step of the horizon)".into()
            } else {
                "TimeLimitNoSolution (no plan found within the time limit)".into()
            },
        });
    };
    let plan = plan_of(&d.vehicles[p], lay, &best);
    Ok(TeamSolve {
        plans: vec![plan],
        fallback: !proven,
        solve_time: time,
        binaries: sub.m.num_integers(),
    })
}

/// The stand-in for UAV `p` when its plan does not come (the coordinator's, as (4.39)):
/// its candidate (2.52) from `previous`, checked against every row of p's subproblem
/// to [`POINT_TOL`]. `None` when there is no candidate (the previous plan had arrived)
/// or it misses a row (Theorem 4.1's assumptions do not hold).
pub fn stand_in(
    d: &UavTeamDesign,
    p: usize,
    x: &DVector<f64>,
    before: &[Indexed],
    after: &[Indexed],
    previous: (&VhPlan, &DVector<f64>),
) -> Result<Option<VhPlan>> {
    let sub = subproblem_milp(d, p, x, before, after, None)?;
    let Some(pt) = sub.candidate(&d.vehicles[p], previous.0, previous.1, x) else {
        return Ok(None);
    };
    Ok((sub.m.max_violation(&pt) <= POINT_TOL).then(|| plan_of(&d.vehicles[p], &sub.lay, &pt)))
}

/// One step of the true UAVs: `x⁺ = A x + B (u + f̃)` for those flying (the force held
/// over the step); an arrived UAV stays where it is. Returns the next states and the
/// true accelerations `u + f̃` (zero for arrived UAVs).
pub fn advance(
    d: &UavTeamDesign,
    xs: &[DVector<f64>],
    flying: &[usize],
    controls: &[Option<DVector<f64>>],
    forces: &[DVector<f64>],
) -> (Vec<DVector<f64>>, Vec<DVector<f64>>) {
    let sys = &d.vehicles[0].spec.system;
    let mut next = xs.to_vec();
    let mut acc = vec![DVector::zeros(2); xs.len()];
    for &p in flying {
        if let Some(u) = &controls[p] {
            next[p] = &sys.a * &xs[p] + &sys.b * (u + &forces[p]);
            acc[p] = u + &forces[p];
        }
    }
    (next, acc)
}

/// The referee's separation check of one step, for the pairs both flying.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeparationCheck {
    /// Smallest `‖r_p − r_q‖∞` at the sample `kT`.
    pub at_sample: f64,
    /// Smallest along the exact paths over `[kT, (k+1)T]` (21 points).
    pub continuous: f64,
    /// Instants (of the 21 per pair) closer than `L`.
    pub violations: usize,
}

/// Separation between the UAVs `flying` from states `xs` with true accelerations `acc`
/// held over the step (the double integrator's exact path is quadratic in time).
pub fn separation_check(
    d: &UavTeamDesign,
    xs: &[DVector<f64>],
    acc: &[DVector<f64>],
    flying: &[usize],
) -> SeparationCheck {
    let mut out = SeparationCheck {
        at_sample: f64::INFINITY,
        continuous: f64::INFINITY,
        violations: 0,
    };
    for (ai, &p) in flying.iter().enumerate() {
        for &q in &flying[ai + 1..] {
            for t in 0..=20 {
                let tau = t as f64 / 20.0 * d.spec.vehicle.dt;
                let at = |i: usize| {
                    let (x, a) = (&xs[i], &acc[i]);
                    [
                        x[0] + x[2] * tau + 0.5 * a[0] * tau * tau,
                        x[1] + x[3] * tau + 0.5 * a[1] * tau * tau,
                    ]
                };
                let (rp, rq) = (at(p), at(q));
                let sep = (rp[0] - rq[0]).abs().max((rp[1] - rq[1]).abs());
                if t == 0 {
                    out.at_sample = out.at_sample.min(sep);
                }
                out.continuous = out.continuous.min(sep);
                if sep < d.spec.separation - 1e-9 {
                    out.violations += 1;
                }
            }
        }
    }
    out
}

/// True when UAV `p`'s applied control `u` at `x` leaves the speed or force polygons.
pub fn limits_violated(d: &UavTeamDesign, x: &DVector<f64>, u: &DVector<f64>) -> Result<bool> {
    let y = OutputConstraints::polytopic(d.spec.vehicle.constraints()?);
    let sys = &d.vehicles[0].spec.system;
    Ok(y.violated(&sys.output(x, u), crate::simulate::VIOLATION_TOL))
}

fn finish(
    d: &UavTeamDesign,
    m: &Milp,
    lays: &[Layout],
    who: &[usize],
    start: Option<Vec<f64>>,
    settings: &MilpSettings,
    what: &str,
) -> Result<TeamSolve> {
    // minimum time: the cost is an integer, so a gap below 1 is optimality
    let settings = MilpSettings {
        abs_gap: settings.abs_gap.max(0.999),
        ..*settings
    };
    let sol = solve_milp_from(m, &settings, start.as_deref())?;
    if !sol.status.has_solution() {
        return Err(MpcError::Solver {
            context: what.into(),
            status: format!("{:?} ({})", sol.status, sol.detail),
        });
    }
    Ok(TeamSolve {
        plans: lays
            .iter()
            .zip(who)
            .map(|(l, &p)| plan_of(&d.vehicles[p], l, &sol.x))
            .collect(),
        fallback: sol.fell_back(),
        solve_time: sol.solve_time,
        binaries: m.num_integers(),
    })
}

/// A feasible solution of the initial centralized problem (step 1 of Algorithm 4.1),
/// found UAV by UAV (prioritized planning): each UAV's plan avoids the plans of those
/// before it with the centralized margins `a_p + a_q`, so together the plans meet every
/// pair row of P_C. A UAV that finds no plan moves to the front of the order and the
/// pass starts again (at most once per UAV); only if that fails too is the centralized
/// MILP itself solved. The plans are returned in the order of `active`.
pub fn initial_plans(
    d: &UavTeamDesign,
    active: &[usize],
    xs: &[DVector<f64>],
    settings: &MilpSettings,
) -> Result<TeamSolve> {
    let mut order: Vec<usize> = active.to_vec();
    let mut time = 0.0;
    for _ in 0..=active.len() {
        let mut got: Vec<(usize, VhPlan)> = Vec::with_capacity(order.len());
        let mut binaries = 0;
        let mut failed = None;
        for (i, &p) in order.iter().enumerate() {
            let before: Vec<(usize, &VhPlan)> = got.iter().map(|(q, pl)| (*q, pl)).collect();
            match solve_subproblem(d, p, &xs[p], &before, &[], None, settings) {
                Ok(s) => {
                    time += s.solve_time;
                    binaries += s.binaries;
                    got.extend(s.plans.into_iter().map(|pl| (p, pl)));
                }
                Err(_) => {
                    failed = Some(i);
                    break;
                }
            }
        }
        match failed {
            None => {
                let plans = active
                    .iter()
                    .map(|&p| {
                        let k = got.iter().position(|(q, _)| *q == p).expect("planned");
                        got[k].1.clone()
                    })
                    .collect();
                return Ok(TeamSolve {
                    plans,
                    fallback: false,
                    solve_time: time,
                    binaries,
                });
            }
            Some(0) => break, // alone at the front and still no plan
            Some(i) => {
                let p = order.remove(i);
                order.insert(0, p);
            }
        }
    }
    solve_centralized(d, active, xs, None, settings)
}

/// Centralized or decentralized.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum UavMethod {
    Centralized,
    Decentralized,
}

/// A goal change during the flight (Section 4.7.3).
#[derive(Debug, Clone, PartialEq)]
pub struct GoalChange {
    pub step: usize,
    pub uav: usize,
    pub goal: [f64; 2],
}

/// One closed-loop run of a UAV team.
#[derive(Debug, Clone, PartialEq)]
pub struct UavTeamRun {
    /// `[step][uav]` true positions (a UAV keeps its arrival position once arrived).
    pub positions: Vec<Vec<[f64; 2]>>,
    pub arrived_at: Vec<Option<usize>>,
    /// `(step, uav)` of the first infeasible problem.
    pub infeasible_at: Option<(usize, usize)>,
    /// Smallest `‖r_p − r_q‖∞` between UAVs both in the air, at the samples and between
    /// them (the exact ZOH paths, 20 points per step).
    pub min_sample_separation: f64,
    pub min_continuous_separation: f64,
    /// Instants at which a pair was closer than `L`.
    pub separation_violations: usize,
    /// `[step]`: the solve times of that step (one per subproblem, or one centralized).
    pub solve_times: Vec<Vec<f64>>,
    pub fallbacks: usize,
    /// The arrival planned at step 0, per UAV.
    pub planned_arrival: Vec<usize>,
    /// UAV-steps whose applied force or velocity left the polygon limits.
    pub true_violations: usize,
}

/// Runs a UAV team from its starts until every UAV has arrived (or `max_steps`): step 0
/// is a feasible solution of the centralized problem ([`initial_plans`], with `first`
/// settings; the same initial solution for both methods, as Section 4.7), then `method`
/// each step. The disturbance force of each UAV
/// is drawn from its box by `mode`, all UAVs from one seeded stream in index order.
#[allow(clippy::too_many_arguments)]
pub fn simulate_uav_team(
    d: &UavTeamDesign,
    method: UavMethod,
    max_steps: usize,
    mode: SampleMode,
    seed: u64,
    first: MilpSettings,
    settings: MilpSettings,
    goal_changes: &[GoalChange],
) -> Result<UavTeamRun> {
    use rand::SeedableRng;
    let np = d.spec.starts.len();
    let force = d.disturbance_sampler(mode)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut design = d.clone();
    let mut xs = d.spec.starts.clone();
    let mut run = UavTeamRun {
        positions: vec![xs.iter().map(|x| [x[0], x[1]]).collect()],
        arrived_at: vec![None; np],
        infeasible_at: None,
        min_sample_separation: f64::INFINITY,
        min_continuous_separation: f64::INFINITY,
        separation_violations: 0,
        solve_times: Vec::new(),
        fallbacks: 0,
        planned_arrival: Vec::new(),
        true_violations: 0,
    };
    let mut plans: Vec<Option<VhPlan>> = vec![None; np];
    let mut no_candidate = vec![false; np];
    let mut prev_x = xs.clone();
    for k in 0..max_steps {
        // the old plan of a UAV whose goal moved heads elsewhere: no candidate for it
        // this step (the others still see its old plan as its intent)
        for p in design.apply_goal_changes(k, goal_changes)? {
            no_candidate[p] = true;
        }
        let active = design.still_flying(k, &xs, &mut run.arrived_at);
        if active.is_empty() {
            break;
        }
        let mut times = Vec::new();
        let centralized = k == 0 || method == UavMethod::Centralized;
        if centralized {
            let prev: Option<Vec<VhPlan>> = if k == 0
                || active
                    .iter()
                    .any(|&p| plans[p].is_none() || no_candidate[p])
            {
                None
            } else {
                Some(
                    plans
                        .iter()
                        .map(|p| p.clone().unwrap_or_else(empty_plan))
                        .collect(),
                )
            };
            let s = if k == 0 {
                initial_plans(&design, &active, &xs, &first)
            } else {
                solve_centralized(
                    &design,
                    &active,
                    &xs,
                    prev.as_deref().map(|p| (p, prev_x.as_slice())),
                    &settings,
                )
            };
            match s {
                Ok(s) => {
                    times.push(s.solve_time);
                    run.fallbacks += usize::from(s.fallback);
                    for (&p, plan) in active.iter().zip(s.plans) {
                        plans[p] = Some(plan);
                    }
                }
                Err(_) => {
                    run.infeasible_at = Some((k, active[0]));
                    break;
                }
            }
            if k == 0 {
                run.planned_arrival = (0..np)
                    .map(|p| plans[p].as_ref().map_or(0, |pl| pl.arrival + 1))
                    .collect();
            }
        } else {
            let mut new: Vec<Option<VhPlan>> = vec![None; np];
            for (pos, &p) in active.iter().enumerate() {
                let before: Vec<(usize, &VhPlan)> = active[..pos]
                    .iter()
                    .filter_map(|&q| new[q].as_ref().map(|pl| (q, pl)))
                    .collect();
                let after: Vec<(usize, &VhPlan)> = active[pos + 1..]
                    .iter()
                    .filter_map(|&q| plans[q].as_ref().map(|pl| (q, pl)))
                    .collect();
                let prev = plans[p]
                    .as_ref()
                    .filter(|_| !no_candidate[p])
                    .map(|pl| (pl, &prev_x[p]));
                match solve_subproblem(&design, p, &xs[p], &before, &after, prev, &settings) {
                    Ok(s) => {
                        times.push(s.solve_time);
                        run.fallbacks += usize::from(s.fallback);
                        new[p] = s.plans.into_iter().next();
                    }
                    Err(_) => {
                        run.infeasible_at = Some((k, p));
                        break;
                    }
                }
            }
            if run.infeasible_at.is_some() {
                break;
            }
            for p in &active {
                plans[*p] = new[*p].take();
            }
            no_candidate.fill(false);
        }
        run.solve_times.push(times);
        // apply, with the disturbance force held over the step (one draw per UAV, in
        // index order, flying or not)
        prev_x = xs.clone();
        let forces: Vec<DVector<f64>> = (0..np).map(|_| force.sample(&mut rng)).collect();
        let controls: Vec<Option<DVector<f64>>> = (0..np)
            .map(|p| {
                plans[p]
                    .as_ref()
                    .filter(|_| active.contains(&p))
                    .map(|pl| pl.u[0].clone())
            })
            .collect();
        for &p in &active {
            if let Some(u) = &controls[p] {
                run.true_violations += usize::from(limits_violated(&design, &xs[p], u)?);
            }
        }
        let (next, acc) = advance(&design, &xs, &active, &controls, &forces);
        let sep = separation_check(d, &xs, &acc, &active);
        run.min_sample_separation = run.min_sample_separation.min(sep.at_sample);
        run.min_continuous_separation = run.min_continuous_separation.min(sep.continuous);
        run.separation_violations += sep.violations;
        xs = next;
        run.positions
            .push(xs.iter().map(|x| [x[0], x[1]]).collect());
    }
    let last = run.positions.len() - 1;
    for (p, x) in xs.iter().enumerate() {
        if run.arrived_at[p].is_none() && design.arrived(p, x) {
            run.arrived_at[p] = Some(last);
        }
    }
    Ok(run)
}

fn empty_plan() -> VhPlan {
    VhPlan {
        arrival: 0,
        u: Vec::new(),
        x: Vec::new(),
        faces: Vec::new(),
        cost: 0.0,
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The uav-team.toml model (L′ = 0.75 here) with these starts and goals.
    fn design(starts: Vec<DVector<f64>>, goals: Vec<[f64; 2]>) -> UavTeamDesign {
        UavTeamDesign::new(&UavTeamSpec {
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
            plan_separation: 0.75,
            horizon: 22,
        })
        .unwrap()
    }

    fn lone_uav(x: [f64; 4], goal: [f64; 2]) -> UavTeamDesign {
        design(vec![DVector::from_row_slice(&x)], vec![goal])
    }

    /// `max s·r(j)_axis` over the UAV's plans arriving at `t` (an LP), `None` if none.
    fn lone_extreme(d: &UavTeamDesign, t: usize, j: usize, axis: usize, s: f64) -> Option<f64> {
        let x = &d.spec.starts[0];
        let mut m = Milp::new();
        let lay = add_vehicle(&mut m, &d.vehicles[0], x).unwrap();
        for k in 0..=lay.n {
            m.set_cost(lay.b(k), 0.0);
            m.fix(lay.b(k), if k == t { 1.0 } else { 0.0 });
        }
        m.set_cost(lay.x(j, axis), -s);
        let sol = solve_milp_from(&m, &MilpSettings::default(), None).unwrap();
        match sol.status {
            MilpStatus::Optimal => Some(s * sol.x[lay.x(j, axis)]),
            MilpStatus::Infeasible => None,
            other => panic!("lone UAV LP: {other:?}"),
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(16))]
        /// The tube is an outer bound ([`ArrivalTube`]): an arrival it rules out has no
        /// plan, and the extreme positions of the plans that arrive lie inside it.
        #[test]
        fn plans_of_a_fixed_arrival_stay_in_its_tube(
            vx in -0.5..0.5f64,
            vy in -0.5..0.5f64,
            gy in -5.0..5.0f64,
            extra in 0usize..4,
            probe in 0usize..1000,
        ) {
            let d = lone_uav([-5.0, 0.0, vx, vy], [5.0, gy]);
            let x = d.spec.starts[0].clone();
            let first = (0..=22).find(|&t| d.arrival_tube(0, &x, t).is_some()).unwrap();
            if first > 0 {
                proptest::prop_assert!(lone_extreme(&d, first - 1, 1, 0, 1.0).is_none());
            }
            let t = (first + extra).min(21);
            let tube = d.arrival_tube(0, &x, t).unwrap();
            if lone_extreme(&d, t, 1, 0, 1.0).is_some() {
                for k in 0..3 {
                    let j = 1 + (probe * (k + 7)) % (t + 1);
                    for (axis, s) in FACES {
                        let (lo, hi) = tube.signed_range(j, axis, s).unwrap();
                        let top = lone_extreme(&d, t, j, axis, s).unwrap();
                        proptest::prop_assert!(top <= hi + 1e-6, "t {t} j {j}: {top} > {hi}");
                        proptest::prop_assert!(top >= lo - 1e-6, "t {t} j {j}: {top} < {lo}");
                    }
                }
            }
        }
    }

    fn team(count: usize, seed: u64) -> UavTeamDesign {
        let (starts, goals) = thesis_instance(count, 0.5, seed);
        design(starts, goals)
    }

    /// The ascent over fixed arrivals is exact: on the second step of five-UAV teams
    /// (from first-feasible initial plans, so the candidates are far from optimal) it
    /// ends at the arrival the full MILP (arrival binaries, big-M) proves optimal.
    #[test]
    fn ascent_finds_the_arrival_the_full_milp_proves_optimal() {
        let settings = MilpSettings::default();
        let first = MilpSettings {
            first_feasible: true,
            ..settings
        };
        let mut improved = 0;
        for seed in 1..=3 {
            let d = team(5, seed);
            let all: Vec<usize> = (0..5).collect();
            let x0 = d.spec.starts.clone();
            // first-feasible plans of the full MILP, UAV by UAV (far from minimum time)
            let mut plans: Vec<VhPlan> = Vec::new();
            for &p in &all {
                let before: Vec<(usize, &VhPlan)> = plans.iter().enumerate().collect();
                let sub = subproblem_milp(&d, p, &x0[p], &before, &[], None).unwrap();
                let s = finish(&d, &sub.m, &[sub.lay], &[p], None, &first, "first").unwrap();
                plans.extend(s.plans);
            }
            let sys = &d.vehicles[0].spec.system;
            let x1: Vec<DVector<f64>> = x0
                .iter()
                .zip(&plans)
                .map(|(x, pl)| &sys.a * x + &sys.b * &pl.u[0])
                .collect();
            let mut new: Vec<VhPlan> = Vec::new();
            for p in 0..5 {
                let before: Vec<(usize, &VhPlan)> = new.iter().enumerate().collect();
                let after: Vec<(usize, &VhPlan)> = plans.iter().enumerate().skip(p + 1).collect();
                let mut sub = subproblem_milp(&d, p, &x1[p], &before, &after, None).unwrap();
                let cand = sub
                    .candidate(&d.vehicles[p], &plans[p], &x0[p], &x1[p])
                    .expect("a candidate");
                let cost = sub.m.objective(&cand);
                bound_arrival(&mut sub.m, &sub.lay, cost);
                let full = finish(
                    &d,
                    &sub.m,
                    &[sub.lay.clone()],
                    &[p],
                    Some(cand.clone()),
                    &settings,
                    "full",
                )
                .unwrap();
                let mut asc = ascend(
                    &d,
                    p,
                    &x1[p],
                    (&before, &after),
                    &sub,
                    Some(cand),
                    &settings,
                )
                .unwrap();
                assert!(!full.fallback && !asc.fallback, "seed {seed} UAV {p}");
                assert_eq!(
                    asc.plans[0].arrival, full.plans[0].arrival,
                    "seed {seed} UAV {p}"
                );
                improved += usize::from(asc.plans[0].arrival + 1 < plans[p].arrival);
                new.push(asc.plans.remove(0));
            }
        }
        assert!(
            improved >= 3,
            "the candidates were improved on only {improved} times"
        );
    }
}
