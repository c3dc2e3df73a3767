//! The UAV MILPs and how they are solved: the centralized problem (CMPC), one UAV's
//! subproblem (step 5 of Algorithm 4.1: minimum time by an ascent over fixed arrivals),
//! the coordinator's stand-in (the candidate checked against the subproblem) and the
//! initial plans (a feasible point of the centralized problem, UAV by UAV).

use super::pairs::{add_pair, faces_of_candidate, Indexed, Intent, Other, Pair, PairRows};
use super::tube::ArrivalTube;
use super::UavTeamDesign;
use crate::error::{MpcError, Result};
use crate::milp::{solve_milp_from, Milp, MilpSettings, MilpStatus, POINT_TOL};
use crate::variable_horizon::{
    add_vehicle, bound_arrival, candidate_into, plan_of, Layout, VhDesign, VhPlan,
};
use nalgebra::DVector;

/// One solve's result for a set of UAVs.
#[derive(Debug, Clone, PartialEq)]
pub struct TeamSolve {
    /// One plan per UAV solved for, in the order they were given.
    pub plans: Vec<VhPlan>,
    /// True when a limit was reached first and the candidate (the start point) was kept, the
    /// anytime fallback of Remark 2.4.
    pub fallback: bool,
    /// Solve time, seconds: for a subproblem the whole ascent (the tubes, the MILPs'
    /// builds and solves; no MILP at all when the tube rules out every earlier
    /// arrival), for the initial plans the sum over their subproblems, for the
    /// centralized problem the MILP solver's time.
    pub solve_time: f64,
    /// Binaries of the MILP (summed over the UAVs for the UAV-by-UAV initial plans).
    pub binaries: usize,
}

/// The centralized problem (CMPC) over the UAVs `active` (indices into the team) from
/// states `xs` (all UAVs), warm-started from `previous` (plans and states of step k−1).
pub fn solve_centralized(
    d: &UavTeamDesign,
    active: &[usize],
    xs: &[DVector<f64>],
    previous: Option<(&[VhPlan], &[DVector<f64>])>,
    settings: &MilpSettings,
) -> Result<TeamSolve> {
    let mut m = Milp::new();
    let mut lays = Vec::with_capacity(active.len());
    for &p in active {
        lays.push(add_vehicle(&mut m, &d.vehicles[p], &xs[p])?);
    }
    let mut groups = PairRows::default();
    for a in 0..active.len() {
        for b in (a + 1)..active.len() {
            let (p, q) = (active[a], active[b]);
            let pair = Pair {
                team: d,
                p,
                lp: &lays[a],
                dp: &d.vehicles[p],
                xp: &xs[p],
                other: Other::Free {
                    q,
                    lq: &lays[b],
                    dq: &d.vehicles[q],
                    xq: &xs[q],
                },
            };
            let errors = d.position_error(p) + d.position_error(q);
            let r = add_pair(
                &mut m,
                &pair,
                d.spec.plan_separation,
                &|j| d.a(p, j) + d.a(q, j) + errors,
                None,
            );
            groups.extend(r);
        }
    }
    let start = previous.and_then(|(plans, xprev)| {
        let mut pt = vec![0.0; m.num_vars()];
        for (a, &p) in active.iter().enumerate() {
            if !candidate_into(
                &d.vehicles[p],
                &lays[a],
                &plans[p],
                &xprev[p],
                &xs[p],
                &mut pt,
            ) {
                return None;
            }
        }
        faces_of_candidate(&m, &mut pt, &groups);
        Some(pt)
    });
    finish(
        d,
        &m,
        &lays,
        active,
        start,
        settings,
        "centralized UAV problem",
    )
}

/// UAV `p`'s subproblem MILP: its own columns and rows, and the pair rows against the
/// fixed intents of the others (`before`: current plans; `after`: previous plans,
/// shifted). With `arrival = (t, tube)` the arrival is fixed at `t` and the pair rows
/// use the tube of that arrival ([`ArrivalTube`]).
struct Subproblem {
    m: Milp,
    lay: Layout,
    rows: PairRows,
}

fn subproblem_milp(
    d: &UavTeamDesign,
    p: usize,
    x: &DVector<f64>,
    before: &[Indexed],
    after: &[Indexed],
    arrival: Option<(usize, &ArrivalTube)>,
) -> Result<Subproblem> {
    let mut m = Milp::new();
    let lay = add_vehicle(&mut m, &d.vehicles[p], x)?;
    if let Some((t, tube)) = arrival {
        for j in 0..=lay.n {
            m.fix(lay.b(j), if j == t { 1.0 } else { 0.0 });
        }
        // bounds the rows imply, stated for presolve: positions in the tube, and up to
        // the arrival the velocity in the speed polygon (|v_axis| ≤ V_ax)
        for j in 1..=t + 1 {
            for ax in 0..2 {
                if let Some((lo, hi)) = tube.signed_range(j, ax, 1.0) {
                    m.tighten(lay.x(j, ax), lo, hi);
                }
                if j <= t {
                    m.tighten(lay.x(j, 2 + ax), -d.axis_speed, d.axis_speed);
                }
            }
        }
    }
    let mut rows = PairRows::default();
    let intents: Vec<(usize, Intent, bool)> = before
        .iter()
        .map(|&(q, plan)| (q, Intent::current(plan, d.shift(q)), true))
        .chain(
            after
                .iter()
                .map(|&(q, plan)| (q, Intent::shifted(plan, d.shift(q)), false)),
        )
        .collect();
    for (q, intent, earlier) in &intents {
        let pair = Pair {
            team: d,
            p,
            lp: &lay,
            dp: &d.vehicles[p],
            xp: x,
            other: Other::Fixed(intent),
        };
        let (q, earlier) = (*q, *earlier);
        let errors = d.position_error(p) + d.position_error(q);
        let r = add_pair(
            &mut m,
            &pair,
            d.spec.plan_separation,
            &|j| {
                let theirs = if earlier { d.a(q, j) } else { d.a(q, j + 1) };
                d.a(p, j) + theirs + errors
            },
            arrival.map(|(_, tube)| tube),
        );
        rows.extend(r);
    }
    Ok(Subproblem { m, lay, rows })
}

impl Subproblem {
    /// The candidate (2.52) of `plan` (made from `x_prev`) as a point of this MILP.
    fn candidate(
        &self,
        d: &VhDesign,
        plan: &VhPlan,
        x_prev: &DVector<f64>,
        x: &DVector<f64>,
    ) -> Option<Vec<f64>> {
        let mut pt = vec![0.0; self.m.num_vars()];
        candidate_into(d, &self.lay, plan, x_prev, x, &mut pt).then(|| {
            faces_of_candidate(&self.m, &mut pt, &self.rows);
            pt
        })
    }
}

/// UAV `p`'s decentralized subproblem (step 5 of Algorithm 4.1): `before` are the
/// current plans of the UAVs planning earlier this step, `after` the previous plans of
/// those planning later (shifted here).
#[allow(clippy::too_many_arguments)]
pub fn solve_subproblem(
    d: &UavTeamDesign,
    p: usize,
    x: &DVector<f64>,
    before: &[Indexed],
    after: &[Indexed],
    previous: Option<(&VhPlan, &DVector<f64>)>,
    settings: &MilpSettings,
) -> Result<TeamSolve> {
    let mut sub = subproblem_milp(d, p, x, before, after, None)?;
    let start = previous.and_then(|(plan, xprev)| sub.candidate(&d.vehicles[p], plan, xprev, x));
    if let Some(pt) = &start {
        let cost = sub.m.objective(pt);
        bound_arrival(&mut sub.m, &sub.lay, cost);
    }
    if d.vehicles[p].spec.gamma == 0.0 {
        return ascend(d, p, x, (before, after), &sub, start, settings);
    }
    finish(
        d,
        &sub.m,
        &[sub.lay],
        &[p],
        start,
        settings,
        "UAV subproblem",
    )
}

/// Minimum time by ascent (the cost is the arrival step alone, γ = 0): for arrivals
/// `t` from the earliest the reachable set allows up to one before the candidate's,
/// ask whether a plan arrives at `t`. First for the UAV alone, by its tube
/// ([`ArrivalTube`]): if no position sequence of the UAV alone arrives at `t`, neither
/// does one with the others (the subproblem only adds rows). Then the MILP with the
/// arrival fixed, so no arrival binary and no big-M of the arrival is left, only the
/// separation faces over the tube (faces the tube rules out fixed, faces it implies
/// dropped, big-M from the tube); it stops at its first feasible point. The first "yes"
/// is optimal (every earlier arrival was proven impossible); if every answer is "no",
/// the candidate is. (Descending from the candidate would not be exact: an earlier
/// arrival can be possible when a later one is not, as another UAV may cross the goal
/// box after the earlier arrival.)
fn ascend(
    d: &UavTeamDesign,
    p: usize,
    x: &DVector<f64>,
    (before, after): (&[Indexed], &[Indexed]),
    sub: &Subproblem,
    candidate: Option<Vec<f64>>,
    settings: &MilpSettings,
) -> Result<TeamSolve> {
    let lay = &sub.lay;
    let n = lay.n;
    // without a candidate (the initial problem, a moved goal) every arrival is asked
    let a = candidate
        .as_ref()
        .map_or(n + 1, |c| (0..=n).find(|&j| c[lay.b(j)] > 0.5).unwrap_or(n));
    let mut best = candidate;
    let mut proven = true;
    let clock = std::time::Instant::now();
    for t in (0..a).filter(|&t| sub.m.upper(lay.b(t)) > 0.5) {
        let left = settings.time_limit - clock.elapsed().as_secs_f64();
        if left <= 0.0 {
            proven = false;
            break;
        }
        // the UAV alone: most earlier arrivals fail already on the tube
        let Some(tube) = d.arrival_tube(p, x, t) else {
            continue;
        };
        let fixed = subproblem_milp(d, p, x, before, after, Some((t, &tube)))?;
        let sol = solve_milp_from(
            &fixed.m,
            &MilpSettings {
                time_limit: left,
                first_feasible: true,
                // presolve removes the fixed arrival and ruled-out faces and probes the
                // rest: the infeasibility proofs, where the time goes, became 5–10× faster
                // (second 7-UAV step 1.2 s → 0.27 s)
                presolve: true,
                ..*settings
            },
            None,
        )?;
        match sol.status {
            MilpStatus::Optimal | MilpStatus::Feasible => {
                best = Some(sol.x);
                break;
            }
            MilpStatus::Infeasible => {}
            _ => {
                // a limit before the question was settled: keep the candidate
                proven = false;
                break;
            }
        }
    }
    let Some(best) = best else {
        return Err(MpcError::Solver {
            context: "UAV subproblem".into(),
            status: if proven {
                "Infeasible (no arrival at any step of the horizon)".into()
            } else {
                "TimeLimitNoSolution (no plan found within the time limit)".into()
            },
        });
    };
    let plan = plan_of(&d.vehicles[p], lay, &best);
    Ok(TeamSolve {
        plans: vec![plan],
        fallback: !proven,
        solve_time: clock.elapsed().as_secs_f64(),
        binaries: sub.m.num_integers(),
    })
}

/// The stand-in for UAV `p` when its plan does not come (the coordinator's, as (4.39)):
/// its candidate (2.52) from `previous`, checked against every row of p's subproblem
/// to [`POINT_TOL`]. `None` when there is no candidate (the previous plan had arrived)
/// or it misses a row (Theorem 4.1's assumptions do not hold).
pub fn stand_in(
    d: &UavTeamDesign,
    p: usize,
    x: &DVector<f64>,
    before: &[Indexed],
    after: &[Indexed],
    previous: (&VhPlan, &DVector<f64>),
) -> Result<Option<VhPlan>> {
    let sub = subproblem_milp(d, p, x, before, after, None)?;
    let Some(pt) = sub.candidate(&d.vehicles[p], previous.0, previous.1, x) else {
        return Ok(None);
    };
    Ok((sub.m.max_violation(&pt) <= POINT_TOL).then(|| plan_of(&d.vehicles[p], &sub.lay, &pt)))
}

/// UAV `p`'s candidate continuation (2.52) from `previous`, not checked against the
/// others: what it flies while no coordinator sequences the team (Theorem 4.1 keeps
/// the candidates of all UAVs feasible together). `None` when the previous plan had
/// arrived.
pub fn continuation(
    d: &UavTeamDesign,
    p: usize,
    x: &DVector<f64>,
    previous: (&VhPlan, &DVector<f64>),
) -> Result<Option<VhPlan>> {
    let sub = subproblem_milp(d, p, x, &[], &[], None)?;
    Ok(sub
        .candidate(&d.vehicles[p], previous.0, previous.1, x)
        .map(|pt| plan_of(&d.vehicles[p], &sub.lay, &pt)))
}

fn finish(
    d: &UavTeamDesign,
    m: &Milp,
    lays: &[Layout],
    who: &[usize],
    start: Option<Vec<f64>>,
    settings: &MilpSettings,
    what: &str,
) -> Result<TeamSolve> {
    // minimum time: the cost is an integer, so a gap below 1 is optimality
    let settings = MilpSettings {
        abs_gap: settings.abs_gap.max(0.999),
        ..*settings
    };
    let sol = solve_milp_from(m, &settings, start.as_deref())?;
    if !sol.status.has_solution() {
        return Err(MpcError::Solver {
            context: what.into(),
            status: format!("{:?} ({})", sol.status, sol.detail),
        });
    }
    Ok(TeamSolve {
        plans: lays
            .iter()
            .zip(who)
            .map(|(l, &p)| plan_of(&d.vehicles[p], l, &sol.x))
            .collect(),
        fallback: sol.fell_back(),
        solve_time: sol.solve_time,
        binaries: m.num_integers(),
    })
}

/// A feasible solution of the initial centralized problem (step 1 of Algorithm 4.1),
/// found UAV by UAV (prioritized planning): each UAV's plan avoids the plans of those
/// before it with the centralized margins `a_p + a_q`, so together the plans meet every
/// pair row of P_C. A UAV that finds no plan moves to the front of the order and the
/// pass starts again (at most once per UAV); only if that fails too is the centralized
/// MILP itself solved. The plans are returned in the order of `active`.
pub fn initial_plans(
    d: &UavTeamDesign,
    active: &[usize],
    xs: &[DVector<f64>],
    settings: &MilpSettings,
) -> Result<TeamSolve> {
    let mut order: Vec<usize> = active.to_vec();
    let mut time = 0.0;
    for _ in 0..=active.len() {
        let mut got: Vec<(usize, VhPlan)> = Vec::with_capacity(order.len());
        let mut binaries = 0;
        let mut failed = None;
        for (i, &p) in order.iter().enumerate() {
            let before: Vec<(usize, &VhPlan)> = got.iter().map(|(q, pl)| (*q, pl)).collect();
            match solve_subproblem(d, p, &xs[p], &before, &[], None, settings) {
                Ok(s) => {
                    time += s.solve_time;
                    binaries += s.binaries;
                    got.extend(s.plans.into_iter().map(|pl| (p, pl)));
                }
                Err(_) => {
                    failed = Some(i);
                    break;
                }
            }
        }
        match failed {
            None => {
                let plans = active
                    .iter()
                    .map(|&p| {
                        let k = got.iter().position(|(q, _)| *q == p).expect("planned");
                        got[k].1.clone()
                    })
                    .collect();
                return Ok(TeamSolve {
                    plans,
                    fallback: false,
                    solve_time: time,
                    binaries,
                });
            }
            Some(0) => break, // alone at the front and still no plan
            Some(i) => {
                let p = order.remove(i);
                order.insert(0, p);
            }
        }
    }
    solve_centralized(d, active, xs, None, settings)
}

#[cfg(test)]
mod tests {
    use super::super::{thesis_instance, UavTeamSpec, FACES};
    use super::*;

    /// The uav-team.toml model (L′ = 0.75 here) with these starts and goals.
    fn design(starts: Vec<DVector<f64>>, goals: Vec<[f64; 2]>) -> UavTeamDesign {
        UavTeamDesign::new(&UavTeamSpec::thesis_model(starts, goals, 0.75)).unwrap()
    }

    fn lone_uav(x: [f64; 4], goal: [f64; 2]) -> UavTeamDesign {
        design(vec![DVector::from_row_slice(&x)], vec![goal])
    }

    /// `max s·r(j)_axis` over the UAV's plans arriving at `t` (an LP), `None` if none.
    fn lone_extreme(d: &UavTeamDesign, t: usize, j: usize, axis: usize, s: f64) -> Option<f64> {
        let x = &d.spec.starts[0];
        let mut m = Milp::new();
        let lay = add_vehicle(&mut m, &d.vehicles[0], x).unwrap();
        for k in 0..=lay.n {
            m.set_cost(lay.b(k), 0.0);
            m.fix(lay.b(k), if k == t { 1.0 } else { 0.0 });
        }
        m.set_cost(lay.x(j, axis), -s);
        let sol = solve_milp_from(&m, &MilpSettings::default(), None).unwrap();
        match sol.status {
            MilpStatus::Optimal => Some(s * sol.x[lay.x(j, axis)]),
            MilpStatus::Infeasible => None,
            other => panic!("lone UAV LP: {other:?}"),
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(16))]
        /// The tube is an outer bound ([`ArrivalTube`]): an arrival it rules out has no
        /// plan, and the extreme positions of the plans that arrive lie inside it.
        #[test]
        fn plans_of_a_fixed_arrival_stay_in_its_tube(
            vx in -0.5..0.5f64,
            vy in -0.5..0.5f64,
            gy in -5.0..5.0f64,
            extra in 0usize..4,
            probe in 0usize..1000,
        ) {
            let d = lone_uav([-5.0, 0.0, vx, vy], [5.0, gy]);
            let x = d.spec.starts[0].clone();
            let first = (0..=22).find(|&t| d.arrival_tube(0, &x, t).is_some()).unwrap();
            if first > 0 {
                proptest::prop_assert!(lone_extreme(&d, first - 1, 1, 0, 1.0).is_none());
            }
            let t = (first + extra).min(21);
            let tube = d.arrival_tube(0, &x, t).unwrap();
            if lone_extreme(&d, t, 1, 0, 1.0).is_some() {
                for k in 0..3 {
                    let j = 1 + (probe * (k + 7)) % (t + 1);
                    for (axis, s) in FACES {
                        let (lo, hi) = tube.signed_range(j, axis, s).unwrap();
                        let top = lone_extreme(&d, t, j, axis, s).unwrap();
                        proptest::prop_assert!(top <= hi + 1e-6, "t {t} j {j}: {top} > {hi}");
                        proptest::prop_assert!(top >= lo - 1e-6, "t {t} j {j}: {top} < {lo}");
                    }
                }
            }
        }
    }

    fn team(count: usize, seed: u64) -> UavTeamDesign {
        let (starts, goals) = thesis_instance(count, 0.5, seed);
        design(starts, goals)
    }

    /// The ascent over fixed arrivals is exact: on the second step of five-UAV teams
    /// (from first-feasible initial plans, so the candidates are far from optimal) it
    /// ends at the arrival the full MILP (arrival binaries, big-M) proves optimal.
    #[test]
    fn ascent_finds_the_arrival_the_full_milp_proves_optimal() {
        let settings = MilpSettings::default();
        let first = MilpSettings {
            first_feasible: true,
            ..settings
        };
        let mut improved = 0;
        for seed in 1..=3 {
            let d = team(5, seed);
            let all: Vec<usize> = (0..5).collect();
            let x0 = d.spec.starts.clone();
            // first-feasible plans of the full MILP, UAV by UAV (far from minimum time)
            let mut plans: Vec<VhPlan> = Vec::new();
            for &p in &all {
                let before: Vec<(usize, &VhPlan)> = plans.iter().enumerate().collect();
                let sub = subproblem_milp(&d, p, &x0[p], &before, &[], None).unwrap();
                let s = finish(&d, &sub.m, &[sub.lay], &[p], None, &first, "first").unwrap();
                plans.extend(s.plans);
            }
            let sys = &d.vehicles[0].spec.system;
            let x1: Vec<DVector<f64>> = x0
                .iter()
                .zip(&plans)
                .map(|(x, pl)| &sys.a * x + &sys.b * &pl.u[0])
                .collect();
            let mut new: Vec<VhPlan> = Vec::new();
            for p in 0..5 {
                let before: Vec<(usize, &VhPlan)> = new.iter().enumerate().collect();
                let after: Vec<(usize, &VhPlan)> = plans.iter().enumerate().skip(p + 1).collect();
                let mut sub = subproblem_milp(&d, p, &x1[p], &before, &after, None).unwrap();
                let cand = sub
                    .candidate(&d.vehicles[p], &plans[p], &x0[p], &x1[p])
                    .expect("a candidate");
                let cost = sub.m.objective(&cand);
                bound_arrival(&mut sub.m, &sub.lay, cost);
                let full = finish(
                    &d,
                    &sub.m,
                    &[sub.lay.clone()],
                    &[p],
                    Some(cand.clone()),
                    &settings,
                    "full",
                )
                .unwrap();
                let mut asc = ascend(
                    &d,
                    p,
                    &x1[p],
                    (&before, &after),
                    &sub,
                    Some(cand),
                    &settings,
                )
                .unwrap();
                assert!(!full.fallback && !asc.fallback, "seed {seed} UAV {p}");
                assert_eq!(
                    asc.plans[0].arrival, full.plans[0].arrival,
                    "seed {seed} UAV {p}"
                );
                improved += usize::from(asc.plans[0].arrival + 1 < plans[p].arrival);
                new.push(asc.plans.remove(0));
            }
        }
        assert!(
            improved >= 3,
            "the candidates were improved on only {improved} times"
        );
    }
}
