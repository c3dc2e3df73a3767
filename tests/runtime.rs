//! The distributed runtime beyond the conformance suite (tests/conformance.rs): the
//! realtime clock, Algorithm 4.2's delays against the in-process `closed_loop::simulate_delayed_team`,
//! larger teams, and bad input that must fail cleanly.

use dmpc_runtime::events::Event;
use dmpc_system_tests::*;
use serde_json::Value;
use std::path::Path;
use std::time::{Duration, Instant};

/// The in-process run of the same scenario (lockstep: Algorithm 4.1 over the same
/// team kind the processes build).
fn in_process(file: &Path, vehicles: Option<usize>, steps: usize) -> dmpc_runtime::sim::AnyKindRun {
    let team = dmpc_scenario::load_team_run(
        file,
        &dmpc_scenario::RunOverrides {
            vehicles,
            steps: Some(steps),
            deadline_ms: Some(5000.0),
            clock: Some(dmpc_scenario::run_file::Clock::Lockstep),
            ..Default::default()
        },
    )
    .unwrap();
    dmpc_runtime::in_process(&team).unwrap()
}

/// Twelve masses as processes equal the in-process run bit for bit (the conformance
/// suite covers the other kinds and sizes).
#[test]
fn lockstep_twelve_mass_reproduces_in_process_run() {
    let file = scenario("n-mass.toml");
    let dir = temp_dir("repro-12");
    let s = run_json(&[
        "run",
        file.to_str().unwrap(),
        "--vehicles",
        "12",
        "--steps",
        "12",
        "--deadline-ms",
        "5000",
        "--clock",
        "lockstep",
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(s["status"], "ok", "{s}");
    let reference = in_process(&file, Some(12), 12);
    assert_eq!(s["state_digest"], reference.digest.as_str(), "{s}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 15's scale goal: 100 masses as 102 processes (each agent builds only its own
/// subproblem; the pairs are rows of the team polytope). Heavy: about 3 minutes and
/// 20 GB on 2 cores (measured 188 s, 19.5 GB peak), hence ignored; README lists it.
#[test]
#[ignore = "heavy: 102 processes, ~3 min, ~20 GB"]
fn hundred_masses_as_processes() {
    let file = scenario("n-mass.toml");
    let dir = temp_dir("hundred");
    let s = run_json(&[
        "run",
        file.to_str().unwrap(),
        "--vehicles",
        "100",
        "--steps",
        "20",
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(s["status"], "ok", "{s}");
    assert_eq!(s["steps"], 20, "{s}");
    assert_eq!(s["true_violations"], 0, "{s}");
    assert_eq!(s["stand_in_steps"], 0, "{s}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 16 (3): an agent killed before it connects fails the start at once, naming
/// it, instead of after the whole startup timeout (120 s).
#[test]
fn an_agent_dead_at_startup_fails_the_start_at_once() {
    let file = scenario("n-mass.toml");
    let dir = temp_dir("dead-at-start");
    let started = std::time::Instant::now();
    let launcher = spawn_dmpc(&[
        "run",
        file.to_str().unwrap(),
        // 24 masses: each agent designs the team for a good part of a second on 2
        // cores, so the kill lands before it connects
        "--vehicles",
        "24",
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    let victim = pid_of(&dir, "agent-2");
    // SAFETY: a signal to a process of this test's run.
    assert_eq!(unsafe { libc::kill(victim, libc::SIGKILL) }, 0);
    let out = launcher.wait_with_output().expect("dmpc ends");
    let elapsed = started.elapsed().as_secs_f64();
    assert!(!out.status.success());
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).expect("summary JSON");
    let status = s["status"].as_str().unwrap();
    assert!(
        status.contains("agent-2") && status.contains("exited before connecting"),
        "{status}"
    );
    // detection takes about a second (the grace for a restart by hand); the rest is
    // stopping the others. Loose bound: the startup timeout is 120 s. A kill while the
    // agent created a service used to leave it half made (the coordinator's open then
    // failed with HangsInCreation after 30 s): the launcher now creates every service
    // before any process starts, so that race is gone.
    assert!(!status.contains("HangsInCreation"), "{status}");
    assert!(elapsed < 30.0, "{elapsed} s: {status}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// True while `pid` runs (a zombie, dead but not yet reaped, counts as gone).
fn running(pid: i32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| s.rsplit(')').next().map(|r| r.trim().to_string()))
        .is_some_and(|r| !r.starts_with('Z'))
}

/// Issue 16 (5): when `dmpc run` is killed (SIGKILL) its processes die with it at once;
/// SIGINT (Ctrl-C) and SIGTERM stop the team too and still write `summary.json`, whose
/// status says what happened.
#[test]
fn the_launchers_end_ends_the_team_at_once() {
    let file = scenario("six-mass.toml");
    for (sig, name) in [
        (libc::SIGKILL, "SIGKILL"),
        (libc::SIGTERM, "SIGTERM"),
        (libc::SIGINT, "SIGINT"),
    ] {
        let dir = temp_dir(&format!("launcher-{name}"));
        let mut launcher = spawn_dmpc(&[
            "run",
            file.to_str().unwrap(),
            "--steps",
            "1000",
            "--pace-ms",
            "50",
            "--out",
            dir.to_str().unwrap(),
        ]);
        let names = ["plant", "coordinator", "agent-0", "agent-5"];
        let pids: Vec<i32> = names.iter().map(|n| pid_of(&dir, n)).collect();
        // let the team start stepping
        wait_until("the first steps", Duration::from_secs(60), || {
            last_step(&dir) >= 3
        });
        // SAFETY: a signal to this test's own child.
        assert_eq!(unsafe { libc::kill(launcher.id() as i32, sig) }, 0);
        let at = Instant::now();
        wait_until(
            &format!("the team to end after {name}"),
            Duration::from_secs(10),
            || pids.iter().all(|&p| !running(p)),
        );
        let gone = at.elapsed();
        assert!(
            gone < Duration::from_secs(1),
            "{name}: the team took {gone:?} to end"
        );
        let status = launcher.wait().expect("dmpc ends");
        assert!(!status.success(), "{name}");
        if sig != libc::SIGKILL {
            let s: Value =
                serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                    .unwrap();
            let text = s["status"].as_str().unwrap_or_default();
            assert!(text.contains(&format!("interrupted by {name}")), "{text}");
            assert!(s["steps"].as_u64().unwrap() >= 3, "{s}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// Issue 16 (2): every shared-memory segment, socket and folder of a live run is
/// owner-only (iceoryx2 makes its node-id counter world-writable; the launcher seals it).
#[test]
fn a_live_runs_files_are_owner_only() {
    use std::os::unix::fs::PermissionsExt;
    let file = scenario("six-mass.toml");
    let dir = temp_dir("owner-only");
    let launcher = spawn_dmpc(&[
        "run",
        file.to_str().unwrap(),
        "--steps",
        "150",
        "--pace-ms",
        "40",
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    wait_until("step 10", Duration::from_secs(120), || {
        last_step(&dir) >= 10
    });
    let commands: Vec<Value> =
        serde_json::from_str(&std::fs::read_to_string(dir.join("commands.json")).unwrap()).unwrap();
    let args: Vec<&str> = commands[0]["args"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a.as_str().unwrap())
        .collect();
    let id = args[args.iter().position(|a| *a == "--run-id").unwrap() + 1];
    let mode = |p: &Path| std::fs::symlink_metadata(p).unwrap().permissions().mode() & 0o777;
    let shm: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| {
            e.file_name()
                .to_string_lossy()
                .starts_with(&format!("dmpc_{id}_"))
        })
        .map(|e| e.path())
        .collect();
    assert!(shm.len() > 10, "{} segments", shm.len());
    for p in &shm {
        assert_eq!(mode(p) & 0o077, 0, "{}: {:o}", p.display(), mode(p));
    }
    // SAFETY: getuid cannot fail.
    let base = std::env::temp_dir().join(format!("dmpc-iox2-{}", unsafe { libc::getuid() }));
    let root = base.join(id);
    assert_eq!(mode(&base), 0o700);
    assert_eq!(mode(&root), 0o700);
    let mut stack = vec![root];
    let mut seen = 0;
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            // inside the 0700 root; iceoryx2's own folders are 0750, nothing is for others
            assert_eq!(mode(&p) & 0o007, 0, "{}: {:o}", p.display(), mode(&p));
            seen += 1;
            if e.file_type().unwrap().is_dir() {
                stack.push(p);
            }
        }
    }
    assert!(seen > 10, "{seen} entries");
    let s = summary_of(launcher);
    assert_eq!(s["status"], "ok", "{s}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 20: `--pace-ms` paces the first step too: step 1 starts (the plant's
/// measurements reach the coordinator) at least a pace after step 0's commit, however
/// long step 0's initial centralized MILP took; later steps start a pace apart.
#[test]
fn pace_covers_the_first_step() {
    let file = scenario("uav-team.toml");
    let dir = temp_dir("pace-first");
    let s = run_json(&[
        "run",
        file.to_str().unwrap(),
        "--steps",
        "3",
        "--pace-ms",
        "400",
        "--clock",
        "lockstep",
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(s["status"], "ok", "{s}");
    // a step event is logged at its end, `wall_us` after its start
    let steps: Vec<(f64, f64)> = log(&dir, "coordinator")
        .iter()
        .filter(|e| e["event"] == "step")
        .map(|e| {
            let end = e["t_us"].as_f64().unwrap();
            (end - e["wall_us"].as_f64().unwrap(), end)
        })
        .collect();
    assert!(steps.len() >= 3, "{steps:?}");
    // The plant paces its publications; the coordinator sees each a scheduling delay
    // later, so one gap seen here can be short by the delay of the step before it (a
    // loaded CI machine: 376 ms for a 400 ms pace). 10 % allows that and still tells a
    // paced step from an unpaced one (≈ 70 ms, or ≈ 0 after a long initial MILP).
    let least = 400e3 * 0.9;
    // step 0 ends with the commit of the initial plans; step 1 comes a pace after it
    assert!(
        steps[1].0 - steps[0].1 >= least,
        "step 1 started {:.0} µs after step 0's commit",
        steps[1].0 - steps[0].1
    );
    let starts: Vec<f64> = steps.iter().map(|s| s.0).collect();
    for w in starts.windows(2) {
        assert!(
            w[1] - w[0] >= least,
            "starts {:.0} µs apart: {starts:?}",
            w[1] - w[0]
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Bad scenario, missing binaries: a clear message, non-zero exit, nothing left behind.
#[test]
fn bad_input_fails_cleanly() {
    let dir = temp_dir("bad");
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        "name = \"x\"\nhorizon = 0\n[masses]\ncount = 2\nseparation = 0.3\nkick = 0.1\n",
    )
    .unwrap();
    let out = dmpc(&[
        "run",
        bad.to_str().unwrap(),
        "--out",
        dir.join("o1").to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml") && err.contains("horizon"), "{err}");
    let file = scenario("two-mass.toml");
    let out = dmpc(&[
        "run",
        file.to_str().unwrap(),
        "--bin-dir",
        dir.to_str().unwrap(),
        "--out",
        dir.join("o2").to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("dmpc-plant") && err.contains("not found"),
        "{err}"
    );
    // issue 16 (7, 8): durations past a day, and a design that fails, are refused by
    // the launcher with file, field and reason before any process starts (they were a
    // child's panic, and a coordinator failure 3 s after the start)
    let kicked = scenario_variant("six-mass.toml", &dir, &[("kick = 0.2", "kick = 5.0")]);
    let cases: [(&[&str], &[&str]); 4] = [
        (&["--pace-ms", "1e300"], &["--pace-ms", "at most", "1e300"]),
        (&["--deadline-ms", "1e300"], &["--deadline-ms", "at most"]),
        (
            &["--coordinator-timeout-ms", "0"],
            &["--coordinator-timeout-ms", "> 0"],
        ),
        (&[], &["design is not admissible", "(4.7) is empty"]),
    ];
    for (k, (flags, expected)) in cases.iter().enumerate() {
        let o = dir.join(format!("range{k}"));
        let file = if flags.is_empty() {
            kicked.clone()
        } else {
            file.clone()
        };
        let mut args = vec!["run", file.to_str().unwrap(), "--out", o.to_str().unwrap()];
        args.extend_from_slice(flags);
        let out = dmpc(&args);
        assert!(!out.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        for e in *expected {
            assert!(err.contains(e) && err.contains(".toml"), "{args:?}: {err}");
        }
        assert!(!err.contains("panicked"), "{err}");
        assert!(
            !o.join("pids.json").exists(),
            "{args:?}: processes were started"
        );
    }
    assert!(
        processes_matching(dir.to_str().unwrap()).is_empty(),
        "processes left over"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 16 (6, 9): a second run into the folder a live run writes is refused (it
/// deleted the first one's logs), the first run ends ok with every step logged, and
/// `commands.json` holds absolute paths and the folder to start from, so a process
/// restarts by hand from anywhere.
/// A design the team cannot have (a disturbance that empties the tightened sets) is
/// refused by the launcher before anything starts, naming the file, and the run folder
/// it would have made is not left behind.
#[test]
fn an_infeasible_design_is_refused_before_the_run_leaving_no_folder() {
    let dir = temp_dir("bad-design");
    let text = std::fs::read_to_string(scenario("two-mass.toml")).unwrap();
    let bad = text.replacen("bound = [0.0, 0.2]", "bound = [0.0, 5.0]", 1);
    assert_ne!(bad, text);
    let file = dir.join("too-much-disturbance.toml");
    std::fs::write(&file, bad).unwrap();
    let out = dir.join("run");
    let o = dmpc(&[
        "run",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("too-much-disturbance.toml"), "{err}");
    assert!(!out.exists(), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_live_runs_folder_is_its_own() {
    let dir = temp_dir("out-lock");
    let file = scenario("two-mass.toml");
    let out = dir.join("run");
    let first = spawn_dmpc(&[
        "run",
        file.to_str().unwrap(),
        "--steps",
        "40",
        "--pace-ms",
        "25",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    pid_of(&out, "plant");
    let second = dmpc(&[
        "run",
        file.to_str().unwrap(),
        "--steps",
        "5",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!second.status.success());
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(
        err.contains("another dmpc run") && err.contains("--out"),
        "{err}"
    );
    let s = summary_of(first);
    assert_eq!(s["status"], "ok", "{s}");
    assert_eq!(s["steps"], 40);
    for c in commands(&out) {
        assert!(Path::new(&c.program).is_absolute(), "{}", c.program);
        assert!(Path::new(&c.cwd).is_absolute(), "{}", c.cwd);
        for flag in ["--scenario", "--out"] {
            let v = c.arg(flag).expect(flag);
            assert!(Path::new(v).is_absolute(), "{flag} {v}");
        }
    }
    // the lock is the launcher's: once it has ended the folder is free again
    let again = dmpc(&[
        "run",
        file.to_str().unwrap(),
        "--steps",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The realtime clock: wall-clock steps, commands applied when they arrive (the plant
/// integrates the continuous model piecewise) and their latency logged.
#[test]
fn realtime_clock_applies_commands_on_arrival_and_logs_latency() {
    let file = scenario("n-mass.toml");
    let dir = temp_dir("realtime");
    let start = Instant::now();
    let s = run_json(&[
        "run",
        file.to_str().unwrap(),
        "--clock",
        "realtime",
        "--vehicles",
        "2",
        "--steps",
        "12",
        "--deadline-ms",
        "40",
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    // 12 steps of the default 100 ms period
    assert!(start.elapsed() >= Duration::from_millis(1100));
    assert_eq!(s["status"], "ok", "{s}");
    assert_eq!(s["steps"], 12, "{s}");
    assert_eq!(s["clock"], "realtime", "{s}");
    let lat = &s["command_latency_us"];
    assert!(lat["count"].as_u64().unwrap() >= 22, "{s}");
    assert!(
        lat["median"].as_f64().unwrap() > 0.0 && lat["max"].as_f64().unwrap() < 100_000.0,
        "{s}"
    );
    // late application differs from the lockstep trajectory, but only slightly
    let (rt, _) = plant_trajectory(&dir);
    let reference = in_process(&file, Some(2), 12);
    let dev = rt
        .iter()
        .zip(&reference.states)
        .flat_map(|(a, b)| {
            a.iter()
                .flatten()
                .zip(b.iter().flatten())
                .map(|(x, y)| (x - y).abs())
        })
        .fold(0.0, f64::max);
    // First-order bound on the deviation the latencies explain: a command δ late leaves
    // an input error ≤ 2·u_max (u_max = 1) on for δ, a velocity error ≤ 2δ that the next
    // plan corrects within one model step (dt = 1 = 100 ms), so a position error ≤ 2δ;
    // summed over the commands (≤ count · max latency). The loaded machine's latencies
    // set the bound, not a fixed number: under load the deviation grows with them.
    let max_latency_steps = lat["max"].as_f64().unwrap() / 100_000.0;
    let bound = 2.0 * lat["count"].as_f64().unwrap() * max_latency_steps;
    assert!(
        dev > 0.0 && dev <= bound,
        "deviation from lockstep {dev}, latencies explain ≤ {bound}: {s}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A copy of a shipped scenario with textual edits, in `dir`.
fn scenario_variant(name: &str, dir: &Path, edits: &[(&str, &str)]) -> std::path::PathBuf {
    let mut text = std::fs::read_to_string(scenario(name)).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "{from:?} not in {name}");
        text = text.replacen(from, to, 1);
    }
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Algorithm 4.2 in process, for a `[run.timing]` scenario.
fn delayed_in_process(file: &Path, steps: usize) -> mpc::dmpc::delays::DelayedTeamRun {
    let team = dmpc_scenario::load_team_run(
        file,
        &dmpc_scenario::RunOverrides {
            steps: Some(steps),
            ..Default::default()
        },
    )
    .unwrap();
    let dmpc_scenario::LoadedTeam::Masses(t) = team else {
        panic!("a team of masses")
    };
    let timed = t.timed.as_ref().expect("a [run.timing] scenario");
    dmpc_runtime::closed_loop::simulate_delayed_team(
        &timed.team,
        timed.compensate,
        &t.x0,
        steps,
        t.scenario.sim.disturbance,
        t.run.seed,
    )
    .unwrap()
}

fn assert_same_trajectory(dir: &Path, reference: &mpc::dmpc::delays::DelayedTeamRun, what: &str) {
    let (states, controls) = plant_trajectory(dir);
    assert_eq!(states.len(), reference.states.len(), "{what}: steps");
    for k in 0..states.len() {
        let rs: Vec<Vec<f64>> = reference.states[k]
            .iter()
            .map(|x| x.as_slice().to_vec())
            .collect();
        let rc: Vec<Vec<f64>> = reference.controls[k]
            .iter()
            .map(|u| u.as_slice().to_vec())
            .collect();
        assert_eq!(states[k], rs, "{what}: true states at step {k}");
        assert_eq!(controls[k], rc, "{what}: controls at step {k}");
    }
}

/// `[run.timing]` under the lockstep clock: each agent estimates its state by (4.14)
/// from the measurement at its own offset, the plant integrates each subsystem between
/// its own application instants and referees at the common instant: the same numbers,
/// bit for bit, as Algorithm 4.2 in one process.
#[test]
fn timed_lockstep_reproduces_algorithm_4_2_in_process() {
    let file = scenario("two-mass-delays.toml");
    let dir = temp_dir("timed-lockstep");
    let s = run_json(&[
        "run",
        file.to_str().unwrap(),
        "--clock",
        "lockstep",
        "--deadline-ms",
        "5000",
        "--steps",
        "40",
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(s["status"], "ok", "{s}");
    assert_eq!(s["true_violations"], 0, "{s}");
    assert_eq!(s["infeasible_subproblems"], 0, "{s}");
    assert_eq!(s["overruns"], 0, "{s}");
    let reference = delayed_in_process(&file, 40);
    assert!(reference.infeasible_at.is_none());
    assert_same_trajectory(&dir, &reference, "two-mass-delays lockstep");
    // the agents' prediction errors are those of the in-process planners
    let worst = reference.max_prediction_error();
    let logged = s["prediction_error"]["max"].as_f64().unwrap();
    assert!(
        (logged - worst).abs() <= 1e-12 * worst.max(1.0),
        "{logged} vs {worst}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `dmpc run … --json` that may fail: the summary from the run folder either way.
fn run_summary(args: &[&str], out: &Path) -> Value {
    let o = dmpc(args);
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap_or_else(|_| {
        panic!(
            "dmpc {args:?} wrote no summary: {}",
            String::from_utf8_lossy(&o.stderr)
        )
    });
    serde_json::from_str(&text).expect("summary JSON")
}

fn late_commands(s: &Value) -> u64 {
    s["overruns"].as_u64().unwrap() + s["commands_missed"].as_u64().unwrap()
}

/// The realtime clock with offsets (Section 4.8): the plant measures each subsystem at
/// kT + t_p and applies its command at kT + t̄_p. With every command on time (the
/// assumption of Algorithm 4.2) there is no true violation and no infeasible subproblem,
/// and the run is the in-process Algorithm 4.2 exactly: an on-time command acts at its
/// application instant whatever its wall-clock arrival. A late command is outside the
/// theory; a loaded machine may cause one, and then only the bookkeeping is checked.
#[test]
fn timed_realtime_two_and_six_masses_hold_the_true_constraints() {
    for (name, steps) in [
        ("two-mass-delays.toml", 25usize),
        ("six-mass-delays.toml", 15),
    ] {
        let file = scenario(name);
        let dir = temp_dir(&format!("timed-rt-{name}"));
        let steps_s = steps.to_string();
        let start = Instant::now();
        let s = run_summary(
            &[
                "run",
                file.to_str().unwrap(),
                "--clock",
                "realtime",
                "--steps",
                &steps_s,
                "--out",
                dir.to_str().unwrap(),
                "--json",
            ],
            &dir,
        );
        // the wall clock: steps − 1 periods of 100 ms after step 0
        assert!(
            start.elapsed() >= Duration::from_millis(100 * (steps as u64 - 1)),
            "{name}"
        );
        assert_eq!(s["steps"], steps, "{name}: {s}");
        let late = late_commands(&s);
        if late == 0 && s["stand_in_steps"] == 0 {
            assert_eq!(s["status"], "ok", "{name}: {s}");
            assert_eq!(s["true_violations"], 0, "{name}: {s}");
            assert_eq!(s["infeasible_subproblems"], 0, "{name}: {s}");
            assert_same_trajectory(&dir, &delayed_in_process(&file, steps), name);
        } else {
            eprintln!(
                "{name}: {late} late commands, {} stand-ins on this loaded machine: the guarantee's assumption failed; exact checks skipped",
                s["stand_in_steps"]
            );
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// The same realtime run planned on the raw delayed measurements with the undelayed
/// design (`compensate = false`): the agents' prediction errors are larger. (Intervals
/// with a late command are left out of the errors by the agents.)
#[test]
fn timed_realtime_ignoring_the_delay_shows_larger_prediction_errors() {
    let dir = temp_dir("timed-ignore");
    let mut worst = Vec::new();
    for compensate in ["true", "false"] {
        let file = scenario_variant(
            "two-mass-delays.toml",
            &dir,
            &[("compensate = true", &format!("compensate = {compensate}"))],
        );
        let out = dir.join(format!("run-{compensate}"));
        let s = run_summary(
            &[
                "run",
                file.to_str().unwrap(),
                "--steps",
                "30",
                "--out",
                out.to_str().unwrap(),
                "--json",
            ],
            &out,
        );
        assert!(
            s["prediction_error"]["count"].as_u64().unwrap() >= 40,
            "{s}"
        );
        if compensate == "true" && late_commands(&s) == 0 {
            assert_eq!(s["true_violations"], 0, "{s}");
        }
        worst.push(s["prediction_error"]["max"].as_f64().unwrap());
    }
    assert!(
        worst[1] > 1.2 * worst[0],
        "prediction errors: compensated {}, delay ignored {}",
        worst[0],
        worst[1]
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// An allowance shorter than any solve: commands arrive after their application
/// instant. The plant logs each as an overrun whose lateness is its arrival minus
/// kT + t̄_p, and applies it from its arrival; the coordinator, whose deadline is the
/// allowance, stands in.
#[test]
fn timed_realtime_overruns_are_logged_against_the_allowance() {
    let dir = temp_dir("timed-overrun");
    let file = scenario_variant(
        "two-mass-delays.toml",
        &dir,
        &[("allowance_ms = [30.0, 30.0]", "allowance_ms = [0.01, 0.01]")],
    );
    let out = dir.join("run");
    let s = run_summary(
        &[
            "run",
            file.to_str().unwrap(),
            "--steps",
            "10",
            "--out",
            out.to_str().unwrap(),
            "--json",
        ],
        &out,
    );
    assert!(s["overruns"].as_u64().unwrap() >= 10, "{s}");
    assert!(s["stand_in_steps"].as_u64().unwrap() >= 10, "{s}");
    let steps = refereed(&out);
    let mut checked = 0;
    for e in events(&out, "plant") {
        let Event::Overrun {
            step: k,
            subsystem: q,
            late_ms: late,
            allowance_ms: allowance,
        } = e
        else {
            continue;
        };
        assert!((allowance - 0.01).abs() < 1e-9, "{allowance}");
        let step = steps.iter().find(|s| s.step == k).expect("step logged");
        // measurement → command arrival = allowance + lateness
        let lat = step.latency_us[q];
        assert!(
            (lat / 1e3 - allowance - late).abs() < 1e-3,
            "late {late} ms vs latency {lat} µs"
        );
        checked += 1;
    }
    assert!(checked >= 10);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs `uav-team-large.toml` with `vehicles` UAVs as processes (60 ms deadline per
/// agent, so a step of 15 fits T = 1 s) and checks what the thesis claims for its
/// teams: every UAV reaches its goal, no infeasible subproblem, no separation or limit
/// violation at any checked instant. Late agents keep their candidate or get a checked
/// stand-in; neither may break these.
fn large_uav_team_arrives_safely(vehicles: usize) {
    let file = scenario("uav-team-large.toml");
    let dir = temp_dir(&format!("uav-large-{vehicles}"));
    let s = run_json(&[
        "run",
        file.to_str().unwrap(),
        "--vehicles",
        &vehicles.to_string(),
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(s["status"], "ok", "{s}");
    assert_eq!(s["infeasible_subproblems"], 0, "{s}");
    let u = &s["team"];
    assert_eq!(u["uavs"], vehicles, "{s}");
    assert_eq!(u["reached_goal"], vehicles, "{s}");
    assert_eq!(u["separation_violations"], 0, "{s}");
    assert_eq!(u["limit_violations"], 0, "{s}");
    assert!(
        u["min_continuous_separation"].as_f64().unwrap() >= 0.5,
        "{s}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Beyond the thesis (it stops at seven): ten UAVs, one process each.
#[test]
fn ten_uavs_as_processes_all_arrive_without_violations() {
    large_uav_team_arrives_safely(10);
}

/// Fifteen UAVs, one process each (about a minute: the initial solution takes ~45 s).
#[test]
#[ignore = "heavy: make test-heavy"]
fn fifteen_uavs_as_processes_all_arrive_without_violations() {
    large_uav_team_arrives_safely(15);
}

#[test]
fn uav_runs_refuse_what_they_cannot_do() {
    let dir = temp_dir("uav-bad");
    let bad = scenario_variant(
        "uav-team.toml",
        &dir,
        &[(
            "[sim]",
            "[run.timing]\nmeasure_ms = [0.0]\nallowance_ms = [1.0]\n\n[sim]",
        )],
    );
    let out = dmpc(&["run", bad.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("run.timing") && err.contains("UAV"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Message sizes follow from the scenario: horizons beyond the old compile-time limit of
/// 32 run, for masses and for UAVs, and the lockstep run still equals the in-process one.
#[test]
fn message_sizes_follow_the_scenario() {
    let dir = temp_dir("sizes");
    for (name, edit, vehicles) in [
        ("n-mass.toml", ("horizon = 10", "horizon = 40"), "3"),
        ("uav-team.toml", ("horizon = 22", "horizon = 40"), "2"),
    ] {
        let file = scenario_variant(name, &dir, &[edit]);
        let out = dir.join(format!("run-{name}"));
        let s = run_json(&[
            "run",
            file.to_str().unwrap(),
            "--vehicles",
            vehicles,
            "--steps",
            "12",
            "--deadline-ms",
            "5000",
            "--out",
            out.to_str().unwrap(),
            "--json",
        ]);
        assert_eq!(s["status"], "ok", "{name}: {s}");
        assert_eq!(s["infeasible_subproblems"], 0, "{name}: {s}");
        let reference = in_process(&file, Some(vehicles.parse().unwrap()), 12);
        assert_eq!(s["state_digest"], reference.digest.as_str(), "{name}: {s}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 16 (flight recorder): `dmpc replay` finds a plan that differs from what the
/// agent would solve (here one number of one recorded plan changed), says at which
/// step and by how much, and exits non-zero; a recording cut in the middle of a frame
/// (a process killed while writing) still replays its complete frames; bad requests
/// are errors that say why.
#[test]
fn replay_finds_a_changed_plan_and_reads_a_cut_recording() {
    use dmpc_runtime::recorder::{self, Record};
    let dir = temp_dir("replay");
    let file = scenario("two-mass.toml");
    let s = run_json(&[
        "run",
        file.to_str().unwrap(),
        "--steps",
        "12",
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(s["status"], "ok", "{s}");
    let ok = dmpc(&["replay", dir.to_str().unwrap(), "--all"]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(String::from_utf8_lossy(&ok.stdout).contains("22 identical bit for bit, 0 different"));
    // change one input of agent 1's step-5 plan in its recording
    let path = recorder::path(&dir, "agent-1");
    let mut records = recorder::read(&path).unwrap();
    let mut changed = false;
    for r in &mut records {
        if let Record::Turn(t) = r {
            if t.step == 5 {
                let last = t.sent.payload.len() - 1;
                t.sent.payload[last] += 1e-3;
                changed = true;
            }
        }
    }
    assert!(changed);
    recorder::write(&path, &records).unwrap();
    let out = dmpc(&["replay", dir.to_str().unwrap(), "--agent", "1", "--json"]);
    assert!(!out.status.success());
    let r: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["different"], 1, "{r}");
    let bad: Vec<&Value> = r["agents"][0]["steps"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|x| x["identical"] == false)
        .collect();
    assert_eq!(bad.len(), 1);
    assert_eq!(bad[0]["step"], 5);
    assert!(
        (bad[0]["max_abs_diff"].as_f64().unwrap() - 1e-3).abs() < 1e-9,
        "{r}"
    );
    // cut in the middle of the last frame: the frames before it replay
    let bytes = std::fs::read(recorder::path(&dir, "agent-0")).unwrap();
    std::fs::write(recorder::path(&dir, "agent-0"), &bytes[..bytes.len() - 7]).unwrap();
    let out = dmpc(&["replay", dir.to_str().unwrap(), "--agent", "0", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["replayed"], 10, "{r}");
    // bad requests
    for (args, expected) in [
        (vec!["--agent", "7"], "agent-7.rec"),
        (vec!["--agent", "0", "--step", "99"], "no turn at step 99"),
        (vec![], "--agent P"),
    ] {
        let mut a = vec!["replay", dir.to_str().unwrap()];
        a.extend(args);
        let out = dmpc(&a);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(expected), "{a:?}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 16 (4) on the realtime clock, with `[run.timing]` (Algorithm 4.2): SIGKILL the
/// coordinator mid-run; the plant keeps its wall-clock period and sees the pid gone,
/// the agents fly their continuations on their measurements, a restarted coordinator
/// resumes: every step run, no command missed, no violation.
#[test]
fn a_realtime_team_flies_through_a_killed_coordinator() {
    let dir = temp_dir("realtime-coordinator");
    let file = scenario("six-mass-delays.toml");
    let launcher = spawn_dmpc(&[
        "run",
        file.to_str().unwrap(),
        "--clock",
        "realtime",
        "--steps",
        "60",
        "--restart",
        "coordinator",
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    let coordinator = pid_of(&dir, "coordinator");
    wait_until("step 15", Duration::from_secs(60), || {
        refereed(&dir).last().is_some_and(|r| r.step >= 15)
    });
    // SAFETY: a signal to a process of this test's run.
    assert_eq!(unsafe { libc::kill(coordinator, libc::SIGKILL) }, 0);
    let s = summary_of(launcher);
    assert_eq!(s["steps"], 60, "{s}");
    assert_eq!(s["true_violations"], 0, "{s}");
    assert_eq!(s["infeasible_subproblems"], 0, "{s}");
    assert_eq!(s["commands_missed"], 0, "{s}");
    let c = &s["coordinator"];
    assert_eq!(c["lost"].as_array().unwrap().len(), 1, "{s}");
    assert_eq!(c["resumed"].as_array().unwrap().len(), 1, "{s}");
    assert!(c["uncoordinated_steps"].as_u64().unwrap() >= 1, "{s}");
    let _ = std::fs::remove_dir_all(&dir);
}
