//! Robust MPC with a known measurement delay `D < T` (thesis Section 3.2.5, Algorithm
//! 3.2): the measurement taken at `kT − D` is propagated over the delay with the known
//! control (3.26), and the residual — the measurement error carried forward and the
//! disturbance during the delay (3.28) — is treated as an estimation error (Section
//! 3.2.1).
//!
//! Model: `ẋ = A_c x + B_c u + E_c w_c` (3.21), zero-order-hold control (3.22), and the
//! continuous disturbance `w_c` held constant over each step (so that the discrete
//! disturbance is `w(k) = G_T w_c(k)`, `G_T = ∫₀ᵀ e^{A_c s} ds E_c`, as in Section 2.5.1
//! where W = B·[−0.3, 0.3] is a force held for the step). Over the delay window
//! `[kT − D, kT)` the disturbance is then `w_c(k−1)`, so (3.28) reads
//! `e(k) = e^{A_c D} n(k) − M_D w_c(k−1)`, `M_D = ∫₀ᴰ e^{A_c s} ds E_c`, and the
//! effective noise (3.5) of the estimate is
//! `w̃(k) = (G_T − M_D) w_c(k) + A M_D w_c(k−1) + e^{A_c D} n(k+1) − A e^{A_c D} n(k)`:
//! four independent terms (the "correlated" bound); treating w(k), e(k+1), e(k) as
//! independent gives (3.7).

use crate::controller::RobustMpc;
use crate::error::{MpcError, Result, TimingError};
use crate::sets::{ConvexSet, SetSampler};
use crate::system::zoh_terms;
use crate::tightening::OutputConstraints;
use nalgebra::{DMatrix, DVector};

/// The delayed-measurement model.
#[derive(Debug, Clone, PartialEq)]
pub struct DelayModel {
    /// Continuous state matrix `A_c`, `Nx × Nx` (3.21).
    pub ac: DMatrix<f64>,
    /// Continuous input matrix `B_c`, `Nx × Nu` (3.21).
    pub bc: DMatrix<f64>,
    /// Continuous disturbance input matrix `E_c`, `Nx × Nw` (3.21).
    pub ec: DMatrix<f64>,
    /// Step length T (> 0).
    pub period: f64,
    /// Measurement delay D, `0 ≤ D < T` (same time unit as T).
    pub delay: f64,
    /// Discrete `A = e^{A_c T}`, `B`, and the disturbance map `G_T`.
    pub a: DMatrix<f64>,
    /// Discrete `B = ∫₀ᵀ e^{A_c s} ds B_c` (3.23).
    pub b: DMatrix<f64>,
    /// `G_T = ∫₀ᵀ e^{A_c s} ds E_c`: maps the held `w_c(k)` to `w(k)`.
    pub g_t: DMatrix<f64>,
    /// Over the delay: `e^{A_c D}`, `∫₀ᴰ e^{A_c s} ds B_c`, `M_D`.
    pub phi_d: DMatrix<f64>,
    /// `∫₀ᴰ e^{A_c s} ds B_c`: the held control's effect over the delay (3.26).
    pub gamma_d: DMatrix<f64>,
    /// `M_D = ∫₀ᴰ e^{A_c s} ds E_c`: the held disturbance's effect over the delay (3.28).
    pub m_d: DMatrix<f64>,
    /// From the step start to the measurement instant `T − D`.
    pub phi_rest: DMatrix<f64>,
    /// `∫₀^{T−D} e^{A_c s} ds B_c`: the control's effect up to the measurement instant.
    pub gamma_rest: DMatrix<f64>,
    /// `∫₀^{T−D} e^{A_c s} ds E_c`: the disturbance's effect up to the measurement instant.
    pub m_rest: DMatrix<f64>,
}

impl DelayModel {
    /// The model for step T and delay D (errors unless T > 0 and 0 ≤ D < T).
    pub fn new(
        ac: &DMatrix<f64>,
        bc: &DMatrix<f64>,
        ec: &DMatrix<f64>,
        period: f64,
        delay: f64,
    ) -> Result<Self> {
        if !(period.is_finite() && period > 0.0) {
            return Err(MpcError::OutOfRange {
                what: "the step length T".into(),
                requirement: "> 0",
                value: period,
            });
        }
        if !(delay.is_finite() && (0.0..period).contains(&delay)) {
            return Err(MpcError::Timing(TimingError::Delay { delay, period }));
        }
        let (a, b) = zoh_terms(ac, bc, period)?;
        let (_, g_t) = zoh_terms(ac, ec, period)?;
        let (phi_d, gamma_d) = zoh_terms(ac, bc, delay)?;
        let (_, m_d) = zoh_terms(ac, ec, delay)?;
        let (phi_rest, gamma_rest) = zoh_terms(ac, bc, period - delay)?;
        let (_, m_rest) = zoh_terms(ac, ec, period - delay)?;
        Ok(Self {
            ac: ac.clone(),
            bc: bc.clone(),
            ec: ec.clone(),
            period,
            delay,
            a,
            b,
            g_t,
            phi_d,
            gamma_d,
            m_d,
            phi_rest,
            gamma_rest,
            m_rest,
        })
    }

    /// (3.26): the estimate of x(kT) from the (noisy) state measured at kT − D and the
    /// control u(k−1) in force over the delay.
    pub fn predict(&self, measured: &DVector<f64>, u_prev: &DVector<f64>) -> DVector<f64> {
        &self.phi_d * measured + &self.gamma_d * u_prev
    }

    /// The equivalent estimation error set (3.28): `e^{A_c D} N ⊕ (−M_D) W_c`.
    pub fn error_set(&self, wc: &ConvexSet, n: &ConvexSet) -> Result<ConvexSet> {
        ConvexSet::sum(vec![
            ConvexSet::image(self.phi_d.clone(), n.clone())?,
            ConvexSet::image(-&self.m_d, wc.clone())?,
        ])
    }

    /// The discrete disturbance set `G_T W_c`.
    pub fn disturbance(&self, wc: &ConvexSet) -> Result<ConvexSet> {
        ConvexSet::image(self.g_t.clone(), wc.clone())
    }

    /// (3.7): `W ⊕ E ⊕ (−A)E`.
    pub fn prediction_error_simple(&self, wc: &ConvexSet, n: &ConvexSet) -> Result<ConvexSet> {
        let e = self.error_set(wc, n)?;
        ConvexSet::sum(vec![
            self.disturbance(wc)?,
            e.clone(),
            ConvexSet::image(-&self.a, e)?,
        ])
    }

    /// The effective noise over its independent terms (module docs).
    pub fn prediction_error_correlated(&self, wc: &ConvexSet, n: &ConvexSet) -> Result<ConvexSet> {
        ConvexSet::sum(vec![
            ConvexSet::image(&self.g_t - &self.m_d, wc.clone())?,
            ConvexSet::image(&self.a * &self.m_d, wc.clone())?,
            ConvexSet::image(self.phi_d.clone(), n.clone())?,
            ConvexSet::image(-&self.a * &self.phi_d, n.clone())?,
        ])
    }
}

/// How the controller treats the delayed measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DelayHandling {
    /// Algorithm 2.1 on the measurement as if it were x(kT).
    Ignore,
    /// Algorithm 3.2: propagate over the delay (3.26).
    Compensate,
}

/// One closed-loop run with a delayed measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct DelayRun {
    /// True states `x(kT)` at which a control was applied.
    pub states: Vec<DVector<f64>>,
    /// Applied controls `u(k)`, one per entry of `states`.
    pub controls: Vec<DVector<f64>>,
    /// `x̂(k+1) − A x̂(k) − B u(k)`, the prediction errors of the state the controller used.
    pub prediction_errors: Vec<DVector<f64>>,
    /// The step at which the problem was infeasible and the run stopped, if any.
    pub infeasible_at: Option<usize>,
    /// Steps whose true output `C x + D u` left the true constraints.
    pub true_violations: usize,
}

/// Runs `steps` steps on the true continuous plant (sampled exactly): at kT − D the
/// state is measured (plus `n`), the controller acts at kT.
#[allow(clippy::too_many_arguments)]
pub fn simulate_delay(
    controller: &mut RobustMpc,
    model: &DelayModel,
    handling: DelayHandling,
    true_constraints: &OutputConstraints,
    x0: &DVector<f64>,
    steps: usize,
    wc: &SetSampler,
    n: &SetSampler,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> Result<DelayRun> {
    let sys = controller.design().system.clone();
    let nu = sys.nu();
    if x0.len() != model.a.nrows() || sys.nx() != model.a.nrows() {
        return Err(crate::error::dim_err(
            "initial state / design state",
            model.a.nrows(),
            x0.len(),
        ));
    }
    let mut x = x0.clone();
    let mut u_prev = DVector::zeros(nu);
    // the state at (k−1)T + (T − D), where the measurement for step k is taken; before
    // the start the plant rests with u = 0, so x(−D) = e^{−A_c D} x0
    let mut measured = model
        .phi_d
        .clone()
        .try_inverse()
        .ok_or(MpcError::Timing(TimingError::SingularDelayMap))?
        * &x;
    let mut run = DelayRun {
        states: Vec::new(),
        controls: Vec::new(),
        prediction_errors: Vec::new(),
        infeasible_at: None,
        true_violations: 0,
    };
    let mut last: Option<(DVector<f64>, DVector<f64>)> = None;
    for k in 0..steps {
        let z = &measured + n.sample(rng);
        let used = match handling {
            DelayHandling::Ignore => z,
            DelayHandling::Compensate => model.predict(&z, &u_prev),
        };
        if let Some((xp, up)) = &last {
            run.prediction_errors
                .push(&used - &model.a * xp - &model.b * up);
        }
        let Some(u) = controller.step(&used)?.control else {
            run.infeasible_at = Some(k);
            break;
        };
        let y = sys.output(&x, &u);
        if true_constraints.violated(&y, crate::simulate::VIOLATION_TOL) {
            run.true_violations += 1;
        }
        run.states.push(x.clone());
        run.controls.push(u.clone());
        // the step: disturbance w_c(k) held; the next measurement at (k+1)T − D
        let w = wc.sample(rng);
        measured = &model.phi_rest * &x + &model.gamma_rest * &u + &model.m_rest * &w;
        x = &model.a * &x + &model.b * &u + &model.g_t * &w;
        last = Some((used, u.clone()));
        u_prev = u;
    }
    Ok(run)
}
