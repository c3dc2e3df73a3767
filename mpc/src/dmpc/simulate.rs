//! Closed-loop simulation of a team under the two methods Section 4.5 compares with
//! Algorithm 4.1: centralized MPC (P_C every step) and decoupled MPC (each subsystem
//! alone, with its share of every coupled constraint). Decentralized MPC itself is the
//! protocol, run by the runtime's machines (`dmpc_runtime::closed_loop::simulate_team`
//! runs all three).

use super::team::{SubsystemSpec, TeamDesign, TeamSpec};
use crate::controller::{ControllerOptions, RobustMpc};
use crate::design::{DesignSpec, RobustDesign};
use crate::error::{InputError, MpcError, Result};
use crate::sets::{HPolytope, SampleMode, SetSampler};
use crate::solver::SolverSettings;
use crate::tightening::{OutputConstraints, SocConstraint};
use nalgebra::DVector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// How the team is controlled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Centralized MPC: P_C (4.6) for the whole team, solved every step.
    Centralized,
    /// Decentralized MPC, Algorithm 4.1: P_C once to start, then the subproblems P_p (4.11) in
    /// the planning order.
    Decentralized,
    /// Each subsystem alone, with an equal share of every coupled constraint
    /// ([`decoupled_design`]).
    Decoupled,
}

/// For command-line flags and the Python package (scenario files go through serde).
impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "centralized" => Ok(Method::Centralized),
            "decentralized" => Ok(Method::Decentralized),
            "decoupled" => Ok(Method::Decoupled),
            other => Err(format!(
                "unknown method `{other}`; expected centralized, decentralized or decoupled"
            )),
        }
    }
}

/// Settings of a team simulation.
#[derive(Debug, Clone, PartialEq)]
pub struct TeamSimConfig {
    /// How the team is controlled.
    pub method: Method,
    /// One initial state per subsystem.
    pub x0: Vec<DVector<f64>>,
    /// Number of steps to simulate (the run stops earlier if a step is infeasible).
    pub steps: usize,
    /// How each subsystem's disturbance `w_p(k)` is drawn from `W_p`.
    pub mode: SampleMode,
    /// Solver settings of every solve.
    pub settings: SolverSettings,
    /// Decentralized only: planning-order changes `(step, order)` applied before that
    /// step (Remark 4.3).
    pub reorder: Vec<(usize, Vec<usize>)>,
}

/// One closed-loop run of a team.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TeamRun {
    /// `states[k][p]`, `controls[k][p]`.
    pub states: Vec<Vec<Vec<f64>>>,
    /// Applied controls `u_p(k)`, indexed `[k][p]`.
    pub controls: Vec<Vec<Vec<f64>>>,
    /// First step with no feasible plan (the run stops there).
    pub infeasible_at: Option<usize>,
    /// Σ_k ‖u_p(k)‖² per subsystem.
    pub control_energy: Vec<f64>,
    /// Solve time per step and subsystem, µs (centralized: the one solve, on every entry).
    pub solve_time_us: Vec<Vec<f64>>,
    /// Wall time of each step's controller call (all subsystems), µs.
    pub step_time_us: Vec<f64>,
    /// Steps that applied a candidate solution instead of a fresh optimum, summed over
    /// subsystems.
    pub fallbacks: usize,
    /// Largest `(P y − q)_i / |q_i| + 1` over the true summed outputs: ≤ 1 means every
    /// team constraint held (a fraction of the bound for symmetric boxes).
    pub max_coupled: f64,
    /// True-constraint violations of the summed outputs.
    pub true_violations: usize,
    /// Centralized solves after step 0 (0 for Algorithm 4.1).
    pub centralized_solves_after_start: usize,
}

/// The decoupled method's design for subsystem `p`: every constraint row i that `m_i`
/// subsystems act on is split into equal shares, `P_i y_p ≤ q_i / m_i` (cones: radius
/// r / m), so that the team constraints hold whatever the others do. For the §4.5 masses
/// this is exactly the thesis's |pos| ≤ 0.15.
pub fn decoupled_design(spec: &TeamSpec, p: usize) -> Result<RobustDesign> {
    let y = &spec.constraints;
    let acts = |q: usize, row: &DVector<f64>| {
        let s = &spec.subsystems[q].system;
        (row.transpose() * &s.c).amax() > 0.0 || (row.transpose() * &s.d).amax() > 0.0
    };
    let prows = &y.polytope.p;
    let mut q = y.polytope.q.clone();
    for i in 0..prows.nrows() {
        let r = crate::linalg::row(prows, i);
        let m = (0..spec.subsystems.len())
            .filter(|&s| acts(s, &r))
            .count()
            .max(1);
        q[i] /= m as f64;
    }
    let socs = y
        .socs
        .iter()
        .map(|c| {
            let m = (0..spec.subsystems.len())
                .filter(|&s| {
                    let sys = &spec.subsystems[s].system;
                    (&c.selector * &sys.c).amax() > 0.0 || (&c.selector * &sys.d).amax() > 0.0
                })
                .count()
                .max(1);
            SocConstraint {
                selector: c.selector.clone(),
                radius: c.radius / m as f64,
            }
        })
        .collect();
    let s: &SubsystemSpec = &spec.subsystems[p];
    RobustDesign::new(&DesignSpec {
        system: s.system.clone(),
        disturbance: s.disturbance.clone(),
        constraints: OutputConstraints {
            polytope: HPolytope::new(prows.clone(), q)?,
            socs,
        },
        horizon: spec.horizon,
        policy: s.policy.clone(),
        terminal: s.terminal.clone(),
        tightening: spec.tightening,
        robust: true,
    })
}

enum Controllers {
    Centralized(Box<RobustMpc>),
    Decoupled(Vec<RobustMpc>),
}

/// The referee's verdict on the true team outputs at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verdict {
    /// Largest `(P y − q)_i / |q_i| + 1` over the summed true outputs `y = Σ_p y_p`: ≤ 1
    /// means every polytope row held (for symmetric boxes, the fraction of the bound).
    pub margin: f64,
    /// True when a team constraint (polytope row or cone) is violated by more than
    /// [`crate::simulate::VIOLATION_TOL`].
    pub violated: bool,
}

/// Largest `(P y − q)_i / |q_i| + 1` over the rows of a polytope: ≤ 1 means every row
/// held (for symmetric boxes, the fraction of the bound).
pub fn coupled_margin(poly: &HPolytope, y: &DVector<f64>) -> f64 {
    (&poly.p * y - &poly.q)
        .iter()
        .zip(poly.q.iter())
        .map(|(v, q)| 1.0 + v / q.abs().max(f64::MIN_POSITIVE))
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Evaluates the team constraints (4.4) on the true states and applied controls.
pub fn referee(spec: &TeamSpec, xs: &[DVector<f64>], us: &[DVector<f64>]) -> Verdict {
    let ny = spec.constraints.polytope.dim();
    let mut y = DVector::zeros(ny);
    for ((s, x), u) in spec.subsystems.iter().zip(xs).zip(us) {
        y += s.system.output(x, u);
    }
    let margin = coupled_margin(&spec.constraints.polytope, &y);
    let violated = spec
        .constraints
        .violated(&y, crate::simulate::VIOLATION_TOL);
    Verdict { margin, violated }
}

/// Runs `steps` steps of centralized or decoupled MPC (`config.method`) from `x0` (one
/// state per subsystem) on the true plant, each subsystem's disturbance drawn from its
/// own sampler in subsystem order (so every method, Algorithm 4.1's in the runtime
/// included, sees the same sequence for the same seed).
pub fn simulate_comparison(
    team: &TeamDesign,
    config: &TeamSimConfig,
    seed: u64,
) -> Result<TeamRun> {
    let TeamSimConfig {
        method,
        ref x0,
        steps,
        mode,
        settings,
        reorder: _,
    } = *config;
    let spec = &team.spec;
    let np = team.num_subsystems();
    if x0.len() != np {
        return Err(crate::error::dim_err(
            "initial states (one per subsystem)",
            np,
            x0.len(),
        ));
    }
    let samplers = spec
        .subsystems
        .iter()
        .map(|s| SetSampler::new(&s.disturbance, mode))
        .collect::<Result<Vec<_>>>()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let options = ControllerOptions {
        solver: settings,
        ..Default::default()
    };
    let mut ctl = match method {
        Method::Centralized => Controllers::Centralized(Box::new(RobustMpc::new(
            team.centralized.clone(),
            team.centralized_cost.clone(),
            options,
        )?)),
        Method::Decentralized => {
            return Err(MpcError::InvalidInput(InputError::NotTheProtocol {
                what: "decentralized MPC (Algorithm 4.1)",
            }))
        }
        Method::Decoupled => Controllers::Decoupled(
            (0..np)
                .map(|p| {
                    RobustMpc::new(
                        Arc::new(decoupled_design(spec, p)?),
                        spec.subsystems[p].cost.clone(),
                        options,
                    )
                })
                .collect::<Result<Vec<_>>>()?,
        ),
    };
    let mut xs = x0.to_vec();
    let mut run = TeamRun {
        states: Vec::with_capacity(steps.min(crate::simulate::RESERVE_STEPS)),
        controls: Vec::with_capacity(steps.min(crate::simulate::RESERVE_STEPS)),
        infeasible_at: None,
        control_energy: vec![0.0; np],
        solve_time_us: Vec::with_capacity(steps.min(crate::simulate::RESERVE_STEPS)),
        step_time_us: Vec::with_capacity(steps.min(crate::simulate::RESERVE_STEPS)),
        fallbacks: 0,
        max_coupled: f64::NEG_INFINITY,
        true_violations: 0,
        centralized_solves_after_start: 0,
    };
    for k in 0..steps {
        let started = std::time::Instant::now();
        let (us, times): (Option<Vec<DVector<f64>>>, Vec<f64>) = match &mut ctl {
            Controllers::Centralized(c) => {
                let r = c.step(&TeamDesign::stack(&xs))?;
                if k > 0 {
                    run.centralized_solves_after_start += 1;
                }
                run.fallbacks += usize::from(r.fallback.is_some());
                let t = r.solve_time.as_secs_f64() * 1e6;
                (
                    r.control.map(|u| {
                        (0..np)
                            .map(|p| team.split(&u, &team.input_offsets, p))
                            .collect()
                    }),
                    vec![t; np],
                )
            }
            Controllers::Decoupled(cs) => {
                let mut us = Vec::with_capacity(np);
                let mut t = Vec::with_capacity(np);
                let mut ok = true;
                for (c, x) in cs.iter_mut().zip(&xs) {
                    let r = c.step(x)?;
                    run.fallbacks += usize::from(r.fallback.is_some());
                    t.push(r.solve_time.as_secs_f64() * 1e6);
                    match r.control {
                        Some(u) => us.push(u),
                        None => ok = false,
                    }
                }
                (ok.then_some(us), t)
            }
        };
        let step_us = started.elapsed().as_secs_f64() * 1e6;
        let Some(us) = us else {
            run.infeasible_at = Some(k);
            break;
        };
        let verdict = referee(spec, &xs, &us);
        run.max_coupled = run.max_coupled.max(verdict.margin);
        run.true_violations += usize::from(verdict.violated);
        run.states
            .push(xs.iter().map(|x| x.iter().copied().collect()).collect());
        run.controls
            .push(us.iter().map(|u| u.iter().copied().collect()).collect());
        run.solve_time_us.push(times);
        run.step_time_us.push(step_us);
        for p in 0..np {
            run.control_energy[p] += us[p].norm_squared();
            xs[p] = spec.subsystems[p].system.step(&xs[p], &us[p]) + samplers[p].sample(&mut rng);
        }
    }
    if run.states.is_empty() {
        run.max_coupled = f64::NAN;
    }
    Ok(run)
}
