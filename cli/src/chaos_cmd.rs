//! `dmpc chaos SCENARIO`: the team's protocol under random fault schedules in the
//! deterministic simulator ([`dmpc_runtime::sim`]): every schedule checked against the
//! invariants of [`dmpc_runtime::sim::chaos::check`], failing ones shrunk, written as
//! schedule files and printed with the command that reproduces them.

use clap::Args;
use dmpc_runtime::sim::chaos::{chaos, check, ChaosSummary, ScheduleFile};
use dmpc_runtime::sim::{simulate, Outcome, Schedule, SimConfig};
use dmpc_runtime::{with_team, WithTeam};
use dmpc_scenario::run_file::{Clock, RunSettings};
use dmpc_scenario::RunOverrides;
use mpc::team_kind::{TeamKind, TrueTeam};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Args, Debug)]
pub struct ChaosArgs {
    /// A team scenario (TOML), e.g. deploy/scenarios/six-mass.toml.
    pub scenario: PathBuf,
    /// Random fault schedules to run.
    #[arg(long, default_value_t = 200)]
    pub schedules: usize,
    /// Seed of the schedules (schedule i is the seed's i-th draw); default: from the
    /// clock, printed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Steps per run (default: the scenario's).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Run one schedule file (one this command wrote, or a regression under
    /// tests/chaos/) and show what happened.
    #[arg(long, value_name = "FILE")]
    pub schedule: Option<PathBuf>,
    /// With --schedule: every event of the run, with its virtual time and process.
    #[arg(long)]
    pub trace: bool,
    /// Split the team over the hosts of FILE, as `dmpc run --hosts FILE` does (e.g.
    /// deploy/hosts/loopback-2.toml): samples between hosts cross a simulated link,
    /// and partitions and link delays are drawn too. The plant and the coordinator
    /// must share a host.
    #[arg(long, value_name = "FILE")]
    pub hosts: Option<PathBuf>,
    /// Skip replaying every agent's subproblems after each run (the invariant that
    /// every plan sent equals its replay): about half the time, for MILP teams.
    #[arg(long)]
    pub no_replay: bool,
    /// Where failing schedules are written.
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: &ChaosArgs) -> Result<bool, String> {
    if a.trace && a.schedule.is_none() {
        return Err("--trace goes with --schedule FILE".into());
    }
    if a.hosts.is_some() && a.schedule.is_some() {
        return Err("--hosts goes without --schedule (a schedule file holds its hosts)".into());
    }
    if a.schedules == 0 && a.schedule.is_none() {
        return Err("--schedules: give at least 1".into());
    }
    let file = match &a.schedule {
        Some(path) => {
            let text =
                std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
            Some(ScheduleFile::parse(&text).map_err(|e| format!("{}: {e}", path.display()))?)
        }
        None => None,
    };
    let overrides = RunOverrides {
        // the simulator runs the lockstep clock (realtime timing: issue 36)
        clock: Some(Clock::Lockstep),
        steps: a.steps.or(file.as_ref().and_then(|f| f.steps)),
        ..RunOverrides::default()
    };
    let team = dmpc_scenario::load_team_run(&a.scenario, &overrides).map_err(|e| e.to_string())?;
    match file {
        Some(f) => with_team(&team, One { a, file: f }).map_err(|e| e.to_string()),
        None => {
            let seed = a.seed.unwrap_or_else(clock_seed);
            let hosts = match &a.hosts {
                Some(path) => placement(path, team.size())?,
                None => Vec::new(),
            };
            with_team(&team, Many { a, seed, hosts }).map_err(|e| e.to_string())
        }
    }
}

/// The host of every agent from a hosts file, numbered so that the plant's host is 0.
fn placement(path: &Path, np: usize) -> Result<Vec<u32>, String> {
    let h = dmpc_runtime::hosts::Hosts::load(path, np)?;
    let plant = h.host_of("plant").unwrap_or(0);
    if h.host_of("coordinator").unwrap_or(0) != plant {
        return Err(format!(
            "{}: the simulator runs the coordinator on the plant's host",
            path.display()
        ));
    }
    Ok(h.agent_hosts(np)
        .into_iter()
        .map(|x| match x as usize {
            x if x == plant => 0,
            0 => plant as u32,
            x => x as u32,
        })
        .collect())
}

fn clock_seed() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

struct Many<'a> {
    a: &'a ChaosArgs,
    seed: u64,
    hosts: Vec<u32>,
}

impl WithTeam for Many<'_> {
    type Out = bool;
    fn run<K: TeamKind, T: TrueTeam>(
        self,
        kind: K,
        world: T,
        run: &RunSettings,
    ) -> dmpc_runtime::Result<bool> {
        let a = self.a;
        let t0 = Instant::now();
        let cfg = SimConfig {
            replay: !a.no_replay,
            ..SimConfig::default()
        };
        let s = chaos(
            &kind,
            &world,
            run,
            &cfg,
            a.schedules,
            self.seed,
            &self.hosts,
        );
        let wall_s = t0.elapsed().as_secs_f64();
        let files = write_failing(a, &s, run).map_err(dmpc_runtime::Failure::RunFolder)?;
        report(a, &s, self.seed, wall_s, &files);
        Ok(s.failures == 0)
    }
}

/// Writes each failing schedule as a file; returns their paths.
fn write_failing(
    a: &ChaosArgs,
    s: &ChaosSummary,
    run: &RunSettings,
) -> Result<Vec<PathBuf>, String> {
    let stem = a
        .scenario
        .file_stem()
        .map_or("scenario".into(), |s| s.to_string_lossy().into_owned());
    let mut files = Vec::new();
    if !s.failing.is_empty() {
        std::fs::create_dir_all(&a.out).map_err(|e| format!("--out {}: {e}", a.out.display()))?;
    }
    for f in &s.failing {
        let path = a.out.join(format!("chaos-{stem}-{}.json", f.schedule.seed));
        let file = ScheduleFile {
            scenario: a.scenario.display().to_string(),
            found: f.problems.join("; "),
            steps: Some(run.steps),
            schedule: f.schedule.clone(),
        };
        let text = serde_json::to_string_pretty(&file).map_err(|e| e.to_string())?;
        std::fs::write(&path, text + "\n").map_err(|e| format!("{}: {e}", path.display()))?;
        files.push(path);
    }
    Ok(files)
}

fn report(a: &ChaosArgs, s: &ChaosSummary, seed: u64, wall_s: f64, files: &[PathBuf]) {
    let per_s = s.schedules as f64 / wall_s.max(1e-9);
    if a.json {
        let mut v = serde_json::to_value(s).unwrap_or_default();
        if let Some(o) = v.as_object_mut() {
            o.insert("seed".into(), seed.into());
            o.insert("clock".into(), "lockstep".into());
            o.insert("wall_s".into(), wall_s.into());
            o.insert("schedules_per_s".into(), per_s.into());
            o.insert(
                "files".into(),
                files.iter().map(|f| f.display().to_string()).collect(),
            );
        }
        println!("{v}");
        return;
    }
    println!(
        "{}: {} schedules (seed {seed}, lockstep), {} steps simulated, {} failure(s)",
        a.scenario.display(),
        s.schedules,
        s.steps,
        s.failures
    );
    let faults: Vec<String> = s.faults.iter().map(|(k, n)| format!("{k} {n}")).collect();
    println!("faults: {}", faults.join(", "));
    println!(
        "protocol: {} stand-ins, {} continuations, {} rejoins, {} resumes; {:.0} s of virtual time",
        s.stand_ins, s.continuations, s.rejoins, s.resumes, s.virtual_s
    );
    if s.assumption_broken > 0 {
        println!(
            "assumption broken on purpose (a disturbance outside W) in {} schedule(s): {} with a true violation, {} with an infeasible subproblem (Theorem 4.1 covers neither; not failures)",
            s.assumption_broken, s.broken_with_violations, s.broken_with_infeasible
        );
    }
    if a.no_replay {
        println!("plans not replayed (--no-replay)");
    } else {
        println!(
            "replayed: {} plans identical bit for bit to their subproblem's replay",
            s.replayed
        );
    }
    println!(
        "wall {wall_s:.1} s, {per_s:.1} schedules/s on {} thread(s)",
        rayon_threads()
    );
    for (f, path) in s.failing.iter().zip(files) {
        println!(
            "\nfailed ({} fault(s) after shrinking):",
            f.schedule.faults.len()
        );
        for p in &f.problems {
            println!("  {p}");
        }
        println!(
            "  reproduce: dmpc chaos {} --schedule {}",
            a.scenario.display(),
            path.display()
        );
    }
    if s.failures > s.failing.len() {
        println!(
            "\n({} more failing schedule(s) not shrunk)",
            s.failures - s.failing.len()
        );
    }
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

struct One<'a> {
    a: &'a ChaosArgs,
    file: ScheduleFile,
}

impl WithTeam for One<'_> {
    type Out = bool;
    fn run<K: TeamKind, T: TrueTeam>(
        self,
        kind: K,
        world: T,
        run: &RunSettings,
    ) -> dmpc_runtime::Result<bool> {
        let cfg = SimConfig {
            trace: self.a.trace,
            replay: !self.a.no_replay,
            ..SimConfig::default()
        };
        let fault_free = Schedule {
            hosts: self.file.schedule.hosts.clone(),
            ..Schedule::default()
        };
        let baseline = simulate(&kind, &world, run, &SimConfig::default(), &fault_free);
        let o = simulate(&kind, &world, run, &cfg, &self.file.schedule);
        let problems = check(&o, &baseline, run);
        show_one(self.a, &self.file, &o, &problems);
        Ok(problems.is_empty())
    }
}

fn show_one(a: &ChaosArgs, f: &ScheduleFile, o: &Outcome, problems: &[String]) {
    if a.json {
        let v = serde_json::json!({
            "schedule": f.schedule,
            "problems": problems,
            "outcome": o,
            "trace": o.trace.iter().map(|(t, who, e)| serde_json::json!({
                "t_s": t, "process": who.to_string(), "event": e
            })).collect::<Vec<_>>(),
        });
        println!("{v}");
        return;
    }
    if a.trace {
        for (t, who, e) in &o.trace {
            println!(
                "{t:12.6} {who:<12} {}",
                serde_json::to_string(e).unwrap_or_default()
            );
        }
        println!();
    }
    println!(
        "{}: {} fault(s)",
        display(&a.scenario),
        f.schedule.faults.len()
    );
    if !f.found.is_empty() {
        println!("found: {}", f.found);
    }
    match &o.plant {
        Some(d) => println!(
            "plant: {} steps, {} violation(s), state digest {}",
            d.steps, d.violations, d.state_digest
        ),
        None => println!("plant: did not finish"),
    }
    println!(
        "protocol: {} stand-ins, {} continuations, {} skips, {} rejoins, {} resumes, {} coordinator losses; {:.3} s of virtual time",
        o.stand_ins, o.continuations, o.skips, o.rejoins, o.resumes, o.coordinator_lost, o.virtual_s
    );
    if let Some(b) = o.broken_assumption() {
        println!("{b}");
    }
    if problems.is_empty() {
        println!("every invariant holds");
    }
    for p in problems {
        println!("FAILED: {p}");
    }
}

fn display(p: &Path) -> String {
    p.display().to_string()
}
