//! Robust variable-horizon MPC (thesis Section 2.6, Algorithm 2.2) as a MILP (Section
//! 2.6.3), with obstacle avoidance (Remark 2.10, Proposition 2.3).
//!
//! The plan has inputs `u(0..N)` and states `x(0..N+1)`; the arrival step `N(k) ∈ 0..N`
//! is chosen by binaries `b(j)` (`b(j) = 1` iff `N(k) = j`, `Σ b = 1`). The cost (2.49)
//! is `Σ_j (j+1) b(j) + γ Σ_j ‖u(j)‖₁` (the thesis writes `j b(j)`: the same minimiser,
//! one less). Constraints:
//! - `y(j) ∈ Y(j)` (2.50d), tightened by (2.8), relaxed by big-M once
//!   `Σ_{n<j} b(n) = 1`, i.e. for steps after the arrival, `j > N(k)`. (The extracted
//!   text sums `b(n)` over `n = 1..j`, which would also relax the arrival step itself;
//!   (2.50d) asks for `j ∈ 0..N(k)`, so the sum runs over `n = 0..j−1`.)
//! - `x(j+1) ∈ Q(j+1)` if `b(j) = 1` (2.50e), with `Q(j+1) = Q(j) ∼ L(j)W` (2.51).
//! - The input rows of `Y` (those with no state part) hold untightened at every step,
//!   also after the arrival. This bounds every plan state, which is what makes a finite
//!   big-M exist; the candidate (2.52) keeps them (its shifted inputs obey `Y(j) ⊆ Y`).
//! - Obstacles `{z : G z ≤ h}` in the output space `z = E x` are avoided at steps
//!   `1..N`: at least one face `f` with `g_fᵀ z(j) ≥ h_f + Σ_{i<j} h_W(−L(i)ᵀEᵀg_f)`.
//!   That is Proposition 2.3 (`(A∖B) ∼ C = (A ∼ C) ∖ (B ⊕ (−C))`, `C = ⊕_{i<j} E L(i) W`)
//!   with Remark 2.7's outer bound of `B ⊕ (−C)` that keeps the faces of `B`: each face
//!   moves out by the support of `−C` (an inner approximation of the feasible set, with
//!   the same number of constraints). Consecutive steps share a face (and the face of
//!   step 1 holds at the current position), so the straight path between two samples
//!   stays out of the obstacle too; the true path leaves that chord by at most
//!   `⅛ |a| T²` for a constant acceleration `a` over the step.
//!
//! **Big-M from the data.** Every plan input lies in the bounding box `U` of the input
//! rows of `Y`, so every plan state lies in the reachable set
//! `x(j) ∈ A^j x(k) ⊕ ⊕_{i<j} A^{j−1−i} B U`. For each relaxed row `aᵀ(x, u) ≤ β` the
//! big-M of that solve is `max(0, max over the reachable set of aᵀ(x, u) − β)` plus a
//! margin ([`BIG_M_MARGIN`]), computed exactly (support function of a box image) from the
//! current state at each solve: the smallest valid M for that bound, never a magic
//! constant. If `Y` does not bound the inputs, the design is refused.

use crate::error::{dim_err, MpcError, Result};
use crate::milp::{solve_milp_from, Milp, MilpSettings, MilpStatus};
use crate::policy::{CandidatePolicy, PolicySpec};
use crate::sets::{ConvexSet, HPolytope, SampleMode, SetSampler};
use crate::system::LinearSystem;
use crate::tightening::{tightening_steps, OutputConstraints, TightenedOutputs, TighteningMethod};
use nalgebra::{DMatrix, DVector};

/// Added to every big-M: relative to the row's scale, plus an absolute part, so that a
/// relaxed row is never active by rounding.
pub const BIG_M_MARGIN: f64 = 1e-3;

/// Obstacles in the output space `z = map · x` (positions), each a polytope to stay out of.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacles {
    pub map: DMatrix<f64>,
    pub list: Vec<HPolytope>,
    /// Added to every face at every plan step (and asked of the current position): the
    /// most the true path can leave the chord between two samples, `⅛ |a|_max T²`, so
    /// that the path itself, not only its chords, stays clear. 0 checks the chords.
    pub path_margin: f64,
}

/// What the designer chooses (Sections 2.6.1, 2.6.3).
#[derive(Debug, Clone, PartialEq)]
pub struct VhSpec {
    pub system: LinearSystem,
    pub disturbance: ConvexSet,
    /// `Y`: polytopic output constraints.
    pub constraints: HPolytope,
    /// `Q`: the target set, in the states.
    pub target: HPolytope,
    /// `N`: the longest arrival the MILP considers.
    pub horizon: usize,
    pub policy: PolicySpec,
    /// `γ`: weight of `‖u‖₁` in (2.47).
    pub gamma: f64,
    pub obstacles: Option<Obstacles>,
    /// `false`: nominal variable-horizon MPC (no tightening) for comparison.
    pub robust: bool,
}

/// The offline part of Algorithm 2.2.
#[derive(Debug, Clone, PartialEq)]
pub struct VhDesign {
    pub spec: VhSpec,
    pub policy: CandidatePolicy,
    /// `L(0..N+1)` (2.9).
    pub transitions: Vec<DMatrix<f64>>,
    /// `Y(0..N)` (2.8).
    pub outputs: TightenedOutputs,
    /// Offsets of `Q(0..N+1)` (2.51), rows of `spec.target`.
    pub target_offsets: Vec<DVector<f64>>,
    /// `[obstacle][j]`: the enlarged face offsets at step `j = 0..N`.
    pub obstacle_offsets: Vec<Vec<DVector<f64>>>,
    /// Rows of `Y` with no state part: the input limits.
    pub input_rows: Vec<usize>,
    /// Bounding box of the inputs the input rows allow.
    pub input_box: (DVector<f64>, DVector<f64>),
    /// `λ` of (2.56) with the 1-norm of the cost, summed over the candidate's steps.
    pub lambda: f64,
    /// `A^j`, `j = 0..N+1`, and `A^i B`, `i = 0..N`, for the big-M bounds.
    powers: Vec<DMatrix<f64>>,
    input_maps: Vec<DMatrix<f64>>,
}

impl VhDesign {
    pub fn new(spec: &VhSpec) -> Result<Self> {
        let sys = &spec.system;
        let (nx, nu, ny) = (sys.nx(), sys.nu(), sys.ny());
        let n = spec.horizon;
        if n == 0 {
            return Err(MpcError::Design("horizon N must be >= 1".into()));
        }
        if !(spec.gamma.is_finite() && spec.gamma >= 0.0) {
            return Err(MpcError::Design(format!(
                "the control weight γ must be finite and >= 0, got {}",
                spec.gamma
            )));
        }
        spec.disturbance.validate()?;
        if spec.disturbance.dim() != nx {
            return Err(dim_err(
                "disturbance set W dimension (= states)",
                nx,
                spec.disturbance.dim(),
            ));
        }
        if spec.constraints.dim() != ny {
            return Err(dim_err(
                "constraint set Y dimension (= outputs)",
                ny,
                spec.constraints.dim(),
            ));
        }
        if spec.target.dim() != nx {
            return Err(dim_err(
                "target set Q dimension (= states)",
                nx,
                spec.target.dim(),
            ));
        }
        if spec.target.is_empty()? {
            return Err(MpcError::Design("the target set Q is empty".into()));
        }
        if matches!(
            spec.policy,
            PolicySpec::Nilpotent | PolicySpec::NilpotentSteps { .. }
        ) {
            sys.require_controllable("a nilpotent candidate policy")?;
        }
        let policy = CandidatePolicy::design(&sys.a, &sys.b, &spec.policy, n + 1)?;
        let transitions = policy.transition_matrices(&sys.a, &sys.b);
        let y = OutputConstraints::polytopic(spec.constraints.clone());
        let w = &spec.disturbance;
        let exact = TighteningMethod::Exact;
        let zero_w = ConvexSet::Point(DVector::zeros(nx));
        let w_used = if spec.robust { w } else { &zero_w };
        // Y(j), j = 0..N
        let y_policy = CandidatePolicy {
            gains: policy.gains[..n].to_vec(),
        };
        let outputs = tightening_steps(&sys.c, &sys.d, &y_policy, &transitions, w_used, &y, exact)?
            .output_sets(&y);
        // Q(j), j = 0..N+1: the state itself, Q(j+1) = Q(j) ∼ L(j) W
        let identity = DMatrix::identity(nx, nx);
        let q_steps = tightening_steps(
            &identity,
            &DMatrix::zeros(nx, nu),
            &policy,
            &transitions,
            w_used,
            &OutputConstraints::polytopic(spec.target.clone()),
            exact,
        )?;
        let target_offsets = q_steps
            .output_sets(&OutputConstraints::polytopic(spec.target.clone()))
            .offsets;
        for (j, q) in target_offsets.iter().enumerate().skip(1) {
            let qj = HPolytope::new(spec.target.p.clone(), q.clone())?;
            if qj.is_empty()? {
                return Err(MpcError::Design(format!(
                    "the tightened target set Q({j}) of (2.51) is empty: the disturbance is too large for this target"
                )));
            }
        }
        // Y(j) is empty when no state and input meet it: {(x, u) : P (C x + D u) ≤ q(j)}
        let (pc0, pd0) = (&spec.constraints.p * &sys.c, &spec.constraints.p * &sys.d);
        let pcd = crate::linalg::hstack(&[&pc0, &pd0]);
        for j in 0..=n {
            if HPolytope::new(pcd.clone(), outputs.offsets[j].clone())?.is_empty()? {
                return Err(MpcError::Design(format!(
                    "the tightened constraint set Y({j}) of (2.8) is empty: the disturbance is too large for these constraints"
                )));
            }
        }
        // obstacles: each face moves out by the support of −E L(i) W, summed over i < j
        let mut obstacle_offsets = Vec::new();
        if let Some(obs) = &spec.obstacles {
            if obs.map.ncols() != nx {
                return Err(dim_err(
                    "obstacle map columns (= states)",
                    nx,
                    obs.map.ncols(),
                ));
            }
            for (k, o) in obs.list.iter().enumerate() {
                if o.dim() != obs.map.nrows() {
                    return Err(dim_err(
                        format!("obstacle {k} dimension"),
                        obs.map.nrows(),
                        o.dim(),
                    ));
                }
                if !o.e.is_empty() {
                    return Err(MpcError::Design(format!(
                        "obstacle {k} has equality rows: give it as a full-dimensional polytope"
                    )));
                }
                let neg = OutputConstraints::polytopic(HPolytope::new(-&o.p, o.q.clone())?);
                let steps = tightening_steps(
                    &obs.map,
                    &DMatrix::zeros(obs.map.nrows(), nu),
                    &y_policy,
                    &transitions,
                    w_used,
                    &neg,
                    exact,
                )?;
                if !(obs.path_margin.is_finite() && obs.path_margin >= 0.0) {
                    return Err(MpcError::Design(format!(
                        "the obstacle path margin must be finite and >= 0, got {}",
                        obs.path_margin
                    )));
                }
                let mut h = vec![o.q.add_scalar(obs.path_margin)];
                for s in &steps.rows {
                    h.push(h.last().expect("non-empty") + s);
                }
                obstacle_offsets.push(h);
            }
        }
        // input limits: the rows of Y with no state part
        let p = &spec.constraints.p;
        let pc = p * &sys.c;
        let input_rows: Vec<usize> = (0..p.nrows())
            .filter(|&i| pc.row(i).amax() == 0.0 && (p.row(i) * &sys.d).amax() > 0.0)
            .collect();
        let pd = p * &sys.d;
        let u_set = HPolytope::new(
            DMatrix::from_fn(input_rows.len(), nu, |r, c| pd[(input_rows[r], c)]),
            DVector::from_iterator(
                input_rows.len(),
                input_rows.iter().map(|&i| spec.constraints.q[i]),
            ),
        )?;
        let mut lo = DVector::zeros(nu);
        let mut hi = DVector::zeros(nu);
        for m in 0..nu {
            let e = DVector::from_fn(nu, |i, _| if i == m { 1.0 } else { 0.0 });
            let up = u_set.support_extended(&e)?;
            let down = u_set.support_extended(&(-&e))?;
            if !(up.is_finite() && down.is_finite()) {
                return Err(MpcError::Design(format!(
                    "variable-horizon MPC sizes its big-M from the input limits, but the constraints Y do not bound input {m} (add rows on u alone)"
                )));
            }
            lo[m] = -down;
            hi[m] = up;
        }
        // λ (2.56): the candidate's extra cost γ Σ ‖K(i) L(i) w‖₁, maximised over the
        // vertices of W (a convex function of w)
        let lambda = if spec.gamma == 0.0 {
            1.0
        } else {
            let vertices = w.vertices()?;
            let mut worst: f64 = 0.0;
            for v in &vertices {
                let s: f64 = (0..n)
                    .map(|i| (&policy.gains[i] * &transitions[i] * v).lp_norm(1))
                    .sum();
                worst = worst.max(s);
            }
            1.0 - spec.gamma * worst
        };
        let mut powers = vec![DMatrix::identity(nx, nx)];
        for _ in 0..=n {
            let next = &sys.a * powers.last().expect("non-empty");
            powers.push(next);
        }
        let input_maps = (0..=n).map(|i| &powers[i] * &sys.b).collect();
        Ok(Self {
            spec: spec.clone(),
            policy,
            transitions,
            outputs,
            target_offsets,
            obstacle_offsets,
            input_rows,
            input_box: (lo, hi),
            lambda,
            powers,
            input_maps,
        })
    }

    /// `N_max` of Theorem 2.4 for an optimal cost `J*(x(0))`: the target is entered in at
    /// most this many steps (`None` if λ ≤ 0).
    pub fn completion_bound(&self, cost: f64) -> Option<usize> {
        (self.lambda > 0.0).then(|| (cost / self.lambda).floor() as usize)
    }

    /// `max aᵀ x(j) + bᵀ u(j)` over the plans from `x0` with inputs in the input box.
    pub(crate) fn reach_max(
        &self,
        x0: &DVector<f64>,
        a: &DVector<f64>,
        b: Option<&DVector<f64>>,
        j: usize,
    ) -> f64 {
        let (lo, hi) = &self.input_box;
        let box_max = |c: &DVector<f64>| -> f64 {
            c.iter()
                .zip(lo.iter().zip(hi.iter()))
                .map(|(ci, (l, h))| (ci * l).max(ci * h))
                .sum()
        };
        let mut v = a.dot(&(&self.powers[j] * x0));
        for i in 0..j {
            v += box_max(&(self.input_maps[j - 1 - i].transpose() * a));
        }
        if let Some(b) = b {
            v += box_max(b);
        }
        v
    }
}

pub(crate) fn big_m(reach: f64, bound: f64) -> f64 {
    (reach - bound).max(0.0) * (1.0 + BIG_M_MARGIN) + BIG_M_MARGIN * (1.0 + bound.abs())
}

/// One plan of Algorithm 2.2.
#[derive(Debug, Clone, PartialEq)]
pub struct VhPlan {
    /// `N(k)`: the plan enters `Q(N(k)+1)` at step `N(k) + 1`.
    pub arrival: usize,
    pub u: Vec<DVector<f64>>,
    pub x: Vec<DVector<f64>>,
    /// `[obstacle][j − 1][face]`: the avoidance binaries of steps `1..N`.
    pub faces: Vec<Vec<Vec<f64>>>,
    /// Cost (2.49) of the plan.
    pub cost: f64,
}

/// Column layout of one vehicle's part of a MILP.
#[derive(Debug, Clone)]
pub(crate) struct Layout {
    nx: usize,
    nu: usize,
    pub(crate) n: usize,
    x0: usize,
    u0: usize,
    s0: Option<usize>,
    b0: usize,
    /// `[obstacle]` → first binary of steps 1..N, faces consecutive.
    c0: Vec<(usize, usize)>,
    /// `(o_f(j), c_f(j), c_f(j+1))`: the shared-face columns of consecutive steps.
    shared: Vec<(usize, usize, usize)>,
}

impl Layout {
    pub(crate) fn x(&self, j: usize, i: usize) -> usize {
        self.x0 + j * self.nx + i
    }
    pub(crate) fn u(&self, j: usize, i: usize) -> usize {
        self.u0 + j * self.nu + i
    }
    pub(crate) fn b(&self, j: usize) -> usize {
        self.b0 + j
    }
    fn c(&self, o: usize, j: usize, f: usize) -> usize {
        let (start, faces) = self.c0[o];
        start + (j - 1) * faces + f
    }
}

/// Outcome of one step of Algorithm 2.2.
#[derive(Debug, Clone, PartialEq)]
pub struct VhStep {
    pub plan: VhPlan,
    pub status: MilpStatus,
    /// The anytime fallback: a limit was reached before anything better than the
    /// candidate (2.52) was found, so the candidate is used. A candidate the solver
    /// proved optimal is not a fallback.
    pub fallback: bool,
    /// The plan is the candidate (2.52): a fallback, or proven optimal.
    pub candidate: bool,
    pub solve_time: f64,
    pub binaries: usize,
    pub lp_iterations: i64,
}

/// The online part of Algorithm 2.2: builds and solves `P_VH(x(k))` each step.
pub struct VhController {
    pub design: VhDesign,
    pub settings: MilpSettings,
    previous: Option<(VhPlan, DVector<f64>)>,
    /// A first step solved elsewhere for this start state (Monte Carlo runs share it).
    first: Option<(DVector<f64>, VhStep)>,
}

impl VhController {
    pub fn new(design: VhDesign, settings: MilpSettings) -> Self {
        Self {
            design,
            settings,
            previous: None,
            first: None,
        }
    }

    /// As [`VhController::new`], with the first step from `x0` already solved (runs
    /// from the same start share the deterministic first solve).
    pub fn with_first(
        design: VhDesign,
        settings: MilpSettings,
        x0: DVector<f64>,
        first: VhStep,
    ) -> Self {
        Self {
            first: Some((x0, first)),
            ..Self::new(design, settings)
        }
    }

    /// True when `x` is in the target `Q` (Algorithm 2.2 step 1).
    pub fn reached(&self, x: &DVector<f64>) -> bool {
        self.design.spec.target.contains(x, 1e-9)
    }

    /// Steps 2–3: solves from `x`; the first step uses the first feasible point when
    /// `first_feasible` is set in the settings. Errors if the problem is infeasible
    /// (at the first step: no robustly feasible start; later, only by numerics).
    pub fn step(&mut self, x: &DVector<f64>) -> Result<VhStep> {
        if let Some((x0, first)) = self.first.take() {
            if self.previous.is_none() && &x0 == x {
                self.previous = Some((first.plan.clone(), x.clone()));
                return Ok(first);
            }
        }
        let mut milp = Milp::new();
        let lay = add_vehicle(&mut milp, &self.design, x)?;
        let start = match &self.previous {
            Some((plan, x_prev)) => {
                let mut pt = vec![0.0; milp.num_vars()];
                candidate_into(&self.design, &lay, plan, x_prev, x, &mut pt).then_some(pt)
            }
            None => None,
        };
        if let Some(pt) = &start {
            let cost = milp.objective(pt);
            bound_arrival(&mut milp, &lay, cost);
        }
        let sol = solve_milp_from(&milp, &self.settings, start.as_deref())?;
        if !sol.status.has_solution() {
            return Err(MpcError::Solver {
                context: "variable-horizon MPC".into(),
                status: format!("{:?} ({})", sol.status, sol.detail),
            });
        }
        let plan = plan_of(&self.design, &lay, &sol.x);
        self.previous = Some((plan.clone(), x.clone()));
        Ok(VhStep {
            plan,
            status: sol.status,
            fallback: sol.fell_back(),
            candidate: sol.start_kept,
            solve_time: sol.solve_time,
            binaries: milp.num_integers(),
            lp_iterations: sol.lp_iterations,
        })
    }
}

/// Arrivals whose time alone costs more than `cost` (a feasible plan's, e.g. the
/// candidate's) cannot be optimal: their binaries are fixed to 0. The cost is at least
/// `(j + 1)` for arrival `j`.
pub(crate) fn bound_arrival(m: &mut Milp, lay: &Layout, cost: f64) {
    for j in 0..=lay.n {
        if (j + 1) as f64 > cost + 1e-9 {
            m.set_upper(lay.b(j), 0.0);
        }
    }
}

/// The plan a MILP point holds for the vehicle at `lay`.
pub(crate) fn plan_of(d: &VhDesign, lay: &Layout, point: &[f64]) -> VhPlan {
    let arrival = (0..=lay.n)
        .max_by(|&a, &b| point[lay.b(a)].total_cmp(&point[lay.b(b)]))
        .expect("N >= 1");
    let faces = lay
        .c0
        .iter()
        .enumerate()
        .map(|(o, &(_, nf))| {
            (1..=lay.n)
                .map(|j| (0..nf).map(|f| point[lay.c(o, j, f)]).collect())
                .collect()
        })
        .collect();
    let mut cost = (arrival + 1) as f64;
    if let Some(s0) = lay.s0 {
        cost += d.spec.gamma * point[s0..s0 + (lay.n + 1) * lay.nu].iter().sum::<f64>();
    }
    VhPlan {
        arrival,
        u: (0..=lay.n)
            .map(|j| DVector::from_fn(lay.nu, |i, _| point[lay.u(j, i)]))
            .collect(),
        x: (0..=lay.n + 1)
            .map(|j| DVector::from_fn(lay.nx, |i, _| point[lay.x(j, i)]))
            .collect(),
        faces,
        cost,
    }
}

/// Appends one vehicle's part of the MILP `P_VH(x)` of Section 2.6.3 (its columns,
/// dynamics, constraints, target, obstacles and cost) to `m`.
pub(crate) fn add_vehicle(m: &mut Milp, d: &VhDesign, x: &DVector<f64>) -> Result<Layout> {
    {
        let sys = &d.spec.system;
        let (nx, nu, n) = (sys.nx(), sys.nu(), d.spec.horizon);
        if x.len() != nx {
            return Err(dim_err("state", nx, x.len()));
        }
        let inf = f64::INFINITY;
        let x0 = m.num_vars();
        for j in 0..=n + 1 {
            for i in 0..nx {
                if j == 0 {
                    m.var(0.0, x[i], x[i]);
                } else {
                    m.var(0.0, -inf, inf);
                }
            }
        }
        let (lo, hi) = &d.input_box;
        let u0 = m.num_vars();
        for _ in 0..=n {
            for i in 0..nu {
                m.var(0.0, lo[i], hi[i]);
            }
        }
        let gamma = d.spec.gamma;
        let s0 = (gamma > 0.0).then(|| {
            let s0 = m.num_vars();
            for _ in 0..=n {
                for _ in 0..nu {
                    m.var(gamma, 0.0, inf);
                }
            }
            s0
        });
        let b0 = m.num_vars();
        let tp = &d.spec.target.p;
        for j in 0..=n {
            let b = m.binary((j + 1) as f64);
            // an arrival whose target the reachable set cannot meet is impossible
            let unreachable = (0..tp.nrows()).any(|i| {
                let a = tp.row(i).transpose();
                -d.reach_max(x, &(-a), None, j + 1) > d.target_offsets[j + 1][i] + 1e-9
            });
            if unreachable {
                m.set_upper(b, 0.0);
            }
        }
        let mut c0 = Vec::new();
        if let Some(obs) = &d.spec.obstacles {
            for o in &obs.list {
                let start = m.num_vars();
                for _ in 1..=n {
                    for _ in 0..o.p.nrows() {
                        m.binary(0.0);
                    }
                }
                c0.push((start, o.p.nrows()));
            }
        }
        let mut lay = Layout {
            nx,
            nu,
            n,
            x0,
            u0,
            s0,
            b0,
            c0,
            shared: Vec::new(),
        };
        // dynamics (2.50a)
        for j in 0..=n {
            for r in 0..nx {
                let mut t = vec![(lay.x(j + 1, r), 1.0)];
                for c in 0..nx {
                    t.push((lay.x(j, c), -sys.a[(r, c)]));
                }
                for c in 0..nu {
                    t.push((lay.u(j, c), -sys.b[(r, c)]));
                }
                m.equal(&t, 0.0);
            }
        }
        // ‖u‖₁ slacks
        if let Some(s0) = lay.s0 {
            for j in 0..=n {
                for i in 0..nu {
                    let s = s0 + j * nu + i;
                    m.ge(&[(s, 1.0), (lay.u(j, i), -1.0)], 0.0);
                    m.ge(&[(s, 1.0), (lay.u(j, i), 1.0)], 0.0);
                }
            }
        }
        m.equal(&(0..=n).map(|j| (lay.b(j), 1.0)).collect::<Vec<_>>(), 1.0);
        // y(j) ∈ Y(j), relaxed after the arrival; the input rows also hard, untightened
        let p = &d.spec.constraints.p;
        let pc = p * &sys.c;
        let pd = p * &sys.d;
        for j in 0..=n {
            for i in 0..p.nrows() {
                let a = pc.row(i).transpose();
                let bu = pd.row(i).transpose();
                let mut t: Vec<(usize, f64)> = (0..nx).map(|c| (lay.x(j, c), a[c])).collect();
                t.extend((0..nu).map(|c| (lay.u(j, c), bu[c])));
                let bound = d.outputs.offsets[j][i];
                if d.input_rows.contains(&i) {
                    m.le(&t, d.spec.constraints.q[i]);
                }
                if j == 0 {
                    m.le(&t, bound);
                } else {
                    let big = big_m(d.reach_max(x, &a, Some(&bu), j), bound);
                    // + M Σ_{n<j} b(n)
                    t.extend((0..j).map(|k| (lay.b(k), -big)));
                    m.le(&t, bound);
                }
            }
        }
        // x(j+1) ∈ Q(j+1) if b(j) = 1 (2.50e)
        let tp = &d.spec.target.p;
        for j in 0..=n {
            for i in 0..tp.nrows() {
                let a = tp.row(i).transpose();
                let bound = d.target_offsets[j + 1][i];
                let big = big_m(d.reach_max(x, &a, None, j + 1), bound);
                let mut t: Vec<(usize, f64)> = (0..nx).map(|c| (lay.x(j + 1, c), a[c])).collect();
                t.push((lay.b(j), big));
                m.le(&t, bound + big);
            }
        }
        // obstacles at steps 1..N: some face g_fᵀ z(j) ≥ h_f(j), unless after the arrival
        if let Some(obs) = &d.spec.obstacles {
            for (o, poly) in obs.list.iter().enumerate() {
                for j in 1..=n {
                    let mut pick = Vec::new();
                    for f in 0..poly.p.nrows() {
                        let g = (poly.p.row(f) * &obs.map).transpose();
                        let h = d.obstacle_offsets[o][j][f];
                        // M ≥ h − min gᵀz(j) = h + max (−g)ᵀ z(j)
                        let big = big_m(d.reach_max(x, &(-&g), None, j), -h);
                        let cf = lay.c(o, j, f);
                        // gᵀz ≥ h − M(1 − c) − M Σ_{n<j} b(n)
                        let mut t: Vec<(usize, f64)> =
                            (0..nx).map(|c| (lay.x(j, c), g[c])).collect();
                        t.push((cf, -big));
                        t.extend((0..j).map(|k| (lay.b(k), big)));
                        m.ge(&t, h - big);
                        pick.push((cf, 1.0));
                    }
                    m.ge(&pick, 1.0);
                }
                // between samples: a face shared by consecutive steps keeps the straight
                // path between them out of the obstacle (a half-space is convex); the
                // face of step 1 must hold already for the current position
                let faces = poly.p.nrows();
                let z0 = &obs.map * x;
                let now: Vec<(usize, f64)> = (0..faces)
                    .filter(|&f| (poly.p.row(f) * &z0)[0] >= d.obstacle_offsets[o][0][f] - 1e-9)
                    .map(|f| (lay.c(o, 1, f), 1.0))
                    .collect();
                m.ge(&now, 1.0);
                for j in 1..n {
                    let mut any = Vec::with_capacity(faces);
                    for f in 0..faces {
                        let sh = m.var(0.0, 0.0, 1.0);
                        let (a, b) = (lay.c(o, j, f), lay.c(o, j + 1, f));
                        m.le(&[(sh, 1.0), (a, -1.0)], 0.0);
                        m.le(&[(sh, 1.0), (b, -1.0)], 0.0);
                        any.push((sh, 1.0));
                        lay.shared.push((sh, a, b));
                    }
                    m.ge(&any, 1.0);
                }
            }
        }
        Ok(lay)
    }
}

/// Writes the candidate (2.52) from the previous plan into this vehicle's columns of a
/// MILP point: the plan shifted by one step, arrival one sooner, inputs corrected by
/// `K(j) L(j) w` up to the arrival, face choices shifted. False when there is none (the
/// previous plan arrived).
pub(crate) fn candidate_into(
    d: &VhDesign,
    lay: &Layout,
    plan: &VhPlan,
    x_prev: &DVector<f64>,
    x: &DVector<f64>,
    pt: &mut [f64],
) -> bool {
    let sys = &d.spec.system;
    if plan.arrival == 0 {
        return false;
    }
    let w = x - (&sys.a * x_prev + &sys.b * &plan.u[0]);
    let arrival = plan.arrival - 1;
    let n = lay.n;
    let mut xs = x.clone();
    for j in 0..=n {
        let mut u = if j < n {
            plan.u[j + 1].clone()
        } else {
            DVector::zeros(lay.nu)
        };
        if j <= arrival {
            u += &d.policy.gains[j] * &d.transitions[j] * &w;
        }
        for i in 0..lay.nx {
            pt[lay.x(j, i)] = xs[i];
        }
        for i in 0..lay.nu {
            pt[lay.u(j, i)] = u[i];
            if let Some(s0) = lay.s0 {
                pt[s0 + j * lay.nu + i] = u[i].abs();
            }
        }
        xs = &sys.a * &xs + &sys.b * &u;
    }
    for i in 0..lay.nx {
        pt[lay.x(n + 1, i)] = xs[i];
    }
    for j in 0..=n {
        pt[lay.b(j)] = if j == arrival { 1.0 } else { 0.0 };
    }
    for (o, &(_, faces)) in lay.c0.iter().enumerate() {
        for j in 1..=n {
            // step j of the candidate is step j + 1 of the plan (the last one repeats)
            let from = (j + 1).min(n);
            for f in 0..faces {
                pt[lay.c(o, j, f)] = plan.faces[o][from - 1][f];
            }
        }
    }
    for &(sh, a, b) in &lay.shared {
        pt[sh] = pt[a].min(pt[b]);
    }
    true
}

/// One closed-loop run of Algorithm 2.2 on `x+ = A x + B u + w`.
#[derive(Debug, Clone, PartialEq)]
pub struct VhRun {
    pub states: Vec<DVector<f64>>,
    pub controls: Vec<DVector<f64>>,
    /// `J*(x(k))` of each solve.
    pub costs: Vec<f64>,
    pub arrivals: Vec<usize>,
    pub solve_times: Vec<f64>,
    /// The step at which `x(k) ∈ Q` (Algorithm 2.2 step 1).
    pub reached_at: Option<usize>,
    pub infeasible_at: Option<usize>,
    /// Steps whose true output left `Y`.
    pub true_violations: usize,
    /// Steps at which the true position was inside an obstacle (deeper than the tolerance).
    pub obstacle_violations: usize,
    /// Steps whose straight path to the next sample entered an obstacle.
    pub path_incursions: usize,
    pub fallbacks: usize,
    /// Steps whose plan was the candidate (fallbacks and candidates proven optimal).
    pub candidate_steps: usize,
}

impl VhRun {
    /// Largest `J*(k+1) − J*(k) + λ` (≤ 0 means the cost fell by at least λ, (2.58)).
    pub fn worst_cost_decrease(&self, lambda: f64) -> f64 {
        self.costs
            .windows(2)
            .map(|c| c[1] - c[0] + lambda)
            .fold(f64::NEG_INFINITY, f64::max)
    }
}

/// Depth of `z` inside polytope `o` (> 0 inside: the distance-like margin of the
/// least-violated face).
pub fn inside_depth(o: &HPolytope, z: &DVector<f64>) -> f64 {
    (&o.q - &o.p * z)
        .iter()
        .zip(o.p.row_iter())
        .map(|(s, r)| s / r.norm().max(f64::MIN_POSITIVE))
        .fold(f64::INFINITY, f64::min)
}

/// Runs Algorithm 2.2 from `x0` for at most `max_steps` steps, with disturbances drawn
/// from `W` by `mode` and `seed`. The first solve uses `first_settings` (e.g. first
/// feasible), the others `settings`; `first` is that first step if already solved.
#[allow(clippy::too_many_arguments)]
pub fn simulate_vh(
    design: &VhDesign,
    x0: &DVector<f64>,
    max_steps: usize,
    mode: SampleMode,
    seed: u64,
    first_settings: MilpSettings,
    settings: MilpSettings,
    first: Option<&VhStep>,
) -> Result<VhRun> {
    use rand::SeedableRng;
    let sys = &design.spec.system;
    let sampler = SetSampler::new(&design.spec.disturbance, mode)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut ctl = match first {
        Some(f) => VhController::with_first(design.clone(), first_settings, x0.clone(), f.clone()),
        None => VhController::new(design.clone(), first_settings),
    };
    let mut x = x0.clone();
    let mut run = VhRun {
        states: vec![x.clone()],
        controls: Vec::new(),
        costs: Vec::new(),
        arrivals: Vec::new(),
        solve_times: Vec::new(),
        reached_at: None,
        infeasible_at: None,
        true_violations: 0,
        obstacle_violations: 0,
        path_incursions: 0,
        fallbacks: 0,
        candidate_steps: 0,
    };
    let y = OutputConstraints::polytopic(design.spec.constraints.clone());
    for k in 0..max_steps {
        if ctl.reached(&x) {
            run.reached_at = Some(k);
            break;
        }
        let step = match ctl.step(&x) {
            Ok(s) => s,
            Err(_) => {
                run.infeasible_at = Some(k);
                break;
            }
        };
        ctl.settings = settings;
        let u = step.plan.u[0].clone();
        if y.violated(&sys.output(&x, &u), crate::simulate::VIOLATION_TOL) {
            run.true_violations += 1;
        }
        if let Some(obs) = &design.spec.obstacles {
            let z = &obs.map * &x;
            if obs
                .list
                .iter()
                .any(|o| inside_depth(o, &z) > crate::simulate::VIOLATION_TOL)
            {
                run.obstacle_violations += 1;
            }
        }
        run.costs.push(step.plan.cost);
        run.arrivals.push(step.plan.arrival);
        run.solve_times.push(step.solve_time);
        run.fallbacks += usize::from(step.fallback);
        run.candidate_steps += usize::from(step.candidate);
        let next = &sys.a * &x + &sys.b * &u + sampler.sample(&mut rng);
        if let Some(obs) = &design.spec.obstacles {
            let (z0, z1) = (&obs.map * &x, &obs.map * &next);
            let cut = (1..20).any(|t| {
                let z = &z0 + (&z1 - &z0) * (t as f64 / 20.0);
                obs.list
                    .iter()
                    .any(|o| inside_depth(o, &z) > crate::simulate::VIOLATION_TOL)
            });
            run.path_incursions += usize::from(cut);
        }
        x = next;
        run.controls.push(u);
        run.states.push(x.clone());
    }
    if run.reached_at.is_none() && run.infeasible_at.is_none() && ctl.reached(&x) {
        run.reached_at = Some(run.controls.len());
    }
    Ok(run)
}
