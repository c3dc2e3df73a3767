//! Algorithm 4.1 over the traits, in one process, lockstep: the reference that the
//! distributed runtime's lockstep runs reproduce bit for bit, and that reproduces the
//! per-kind simulations (`simulate_team`, `simulate_delayed_team`, `simulate_uav_team`).

use super::{Held, Others, StateDigest, Subproblem, TeamKind, TrueTeam};
use crate::error::Result;
use nalgebra::DVector;
use rand::SeedableRng;

/// One in-process run.
#[derive(Debug, Clone, PartialEq)]
pub struct KindRun {
    /// `[step][subsystem]`: the true states each step started from and the commands.
    pub states: Vec<Vec<Vec<f64>>>,
    /// `[step][subsystem]`: the commands applied over each step (zero for a UAV without one).
    pub controls: Vec<Vec<Vec<f64>>>,
    /// `[step]`: the referee's margin ([`super::Refereed::margin`]).
    pub margins: Vec<f64>,
    /// Steps at which the referee found a true constraint violated.
    pub violations: usize,
    /// Subproblems that applied their candidate.
    pub fallbacks: usize,
    /// `[step]`: each subproblem's solve time, s, in planning order (none at step 0).
    pub solve_times: Vec<Vec<f64>>,
    /// `(step, subsystem)` of the first subproblem with no feasible plan.
    pub infeasible_at: Option<(usize, usize)>,
    /// [`StateDigest`] of the refereed steps.
    pub digest: String,
    /// Algorithm 4.2's prediction errors `x̂(k) − A x̂(k−1) − B u(k−1)` as
    /// `(step, subsystem, error)`, for kinds that report them ([`super::TeamKind::predict`]):
    /// what W must cover.
    pub prediction_errors: Vec<(usize, usize, Vec<f64>)>,
}

/// Runs `steps` steps (fewer if the mission ends) of Algorithm 4.1 for `kind` on the true
/// team `world`, disturbances from the seeded stream `seed`.
pub fn run_in_process<K: TeamKind, T: TrueTeam>(
    kind: &mut K,
    world: &mut T,
    steps: usize,
    seed: u64,
) -> Result<KindRun> {
    run_without_coordinator(kind, world, steps, seed, 0..0)
}

/// [`run_in_process`] with the coordinator lost over the steps `lost`: there every
/// subsystem flies its candidate continuation ([`TeamKind::continuation`]) instead of
/// solving its subproblem (what the runtime's agents do when the coordinator dies);
/// after it they plan again from those plans. Theorem 4.1 says this keeps every true
/// constraint; a scheduled subsystem without a continuation ends the run as infeasible.
pub fn run_without_coordinator<K: TeamKind, T: TrueTeam>(
    kind: &mut K,
    world: &mut T,
    steps: usize,
    seed: u64,
    lost: std::ops::Range<usize>,
) -> Result<KindRun> {
    let np = kind.size();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut held: Vec<Option<Held<K::Plan>>> = (0..np).map(|_| None).collect();
    let mut shared: Vec<Option<K::Shared>> = (0..np).map(|_| None).collect();
    let mut planners: Vec<Option<K::Planner>> = (0..np).map(|_| None).collect();
    let mut commands: Vec<Option<(DVector<f64>, bool)>> = vec![None; np];
    let mut run = KindRun {
        states: Vec::new(),
        controls: Vec::new(),
        margins: Vec::new(),
        violations: 0,
        fallbacks: 0,
        solve_times: Vec::new(),
        infeasible_at: None,
        digest: String::new(),
        prediction_errors: Vec::new(),
    };
    // each subsystem's previous estimate, for the prediction errors
    let mut previous: Vec<Option<(usize, DVector<f64>)>> = vec![None; np];
    let mut digest = StateDigest::default();
    let measure_order = world.timing().order;
    for k in 0..=steps {
        if k > 0 {
            for &p in &measure_order {
                let (u, leaves) = commands[p]
                    .as_ref()
                    .map_or((None, false), |(u, l)| (Some(u), *l));
                world.settle(k - 1, p, u, 0.0, leaves)?;
            }
            let r = world.referee(k - 1)?;
            digest.add_step(&r);
            run.violations += usize::from(r.violated);
            run.margins.push(r.margin);
            run.states.push(r.states);
            run.controls.push(r.controls);
        }
        if k == steps {
            break;
        }
        if world.begin_step(k, &mut rng)?.is_empty() {
            break;
        }
        let samples = (0..np)
            .map(|p| world.measure(k, p))
            .collect::<Result<Vec<_>>>()?;
        let changes = kind.sync_to(k)?;
        if changes.reordered {
            planners.iter_mut().for_each(|p| *p = None);
        }
        let zs: Vec<DVector<f64>> = samples.iter().map(|s| s.z.clone()).collect();
        let estimates: Vec<DVector<f64>> = samples
            .iter()
            .enumerate()
            .map(|(p, s)| kind.estimate(p, &s.z, &s.u_in_force))
            .collect();
        for (p, s) in samples.iter().enumerate() {
            // only over an interval p was commanded for (step k − 1's commands)
            let commanded = commands[p].is_some();
            if let Some((_, x)) = previous[p]
                .as_ref()
                .filter(|(j, _)| j + 1 == k && commanded)
            {
                if let Some(pred) = kind.predict(p, x, &s.u_in_force).filter(|_| !s.irregular) {
                    let e = &estimates[p] - pred;
                    run.prediction_errors.push((k, p, e.as_slice().to_vec()));
                }
            }
            previous[p] = Some((k, estimates[p].clone()));
        }
        let order = kind.schedule(k, Some(&zs))?;
        if k == 0 {
            for (p, plan) in kind.initial_plans(&order, &estimates)?.plans {
                kind.adopted(k, p, &plan);
                shared[p] = Some(kind.share(p, &plan));
                held[p] = Some(Held {
                    plan,
                    from: estimates[p].clone(),
                });
            }
        } else if lost.contains(&k) {
            for &p in &order {
                let cont = match &held[p] {
                    Some(h) if !changes.moved.contains(&p) => {
                        kind.continuation(p, &estimates[p], h)?
                    }
                    _ => None,
                };
                let Some(plan) = cont else {
                    run.infeasible_at = Some((k, p));
                    break;
                };
                run.fallbacks += 1;
                kind.adopted(k, p, &plan);
                shared[p] = Some(kind.share(p, &plan));
                held[p] = Some(Held {
                    plan,
                    from: estimates[p].clone(),
                });
            }
            run.solve_times.push(Vec::new());
            if run.infeasible_at.is_some() {
                break;
            }
        } else {
            let mut times = Vec::with_capacity(order.len());
            for (position, &p) in order.iter().enumerate() {
                if planners[p].is_none() {
                    planners[p] = Some(kind.planner(p)?);
                }
                let plans: Vec<Option<&K::Shared>> = (0..np)
                    .map(|q| if q == p { None } else { shared[q].as_ref() })
                    .collect();
                let others = Others {
                    order: &order,
                    position,
                    plans: &plans,
                };
                let previous = held[p].as_ref().filter(|_| !changes.moved.contains(&p));
                let planner = planners[p].as_mut().expect("built above");
                let solved = planner.solve(kind, &estimates[p], &others, previous)?;
                run.fallbacks += usize::from(solved.fallback);
                times.push(solved.solve_time.as_secs_f64());
                let Some(plan) = solved.plan else {
                    run.infeasible_at = Some((k, p));
                    break;
                };
                kind.adopted(k, p, &plan);
                shared[p] = Some(kind.share(p, &plan));
                held[p] = Some(Held {
                    plan,
                    from: estimates[p].clone(),
                });
            }
            run.solve_times.push(times);
            if run.infeasible_at.is_some() {
                break;
            }
        }
        for p in 0..np {
            commands[p] = held[p]
                .as_ref()
                .filter(|_| order.contains(&p))
                .map(|h| (kind.command(k, p, h), kind.leaves(&h.plan)));
        }
    }
    run.digest = digest.hex();
    Ok(run)
}
