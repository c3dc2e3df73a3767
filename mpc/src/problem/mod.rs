//! The robust MPC optimisation P(x, Y, W) of eqs. (2.6)–(2.7).
//!
//! Decision variables are the inputs `U = (u(k|k) … u(k+N|k))`, the predicted states
//! that the [`Formulation`] keeps as variables, and slack variables for one-norm costs.
//! By default states are eliminated (condensed: `x(k+j|k) = Φ_j x + Γ_j U`). The
//! constraint matrix and the Hessian are built once; a new measured state only changes
//! the right-hand side `b = b₀ + B_x x` and the linear cost `q = Q_x x`, which are
//! updated in place (no re-factorisation of the problem structure).

mod build;
mod offsets;
mod parametric;
mod rows;

pub use parametric::ParametricProgram;

use crate::cost::StageCost;
use crate::design::RobustDesign;
use crate::error::Result;
use crate::solver::ConicProblem;
use nalgebra::{DMatrix, DVector};

/// A plan over the horizon: inputs `u(k+j|k)`, `j = 0..N`; states `x(k+j|k)`,
/// `j = 0..N+1`; outputs `y(k+j|k)`, `j = 0..N`.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Inputs `u(k+j|k)`, j = 0..N.
    pub u: Vec<DVector<f64>>,
    /// Predicted states `x(k+j|k)`, j = 0..N+1 (`x[0]` is the measured state).
    pub x: Vec<DVector<f64>>,
    /// Predicted outputs `y(k+j|k) = C x(k+j|k) + D u(k+j|k)`, j = 0..N.
    pub y: Vec<DVector<f64>>,
    /// Σ_{j=0}^{N} ℓ(u(k+j|k), x(k+j|k)).
    pub cost: f64,
}

impl Plan {
    /// Completes states, outputs and cost from the initial state and the inputs.
    pub fn from_inputs(
        design: &RobustDesign,
        cost: &StageCost,
        x0: &DVector<f64>,
        u: Vec<DVector<f64>>,
    ) -> Plan {
        let sys = &design.system;
        let mut x = Vec::with_capacity(u.len() + 1);
        let mut y = Vec::with_capacity(u.len());
        let mut total = 0.0;
        x.push(x0.clone());
        for uj in &u {
            let xj = x.last().expect("non-empty");
            y.push(sys.output(xj, uj));
            total += cost.stage(xj, uj);
            let next = sys.step(xj, uj);
            x.push(next);
        }
        Plan {
            u,
            x,
            y,
            cost: total,
        }
    }
}

/// The condensed problem with its state-dependent data maps.
#[derive(Debug, Clone)]
pub struct MpcProblem {
    /// Problem data for `x = 0` (b₀, q = 0).
    pub conic: ConicProblem,
    b0: DVector<f64>,
    bx: DMatrix<f64>,
    /// The nonzeros of `bx` by rows: a subproblem's rows each read a few entries of θ.
    bx_rows: crate::linalg::RowNonzeros,
    qx: DMatrix<f64>,
    /// Constraints that involve no decision variable (e.g. the position part of
    /// `y(k|k) ∈ Y(0)`): `S x ≤ s` must hold for the measured state itself.
    state_rows: DMatrix<f64>,
    state_offsets: DVector<f64>,
    state_cones: Vec<(DMatrix<f64>, f64)>,
    nu: usize,
    horizon: usize,
    formulation: Formulation,
    /// Length of each output offset `ỹ(j)` when built with offsets, else 0.
    offset_width: usize,
    /// Columns of the full parameter vector θ = (x, ỹ(0..N)) kept in `bx`, `state_rows`,
    /// `state_cones` (all of x, and the ỹ entries some row uses).
    theta_cols: Vec<usize>,
}

/// Redundant-row pruning runs only on problems with at most this many candidate rows.
pub const PRUNE_MAX_ROWS: usize = 400;

/// How predicted states enter the problem. Every choice gives the same optimum; they
/// differ in sparsity and therefore in speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Formulation {
    /// Condensed, but with the terminal state lifted into a variable when the terminal
    /// set has more than 4 · nx rows (the passive aperture has
    /// hundreds; each then touches nx variables instead of the whole input sequence).
    #[default]
    Auto,
    /// All states eliminated: `x(k+j|k) = Φ_j x + Γ_j U`.
    Condensed,
    /// Condensed, terminal state `x(k+N+1|k)` lifted into a variable.
    LiftedTerminal,
    /// Every predicted state is a variable, linked by the dynamics (2.7a) as equalities.
    Sparse,
}

/// The most dense coefficients a problem build may hold at once (10⁹ f64, 8 GB; the
/// initial centralized problem of 100 masses needs 2.7·10⁸).
pub const MAX_BUILD_ENTRIES: u128 = 1_000_000_000;

impl MpcProblem {
    /// Builds the problem with the automatic formulation.
    pub fn build(design: &RobustDesign, cost: &StageCost) -> Result<Self> {
        Self::build_with(design, cost, Formulation::Auto)
    }

    /// Builds the problem P(x, Y, W) once. Output and (non-lifted) terminal rows that are
    /// redundant for every state are pruned first, in the condensed (x, U) space; the
    /// surviving rows are then written in the chosen formulation.
    pub fn build_with(
        design: &RobustDesign,
        cost: &StageCost,
        formulation: Formulation,
    ) -> Result<Self> {
        build::build(design, cost, formulation, false)
    }

    /// Builds the problem with *output offsets*: known data `ỹ(j)`, `j = 0..N`, added to
    /// the predicted outputs in every output constraint, `y(k+j|k) + ỹ(j) ∈ Y(j)`. This is
    /// the form of the DMPC subproblem (4.11e), where `ỹ` carries the other subsystems'
    /// plans (4.12). Rows are pruned only if redundant for every state *and* every `ỹ`.
    pub fn build_with_offsets(
        design: &RobustDesign,
        cost: &StageCost,
        formulation: Formulation,
    ) -> Result<Self> {
        build::build(design, cost, formulation, true)
    }

    /// The formulation actually used (`Auto` resolved).
    pub fn formulation(&self) -> Formulation {
        self.formulation
    }

    /// Number of decision variables (inputs, lifted states, one-norm slacks).
    pub fn num_vars(&self) -> usize {
        self.conic.num_vars()
    }
    /// Number of constraint rows of the conic problem.
    pub fn num_rows(&self) -> usize {
        self.conic.num_rows()
    }

    /// Writes `b = b₀ + B_x x` into `out`.
    pub fn rhs_into(&self, x: &DVector<f64>, out: &mut [f64]) {
        let nx = x.len();
        for (i, o) in out.iter_mut().enumerate() {
            let mut v = self.b0[i];
            for c in 0..nx {
                v += self.bx[(i, c)] * x[c];
            }
            *o = v;
        }
    }

    /// True when built by [`MpcProblem::build_with_offsets`].
    pub fn has_output_offsets(&self) -> bool {
        self.offset_width > 0
    }

    /// Team output rows `i` whose offset ỹ(j)_i enters some constraint row or cone of
    /// this subproblem, for any j (ascending; empty without offsets). `nx` is the
    /// subsystem's state dimension. These are the rows it must receive (Remark 4.2).
    pub fn offset_rows(&self, nx: usize) -> Vec<usize> {
        let ny = self.offset_width;
        if ny == 0 {
            return Vec::new();
        }
        let mut rows: Vec<usize> = self
            .theta_cols
            .iter()
            .filter(|&&c| c >= nx)
            .map(|&c| (c - nx) % ny)
            .collect();
        rows.sort_unstable();
        rows.dedup();
        rows
    }

    /// The parameter vector θ = (x, ỹ(0), …, ỹ(N)), checking sizes.
    fn theta(&self, x: &DVector<f64>, offsets: &[DVector<f64>]) -> Result<DVector<f64>> {
        let ny = self.offset_width;
        if ny == 0 {
            return Err(crate::MpcError::Design(
                "this problem was built without output offsets (use build_with_offsets)".into(),
            ));
        }
        if offsets.len() != self.horizon + 1 || offsets.iter().any(|o| o.len() != ny) {
            return Err(crate::error::dim_err(
                "output offsets ỹ(0..N)",
                format!("{} vectors of length {ny}", self.horizon + 1),
                format!("{} vectors", offsets.len()),
            ));
        }
        let nx = x.len();
        Ok(DVector::from_iterator(
            self.theta_cols.len(),
            self.theta_cols.iter().map(|&c| {
                if c < nx {
                    x[c]
                } else {
                    offsets[(c - nx) / ny][(c - nx) % ny]
                }
            }),
        ))
    }

    /// Writes `b = b₀ + B_θ (x, ỹ)` into `out` for a problem built with output offsets:
    /// the constraints become `y(k+j|k) + ỹ(j) ∈ Y(j)` (4.11e).
    pub fn rhs_with_offsets_into(
        &self,
        x: &DVector<f64>,
        offsets: &[DVector<f64>],
        out: &mut [f64],
    ) -> Result<()> {
        let t = self.theta(x, offsets)?;
        if out.len() != self.b0.len() {
            return Err(crate::error::dim_err(
                "right-hand side",
                self.b0.len(),
                out.len(),
            ));
        }
        // over the nonzeros of B_θ only: each row reads a few of θ's entries, and the
        // dense product was most of a 24-mass subproblem's step
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.b0[i] + self.bx_rows.row_dot(i, t.as_slice());
        }
        Ok(())
    }

    /// [`MpcProblem::state_violation`] with output offsets.
    pub fn state_violation_with_offsets(
        &self,
        x: &DVector<f64>,
        offsets: &[DVector<f64>],
    ) -> Result<f64> {
        let t = self.theta(x, offsets)?;
        Ok(self.state_violation_theta(&t))
    }

    /// Writes `q = q₀ + Q_x x` into `out` (`q₀` is in the last column of the stored map).
    pub fn linear_cost_into(&self, x: &DVector<f64>, out: &mut [f64]) {
        let nx = x.len();
        for (i, o) in out.iter_mut().enumerate() {
            let mut s = self.qx[(i, nx)];
            for c in 0..nx {
                s += self.qx[(i, c)] * x[c];
            }
            *o = s;
        }
    }

    /// True when the linear cost depends on the state (quadratic costs).
    pub fn cost_depends_on_state(&self) -> bool {
        let nx = self.qx.ncols() - 1;
        self.qx.columns(0, nx).amax() > 0.0
    }

    /// Largest violation of the constraints that involve only the measured state
    /// (≤ 0 when all hold).
    pub fn state_violation(&self, x: &DVector<f64>) -> f64 {
        if self.bx.ncols() == x.len() {
            return self.state_violation_theta(x);
        }
        let mut t = DVector::zeros(self.bx.ncols());
        t.rows_mut(0, x.len()).copy_from(x);
        self.state_violation_theta(&t)
    }

    fn state_violation_theta(&self, t: &DVector<f64>) -> f64 {
        let mut v = f64::NEG_INFINITY;
        if self.state_rows.nrows() > 0 {
            let s = &self.state_rows * t - &self.state_offsets;
            v = v.max(s.max());
        }
        for (m, r) in &self.state_cones {
            v = v.max((m * t).norm() - r);
        }
        v
    }

    /// The inputs of the plan from a solution vector.
    pub fn inputs(&self, sol: &[f64]) -> Vec<DVector<f64>> {
        (0..=self.horizon)
            .map(|j| DVector::from_column_slice(&sol[j * self.nu..(j + 1) * self.nu]))
            .collect()
    }
}
