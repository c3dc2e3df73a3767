//! Constraint tightening: the output sets `Y(j)` of eq. (2.8), the largest admissible
//! disturbance scaling δ_max of Remark 2.6 (eq. 2.30), and the norm-bound
//! approximation of Remark 2.7.

use crate::error::{dim_err, MpcError, Result, SetError};
use crate::policy::CandidatePolicy;
use crate::sets::{ConvexSet, HPolytope};
use crate::solver::{solve_offline, Cone, ConicProblem, OfflineResult, Triplets};
use nalgebra::{DMatrix, DVector};
use std::sync::Arc;

/// Second-order-cone output constraint `‖S y‖₂ ≤ radius` (e.g. ‖(y3, y4)‖₂ ≤ 0.25 in
/// Section 6.2).
#[derive(Debug, Clone, PartialEq)]
pub struct SocConstraint {
    /// S, `k × Ny`: selects (and weights) the outputs inside the norm.
    pub selector: DMatrix<f64>,
    /// Cone radius (finite, > 0).
    pub radius: f64,
}

/// The output constraint set `Y` (eq. 2.4): a polytope `{y : P y ≤ q}` intersected
/// with second-order cones.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputConstraints {
    /// The polytope `{y : P y ≤ q}` (`Ny` columns, inequalities only).
    pub polytope: HPolytope,
    /// Second-order cones intersected with the polytope (often none).
    pub socs: Vec<SocConstraint>,
}

impl OutputConstraints {
    /// True when `y` leaves the set (a polytope row or a cone) by more than `tol`.
    pub fn violated(&self, y: &DVector<f64>, tol: f64) -> bool {
        self.polytope.violation(y) > tol
            || self
                .socs
                .iter()
                .any(|c| (&c.selector * y).norm() - c.radius > tol)
    }

    /// Y as a polytope alone (no cones).
    pub fn polytopic(polytope: HPolytope) -> Self {
        Self {
            polytope,
            socs: Vec::new(),
        }
    }

    /// Checks Y against `ny` outputs: polytope dimension, no equalities, cone selectors with
    /// `ny` columns and radii finite and > 0.
    pub fn validate(&self, ny: usize) -> Result<()> {
        if self.polytope.dim() != ny {
            return Err(dim_err(
                "output constraint set Y (dimension = rows of C)",
                ny,
                self.polytope.dim(),
            ));
        }
        if self.polytope.e.nrows() > 0 {
            return Err(MpcError::Design(
                "output constraints must be inequalities: an equality on the output cannot hold robustly under disturbances".into(),
            ));
        }
        for (k, s) in self.socs.iter().enumerate() {
            if s.selector.ncols() != ny {
                return Err(dim_err(
                    format!("second-order-cone constraint {k} selector columns"),
                    ny,
                    s.selector.ncols(),
                ));
            }
            if !(s.radius.is_finite() && s.radius > 0.0) {
                return Err(MpcError::OutOfRange {
                    what: format!("second-order-cone constraint {k}: radius"),
                    requirement: "finite and > 0",
                    value: s.radius,
                });
            }
        }
        Ok(())
    }
}

/// How each Pontryagin difference in (2.8) is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TighteningMethod {
    /// Exact support functions (eq. 2.10).
    #[default]
    Exact,
    /// Norm bounds (Remark 2.7): `h_{MW}(p) ≤ Σ_k |(Mᵀp)_k| w̄_k` with `w̄` the
    /// half-widths of W's bounding box. Conservative, cheaper for complex W.
    NormBound,
}

/// The tightened output sets `Y(0..N)`: rows `P` are shared, offsets and cone radii
/// vary with `j` (eq. 2.8).
#[derive(Debug, Clone, PartialEq)]
pub struct TightenedOutputs {
    /// `P`, shared by every `Y(j)` and, in a team, by every subsystem's design (for P
    /// masses it has ~P² rows: one copy, not one per subsystem).
    pub rows: Arc<SharedRows>,
    /// `q(j)` for `j = 0..N`.
    pub offsets: Vec<DVector<f64>>,
    /// `S_k` of each cone, shared by every `Y(j)` (the radii shrink with j).
    pub soc_selectors: Vec<DMatrix<f64>>,
    /// `radii[j][k]`: radius of cone `k` in `Y(j)`.
    pub soc_radii: Vec<Vec<f64>>,
}

impl TightenedOutputs {
    /// Number of sets `N + 1`.
    pub fn len(&self) -> usize {
        self.offsets.len()
    }
    /// True when there are no sets (never for a built design).
    pub fn is_empty(&self) -> bool {
        self.offsets.is_empty()
    }

    /// `Y(j)` as output constraints.
    pub fn set(&self, j: usize) -> OutputConstraints {
        let polytope = HPolytope::new((**self.rows).clone(), self.offsets[j].clone())
            .expect("consistent sizes");
        let socs = self
            .soc_selectors
            .iter()
            .zip(&self.soc_radii[j])
            .map(|(s, &r)| SocConstraint {
                selector: s.clone(),
                radius: r,
            })
            .collect();
        OutputConstraints { polytope, socs }
    }

    /// Largest violation of `Y(j)` by output `y` (≤ 0 means satisfied); the true-constraint
    /// margin of Section 2.5 is the negative of this for `j = 0`.
    pub fn violation(&self, j: usize, y: &DVector<f64>) -> f64 {
        let mut v = f64::NEG_INFINITY;
        // over the nonzeros: a team's pair rows each touch two of its many outputs
        for i in 0..self.rows.nrows() {
            v = v.max(self.rows.nonzeros.row_dot(i, y.as_slice()) - self.offsets[j][i]);
        }
        for (s, &r) in self.soc_selectors.iter().zip(&self.soc_radii[j]) {
            v = v.max((s * y).norm() - r);
        }
        v
    }
}

/// The rows `P` of an output polytope, with their nonzeros by rows for the violation
/// checks; it dereferences to the dense matrix.
#[derive(Debug, Clone, PartialEq)]
pub struct SharedRows {
    dense: DMatrix<f64>,
    nonzeros: crate::linalg::RowNonzeros,
}

impl SharedRows {
    /// `P` and its nonzeros.
    pub fn new(p: DMatrix<f64>) -> Self {
        let nonzeros = crate::linalg::RowNonzeros::of(&p);
        Self { dense: p, nonzeros }
    }
}

impl std::ops::Deref for SharedRows {
    type Target = DMatrix<f64>;
    fn deref(&self) -> &DMatrix<f64> {
        &self.dense
    }
}

/// The tightening of each step, `M_j = (C + D K(j)) L(j)` applied to W, computed once
/// and shared by the tightened sets (2.8) and δ_max (2.30).
#[derive(Debug, Clone, PartialEq)]
pub struct TighteningSteps {
    /// `rows[j][i] = h_{M_j W}(P_i)` (or its norm bound).
    pub rows: Vec<DVector<f64>>,
    /// `cones[j][k] = max_{w∈W} ‖S_k M_j w‖₂` (Remark 2.7).
    pub cones: Vec<Vec<f64>>,
}

/// Computes the per-step tightenings for `j = 0..N−1`.
pub fn tightening_steps(
    c: &DMatrix<f64>,
    d: &DMatrix<f64>,
    policy: &CandidatePolicy,
    l: &[DMatrix<f64>],
    w: &ConvexSet,
    y: &OutputConstraints,
    method: TighteningMethod,
) -> Result<TighteningSteps> {
    let p = &y.polytope.p;
    if l.len() < policy.gains.len() {
        return Err(dim_err(
            "state transition matrices L(j)",
            policy.gains.len(),
            l.len(),
        ));
    }
    let ny = p.ncols();
    if c.nrows() != ny || d.nrows() != ny || w.dim() != c.ncols() {
        return Err(dim_err(
            "tightening: rows of C, D and the dimension of Y",
            ny,
            c.nrows(),
        ));
    }
    let wbar = match method {
        TighteningMethod::NormBound => {
            let (lo, hi) = w.bounding_box()?;
            Some(DVector::from_fn(lo.len(), |i, _| {
                lo[i].abs().max(hi[i].abs())
            }))
        }
        TighteningMethod::Exact => None,
    };
    let mut rows = Vec::with_capacity(policy.gains.len());
    let mut cones = Vec::with_capacity(policy.gains.len());
    let nx = c.ncols();
    for (j, k) in policy.gains.iter().enumerate() {
        let m = (c + d * k) * &l[j];
        // the direction of row i is mᵀ pᵢ; only the outputs this subsystem acts on (the
        // non-zero rows of m) contribute, which keeps a team's design linear in its rows
        // rather than quadratic (P masses have P² rows, each subsystem acts on P of them)
        let acts: Vec<usize> = (0..m.nrows())
            .filter(|&r| m.row(r).iter().any(|&v| v != 0.0))
            .collect();
        let mut s = DVector::zeros(p.nrows());
        let mut dir = DVector::zeros(nx);
        for i in 0..p.nrows() {
            dir.fill(0.0);
            let mut any = false;
            for &r in &acts {
                let a = p[(i, r)];
                if a != 0.0 {
                    any = true;
                    for col in 0..nx {
                        dir[col] += a * m[(r, col)];
                    }
                }
            }
            if !any {
                // the row does not involve this subsystem: h_W(0) = 0
                s[i] = 0.0;
                continue;
            }
            s[i] = match &wbar {
                None => {
                    let h = w.support(&dir)?;
                    if !h.is_finite() {
                        return Err(MpcError::Set(SetError::Other(format!(
                            "support of W is {h} (empty or unbounded W)"
                        ))));
                    }
                    h
                }
                Some(wb) => dir.iter().zip(wb.iter()).map(|(a, b)| a.abs() * b).sum(),
            };
        }
        rows.push(s);
        let mut cs = Vec::with_capacity(y.socs.len());
        for soc in &y.socs {
            cs.push(w.max_norm_of_image(&(&soc.selector * &m))?);
        }
        cones.push(cs);
    }
    Ok(TighteningSteps { rows, cones })
}

impl TighteningSteps {
    /// Tightened output sets `Y(0) = Y`, `Y(j+1) = Y(j) ∼ (C + D K(j)) L(j) W` (eq. 2.8).
    /// Offsets only shrink, so the rows of `P` are shared by every `Y(j)`.
    pub fn output_sets(&self, y: &OutputConstraints) -> TightenedOutputs {
        let mut offsets = vec![y.polytope.q.clone()];
        let mut radii = vec![y.socs.iter().map(|s| s.radius).collect::<Vec<_>>()];
        for (s, cs) in self.rows.iter().zip(&self.cones) {
            offsets.push(offsets.last().expect("non-empty") - s);
            let prev = radii.last().expect("non-empty").clone();
            radii.push(prev.iter().zip(cs).map(|(r, c)| r - c).collect());
        }
        TightenedOutputs {
            rows: Arc::new(SharedRows::new(y.polytope.p.clone())),
            offsets,
            soc_selectors: y.socs.iter().map(|s| s.selector.clone()).collect(),
            soc_radii: radii,
        }
    }

    /// Largest scaling δ of the disturbance set for which `Y(N)` is non-empty (Remark
    /// 2.6, eq. 2.30): `max δ s.t. ∃p: P p + δ s ≤ q, ‖S_k p‖ + δ ρ_k ≤ r_k`, where `s`,
    /// `ρ` are the total tightenings for `W` itself. `W` is the scaled set at δ = 1, so
    /// the design is feasible iff δ_max ≥ 1. Returns `f64::INFINITY` if `W` causes no
    /// tightening. Support functions scale linearly with δ, so no vertex enumeration of
    /// the Minkowski sum in (2.30) is needed.
    pub fn delta_max(&self, y: &OutputConstraints) -> Result<f64> {
        let ny = y.polytope.dim();
        let m = y.polytope.p.nrows();
        let mut s = DVector::zeros(m);
        for v in &self.rows {
            s += v;
        }
        let mut rho = vec![0.0; y.socs.len()];
        for cs in &self.cones {
            for (r, c) in rho.iter_mut().zip(cs) {
                *r += c;
            }
        }
        // variables (p, δ); maximise δ
        let n = ny + 1;
        let cone_rows: usize = y.socs.iter().map(|soc| soc.selector.nrows() + 1).sum();
        let mut a = Triplets::new(m + 1 + cone_rows, n);
        let mut b = Vec::with_capacity(m + 1 + cone_rows);
        a.add_dense(0, 0, &y.polytope.p);
        for i in 0..m {
            a.push(i, ny, s[i]);
            b.push(y.polytope.q[i]);
        }
        a.push(m, ny, -1.0); // δ >= 0
        b.push(0.0);
        let mut cones = vec![Cone::Nonneg(m + 1)];
        let mut r0 = m + 1;
        for (soc, &rk) in y.socs.iter().zip(&rho) {
            // s = (r − ρδ, S p) ∈ SOC:  rows  [0, ρ] x + s0 = r ;  [−S, 0] x + s = 0
            a.push(r0, ny, rk);
            b.push(soc.radius);
            a.add_dense(r0 + 1, 0, &(-&soc.selector));
            b.extend(std::iter::repeat_n(0.0, soc.selector.nrows()));
            cones.push(Cone::SecondOrder(soc.selector.nrows() + 1));
            r0 += soc.selector.nrows() + 1;
        }
        let mut q = vec![0.0; n];
        q[ny] = -1.0;
        let problem = ConicProblem {
            p: Triplets::new(n, n),
            q,
            a,
            b,
            cones,
        };
        match solve_offline(&problem, "delta_max (eq. 2.30)")? {
            OfflineResult::Optimal { x, .. } => Ok(x[ny]),
            OfflineResult::Unbounded => Ok(f64::INFINITY),
            OfflineResult::Infeasible => Ok(0.0),
        }
    }
}

/// The untightened sets `Y(j) = Y` for all `j` (nominal MPC).
pub fn untightened_output_sets(y: &OutputConstraints, horizon: usize) -> TightenedOutputs {
    TightenedOutputs {
        rows: Arc::new(SharedRows::new(y.polytope.p.clone())),
        offsets: vec![y.polytope.q.clone(); horizon + 1],
        soc_selectors: y.socs.iter().map(|s| s.selector.clone()).collect(),
        soc_radii: vec![y.socs.iter().map(|s| s.radius).collect(); horizon + 1],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::PolicySpec;
    use crate::system::double_integrator;

    /// Section 2.5.1: K = [−1, −1.5], W = {Bz : |z| ≤ 0.3}, Y = {‖y‖∞ ≤ 1}.
    #[test]
    fn section_2_5_1_tightened_sets() {
        let (a, b) = double_integrator(1.0);
        let c = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
        let d = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.0]);
        let policy = CandidatePolicy::design(&a, &b, &PolicySpec::Nilpotent, 10).unwrap();
        let l = policy.transition_matrices(&a, &b);
        let w = ConvexSet::image(
            b.clone(),
            ConvexSet::symmetric_box(DVector::from_vec(vec![0.3])),
        )
        .unwrap();
        let y = OutputConstraints::polytopic(
            HPolytope::symmetric_box(&DVector::from_element(3, 1.0)).unwrap(),
        );
        let t = tightening_steps(&c, &d, &policy, &l, &w, &y, TighteningMethod::Exact)
            .unwrap()
            .output_sets(&y);
        assert_eq!(t.len(), 11);
        let expect = |j: usize| -> [f64; 3] {
            match j {
                0 => [1.0, 1.0, 1.0],
                1 => [0.85, 0.7, 0.4],
                _ => [0.7, 0.4, 0.1],
            }
        };
        for j in 0..=10 {
            let e = expect(j);
            for (i, &ei) in e.iter().enumerate() {
                assert!(
                    (t.offsets[j][i] - ei).abs() < 1e-12,
                    "Y({j}) row {i}: {}",
                    t.offsets[j][i]
                );
                assert!((t.offsets[j][i + 3] - ei).abs() < 1e-12);
            }
        }
        // δ_max: Y(N) = {0.7, 0.4, 0.1} at δ = 1 shrinks by (0.3, 0.6, 0.9)/0.3 per unit δ:
        // the input row empties first at δ = 1/0.9.
        let dm = tightening_steps(&c, &d, &policy, &l, &w, &y, TighteningMethod::Exact)
            .unwrap()
            .delta_max(&y)
            .unwrap();
        assert!((dm - 1.0 / 0.9).abs() < 1e-6, "{dm}");
        // the norm bound is conservative here because W = B·[-0.3, 0.3] is a segment
        let tn = tightening_steps(&c, &d, &policy, &l, &w, &y, TighteningMethod::NormBound)
            .unwrap()
            .output_sets(&y);
        for j in 0..=10 {
            for i in 0..6 {
                assert!(tn.offsets[j][i] <= t.offsets[j][i] + 1e-12);
            }
        }
    }

    #[test]
    fn cone_constraints_tighten_by_the_norm_bound() {
        let (a, b) = double_integrator(1.0);
        let c = DMatrix::identity(2, 2);
        let d = DMatrix::zeros(2, 1);
        let policy = CandidatePolicy::design(&a, &b, &PolicySpec::Nilpotent, 3).unwrap();
        let l = policy.transition_matrices(&a, &b);
        let w = ConvexSet::symmetric_box(DVector::from_vec(vec![0.1, 0.1]));
        let y = OutputConstraints {
            polytope: HPolytope::symmetric_box(&DVector::from_element(2, 10.0)).unwrap(),
            socs: vec![SocConstraint {
                selector: DMatrix::identity(2, 2),
                radius: 1.0,
            }],
        };
        let t = tightening_steps(&c, &d, &policy, &l, &w, &y, TighteningMethod::Exact)
            .unwrap()
            .output_sets(&y);
        // step 0: max ‖w‖ = 0.1·√2
        assert!((t.soc_radii[1][0] - (1.0 - 0.1 * 2f64.sqrt())).abs() < 1e-12);
        let dm = tightening_steps(&c, &d, &policy, &l, &w, &y, TighteningMethod::Exact)
            .unwrap()
            .delta_max(&y)
            .unwrap();
        assert!(dm > 1.0 && dm.is_finite());
    }
}
