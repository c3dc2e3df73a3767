//! Section 6.3 in simulation: the multi-rover DMPC of Algorithm 6.2. The planners are the
//! UAV team's ([`super::uav::UavTeam`] with [`crate::rovers::TeamSteering`]: every
//! command converted to a speed and a turn rate by Algorithm 6.1 step 6, every estimate
//! driven over its delay as a unicycle); the plant drives unicycle rovers
//! ([`UnicycleMotion`] in [`super::uav_delayed::TrueDelayed`]), so the point-mass model
//! the plans use is only a model, and the stated prediction errors (±20 cm, ±4 cm/s)
//! are what the tightening covers.
//!
//! The true rovers:
//! - start stationary, heading along the start velocity the plans assume (step 1); the
//!   measurements of step 0 carry that velocity;
//! - follow their speed command at a limited rate, within a speed limit, and their turn
//!   rate command within the turn-rate limit;
//! - slip: each step a rover's speed is off its command by up to a fraction and its turn
//!   rate by up to an offset (uniform, drawn per step like the UAVs' forces).
//!
//! The referee counts a command outside the rovers' speed or turn-rate limits (which the
//! rover clips) as a limit violation, and checks the separation on the unicycle paths.

use super::uav::UavTeam;
use super::uav_delayed::{Motion, TrueDelayed};
use crate::error::Result;
use crate::milp::MilpSettings;
use crate::rovers::{drive, RoverLimits, TeamSteering, Unicycle};
use crate::sets::{ConvexSet, SampleMode};
use crate::uav_team::{GoalChange, UavTeamDesign};
use nalgebra::DVector;

/// The largest integration step of a rover's path (s): the paths are integrated by the
/// midpoint heading rule, whose position error over a 6 s step at 8°/s is below 1e-5 m.
pub const PATH_STEP: f64 = 0.05;

/// Tolerance of the limit check on a command (the conversion's rounding).
const LIMIT_TOL: f64 = 1e-9;

/// Unicycle rovers with slip.
#[derive(Debug, Clone, PartialEq)]
pub struct UnicycleMotion {
    /// The rovers' speed, turn-rate and speed-rate limits.
    pub limits: RoverLimits,
    /// Largest fraction by which a rover's speed is off its command in a step.
    pub speed_error: f64,
    /// Largest offset of a rover's turn rate from its command in a step (rad/s).
    pub turn_error: f64,
}

impl Motion for UnicycleMotion {
    type State = Unicycle;
    type Report = super::uav_report::RoverReport;
    fn name(&self) -> &'static str {
        "rover"
    }
    fn before_start(&self, x0: &DVector<f64>, _tau: f64) -> Unicycle {
        // stationary, heading along the velocity the plans assume (Algorithm 6.2 step 1)
        Unicycle {
            p: [x0[0], x0[1]],
            heading: if x0[2].hypot(x0[3]) > 0.0 {
                x0[3].atan2(x0[2])
            } else {
                0.0
            },
            speed: 0.0,
        }
    }
    fn advance(&self, start: &Unicycle, pieces: &[(f64, [f64; 2])], tau: f64) -> Unicycle {
        let mut r = *start;
        let mut left = tau;
        for (i, (d, cmd)) in pieces.iter().enumerate() {
            let span = if i + 1 == pieces.len() {
                left
            } else {
                d.min(left)
            };
            if span <= 0.0 {
                break;
            }
            let n = (span / PATH_STEP).ceil().max(1.0) as usize;
            for _ in 0..n {
                drive(&mut r, *cmd, &self.limits, span / n as f64);
            }
            left -= span;
        }
        r
    }
    fn observe(&self, s: &Unicycle) -> DVector<f64> {
        let v = s.velocity();
        DVector::from_vec(vec![s.p[0], s.p[1], v[0], v[1]])
    }
    fn draw_set(&self, _design: &UavTeamDesign) -> ConvexSet {
        ConvexSet::symmetric_box(DVector::from_vec(vec![self.speed_error, self.turn_error]))
    }
    fn actuate(&self, u: &DVector<f64>, slip: &DVector<f64>) -> [f64; 2] {
        [u[0] * (1.0 + slip[0]), u[1] + slip[1]]
    }
    fn outside_limits(
        &self,
        _design: &UavTeamDesign,
        _s: &Unicycle,
        u: &DVector<f64>,
    ) -> Result<bool> {
        Ok(u[0] < -LIMIT_TOL
            || u[0] > self.limits.max_speed + LIMIT_TOL
            || u[1].abs() > self.limits.max_turn_rate + LIMIT_TOL)
    }
    fn assumes_start_velocity(&self) -> bool {
        true
    }
}

/// The true rovers of a team with delays.
pub type TrueRovers = TrueDelayed<UnicycleMotion>;

/// A rover team's vehicles: how the true rovers move and how the planners steer them.
#[derive(Debug, Clone, PartialEq)]
pub struct RoverTeam {
    /// The true rovers.
    pub motion: UnicycleMotion,
    /// The conversion and the estimate on the planners' side.
    pub steering: TeamSteering,
}

impl RoverTeam {
    /// The planners' side of `design` flown by these rovers.
    pub fn planners(
        &self,
        design: UavTeamDesign,
        goal_changes: Vec<GoalChange>,
        first: MilpSettings,
        settings: MilpSettings,
    ) -> UavTeam {
        UavTeam::new(design, goal_changes, first, settings).with_steering(self.steering.clone())
    }

    /// The true rovers of `design` (which needs timing); slip and noise drawn by `mode`.
    pub fn plant(
        &self,
        design: UavTeamDesign,
        goal_changes: Vec<GoalChange>,
        mode: SampleMode,
    ) -> Result<TrueRovers> {
        TrueDelayed::with_motion(design, goal_changes, mode, self.motion.clone())
    }
}
