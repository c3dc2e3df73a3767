//! Robust MPC with imperfect state information (thesis Section 3.2.1–3.2.3,
//! Algorithm 3.1): a finite-memory estimator (3.13)–(3.16), its error set (3.19), the
//! effective process noise of the estimate dynamics (3.5) bounded either simply (3.7)
//! or with the correlations the estimator creates (3.20), and the constraint set
//! tightened for the estimation error (3.8).
//!
//! Conventions: the process noise enters the state directly, `x⁺ = A x + B u + w`,
//! `w ∈ W` (as everywhere in this crate; the thesis's T and Q of (3.13), (3.17) are
//! written for that); measurements `z = F x + v`, `v ∈ V`; `N_m` measurements per
//! estimate.
//!
//! **Derivation of (3.20)**, because the extracted index ranges do not fit the block
//! sizes. Write (3.18) as `e(k) = G v(k−N_m+1; k) + H w(k−N_m+1; k−1)` with
//! `G = A^{N_m−1} R†` (N_m blocks of v) and `H = A^{N_m−1} R† T − Q` (N_m − 1 blocks of w).
//! Then `e(k+1) = G v(k−N_m+2; k+1) + H w(k−N_m+2; k)`, and the effective noise (3.5)
//! `w̃(k) = w(k) + e(k+1) − A e(k)` is, over the independent stacks
//! `v(k−N_m+1; k+1)` (N_m + 1 blocks) and `w(k−N_m+1; k)` (N_m blocks),
//!
//! `w̃ = ([−A G | 0] + [0 | G]) v(k−N_m+1; k+1) + ([−A H | 0] + [0 | H] + [0 ⋯ 0 | I]) w(k−N_m+1; k)`.
//!
//! This matches the thesis's P̃ and Q̃ block for block, with the w stack starting at
//! k − N_m + 1 (the extracted text writes `w(k − N_m; k)`, one block too many).

use crate::error::{dim_err, MpcError, Result, StructureDefect, TightenedSet};
use crate::linalg::{mat_pow, pinv, rank};
use crate::sets::{ConvexSet, HPolytope};
use crate::tightening::OutputConstraints;
use nalgebra::{DMatrix, DVector};

/// The finite-memory estimator of Section 3.2.2 and its error maps.
#[derive(Debug, Clone, PartialEq)]
pub struct FiniteMemoryEstimator {
    /// `N_m`: the number of measurements per estimate.
    pub memory: usize,
    /// (3.13): `R` (stacked `F A^i`), `S` (inputs), `T` (process noise).
    pub r: DMatrix<f64>,
    /// (3.13): `S`, `N_m·Nz × (N_m−1)·Nu`, maps the controls `u(k−N_m+1; k−1)` into the
    /// stacked measurements.
    pub s: DMatrix<f64>,
    /// (3.13): `T`, `N_m·Nz × (N_m−1)·Nx`, maps the process noise `w(k−N_m+1; k−1)` into the
    /// stacked measurements.
    pub t: DMatrix<f64>,
    /// (3.15), (3.17): `P = [A^{N_m−2}B ⋯ B]`, `Q = [A^{N_m−2} ⋯ I]`.
    pub p: DMatrix<f64>,
    /// (3.17): `Q = [A^{N_m−2} ⋯ I]`, maps the process noise stack into the true `x(k)`.
    pub q: DMatrix<f64>,
    /// (3.16): `x̂(k) = gain_z z(k−N_m+1; k) + gain_u u(k−N_m+1; k−1)`.
    pub gain_z: DMatrix<f64>,
    /// (3.16): `P − A^{N_m−1} R† S`, applied to the stacked controls.
    pub gain_u: DMatrix<f64>,
    /// (3.18): `e(k) = G v(…) + H w(…)`.
    pub g: DMatrix<f64>,
    /// (3.18): `H = A^{N_m−1} R† T − Q`, maps the process-noise stack `w(k−N_m+1; k−1)` into `e(k)`.
    pub h: DMatrix<f64>,
    /// The state matrix A, for the effective process noise (3.5), (3.7), (3.20).
    pub a: DMatrix<f64>,
}

impl FiniteMemoryEstimator {
    /// Builds the estimator for `N_m = memory` measurements; needs (A, F) observable
    /// within N_m steps (R of full column rank).
    pub fn new(
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        f: &DMatrix<f64>,
        memory: usize,
    ) -> Result<Self> {
        let (nx, nu, nz) = (a.nrows(), b.ncols(), f.nrows());
        if a.ncols() != nx || b.nrows() != nx || f.ncols() != nx {
            return Err(dim_err(
                "estimator A, B, F",
                format!("A {nx}x{nx}, B {nx}xnu, F nzx{nx}"),
                format!(
                    "A {}x{}, B {}x{}, F {}x{}",
                    a.nrows(),
                    a.ncols(),
                    b.nrows(),
                    b.ncols(),
                    f.nrows(),
                    f.ncols()
                ),
            ));
        }
        if memory == 0 {
            return Err(MpcError::Design(
                "the finite-memory estimator needs N_m >= 1 measurements".into(),
            ));
        }
        let m = memory;
        let mut r = DMatrix::zeros(m * nz, nx);
        let mut s = DMatrix::zeros(m * nz, (m - 1) * nu);
        let mut t = DMatrix::zeros(m * nz, (m - 1) * nx);
        for i in 0..m {
            r.view_mut((i * nz, 0), (nz, nx))
                .copy_from(&(f * mat_pow(a, i)));
            for j in 0..i {
                // z(i) depends on u(j), w(j) for j < i through F A^{i−1−j}
                let fa = f * mat_pow(a, i - 1 - j);
                s.view_mut((i * nz, j * nu), (nz, nu)).copy_from(&(&fa * b));
                t.view_mut((i * nz, j * nx), (nz, nx)).copy_from(&fa);
            }
        }
        if rank(&r) < nx {
            return Err(MpcError::Structure(StructureDefect::Unobservable {
                measurements: m,
                rank: rank(&r),
                states: nx,
            }));
        }
        let r_pinv = pinv(&r);
        let mut p = DMatrix::zeros(nx, (m - 1) * nu);
        let mut q = DMatrix::zeros(nx, (m - 1) * nx);
        for j in 0..m.saturating_sub(1) {
            let ap = mat_pow(a, m - 2 - j);
            p.view_mut((0, j * nu), (nx, nu)).copy_from(&(&ap * b));
            q.view_mut((0, j * nx), (nx, nx)).copy_from(&ap);
        }
        let am = mat_pow(a, m - 1);
        let g = &am * &r_pinv;
        let gain_u = &p - &g * &s;
        let h = &g * &t - &q;
        Ok(Self {
            memory: m,
            r,
            s,
            t,
            p,
            q,
            gain_z: g.clone(),
            gain_u,
            g,
            h,
            a: a.clone(),
        })
    }

    /// The estimate (3.16) from the last N_m measurements `z(k−N_m+1..=k)` and the
    /// N_m − 1 controls `u(k−N_m+1..k−1)`, oldest first.
    pub fn estimate(&self, z: &[DVector<f64>], u: &[DVector<f64>]) -> Result<DVector<f64>> {
        if z.len() != self.memory || u.len() + 1 != self.memory {
            return Err(dim_err(
                "estimator history (measurements, controls)",
                format!("{}, {}", self.memory, self.memory - 1),
                format!("{}, {}", z.len(), u.len()),
            ));
        }
        let zs = DVector::from_iterator(
            self.gain_z.ncols(),
            z.iter().flat_map(|v| v.iter().copied()),
        );
        let us = DVector::from_iterator(
            self.gain_u.ncols(),
            u.iter().flat_map(|v| v.iter().copied()),
        );
        Ok(&self.gain_z * zs + &self.gain_u * us)
    }

    fn stack(set: &ConvexSet, n: usize) -> ConvexSet {
        ConvexSet::Product(vec![set.clone(); n])
    }

    /// E of (3.19): every possible estimation error.
    pub fn error_set(&self, v: &ConvexSet, w: &ConvexSet) -> Result<ConvexSet> {
        let mut parts = vec![ConvexSet::image(
            self.g.clone(),
            Self::stack(v, self.memory),
        )?];
        if self.memory > 1 {
            parts.push(ConvexSet::image(
                self.h.clone(),
                Self::stack(w, self.memory - 1),
            )?);
        }
        ConvexSet::sum(parts)
    }

    /// (3.7): `W ⊕ E ⊕ (−A)E`, treating w(k), e(k+1), e(k) as independent.
    pub fn prediction_error_simple(&self, v: &ConvexSet, w: &ConvexSet) -> Result<ConvexSet> {
        let e = self.error_set(v, w)?;
        ConvexSet::sum(vec![w.clone(), e.clone(), ConvexSet::image(-&self.a, e)?])
    }

    /// (3.20): the effective noise over the independent stacks (see the module docs).
    pub fn prediction_error_correlated(&self, v: &ConvexSet, w: &ConvexSet) -> Result<ConvexSet> {
        let (nx, m) = (self.a.nrows(), self.memory);
        let nz = self.g.ncols() / m;
        let mut pt = DMatrix::zeros(nx, (m + 1) * nz);
        {
            let mut left = pt.view_mut((0, 0), (nx, m * nz));
            left -= &self.a * &self.g;
        }
        {
            let mut right = pt.view_mut((0, nz), (nx, m * nz));
            right += &self.g;
        }
        let mut qt = DMatrix::zeros(nx, m * nx);
        if m > 1 {
            {
                let mut left = qt.view_mut((0, 0), (nx, (m - 1) * nx));
                left -= &self.a * &self.h;
            }
            let mut right = qt.view_mut((0, nx), (nx, (m - 1) * nx));
            right += &self.h;
        }
        {
            let mut last = qt.view_mut((0, (m - 1) * nx), (nx, nx));
            last += DMatrix::<f64>::identity(nx, nx);
        }
        ConvexSet::sum(vec![
            ConvexSet::image(pt, Self::stack(v, m + 1))?,
            ConvexSet::image(qt, Self::stack(w, m))?,
        ])
    }
}

/// (3.8): `Ỹ = Y ∼ (−C)E` (polytope rows; cones shrink by the largest ‖S(−C)e‖₂).
pub fn tightened_for_estimation(
    y: &OutputConstraints,
    c: &DMatrix<f64>,
    e: &ConvexSet,
) -> Result<OutputConstraints> {
    let ce = ConvexSet::image(-c, e.clone())?;
    let polytope: HPolytope = y.polytope.pontryagin_difference(&ce)?;
    let socs = y
        .socs
        .iter()
        .map(|s| {
            let r = s.radius - ce.max_norm_of_image(&s.selector)?;
            if r < 0.0 {
                return Err(MpcError::TightenedSetEmpty(
                    TightenedSet::ConeBelowEstimationError,
                ));
            }
            Ok(crate::tightening::SocConstraint {
                selector: s.selector.clone(),
                radius: r,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(OutputConstraints { polytope, socs })
}

/// Per-state half-widths of the bounding box of a set centred at the origin (the
/// reported size of E and of the prediction-error sets).
pub fn box_half_widths(s: &ConvexSet) -> Result<DVector<f64>> {
    let (lo, hi) = s.bounding_box()?;
    Ok(DVector::from_iterator(
        lo.len(),
        lo.iter().zip(hi.iter()).map(|(l, h)| l.abs().max(h.abs())),
    ))
}

/// One closed-loop run of Algorithm 3.1.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputFeedbackRun {
    /// `e(k) = x̂(k) − x(k)` (note: the thesis's sign, (3.1)).
    pub estimation_errors: Vec<DVector<f64>>,
    /// `w̃(k) = x̂(k+1) − A x̂(k) − B u(k)` (3.4)–(3.5).
    pub prediction_errors: Vec<DVector<f64>>,
    /// The step at which the problem at the estimate was infeasible and the run stopped, if any.
    pub infeasible_at: Option<usize>,
    /// Steps whose true output `C x + D u` left the true constraints.
    pub true_violations: usize,
    /// True states `x(k)` at which a control was applied (after the N_m − 1 start-up steps).
    pub states: Vec<DVector<f64>>,
    /// Applied controls `u(k)`, one per entry of `states`.
    pub controls: Vec<DVector<f64>>,
}

/// Algorithm 3.1 on the true plant: measure `z = F x + v`, estimate with the last N_m
/// measurements, solve the robust problem at the estimate, apply. The first N_m − 1
/// measurements are taken with zero input (the estimator needs them).
#[allow(clippy::too_many_arguments)]
pub fn simulate_output_feedback(
    controller: &mut crate::controller::RobustMpc,
    estimator: &FiniteMemoryEstimator,
    f: &DMatrix<f64>,
    true_constraints: &OutputConstraints,
    x0: &DVector<f64>,
    steps: usize,
    w: &crate::sets::SetSampler,
    v: &crate::sets::SetSampler,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> Result<OutputFeedbackRun> {
    let sys = controller.design().system.clone();
    let nu = sys.nu();
    let m = estimator.memory;
    let mut x = x0.clone();
    let mut zs: Vec<DVector<f64>> = Vec::new();
    let mut us: Vec<DVector<f64>> = Vec::new();
    for _ in 0..m - 1 {
        zs.push(f * &x + v.sample(rng));
        let u = DVector::zeros(nu);
        x = sys.step(&x, &u) + w.sample(rng);
        us.push(u);
    }
    let mut run = OutputFeedbackRun {
        estimation_errors: Vec::new(),
        prediction_errors: Vec::new(),
        infeasible_at: None,
        true_violations: 0,
        states: Vec::new(),
        controls: Vec::new(),
    };
    let mut last: Option<(DVector<f64>, DVector<f64>)> = None;
    for k in 0..steps {
        zs.push(f * &x + v.sample(rng));
        if zs.len() > m {
            zs.remove(0);
        }
        let xhat = estimator.estimate(&zs, &us[us.len() + 1 - m..])?;
        if let Some((xp, up)) = &last {
            run.prediction_errors
                .push(&xhat - &sys.a * xp - &sys.b * up);
        }
        run.estimation_errors.push(&xhat - &x);
        let Some(u) = controller.step(&xhat)?.control else {
            run.infeasible_at = Some(k);
            break;
        };
        let y = sys.output(&x, &u);
        if true_constraints.violated(&y, crate::simulate::VIOLATION_TOL) {
            run.true_violations += 1;
        }
        run.states.push(x.clone());
        run.controls.push(u.clone());
        x = sys.step(&x, &u) + w.sample(rng);
        us.push(u.clone());
        if us.len() > m {
            us.remove(0);
        }
        last = Some((xhat, u));
    }
    Ok(run)
}
