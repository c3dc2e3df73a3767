//! The error every scenario parser returns: it names the file, the field and the reason.

use std::path::PathBuf;

/// An error in a scenario file.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The scenario file cannot be read.
    #[error("{file}: cannot read: {reason}")]
    Io {
        /// The scenario file.
        file: PathBuf,
        /// Why it cannot be read (the I/O error).
        reason: String,
    },
    /// An output file (`--plot`, `--log`, …) that cannot be written.
    #[error("{file}: cannot write: {reason}")]
    Write {
        /// The output file.
        file: PathBuf,
        /// Why it cannot be written.
        reason: String,
    },
    /// The text is not valid TOML or does not fit the schema (a missing, unknown or
    /// mistyped key).
    #[error("{file}: {reason}")]
    Parse {
        /// The scenario file.
        file: PathBuf,
        /// The TOML error, with its line and column.
        reason: String,
    },
    /// A field's value is wrong (missing, out of range, of the wrong size, …).
    #[error("{file}: field `{field}`: {reason}")]
    Field {
        /// The scenario file.
        file: PathBuf,
        /// The field, e.g. `constraints.bound` or `subsystem[1].system.A`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A field the library refuses to build a model from (a system, a set, a cost):
    /// the library's own error is kept as the source.
    #[error("{file}: field `{field}`: {source}")]
    Model {
        /// The scenario file.
        file: PathBuf,
        /// The field whose model the library refused.
        field: String,
        /// The library's error.
        #[source]
        source: Box<LibraryError>,
    },
    /// The design built from the file fails (the library's design error).
    #[error("{file}: the design is not admissible: {reason}")]
    Design {
        /// The scenario file.
        file: PathBuf,
        /// The library's reason.
        reason: String,
    },
    /// The explicit (multi-parametric) solution of the scenario's MPC failed.
    #[error("{file}: {reason}")]
    Explicit {
        /// The scenario file.
        file: PathBuf,
        /// The library's reason.
        reason: String,
    },
}

/// The control library's error behind a [`ScenarioError::Model`], kept typed; its
/// message is the library's own.
#[derive(Debug, thiserror::Error)]
pub enum LibraryError {
    /// A design, model or solve error.
    #[error(transparent)]
    Mpc(#[from] mpc::MpcError),
    /// A set operation's error.
    #[error(transparent)]
    Set(#[from] mpc::error::SetError),
}
