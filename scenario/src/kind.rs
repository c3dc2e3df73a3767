//! What a scenario file describes, decided once from its tables, and the kind table: the
//! team kinds the runtime runs, each a scenario type implementing [`KindScenario`] (its
//! name, how its file is recognized and loaded, how its planners and its true team are
//! built, what its referee reports). The runtime, the launcher, the run report and the
//! conformance suite go through the table ([`LoadedTeam`], [`report_of`], [`KIND_NAMES`])
//! instead of naming kinds.
//!
//! Adding a team kind to the scenario files is one parser module (a type implementing
//! [`KindScenario`], [`crate::kind_scenario`]) and one line of `team_kinds!`'s
//! invocation below.

use crate::kind_scenario::Shown;
pub use crate::kind_scenario::{
    BuildError, KindScenario, KindVisitor, LoadedKind, Offsets, ShowReport,
};
use crate::mass_scenario;
use crate::run_file::{check_duration, Clock, RunSettings, MAX_DURATION_MS};
use crate::scenario::{read, ScenarioError};
use crate::uav_scenario;
use mpc::team_kind::{Capacity, TrueTeam};
use std::path::Path;

/// The kind of a scenario file, by the table that marks it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    /// `[[subsystem]]` tables or a `[masses]` family (Ch. 4).
    MassTeam,
    /// `[uav_team]` (Sections 4.6–4.7), with `[rovers]` a rover team (Section 6.3).
    Uav,
    /// `[variable_horizon]` (Sections 2.6–2.7).
    VariableHorizon,
    /// `[predict]` (Ch. 5).
    Predict,
    /// One system (Ch. 2–3).
    Single,
}

/// The kind of the TOML text (text that is not TOML counts as [`FileKind::Single`], whose
/// parser then reports why).
pub fn kind_of(text: &str) -> FileKind {
    if mass_scenario::is_team(text) {
        FileKind::MassTeam
    } else if uav_scenario::is_uav_team(text) {
        FileKind::Uav
    } else if crate::vh_scenario::is_variable_horizon(text) {
        FileKind::VariableHorizon
    } else if crate::predict_scenario::is_predict(text) {
        FileKind::Predict
    } else {
        FileKind::Single
    }
}

/// The kind table: one line per team kind, `Variant(scenario type)`, in the order files
/// are recognized. It makes [`LoadedTeam`] (one variant per kind), [`KIND_NAMES`],
/// [`LoadedTeam::visit`] and [`report_of`].
macro_rules! team_kinds {
    ($($(#[$doc:meta])* $variant:ident($ty:ty),)+) => {
        /// A team scenario the runtime runs, by kind (the kind table's entries).
        pub enum LoadedTeam {
            $($(#[$doc])* $variant(Box<$ty>),)+
        }

        /// The names of the kinds the runtime runs ([`KindScenario::NAME`]).
        pub const KIND_NAMES: &[&str] = &[$(<$ty as KindScenario>::NAME,)+];

        impl LoadedTeam {
            /// What every kind answers.
            pub fn scenario(&self) -> &dyn LoadedKind {
                match self {
                    $(LoadedTeam::$variant(s) => &**s,)+
                }
            }
            /// What every kind answers, for the overrides.
            pub fn scenario_mut(&mut self) -> &mut dyn LoadedKind {
                match self {
                    $(LoadedTeam::$variant(s) => &mut **s,)+
                }
            }
            /// Runs `v` on the scenario with its kind's types.
            pub fn visit<V: KindVisitor>(&self, v: V) -> V::Out {
                match self {
                    $(LoadedTeam::$variant(s) => v.visit(&**s),)+
                }
            }
            /// The kind's name.
            pub fn kind_name(&self) -> &'static str {
                match self {
                    $(LoadedTeam::$variant(_) => <$ty as KindScenario>::NAME,)+
                }
            }
            /// The scenario of the first kind that recognizes the text, loaded; `None` when
            /// no kind does.
            fn load(
                text: &str,
                path: &Path,
                vehicles: Option<usize>,
            ) -> Option<Result<Self, ScenarioError>> {
                $(if <$ty as KindScenario>::recognizes(text) {
                    return Some(<$ty as KindScenario>::load(text, path, vehicles)
                        .map(|s| LoadedTeam::$variant(Box::new(s))));
                })+
                None
            }
        }

        /// The run report of the kind named `name` (as the coordinator announced it).
        pub fn report_of(name: &str) -> Option<Box<dyn ShowReport>> {
            $(if name == <$ty as KindScenario>::NAME {
                return Some(Box::new(Shown::<
                    <<$ty as KindScenario>::World as TrueTeam>::Report,
                >(std::marker::PhantomData)));
            })+
            None
        }
    };
}

team_kinds! {
    /// Linear subsystems with QP subproblems (with `[run.timing]`: Algorithm 4.2).
    Masses(crate::mass_scenario::MassLoaded),
    /// Unicycle rovers steered by Algorithm 6.1 (Section 6.3): a `[uav_team]` with `[rovers]`.
    Rovers(crate::rover_scenario::RoverLoaded),
    /// UAVs with MILP subproblems (Sections 4.6–4.7).
    Uav(crate::uav_scenario::UavLoaded),
}

impl LoadedTeam {
    /// `[run]`, validated.
    pub fn run(&self) -> &RunSettings {
        self.scenario().run()
    }
    /// The largest message the team needs (checked before any process starts).
    pub fn capacity(&self) -> mpc::Result<Capacity> {
        self.scenario().capacity()
    }
    /// Number of subsystems P.
    pub fn size(&self) -> usize {
        self.scenario().size()
    }
    /// The scenario's `name`.
    pub fn name(&self) -> &str {
        self.scenario().name()
    }
    /// See [`LoadedKind::offsets_ms`].
    pub fn offsets_ms(&self) -> Option<Offsets> {
        self.scenario().offsets_ms()
    }
}

/// Command-line overrides of a team scenario's `[run]` (and `--vehicles`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RunOverrides {
    /// `--vehicles`: resize the team.
    pub vehicles: Option<usize>,
    /// `--clock`.
    pub clock: Option<Clock>,
    /// `--steps`.
    pub steps: Option<usize>,
    /// `--seed`: the disturbance seed.
    pub seed: Option<u64>,
    /// `--deadline-ms`.
    pub deadline_ms: Option<f64>,
    /// `--pace-ms`.
    pub pace_ms: Option<f64>,
    /// How long to wait for the coordinator before flying without it, ms.
    pub coordinator_timeout_ms: Option<f64>,
    /// The subproblems' solver (QP teams only).
    pub solver: Option<mpc::solver::SolverKind>,
    /// Realtime clock: model time runs this many times faster than wall time.
    pub time_scale: Option<f64>,
}

/// Loads a team scenario for the runtime with the overrides applied; the error names the
/// file, the field (or flag) and the reason.
pub fn load_team_run(path: &Path, o: &RunOverrides) -> Result<LoadedTeam, ScenarioError> {
    let text = read(path)?;
    let flag = |field: &str, reason: String| ScenarioError::Field {
        file: path.to_path_buf(),
        field: field.into(),
        reason,
    };
    let mut loaded = LoadedTeam::load(&text, path, o.vehicles).unwrap_or_else(|| {
        Err(ScenarioError::Parse {
            file: path.to_path_buf(),
            reason: "the runtime runs team scenarios ([[subsystem]] tables, a [masses] \
                     family or a [uav_team])"
                .into(),
        })
    })?;
    let scenario = loaded.scenario_mut();
    let run = scenario.run_mut();
    if let Some(c) = o.clock {
        run.clock = c;
    }
    if let Some(s) = o.steps {
        if s == 0 {
            return Err(flag("--steps", "must be >= 1".into()));
        }
        run.steps = s;
    }
    if let Some(s) = o.seed {
        run.seed = s;
    }
    if let Some(s) = o.time_scale {
        // the offsets of [run.timing] were read into model time with dt / period_ms,
        // so dividing the wall durations leaves the design unchanged
        if !(s.is_finite() && (1e-3..=1e6).contains(&s)) {
            return Err(flag(
                "--time-scale",
                format!("must be a factor in [0.001, 1e6], got {s}"),
            ));
        }
        run.period_ms /= s;
        run.deadline_ms /= s;
        if let Some(t) = run.coordinator_timeout_ms.as_mut() {
            *t /= s;
        }
    }
    if let Some(d) = o.deadline_ms {
        check_duration(d, false, MAX_DURATION_MS).map_err(|r| flag("--deadline-ms", r))?;
        run.deadline_ms = d;
    }
    if let Some(p) = o.pace_ms {
        check_duration(p, true, MAX_DURATION_MS).map_err(|r| flag("--pace-ms", r))?;
        run.pace_ms = p;
    }
    if let Some(t) = o.coordinator_timeout_ms {
        check_duration(t, false, MAX_DURATION_MS)
            .map_err(|r| flag("--coordinator-timeout-ms", r))?;
        run.coordinator_timeout_ms = Some(t);
    }
    if let Some(kind) = o.solver {
        scenario
            .set_solver(kind)
            .map_err(|reason| flag("--solver", reason))?;
    }
    if scenario.run().clock == Clock::Realtime {
        let np = scenario.size();
        let r = scenario.run();
        if !scenario.staggered() && r.deadline_ms * np as f64 >= r.period_ms {
            return Err(flag(
                "run.deadline_ms",
                format!(
                    "realtime clock: {np} agents × deadline {} ms must fit in the period of {} ms \
                     (set run.deadline_ms / --deadline-ms or run.period_ms)",
                    r.deadline_ms, r.period_ms
                ),
            ));
        }
        scenario.for_realtime();
    }
    Ok(loaded)
}
