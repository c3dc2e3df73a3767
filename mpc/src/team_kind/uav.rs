//! UAV teams (Sections 4.6–4.7): minimum-time flights with collision avoidance, one
//! MILP subproblem per UAV ([`crate::uav_team`]). The planners' side is [`UavTeam`],
//! the plant's [`TrueUavs`]. UAVs in their goal boxes leave the airspace: they are not
//! scheduled and get no command.

use super::disturbance::TrueDisturbance;
use super::prelude::*;
use super::uav_report::{UavReport, UavStep, UavSummary, UavTotals};
use super::{
    Capacity, Changes, Held, InitialPlans, Measurement, Others, PlanRecord, PlanView, Refereed,
    SolveDetail, Solved, Subproblem, Timing, TrueSummary, TrueTeam,
};
use crate::error::{MpcError, Result};
use crate::milp::MilpSettings;
use crate::sets::SampleMode;
use crate::uav_team::{
    continuation, initial_plans, limits_violated, path_at, separation_check, solve_subproblem,
    stand_in, GoalChange, SeparationCheck, UavTeamDesign,
};
use crate::variable_horizon::VhPlan;
use nalgebra::DVector;
use rand_chacha::ChaCha8Rng;

/// Share of an agent's deadline its MILP may use; the rest covers building the MILP,
/// HiGHS's overshoot of its time limit, the messages and scheduling jitter. At 0.8, a
/// realtime `uav-team-delays.toml` run on 2 idle cores once sent a command 178 ms after
/// its measurement against a 170 ms allowance (the MILP stopped at 149 ms for a 136 ms
/// limit, and 29 ms more went to the rest).
pub const BUDGET_SHARE: f64 = 0.6;

/// The planners' side of a UAV team.
#[derive(Clone)]
pub struct UavTeam {
    design: UavTeamDesign,
    goal_changes: Vec<GoalChange>,
    /// The initial solve's settings (first feasible, no online limit) and the
    /// subproblems'.
    first: MilpSettings,
    settings: MilpSettings,
    base_limit: f64,
    synced: Option<usize>,
    arrived_at: Vec<Option<usize>>,
    /// With delays: the step from which a UAV whose plan arrived has left.
    left_from: Vec<Option<usize>>,
    /// Section 6.3: the vehicles are rovers, commanded in speed and turn rate.
    steering: Option<crate::rovers::TeamSteering>,
}

impl UavTeam {
    /// The planners' side of `design` with the scenario's goal changes; `first` is used for
    /// the initial centralized solve, `settings` for the subproblems (its time limit caps
    /// [`Team::set_deadline`]).
    pub fn new(
        design: UavTeamDesign,
        goal_changes: Vec<GoalChange>,
        first: MilpSettings,
        settings: MilpSettings,
    ) -> Self {
        let np = design.spec.starts.len();
        Self {
            design,
            goal_changes,
            first,
            base_limit: settings.time_limit,
            settings,
            synced: None,
            arrived_at: vec![None; np],
            left_from: vec![None; np],
            steering: None,
        }
    }
    /// The same team flown by rovers (Section 6.3): each command converted to a speed and
    /// a turn rate, each estimate driven over the delay as a unicycle.
    pub fn with_steering(mut self, steering: crate::rovers::TeamSteering) -> Self {
        self.steering = Some(steering);
        self
    }
    /// The team design (vehicles, tightened sets, goals as changed so far).
    pub fn design(&self) -> &UavTeamDesign {
        &self.design
    }
}

/// The largest message a UAV team needs: states (r, v), inputs, no shared rows (the
/// others read positions from the states).
pub fn capacity(spec: &crate::uav_team::UavTeamSpec) -> Capacity {
    Capacity {
        subsystems: spec.starts.len(),
        horizon: spec.horizon,
        nx: 4,
        nu: 2,
        rows: 0,
    }
}

/// A UAV's subproblem: the MILP is built per solve from the others' plans, so nothing
/// is kept between steps.
pub struct UavPlanner {
    p: usize,
}

impl Subproblem<UavTeam> for UavPlanner {
    fn solve(
        &mut self,
        kind: &UavTeam,
        x: &DVector<f64>,
        others: &Others<'_, VhPlan>,
        previous: Option<&Held<VhPlan>>,
    ) -> Result<Solved<VhPlan>> {
        let (before, after) = (others.before_indexed(), others.after_indexed());
        let prev = previous.map(|h| (&h.plan, &h.from));
        let solved = solve_subproblem(
            &kind.design,
            self.p,
            x,
            &before,
            &after,
            prev,
            &kind.settings,
        );
        Ok(match solved {
            Ok(s) => {
                let plan = s.plans.into_iter().next();
                Solved {
                    detail: SolveDetail {
                        solver: if s.fallback { "time limit" } else { "optimal" }.into(),
                        binaries: Some(s.binaries),
                        arrival: plan.as_ref().map(|p| p.arrival),
                        reason: None,
                    },
                    plan,
                    fallback: s.fallback,
                    solve_time: std::time::Duration::from_secs_f64(s.solve_time.max(0.0)),
                }
            }
            Err(e) => Solved {
                plan: None,
                fallback: false,
                solve_time: std::time::Duration::ZERO,
                detail: SolveDetail {
                    solver: "infeasible".into(),
                    reason: Some(e.to_string()),
                    ..SolveDetail::default()
                },
            },
        })
    }
}

impl Team for UavTeam {
    type Plan = VhPlan;

    type Shared = VhPlan;

    type Planner = UavPlanner;

    fn name(&self) -> &'static str {
        if self.steering.is_some() {
            "rover-team"
        } else {
            "uav-team"
        }
    }

    fn size(&self) -> usize {
        self.design.spec.starts.len()
    }

    fn dims(&self, _p: usize) -> (usize, usize) {
        (4, 2)
    }

    fn capacity(&self) -> Capacity {
        capacity(&self.design.spec)
    }

    fn timing(&self) -> Timing {
        timing_of(&self.design)
    }

    fn set_deadline(&mut self, deadline_s: f64) {
        self.settings.time_limit = self.base_limit.min(BUDGET_SHARE * deadline_s);
    }

    fn initial_plans(
        &self,
        order: &[usize],
        states: &[DVector<f64>],
    ) -> Result<InitialPlans<VhPlan>> {
        let s = initial_plans(&self.design, order, states, &self.first).map_err(|e| {
            MpcError::Design(format!(
                "no feasible initial solution of the centralized problem: {e}"
            ))
        })?;
        let detail = SolveDetail {
            solver: "optimal".into(),
            binaries: Some(s.binaries),
            ..SolveDetail::default()
        };
        Ok(InitialPlans {
            plans: order.iter().copied().zip(s.plans).collect(),
            detail,
        })
    }

    fn planner(&self, p: usize) -> Result<UavPlanner> {
        Ok(UavPlanner { p })
    }

    fn share(&self, _p: usize, plan: &VhPlan) -> VhPlan {
        plan.clone()
    }

    fn first_input<'a>(&self, plan: &'a VhPlan) -> &'a DVector<f64> {
        &plan.u[0]
    }
}

impl Scheduling for UavTeam {
    fn sync_to(&mut self, k: usize) -> Result<Changes> {
        let from = self.synced.map_or(0, |s| s + 1);
        let mut changes = Changes::default();
        for s in from..=k {
            for p in self.design.apply_goal_changes(s, &self.goal_changes)? {
                if !changes.moved.contains(&p) {
                    changes.moved.push(p);
                }
            }
        }
        self.synced = Some(self.synced.map_or(k, |s| s.max(k)));
        Ok(changes)
    }

    fn schedule(&mut self, k: usize, states: Option<&[DVector<f64>]>) -> Result<Vec<usize>> {
        if self.design.delays.is_some() {
            // with delays a UAV leaves when its plan arrives ([`crate::uav_team::delays`])
            return Ok((0..self.size())
                .filter(|&p| self.left_from[p].is_none_or(|s| k < s))
                .collect());
        }
        let xs = states.ok_or_else(|| {
            MpcError::Design("UAV teams schedule from every UAV's measurement".into())
        })?;
        Ok(self.design.still_flying(k, xs, &mut self.arrived_at))
    }

    fn schedule_needs_states(&self) -> bool {
        self.design.delays.is_none()
    }

    fn adopts_plans(&self) -> bool {
        true
    }

    fn adopted(&mut self, k: usize, p: usize, plan: &VhPlan) {
        if self.leaves(plan) {
            self.left_from[p] = Some(k + 1);
        }
    }

    fn leaves(&self, plan: &VhPlan) -> bool {
        self.design.delays.is_some() && plan.arrival == 0
    }
}

impl Estimation for UavTeam {
    fn estimate(&self, p: usize, z: &DVector<f64>, u: &DVector<f64>) -> DVector<f64> {
        match &self.steering {
            Some(s) => DVector::from_row_slice(&s.estimate(p, z.as_slice(), u.as_slice())),
            None => self.design.estimate(p, z, u),
        }
    }

    fn predict(&self, p: usize, x: &DVector<f64>, u: &DVector<f64>) -> Option<DVector<f64>> {
        self.design.delays.as_ref()?;
        let sys = &self.design.vehicles[p].spec.system;
        let u = match &self.steering {
            Some(s) => DVector::from_row_slice(&s.acceleration(x.as_slice(), u.as_slice())),
            None => u.clone(),
        };
        Some(&sys.a * x + &sys.b * u)
    }
}

impl PlanWire for UavTeam {
    fn encode(&self, _p: usize, plan: &VhPlan, from: &DVector<f64>) -> PlanRecord {
        PlanRecord {
            nx: plan.x.first().map_or(4, |v| v.len()),
            nu: plan.u.first().map_or(2, |v| v.len()),
            from: from.as_slice().to_vec(),
            x: plan.x.iter().flat_map(|v| v.iter().copied()).collect(),
            u: plan.u.iter().flat_map(|v| v.iter().copied()).collect(),
            rows: Vec::new(),
            shared: Vec::new(),
            arrival: plan.arrival,
            cost: plan.cost,
        }
    }

    fn decode(&self, p: usize, v: &PlanView<'_>) -> Result<VhPlan> {
        // a plan has N + 1 inputs, N + 2 states and arrives within the horizon
        let n = self.design.spec.horizon;
        if v.nx != 4
            || v.nu != 2
            || v.u.len() != (n + 1) * 2
            || v.x.len() != (n + 2) * 4
            || v.from.len() != 4
            || v.arrival > n
        {
            return Err(MpcError::Design(format!(
                "plan of UAV {p}: expected nx 4, nu 2, {} inputs, {} states and an arrival ≤ {n}; \
                 got nx {}, nu {}, {} input and {} state values, arrival {}",
                n + 1,
                n + 2,
                v.nx,
                v.nu,
                v.u.len(),
                v.x.len(),
                v.arrival
            )));
        }
        // no face choices travel: UAV teams have no obstacles, and candidates recompute
        // the separation faces
        Ok(VhPlan {
            arrival: v.arrival,
            u: v.inputs(),
            x: v.states(),
            faces: Vec::new(),
            cost: v.cost,
        })
    }

    fn decode_shared(&self, q: usize, v: &PlanView<'_>) -> Result<VhPlan> {
        self.decode(q, v)
    }
}

impl StandIns for UavTeam {
    fn stand_in(
        &self,
        p: usize,
        x: &DVector<f64>,
        others: &Others<'_, VhPlan>,
        previous: Option<&Held<VhPlan>>,
    ) -> Result<Option<VhPlan>> {
        let Some(h) = previous else {
            return Ok(None);
        };
        stand_in(
            &self.design,
            p,
            x,
            &others.before_indexed(),
            &others.after_indexed(),
            (&h.plan, &h.from),
        )
    }

    fn continuation(
        &self,
        p: usize,
        x: &DVector<f64>,
        previous: &Held<VhPlan>,
    ) -> Result<Option<VhPlan>> {
        continuation(&self.design, p, x, (&previous.plan, &previous.from))
    }
}

impl Commands for UavTeam {
    fn command(&self, k: usize, p: usize, held: &Held<VhPlan>) -> DVector<f64> {
        let u0 = self.first_input(&held.plan);
        match &self.steering {
            Some(s) => {
                DVector::from_row_slice(&s.command(k, p, held.from.as_slice(), u0.as_slice()))
            }
            None => u0.clone(),
        }
    }
}

/// The kind's timing: every UAV at `kT`, or (with delays) each at its own offsets,
/// measured in index order.
pub fn timing_of(design: &UavTeamDesign) -> Timing {
    let np = design.spec.starts.len();
    match &design.delays {
        Some(d) => Timing {
            period: d.period,
            measure: d.timing.measure.clone(),
            apply: d.timing.apply.clone(),
            order: (0..np).collect(),
            staggered: true,
        },
        None => Timing::simultaneous(design.spec.vehicle.dt, np),
    }
}

/// The true UAVs: point masses pushed by a seeded bounded force held over each control
/// interval, and the referee of the speed and force polygons and of the separation `L`
/// between every pair still flying, at the samples and along the exact paths.
#[derive(Clone)]
pub struct TrueUavs {
    design: UavTeamDesign,
    goal_changes: Vec<GoalChange>,
    force: TrueDisturbance,
    xs: Vec<DVector<f64>>,
    u_prev: Vec<DVector<f64>>,
    arrived_at: Vec<Option<usize>>,
    irregular: Vec<bool>,
    /// The steps begun and not yet refereed (at most two: a step is refereed after the
    /// next one began).
    records: Vec<StepRecord>,
    totals: UavTotals,
}

/// One step of the true UAVs: who flies, the forces drawn, the states it started from,
/// the commands, and each UAV's true accelerations as `(duration, acceleration)` pieces.
#[derive(Clone)]
struct StepRecord {
    k: usize,
    flying: Vec<usize>,
    forces: Vec<DVector<f64>>,
    start: Vec<DVector<f64>>,
    controls: Vec<Option<DVector<f64>>>,
    pieces: Vec<Vec<(f64, [f64; 2])>>,
    limits: usize,
}

impl TrueUavs {
    /// The true UAVs at their start states, with forces drawn by `mode` from the design's
    /// disturbance set.
    pub fn new(
        design: UavTeamDesign,
        goal_changes: Vec<GoalChange>,
        mode: SampleMode,
    ) -> Result<Self> {
        let np = design.spec.starts.len();
        let force = TrueDisturbance::new(&design.disturbance_set(), mode)?;
        let xs = design.spec.starts.clone();
        Ok(Self {
            goal_changes,
            force,
            xs,
            u_prev: vec![DVector::zeros(2); np],
            arrived_at: vec![None; np],
            irregular: vec![false; np],
            records: Vec::new(),
            totals: UavTotals::default(),
            design,
        })
    }

    /// The separation along piecewise-constant accelerations (a command that came
    /// late): the exact path at 21 instants of the step, as [`separation_check`].
    fn separation_piecewise(&self, rec: &StepRecord) -> SeparationCheck {
        let spec = &self.design.spec;
        SeparationCheck::over(&rec.flying, spec.separation, spec.vehicle.dt, |i, tau| {
            let x = path_at(&rec.start[i], &rec.pieces[i], tau);
            [x[0], x[1]]
        })
    }
}

impl TrueUavs {
    fn record(&self, k: usize) -> Result<usize> {
        self.records
            .iter()
            .position(|r| r.k == k)
            .ok_or(MpcError::StepNotBegun {
                vehicle: Some("UAV"),
                step: k,
            })
    }
}

impl TrueTeam for TrueUavs {
    type Report = UavReport;
    fn size(&self) -> usize {
        self.xs.len()
    }
    fn timing(&self) -> Timing {
        Timing::simultaneous(self.design.spec.vehicle.dt, self.size())
    }
    fn supports_late_commands(&self) -> std::result::Result<(), String> {
        Ok(()) // the double integrator's path is exact for piecewise-constant forces
    }

    fn begin_step(&mut self, k: usize, rng: &mut ChaCha8Rng) -> Result<Vec<usize>> {
        // the referee's own view of who is flying (the coordinator decides the same
        // from the same measurements and goal changes)
        self.design.apply_goal_changes(k, &self.goal_changes)?;
        let flying = self.design.still_flying(k, &self.xs, &mut self.arrived_at);
        if flying.is_empty() {
            return Ok(Vec::new());
        }
        let np = self.size();
        // one draw per UAV, in index order, flying or not (as the in-process simulation)
        let forces = (0..np).map(|_| self.force.draw(k, rng)).collect();
        self.records.retain(|r| r.k + 1 >= k);
        self.records.push(StepRecord {
            k,
            flying: flying.clone(),
            forces,
            start: self.xs.clone(),
            controls: vec![None; np],
            pieces: vec![Vec::new(); np],
            limits: 0,
        });
        Ok(flying)
    }

    fn measure(&mut self, _k: usize, p: usize) -> Result<Measurement> {
        Ok(Measurement {
            z: self.xs[p].clone(),
            u_in_force: self.u_prev[p].clone(),
            irregular: self.irregular[p],
        })
    }

    fn settle(
        &mut self,
        k: usize,
        p: usize,
        u: Option<&DVector<f64>>,
        late: f64,
        _leaves: bool,
    ) -> Result<()> {
        let i = self.record(k)?;
        if !self.records[i].flying.contains(&p) {
            return Ok(()); // arrived: holds still, no command
        }
        if let Some(u) = u.filter(|u| u.len() != 2) {
            return Err(crate::error::dim_err(
                format!("command of UAV {p}"),
                2,
                u.len(),
            ));
        }
        self.irregular[p] = u.is_none() || late > 0.0;
        let u = u.cloned().unwrap_or_else(|| self.u_prev[p].clone());
        let limits = usize::from(limits_violated(&self.design, &self.xs[p], &u)?);
        let dt = self.design.spec.vehicle.dt;
        let sys = &self.design.vehicles[0].spec.system;
        let r = &mut self.records[i];
        r.limits += limits;
        let f = &r.forces[p];
        let acc = |u: &DVector<f64>| [u[0] + f[0], u[1] + f[1]];
        if late == 0.0 {
            // x⁺ = A x + B (u + f̃), as `uav_team::advance`
            self.xs[p] = &sys.a * &self.xs[p] + &sys.b * (&u + f);
            r.pieces[p] = vec![(dt, acc(&u))];
        } else {
            let late = late.clamp(0.0, dt);
            r.pieces[p] = vec![(late, acc(&self.u_prev[p])), (dt - late, acc(&u))];
            self.xs[p] = DVector::from_row_slice(&path_at(&self.xs[p], &r.pieces[p], dt));
        }
        r.controls[p] = Some(u.clone());
        self.u_prev[p] = u;
        Ok(())
    }

    fn referee(&mut self, k: usize) -> Result<Refereed<UavStep>> {
        let i = self.record(k)?;
        let r = &self.records[i];
        let single = r.flying.iter().all(|&p| r.pieces[p].len() <= 1);
        let sep = if single {
            let acc: Vec<DVector<f64>> = r
                .pieces
                .iter()
                .map(|v| {
                    v.first()
                        .map_or_else(|| DVector::zeros(2), |(_, a)| DVector::from_row_slice(a))
                })
                .collect();
            separation_check(&self.design, &r.start, &acc, &r.flying)
        } else {
            self.separation_piecewise(r)
        };
        let limits = r.limits;
        let out = Refereed {
            // ≤ 0: every pair at least L apart along the whole step
            margin: if sep.continuous.is_finite() {
                self.design.spec.separation - sep.continuous
            } else {
                f64::NEG_INFINITY
            },
            violated: sep.violations > 0 || limits > 0,
            states: r.start.iter().map(|x| x.as_slice().to_vec()).collect(),
            controls: r
                .controls
                .iter()
                .map(|u| {
                    u.as_ref()
                        .map_or_else(|| vec![0.0, 0.0], |u| u.as_slice().to_vec())
                })
                .collect(),
            kind: UavStep {
                flying: r.flying.clone(),
                min_sample_separation: sep.at_sample,
                min_continuous_separation: sep.continuous,
            },
        };
        self.totals.add(k, &sep, limits);
        Ok(out)
    }

    fn scale_disturbance(&mut self, scale: f64) {
        self.force.set_scale(scale);
    }

    fn summary(&mut self, steps: usize) -> TrueSummary<UavSummary> {
        // a UAV that arrives with the last step counts at that step
        let _ = self
            .design
            .still_flying(steps, &self.xs, &mut self.arrived_at);
        self.totals
            .summary(&self.design, &self.arrived_at, &self.xs, None, &self.force)
    }
}
