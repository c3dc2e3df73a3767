//! What the referee of a UAV or rover team reports (Sections 4.6–4.7, 6.3): per step the
//! vehicles still flying and the smallest separations; over a run the arrivals, the
//! smallest separations, the violations of `L` and of the speed and force limits, and
//! the paths figure (as Fig. 4-6).

use super::disturbance::TrueDisturbance;
use super::report::{infinite_as_null, KindReport, PlanarPaths, Refereed, TrueSummary};
use crate::uav_team::{SeparationCheck, UavTeamDesign};
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

/// One refereed step of a UAV team.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UavStep {
    /// The UAVs flying this step.
    pub flying: Vec<usize>,
    /// The smallest `‖r_p − r_q‖∞` at the sample (the common instant with delays); `+∞`
    /// with fewer than two flying.
    #[serde(with = "infinite_as_null")]
    pub min_sample_separation: f64,
    /// The smallest `‖r_p − r_q‖∞` along the exact paths over the step.
    #[serde(with = "infinite_as_null")]
    pub min_continuous_separation: f64,
}

/// A UAV team's totals at the end of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UavSummary {
    /// Number of UAVs.
    pub uavs: usize,
    /// UAVs that reached their goal.
    pub reached_goal: usize,
    /// The step each UAV arrived at (`None`: not arrived).
    pub arrived_at: Vec<Option<usize>>,
    /// The last arrival.
    pub last_arrival: Option<usize>,
    /// The smallest separation at the samples over the run.
    #[serde(with = "infinite_as_null")]
    pub min_sample_separation: f64,
    /// The smallest separation along the exact paths over the run.
    #[serde(with = "infinite_as_null")]
    pub min_continuous_separation: f64,
    /// The true separation `L`.
    pub separation: f64,
    /// The plans' separation L′ at the samples.
    pub plan_separation: f64,
    /// Path instants closer than L, summed over the run.
    pub separation_violations: usize,
    /// Applied controls outside the speed or force polygons, summed over the run.
    pub limit_violations: usize,
    /// With delays: UAVs whose plan arrived but whose true state was outside the goal box
    /// when they left.
    #[serde(default)]
    pub left_outside_goal: Option<usize>,
    /// The goals at the end (after goal changes).
    pub goals: Vec<[f64; 2]>,
    /// `ε`: a UAV has arrived when `‖r − g‖∞ ≤ ε`.
    pub goal_tolerance: f64,
    /// The final states.
    pub final_states: Vec<Vec<f64>>,
    /// Where the smallest separation at the samples occurred, `(step, [p, q])` (`None`
    /// when no two UAVs flew together).
    #[serde(default)]
    pub closest: Option<(usize, [usize; 2])>,
}

/// The report of a UAV team ([`super::uav::TrueUavs`], [`super::uav_delayed::TrueDelayedUavs`]).
#[derive(Debug, Clone, Copy)]
pub struct UavReport;

/// The report of a rover team ([`super::rover_team::TrueRovers`]): a UAV team's, with
/// rovers named.
#[derive(Debug, Clone, Copy)]
pub struct RoverReport;

impl KindReport for UavReport {
    type Step = UavStep;
    type Summary = UavSummary;
    fn table(s: &UavSummary) -> Vec<String> {
        table(s, "UAVs", "UAV")
    }
    fn paths(s: &UavSummary, steps: &[Refereed<UavStep>]) -> Option<PlanarPaths> {
        paths(s, steps, "UAV")
    }
}

impl KindReport for RoverReport {
    type Step = UavStep;
    type Summary = UavSummary;
    fn table(s: &UavSummary) -> Vec<String> {
        table(s, "rovers", "rover")
    }
    fn paths(s: &UavSummary, steps: &[Refereed<UavStep>]) -> Option<PlanarPaths> {
        paths(s, steps, "rover")
    }
}

fn table(u: &UavSummary, many: &str, one: &str) -> Vec<String> {
    let last = u
        .last_arrival
        .map_or_else(|| "null".to_string(), |k| k.to_string());
    let mut lines = vec![
        format!(
            "{:<22}{} of {} (last at step {last})",
            format!("{many} reached goal"),
            u.reached_goal,
            u.uavs
        ),
        format!(
            "min separation        {:.3} at samples (plans keep L′ = {:.3}), {:.3} along the paths (limit L = {:.3})",
            u.min_sample_separation, u.plan_separation, u.min_continuous_separation, u.separation,
        ),
        format!(
            "violations            of L {}, of the speed/force polygons {}",
            u.separation_violations, u.limit_violations
        ),
    ];
    if let Some(left) = u.left_outside_goal {
        lines.push(format!(
            "left outside goal     {left} (with delays a {one} leaves when its plan arrives)"
        ));
    }
    lines
}

/// The closest sampled approach, as the referee measured it: the step whose
/// `min_sample_separation` (over the vehicles flying) is smallest, that value, and the
/// flying pair at that step it belongs to: (step, p, q, distance).
fn closest_sample(steps: &[Refereed<UavStep>]) -> Option<(usize, usize, usize, f64)> {
    let (k, r) = steps
        .iter()
        .enumerate()
        .filter(|(_, r)| r.kind.min_sample_separation.is_finite())
        .min_by(|a, b| {
            a.1.kind
                .min_sample_separation
                .total_cmp(&b.1.kind.min_sample_separation)
        })?;
    let up = &r.kind.flying;
    let pos = |p: usize| r.states.get(p).filter(|x| x.len() >= 2);
    let gap = |p: usize, q: usize| match (pos(p), pos(q)) {
        (Some(a), Some(b)) => (a[0] - b[0]).abs().max((a[1] - b[1]).abs()),
        _ => f64::INFINITY,
    };
    let (p, q) = up
        .iter()
        .enumerate()
        .flat_map(|(i, &p)| up[i + 1..].iter().map(move |&q| (p, q)))
        .min_by(|a, b| gap(a.0, a.1).total_cmp(&gap(b.0, b.1)))?;
    Some((k, p, q, r.kind.min_sample_separation))
}

/// The true paths: each vehicle's positions from the refereed steps' start states and
/// the final states, its goal at the end.
fn paths(s: &UavSummary, steps: &[Refereed<UavStep>], noun: &'static str) -> Option<PlanarPaths> {
    let mut states: Vec<&Vec<Vec<f64>>> = steps.iter().map(|r| &r.states).collect();
    states.push(&s.final_states);
    let np = states.first()?.len();
    let positions = states
        .iter()
        .map(|st| {
            (0..np)
                .map(|p| match st.get(p) {
                    Some(x) if x.len() >= 2 => [x[0], x[1]],
                    _ => [f64::NAN, f64::NAN],
                })
                .collect()
        })
        .collect();
    Some(PlanarPaths {
        title: format!("true {noun} paths: ● start, ▲ arrival, □ goal box"),
        noun,
        positions,
        goals: s.goals.clone(),
        goal_tolerance: Some(s.goal_tolerance),
        arrived_at: s.arrived_at.clone(),
        separation: Some(s.separation),
        closest: closest_sample(steps),
        min_continuous: Some(s.min_continuous_separation),
    })
}

/// The referee's totals of a UAV team over a run: the smallest separations seen and the
/// violations counted (shared by [`super::uav::TrueUavs`] and the team with delays).
#[derive(Debug, Clone, Copy)]
pub(crate) struct UavTotals {
    min_sample: f64,
    min_continuous: f64,
    separation_violations: usize,
    limit_violations: usize,
    closest: Option<(usize, [usize; 2])>,
}

impl Default for UavTotals {
    fn default() -> Self {
        Self {
            min_sample: f64::INFINITY,
            min_continuous: f64::INFINITY,
            separation_violations: 0,
            limit_violations: 0,
            closest: None,
        }
    }
}

impl UavTotals {
    /// Adds the check of step `k`.
    pub(crate) fn add(&mut self, k: usize, check: &SeparationCheck, limits: usize) {
        if check.at_sample < self.min_sample {
            self.min_sample = check.at_sample;
            self.closest = check.closest.map(|pair| (k, pair));
        }
        self.min_continuous = self.min_continuous.min(check.continuous);
        self.separation_violations += check.violations;
        self.limit_violations += limits;
    }

    /// The plant's summary at the end of a run.
    pub(crate) fn summary(
        &self,
        design: &UavTeamDesign,
        arrived_at: &[Option<usize>],
        states: &[DVector<f64>],
        left_outside_goal: Option<usize>,
        force: &TrueDisturbance,
    ) -> TrueSummary<UavSummary> {
        TrueSummary {
            disturbances_outside_w: force.outside(),
            first_outside_w: force.first_outside(),
            mission_over: arrived_at.iter().all(Option::is_some),
            kind: UavSummary {
                uavs: arrived_at.len(),
                reached_goal: arrived_at.iter().filter(|a| a.is_some()).count(),
                last_arrival: arrived_at.iter().flatten().max().copied(),
                arrived_at: arrived_at.to_vec(),
                min_sample_separation: self.min_sample,
                min_continuous_separation: self.min_continuous,
                separation: design.spec.separation,
                plan_separation: design.spec.plan_separation,
                separation_violations: self.separation_violations,
                limit_violations: self.limit_violations,
                left_outside_goal,
                goals: design.spec.goals.clone(),
                goal_tolerance: design.spec.goal_tolerance,
                final_states: states.iter().map(|x| x.as_slice().to_vec()).collect(),
                closest: self.closest,
            },
        }
    }
}

impl crate::uav_team::UavTeamRun {
    /// A decentralized closed-loop run of a UAV or rover team ([`super::KindRun`], as the
    /// runtime's lockstep simulation gives it), in the terms of [`crate::uav_team::UavTeamRun`]
    /// (the plant's summary gives the arrivals, separations and violations).
    pub fn from_run(d: &UavTeamDesign, run: super::KindRun<UavSummary>) -> Self {
        let position = |x: &Vec<f64>| [x[0], x[1]];
        let mut positions: Vec<Vec<[f64; 2]>> = run
            .states
            .iter()
            .map(|xs| xs.iter().map(position).collect())
            .collect();
        let s = run.summary.as_ref().map(|s| &s.kind);
        // the positions after the last step (the plant's final states)
        match s {
            Some(s) => positions.push(s.final_states.iter().map(position).collect()),
            None if positions.is_empty() => {
                positions.push(d.spec.starts.iter().map(|x| [x[0], x[1]]).collect())
            }
            None => {}
        }
        Self {
            positions,
            goals: s.map_or_else(|| d.spec.goals.clone(), |s| s.goals.clone()),
            arrived_at: s.map_or_else(|| vec![None; d.spec.starts.len()], |s| s.arrived_at.clone()),
            infeasible_at: run.infeasible_at,
            min_sample_separation: s.map_or(f64::INFINITY, |s| s.min_sample_separation),
            min_continuous_separation: s.map_or(f64::INFINITY, |s| s.min_continuous_separation),
            separation_violations: s.map_or(0, |s| s.separation_violations),
            closest: s.and_then(|s| s.closest),
            prediction_errors: run.prediction_errors,
            // step 0's initial plans come first: one entry per step
            solve_times: std::iter::once(Vec::new())
                .chain(
                    run.solve_times
                        .iter()
                        .map(|t| t.iter().map(|(_, s)| *s).collect()),
                )
                .collect(),
            fallbacks: run.fallbacks,
            true_violations: s.map_or(0, |s| s.limit_violations + s.left_outside_goal.unwrap_or(0)),
        }
    }
}
