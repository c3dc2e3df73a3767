//! The library's error type. Every variant carries enough context for the person
//! reading it to find the offending matrix, set or design choice.

use thiserror::Error;

/// Errors from design, set computations and solves.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MpcError {
    /// Two matrices or a matrix and a set do not fit together.
    #[error("dimension mismatch in {what}: expected {expected}, found {found}")]
    Dimension {
        what: String,
        expected: String,
        found: String,
    },
    /// The design is not admissible (e.g. a terminal set that needs a nilpotent policy).
    #[error("invalid design: {0}")]
    Design(String),
    /// The disturbance set is too large for any feasible set to exist (Remark 2.6).
    #[error(
        "disturbance too large: the tightened output set Y({horizon}) is empty; \
         the largest admissible scaling of W is delta_max = {delta_max:.6} \
         (requested scaling 1.0)"
    )]
    DisturbanceTooLarge { horizon: usize, delta_max: f64 },
    /// A set is empty, unbounded or otherwise unusable for the requested operation.
    #[error("set error: {0}")]
    Set(String),
    /// A pair (A, B) or (A, C) lacks a structural property the request needs.
    #[error("{0}")]
    Structure(String),
    /// The numerical solver failed on an offline problem (LP/SOCP).
    #[error("solver failure in {context}: {status}")]
    Solver { context: String, status: String },
    /// A numerical routine did not converge.
    #[error("no convergence: {0}")]
    Convergence(String),
}

/// Shorthand result type.
pub type Result<T> = std::result::Result<T, MpcError>;

pub(crate) fn dim_err(
    what: impl Into<String>,
    expected: impl ToString,
    found: impl ToString,
) -> MpcError {
    MpcError::Dimension {
        what: what.into(),
        expected: expected.to_string(),
        found: found.to_string(),
    }
}
