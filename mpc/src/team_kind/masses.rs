//! Teams of linear subsystems coupled through their summed outputs (Sections 4.2–4.5),
//! with QP subproblems, and the same teams with delays (Section 4.8, Algorithm 4.2).
//! The planners' side is [`MassTeam`], the plant's [`TrueMasses`]. The name is the
//! thesis's example (point masses); any `TeamSpec` is served.

use super::disturbance::{outside_of, TrueDisturbance};
use super::prelude::*;
use super::{
    Capacity, Changes, Held, InitialPlans, Measurement, NothingMore, Others, PlanRecord, PlanView,
    Refereed, SolveDetail, Solved, Subproblem, Timing, TrueSummary, TrueTeam,
};
use crate::communication::Exchange;
use crate::dmpc::delays::DelayedTeam;
use crate::dmpc::{
    candidate_plan, initial_plans, offsets_into, referee, LocalPlanner, SharedPlan, TeamDesign,
    TeamSpec,
};
use crate::error::{MpcError, Result};
use crate::problem::{MpcProblem, Plan};
use crate::sets::{SampleMode, SetSampler};
use crate::solver::SolverSettings;
use crate::system::{propagate_piecewise, ContinuousModel};
use nalgebra::DVector;
use rand_chacha::ChaCha8Rng;
use std::sync::{Arc, OnceLock};

/// Algorithm 4.2's team and whether the planners compensate the delay ((4.14)) or
/// ignore it (the baseline).
#[derive(Debug, Clone)]
pub struct Delays {
    /// The modified team of Algorithm 4.2: timing, delay models and the plant's models.
    pub team: DelayedTeam,
    /// True: the planners propagate their measurements over the delay (4.14); false: the
    /// delay-ignoring baseline.
    pub compensate: bool,
}

/// The planners' side of a QP team.
#[derive(Clone)]
pub struct MassTeam {
    design: TeamDesign,
    exchange: Exchange,
    /// `(step, order)`, ascending: planning-order changes (Remark 4.3).
    reorder: Vec<(usize, Vec<usize>)>,
    settings: SolverSettings,
    delays: Option<Delays>,
    synced: Option<usize>,
    /// Each subsystem's P_p for the current order, built on first use and shared by
    /// every clone of this team (the simulator's processes): building one is the
    /// redundancy LPs, tens of ms; setting a solver up over it is not.
    problems: Arc<Vec<OnceLock<MpcProblem>>>,
}

static EMPTY: SharedPlan = SharedPlan {
    rows: Vec::new(),
    values: Vec::new(),
};

impl MassTeam {
    /// `spec` is the design specification (with delays: Algorithm 4.2's, or the
    /// baseline's); `order` the planning order at the start.
    pub fn new(
        spec: &TeamSpec,
        order: &[usize],
        reorder: Vec<(usize, Vec<usize>)>,
        delays: Option<Delays>,
        settings: SolverSettings,
    ) -> Result<Self> {
        Self::from_design(TeamDesign::new(spec, order)?, reorder, delays, settings)
    }

    /// The kind of a team already designed. A reorder takes effect between steps
    /// (Remark 4.3): one at step 0, where the initial centralized solve has no order,
    /// or one that is not a permutation of the subsystems is refused.
    pub fn from_design(
        design: TeamDesign,
        reorder: Vec<(usize, Vec<usize>)>,
        delays: Option<Delays>,
        settings: SolverSettings,
    ) -> Result<Self> {
        if reorder.iter().any(|(at, _)| *at == 0) {
            return Err(crate::MpcError::InvalidInput(
                crate::error::InputError::ReorderAtStart,
            ));
        }
        for (_, order) in &reorder {
            crate::dmpc::check_order(order, design.num_subsystems())?;
        }
        let exchange = design.exchange()?;
        Ok(Self {
            problems: fresh_problems(design.num_subsystems()),
            design,
            exchange,
            reorder,
            settings,
            delays,
            synced: None,
        })
    }

    /// The team design for the current planning order.
    pub fn design(&self) -> &TeamDesign {
        &self.design
    }

    fn offsets(
        &self,
        p: usize,
        others: &Others<'_, SharedPlan>,
        out: &mut [DVector<f64>],
    ) -> Result<()> {
        let np = self.size();
        let mut refs = Vec::with_capacity(np);
        for q in 0..np {
            match others.plans.get(q).copied().flatten() {
                Some(s) => refs.push(s),
                None if q == p => refs.push(&EMPTY),
                None => {
                    return Err(MpcError::PlanMissing {
                        subsystem: p,
                        missing: q,
                    })
                }
            }
        }
        let planned: Vec<bool> = (0..np).map(|q| others.planned(q)).collect();
        offsets_into(p, &refs, &planned, out);
        Ok(())
    }

    fn zero_offsets(&self) -> Vec<DVector<f64>> {
        let ny = self.design.spec.constraints.polytope.dim();
        vec![DVector::zeros(ny); self.design.spec.horizon + 1]
    }
}

fn fresh_problems(np: usize) -> Arc<Vec<OnceLock<MpcProblem>>> {
    Arc::new((0..np).map(|_| OnceLock::new()).collect())
}

/// The largest message a team needs, from its output maps alone (the exchanged rows
/// of Remark 4.2): cheap enough for the launcher to check before any process starts.
pub fn capacity(spec: &TeamSpec) -> Result<Capacity> {
    let maps: Vec<_> = spec
        .subsystems
        .iter()
        .map(|s| (&s.system.c, &s.system.d))
        .collect();
    let exchange = crate::communication::communication_pattern(&maps)?.exchange(&spec.constraints);
    Ok(capacity_with(spec, &exchange))
}

fn capacity_with(spec: &TeamSpec, exchange: &Exchange) -> Capacity {
    let subs = &spec.subsystems;
    Capacity {
        subsystems: subs.len(),
        horizon: spec.horizon,
        nx: subs.iter().map(|s| s.system.nx()).max().unwrap_or(0),
        nu: subs.iter().map(|s| s.system.nu()).max().unwrap_or(0),
        rows: exchange.publish.iter().map(Vec::len).max().unwrap_or(0),
    }
}

/// Subsystem p's QP subproblem (4.11) and its solver.
pub struct MassPlanner {
    p: usize,
    local: LocalPlanner,
    offsets: Vec<DVector<f64>>,
}

impl Subproblem<MassTeam> for MassPlanner {
    fn solve(
        &mut self,
        kind: &MassTeam,
        x: &DVector<f64>,
        others: &Others<'_, SharedPlan>,
        previous: Option<&Held<Plan>>,
    ) -> Result<Solved<Plan>> {
        let p = self.p;
        let previous = previous.ok_or(MpcError::NoPreviousPlan(p))?;
        kind.offsets(p, others, &mut self.offsets)?;
        let out = self.local.solve(x, &self.offsets, &previous.plan)?;
        Ok(Solved {
            fallback: out.step.fallback,
            solve_time: out.step.solve_time,
            detail: SolveDetail {
                solver: format!("{:?}", out.step.status),
                reason: out
                    .plan
                    .is_none()
                    .then(|| "neither the subproblem nor the candidate is feasible".into()),
                ..SolveDetail::default()
            },
            plan: out.plan,
        })
    }
}

impl Team for MassTeam {
    type Plan = Plan;

    type Shared = SharedPlan;

    type Planner = MassPlanner;

    fn name(&self) -> &'static str {
        if self.delays.is_some() {
            "masses-timed"
        } else {
            "masses"
        }
    }

    fn size(&self) -> usize {
        self.design.num_subsystems()
    }

    fn dims(&self, p: usize) -> (usize, usize) {
        let s = &self.design.spec.subsystems[p].system;
        (s.nx(), s.nu())
    }

    fn capacity(&self) -> Capacity {
        capacity_with(&self.design.spec, &self.exchange)
    }

    fn timing(&self) -> Timing {
        match &self.delays {
            Some(d) => Timing {
                period: d.team.timing.period,
                measure: d.team.timing.measure.clone(),
                apply: d.team.timing.apply.clone(),
                order: d.team.order.clone(),
                staggered: true,
            },
            None => Timing::simultaneous(1.0, self.size()),
        }
    }

    fn initial_plans(
        &self,
        _order: &[usize],
        states: &[DVector<f64>],
    ) -> Result<InitialPlans<Plan>> {
        let plans = initial_plans(&self.design, states, self.settings)?;
        Ok(InitialPlans {
            plans: plans.into_iter().enumerate().collect(),
            detail: SolveDetail::default(),
        })
    }

    fn planner(&self, p: usize) -> Result<MassPlanner> {
        let design = self.design.subproblem(p).clone();
        let cost = self.design.spec.subsystems[p].cost.clone();
        let slot = &self.problems[p];
        let problem = match slot.get() {
            Some(built) => built.clone(),
            None => {
                let built = LocalPlanner::problem(&design, &cost)?;
                let _ = slot.set(built.clone());
                built
            }
        };
        let publish = self.exchange.publish[p].clone();
        let local = LocalPlanner::with_problem(design, cost, problem, publish, self.settings)?;
        crate::dmpc::local::check_exchange(
            p,
            &local.received_rows(),
            &self.design.communication()?.relevant,
            &self.exchange.publish,
        )?;
        Ok(MassPlanner {
            p,
            local,
            offsets: self.zero_offsets(),
        })
    }

    fn share(&self, p: usize, plan: &Plan) -> SharedPlan {
        SharedPlan::from_plan(self.design.subproblem(p), plan, &self.exchange.publish[p])
    }

    fn first_input<'a>(&self, plan: &'a Plan) -> &'a DVector<f64> {
        &plan.u[0]
    }
}

impl Scheduling for MassTeam {
    fn sync_to(&mut self, k: usize) -> Result<Changes> {
        let from = self.synced.map_or(0, |s| s + 1);
        self.synced = Some(self.synced.map_or(k, |s| s.max(k)));
        let due = self
            .reorder
            .iter()
            .rfind(|(at, _)| *at > 0 && *at >= from && *at <= k)
            .map(|(_, o)| o.clone());
        let mut changes = Changes::default();
        if let Some(order) = due {
            if order != self.design.order {
                self.design = TeamDesign::new(&self.design.spec, &order)?;
                self.exchange = self.design.exchange()?;
                self.problems = fresh_problems(self.design.num_subsystems());
                changes.reordered = true;
            }
        }
        Ok(changes)
    }

    fn schedule(&mut self, _k: usize, _states: Option<&[DVector<f64>]>) -> Result<Vec<usize>> {
        Ok(self.design.order.clone())
    }
}

impl Estimation for MassTeam {
    fn estimate(&self, p: usize, z: &DVector<f64>, u: &DVector<f64>) -> DVector<f64> {
        match &self.delays {
            Some(d) => d.team.estimate(p, z, u, d.compensate),
            None => z.clone(),
        }
    }

    fn predict(&self, p: usize, x: &DVector<f64>, u: &DVector<f64>) -> Option<DVector<f64>> {
        self.delays.as_ref().map(|d| {
            let m = &d.team.models[p];
            &m.a * x + &m.b * u
        })
    }
}

impl PlanWire for MassTeam {
    fn encode(&self, p: usize, plan: &Plan, from: &DVector<f64>) -> PlanRecord {
        let shared = self.share(p, plan);
        PlanRecord {
            nx: from.len(),
            nu: plan.u[0].len(),
            from: from.as_slice().to_vec(),
            x: plan.x.iter().flat_map(|v| v.iter().copied()).collect(),
            u: plan.u.iter().flat_map(|v| v.iter().copied()).collect(),
            rows: shared.rows.iter().map(|&r| r as u32).collect(),
            shared: shared.values,
            arrival: 0,
            cost: plan.cost,
        }
    }

    fn decode(&self, p: usize, v: &PlanView<'_>) -> Result<Plan> {
        let design = self.design.subproblem(p);
        let (nx, nu) = (design.system.nx(), design.system.nu());
        if v.nx != nx || v.nu != nu || v.from.len() != nx || v.u.len() != (design.horizon + 1) * nu
        {
            return Err(MpcError::Design(format!(
                "plan of subsystem {p}: expected nx {nx}, nu {nu}, {} inputs; got nx {}, nu {}, {} values",
                design.horizon + 1,
                v.nx,
                v.nu,
                v.u.len()
            )));
        }
        Ok(Plan::from_inputs(
            design,
            &self.design.spec.subsystems[p].cost,
            &DVector::from_column_slice(v.from),
            v.inputs(),
        ))
    }

    fn decode_shared(&self, q: usize, v: &PlanView<'_>) -> Result<SharedPlan> {
        // rows of the team's outputs, and y on them for j = 0..=N plus the κ extension
        let ny = self.design.spec.constraints.polytope.dim();
        let steps = self.design.spec.horizon + 2;
        let rows_ok = v
            .rows
            .iter()
            .all(|&r| r >= 0.0 && r.fract() == 0.0 && (r as usize) < ny);
        if !rows_ok || v.shared.len() != steps * v.rows.len() {
            return Err(MpcError::Design(format!(
                "shared plan of subsystem {q}: {} rows (each below {ny}) with {steps} values each \
                 expected, got rows {:?} and {} values",
                v.rows.len(),
                v.rows,
                v.shared.len()
            )));
        }
        Ok(SharedPlan {
            rows: v.rows.iter().map(|&r| r as usize).collect(),
            values: v.shared.to_vec(),
        })
    }
}

impl StandIns for MassTeam {
    fn stand_in(
        &self,
        p: usize,
        x: &DVector<f64>,
        others: &Others<'_, SharedPlan>,
        previous: Option<&Held<Plan>>,
    ) -> Result<Option<Plan>> {
        let Some(previous) = previous else {
            return Ok(None);
        };
        let mut offsets = self.zero_offsets();
        self.offsets(p, others, &mut offsets)?;
        Ok(candidate_plan(
            self.design.subproblem(p),
            &self.design.spec.subsystems[p].cost,
            &previous.plan,
            x,
            Some(&offsets),
        ))
    }

    fn continuation(
        &self,
        p: usize,
        x: &DVector<f64>,
        previous: &Held<Plan>,
    ) -> Result<Option<Plan>> {
        Ok(candidate_plan(
            self.design.subproblem(p),
            &self.design.spec.subsystems[p].cost,
            &previous.plan,
            x,
            None,
        ))
    }
}

impl Commands for MassTeam {}

/// One step's random numbers: the disturbances (with delays: the forces held over
/// each control interval) and, with delays, the measurement noises.
#[derive(Clone)]
struct Draws {
    k: usize,
    w: Vec<DVector<f64>>,
    noise: Vec<DVector<f64>>,
}

/// The true subsystems of a QP team: the plant's side.
#[derive(Clone)]
pub struct TrueMasses {
    /// The true team (with delays: the original specification, its C_p, D_p).
    spec: TeamSpec,
    np: usize,
    samplers: Vec<TrueDisturbance>,
    continuous: Vec<Option<ContinuousModel>>,
    delays: Option<(DelayedTeam, Vec<SetSampler>, Vec<TrueDisturbance>)>,
    x0: Vec<DVector<f64>>,
    /// True states: at kT, or (with delays) at each subsystem's application instant.
    x: Vec<DVector<f64>>,
    u_prev: Vec<DVector<f64>>,
    /// The random numbers of the last two steps.
    draws: Vec<Draws>,
    /// The step being settled: the states it started from, the controls applied,
    /// the states and controls at the common instant (delays).
    start: Vec<DVector<f64>>,
    applied: Vec<DVector<f64>>,
    common: Vec<DVector<f64>>,
    common_u: Vec<DVector<f64>>,
    /// With delays: the noise-free state at the next measurement instant.
    measured: Vec<DVector<f64>>,
    irregular: Vec<bool>,
}

impl TrueMasses {
    /// The true team `spec` from `x0`, disturbances of W_p drawn by `mode`; with delays,
    /// `delays` (forces and noises from its continuous models) and the plant keeps each
    /// subsystem at its own application instants.
    pub fn new(
        spec: &TeamSpec,
        x0: &[DVector<f64>],
        continuous: Vec<Option<ContinuousModel>>,
        delays: Option<&DelayedTeam>,
        mode: SampleMode,
    ) -> Result<Self> {
        let np = spec.subsystems.len();
        if x0.len() != np || continuous.len() != np {
            return Err(crate::error::dim_err(
                "initial states and models (one per subsystem)",
                np,
                x0.len().min(continuous.len()),
            ));
        }
        for (p, (x, s)) in x0.iter().zip(&spec.subsystems).enumerate() {
            if x.len() != s.system.nx() {
                return Err(crate::error::dim_err(
                    format!("initial state of subsystem {p}"),
                    s.system.nx(),
                    x.len(),
                ));
            }
        }
        let samplers = spec
            .subsystems
            .iter()
            .map(|s| TrueDisturbance::new(&s.disturbance, mode))
            .collect::<Result<Vec<_>>>()?;
        let delays = match delays {
            Some(t) => {
                let noises = t
                    .subsystems
                    .iter()
                    .map(|s| SetSampler::new(&s.noise, mode))
                    .collect::<Result<Vec<_>>>()?;
                let forces = t
                    .subsystems
                    .iter()
                    .map(|s| TrueDisturbance::new(&s.force, mode))
                    .collect::<Result<Vec<_>>>()?;
                Some((t.clone(), noises, forces))
            }
            None => None,
        };
        let spec = match &delays {
            Some((t, ..)) => t.design_spec(false).clone(),
            None => spec.clone(),
        };
        let zeros_u: Vec<DVector<f64>> = spec
            .subsystems
            .iter()
            .map(|s| DVector::zeros(s.system.nu()))
            .collect();
        Ok(Self {
            np,
            samplers,
            continuous,
            delays,
            x0: x0.to_vec(),
            x: x0.to_vec(),
            u_prev: zeros_u.clone(),
            draws: Vec::new(),
            start: x0.to_vec(),
            applied: zeros_u.clone(),
            common: x0.to_vec(),
            common_u: zeros_u,
            measured: x0.to_vec(),
            irregular: vec![false; np],
            spec,
        })
    }

    fn draws(&self, k: usize) -> Result<&Draws> {
        self.draws
            .iter()
            .find(|d| d.k == k)
            .ok_or(MpcError::StepNotBegun {
                vehicle: None,
                step: k,
            })
    }
}

impl TrueTeam for TrueMasses {
    type Report = NothingMore;
    fn size(&self) -> usize {
        self.np
    }
    fn timing(&self) -> Timing {
        match &self.delays {
            Some((t, ..)) => Timing {
                period: t.timing.period,
                measure: t.timing.measure.clone(),
                apply: t.timing.apply.clone(),
                order: t.order.clone(),
                staggered: true,
            },
            None => {
                let dt = self.continuous.iter().flatten().map(|m| m.dt).next();
                Timing::simultaneous(dt.unwrap_or(1.0), self.np)
            }
        }
    }
    fn supports_late_commands(&self) -> std::result::Result<(), String> {
        if self.delays.is_some() {
            return Ok(());
        }
        match self.continuous.iter().position(Option::is_none) {
            None => Ok(()),
            Some(q) => Err(format!(
                "the realtime clock applies late commands part-way through a step, which needs \
                 a continuous-time model; subsystem {q} has none (use model = \"double-integrator\" \
                 or \"continuous\", or the lockstep clock)"
            )),
        }
    }

    fn begin_step(&mut self, k: usize, rng: &mut ChaCha8Rng) -> Result<Vec<usize>> {
        // the numbers the in-process simulations draw for step k, in their order
        let (w, n) = match &mut self.delays {
            Some((_, noises, forces)) => {
                let n: Vec<DVector<f64>> = noises.iter().map(|s| s.sample(rng)).collect();
                let w: Vec<DVector<f64>> = forces.iter_mut().map(|s| s.draw(k, rng)).collect();
                (w, n)
            }
            None => (
                self.samplers.iter_mut().map(|s| s.draw(k, rng)).collect(),
                Vec::new(),
            ),
        };
        self.draws.retain(|d| d.k + 1 >= k);
        self.draws.push(Draws { k, w, noise: n });
        Ok((0..self.np).collect())
    }

    fn measure(&mut self, k: usize, p: usize) -> Result<Measurement> {
        let z = match &self.delays {
            Some((t, ..)) => {
                let noise = &self.draws(k)?.noise[p];
                let clean = if k == 0 {
                    t.initial_measurement(p, &self.x0[p])?
                } else {
                    self.measured[p].clone()
                };
                clean + noise
            }
            None => self.x[p].clone(),
        };
        Ok(Measurement {
            z,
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
        let nu = self.spec.subsystems[p].system.nu();
        if let Some(u) = u.filter(|u| u.len() != nu) {
            return Err(crate::error::dim_err(
                format!("command of subsystem {p}"),
                nu,
                u.len(),
            ));
        }
        // a control that did not act the whole interval: its prediction error is not
        // the model's
        self.irregular[p] = u.is_none() || late > 0.0;
        let u = u.cloned().unwrap_or_else(|| self.u_prev[p].clone());
        let w = self.draws(k)?.w[p].clone();
        self.start[p] = self.x[p].clone();
        match &self.delays {
            Some((t, ..)) => {
                let adv = t.advance(p, &self.x[p], &self.u_prev[p], &u, late, &w)?;
                self.common[p] = adv.common;
                self.common_u[p] = adv.common_control;
                self.measured[p] = adv.measured;
                self.x[p] = adv.next;
            }
            None => {
                let next = if late == 0.0 {
                    self.spec.subsystems[p].system.step(&self.x[p], &u)
                } else {
                    let m = self.continuous[p].as_ref().ok_or_else(|| {
                        MpcError::Design(format!(
                            "subsystem {p}: a late command needs a continuous-time model"
                        ))
                    })?;
                    let late = late.clamp(0.0, m.dt);
                    propagate_piecewise(
                        &m.ac,
                        &m.bc,
                        &self.x[p],
                        &[(late, &self.u_prev[p]), (m.dt - late, &u)],
                    )?
                };
                self.x[p] = next + w;
            }
        }
        self.applied[p] = u.clone();
        self.u_prev[p] = u;
        Ok(())
    }

    fn referee(&mut self, _k: usize) -> Result<Refereed<NothingMore>> {
        let verdict = match &self.delays {
            // at the common instant kT + t̄_last (4.19)
            Some(_) => referee(&self.spec, &self.common, &self.common_u),
            None => referee(&self.spec, &self.start, &self.applied),
        };
        Ok(Refereed {
            margin: verdict.margin,
            violated: verdict.violated,
            states: self.start.iter().map(|x| x.as_slice().to_vec()).collect(),
            controls: self.applied.iter().map(|u| u.as_slice().to_vec()).collect(),
            kind: NothingMore {},
        })
    }

    fn scale_disturbance(&mut self, scale: f64) {
        let forces = match &mut self.delays {
            Some((_, _, forces)) => forces,
            None => &mut self.samplers,
        };
        for f in forces {
            f.set_scale(scale);
        }
    }

    fn summary(&mut self, _steps: usize) -> TrueSummary<NothingMore> {
        let forces = match &self.delays {
            Some((_, _, forces)) => forces,
            None => &self.samplers,
        };
        let (disturbances_outside_w, first_outside_w) = outside_of(forces);
        TrueSummary {
            disturbances_outside_w,
            first_outside_w,
            mission_over: false,
            kind: NothingMore {},
        }
    }
}
