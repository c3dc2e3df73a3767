//! Mixed-integer linear programs (thesis Sections 2.6.3, 4.6): a small builder and the
//! HiGHS backend (`highs` crate), with a time limit, a relative gap, a "first feasible"
//! mode (the thesis initialised with CPLEX's first feasible solution), silent output and
//! the solver status mapped to [`MilpStatus`].
//!
//! HiGHS sizes one thread scheduler per process at its first solve and fails on a later
//! solve asking for a different thread count, so the count is fixed per process
//! ([`MilpSettings::threads`] must agree with the first solve's; a clear error otherwise).
//! The MIP heuristics and presolve are off by default: on the small MILPs of MPC they
//! cost more than they find (`../shared/notes/dependencies.md`: ≈ 5 ms instead of
//! 30–60 ms per solve; presolve: see [`MilpSettings::presolve`]).

use crate::error::{MpcError, Result};
use highs::{HighsModelStatus, RowProblem, Sense};
use std::sync::OnceLock;
use std::time::Instant;

/// One constraint row: `(column, coefficient)` terms and its lower and upper bound.
type Row = (Vec<(usize, f64)>, f64, f64);

/// A MILP `min cᵀx` s.t. `row_lower ≤ A x ≤ row_upper`, `lower ≤ x ≤ upper`, and
/// `x_i ∈ ℤ` for integer columns. Bounds may be infinite.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Milp {
    cost: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    integer: Vec<bool>,
    rows: Vec<Row>,
    /// Constant added to the objective.
    pub offset: f64,
}

impl Milp {
    /// An empty MILP: no columns, no rows, zero offset.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a continuous column; returns its index.
    pub fn var(&mut self, cost: f64, lower: f64, upper: f64) -> usize {
        self.push(cost, lower, upper, false)
    }

    /// Adds a binary column.
    pub fn binary(&mut self, cost: f64) -> usize {
        self.push(cost, 0.0, 1.0, true)
    }

    /// Adds an integer column.
    pub fn integer(&mut self, cost: f64, lower: f64, upper: f64) -> usize {
        self.push(cost, lower, upper, true)
    }

    fn push(&mut self, cost: f64, lower: f64, upper: f64, integer: bool) -> usize {
        self.cost.push(cost);
        self.lower.push(lower);
        self.upper.push(upper);
        self.integer.push(integer);
        self.cost.len() - 1
    }

    /// Adds `lower ≤ Σ coef·x_col ≤ upper` (zero coefficients are dropped).
    pub fn row(&mut self, terms: &[(usize, f64)], lower: f64, upper: f64) {
        let t = terms.iter().copied().filter(|(_, c)| *c != 0.0).collect();
        self.rows.push((t, lower, upper));
    }

    /// `Σ coef·x ≤ upper`.
    pub fn le(&mut self, terms: &[(usize, f64)], upper: f64) {
        self.row(terms, f64::NEG_INFINITY, upper);
    }

    /// `Σ coef·x ≥ lower`.
    pub fn ge(&mut self, terms: &[(usize, f64)], lower: f64) {
        self.row(terms, lower, f64::INFINITY);
    }

    /// `Σ coef·x = value`.
    pub fn equal(&mut self, terms: &[(usize, f64)], value: f64) {
        self.row(terms, value, value);
    }

    /// Number of columns (variables).
    pub fn num_vars(&self) -> usize {
        self.cost.len()
    }
    /// Number of constraint rows.
    pub fn num_rows(&self) -> usize {
        self.rows.len()
    }
    /// Number of integer columns.
    pub fn num_integers(&self) -> usize {
        self.integer.iter().filter(|b| **b).count()
    }

    /// Tightens a column's upper bound (e.g. fixes a binary to 0).
    pub fn set_upper(&mut self, col: usize, upper: f64) {
        self.upper[col] = self.upper[col].min(upper);
        self.lower[col] = self.lower[col].min(self.upper[col]);
    }

    /// Intersects a column's bounds with `[lower, upper]` (e.g. bounds that other rows
    /// imply, stated for the solver's presolve).
    pub fn tighten(&mut self, col: usize, lower: f64, upper: f64) {
        self.lower[col] = self.lower[col].max(lower);
        self.upper[col] = self.upper[col].min(upper);
    }

    /// Fixes a column to `value` (within its bounds; e.g. a binary to 1).
    pub fn fix(&mut self, col: usize, value: f64) {
        self.lower[col] = value;
        self.upper[col] = value;
    }

    /// A column's upper bound.
    pub fn upper(&self, col: usize) -> f64 {
        self.upper[col]
    }

    /// Changes a column's objective coefficient.
    pub fn set_cost(&mut self, col: usize, cost: f64) {
        self.cost[col] = cost;
    }

    /// The objective `cᵀx + offset` of a point.
    pub fn objective(&self, x: &[f64]) -> f64 {
        self.offset + self.cost.iter().zip(x).map(|(c, v)| c * v).sum::<f64>()
    }

    /// Violation of row `k` by `x` (≤ 0: satisfied).
    pub fn row_violation(&self, k: usize, x: &[f64]) -> f64 {
        let (terms, lo, hi) = &self.rows[k];
        let s: f64 = terms.iter().map(|(c, a)| a * x[*c]).sum();
        (lo - s).max(s - hi)
    }

    /// Largest violation of any row, bound or integrality by `x` (≤ `tol` means
    /// feasible to `tol`).
    pub fn max_violation(&self, x: &[f64]) -> f64 {
        let mut v: f64 = 0.0;
        for (i, xi) in x.iter().enumerate() {
            v = v.max(self.lower[i] - xi).max(xi - self.upper[i]);
            if self.integer[i] {
                v = v.max((xi - xi.round()).abs());
            }
        }
        for (terms, lo, hi) in &self.rows {
            let s: f64 = terms.iter().map(|(c, a)| a * x[*c]).sum();
            v = v.max(lo - s).max(s - hi);
        }
        v
    }

    fn validate(&self) -> Result<()> {
        for (i, ((l, u), c)) in self
            .lower
            .iter()
            .zip(&self.upper)
            .zip(&self.cost)
            .enumerate()
        {
            if l.is_nan() || u.is_nan() || l > u || !c.is_finite() {
                return Err(MpcError::Solver {
                    context: "MILP setup".into(),
                    status: format!("column {i}: bounds [{l}, {u}], cost {c}"),
                });
            }
        }
        for (k, (terms, l, u)) in self.rows.iter().enumerate() {
            if l.is_nan() || u.is_nan() || l > u {
                return Err(MpcError::Solver {
                    context: "MILP setup".into(),
                    status: format!("row {k}: bounds [{l}, {u}]"),
                });
            }
            if let Some((c, a)) = terms
                .iter()
                .find(|(c, a)| *c >= self.cost.len() || !a.is_finite())
            {
                return Err(MpcError::Solver {
                    context: "MILP setup".into(),
                    status: format!("row {k}: coefficient {a} on column {c}"),
                });
            }
        }
        Ok(())
    }
}

/// Limits and modes of a MILP solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MilpSettings {
    /// Wall-clock limit, seconds (`f64::INFINITY` for none).
    pub time_limit: f64,
    /// Stop when `(incumbent − bound)/|incumbent|` is at most this.
    pub rel_gap: f64,
    /// Stop when `incumbent − bound` is at most this (below 1 proves optimality for an
    /// integer-valued objective such as minimum time).
    pub abs_gap: f64,
    /// Stop at the first feasible solution (initialisation, as the thesis did).
    pub first_feasible: bool,
    /// HiGHS threads: fixed per process at the first solve (see the module docs).
    pub threads: u32,
    /// Run HiGHS's MIP primal heuristics (off: faster on small MPC problems).
    pub heuristics: bool,
    /// Run HiGHS's presolve. Off by default: on the variable-horizon MILPs of
    /// Section 2.7 a warm-started solve took a median 8 ms (UAV, 181 binaries) and
    /// 17 ms (rendezvous, 21 binaries) without it, 26 and 30 ms with it.
    pub presolve: bool,
}

impl Default for MilpSettings {
    fn default() -> Self {
        Self {
            time_limit: f64::INFINITY,
            rel_gap: 1e-6,
            abs_gap: 1e-6,
            first_feasible: false,
            threads: 1,
            heuristics: false,
            presolve: false,
        }
    }
}

/// Outcome of a MILP solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MilpStatus {
    /// Optimal within the relative gap.
    Optimal,
    /// A feasible incumbent, stopped by the time limit or the first-feasible mode.
    Feasible,
    /// HiGHS proved the problem infeasible.
    Infeasible,
    /// HiGHS reported the problem unbounded (or unbounded-or-infeasible).
    Unbounded,
    /// The time limit ran out before any feasible point was found.
    TimeLimitNoSolution,
    /// HiGHS reported an error.
    Error,
}

impl MilpStatus {
    /// True when the returned point is feasible.
    pub fn has_solution(self) -> bool {
        matches!(self, MilpStatus::Optimal | MilpStatus::Feasible)
    }
}

/// The result of a MILP solve.
#[derive(Debug, Clone, PartialEq)]
pub struct MilpSolution {
    /// How the solve ended.
    pub status: MilpStatus,
    /// The point (empty without a solution).
    pub x: Vec<f64>,
    /// `cᵀx + offset` (NaN without a solution).
    pub objective: f64,
    /// HiGHS's relative MIP gap at the end.
    pub gap: f64,
    /// Wall time of the solve, seconds.
    pub solve_time: f64,
    /// Simplex iterations HiGHS spent (all nodes).
    pub lp_iterations: i64,
    /// What HiGHS said, for messages.
    pub detail: String,
    /// The given start is returned: HiGHS found nothing strictly better. With status
    /// `Optimal` it proved the start optimal (to the gaps); with `Feasible` a limit was
    /// reached first — the anytime fallback.
    pub start_kept: bool,
}

impl MilpSolution {
    /// The anytime fallback was used: a limit was reached and the start was kept.
    pub fn fell_back(&self) -> bool {
        self.start_kept && self.status != MilpStatus::Optimal
    }
}

static THREADS: OnceLock<u32> = OnceLock::new();

/// Solves `problem` with HiGHS.
pub fn solve_milp(problem: &Milp, settings: &MilpSettings) -> Result<MilpSolution> {
    solve_milp_from(problem, settings, None)
}

/// As [`solve_milp`], given a feasible starting point (e.g. the candidate solution of
/// a robust MPC step): HiGHS starts from it as its incumbent, and if it finds nothing
/// better within its limits the start is returned (status `Feasible`, detail
/// "start", [`MilpSolution::start_kept`]): with a limit reached first that is the
/// anytime fallback of Remark 2.4. A start that is not feasible to
/// [`POINT_TOL`] is ignored.
pub fn solve_milp_from(
    problem: &Milp,
    settings: &MilpSettings,
    start: Option<&[f64]>,
) -> Result<MilpSolution> {
    problem.validate()?;
    let start =
        start.filter(|x| x.len() == problem.num_vars() && problem.max_violation(x) <= POINT_TOL);
    let threads = *THREADS.get_or_init(|| settings.threads.max(1));
    if threads != settings.threads.max(1) {
        return Err(MpcError::Solver {
            context: "MILP settings".into(),
            status: format!(
                "HiGHS runs {threads} thread(s) in this process (fixed at its first solve); \
                 asked for {}",
                settings.threads
            ),
        });
    }
    if !(settings.rel_gap >= 0.0 && settings.abs_gap >= 0.0 && settings.time_limit > 0.0) {
        return Err(MpcError::Solver {
            context: "MILP settings".into(),
            status: format!(
                "need rel_gap >= 0 and time_limit > 0, got {} and {}",
                settings.rel_gap, settings.time_limit
            ),
        });
    }
    let start_clock = Instant::now();
    let mut pb = RowProblem::default();
    let cols: Vec<highs::Col> = (0..problem.num_vars())
        .map(|i| {
            pb.add_column_with_integrality(
                problem.cost[i],
                problem.lower[i]..=problem.upper[i],
                problem.integer[i],
            )
        })
        .collect();
    for (terms, lo, hi) in &problem.rows {
        let t: Vec<(highs::Col, f64)> = terms.iter().map(|(c, a)| (cols[*c], *a)).collect();
        pb.add_row(*lo..=*hi, &t);
    }
    let mut model = pb.optimise(Sense::Minimise);
    model.make_quiet();
    let set = |m: &mut highs::Model, name: &str, v: OptionValue| -> Result<()> {
        let r = match v {
            OptionValue::F(x) => m.try_set_option(name, x),
            OptionValue::I(x) => m.try_set_option(name, x),
            OptionValue::B(x) => m.try_set_option(name, x),
        };
        r.map_err(|e| MpcError::Solver {
            context: "MILP settings".into(),
            status: format!("HiGHS option {name}: {e:?}"),
        })
    };
    set(&mut model, "threads", OptionValue::I(threads as i32))?;
    if settings.time_limit.is_finite() {
        set(
            &mut model,
            "time_limit",
            OptionValue::F(settings.time_limit),
        )?;
    }
    set(&mut model, "mip_rel_gap", OptionValue::F(settings.rel_gap))?;
    set(&mut model, "mip_abs_gap", OptionValue::F(settings.abs_gap))?;
    if !settings.presolve {
        model
            .try_set_option("presolve", "off")
            .map_err(|e| MpcError::Solver {
                context: "MILP settings".into(),
                status: format!("HiGHS option presolve: {e:?}"),
            })?;
    }
    if settings.first_feasible {
        set(&mut model, "mip_max_improving_sols", OptionValue::I(1))?;
    }
    if !settings.heuristics {
        set(&mut model, "mip_heuristic_effort", OptionValue::F(0.0))?;
        for h in [
            "mip_heuristic_run_feasibility_jump",
            "mip_heuristic_run_rins",
            "mip_heuristic_run_rens",
            "mip_heuristic_run_root_reduced_cost",
            "mip_heuristic_run_zi_round",
            "mip_heuristic_run_shifting",
        ] {
            set(&mut model, h, OptionValue::B(false))?;
        }
        set(&mut model, "mip_detect_symmetry", OptionValue::B(false))?;
    }
    if let Some(x0) = start {
        // integral columns exactly integral, so HiGHS accepts the point as an incumbent
        let x0: Vec<f64> = x0
            .iter()
            .zip(&problem.integer)
            .map(|(v, int)| if *int { v.round() } else { *v })
            .collect();
        model
            .try_set_solution(Some(&x0), None, None, None)
            .map_err(|e| MpcError::Solver {
                context: "MILP start".into(),
                status: format!("HiGHS: {e:?}"),
            })?;
    }
    let solved = model.try_solve().map_err(|e| MpcError::Solver {
        context: "MILP solve".into(),
        status: format!("HiGHS: {e:?}"),
    })?;
    let hs = solved.status();
    let nodes = solved.simplex_iteration_count();
    let sol = solved.get_solution();
    let x = sol.columns().to_vec();
    // a returned point counts as a solution only if it is feasible to the solver's tolerance
    let feasible_point =
        !x.is_empty() && x.len() == problem.num_vars() && problem.max_violation(&x) <= POINT_TOL;
    let status = match hs {
        HighsModelStatus::Optimal if feasible_point => MilpStatus::Optimal,
        HighsModelStatus::ReachedTimeLimit
        | HighsModelStatus::ReachedSolutionLimit
        | HighsModelStatus::ReachedIterationLimit
        | HighsModelStatus::ObjectiveBound
        | HighsModelStatus::ObjectiveTarget
        | HighsModelStatus::ReachedInterrupt
            if feasible_point =>
        {
            MilpStatus::Feasible
        }
        HighsModelStatus::ReachedTimeLimit => MilpStatus::TimeLimitNoSolution,
        HighsModelStatus::Infeasible => MilpStatus::Infeasible,
        HighsModelStatus::Unbounded | HighsModelStatus::UnboundedOrInfeasible => {
            MilpStatus::Unbounded
        }
        _ => MilpStatus::Error,
    };
    // nothing better than the start: return the start itself
    if let Some(x0) = start {
        let (found, given) = (problem.objective(&x), problem.objective(x0));
        let better = status.has_solution() && found < given - 1e-9 * (1.0 + given.abs());
        if !better && !matches!(status, MilpStatus::Error) {
            return Ok(MilpSolution {
                status: if status == MilpStatus::Optimal {
                    MilpStatus::Optimal
                } else {
                    MilpStatus::Feasible
                },
                start_kept: true,
                objective: problem.objective(x0),
                x: x0.to_vec(),
                gap: solved.mip_gap(),
                solve_time: start_time(&start_clock),
                lp_iterations: nodes,
                detail: format!("start ({hs:?})"),
            });
        }
    }
    let has = status.has_solution();
    Ok(MilpSolution {
        status,
        objective: if has { problem.objective(&x) } else { f64::NAN },
        x: if has { x } else { Vec::new() },
        gap: solved.mip_gap(),
        solve_time: start_time(&start_clock),
        lp_iterations: nodes,
        detail: format!("{hs:?}"),
        start_kept: false,
    })
}

/// A HiGHS point counts as feasible when no row, bound or integrality is violated by
/// more than this (HiGHS's own primal feasibility tolerance is 1e-7; its MIP
/// integrality tolerance 1e-6).
pub const POINT_TOL: f64 = 1e-5;

fn start_time(t: &Instant) -> f64 {
    t.elapsed().as_secs_f64()
}

enum OptionValue {
    F(f64),
    I(i32),
    B(bool),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_milp_is_solved_exactly() {
        // max x + 2y (min −x − 2y) s.t. x + y ≤ 3.5, x − y ≥ 1, y integer, x, y ≥ 0
        let mut m = Milp::new();
        let x = m.var(-1.0, 0.0, f64::INFINITY);
        let y = m.integer(-2.0, 0.0, f64::INFINITY);
        m.le(&[(x, 1.0), (y, 1.0)], 3.5);
        m.ge(&[(x, 1.0), (y, -1.0)], 1.0);
        let s = solve_milp(&m, &MilpSettings::default()).unwrap();
        assert_eq!(s.status, MilpStatus::Optimal);
        assert!((s.x[0] - 2.5).abs() < 1e-9 && (s.x[1] - 1.0).abs() < 1e-9);
        assert!((s.objective + 4.5).abs() < 1e-9);
    }

    #[test]
    fn infeasible_and_unbounded_are_reported() {
        let mut m = Milp::new();
        let b = m.binary(1.0);
        m.ge(&[(b, 1.0)], 2.0);
        let s = solve_milp(&m, &MilpSettings::default()).unwrap();
        assert_eq!(s.status, MilpStatus::Infeasible);
        assert!(s.x.is_empty() && s.objective.is_nan());
        let mut m = Milp::new();
        let x = m.var(-1.0, 0.0, f64::INFINITY);
        let b = m.binary(0.0);
        m.ge(&[(x, 1.0), (b, 1.0)], 0.0);
        let s = solve_milp(&m, &MilpSettings::default()).unwrap();
        assert_eq!(s.status, MilpStatus::Unbounded);
    }

    #[test]
    fn bad_input_and_thread_changes_are_errors() {
        let mut m = Milp::new();
        m.var(0.0, 1.0, 0.0);
        assert!(solve_milp(&m, &MilpSettings::default()).is_err());
        let mut m = Milp::new();
        m.var(0.0, 0.0, 1.0);
        m.le(&[(7, 1.0)], 1.0);
        assert!(solve_milp(&m, &MilpSettings::default()).is_err());
        let mut m = Milp::new();
        m.var(0.0, 0.0, 1.0);
        solve_milp(&m, &MilpSettings::default()).unwrap();
        let err = solve_milp(
            &m,
            &MilpSettings {
                threads: 2,
                ..MilpSettings::default()
            },
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("thread"), "{err}");
    }

    #[test]
    fn first_feasible_stops_early_with_a_feasible_point() {
        // a knapsack with many equivalent items: the first incumbent is rarely optimal
        let mut m = Milp::new();
        let w: Vec<f64> = (0..30).map(|i| 3.0 + ((i * 7) % 11) as f64).collect();
        let cols: Vec<usize> = w.iter().map(|wi| m.binary(-(wi + 0.5))).collect();
        let terms: Vec<(usize, f64)> = cols.iter().zip(&w).map(|(c, wi)| (*c, *wi)).collect();
        m.le(&terms, 61.0);
        let first = solve_milp(
            &m,
            &MilpSettings {
                first_feasible: true,
                ..MilpSettings::default()
            },
        )
        .unwrap();
        let best = solve_milp(&m, &MilpSettings::default()).unwrap();
        assert!(first.status.has_solution() && best.status == MilpStatus::Optimal);
        assert!(m.max_violation(&first.x) <= POINT_TOL);
        assert!(first.objective >= best.objective - 1e-9);
    }

    #[test]
    fn a_feasible_start_is_kept_when_nothing_better_is_found() {
        let mut m = Milp::new();
        let x = m.var(1.0, 0.0, 10.0);
        let b = m.binary(1.0);
        m.ge(&[(x, 1.0), (b, 5.0)], 3.0);
        // optimum: x = 0, b = 1 (cost 1); start x = 3, b = 0 (cost 3)
        let s = solve_milp_from(&m, &MilpSettings::default(), Some(&[3.0, 0.0])).unwrap();
        assert_eq!(s.status, MilpStatus::Optimal);
        assert!((s.objective - 1.0).abs() < 1e-9);
        // an infeasible start is ignored
        let s = solve_milp_from(&m, &MilpSettings::default(), Some(&[0.0, 0.0])).unwrap();
        assert_eq!(s.status, MilpStatus::Optimal);
        // a start that is already optimal comes back
        let s = solve_milp_from(&m, &MilpSettings::default(), Some(&[0.0, 1.0])).unwrap();
        assert!(s.status.has_solution() && (s.objective - 1.0).abs() < 1e-9);
    }
}
