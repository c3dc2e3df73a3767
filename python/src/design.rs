//! `dmpc.design` → `dmpc.Design` (Section 2.3: everything Algorithm 2.1 needs before
//! step 0) and `dmpc.Controller` (Algorithm 2.1 with the fallback of Remark 2.4).

use crate::arrays::{array1, array2, vec_rows, vector};
use crate::errors::{design_error, mpc_error};
use crate::polytope::Polytope;
use crate::scenario::{Scenario, ScenarioArg};
use dmpc_scenario::scenario::{self, Loaded};
use dmpc_scenario::FileKind;
use mpc::controller::{ControllerOptions, FallbackReason, RobustMpc};
use mpc::convergence::{convergence_bounds, ConvergenceBounds};
use mpc::cost::StageCost;
use mpc::design::RobustDesign;
use mpc::solver::SolverKind;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::{Arc, Mutex};

/// Parses a single-system scenario for `what` (the function, for messages); `nominal`
/// turns the tightening off and `solver` overrides `[solver] kind`.
pub fn load_single(
    sc: &Scenario,
    what: &str,
    nominal: bool,
    solver: Option<&str>,
) -> PyResult<Loaded> {
    sc.expect(&[FileKind::Single], what)?;
    let mut loaded = scenario::parse(&sc.text, &sc.path).map_err(crate::errors::scenario_error)?;
    loaded.spec.robust = !nominal;
    if let Some(s) = solver {
        loaded.scenario.solver.kind = s
            .parse::<SolverKind>()
            .map_err(|e| crate::errors::field_error(&sc.path, "solver", e.to_string()))?;
    }
    Ok(loaded)
}

/// A robust design (Section 2.3) and the scenario's cost and controller options.
///
/// Arrays: `K[j]` (nu × nx) and `L[j]` (nx × nx) of the candidate policy (2.9);
/// `Y_rows` (P) and `Y_offsets[j]` (q(j)) of the tightened sets `Y(j) = {y : P y <= q(j)}`
/// (2.8), `j = 0..N`; `delta_max` (Remark 2.6); `alpha`, `beta` of Theorem 2.2 (None
/// when they do not apply, with `convergence_note` saying why).
#[pyclass(module = "dmpc", frozen)]
pub struct Design {
    pub design: Arc<RobustDesign>,
    pub cost: StageCost,
    pub options: ControllerOptions,
    convergence: Result<ConvergenceBounds, String>,
    pub scenario: Scenario,
}

impl Design {
    /// Designs from a loaded scenario, with the GIL released.
    pub fn from_loaded(py: Python<'_>, sc: Scenario, loaded: &Loaded) -> PyResult<Self> {
        let spec = &loaded.spec;
        let cost = loaded.cost.clone();
        let (design, convergence) = py
            .detach(|| {
                let d = RobustDesign::new(spec)?;
                let c = convergence_bounds(&d, &cost).map_err(|e| e.to_string());
                Ok((d, c))
            })
            .map_err(|e| design_error(&sc.path, e))?;
        Ok(Design {
            design: Arc::new(design),
            cost,
            options: loaded.controller_options(),
            convergence,
            scenario: sc,
        })
    }
}

/// The offline design of a single-system scenario (Section 2.3, Algorithm 2.1's
/// set-up): candidate policy, tightened sets, terminal set, δ_max, α and β.
///
/// `nominal=True` designs without tightening (nominal MPC, for comparison).
#[pyfunction]
#[pyo3(signature = (scenario, *, nominal = false, solver = None))]
pub fn design(
    py: Python<'_>,
    scenario: ScenarioArg,
    nominal: bool,
    solver: Option<&str>,
) -> PyResult<Design> {
    let sc = scenario.get()?;
    let loaded = load_single(&sc, "design()", nominal, solver)?;
    Design::from_loaded(py, sc, &loaded)
}

#[pymethods]
impl Design {
    /// Horizon N.
    #[getter]
    fn horizon(&self) -> usize {
        self.design.horizon
    }

    /// State, input and output dimensions `(nx, nu, ny)`.
    #[getter]
    fn dims(&self) -> (usize, usize, usize) {
        let s = &self.design.system;
        (s.nx(), s.nu(), s.ny())
    }

    /// Whether the sets are tightened (robust MPC) or not (nominal).
    #[getter]
    fn robust(&self) -> bool {
        self.design.robust
    }

    #[getter(A)]
    fn a<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        array2(py, &self.design.system.a)
    }
    #[getter(B)]
    fn b<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        array2(py, &self.design.system.b)
    }
    #[getter(C)]
    fn c<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        array2(py, &self.design.system.c)
    }
    #[getter(D)]
    fn d<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        array2(py, &self.design.system.d)
    }

    /// Candidate-policy gains K(j), j = 0..N−1 (eq. 2.9), each nu × nx.
    #[getter(K)]
    fn k<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyAny>>> {
        self.design
            .policy
            .gains
            .iter()
            .map(|m| array2(py, m))
            .collect()
    }

    /// State transitions L(j) of the candidate policy (2.9), j = 0..N, each nx × nx.
    #[getter(L)]
    fn l<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyAny>>> {
        self.design
            .transitions
            .iter()
            .map(|m| array2(py, m))
            .collect()
    }

    /// Rows P of the output sets Y(j) = {y : P y <= q(j)} (2.8).
    #[getter(Y_rows)]
    fn y_rows<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        array2(py, &self.design.outputs.rows)
    }

    /// Offsets q(j) of the tightened sets, one row per j = 0..N (row 0 is Y itself).
    #[getter(Y_offsets)]
    fn y_offsets<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vec_rows(
            py,
            &self.design.outputs.offsets,
            self.design.outputs.rows.nrows(),
        )
    }

    /// Radii of the second-order-cone constraints at each j (empty lists without cones).
    #[getter]
    fn cone_radii(&self) -> Vec<Vec<f64>> {
        self.design.outputs.soc_radii.clone()
    }

    /// Y(j) as a polytope (the cone constraints, if any, are not part of it).
    #[pyo3(name = "Y")]
    fn y(&self, j: usize) -> PyResult<Polytope> {
        let o = &self.design.outputs;
        let q = o.offsets.get(j).ok_or_else(|| {
            mpc_error(mpc::MpcError::OutOfRange {
                what: "step j of Y(j)".into(),
                requirement: "at most the horizon N",
                value: j as f64,
            })
        })?;
        mpc::sets::HPolytope::new((**o.rows).clone(), q.clone())
            .map(Polytope::wrap)
            .map_err(mpc_error)
    }

    /// The terminal set X_F (2.13) (its cone constraints, if any, are not part of it).
    #[getter]
    fn terminal(&self) -> Polytope {
        Polytope::wrap(self.design.terminal.polytope.clone())
    }

    /// The disturbance set W as a polytope.
    #[getter(W)]
    fn w(&self) -> PyResult<Polytope> {
        self.design
            .disturbance
            .to_polytope()
            .map(Polytope::wrap)
            .map_err(mpc_error)
    }

    /// δ_max: the largest scaling of W with a non-empty Y(N) (Remark 2.6).
    #[getter]
    fn delta_max(&self) -> f64 {
        self.design.delta_max
    }

    /// α of Theorem 2.2 (2.34), or None.
    #[getter]
    fn alpha(&self) -> Option<f64> {
        self.convergence.as_ref().ok().map(|b| b.alpha)
    }

    /// β of Theorem 2.2 (2.36), or None.
    #[getter]
    fn beta(&self) -> Option<f64> {
        self.convergence.as_ref().ok().map(|b| b.beta)
    }

    /// Whether β is exact (else an upper bound), or None.
    #[getter]
    fn beta_exact(&self) -> Option<bool> {
        self.convergence.as_ref().ok().map(|b| b.beta_exact)
    }

    /// Whether Theorem 2.2's guarantee holds for this cost (a norm stage cost), or None.
    #[getter]
    fn convergence_guaranteed(&self) -> Option<bool> {
        self.convergence.as_ref().ok().map(|b| b.guaranteed)
    }

    /// Why α and β are not available, or None.
    #[getter]
    fn convergence_note(&self) -> Option<String> {
        self.convergence.as_ref().err().cloned()
    }

    /// The scenario this design came from.
    #[getter]
    fn scenario(&self) -> Scenario {
        self.scenario.clone()
    }

    fn __repr__(&self) -> String {
        let s = &self.design.system;
        format!(
            "Design(scenario={:?}, nx={}, nu={}, N={}, robust={}, delta_max={:.6})",
            self.scenario.name_str(),
            s.nx(),
            s.nu(),
            self.design.horizon,
            if self.design.robust { "True" } else { "False" },
            self.design.delta_max
        )
    }
}

/// Algorithm 2.1 online: one solve of P(x, Y, W) (2.6)–(2.7) per `step(x)`, falling
/// back on the candidate solution (2.15) when the solver fails, runs over its budget
/// or returns an inaccurate plan (Remark 2.4).
///
/// `Controller(scenario_or_design, nominal=False, solver=None)`.
#[pyclass(module = "dmpc")]
pub struct Controller {
    mpc: Mutex<RobustMpc>,
    nx: usize,
}

/// A `Design`, a `Scenario` or a path.
#[derive(FromPyObject)]
pub enum DesignArg<'py> {
    Design(Bound<'py, Design>),
    Scenario(ScenarioArg),
}

impl Controller {
    fn lock(&self) -> PyResult<std::sync::MutexGuard<'_, RobustMpc>> {
        self.mpc.lock().map_err(|_| {
            pyo3::exceptions::PyRuntimeError::new_err("controller poisoned by an earlier panic")
        })
    }
}

#[pymethods]
impl Controller {
    #[new]
    #[pyo3(signature = (source, *, nominal = false, solver = None))]
    fn py_new(
        py: Python<'_>,
        source: DesignArg<'_>,
        nominal: bool,
        solver: Option<&str>,
    ) -> PyResult<Self> {
        let made;
        let d: &Design = match &source {
            DesignArg::Design(d) => d.get(),
            DesignArg::Scenario(s) => {
                let sc = s.clone().get()?;
                let loaded = load_single(&sc, "Controller()", nominal, solver)?;
                made = Design::from_loaded(py, sc, &loaded)?;
                &made
            }
        };
        let (design, cost, options) = (d.design.clone(), d.cost.clone(), d.options);
        let file = d.scenario.path.clone();
        let mpc = py
            .detach(|| RobustMpc::new(design, cost, options))
            .map_err(|e| design_error(&file, e))?;
        Ok(Controller {
            nx: d.design.system.nx(),
            mpc: Mutex::new(mpc),
        })
    }

    /// One step of Algorithm 2.1 at the measured state `x` (nx entries).
    ///
    /// Returns `(u, plan, info)`: `u` the input to apply (None when no feasible plan
    /// exists); `plan` a dict with `u` (N+1 × nu), `x` (N+2 × nx), `y` (N+1 × ny) and
    /// `cost`, or None; `info` a dict with `feasible`, `status`, `fallback` (None, or
    /// why the candidate solution was applied: "over_budget", "inaccurate" or
    /// "solver:<status>"), `solve_time_us` and `iterations`.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Option<Bound<'py, PyAny>>,
        Option<Bound<'py, PyDict>>,
        Bound<'py, PyDict>,
    )> {
        let x = vector(x, "measured state x", Some(self.nx))?;
        let r = { self.lock()?.step(&x).map_err(mpc_error)? };
        let u = r.control.as_ref().map(|u| array1(py, u)).transpose()?;
        let plan = match &r.plan {
            None => None,
            Some(p) => {
                let d = PyDict::new(py);
                let width = |v: &[nalgebra::DVector<f64>]| v.first().map_or(0, |x| x.len());
                d.set_item("u", vec_rows(py, &p.u, width(&p.u))?)?;
                d.set_item("x", vec_rows(py, &p.x, width(&p.x))?)?;
                d.set_item("y", vec_rows(py, &p.y, width(&p.y))?)?;
                d.set_item("cost", p.cost)?;
                Some(d)
            }
        };
        let info = PyDict::new(py);
        info.set_item("feasible", r.is_feasible())?;
        info.set_item("status", status_name(r.status))?;
        info.set_item(
            "fallback",
            r.fallback.map(|f| match f {
                FallbackReason::OverBudget => "over_budget".to_string(),
                FallbackReason::Inaccurate => "inaccurate".to_string(),
                FallbackReason::Solver(s) => format!("solver:{}", status_name(s)),
            }),
        )?;
        info.set_item("solve_time_us", r.solve_time.as_secs_f64() * 1e6)?;
        info.set_item("iterations", r.iterations)?;
        Ok((u, plan, info))
    }

    /// Forgets the previous plan (no candidate until the next successful solve).
    fn reset(&self) -> PyResult<()> {
        self.lock()?.reset();
        Ok(())
    }

    /// The online solver (`auto` resolved): "active-set" or "clarabel".
    #[getter]
    fn solver(&self) -> PyResult<String> {
        Ok(self.lock()?.solver_kind().to_string())
    }
}

/// A solver status as its serialized name ("solved", "infeasible", …).
pub fn status_name(s: mpc::solver::SolveStatus) -> String {
    serde_json::to_value(s)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_else(|| format!("{s:?}"))
}
