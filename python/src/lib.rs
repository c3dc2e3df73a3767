//! `dmpc._dmpc`: the extension module behind the `dmpc` Python package. It exposes the
//! library (`mpc`, `dmpc-scenario`, `dmpc-runtime`, `dmpc-launch`), not the CLI:
//! scenarios, robust designs, the online controller, Monte Carlo of single systems and
//! teams, the sets of the graphical proof, the performance prediction, the bound
//! estimate, the polytope calculator and the process team's launcher.
//!
//! Thin by rule, like the binaries: every number comes from `mpc`; this crate converts
//! arguments (NumPy arrays in, checked; new C-contiguous arrays out), maps errors to
//! Python exceptions with the CLI's messages (`errors`), and releases the GIL around
//! designs, set computations and Monte Carlo, so rayon's threads run while Python
//! threads do too.

mod analysis;
mod arrays;
mod design;
mod errors;
mod polytope;
mod run;
mod scenario;

use pyo3::prelude::*;

#[pymodule]
fn _dmpc(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<scenario::Scenario>()?;
    m.add_class::<design::Design>()?;
    m.add_class::<design::Controller>()?;
    m.add_class::<polytope::Polytope>()?;
    m.add_function(wrap_pyfunction!(design::design, m)?)?;
    m.add_function(wrap_pyfunction!(analysis::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(analysis::simulate_team, m)?)?;
    m.add_function(wrap_pyfunction!(analysis::sets, m)?)?;
    m.add_function(wrap_pyfunction!(analysis::predict, m)?)?;
    m.add_function(wrap_pyfunction!(analysis::bound, m)?)?;
    m.add_function(wrap_pyfunction!(polytope::mrci, m)?)?;
    m.add_function(wrap_pyfunction!(polytope::mroa, m)?)?;
    m.add_function(wrap_pyfunction!(run::run, m)?)?;
    m.add("DmpcError", py.get_type::<errors::DmpcError>())?;
    m.add("ScenarioError", py.get_type::<errors::ScenarioError>())?;
    m.add("DesignError", py.get_type::<errors::DesignError>())?;
    m.add("SetError", py.get_type::<errors::SetError>())?;
    m.add("SolverError", py.get_type::<errors::SolverError>())?;
    m.add("CONTAINS_TOL", polytope::CONTAINS_TOL)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
