//! Which solver runs an online problem: the dense active-set method for small strictly
//! convex QPs, clarabel for the rest (LPs, SOCPs, large or sparse problems), or the user's
//! choice.

use super::{
    ActiveSetSolver, ClarabelSolver, Cone, ConicProblem, ConicSolution, ConicSolver, SolverSettings,
};
use crate::error::Result;
use std::fmt;
use std::str::FromStr;

/// The user's choice of online solver (`[solver] kind` in a scenario, `--solver` on the
/// command line). Offline design work always uses clarabel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SolverKind {
    /// The active-set solver where it applies and is faster ([`SolverKind::chosen_for`]),
    /// clarabel otherwise.
    #[default]
    Auto,
    /// The dense dual active-set solver; a problem it cannot take is an error.
    ActiveSet,
    /// clarabel's interior-point method.
    Clarabel,
}

/// Largest number of variables for which `Auto` picks the dense active-set solver.
/// Measured (`cargo bench -p mpc --bench mpc_step -- crossover`, `--bench team_step`,
/// 2-vCPU VM): the dense solver is faster at every size we ran, from the §2.5.1 QP
/// (11 variables: 4.4 µs against clarabel's 75 µs) through N = 160 (161 variables, 964
/// rows: 0.17 ms against 51 ms; clarabel's sparse formulation of it, 483 variables,
/// 2.3 ms) to the 24-mass centralized P_C (240 variables: 36 ms against 77 ms). It
/// keeps `Mᵀ` dense (n·m numbers) and every working-set change costs O(n·m), so past the
/// largest size measured `Auto` stays with clarabel's sparse factorisation.
pub const AUTO_ACTIVE_SET_MAX_VARS: usize = 250;

impl SolverKind {
    /// The names accepted in scenarios and on the command line.
    pub const NAMES: [&'static str; 3] = ["auto", "active-set", "clarabel"];

    /// The solver `Auto` (or the forced kind) uses on `problem`: the active-set solver for
    /// a QP with only linear rows, a positive definite Hessian and at most
    /// `AUTO_ACTIVE_SET_MAX_VARS` variables.
    pub fn chosen_for(self, problem: &ConicProblem) -> SolverKind {
        match self {
            SolverKind::Auto => {
                let linear_rows = problem
                    .cones
                    .iter()
                    .all(|c| !matches!(c, Cone::SecondOrder(k) if *k > 0));
                let has_hessian = !problem.p.entries.is_empty();
                if linear_rows && has_hessian && problem.num_vars() <= AUTO_ACTIVE_SET_MAX_VARS {
                    SolverKind::ActiveSet
                } else {
                    SolverKind::Clarabel
                }
            }
            forced => forced,
        }
    }
}

impl fmt::Display for SolverKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SolverKind::Auto => "auto",
            SolverKind::ActiveSet => "active-set",
            SolverKind::Clarabel => "clarabel",
        })
    }
}

/// For command-line flags (scenario files go through serde, whose message names the
/// accepted values too).
impl FromStr for SolverKind {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "auto" => Ok(SolverKind::Auto),
            "active-set" => Ok(SolverKind::ActiveSet),
            "clarabel" => Ok(SolverKind::Clarabel),
            other => Err(format!(
                "unknown solver `{other}`: expected one of {}",
                Self::NAMES.join(", ")
            )),
        }
    }
}

/// The online solver [`SolverSettings::kind`] selects, set up on one problem.
pub enum AnySolver {
    /// Dense dual active-set.
    ActiveSet(Box<ActiveSetSolver>),
    /// clarabel.
    Clarabel(Box<ClarabelSolver>),
}

impl AnySolver {
    /// Sets up the solver `settings.kind` selects for `problem`. Under `Auto`, a QP the
    /// active-set solver refuses (a Hessian that is only semidefinite) goes to clarabel;
    /// a forced `ActiveSet` reports why it cannot take the problem.
    pub fn new(problem: &ConicProblem, settings: &SolverSettings) -> Result<Self> {
        match settings.kind.chosen_for(problem) {
            SolverKind::ActiveSet => match ActiveSetSolver::new(problem, settings) {
                Ok(s) => Ok(AnySolver::ActiveSet(Box::new(s))),
                Err(e) if settings.kind == SolverKind::ActiveSet => Err(e),
                Err(_) => Ok(AnySolver::Clarabel(Box::new(ClarabelSolver::new(
                    problem, settings,
                )?))),
            },
            _ => Ok(AnySolver::Clarabel(Box::new(ClarabelSolver::new(
                problem, settings,
            )?))),
        }
    }

    /// The solver actually running (never `Auto`).
    pub fn kind(&self) -> SolverKind {
        match self {
            AnySolver::ActiveSet(_) => SolverKind::ActiveSet,
            AnySolver::Clarabel(_) => SolverKind::Clarabel,
        }
    }
}

impl ConicSolver for AnySolver {
    fn update_b(&mut self, b: &[f64]) -> Result<()> {
        match self {
            AnySolver::ActiveSet(s) => s.update_b(b),
            AnySolver::Clarabel(s) => s.update_b(b),
        }
    }
    fn update_q(&mut self, q: &[f64]) -> Result<()> {
        match self {
            AnySolver::ActiveSet(s) => s.update_q(q),
            AnySolver::Clarabel(s) => s.update_q(q),
        }
    }
    fn set_time_limit(&mut self, seconds: f64) -> Result<()> {
        match self {
            AnySolver::ActiveSet(s) => s.set_time_limit(seconds),
            AnySolver::Clarabel(s) => s.set_time_limit(seconds),
        }
    }
    fn solve(&mut self) -> ConicSolution {
        match self {
            AnySolver::ActiveSet(s) => s.solve(),
            AnySolver::Clarabel(s) => s.solve(),
        }
    }
}
