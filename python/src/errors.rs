//! Library errors as Python exceptions. The message is always the one the `dmpc`
//! command prints after `error: `; the class says what kind of failure it was.
//!
//! - `ValueError`: an argument of the wrong shape or range (the library's dimension
//!   and range errors, and arrays that do not convert).
//! - `dmpc.ScenarioError`: a scenario file or text that does not parse or validate.
//! - `dmpc.DesignError`: a design that is not admissible (empty tightened sets, a
//!   disturbance too large, a terminal set that fails its check, …).
//! - `dmpc.SetError`: a set operation on an empty or unbounded set.
//! - `dmpc.SolverError`: a solver failure or a routine that did not converge.
//! - `OSError`: a file that cannot be read.
//!
//! All but the built-in ones derive from `dmpc.DmpcError`.

use dmpc_scenario::error::ScenarioError as FileError;
use mpc::MpcError;
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyOSError, PyValueError};
use pyo3::PyErr;
use std::path::Path;

create_exception!(
    dmpc,
    DmpcError,
    PyException,
    "Base class of dmpc's own exceptions."
);
create_exception!(
    dmpc,
    ScenarioError,
    DmpcError,
    "A scenario file or text that does not parse or validate; the message names the file, the field and the reason."
);
create_exception!(
    dmpc,
    DesignError,
    DmpcError,
    "A design that is not admissible (e.g. a disturbance too large for any feasible set)."
);
create_exception!(
    dmpc,
    SetError,
    DmpcError,
    "A set operation on an empty or unbounded set, or one too large to compute."
);
create_exception!(
    dmpc,
    SolverError,
    DmpcError,
    "A numerical solver failed or a routine did not converge."
);

/// A library error as its Python exception.
pub fn mpc_error(e: MpcError) -> PyErr {
    let msg = e.to_string();
    match e {
        MpcError::Dimension { .. }
        | MpcError::MustBeAtLeastOne { .. }
        | MpcError::OutOfRange { .. }
        | MpcError::InvalidInput(_) => PyValueError::new_err(msg),
        MpcError::Set(_) => SetError::new_err(msg),
        MpcError::Solver { .. } | MpcError::Convergence(_) => SolverError::new_err(msg),
        _ => DesignError::new_err(msg),
    }
}

/// A scenario error as its Python exception.
pub fn scenario_error(e: FileError) -> PyErr {
    let msg = e.to_string();
    match e {
        FileError::Io { .. } | FileError::Write { .. } => PyOSError::new_err(msg),
        FileError::Design { .. } | FileError::Explicit { .. } => DesignError::new_err(msg),
        FileError::Parse { .. } | FileError::Field { .. } | FileError::Model { .. } => {
            ScenarioError::new_err(msg)
        }
    }
}

/// A library error met while designing from scenario `file`, with the message the CLI
/// prints (`<file>: the design is not admissible: <reason>`).
pub fn design_error(file: &Path, e: MpcError) -> PyErr {
    scenario_error(FileError::Design {
        file: file.to_path_buf(),
        reason: e.to_string(),
    })
}

/// A closed-loop run that failed: the library's error as [`design_error`], a process of
/// the simulated team that stopped likewise with its reason.
pub fn run_error(file: &Path, e: dmpc_runtime::Failure) -> PyErr {
    match e {
        dmpc_runtime::Failure::Mpc(m) => design_error(file, m),
        other => scenario_error(FileError::Design {
            file: file.to_path_buf(),
            reason: other.to_string(),
        }),
    }
}

/// A field error of scenario `file` (an argument that overrides one of its fields).
pub fn field_error(file: &Path, field: &str, reason: impl Into<String>) -> PyErr {
    scenario_error(FileError::Field {
        file: file.to_path_buf(),
        field: field.into(),
        reason: reason.into(),
    })
}
