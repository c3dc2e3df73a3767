//! Adaptive robust MPC (thesis Section 3.3.2, Algorithm 3.3): the prediction errors
//! `w(k) = x(k+1) − A x(k) − B u(k)` (3.32) are stored, and every `update_every` steps
//! the disturbance set `W(k) = {w : E w ≤ q(k)}` is re-estimated by [`VectorBound`]
//! (never growing, (3.33)) and the constraints re-tightened. A shrinking W only enlarges
//! the tightened sets, so the current plan stays feasible across an update (the
//! guarantee is probabilistic: it holds while the errors stay inside W(k)).

use crate::bounds::VectorBound;
use crate::controller::{ControllerOptions, RobustMpc};
use crate::cost::StageCost;
use crate::design::{DesignSpec, RobustDesign};
use crate::error::{MpcError, Result};
use crate::sets::ConvexSet;
use nalgebra::DVector;
use std::sync::Arc;

/// Settings of an adaptive run.
#[derive(Debug, Clone, PartialEq)]
pub struct AdaptiveConfig {
    /// Number of closed-loop steps to simulate (fewer if the problem becomes infeasible).
    pub steps: usize,
    /// Steps between error-set updates.
    pub update_every: usize,
}

/// What an adaptive run did.
#[derive(Debug, Clone, PartialEq)]
pub struct AdaptiveRun {
    /// States `x(k)` at which a control was applied, k = 0, 1, ….
    pub states: Vec<DVector<f64>>,
    /// Applied controls `u(k) = u*(k|k)`, one per entry of `states`.
    pub controls: Vec<DVector<f64>>,
    /// Measured prediction errors `w(k) = x(k+1) − x(k+1|k)` (3.32), one per step.
    pub prediction_errors: Vec<DVector<f64>>,
    /// `(step, q)` after each update (and the initial `(0, q(0))`).
    pub bounds: Vec<(usize, DVector<f64>)>,
    /// `(step, offsets of Y(1))` for the design in force from that step.
    pub y1: Vec<(usize, DVector<f64>)>,
    /// The step at which the MPC problem was infeasible and the run stopped, if any.
    pub infeasible_at: Option<usize>,
    /// Steps whose true output `y(k)` violated the original constraint set Y.
    pub true_violations: usize,
    /// Control energy `Σ_k ‖u(k)‖²` over the run.
    pub control_energy: f64,
}

fn design(base: &DesignSpec, bound: &VectorBound) -> Result<Arc<RobustDesign>> {
    let mut spec = base.clone();
    spec.disturbance = ConvexSet::Polytope(bound.set()?);
    Ok(Arc::new(RobustDesign::new(&spec)?))
}

/// Runs Algorithm 3.3 from `x0`; `disturbance` draws the true w(k) (any distribution).
pub fn simulate_adaptive(
    base: &DesignSpec,
    cost: &StageCost,
    mut bound: VectorBound,
    x0: &DVector<f64>,
    config: &AdaptiveConfig,
    mut disturbance: impl FnMut() -> DVector<f64>,
) -> Result<AdaptiveRun> {
    if config.update_every == 0 {
        return Err(MpcError::MustBeAtLeastOne {
            what: "update_every",
        });
    }
    let sys = base.system.clone();
    let mut d = design(base, &bound)?;
    let mut ctl = RobustMpc::new(d.clone(), cost.clone(), ControllerOptions::default())?;
    let mut run = AdaptiveRun {
        states: Vec::with_capacity(config.steps.min(crate::simulate::RESERVE_STEPS)),
        controls: Vec::with_capacity(config.steps.min(crate::simulate::RESERVE_STEPS)),
        prediction_errors: Vec::with_capacity(config.steps.min(crate::simulate::RESERVE_STEPS)),
        bounds: vec![(0, bound.q.clone())],
        y1: vec![(0, d.outputs.offsets[1.min(d.outputs.len() - 1)].clone())],
        infeasible_at: None,
        true_violations: 0,
        control_energy: 0.0,
    };
    let mut x = x0.clone();
    for k in 0..config.steps {
        if k > 0
            && k % config.update_every == 0
            && bound.update(&run.prediction_errors, config.steps - k)?
        {
            d = design(base, &bound)?;
            ctl = RobustMpc::new(d.clone(), cost.clone(), ControllerOptions::default())?;
            run.bounds.push((k, bound.q.clone()));
            run.y1
                .push((k, d.outputs.offsets[1.min(d.outputs.len() - 1)].clone()));
        }
        let Some(u) = ctl.step(&x)?.control else {
            run.infeasible_at = Some(k);
            break;
        };
        let y = sys.output(&x, &u);
        if base
            .constraints
            .violated(&y, crate::simulate::VIOLATION_TOL)
        {
            run.true_violations += 1;
        }
        run.control_energy += u.norm_squared();
        let w = disturbance();
        let next = sys.step(&x, &u) + &w;
        // (3.32): the error of the first prediction, known at k + 1
        run.prediction_errors.push(&next - sys.step(&x, &u));
        run.states.push(x);
        run.controls.push(u);
        x = next;
    }
    Ok(run)
}
