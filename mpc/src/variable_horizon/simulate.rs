//! Algorithm 2.2 in closed loop on `x⁺ = A x + B u + w`, with the obstacle referee.

use super::{VhController, VhDesign, VhStep};
use crate::error::Result;
use crate::milp::MilpSettings;
use crate::sets::{HPolytope, SampleMode, SetSampler};
use crate::tightening::OutputConstraints;
use nalgebra::DVector;

/// One closed-loop run of Algorithm 2.2 on `x+ = A x + B u + w`.
#[derive(Debug, Clone, PartialEq)]
pub struct VhRun {
    /// States `x(k)`, from `x(0)`: one more than `controls`.
    pub states: Vec<DVector<f64>>,
    /// Applied controls `u(k) = u*(k|k)`.
    pub controls: Vec<DVector<f64>>,
    /// `J*(x(k))` of each solve.
    pub costs: Vec<f64>,
    /// Planned arrival `N(k)` of each solve.
    pub arrivals: Vec<usize>,
    /// Solve time of each step, seconds.
    pub solve_times: Vec<f64>,
    /// The step at which `x(k) ∈ Q` (Algorithm 2.2 step 1).
    pub reached_at: Option<usize>,
    /// The step at which the MILP gave no plan (or failed) and the run stopped, if any.
    pub infeasible_at: Option<usize>,
    /// Steps whose true output left `Y`.
    pub true_violations: usize,
    /// Steps at which the true position was inside an obstacle (deeper than the tolerance).
    pub obstacle_violations: usize,
    /// Steps whose straight path to the next sample entered an obstacle.
    pub path_incursions: usize,
    /// Steps that kept the candidate (2.52) because a limit was reached first (Remark 2.4).
    pub fallbacks: usize,
    /// Steps whose plan was the candidate (fallbacks and candidates proven optimal).
    pub candidate_steps: usize,
}

impl VhRun {
    /// Largest `J*(k+1) − J*(k) + λ` (≤ 0 means the cost fell by at least λ, (2.58)).
    pub fn worst_cost_decrease(&self, lambda: f64) -> f64 {
        self.costs
            .windows(2)
            .map(|c| c[1] - c[0] + lambda)
            .fold(f64::NEG_INFINITY, f64::max)
    }
}

/// Depth of `z` inside polytope `o` (> 0 inside: the distance-like margin of the
/// least-violated face).
pub fn inside_depth(o: &HPolytope, z: &DVector<f64>) -> f64 {
    (&o.q - &o.p * z)
        .iter()
        .zip(o.p.row_iter())
        .map(|(s, r)| s / r.norm().max(f64::MIN_POSITIVE))
        .fold(f64::INFINITY, f64::min)
}

/// Runs Algorithm 2.2 from `x0` for at most `max_steps` steps, with disturbances drawn
/// from `W` by `mode` and `seed`. The first solve uses `first_settings` (e.g. first
/// feasible), the others `settings`; `first` is that first step if already solved.
#[allow(clippy::too_many_arguments)]
pub fn simulate_vh(
    design: &VhDesign,
    x0: &DVector<f64>,
    max_steps: usize,
    mode: SampleMode,
    seed: u64,
    first_settings: MilpSettings,
    settings: MilpSettings,
    first: Option<&VhStep>,
) -> Result<VhRun> {
    use rand::SeedableRng;
    let sys = &design.spec.system;
    let sampler = SetSampler::new(&design.spec.disturbance, mode)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut ctl = match first {
        Some(f) => VhController::with_first(design.clone(), first_settings, x0.clone(), f.clone()),
        None => VhController::new(design.clone(), first_settings),
    };
    let mut x = x0.clone();
    let mut run = VhRun {
        states: vec![x.clone()],
        controls: Vec::new(),
        costs: Vec::new(),
        arrivals: Vec::new(),
        solve_times: Vec::new(),
        reached_at: None,
        infeasible_at: None,
        true_violations: 0,
        obstacle_violations: 0,
        path_incursions: 0,
        fallbacks: 0,
        candidate_steps: 0,
    };
    let y = OutputConstraints::polytopic(design.spec.constraints.clone());
    for k in 0..max_steps {
        if ctl.reached(&x) {
            run.reached_at = Some(k);
            break;
        }
        let step = match ctl.step(&x) {
            Ok(s) => s,
            Err(_) => {
                run.infeasible_at = Some(k);
                break;
            }
        };
        ctl.settings = settings;
        let u = step.plan.u[0].clone();
        if y.violated(&sys.output(&x, &u), crate::simulate::VIOLATION_TOL) {
            run.true_violations += 1;
        }
        if let Some(obs) = &design.spec.obstacles {
            let z = &obs.map * &x;
            if obs
                .list
                .iter()
                .any(|o| inside_depth(o, &z) > crate::simulate::VIOLATION_TOL)
            {
                run.obstacle_violations += 1;
            }
        }
        run.costs.push(step.plan.cost);
        run.arrivals.push(step.plan.arrival);
        run.solve_times.push(step.solve_time);
        run.fallbacks += usize::from(step.fallback);
        run.candidate_steps += usize::from(step.candidate);
        let next = &sys.a * &x + &sys.b * &u + sampler.sample(&mut rng);
        if let Some(obs) = &design.spec.obstacles {
            let (z0, z1) = (&obs.map * &x, &obs.map * &next);
            let cut = (1..20).any(|t| {
                let z = &z0 + (&z1 - &z0) * (t as f64 / 20.0);
                obs.list
                    .iter()
                    .any(|o| inside_depth(o, &z) > crate::simulate::VIOLATION_TOL)
            });
            run.path_incursions += usize::from(cut);
        }
        x = next;
        run.controls.push(u);
        run.states.push(x.clone());
    }
    if run.reached_at.is_none() && run.infeasible_at.is_none() && ctl.reached(&x) {
        run.reached_at = Some(run.controls.len());
    }
    Ok(run)
}
