//! Robust convergence (Theorem 2.2): the bounds α (2.35), β (2.36) and the set
//! `X_C = {x : ‖x‖_Q ≤ α + β}` (2.34) that the state is guaranteed to enter.
//!
//! Norms: for a one-norm cost, `‖v‖_Q = ‖Q v‖₁`; for a quadratic cost the theorem needs a
//! norm, so the weighted two-norm `‖v‖_Q = √(vᵀQv)` is used (the result then holds for
//! the cost `‖u‖_R + ‖x‖_Q`, the square root of each quadratic term).
//!
//! With a quadratic stage cost `xᵀQx + uᵀRu` (what the controller minimises) the
//! triangle-inequality step (2.40) does not hold, so Theorem 2.2 does not apply; the
//! bounds are then reported with `guaranteed = false` (thesis slip: (2.33) calls the
//! quadratic forms norms).
//!
//! Index range: (2.35) sums `i = 0..N`. The proof's (2.39) writes the step-N state of
//! the candidate as `x*(N+1|k)`, but by (2.15c) it is `x*(N+1|k) + L(N)w`; the extra
//! terms `‖L(N)w‖_Q + ‖κ(L(N)w)‖_R` are exactly the `i = N` term of (2.35) with
//! `K(N) := K_f` for a linear terminal law (0 for κ = 0). So (2.35) as printed is right
//! and the proof has the slip; with a nilpotent policy the term vanishes.

use crate::cost::StageCost;
use crate::design::RobustDesign;
use crate::error::{MpcError, Result, SetError, SizeLimit};
use crate::linalg::row;
use crate::sets::HPolytope;
use crate::solver::{solve_lp, OfflineResult};
use crate::terminal::TerminalLaw;
use nalgebra::{DMatrix, DVector};

/// α, β and whether β is exact or an upper bound.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ConvergenceBounds {
    /// α (2.35): the largest cost of the correction policy over `w ∈ W`.
    pub alpha: f64,
    /// β (2.36): the largest one-step cost `‖x‖_Q + ‖κ(x)‖_R` over `x ∈ X_F` (or an upper bound).
    pub beta: f64,
    /// False when β is an upper bound (two-norm costs on a non-trivial terminal set).
    pub beta_exact: bool,
    /// False for quadratic costs, where Theorem 2.2 does not apply (see module docs).
    pub guaranteed: bool,
}

/// Weighted norm `‖v‖_M` in the sense above.
fn weighted_norm(cost: &StageCost, m: &DMatrix<f64>, v: &DVector<f64>) -> f64 {
    match cost {
        StageCost::OneNorm { .. } => (m * v).lp_norm(1),
        StageCost::Quadratic { .. } => (v.transpose() * m * v)[0].max(0.0).sqrt(),
    }
}

fn weights(cost: &StageCost) -> (&DMatrix<f64>, &DMatrix<f64>) {
    match cost {
        StageCost::OneNorm { q, r } | StageCost::Quadratic { q, r } => (q, r),
    }
}

/// α (2.35): largest correction-policy cost `Σ_i ‖K(i)L(i)w‖_R + ‖L(i)w‖_Q` over
/// `w ∈ W`. The sum is convex in `w`, so the maximum is at a vertex of W.
pub fn alpha(design: &RobustDesign, cost: &StageCost) -> Result<f64> {
    let (q, r) = weights(cost);
    let verts = design.disturbance.vertices().map_err(|e| {
        MpcError::Set(SetError::Other(format!(
            "alpha (2.35) needs the vertices of W: {e}"
        )))
    })?;
    let n = design.horizon;
    let l_n = &design.transitions[n];
    // K(N) := the terminal law's gain (see module docs)
    let k_n =
        match &design.terminal.law {
            TerminalLaw::Zero => DMatrix::zeros(design.system.nu(), design.system.nx()),
            TerminalLaw::Linear(k) => k.clone(),
            TerminalLaw::Implicit if crate::linalg::max_abs(l_n) == 0.0 => {
                DMatrix::zeros(design.system.nu(), design.system.nx())
            }
            TerminalLaw::Implicit => return Err(MpcError::Design(
                "alpha (2.35) needs K(N): give the terminal polytope a gain K_f (L(N) is not zero)"
                    .into(),
            )),
        };
    let mut best = 0.0_f64;
    for w in &verts {
        let mut s = 0.0;
        for i in 0..=n {
            let k = if i < n { &design.policy.gains[i] } else { &k_n };
            let lw = &design.transitions[i] * w;
            s += weighted_norm(cost, r, &(k * &lw)) + weighted_norm(cost, q, &lw);
        }
        best = best.max(s);
    }
    Ok(best)
}

/// β (2.36): largest cost `‖x‖_Q + ‖κ(x)‖_R` of one step in the terminal set. Zero for
/// the origin. Otherwise the maximum of a convex function over the polytope X_F is
/// found with one LP per sign pattern of the one-norm (exact for one-norm costs; for
/// two-norm costs the one-norm of the square-root weights gives an upper bound).
pub fn beta(design: &RobustDesign, cost: &StageCost) -> Result<(f64, bool)> {
    let tf = &design.terminal;
    let nx = design.system.nx();
    // The origin: X_F = {0}.
    if tf.polytope.p.nrows() == 0
        && tf.polytope.e.nrows() == nx
        && crate::linalg::rank(&tf.polytope.e) == nx
        && tf.polytope.f.amax() == 0.0
    {
        return Ok((0.0, true));
    }
    let kf = match &tf.law {
        TerminalLaw::Zero => DMatrix::zeros(design.system.nu(), nx),
        TerminalLaw::Linear(k) => k.clone(),
        TerminalLaw::Implicit => {
            return Err(MpcError::Design(
                "beta (2.36) needs a known terminal law κ: give the terminal polytope a gain"
                    .into(),
            ))
        }
    };
    let (q, r) = weights(cost);
    let (qm, rm, exact) = match cost {
        StageCost::OneNorm { .. } => (q.clone(), r.clone(), true),
        StageCost::Quadratic { .. } => (sqrt_psd(q), sqrt_psd(r), false),
    };
    // rows of the combined linear map x ↦ (Q x, R K_f x), dropping zero rows
    let map = crate::linalg::vstack(&[&qm, &(&rm * &kf)]);
    let rows: Vec<DVector<f64>> = (0..map.nrows())
        .map(|i| row(&map, i))
        .filter(|v| v.amax() > 0.0)
        .collect();
    if rows.len() > 16 {
        return Err(MpcError::TooLarge(SizeLimit::BetaSignPatterns {
            rows: rows.len(),
        }));
    }
    if rows.is_empty() {
        return Ok((0.0, exact));
    }
    let mut best = 0.0_f64;
    for mask in 0..(1usize << rows.len()) {
        let mut c = DVector::zeros(nx);
        for (b, rw) in rows.iter().enumerate() {
            if mask >> b & 1 == 1 {
                c += rw;
            } else {
                c -= rw;
            }
        }
        let neg: Vec<f64> = c.iter().map(|v| -v).collect();
        match solve_lp(
            &neg,
            &tf.polytope.p,
            tf.polytope.q.as_slice(),
            &tf.polytope.e,
            tf.polytope.f.as_slice(),
            "beta (2.36)",
        )? {
            OfflineResult::Optimal { objective, .. } => best = best.max(-objective),
            OfflineResult::Unbounded => {
                return Err(MpcError::Design(
                    "beta (2.36): the terminal set is unbounded".into(),
                ))
            }
            OfflineResult::Infeasible => {
                return Err(MpcError::Design(
                    "beta (2.36): the terminal set is empty".into(),
                ))
            }
        }
    }
    Ok((best, exact))
}

fn sqrt_psd(m: &DMatrix<f64>) -> DMatrix<f64> {
    let e = m.clone().symmetric_eigen();
    let d = DMatrix::from_diagonal(&e.eigenvalues.map(|v| v.max(0.0).sqrt()));
    &e.eigenvectors * d * e.eigenvectors.transpose()
}

/// α and β together.
pub fn convergence_bounds(design: &RobustDesign, cost: &StageCost) -> Result<ConvergenceBounds> {
    let a = alpha(design, cost)?;
    let (b, exact) = beta(design, cost)?;
    let guaranteed = matches!(cost, StageCost::OneNorm { .. });
    Ok(ConvergenceBounds {
        alpha: a,
        beta: b,
        beta_exact: exact,
        guaranteed,
    })
}

/// True when `x ∈ X_C` (2.34).
pub fn in_convergence_set(cost: &StageCost, bounds: &ConvergenceBounds, x: &DVector<f64>) -> bool {
    let (q, _) = weights(cost);
    weighted_norm(cost, q, x) <= bounds.alpha + bounds.beta
}

/// `X_C` as an H-polytope for one-norm costs (one row per sign pattern of `Q`'s rows),
/// e.g. the diamond of Fig. 2-11.
pub fn convergence_set_polytope(cost: &StageCost, bounds: &ConvergenceBounds) -> Result<HPolytope> {
    let StageCost::OneNorm { q, .. } = cost else {
        return Err(MpcError::Design(
            "X_C is a polytope only for one-norm costs".into(),
        ));
    };
    let rows: Vec<DVector<f64>> = (0..q.nrows())
        .map(|i| row(q, i))
        .filter(|v| v.amax() > 0.0)
        .collect();
    if rows.len() > 16 {
        return Err(MpcError::TooLarge(SizeLimit::XcRows));
    }
    let n = q.ncols();
    let count = 1usize << rows.len();
    let mut p = DMatrix::zeros(count, n);
    for mask in 0..count {
        let mut c = DVector::zeros(n);
        for (b, rw) in rows.iter().enumerate() {
            if mask >> b & 1 == 1 {
                c += rw;
            } else {
                c -= rw;
            }
        }
        p.set_row(mask, &c.transpose());
    }
    HPolytope::new(p, DVector::from_element(count, bounds.alpha + bounds.beta))
}
