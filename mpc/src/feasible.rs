//! The graphical proof of robustness of a design (thesis Section 2.5.3): X_feas,
//! K_feas and `X_next = [A B] K_feas ⊕ W` of a robust MPC design, and the inclusion
//! `X_next ⊆ X_feas` that proves robust feasibility (Theorem 2.1). An analysis after the
//! design: it reads a [`RobustDesign`], which itself uses [`crate::invariant`] for its
//! terminal sets.

use crate::design::RobustDesign;
use crate::error::{MpcError, Result, SetError};
use crate::linalg::hstack;
use crate::sets::HPolytope;
use nalgebra::{DMatrix, DVector};

/// The sets of the graphical robustness proof (Section 2.5.3).
#[derive(Debug, Clone, PartialEq)]
pub struct FeasibleSets {
    /// `(x, U)` pairs satisfying (2.7a)–(2.7e), `U = (u(0), …, u(N))`.
    pub constraints: HPolytope,
    /// Feasible initial states.
    pub x_feas: HPolytope,
    /// Feasible (state, first control) pairs.
    pub k_feas: HPolytope,
    /// `[A B] K_feas ⊕ W`: every state reachable in one step.
    pub x_next: HPolytope,
}

/// Containment tolerance of the graphical proof's inclusions.
const INCLUSION_TOL: f64 = 1e-7;

impl FeasibleSets {
    /// `X_next ⊆ X_feas`: robust feasibility, graphically (Theorem 2.1).
    pub fn next_subset_feasible(&self) -> Result<bool> {
        self.x_feas.contains_polytope(&self.x_next, INCLUSION_TOL)
    }

    /// `X_feas ⊆ outer` (e.g. C∞ of [`control_invariant`]: no feasible set is larger).
    pub fn feasible_within(&self, outer: &HPolytope) -> Result<bool> {
        outer.contains_polytope(&self.x_feas, INCLUSION_TOL)
    }
}

/// C∞, the maximal robust control invariant set of the design's system in its original
/// constraints Y under its W (Remark 2.2): the largest set any robust MPC design of this
/// system can keep feasible.
pub fn control_invariant(
    design: &RobustDesign,
    max_iterations: usize,
) -> Result<crate::invariant::InvariantSet> {
    let s = &design.system;
    crate::invariant::mrci(
        &s.a,
        &s.b,
        &s.c,
        &s.d,
        &design.constraints.polytope,
        &design.disturbance,
        max_iterations,
    )
}

/// X_feas, K_feas and X_next of a polytopic robust MPC design.
pub fn feasible_sets(design: &RobustDesign) -> Result<FeasibleSets> {
    let sys = &design.system;
    let (nx, nu) = (sys.nx(), sys.nu());
    let n = design.horizon;
    let out = &design.outputs;
    if !out.soc_selectors.is_empty() {
        return Err(MpcError::Set(SetError::Other(
            "feasible sets are computed for polytopic constraints only (this design has second-order cones)".into(),
        )));
    }
    let nv = nx + nu * (n + 1);
    // x(j) = Φ(j) x + Γ(j) U as rows over (x, U)
    let mut xj = DMatrix::zeros(nx, nv);
    xj.view_mut((0, 0), (nx, nx)).fill_with_identity();
    let (mut rows, mut rhs): (Vec<DMatrix<f64>>, Vec<f64>) = (Vec::new(), Vec::new());
    for j in 0..=n {
        let mut uj = DMatrix::zeros(nu, nv);
        uj.view_mut((0, nx + j * nu), (nu, nu)).fill_with_identity();
        let yj = &sys.c * &xj + &sys.d * &uj;
        rows.push(&**out.rows * yj);
        rhs.extend(out.offsets[j].iter());
        xj = &sys.a * &xj + &sys.b * &uj;
    }
    let tf = &design.terminal.polytope;
    rows.push(&tf.p * &xj);
    rhs.extend(tf.q.iter());
    let p = crate::linalg::vstack(&rows.iter().collect::<Vec<_>>());
    let constraints =
        HPolytope::with_equalities(p, DVector::from_vec(rhs), &tf.e * &xj, tf.f.clone())?;
    let k_feas = constraints.project(&(0..nx + nu).collect::<Vec<_>>())?;
    let x_feas = k_feas.project(&(0..nx).collect::<Vec<_>>())?;
    let reach = k_feas.image(&hstack(&[&sys.a, &sys.b]))?;
    let x_next = reach.minkowski_sum_set(&design.disturbance)?;
    Ok(FeasibleSets {
        constraints,
        x_feas,
        k_feas,
        x_next,
    })
}
