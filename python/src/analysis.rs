//! Monte Carlo of single systems and of teams, the sets of the graphical proof, the
//! performance prediction and the bound estimate: the library calls behind `dmpc sim`,
//! `dmpc sets`, `dmpc predict` and `dmpc bound`, returning what their `--json` prints.

use crate::arrays::{array1, rows};
use crate::design::{load_single, status_name};
use crate::errors::{design_error, field_error, mpc_error, run_error, scenario_error};
use crate::polytope::Polytope;
use crate::scenario::ScenarioArg;
use dmpc_runtime::closed_loop::monte_carlo_team;
use dmpc_scenario::scenario::check_sim_size;
use dmpc_scenario::{mass_scenario, predict_scenario, FileKind};
use mpc::design::RobustDesign;
use mpc::dmpc::{Method, TeamDesign, TeamSimConfig};
use mpc::performance::Predictor;
use mpc::sets::SampleMode;
use mpc::simulate::{monte_carlo_from, RunRecord, SimConfig};
use mpc::summary::{PredictSummary, SimSummary, TeamSummary};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::path::Path;
use std::sync::Arc;

/// A serializable summary as a Python dict (through JSON, so the keys and values are
/// exactly what the CLI's `--json` prints; NaN and infinities become None as there).
pub(crate) fn to_dict<'py>(
    py: Python<'py>,
    v: &impl serde::Serialize,
) -> PyResult<Bound<'py, PyDict>> {
    let text = serde_json::to_string(v).map_err(|e| {
        pyo3::exceptions::PyRuntimeError::new_err(format!("summary does not serialize: {e}"))
    })?;
    Ok(py
        .import("json")?
        .call_method1("loads", (text,))?
        .cast_into::<PyDict>()?)
}

/// `vertices=True` draws disturbances from the vertices of W (worst case), otherwise the
/// scenario's `sim.disturbance`.
fn sample_mode(vertices: bool, default: SampleMode) -> SampleMode {
    if vertices {
        SampleMode::Vertices
    } else {
        default
    }
}

/// Runs, steps and seed: the arguments where given, else the scenario's `[sim]`,
/// checked as `dmpc sim` checks them.
fn size(
    path: &Path,
    given: (Option<usize>, Option<usize>, Option<u64>),
    file: (usize, usize, u64),
) -> PyResult<(usize, usize, u64)> {
    let (runs, steps) = (given.0.unwrap_or(file.0), given.1.unwrap_or(file.1));
    check_sim_size(path, runs, steps).map_err(scenario_error)?;
    Ok((runs, steps, given.2.unwrap_or(file.2)))
}

/// One run's record as arrays: `x` (steps × nx), `u` (steps × nu), `margin`, `status`,
/// `used_candidate`, `solve_time_us`, and `infeasible_at`.
fn run_dict<'py>(
    py: Python<'py>,
    r: &RunRecord,
    nx: usize,
    nu: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let xs: Vec<&[f64]> = r.steps.iter().map(|s| s.x.as_slice()).collect();
    let us: Vec<&[f64]> = r.steps.iter().map(|s| s.u.as_slice()).collect();
    d.set_item("x", rows(py, &xs, nx)?)?;
    d.set_item("u", rows(py, &us, nu)?)?;
    let col = |f: &dyn Fn(&mpc::simulate::StepRecord) -> f64| {
        array1(
            py,
            &nalgebra::DVector::from_iterator(r.steps.len(), r.steps.iter().map(f)),
        )
    };
    d.set_item("margin", col(&|s| s.margin)?)?;
    d.set_item("solve_time_us", col(&|s| s.solve_time_us)?)?;
    d.set_item("plan_cost", col(&|s| s.plan_cost)?)?;
    d.set_item(
        "used_candidate",
        PyList::new(py, r.steps.iter().map(|s| s.used_candidate))?,
    )?;
    d.set_item(
        "status",
        PyList::new(py, r.steps.iter().map(|s| status_name(s.status)))?,
    )?;
    d.set_item("infeasible_at", r.infeasible_at)?;
    d.set_item(
        "final_state",
        array1(py, &nalgebra::DVector::from_column_slice(&r.final_state))?,
    )?;
    Ok(d)
}

/// Refuses the single-system scenarios whose closed loop is not Algorithm 2.1 on the
/// state (they have their own simulations in `dmpc sim`).
fn plain_loop(path: &Path, loaded: &dmpc_scenario::scenario::Loaded) -> PyResult<()> {
    let special = [
        ("[rover]", loaded.rover.is_some()),
        ("[sphere]", loaded.sphere.is_some()),
        ("[adaptive]", loaded.adaptive.is_some()),
        ("[delay]", loaded.delay.is_some()),
        ("[estimator]", loaded.output_feedback.is_some()),
    ];
    match special.iter().find(|(_, on)| *on) {
        Some((table, _)) => Err(field_error(
            path,
            table,
            "simulate() runs Algorithm 2.1 on the measured state; this scenario's closed loop \
             (Chapters 3 and 6) is simulated by `dmpc sim`",
        )),
        None => Ok(()),
    }
}

/// Monte Carlo of Algorithm 2.1 on a single-system scenario: `runs` closed loops of
/// `steps` steps under disturbances drawn from W (seeded: run i uses stream i of
/// `seed`), in parallel with the GIL released.
///
/// Returns the summary `dmpc sim --json` prints (`runs`, `infeasible_runs`,
/// `true_violations`, `fallbacks`, `mean_cost`, `solve_time_us`, …, with `scenario`,
/// `mode` and `seed`); with `records=True` also `records`, one dict of arrays per run.
#[pyfunction]
#[pyo3(signature = (scenario, *, runs = None, steps = None, seed = None, nominal = false, vertices = false, solver = None, records = false))]
#[allow(clippy::too_many_arguments)]
pub fn simulate<'py>(
    py: Python<'py>,
    scenario: ScenarioArg,
    runs: Option<usize>,
    steps: Option<usize>,
    seed: Option<u64>,
    nominal: bool,
    vertices: bool,
    solver: Option<&str>,
    records: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let sc = scenario.get()?;
    let loaded = load_single(&sc, "simulate()", nominal, solver)?;
    plain_loop(&sc.path, &loaded)?;
    let sim = &loaded.scenario.sim;
    let (runs, steps, seed) = size(
        &sc.path,
        (runs, steps, seed),
        (sim.runs, sim.steps, sim.seed),
    )?;
    let cfg = SimConfig {
        x0: loaded.starts[0].clone(),
        steps,
        mode: sample_mode(vertices, sim.disturbance),
        options: loaded.controller_options(),
    };
    let results = py
        .detach(|| {
            let design = Arc::new(RobustDesign::new(&loaded.spec)?);
            monte_carlo_from(
                &design,
                &loaded.cost,
                &cfg,
                &loaded.starts,
                runs,
                seed,
                &|| {},
            )
        })
        .map_err(|e| design_error(&sc.path, e))?;
    let d = to_dict(py, &SimSummary::of(&results, steps))?;
    d.set_item("scenario", sc.name_str())?;
    d.set_item("mode", if nominal { "nominal" } else { "robust" })?;
    d.set_item("seed", seed)?;
    if records {
        let (nx, nu) = (loaded.spec.system.nx(), loaded.spec.system.nu());
        let list = PyList::empty(py);
        for r in &results {
            list.append(run_dict(py, r, nx, nu)?)?;
        }
        d.set_item("records", list)?;
    }
    Ok(d)
}

/// Monte Carlo of a team scenario (Section 4.5): `method` "centralized",
/// "decentralized" (Algorithm 4.1) or "decoupled" (default: the scenario's
/// `sim.method`), with the GIL released.
///
/// Returns the summary `dmpc sim --json` prints for a team (`method`, `runs`,
/// `infeasible_runs`, `true_violations`, `control_energy`, `per_subsystem`,
/// `max_coupled`, …).
#[pyfunction]
#[pyo3(signature = (scenario, *, method = None, runs = None, steps = None, seed = None, vertices = false, solver = None))]
#[allow(clippy::too_many_arguments)]
pub fn simulate_team<'py>(
    py: Python<'py>,
    scenario: ScenarioArg,
    method: Option<&str>,
    runs: Option<usize>,
    steps: Option<usize>,
    seed: Option<u64>,
    vertices: bool,
    solver: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    let sc = scenario.get()?;
    sc.expect(&[FileKind::MassTeam], "simulate_team()")?;
    let mut loaded = mass_scenario::parse(&sc.text, &sc.path).map_err(scenario_error)?;
    if loaded.timed.is_some() {
        return Err(field_error(
            &sc.path,
            "run.timing",
            "a team with delays runs Algorithm 4.2, which `dmpc sim` simulates (and `run` as processes)",
        ));
    }
    if let Some(s) = solver {
        loaded.scenario.solver.kind = s
            .parse()
            .map_err(|e: String| field_error(&sc.path, "solver", e))?;
    }
    let method = match method {
        None => loaded.scenario.sim.method,
        Some(m) => m
            .parse::<Method>()
            .map_err(|reason| field_error(&sc.path, "method", reason))?,
    };
    let sim = &loaded.scenario.sim;
    let (runs, steps, seed) = size(
        &sc.path,
        (runs, steps, seed),
        (sim.runs, sim.steps, sim.seed),
    )?;
    let cfg = TeamSimConfig {
        method,
        x0: loaded.x0.clone(),
        steps,
        mode: sample_mode(vertices, sim.disturbance),
        settings: loaded.solver_settings(),
        reorder: loaded.run.reorder.clone(),
    };
    let (spec, order) = (&loaded.spec, &loaded.order);
    let (results, subsystems) = py
        .detach(|| -> dmpc_runtime::Result<_> {
            let team = TeamDesign::new(spec, order)?;
            Ok((
                monte_carlo_team(&team, &cfg, runs, seed)?,
                team.num_subsystems(),
            ))
        })
        .map_err(|e| run_error(&sc.path, e))?;
    to_dict(py, &TeamSummary::of(&results, subsystems, method, steps))
}

/// The sets of the graphical proof of robustness (Section 2.5.3) for a single-system
/// scenario: `c_inf` (C∞, the maximal robust control invariant set), `x_f` (the
/// terminal set), `x_feas` (the feasible set), `x_next` (its successors under the
/// candidate solution), as `Polytope`s, with `x_next_subset_x_feas` (the inclusion that
/// proves robust feasibility), `x_feas_subset_c_inf` and `c_inf_iterations`.
#[pyfunction]
#[pyo3(signature = (scenario, *, max_iterations = 200))]
pub fn sets<'py>(
    py: Python<'py>,
    scenario: ScenarioArg,
    max_iterations: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let sc = scenario.get()?;
    let loaded = load_single(&sc, "sets()", false, None)?;
    let (cinf, design, fs, inside, in_cinf) = py
        .detach(|| {
            let design = RobustDesign::new(&loaded.spec)?;
            let cinf = mpc::feasible::control_invariant(&design, max_iterations)?;
            let fs = mpc::feasible::feasible_sets(&design)?;
            let inside = fs.next_subset_feasible()?;
            let in_cinf = fs.feasible_within(&cinf.set)?;
            Ok((cinf, design, fs, inside, in_cinf))
        })
        .map_err(|e| design_error(&sc.path, e))?;
    let d = PyDict::new(py);
    d.set_item("scenario", sc.name_str())?;
    d.set_item("c_inf", Polytope::wrap(cinf.set))?;
    d.set_item("c_inf_iterations", cinf.iterations)?;
    d.set_item("x_f", Polytope::wrap(design.terminal.polytope.clone()))?;
    d.set_item("x_feas", Polytope::wrap(fs.x_feas))?;
    d.set_item("x_next", Polytope::wrap(fs.x_next))?;
    d.set_item("x_next_subset_x_feas", inside)?;
    d.set_item("x_feas_subset_c_inf", in_cinf)?;
    Ok(d)
}

/// Analytical prediction of closed-loop RMS performance (Algorithm 5.2) at actual
/// disturbance level `wa` and design level `wp` (defaults: the scenario's
/// `predict.wa`, `predict.wp`). Returns what `dmpc predict --json` prints: `region`,
/// `rms`, `w_max`, `w_c`, `lambda`, `g_kl`, `g_kh`, `k_l`, `k_h`, ….
#[pyfunction]
#[pyo3(signature = (scenario, *, wa = None, wp = None))]
pub fn predict<'py>(
    py: Python<'py>,
    scenario: ScenarioArg,
    wa: Option<f64>,
    wp: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let sc = scenario.get()?;
    sc.expect(&[FileKind::Predict], "predict()")?;
    let loaded = predict_scenario::parse(&sc.text, &sc.path).map_err(scenario_error)?;
    let level = |name: &str, v: Option<f64>| {
        v.filter(|x| x.is_finite() && *x >= 0.0).ok_or_else(|| {
            field_error(
                &sc.path,
                &format!("{name} / predict.{name}"),
                "give a finite level >= 0",
            )
        })
    };
    let wa = level("wa", wa.or(loaded.scenario.predict.wa))?;
    let wp = level("wp", wp.or(loaded.scenario.predict.wp))?;
    let spec = &loaded.spec;
    let p = py
        .detach(|| Predictor::new(spec))
        .map_err(|e| design_error(&sc.path, e))?;
    let r = p.predict(wa, wp);
    let d = to_dict(py, &PredictSummary::of(&p, wa, wp, &r))?;
    d.set_item("scenario", sc.name_str())?;
    Ok(d)
}

/// Bound estimation (Section 3.A): G_NM(z, λ), the level that the next `m` samples stay
/// below with probability `lam` after a maximum `z` over `n` samples, for a spread σ in
/// `[sigma_min, sigma_max]`.
#[pyfunction]
#[pyo3(signature = (z, *, n, m, lam, sigma_min, sigma_max))]
pub fn bound(
    z: f64,
    n: usize,
    m: usize,
    lam: f64,
    sigma_min: f64,
    sigma_max: f64,
) -> PyResult<f64> {
    mpc::bounds::g_nm(z, lam, n, m, sigma_min, sigma_max).map_err(mpc_error)
}
