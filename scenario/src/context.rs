//! Reading a scenario file and the context of its conversion ([`Ctx`]): the file name
//! every error carries, and the matrix and vector readers that name the field.

use crate::error::ScenarioError;
use crate::schema::*;
use mpc::sets::HPolytope;
use nalgebra::{DMatrix, DVector};
use std::path::Path;

/// The context of a conversion: the file and the field-name prefix every error carries.
pub struct Ctx<'a> {
    /// The scenario file, named in every error.
    pub file: &'a Path,
    /// Prepended to field names (e.g. `subsystem[1].` inside a team scenario).
    pub prefix: String,
}

impl<'a> Ctx<'a> {
    /// A context for `file` with no prefix.
    pub fn new(file: &'a Path) -> Self {
        Ctx {
            file,
            prefix: String::new(),
        }
    }

    /// A [`ScenarioError::Field`] naming `field` (with the prefix) and the reason.
    pub fn err(&self, field: &str, reason: impl Into<String>) -> ScenarioError {
        ScenarioError::Field {
            file: self.file.to_path_buf(),
            field: format!("{}{field}", self.prefix),
            reason: reason.into(),
        }
    }

    /// The library refused `field`'s model: its error is kept as the source.
    pub fn model(&self, field: &str, e: impl Into<crate::error::LibraryError>) -> ScenarioError {
        ScenarioError::Model {
            file: self.file.to_path_buf(),
            field: format!("{}{field}", self.prefix),
            source: Box::new(e.into()),
        }
    }

    /// A matrix that must be given as a list of rows.
    pub fn full(&self, field: &str, m: &MatrixSpec) -> Result<DMatrix<f64>, ScenarioError> {
        match m {
            MatrixSpec::Full(rows) => self.rows(field, rows),
            _ => Err(self.err(
                field,
                "expected a matrix as a list of rows, e.g. [[1.0, 0.0], [0.0, 1.0]]",
            )),
        }
    }

    /// A matrix from its rows (equal lengths, finite entries).
    pub fn rows(&self, field: &str, rows: &[Vec<f64>]) -> Result<DMatrix<f64>, ScenarioError> {
        if let Some((i, r)) = rows
            .iter()
            .enumerate()
            .find(|(_, r)| r.len() != rows[0].len())
        {
            return Err(self.err(
                field,
                format!(
                    "row {i} has {} entries, row 0 has {}",
                    r.len(),
                    rows[0].len()
                ),
            ));
        }
        if rows.iter().flatten().any(|v| !v.is_finite()) {
            return Err(self.err(field, "entries must be finite numbers"));
        }
        mpc::linalg::from_rows(rows).ok_or_else(|| self.err(field, "ragged matrix"))
    }

    /// Scalar → s·I(n), list → diag, rows → as given (must be `rows_expected × n`).
    pub fn weight(
        &self,
        field: &str,
        m: &MatrixSpec,
        n: usize,
        square: bool,
    ) -> Result<DMatrix<f64>, ScenarioError> {
        let out = match m {
            MatrixSpec::Scalar(s) => DMatrix::identity(n, n) * *s,
            MatrixSpec::Diagonal(d) => {
                if d.len() != n {
                    return Err(self.err(
                        field,
                        format!("diagonal has {} entries, expected {n}", d.len()),
                    ));
                }
                DMatrix::from_diagonal(&DVector::from_vec(d.clone()))
            }
            MatrixSpec::Full(rows) => self.rows(field, rows)?,
        };
        if out.iter().any(|v| !v.is_finite()) {
            return Err(self.err(field, "entries must be finite numbers"));
        }
        if out.ncols() != n || (square && out.nrows() != n) {
            return Err(self.err(
                field,
                format!(
                    "has shape {}x{}, expected {}x{n}",
                    out.nrows(),
                    out.ncols(),
                    if square { n.to_string() } else { "k".into() }
                ),
            ));
        }
        Ok(out)
    }

    /// `{x : P x ≤ q}` from the fields `{section}.P` and `{section}.q`, with `dim` columns
    /// (`what` names that dimension in messages).
    pub(crate) fn polytope(
        &self,
        section: &str,
        p: &Option<Vec<Vec<f64>>>,
        q: &Option<Vec<f64>>,
        dim: usize,
        what: &str,
    ) -> Result<HPolytope, ScenarioError> {
        let (pf, qf) = (format!("{section}.P"), format!("{section}.q"));
        let p = self.rows(&pf, self.need(&pf, p, "a polytope needs P and q")?)?;
        let q = self.need(&qf, q, "a polytope needs P and q")?;
        if p.ncols() != dim {
            return Err(self.err(&pf, format!("has {} columns, {what} {dim}", p.ncols())));
        }
        if q.len() != p.nrows() {
            return Err(self.err(
                &qf,
                format!("has {} entries, P has {} rows", q.len(), p.nrows()),
            ));
        }
        if let Some(i) = q.iter().position(|v| !v.is_finite()) {
            return Err(self.err(&qf, format!("entry {i} must be a finite number")));
        }
        HPolytope::new(p, DVector::from_vec(q.clone())).map_err(|e| self.model(section, e))
    }

    /// Fields that do not apply to the chosen kind are errors, not silently ignored:
    /// `given` lists every optional field of the section with whether it is present.
    pub(crate) fn only(
        &self,
        section: &str,
        kind: &str,
        given: &[(&str, bool)],
        allowed: &[&str],
    ) -> Result<(), ScenarioError> {
        match given
            .iter()
            .find(|(name, present)| *present && !allowed.contains(name))
        {
            Some((name, _)) => Err(self.err(
                &format!("{section}.{name}"),
                format!("does not apply to {kind}; remove it"),
            )),
            None => Ok(()),
        }
    }

    pub(crate) fn need<'b, T>(
        &self,
        field: &str,
        v: &'b Option<T>,
        why: &str,
    ) -> Result<&'b T, ScenarioError> {
        v.as_ref()
            .ok_or_else(|| self.err(field, format!("missing: {why}")))
    }
}

/// Reads a scenario file's text.
pub fn read(path: &Path) -> Result<String, ScenarioError> {
    std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
        file: path.to_path_buf(),
        reason: e.to_string(),
    })
}

/// Deserialises TOML text, naming the file (and TOML's line/column) in errors.
pub fn from_toml<T: serde::de::DeserializeOwned>(
    text: &str,
    path: &Path,
) -> Result<T, ScenarioError> {
    toml::from_str(text).map_err(|e| {
        // a key missing from the top level is reported by toml at line 1, column 1 (the
        // document is the table), which points at whatever the file starts with
        let top_level = e.span().is_some_and(|s| s.start == 0);
        let reason = if top_level && e.message().starts_with("missing field") {
            format!(
                "{} at the top level of the file (a key before the first [table])",
                e.message().trim_end()
            )
        } else {
            e.to_string().trim_end().to_string()
        };
        ScenarioError::Parse {
            file: path.to_path_buf(),
            reason,
        }
    })
}
