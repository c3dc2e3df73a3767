//! A closed-loop run of a team kind, as the runtime's lockstep simulation reports it:
//! the true states and controls, the referee's margins and the kind's totals.

use super::TrueSummary;

/// One closed-loop run of a team; `S` is the kind's summary
/// ([`crate::team_kind::KindReport::Summary`]).
#[derive(Debug, Clone, PartialEq)]
pub struct KindRun<S> {
    /// `[step][subsystem]`: the true states each refereed step started from.
    pub states: Vec<Vec<Vec<f64>>>,
    /// `[step][subsystem]`: the commands applied over each step (zero for a UAV without one).
    pub controls: Vec<Vec<Vec<f64>>>,
    /// `[step]`: the referee's margin ([`crate::team_kind::Refereed::margin`]).
    pub margins: Vec<f64>,
    /// Steps at which the referee found a true constraint violated.
    pub violations: usize,
    /// Subproblems that applied their candidate.
    pub fallbacks: usize,
    /// `[step − 1]` for the steps after the initial plans: `(subsystem, solve time s)` of
    /// each subproblem, in planning order.
    pub solve_times: Vec<Vec<(usize, f64)>>,
    /// `(step, subsystem)` of the first subproblem with no feasible plan: the run stops
    /// there (Theorem 4.1's assumptions do not hold).
    pub infeasible_at: Option<(usize, usize)>,
    /// [`super::StateDigest`] of the refereed steps.
    pub digest: String,
    /// Algorithm 4.2's prediction errors `x̂(k) − A x̂(k−1) − B u(k−1)` as
    /// `(step, subsystem, error)`, ordered by step then subsystem, for kinds that report
    /// them ([`super::Estimation::predict`]): what W must cover.
    pub prediction_errors: Vec<(usize, usize, Vec<f64>)>,
    /// The plant's totals at the end (`None`: the run stopped before the plant finished).
    pub summary: Option<TrueSummary<S>>,
}
