//! Analytical prediction of closed-loop RMS performance of robust MPC (thesis Ch. 5).
//!
//! The system (5.1) `x⁺ = A x + B u + E w`, `y = C x + D u`, `z = F x + G u`, with `w`
//! uniform in the box `‖w‖∞ ≤ W_a` (the actual level), is controlled by robust MPC
//! (Algorithm 5.1: quadratic cost, constant nilpotent candidate K_H, terminal state at
//! the origin) designed for the predicted level `W_p`. Algorithm 5.2 predicts
//! `√E[zᵀz]` from four quantities:
//!
//! - `G(K)` (5.13–5.15): the RMS gain of the linear loop `u = K x`;
//! - `K_L`, `H(j)` (5.16–5.23): the unconstrained finite-horizon solution;
//! - `W_max` (5.24–5.26): the largest `W_p` with a feasible problem;
//! - `W_C(W_p)` (5.27–5.30): the largest `W_a` at which the unconstrained solution stays
//!   inside the tightened constraints with (the thesis's) 95 % confidence;
//!
//! and the interpolation `λ` (5.31) between them. [`Predictor`] computes everything that
//! does not depend on `(W_a, W_p)` once, so that a prediction costs microseconds.

use crate::cost::StageCost;
use crate::design::{DesignSpec, RobustDesign};
use crate::error::{dim_err, MpcError, Result, SizeLimit, StructureDefect};
use crate::policy::{nilpotent_gain, PolicySpec};
use crate::sets::{ConvexSet, HPolytope, SampleMode, SetSampler};
use crate::simulate::{simulate_with_problem, SimConfig};
use crate::system::LinearSystem;
use crate::terminal::TerminalSpec;
use crate::tightening::{OutputConstraints, TighteningMethod};
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use std::sync::Arc;

/// The problem of Section 5.2 plus the prediction settings.
#[derive(Debug, Clone, PartialEq)]
pub struct PredictionSpec {
    /// State matrix A, `Nx × Nx` (5.1a).
    pub a: DMatrix<f64>,
    /// Input matrix B, `Nx × Nu` (5.1a).
    pub b: DMatrix<f64>,
    /// Constrained-output map C, `Ny × Nx` (5.1b).
    pub c: DMatrix<f64>,
    /// Constrained-output feedthrough D, `Ny × Nu` (5.1b).
    pub d: DMatrix<f64>,
    /// Disturbance input map (5.1a).
    pub e: DMatrix<f64>,
    /// Performance output `z = F x + G u` (5.1c).
    pub f: DMatrix<f64>,
    /// Performance-output feedthrough G, `Nz × Nu` (5.1c).
    pub g: DMatrix<f64>,
    /// The output constraint polytope Y (5.3).
    pub constraints: HPolytope,
    /// Optimization weights of (5.6).
    pub q: DMatrix<f64>,
    /// Input weight R of (5.6), `Nu × Nu`.
    pub r: DMatrix<f64>,
    /// Planning horizon N (inputs u(k..k+N), terminal x(k+N+1) = 0).
    pub horizon: usize,
    /// Power r of the interpolation (5.31).
    pub power: f64,
    /// The confidence ellipsoid of (5.27) is `xᵀX⁻¹x ≤ σ² W_a²`; the thesis uses σ = 3.
    pub sigma: f64,
    /// Estimation error map M (Section 5.5): `x̂ = x + M e`, `e` uniform in the same box
    /// as w. `None` for perfect state information.
    pub estimation: Option<DMatrix<f64>>,
}

/// Where `(W_a, W_p)` lies (Fig. 5-1(b)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Region {
    /// `W_a > W_p`: the controller's disturbance model does not cover the actual one.
    NotRobust,
    /// `W_p > W_max`: the tightened problem has no feasible state.
    Infeasible,
    /// `W_a ≤ W_C(W_p)`: MPC behaves like the unconstrained LQR.
    Unconstrained,
    /// Between: interpolated.
    Transition,
}

/// One prediction.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Prediction {
    /// Which region of Fig. 5-1(b) `(W_a, W_p)` lies in.
    pub region: Region,
    /// Predicted RMS of z (NaN outside the robust, feasible region).
    pub rms: f64,
    /// `W_C(W_p)` (5.30): the edge of the unconstrained region (NaN outside the robust,
    /// feasible region).
    pub w_c: f64,
    /// Interpolation weight on `G(K_H)` (0 at the edge of the unconstrained region, 1 at
    /// the limit of feasibility).
    pub lambda: f64,
}

/// Everything of Algorithm 5.2 that does not depend on `(W_a, W_p)`.
#[derive(Debug, Clone)]
pub struct Predictor {
    /// The problem and prediction settings the predictor was built for.
    pub spec: PredictionSpec,
    /// The nilpotent candidate K_H and the unconstrained gain K_L = K(0) (5.19).
    pub k_h: DMatrix<f64>,
    /// The unconstrained finite-horizon LQR gain `K_L = K(0)` (5.19), `Nu × Nx`.
    pub k_l: DMatrix<f64>,
    /// `H(j)`, `j = 0..=N` (5.20): predicted outputs of the unconstrained solution.
    pub h: Vec<DMatrix<f64>>,
    /// `G(K_L)` (5.13): RMS of z per unit `W_a` under `u = K_L x`.
    pub g_kl: f64,
    /// `G(K_H)` (5.13): RMS of z per unit `W_a` under `u = K_H x`.
    pub g_kh: f64,
    /// `W_max` (5.24)–(5.26): the largest `W_p` with a feasible problem (∞ if no row is tightened).
    pub w_max: f64,
    /// `s[n][j] = Σ_{i<j} ‖Ẽᵀ L_H(i)ᵀ (C + D K_H)ᵀ p_n‖₁`: the tightening of row n at
    /// step j per unit W_p, so `q_n(j; W_p) = q_n − W_p s[n][j]` (5.8), (5.9).
    pub tightening: Vec<Vec<f64>>,
    /// `√(p_nᵀ H(j) X H(j)ᵀ p_n)` with X the (estimate) covariance under K_L for unit
    /// W_a: the denominators of (5.30) over σ.
    pub spread: Vec<Vec<f64>>,
}

/// Solves the discrete Lyapunov equation `X = A X Aᵀ + W` (A Schur stable), by the
/// Kronecker form `(I − A ⊗ A) vec X = vec W`.
pub fn dlyap(a: &DMatrix<f64>, w: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let n = a.nrows();
    if a.ncols() != n || w.nrows() != n || w.ncols() != n {
        return Err(dim_err(
            "Lyapunov equation A, W",
            format!("{n}×{n}"),
            format!("{}×{}, {}×{}", a.nrows(), a.ncols(), w.nrows(), w.ncols()),
        ));
    }
    if spectral_radius_bound(a) >= 1.0 {
        return Err(MpcError::Structure(StructureDefect::ClosedLoopUnstable));
    }
    let kron = a.kronecker(a);
    let m = DMatrix::identity(n * n, n * n) - kron;
    let vec_w = DVector::from_iterator(n * n, w.iter().copied());
    let x = m
        .lu()
        .solve(&vec_w)
        .ok_or(MpcError::Structure(StructureDefect::SingularLyapunov))?;
    let x = DMatrix::from_iterator(n, n, x.iter().copied());
    Ok((&x + x.transpose()) * 0.5)
}

/// Spectral radius by repeated squaring with renormalisation: `A^{2^k} = c_k P_k` with
/// `‖P_k‖ = 1`, `ρ ≈ c_k^{1/2^k}`. After 40 squarings the overestimate from the norm's
/// constants and Jordan growth is a factor below `1 + 1e-10`, so loops with ρ just under
/// 1 are accepted.
fn spectral_radius_bound(a: &DMatrix<f64>) -> f64 {
    let mut p = a.clone();
    let n0 = p.norm();
    if n0 == 0.0 || !n0.is_finite() {
        return if n0 == 0.0 { 0.0 } else { f64::INFINITY };
    }
    p /= n0;
    let mut log_c = n0.ln();
    let mut k = 0u32;
    for _ in 0..40 {
        p = &p * &p;
        let s = p.norm();
        if s == 0.0 {
            return 0.0;
        }
        p /= s;
        log_c = 2.0 * log_c + s.ln();
        k += 1;
    }
    (log_c / 2f64.powi(k as i32)).exp()
}

/// `G(K)` of (5.13)–(5.15): `√tr(C X Cᵀ)` with `X = (A+BK) X (A+BK)ᵀ + ⅓ E Eᵀ` and
/// `C = F + G K` — the RMS of z per unit disturbance bound, for w uniform on the box
/// (covariance ⅓ I), treating the state as Gaussian. With an estimation error map M
/// (Section 5.5.1) the state is `(x̂, e)`, `Ã = [A+BK, −AM; 0, 0]`, `Ẽ = [E, M; 0, I]`
/// (driven by `(w(k), e(k+1))`) and `C̃ = [F + G K | −F M]`.
pub fn gain(spec: &PredictionSpec, k: &DMatrix<f64>) -> Result<f64> {
    let (x, c) = covariance(spec, k)?;
    Ok((&c * &x * c.transpose()).trace().max(0.0).sqrt())
}

/// The steady-state covariance under `u = K x̂` for unit W (augmented with e when there
/// is estimation error) and the performance map acting on it.
fn covariance(spec: &PredictionSpec, k: &DMatrix<f64>) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    let acl = &spec.a + &spec.b * k;
    let czk = &spec.f + &spec.g * k;
    match &spec.estimation {
        None => Ok((dlyap(&acl, &(&spec.e * spec.e.transpose() / 3.0))?, czk)),
        Some(m) => {
            let (nx, ne, nw) = (spec.a.nrows(), m.ncols(), spec.e.ncols());
            let mut at = DMatrix::zeros(nx + ne, nx + ne);
            at.view_mut((0, 0), (nx, nx)).copy_from(&acl);
            at.view_mut((0, nx), (nx, ne)).copy_from(&(-&spec.a * m));
            let mut et = DMatrix::zeros(nx + ne, nw + ne);
            et.view_mut((0, 0), (nx, nw)).copy_from(&spec.e);
            et.view_mut((0, nw), (nx, ne)).copy_from(m);
            et.view_mut((nx, nw), (ne, ne)).fill_with_identity();
            let x = dlyap(&at, &(&et * et.transpose() / 3.0))?;
            let mut ct = DMatrix::zeros(czk.nrows(), nx + ne);
            ct.view_mut((0, 0), (czk.nrows(), nx)).copy_from(&czk);
            ct.view_mut((0, nx), (czk.nrows(), ne))
                .copy_from(&(-&spec.f * m));
            Ok((x, ct))
        }
    }
}

/// The unconstrained solution of (5.6)–(5.7d) (terminal state pinned to the origin) as
/// linear maps of the initial state: `u(k+j|k) = T(j) x(k)`, `j = 0..=N`. This is the
/// finite-horizon LQR of (5.16)–(5.19) with `P(N+1) = ∞` solved exactly (an
/// equality-constrained least-squares problem) instead of with a large number for ∞.
pub fn unconstrained_inputs(spec: &PredictionSpec) -> Result<Vec<DMatrix<f64>>> {
    let (a, b) = (&spec.a, &spec.b);
    let (nx, nu, n) = (a.nrows(), b.ncols(), spec.horizon);
    let nv = nu * (n + 1);
    // x(j) = Φ(j) x0 + Γ(j) U for j = 0..=N+1
    let mut phi = vec![DMatrix::identity(nx, nx)];
    let mut gam = vec![DMatrix::zeros(nx, nv)];
    for j in 0..=n {
        let mut g = a * &gam[j];
        let mut block = g.view_mut((0, j * nu), (nx, nu));
        block += b;
        gam.push(g);
        phi.push(a * &phi[j]);
    }
    // cost Σ_{j=0}^{N} x'Qx + u'Ru = U'HU + 2 x0'F'U + …
    let mut hm = DMatrix::zeros(nv, nv);
    let mut fm = DMatrix::zeros(nv, nx);
    for j in 0..=n {
        hm += gam[j].transpose() * &spec.q * &gam[j];
        fm += gam[j].transpose() * &spec.q * &phi[j];
        let mut block = hm.view_mut((j * nu, j * nu), (nu, nu));
        block += &spec.r;
    }
    // KKT: [H  Γ_Nᵀ; Γ_N 0] [U; ν] = [−F x0; −Φ_N x0]
    let gn = &gam[n + 1];
    let dim = nv + nx;
    let mut kkt = DMatrix::zeros(dim, dim);
    kkt.view_mut((0, 0), (nv, nv)).copy_from(&hm);
    kkt.view_mut((0, nv), (nv, nx)).copy_from(&gn.transpose());
    kkt.view_mut((nv, 0), (nx, nv)).copy_from(gn);
    let mut rhs = DMatrix::zeros(dim, nx);
    rhs.view_mut((0, 0), (nv, nx)).copy_from(&-&fm);
    rhs.view_mut((nv, 0), (nx, nx)).copy_from(&-&phi[n + 1]);
    let sol = kkt
        .lu()
        .solve(&rhs)
        .ok_or(MpcError::Structure(StructureDefect::NoUniqueUnconstrained))?;
    Ok((0..=n)
        .map(|j| sol.view((j * nu, 0), (nu, nx)).into_owned())
        .collect())
}

impl Predictor {
    /// Validates the spec and computes K_H, K_L, H(j), G(K_L), G(K_H), W_max and the
    /// per-unit tightening.
    pub fn new(spec: &PredictionSpec) -> Result<Self> {
        let (nx, nu) = (spec.a.nrows(), spec.b.ncols());
        let ny = spec.c.nrows();
        let check = |name: &str, m: &DMatrix<f64>, r: usize, c: usize| {
            if m.nrows() != r || m.ncols() != c {
                Err(dim_err(
                    name,
                    format!("{r}×{c}"),
                    format!("{}×{}", m.nrows(), m.ncols()),
                ))
            } else {
                Ok(())
            }
        };
        check("A", &spec.a, nx, nx)?;
        check("B", &spec.b, nx, nu)?;
        check("C", &spec.c, ny, nx)?;
        check("D", &spec.d, ny, nu)?;
        if spec.e.nrows() != nx {
            return Err(dim_err("rows of E", nx, spec.e.nrows()));
        }
        let nz = spec.f.nrows();
        check("F", &spec.f, nz, nx)?;
        check("G", &spec.g, nz, nu)?;
        check("Q", &spec.q, nx, nx)?;
        check("R", &spec.r, nu, nu)?;
        if spec.constraints.dim() != ny {
            return Err(dim_err("constraint dimension", ny, spec.constraints.dim()));
        }
        if let Some(m) = &spec.estimation {
            if m.nrows() != nx {
                return Err(dim_err("rows of M", nx, m.nrows()));
            }
        }
        if spec.horizon == 0 {
            return Err(MpcError::MustBeAtLeastOne { what: "horizon N" });
        }
        if !(spec.power.is_finite() && spec.power > 0.0) {
            return Err(MpcError::OutOfRange {
                what: "interpolation power r".into(),
                requirement: "> 0",
                value: spec.power,
            });
        }
        if !(spec.sigma.is_finite() && spec.sigma > 0.0) {
            return Err(MpcError::OutOfRange {
                what: "sigma".into(),
                requirement: "> 0",
                value: spec.sigma,
            });
        }
        let k_h = nilpotent_gain(&spec.a, &spec.b)?;
        let acl_h = &spec.a + &spec.b * &k_h;
        // L_H(j) (5.10)–(5.11); nilpotency within N steps makes the terminal origin
        // robustly invariant (Section 5.3)
        let mut l = vec![DMatrix::identity(nx, nx)];
        for j in 0..spec.horizon {
            l.push(&acl_h * &l[j]);
        }
        let scale = 1.0 + crate::linalg::mat_pow(&spec.a, spec.horizon).amax();
        if l[spec.horizon].amax() > crate::policy::NILPOTENT_TOL * scale {
            return Err(MpcError::Design(format!(
                "the nilpotent candidate K_H needs more than N = {} steps to reach the origin",
                spec.horizon
            )));
        }
        // the effective disturbance map (Section 5.5.2: Ẽ = [E | M | −AM])
        let et = match &spec.estimation {
            None => spec.e.clone(),
            Some(m) => {
                let am = -&spec.a * m;
                let mut et = DMatrix::zeros(nx, spec.e.ncols() + 2 * m.ncols());
                et.view_mut((0, 0), (nx, spec.e.ncols())).copy_from(&spec.e);
                et.view_mut((0, spec.e.ncols()), (nx, m.ncols()))
                    .copy_from(m);
                et.view_mut((0, spec.e.ncols() + m.ncols()), (nx, m.ncols()))
                    .copy_from(&am);
                et
            }
        };
        let ch = &spec.c + &spec.d * &k_h;
        let p = &spec.constraints.p;
        let tightening: Vec<Vec<f64>> = (0..p.nrows())
            .map(|i| {
                let pn = p.row(i).transpose();
                let mut s = vec![0.0; spec.horizon + 1];
                for j in 0..spec.horizon {
                    // support of the box through (C + D K_H) L_H(j) Ẽ in direction p_n
                    let dir = et.transpose() * l[j].transpose() * ch.transpose() * &pn;
                    s[j + 1] = s[j] + dir.lp_norm(1);
                }
                s
            })
            .collect();
        // (5.26) by support functions: W_max = min_n q_n / s_n(N)
        let w_max = (0..p.nrows())
            .filter(|&i| tightening[i][spec.horizon] > 0.0)
            .map(|i| spec.constraints.q[i] / tightening[i][spec.horizon])
            .fold(f64::INFINITY, f64::min);
        if spec.constraints.q.iter().any(|&q| q < 0.0) {
            return Err(MpcError::Design(
                "the origin is outside Y: no disturbance level is feasible".into(),
            ));
        }
        let t = unconstrained_inputs(spec)?;
        let k_l = t[0].clone();
        // H(j): outputs of the unconstrained prediction, y(j) = (C Φ(j) + C Γ(j) T + D T(j)) x0
        let mut h = Vec::with_capacity(spec.horizon + 1);
        let mut xj = DMatrix::identity(nx, nx);
        for tj in &t {
            h.push(&spec.c * &xj + &spec.d * tj);
            xj = &spec.a * &xj + &spec.b * tj;
        }
        let g_kl = gain(spec, &k_l)?;
        let g_kh = gain(spec, &k_h)?;
        let (xcov, _) = covariance(spec, &k_l)?;
        let xhat = xcov.view((0, 0), (nx, nx)).into_owned();
        let spread = (0..p.nrows())
            .map(|i| {
                let pn = p.row(i).transpose();
                h.iter()
                    .map(|hj| {
                        let v = hj.transpose() * &pn;
                        (v.transpose() * &xhat * &v)[(0, 0)].max(0.0).sqrt()
                    })
                    .collect()
            })
            .collect();
        Ok(Self {
            spec: spec.clone(),
            k_h,
            k_l,
            h,
            g_kl,
            g_kh,
            w_max,
            tightening,
            spread,
        })
    }

    /// `q_n(j; W_p)` of (5.9).
    pub fn tightened_limit(&self, n: usize, j: usize, wp: f64) -> f64 {
        self.spec.constraints.q[n] - wp * self.tightening[n][j]
    }

    /// `W_C(W_p)` of (5.30): the largest `W_a` with `σ W_a ‖Y⁻ᵀ H(j)ᵀ p_n‖ ≤ q_n(j; W_p)`
    /// for every row and step (`‖Y⁻ᵀ v‖² = vᵀ X v` since `YᵀY = X⁻¹`).
    pub fn w_c(&self, wp: f64) -> f64 {
        let mut w = f64::INFINITY;
        for (n, row) in self.spread.iter().enumerate() {
            for (j, &s) in row.iter().enumerate() {
                if s > 0.0 {
                    w = w.min(self.tightened_limit(n, j, wp) / (self.spec.sigma * s));
                }
            }
        }
        w.max(0.0)
    }

    /// Algorithm 5.2.
    ///
    /// Note on the text: the extracted (5.12) and step 6 weight `G(K_L)` by λ, but the
    /// definitions around them are unambiguous — λ = 0 on the edge of the unconstrained
    /// region, where performance is `G(K_L) W_a`, and λ = 1 at the limit of feasibility,
    /// where MPC acts as the nilpotent candidate and performance is `G(K_H) W_a`. So the
    /// prediction here is `[(1 − λ) G(K_L) + λ G(K_H)] W_a`.
    pub fn predict(&self, wa: f64, wp: f64) -> Prediction {
        let nan = |region| Prediction {
            region,
            rms: f64::NAN,
            w_c: f64::NAN,
            lambda: f64::NAN,
        };
        if wa > wp {
            return nan(Region::NotRobust);
        }
        if wp > self.w_max {
            return nan(Region::Infeasible);
        }
        let w_c = self.w_c(wp);
        if wa <= w_c {
            return Prediction {
                region: Region::Unconstrained,
                rms: self.g_kl * wa,
                w_c,
                lambda: 0.0,
            };
        }
        let lambda = ((wa - w_c) / wa).powf(self.spec.power);
        Prediction {
            region: Region::Transition,
            rms: ((1.0 - lambda) * self.g_kl + lambda * self.g_kh) * wa,
            w_c,
            lambda,
        }
    }

    /// W_max by enumerating every combination of box vertices over the N steps, as
    /// (5.26) is written (2^(N·N_w) combinations): for checking the support-function
    /// form on small problems only.
    pub fn w_max_by_enumeration(&self) -> Result<f64> {
        let spec = &self.spec;
        let et = match &spec.estimation {
            None => spec.e.clone(),
            Some(_) => {
                return Err(MpcError::Design(
                    "enumeration check is for the perfect-information case".into(),
                ))
            }
        };
        let nw = et.ncols();
        let n = spec.horizon;
        let bits = nw * n;
        if bits > 20 {
            return Err(MpcError::TooLarge(SizeLimit::VertexCombinations { bits }));
        }
        let ch = &spec.c + &spec.d * &self.k_h;
        let acl = &spec.a + &spec.b * &self.k_h;
        let mut maps = Vec::with_capacity(n);
        let mut l = DMatrix::identity(spec.a.nrows(), spec.a.nrows());
        for _ in 0..n {
            maps.push(&ch * &l * &et);
            l = &acl * &l;
        }
        let p = &spec.constraints.p;
        let mut w = f64::INFINITY;
        for combo in 0u64..(1u64 << bits) {
            let mut y = DVector::zeros(ch.nrows());
            for (j, m) in maps.iter().enumerate() {
                let v = DVector::from_iterator(
                    nw,
                    (0..nw).map(|i| {
                        if combo >> (j * nw + i) & 1 == 1 {
                            1.0
                        } else {
                            -1.0
                        }
                    }),
                );
                y += m * v;
            }
            for i in 0..p.nrows() {
                let den = p.row(i).dot(&y.transpose());
                if den > 0.0 {
                    w = w.min(spec.constraints.q[i] / den);
                }
            }
        }
        Ok(w)
    }
}

/// The robust MPC of Algorithm 5.1 for predicted level `wp` as an engine design: the
/// disturbance set is `E·B∞(W_p)` entering the state, nilpotent candidate, terminal
/// state at the origin, exact tightening (which is (5.8)).
pub fn design_spec(spec: &PredictionSpec, wp: f64) -> Result<DesignSpec> {
    let nw = spec.e.ncols();
    Ok(DesignSpec {
        system: LinearSystem::new(
            spec.a.clone(),
            spec.b.clone(),
            spec.c.clone(),
            spec.d.clone(),
        )?,
        disturbance: ConvexSet::image(
            spec.e.clone(),
            ConvexSet::symmetric_box(DVector::from_element(nw, wp)),
        )?,
        constraints: OutputConstraints::polytopic(spec.constraints.clone()),
        horizon: spec.horizon,
        policy: PolicySpec::Nilpotent,
        terminal: TerminalSpec::Origin,
        tightening: TighteningMethod::Exact,
        robust: true,
    })
}

/// A simulated RMS of z: robust MPC designed for `wp`, driven from the origin by `w`
/// uniform on `‖w‖∞ ≤ wa` for `steps` steps; the first `burn_in` steps are left out.
/// Errors if the design is infeasible or a step becomes infeasible (the caller chose
/// `wa > wp`).
pub fn simulated_rms(
    spec: &PredictionSpec,
    wa: f64,
    wp: f64,
    steps: usize,
    burn_in: usize,
    seed: u64,
) -> Result<f64> {
    if spec.estimation.is_some() {
        return Err(MpcError::Design(
            "simulation with estimation error needs output-feedback MPC (thesis Ch. 3), not available yet"
                .into(),
        ));
    }
    if steps <= burn_in {
        return Err(MpcError::Design(format!(
            "steps ({steps}) must exceed the burn-in ({burn_in})"
        )));
    }
    let design = Arc::new(RobustDesign::new(&design_spec(spec, wp)?)?);
    let cost = StageCost::Quadratic {
        q: spec.q.clone(),
        r: spec.r.clone(),
    };
    let problem =
        crate::problem::MpcProblem::build_with(&design, &cost, crate::problem::Formulation::Auto)?;
    let nw = spec.e.ncols();
    let actual = ConvexSet::image(
        spec.e.clone(),
        ConvexSet::symmetric_box(DVector::from_element(nw, wa)),
    )?;
    let sampler = SetSampler::new(&actual, SampleMode::Uniform)?;
    let config = SimConfig {
        x0: DVector::zeros(spec.a.nrows()),
        steps,
        mode: SampleMode::Uniform,
        options: Default::default(),
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let run = simulate_with_problem(&design, &cost, &problem, &config, &sampler, &mut rng)?;
    if let Some(k) = run.infeasible_at {
        return Err(MpcError::Design(format!(
            "the simulation became infeasible at step {k}"
        )));
    }
    let mut sum = 0.0;
    let mut count = 0usize;
    for st in run.steps.iter().skip(burn_in) {
        let x = DVector::from_column_slice(&st.x);
        let u = DVector::from_column_slice(&st.u);
        sum += (&spec.f * x + &spec.g * u).norm_squared();
        count += 1;
    }
    Ok((sum / count as f64).sqrt())
}
