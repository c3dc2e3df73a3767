//! UAV teams with computation and communication delays: Algorithm 4.2 (thesis
//! Section 4.8) for the MILP subproblems of Sections 4.6–4.7, as Section 6.3 step 6(c)
//! runs it on the rovers.
//!
//! UAV p is measured at `kT + t_p` and commanded from `kT + t̄_p` (`t_p < t̄_p`, and
//! `t̄_{p−1} ≤ t_p` along the planning order, which for UAV teams is the index order).
//! Its state is taken at its own application instants: the planner propagates the
//! measurement over `D_p = t̄_p − t_p` with the control in force (4.14), so its plan
//! starts from an estimate whose error lies in `E_p` (3.28), and the prediction errors
//! of its estimates lie in `W_p` (the correlated form of Section 3.2.5); the disturbance
//! force is held over each of its control intervals.
//!
//! - **Own constraints** (speed and force polygons, the goal box) hold for the true
//!   state at p's own instants: they are tightened by `(−C)E_p` and `(−I)E_p` before the
//!   variable-horizon design tightens them further by `W_p` (2.8), (2.51).
//! - **Pair rows** are stated at the common instants `kT + t̄_last` (4.19): each UAV's
//!   position there is `r̃ = r(j) + Δ_p v(j) + ½ Δ_p² u(j)` with `Δ_p = t̄_last − t̄_p`
//!   (4.25: `C̃_p = C Φ(Δ_p)`, `D̃_p = C Γ(Δ_p)` for the position rows), so every pair
//!   row of every subproblem is in one time frame and Theorem 4.1's argument carries
//!   over: `a_p(j)` is the tightening (4.7) of the rows `±e_axis` of `(C̃_p, D̃_p)` by
//!   `W_p`, and the true position at a common instant differs from the plan's by at most
//!   `ε_p`, the position part of `Φ(Δ_p)E_p ⊕ (−Γ(Δ_p))F` (4.21), so the pair margin is
//!   `a_p + a_q + ε_p + ε_q` (4.22). Between common instants the true paths keep one
//!   face as in the undelayed team: a path with bounded acceleration dips below its
//!   chord by at most `⅛ a_rel T²`, whatever instant its force changes at.
//!
//! A UAV leaves the airspace when its plan arrives (`N(k) = 0`): then its estimate at
//! the next step lies in the goal box tightened by `E_p`, so the true state is in the
//! goal box. (Without delays the team keeps the rule of Section 4.6: a UAV leaves when
//! its state is in its goal box.) Its last command says so, and the plant checks it.

use crate::error::{MpcError, Result, TimingError};
use crate::sets::{ConvexSet, HPolytope};
use crate::system::zoh_terms;
use crate::tightening::{tightening_steps, OutputConstraints, TighteningMethod};
use crate::time_delay::DelayModel;
use crate::uav::PointMass;
use crate::variable_horizon::VhDesign;
use nalgebra::{DMatrix, DVector};

/// When each UAV is measured and commanded within a step, in model time.
#[derive(Debug, Clone, PartialEq)]
pub struct UavTiming {
    /// `t_p`, one per UAV.
    pub measure: Vec<f64>,
    /// `t̄_p`, one per UAV.
    pub apply: Vec<f64>,
    /// Measurement error half-widths `(r_x, r_y, v_x, v_y)`.
    pub noise: DVector<f64>,
}

/// The design data of a team with delays, per UAV.
#[derive(Debug, Clone, PartialEq)]
pub struct UavDelays {
    /// The measurement and application instants and the noise bounds it was built from.
    pub timing: UavTiming,
    /// `T`: the period (the vehicles' `dt`).
    pub period: f64,
    /// Per UAV: the delay model over `D_p = t̄_p − t_p` for the propagation (4.14).
    pub models: Vec<DelayModel>,
    /// The true force `F = {‖f̃‖∞ ≤ disturbance}` and the noise box.
    pub force: ConvexSet,
    /// The measurement noise box with half-widths `timing.noise`.
    pub noise: ConvexSet,
    /// `E_p`: the error of p's estimate at its application instant.
    pub estimate_error: Vec<ConvexSet>,
    /// `W_p`: the prediction errors of p's estimates.
    pub prediction_error: Vec<ConvexSet>,
    /// `Δ_p = t̄_last − t̄_p`.
    pub shift: Vec<f64>,
    /// `a_p(j)`, `j = 0..N+1`, of p's position at the common instants.
    pub margins: Vec<Vec<f64>>,
    /// `ε_p`: the largest true-minus-planned position error at a common instant, per axis.
    pub position_error: Vec<f64>,
}

/// The point mass `ṙ = v, v̇ = u + f̃` in continuous time: `(A_c, B_c)`.
pub fn continuous_point_mass() -> (DMatrix<f64>, DMatrix<f64>) {
    let mut ac = DMatrix::zeros(4, 4);
    ac[(0, 2)] = 1.0;
    ac[(1, 3)] = 1.0;
    let mut bc = DMatrix::zeros(4, 2);
    bc[(2, 0)] = 1.0;
    bc[(3, 1)] = 1.0;
    (ac, bc)
}

/// The four position directions `±e_x, ±e_y`, as rows of a polytope.
pub(crate) fn position_rows() -> Result<HPolytope> {
    HPolytope::new(
        DMatrix::from_row_slice(4, 2, &[1.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, -1.0]),
        DVector::from_element(4, 1.0),
    )
}

/// `a(j) = Σ_{i<j} max_rows h_W(…)`: the tightening (4.7) of the position rows of the
/// output map `(c, d)` by `w` under `design`'s candidate policy, accumulated.
pub(crate) fn accumulated_margin(
    design: &VhDesign,
    c: &DMatrix<f64>,
    d: &DMatrix<f64>,
    w: &ConvexSet,
) -> Result<Vec<f64>> {
    let steps = tightening_steps(
        c,
        d,
        &design.policy,
        &design.transitions,
        w,
        &OutputConstraints::polytopic(position_rows()?),
        TighteningMethod::Exact,
    )?;
    let mut margin = vec![0.0];
    for s in &steps.rows {
        let last = *margin.last().expect("non-empty");
        margin.push(last + s.amax());
    }
    Ok(margin)
}

impl UavDelays {
    /// Checks the timing against the team and builds the estimate models and error sets
    /// (the margins follow once the vehicle designs exist: [`UavDelays::set_margins`]).
    /// `stated`: the prediction errors as the scenario states them, used as every `W_p`
    /// instead of the correlated set derived from the force and the noise.
    pub fn new(
        vehicle: &PointMass,
        disturbance: f64,
        np: usize,
        timing: &UavTiming,
        stated: Option<&ConvexSet>,
    ) -> Result<Self> {
        let period = vehicle.dt;
        if timing.measure.len() != np || timing.apply.len() != np {
            return Err(crate::error::dim_err(
                "UAV timing (one measurement and one application instant per UAV)",
                np,
                timing.measure.len().min(timing.apply.len()),
            ));
        }
        if timing.noise.len() != 4 || timing.noise.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(MpcError::Timing(TimingError::UavNoise {
                noise: timing.noise.as_slice().to_vec(),
            }));
        }
        let mut prev_apply = 0.0;
        for p in 0..np {
            let (t, tb) = (timing.measure[p], timing.apply[p]);
            if !(t.is_finite() && tb.is_finite() && t >= prev_apply && t < tb && tb < period) {
                return Err(MpcError::Timing(TimingError::UavOrder {
                    uav: p,
                    measure: t,
                    apply: tb,
                    prev_apply,
                    period,
                }));
            }
            prev_apply = tb;
        }
        let last = timing.apply[np - 1];
        let (ac, bc) = continuous_point_mass();
        let force = ConvexSet::symmetric_box(DVector::from_element(2, disturbance));
        let noise = ConvexSet::symmetric_box(timing.noise.clone());
        let mut out = Self {
            timing: timing.clone(),
            period,
            models: Vec::with_capacity(np),
            force: force.clone(),
            noise: noise.clone(),
            estimate_error: Vec::with_capacity(np),
            prediction_error: Vec::with_capacity(np),
            shift: Vec::with_capacity(np),
            margins: Vec::new(),
            position_error: Vec::with_capacity(np),
        };
        let pos = PointMass::position_map();
        for p in 0..np {
            // E_c = B_c: the force enters like the control
            let model =
                DelayModel::new(&ac, &bc, &bc, period, timing.apply[p] - timing.measure[p])?;
            let e = model.error_set(&force, &noise)?;
            let w = match stated {
                Some(w) => w.clone(),
                None => model.prediction_error_correlated(&force, &noise)?,
            };
            let delta = last - timing.apply[p];
            // (4.21): the error at the common instant, Φ(Δ) e − Γ(Δ) f̃
            let (phi, gamma) = zoh_terms(&ac, &bc, delta)?;
            let common = ConvexSet::sum(vec![
                ConvexSet::image(phi, e.clone())?,
                ConvexSet::image(-gamma, force.clone())?,
            ])?;
            let at = ConvexSet::image(pos.clone(), common)?;
            let rows = position_rows()?;
            let mut eps: f64 = 0.0;
            for i in 0..4 {
                eps = eps.max(at.support(&rows.p.row(i).transpose())?);
            }
            out.models.push(model);
            out.estimate_error.push(e);
            out.prediction_error.push(w);
            out.shift.push(delta);
            out.position_error.push(eps);
        }
        Ok(out)
    }

    /// `(C̃_p, D̃_p)` of p's position at the common instants: `[I Δ_p I]`, `½ Δ_p² I`.
    pub fn common_map(&self, p: usize) -> (DMatrix<f64>, DMatrix<f64>) {
        let delta = self.shift[p];
        let mut c = PointMass::position_map();
        c[(0, 2)] = delta;
        c[(1, 3)] = delta;
        (c, DMatrix::identity(2, 2) * (0.5 * delta * delta))
    }

    /// `a_p(j)` for every UAV, from its variable-horizon design (its candidate policy).
    pub fn set_margins(&mut self, vehicles: &[VhDesign]) -> Result<()> {
        self.margins = vehicles
            .iter()
            .enumerate()
            .map(|(p, v)| {
                let (c, d) = self.common_map(p);
                accumulated_margin(v, &c, &d, &self.prediction_error[p])
            })
            .collect::<Result<_>>()?;
        Ok(())
    }

    /// The estimate (4.14): the measurement `z` of `kT + t_p` propagated over `D_p` with
    /// the control in force `u`.
    pub fn estimate(&self, p: usize, z: &DVector<f64>, u: &DVector<f64>) -> DVector<f64> {
        self.models[p].predict(z, u)
    }
}
