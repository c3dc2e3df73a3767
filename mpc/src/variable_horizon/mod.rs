//! Robust variable-horizon MPC (thesis Section 2.6, Algorithm 2.2) as a MILP (Section
//! 2.6.3), with obstacle avoidance (Remark 2.10, Proposition 2.3).
//!
//! The plan has inputs `u(0..N)` and states `x(0..N+1)`; the arrival step `N(k) ∈ 0..N`
//! is chosen by binaries `b(j)` (`b(j) = 1` iff `N(k) = j`, `Σ b = 1`). The cost (2.49)
//! is `Σ_j (j+1) b(j) + γ Σ_j ‖u(j)‖₁` (the thesis writes `j b(j)`: the same minimiser,
//! one less). Constraints:
//! - `y(j) ∈ Y(j)` (2.50d), tightened by (2.8), relaxed by big-M once
//!   `Σ_{n<j} b(n) = 1`, i.e. for steps after the arrival, `j > N(k)`. (The extracted
//!   text sums `b(n)` over `n = 1..j`, which would also relax the arrival step itself;
//!   (2.50d) asks for `j ∈ 0..N(k)`, so the sum runs over `n = 0..j−1`.)
//! - `x(j+1) ∈ Q(j+1)` if `b(j) = 1` (2.50e), with `Q(j+1) = Q(j) ∼ L(j)W` (2.51).
//! - The input rows of `Y` (those with no state part) hold untightened at every step,
//!   also after the arrival. This bounds every plan state, which is what makes a finite
//!   big-M exist; the candidate (2.52) keeps them (its shifted inputs obey `Y(j) ⊆ Y`).
//! - Obstacles `{z : G z ≤ h}` in the output space `z = E x` are avoided at steps
//!   `1..N`: at least one face `f` with `g_fᵀ z(j) ≥ h_f + Σ_{i<j} h_W(−L(i)ᵀEᵀg_f)`.
//!   That is Proposition 2.3 (`(A∖B) ∼ C = (A ∼ C) ∖ (B ⊕ (−C))`, `C = ⊕_{i<j} E L(i) W`)
//!   with Remark 2.7's outer bound of `B ⊕ (−C)` that keeps the faces of `B`: each face
//!   moves out by the support of `−C` (an inner approximation of the feasible set, with
//!   the same number of constraints). Consecutive steps share a face (and the face of
//!   step 1 holds at the current position), so the straight path between two samples
//!   stays out of the obstacle too; the true path leaves that chord by at most
//!   `⅛ |a| T²` for a constant acceleration `a` over the step.
//!
//! **Big-M from the data.** Every plan input lies in the bounding box `U` of the input
//! rows of `Y`, so every plan state lies in the reachable set
//! `x(j) ∈ A^j x(k) ⊕ ⊕_{i<j} A^{j−1−i} B U`. For each relaxed row `aᵀ(x, u) ≤ β` the
//! big-M of that solve is `max(0, max over the reachable set of aᵀ(x, u) − β)` plus a
//! margin ([`BIG_M_MARGIN`]), computed exactly (support function of a box image) from the
//! current state at each solve: the smallest valid M for that bound, never a magic
//! constant. If `Y` does not bound the inputs, the design is refused.

use crate::error::{dim_err, GivenSet, InputError, MpcError, Result, TightenedSet};
use crate::policy::{CandidatePolicy, PolicySpec};
use crate::sets::{ConvexSet, HPolytope};
use crate::system::LinearSystem;
use crate::tightening::{tightening_steps, OutputConstraints, TightenedOutputs, TighteningMethod};
use nalgebra::{DMatrix, DVector};

mod controller;
mod encoding;
mod simulate;

pub use controller::{VhController, VhStep};
pub(crate) use encoding::{add_vehicle, big_m, bound_arrival, candidate_into, plan_of, Layout};
pub use simulate::{inside_depth, simulate_vh, VhRun};

/// Added to every big-M: relative to the row's scale, plus an absolute part, so that a
/// relaxed row is never active by rounding.
pub const BIG_M_MARGIN: f64 = 1e-3;

/// Obstacles in the output space `z = map · x` (positions), each a polytope to stay out of.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacles {
    pub map: DMatrix<f64>,
    pub list: Vec<HPolytope>,
    /// Added to every face at every plan step (and asked of the current position): the
    /// most the true path can leave the chord between two samples, `⅛ |a|_max T²`, so
    /// that the path itself, not only its chords, stays clear. 0 checks the chords.
    pub path_margin: f64,
}

/// What the designer chooses (Sections 2.6.1, 2.6.3).
#[derive(Debug, Clone, PartialEq)]
pub struct VhSpec {
    pub system: LinearSystem,
    pub disturbance: ConvexSet,
    /// `Y`: polytopic output constraints.
    pub constraints: HPolytope,
    /// `Q`: the target set, in the states.
    pub target: HPolytope,
    /// `N`: the longest arrival the MILP considers.
    pub horizon: usize,
    pub policy: PolicySpec,
    /// `γ`: weight of `‖u‖₁` in (2.47).
    pub gamma: f64,
    pub obstacles: Option<Obstacles>,
    /// `false`: nominal variable-horizon MPC (no tightening) for comparison.
    pub robust: bool,
}

/// The offline part of Algorithm 2.2.
#[derive(Debug, Clone, PartialEq)]
pub struct VhDesign {
    pub spec: VhSpec,
    pub policy: CandidatePolicy,
    /// `L(0..N+1)` (2.9).
    pub transitions: Vec<DMatrix<f64>>,
    /// `Y(0..N)` (2.8).
    pub outputs: TightenedOutputs,
    /// Offsets of `Q(0..N+1)` (2.51), rows of `spec.target`.
    pub target_offsets: Vec<DVector<f64>>,
    /// `[obstacle][j]`: the enlarged face offsets at step `j = 0..N`.
    pub obstacle_offsets: Vec<Vec<DVector<f64>>>,
    /// Rows of `Y` with no state part: the input limits.
    pub input_rows: Vec<usize>,
    /// Bounding box of the inputs the input rows allow.
    pub input_box: (DVector<f64>, DVector<f64>),
    /// `λ` of (2.56) with the 1-norm of the cost, summed over the candidate's steps.
    pub lambda: f64,
    /// `A^j`, `j = 0..N+1`, and `A^i B`, `i = 0..N`, for the big-M bounds.
    powers: Vec<DMatrix<f64>>,
    input_maps: Vec<DMatrix<f64>>,
}

impl VhDesign {
    pub fn new(spec: &VhSpec) -> Result<Self> {
        let sys = &spec.system;
        let (nx, nu, ny) = (sys.nx(), sys.nu(), sys.ny());
        let n = spec.horizon;
        if n == 0 {
            return Err(MpcError::MustBeAtLeastOne { what: "horizon N" });
        }
        if !(spec.gamma.is_finite() && spec.gamma >= 0.0) {
            return Err(MpcError::OutOfRange {
                what: "the control weight γ".into(),
                requirement: "finite and >= 0",
                value: spec.gamma,
            });
        }
        spec.disturbance.validate_disturbance(nx)?;
        if spec.constraints.dim() != ny {
            return Err(dim_err(
                "constraint set Y dimension (= outputs)",
                ny,
                spec.constraints.dim(),
            ));
        }
        if spec.target.dim() != nx {
            return Err(dim_err(
                "target set Q dimension (= states)",
                nx,
                spec.target.dim(),
            ));
        }
        if spec.target.is_empty()? {
            return Err(MpcError::EmptyGivenSet(GivenSet::Target));
        }
        if matches!(
            spec.policy,
            PolicySpec::Nilpotent | PolicySpec::NilpotentSteps { .. }
        ) {
            sys.require_controllable("a nilpotent candidate policy")?;
        }
        let policy = CandidatePolicy::design(&sys.a, &sys.b, &spec.policy, n + 1)?;
        let transitions = policy.transition_matrices(&sys.a, &sys.b);
        let y = OutputConstraints::polytopic(spec.constraints.clone());
        let w = &spec.disturbance;
        let exact = TighteningMethod::Exact;
        let zero_w = ConvexSet::Point(DVector::zeros(nx));
        let w_used = if spec.robust { w } else { &zero_w };
        // Y(j), j = 0..N
        let y_policy = CandidatePolicy {
            gains: policy.gains[..n].to_vec(),
        };
        let outputs = tightening_steps(&sys.c, &sys.d, &y_policy, &transitions, w_used, &y, exact)?
            .output_sets(&y);
        // Q(j), j = 0..N+1: the state itself, Q(j+1) = Q(j) ∼ L(j) W
        let identity = DMatrix::identity(nx, nx);
        let q_steps = tightening_steps(
            &identity,
            &DMatrix::zeros(nx, nu),
            &policy,
            &transitions,
            w_used,
            &OutputConstraints::polytopic(spec.target.clone()),
            exact,
        )?;
        let target_offsets = q_steps
            .output_sets(&OutputConstraints::polytopic(spec.target.clone()))
            .offsets;
        for (j, q) in target_offsets.iter().enumerate().skip(1) {
            let qj = HPolytope::new(spec.target.p.clone(), q.clone())?;
            if qj.is_empty()? {
                return Err(MpcError::TightenedSetEmpty(TightenedSet::Target {
                    step: j,
                }));
            }
        }
        // Y(j) is empty when no state and input meet it: {(x, u) : P (C x + D u) ≤ q(j)}
        let (pc0, pd0) = (&spec.constraints.p * &sys.c, &spec.constraints.p * &sys.d);
        let pcd = crate::linalg::hstack(&[&pc0, &pd0]);
        for j in 0..=n {
            if HPolytope::new(pcd.clone(), outputs.offsets[j].clone())?.is_empty()? {
                return Err(MpcError::TightenedSetEmpty(TightenedSet::Constraints {
                    step: j,
                }));
            }
        }
        // obstacles: each face moves out by the support of −E L(i) W, summed over i < j
        let mut obstacle_offsets = Vec::new();
        if let Some(obs) = &spec.obstacles {
            if obs.map.ncols() != nx {
                return Err(dim_err(
                    "obstacle map columns (= states)",
                    nx,
                    obs.map.ncols(),
                ));
            }
            for (k, o) in obs.list.iter().enumerate() {
                if o.dim() != obs.map.nrows() {
                    return Err(dim_err(
                        format!("obstacle {k} dimension"),
                        obs.map.nrows(),
                        o.dim(),
                    ));
                }
                if !o.e.is_empty() {
                    return Err(MpcError::Design(format!(
                        "obstacle {k} has equality rows: give it as a full-dimensional polytope"
                    )));
                }
                let neg = OutputConstraints::polytopic(HPolytope::new(-&o.p, o.q.clone())?);
                let steps = tightening_steps(
                    &obs.map,
                    &DMatrix::zeros(obs.map.nrows(), nu),
                    &y_policy,
                    &transitions,
                    w_used,
                    &neg,
                    exact,
                )?;
                if !(obs.path_margin.is_finite() && obs.path_margin >= 0.0) {
                    return Err(MpcError::OutOfRange {
                        what: "the obstacle path margin".into(),
                        requirement: "finite and >= 0",
                        value: obs.path_margin,
                    });
                }
                let mut h = vec![o.q.add_scalar(obs.path_margin)];
                for s in &steps.rows {
                    h.push(h.last().expect("non-empty") + s);
                }
                obstacle_offsets.push(h);
            }
        }
        // input limits: the rows of Y with no state part
        let p = &spec.constraints.p;
        let pc = p * &sys.c;
        let input_rows: Vec<usize> = (0..p.nrows())
            .filter(|&i| pc.row(i).amax() == 0.0 && (p.row(i) * &sys.d).amax() > 0.0)
            .collect();
        let pd = p * &sys.d;
        let u_set = HPolytope::new(
            DMatrix::from_fn(input_rows.len(), nu, |r, c| pd[(input_rows[r], c)]),
            DVector::from_iterator(
                input_rows.len(),
                input_rows.iter().map(|&i| spec.constraints.q[i]),
            ),
        )?;
        let mut lo = DVector::zeros(nu);
        let mut hi = DVector::zeros(nu);
        for m in 0..nu {
            let e = DVector::from_fn(nu, |i, _| if i == m { 1.0 } else { 0.0 });
            let up = u_set.support_extended(&e)?;
            let down = u_set.support_extended(&(-&e))?;
            if !(up.is_finite() && down.is_finite()) {
                return Err(MpcError::InvalidInput(InputError::BigMUnbounded {
                    input: m,
                }));
            }
            lo[m] = -down;
            hi[m] = up;
        }
        // λ (2.56): the candidate's extra cost γ Σ ‖K(i) L(i) w‖₁, maximised over the
        // vertices of W (a convex function of w)
        let lambda = if spec.gamma == 0.0 {
            1.0
        } else {
            let vertices = w.vertices()?;
            let mut worst: f64 = 0.0;
            for v in &vertices {
                let s: f64 = (0..n)
                    .map(|i| (&policy.gains[i] * &transitions[i] * v).lp_norm(1))
                    .sum();
                worst = worst.max(s);
            }
            1.0 - spec.gamma * worst
        };
        let mut powers = vec![DMatrix::identity(nx, nx)];
        for _ in 0..=n {
            let next = &sys.a * powers.last().expect("non-empty");
            powers.push(next);
        }
        let input_maps = (0..=n).map(|i| &powers[i] * &sys.b).collect();
        Ok(Self {
            spec: spec.clone(),
            policy,
            transitions,
            outputs,
            target_offsets,
            obstacle_offsets,
            input_rows,
            input_box: (lo, hi),
            lambda,
            powers,
            input_maps,
        })
    }

    /// `N_max` of Theorem 2.4 for an optimal cost `J*(x(0))`: the target is entered in at
    /// most this many steps (`None` if λ ≤ 0).
    pub fn completion_bound(&self, cost: f64) -> Option<usize> {
        (self.lambda > 0.0).then(|| (cost / self.lambda).floor() as usize)
    }

    /// `max aᵀ x(j) + bᵀ u(j)` over the plans from `x0` with inputs in the input box.
    pub(crate) fn reach_max(
        &self,
        x0: &DVector<f64>,
        a: &DVector<f64>,
        b: Option<&DVector<f64>>,
        j: usize,
    ) -> f64 {
        let (lo, hi) = &self.input_box;
        let box_max = |c: &DVector<f64>| -> f64 {
            c.iter()
                .zip(lo.iter().zip(hi.iter()))
                .map(|(ci, (l, h))| (ci * l).max(ci * h))
                .sum()
        };
        let mut v = a.dot(&(&self.powers[j] * x0));
        for i in 0..j {
            v += box_max(&(self.input_maps[j - 1 - i].transpose() * a));
        }
        if let Some(b) = b {
            v += box_max(b);
        }
        v
    }
}

/// One plan of Algorithm 2.2.
#[derive(Debug, Clone, PartialEq)]
pub struct VhPlan {
    /// `N(k)`: the plan enters `Q(N(k)+1)` at step `N(k) + 1`.
    pub arrival: usize,
    pub u: Vec<DVector<f64>>,
    pub x: Vec<DVector<f64>>,
    /// `[obstacle][j − 1][face]`: the avoidance binaries of steps `1..N`.
    pub faces: Vec<Vec<Vec<f64>>>,
    /// Cost (2.49) of the plan.
    pub cost: f64,
}
