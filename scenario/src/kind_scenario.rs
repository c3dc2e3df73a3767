//! What a team kind's scenario type implements to be an entry of the kind table
//! ([`crate::kind`]): what every loaded team answers ([`LoadedKind`]), how the kind's
//! file is recognized and loaded and its planners and true team built
//! ([`KindScenario`]), and its run report read from the logs ([`ShowReport`]).

use crate::run_file::RunSettings;
use crate::scenario::ScenarioError;
use mpc::team_kind::{Capacity, KindReport, PlanarPaths, Refereed, TeamKind, TrueTeam};
use serde_json::{Map, Value};
use std::path::Path;

/// Why a kind's planners or true team could not be built: the scenario's fault (it names
/// the file and field) or the design's, as the library says it.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    /// The scenario (file, field, reason).
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The design or a model, as the library reports it.
    #[error(transparent)]
    Mpc(#[from] mpc::MpcError),
}

/// What every loaded team scenario answers, whatever its kind (object safe: the launcher
/// and the runtime read it through [`crate::kind::LoadedTeam::scenario`]).
pub trait LoadedKind: Send + Sync {
    /// The scenario's `name`.
    fn name(&self) -> &str;
    /// `[run]`, validated.
    fn run(&self) -> &RunSettings;
    /// `[run]`, for the command-line overrides.
    fn run_mut(&mut self) -> &mut RunSettings;
    /// Number of subsystems P.
    fn size(&self) -> usize;
    /// The largest message the team needs (checked before any process starts).
    fn capacity(&self) -> mpc::Result<Capacity>;
    /// Algorithm 4.2's offsets in ms of the period, `(t_p, t̄_p)` per subsystem, and
    /// whether they were derived; `None`: every subsystem at the step start.
    fn offsets_ms(&self) -> Option<Offsets>;
    /// True when the subsystems are measured and commanded at their own offsets.
    fn staggered(&self) -> bool;
    /// `--solver`: the subproblems' QP solver; `Err(reason)` when the kind has none to
    /// choose.
    fn set_solver(&mut self, kind: mpc::solver::SolverKind) -> Result<(), String>;
    /// The realtime clock was chosen: a kind that needs offsets derives them here.
    fn for_realtime(&mut self) {}
}

/// A team kind as a scenario file gives it: an entry of the kind table ([`crate::kind`]).
pub trait KindScenario: LoadedKind + Sized + 'static {
    /// The kind's name, as its planners' [`mpc::team_kind::Team::name`] says it.
    const NAME: &'static str;
    /// The planners' side.
    type Kind: TeamKind;
    /// The plant's side.
    type World: TrueTeam;
    /// True when the TOML text is a scenario of this kind.
    fn recognizes(text: &str) -> bool;
    /// Loads the text of `path` with `--vehicles` (`vehicles`) applied.
    fn load(text: &str, path: &Path, vehicles: Option<usize>) -> Result<Self, ScenarioError>;
    /// The planners' side of the team.
    fn planners(&self) -> Result<Self::Kind, BuildError>;
    /// The true team.
    fn plant(&self) -> Result<Self::World, BuildError>;
}

/// A body generic over the kind of a loaded team scenario ([`crate::kind::LoadedTeam::visit`]).
pub trait KindVisitor {
    /// What the body gives.
    type Out;
    /// The body, for the scenario `s` of kind `S`.
    fn visit<S: KindScenario>(self, s: &S) -> Self::Out;
}

/// The run report of a kind's referee, read from the logs' JSON ([`crate::kind::report_of`]).
pub trait ShowReport {
    /// The run table's lines for the kind's totals (the plant's `summary` object).
    fn table(&self, summary: &Map<String, Value>) -> Result<Vec<String>, String>;
    /// The figure of the true paths, from the totals and the refereed steps.
    fn paths(
        &self,
        summary: &Map<String, Value>,
        steps: &[Refereed<Map<String, Value>>],
    ) -> Result<Option<PlanarPaths>, String>;
}

/// A kind's [`KindReport`] as a [`ShowReport`] ([`crate::kind::report_of`]).
pub(crate) struct Shown<R>(pub(crate) std::marker::PhantomData<R>);

fn typed<T: serde::de::DeserializeOwned>(m: &Map<String, Value>) -> Result<T, String> {
    serde_json::from_value(Value::Object(m.clone())).map_err(|e| e.to_string())
}

impl<R: KindReport> ShowReport for Shown<R> {
    fn table(&self, summary: &Map<String, Value>) -> Result<Vec<String>, String> {
        Ok(R::table(&typed(summary)?))
    }
    fn paths(
        &self,
        summary: &Map<String, Value>,
        steps: &[Refereed<Map<String, Value>>],
    ) -> Result<Option<PlanarPaths>, String> {
        let steps = steps
            .iter()
            .map(|r| r.clone().try_map(|k| typed(&k)))
            .collect::<Result<Vec<_>, String>>()?;
        Ok(R::paths(&typed(summary)?, &steps))
    }
}

/// Measurement and application offsets within the period, ms ([`LoadedKind::offsets_ms`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Offsets {
    /// `t_p` per subsystem, ms after the step start.
    pub measure_ms: Vec<f64>,
    /// `t̄_p` per subsystem, ms after the step start.
    pub apply_ms: Vec<f64>,
    /// True when the runtime derived them (a realtime UAV team without `[run.timing]`).
    pub derived: bool,
}

impl Offsets {
    /// Offsets from model-time instants `measure`/`apply` of a period `dt` that lasts
    /// `period_ms`.
    pub fn from_model(
        measure: &[f64],
        apply: &[f64],
        dt: f64,
        period_ms: f64,
        derived: bool,
    ) -> Self {
        let ms = |v: &[f64]| -> Vec<f64> { v.iter().map(|t| t / dt * period_ms).collect() };
        Self {
            measure_ms: ms(measure),
            apply_ms: ms(apply),
            derived,
        }
    }
}
