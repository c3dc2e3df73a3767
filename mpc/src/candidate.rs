//! The candidate solution (2.15) that proves robust feasibility (Theorem 2.1), used as
//! the anytime fallback of Remark 2.4, and a checker for plan feasibility.

use crate::cost::StageCost;
use crate::design::RobustDesign;
use crate::error::{MpcError, Result, TerminalCheck};
use crate::problem::Plan;
use crate::solver::{solve_offline, Cone, ConicProblem, OfflineResult, Triplets};
use crate::terminal::TerminalLaw;
use nalgebra::{DMatrix, DVector};

/// Absolute tolerance for "a plan satisfies the constraints": solutions are accurate to
/// the solver's 1e-8 and candidates inherit that error, so 1e-6 separates round-off
/// from genuine violation with a wide margin.
pub const FEASIBILITY_TOL: f64 = 1e-6;

/// Candidate plan for time k+1 from the plan made at time k and the new state (2.15):
/// `ũ(j) = u*(j+1) + K(j) L(j) w`, `ũ(N) = κ(x̃(N))`, with `w = x(k+1) − x*(k+1|k)` the
/// realised disturbance; states follow the nominal model from `x(k+1)`, which equals
/// (2.15c) by linearity.
pub fn candidate_solution(
    design: &RobustDesign,
    cost: &StageCost,
    previous: &Plan,
    x_next: &DVector<f64>,
) -> Result<Plan> {
    let n = design.horizon;
    if x_next.len() != design.system.nx() {
        return Err(crate::error::dim_err(
            "measured state",
            design.system.nx(),
            x_next.len(),
        ));
    }
    if previous.u.len() != n + 1 || previous.x.len() != n + 2 {
        return Err(MpcError::Design(format!(
            "previous plan has {} inputs, horizon needs {}",
            previous.u.len(),
            n + 1
        )));
    }
    let w = x_next - &previous.x[1];
    let sys = &design.system;
    let mut u = Vec::with_capacity(n + 1);
    let mut x = x_next.clone();
    for j in 0..n {
        let uj = &previous.u[j + 1] + &design.policy.gains[j] * (&design.transitions[j] * &w);
        x = sys.step(&x, &uj);
        u.push(uj);
    }
    let un = match &design.terminal.law {
        TerminalLaw::Zero => DVector::zeros(sys.nu()),
        TerminalLaw::Linear(k) => k * &x,
        TerminalLaw::Implicit => terminal_control(design, &x)?,
    };
    u.push(un);
    Ok(Plan::from_inputs(design, cost, x_next, u))
}

/// A control `u` with `A x + B u ∈ X_F` and `C x + D u ∈ Y(N)`: the terminal law κ(x)
/// of (2.14), which exists for `x ∈ R` but is not known in closed form.
pub fn terminal_control(design: &RobustDesign, x: &DVector<f64>) -> Result<DVector<f64>> {
    let sys = &design.system;
    let nu = sys.nu();
    let out = &design.outputs;
    let last = out.len() - 1;
    let tf = &design.terminal;
    let ax = &sys.a * x;
    let cx = &sys.c * x;
    let mut zero_rows = Vec::new();
    let mut ineq_rows = Vec::new();
    // X_F inequalities and equalities on A x + B u
    let fb = &tf.polytope.p * &sys.b;
    let fr = &tf.polytope.q - &tf.polytope.p * &ax;
    for i in 0..fb.nrows() {
        ineq_rows.push((fb.row(i).transpose(), fr[i]));
    }
    let eb = &tf.polytope.e * &sys.b;
    let er = &tf.polytope.f - &tf.polytope.e * &ax;
    for i in 0..eb.nrows() {
        zero_rows.push((eb.row(i).transpose(), er[i]));
    }
    let pd = &**out.rows * &sys.d;
    let pr = &out.offsets[last] - &**out.rows * &cx;
    for i in 0..pd.nrows() {
        ineq_rows.push((pd.row(i).transpose(), pr[i]));
    }
    // second-order cones: Y(N)'s on C x + D u and X_F's on A x + B u, as (r, S_v u + s_x)
    let mut cone_blocks: Vec<(f64, DMatrix<f64>, DVector<f64>)> = Vec::new();
    for (sel, &r) in out.soc_selectors.iter().zip(&out.soc_radii[last]) {
        cone_blocks.push((r, sel * &sys.d, sel * &cx));
    }
    for (t, r) in &tf.cones {
        cone_blocks.push((*r, t * &sys.b, t * &ax));
    }
    let m = zero_rows.len()
        + ineq_rows.len()
        + cone_blocks.iter().map(|c| c.1.nrows() + 1).sum::<usize>();
    let mut a = Triplets::new(m, nu);
    let mut b = Vec::with_capacity(m);
    for (r, (g, h)) in zero_rows.iter().chain(ineq_rows.iter()).enumerate() {
        for c in 0..nu {
            a.push(r, c, g[c]);
        }
        b.push(*h);
    }
    let mut cones = vec![Cone::Zero(zero_rows.len()), Cone::Nonneg(ineq_rows.len())];
    let mut r0 = zero_rows.len() + ineq_rows.len();
    for (rad, sv, sx) in &cone_blocks {
        b.push(*rad);
        a.add_dense(r0 + 1, 0, &(-sv));
        b.extend(sx.iter());
        cones.push(Cone::SecondOrder(sv.nrows() + 1));
        r0 += sv.nrows() + 1;
    }
    let problem = ConicProblem {
        p: Triplets::new(nu, nu),
        q: vec![0.0; nu],
        a,
        b,
        cones,
    };
    match solve_offline(&problem, "terminal law κ(x) (2.14)")? {
        OfflineResult::Optimal { x, .. } => Ok(DVector::from_vec(x)),
        _ => Err(MpcError::TerminalInadmissible(
            TerminalCheck::NotControlInvariant,
        )),
    }
}

/// Largest violation of the constraints (2.7c)–(2.7e) by `plan` for measured state `x`:
/// initial state, `y(k+j|k) ∈ Y(j)`, `x(k+N+1|k) ∈ X_F`. Dynamics hold by construction.
pub fn plan_violation(design: &RobustDesign, plan: &Plan, x: &DVector<f64>) -> f64 {
    violation_with(design, plan, x, None)
}

/// Largest violation of the DMPC subproblem (4.11): initial state,
/// `y_p(j) + ỹ_p(j) ∈ Y_p(j)` with the others' outputs `offsets` ỹ_p(j), terminal set.
pub fn offset_violation(
    design: &RobustDesign,
    plan: &Plan,
    x: &DVector<f64>,
    offsets: &[DVector<f64>],
) -> f64 {
    violation_with(design, plan, x, Some(offsets))
}

fn violation_with(
    design: &RobustDesign,
    plan: &Plan,
    x: &DVector<f64>,
    offsets: Option<&[DVector<f64>]>,
) -> f64 {
    let mut v = (&plan.x[0] - x).amax();
    for (j, y) in plan.y.iter().enumerate() {
        v = v.max(match offsets {
            Some(o) => design.outputs.violation(j, &(y + &o[j])),
            None => design.outputs.violation(j, y),
        });
    }
    v.max(
        design
            .terminal
            .violation(plan.x.last().expect("terminal state")),
    )
}
