//! Closed-loop simulation of Algorithm 2.1 on the true plant (eq. 2.1 with disturbances
//! drawn from W) and parallel, seeded Monte Carlo.

use crate::controller::{ControllerOptions, RobustMpc};
use crate::cost::StageCost;
use crate::design::RobustDesign;
use crate::error::{dim_err, Result};
use crate::problem::MpcProblem;
use crate::sets::{SampleMode, SetSampler};
use crate::solver::SolveStatus;
use nalgebra::DVector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::sync::Arc;

/// A true output beyond its bound by more than this counts as a violation.
pub const VIOLATION_TOL: f64 = 1e-6;

/// One closed-loop step.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StepRecord {
    /// Step index k.
    pub k: usize,
    /// True (measured) state `x(k)`.
    pub x: Vec<f64>,
    /// Applied control `u(k)`.
    pub u: Vec<f64>,
    /// Cost of the plan in force.
    pub plan_cost: f64,
    /// Solver status of this step's solve.
    pub status: SolveStatus,
    /// Whether the candidate solution (2.15) was applied instead of a fresh optimum (Remark 2.4).
    pub used_candidate: bool,
    /// Wall-clock solve time, microseconds.
    pub solve_time_us: f64,
    /// `min_i (q − P y)_i` (and cone margins) for the true output `y = C x + D u`
    /// against the original `Y`: bound − value, so below `−VIOLATION_TOL` is a
    /// true-constraint violation (and counted in `RunRecord::true_violations`).
    pub margin: f64,
}

/// One closed-loop run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunRecord {
    /// One record per applied step, k = 0, 1, ….
    pub steps: Vec<StepRecord>,
    /// First step at which no feasible plan existed (the run stops there).
    pub infeasible_at: Option<usize>,
    /// Applied steps whose true output left `Y`, plus an infeasible final step whose state
    /// alone already breaks the state-only rows of `Y`.
    pub true_violations: usize,
    /// Steps that applied the candidate solution instead of a fresh optimum (Remark 2.4).
    pub fallbacks: usize,
    /// Σ ℓ(u(k), x(k)) over the applied steps.
    pub total_cost: f64,
    /// Σ ‖u(k)‖₁.
    pub fuel: f64,
    /// State at the end of the run (after the last applied control).
    pub final_state: Vec<f64>,
    /// For a run that stopped infeasible: the margin of the constraints on the state
    /// alone at that step, in the sense of [`StepRecord::margin`] (no input is applied,
    /// so only those rows can be judged).
    pub stop_margin: Option<f64>,
    /// The solver that ran the online problems (`auto` resolved).
    pub solver: crate::solver::SolverKind,
}

impl RunRecord {
    /// The smallest true margin of the run: over the applied steps and the state at an
    /// infeasible stop. Below `−VIOLATION_TOL` exactly when `true_violations > 0`.
    pub fn min_margin(&self) -> f64 {
        self.steps
            .iter()
            .map(|s| s.margin)
            .chain(self.stop_margin)
            .fold(f64::INFINITY, f64::min)
    }
}

/// Record vectors reserve room for at most this many steps up front and grow past it:
/// the reservation is a speed hint, and reserving a huge `steps` at once failed.
pub(crate) const RESERVE_STEPS: usize = 1 << 16;

/// Simulation settings.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Initial state `x(0)`.
    pub x0: DVector<f64>,
    /// Number of steps to simulate (the run stops earlier if the problem becomes infeasible).
    pub steps: usize,
    /// How the disturbances `w(k)` are drawn from W in [`monte_carlo`] (the single-run functions
    /// take a sampler instead).
    pub mode: SampleMode,
    /// Solver settings, time budget and formulation of the controller.
    pub options: ControllerOptions,
}

/// Runs Algorithm 2.1 for `config.steps` steps on the true plant
/// `x(k+1) = A x(k) + B u(k) + w(k)`, `w(k)` drawn by `sampler`.
pub fn simulate_run(
    design: &Arc<RobustDesign>,
    cost: &StageCost,
    config: &SimConfig,
    sampler: &SetSampler,
    rng: &mut ChaCha8Rng,
) -> Result<RunRecord> {
    let problem = MpcProblem::build_with(design, cost, config.options.formulation)?;
    simulate_with_problem(design, cost, &problem, config, sampler, rng)
}

/// [`simulate_run`] on a problem built beforehand (Monte Carlo runs share one).
pub fn simulate_with_problem(
    design: &Arc<RobustDesign>,
    cost: &StageCost,
    problem: &MpcProblem,
    config: &SimConfig,
    sampler: &SetSampler,
    rng: &mut ChaCha8Rng,
) -> Result<RunRecord> {
    let sys = &design.system;
    if config.x0.len() != sys.nx() {
        return Err(dim_err("initial state x0", sys.nx(), config.x0.len()));
    }
    let mut ctl = RobustMpc::from_problem(
        design.clone(),
        cost.clone(),
        problem.clone(),
        config.options,
    )?;
    let mut x = config.x0.clone();
    let mut rec = RunRecord {
        steps: Vec::with_capacity(config.steps.min(crate::simulate::RESERVE_STEPS)),
        infeasible_at: None,
        true_violations: 0,
        fallbacks: 0,
        total_cost: 0.0,
        fuel: 0.0,
        final_state: Vec::new(),
        stop_margin: None,
        solver: ctl.solver_kind(),
    };
    for k in 0..config.steps {
        let r = ctl.step(&x)?;
        let Some(u) = r.control.clone() else {
            rec.infeasible_at = Some(k);
            // No input is applied, but constraints on the state alone are already broken
            // or not (Fig. 2-2 marks such points outside the bounds).
            let margin = -design.state_only_violation_true(&x);
            if margin < -VIOLATION_TOL {
                rec.true_violations += 1;
            }
            rec.stop_margin = Some(margin);
            break;
        };
        let y = sys.output(&x, &u);
        let margin = -design.outputs_violation_true(&y);
        if margin < -VIOLATION_TOL {
            rec.true_violations += 1;
        }
        if r.fallback.is_some() {
            rec.fallbacks += 1;
        }
        rec.total_cost += cost.stage(&x, &u);
        rec.fuel += u.lp_norm(1);
        rec.steps.push(StepRecord {
            k,
            x: x.iter().copied().collect(),
            u: u.iter().copied().collect(),
            plan_cost: r.plan.as_ref().map_or(f64::NAN, |p| p.cost),
            status: r.status,
            used_candidate: r.fallback.is_some(),
            solve_time_us: r.solve_time.as_secs_f64() * 1e6,
            margin,
        });
        x = sys.step(&x, &u) + sampler.sample(rng);
    }
    rec.final_state = x.iter().copied().collect();
    Ok(rec)
}

/// `runs` independent closed-loop runs in parallel. Run `i` draws from the ChaCha8
/// stream `i` of `seed`, so results are reproducible and independent of thread count.
/// `progress` is called once per finished run.
pub fn monte_carlo(
    design: &Arc<RobustDesign>,
    cost: &StageCost,
    config: &SimConfig,
    runs: usize,
    seed: u64,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<RunRecord>> {
    monte_carlo_from(
        design,
        cost,
        config,
        std::slice::from_ref(&config.x0),
        runs,
        seed,
        progress,
    )
}

/// [`monte_carlo`] where run `i` starts from `starts[i % starts.len()]` (e.g. the four
/// initial conditions of Fig. 2-11).
pub fn monte_carlo_from(
    design: &Arc<RobustDesign>,
    cost: &StageCost,
    config: &SimConfig,
    starts: &[DVector<f64>],
    runs: usize,
    seed: u64,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<RunRecord>> {
    if starts.is_empty() {
        return Err(crate::MpcError::Design(
            "Monte Carlo needs at least one initial state".into(),
        ));
    }
    let sampler = SetSampler::new(&design.disturbance, config.mode)?;
    let problem = MpcProblem::build_with(design, cost, config.options.formulation)?;
    (0..runs)
        .into_par_iter()
        .map(|i| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(i as u64);
            let cfg = SimConfig {
                x0: starts[i % starts.len()].clone(),
                ..config.clone()
            };
            let r = simulate_with_problem(design, cost, &problem, &cfg, &sampler, &mut rng);
            progress();
            r
        })
        .collect()
}

impl RobustDesign {
    /// Violation of the *original* constraint set `Y` by a true output (≤ 0 inside).
    pub fn outputs_violation_true(&self, y: &DVector<f64>) -> f64 {
        let mut v = self.constraints.polytope.violation(y);
        for s in &self.constraints.socs {
            v = v.max((&s.selector * y).norm() - s.radius);
        }
        v
    }

    /// Violation of the rows of the original `Y` that do not depend on the input
    /// (`(P D)_i = 0`, cones with `S D = 0`), by the state alone (≤ 0 inside).
    pub fn state_only_violation_true(&self, x: &DVector<f64>) -> f64 {
        let (c, d) = (&self.system.c, &self.system.d);
        let y = c * x;
        let pd = &self.constraints.polytope.p * d;
        let py = &self.constraints.polytope.p * &y;
        let mut v = f64::NEG_INFINITY;
        for i in 0..pd.nrows() {
            if pd.row(i).amax() == 0.0 {
                v = v.max(py[i] - self.constraints.polytope.q[i]);
            }
        }
        for s in &self.constraints.socs {
            if (&s.selector * d).amax() == 0.0 {
                v = v.max((&s.selector * &y).norm() - s.radius);
            }
        }
        v
    }
}

/// The seed of run `i` of a study seeded with `seed`: a ChaCha8 generator per run,
/// seeded from `(seed, i)` (not the streams of [`monte_carlo`], which uses stream `i`
/// of `seed` itself).
pub fn run_seed(seed: u64, i: usize) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(i as u64)
}

/// Runs `f(i, rng)` for `i in 0..runs` in parallel, each with its own seeded stream.
pub fn seeded_runs<T: Send>(
    runs: usize,
    seed: u64,
    f: impl Fn(usize, &mut ChaCha8Rng) -> Result<T> + Sync + Send,
) -> Result<Vec<T>> {
    use rayon::prelude::*;
    (0..runs)
        .into_par_iter()
        .map(|i| f(i, &mut ChaCha8Rng::seed_from_u64(run_seed(seed, i))))
        .collect()
}
