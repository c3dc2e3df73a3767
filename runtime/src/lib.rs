//! Glue shared by the runtime's three processes (`dmpc-plant`, `dmpc-coordinator`,
//! `dmpc-agent`): the arguments every process takes, loading the team the same way in
//! each and building its team kind ([`with_planners`], [`with_plant`]), the typed event
//! log ([`events`]), and the conversions between the zero-copy messages and the
//! library's flat plans ([`convert`]). The control math stays in `mpc`; the wire stays
//! in `dmpc-protocol`.

#![warn(missing_docs)]

pub mod closed_loop;
pub mod conformance;
pub mod convert;
pub mod driver;
pub mod events;
pub mod hosts;
pub mod machine;
pub mod message;
pub mod recorder;
pub mod replay;
pub mod serde_io;
pub mod sim;
pub mod wire;

use clap::Args;
use dmpc_protocol::{ipc_config, RunDir, Sizes};
use dmpc_scenario::run_file::{Clock, RunSettings};
use dmpc_scenario::scenario::ScenarioError;
use dmpc_scenario::{BuildError, KindScenario, KindVisitor, LoadedTeam, RunOverrides};
use mpc::team_kind::{Capacity, TeamKind, TrueTeam};
use std::path::PathBuf;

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
    /// The overrides of the scenario's `[run]`.
    #[command(flatten)]
    pub flags: RunFlags,
    /// Exit when this process (the launcher) is gone.
    #[arg(long)]
    pub watch_pid: Option<u32>,
    /// The host this process runs on, by its index in the run's hosts file (0 on a
    /// single host). Clock stamps and pids that other hosts send are never compared
    /// with this host's own (see `machine::Liveness`).
    #[arg(long, default_value_t = 0)]
    pub host: u32,
}

/// The arguments of an agent process (`dmpc-agent`; its flight recording's start
/// frame holds them, and `dmpc replay` parses them back with this same type).
#[derive(Debug, Clone, Args)]
pub struct AgentArgs {
    /// The arguments every process takes.
    #[command(flatten)]
    pub common: Common,
    /// The subsystem this agent plans for.
    #[arg(long)]
    pub subsystem: usize,
    /// Busy-poll for the token instead of blocking (lowest latency, one core busy).
    #[arg(long)]
    pub spin: bool,
}

/// The flags that override a team scenario's `[run]` (and `--vehicles`): `dmpc run`
/// takes them and passes the same to every process it starts.
#[derive(Debug, Clone, Default, Args)]
pub struct RunFlags {
    /// Resize the team to N vehicles (a `[masses]` family or a `[uav_team]` instance).
    #[arg(long)]
    pub vehicles: Option<usize>,
    /// lockstep (virtual time, deterministic) or realtime (wall-clock period `run.period_ms`).
    #[arg(long, value_parser = parse_clock)]
    pub clock: Option<Clock>,
    /// Steps to run (default: `run.steps`, else the scenario's `sim` steps).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Seed of the disturbance stream (default: `run.seed`, else `sim.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Per-agent deadline (ms) from token to plan; a later plan is replaced by the
    /// coordinator's stand-in.
    #[arg(long)]
    pub deadline_ms: Option<f64>,
    /// Lockstep: least wall time per step, ms (for demos and fault injection).
    #[arg(long)]
    pub pace_ms: Option<f64>,
    /// The subproblems' QP solver: auto, active-set or clarabel (default: the scenario's
    /// `[solver] kind`; mass teams only).
    #[arg(long)]
    pub solver: Option<mpc::solver::SolverKind>,
    /// How long agents and the plant wait for the coordinator (a token, a commit) before
    /// they fly the candidate continuation without it, ms (default: `run.coordinator_timeout_ms`,
    /// else the larger of 1 s and 2 × deadline × agents).
    #[arg(long)]
    pub coordinator_timeout_ms: Option<f64>,
    /// Realtime clock: run the model this many times faster than wall time (the period,
    /// the deadline and the measurement offsets of `[run]` are divided by it; model
    /// times, hence the design, do not change). E.g. 100 for Section 6.3's 6 s rover steps.
    #[arg(long)]
    pub time_scale: Option<f64>,
    /// Every process records its machine's inputs in its flight recording too, so that
    /// `dmpc replay RUN_DIR --machine NAME` runs the machine again on them and compares
    /// what it did (an agent then records every plan it receives: larger recordings).
    #[arg(long)]
    pub record_inputs: bool,
}

impl RunFlags {
    /// The loader's overrides.
    pub fn overrides(&self) -> RunOverrides {
        RunOverrides {
            vehicles: self.vehicles,
            clock: self.clock,
            steps: self.steps,
            seed: self.seed,
            deadline_ms: self.deadline_ms,
            pace_ms: self.pace_ms,
            coordinator_timeout_ms: self.coordinator_timeout_ms,
            solver: self.solver,
            time_scale: self.time_scale,
        }
    }
    /// The same flags as command-line arguments (for the processes a launcher starts).
    pub fn to_args(&self) -> Vec<String> {
        let mut a = Vec::new();
        let mut opt = |flag: &str, v: Option<String>| {
            if let Some(v) = v {
                a.push(flag.to_string());
                a.push(v);
            }
        };
        opt("--vehicles", self.vehicles.map(|v| v.to_string()));
        opt("--clock", self.clock.map(|c| clock_name(c).to_string()));
        opt("--steps", self.steps.map(|v| v.to_string()));
        opt("--seed", self.seed.map(|v| v.to_string()));
        opt("--deadline-ms", self.deadline_ms.map(|v| v.to_string()));
        opt("--time-scale", self.time_scale.map(|v| v.to_string()));
        opt("--pace-ms", self.pace_ms.map(|v| v.to_string()));
        opt("--solver", self.solver.map(|v| v.to_string()));
        opt(
            "--coordinator-timeout-ms",
            self.coordinator_timeout_ms.map(|v| v.to_string()),
        );
        if self.record_inputs {
            a.push("--record-inputs".into());
        }
        a
    }
}

/// Parses `--clock`: `lockstep` or `realtime`.
pub fn parse_clock(s: &str) -> std::result::Result<Clock, String> {
    match s {
        "lockstep" => Ok(Clock::Lockstep),
        "realtime" => Ok(Clock::Realtime),
        _ => Err(format!(
            "unknown clock `{s}`; expected lockstep or realtime"
        )),
    }
}

/// Why a runtime process stopped, for its exit message and its `failure` event. The
/// errors of the layers below are kept as sources.
#[derive(Debug, thiserror::Error)]
pub enum Failure {
    /// The scenario file or a command-line override.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The shared-memory transport (iceoryx2).
    #[error(transparent)]
    Protocol(#[from] dmpc_protocol::ProtocolError),
    /// The control library: a design, a solve or a plan that does not fit.
    #[error(transparent)]
    Mpc(#[from] mpc::MpcError),
    /// The team kind cannot do what the scenario file asks for (e.g. late commands).
    #[error("{}: {reason}", file.display())]
    InScenario {
        /// The scenario file.
        file: std::path::PathBuf,
        /// What the kind cannot do.
        reason: String,
    },
    /// A command-line argument does not fit the team.
    #[error("{0}")]
    Argument(String),
    /// The run's folder or its iceoryx2 namespace cannot be set up.
    #[error("{0}")]
    RunFolder(String),
    /// The process that started this one exited, so this one stops too.
    #[error("the launcher is gone")]
    LauncherGone,
    /// The team did not come together.
    #[error("startup: {0}")]
    Startup(String),
    /// A plan whose lengths do not fit its header: `which` says whose and where it was
    /// read (`the plan message of subsystem`, `a recorded plan of subsystem`, …).
    #[error("{which} {subsystem} has inconsistent lengths")]
    InconsistentPlan {
        /// Whose plan and where it was read (the start of the message).
        which: &'static str,
        /// The plan's subsystem.
        subsystem: usize,
    },
    /// A measurement whose dimensions are not the subsystem's.
    #[error(
        "the measurement of subsystem {subsystem} at step {step} has dimensions {got:?}, expected {expected:?}"
    )]
    MeasurementDims {
        /// The subsystem measured.
        subsystem: usize,
        /// The step measured.
        step: u64,
        /// The lengths received: (measurement `z`, control in force).
        got: (usize, usize),
        /// The subsystem's state and input dimensions.
        expected: (usize, usize),
    },
    /// The coordinator waited a period for a subsystem's measurement, in vain.
    #[error("no measurement of subsystem {subsystem} at step {step}")]
    NoMeasurement {
        /// The subsystem.
        subsystem: usize,
        /// The step.
        step: u64,
    },
    /// The plant did not publish a step's measurements within the plant timeout.
    #[error("the plant did not publish the measurements of step {step}")]
    PlantSilent {
        /// The step.
        step: u64,
    },
    /// A restarted coordinator could not resume: the plant sequenced no step by it
    /// (`step` `None`), or subsystems have no standing plan.
    #[error("{}", resume_failed(*.step, .missing))]
    ResumeFailed {
        /// The step it would resume at (`None`: none sequenced by it).
        step: Option<u64>,
        /// The subsystems without a standing plan.
        missing: Vec<usize>,
    },
    /// A plan the token names never reached the agent.
    #[error(
        "the plan of subsystem {subsystem} made at step {step} (source {source_id}) never arrived"
    )]
    PlanNeverArrived {
        /// The plan's subsystem.
        subsystem: usize,
        /// The step the plan was made at.
        step: u64,
        /// Who made it (`dmpc_protocol::SOURCE_*`).
        source_id: u32,
    },
    /// The coordinator died before the initial plans: there is nothing to fly.
    #[error(
        "the coordinator (pid {pid}) died before the initial plans (Algorithm 4.1 step 1): nothing to fly"
    )]
    NothingToFly {
        /// The coordinator's pid.
        pid: u32,
    },
    /// With the coordinator lost, agents sent no continuation in time.
    #[error(
        "step {step}: no command from subsystem(s) {subsystems:?} within {waited_ms:.0} ms: the coordinator is lost and their agents sent no continuation"
    )]
    NoContinuation {
        /// The step without commands.
        step: u64,
        /// The subsystems whose command did not come.
        subsystems: Vec<usize>,
        /// How long the plant waited, ms (twice the coordinator timeout).
        waited_ms: f64,
    },
    /// Lockstep: the committed source sent no command for a subsystem.
    #[error("step {step}: no command for subsystem {subsystem} from the committed source")]
    NoCommand {
        /// The step.
        step: u64,
        /// The subsystem without a command.
        subsystem: usize,
    },
    /// A machine's recording built another machine than the one asked for.
    #[error("the machine to build is a {want}, but the recording built {built}")]
    WrongMachine {
        /// The machine asked for.
        want: &'static str,
        /// The machine the recording built.
        built: String,
    },
    /// A flight recording that cannot be replayed as asked.
    #[error("{}: {why}", file.display())]
    Recording {
        /// The recording.
        file: std::path::PathBuf,
        /// Why it cannot be replayed.
        why: RecordingFault,
    },
    /// A plan a replay needs is not in the recordings.
    #[error("{0}")]
    NotRecorded(NotRecorded),
    /// A host's link (Zenoh) failed or reached no other host; the message names the host.
    #[error("{0}")]
    Link(String),
    /// The team kind cannot do what the run asks of it (e.g. commands acting part-way
    /// through a step, for the realtime clock): the kind's reason.
    #[error("{0}")]
    Unsupported(String),
    /// A flight recording that cannot be read (the file, the frame and why).
    #[error("{0}")]
    RecordingUnreadable(String),
    /// The simulated run did not end (a deadlock or livelock).
    #[error("the simulated run hung: {0}")]
    Hung(String),
    /// The plant's summary, as logged, does not read back as the kind's type.
    #[error("the plant's summary does not read back: {0}")]
    SummaryUnreadable(String),
    /// In realtime, the plant moved on while the team was still planning.
    #[error(
        "realtime overrun: the plant {what} while the team was planning step {step}; lengthen run.period_ms or shorten the deadline"
    )]
    Overrun {
        /// What the plant did (reached a step, measured a subsystem).
        what: String,
        /// The step the team was planning.
        step: u64,
    },
    /// The plant went on without the coordinator (it was paused or slow past the
    /// coordinator timeout): the coordinator resumes the run instead of failing.
    #[error("the plant went on without the coordinator at step {step}")]
    Bypassed {
        /// The step the plant went on at.
        step: u64,
    },
    /// A subproblem had no solution: robust feasibility (Theorem 4.1) does not hold
    /// for this run, so it stops rather than fly on.
    #[error(
        "infeasible subproblem of subsystem {subsystem} at step {step}: the run stops (Theorem 4.1's assumptions do not hold)"
    )]
    Infeasible {
        /// The subsystem.
        subsystem: usize,
        /// The step.
        step: u64,
    },
}

/// [`Failure::ResumeFailed`]'s message.
fn resume_failed(step: Option<u64>, missing: &[usize]) -> String {
    match step {
        None => "resume: the plant sequenced no step by this coordinator".into(),
        Some(k) => format!("resume at step {k}: no standing plan from subsystem(s) {missing:?}"),
    }
}

/// Why a flight recording cannot be replayed as asked ([`Failure::Recording`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RecordingFault {
    /// No recording of the process in the run folder.
    #[error("no recording of {name} in this run folder")]
    Missing {
        /// The process's run name (`plant`, `coordinator`, `agent-<p>`).
        name: String,
    },
    /// The recording's first frame is not a start frame.
    #[error("the recording does not begin with a start frame")]
    NoStartFrame,
    /// The command line recorded in the start frame does not parse.
    #[error("the recorded command line does not parse: {0}")]
    CommandLine(String),
    /// Recorded by another subsystem's agent.
    #[error("recorded by the agent of subsystem {recorded}, not {wanted}")]
    OtherAgent {
        /// The subsystem of the agent that recorded it.
        recorded: usize,
        /// The subsystem asked for.
        wanted: usize,
    },
    /// A life recorded without `--record-inputs`.
    #[error("life {life} recorded no inputs (run with --record-inputs to replay the machine)")]
    NoInputs {
        /// The life, counted from 0 (a restarted process is a new life).
        life: usize,
    },
}

/// A plan a replay needs that the recordings do not hold ([`Failure::NotRecorded`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NotRecorded {
    /// The plan the agent sent at a step.
    #[error(
        "step {step}: the plan agent {subsystem} sent at step {sent_at} is not in its recording"
    )]
    Sent {
        /// The step replayed.
        step: u64,
        /// The agent's subsystem.
        subsystem: usize,
        /// The step it sent the plan at (as the token names it).
        sent_at: u64,
    },
    /// A plan the coordinator took.
    #[error(
        "step {step}: the plan of subsystem {subsystem} made at step {made_at} (source {source_id}) is not in the coordinator's recording"
    )]
    Taken {
        /// The step replayed.
        step: u64,
        /// The plan's subsystem.
        subsystem: u32,
        /// The step the plan was made at.
        made_at: u64,
        /// Who made it (`dmpc_protocol::SOURCE_*`).
        source_id: u32,
    },
    /// A recorded plan names a subsystem the team does not have.
    #[error("a recorded plan names subsystem {0}")]
    Subsystem(usize),
}

impl From<BuildError> for Failure {
    fn from(e: BuildError) -> Self {
        match e {
            BuildError::Scenario(s) => Failure::Scenario(s),
            BuildError::Mpc(m) => Failure::Mpc(m),
        }
    }
}

/// A runtime result: [`Failure`] on error.
pub type Result<T> = std::result::Result<T, Failure>;

/// Loads the team scenario with the command-line overrides applied: the one loader of
/// the launcher and every process.
pub fn load(c: &Common) -> Result<LoadedTeam> {
    // every header this process stamps says on which host's clock
    dmpc_protocol::set_this_host(c.host);
    Ok(dmpc_scenario::load_team_run(
        &c.scenario,
        &c.flags.overrides(),
    )?)
}

/// A process loop generic over the planners' side of a team kind (agent, coordinator).
pub trait WithPlanners {
    /// What the loop returns.
    type Out;
    /// Runs the loop with the planners' kind, the run settings and the run's message sizes.
    fn run<K: TeamKind>(self, kind: K, run: &RunSettings, sizes: Sizes) -> Result<Self::Out>;
}

/// A process loop generic over the plant's side of a team kind.
pub trait WithPlant {
    /// What the loop returns.
    type Out;
    /// Runs the loop with the true team, the run settings and the run's message sizes.
    fn run<T: TrueTeam>(self, world: T, run: &RunSettings, sizes: Sizes) -> Result<Self::Out>;
}

/// Builds the team kind the scenario describes and hands it to `v`: the kind table
/// ([`dmpc_scenario::LoadedTeam`]) chooses the kind, no process names one.
pub fn with_planners<V: WithPlanners>(team: &LoadedTeam, v: V) -> Result<V::Out> {
    struct Visit<V>(V, Sizes);
    impl<V: WithPlanners> KindVisitor for Visit<V> {
        type Out = Result<V::Out>;
        fn visit<S: KindScenario>(self, s: &S) -> Self::Out {
            self.0.run(s.planners()?, s.run(), self.1)
        }
    }
    team.visit(Visit(v, sizes(&team.capacity()?)))
}

/// Builds the true team the scenario describes and hands it to `v`.
pub fn with_plant<V: WithPlant>(team: &LoadedTeam, v: V) -> Result<V::Out> {
    struct Visit<V>(V, Sizes);
    impl<V: WithPlant> KindVisitor for Visit<V> {
        type Out = Result<V::Out>;
        fn visit<S: KindScenario>(self, s: &S) -> Self::Out {
            self.0.run(s.plant()?, s.run(), self.1)
        }
    }
    team.visit(Visit(v, sizes(&team.capacity()?)))
}

/// Designs the team as the processes will (the planners' kind and the true team)
/// without starting anything: the launcher calls it before it spawns, so a design that
/// fails (a disturbance too large for the sets, a UAV goal no plan reaches) is an error
/// naming the file at once, not a coordinator failure seconds after the start.
pub fn check_design(
    path: &std::path::Path,
    team: &LoadedTeam,
) -> std::result::Result<(), ScenarioError> {
    struct Planners;
    impl WithPlanners for Planners {
        type Out = ();
        fn run<K: TeamKind>(self, _: K, _: &RunSettings, _: Sizes) -> Result<()> {
            Ok(())
        }
    }
    struct World;
    impl WithPlant for World {
        type Out = ();
        fn run<T: TrueTeam>(self, _: T, _: &RunSettings, _: Sizes) -> Result<()> {
            Ok(())
        }
    }
    with_planners(team, Planners)
        .and_then(|()| with_plant(team, World))
        .map_err(|e| match e {
            Failure::Scenario(s) => s,
            other => ScenarioError::Design {
                file: path.to_path_buf(),
                reason: other.to_string(),
            },
        })
}

/// A body generic over both sides of a team kind: the planners and the true team
/// (the simulator, the in-process run).
pub trait WithTeam {
    /// What the body returns.
    type Out;
    /// Runs the body with the planners' kind, the true team and the run settings.
    fn run<K: TeamKind, T: TrueTeam>(
        self,
        kind: K,
        world: T,
        run: &RunSettings,
    ) -> Result<Self::Out>;
}

/// Builds both sides of the team the scenario describes ([`with_planners`] and
/// [`with_plant`]) and hands them to `v`.
pub fn with_team<V: WithTeam>(team: &LoadedTeam, v: V) -> Result<V::Out> {
    struct Visit<V>(V);
    impl<V: WithTeam> KindVisitor for Visit<V> {
        type Out = Result<V::Out>;
        fn visit<S: KindScenario>(self, s: &S) -> Self::Out {
            self.0.run(s.planners()?, s.plant()?, s.run())
        }
    }
    team.visit(Visit(v))
}

/// Algorithm 4.1 in one process ([`sim::lockstep()`]) for the team the scenario describes,
/// with the kind and the true team the processes build: what a lockstep run of the
/// processes reproduces bit for bit (the agents' solver limits included).
pub fn in_process(team: &LoadedTeam) -> Result<sim::AnyKindRun> {
    struct InProcess;
    impl WithTeam for InProcess {
        type Out = sim::AnyKindRun;
        fn run<K: TeamKind, T: TrueTeam>(
            self,
            mut kind: K,
            world: T,
            run: &RunSettings,
        ) -> Result<sim::AnyKindRun> {
            kind.set_deadline(run.deadline_ms / 1e3);
            let run = RunSettings {
                clock: dmpc_scenario::run_file::Clock::Lockstep,
                ..run.clone()
            };
            Ok(sim::erase(sim::lockstep_with(&kind, &world, &run)?))
        }
    }
    with_team(team, InProcess)
}

/// The run's message sizes, from the largest message the team needs: every process
/// computes them from the same scenario, so all create and open the same services.
pub fn sizes(c: &Capacity) -> dmpc_protocol::Sizes {
    dmpc_protocol::Sizes::new(c.subsystems, c.horizon, c.nx, c.nu, c.rows)
}

/// The run's iceoryx2 configuration.
pub fn config(c: &Common) -> Result<iceoryx2::prelude::Config> {
    let run = RunDir::new(&c.run_id).map_err(Failure::Argument)?;
    ipc_config(&run).map_err(Failure::RunFolder)
}

/// The file in a run folder where the launcher records each process's pid by name
/// (`plant`, `coordinator`, `agent-<p>`).
pub const PIDS_FILE: &str = "pids.json";

/// The pids the launcher recorded in run folder `out`; `None` until it has written them
/// (or when the processes were started by hand).
pub fn launched_pids(out: &std::path::Path) -> Option<std::collections::HashMap<String, u32>> {
    let text = std::fs::read_to_string(out.join(PIDS_FILE)).ok()?;
    serde_json::from_str(&text).ok()
}

/// True while the watched process (if any) lives.
pub fn watched_alive(c: &Common) -> bool {
    c.watch_pid.is_none_or(dmpc_protocol::runs::process_alive)
}

/// The `main` of every process: opens `<out>/<name>.jsonl`, runs `body`, and on failure
/// logs a `failure` event and prints the reason.
pub fn process_main(
    out: &std::path::Path,
    name: &str,
    body: impl FnOnce() -> Result<()>,
) -> std::process::ExitCode {
    if let Err(e) = events::open(out, name) {
        eprintln!("{name}: {e}");
        return std::process::ExitCode::FAILURE;
    }
    report_panics(name);
    match body() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            events::emit(&events::Event::Failure {
                reason: e.to_string(),
            });
            eprintln!("{name}: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// A panic (a defect, never bad input) still says what happened: its message and place
/// go to the event log as a `failure` and to stderr as one line `<name>: panicked at …`,
/// which is what the launcher reports (not Rust's `RUST_BACKTRACE` note after it).
fn report_panics(name: &str) {
    let name = name.to_string();
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "(no message)".into());
        let place = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()))
            .unwrap_or_default();
        let reason = format!("panicked{place}: {msg}");
        events::emit(&events::Event::Failure {
            reason: reason.clone(),
        });
        default(info);
        eprintln!("{name}: {reason}");
    }));
}

/// The line of a process's stderr that says why it stopped: its own last `<name>: …`
/// line (an error or a panic, see [`process_main`]), else its last line.
pub fn stop_reason(name: &str, stderr: &str) -> String {
    let own = format!("{name}: ");
    stderr
        .lines()
        .rev()
        .find(|l| l.starts_with(&own))
        .map(|l| l[own.len()..].to_string())
        .or_else(|| {
            stderr
                .lines()
                .rev()
                .find(|l| !l.trim().is_empty())
                .map(str::to_string)
        })
        .unwrap_or_default()
        .trim()
        .to_string()
}

/// The wall time subsystem p's subproblem may take, s: `run.deadline_ms`; with offsets
/// in realtime, its allowance `t̄_p − t_p` (the plan is due at its application instant).
pub fn agent_deadline_s(timing: &mpc::team_kind::Timing, run: &RunSettings, p: usize) -> f64 {
    if timing.staggered && run.clock == Clock::Realtime {
        timing.allowance(p) / timing.period * run.period_ms / 1e3
    } else {
        run.deadline_ms / 1e3
    }
}

/// An agent's turn's outcome: the status of its plan (`STATUS_*`) and the plan it
/// holds after it (the solve's or the candidate, made from `x`; with neither, the one it
/// was named, whose first input must not act).
pub fn agent_outcome<P>(
    plan: Option<P>,
    fallback: bool,
    x: &nalgebra::DVector<f64>,
    named_own: mpc::team_kind::Held<P>,
) -> (u32, mpc::team_kind::Held<P>) {
    use dmpc_protocol::{STATUS_FALLBACK, STATUS_INFEASIBLE, STATUS_SOLVED};
    match plan {
        None => (STATUS_INFEASIBLE, named_own),
        Some(plan) => (
            if fallback {
                STATUS_FALLBACK
            } else {
                STATUS_SOLVED
            },
            mpc::team_kind::Held {
                plan,
                from: x.clone(),
            },
        ),
    }
}

/// The clock's name as the scenario spells it.
pub fn clock_name(c: Clock) -> &'static str {
    match c {
        Clock::Lockstep => "lockstep",
        Clock::Realtime => "realtime",
    }
}

#[cfg(test)]
mod tests {
    use super::stop_reason;

    #[test]
    fn a_stop_reason_is_the_processs_own_line() {
        let panicked = "thread 'main' panicked at plant/src/main.rs:3:5:\n\
                        cannot convert float seconds to Duration\n\
                        note: run with `RUST_BACKTRACE=1` environment variable to display a backtrace\n\
                        plant: panicked at plant/src/main.rs:3: cannot convert float seconds to Duration\n";
        assert_eq!(
            stop_reason("plant", panicked),
            "panicked at plant/src/main.rs:3: cannot convert float seconds to Duration"
        );
        assert_eq!(stop_reason("agent-1", "agent-1: no plan\n"), "no plan");
        assert_eq!(stop_reason("plant", "something else\n\n"), "something else");
        assert_eq!(stop_reason("plant", ""), "");
    }
}
