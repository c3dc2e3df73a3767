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

use crate::error::Result;
use crate::policy::{CandidatePolicy, PolicySpec};
use crate::sets::{ConvexSet, HPolytope};
use crate::system::LinearSystem;
use crate::tightening::{tightening_steps, OutputConstraints, TightenedOutputs, TighteningMethod};
use nalgebra::{DMatrix, DVector};

mod controller;
mod design;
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
    /// E: maps the state to the avoidance output `z = E x` (e.g. the positions), `Nz × Nx`.
    pub map: DMatrix<f64>,
    /// The obstacles `{z : G z ≤ h}`, full-dimensional polytopes in z.
    pub list: Vec<HPolytope>,
    /// Added to every face at every plan step (and asked of the current position): the
    /// most the true path can leave the chord between two samples, `⅛ |a|_max T²`, so
    /// that the path itself, not only its chords, stays clear. 0 checks the chords.
    pub path_margin: f64,
}

/// What the designer chooses (Sections 2.6.1, 2.6.3).
#[derive(Debug, Clone, PartialEq)]
pub struct VhSpec {
    /// The prediction model (A, B, C, D) of (2.1), (2.3).
    pub system: LinearSystem,
    /// Disturbance set W (2.2).
    pub disturbance: ConvexSet,
    /// `Y`: polytopic output constraints.
    pub constraints: HPolytope,
    /// `Q`: the target set, in the states.
    pub target: HPolytope,
    /// `N`: the longest arrival the MILP considers.
    pub horizon: usize,
    /// Candidate policy K(j) for the tightening (2.8), (2.51) and the candidate (2.52).
    pub policy: PolicySpec,
    /// `γ`: weight of `‖u‖₁` in (2.47).
    pub gamma: f64,
    /// Obstacles to avoid (Remark 2.10), if any.
    pub obstacles: Option<Obstacles>,
    /// `false`: nominal variable-horizon MPC (no tightening) for comparison.
    pub robust: bool,
}

/// The offline part of Algorithm 2.2.
#[derive(Debug, Clone, PartialEq)]
pub struct VhDesign {
    /// The specification the design was made from.
    pub spec: VhSpec,
    /// The candidate policy gains `K(0..N)` (N + 1 steps, for `L(0..N+1)`).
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
    /// Validates the specification and computes `L(j)`, `Y(j)`, `Q(j)`, the obstacle margins,
    /// the input box and λ; errors if a tightened set is empty or Y does not bound the inputs.
    pub fn new(spec: &VhSpec) -> Result<Self> {
        design::validate(spec)?;
        let sys = &spec.system;
        let (nx, n) = (sys.nx(), spec.horizon);
        let policy = CandidatePolicy::design(&sys.a, &sys.b, &spec.policy, n + 1)?;
        let transitions = policy.transition_matrices(&sys.a, &sys.b);
        let y = OutputConstraints::polytopic(spec.constraints.clone());
        let zero_w = ConvexSet::Point(DVector::zeros(nx));
        let w_used = if spec.robust {
            &spec.disturbance
        } else {
            &zero_w
        };
        // Y(j), j = 0..N
        let y_policy = CandidatePolicy {
            gains: policy.gains[..n].to_vec(),
        };
        let outputs = tightening_steps(
            &sys.c,
            &sys.d,
            &y_policy,
            &transitions,
            w_used,
            &y,
            TighteningMethod::Exact,
        )?
        .output_sets(&y);
        let target_offsets = design::target_offsets(spec, &policy, &transitions, w_used)?;
        design::check_constraint_sets(spec, &outputs)?;
        let obstacle_offsets = design::obstacle_offsets(spec, &y_policy, &transitions, w_used)?;
        let (input_rows, input_box) = design::input_limits(spec)?;
        let lambda = design::cost_decrease(spec, &policy, &transitions)?;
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
            input_box,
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
    /// Inputs `u(k+j|k)`, j = 0..N (the whole horizon, also after the arrival).
    pub u: Vec<DVector<f64>>,
    /// States `x(k+j|k)`, j = 0..N+1.
    pub x: Vec<DVector<f64>>,
    /// `[obstacle][j − 1][face]`: the avoidance binaries of steps `1..N`.
    pub faces: Vec<Vec<Vec<f64>>>,
    /// Cost (2.49) of the plan.
    pub cost: f64,
}
