//! `dmpc.Scenario`: a scenario file (or TOML text), validated when it is loaded.

use crate::errors::{field_error, scenario_error};
use dmpc_scenario::error::ScenarioError;
use dmpc_scenario::{
    kind_of, mass_scenario, predict_scenario, scenario, uav_scenario, vh_scenario, FileKind,
};
use pyo3::prelude::*;
use std::path::{Path, PathBuf};

/// A scenario: its TOML text, the path that names it in messages, and its kind.
///
/// Load one with `Scenario.load(path)` or `Scenario.from_toml(text, name)`. Loading
/// parses and validates the whole file, so a malformed one raises `dmpc.ScenarioError`
/// naming the file, the field and the reason, as `dmpc design` does.
#[pyclass(module = "dmpc", frozen, from_py_object)]
#[derive(Clone)]
pub struct Scenario {
    pub text: String,
    pub path: PathBuf,
    pub kind: FileKind,
    name: String,
}

/// The kind's name in Python.
pub fn kind_name(k: FileKind) -> &'static str {
    match k {
        FileKind::Single => "single",
        FileKind::MassTeam => "team",
        FileKind::Uav => "uav-team",
        FileKind::VariableHorizon => "variable-horizon",
        FileKind::Predict => "predict",
    }
}

/// Parses the text by its kind; returns the scenario's name.
fn validate(text: &str, path: &Path, kind: FileKind) -> Result<String, ScenarioError> {
    Ok(match kind {
        FileKind::Single => scenario::parse(text, path)?.scenario.name,
        FileKind::MassTeam => mass_scenario::parse(text, path)?.scenario.name,
        FileKind::Uav => uav_scenario::parse(text, path, None, None)?.scenario.name,
        FileKind::VariableHorizon => vh_scenario::parse(text, path)?.scenario.name,
        FileKind::Predict => predict_scenario::parse(text, path)?.scenario.name,
    })
}

impl Scenario {
    fn new(text: String, path: PathBuf) -> PyResult<Self> {
        let kind = kind_of(&text);
        let name = validate(&text, &path, kind).map_err(scenario_error)?;
        Ok(Scenario {
            text,
            path,
            kind,
            name,
        })
    }

    /// The scenario's `name` field.
    pub fn name_str(&self) -> &str {
        &self.name
    }

    /// Refuses a scenario of another kind than `want` for `what`.
    pub fn expect(&self, want: &[FileKind], what: &str) -> PyResult<()> {
        if want.contains(&self.kind) {
            return Ok(());
        }
        let names: Vec<&str> = want.iter().map(|k| kind_name(*k)).collect();
        Err(field_error(
            &self.path,
            "(scenario kind)",
            format!(
                "{what} needs a {} scenario; this is a {} scenario",
                names.join(" or "),
                kind_name(self.kind)
            ),
        ))
    }
}

#[pymethods]
impl Scenario {
    /// Loads and validates a scenario file (TOML).
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        let text = scenario::read(&path).map_err(scenario_error)?;
        Scenario::new(text, path)
    }

    /// Validates scenario text; `name` stands for the file in messages.
    #[staticmethod]
    #[pyo3(signature = (text, name = "<string>"))]
    fn from_toml(text: String, name: &str) -> PyResult<Self> {
        Scenario::new(text, PathBuf::from(name))
    }

    /// The scenario's `name` field.
    #[getter]
    fn name(&self) -> &str {
        &self.name
    }

    /// The file (or the name given to `from_toml`).
    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    /// What the file describes: "single", "team", "uav-team", "variable-horizon" or
    /// "predict".
    #[getter]
    fn kind(&self) -> &'static str {
        kind_name(self.kind)
    }

    /// The TOML text.
    #[getter]
    fn text(&self) -> &str {
        &self.text
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario(name={:?}, kind={:?}, path={:?})",
            self.name,
            kind_name(self.kind),
            self.path.display().to_string()
        )
    }
}

/// A `Scenario` or a path to load.
#[derive(FromPyObject, Clone)]
pub enum ScenarioArg {
    Loaded(Scenario),
    Path(PathBuf),
}

impl ScenarioArg {
    /// The scenario, loaded if a path was given.
    pub fn get(self) -> PyResult<Scenario> {
        match self {
            ScenarioArg::Loaded(s) => Ok(s),
            ScenarioArg::Path(p) => Scenario::load(p),
        }
    }
}
