//! The deterministic simulator (the models: FoundationDB's simulation, TigerBeetle's
//! VOPR): every process of a team — the plant, the coordinator, one agent per
//! subsystem — as its state machine ([`crate::machine`]), in one thread, on virtual
//! time, every message through a simulated transport, with seeded latencies, solve
//! times and faults ([`Fault`]: kill and restart, pause, always-late agents, failing
//! solvers). A run is a
//! pure function of the team, its run settings, the [`Schedule`] and the seed, so every
//! failure it finds is reproducible.
//!
//! The transport is iceoryx2's on one host: a sample is in every subscriber's buffer
//! the moment it is published (buffers hold what the run's services hold; the oldest
//! sample goes when one is full), and the subscriber wakes a hop's latency later and
//! takes everything buffered. A restarted process gets the service's history (the
//! last sample or plans) at the next publish on it, as iceoryx2 delivers history; a
//! killed process's buffers go with it. A process is busy while it computes (a
//! subproblem's solve time is drawn, not measured, so runs do not depend on the
//! machine): what arrives meanwhile waits for it, as does a paused one's.
//!
//! A team split over hosts ([`Schedule::hosts`]; the plant and the coordinator share
//! one, as every hosts file has them) has one iceoryx2 domain per host and the link
//! between them: a sample crosses to another host after the link's latency
//! ([`SimConfig::link_ms`]), in order per pair of hosts, into that host's buffers and
//! history. A pid means nothing on another host: a process is seen gone only by
//! watchers on its own host, and the others judge a remote peer by what they hear of
//! it. Network faults: a host cut off from the others for a while (a partition: what
//! would cross is lost) and a link that delays what crosses it.

pub mod chaos;
pub mod lockstep;

pub use lockstep::{erase, lockstep, lockstep_settings, lockstep_with, AnyKindRun, KindRun, RunOf};

use crate::events::{Event, PlantDone};
use crate::machine::{
    Agent, Coordinator, Input, Launched, Machine, Msg, Nanos, Output, Peer, Plant, Service,
};
use crate::recorder::{PlanMsg, Record};
use dmpc_scenario::run_file::RunSettings;
use mpc::team_kind::{TeamKind, TrueTeam};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// A process of the simulated team.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Who {
    /// The plant.
    Plant,
    /// The coordinator.
    Coordinator,
    /// The agent of a subsystem.
    Agent(usize),
}

impl std::fmt::Display for Who {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Who::Plant => write!(f, "plant"),
            Who::Coordinator => write!(f, "coordinator"),
            Who::Agent(p) => write!(f, "agent-{p}"),
        }
    }
}

/// One fault, injected `after_ms` after the plant publishes the measurements of
/// `step` (so a schedule means the same thing whatever the latencies).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fault {
    /// The step whose measurements trigger it.
    pub step: u64,
    /// How long after they are published, ms of virtual time.
    #[serde(default)]
    pub after_ms: f64,
    /// What it does.
    #[serde(flatten)]
    pub action: Action,
}

/// What a fault does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "fault", rename_all = "snake_case")]
pub enum Action {
    /// SIGKILL, then the launcher's `--restart` after `restart_ms` (none: it stays dead).
    Kill {
        /// The process killed.
        who: Who,
        /// The restart's delay, ms of virtual time (`None`: no restart).
        restart_ms: Option<f64>,
    },
    /// SIGSTOP for `for_ms`, then SIGCONT.
    Pause {
        /// The process paused.
        who: Who,
        /// How long it is paused, ms of virtual time.
        for_ms: f64,
    },
    /// Agent p's solves take `factor` × the deadline for `steps` steps.
    Late {
        /// The agent's subsystem.
        subsystem: usize,
        /// How many steps, from the fault's step.
        steps: u64,
        /// The solve time as a multiple of the deadline.
        factor: f64,
    },
    /// Agent p's solver fails at the fault's step and the `steps − 1` after it (a
    /// numerical failure or its budget spent): the agent applies its candidate, which
    /// Theorem 4.1 makes feasible ([`crate::machine::Input::SolverFails`]). A restarted
    /// agent is a new process, with a working solver.
    SolverFails {
        /// The agent's subsystem.
        subsystem: usize,
        /// How many steps, from the fault's step.
        steps: u64,
    },
    /// Host `host` is cut off from the others for `for_ms`: every sample that would
    /// cross to or from it meanwhile is lost (a network partition, or its link's
    /// connection down and back).
    Partition {
        /// The host cut off.
        host: u32,
        /// How long it is cut off, ms of virtual time.
        for_ms: f64,
    },
    /// Every sample crossing to or from host `host` for `for_ms` arrives `extra_ms` late
    /// (a congested link; beyond a deadline, the coordinator stands in).
    LinkDelay {
        /// The host.
        host: u32,
        /// The delay added, ms of virtual time.
        extra_ms: f64,
        /// How long the delay lasts, ms of virtual time.
        for_ms: f64,
    },
    /// For `steps` steps from the next one the plant begins (the fault fires after it
    /// published step `step`'s measurements: from step `step` + 1), the plant draws its
    /// disturbances from `scale · W`: with `scale` > 1, Theorem 4.1's assumption (every disturbance in W)
    /// broken on purpose ([`crate::machine::Input::ScaleDisturbance`]). The referee
    /// counts the draws that left W, and the run says so
    /// ([`Outcome::broken_assumption`]) instead of passing or failing on its violations.
    DisturbanceBeyondW {
        /// The factor W is scaled by.
        scale: f64,
        /// How many steps the scaled draws last.
        steps: u64,
    },
}

/// [`Action::kind`] of [`Action::DisturbanceBeyondW`].
pub const DISTURBANCE_BEYOND_W: &str = "disturbance_beyond_w";

impl Action {
    /// The fault's type, as the chaos summary counts it.
    pub fn kind(&self) -> String {
        match self {
            Action::Kill {
                who: Who::Agent(_), ..
            } => "kill_agent".into(),
            Action::Kill { who, .. } => format!("kill_{who}"),
            Action::Pause {
                who: Who::Agent(_), ..
            } => "pause_agent".into(),
            Action::Pause { who, .. } => format!("pause_{who}"),
            Action::Late { .. } => "late_agent".into(),
            Action::SolverFails { .. } => "solver_fails".into(),
            Action::Partition { .. } => "partition".into(),
            Action::LinkDelay { .. } => "link_delay".into(),
            Action::DisturbanceBeyondW { .. } => DISTURBANCE_BEYOND_W.into(),
        }
    }
}

/// A run's faults, and the seed of its latencies and solve times.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Schedule {
    /// The seed of the latencies and solve times.
    pub seed: u64,
    /// The faults to inject.
    #[serde(default)]
    pub faults: Vec<Fault>,
    /// The host of each agent (empty: every process on host 0). The plant and the
    /// coordinator are on host 0.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub hosts: Vec<u32>,
}

/// The simulated machine: latencies and compute times.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimConfig {
    /// A wake-up's latency on one host: `hop_us` plus an exponential of mean
    /// `hop_jitter_us` (measured hop medians are 20–60 µs).
    pub hop_us: f64,
    /// The mean of a wake-up's exponential extra latency, µs.
    pub hop_jitter_us: f64,
    /// A subproblem's solve time: `solve_ms` × a log-normal factor of σ = 0.3.
    pub solve_ms: f64,
    /// The coordinator's initial solve.
    pub initial_ms: f64,
    /// Any other poll that does something.
    pub poll_us: f64,
    /// How long a watcher may take to see a pid gone (the coordinator checks every
    /// 100 ms while it waits).
    pub detect_ms: f64,
    /// After the plant and the coordinator have ended, how long agents may take to
    /// stop before the launcher stops them.
    pub linger_ms: f64,
    /// A sample's latency from one host to another: `link_ms` plus an exponential of
    /// mean `link_jitter_ms` (measured over Zenoh on one machine: command latencies of
    /// 4–7 ms median across hosts against 0.1 ms within one).
    #[serde(default = "default_link_ms")]
    pub link_ms: f64,
    /// The mean of a crossing's exponential extra latency, ms.
    #[serde(default = "default_link_jitter_ms")]
    pub link_jitter_ms: f64,
    /// Keep every event with its virtual time and process ([`Outcome::trace`]).
    #[serde(default)]
    pub trace: bool,
    /// Replay every agent's subproblems after the run from what its flight recorder
    /// was given ([`crate::replay::replay_life`], as `dmpc replay` does from the files)
    /// and report every plan that differs ([`Outcome::replay_mismatches`]).
    #[serde(default)]
    pub replay: bool,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            hop_us: 20.0,
            hop_jitter_us: 15.0,
            solve_ms: 0.3,
            initial_ms: 5.0,
            poll_us: 3.0,
            detect_ms: 100.0,
            linger_ms: 1000.0,
            link_ms: default_link_ms(),
            link_jitter_ms: default_link_jitter_ms(),
            trace: false,
            replay: false,
        }
    }
}

fn default_link_ms() -> f64 {
    2.0
}
fn default_link_jitter_ms() -> f64 {
    2.0
}

/// How a simulated run ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Outcome {
    /// The plant's totals (`None`: it never finished).
    pub plant: Option<PlantDone>,
    /// Processes that stopped with a failure: who and why.
    pub failures: Vec<(Who, String)>,
    /// The run did not end within the bound of virtual time (a deadlock or livelock).
    pub hung: Option<String>,
    /// Virtual time at the end, s.
    pub virtual_s: f64,
    /// Counts of what the protocol did: stand-ins, continuations, skipped turns,
    /// rejoins, resumes, coordinator losses, deadline misses.
    pub stand_ins: usize,
    /// Candidate continuations agents flew without the coordinator.
    pub continuations: usize,
    /// Turns an agent could not take ([`Event::Skip`]).
    pub skips: usize,
    /// Restarted agents that rejoined.
    pub rejoins: usize,
    /// Runs a coordinator took over ([`Event::Resumed`]).
    pub resumes: usize,
    /// Times the plant took the coordinator for lost.
    pub coordinator_lost: usize,
    /// Solves replaced by the candidate by an injected solver failure
    /// ([`Action::SolverFails`]).
    pub solver_failures: usize,
    /// Faults injected, by [`Action::kind`].
    pub faults: Vec<String>,
    /// Agents restarted (a restarted agent's solver starts cold: its plans equal the
    /// warm ones only to the solver's tolerance).
    pub restarts: usize,
    /// Polls the machines took, and per process (plant, coordinator, agents).
    pub polls: u64,
    /// Polls per process: plant, coordinator, agent 0, 1, ….
    pub polls_by: Vec<u64>,
    /// `[step][subsystem]`: the true states each refereed step started from, and the
    /// controls applied over it.
    pub states: Vec<Vec<Vec<f64>>>,
    /// `[step][subsystem]`: the controls applied over each refereed step.
    pub controls: Vec<Vec<Vec<f64>>>,
    /// `[step]`: the referee's margin of each refereed step.
    pub margins: Vec<f64>,
    /// Refereed steps with a true constraint violated, and which.
    pub violations: usize,
    /// The refereed steps with a true constraint violated.
    pub violated_steps: Vec<u64>,
    /// Solves that kept their candidate, plus continuations flown without the
    /// coordinator (each one replaces a fresh optimum).
    pub fallbacks: usize,
    /// `(step, subsystem, solve time s)` of every subproblem solved, in the order solved.
    pub solves: Vec<(u64, usize, f64)>,
    /// `(step, subsystem)` of the first subproblem with no feasible plan (an agent's,
    /// or a stand-in the coordinator could not make).
    pub infeasible_at: Option<(u64, usize)>,
    /// The entries of [`Outcome::failures`] that are a subproblem with no feasible plan
    /// ([`crate::Failure::Infeasible`]), by index.
    pub infeasible_failures: Vec<usize>,
    /// Algorithm 4.2's prediction errors `(step, subsystem, x̂(k) − A x̂(k−1) − B u(k−1))`
    /// of the agents' estimates, in the order solved.
    pub prediction_errors: Vec<(u64, usize, Vec<f64>)>,
    /// With [`SimConfig::replay`]: the agents' solves replayed, and those whose plan
    /// differs from the one sent (bit for bit; solves cut by an injected solver failure
    /// are not replayed), as `agent-p step k: why`.
    pub replayed: usize,
    /// The replayed plans that differ, as `agent-p step k: why`.
    pub replay_mismatches: Vec<String>,
    /// With [`SimConfig::trace`]: every event, as (virtual time s, process, event).
    #[serde(skip)]
    pub trace: Vec<(f64, Who, Event)>,
}

impl Outcome {
    /// True when the plant finished every step (or the mission) and no process failed.
    pub fn completed(&self) -> bool {
        self.plant.is_some() && self.failures.is_empty() && self.hung.is_none()
    }

    /// True when nothing replaced or skipped an agent's solved plan (no stand-in,
    /// continuation, skipped turn, resume or injected solver failure) and no agent
    /// restarted: the run must then equal the fault-free run bit for bit.
    pub fn untouched(&self) -> bool {
        self.stand_ins == 0
            && self.continuations == 0
            && self.skips == 0
            && self.resumes == 0
            && self.restarts == 0
            && self.solver_failures == 0
            && !self.faults.iter().any(|f| f == DISTURBANCE_BEYOND_W)
    }

    /// The disturbances the plant drew outside W ([`Action::DisturbanceBeyondW`]).
    pub fn disturbances_outside_w(&self) -> usize {
        self.plant
            .as_ref()
            .map_or(0, |d| d.summary.disturbances_outside_w)
    }

    /// The first step whose disturbance lay outside W.
    pub fn first_outside_w(&self) -> Option<u64> {
        self.plant
            .as_ref()
            .and_then(|d| d.summary.first_outside_w)
            .map(|k| k as u64)
    }

    /// `Some(what happened)` when Theorem 4.1's assumption was broken (a disturbance
    /// drawn outside W): the theorem then promises nothing, so the run is reported as
    /// such, with its consequences, rather than as passing or failing.
    pub fn broken_assumption(&self) -> Option<String> {
        let n = self.disturbances_outside_w();
        if n == 0 {
            return None;
        }
        let mut then = vec![format!(
            "{} step(s) with a true constraint violated",
            self.violations
        )];
        if let Some((k, p)) = self.infeasible_at {
            then.push(format!("subsystem {p}'s subproblem infeasible at step {k}"));
        }
        if self.fallbacks > 0 {
            then.push(format!("{} fallback(s)", self.fallbacks));
        }
        Some(format!(
            "Theorem 4.1's assumption broken on purpose: {n} disturbance draw(s) outside W from step {}; then {}",
            self.first_outside_w().unwrap_or(0),
            then.join(", ")
        ))
    }
}

/// What the simulator schedules.
#[derive(Debug)]
enum Due {
    Wake(usize),
    Gone {
        watcher: usize,
        peer: Peer,
    },
    Fault(usize),
    Restart(usize),
    Resume(usize),
    /// A sample that crossed from host `from` reaches host `to`.
    Arrive {
        from: u32,
        to: u32,
        msg: Msg,
    },
}

/// A queued [`Due`], ordered by time, then by when it was queued.
struct Entry {
    t: Nanos,
    seq: u64,
    due: Due,
}

impl PartialEq for Entry {
    fn eq(&self, o: &Self) -> bool {
        (self.t, self.seq) == (o.t, o.seq)
    }
}
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Entry {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        (self.t, self.seq).cmp(&(o.t, o.seq))
    }
}

/// Polls beyond which a run is taken for a livelock (a fault-free six-mass run of 60
/// steps takes about 3 500).
pub const MAX_POLLS: u64 = 2_000_000;

/// One process slot: plant (0), coordinator (1), agent p (2 + p).
struct Slot<'a> {
    who: Who,
    machine: Option<Box<dyn Machine + 'a>>,
    peer: Peer,
    /// Messages published to it and not yet taken, and watch reports.
    inbox: Vec<Input>,
    busy_until: Nanos,
    paused_until: Nanos,
    /// The earliest wake-up already in the queue.
    wake_at: Option<Nanos>,
    watching: Vec<Peer>,
    /// Services whose history it has not had yet (a restarted process).
    needs_history: Vec<Service>,
    /// The agent's last sent plan, kept beside its flight recorder.
    sent_kept: Option<PlanMsg>,
    /// The coordinator's slot: per subsystem, the newest plan its flight recorder holds
    /// (flushed after every commit), and those still buffered.
    plans_flushed: Vec<Option<PlanMsg>>,
    plans_buffered: Vec<PlanMsg>,
    /// Agent slots: solves are late until this step.
    late: Option<(u64, f64)>,
    ended: bool,
    /// The host it runs on.
    host: u32,
    /// With [`SimConfig::replay`], an agent's flight-recorder frames, one list per
    /// process life.
    lives: Vec<Vec<Record>>,
}

/// The team's processes on virtual time (module docs).
pub struct Sim<'a, K: TeamKind, T: TrueTeam> {
    kind: &'a K,
    run: RunSettings,
    cfg: SimConfig,
    rng: ChaCha8Rng,
    now: Nanos,
    seq: u64,
    queue: BinaryHeap<Reverse<Entry>>,
    slots: Vec<Slot<'a>>,
    next_pid: u32,
    /// Each host's service history: `(host, service, its last samples)`.
    history: Vec<(u32, Service, Vec<Msg>)>,
    /// Per host: cut off until, and `(until, extra)` of a delay on its link.
    cut_until: Vec<Nanos>,
    link_delay: Vec<(Nanos, Nanos)>,
    /// Per pair of hosts `[from][to]`: the latest arrival queued (links keep order).
    last_arrival: Vec<Vec<Nanos>>,
    /// With [`SimConfig::replay`]: every plan a token can name, as `dmpc replay` reads
    /// them from the run folder's recordings.
    taken: crate::replay::Taken,
    faults: Vec<Fault>,
    /// When the plant first published each step's measurements.
    step_seen: Vec<Option<Nanos>>,
    outcome: Outcome,
    /// The first failure, typed ([`Outcome::failures`] has them all, as text).
    first_failure: Option<crate::Failure>,
    _world: std::marker::PhantomData<T>,
}

/// The service's subscriber buffer (`dmpc_protocol::ports`'s limits).
fn buffer(s: Service, np: usize) -> usize {
    match s {
        Service::Plan(_) => 8,
        Service::Meas(_) | Service::Token(_) | Service::Control => 4,
        Service::Cmd => 4 * np + 8,
        Service::Commit => 8,
        Service::Hello => 2 * np + 16,
    }
}

/// The service's history.
fn history_len(s: Service) -> usize {
    match s {
        Service::Plan(_) => 3,
        Service::Cmd | Service::Commit => 0,
        _ => 1,
    }
}

/// The slots that subscribe to a service.
fn subscribers(s: Service, np: usize) -> Vec<usize> {
    let agents = 2..2 + np;
    match s {
        Service::Meas(p) => vec![2 + p, 1],
        Service::Token(p) => vec![2 + p],
        Service::Plan(_) => std::iter::once(1).chain(agents).collect(),
        Service::Cmd | Service::Commit => vec![0],
        Service::Control => std::iter::once(0).chain(agents).collect(),
        Service::Hello => vec![1],
    }
}

/// Runs `schedule` on the team: `kind` is cloned for the coordinator and every agent,
/// `world` is the plant's.
pub fn simulate<K: TeamKind, T: TrueTeam>(
    kind: &K,
    world: &T,
    run: &RunSettings,
    cfg: &SimConfig,
    schedule: &Schedule,
) -> Outcome {
    simulate_typed(kind, world, run, cfg, schedule).0
}

/// [`simulate`], and the first failure as the process that stopped with it said.
fn simulate_typed<K: TeamKind, T: TrueTeam>(
    kind: &K,
    world: &T,
    run: &RunSettings,
    cfg: &SimConfig,
    schedule: &Schedule,
) -> (Outcome, Option<crate::Failure>) {
    if let Err(e) = check_schedule(kind.size(), schedule) {
        let mut sim = Sim::<K, T>::new(kind, run, cfg, &Schedule::default());
        sim.fail(Who::Plant, crate::Failure::Argument(e));
        return (sim.outcome, sim.first_failure);
    }
    let mut sim = Sim::<K, T>::new(kind, run, cfg, schedule);
    if let Err(e) = sim.start(world) {
        sim.fail(Who::Plant, e);
    } else {
        sim.drive();
        if cfg.replay {
            sim.replay();
        }
    }
    (sim.outcome, sim.first_failure)
}

/// A schedule the simulator can run for a team of `np`: a host for every agent or
/// none, hosts numbered 0, 1, … with no gap (host 0 has the plant and the coordinator),
/// and network faults on hosts that exist.
pub fn check_schedule(np: usize, schedule: &Schedule) -> Result<(), String> {
    let h = &schedule.hosts;
    if !h.is_empty() && h.len() != np {
        return Err(format!(
            "schedule hosts: {} entries for a team of {np} (one per agent)",
            h.len()
        ));
    }
    let count = h.iter().copied().max().map_or(1, |m| m + 1);
    if let Some(missing) = (1..count).find(|x| !h.contains(x)) {
        return Err(format!(
            "schedule hosts: host {missing} runs no agent (hosts are numbered 0, 1, … with no gap)"
        ));
    }
    for f in &schedule.faults {
        if let Action::DisturbanceBeyondW { scale, steps } = f.action {
            if !(scale.is_finite() && scale > 0.0) || steps == 0 {
                return Err(format!(
                    "schedule: a {} fault needs a positive finite scale and at least 1 step (got scale {scale}, {steps} step(s))",
                    f.action.kind()
                ));
            }
        }
        if let Action::Partition { host, .. } | Action::LinkDelay { host, .. } = f.action {
            if host >= count {
                return Err(format!(
                    "schedule: a {} fault on host {host}, of {count} host(s)",
                    f.action.kind()
                ));
            }
        }
        if let Action::Kill {
            who: Who::Agent(subsystem),
            ..
        }
        | Action::Pause {
            who: Who::Agent(subsystem),
            ..
        }
        | Action::SolverFails { subsystem, .. }
        | Action::Late { subsystem, .. } = f.action
        {
            if subsystem >= np {
                return Err(format!(
                    "schedule: a {} fault on subsystem {subsystem}, of {np}",
                    f.action.kind()
                ));
            }
        }
    }
    Ok(())
}

impl<'a, K: TeamKind + 'a, T: TrueTeam + 'a> Sim<'a, K, T> {
    fn new(kind: &'a K, run: &RunSettings, cfg: &SimConfig, schedule: &Schedule) -> Self {
        let np = kind.size();
        let host_of = |who: Who| match who {
            Who::Agent(p) => schedule.hosts.get(p).copied().unwrap_or(0),
            _ => 0,
        };
        let slot = |who: Who| Slot {
            host: host_of(who),
            lives: Vec::new(),
            who,
            machine: None,
            peer: Peer { pid: 0, host: 0 },
            inbox: Vec::new(),
            busy_until: 0,
            paused_until: 0,
            wake_at: None,
            watching: Vec::new(),
            needs_history: Vec::new(),
            sent_kept: None,
            plans_flushed: vec![None; np],
            plans_buffered: Vec::new(),
            late: None,
            ended: false,
        };
        let hosts = schedule
            .hosts
            .iter()
            .copied()
            .max()
            .map_or(1, |h| h as usize + 1);
        let slots = std::iter::once(slot(Who::Plant))
            .chain(std::iter::once(slot(Who::Coordinator)))
            .chain((0..np).map(|p| slot(Who::Agent(p))))
            .collect();
        Self {
            kind,
            run: run.clone(),
            cfg: cfg.clone(),
            rng: ChaCha8Rng::seed_from_u64(schedule.seed),
            now: 0,
            seq: 0,
            queue: BinaryHeap::new(),
            slots,
            next_pid: 100,
            history: Vec::new(),
            cut_until: vec![0; hosts],
            link_delay: vec![(0, 0); hosts],
            last_arrival: vec![vec![0; hosts]; hosts],
            taken: Default::default(),
            faults: schedule.faults.clone(),
            step_seen: vec![None; run.steps + 1],
            outcome: Outcome {
                plant: None,
                failures: Vec::new(),
                hung: None,
                virtual_s: 0.0,
                stand_ins: 0,
                continuations: 0,
                skips: 0,
                rejoins: 0,
                resumes: 0,
                coordinator_lost: 0,
                solver_failures: 0,
                faults: Vec::new(),
                restarts: 0,
                polls: 0,
                polls_by: vec![0; np + 2],
                states: Vec::new(),
                controls: Vec::new(),
                margins: Vec::new(),
                violations: 0,
                violated_steps: Vec::new(),
                fallbacks: 0,
                solves: Vec::new(),
                infeasible_at: None,
                infeasible_failures: Vec::new(),
                prediction_errors: Vec::new(),
                replayed: 0,
                replay_mismatches: Vec::new(),
                trace: Vec::new(),
            },
            first_failure: None,
            _world: std::marker::PhantomData,
        }
    }

    fn fail(&mut self, who: Who, f: crate::Failure) {
        if let crate::Failure::Infeasible { subsystem, step } = f {
            // (found by an agent, or by the coordinator making a stand-in)
            self.outcome.infeasible_at.get_or_insert((step, subsystem));
            self.outcome
                .infeasible_failures
                .push(self.outcome.failures.len());
        }
        self.outcome.failures.push((who, f.to_string()));
        self.first_failure.get_or_insert(f);
    }

    fn np(&self) -> usize {
        self.slots.len() - 2
    }

    fn at(&mut self, t: Nanos, due: Due) {
        self.seq += 1;
        self.queue.push(Reverse(Entry {
            t,
            seq: self.seq,
            due,
        }));
    }

    fn wake(&mut self, s: usize, t: Nanos) {
        let slot = &mut self.slots[s];
        if slot.machine.is_none() || slot.wake_at.is_some_and(|w| w <= t) {
            return;
        }
        slot.wake_at = Some(t);
        self.at(t, Due::Wake(s));
    }

    fn hop(&mut self) -> Nanos {
        let u: f64 = self.rng.gen::<f64>().max(1e-12);
        let us = self.cfg.hop_us - self.cfg.hop_jitter_us * u.ln();
        (us * 1e3) as Nanos
    }

    /// A new process id on slot s's host.
    fn pid(&mut self, s: usize) -> Peer {
        self.next_pid += 1;
        Peer {
            pid: self.next_pid,
            host: self.slots[s].host,
        }
    }

    /// Starts every process (the launcher: plant, coordinator, agents).
    fn start(&mut self, world: &T) -> crate::Result<()> {
        let me = self.pid(0);
        let plant = Plant::new(world.clone(), &self.run, me).map_err(crate::Failure::Argument)?;
        self.slots[0].peer = me;
        self.slots[0].machine = Some(Box::new(plant));
        self.spawn(1)?;
        for p in 0..self.np() {
            self.spawn(2 + p)?;
        }
        for s in 0..self.slots.len() {
            self.wake(s, 0);
        }
        Ok(())
    }

    /// Starts a coordinator or an agent in slot `s` (a first start, or a restart).
    fn spawn(&mut self, s: usize) -> crate::Result<()> {
        let me = self.pid(s);
        let here = self.slots[s].host;
        // the launcher of a host names the processes it started there
        let local = |slot: &Slot| Some(slot.peer).filter(|_| slot.host == here);
        let machine: Box<dyn Machine + 'a> = match self.slots[s].who {
            Who::Plant => {
                return Err(crate::Failure::Argument(
                    "the plant cannot be restarted".into(),
                ))
            }
            Who::Coordinator => {
                let launched = Launched {
                    plant: local(&self.slots[0]),
                    agents: self.slots[2..].iter().map(local).collect(),
                };
                // its predecessor's flushed recording: the plans that counted
                let earlier = self.slots[1].plans_flushed.clone();
                let mut c = Coordinator::new(self.kind.clone(), &self.run, me, Some(launched))
                    .with_earlier(earlier);
                if self.outcome.plant.is_some() {
                    c.input(self.now, Input::PlantFinished);
                }
                Box::new(c)
            }
            Who::Agent(p) => {
                // the launcher's pids.json names the coordinator; the recordings in the
                // run folder name the newest plan that counted for it: the one its
                // earlier life sent, or the coordinator's (a stand-in)
                let coordinator = local(&self.slots[1]).filter(|c| c.pid != 0);
                let earlier = crate::recorder::newest(
                    self.slots[s].sent_kept.clone(),
                    self.slots[1].plans_flushed[p].clone(),
                );
                Box::new(Agent::new(
                    self.kind.clone(),
                    p,
                    &self.run,
                    me,
                    coordinator,
                    earlier,
                )?)
            }
        };
        let restarted = self.slots[s].peer.pid != 0;
        if restarted && matches!(self.slots[s].who, Who::Agent(_)) {
            self.outcome.restarts += 1;
        }
        let np = self.np();
        let needs: Vec<Service> = self
            .history
            .iter()
            .filter(|(h, svc, _)| *h == here && subscribers(*svc, np).contains(&s))
            .map(|(_, svc, _)| *svc)
            .collect();
        let replay = self.cfg.replay && matches!(self.slots[s].who, Who::Agent(_));
        let slot = &mut self.slots[s];
        if replay {
            slot.lives.push(Vec::new());
        }
        slot.peer = me;
        slot.machine = Some(machine);
        slot.inbox.clear();
        slot.busy_until = self.now;
        slot.paused_until = 0;
        slot.wake_at = None;
        slot.watching.clear();
        slot.ended = false;
        if restarted {
            slot.needs_history = needs;
        }
        self.wake(s, self.now);
        Ok(())
    }

    /// Kills the process in slot `s`: its buffers go, its watchers see it gone.
    fn kill(&mut self, s: usize) {
        let peer = self.slots[s].peer;
        let slot = &mut self.slots[s];
        if slot.machine.take().is_none() {
            return;
        }
        slot.inbox.clear();
        slot.plans_buffered.clear();
        slot.wake_at = None;
        self.gone(peer);
    }

    /// `peer` has exited: every process watching it sees that within the detection
    /// time.
    fn gone(&mut self, peer: Peer) {
        for w in 0..self.slots.len() {
            if self.slots[w].host == peer.host && self.slots[w].watching.contains(&peer) {
                let d = (self.rng.gen::<f64>() * self.cfg.detect_ms * 1e6) as Nanos;
                self.at(self.now + d, Due::Gone { watcher: w, peer });
            }
        }
    }

    fn alive(&self, peer: Peer) -> bool {
        self.slots
            .iter()
            .any(|s| s.peer == peer && s.machine.is_some() && !s.ended)
    }

    /// Publishes `msg` on host `host` at `self.now`: into the buffers of that host's
    /// subscribers at once, and across the link to every other host.
    fn publish(&mut self, host: u32, msg: Msg) {
        if let Msg::Measurement { m, .. } = &msg {
            if let Some(seen) = self.step_seen.get_mut(m.step as usize) {
                if seen.is_none() {
                    *seen = Some(self.now);
                    self.arm_faults(m.step);
                }
            }
        }
        for to in 0..self.cut_until.len() as u32 {
            if to != host {
                self.cross(host, to, msg.clone());
            }
        }
        self.arrive(host, msg);
    }

    /// True when the link between hosts `a` and `b` carries samples now.
    fn linked(&self, a: u32, b: u32) -> bool {
        self.now >= self.cut_until[a as usize] && self.now >= self.cut_until[b as usize]
    }

    /// Sends `msg` over the link from host `from` to host `to` (lost while they are cut
    /// off; in order per pair of hosts).
    fn cross(&mut self, from: u32, to: u32, msg: Msg) {
        if !self.linked(from, to) {
            return;
        }
        let u: f64 = self.rng.gen::<f64>().max(1e-12);
        let ms = self.cfg.link_ms - self.cfg.link_jitter_ms * u.ln();
        let mut t = self.now + super::machine::ms(ms);
        for h in [from, to] {
            let (until, extra) = self.link_delay[h as usize];
            if self.now < until {
                t += extra;
            }
        }
        let last = &mut self.last_arrival[from as usize][to as usize];
        t = t.max(*last);
        *last = t;
        self.at(t, Due::Arrive { from, to, msg });
    }

    /// `msg` is on host `host`: into its subscribers' buffers and the host's history.
    fn arrive(&mut self, host: u32, msg: Msg) {
        let svc = msg.service();
        let np = self.np();
        self.deliver_history(host, svc);
        for s in subscribers(svc, np) {
            if self.slots[s].host == host {
                self.push(s, svc, msg.clone());
            }
        }
        let keep = history_len(svc);
        if keep > 0 {
            let h = match self
                .history
                .iter_mut()
                .find(|(x, y, _)| *x == host && *y == svc)
            {
                Some((_, _, h)) => h,
                None => {
                    self.history.push((host, svc, Vec::new()));
                    &mut self.history.last_mut().expect("pushed").2
                }
            };
            h.push(msg);
            if h.len() > keep {
                h.remove(0);
            }
        }
    }

    /// Host `host`'s history of `svc` to its subscribers that have not had it.
    fn deliver_history(&mut self, host: u32, svc: Service) {
        let Some((_, _, h)) = self
            .history
            .iter()
            .find(|(x, y, _)| *x == host && *y == svc)
        else {
            return;
        };
        let h = h.clone();
        for s in 0..self.slots.len() {
            if self.slots[s].host != host {
                continue;
            }
            if let Some(i) = self.slots[s].needs_history.iter().position(|x| *x == svc) {
                self.slots[s].needs_history.remove(i);
                for m in &h {
                    self.push(s, svc, m.clone());
                }
            }
        }
    }

    fn push(&mut self, s: usize, svc: Service, msg: Msg) {
        let np = self.np();
        let slot = &mut self.slots[s];
        if slot.machine.is_none() {
            return;
        }
        let cap = buffer(svc, np);
        let queued = slot
            .inbox
            .iter()
            .filter(|i| matches!(i, Input::Received(m) if m.service() == svc))
            .count();
        if queued >= cap {
            if let Some(i) = slot
                .inbox
                .iter()
                .position(|i| matches!(i, Input::Received(m) if m.service() == svc))
            {
                slot.inbox.remove(i);
            }
        }
        slot.inbox.push(Input::Received(msg));
        let t = self.now + self.hop();
        self.wake(s, t);
    }

    /// Schedules the faults triggered by step k's measurements.
    fn arm_faults(&mut self, k: u64) {
        for i in 0..self.faults.len() {
            if self.faults[i].step == k {
                let t = self.now + super::machine::ms(self.faults[i].after_ms);
                self.at(t, Due::Fault(i));
            }
        }
    }

    fn fault(&mut self, i: usize) {
        let f = self.faults[i].clone();
        self.outcome.faults.push(f.action.kind());
        if self.cfg.trace {
            let reason = format!("fault injected: {:?}", f.action);
            let e = Event::Failure { reason };
            self.outcome
                .trace
                .push((self.now as f64 / 1e9, Who::Plant, e));
        }
        match f.action {
            Action::Kill { who, restart_ms } => {
                let s = self.slot_of(who);
                if who == Who::Plant || self.slots[s].machine.is_none() || self.slots[s].ended {
                    return;
                }
                self.kill(s);
                if let Some(r) = restart_ms {
                    let t = self.now + super::machine::ms(r);
                    self.at(t, Due::Restart(s));
                }
            }
            Action::Pause { who, for_ms } => {
                let s = self.slot_of(who);
                let until = self.now + super::machine::ms(for_ms);
                let slot = &mut self.slots[s];
                slot.paused_until = slot.paused_until.max(until);
                self.at(until, Due::Resume(s));
            }
            Action::Late {
                subsystem,
                steps,
                factor,
            } => {
                let s = 2 + subsystem;
                if s < self.slots.len() {
                    self.slots[s].late = Some((f.step + steps, factor));
                }
            }
            Action::Partition { host, for_ms } => {
                if let Some(c) = self.cut_until.get_mut(host as usize) {
                    *c = (*c).max(self.now + super::machine::ms(for_ms));
                }
            }
            Action::LinkDelay {
                host,
                extra_ms,
                for_ms,
            } => {
                if let Some(d) = self.link_delay.get_mut(host as usize) {
                    // overlapping delays: the later end, the larger delay
                    let (until, extra) = (
                        self.now + super::machine::ms(for_ms),
                        super::machine::ms(extra_ms),
                    );
                    *d = (
                        d.0.max(until),
                        if self.now < d.0 {
                            d.1.max(extra)
                        } else {
                            extra
                        },
                    );
                }
            }
            Action::DisturbanceBeyondW { scale, steps } => {
                let now = self.now;
                if let Some(m) = self.slots[0].machine.as_mut() {
                    m.input(now, Input::ScaleDisturbance { scale, steps });
                }
            }
            Action::SolverFails { subsystem, steps } => {
                let now = self.now;
                if let Some(m) = self
                    .slots
                    .get_mut(2 + subsystem)
                    .and_then(|s| s.machine.as_mut())
                {
                    for step in f.step..f.step + steps {
                        m.input(now, Input::SolverFails { step });
                    }
                }
            }
        }
    }

    fn slot_of(&self, who: Who) -> usize {
        match who {
            Who::Plant => 0,
            Who::Coordinator => 1,
            Who::Agent(p) => (2 + p).min(self.slots.len() - 1),
        }
    }

    /// Virtual time beyond which a run that has not ended is hung.
    fn bound(&self) -> Nanos {
        let np = self.np() as f64;
        let timeout = self.run.coordinator_timeout(self.np()).as_secs_f64() * 1e3;
        let per_step = np * self.run.deadline_ms + 3.0 * timeout + self.run.pace_ms;
        let faults: f64 = self
            .faults
            .iter()
            .map(|f| match &f.action {
                Action::Kill { restart_ms, .. } => restart_ms.unwrap_or(0.0) + 3.0 * timeout,
                Action::Pause { for_ms, .. } => for_ms + 3.0 * timeout,
                Action::Late { steps, .. } => *steps as f64 * 3.0 * self.run.deadline_ms,
                Action::SolverFails { .. } | Action::DisturbanceBeyondW { .. } => 0.0,
                Action::Partition { for_ms, .. } => for_ms + 3.0 * timeout,
                Action::LinkDelay {
                    for_ms, extra_ms, ..
                } => for_ms + extra_ms + 3.0 * timeout,
            })
            .sum();
        super::machine::ms(
            self.cfg.initial_ms * 10.0
                + (self.run.steps as f64 + 2.0) * per_step
                + faults
                + 10_000.0,
        )
    }

    /// Replays every agent's recorded solves ([`SimConfig::replay`]).
    fn replay(&mut self) {
        for s in 2..self.slots.len() {
            let p = s - 2;
            let mut sent = std::collections::HashMap::new();
            for records in std::mem::take(&mut self.slots[s].lives) {
                match crate::replay::replay_life(
                    self.kind.clone(),
                    p,
                    &records,
                    &self.taken,
                    &mut sent,
                ) {
                    Ok(done) => {
                        self.outcome.replayed += done.len();
                        for r in done.iter().filter(|r| !r.identical && !r.time_limited) {
                            self.outcome.replay_mismatches.push(format!(
                                "agent-{p} step {}: the replayed {} differs (by {:.3e}; recorded {:?}, replayed {:?})",
                                r.step, r.what, r.max_abs_diff, r.recorded, r.replayed
                            ));
                        }
                    }
                    Err(e) => self
                        .outcome
                        .replay_mismatches
                        .push(format!("agent-{p}: the replay failed: {e}")),
                }
            }
        }
    }

    fn drive(&mut self) {
        let bound = self.bound();
        let mut plant_end: Option<Nanos> = None;
        while let Some(Reverse(Entry { t, due, .. })) = self.queue.pop() {
            if self.outcome.polls > MAX_POLLS {
                self.outcome.hung = Some(format!(
                    "a livelock: more than {MAX_POLLS} polls by {:.3} s of virtual time (by process: {:?})",
                    t as f64 / 1e9,
                    self.outcome.polls_by
                ));
                break;
            }
            if t > bound {
                self.outcome.hung = Some(format!(
                    "the run had not ended after {:.1} s of virtual time",
                    bound as f64 / 1e9
                ));
                break;
            }
            self.now = t;
            match due {
                Due::Wake(s) => {
                    if self.slots[s].wake_at == Some(t) {
                        self.slots[s].wake_at = None;
                    }
                    self.step(s);
                }
                Due::Gone { watcher, peer } => {
                    let slot = &mut self.slots[watcher];
                    if slot.machine.is_some() {
                        slot.inbox.push(Input::Gone(peer));
                        self.wake(watcher, t);
                    }
                }
                Due::Fault(f) => self.fault(f),
                Due::Restart(s) => {
                    if let Err(e) = self.spawn(s) {
                        self.fail(self.slots[s].who, e);
                    }
                }
                Due::Resume(s) => self.wake(s, t),
                Due::Arrive { from, to, msg } => {
                    // what was in flight when the hosts were cut off is lost too
                    if self.linked(from, to) {
                        self.arrive(to, msg);
                    }
                }
            }
            let plant_done = self.slots[0].ended || self.slots[0].machine.is_none();
            if plant_done && plant_end.is_none() {
                plant_end = Some(t);
            }
            let coordinator_done = self.slots[1].ended || self.slots[1].machine.is_none();
            if plant_done && coordinator_done {
                let agents_done = self.slots[2..]
                    .iter()
                    .all(|s| s.ended || s.machine.is_none());
                let lingered =
                    plant_end.is_some_and(|e| t > e + super::machine::ms(self.cfg.linger_ms));
                if agents_done || lingered {
                    break;
                }
            }
        }
        if self.outcome.plant.is_none() && self.outcome.hung.is_none() && self.queue.is_empty() {
            self.outcome.hung = Some(format!(
                "nothing left to happen at {:.3} s of virtual time, and the plant has not finished",
                self.now as f64 / 1e9
            ));
        }
        self.outcome.virtual_s = self.now as f64 / 1e9;
    }

    /// Wakes slot s: takes what arrived, polls, carries out the outputs after the
    /// compute time.
    fn step(&mut self, s: usize) {
        let now = self.now;
        let slot = &mut self.slots[s];
        if slot.machine.is_none() || slot.ended {
            return;
        }
        let ready = slot.busy_until.max(slot.paused_until);
        if ready > now {
            self.wake(s, ready);
            return;
        }
        let inputs = std::mem::take(&mut slot.inbox);
        let machine = slot.machine.as_mut().expect("checked");
        for i in inputs {
            machine.input(now, i);
        }
        let mut outs = machine.poll(now);
        outs.extend(machine.idle(now));
        let timer = machine.timer();
        let stopped = machine.stopped();
        self.outcome.polls += 1;
        self.outcome.polls_by[s] += 1;
        let cost = self.cost(s, &outs);
        self.now = now + cost;
        self.slots[s].busy_until = self.now;
        for o in outs {
            self.carry_out(s, o);
        }
        if stopped && !self.slots[s].ended {
            self.slots[s].ended = true;
            let peer = self.slots[s].peer;
            self.gone(peer);
        }
        if let Some(t) = timer.filter(|_| !stopped) {
            let t = t.max(self.now);
            self.wake(s, t);
        }
        self.now = now;
    }

    /// The virtual compute time of a poll's outputs.
    fn cost(&mut self, s: usize, outs: &[Output]) -> Nanos {
        if outs.is_empty() {
            return 0;
        }
        let mut ms = self.cfg.poll_us / 1e3;
        for o in outs {
            match o {
                Output::Log(Event::Planned(pl)) => {
                    let late = self.slots[s].late.filter(|(until, _)| pl.step < *until);
                    ms += match late {
                        Some((_, factor)) => factor * self.run.deadline_ms,
                        None => {
                            // log-normal, σ = 0.3, by Box–Muller
                            let (a, b): (f64, f64) = (self.rng.gen(), self.rng.gen());
                            let n = (-2.0 * a.max(1e-12).ln()).sqrt()
                                * (2.0 * std::f64::consts::PI * b).cos();
                            self.cfg.solve_ms * (0.3 * n).exp()
                        }
                    };
                }
                Output::Log(Event::Initial { .. }) => ms += self.cfg.initial_ms,
                Output::Log(Event::Hop(h)) if h.stand_in => ms += self.cfg.solve_ms * 0.3,
                _ => {}
            }
        }
        super::machine::ms(ms)
    }

    fn carry_out(&mut self, s: usize, o: Output) {
        let host = self.slots[s].peer.host;
        match o {
            Output::Send(mut m) => {
                m.stamp(self.now, host);
                self.publish(host, m);
            }
            Output::Redeliver(svc) => {
                // the service's history on this host again, to those that missed it:
                // this host's subscribers at once, the others' over the link
                let np = self.np();
                if let Some((_, _, h)) = self
                    .history
                    .iter()
                    .find(|(x, y, _)| *x == host && *y == svc)
                {
                    let h = h.clone();
                    for sub in subscribers(svc, np) {
                        if sub != s && self.slots[sub].host == host {
                            for m in &h {
                                self.push(sub, svc, m.clone());
                            }
                        }
                    }
                    for to in 0..self.cut_until.len() as u32 {
                        if to != host {
                            for m in &h {
                                self.cross(host, to, m.clone());
                            }
                        }
                    }
                }
            }
            Output::Log(e) => self.count(s, e),
            Output::Record(r) if self.cfg.replay => {
                // as `replay::named_plans` reads the files: the coordinator's
                // recording has the last word on a plan it took
                let key = |m: &PlanMsg| (m.subsystem, m.step, m.source);
                match &r {
                    Record::Plan(m) => {
                        self.taken.insert(key(m), m.clone());
                    }
                    Record::Turn(t) => {
                        self.taken
                            .entry(key(&t.sent))
                            .or_insert_with(|| t.sent.clone());
                    }
                    Record::Continued(c) => {
                        if let Some(m) = &c.sent {
                            self.taken.entry(key(m)).or_insert_with(|| m.clone());
                        }
                    }
                    _ => {}
                }
                match r {
                    Record::Plan(m) => self.slots[s].plans_buffered.push(m),
                    r @ (Record::Turn(_) | Record::Continued(_)) => {
                        if let Some(life) = self.slots[s].lives.last_mut() {
                            life.push(r);
                        }
                    }
                    _ => {}
                }
            }
            Output::Record(Record::Plan(m)) => self.slots[s].plans_buffered.push(m),
            // an agent's own frames matter to a restart only through the plan it keeps
            Output::Record(_) => {}
            Output::Keep(m) => self.slots[s].sent_kept = Some(m),
            Output::Flush => {
                let slot = &mut self.slots[s];
                for m in std::mem::take(&mut slot.plans_buffered) {
                    if let Some(f) = slot.plans_flushed.get_mut(m.subsystem as usize) {
                        *f = crate::recorder::newest(f.take(), Some(m));
                    }
                }
            }
            Output::Watch(peer) => {
                let slot = &mut self.slots[s];
                if !slot.watching.contains(&peer) {
                    slot.watching.push(peer);
                }
                // a pid is watched on its own host only
                if peer.host == slot.host && !self.alive(peer) {
                    let d = (self.rng.gen::<f64>() * self.cfg.detect_ms * 1e6) as Nanos;
                    self.at(self.now + d, Due::Gone { watcher: s, peer });
                }
            }
            Output::Stop(failure) => {
                if let Some(f) = failure {
                    self.fail(self.slots[s].who, f);
                }
            }
        }
    }

    fn count(&mut self, s: usize, e: Event) {
        if self.cfg.trace {
            let who = self.slots[s].who;
            self.outcome
                .trace
                .push((self.now as f64 / 1e9, who, e.clone()));
        }
        let o = &mut self.outcome;
        match e {
            Event::PlantDone(d) => {
                o.plant = Some(d);
                let c = &mut self.slots[1];
                if c.machine.is_some() {
                    c.inbox.push(Input::PlantFinished);
                }
            }
            Event::Refereed(r) => {
                o.margins.push(r.margin);
                o.violations += usize::from(r.violated);
                if r.violated {
                    o.violated_steps.push(r.step);
                }
                o.states.push(r.states);
                o.controls.push(r.controls);
            }
            Event::Planned(pl) => {
                o.solves.push((pl.step, pl.subsystem, pl.solve_us / 1e6));
                o.fallbacks += usize::from(pl.fallback);
                o.solver_failures +=
                    usize::from(pl.detail.solver == crate::machine::agent::INJECTED_FAILURE);
                if pl.status == dmpc_protocol::STATUS_INFEASIBLE && o.infeasible_at.is_none() {
                    o.infeasible_at = Some((pl.step, pl.subsystem));
                }
                if !pl.prediction_residual.is_empty() {
                    o.prediction_errors
                        .push((pl.step, pl.subsystem, pl.prediction_residual));
                }
            }
            Event::Hop(h) if h.stand_in => o.stand_ins += 1,
            Event::Continued { none, .. } => {
                o.continuations += 1;
                o.fallbacks += usize::from(!none);
            }
            Event::Skip { .. } => o.skips += 1,
            Event::Rejoined { .. } => o.rejoins += 1,
            Event::Resumed { .. } => o.resumes += 1,
            Event::CoordinatorLost { .. } => o.coordinator_lost += 1,
            _ => {}
        }
    }
}
