//! Online estimation of disturbance bounds (thesis Section 3.A and 3.3.1).
//!
//! [`g_nm`] is `G_NM(z, λ)` of (3.44): a white Gaussian scalar signal has an unknown
//! standard deviation Σ, uniform on `[σ_min, σ_max]`; given that the maximum of N past
//! samples was z, with probability λ the maximum of the next M samples stays below
//! `G_NM(z, λ)`. By (3.34)–(3.43),
//!
//! `F_{Y|Z}(y, z) = ∫ Φ(y/σ)^M f_{Z|Σ}(z, σ) dσ / ∫ f_{Z|Σ}(z, σ) dσ`,
//! `f_{Z|Σ}(z, σ) = N Φ(z/σ)^{N−1} φ(z/σ) / σ`,
//!
//! (the inner integral of (3.43) over y is done in closed form). The σ-integrals are
//! computed by composite Gauss–Legendre quadrature with the weights in log space (so
//! that large N and extreme z neither underflow nor overflow), and G by bisection.
//! `Φ` comes from `libm::erfc`.
//!
//! [`VectorBound`] applies it along L directions (3.29)–(3.31), with the monotone
//! update (3.33) that keeps `W(k+1) ⊆ W(k)`.

use crate::error::{MpcError, Result};
use crate::sets::HPolytope;
use nalgebra::{DMatrix, DVector};

/// A standard normal sample (Box–Muller), for the Gaussian signals of Section 3.3.
pub fn standard_normal<R: rand::Rng + ?Sized>(rng: &mut R) -> f64 {
    let u1: f64 = rng.gen_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// `ln Φ(x)`, accurate in both tails (below x = −30 by the asymptotic series
/// `ln Φ(x) ≈ ln φ(x) − ln(−x) + ln(1 − 1/x² + 3/x⁴)`, where erfc underflows).
fn ln_cdf(x: f64) -> f64 {
    if x < -30.0 {
        let x2 = x * x;
        return ln_pdf(x) - (-x).ln() + (1.0 - 1.0 / x2 + 3.0 / (x2 * x2)).ln();
    }
    (0.5 * libm::erfc(-x / std::f64::consts::SQRT_2)).ln()
}

/// `ln φ(x)`.
fn ln_pdf(x: f64) -> f64 {
    -0.5 * x * x - 0.5 * (2.0 * std::f64::consts::PI).ln()
}

/// Gauss–Legendre nodes and weights on [−1, 1] (8 points).
#[allow(clippy::excessive_precision)]
const GL8: [(f64, f64); 8] = [
    (-0.960_289_856_497_536_3, 0.101_228_536_290_376_26),
    (-0.796_666_477_413_626_7, 0.222_381_034_453_374_47),
    (-0.525_532_409_916_329_0, 0.313_706_645_877_887_3),
    (-0.183_434_642_495_649_8, 0.362_683_783_378_362_0),
    (0.183_434_642_495_649_8, 0.362_683_783_378_362_0),
    (0.525_532_409_916_329_0, 0.313_706_645_877_887_3),
    (0.796_666_477_413_626_7, 0.222_381_034_453_374_47),
    (0.960_289_856_497_536_3, 0.101_228_536_290_376_26),
];

/// The bound function of Section 3.A for fixed N, M, σ range.
#[derive(Debug, Clone, PartialEq)]
pub struct BoundFunction {
    /// N: the number of past samples whose maximum z is observed.
    pub n: usize,
    /// M: the number of future samples whose maximum is bounded.
    pub m: usize,
    /// Lower end σ_min of the uniform prior on the standard deviation Σ (3.39).
    pub sigma_min: f64,
    /// Upper end σ_max of the uniform prior on the standard deviation Σ (3.39).
    pub sigma_max: f64,
    /// Quadrature panels over [σ_min, σ_max].
    pub panels: usize,
}

impl BoundFunction {
    /// The bound function for N past and M future samples with Σ uniform on
    /// `[σ_min, σ_max]` (64 quadrature panels); errors if N or M is 0 or the range is invalid.
    pub fn new(n: usize, m: usize, sigma_min: f64, sigma_max: f64) -> Result<Self> {
        if n == 0 || m == 0 {
            return Err(MpcError::Design(
                "bound estimation needs N >= 1 past and M >= 1 future samples".into(),
            ));
        }
        if !(sigma_min.is_finite()
            && sigma_max.is_finite()
            && 0.0 < sigma_min
            && sigma_min <= sigma_max)
        {
            return Err(MpcError::Design(format!(
                "need 0 < σ_min <= σ_max, got [{sigma_min}, {sigma_max}]"
            )));
        }
        Ok(Self {
            n,
            m,
            sigma_min,
            sigma_max,
            panels: 64,
        })
    }

    /// Quadrature nodes σ and log-weights `ln(w_q f_{Z|Σ}(z, σ))` (unnormalised).
    fn posterior(&self, z: f64) -> Vec<(f64, f64)> {
        let (a, b) = (self.sigma_min, self.sigma_max);
        if b == a {
            return vec![(a, 0.0)];
        }
        let h = (b - a) / self.panels as f64;
        let mut out = Vec::with_capacity(self.panels * GL8.len());
        for p in 0..self.panels {
            let mid = a + (p as f64 + 0.5) * h;
            for &(x, w) in &GL8 {
                let s = mid + 0.5 * h * x;
                let t = z / s;
                let lf =
                    (self.n as f64).ln() + (self.n as f64 - 1.0) * ln_cdf(t) + ln_pdf(t) - s.ln();
                out.push((s, (0.5 * h * w).ln() + lf));
            }
        }
        out
    }

    /// `F_{Y|Z}(y, z)`: the probability that the next M samples stay below y after a
    /// past maximum z (3.43).
    pub fn cdf(&self, y: f64, z: f64) -> f64 {
        let post = self.posterior(z);
        let top = post.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
        if !top.is_finite() {
            return f64::NAN;
        }
        let (mut num, mut den) = (0.0, 0.0);
        for &(s, lw) in &post {
            let w = (lw - top).exp();
            den += w;
            num += w * (self.m as f64 * ln_cdf(y / s)).exp();
        }
        (num / den).clamp(0.0, 1.0)
    }

    /// `G_NM(z, λ)` (3.44), by bisection (to 1e-10 relative).
    pub fn g(&self, z: f64, lambda: f64) -> Result<f64> {
        if !(lambda > 0.0 && lambda < 1.0) {
            return Err(MpcError::OutOfRange {
                what: "probability λ".into(),
                requirement: "in (0, 1)",
                value: lambda,
            });
        }
        if !z.is_finite() {
            return Err(MpcError::OutOfRange {
                what: "past maximum".into(),
                requirement: "finite",
                value: z,
            });
        }
        if self.cdf(z, z).is_nan() {
            return Err(MpcError::Design(format!(
                "the past maximum {z} is impossible for σ in [{}, {}]",
                self.sigma_min, self.sigma_max
            )));
        }
        let mut lo = z.min(0.0) - 10.0 * self.sigma_max;
        let mut hi = z.max(0.0) + 20.0 * self.sigma_max;
        while self.cdf(hi, z) < lambda {
            hi *= 2.0;
        }
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if self.cdf(mid, z) < lambda {
                lo = mid;
            } else {
                hi = mid;
            }
            if hi - lo <= 1e-10 * (1.0 + hi.abs()) {
                break;
            }
        }
        Ok(0.5 * (lo + hi))
    }
}

/// `G_NM(z, λ)` in one call.
pub fn g_nm(
    z: f64,
    lambda: f64,
    n: usize,
    m: usize,
    sigma_min: f64,
    sigma_max: f64,
) -> Result<f64> {
    BoundFunction::new(n, m, sigma_min, sigma_max)?.g(z, lambda)
}

/// A polytopic bound `{w : E w ≤ q}` estimated from samples along the rows of E
/// (3.29)–(3.31), only ever shrinking (3.33).
#[derive(Debug, Clone, PartialEq)]
pub struct VectorBound {
    /// `E = [e_1 … e_L]ᵀ` (3.29): one row per bounded direction, `Nx` columns.
    pub directions: DMatrix<f64>,
    /// Current offsets `q(k)` of `W(k) = {w : E w ≤ q(k)}`, one per row of E.
    pub q: DVector<f64>,
    /// λ′: the probability that all of the next M samples lie in the set.
    pub lambda_prime: f64,
    /// The prior range of each direction's standard deviation, as fractions of its
    /// current bound: `σ ∈ [lo·q_i/3, hi·q_i/3]` (the prior bound read as 3σ).
    pub sigma_fraction: (f64, f64),
}

impl VectorBound {
    /// The bound from directions E, initial offsets `q(0)` (finite, > 0) and probability
    /// λ′ ∈ (0, 1); the σ prior defaults to `(0.01, 1.0)` of each `q_i/3`.
    pub fn new(directions: DMatrix<f64>, q0: DVector<f64>, lambda_prime: f64) -> Result<Self> {
        if directions.nrows() != q0.len() {
            return Err(crate::error::dim_err(
                "bound offsets q(0)",
                directions.nrows(),
                q0.len(),
            ));
        }
        if !(lambda_prime > 0.0 && lambda_prime < 1.0) {
            return Err(MpcError::OutOfRange {
                what: "λ′".into(),
                requirement: "in (0, 1)",
                value: lambda_prime,
            });
        }
        if q0.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(MpcError::Design("q(0) must be finite and > 0".into()));
        }
        Ok(Self {
            directions,
            q: q0,
            lambda_prime,
            sigma_fraction: (0.01, 1.0),
        })
    }

    /// λ of (3.31) for the L directions.
    pub fn lambda(&self) -> f64 {
        1.0 - (1.0 - self.lambda_prime) / self.directions.nrows() as f64
    }

    /// The current estimate `W(k) = {w : E w ≤ q(k)}` (3.29) as a polytope.
    pub fn set(&self) -> Result<HPolytope> {
        HPolytope::new(self.directions.clone(), self.q.clone())
    }

    /// (3.33) with (3.30): from all samples so far (N of them) predict the next M, and
    /// lower each offset that the estimate lowers. Returns true if any offset moved.
    pub fn update(&mut self, samples: &[DVector<f64>], future: usize) -> Result<bool> {
        if samples.is_empty() {
            return Ok(false);
        }
        let lambda = self.lambda();
        let mut moved = false;
        if let Some(w) = samples.iter().find(|w| w.len() != self.directions.ncols()) {
            return Err(crate::error::dim_err(
                "prediction-error sample",
                self.directions.ncols(),
                w.len(),
            ));
        }
        for i in 0..self.directions.nrows() {
            let e = self.directions.row(i).transpose();
            let z = samples
                .iter()
                .map(|w| e.dot(w))
                .fold(f64::NEG_INFINITY, f64::max);
            let s_hi = self.sigma_fraction.1 * self.q[i] / 3.0;
            let s_lo = (self.sigma_fraction.0 * self.q[i] / 3.0).min(s_hi);
            let g = BoundFunction::new(samples.len(), future.max(1), s_lo, s_hi)?.g(z, lambda)?;
            // a bound must stay positive (the set must keep the origin)
            if g < self.q[i] && g > 0.0 {
                self.q[i] = g;
                moved = true;
            }
        }
        Ok(moved)
    }
}
