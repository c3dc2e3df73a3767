//! Glue shared by the runtime's three processes (`dmpc-plant`, `dmpc-coordinator`,
//! `dmpc-agent`): the arguments every process takes, loading the team the same way in
//! each, JSON-lines logging, and the conversions between the zero-copy messages and the
//! library's plans. The control math stays in `mpc`; the wire stays in `dmpc-protocol`.

pub mod convert;

use clap::Args;
use dmpc_protocol::{ipc_config, RunDir};
use dmpc_scenario::scenario::ScenarioError;
use dmpc_scenario::team_scenario::{self, Clock, RunSettings, TeamLoaded};
use dmpc_scenario::uav_scenario::{self, UavLoaded};
use std::path::{Path, PathBuf};

/// Arguments of every runtime process (the launcher passes the same to all of them).
#[derive(Debug, Clone, Args)]
pub struct Common {
    /// Team scenario file (TOML).
    #[arg(long)]
    pub scenario: PathBuf,
    /// Run id: the iceoryx2 namespace shared by the run's processes.
    #[arg(long)]
    pub run_id: String,
    /// Folder for this process's JSON-lines log.
    #[arg(long)]
    pub out: PathBuf,
    /// Resize a `[masses]` team to this many vehicles.
    #[arg(long)]
    pub vehicles: Option<usize>,
    /// Override `[run] clock`.
    #[arg(long, value_parser = parse_clock)]
    pub clock: Option<Clock>,
    /// Override `[run] steps`.
    #[arg(long)]
    pub steps: Option<usize>,
    /// Override `[run] seed`.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override `[run] deadline_ms`.
    #[arg(long)]
    pub deadline_ms: Option<f64>,
    /// Override `[run] pace_ms` (lockstep: least wall time per step).
    #[arg(long)]
    pub pace_ms: Option<f64>,
    /// Exit when this process (the launcher) is gone.
    #[arg(long)]
    pub watch_pid: Option<u32>,
}

pub fn parse_clock(s: &str) -> std::result::Result<Clock, String> {
    match s {
        "lockstep" => Ok(Clock::Lockstep),
        "realtime" => Ok(Clock::Realtime),
        _ => Err(format!(
            "unknown clock `{s}`; expected lockstep or realtime"
        )),
    }
}

/// A runtime failure, for the process's exit message and log.
#[derive(Debug)]
pub struct Failure(pub String);

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for Failure {}

impl From<ScenarioError> for Failure {
    fn from(e: ScenarioError) -> Self {
        Failure(e.to_string())
    }
}
impl From<dmpc_protocol::ProtocolError> for Failure {
    fn from(e: dmpc_protocol::ProtocolError) -> Self {
        Failure(e.to_string())
    }
}
impl From<mpc::MpcError> for Failure {
    fn from(e: mpc::MpcError) -> Self {
        Failure(e.to_string())
    }
}
impl From<String> for Failure {
    fn from(e: String) -> Self {
        Failure(e)
    }
}

pub type Result<T> = std::result::Result<T, Failure>;

/// Loads the team scenario with the command-line overrides applied.
pub fn load_team(c: &Common) -> Result<TeamLoaded> {
    let mut t = load_team_file(
        &c.scenario,
        c.vehicles,
        c.clock,
        c.steps,
        c.seed,
        c.deadline_ms,
    )?;
    if let Some(p) = c.pace_ms {
        if !(p.is_finite() && p >= 0.0) {
            return Err(Failure(format!("--pace-ms must be >= 0, got {p}")));
        }
        t.run.pace_ms = p;
    }
    Ok(t)
}

/// As [`load_team`], from explicit values (the launcher uses it too).
pub fn load_team_file(
    path: &Path,
    vehicles: Option<usize>,
    clock: Option<Clock>,
    steps: Option<usize>,
    seed: Option<u64>,
    deadline_ms: Option<f64>,
) -> Result<TeamLoaded> {
    let mut text = dmpc_scenario::scenario::read(path)?;
    if !team_scenario::is_team(&text) {
        return Err(Failure(format!(
            "{}: the runtime runs team scenarios ([[subsystem]] tables or a [masses] family)",
            path.display()
        )));
    }
    if let Some(n) = vehicles {
        text = team_scenario::with_vehicles(&text, path, n)?;
    }
    let mut t = team_scenario::parse(&text, path)?;
    if let Some(c) = clock {
        t.run.clock = c;
    }
    override_run(&mut t.run, steps, seed, deadline_ms)?;
    Ok(t)
}

/// The command-line overrides of `[run]` every scenario kind takes.
fn override_run(
    run: &mut RunSettings,
    steps: Option<usize>,
    seed: Option<u64>,
    deadline_ms: Option<f64>,
) -> Result<()> {
    if let Some(s) = steps {
        if s == 0 {
            return Err(Failure("--steps must be >= 1".into()));
        }
        run.steps = s;
    }
    if let Some(s) = seed {
        run.seed = s;
    }
    if let Some(d) = deadline_ms {
        if !(d.is_finite() && d > 0.0) {
            return Err(Failure(format!("--deadline-ms must be > 0, got {d}")));
        }
        run.deadline_ms = d;
    }
    Ok(())
}

/// True when the scenario file is a UAV team (`[uav_team]`), which the processes run
/// with MILP subproblems; an unreadable file counts as not (loading it reports why).
pub fn is_uav_file(path: &Path) -> bool {
    dmpc_scenario::scenario::read(path).is_ok_and(|t| uav_scenario::is_uav_team(&t))
}

/// Loads a UAV-team scenario with the command-line overrides applied (`--vehicles`
/// resizes the thesis's instance).
pub fn load_uav(c: &Common) -> Result<UavLoaded> {
    let mut t = load_uav_file(&c.scenario, c.vehicles, c.steps, c.seed, c.deadline_ms)?;
    if let Some(c) = c.clock {
        if c == Clock::Realtime {
            return Err(Failure(
                "--clock realtime: UAV teams run under the lockstep clock (each agent's MILP gets run.deadline_ms of wall time)".into(),
            ));
        }
    }
    if let Some(p) = c.pace_ms {
        if !(p.is_finite() && p >= 0.0) {
            return Err(Failure(format!("--pace-ms must be >= 0, got {p}")));
        }
        t.run.pace_ms = p;
    }
    Ok(t)
}

/// As [`load_uav`], from explicit values (the launcher uses it too).
pub fn load_uav_file(
    path: &Path,
    vehicles: Option<usize>,
    steps: Option<usize>,
    seed: Option<u64>,
    deadline_ms: Option<f64>,
) -> Result<UavLoaded> {
    let text = dmpc_scenario::scenario::read(path)?;
    let mut t = uav_scenario::parse(&text, path, vehicles, None)?;
    override_run(&mut t.run, steps, seed, deadline_ms)?;
    Ok(t)
}

/// The run's iceoryx2 configuration.
pub fn config(c: &Common) -> Result<iceoryx2::prelude::Config> {
    let run = RunDir::new(&c.run_id)?;
    Ok(ipc_config(&run)?)
}

/// Installs a JSON-lines `tracing` subscriber writing `<out>/<name>.jsonl`. Each event
/// is written straight to the file (no buffer), so a killed process loses nothing.
pub fn init_logging(out: &Path, name: &str) -> Result<()> {
    std::fs::create_dir_all(out)
        .map_err(|e| Failure(format!("cannot create {}: {e}", out.display())))?;
    let path = out.join(format!("{name}.jsonl"));
    // append: a process restarted by hand keeps the log of its earlier life
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .map_err(|e| Failure(format!("cannot open {}: {e}", path.display())))?;
    tracing_subscriber::fmt()
        .json()
        .flatten_event(true)
        .with_current_span(false)
        .with_span_list(false)
        .with_target(false)
        .with_writer(std::sync::Mutex::new(file))
        .try_init()
        .map_err(|e| Failure(format!("logging: {e}")))
}

/// True while the watched process (if any) lives.
pub fn watched_alive(c: &Common) -> bool {
    c.watch_pid.is_none_or(dmpc_protocol::runs::process_alive)
}
