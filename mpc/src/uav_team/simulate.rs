//! A UAV team's closed loop under centralized MPC (Section 4.7's comparison): from the
//! initial plans until every UAV has arrived. Decentralized MPC is the protocol, run by
//! the runtime's machines (`dmpc sim` runs both: decentralized through `dmpc_runtime::sim::lockstep`, read back by
//! `UavTeamRun::from_run`).

use super::referee::{advance, limits_violated, separation_check};
use super::solve::{initial_plans, solve_centralized};
use super::{GoalChange, UavTeamDesign};
use crate::error::Result;
use crate::milp::MilpSettings;
use crate::sets::SampleMode;
use crate::variable_horizon::VhPlan;
use nalgebra::DVector;

/// One closed-loop run of a UAV team.
#[derive(Debug, Clone, PartialEq)]
pub struct UavTeamRun {
    /// `[step][uav]` true positions (a UAV keeps its arrival position once arrived).
    pub positions: Vec<Vec<[f64; 2]>>,
    /// The step each UAV arrived at (`None`: not arrived).
    pub arrived_at: Vec<Option<usize>>,
    /// Each UAV's goal at the end of the run (after the goal changes that took effect).
    pub goals: Vec<[f64; 2]>,
    /// `(step, uav)` of the first infeasible problem.
    pub infeasible_at: Option<(usize, usize)>,
    /// Smallest `‖r_p − r_q‖∞` between UAVs both in the air, at the samples and between
    /// them (the exact ZOH paths, 21 instants per step, ends included).
    pub min_sample_separation: f64,
    /// Smallest `‖r_p − r_q‖∞` along the exact paths between the samples.
    pub min_continuous_separation: f64,
    /// Instants at which a pair was closer than `L`.
    pub separation_violations: usize,
    /// `[step]`: the solve times of that step (one per subproblem, or one centralized).
    pub solve_times: Vec<Vec<f64>>,
    /// Solves that kept their candidate because a limit was reached first.
    pub fallbacks: usize,
    /// UAV-steps whose applied force or velocity left the polygon limits.
    pub true_violations: usize,
    /// Where `min_sample_separation` occurred: `(step, [p, q])`, the step indexing
    /// `positions` (`None` when no two UAVs flew together).
    pub closest: Option<(usize, [usize; 2])>,
    /// With delays: Algorithm 4.2's prediction errors `(step, UAV, x̂(k) − A x̂(k−1) − B u(k−1))`.
    pub prediction_errors: Vec<(usize, usize, Vec<f64>)>,
}

/// How a UAV team's closed loop runs (every method).
#[derive(Debug, Clone, Copy)]
pub struct UavRunSettings<'a> {
    /// The run ends when every UAV has arrived or after this many steps.
    pub max_steps: usize,
    /// How each UAV's disturbance force is drawn from its box.
    pub mode: SampleMode,
    /// The disturbance stream's seed (all UAVs from one stream, in index order).
    pub seed: u64,
    /// The initial plans' settings (a feasible point of the centralized problem).
    pub first: MilpSettings,
    /// Every later solve's settings.
    pub settings: MilpSettings,
    /// Goals that move during the run (Section 4.7.3).
    pub goal_changes: &'a [GoalChange],
}

/// Runs a UAV team under centralized MPC from its starts until every UAV has arrived (or
/// `r.max_steps`): step 0 is a feasible solution of the centralized problem
/// ([`initial_plans`], with `r.first`; the same initial solution as Algorithm 4.1's, as
/// Section 4.7), then the centralized problem each step.
pub fn simulate_uav_centralized(d: &UavTeamDesign, r: &UavRunSettings<'_>) -> Result<UavTeamRun> {
    let UavRunSettings {
        max_steps,
        mode,
        seed,
        first,
        settings,
        goal_changes,
    } = *r;
    use rand::SeedableRng;
    let np = d.spec.starts.len();
    let force = d.disturbance_sampler(mode)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut design = d.clone();
    let mut xs = d.spec.starts.clone();
    let mut run = UavTeamRun {
        positions: vec![xs.iter().map(|x| [x[0], x[1]]).collect()],
        arrived_at: vec![None; np],
        goals: d.spec.goals.clone(),
        infeasible_at: None,
        min_sample_separation: f64::INFINITY,
        min_continuous_separation: f64::INFINITY,
        separation_violations: 0,
        closest: None,
        prediction_errors: Vec::new(),
        solve_times: Vec::new(),
        fallbacks: 0,
        true_violations: 0,
    };
    let mut plans: Vec<Option<VhPlan>> = vec![None; np];
    // a UAV whose goal moved has no candidate for the step
    let mut no_candidate = vec![false; np];
    let mut prev_x = xs.clone();
    for k in 0..max_steps {
        // the old plan of a UAV whose goal moved heads elsewhere: no candidate for it
        // this step (the others still see its old plan as its intent)
        for p in design.apply_goal_changes(k, goal_changes)? {
            no_candidate[p] = true;
        }
        let active = design.still_flying(k, &xs, &mut run.arrived_at);
        if active.is_empty() {
            break;
        }
        let mut times = Vec::new();
        let prev: Option<Vec<VhPlan>> = if k == 0
            || active
                .iter()
                .any(|&p| plans[p].is_none() || no_candidate[p])
        {
            None
        } else {
            Some(
                plans
                    .iter()
                    .map(|p| p.clone().unwrap_or_else(empty_plan))
                    .collect(),
            )
        };
        let s = if k == 0 {
            initial_plans(&design, &active, &xs, &first)
        } else {
            solve_centralized(
                &design,
                &active,
                &xs,
                prev.as_deref().map(|p| (p, prev_x.as_slice())),
                &settings,
            )
        };
        match s {
            Ok(s) => {
                times.push(s.solve_time);
                run.fallbacks += usize::from(s.fallback);
                for (&p, plan) in active.iter().zip(s.plans) {
                    plans[p] = Some(plan);
                }
            }
            Err(_) => {
                run.infeasible_at = Some((k, active[0]));
                break;
            }
        }
        no_candidate.fill(false);
        run.solve_times.push(times);
        // apply, with the disturbance force held over the step (one draw per UAV, in
        // index order, flying or not)
        prev_x = xs.clone();
        let forces: Vec<DVector<f64>> = (0..np).map(|_| force.sample(&mut rng)).collect();
        let controls: Vec<Option<DVector<f64>>> = (0..np)
            .map(|p| {
                plans[p]
                    .as_ref()
                    .filter(|_| active.contains(&p))
                    .map(|pl| pl.u[0].clone())
            })
            .collect();
        for &p in &active {
            if let Some(u) = &controls[p] {
                run.true_violations += usize::from(limits_violated(&design, &xs[p], u)?);
            }
        }
        let (next, acc) = advance(&design, &xs, &active, &controls, &forces);
        let sep = separation_check(d, &xs, &acc, &active);
        if sep.at_sample < run.min_sample_separation {
            run.min_sample_separation = sep.at_sample;
            // xs is the sample the check started from: positions' last entry
            run.closest = sep.closest.map(|pair| (run.positions.len() - 1, pair));
        }
        run.min_continuous_separation = run.min_continuous_separation.min(sep.continuous);
        run.separation_violations += sep.violations;
        xs = next;
        run.positions
            .push(xs.iter().map(|x| [x[0], x[1]]).collect());
    }
    let last = run.positions.len() - 1;
    for (p, x) in xs.iter().enumerate() {
        if run.arrived_at[p].is_none() && design.arrived(p, x) {
            run.arrived_at[p] = Some(last);
        }
    }
    run.goals = design.spec.goals.clone();
    Ok(run)
}

fn empty_plan() -> VhPlan {
    VhPlan {
        arrival: 0,
        u: Vec::new(),
        x: Vec::new(),
        faces: Vec::new(),
        cost: 0.0,
    }
}
