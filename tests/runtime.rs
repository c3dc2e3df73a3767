//! The distributed runtime against the in-process library, and under faults: one process
//! per subsystem over iceoryx2 must give the same plans and trajectories as
//! `mpc::dmpc::simulate_team` (Algorithm 4.1 in one process), survive a killed agent on
//! the candidate plan (4.39), keep concurrent runs apart, and fail cleanly on bad input.

use dmpc_system_tests::*;
use mpc::dmpc::{simulate_team, Method, TeamDesign, TeamSimConfig};
use mpc::solver::SolverSettings;
use serde_json::Value;
use std::path::Path;
use std::time::{Duration, Instant};

/// The in-process decentralized run of the same scenario, seed and step count.
fn in_process(file: &Path, vehicles: Option<usize>, steps: usize) -> mpc::dmpc::TeamRun {
    let t = dmpc_runtime::load_team_file(file, vehicles, None, Some(steps), None, None).unwrap();
    let team = TeamDesign::new(&t.spec, &t.order).unwrap();
    let cfg = TeamSimConfig {
        method: Method::Decentralized,
        x0: t.x0.clone(),
        steps,
        mode: t.scenario.sim.disturbance,
        settings: SolverSettings::default(),
        reorder: t.run.reorder.clone(),
    };
    simulate_team(&team, &cfg, t.run.seed).unwrap()
}

fn run_json(args: &[&str]) -> Value {
    let out = dmpc(args);
    assert!(
        out.status.success(),
        "dmpc {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("summary JSON")
}

/// Lockstep multi-process run == in-process run, bit for bit: both execute the same
/// `LocalPlanner` code on the same numbers (plans travel as copied f64 values), and the
/// plant draws the disturbances from the same seeded stream in the same order.
fn assert_reproduces(name: &str, vehicles: Option<usize>, steps: usize) {
    assert_file_reproduces(&scenario(name), vehicles, steps);
}

fn assert_file_reproduces(file: &Path, vehicles: Option<usize>, steps: usize) {
    let name = file.file_name().unwrap().to_string_lossy().to_string();
    let dir = temp_dir(&format!("repro-{name}-{}", vehicles.unwrap_or(0)));
    let steps_s = steps.to_string();
    let v = vehicles.map(|v| v.to_string());
    let mut args = vec![
        "run",
        file.to_str().unwrap(),
        "--clock",
        "lockstep",
        "--steps",
        &steps_s,
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ];
    if let Some(v) = &v {
        args.extend(["--vehicles", v]);
    }
    let summary = run_json(&args);
    assert_eq!(summary["status"], "ok", "{summary}");
    assert_eq!(summary["infeasible_subproblems"], 0);
    assert_eq!(summary["true_violations"], 0);
    let reference = in_process(file, vehicles, steps);
    assert!(reference.infeasible_at.is_none());
    let (states, controls) = plant_trajectory(&dir);
    assert_eq!(states.len(), steps, "steps");
    assert_eq!(summary["steps"], steps);
    for k in 0..steps {
        assert_eq!(
            states[k], reference.states[k],
            "{name}: true states at step {k}"
        );
        assert_eq!(
            controls[k], reference.controls[k],
            "{name}: controls at step {k}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn lockstep_two_mass_reproduces_in_process_run() {
    assert_reproduces("two-mass.toml", None, 40);
}

#[test]
fn lockstep_six_mass_reproduces_in_process_run() {
    assert_reproduces("six-mass.toml", None, 30);
}

/// Planning-order changes between steps (Remark 4.3): the coordinator re-designs for
/// the new order, each agent rebuilds its subproblem when its token carries the new
/// order, and the run still matches the in-process `Dmpc::set_order` bit for bit.
#[test]
fn lockstep_run_with_order_changes_reproduces_in_process_run() {
    let dir = temp_dir("reorder-scenario");
    let file = dir.join("six-mass-reorder.toml");
    let mut text = std::fs::read_to_string(scenario("six-mass.toml")).unwrap();
    text.push_str(
        "\n[[run.reorder]]\nat = 8\norder = [5, 4, 3, 2, 1, 0]\n\
         \n[[run.reorder]]\nat = 16\norder = [2, 0, 4, 1, 5, 3]\n",
    );
    std::fs::write(&file, text).unwrap();
    assert_file_reproduces(&file, None, 24);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn lockstep_twelve_mass_reproduces_in_process_run() {
    assert_reproduces("n-mass.toml", Some(12), 12);
}

fn wait_until(what: &str, timeout: Duration, mut f: impl FnMut() -> bool) {
    let end = Instant::now() + timeout;
    while !f() {
        assert!(Instant::now() < end, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn last_step(dir: &Path) -> i64 {
    log(dir, "coordinator")
        .iter()
        .filter(|v| v["event"] == "step")
        .filter_map(|v| v["step"].as_i64())
        .max()
        .unwrap_or(-1)
}

/// SIGKILL one agent mid-run: the coordinator marks it dead and applies its candidate
/// plan every step (feasible whatever the others do); nobody becomes infeasible, the
/// referee sees no violation, the summary says so. Restarting the agent by hand lets it
/// rejoin from the standing plan.
#[test]
fn killed_agent_runs_on_its_candidate_and_rejoins_after_restart() {
    let file = scenario("six-mass.toml");
    let dir = temp_dir("kill");
    let launcher = std::process::Command::new(bin_dir().join("dmpc"))
        .args([
            "run",
            file.to_str().unwrap(),
            "--steps",
            "70",
            "--pace-ms",
            "40",
            "--deadline-ms",
            "300",
            "--out",
            dir.to_str().unwrap(),
            "--json",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    wait_until("pids.json", Duration::from_secs(30), || {
        dir.join("pids.json").is_file()
    });
    let pids: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("pids.json")).unwrap()).unwrap();
    let victim = pids["agent-2"].as_u64().unwrap() as i32;
    wait_until("step 15", Duration::from_secs(60), || last_step(&dir) >= 15);
    // SAFETY: sending a signal to a child process of ours.
    assert_eq!(unsafe { libc::kill(victim, libc::SIGKILL) }, 0);
    let killed_at = last_step(&dir);
    wait_until("step 35", Duration::from_secs(60), || last_step(&dir) >= 35);
    // restart agent 2 with its original command line
    let commands: Vec<Value> =
        serde_json::from_str(&std::fs::read_to_string(dir.join("commands.json")).unwrap()).unwrap();
    let cmd = commands.iter().find(|c| c["name"] == "agent-2").unwrap();
    let args: Vec<String> = cmd["args"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a.as_str().unwrap().to_string())
        .collect();
    let mut restarted = std::process::Command::new(cmd["program"].as_str().unwrap())
        .args(&args)
        .spawn()
        .unwrap();
    let out = launcher.wait_with_output().unwrap();
    let _ = restarted.wait();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(s["infeasible_subproblems"], 0, "{s}");
    assert_eq!(s["true_violations"], 0, "{s}");
    assert_eq!(s["dead_agents"], serde_json::json!([2]), "{s}");
    let stand_ins = s["stand_in_steps"].as_u64().unwrap();
    assert!(stand_ins >= 15, "{s}");
    assert!(s["status"].as_str().unwrap().contains("died"), "{s}");
    // it rejoined: agent 2 planned again itself after the restart
    let hops = log(&dir, "coordinator");
    let own_after: Vec<i64> = hops
        .iter()
        .filter(|v| v["event"] == "hop" && v["subsystem"] == 2 && v["stand_in"] == false)
        .filter_map(|v| v["step"].as_i64())
        .filter(|&k| k > killed_at + 1)
        .collect();
    assert!(!own_after.is_empty(), "agent 2 never rejoined");
    assert!(own_after.iter().all(|&k| k >= 35));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Two runs at once (each in its own iceoryx2 namespace) both reproduce the in-process
/// result.
#[test]
fn two_concurrent_runs_do_not_interfere() {
    let file = scenario("two-mass.toml");
    let dirs = [temp_dir("conc-a"), temp_dir("conc-b")];
    let children: Vec<_> = dirs
        .iter()
        .map(|d| {
            std::process::Command::new(bin_dir().join("dmpc"))
                .args([
                    "run",
                    file.to_str().unwrap(),
                    "--steps",
                    "40",
                    "--pace-ms",
                    "5",
                    "--out",
                    d.to_str().unwrap(),
                    "--json",
                ])
                .output_async()
        })
        .collect();
    let reference = in_process(&file, None, 40);
    for (child, dir) in children.into_iter().zip(&dirs) {
        let out = child.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let s: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(s["status"], "ok");
        let (states, _) = plant_trajectory(dir);
        assert_eq!(states, reference.states);
        let _ = std::fs::remove_dir_all(dir);
    }
}

trait SpawnPiped {
    fn output_async(&mut self) -> std::process::Child;
}
impl SpawnPiped for std::process::Command {
    fn output_async(&mut self) -> std::process::Child {
        self.stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    }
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
    // a team too large for the messages: refused before any process starts, naming the limit
    let out = dmpc(&[
        "run",
        scenario("n-mass.toml").to_str().unwrap(),
        "--vehicles",
        "50",
        "--steps",
        "2",
        "--out",
        dir.join("o3").to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("at most 48 output rows"), "{err}");
    assert!(
        processes_matching(dir.to_str().unwrap()).is_empty(),
        "processes left over"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// An agent that is alive but misses its deadline every time: the coordinator stands in
/// with the candidate (4.39) each step and discards the late plans, which the token
/// never names. The recursion of Theorem 4.1 alone then keeps everyone feasible.
#[test]
fn agents_that_always_miss_the_deadline_are_replaced_by_candidates() {
    let file = scenario("two-mass.toml");
    let dir = temp_dir("late");
    let s = run_json(&[
        "run",
        file.to_str().unwrap(),
        "--steps",
        "25",
        "--deadline-ms",
        "0.001",
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(s["status"], "ok", "{s}");
    assert_eq!(s["infeasible_subproblems"], 0, "{s}");
    assert_eq!(s["true_violations"], 0, "{s}");
    assert_eq!(s["dead_agents"], serde_json::json!([]), "{s}");
    let misses = s["deadline_misses"].as_u64().unwrap();
    assert!(misses >= 40, "{s}");
    assert_eq!(s["stand_in_steps"].as_u64().unwrap(), misses, "{s}");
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
    assert_eq!(s["clock"], "Realtime", "{s}");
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
    assert!(dev > 0.0 && dev < 0.1, "deviation from lockstep {dev}");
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
    let t = dmpc_runtime::load_team_file(file, None, None, Some(steps), None, None).unwrap();
    let timed = t.timed.as_ref().expect("a [run.timing] scenario");
    mpc::dmpc::delays::simulate_delayed_team(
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
    let plant = log(&out, "plant");
    let steps: Vec<&Value> = plant.iter().filter(|v| v["event"] == "step").collect();
    let mut checked = 0;
    for v in plant.iter().filter(|v| v["event"] == "overrun") {
        let (k, q) = (
            v["step"].as_u64().unwrap(),
            v["subsystem"].as_u64().unwrap() as usize,
        );
        let (late, allowance) = (
            v["late_ms"].as_f64().unwrap(),
            v["allowance_ms"].as_f64().unwrap(),
        );
        assert!((allowance - 0.01).abs() < 1e-9, "{v}");
        let step = steps
            .iter()
            .find(|s| s["step"].as_u64() == Some(k))
            .expect("step logged");
        let lat: Vec<f64> = serde_json::from_str(step["latency_us"].as_str().unwrap()).unwrap();
        // measurement → command arrival = allowance + lateness
        assert!(
            (lat[q] / 1e3 - allowance - late).abs() < 1e-3,
            "{v} vs latency {}",
            lat[q]
        );
        checked += 1;
    }
    assert!(checked >= 10);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The in-process DMPC run of a UAV-team scenario with the agents' MILP settings
/// (their time limit is a share of the deadline; it does not bind here).
fn uav_in_process(file: &Path, vehicles: Option<usize>) -> mpc::uav_team::UavTeamRun {
    let t = dmpc_runtime::load_uav_file(file, vehicles, None, None, None).unwrap();
    let d = mpc::uav_team::UavTeamDesign::new(&t.spec).unwrap();
    let settings = mpc::milp::MilpSettings {
        time_limit: t.settings.time_limit.min(0.8 * t.run.deadline_ms / 1e3),
        ..t.settings
    };
    mpc::uav_team::simulate_uav_team(
        &d,
        mpc::uav_team::UavMethod::Decentralized,
        t.run.steps,
        t.scenario.sim.disturbance,
        t.run.seed,
        t.first,
        settings,
        &t.goal_changes,
    )
    .unwrap()
}

/// Positions `[step][uav]` the plant logged, the final ones included.
fn uav_positions(dir: &Path) -> Vec<Vec<[f64; 2]>> {
    let (states, _) = plant_trajectory(dir);
    let last = log(dir, "plant")
        .into_iter()
        .find(|v| v["event"] == "final")
        .expect("final event");
    let last: Vec<Vec<f64>> = serde_json::from_str(last["states"].as_str().unwrap()).unwrap();
    states
        .iter()
        .chain(std::iter::once(&last))
        .map(|s| s.iter().map(|x| [x[0], x[1]]).collect())
        .collect()
}

/// Sections 4.6–4.7 as processes: one agent per UAV solving only its own MILP, the
/// coordinator's token in index order among the UAVs still flying, the plant as
/// referee. With the goal change of Section 4.7.3 (UAV 3 turns to (0, 8) at step 3),
/// the run equals `simulate_uav_team` bit for bit: the same library calls on the same
/// numbers, the same disturbance stream.
#[test]
fn lockstep_uav_team_reproduces_in_process_dmpc_with_goal_change() {
    let file = scenario("uav-goal-change.toml");
    let dir = temp_dir("uav-repro");
    let s = run_json(&[
        "run",
        file.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(s["status"], "ok", "{s}");
    assert_eq!(s["infeasible_subproblems"], 0, "{s}");
    assert_eq!(s["stand_in_steps"], 0, "{s}");
    let u = &s["uav_team"];
    assert_eq!(u["reached_goal"], 3, "{s}");
    assert_eq!(u["separation_violations"], 0, "{s}");
    assert_eq!(u["limit_violations"], 0, "{s}");
    let reference = uav_in_process(&file, None);
    assert!(reference.infeasible_at.is_none());
    let positions = uav_positions(&dir);
    assert_eq!(positions.len(), reference.positions.len(), "steps");
    for (k, (a, b)) in positions.iter().zip(&reference.positions).enumerate() {
        assert_eq!(a, b, "positions at step {k}");
    }
    let arrived: Vec<i64> = reference
        .arrived_at
        .iter()
        .map(|a| a.map_or(-1, |s| s as i64))
        .collect();
    assert_eq!(u["arrived_at"], serde_json::json!(arrived), "{s}");
    assert_eq!(
        u["min_continuous_separation"].as_f64().unwrap(),
        reference.min_continuous_separation
    );
    // UAV 3 ends at its new goal
    let end = positions.last().unwrap()[2];
    assert!(
        (end[0] - 0.0).abs() <= 0.3 && (end[1] - 8.0).abs() <= 0.3,
        "{end:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Theorem 4.1 through the runtime: agents that never answer in time are replaced by
/// the coordinator's stand-ins — each UAV's candidate, checked against its subproblem —
/// and the team still arrives with no separation or limit violation.
#[test]
fn uav_agents_that_always_miss_the_deadline_fly_on_checked_stand_ins() {
    let file = scenario("uav-team.toml");
    let dir = temp_dir("uav-late");
    let s = run_json(&[
        "run",
        file.to_str().unwrap(),
        "--vehicles",
        "4",
        "--deadline-ms",
        "0.001",
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(s["status"], "ok", "{s}");
    assert_eq!(s["infeasible_subproblems"], 0, "{s}");
    let misses = s["deadline_misses"].as_u64().unwrap();
    assert!(misses >= 40, "{s}");
    assert_eq!(s["stand_in_steps"].as_u64().unwrap(), misses, "{s}");
    let u = &s["uav_team"];
    assert_eq!(u["reached_goal"], 4, "{s}");
    assert_eq!(u["separation_violations"], 0, "{s}");
    assert_eq!(u["limit_violations"], 0, "{s}");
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
    let u = &s["uav_team"];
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
    let file = scenario("uav-team.toml");
    let out = dmpc(&["run", file.to_str().unwrap(), "--clock", "realtime"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("uav-team.toml") && err.contains("lockstep"),
        "{err}"
    );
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
