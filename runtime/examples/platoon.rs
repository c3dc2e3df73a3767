//! A team kind in one file: a platoon. P vehicles drive along a line. Each is a
//! discrete double integrator: its position s and speed v, its input an acceleration
//! u, with a bounded disturbance w on that acceleration. Each follower keeps at least
//! `d` behind the vehicle ahead of it. The leader plans first, then each follower in
//! turn (Algorithm 4.1), and each subproblem is a small QP solved by the library's
//! active-set solver. Robust feasibility comes from constraint tightening
//! (Section 4.3). This file is everything the kind needs. It implements the kind
//! traits (`mpc::team_kind`) and runs on the runtime's simulator with the referee
//! checking the true constraints:
//!
//! ```text
//! cargo run --release -p dmpc-runtime --example platoon      # Monte Carlo, Theorem 4.1
//! cargo test --release -p dmpc-runtime --example platoon     # the same, and the conformance suite
//! ```
//!
//! ## The design (derived here; the thesis's team example is the masses of Section 4.5)
//!
//! The plant is `x⁺ = A x + B (u + w)`, with `A = [1 dt; 0 1]`, `B = [dt²/2; dt]` and
//! `|w| ≤ w̄`. The candidate controller is the deadbeat `K = [−1/dt², −3/(2 dt)]`:
//! `A + BK` is nilpotent, so the state transition of (2.7) is `L(0) = I`,
//! `L(1) = A + BK` and `L(j) = 0` for `j ≥ 2`. A disturbance therefore moves the
//! candidate (4.39) for two steps. Its effect on position is `C L(0) B w̄ = dt²/2 w̄`
//! and `C L(1) B w̄ = dt²/2 w̄`; on speed it is `dt w̄` at both steps; on the input it
//! is `|K B| w̄ = 2 w̄`, then `|K L(1) B| w̄ = w̄`.
//!
//! - **Local constraints** (2.8): `|u(j)| ≤ u_max − t_u(j)` and
//!   `v_min + t_v(j) ≤ v(j) ≤ v_max − t_v(j)`, with `t_u = 0, 2w̄, 3w̄, …` and
//!   `t_v = 0, dt w̄, 2 dt w̄, …`.
//! - **The spacing of each pair** (the coupled constraint (4.4), one row per pair;
//!   only the two vehicles of the pair move it).
//!   - Vehicle `p − 1` plans before vehicle `p` in each step, so it must leave room for
//!     `p`'s candidate to move. Vehicle `p`'s plan of the step before must leave room for
//!     `p − 1`'s candidate.
//!   - With `e(j)` each vehicle's effect on position above, the recursion of (4.10) for
//!     one row gives, as lower bounds on `s_{p−1}(j) − s_p(j)`:
//!     - for the vehicle behind, which plans last on the row: `b(0) = d`,
//!       `b(j + 1) = b(j) + 2 e(j)`;
//!     - for the vehicle ahead: `b(j) + e(j)`.
//!   - Both bounds end at `d + 2 dt² w̄` from step 2 on.
//! - **Terminal set**: every vehicle ends the horizon at the cruise speed `v_ref` with
//!   zero acceleration after it. A platoon at one speed keeps its gaps for ever, and the
//!   bounds no longer grow after step 2, so that set is invariant. The candidate appends
//!   one cruise step.
//!
//! The design is admissible when `u_max > 3 w̄` and
//! `v_min + 2 dt w̄ ≤ v_ref ≤ v_max − 2 dt w̄`, with `N ≥ 2`.
//! [`PlatoonSpec::design`] refuses anything else with the reason.
//! Each follower's cost asks for a gap `g_ref` below its tightened bound, so the
//! spacing constraint stays active. The tests are then near the constraint boundary.

use dmpc_runtime::sim::lockstep;
use mpc::sets::{ConvexSet, SampleMode};
use mpc::solver::{ActiveSetSolver, Cone, ConicProblem, ConicSolver, SolverSettings, Triplets};
use mpc::team_kind::disturbance::TrueDisturbance;
use mpc::team_kind::{
    Capacity, Held, InitialPlans, KindReport, Measurement, Others, PlanRecord, PlanView, Refereed,
    SolveDetail, Solved, Subproblem, Team, Timing, TrueSummary, TrueTeam,
};
use mpc::{MpcError, Result};
use nalgebra::{DVector, Matrix2, Vector2};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Feasibility tolerance of the stand-in check and of the referee (absolute, in m, m/s
/// or m/s²): well above the QP's primal tolerance (1e-8), well below every margin.
const TOL: f64 = 1e-7;

/// The platoon's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct PlatoonSpec {
    /// Number of vehicles P (vehicle 0 leads).
    pub vehicles: usize,
    /// Sample time dt, s.
    pub dt: f64,
    /// Horizon N: a plan has N + 1 inputs and N + 2 states.
    pub horizon: usize,
    /// Least gap d between neighbours, m.
    pub min_gap: f64,
    /// The gap the followers' cost asks for, m.
    pub gap_ref: f64,
    /// Acceleration limit, m/s².
    pub u_max: f64,
    /// Speed limits, m/s.
    pub v_min: f64,
    /// Speed limits, m/s.
    pub v_max: f64,
    /// Cruise speed, m/s: the terminal set.
    pub v_ref: f64,
    /// Disturbance bound w̄ on each acceleration, m/s².
    pub w_max: f64,
    /// The gap each follower starts at, m.
    pub start_gap: f64,
    /// How the true disturbances are drawn.
    pub mode: SampleMode,
}

impl PlatoonSpec {
    /// A platoon of `vehicles`, its spacing constraint active from the start.
    pub fn new(vehicles: usize) -> Self {
        Self {
            vehicles,
            dt: 0.5,
            horizon: 10,
            min_gap: 5.0,
            gap_ref: 4.0,
            u_max: 2.0,
            v_min: 0.0,
            v_max: 30.0,
            v_ref: 20.0,
            w_max: 0.4,
            start_gap: 6.0,
            mode: SampleMode::Vertices,
        }
    }

    /// The design above, or why it is not admissible.
    pub fn design(&self) -> Result<Platoon> {
        let bad = |why: String| Err(MpcError::Design(format!("platoon: {why}")));
        let (dt, w) = (self.dt, self.w_max);
        if self.vehicles == 0 {
            return bad("needs at least one vehicle".into());
        }
        if !(dt > 0.0 && dt.is_finite() && w >= 0.0 && w.is_finite()) {
            return bad(format!("dt = {dt} must be > 0 and w_max = {w} ≥ 0"));
        }
        if self.horizon < 2 {
            return bad(format!(
                "horizon {} < 2: the deadbeat candidate needs two steps",
                self.horizon
            ));
        }
        if self.u_max <= 3.0 * w {
            return bad(format!(
                "u_max = {} must exceed 3 w̄ = {} (the tightened input bound)",
                self.u_max,
                3.0 * w
            ));
        }
        let tv = 2.0 * dt * w;
        if self.v_ref < self.v_min + tv || self.v_ref > self.v_max - tv {
            return bad(format!(
                "v_ref = {} must lie in the tightened speed bounds [{}, {}]",
                self.v_ref,
                self.v_min + tv,
                self.v_max - tv
            ));
        }
        let n = self.horizon;
        let e = |j: usize| if j < 2 { dt * dt / 2.0 * w } else { 0.0 };
        let mut behind = vec![self.min_gap];
        for j in 0..=n {
            behind.push(behind[j] + 2.0 * e(j));
        }
        let ahead = (0..=n + 1).map(|j| behind[j] + e(j)).collect();
        let t = |first: f64, second: f64| -> Vec<f64> {
            (0..=n + 1)
                .map(|j| match j {
                    0 => 0.0,
                    1 => first,
                    _ => first + second,
                })
                .collect()
        };
        let start_needs = behind[n + 1].max(self.min_gap + 2.0 * e(0) + e(1));
        if self.start_gap < start_needs {
            return bad(format!(
                "start_gap = {} is below the tightened spacing {} the initial plans need",
                self.start_gap, start_needs
            ));
        }
        Ok(Platoon {
            spec: self.clone(),
            a: Matrix2::new(1.0, dt, 0.0, 1.0),
            b: Vector2::new(dt * dt / 2.0, dt),
            k: [-1.0 / (dt * dt), -1.5 / dt],
            t_u: t(2.0 * w, w),
            t_v: t(dt * w, dt * w),
            behind,
            ahead,
        })
    }
}

/// The planners' side: the design of every vehicle's subproblem.
#[derive(Debug, Clone)]
pub struct Platoon {
    spec: PlatoonSpec,
    a: Matrix2<f64>,
    b: Vector2<f64>,
    /// The deadbeat candidate controller.
    k: [f64; 2],
    /// `t_u(j)`, `t_v(j)`, j = 0..=N + 1.
    t_u: Vec<f64>,
    t_v: Vec<f64>,
    /// Lower bounds on a pair's gap at step j for the vehicle behind and the one ahead.
    behind: Vec<f64>,
    ahead: Vec<f64>,
}

/// A vehicle's plan: states `(s, v)` for j = 0..=N + 1, inputs for j = 0..=N.
#[derive(Debug, Clone, PartialEq)]
pub struct PlatoonPlan {
    /// States `(s, v)`, j = 0..=N + 1.
    pub x: Vec<[f64; 2]>,
    /// Inputs, j = 0..=N.
    pub u: Vec<f64>,
    /// The first input as the command.
    pub first: DVector<f64>,
    /// Σ u² + Σ (v − v_ref)².
    pub cost: f64,
}

/// What a neighbour reads of a plan: its positions and its final speed (the cruise
/// after the horizon).
#[derive(Debug, Clone, PartialEq)]
pub struct Positions {
    pub s: Vec<f64>,
    pub v_end: f64,
}

impl Positions {
    /// Position at `t` steps after the plan's first state, cruising after its last.
    fn at(&self, t: usize, dt: f64) -> f64 {
        let last = self.s.len() - 1;
        if t <= last {
            self.s[t]
        } else {
            self.s[last] + (t - last) as f64 * dt * self.v_end
        }
    }
}

impl Platoon {
    fn step(&self, x: [f64; 2], u: f64) -> [f64; 2] {
        let x = self.a * Vector2::new(x[0], x[1]) + self.b * u;
        [x[0], x[1]]
    }

    /// The states of `u` from `x0`.
    fn states(&self, x0: [f64; 2], u: &[f64]) -> Vec<[f64; 2]> {
        let mut x = vec![x0];
        for &ui in u {
            x.push(self.step(*x.last().unwrap(), ui));
        }
        x
    }

    /// A neighbour's positions over this step's horizon: a plan made this step starts at
    /// this step, one made the step before one step earlier (4.12).
    fn neighbour(&self, others: &Others<'_, Positions>, q: usize) -> Option<Vec<f64>> {
        let shift = usize::from(!others.planned(q));
        let pos = others.plans.get(q).copied().flatten()?;
        Some(
            (0..=self.spec.horizon + 1)
                .map(|j| pos.at(j + shift, self.spec.dt))
                .collect(),
        )
    }

    /// Vehicle p's constraint rows `G u ≤ h` and cost `½ uᵀHu + fᵀu` at `x0` with the
    /// neighbours' plans; the first row is the terminal equality. `G` and `H` never
    /// change, `h` and `f` do.
    fn rows(&self, p: usize, x0: [f64; 2], others: &Others<'_, Positions>) -> Result<Rows> {
        let sp = &self.spec;
        let n = sp.horizon;
        let nu = n + 1;
        // free response and the effect of u(i) on s(j), v(j)
        let free = self.states(x0, &vec![0.0; nu]);
        let unit = |i: usize| -> Vec<[f64; 2]> {
            let mut u = vec![0.0; nu];
            u[i] = 1.0;
            self.states([0.0, 0.0], &u)
        };
        let effect: Vec<Vec<[f64; 2]>> = (0..nu).map(unit).collect();
        let s_row = |j: usize| -> Vec<f64> { (0..nu).map(|i| effect[i][j][0]).collect() };
        let v_row = |j: usize| -> Vec<f64> { (0..nu).map(|i| effect[i][j][1]).collect() };
        let neg = |r: Vec<f64>| -> Vec<f64> { r.into_iter().map(|v| -v).collect() };
        let ahead = if p > 0 {
            Some(self.neighbour(others, p - 1).ok_or_else(|| {
                MpcError::Design(format!(
                    "platoon: vehicle {p} has no plan of vehicle {}",
                    p - 1
                ))
            })?)
        } else {
            None
        };
        let behind = if p + 1 < sp.vehicles {
            Some(self.neighbour(others, p + 1).ok_or_else(|| {
                MpcError::Design(format!(
                    "platoon: vehicle {p} has no plan of vehicle {}",
                    p + 1
                ))
            })?)
        } else {
            None
        };
        let (mut g, mut h) = (Vec::new(), Vec::new());
        // terminal: v(N + 1) = v_ref
        g.push(v_row(n + 1));
        h.push(sp.v_ref - free[n + 1][1]);
        for j in 0..nu {
            let mut e = vec![0.0; nu];
            e[j] = 1.0;
            g.push(e.clone());
            h.push(sp.u_max - self.t_u[j]);
            g.push(neg(e));
            h.push(sp.u_max - self.t_u[j]);
        }
        for j in 1..=n + 1 {
            g.push(v_row(j));
            h.push(sp.v_max - self.t_v[j] - free[j][1]);
            g.push(neg(v_row(j)));
            h.push(free[j][1] - sp.v_min - self.t_v[j]);
            if let Some(a) = &ahead {
                // s(j) ≤ s_ahead(j) − b_behind(j)
                g.push(s_row(j));
                h.push(a[j] - self.behind[j] - free[j][0]);
            }
            if let Some(b) = &behind {
                // s(j) ≥ s_behind(j) + b_ahead(j)
                g.push(neg(s_row(j)));
                h.push(free[j][0] - b[j] - self.ahead[j]);
            }
        }
        // cost: Σ u² + Σ (v − v_ref)² + followers Σ (gap − g_ref)²
        let (r_u, q_v, q_g) = (1.0, 1.0, if ahead.is_some() { 1.0 } else { 0.0 });
        let mut hess = vec![vec![0.0; nu]; nu];
        let mut f = vec![0.0; nu];
        for (i, row) in hess.iter_mut().enumerate() {
            row[i] += 2.0 * r_u;
        }
        for j in 1..=n + 1 {
            let (sr, vr) = (s_row(j), v_row(j));
            let cv = free[j][1] - sp.v_ref;
            let cg = ahead
                .as_ref()
                .map_or(0.0, |a| a[j] - free[j][0] - sp.gap_ref);
            for i in 0..nu {
                f[i] += 2.0 * q_v * vr[i] * cv - 2.0 * q_g * sr[i] * cg;
                for l in 0..nu {
                    hess[i][l] += 2.0 * (q_v * vr[i] * vr[l] + q_g * sr[i] * sr[l]);
                }
            }
        }
        Ok((g, h, hess, f))
    }

    fn plan_of(&self, x0: [f64; 2], u: Vec<f64>) -> PlatoonPlan {
        let x = self.states(x0, &u);
        let cost = u.iter().map(|v| v * v).sum::<f64>()
            + x.iter()
                .skip(1)
                .map(|x| (x[1] - self.spec.v_ref).powi(2))
                .sum::<f64>();
        PlatoonPlan {
            first: DVector::from_element(1, u[0]),
            x,
            u,
            cost,
        }
    }

    /// The candidate (4.39) from `previous` at the state `x`: its inputs shifted, the
    /// deadbeat correction of the deviation `x − x̂(1)`, one cruise input appended.
    fn candidate(&self, x: [f64; 2], previous: &PlatoonPlan) -> PlatoonPlan {
        let e = Vector2::new(x[0] - previous.x[1][0], x[1] - previous.x[1][1]);
        let k = |e: &Vector2<f64>| self.k[0] * e[0] + self.k[1] * e[1];
        let e1 = (self.a + self.b * nalgebra::RowVector2::new(self.k[0], self.k[1])) * e;
        let mut u: Vec<f64> = previous.u[1..].to_vec();
        u.push(0.0);
        u[0] += k(&e);
        u[1] += k(&e1);
        self.plan_of(x, u)
    }

    /// True when `u` keeps every row of vehicle p at `x0` with the neighbours' plans.
    fn feasible(
        &self,
        p: usize,
        x0: [f64; 2],
        others: &Others<'_, Positions>,
        u: &[f64],
    ) -> Result<bool> {
        let (g, h, _, _) = self.rows(p, x0, others)?;
        Ok(g.iter().zip(&h).enumerate().all(|(i, (row, hi))| {
            let lhs: f64 = row.iter().zip(u).map(|(a, b)| a * b).sum();
            if i == 0 {
                (lhs - hi).abs() <= TOL
            } else {
                lhs <= hi + TOL
            }
        }))
    }
}

/// A subproblem's rows `G u ≤ h` (the first an equality), its Hessian `H` and its
/// linear cost `f`: `(G, h, H, f)`.
type Rows = (Vec<Vec<f64>>, Vec<f64>, Vec<Vec<f64>>, Vec<f64>);

fn xy(x: &DVector<f64>) -> [f64; 2] {
    [x[0], x[1]]
}

/// Vehicle p's subproblem: its QP, set up once (the rows never change, the bounds do).
pub struct PlatoonPlanner {
    p: usize,
    qp: Option<ActiveSetSolver>,
}

impl Subproblem<Platoon> for PlatoonPlanner {
    fn solve(
        &mut self,
        kind: &Platoon,
        x: &DVector<f64>,
        others: &Others<'_, Positions>,
        previous: Option<&Held<PlatoonPlan>>,
    ) -> Result<Solved<PlatoonPlan>> {
        let start = Instant::now();
        let x0 = xy(x);
        let (g, h, hess, f) = kind.rows(self.p, x0, others)?;
        if self.qp.is_none() {
            let nu = f.len();
            let mut p = Triplets::new(nu, nu);
            let mut a = Triplets::new(g.len(), nu);
            for (i, row) in hess.iter().enumerate() {
                for (l, v) in row.iter().enumerate() {
                    p.push(i, l, *v);
                }
            }
            for (i, row) in g.iter().enumerate() {
                for (l, v) in row.iter().enumerate() {
                    a.push(i, l, *v);
                }
            }
            let problem = ConicProblem {
                p,
                q: f.clone(),
                a,
                b: h.clone(),
                cones: vec![Cone::Zero(1), Cone::Nonneg(g.len() - 1)],
            };
            self.qp = Some(ActiveSetSolver::new(&problem, &SolverSettings::default())?);
        }
        let qp = self.qp.as_mut().expect("set up above");
        qp.update_b(&h)?;
        qp.update_q(&f)?;
        let sol = qp.solve();
        let status = format!("{:?}", sol.status);
        let solved = sol.status.is_solved() && kind.feasible(self.p, x0, others, &sol.x)?;
        let (plan, fallback) = if solved {
            (Some(kind.plan_of(x0, sol.x)), false)
        } else {
            let cand = previous.map(|h| kind.candidate(x0, &h.plan));
            let ok = match &cand {
                Some(c) => kind.feasible(self.p, x0, others, &c.u)?,
                None => false,
            };
            (cand.filter(|_| ok), true)
        };
        Ok(Solved {
            plan,
            fallback,
            solve_time: start.elapsed(),
            detail: SolveDetail {
                solver: status,
                ..SolveDetail::default()
            },
        })
    }
}

impl Team for Platoon {
    type Plan = PlatoonPlan;
    type Shared = Positions;
    type Planner = PlatoonPlanner;

    fn name(&self) -> &'static str {
        "platoon"
    }
    fn size(&self) -> usize {
        self.spec.vehicles
    }
    fn dims(&self, _p: usize) -> (usize, usize) {
        (2, 1)
    }
    fn capacity(&self) -> Capacity {
        Capacity {
            subsystems: self.spec.vehicles,
            horizon: self.spec.horizon,
            nx: 2,
            nu: 1,
            rows: 0,
        }
    }
    fn timing(&self) -> Timing {
        Timing::simultaneous(self.spec.dt, self.spec.vehicles)
    }
    /// Every vehicle cruising: feasible when the start gaps and speeds are (checked).
    fn initial_plans(
        &self,
        order: &[usize],
        states: &[DVector<f64>],
    ) -> Result<InitialPlans<PlatoonPlan>> {
        let nu = self.spec.horizon + 1;
        let plans: Vec<(usize, PlatoonPlan)> = order
            .iter()
            .map(|&p| (p, self.plan_of(xy(&states[p]), vec![0.0; nu])))
            .collect();
        let mut all: Vec<Option<Positions>> = vec![None; self.size()];
        for (p, plan) in &plans {
            all[*p] = Some(self.share(*p, plan));
        }
        for (i, (p, plan)) in plans.iter().enumerate() {
            let refs: Vec<Option<&Positions>> = (0..self.size())
                .map(|q| all[q].as_ref().filter(|_| q != *p))
                .collect();
            // every plan starts at this step: as if every vehicle had planned already
            let _ = i;
            let others = Others {
                order,
                position: order.len(),
                plans: &refs,
            };
            if !self.feasible(*p, plan.x[0], &others, &plan.u)? {
                return Err(MpcError::Design(format!(
                    "platoon: vehicle {p} cannot cruise from its start state {:?} within the tightened constraints",
                    plan.x[0]
                )));
            }
        }
        Ok(InitialPlans {
            plans,
            detail: SolveDetail {
                solver: "cruise".into(),
                ..SolveDetail::default()
            },
        })
    }
    fn planner(&self, p: usize) -> Result<PlatoonPlanner> {
        Ok(PlatoonPlanner { p, qp: None })
    }
    fn share(&self, _p: usize, plan: &PlatoonPlan) -> Positions {
        Positions {
            s: plan.x.iter().map(|x| x[0]).collect(),
            v_end: plan.x.last().map_or(0.0, |x| x[1]),
        }
    }
    fn first_input<'a>(&self, plan: &'a PlatoonPlan) -> &'a DVector<f64> {
        &plan.first
    }
}

// a platoon keeps its order, has no scenario changes, plans from its measurements and
// commands the first input: the defaults
impl mpc::team_kind::Scheduling for Platoon {}
impl mpc::team_kind::Estimation for Platoon {}
impl mpc::team_kind::Commands for Platoon {}

impl mpc::team_kind::StandIns for Platoon {
    fn stand_in(
        &self,
        p: usize,
        x: &DVector<f64>,
        others: &Others<'_, Positions>,
        previous: Option<&Held<PlatoonPlan>>,
    ) -> Result<Option<PlatoonPlan>> {
        let Some(previous) = previous else {
            return Ok(None);
        };
        let c = self.candidate(xy(x), &previous.plan);
        Ok(self.feasible(p, xy(x), others, &c.u)?.then_some(c))
    }
    fn continuation(
        &self,
        _p: usize,
        x: &DVector<f64>,
        previous: &Held<PlatoonPlan>,
    ) -> Result<Option<PlatoonPlan>> {
        Ok(Some(self.candidate(xy(x), &previous.plan)))
    }
}

impl mpc::team_kind::PlanWire for Platoon {
    fn encode(&self, _p: usize, plan: &PlatoonPlan, from: &DVector<f64>) -> PlanRecord {
        PlanRecord {
            nx: 2,
            nu: 1,
            from: from.as_slice().to_vec(),
            x: plan.x.iter().flatten().copied().collect(),
            u: plan.u.clone(),
            rows: Vec::new(),
            shared: Vec::new(),
            arrival: 0,
            cost: plan.cost,
        }
    }
    fn decode(&self, p: usize, v: &PlanView<'_>) -> Result<PlatoonPlan> {
        let n = self.spec.horizon;
        if v.nx != 2 || v.nu != 1 || v.x.len() != 2 * (n + 2) || v.u.len() != n + 1 {
            return Err(MpcError::Design(format!(
                "platoon: vehicle {p}'s plan has {} states of {} and {} inputs of {}, not {} of 2 and {} of 1",
                v.x.len() / v.nx.max(1), v.nx, v.u.len() / v.nu.max(1), v.nu, n + 2, n + 1
            )));
        }
        Ok(PlatoonPlan {
            x: v.x.chunks(2).map(|c| [c[0], c[1]]).collect(),
            first: DVector::from_element(1, v.u[0]),
            u: v.u.to_vec(),
            cost: v.cost,
        })
    }
    fn decode_shared(&self, q: usize, v: &PlanView<'_>) -> Result<Positions> {
        let plan = self.decode(q, v)?;
        Ok(self.share(q, &plan))
    }
}

/// The true platoon: double integrators pushed by the drawn disturbances.
#[derive(Clone)]
pub struct TruePlatoon {
    design: Platoon,
    x: Vec<[f64; 2]>,
    u_prev: Vec<f64>,
    irregular: Vec<bool>,
    forces: Vec<TrueDisturbance>,
    /// Step k: the start states, the draws and the controls applied.
    start: Vec<[f64; 2]>,
    drawn: Vec<f64>,
    applied: Vec<f64>,
    totals: PlatoonSummary,
}

impl TruePlatoon {
    /// The vehicles at their start: vehicle p at `−p · start_gap`, all at `v_ref`.
    pub fn new(design: &Platoon) -> Result<Self> {
        let sp = &design.spec;
        let w = ConvexSet::symmetric_box(DVector::from_element(1, sp.w_max));
        let forces = (0..sp.vehicles)
            .map(|_| TrueDisturbance::new(&w, sp.mode))
            .collect::<Result<Vec<_>>>()?;
        let x: Vec<[f64; 2]> = (0..sp.vehicles)
            .map(|p| [-(p as f64) * sp.start_gap, sp.v_ref])
            .collect();
        Ok(Self {
            design: design.clone(),
            u_prev: vec![0.0; sp.vehicles],
            irregular: vec![false; sp.vehicles],
            start: x.clone(),
            drawn: vec![0.0; sp.vehicles],
            applied: vec![0.0; sp.vehicles],
            x,
            forces,
            totals: PlatoonSummary {
                min_gap: f64::INFINITY,
                gap_violations: 0,
                limit_violations: 0,
                min_gap_limit: sp.min_gap,
            },
        })
    }
}

/// One refereed step of a platoon: its smallest gap.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlatoonStep {
    #[serde(with = "mpc::team_kind::report::infinite_as_null")]
    pub min_gap: f64,
}

/// A platoon's totals.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlatoonSummary {
    #[serde(with = "mpc::team_kind::report::infinite_as_null")]
    pub min_gap: f64,
    pub min_gap_limit: f64,
    pub gap_violations: usize,
    pub limit_violations: usize,
}

/// What a platoon's referee reports.
pub struct PlatoonReport;

impl KindReport for PlatoonReport {
    type Step = PlatoonStep;
    type Summary = PlatoonSummary;
    fn table(s: &PlatoonSummary) -> Vec<String> {
        vec![format!(
            "min gap               {:.3} (limit d = {}); violations of d {}, of the speed/acceleration limits {}",
            s.min_gap, s.min_gap_limit, s.gap_violations, s.limit_violations
        )]
    }
}

impl TrueTeam for TruePlatoon {
    type Report = PlatoonReport;
    fn size(&self) -> usize {
        self.x.len()
    }
    fn timing(&self) -> Timing {
        self.design.timing()
    }
    fn supports_late_commands(&self) -> std::result::Result<(), String> {
        Ok(()) // the double integrator is exact for piecewise-constant accelerations
    }
    fn begin_step(&mut self, k: usize, rng: &mut rand_chacha::ChaCha8Rng) -> Result<Vec<usize>> {
        self.start = self.x.clone();
        self.drawn = self.forces.iter_mut().map(|f| f.draw(k, rng)[0]).collect();
        self.applied = self.u_prev.clone();
        Ok((0..self.size()).collect())
    }
    fn measure(&mut self, _k: usize, p: usize) -> Result<Measurement> {
        Ok(Measurement {
            z: DVector::from_row_slice(&self.x[p]),
            u_in_force: DVector::from_element(1, self.u_prev[p]),
            irregular: self.irregular[p],
        })
    }
    fn settle(
        &mut self,
        _k: usize,
        p: usize,
        u: Option<&DVector<f64>>,
        late: f64,
        _leaves: bool,
    ) -> Result<()> {
        let dt = self.design.spec.dt;
        if !(0.0..=dt).contains(&late) {
            return Err(MpcError::Design(format!(
                "platoon plant: a command {late} s late is outside the step of {dt} s"
            )));
        }
        let missing = u.is_none();
        let u = match u {
            Some(u) if u.len() == 1 => u[0],
            Some(u) => {
                return Err(MpcError::Design(format!(
                    "platoon plant: vehicle {p}'s command has {} entries, not 1",
                    u.len()
                )))
            }
            None => self.u_prev[p],
        };
        // the interval's control did not act all of it: late, or none came
        self.irregular[p] = missing || late > 0.0;
        let w = self.drawn[p];
        // the previous command for `late`, then u, each with the step's disturbance
        let go = |x: [f64; 2], a: f64, t: f64| [x[0] + t * x[1] + t * t / 2.0 * a, x[1] + t * a];
        let mid = go(self.x[p], self.u_prev[p] + w, late);
        self.x[p] = go(mid, u + w, dt - late);
        self.applied[p] = u;
        self.u_prev[p] = u;
        Ok(())
    }
    fn referee(&mut self, _k: usize) -> Result<Refereed<PlatoonStep>> {
        let sp = &self.design.spec;
        let min_gap = self
            .start
            .windows(2)
            .map(|w| w[0][0] - w[1][0])
            .fold(f64::INFINITY, f64::min);
        let gaps = self
            .start
            .windows(2)
            .filter(|w| w[0][0] - w[1][0] < sp.min_gap - TOL)
            .count();
        let limits = self
            .start
            .iter()
            .filter(|x| x[1] < sp.v_min - TOL || x[1] > sp.v_max + TOL)
            .count()
            + self
                .applied
                .iter()
                .filter(|u| u.abs() > sp.u_max + TOL)
                .count();
        self.totals.min_gap = self.totals.min_gap.min(min_gap);
        self.totals.gap_violations += gaps;
        self.totals.limit_violations += limits;
        Ok(Refereed {
            margin: if min_gap.is_finite() {
                sp.min_gap - min_gap
            } else {
                f64::NEG_INFINITY
            },
            violated: gaps + limits > 0,
            states: self.start.iter().map(|x| x.to_vec()).collect(),
            controls: self.applied.iter().map(|u| vec![*u]).collect(),
            kind: PlatoonStep { min_gap },
        })
    }
    fn scale_disturbance(&mut self, scale: f64) {
        self.forces.iter_mut().for_each(|f| f.set_scale(scale));
    }
    fn summary(&mut self, _steps: usize) -> TrueSummary<PlatoonSummary> {
        let (outside, first) = mpc::team_kind::disturbance::outside_of(&self.forces);
        TrueSummary {
            disturbances_outside_w: outside,
            first_outside_w: first,
            mission_over: false,
            kind: self.totals.clone(),
        }
    }
}

/// A platoon of `vehicles` and its true vehicles (the spacing constraint active from the start).
pub fn platoon(vehicles: usize) -> (Platoon, TruePlatoon) {
    let design = PlatoonSpec::new(vehicles)
        .design()
        .expect("the default platoon is admissible");
    let world = TruePlatoon::new(&design).expect("a box disturbance");
    (design, world)
}

/// Theorem 4.1 over `runs` random runs of `steps`: (runs with an infeasible subproblem,
/// steps with a true violation, smallest gap, fallbacks).
fn monte_carlo(
    design: &Platoon,
    world: &TruePlatoon,
    runs: u64,
    steps: usize,
) -> (usize, usize, f64, usize) {
    let (mut infeasible, mut violations, mut min_gap, mut fallbacks) = (0, 0, f64::INFINITY, 0);
    for seed in 0..runs {
        let run = lockstep(design, world, steps, seed).expect("the simulated platoon runs");
        infeasible += usize::from(run.infeasible_at.is_some());
        violations += run.violations;
        fallbacks += run.fallbacks;
        if let Some(s) = run.summary {
            min_gap = min_gap.min(s.kind.min_gap);
        }
    }
    (infeasible, violations, min_gap, fallbacks)
}

fn main() {
    let (design, world) = platoon(5);
    let (runs, steps) = (50, 80);
    let (infeasible, violations, min_gap, fallbacks) = monte_carlo(&design, &world, runs, steps);
    println!(
        "platoon of 5, {runs} runs × {steps} steps, disturbances at the vertices of |w| ≤ {}: \
         {infeasible} runs infeasible, {violations} steps with a true violation, smallest gap {min_gap:.4} (d = {}), {fallbacks} fallbacks",
        design.spec.w_max, design.spec.min_gap
    );
    // and without the tightening (a nominal design, w̄ = 0) under the same disturbances
    let nominal = PlatoonSpec {
        w_max: 0.0,
        ..PlatoonSpec::new(5)
    }
    .design()
    .expect("admissible");
    let mut world_n = TruePlatoon::new(&design).expect("a box disturbance");
    world_n.design = nominal.clone();
    let (infeasible, violations, min_gap, _) = monte_carlo(&nominal, &world_n, runs, steps);
    println!(
        "nominal design (no tightening), same disturbances: {infeasible} runs infeasible, {violations} steps violated, smallest gap {min_gap:.4}"
    );
    if violations + infeasible == 0 {
        println!("(the nominal design happened to survive these draws)");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dmpc_runtime::kind_conformance;

    /// Theorem 4.1: no infeasible subproblem and no true violation over random
    /// worst-case (vertex) disturbances, the spacing constraint active throughout.
    #[test]
    fn robust_feasibility_over_random_bounded_disturbances() {
        let (design, world) = platoon(4);
        let (infeasible, violations, min_gap, _) = monte_carlo(&design, &world, 12, 60);
        assert_eq!(infeasible, 0);
        assert_eq!(violations, 0);
        // the constraint was near active: the runs tested the boundary, not free space
        assert!(
            min_gap < design.spec.min_gap + 0.5,
            "smallest gap {min_gap}"
        );
        assert!(
            min_gap >= design.spec.min_gap - TOL,
            "smallest gap {min_gap}"
        );
    }

    /// The same runs without the tightening fail: the test above can fail.
    #[test]
    fn without_tightening_the_platoon_loses_feasibility_or_spacing() {
        let (design, _) = platoon(4);
        let nominal = PlatoonSpec {
            w_max: 0.0,
            ..PlatoonSpec::new(4)
        }
        .design()
        .unwrap();
        let mut world = TruePlatoon::new(&design).unwrap();
        world.design = nominal.clone();
        let (infeasible, violations, _, _) = monte_carlo(&nominal, &world, 12, 60);
        assert!(
            infeasible + violations > 0,
            "the nominal design survived every run"
        );
    }

    /// A design the disturbance leaves no room for is refused with the reason.
    #[test]
    fn inadmissible_designs_are_refused() {
        let e = PlatoonSpec {
            w_max: 0.7,
            ..PlatoonSpec::new(3)
        }
        .design()
        .unwrap_err();
        assert!(e.to_string().contains("u_max = 2 must exceed 3 w̄"), "{e}");
        let e = PlatoonSpec {
            start_gap: 5.1,
            ..PlatoonSpec::new(3)
        }
        .design()
        .unwrap_err();
        assert!(e.to_string().contains("start_gap"), "{e}");
    }

    // the trait-level conformance suite, as every shipped kind runs it
    kind_conformance!(conformance, || platoon(3));
}
