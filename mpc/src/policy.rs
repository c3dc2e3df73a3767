//! Candidate control policies `u(j) = K(j) x(j)` used to tighten constraints
//! (Remark 2.9) and the state transition matrices `L(j)` of eq. (2.9).

use crate::error::{dim_err, MpcError, Result, StructureDefect};
use crate::linalg::{mat_pow, max_abs, pinv, rank};
use nalgebra::DMatrix;

/// `L(N)` counts as zero (nilpotent policy, Remark 2.8) when `max_{w∈W} ‖L(N) w‖∞` is at
/// most this. Finite-horizon LQR with "infinite" terminal weight is computed with a
/// large finite weight and leaves entries of about 1e-9 in `L(N)`.
pub const NILPOTENT_TOL: f64 = 1e-7;

/// Which candidate policy to build.
#[derive(Debug, Clone, PartialEq)]
pub enum PolicySpec {
    /// Constant gain with all closed-loop poles at 0 (pole placement; single or
    /// multi-input, via the Luenberger controllability form).
    Nilpotent,
    /// M-step finite-horizon LQR with infinite terminal weight (Remark 2.9).
    FiniteHorizonLqr {
        /// M: the LQR horizon; gains `K(0..M−1)`, zero from step M on (`L(M) = 0` to
        /// [`NILPOTENT_TOL`]).
        steps: usize,
        /// State weight Q, `Nx × Nx`.
        q: DMatrix<f64>,
        /// Input weight R, `Nu × Nu` (positive definite).
        r: DMatrix<f64>,
    },
    /// General M-step nilpotent policy acting only at the given steps `J ⊂ {0..M-1}`,
    /// from eq. (2.31).
    NilpotentSteps {
        /// M: the number of steps to reach the origin, `L(M) = 0` (Remark 2.9 takes
        /// `Nx ≤ M ≤ N`).
        steps: usize,
        /// J: the steps in `0..M` at which the policy acts (zero gain elsewhere).
        act_at: Vec<usize>,
    },
    /// Constant steady-state discrete LQR gain.
    Lqr {
        /// State weight Q, `Nx × Nx`.
        q: DMatrix<f64>,
        /// Input weight R, `Nu × Nu` (positive definite).
        r: DMatrix<f64>,
    },
    /// User-given gains: one constant gain, or one per step `j = 0..N-1` (more are ignored).
    Gains(Vec<DMatrix<f64>>),
}

/// The gains `K(0..N-1)` of a candidate policy.
#[derive(Debug, Clone, PartialEq)]
pub struct CandidatePolicy {
    /// `K(j)`, j = 0..N−1, each `Nu × Nx` (zero at steps where the policy does not act).
    pub gains: Vec<DMatrix<f64>>,
}

impl CandidatePolicy {
    /// Builds the policy for a horizon of `horizon` steps.
    pub fn design(
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        spec: &PolicySpec,
        horizon: usize,
    ) -> Result<Self> {
        let (nx, nu) = (a.nrows(), b.ncols());
        let gains = match spec {
            PolicySpec::Nilpotent => vec![nilpotent_gain(a, b)?; horizon],
            PolicySpec::Lqr { q, r } => vec![dlqr(a, b, q, r)?; horizon],
            PolicySpec::FiniteHorizonLqr { steps, q, r } => {
                let mut k = finite_horizon_lqr(a, b, q, r, *steps)?;
                k.resize(horizon.max(*steps), DMatrix::zeros(nu, nx));
                k.truncate(horizon);
                k
            }
            PolicySpec::NilpotentSteps { steps, act_at } => {
                let mut k = nilpotent_at_steps(a, b, *steps, act_at)?;
                k.resize(horizon.max(*steps), DMatrix::zeros(nu, nx));
                k.truncate(horizon);
                k
            }
            PolicySpec::Gains(list) => {
                for (j, k) in list.iter().enumerate() {
                    if k.shape() != (nu, nx) {
                        return Err(dim_err(
                            format!("policy gain K({j})"),
                            format!("{nu}x{nx}"),
                            format!("{}x{}", k.nrows(), k.ncols()),
                        ));
                    }
                }
                match list.len() {
                    0 => return Err(MpcError::Design("policy gains list is empty".into())),
                    1 => vec![list[0].clone(); horizon],
                    n if n >= horizon => list[..horizon].to_vec(),
                    n => {
                        return Err(MpcError::Design(format!(
                            "policy gains list has {n} entries but the horizon needs {horizon} (give one constant gain or at least {horizon})"
                        )))
                    }
                }
            }
        };
        Ok(Self { gains })
    }

    /// `K(j)`, or `None` beyond the stored gains.
    pub fn gain(&self, j: usize) -> Option<&DMatrix<f64>> {
        self.gains.get(j)
    }

    /// State transition matrices `L(0..N)` of eq. (2.9): `L(0) = I`,
    /// `L(j+1) = (A + B K(j)) L(j)`.
    pub fn transition_matrices(&self, a: &DMatrix<f64>, b: &DMatrix<f64>) -> Vec<DMatrix<f64>> {
        let mut l = vec![DMatrix::identity(a.nrows(), a.nrows())];
        for k in &self.gains {
            let next = (a + b * k) * l.last().expect("non-empty");
            l.push(next);
        }
        l
    }
}

/// Single-input pole placement by Ackermann's formula: `K = −e_nᵀ 𝒞⁻¹ φ(A)` with
/// `φ(z) = Π (z − p_i)`, so that `A + B K` has the eigenvalues `poles` (real).
pub fn place_poles(a: &DMatrix<f64>, b: &DMatrix<f64>, poles: &[f64]) -> Result<DMatrix<f64>> {
    let n = a.nrows();
    if b.ncols() != 1 {
        return Err(MpcError::Design(format!(
            "pole placement by Ackermann's formula needs one input, the system has {}",
            b.ncols()
        )));
    }
    if poles.len() != n {
        return Err(dim_err("closed-loop poles", n, poles.len()));
    }
    let ctrb = crate::system::controllability_matrix(a, b);
    let inv = ctrb
        .clone()
        .try_inverse()
        .ok_or(MpcError::Structure(StructureDefect::PolesNotPlaceable))?;
    let mut phi = DMatrix::identity(n, n);
    for &p in poles {
        phi = &phi * (a - DMatrix::identity(n, n) * p);
    }
    let last = DMatrix::from_fn(1, n, |_, c| inv[(n - 1, c)]);
    Ok(-(last * phi))
}

/// Constant nilpotent (deadbeat) gain: all eigenvalues of `A + B K` at 0 (Remark 2.9).
/// Uses the Luenberger controllability form, so it works for several inputs; for one
/// input it equals Ackermann's formula with poles at 0.
pub fn nilpotent_gain(a: &DMatrix<f64>, b: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let n = a.nrows();
    let m = b.ncols();
    // Luenberger selection: scan b_1..b_m, Ab_1..Ab_m, ... keeping independent columns.
    let mut mu = vec![0usize; m];
    let mut chosen: Vec<nalgebra::DVector<f64>> = Vec::new();
    let mut alive = vec![true; m];
    let mut powers: Vec<DMatrix<f64>> = vec![b.clone()];
    for k in 0..n {
        if k > 0 {
            let next = a * &powers[k - 1];
            powers.push(next);
        }
        for i in 0..m {
            if !alive[i] || chosen.len() == n {
                continue;
            }
            let v = powers[k].column(i).into_owned();
            let mut trial = DMatrix::zeros(n, chosen.len() + 1);
            for (c, w) in chosen.iter().enumerate() {
                trial.set_column(c, w);
            }
            trial.set_column(chosen.len(), &v);
            if rank(&trial) == chosen.len() + 1 {
                chosen.push(v);
                mu[i] += 1;
            } else {
                alive[i] = false;
            }
        }
    }
    if chosen.len() < n {
        return Err(MpcError::Structure(StructureDefect::NoNilpotentGain {
            rank: chosen.len(),
            states: n,
        }));
    }
    // Q = [b_i, A b_i, ..., A^{mu_i - 1} b_i] grouped by input.
    let mut qm = DMatrix::zeros(n, n);
    let mut col = 0;
    for (i, &mi) in mu.iter().enumerate() {
        for power in powers.iter().take(mi) {
            qm.set_column(col, &power.column(i));
            col += 1;
        }
    }
    let qinv = qm.try_inverse().ok_or(MpcError::Structure(
        StructureDefect::SingularControllabilityBasis,
    ))?;
    let mut t = DMatrix::zeros(n, n);
    let mut last_rows = Vec::new();
    let mut sigma = 0;
    let mut r = 0;
    for &mi in mu.iter() {
        if mi == 0 {
            continue;
        }
        sigma += mi;
        let qi = qinv.row(sigma - 1).into_owned();
        let mut v = qi.clone();
        for _ in 0..mi {
            t.set_row(r, &v);
            v = &v * a;
            r += 1;
        }
        last_rows.push(r - 1);
    }
    let tinv = t.clone().try_inverse().ok_or(MpcError::Structure(
        StructureDefect::SingularControllabilityTransform,
    ))?;
    let at = &t * a * &tinv;
    let bt = &t * b;
    let br = DMatrix::from_fn(last_rows.len(), m, |i, j| bt[(last_rows[i], j)]);
    let ar = DMatrix::from_fn(last_rows.len(), n, |i, j| at[(last_rows[i], j)]);
    let kt = -pinv(&br) * ar;
    let k = kt * t;
    check_nilpotent(a, b, &k)?;
    Ok(k)
}

fn check_nilpotent(a: &DMatrix<f64>, b: &DMatrix<f64>, k: &DMatrix<f64>) -> Result<()> {
    let n = a.nrows();
    let cl = a + b * k;
    let scale = 1.0 + max_abs(a) + max_abs(&(b * k));
    let resid = max_abs(&mat_pow(&cl, n)) / scale.powi(n as i32);
    if resid > 1e-8 {
        return Err(MpcError::Convergence(format!(
            "nilpotent gain construction is inaccurate: ‖(A+BK)^n‖ = {resid:.2e}"
        )));
    }
    Ok(())
}

/// Steady-state discrete LQR gain `K = −(R + BᵀPB)⁻¹BᵀPA` by iterating the Riccati
/// equation to a fixed point.
pub fn dlqr(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>> {
    check_weights(a, b, q, r)?;
    let mut p = q.clone();
    for _ in 0..100_000 {
        let (pn, _) = riccati_step(a, b, q, r, &p)?;
        let diff = max_abs(&(&pn - &p));
        p = pn;
        if diff <= 1e-13 * (1.0 + max_abs(&p)) {
            let (_, k) = riccati_step(a, b, q, r, &p)?;
            return Ok(k);
        }
    }
    Err(MpcError::Convergence(
        "discrete Riccati iteration did not converge (is (A, B) stabilisable?)".into(),
    ))
}

/// One Riccati step: returns `(P⁻, K)` with `K = −(R + BᵀPB)⁻¹BᵀPA`.
fn riccati_step(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    let bt_p = b.transpose() * p;
    let s = r + &bt_p * b;
    let chol = s.clone().cholesky().ok_or_else(|| {
        MpcError::Design("R + BᵀPB is not positive definite (is R positive definite?)".into())
    })?;
    let k = -chol.solve(&(&bt_p * a));
    let pn = q + a.transpose() * p * a + a.transpose() * p.transpose() * b * &k;
    let pn = (&pn + pn.transpose()) * 0.5;
    Ok((pn, k))
}

/// `M`-step finite-horizon LQR with infinite terminal weight (Remark 2.9):
/// `P(M) = ∞·I`, gains `K(0..M-1)` from the backward Riccati recursion. The infinite
/// weight is represented by `1e9·(1 + ‖Q‖ + ‖R‖)`.
pub fn finite_horizon_lqr(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    steps: usize,
) -> Result<Vec<DMatrix<f64>>> {
    check_weights(a, b, q, r)?;
    if steps == 0 {
        return Err(MpcError::Design(
            "finite-horizon LQR needs at least one step".into(),
        ));
    }
    let n = a.nrows();
    let big = 1e9 * (1.0 + max_abs(q) + max_abs(r));
    let mut p = DMatrix::identity(n, n) * big;
    let mut gains = vec![DMatrix::zeros(b.ncols(), n); steps];
    for j in (0..steps).rev() {
        let (pn, k) = riccati_step(a, b, q, r, &p)?;
        gains[j] = k;
        p = pn;
    }
    Ok(gains)
}

/// General `M`-step nilpotent policy acting at steps `J` (eq. 2.31): solve
/// `0 = A^M x(0) + Σ_{j∈J} A^{M−j−1} B u(j)` for `u(j) = H(j) x(0)` (minimum norm), then
/// rewrite as `u(j) = K(j) x(j)`. Returns `K(0..M-1)` (zero at steps outside `J`).
pub fn nilpotent_at_steps(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    steps: usize,
    act_at: &[usize],
) -> Result<Vec<DMatrix<f64>>> {
    let (n, m) = (a.nrows(), b.ncols());
    if steps == 0 {
        return Err(MpcError::Design(
            "nilpotent policy needs M >= 1 steps".into(),
        ));
    }
    let mut js: Vec<usize> = act_at.to_vec();
    js.sort_unstable();
    js.dedup();
    if js.is_empty() || js.iter().any(|&j| j >= steps) {
        return Err(MpcError::Design(format!(
            "nilpotent policy: control steps {act_at:?} must be non-empty and within 0..{}",
            steps - 1
        )));
    }
    let mut g = DMatrix::zeros(n, js.len() * m);
    for (c, &j) in js.iter().enumerate() {
        g.view_mut((0, c * m), (n, m))
            .copy_from(&(mat_pow(a, steps - j - 1) * b));
    }
    if rank(&g) < n {
        return Err(MpcError::Structure(StructureDefect::NilpotentStepsRank {
            steps,
            act_at: js,
            rank: rank(&g),
            states: n,
        }));
    }
    let h = -pinv(&g) * mat_pow(a, steps);
    let mut gains = vec![DMatrix::zeros(m, n); steps];
    let mut phi = DMatrix::<f64>::identity(n, n); // x(j) = Φ(j) x(0)
    for (j, gain) in gains.iter_mut().enumerate() {
        let mut hj = DMatrix::zeros(m, n);
        if let Some(c) = js.iter().position(|&s| s == j) {
            hj = h.view((c * m, 0), (m, n)).into_owned();
            let k = &hj * pinv(&phi);
            if max_abs(&(&k * &phi - &hj)) > 1e-8 * (1.0 + max_abs(&hj)) {
                return Err(MpcError::Structure(StructureDefect::NotStateFeedback {
                    step: j,
                }));
            }
            *gain = k;
        }
        phi = a * &phi + b * &hj;
    }
    if max_abs(&phi) > NILPOTENT_TOL * (1.0 + max_abs(&mat_pow(a, steps))) {
        return Err(MpcError::Convergence(format!(
            "nilpotent policy leaves residual {:.2e} after {steps} steps",
            max_abs(&phi)
        )));
    }
    Ok(gains)
}

fn check_weights(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<()> {
    let (n, m) = (a.nrows(), b.ncols());
    if q.shape() != (n, n) {
        return Err(dim_err(
            "LQR state weight Q",
            format!("{n}x{n}"),
            format!("{}x{}", q.nrows(), q.ncols()),
        ));
    }
    if r.shape() != (m, m) {
        return Err(dim_err(
            "LQR input weight R",
            format!("{m}x{m}"),
            format!("{}x{}", r.nrows(), r.ncols()),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::system::{double_integrator, hill_impulsive};

    #[test]
    fn section_2_5_1_nilpotent_gain() {
        let (a, b) = double_integrator(1.0);
        let k = nilpotent_gain(&a, &b).unwrap();
        assert!(
            (k[(0, 0)] + 1.0).abs() < 1e-10 && (k[(0, 1)] + 1.5).abs() < 1e-10,
            "{k}"
        );
    }

    #[test]
    fn multi_input_nilpotent_gain_for_hill() {
        let (a, b) = hill_impulsive(90.0, 1.0).unwrap();
        let k = nilpotent_gain(&a, &b).unwrap();
        let cl = &a + &b * &k;
        // three inputs, six states: controllability indices 2 → nilpotent in 2 steps
        assert!(max_abs(&(&cl * &cl)) < 1e-9);
    }

    #[test]
    fn bang_off_bang_hill_policy() {
        let (a, b) = hill_impulsive(90.0, 1.0).unwrap();
        let k = nilpotent_at_steps(&a, &b, 3, &[0, 2]).unwrap();
        assert!(max_abs(&k[1]) == 0.0);
        let p = CandidatePolicy { gains: k };
        let l = p.transition_matrices(&a, &b);
        assert!(max_abs(&l[3]) < 1e-9);
        assert!(max_abs(&l[2]) > 1e-3);
    }

    #[test]
    fn finite_lqr_is_nilpotent_and_dlqr_stabilises() {
        let (a, b) = double_integrator(1.0);
        let q = DMatrix::identity(2, 2);
        let r = DMatrix::identity(1, 1) * 5.0;
        let k = finite_horizon_lqr(&a, &b, &q, &r, 3).unwrap();
        let l = CandidatePolicy { gains: k }.transition_matrices(&a, &b);
        assert!(max_abs(&l[3]) < NILPOTENT_TOL, "{}", l[3]);
        let kl = dlqr(&a, &b, &q, &r).unwrap();
        let cl = &a + &b * &kl;
        let ev = cl.complex_eigenvalues();
        assert!(ev.iter().all(|z| z.norm() < 1.0));
    }

    #[test]
    fn uncontrollable_pair_is_an_error() {
        let a = DMatrix::identity(2, 2);
        let b = DMatrix::from_row_slice(2, 1, &[1.0, 0.0]);
        assert!(matches!(
            nilpotent_gain(&a, &b),
            Err(MpcError::Structure(StructureDefect::NoNilpotentGain { .. }))
        ));
        assert!(matches!(
            nilpotent_at_steps(&a, &b, 2, &[0, 1]),
            Err(MpcError::Structure(
                StructureDefect::NilpotentStepsRank { .. }
            ))
        ));
    }
}
