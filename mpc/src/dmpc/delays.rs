//! Decentralized MPC with computation and communication delays (thesis Section 4.8,
//! Algorithm 4.2), in process.
//!
//! Subsystem p measures at `kT + t_p` and applies its control from `kT + t̄_p`
//! (`t_p < t̄_p`, and `t̄_p ≤ t_{p+1}` along the planning order, `t̄_last < T`). Its
//! state is taken at its own application instants, `x_p(k) = x_p(kT + t̄_p)`, so that
//! it has the form (4.16) with an effective noise bounded as in Section 3.2.5 (the
//! measurement propagated over `D_p = t̄_p − t_p` by (4.14)); the disturbance is a force
//! held over each of the subsystem's control intervals. The coupled constraints are
//! enforced at the common instants `kT + t̄_last` (4.19), through the modified output
//! maps `C̃_p = C_p Φ_p(Δ_p)`, `D̃_p = C_p Γ_p(Δ_p) + D_p`, `Δ_p = t̄_last − t̄_p` (4.25),
//! and the set `Y ∼ (−C_1)E_1 ∼ … ∼ (−C_P)E_P` (4.22; the thesis writes C_pE_p, the same set for symmetric errors), where `E_p` is the error of
//! propagating the estimate to the common instant (4.21).

use super::team::{SubsystemSpec, TeamSpec};
use crate::error::{MpcError, Result, TimingError};
use crate::sets::ConvexSet;
use crate::system::{zoh_terms, LinearSystem};
use crate::tightening::OutputConstraints;
use crate::time_delay::DelayModel;
use nalgebra::{DMatrix, DVector};

/// Measurement and application instants within the period, per subsystem.
#[derive(Debug, Clone, PartialEq)]
pub struct TeamTiming {
    /// Step length T.
    pub period: f64,
    /// `t_p`: measurement instant of subsystem p within the step (`0 ≤ t_p < t̄_p`), indexed by
    /// subsystem.
    pub measure: Vec<f64>,
    /// `t̄_p`: instant from which subsystem p applies its new control (`t̄_p ≤` the next
    /// subsystem's `t_p` along the order, `t̄_last < T`), indexed by subsystem.
    pub apply: Vec<f64>,
}

/// One subsystem's continuous-time model and disturbance force bound.
#[derive(Debug, Clone, PartialEq)]
pub struct ContinuousSubsystem {
    /// Continuous state matrix `A_c`, `Nx × Nx`.
    pub ac: DMatrix<f64>,
    /// Continuous input matrix `B_c`, `Nx × Nu` (also the force input, `E_c = B_c`).
    pub bc: DMatrix<f64>,
    /// `w_c`: a force entering like the control (E_c = B_c), held per control interval.
    pub force: ConvexSet,
    /// Measurement error of the (delayed) state.
    pub noise: ConvexSet,
}

/// The team of Algorithm 4.2: the modified specification and what the plant needs.
#[derive(Debug, Clone)]
pub struct DelayedTeam {
    /// The team with C̃_p, D̃_p, effective noises and Y ∼ ⊕ C_p E_p.
    pub spec: TeamSpec,
    /// The team as if there were no delay (for the delay-ignoring baseline).
    pub original: TeamSpec,
    /// Per subsystem: the delay model over `D_p = t̄_p − t_p` (4.14) and its sampled matrices.
    pub models: Vec<DelayModel>,
    /// Per subsystem: the continuous model, force bound and measurement noise.
    pub subsystems: Vec<ContinuousSubsystem>,
    /// Φ_p(Δ_p), Γ_p(Δ_p), M_p(Δ_p) to the common instant.
    pub to_common: Vec<(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)>,
    /// The measurement and application instants the team was built for.
    pub timing: TeamTiming,
    /// The planning order (subsystem indices) the timing follows.
    pub order: Vec<usize>,
}

impl DelayedTeam {
    /// Builds the modified team. `spec`'s subsystem systems provide C_p, D_p (their A,
    /// B are replaced by the sampled continuous model) and the policies, terminal sets
    /// and costs.
    pub fn new(
        spec: &TeamSpec,
        subsystems: &[ContinuousSubsystem],
        timing: &TeamTiming,
        order: &[usize],
    ) -> Result<Self> {
        let np = spec.subsystems.len();
        if subsystems.len() != np || timing.measure.len() != np || timing.apply.len() != np {
            return Err(crate::error::dim_err(
                "subsystem models and timings",
                np,
                subsystems
                    .len()
                    .min(timing.measure.len())
                    .min(timing.apply.len()),
            ));
        }
        super::team::check_order(order, np)?;
        // timing along the planning order
        let mut prev_apply = 0.0;
        for (i, &p) in order.iter().enumerate() {
            let (t, tb) = (timing.measure[p], timing.apply[p]);
            if !(t >= prev_apply && t < tb && tb < timing.period) {
                return Err(MpcError::Timing(TimingError::SubsystemOrder {
                    subsystem: p,
                    position: i,
                    measure: t,
                    apply: tb,
                    prev_apply,
                    period: timing.period,
                }));
            }
            prev_apply = tb;
        }
        let last = timing.apply[*order.last().expect("a team")];
        let mut models = Vec::with_capacity(np);
        let mut to_common = Vec::with_capacity(np);
        let mut subs = Vec::with_capacity(np);
        let mut originals = Vec::with_capacity(np);
        let mut error_parts = Vec::new();
        for (p, (s, cs)) in spec.subsystems.iter().zip(subsystems).enumerate() {
            let model = DelayModel::new(
                &cs.ac,
                &cs.bc,
                &cs.bc,
                timing.period,
                timing.apply[p] - timing.measure[p],
            )?;
            let delta = last - timing.apply[p];
            let (phi, gamma) = zoh_terms(&cs.ac, &cs.bc, delta)?;
            // E_c = B_c: the force's integral over Δ is Γ(Δ)
            let m = gamma.clone();
            let (c, d) = (&s.system.c, &s.system.d);
            let ct = c * &phi;
            let dt = c * &gamma + d;
            // (4.21): e_p = Φ(Δ)(x̂_p(k) − x_p(k)) − M(Δ) w_c(k)
            let e_delay = model.error_set(&cs.force, &cs.noise)?;
            let e_common = ConvexSet::sum(vec![
                ConvexSet::image(phi.clone(), e_delay)?,
                ConvexSet::image(-&m, cs.force.clone())?,
            ])?;
            // the true output is ŷ − C_p e_p: Y ∼ (−C_p)E_p
            error_parts.push(ConvexSet::image(-c, e_common)?);
            subs.push(SubsystemSpec {
                system: LinearSystem::new(model.a.clone(), model.b.clone(), ct, dt)?,
                disturbance: model.prediction_error_correlated(&cs.force, &cs.noise)?,
                ..s.clone()
            });
            originals.push(SubsystemSpec {
                system: LinearSystem::new(model.a.clone(), model.b.clone(), c.clone(), d.clone())?,
                disturbance: model.disturbance(&cs.force)?,
                ..s.clone()
            });
            models.push(model);
            to_common.push((phi, gamma, m));
        }
        // (4.22): Y ∼ C_1E_1 ∼ … (one Pontryagin difference by the sum)
        let polytope = spec
            .constraints
            .polytope
            .pontryagin_difference(&ConvexSet::sum(error_parts)?)?;
        if !spec.constraints.socs.is_empty() {
            return Err(MpcError::Design(
                "Algorithm 4.2 here supports polytopic team constraints".into(),
            ));
        }
        Ok(Self {
            spec: TeamSpec {
                subsystems: subs,
                constraints: OutputConstraints::polytopic(polytope),
                horizon: spec.horizon,
                tightening: spec.tightening,
            },
            original: TeamSpec {
                subsystems: originals,
                ..spec.clone()
            },
            models,
            subsystems: subsystems.to_vec(),
            to_common,
            timing: timing.clone(),
            order: order.to_vec(),
        })
    }
}

/// The true plant over one control interval of subsystem p (see [`DelayedTeam::advance`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Advanced {
    /// The state at the common instant `kT + t̄_last` (the referee's, (4.19)).
    pub common: DVector<f64>,
    /// The control in force at the common instant (the previous one if the new one
    /// came later still).
    pub common_control: DVector<f64>,
    /// The state at the next measurement instant `(k+1)T + t_p` (noise-free).
    pub measured: DVector<f64>,
    /// The state at the next application instant `(k+1)T + t̄_p`.
    pub next: DVector<f64>,
}

impl DelayedTeam {
    /// The specification the planners design with: Algorithm 4.2's (`compensate`) or
    /// the delay-ignoring baseline's.
    pub fn design_spec(&self, compensate: bool) -> &TeamSpec {
        if compensate {
            &self.spec
        } else {
            &self.original
        }
    }

    /// Subsystem p's computation allowance `t̄_p − t_p`.
    pub fn allowance(&self, p: usize) -> f64 {
        self.timing.apply[p] - self.timing.measure[p]
    }

    /// The noise-free measurement of a plant resting at `x0` before the start: the
    /// state `D_p` before the first application instant, `e^{−A_c D_p} x0`.
    pub fn initial_measurement(&self, p: usize, x0: &DVector<f64>) -> Result<DVector<f64>> {
        let inv = self.models[p]
            .phi_d
            .clone()
            .try_inverse()
            .ok_or(MpcError::Timing(TimingError::SingularTeamDelayMap))?;
        Ok(inv * x0)
    }

    /// The state the planner of subsystem p uses: (4.14)/(3.26), the measurement
    /// propagated over `D_p` with the control in force `u_prev` (`compensate`), or the
    /// raw measurement (the baseline that ignores the delay).
    pub fn estimate(
        &self,
        p: usize,
        z: &DVector<f64>,
        u_prev: &DVector<f64>,
        compensate: bool,
    ) -> DVector<f64> {
        if compensate {
            self.models[p].predict(z, u_prev)
        } else {
            z.clone()
        }
    }

    /// The true plant over subsystem p's control interval `[kT + t̄_p, (k+1)T + t̄_p)`
    /// from its state `x` at `kT + t̄_p`, with the force `w` held over the interval. The
    /// control `u` acts from `late` (model time after `kT + t̄_p`; 0 when on time) and
    /// `u_prev` holds until then. On time, the sampled matrices are used directly.
    pub fn advance(
        &self,
        p: usize,
        x: &DVector<f64>,
        u_prev: &DVector<f64>,
        u: &DVector<f64>,
        late: f64,
        w: &DVector<f64>,
    ) -> Result<Advanced> {
        let md = &self.models[p];
        let (phi, gamma, m) = &self.to_common[p];
        if late == 0.0 {
            return Ok(Advanced {
                common: phi * x + gamma * u + m * w,
                common_control: u.clone(),
                measured: &md.phi_rest * x + &md.gamma_rest * u + &md.m_rest * w,
                next: &md.a * x + &md.b * u + &md.g_t * w,
            });
        }
        if !(late.is_finite() && late > 0.0 && late < self.timing.period) {
            return Err(MpcError::Timing(TimingError::CommandTooLate {
                late,
                period: self.timing.period,
            }));
        }
        // E_c = B_c: the force adds to the control
        let (before, after) = (u_prev + w, u + w);
        let cs = &self.subsystems[p];
        let upto = |tau: f64| -> Result<DVector<f64>> {
            let first = late.min(tau);
            crate::system::propagate_piecewise(
                &cs.ac,
                &cs.bc,
                x,
                &[(first, &before), (tau - first, &after)],
            )
        };
        let t = &self.timing;
        let last = t.apply[*self.order.last().expect("a team")];
        let delta = last - t.apply[p];
        Ok(Advanced {
            common: upto(delta)?,
            common_control: if late > delta {
                u_prev.clone()
            } else {
                u.clone()
            },
            measured: upto(t.period - md.delay)?,
            next: upto(t.period)?,
        })
    }
}

/// One run of the team with delays.
#[derive(Debug, Clone, PartialEq)]
pub struct DelayedTeamRun {
    /// The step at which some subsystem was infeasible and the run stopped, if any.
    pub infeasible_at: Option<usize>,
    /// Common instants at which the true summed outputs left Y.
    pub true_violations: usize,
    /// Largest `(P y − q)_i / |q_i| + 1` of the true outputs at the common instants.
    pub max_coupled: f64,
    /// Per subsystem: `x̂_p(k+1) − A x̂_p(k) − B u_p(k)` of the states the planners used.
    pub prediction_errors: Vec<Vec<DVector<f64>>>,
    /// `[step][subsystem]`: the true state at the subsystem's application instant
    /// `kT + t̄_p` and the control applied from it.
    pub states: Vec<Vec<DVector<f64>>>,
    /// `[step][subsystem]`: the control each subsystem applied from `kT + t̄_p`.
    pub controls: Vec<Vec<DVector<f64>>>,
}

impl DelayedTeamRun {
    /// The largest `‖·‖∞` of the planners' prediction errors.
    pub fn max_prediction_error(&self) -> f64 {
        self.prediction_errors
            .iter()
            .flatten()
            .map(|e| e.amax())
            .fold(0.0, f64::max)
    }
}
