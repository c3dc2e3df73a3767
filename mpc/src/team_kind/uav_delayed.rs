//! The true vehicles of a team with delays ([`crate::uav_team::delays`]): vehicle p is
//! measured at `kT + t_p` (with noise) and commanded from `kT + t̄_p`; the step's random
//! draw (the UAVs' disturbance force, the rovers' slip) is held over each of its control
//! intervals `[kT + t̄_p, (k+1)T + t̄_p)`. The referee checks each vehicle's limits at
//! its own application instants, the separation `L` between every pair present along
//! the paths over the whole timeline, and that a vehicle which leaves (its plan arrived)
//! is in its goal box.
//!
//! How a vehicle moves is a [`Motion`]: [`PointMassMotion`] (the UAVs of Section 4.6,
//! exact paths) or the unicycle rovers of Section 6.3
//! ([`super::rover_team::UnicycleMotion`]).

use super::disturbance::TrueDisturbance;
use super::report::KindReport;
use super::uav_report::{UavReport, UavStep, UavSummary, UavTotals};
use super::{Measurement, Refereed, Timing, TrueSummary, TrueTeam};
use crate::error::{MpcError, Result};
use crate::sets::{ConvexSet, SampleMode, SetSampler};
use crate::uav_team::{limits_violated, GoalChange, SeparationCheck, UavDelays, UavTeamDesign};
use nalgebra::DVector;
use rand_chacha::ChaCha8Rng;

/// How one kind of true vehicle moves under its commands: all the plant knows of it.
pub trait Motion: Clone + Send + Sync {
    /// The true state of one vehicle.
    type State: Clone + std::fmt::Debug + Send + Sync;
    /// What the referee of these vehicles reports ([`UavReport`], or the rovers').
    type Report: KindReport<Step = UavStep, Summary = UavSummary>;
    /// Its name in messages (`UAV`, `rover`).
    fn name(&self) -> &'static str;
    /// The vehicle of start state `x0 = (r, v)`, `tau ≥ 0` before its first application
    /// instant.
    fn before_start(&self, x0: &DVector<f64>, tau: f64) -> Self::State;
    /// The state `tau` after `start` under `pieces` of `(duration, actuation)` (the last
    /// piece extended).
    fn advance(&self, start: &Self::State, pieces: &[(f64, [f64; 2])], tau: f64) -> Self::State;
    /// `(r, v)`: what a sensor sees, noise-free.
    fn observe(&self, s: &Self::State) -> DVector<f64>;
    /// The set of the step's random draw, one 2-vector per vehicle and step.
    fn draw_set(&self, design: &UavTeamDesign) -> ConvexSet;
    /// What a command does under the step's draw.
    fn actuate(&self, u: &DVector<f64>, draw: &DVector<f64>) -> [f64; 2];
    /// True when the command `u` from state `s` is outside the vehicle's limits.
    fn outside_limits(
        &self,
        design: &UavTeamDesign,
        s: &Self::State,
        u: &DVector<f64>,
    ) -> Result<bool>;
    /// The measurements of step 0 carry the start velocities, not the true ones
    /// (Algorithm 6.2 step 1: stationary rovers, default velocities).
    fn assumes_start_velocity(&self) -> bool {
        false
    }
}

/// The point mass of Section 4.6.1 driven by force plus disturbance force: exact paths
/// for piecewise-constant forces; before step 0 it coasts at its start velocity.
#[derive(Debug, Clone, Copy, Default)]
pub struct PointMassMotion;

impl Motion for PointMassMotion {
    type State = DVector<f64>;
    type Report = UavReport;
    fn name(&self) -> &'static str {
        "UAV"
    }
    fn before_start(&self, x0: &DVector<f64>, tau: f64) -> DVector<f64> {
        coast(x0, -tau)
    }
    fn advance(&self, start: &DVector<f64>, pieces: &[(f64, [f64; 2])], tau: f64) -> DVector<f64> {
        DVector::from_row_slice(&crate::uav_team::path_at(start, pieces, tau))
    }
    fn observe(&self, s: &DVector<f64>) -> DVector<f64> {
        s.clone()
    }
    fn draw_set(&self, design: &UavTeamDesign) -> ConvexSet {
        ConvexSet::symmetric_box(DVector::from_element(2, design.spec.disturbance))
    }
    fn actuate(&self, u: &DVector<f64>, f: &DVector<f64>) -> [f64; 2] {
        [u[0] + f[0], u[1] + f[1]]
    }
    fn outside_limits(
        &self,
        design: &UavTeamDesign,
        s: &DVector<f64>,
        u: &DVector<f64>,
    ) -> Result<bool> {
        limits_violated(design, s, u)
    }
}

/// One control interval of one vehicle: the true state at its start (the application
/// instant) and the true actuations as `(duration, actuation)` pieces.
#[derive(Debug, Clone)]
struct Interval<S> {
    k: isize,
    start: S,
    pieces: Vec<(f64, [f64; 2])>,
}

/// Step k's forces and measurement noises, one each per UAV.
type Draws = (usize, Vec<DVector<f64>>, Vec<DVector<f64>>);

/// What step k applied: the controls, the polygon violations and the UAVs that left
/// outside their goal boxes.
#[derive(Debug, Clone)]
struct Applied {
    k: usize,
    controls: Vec<Option<DVector<f64>>>,
    limits: usize,
    outside: usize,
}

/// The true vehicles with delays: the plant's side of [`super::uav::UavTeam`] built with
/// [`UavTeamDesign::with_timing`], moving as `M` says.
#[derive(Clone)]
pub struct TrueDelayed<M: Motion> {
    motion: M,
    design: UavTeamDesign,
    goal_changes: Vec<GoalChange>,
    force: TrueDisturbance,
    noise: SetSampler,
    /// True states at each vehicle's next application instant.
    x: Vec<M::State>,
    /// Noise-free states at each vehicle's next measurement instant.
    measured: Vec<DVector<f64>>,
    u_prev: Vec<DVector<f64>>,
    irregular: Vec<bool>,
    /// The step from which a UAV has left (its last command said so).
    left_from: Vec<Option<usize>>,
    arrived_at: Vec<Option<usize>>,
    /// `[p]`: the last three control intervals, oldest first.
    intervals: Vec<Vec<Interval<M::State>>>,
    /// `(k, forces, noises)` of the last two steps begun.
    draws: Vec<Draws>,
    /// The steps being settled.
    applied: Vec<Applied>,
    totals: UavTotals,
    left_outside_goal: usize,
}

/// The true UAVs with delays.
pub type TrueDelayedUavs = TrueDelayed<PointMassMotion>;

impl TrueDelayedUavs {
    /// The true UAVs at their start states, coasting at their start velocities before step 0;
    /// forces and measurement noise drawn by `mode`. Errors unless `design` has timing.
    pub fn new(
        design: UavTeamDesign,
        goal_changes: Vec<GoalChange>,
        mode: SampleMode,
    ) -> Result<Self> {
        Self::with_motion(design, goal_changes, mode, PointMassMotion)
    }
}

impl<M: Motion> TrueDelayed<M> {
    /// The true vehicles at their start states as `motion` has them before step 0; the
    /// draws and measurement noise by `mode`. Errors unless `design` has timing.
    pub fn with_motion(
        design: UavTeamDesign,
        goal_changes: Vec<GoalChange>,
        mode: SampleMode,
        motion: M,
    ) -> Result<Self> {
        let d = design.delays.as_ref().ok_or_else(|| {
            MpcError::Design(format!(
                "the {} plant with delays needs a design with timing",
                motion.name()
            ))
        })?;
        let np = design.spec.starts.len();
        let force = TrueDisturbance::new(&motion.draw_set(&design), mode)?;
        let noise = SetSampler::new(&d.noise, mode)?;
        let x0 = &design.spec.starts;
        let t = d.period;
        // before the start (the interval before step 0, the measurement D_p before the
        // first application instant) as the motion has it, with no actuation
        let intervals = x0
            .iter()
            .map(|x| {
                vec![Interval {
                    k: -1,
                    start: motion.before_start(x, t),
                    pieces: vec![(t, [0.0, 0.0])],
                }]
            })
            .collect();
        let measured = x0
            .iter()
            .enumerate()
            .map(|(p, x)| {
                motion.observe(&motion.before_start(x, d.timing.apply[p] - d.timing.measure[p]))
            })
            .collect();
        Ok(Self {
            goal_changes,
            force,
            noise,
            x: x0.iter().map(|x| motion.before_start(x, 0.0)).collect(),
            measured,
            u_prev: vec![DVector::zeros(2); np],
            irregular: vec![false; np],
            left_from: vec![None; np],
            arrived_at: vec![None; np],
            intervals,
            draws: Vec::new(),
            applied: Vec::new(),
            totals: UavTotals::default(),
            left_outside_goal: 0,
            design,
            motion,
        })
    }

    /// The state `tau` after the start of `iv`.
    fn at(&self, iv: &Interval<M::State>, tau: f64) -> DVector<f64> {
        self.motion
            .observe(&self.motion.advance(&iv.start, &iv.pieces, tau))
    }

    /// The vehicles' `(r, v)` now (at their next application instants).
    pub fn states(&self) -> Vec<DVector<f64>> {
        self.x.iter().map(|x| self.motion.observe(x)).collect()
    }

    fn delays(&self) -> &UavDelays {
        self.design.delays.as_ref().expect("checked in new")
    }

    fn flying(&self, k: usize) -> Vec<usize> {
        (0..self.x.len())
            .filter(|&p| self.left_from[p].is_none_or(|s| k < s))
            .collect()
    }

    fn applied(&mut self, k: usize) -> Result<&mut Applied> {
        self.applied
            .iter_mut()
            .find(|a| a.k == k)
            .ok_or_else(|| MpcError::StepNotBegun {
                vehicle: Some(self.motion.name()),
                step: k,
            })
    }
}

/// The state `tau` later with no force (negative: earlier).
fn coast(x: &DVector<f64>, tau: f64) -> DVector<f64> {
    DVector::from_vec(vec![x[0] + tau * x[2], x[1] + tau * x[3], x[2], x[3]])
}

impl<M: Motion> TrueTeam for TrueDelayed<M> {
    type Report = M::Report;
    fn size(&self) -> usize {
        self.x.len()
    }
    fn timing(&self) -> Timing {
        super::uav::timing_of(&self.design)
    }
    fn supports_late_commands(&self) -> std::result::Result<(), String> {
        Ok(()) // the double integrator's path is exact for piecewise-constant forces
    }

    fn begin_step(&mut self, k: usize, rng: &mut ChaCha8Rng) -> Result<Vec<usize>> {
        self.design.apply_goal_changes(k, &self.goal_changes)?;
        let flying = self.flying(k);
        let np = self.size();
        // one force and one noise per UAV, in index order, flying or not
        let forces = (0..np).map(|_| self.force.draw(k, rng)).collect();
        let noises = (0..np).map(|_| self.noise.sample(rng)).collect();
        self.draws.retain(|d| d.0 + 1 >= k);
        self.draws.push((k, forces, noises));
        self.applied.retain(|a| a.k + 1 >= k);
        self.applied.push(Applied {
            k,
            controls: vec![None; np],
            limits: 0,
            outside: 0,
        });
        // empty: the mission is over (the step is still begun: the plant measures every
        // vehicle once more, so that the coordinator sees the end)
        Ok(flying)
    }

    fn expects_command(&self, k: usize, p: usize) -> bool {
        self.left_from[p].is_none_or(|s| k < s)
    }

    fn measure(&mut self, k: usize, p: usize) -> Result<Measurement> {
        let noise = &self
            .draws
            .iter()
            .find(|d| d.0 == k)
            .ok_or_else(|| MpcError::StepNotBegun {
                vehicle: Some(self.motion.name()),
                step: k,
            })?
            .2[p];
        let mut z = &self.measured[p] + noise;
        if k == 0 && self.motion.assumes_start_velocity() {
            let v0 = &self.design.spec.starts[p];
            z[2] = v0[2] + noise[2];
            z[3] = v0[3] + noise[3];
        }
        Ok(Measurement {
            z,
            u_in_force: self.u_prev[p].clone(),
            // the first interval of a stationary start is not the model's: the plans
            // assumed the vehicle moving (its first command makes up the distance)
            irregular: self.irregular[p] || (k == 1 && self.motion.assumes_start_velocity()),
        })
    }

    fn settle(
        &mut self,
        k: usize,
        p: usize,
        u: Option<&DVector<f64>>,
        late: f64,
        leaves: bool,
    ) -> Result<()> {
        if !self.flying(k).contains(&p) {
            return Ok(()); // left: no command
        }
        if let Some(u) = u.filter(|u| u.len() != 2) {
            return Err(crate::error::dim_err(
                format!("command of {} {p}", self.motion.name()),
                2,
                u.len(),
            ));
        }
        self.irregular[p] = u.is_none() || late > 0.0;
        let u = u.cloned().unwrap_or_else(|| self.u_prev[p].clone());
        let limits = usize::from(self.motion.outside_limits(&self.design, &self.x[p], &u)?);
        let f = self
            .draws
            .iter()
            .find(|d| d.0 == k)
            .ok_or_else(|| MpcError::StepNotBegun {
                vehicle: Some(self.motion.name()),
                step: k,
            })?
            .1[p]
            .clone();
        let (t, dp) = {
            let d = self.delays();
            (d.period, d.timing.apply[p] - d.timing.measure[p])
        };
        let motion = &self.motion;
        let acc = |u: &DVector<f64>| motion.actuate(u, &f);
        let late = late.clamp(0.0, t);
        let pieces = if late == 0.0 {
            vec![(t, acc(&u))]
        } else {
            vec![(late, acc(&self.u_prev[p])), (t - late, acc(&u))]
        };
        let iv = Interval {
            k: k as isize,
            start: self.x[p].clone(),
            pieces,
        };
        self.x[p] = self.motion.advance(&iv.start, &iv.pieces, t);
        self.measured[p] = self.at(&iv, t - dp);
        let list = &mut self.intervals[p];
        list.push(iv);
        if list.len() > 3 {
            list.remove(0);
        }
        // it leaves at its next application instant: its true state there must be in
        // the goal box
        let outside = leaves && !self.design.in_goal_box(p, &self.motion.observe(&self.x[p]));
        let a = self.applied(k)?;
        a.controls[p] = Some(u.clone());
        a.limits += limits;
        a.outside += usize::from(outside);
        self.u_prev[p] = u;
        if leaves {
            self.left_from[p] = Some(k + 1);
            self.arrived_at[p] = Some(k + 1);
            self.left_outside_goal += usize::from(outside);
        }
        Ok(())
    }

    fn referee(&mut self, k: usize) -> Result<Refereed<UavStep>> {
        let (t, apply) = {
            let d = self.delays();
            (d.period, d.timing.apply.clone())
        };
        let np = self.size();
        let first = apply.iter().copied().fold(f64::INFINITY, f64::min);
        let last = apply.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let flying = self.flying(k);
        // the window [kT + t̄_first, (k+1)T + t̄_first): each UAV is on its interval k − 1
        // before its own application instant and on interval k after it; a UAV that
        // left at step k is present until its application instant
        let position = |p: usize, tau: f64| -> Option<[f64; 2]> {
            let (idx, off) = if tau < apply[p] {
                (k as isize - 1, tau - apply[p] + t)
            } else {
                if !flying.contains(&p) {
                    return None;
                }
                (k as isize, tau - apply[p])
            };
            let iv = self.intervals[p].iter().find(|i| i.k == idx)?;
            let x = self.at(iv, off);
            Some([x[0], x[1]])
        };
        let present: Vec<usize> = (0..np)
            .filter(|&p| flying.contains(&p) || self.left_from[p] == Some(k))
            .collect();
        let mut instants: Vec<f64> = (0..=40).map(|i| first + t * i as f64 / 40.0).collect();
        instants.extend(apply.iter().copied());
        let check = SeparationCheck::at_instants(
            &present,
            self.design.spec.separation,
            &instants,
            last,
            position,
        );
        let (at_common, continuous, violations) =
            (check.at_sample, check.continuous, check.violations);
        let Applied {
            controls,
            limits,
            outside,
            ..
        } = self.applied(k)?.clone();
        let states = (0..np)
            .map(|p| {
                let start = self.intervals[p]
                    .iter()
                    .find(|iv| iv.k == k as isize)
                    .map_or(&self.x[p], |iv| &iv.start);
                self.motion.observe(start).as_slice().to_vec()
            })
            .collect();
        self.totals.add(k, &check, limits);
        Ok(Refereed {
            margin: if continuous.is_finite() {
                self.design.spec.separation - continuous
            } else {
                f64::NEG_INFINITY
            },
            violated: violations > 0 || limits > 0 || outside > 0,
            states,
            controls: controls
                .iter()
                .map(|u| {
                    u.as_ref()
                        .map_or_else(|| vec![0.0, 0.0], |u| u.as_slice().to_vec())
                })
                .collect(),
            kind: UavStep {
                flying,
                min_sample_separation: at_common,
                min_continuous_separation: continuous,
            },
        })
    }

    fn scale_disturbance(&mut self, scale: f64) {
        self.force.set_scale(scale);
    }

    fn summary(&mut self, _steps: usize) -> TrueSummary<UavSummary> {
        let x = self.states();
        self.totals.summary(
            &self.design,
            &self.arrived_at,
            &x,
            Some(self.left_outside_goal),
            &self.force,
        )
    }
}

/// The true UAVs of a UAV team, with or without delays: the plant's side of a
/// [`super::uav::UavTeam`] whatever its design ([`UavTeamDesign::delays`] chooses).
#[derive(Clone)]
pub enum TrueUavTeam {
    /// Every UAV measured at `kT` and commanded from its command's arrival.
    Simultaneous(Box<super::uav::TrueUavs>),
    /// Each UAV measured and commanded at its own offsets (Algorithm 4.2).
    Delayed(Box<TrueDelayedUavs>),
}

impl TrueUavTeam {
    /// The true UAVs of `design` at their start states; forces (and, with delays,
    /// measurement noise) drawn by `mode`.
    pub fn new(
        design: UavTeamDesign,
        goal_changes: Vec<GoalChange>,
        mode: SampleMode,
    ) -> Result<Self> {
        Ok(if design.delays.is_some() {
            Self::Delayed(Box::new(TrueDelayedUavs::new(design, goal_changes, mode)?))
        } else {
            Self::Simultaneous(Box::new(super::uav::TrueUavs::new(
                design,
                goal_changes,
                mode,
            )?))
        })
    }
}

/// `$call` on whichever true team it is.
macro_rules! either {
    ($self:ident, $t:ident => $call:expr) => {
        match $self {
            TrueUavTeam::Simultaneous($t) => $call,
            TrueUavTeam::Delayed($t) => $call,
        }
    };
}

impl TrueTeam for TrueUavTeam {
    type Report = UavReport;
    fn size(&self) -> usize {
        either!(self, t => t.size())
    }
    fn timing(&self) -> Timing {
        either!(self, t => t.timing())
    }
    fn supports_late_commands(&self) -> std::result::Result<(), String> {
        either!(self, t => t.supports_late_commands())
    }
    fn begin_step(&mut self, k: usize, rng: &mut ChaCha8Rng) -> Result<Vec<usize>> {
        either!(self, t => t.begin_step(k, rng))
    }
    fn measure(&mut self, k: usize, p: usize) -> Result<Measurement> {
        either!(self, t => t.measure(k, p))
    }
    fn expects_command(&self, k: usize, p: usize) -> bool {
        either!(self, t => t.expects_command(k, p))
    }
    fn settle(
        &mut self,
        k: usize,
        p: usize,
        u: Option<&DVector<f64>>,
        late: f64,
        leaves: bool,
    ) -> Result<()> {
        either!(self, t => t.settle(k, p, u, late, leaves))
    }
    fn referee(&mut self, k: usize) -> Result<Refereed<UavStep>> {
        either!(self, t => t.referee(k))
    }
    fn scale_disturbance(&mut self, scale: f64) {
        either!(self, t => t.scale_disturbance(scale))
    }
    fn summary(&mut self, steps: usize) -> TrueSummary<UavSummary> {
        either!(self, t => t.summary(steps))
    }
}
