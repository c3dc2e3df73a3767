//! The error every scenario parser returns: it names the file, the field and the reason.

use std::path::PathBuf;

/// An error in a scenario file.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("{file}: cannot read: {reason}")]
    Io { file: PathBuf, reason: String },
    /// An output file (`--plot`, `--log`, …) that cannot be written.
    #[error("{file}: cannot write: {reason}")]
    Write { file: PathBuf, reason: String },
    #[error("{file}: {reason}")]
    Parse { file: PathBuf, reason: String },
    #[error("{file}: field `{field}`: {reason}")]
    Field {
        file: PathBuf,
        field: String,
        reason: String,
    },
    #[error("{file}: the design is not admissible: {reason}")]
    Design { file: PathBuf, reason: String },
    /// The explicit (multi-parametric) solution of the scenario's MPC failed.
    #[error("{file}: {reason}")]
    Explicit { file: PathBuf, reason: String },
}
