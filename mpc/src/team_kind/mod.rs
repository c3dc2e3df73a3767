//! A team kind: everything the distributed runtime needs from the control mathematics
//! of one kind of team, behind a few small traits, so that one agent loop, one
//! coordinator loop and one plant loop serve every kind (thesis Algorithm 4.1, and
//! Algorithm 4.2 when the subsystems have delays).
//!
//! - [`TeamKind`]: the planners' side, in six traits along its seams, each with the
//!   defaults a simple kind needs: [`Team`] (its plans, size, timing, the initial plans of
//!   Algorithm 4.1 step 1, its subproblems), [`Scheduling`] (which subsystems plan at
//!   step k and in which order, what changes at a step: reorders, Remark 4.3; goal
//!   changes, Section 4.7.3), [`Estimation`] (the estimate a planner uses, (4.14) with
//!   delays), [`PlanWire`] (the plan in flat form for the wire), [`StandIns`] (the
//!   candidate (4.39) standing in for a plan that does not come) and [`Commands`] (what
//!   the plant is sent). A minimal kind implements [`Team`], [`PlanWire`] and
//!   [`StandIns`] and takes the defaults of the rest (`runtime/examples/platoon.rs`).
//! - [`Subproblem`]: step 5 of Algorithm 4.1 for one subsystem, with its solver state.
//! - [`TrueTeam`]: the plant's side. The true vehicles, the disturbances drawn in the
//!   order the in-process simulations draw them, commands acting from their arrival, and
//!   the referee of the true constraints.
//!
//! Implementations: [`masses::MassTeam`] / [`masses::TrueMasses`] (QP subproblems, the
//! teams of Sections 4.5 and 4.8) and [`uav::UavTeam`] / [`uav::TrueUavs`] (MILP
//! subproblems, Sections 4.6–4.7), whose rovers (Section 6.3) are [`rover_team`]. Adding a
//! kind means implementing these traits and [`KindReport`] for what its referee reports;
//! the processes do not change.

pub mod disturbance;
pub mod masses;
pub mod report;
pub mod rover_team;
pub mod run;
pub mod uav;
pub mod uav_delayed;
pub mod uav_report;

use crate::error::Result;
use nalgebra::DVector;
pub use report::{KindReport, NothingMore, PlanarPaths, Refereed, TrueSummary};
pub use run::KindRun;
use std::time::Duration;

/// A plan in flat form, as it travels between processes. `x` and `u` are step-major
/// (`x.len() / nx` states, `u.len() / nu` inputs); `rows`/`shared` are what the others
/// read of it when the kind shares output rows (Remark 4.2), else empty.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanRecord {
    /// State dimension of the plan's states.
    pub nx: usize,
    /// Input dimension of the plan's inputs.
    pub nu: usize,
    /// The state (estimate) the plan was made from.
    pub from: Vec<f64>,
    /// Planned states `x(k+j|k)`, step-major.
    pub x: Vec<f64>,
    /// Planned inputs `u(k+j|k)`, step-major.
    pub u: Vec<f64>,
    /// Team output rows the others read (Remark 4.2), ascending; empty if none are shared.
    pub rows: Vec<u32>,
    /// Values of the plan on `rows`, step-major (`(N + 2) × rows.len()`, see
    /// [`crate::dmpc::SharedPlan`]).
    pub shared: Vec<f64>,
    /// A variable-horizon plan's arrival step N(k); 0 otherwise.
    pub arrival: usize,
    /// The plan's cost: Σ_j ℓ(u(k+j|k), x(k+j|k)), or (2.49) for a variable-horizon plan.
    pub cost: f64,
}

impl PlanRecord {}

/// A borrowed [`PlanRecord`]: decoding reads a received message where it lies.
#[derive(Debug, Clone, Copy)]
pub struct PlanView<'a> {
    /// State dimension of the plan's states.
    pub nx: usize,
    /// Input dimension of the plan's inputs.
    pub nu: usize,
    /// The state (estimate) the plan was made from.
    pub from: &'a [f64],
    /// Planned states `x(k+j|k)`, step-major.
    pub x: &'a [f64],
    /// Planned inputs `u(k+j|k)`, step-major.
    pub u: &'a [f64],
    /// The shared rows' indices (exact integers: they travel in the same `f64` slice).
    pub rows: &'a [f64],
    /// Values of the plan on `rows`, step-major.
    pub shared: &'a [f64],
    /// A variable-horizon plan's arrival step N(k); 0 otherwise.
    pub arrival: usize,
    /// The plan's cost: Σ_j ℓ(u(k+j|k), x(k+j|k)), or (2.49) for a variable-horizon plan.
    pub cost: f64,
}

impl PlanView<'_> {
    /// The states as vectors.
    pub fn states(&self) -> Vec<DVector<f64>> {
        chunks(self.x, self.nx)
    }
    /// The inputs as vectors.
    pub fn inputs(&self) -> Vec<DVector<f64>> {
        chunks(self.u, self.nu)
    }
}

fn chunks(v: &[f64], n: usize) -> Vec<DVector<f64>> {
    if n == 0 {
        return Vec::new();
    }
    v.chunks(n).map(DVector::from_column_slice).collect()
}

/// A subsystem's accepted plan and the state it was made from (the candidate (2.52) of a
/// variable-horizon plan needs that state).
#[derive(Debug, Clone, PartialEq)]
pub struct Held<P> {
    /// The accepted plan.
    pub plan: P,
    /// The state (estimate) the plan was made from.
    pub from: DVector<f64>,
}

/// The others' plans as subsystem `order[position]` uses them (4.12): for every
/// subsystem q, `plans[q]` is its new plan if q planned earlier this step (it comes
/// before `position` in `order`), else its previous plan; `None` for the subsystem
/// itself and for those not in the order.
#[derive(Debug, Clone, Copy)]
pub struct Others<'a, S> {
    /// The planning order of this step (subsystem indices).
    pub order: &'a [usize],
    /// The holder's position in `order`.
    pub position: usize,
    /// `plans[q]`: subsystem q's plan as the holder uses it, indexed by subsystem.
    pub plans: &'a [Option<&'a S>],
}

impl<'a, S> Others<'a, S> {
    /// True when q has planned this step already.
    pub fn planned(&self, q: usize) -> bool {
        self.order[..self.position].contains(&q)
    }
    /// The new plans of those before the holder, in order.
    pub fn before(&self) -> Vec<&'a S> {
        self.order[..self.position]
            .iter()
            .filter_map(|&q| self.plans[q])
            .collect()
    }
    /// The previous plans of those after the holder, in order.
    pub fn after(&self) -> Vec<&'a S> {
        self.order[self.position + 1..]
            .iter()
            .filter_map(|&q| self.plans[q])
            .collect()
    }
    /// [`Others::before`] with each plan's subsystem.
    pub fn before_indexed(&self) -> Vec<(usize, &'a S)> {
        self.order[..self.position]
            .iter()
            .filter_map(|&q| self.plans[q].map(|s| (q, s)))
            .collect()
    }
    /// [`Others::after`] with each plan's subsystem.
    pub fn after_indexed(&self) -> Vec<(usize, &'a S)> {
        self.order[self.position + 1..]
            .iter()
            .filter_map(|&q| self.plans[q].map(|s| (q, s)))
            .collect()
    }
}

/// What a subproblem solve reports besides the plan.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SolveDetail {
    /// The solver's status, as it names it.
    pub solver: String,
    /// MILP subproblems: the number of binaries.
    pub binaries: Option<usize>,
    /// Variable-horizon plans: the planned arrival N(k).
    pub arrival: Option<usize>,
    /// Why there is no plan, when there is none.
    pub reason: Option<String>,
}

/// One subproblem's outcome: the plan to adopt (`None`: neither the solve nor the
/// candidate gave a feasible plan) and whether it is the candidate.
#[derive(Debug, Clone)]
pub struct Solved<P> {
    /// The plan to adopt: the subproblem's solution, else the candidate; `None` if neither is
    /// feasible.
    pub plan: Option<P>,
    /// True when `plan` is the candidate solution.
    pub fallback: bool,
    /// Wall-clock time of the subproblem solve.
    pub solve_time: Duration,
    /// Solver status and further facts for reports.
    pub detail: SolveDetail,
}

/// Algorithm 4.1 step 1's plans, as `(subsystem, plan)`, and how they were found.
#[derive(Debug, Clone)]
pub struct InitialPlans<P> {
    /// `(subsystem, plan)` for every subsystem planning at step 0.
    pub plans: Vec<(usize, P)>,
    /// How the centralized problem was solved.
    pub detail: SolveDetail,
}

/// What changed at a step for every process alike (all apply the same scenario).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Changes {
    /// The planning order changed (Remark 4.3): subproblems must be rebuilt.
    pub reordered: bool,
    /// Subsystems whose goal moved: their previous plans head elsewhere, so they have
    /// no candidate this step.
    pub moved: Vec<usize>,
}

/// When each subsystem is measured and commanded within a step, in model time
/// (Section 4.8: `kT + t_p` and `kT + t̄_p`). Without delays every subsystem is measured
/// at `kT` and its command acts from `kT`: `measure = apply = 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct Timing {
    /// `T`, model time.
    pub period: f64,
    /// `t_p` per subsystem: its measurement instant after `kT` (0 without delays).
    pub measure: Vec<f64>,
    /// `t̄_p` per subsystem: the instant after `kT` its command acts from (0 without delays).
    pub apply: Vec<f64>,
    /// The order subsystems are measured in (the planning order with delays).
    pub order: Vec<usize>,
    /// True when subsystems are measured at their own instants (Algorithm 4.2).
    pub staggered: bool,
}

impl Timing {
    /// Every subsystem measured at `kT` and commanded from its command's arrival.
    pub fn simultaneous(period: f64, np: usize) -> Self {
        Self {
            period,
            measure: vec![0.0; np],
            apply: vec![0.0; np],
            order: (0..np).collect(),
            staggered: false,
        }
    }
    /// Subsystem p's computation allowance `t̄_p − t_p`.
    pub fn allowance(&self, p: usize) -> f64 {
        self.apply[p] - self.measure[p]
    }
}

/// The largest message a team needs, for sizing the runtime's services.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Capacity {
    /// Number of subsystems P.
    pub subsystems: usize,
    /// Horizon N (a plan has N + 1 inputs and N + 2 states).
    pub horizon: usize,
    /// Largest state dimension of a subsystem.
    pub nx: usize,
    /// Largest input dimension of a subsystem.
    pub nu: usize,
    /// Output rows one subsystem shares.
    pub rows: usize,
}

/// What every team kind has (module docs): its plan types and subproblems, its size and
/// timing, Algorithm 4.1 step 1's plans, what the others read of a plan and its first
/// input. The other sides of a kind are their own traits, each with the defaults a
/// simple kind needs ([`Scheduling`], [`Estimation`], [`Commands`]) or none
/// ([`PlanWire`], [`StandIns`]); [`TeamKind`] is all of them.
pub trait Team: Sized + Clone + Send + Sync {
    /// A subsystem's own full plan.
    type Plan: Clone;
    /// What the other subsystems read of a plan.
    type Shared;
    /// One subsystem's subproblem and its solver state.
    type Planner: Subproblem<Self>;

    /// Short name for logs (`masses`, `uav-team`): the kind table's name for it.
    fn name(&self) -> &'static str;
    /// Number of subsystems P.
    fn size(&self) -> usize;
    /// Subsystem p's state and input dimensions.
    fn dims(&self, p: usize) -> (usize, usize);
    /// The largest message this team needs.
    fn capacity(&self) -> Capacity;
    /// When each subsystem is measured and commanded within a step.
    fn timing(&self) -> Timing;
    /// The wall-clock share a subproblem may use of `deadline_s` (solvers with a time
    /// limit leave room for the messages); the default keeps solvers unlimited.
    fn set_deadline(&mut self, _deadline_s: f64) {}

    /// Algorithm 4.1 step 1: a feasible solution of the centralized problem for the
    /// subsystems `order` from `states` (all subsystems' estimates), as `(p, plan)`.
    fn initial_plans(
        &self,
        order: &[usize],
        states: &[DVector<f64>],
    ) -> Result<InitialPlans<Self::Plan>>;
    /// Subsystem p's subproblem for the current order.
    fn planner(&self, p: usize) -> Result<Self::Planner>;
    /// What the others read of p's plan.
    fn share(&self, p: usize, plan: &Self::Plan) -> Self::Shared;
    /// The first input u_p(k|k) of a plan.
    fn first_input<'a>(&self, plan: &'a Self::Plan) -> &'a DVector<f64>;
}

/// Which subsystems plan at a step and in which order, and what changes at a step
/// (reorders, Remark 4.3; goal changes, Section 4.7.3). The defaults: no changes, every
/// subsystem every step in index order, a schedule that does not follow the plans.
pub trait Scheduling: Team {
    /// Applies the scenario's changes due at steps up to `k` not applied yet.
    fn sync_to(&mut self, _k: usize) -> Result<Changes> {
        Ok(Changes::default())
    }
    /// The subsystems that plan at step k, in planning order. `states`: every
    /// subsystem's measurement of step k when the kind needs them (see
    /// [`Scheduling::schedule_needs_states`]).
    fn schedule(&mut self, _k: usize, _states: Option<&[DVector<f64>]>) -> Result<Vec<usize>> {
        Ok((0..self.size()).collect())
    }
    /// True when [`Scheduling::schedule`] depends on the measurements.
    fn schedule_needs_states(&self) -> bool {
        false
    }
    /// Subsystem p adopted `plan` at step k (its own, a stand-in or an initial plan):
    /// for kinds whose schedule follows the plans ([`Scheduling::leaves`]).
    fn adopted(&mut self, _k: usize, _p: usize, _plan: &Self::Plan) {}
    /// True when [`Scheduling::adopted`] does something: the coordinator then decodes
    /// every accepted plan at once; otherwise only when it needs one (a stand-in).
    fn adopts_plans(&self) -> bool {
        false
    }
    /// True when `plan`'s first command is the subsystem's last: it leaves the team
    /// after it (the command tells the plant so).
    fn leaves(&self, _plan: &Self::Plan) -> bool {
        false
    }
}

/// The state a planner plans from, and the model's prediction of it. The defaults: the
/// measurement itself, no prediction errors reported.
pub trait Estimation: Team {
    /// The state subsystem p plans from, given its measurement `z` and the control in
    /// force `u` when it was taken: (4.14) with delays, else `z`.
    fn estimate(&self, _p: usize, z: &DVector<f64>, _u: &DVector<f64>) -> DVector<f64> {
        z.clone()
    }
    /// The model's prediction `A x + B u` of p's next estimate, when the kind reports
    /// prediction errors (Algorithm 4.2's (4.17)).
    fn predict(&self, _p: usize, _x: &DVector<f64>, _u: &DVector<f64>) -> Option<DVector<f64>> {
        None
    }
}

/// A plan on the wire: its flat form ([`PlanRecord`]) and back, bit for bit.
pub trait PlanWire: Team {
    /// The plan in flat form; `from` is the state it was made from.
    fn encode(&self, p: usize, plan: &Self::Plan, from: &DVector<f64>) -> PlanRecord;
    /// p's plan from its flat form (the same numbers the sender had).
    fn decode(&self, p: usize, v: &PlanView<'_>) -> Result<Self::Plan>;
    /// What the others read of q's plan, from its flat form.
    fn decode_shared(&self, q: usize, v: &PlanView<'_>) -> Result<Self::Shared>;
}

/// The candidates (4.39) that stand in for a plan that does not come: checked against
/// the subproblem when the coordinator makes one, flown unchecked when the coordinator is
/// lost (Theorem 4.1 makes every subsystem's candidate, flown together, feasible).
pub trait StandIns: Team {
    /// The stand-in for p when its plan does not come: its candidate from `previous`
    /// at the state `x`, checked against p's subproblem with the others' plans; `None`
    /// when there is no candidate or it misses a constraint.
    fn stand_in(
        &self,
        p: usize,
        x: &DVector<f64>,
        others: &Others<'_, Self::Shared>,
        previous: Option<&Held<Self::Plan>>,
    ) -> Result<Option<Self::Plan>>;

    /// p's candidate continuation (4.39) from its standing plan `previous` at the state
    /// `x`, not checked against the others' plans: what p flies while the coordinator is
    /// lost. By Theorem 4.1 the candidates of every subsystem, all flown together, keep
    /// every constraint (the check a stand-in gets needs the others' plans of this step,
    /// which nobody sequences then). `None` when there is none (a plan that has arrived).
    fn continuation(
        &self,
        p: usize,
        x: &DVector<f64>,
        previous: &Held<Self::Plan>,
    ) -> Result<Option<Self::Plan>>;
}

/// What a subsystem sends the plant for its accepted plan. The default: the first input.
pub trait Commands: Team {
    /// The command subsystem p sends the plant at step k for its accepted plan: the first
    /// input, or what the vehicle takes instead (Section 6.3's rovers: a speed and a turn
    /// rate converted from it, Algorithm 6.1 step 6).
    fn command(&self, _k: usize, _p: usize, held: &Held<Self::Plan>) -> DVector<f64> {
        self.first_input(&held.plan).clone()
    }
}

/// The planners' side of a team kind: every side of it (module docs). Implemented for
/// every type that implements the six traits.
pub trait TeamKind: Team + Scheduling + Estimation + PlanWire + StandIns + Commands {}

impl<K: Team + Scheduling + Estimation + PlanWire + StandIns + Commands> TeamKind for K {}

/// Every trait of a team kind, for implementations and callers of concrete kinds.
pub mod prelude {
    pub use super::{Commands, Estimation, PlanWire, Scheduling, StandIns, Team, TeamKind};
    pub use super::{Subproblem, TrueTeam};
}

/// Step 5 of Algorithm 4.1 for one subsystem: solve its subproblem once, with the
/// others' plans as data, falling back on the candidate.
pub trait Subproblem<K: Team> {
    /// Solves the subproblem once at state `x` with the others' plans `others`, falling back
    /// on the candidate from `previous` (no candidate when `None`).
    fn solve(
        &mut self,
        kind: &K,
        x: &DVector<f64>,
        others: &Others<'_, K::Shared>,
        previous: Option<&Held<K::Plan>>,
    ) -> Result<Solved<K::Plan>>;
}

/// A measurement as the plant publishes it.
#[derive(Debug, Clone, PartialEq)]
pub struct Measurement {
    /// Subsystem p's measured state (with measurement noise where the kind has any).
    pub z: DVector<f64>,
    /// The control in force when it was taken (the one applied over the interval just
    /// settled).
    pub u_in_force: DVector<f64>,
    /// The interval's control did not act all of it (late or missed): the interval's
    /// prediction error is not the model's.
    pub irregular: bool,
}

/// A refereed step of the true team `T`, with the kind's own facts.
pub type StepReport<T> = Refereed<<<T as TrueTeam>::Report as KindReport>::Step>;
/// The totals of the true team `T` at the end of a run, with the kind's own.
pub type SummaryOf<T> = TrueSummary<<<T as TrueTeam>::Report as KindReport>::Summary>;

/// The plant's side of a team kind (module docs).
pub trait TrueTeam: Clone + Send + Sync {
    /// What the kind's referee reports besides every kind's facts.
    type Report: KindReport;
    /// Number of subsystems P.
    fn size(&self) -> usize;
    /// When each subsystem is measured and commanded within a step.
    fn timing(&self) -> Timing;
    /// `Err(reason)` when commands cannot act part-way through a step (the realtime
    /// clock needs a continuous-time model).
    fn supports_late_commands(&self) -> std::result::Result<(), String>;
    /// Begins step k (after every interval of step k − 1 is settled): applies the
    /// scenario's changes and draws the step's random numbers from `rng`, in the order
    /// the in-process simulation draws them. Returns the subsystems that get a command
    /// this step; empty when the mission is over.
    fn begin_step(&mut self, k: usize, rng: &mut rand_chacha::ChaCha8Rng) -> Result<Vec<usize>>;
    /// Subsystem p's measurement of step k.
    fn measure(&mut self, k: usize, p: usize) -> Result<Measurement>;
    /// False when p, scheduled at step k by [`TrueTeam::begin_step`], turned out to have
    /// left before it (its last command came after the step began: with delays the
    /// step begins before every interval of the one before is settled).
    fn expects_command(&self, _k: usize, _p: usize) -> bool {
        true
    }
    /// Settles p's interval of step k: the command `u` acts from `late` (model time
    /// after its application instant; 0 on time), the previous one holding until then;
    /// `None`: no command came (the previous one holds). `leaves`: the command said it
    /// is p's last ([`Scheduling::leaves`]).
    fn settle(
        &mut self,
        k: usize,
        p: usize,
        u: Option<&DVector<f64>>,
        late: f64,
        leaves: bool,
    ) -> Result<()>;
    /// The referee of step k, once every interval of it is settled.
    fn referee(&mut self, k: usize) -> Result<StepReport<Self>>;
    /// Draws the disturbances of the steps begun from now on from `scale · W` (1: the
    /// design's W). Above 1 a draw may leave W: Theorem 4.1's assumption broken on
    /// purpose, a fault the simulator injects. Whatever the scale, every draw is checked
    /// against W and counted in [`TrueSummary::disturbances_outside_w`]
    /// ([`disturbance::TrueDisturbance`] does both).
    fn scale_disturbance(&mut self, scale: f64);
    /// Totals at the end (`steps` run).
    fn summary(&mut self, steps: usize) -> SummaryOf<Self>;
}

/// FNV-1a over the bit patterns of a run's true states and commands, step by step:
/// equal for runs equal bit for bit (`summary.json`'s `state_digest`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StateDigest(u64);

impl Default for StateDigest {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl StateDigest {
    /// Folds the bit patterns of `values` into the digest (FNV-1a, little-endian bytes).
    pub fn add(&mut self, values: &[f64]) {
        for v in values {
            self.add_bytes(&v.to_bits().to_le_bytes());
        }
    }
    /// Folds raw bytes into the digest (FNV-1a).
    pub fn add_bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    /// The digest as a number.
    pub fn value(&self) -> u64 {
        self.0
    }
    /// Adds one refereed step: every state, then every control.
    pub fn add_step<R>(&mut self, r: &Refereed<R>) {
        for s in &r.states {
            self.add(s);
        }
        for u in &r.controls {
            self.add(u);
        }
    }
    /// The digest as 16 hex digits.
    pub fn hex(&self) -> String {
        format!("{:016x}", self.0)
    }
}
