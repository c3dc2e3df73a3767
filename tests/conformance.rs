//! One conformance suite for every team kind the runtime runs: the same properties,
//! checked the same way, for QP teams of masses (Section 4.5, with planning-order
//! changes), the same with delays (Algorithm 4.2, lockstep), UAV teams with MILP
//! subproblems (Sections 4.6–4.7, with a goal change) and UAV teams with delays
//! (Algorithm 4.2 for MILP subproblems). Each property is one test that
//! runs over the kinds, so a new kind is one more entry in [`kinds`].
//!
//! - lockstep as processes equals Algorithm 4.1 in one process, bit for bit (the
//!   `state_digest` of every true state and command, and the trajectories);
//! - SIGKILL an agent: the coordinator stands in with its checked candidate, no
//!   subproblem is infeasible, the referee sees no violation; restart it from
//!   `commands.json`: it rejoins and plans again itself;
//! - agents that always miss the deadline: every step runs on stand-ins, still feasible;
//! - two runs at once in their own namespaces: equal to each other and to in process;
//! - a process paused (SIGSTOP/SIGCONT) carries on, and the run is unchanged;
//! - SIGKILL the coordinator: the agents fly their candidate continuations to the end
//!   with no violation; with `--restart coordinator` a new one resumes from their
//!   standing plans and every agent plans again.

use dmpc_runtime::events::Event;
use dmpc_scenario::run_file::Clock;
use dmpc_scenario::{load_team_run, RunOverrides};
use dmpc_system_tests::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The agents' deadline in the runs compared bit for bit (the UAV agents' MILP gets 60 %
/// of it, in process too).
const GENEROUS_DEADLINE_MS: &str = "5000";
const GENEROUS_DEADLINE: f64 = 5000.0;

/// A team kind under test and the runs that exercise it.
struct Kind {
    name: &'static str,
    /// The scenario the lockstep comparison runs (with the kind's reorders or goal
    /// changes).
    file: PathBuf,
    steps: usize,
    /// The fault runs: their scenario, steps, pace, the agent killed, the steps after
    /// which it is killed and restarted.
    fault_file: PathBuf,
    fault_steps: usize,
    pace_ms: &'static str,
    victim: usize,
    kill_after: i64,
    restart_after: i64,
}

/// six-mass.toml with two planning-order changes (Remark 4.3).
fn six_mass_reorder() -> PathBuf {
    let dir = temp_dir("conformance-reorder");
    let file = dir.join("six-mass-reorder.toml");
    let mut text = std::fs::read_to_string(scenario("six-mass.toml")).unwrap();
    text.push_str(
        "\n[[run.reorder]]\nat = 8\norder = [5, 4, 3, 2, 1, 0]\n\
         \n[[run.reorder]]\nat = 16\norder = [2, 0, 4, 1, 5, 3]\n",
    );
    std::fs::write(&file, text).unwrap();
    file
}

/// Section 6.3's rovers on a crossing long enough for the fault schedules (they meet
/// mid-way and arrive at steps 9 and 11): rovers-2.toml with two explicit starts.
fn rover_crossing() -> PathBuf {
    let dir = temp_dir("conformance-rovers");
    let file = dir.join("rovers-crossing.toml");
    let text = std::fs::read_to_string(scenario("rovers-2.toml")).unwrap();
    let mut out = String::new();
    for line in text.lines() {
        let line = if line.starts_with("start_region") {
            "starts = [[6.0, 2.0, -0.07, -0.07], [0.0, 2.0, 0.07, -0.07]]"
        } else if line.starts_with("goals") {
            "goals = [[0.0, -2.0], [6.0, -2.0]]"
        } else if line.starts_with("start_gap") {
            continue;
        } else {
            line
        };
        out.push_str(line);
        out.push('\n');
    }
    assert!(out.contains("starts = [[6.0") && !out.contains("start_region"));
    std::fs::write(&file, out).unwrap();
    file
}

fn kinds() -> Vec<Kind> {
    vec![
        Kind {
            name: "masses",
            file: six_mass_reorder(),
            steps: 24,
            fault_file: scenario("six-mass.toml"),
            fault_steps: 60,
            pace_ms: "40",
            victim: 2,
            kill_after: 12,
            restart_after: 30,
        },
        Kind {
            name: "timed masses",
            file: scenario("six-mass-delays.toml"),
            steps: 30,
            fault_file: scenario("six-mass-delays.toml"),
            fault_steps: 60,
            pace_ms: "40",
            victim: 3,
            kill_after: 12,
            restart_after: 30,
        },
        Kind {
            name: "uav",
            file: scenario("uav-goal-change.toml"),
            steps: 50,
            fault_file: scenario("uav-goal-change.toml"),
            fault_steps: 50,
            pace_ms: "250",
            victim: 1,
            kill_after: 4,
            restart_after: 8,
        },
        Kind {
            name: "uav delays",
            file: scenario("uav-team-delays.toml"),
            steps: 50,
            fault_file: scenario("uav-team-delays.toml"),
            fault_steps: 50,
            pace_ms: "250",
            victim: 2,
            kill_after: 4,
            restart_after: 8,
        },
        Kind {
            name: "rovers",
            file: rover_crossing(),
            steps: 20,
            fault_file: rover_crossing(),
            fault_steps: 20,
            pace_ms: "250",
            victim: 1,
            kill_after: 3,
            restart_after: 6,
        },
    ]
}

/// Every kind of the scenario kind table (`dmpc_scenario::KIND_NAMES`) is run as
/// processes above: a kind added to the table without an entry here fails.
#[test]
fn every_kind_of_the_table_is_run_as_processes() {
    let covered: Vec<&str> = kinds()
        .iter()
        .map(|k| {
            dmpc_scenario::load_team_run(&k.file, &Default::default())
                .unwrap_or_else(|e| panic!("{}: {e}", k.name))
                .kind_name()
        })
        .collect();
    for name in dmpc_scenario::KIND_NAMES {
        assert!(
            covered.contains(name),
            "kind {name} is not run as processes: {covered:?}"
        );
    }
}

/// The in-process run of the same scenario and flags (lockstep): its trajectories and
/// digest.
fn in_process(
    kind: &Kind,
    file: &Path,
    steps: usize,
    deadline_ms: Option<f64>,
) -> dmpc_runtime::sim::AnyKindRun {
    let team = load_team_run(
        file,
        &RunOverrides {
            clock: Some(Clock::Lockstep),
            steps: Some(steps),
            deadline_ms,
            ..RunOverrides::default()
        },
    )
    .unwrap_or_else(|e| panic!("{}: {e}", kind.name));
    dmpc_runtime::in_process(&team).unwrap_or_else(|e| panic!("{}: {e}", kind.name))
}

fn run_args<'a>(kind: &'a Kind, file: &'a str, steps: &'a str, out: &'a str) -> Vec<&'a str> {
    let _ = kind;
    vec!["run", file, "--steps", steps, "--out", out, "--json"]
}

#[test]
fn lockstep_runs_equal_the_in_process_run_bit_for_bit() {
    for kind in kinds() {
        let dir = temp_dir(&format!("conf-repro-{}", kind.name.replace(' ', "-")));
        let steps = kind.steps.to_string();
        let file = kind.file.to_str().unwrap();
        let mut args = run_args(&kind, file, &steps, dir.to_str().unwrap());
        // a deadline no loaded machine misses: a stand-in would change the trajectory
        args.extend(["--clock", "lockstep", "--deadline-ms", GENEROUS_DEADLINE_MS]);
        let s = run_json(&args);
        assert_eq!(s["status"], "ok", "{}: {s}", kind.name);
        assert_eq!(s["infeasible_subproblems"], 0, "{}: {s}", kind.name);
        assert_eq!(s["true_violations"], 0, "{}: {s}", kind.name);
        assert_eq!(s["stand_in_steps"], 0, "{}: {s}", kind.name);
        let reference = in_process(&kind, &kind.file, kind.steps, Some(GENEROUS_DEADLINE));
        assert_eq!(reference.infeasible_at, None, "{}", kind.name);
        let (states, controls) = plant_trajectory(&dir);
        assert_eq!(states.len(), reference.states.len(), "{}: steps", kind.name);
        for k in 0..states.len() {
            assert_eq!(
                states[k], reference.states[k],
                "{}: states at step {k}",
                kind.name
            );
            assert_eq!(
                controls[k], reference.controls[k],
                "{}: controls at step {k}",
                kind.name
            );
        }
        assert_eq!(
            s["state_digest"],
            reference.digest.as_str(),
            "{}",
            kind.name
        );
        // the flight recordings: every agent's every subproblem rebuilt from them and
        // solved again gives the plan it published, bit for bit
        let r = replay_all(&dir);
        // (a MILP solve a time limit ended, in the run or in the replay, on a loaded
        // machine: wall time does not replay, as `dmpc replay` says)
        assert_eq!(r["different"], r["time_limited"], "{}: {r}", kind.name);
        let planned: u64 = s["solve_time_us"]["count"].as_u64().unwrap();
        assert_eq!(
            r["replayed"].as_u64().unwrap(),
            planned,
            "{}: {r}",
            kind.name
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// `dmpc replay DIR --all --json`: every recorded step of every agent solved again.
fn replay_all(dir: &Path) -> Value {
    let out = dmpc(&["replay", dir.to_str().unwrap(), "--all", "--json"]);
    let r: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "replay JSON ({e}): {}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    assert_eq!(
        out.status.success(),
        r["different"] == r["time_limited"],
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    r
}

/// The coordinator's hops of subsystem `p` that its agent planned itself, by step.
fn own_hops(dir: &Path, p: usize) -> Vec<i64> {
    events(dir, "coordinator")
        .iter()
        .filter_map(|e| match e {
            Event::Hop(h) if h.subsystem == p && !h.stand_in => Some(h.step as i64),
            _ => None,
        })
        .collect()
}

#[test]
fn a_killed_agent_runs_on_stand_ins_and_rejoins_after_a_restart() {
    for kind in kinds() {
        let dir = temp_dir(&format!("conf-kill-{}", kind.name.replace(' ', "-")));
        let steps = kind.fault_steps.to_string();
        let file = kind.fault_file.to_str().unwrap();
        let mut args = run_args(&kind, file, &steps, dir.to_str().unwrap());
        args.extend(["--pace-ms", kind.pace_ms, "--clock", "lockstep"]);
        args.push("--record-inputs");
        let launcher = spawn_dmpc(&args);
        let agent = format!("agent-{}", kind.victim);
        let victim = pid_of(&dir, &agent);
        wait_until("the kill step", Duration::from_secs(120), || {
            last_step(&dir) >= kind.kill_after
        });
        // SAFETY: sending a signal to a process of this test's run.
        assert_eq!(unsafe { libc::kill(victim, libc::SIGKILL) }, 0);
        let killed_at = last_step(&dir);
        wait_until("the restart step", Duration::from_secs(120), || {
            last_step(&dir) >= kind.restart_after
        });
        let restarted_at = last_step(&dir);
        let mut restarted = restart(&dir, &agent);
        let s = summary_of(launcher);
        let _ = restarted.wait();
        let name = kind.name;
        assert_eq!(s["infeasible_subproblems"], 0, "{name}: {s}");
        assert_eq!(s["true_violations"], 0, "{name}: {s}");
        assert_eq!(
            s["dead_agents"],
            serde_json::json!([kind.victim]),
            "{name}: {s}"
        );
        assert!(
            s["status"].as_str().unwrap().contains("died"),
            "{name}: {s}"
        );
        let stand_ins = s["stand_in_steps"].as_u64().unwrap() as i64;
        assert!(
            stand_ins >= kind.restart_after - kind.kill_after - 1,
            "{name}: {stand_ins} stand-ins: {s}"
        );
        if let Some(u) = s.get("team").filter(|u| !u.is_null()) {
            assert_eq!(u["separation_violations"], 0, "{name}: {s}");
            assert_eq!(u["reached_goal"], u["uavs"], "{name}: {s}");
        }
        // it rejoined: the restarted agent planned again itself
        assert_eq!(
            s["rejoined_agents"],
            serde_json::json!([kind.victim]),
            "{name}: {s}"
        );
        let after: Vec<i64> = own_hops(&dir, kind.victim)
            .into_iter()
            .filter(|&k| k > killed_at + 1)
            .collect();
        assert!(
            !after.is_empty(),
            "{name}: agent {} never planned again",
            kind.victim
        );
        assert!(after.iter().all(|&k| k > restarted_at), "{name}: {after:?}");
        // the machines are functions of their inputs: every process run again on the
        // inputs it recorded records the same frames (the killed agent's two lives too)
        let m = machine_replay(&dir);
        assert_eq!(m["different"], 0, "{name}: {m}");
        let victim = m["machines"]
            .as_array()
            .unwrap()
            .iter()
            .find(|x| x["process"] == agent.as_str())
            .unwrap_or_else(|| panic!("{name}: {agent} not replayed: {m}"));
        assert_eq!(victim["replay"]["lives"], 2, "{name}: {m}");
        // every process made its frames again (identical, or, a MILP solve's time limit
        // on a loaded machine aside, reported as such)
        for x in m["machines"].as_array().unwrap() {
            let r = &x["replay"];
            let compared = r["identical"].as_u64().unwrap()
                + r["time_limited"].as_array().map_or(0, |v| v.len() as u64);
            assert!(
                compared > 0,
                "{name}: {} made no frame again: {m}",
                x["process"]
            );
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// `dmpc replay DIR --machine all --json`: every process's machine run again on its
/// recorded inputs.
fn machine_replay(dir: &Path) -> Value {
    let out = dmpc(&[
        "replay",
        dir.to_str().unwrap(),
        "--machine",
        "all",
        "--json",
    ]);
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "machine replay JSON ({e}): {}",
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

/// The last step the plant refereed (it runs on when the coordinator does not).
fn plant_step(dir: &Path) -> i64 {
    refereed(dir).last().map_or(-1, |r| r.step as i64)
}

/// Issue 16 (4): the coordinator is not a single point of failure. SIGKILL it: the
/// plant notices (its pid), the agents fly their candidate continuations (Theorem 4.1:
/// together they stay feasible) and the plant referees to the end, 0 violations, the
/// summary saying when and for how many steps. With `--restart coordinator` the
/// launcher starts a new one, which resumes from the agents' standing plans (no
/// centralized solve) and every agent plans again.
#[test]
fn a_killed_coordinator_is_flown_around_and_resumed() {
    for kind in kinds() {
        for restart in [false, true] {
            let name = format!("{} (restart {restart})", kind.name);
            let dir = temp_dir(&format!(
                "conf-coord-{}-{restart}",
                kind.name.replace(' ', "-")
            ));
            let steps = kind.fault_steps.to_string();
            let file = kind.fault_file.to_str().unwrap();
            let mut args = run_args(&kind, file, &steps, dir.to_str().unwrap());
            args.extend(["--pace-ms", kind.pace_ms, "--clock", "lockstep"]);
            if restart {
                args.extend(["--restart", "coordinator"]);
            }
            let launcher = spawn_dmpc(&args);
            let coordinator = pid_of(&dir, "coordinator");
            wait_until("the kill step", Duration::from_secs(120), || {
                plant_step(&dir) >= kind.kill_after
            });
            // SAFETY: a signal to a process of this test's run.
            assert_eq!(unsafe { libc::kill(coordinator, libc::SIGKILL) }, 0);
            let s = summary_of(launcher);
            assert_eq!(s["infeasible_subproblems"], 0, "{name}: {s}");
            assert_eq!(s["true_violations"], 0, "{name}: {s}");
            let status = s["status"].as_str().unwrap();
            assert!(
                status.starts_with("ok, degraded") && status.contains("coordinator was lost"),
                "{name}: {s}"
            );
            let c = &s["coordinator"];
            let lost_at = c["lost"][0]["step"].as_i64().unwrap();
            assert!(lost_at > kind.kill_after, "{name}: {s}");
            assert!(
                c["lost"][0]["reason"].as_str().unwrap().contains("gone"),
                "{name}: {s}"
            );
            let uncoordinated = c["uncoordinated_steps"].as_u64().unwrap();
            assert!(uncoordinated >= 1, "{name}: {s}");
            assert!(
                c["continuations"].as_u64().unwrap() >= uncoordinated,
                "{name}: {s}"
            );
            if let Some(u) = s.get("team").filter(|u| !u.is_null()) {
                assert_eq!(u["separation_violations"], 0, "{name}: {s}");
                assert_eq!(u["limit_violations"], 0, "{name}: {s}");
                assert_eq!(u["reached_goal"], u["uavs"], "{name}: {s}");
            } else {
                assert_eq!(s["steps"], kind.fault_steps, "{name}: {s}");
            }
            // the recordings replay bit for bit, the continuations too (with the
            // scenario's deadline a solve may end at its time limit: not replayable)
            let r = replay_all(&dir);
            assert_eq!(r["different"], r["time_limited"], "{name}: {r}");
            let replayed_continuations = r["agents"]
                .as_array()
                .unwrap()
                .iter()
                .flat_map(|a| a["steps"].as_array().unwrap().iter())
                .filter(|x| x["what"] == "continuation")
                .count() as u64;
            assert!(
                replayed_continuations >= c["continuations"].as_u64().unwrap(),
                "{name}: {r}"
            );
            if !restart {
                assert!(c["resumed"].as_array().unwrap().is_empty(), "{name}: {s}");
                // flown to the end without a coordinator
                assert_eq!(
                    uncoordinated as i64,
                    s["steps"].as_i64().unwrap() - lost_at,
                    "{name}: {s}"
                );
            } else {
                assert_eq!(s["restarts"].as_array().unwrap().len(), 1, "{name}: {s}");
                let resumed = c["resumed"].as_array().unwrap();
                if resumed.is_empty() {
                    // a UAV mission may end before the new coordinator is up
                    assert!(!s["team"].is_null(), "{name}: never resumed: {s}");
                    continue;
                }
                let at = resumed[0]["step"].as_i64().unwrap();
                assert_eq!(uncoordinated as i64, at - lost_at, "{name}: {s}");
                // no new centralized solve: one initial solve in the whole log
                let initial = events(&dir, "coordinator")
                    .iter()
                    .filter(|e| matches!(e, Event::Initial { .. }))
                    .count();
                assert_eq!(initial, 1, "{name}");
                // the agents planned again themselves after the resume
                for p in 0..s["agents"].as_u64().unwrap() as usize {
                    let again = own_hops(&dir, p).into_iter().any(|k| k >= at);
                    let flying = s["team"].is_null()
                        || s["team"]["arrived_at"][p]
                            .as_i64()
                            .is_some_and(|a| a > at + 1);
                    assert!(
                        !flying || again,
                        "{name}: agent {p} never planned after step {at}: {s}"
                    );
                }
            }
            let _ = std::fs::remove_dir_all(&dir);
        }
    }
}

/// Issue 16 (1, 4): a coordinator paused past the coordinator timeout is flown around
/// like a dead one, and once it runs again it notices the plant went on without it and
/// resumes the run itself (no restart).
#[test]
fn a_coordinator_paused_past_the_timeout_resumes_the_run() {
    let dir = temp_dir("conf-coord-pause");
    let file = scenario("six-mass.toml");
    let launcher = spawn_dmpc(&[
        "run",
        file.to_str().unwrap(),
        "--steps",
        "120",
        "--pace-ms",
        "20",
        "--coordinator-timeout-ms",
        "400",
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    let coordinator = pid_of(&dir, "coordinator");
    wait_until("step 10", Duration::from_secs(60), || {
        plant_step(&dir) >= 10
    });
    // SAFETY: signals to a process of this test's run.
    assert_eq!(unsafe { libc::kill(coordinator, libc::SIGSTOP) }, 0);
    std::thread::sleep(Duration::from_millis(1200));
    assert_eq!(unsafe { libc::kill(coordinator, libc::SIGCONT) }, 0);
    let s = summary_of(launcher);
    assert_eq!(s["true_violations"], 0, "{s}");
    assert_eq!(s["infeasible_subproblems"], 0, "{s}");
    assert_eq!(s["steps"], 120, "{s}");
    let c = &s["coordinator"];
    assert!(
        c["lost"][0]["reason"]
            .as_str()
            .unwrap()
            .contains("no commit"),
        "{s}"
    );
    assert_eq!(c["resumed"][0]["pid"], coordinator, "{s}");
    assert!(s["restarts"].as_array().unwrap().is_empty(), "{s}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 16 (1): SIGSTOP for 0.3 s then SIGCONT — the coordinator, then an agent, then
/// the plant — and the run carries on as if nothing happened: an interrupted wait is
/// resumed, and with a deadline the pause fits in, no stand-in is needed, so the run
/// still equals the in-process one bit for bit.
#[test]
fn a_paused_process_carries_on() {
    for kind in kinds() {
        let name = kind.name;
        let dir = temp_dir(&format!("conf-pause-{}", name.replace(' ', "-")));
        let steps = kind.fault_steps.to_string();
        let file = kind.fault_file.to_str().unwrap();
        let mut args = run_args(&kind, file, &steps, dir.to_str().unwrap());
        args.extend(["--pace-ms", kind.pace_ms, "--clock", "lockstep"]);
        args.extend(["--deadline-ms", GENEROUS_DEADLINE_MS]);
        let launcher = spawn_dmpc(&args);
        let agent = format!("agent-{}", kind.victim);
        for (i, who) in ["coordinator", agent.as_str(), "plant"].iter().enumerate() {
            let pid = pid_of(&dir, who);
            let at = kind.kill_after + 2 * i as i64;
            wait_until(&format!("step {at}"), Duration::from_secs(120), || {
                last_step(&dir) >= at
            });
            // SAFETY: signals to a process of this test's run.
            assert_eq!(
                unsafe { libc::kill(pid, libc::SIGSTOP) },
                0,
                "{name}: {who}"
            );
            std::thread::sleep(Duration::from_millis(300));
            assert_eq!(
                unsafe { libc::kill(pid, libc::SIGCONT) },
                0,
                "{name}: {who}"
            );
        }
        let s = summary_of(launcher);
        assert_eq!(s["status"], "ok", "{name}: {s}");
        assert_eq!(s["true_violations"], 0, "{name}: {s}");
        assert_eq!(s["stand_in_steps"], 0, "{name}: {s}");
        let reference = in_process(
            &kind,
            &kind.fault_file,
            kind.fault_steps,
            Some(GENEROUS_DEADLINE),
        );
        assert_eq!(s["state_digest"], reference.digest.as_str(), "{name}: {s}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn agents_that_always_miss_the_deadline_run_every_step_on_stand_ins() {
    for kind in kinds() {
        let dir = temp_dir(&format!("conf-late-{}", kind.name.replace(' ', "-")));
        // no goal change here: a UAV whose goal moves has no candidate to stand in with
        let file = if kind.name == "uav" {
            scenario("uav-team.toml")
        } else {
            kind.fault_file.clone()
        };
        let steps = "25";
        let mut args = run_args(&kind, file.to_str().unwrap(), steps, dir.to_str().unwrap());
        args.extend(["--deadline-ms", "0.001", "--clock", "lockstep"]);
        let s = run_json(&args);
        let name = kind.name;
        assert_eq!(s["status"], "ok", "{name}: {s}");
        assert_eq!(s["infeasible_subproblems"], 0, "{name}: {s}");
        assert_eq!(s["true_violations"], 0, "{name}: {s}");
        assert_eq!(s["dead_agents"], serde_json::json!([]), "{name}: {s}");
        // every hop after step 0 is a stand-in, and each was a missed deadline
        let hops: Vec<(u64, bool)> = events(&dir, "coordinator")
            .iter()
            .filter_map(|e| match e {
                Event::Hop(h) => Some((h.step, h.stand_in)),
                _ => None,
            })
            .collect();
        assert!(!hops.is_empty(), "{name}");
        assert!(
            hops.iter().all(|&(_, st)| st),
            "{name}: an agent's late plan was used"
        );
        assert_eq!(
            s["deadline_misses"].as_u64().unwrap(),
            hops.len() as u64,
            "{name}: {s}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn two_concurrent_runs_equal_each_other_and_the_in_process_run() {
    for kind in kinds() {
        let dirs = [
            temp_dir(&format!("conf-conc-a-{}", kind.name.replace(' ', "-"))),
            temp_dir(&format!("conf-conc-b-{}", kind.name.replace(' ', "-"))),
        ];
        let steps = kind.steps.min(20).to_string();
        let file = kind.fault_file.to_str().unwrap().to_string();
        let children: Vec<_> = dirs
            .iter()
            .map(|d| {
                let mut args = run_args(&kind, &file, &steps, d.to_str().unwrap());
                args.extend([
                    "--pace-ms",
                    "5",
                    "--clock",
                    "lockstep",
                    "--deadline-ms",
                    GENEROUS_DEADLINE_MS,
                ]);
                spawn_dmpc(&args)
            })
            .collect();
        let summaries: Vec<Value> = children.into_iter().map(summary_of).collect();
        let reference = in_process(
            &kind,
            &kind.fault_file,
            kind.steps.min(20),
            Some(GENEROUS_DEADLINE),
        );
        for (s, d) in summaries.iter().zip(&dirs) {
            assert_eq!(s["status"], "ok", "{}: {s}", kind.name);
            assert_eq!(
                s["state_digest"],
                reference.digest.as_str(),
                "{}: {s}",
                kind.name
            );
            let _ = std::fs::remove_dir_all(d);
        }
    }
}

/// Section 6.3's rovers in the realtime clock, 20 times faster than wall time (6 s steps
/// in 300 ms): a placement of rovers-2.toml flies to the targets (the lockstep
/// properties are checked for rovers in `kinds()`).
#[test]
fn rovers_fly_in_realtime_twenty_times_faster_than_wall_time() {
    let dir = temp_dir("conf-rovers-rt");
    let file = scenario("rovers-2.toml");
    let s = run_json(&[
        "run",
        file.to_str().unwrap(),
        "--steps",
        "20",
        "--out",
        dir.to_str().unwrap(),
        "--json",
        "--clock",
        "realtime",
        "--time-scale",
        "20",
    ]);
    assert_eq!(s["status"], "ok", "{s}");
    assert_eq!(s["true_violations"], 0, "{s}");
    assert_eq!(s["team"]["separation_violations"], 0, "{s}");
    assert_eq!(s["team"]["reached_goal"], 2, "{s}");
    let _ = std::fs::remove_dir_all(&dir);
}
