//! The offline design of variable-horizon MPC (Section 2.6), phase by phase: the input
//! checks, the tightened target sets Q(j) (2.51), the emptiness of Y(j) (2.8), the
//! obstacle offsets (Proposition 2.3), the input box that sizes big-M, and λ (2.56).

use super::VhSpec;
use crate::error::{dim_err, GivenSet, InputError, MpcError, Result, TightenedSet};
use crate::policy::{CandidatePolicy, PolicySpec};
use crate::sets::{ConvexSet, HPolytope};
use crate::tightening::{tightening_steps, OutputConstraints, TightenedOutputs, TighteningMethod};
use nalgebra::{DMatrix, DVector};

/// The spec's own checks: horizon, γ, W, the dimensions of Y and Q, Q non-empty, and
/// controllability for a nilpotent candidate policy.
pub(super) fn validate(spec: &VhSpec) -> Result<()> {
    let sys = &spec.system;
    let (nx, ny) = (sys.nx(), sys.ny());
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
    Ok(())
}

/// The tightened target sets Q(j), j = 0..N+1, of the state itself:
/// Q(j+1) = Q(j) ∼ L(j) W (2.51); each must be non-empty.
pub(super) fn target_offsets(
    spec: &VhSpec,
    policy: &CandidatePolicy,
    transitions: &[DMatrix<f64>],
    w_used: &ConvexSet,
) -> Result<Vec<DVector<f64>>> {
    let sys = &spec.system;
    let (nx, nu) = (sys.nx(), sys.nu());
    let exact = TighteningMethod::Exact;
    // Q(j), j = 0..N+1: the state itself, Q(j+1) = Q(j) ∼ L(j) W
    let identity = DMatrix::identity(nx, nx);
    let q_steps = tightening_steps(
        &identity,
        &DMatrix::zeros(nx, nu),
        policy,
        transitions,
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
    Ok(target_offsets)
}

/// Refuses tightened sets Y(j) of (2.8) that no state and input meet.
pub(super) fn check_constraint_sets(spec: &VhSpec, outputs: &TightenedOutputs) -> Result<()> {
    let sys = &spec.system;
    let n = spec.horizon;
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
    Ok(())
}

/// The obstacle offsets h_f(j) of every face, j = 0..N (Proposition 2.3 with Remark
/// 2.7's outer bound), with the path margin added.
pub(super) fn obstacle_offsets(
    spec: &VhSpec,
    y_policy: &CandidatePolicy,
    transitions: &[DMatrix<f64>],
    w_used: &ConvexSet,
) -> Result<Vec<Vec<DVector<f64>>>> {
    let sys = &spec.system;
    let (nx, nu) = (sys.nx(), sys.nu());
    let exact = TighteningMethod::Exact;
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
                y_policy,
                transitions,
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
    Ok(obstacle_offsets)
}

/// The input rows of Y and the box `(lower, upper)` of the inputs.
pub(super) type InputLimits = (Vec<usize>, (DVector<f64>, DVector<f64>));

/// The input rows of Y (no state part) and the bounding box of the inputs they allow,
/// which sizes big-M; refused when Y does not bound an input.
pub(super) fn input_limits(spec: &VhSpec) -> Result<InputLimits> {
    let sys = &spec.system;
    let nu = sys.nu();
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
    Ok((input_rows, (lo, hi)))
}

/// λ of (2.56).
pub(super) fn cost_decrease(
    spec: &VhSpec,
    policy: &CandidatePolicy,
    transitions: &[DMatrix<f64>],
) -> Result<f64> {
    let n = spec.horizon;
    let w = &spec.disturbance;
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
    Ok(lambda)
}
