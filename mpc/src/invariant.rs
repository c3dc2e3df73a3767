//! Invariant sets and the graphical proof of robustness (thesis Remark 2.2, Sections
//! 2.5.3 and 2.5.4).
//!
//! - [`robust_pre`]: the robust one-step set `Pre(Ω) = {x : ∃u, (x, u) ∈ Z, A x + B u + w ∈
//!   Ω ∀ w ∈ W}`, by a Pontryagin difference and one projection.
//! - [`mrci`]: the maximal robust control invariant set C∞ admissible in an output set
//!   (terminal set I of Section 2.5.3: the largest R satisfying (2.14) for any κ), by
//!   `Ω(k+1) = Pre(Ω(k)) ∩ Ω(k)`.
//! - [`mrpi`]/[`mroa`]: the maximal robust positively invariant set of a closed loop
//!   `x⁺ = A_cl x + w` admissible in `C_cl x ∈ Y` — for `A + B K`, `C + D K` the maximal
//!   robust output admissible set (terminal set II, as Chisci et al.), and X_L of Fig.
//!   2-11.
//!
//! The graphical proof of a whole design (X_feas, K_feas, X_next) is
//! [`crate::feasible`], an analysis after the design.
//!
//! Every recursion stops when `Ω(k) ⊆ Ω(k+1)` (then both are equal: the set is finitely
//! determined), errs when a set becomes empty, and errs when `max_iterations` pass first.
//! Every set returned is minimal (redundant rows removed).

use crate::error::{dim_err, MpcError, Result, SetError};
use crate::linalg::hstack;
use crate::sets::{ConvexSet, HPolytope};
use nalgebra::DMatrix;

/// Tolerance of the convergence test `Ω(k) ⊆ Ω(k+1)`, relative to each row's scale
/// `‖p_i‖ + |q_i|` (the offline LPs are accurate to about 1e-9 relative).
pub const INVARIANCE_TOL: f64 = 1e-7;

/// An invariant set and how many recursion steps found it.
#[derive(Debug, Clone, PartialEq)]
pub struct InvariantSet {
    /// The invariant set (minimal H-representation).
    pub set: HPolytope,
    /// Recursion steps `k` at which `Ω(k) ⊆ Ω(k+1)` first held.
    pub iterations: usize,
}

/// The robust one-step set of Ω for `x⁺ = A x + B u + w`, `w ∈ W`, with state–input
/// pairs restricted to `Z ⊂ R^{nx+nu}`.
pub fn robust_pre(
    omega: &HPolytope,
    z: &HPolytope,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    w: &ConvexSet,
) -> Result<HPolytope> {
    let (nx, nu) = (a.nrows(), b.ncols());
    check_system(a, b, None)?;
    if z.dim() != nx + nu || omega.dim() != nx {
        return Err(dim_err(
            "Pre-set operands (Ω in x, Z in (x, u))",
            format!("{nx}, {}", nx + nu),
            format!("{}, {}", omega.dim(), z.dim()),
        ));
    }
    let shrunk = omega.pontryagin_difference(w)?;
    let ab = hstack(&[a, b]);
    z.intersect(&shrunk.preimage(&ab)?)?
        .project(&(0..nx).collect::<Vec<_>>())
}

/// Shapes of `A` (square), `B` (same rows) and, if given, `C`, `D` against the output
/// dimension.
fn check_system(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    cd: Option<(&DMatrix<f64>, &DMatrix<f64>, usize)>,
) -> Result<()> {
    let nx = a.nrows();
    if a.ncols() != nx || b.nrows() != nx {
        return Err(dim_err(
            "A (square) and B (same rows)",
            format!("{nx}x{nx}, {nx}xnu"),
            format!("{}x{}, {}x{}", a.nrows(), a.ncols(), b.nrows(), b.ncols()),
        ));
    }
    if let Some((c, d, ny)) = cd {
        if c.nrows() != ny || d.nrows() != ny || c.ncols() != nx || d.ncols() != b.ncols() {
            return Err(dim_err(
                "C, D against the output set",
                format!("{ny}x{nx}, {ny}x{}", b.ncols()),
                format!("{}x{}, {}x{}", c.nrows(), c.ncols(), d.nrows(), d.ncols()),
            ));
        }
    }
    Ok(())
}

fn check_empty(set: &HPolytope, what: &str, k: usize) -> Result<()> {
    if set.is_empty()? {
        return Err(MpcError::Set(SetError::InvariantEmpty {
            what: what.to_string(),
            iterations: k,
        }));
    }
    Ok(())
}

/// C∞: the maximal robust control invariant set of `x⁺ = A x + B u + w`, `w ∈ W`,
/// admissible in `C x + D u ∈ Y`.
pub fn mrci(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    d: &DMatrix<f64>,
    y: &HPolytope,
    w: &ConvexSet,
    max_iterations: usize,
) -> Result<InvariantSet> {
    let nx = a.nrows();
    check_system(a, b, Some((c, d, y.dim())))?;
    let z = y.preimage(&hstack(&[c, d]))?;
    let omega = z.project(&(0..nx).collect::<Vec<_>>())?;
    fixed_point(
        omega,
        |omega| {
            robust_pre(omega, &z, a, b, w)?
                .intersect(omega)?
                .remove_redundant()
        },
        "the maximal robust control invariant set",
        "",
        max_iterations,
    )
}

/// Iterates `Ω(k+1) = step(Ω(k))` (a shrinking map) until `Ω(k) ⊆ Ω(k+1)`.
fn fixed_point(
    mut omega: HPolytope,
    step: impl Fn(&HPolytope) -> Result<HPolytope>,
    what: &str,
    hint: &str,
    max_iterations: usize,
) -> Result<InvariantSet> {
    check_empty(&omega, "the admissible set", 0)?;
    for k in 1..=max_iterations {
        let next = step(&omega)?;
        check_empty(&next, what, k)?;
        if next.contains_polytope(&omega, INVARIANCE_TOL)? {
            return Ok(InvariantSet {
                set: next,
                iterations: k,
            });
        }
        omega = next;
    }
    Err(MpcError::Convergence(format!(
        "{what} is not finitely determined within {max_iterations} iterations{hint}"
    )))
}

/// The maximal robust positively invariant set of `x⁺ = A_cl x + w`, `w ∈ W`, admissible
/// in `C_cl x ∈ Y`: `Ω(0) = {x : C_cl x ∈ Y}`, `Ω(k+1) = Ω(k) ∩ {x : A_cl x ∈ Ω(k) ∼ W}`.
pub fn mrpi(
    a_cl: &DMatrix<f64>,
    c_cl: &DMatrix<f64>,
    y: &HPolytope,
    w: &ConvexSet,
    max_iterations: usize,
) -> Result<InvariantSet> {
    if a_cl.nrows() != a_cl.ncols() || c_cl.ncols() != a_cl.nrows() || c_cl.nrows() != y.dim() {
        return Err(dim_err(
            "A_cl (square), C_cl",
            format!("{0}x{0}, {1}x{0}", a_cl.nrows(), y.dim()),
            format!(
                "{}x{}, {}x{}",
                a_cl.nrows(),
                a_cl.ncols(),
                c_cl.nrows(),
                c_cl.ncols()
            ),
        ));
    }
    let omega = y.preimage(c_cl)?.remove_redundant()?;
    fixed_point(
        omega,
        |omega| {
            let step = omega.pontryagin_difference(w)?.preimage(a_cl)?;
            omega.intersect(&step)?.remove_redundant()
        },
        "the maximal robust positively invariant set",
        " (is A_cl stable and the disturbance small enough?)",
        max_iterations,
    )
}

/// Terminal set II: the maximal robust output admissible set for `u = K x`.
#[allow(clippy::too_many_arguments)]
pub fn mroa(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    d: &DMatrix<f64>,
    k: &DMatrix<f64>,
    y: &HPolytope,
    w: &ConvexSet,
    max_iterations: usize,
) -> Result<InvariantSet> {
    check_system(a, b, Some((c, d, y.dim())))?;
    if k.nrows() != b.ncols() || k.ncols() != a.nrows() {
        return Err(dim_err(
            "gain K",
            format!("{}x{}", b.ncols(), a.nrows()),
            format!("{}x{}", k.nrows(), k.ncols()),
        ));
    }
    mrpi(&(a + b * k), &(c + d * k), y, w, max_iterations)
}
