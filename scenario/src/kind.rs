//! What a scenario file describes, decided once from its tables, and the one loader of
//! team scenarios that the launcher and every runtime process use.

use crate::scenario::{read, ScenarioError};
use crate::team_scenario::{self, check_duration, Clock, RunSettings, TeamLoaded, MAX_DURATION_MS};
use crate::uav_scenario::{self, UavLoaded};
use std::path::Path;

/// The kind of a scenario file, by the table that marks it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    /// `[[subsystem]]` tables or a `[masses]` family (Ch. 4).
    Team,
    /// `[uav_team]` (Sections 4.6–4.7).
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
    if team_scenario::is_team(text) {
        FileKind::Team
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

/// A team scenario the runtime runs, by kind.
pub enum TeamRun {
    /// Linear subsystems with QP subproblems (with `[run.timing]`: Algorithm 4.2).
    Masses(Box<TeamLoaded>),
    /// UAVs with MILP subproblems.
    Uav(Box<UavLoaded>),
}

impl TeamRun {
    pub fn run(&self) -> &RunSettings {
        match self {
            TeamRun::Masses(t) => &t.run,
            TeamRun::Uav(u) => &u.run,
        }
    }
    pub fn run_mut(&mut self) -> &mut RunSettings {
        match self {
            TeamRun::Masses(t) => &mut t.run,
            TeamRun::Uav(u) => &mut u.run,
        }
    }
    /// The largest message the team needs (checked before any process starts).
    pub fn capacity(&self) -> mpc::Result<mpc::team_kind::Capacity> {
        match self {
            TeamRun::Masses(t) => mpc::team_kind::masses::capacity(&t.spec),
            TeamRun::Uav(u) => Ok(mpc::team_kind::uav::capacity(&u.spec)),
        }
    }
    pub fn size(&self) -> usize {
        match self {
            TeamRun::Masses(t) => t.spec.subsystems.len(),
            TeamRun::Uav(u) => u.spec.starts.len(),
        }
    }
    pub fn name(&self) -> &str {
        match self {
            TeamRun::Masses(t) => &t.scenario.name,
            TeamRun::Uav(u) => &u.scenario.name,
        }
    }
    /// Algorithm 4.2's offsets in ms of the period, `(t_p, t̄_p)` per subsystem, and
    /// whether they were derived (a realtime UAV team without `[run.timing]`); `None`:
    /// every subsystem at the step start.
    pub fn offsets_ms(&self) -> Option<Offsets> {
        let ms = |v: &[f64], dt: f64, period_ms: f64| -> Vec<f64> {
            v.iter().map(|t| t / dt * period_ms).collect()
        };
        match self {
            TeamRun::Masses(t) => t.timed.as_ref().map(|x| {
                let tm = &x.team.timing;
                Offsets {
                    measure_ms: ms(&tm.measure, tm.period, t.run.period_ms),
                    apply_ms: ms(&tm.apply, tm.period, t.run.period_ms),
                    derived: false,
                }
            }),
            TeamRun::Uav(u) => u.timing.as_ref().map(|tm| {
                let dt = u.spec.vehicle.dt;
                Offsets {
                    measure_ms: ms(&tm.measure, dt, u.run.period_ms),
                    apply_ms: ms(&tm.apply, dt, u.run.period_ms),
                    derived: u.scenario.run.timing.is_none(),
                }
            }),
        }
    }
}

/// Measurement and application offsets within the period, ms ([`TeamRun::offsets_ms`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Offsets {
    pub measure_ms: Vec<f64>,
    pub apply_ms: Vec<f64>,
    pub derived: bool,
}

/// Command-line overrides of a team scenario's `[run]` (and `--vehicles`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RunOverrides {
    pub vehicles: Option<usize>,
    pub clock: Option<Clock>,
    pub steps: Option<usize>,
    pub seed: Option<u64>,
    pub deadline_ms: Option<f64>,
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
pub fn load_team_run(path: &Path, o: &RunOverrides) -> Result<TeamRun, ScenarioError> {
    let text = read(path)?;
    let flag = |field: &str, reason: String| ScenarioError::Field {
        file: path.to_path_buf(),
        field: field.into(),
        reason,
    };
    let mut loaded = match kind_of(&text) {
        FileKind::Team => {
            let text = match o.vehicles {
                Some(n) => team_scenario::with_vehicles(&text, path, n)?,
                None => text,
            };
            TeamRun::Masses(Box::new(team_scenario::parse(&text, path)?))
        }
        FileKind::Uav => TeamRun::Uav(Box::new(uav_scenario::parse(
            &text, path, o.vehicles, None,
        )?)),
        _ => {
            return Err(ScenarioError::Parse {
                file: path.to_path_buf(),
                reason: "the runtime runs team scenarios ([[subsystem]] tables, a [masses] \
                         family or a [uav_team])"
                    .into(),
            })
        }
    };
    let run = loaded.run_mut();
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
        match &mut loaded {
            TeamRun::Masses(t) => t.scenario.solver.kind = kind,
            TeamRun::Uav(_) => {
                return Err(flag(
                    "--solver",
                    "UAV teams solve mixed-integer programs with HiGHS; --solver chooses \
                     the QP solver of mass teams and single systems"
                        .into(),
                ))
            }
        }
    }
    let run = loaded.run();
    if run.clock == Clock::Realtime {
        let np = loaded.size();
        let staggered = match &loaded {
            TeamRun::Masses(t) => t.timed.is_some(),
            TeamRun::Uav(u) => u.timing.is_some(),
        };
        let r = loaded.run();
        if !staggered && r.deadline_ms * np as f64 >= r.period_ms {
            return Err(flag(
                "run.deadline_ms",
                format!(
                    "realtime clock: {np} agents × deadline {} ms must fit in the period of {} ms \
                     (set run.deadline_ms / --deadline-ms or run.period_ms)",
                    r.deadline_ms, r.period_ms
                ),
            ));
        }
        if let TeamRun::Uav(u) = &mut loaded {
            if u.timing.is_none() {
                u.timing = Some(uav_scenario::slot_timing(np, u.spec.vehicle.dt, &u.run));
            }
        }
    }
    Ok(loaded)
}
