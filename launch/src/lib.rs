//! The process team's launcher and supervisor: `dmpc run`, `dmpc host` and Python's
//! `dmpc.run()` call [`run`]. It spawns the plant, the coordinator and one agent process
//! per subsystem (and, split over hosts, each host's link) in a fresh iceoryx2 domain,
//! supervises them (restarts, failures, the stop request), cleans up, and writes the run
//! folder: the logs, `summary.json` ([`summary::RunSummary`], typed) and the plots.
//!
//! Unlike the libraries below it this crate does I/O: it spawns, reads and writes the
//! run folder. It prints nothing; the caller shows [`table`] or the summary's JSON.

pub mod plots;
pub mod summary;
mod table;

pub use summary::RunSummary;
pub use table::table;

use clap::Args;
use dmpc_protocol::{remove_stale_runs, RunDir};
use dmpc_runtime::hosts::Hosts;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicI32, Ordering};
use std::time::{Duration, Instant};

/// The stop signal (SIGINT or SIGTERM) the process received, 0 for none.
static STOP_SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_stop_signal(sig: libc::c_int) {
    STOP_SIGNAL.store(sig, Ordering::SeqCst);
}

/// For a launcher that owns its process (`dmpc run`): the stop request to give [`run`].
/// From its first question on (once the design is made, before anything is spawned)
/// SIGINT (Ctrl-C) and SIGTERM end a run in order instead of killing the launcher
/// outright: the team is stopped and the summary of the steps run so far is still
/// written. Before that (loading, designing) they end the program as usual. An
/// embedding host with signal handling of its own (Python) passes its own request.
pub fn stop_on_signals() -> impl Fn() -> Option<String> {
    let installed = std::sync::Once::new();
    move || {
        installed.call_once(|| {
            let handler =
                on_stop_signal as extern "C" fn(libc::c_int) as *const () as libc::sighandler_t;
            // SAFETY: the handler only stores into an atomic, which is async-signal-safe.
            unsafe {
                libc::signal(libc::SIGINT, handler);
                libc::signal(libc::SIGTERM, handler);
            }
        });
        stop_signal()
    }
}

/// The stop signal received, as the reason a run stops.
fn stop_signal() -> Option<String> {
    match STOP_SIGNAL.load(Ordering::SeqCst) {
        0 => None,
        sig => Some(format!(
            "interrupted by {}",
            if sig == libc::SIGINT {
                "SIGINT"
            } else {
                "SIGTERM"
            }
        )),
    }
}

/// Makes a process die with the launcher (Linux `PR_SET_PDEATHSIG`): if `dmpc run` is
/// killed, even by SIGKILL, its plant, coordinator and agents get SIGKILL at once instead
/// of running on as orphans until they notice (the next run's stale-run cleanup removes
/// their shared memory).
fn die_with_launcher(cmd: &mut Command) {
    let launcher = std::process::id();
    // SAFETY: between fork and exec the closure calls only async-signal-safe functions
    // (prctl, getppid) and allocates nothing.
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(
                libc::PR_SET_PDEATHSIG,
                libc::SIGKILL as libc::c_ulong,
                0,
                0,
                0,
            ) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            // the launcher may have died before the prctl took effect
            if libc::getppid() as u32 != launcher {
                return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
            }
            Ok(())
        });
    }
}

/// What to run and how: `dmpc run`'s arguments (also parsed from Python's keyword
/// arguments, [`RunOptions::parse`]).
#[derive(Args, Debug, Clone)]
pub struct RunOptions {
    /// Team scenario file (TOML), e.g. deploy/scenarios/six-mass.toml.
    pub scenario: PathBuf,
    #[command(flatten)]
    pub flags: dmpc_runtime::RunFlags,
    /// Run folder (default: runs/<scenario>-<UTC time, YYYYMMDDTHHMMSS.mmmZ>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Agents and coordinator busy-poll instead of blocking on events.
    #[arg(long)]
    pub spin: bool,
    /// Folder holding dmpc-plant, dmpc-coordinator and dmpc-agent (default:
    /// `$DMPC_BIN_DIR`, else next to the running program, else the first folder on PATH
    /// that holds them).
    #[arg(long)]
    pub bin_dir: Option<PathBuf>,
    /// Restart processes that are killed (by a signal) during the run: `coordinator`
    /// (it resumes from the agents' standing plans), `agents` (each rejoins from its
    /// standing plan), or both, comma-separated. Without it a killed coordinator is
    /// flown around (the agents' candidate continuations) to the end, a killed agent
    /// is stood in for.
    #[arg(long, value_delimiter = ',')]
    pub restart: Vec<Restart>,
    /// Split the team over the hosts of FILE (e.g. deploy/hosts/loopback-2.toml): each
    /// host is its own iceoryx2 domain, linked to the others over Zenoh. `dmpc run`
    /// starts every host of the file on this machine; `dmpc host` starts one.
    #[arg(long)]
    pub hosts: Option<PathBuf>,
    /// Set by `dmpc host --name`: the one host of the hosts file started here.
    #[arg(skip)]
    pub name: Option<String>,
}

/// Parses `dmpc run`'s arguments after the subcommand (the scenario first).
#[derive(clap::Parser)]
#[command(name = "run", no_binary_name = true)]
struct ParseRun {
    #[command(flatten)]
    options: RunOptions,
}

impl RunOptions {
    /// `dmpc run`'s arguments (without `dmpc run`), as a shell would pass them; the
    /// error is clap's message.
    pub fn parse<I, T>(args: I) -> Result<Self, String>
    where
        I: IntoIterator<Item = T>,
        T: Into<std::ffi::OsString> + Clone,
    {
        use clap::Parser;
        ParseRun::try_parse_from(args)
            .map(|p| p.options)
            .map_err(|e| e.render().to_string().trim_end().to_string())
    }

    /// One host of a split team (`dmpc host --name NAME`): its link and the processes
    /// the hosts file assigns to it.
    pub fn on_host(mut self, name: String) -> Result<Self, String> {
        if self.hosts.is_none() {
            return Err("dmpc host needs --hosts FILE (the team's hosts file)".into());
        }
        self.name = Some(name);
        Ok(self)
    }
}

/// How a launch ended.
#[derive(Debug)]
pub enum Ended {
    /// The team ran: its summary (written, with the plots, to `out`). `failure` is what
    /// stopped the run early, if anything did (also the summary's status).
    Team {
        out: PathBuf,
        summary: Box<RunSummary>,
        failure: Option<String>,
    },
    /// A host of a split team without the plant (`dmpc host`): its processes ended; the
    /// run's summary is written on the plant's host.
    HostPart {
        host: String,
        processes: Vec<String>,
        failure: Option<String>,
    },
}

impl Ended {
    /// Ok, or why the run failed: a process failure, a status that is neither `ok` nor
    /// `ok, degraded: …` (e.g. incomplete).
    pub fn verdict(&self) -> Result<(), String> {
        match self {
            Ended::Team {
                failure: Some(f), ..
            }
            | Ended::HostPart {
                failure: Some(f), ..
            } => Err(f.clone()),
            Ended::Team { out, summary, .. } if !summary.is_ok() => {
                Err(format!("run {}: {}", out.display(), summary.status))
            }
            _ => Ok(()),
        }
    }
}

/// Which killed processes `dmpc run --restart` starts again.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Restart {
    Coordinator,
    Agents,
    /// A multi-host run's links (`link-<host>`): the host is cut off until then.
    Link,
}

/// How long a host's link outlives the host's other processes (the coordinator's
/// shutdown, its last message, must still cross to the other hosts).
const LINK_LINGER: Duration = Duration::from_millis(500);

/// At most this many restarts in one run (a process killed over and over is a
/// problem to report, not to hide).
const MAX_RESTARTS: usize = 100;

struct Proc {
    name: String,
    child: Child,
    done: Option<std::process::ExitStatus>,
    /// Stopped by the launcher after the grace period (not a failure of its own).
    killed: bool,
}

/// How to start one of the run's processes (again).
struct Spec {
    name: String,
    program: PathBuf,
    args: Vec<String>,
}

impl Spec {
    /// Starts it, its stderr appended to `<out>/<name>.stderr`, dying with the launcher.
    fn spawn(&self, out: &Path) -> Result<Proc, String> {
        let path = out.join(format!("{}.stderr", self.name));
        let stderr = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| format!("cannot create log {}: {e}", path.display()))?;
        let mut cmd = Command::new(&self.program);
        cmd.args(&self.args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(stderr);
        die_with_launcher(&mut cmd);
        let child = cmd
            .spawn()
            .map_err(|e| format!("cannot start {}: {e}", self.program.display()))?;
        Ok(Proc {
            name: self.name.clone(),
            child,
            done: None,
            killed: false,
        })
    }
}

/// Writes `<out>/pids.json` whole at once (the coordinator reads it while it waits for
/// everyone).
fn write_pids(out: &Path, procs: &[Proc]) {
    let pids: serde_json::Value = procs
        .iter()
        .filter(|p| p.done.is_none())
        .map(|p| (p.name.clone(), serde_json::json!(p.child.id())))
        .collect::<serde_json::Map<_, _>>()
        .into();
    let tmp = out.join(format!("{}.tmp", dmpc_runtime::PIDS_FILE));
    if std::fs::write(&tmp, pids.to_string()).is_ok() {
        let _ = std::fs::rename(&tmp, out.join(dmpc_runtime::PIDS_FILE));
    }
}

/// The process binaries a run starts (the link only for a team split over hosts).
const BINARIES: [&str; 4] = ["dmpc-plant", "dmpc-coordinator", "dmpc-agent", "dmpc-link"];

/// The folder of the process binaries: `--bin-dir`, else `$DMPC_BIN_DIR`, else the
/// running program's folder if it holds them (`dmpc` next to them), else the first
/// folder on `PATH` that does.
fn bin_dir(a: &RunOptions) -> Result<PathBuf, String> {
    if let Some(d) = &a.bin_dir {
        return Ok(d.clone());
    }
    if let Ok(d) = std::env::var("DMPC_BIN_DIR") {
        return Ok(PathBuf::from(d));
    }
    let holds = |d: &Path| d.join(BINARIES[2]).is_file();
    let beside = std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent().map(Path::to_path_buf))
        .filter(|d| holds(d));
    let on_path =
        || std::env::var_os("PATH").and_then(|p| std::env::split_paths(&p).find(|d| holds(d)));
    beside.or_else(on_path).ok_or_else(|| {
        "process binaries not found: dmpc-agent is neither next to this program nor on PATH (build them with `make bins`, then pass --bin-dir target/release, set DMPC_BIN_DIR, or put target/release on PATH)".to_string()
    })
}

/// Runs the team and writes its run folder. `stop` is asked between supervision
/// rounds (every 10 ms) whether to stop the run early: `Some(reason)` stops the team
/// and the summary of the steps run until then is still written ([`stop_on_signals`]
/// for a program, a timeout or an interpreter's signals for an embedding).
///
/// `Err` is a run that could not start (a scenario or design error, a folder in use,
/// binaries missing); a run that started and then failed is `Ok` with its summary, and
/// [`Ended::verdict`] says it failed.
pub fn run(a: &RunOptions, stop: &dyn Fn() -> Option<String>) -> Result<Ended, String> {
    let stale = remove_stale_runs();
    // what the launcher needs: the name, the team size and the step's wall length
    let team = dmpc_scenario::load_team_run(&a.scenario, &a.flags.overrides())
        .map_err(|e| e.to_string())?;
    // the message sizes follow from the team (no fixed limit)
    team.capacity()
        .map_err(|e| format!("{}: {e}", a.scenario.display()))?;
    let (name, np, period_ms) = (team.name().to_string(), team.size(), team.run().period_ms);
    let offsets = team.offsets_ms();
    let split = match &a.hosts {
        Some(path) => Some(Split::new(path, np, &team, a.name.as_deref())?),
        None => None,
    };
    let dir = bin_dir(a)?;
    let bins: Vec<PathBuf> = BINARIES
        .iter()
        .take(if split.is_some() { 4 } else { 3 })
        .map(|b| dir.join(b))
        .collect();
    if let Some(missing) = bins.iter().find(|b| !b.is_file()) {
        return Err(format!(
            "process binary {} not found (build them with `cargo build --release --bins`, or pass --bin-dir)",
            missing.display()
        ));
    }
    let bins: Vec<PathBuf> = bins
        .iter()
        .map(|b| std::fs::canonicalize(b).unwrap_or_else(|_| b.clone()))
        .collect();
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis())
        .unwrap_or(0);
    let out = a.out.clone().unwrap_or_else(|| {
        PathBuf::from("runs").join(format!("{}-{}", folder_safe(&name), utc_stamp(stamp)))
    });
    let existed = out.is_dir();
    std::fs::create_dir_all(&out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    // absolute paths, so that commands.json restarts a process from any folder
    let out = std::fs::canonicalize(&out)
        .map_err(|e| format!("cannot resolve {}: {e}", out.display()))?;
    let scenario = std::fs::canonicalize(&a.scenario)
        .map_err(|e| format!("cannot resolve {}: {e}", a.scenario.display()))?;
    // the folder's lock first: a second run into a live run's folder is refused at
    // once, not after its design (which on a loaded machine could outlast a short
    // first run, and then the second would have run); held until the run ends
    let lock = lock_out(&out)?;
    // the design the processes will make, made once here first: its errors come now,
    // with the file, not from a coordinator a few seconds after the start (and before
    // a previous run's files in the folder are cleared)
    if let Err(e) = dmpc_runtime::check_design(&a.scenario, &team) {
        if !existed {
            drop(lock);
            let _ = std::fs::remove_dir_all(&out);
        }
        return Err(e.to_string());
    }
    // asked first here: a stop requested while the design was made ends the launch
    // before anything is cleared or spawned
    if let Some(why) = stop() {
        if !existed {
            drop(lock);
            let _ = std::fs::remove_dir_all(&out);
        }
        return Err(format!("{why}: stopped before the team started"));
    }
    clear_previous_run(&out)?;
    let id = format!("{:x}-{:x}", std::process::id(), stamp & 0xff_ffff);
    // one iceoryx2 domain per host started here (a single host: the run's only one)
    let local: Vec<usize> = split.as_ref().map_or(vec![0], |s| s.local.clone());
    let mut domains: Vec<(RunDir, dmpc_protocol::ports::RunServices)> = Vec::new();
    for &h in &local {
        let domain_id = if split.is_some() {
            format!("{id}-{h}")
        } else {
            id.clone()
        };
        match open_domain(&domain_id, &team) {
            Ok(d) => domains.push(d),
            Err(e) => {
                close_domains(domains);
                return Err(e);
            }
        }
    }
    let common = |h: usize| -> Vec<String> {
        let mut v: Vec<String> = vec![
            "--scenario".into(),
            scenario.display().to_string(),
            "--run-id".into(),
            domains[local.iter().position(|&x| x == h).unwrap_or(0)]
                .0
                .id
                .clone(),
            "--out".into(),
            out.display().to_string(),
            "--watch-pid".into(),
            std::process::id().to_string(),
            "--host".into(),
            h.to_string(),
        ];
        v.extend(a.flags.to_args());
        v
    };
    // which host runs a process (0 on a single host); None: another machine's
    let host_of = |process: &str| -> Option<usize> {
        match &split {
            None => Some(0),
            Some(s) => s.hosts.host_of(process).filter(|h| s.local.contains(h)),
        }
    };
    let mut specs = Vec::new();
    if let Some(s) = &split {
        for &h in &s.local {
            let mut args = common(h);
            args.extend([
                "--hosts".into(),
                s.path.display().to_string(),
                "--name".into(),
                s.hosts.hosts[h].name.clone(),
            ]);
            specs.push(Spec {
                name: format!("link-{}", s.hosts.hosts[h].name),
                program: bins[3].clone(),
                args,
            });
        }
    }
    for (process, program) in [("plant", &bins[0]), ("coordinator", &bins[1])] {
        if let Some(h) = host_of(process) {
            let mut args = common(h);
            if a.spin && process == "coordinator" {
                args.push("--spin".into());
            }
            specs.push(Spec {
                name: process.into(),
                program: program.clone(),
                args,
            });
        }
    }
    for p in 0..np {
        let process = dmpc_runtime::hosts::agent_name(p);
        if let Some(h) = host_of(&process) {
            let mut args = common(h);
            args.extend(["--subsystem".into(), p.to_string()]);
            if a.spin {
                args.push("--spin".into());
            }
            specs.push(Spec {
                name: process,
                program: bins[2].clone(),
                args,
            });
        }
    }
    // the exact commands, so that a user (or a test) can restart a process by hand
    let commands: Vec<serde_json::Value> = specs
        .iter()
        .map(|s| serde_json::json!({"name": s.name, "program": s.program, "args": s.args, "cwd": &out}))
        .collect();
    let _ = std::fs::write(
        out.join("commands.json"),
        serde_json::to_string_pretty(&commands).expect("json"),
    );
    let mut procs: Vec<Proc> = Vec::new();
    // the links first: the other processes start once every host is reachable
    let (links, rest): (Vec<&Spec>, Vec<&Spec>) =
        specs.iter().partition(|s| s.name.starts_with("link-"));
    for spec in links.iter().chain(rest.iter()) {
        if !spec.name.starts_with("link-") && !procs.is_empty() && procs.len() == links.len() {
            if let Err(e) = wait_linked(&mut procs, &out, team.run().startup_timeout_s, stop) {
                stop_all(&mut procs);
                close_domains(domains);
                return Err(e);
            }
        }
        match spec.spawn(&out) {
            Ok(p) => procs.push(p),
            Err(e) => {
                stop_all(&mut procs);
                close_domains(domains);
                return Err(e);
            }
        }
    }
    write_pids(&out, &procs);
    // the plant may settle the last step up to a period after the coordinator is done
    let grace = Duration::from_secs(3).max(Duration::from_secs_f64(2.0 * period_ms / 1e3));
    let mut sup = Supervisor {
        specs: &specs,
        out: &out,
        grace,
        restart: &a.restart,
        restarts: Vec::new(),
        stop,
    };
    let failure = sup.supervise(&mut procs);
    let restarts = std::mem::take(&mut sup.restarts);
    close_domains(domains);
    if let Some(s) = split.as_ref().filter(|s| !s.has_plant()) {
        // the summary is the plant's host's: this one ran agents for it
        return Ok(Ended::HostPart {
            host: s.hosts.hosts[s.local[0]].name.clone(),
            processes: procs.iter().map(|p| p.name.clone()).collect(),
            failure,
        });
    }
    let mut summary = summary::summarize(&out)?;
    if let (Some(s), Some(h)) = (&split, &mut summary.hosts) {
        h.names = Some(
            s.hosts
                .hosts
                .iter()
                .map(|h| summary::HostEntry {
                    name: h.name.clone(),
                    endpoint: h.endpoint.to_string(),
                    processes: h.processes.clone(),
                })
                .collect(),
        );
    }
    let died: Vec<String> = procs
        .iter()
        .filter(|p| {
            p.name.starts_with("agent") && !p.killed && p.done.is_some_and(|s| !s.success())
        })
        .map(|p| p.name.clone())
        .collect();
    summary.launched = Some(summary::Launched {
        stale_runs_removed: stale.len(),
        timing: offsets,
        processes_failed: died,
        restarts,
    });
    if let Some(f) = &failure {
        summary.status = f.clone();
    }
    summary::write(&out, &summary)?;
    Ok(Ended::Team {
        out,
        summary: Box::new(summary),
        failure,
    })
}

/// A team split over hosts: the checked hosts file and which of its hosts start here.
struct Split {
    path: PathBuf,
    hosts: Hosts,
    local: Vec<usize>,
}

impl Split {
    fn new(
        path: &Path,
        np: usize,
        team: &dmpc_scenario::LoadedTeam,
        name: Option<&str>,
    ) -> Result<Self, String> {
        let path = std::fs::canonicalize(path)
            .map_err(|e| format!("{}: cannot read the hosts file: {e}", path.display()))?;
        let hosts = Hosts::load(&path, np)?;
        let realtime = team.run().clock == dmpc_scenario::run_file::Clock::Realtime;
        if realtime && hosts.host_of("plant") != hosts.host_of("coordinator") {
            return Err(format!(
                "{}: hosts: a realtime run takes its period from one clock: put the plant and the coordinator on the same host (clocks of two machines are never compared)",
                path.display()
            ));
        }
        let local = match name {
            Some(n) => vec![hosts.index(n)?],
            None => (0..hosts.hosts.len()).collect(),
        };
        Ok(Self { path, hosts, local })
    }

    /// The plant (the referee, who writes the summary) runs here.
    fn has_plant(&self) -> bool {
        self.hosts
            .host_of("plant")
            .is_some_and(|h| self.local.contains(&h))
    }
}

/// A fresh iceoryx2 domain `id` for one host: its folder (owner-only), and every
/// service of the run made before any process starts and held for the run (a process
/// killed while creating one would leave it half made, issue 16).
fn open_domain(
    id: &str,
    team: &dmpc_scenario::LoadedTeam,
) -> Result<(RunDir, dmpc_protocol::ports::RunServices), String> {
    let run = RunDir::new(id)?;
    run.claim(std::process::id())
        .map_err(|e| format!("cannot create {}: {e}", run.root.display()))?;
    if let Err(e) = run.seal() {
        run.remove();
        return Err(e);
    }
    let services = dmpc_protocol::ipc_config(&run)
        .and_then(|cfg| {
            dmpc_protocol::Ports::new(
                &cfg,
                "launcher",
                dmpc_runtime::sizes(&team.capacity().map_err(|e| e.to_string())?),
            )
            .map_err(|e| e.to_string())
        })
        .and_then(|ports| ports.create_all().map_err(|e| e.to_string()));
    match services {
        Ok(s) => Ok((run, s)),
        Err(e) => {
            run.remove();
            Err(format!("cannot create the run's services: {e}"))
        }
    }
}

/// Releases the run's services, then removes each domain's folder and shared memory
/// (in this order: iceoryx2 warns about services whose files went first).
fn close_domains(domains: Vec<(RunDir, dmpc_protocol::ports::RunServices)>) {
    let (runs, services): (Vec<RunDir>, Vec<_>) = domains.into_iter().unzip();
    drop(services);
    for run in runs {
        run.remove();
    }
}

/// Waits until every link started (`procs`, all links) reaches the other hosts; a
/// link that exits first (e.g. no peer within the startup timeout) is the error.
fn wait_linked(
    procs: &mut [Proc],
    out: &Path,
    startup_timeout_s: f64,
    stop: &dyn Fn() -> Option<String>,
) -> Result<(), String> {
    let end = Instant::now() + Duration::from_secs_f64(startup_timeout_s + 10.0);
    loop {
        if let Some(why) = stop() {
            return Err(format!("{why}: stopped while the host links started"));
        }
        let mut all = true;
        for p in procs.iter_mut() {
            if let Ok(Some(status)) = p.child.try_wait() {
                p.done = Some(status);
                let msg = dmpc_runtime::stop_reason(
                    &p.name,
                    &std::fs::read_to_string(out.join(format!("{}.stderr", p.name)))
                        .unwrap_or_default(),
                );
                return Err(format!("{} failed ({status}): {msg}", p.name));
            }
            let linked = dmpc_runtime::events::read(&out.join(format!("{}.jsonl", p.name)))
                .iter()
                .any(|e| matches!(e, dmpc_runtime::events::Event::Linked { .. }));
            all &= linked;
        }
        if all {
            return Ok(());
        }
        if Instant::now() > end {
            return Err("the host links did not start".into());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The lock a live run holds on its `--out` folder (`.dmpc-run.lock`, an advisory
/// `flock` that the kernel releases when the launcher exits, even by SIGKILL, so a
/// stale lock never blocks a later run).
struct OutLock {
    _file: std::fs::File,
}

/// Takes the folder's lock, or says which live run holds it: two runs writing into one
/// folder would delete each other's logs.
fn lock_out(out: &Path) -> Result<OutLock, String> {
    use std::io::Write;
    use std::os::fd::AsRawFd;
    let path = out.join(".dmpc-run.lock");
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .read(true)
        .write(true)
        .open(&path)
        .map_err(|e| format!("cannot open {}: {e}", path.display()))?;
    // SAFETY: flock on a file descriptor this function owns
    if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        let holder = std::fs::read_to_string(&path).unwrap_or_default();
        return Err(format!(
            "{}: another dmpc run (launcher pid {}) is writing to this folder; wait for it to end or choose another --out",
            out.display(),
            holder.trim()
        ));
    }
    let _ = file.set_len(0);
    let _ = write!(file, "{}", std::process::id());
    Ok(OutLock { _file: file })
}

/// A scenario name as one path component: characters other than `[A-Za-z0-9._-]` become
/// `_`, so a name such as `../x` cannot put the run folder outside `runs/`.
fn folder_safe(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    match s.trim_start_matches('.') {
        "" => "run".into(),
        t => t.into(),
    }
}

/// `YYYYMMDDTHHMMSS.mmmZ` (UTC) of `ms` milliseconds since the Unix epoch: run folders
/// that sort by time and read as a time (days to the civil date by the usual
/// era/day-of-era arithmetic of the proleptic Gregorian calendar).
fn utc_stamp(ms: u128) -> String {
    let secs = (ms / 1000) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}{month:02}{day:02}T{:02}{:02}{:02}.{:03}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60,
        ms % 1000
    )
}

/// A reused `--out` folder: the processes append to their logs (so that a process
/// restarted by hand keeps its earlier life), so the files of an earlier run there are
/// removed first, or the summary would mix the two runs.
fn clear_previous_run(out: &Path) -> Result<(), String> {
    let entries =
        std::fs::read_dir(out).map_err(|e| format!("cannot read {}: {e}", out.display()))?;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        let ours = name.ends_with(".jsonl")
            || name.ends_with(".rec")
            || name.ends_with(".stderr")
            || name.ends_with(".svg")
            || ["summary.json", "commands.json", dmpc_runtime::PIDS_FILE].contains(&name.as_str());
        if ours && e.path().is_file() {
            std::fs::remove_file(e.path())
                .map_err(|err| format!("cannot remove {}: {err}", e.path().display()))?;
        }
    }
    Ok(())
}

/// Watches the run's processes and applies the restart policy.
struct Supervisor<'a> {
    specs: &'a [Spec],
    out: &'a Path,
    grace: Duration,
    restart: &'a [Restart],
    restarts: Vec<summary::Restarted>,
    /// Asked every round whether to stop the run ([`run`]).
    stop: &'a dyn Fn() -> Option<String>,
}

impl Supervisor<'_> {
    /// Waits for the processes. The coordinator's exit ends the run, and so does the
    /// plant's once no coordinator runs (a killed coordinator is flown around: the
    /// agents' candidate continuations, refereed by the plant). A plant failure, or a
    /// coordinator that exits with an error, stops everyone; a dead agent does not (the
    /// coordinator stands in for it). Killed processes are started again as `--restart`
    /// says. A stop request stops everyone (the summary of the steps run so far is
    /// still written). Returns the failure, if any.
    fn supervise(&mut self, procs: &mut Vec<Proc>) -> Option<String> {
        use std::os::unix::process::ExitStatusExt;
        let mut failure = None;
        let mut ended_at: Option<Instant> = None;
        let mut team_done_at: Option<Instant> = None;
        let started = Instant::now();
        loop {
            if let Some(why) = (self.stop)() {
                stop_all(procs);
                return Some(format!(
                    "{why}: the team was stopped; this summary covers the steps run until then"
                ));
            }
            let mut again = Vec::new();
            // once the plant (the referee) has finished every step it runs, a
            // coordinator still starting up or resuming has nothing left to sequence
            let plant_ok = procs
                .iter()
                .any(|p| p.name == "plant" && p.done.is_some_and(|s| s.success()));
            for (i, p) in procs
                .iter_mut()
                .enumerate()
                .filter(|(_, p)| p.done.is_none())
            {
                let Ok(Some(status)) = p.child.try_wait() else {
                    continue;
                };
                p.done = Some(status);
                if status.success() {
                    continue;
                }
                let killed = status.signal().is_some();
                let policy = if p.name == "coordinator" {
                    Some(Restart::Coordinator)
                } else if p.name.starts_with("agent-") {
                    Some(Restart::Agents)
                } else if p.name.starts_with("link-") {
                    Some(Restart::Link)
                } else {
                    None
                };
                if killed && ended_at.is_none() && policy.is_some_and(|r| self.restart.contains(&r))
                {
                    again.push(i);
                } else if p.name == "plant"
                    || (p.name == "coordinator" && !killed && !plant_ok)
                    || (p.name.starts_with("link-") && !killed)
                {
                    let msg = dmpc_runtime::stop_reason(
                        &p.name,
                        &std::fs::read_to_string(self.out.join(format!("{}.stderr", p.name)))
                            .unwrap_or_default(),
                    );
                    failure.get_or_insert(format!(
                        "{} failed ({}){}",
                        p.name,
                        status,
                        if msg.is_empty() {
                            String::new()
                        } else {
                            format!(": {msg}")
                        }
                    ));
                }
            }
            for i in again {
                if self.restarts.len() >= MAX_RESTARTS {
                    failure.get_or_insert(format!(
                        "{} was killed after {MAX_RESTARTS} restarts; not restarted again",
                        procs[i].name
                    ));
                    continue;
                }
                let Some(spec) = self.specs.iter().find(|s| s.name == procs[i].name) else {
                    continue;
                };
                match spec.spawn(self.out) {
                    Ok(p) => {
                        self.restarts.push(summary::Restarted {
                            process: p.name.clone(),
                            at_s: started.elapsed().as_secs_f64(),
                            pid: p.child.id(),
                        });
                        procs.push(p);
                        write_pids(self.out, procs);
                    }
                    Err(e) => {
                        failure.get_or_insert(e);
                    }
                }
            }
            let running = |name: &str| procs.iter().any(|p| p.name == name && p.done.is_none());
            let coordinator_done = procs
                .iter()
                .any(|p| p.name == "coordinator" && p.done.is_some_and(|s| s.success()));
            // a host of a split team may run no plant (agents only)
            let has_plant = procs.iter().any(|p| p.name == "plant");
            let plant_done = has_plant && !running("plant");
            // the plant is the referee: once it is done nothing more can happen
            if (coordinator_done || plant_done || failure.is_some()) && ended_at.is_none() {
                ended_at = Some(Instant::now());
            }
            if procs.iter().all(|p| p.done.is_some()) {
                return failure;
            }
            // the links carry the last messages (the coordinator's shutdown) to the
            // other hosts, then go
            let team_done = procs
                .iter()
                .filter(|p| !p.name.starts_with("link-"))
                .all(|p| p.done.is_some());
            if team_done {
                let since = *team_done_at.get_or_insert_with(Instant::now);
                if since.elapsed() > LINK_LINGER {
                    stop_all(procs);
                    return failure;
                }
            }
            if ended_at.is_some_and(|t| t.elapsed() > self.grace) {
                // the coordinator told everyone to stop (or is gone); whoever is left is stuck
                stop_all(procs);
                return failure;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// Kills every process still running, all before waiting for any (so that none
/// outlives another by the time it takes to reap one).
fn stop_all(procs: &mut [Proc]) {
    for p in procs.iter_mut().filter(|p| p.done.is_none()) {
        p.killed = true;
        let _ = p.child.kill();
    }
    for p in procs.iter_mut().filter(|p| p.killed && p.done.is_none()) {
        p.done = p.child.wait().ok();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_folder_names() {
        assert_eq!(utc_stamp(0), "19700101T000000.000Z");
        // 2026-12-17 12:46:07.123 UTC, 2000-02-29 (a leap day), 2100-03-01
        assert_eq!(utc_stamp(1_797_511_567_123), "20261217T124607.123Z");
        assert_eq!(utc_stamp(951_782_400_000), "20000229T000000.000Z");
        assert_eq!(utc_stamp(4_107_542_400_000), "21000301T000000.000Z");
        assert_eq!(folder_safe("../../etc"), "_.._etc");
        assert_eq!(folder_safe("six-mass"), "six-mass");
        assert_eq!(folder_safe("a b/c"), "a_b_c");
        assert_eq!(folder_safe(".."), "run");
    }
}
