//! Soak (issue 16): long runs with a random fault every 50 steps — an agent SIGKILLed
//! (the launcher restarts it: `--restart agents`), a process paused for 0.5 s
//! (SIGSTOP/SIGCONT), the coordinator SIGKILLed (restarted: `--restart coordinator`,
//! it resumes from the agents' standing plans). Checked: no true violation, no
//! infeasible subproblem, every step run, every process ended, nothing of the run left
//! in `/dev/shm` or in its iceoryx2 folder, flat memory (each process alive at step 100
//! and near the end within 10 % of its RSS at step 100), and the flight recordings
//! replay. Heavy: `make test-heavy` (`cargo test --release -- --ignored`).

use dmpc_system_tests::*;
use serde_json::Value;
use std::path::Path;
use std::time::Duration;

/// A small deterministic generator (xorshift64*), so a failing schedule can be rerun.
struct Dice(u64);

impl Dice {
    fn next(&mut self, n: u64) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 33) % n
    }
}

fn plant_step(dir: &Path) -> i64 {
    refereed(dir).last().map_or(-1, |r| r.step as i64)
}

fn pids(dir: &Path) -> serde_json::Map<String, Value> {
    let text = std::fs::read_to_string(dir.join("pids.json")).unwrap_or_default();
    serde_json::from_str::<Value>(&text)
        .ok()
        .and_then(|v| v.as_object().cloned())
        .unwrap_or_default()
}

/// Resident set size of a process, kB (`None` once it is gone).
fn rss_kb(pid: i64) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

fn rss_of_all(dir: &Path) -> Vec<(String, i64, u64)> {
    pids(dir)
        .iter()
        .filter_map(|(name, pid)| {
            let pid = pid.as_i64()?;
            Some((name.clone(), pid, rss_kb(pid)?))
        })
        .collect()
}

/// Runs `file` for `steps` lockstep steps (fewer if the mission ends) with a fault every
/// `every` steps; returns the summary and what was injected.
fn soak(tag: &str, file: &Path, steps: usize, every: i64, seed: u64) -> (Value, Vec<String>) {
    let dir = temp_dir(tag);
    let steps_s = steps.to_string();
    let launcher = spawn_dmpc(&[
        "run",
        file.to_str().unwrap(),
        "--steps",
        &steps_s,
        "--clock",
        "lockstep",
        "--pace-ms",
        "20",
        "--deadline-ms",
        "200",
        "--coordinator-timeout-ms",
        "1000",
        "--restart",
        "coordinator,agents",
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    pid_of(&dir, "plant");
    let commands: Vec<Value> = {
        wait_until("commands.json", Duration::from_secs(30), || {
            dir.join("commands.json").is_file()
        });
        serde_json::from_str(&std::fs::read_to_string(dir.join("commands.json")).unwrap()).unwrap()
    };
    let args = commands[0]["args"].as_array().unwrap();
    let at = args.iter().position(|a| a == "--run-id").unwrap();
    let run_id = args[at + 1].as_str().unwrap().to_string();
    let agents = commands.len() - 2;
    let mut dice = Dice(seed.max(1));
    let mut faults = Vec::new();
    let mut early: Vec<(String, i64, u64)> = Vec::new();
    let mut late: Vec<(String, i64, u64)> = Vec::new();
    let mut next = every;
    loop {
        let k = plant_step(&dir);
        if early.is_empty() && k >= 100 {
            early = rss_of_all(&dir);
        }
        if late.is_empty() && k >= steps as i64 - 10 {
            late = rss_of_all(&dir);
        }
        if k >= steps as i64 - 1 || launcher_done(&dir) {
            break;
        }
        if k >= next && next < steps as i64 - every {
            next += every;
            let p = pids(&dir);
            let (what, name) = match dice.next(3) {
                0 => ("SIGKILL", format!("agent-{}", dice.next(agents as u64))),
                1 => (
                    "SIGSTOP 0.5 s",
                    match dice.next(agents as u64 + 2) {
                        a if (a as usize) < agents => format!("agent-{a}"),
                        a if a as usize == agents => "coordinator".into(),
                        _ => "plant".into(),
                    },
                ),
                _ => ("SIGKILL", "coordinator".to_string()),
            };
            let Some(pid) = p.get(&name).and_then(Value::as_i64) else {
                continue;
            };
            // SAFETY: signals to a process of this test's run.
            unsafe {
                if what == "SIGKILL" {
                    libc::kill(pid as i32, libc::SIGKILL);
                } else {
                    libc::kill(pid as i32, libc::SIGSTOP);
                    std::thread::sleep(Duration::from_millis(500));
                    libc::kill(pid as i32, libc::SIGCONT);
                }
            }
            faults.push(format!("step {k}: {what} {name}"));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let s = summary_of(launcher);
    // every process ended, nothing of the run is left
    assert!(
        processes_matching(dir.to_str().unwrap()).is_empty(),
        "{tag}: processes left over"
    );
    let shm: Vec<_> = std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .filter(|e| e.file_name().to_string_lossy().contains(&run_id))
                .map(|e| e.file_name())
                .collect()
        })
        .unwrap_or_default();
    assert!(shm.is_empty(), "{tag}: left in /dev/shm: {shm:?}");
    // SAFETY: getuid has no preconditions.
    let uid = unsafe { libc::getuid() };
    let root = std::env::temp_dir()
        .join(format!("dmpc-iox2-{uid}"))
        .join(&run_id);
    assert!(!root.exists(), "{tag}: {} left", root.display());
    // flat memory: the processes alive at step 100 and near the end
    for (name, pid, before) in &early {
        if let Some((_, _, after)) = late.iter().find(|(n, q, _)| n == name && q == pid) {
            assert!(
                (*after as f64) <= 1.10 * *before as f64,
                "{tag}: {name} grew from {before} kB at step 100 to {after} kB; faults {faults:?}"
            );
        }
    }
    let replay = dmpc(&["replay", dir.to_str().unwrap(), "--all", "--json"]);
    let r: Value = serde_json::from_slice(&replay.stdout).unwrap_or_else(|e| {
        panic!(
            "{tag}: replay JSON ({e}): {}",
            String::from_utf8_lossy(&replay.stderr)
        )
    });
    assert!(r["replayed"].as_u64().unwrap() > 0, "{tag}: {r}");
    assert_eq!(r["different"], r["time_limited"], "{tag}: replay {r}");
    eprintln!(
        "{tag}: {} steps, faults {faults:?}\nRSS at step 100 {early:?}\nnear the end {late:?}\nstatus {}\nrestarts {}\nreplayed {} ({} time-limited differences)",
        s["steps"], s["status"], s["restarts"], r["replayed"], r["time_limited"]
    );
    let _ = std::fs::remove_dir_all(&dir);
    (s, faults)
}

/// True once the launcher wrote the summary.
fn launcher_done(dir: &Path) -> bool {
    dir.join("summary.json").is_file()
}

#[test]
#[ignore = "heavy: make test-heavy (about a minute)"]
fn six_masses_survive_a_thousand_steps_of_faults() {
    let (s, faults) = soak("soak-six-mass", &scenario("six-mass.toml"), 1000, 50, 16);
    assert!(faults.len() >= 15, "{faults:?}");
    assert_eq!(s["steps"], 1000, "{s}");
    assert_eq!(s["true_violations"], 0, "{s}; faults {faults:?}");
    assert_eq!(s["infeasible_subproblems"], 0, "{s}; faults {faults:?}");
    assert!(s["status"].as_str().unwrap().starts_with("ok"), "{s}");
    let kills = faults.iter().filter(|f| f.contains("SIGKILL")).count();
    assert_eq!(
        s["restarts"].as_array().unwrap().len(),
        kills,
        "{s}; {faults:?}"
    );
}

/// UAV missions end when every UAV has arrived (about 20 steps), so the UAV soak is ten
/// five-UAV missions with a random fault every 4 steps: each arrives with no violation
/// of the separation or the polygons, whatever was killed or paused.
#[test]
#[ignore = "heavy: make test-heavy (about two minutes)"]
fn five_uav_missions_arrive_through_faults() {
    let mut total = 0;
    for seed in 1..=10u64 {
        let tag = format!("soak-uav-{seed}");
        let (s, faults) = soak(&tag, &scenario("uav-team.toml"), 60, 4, seed);
        total += s["steps"].as_u64().unwrap();
        assert_eq!(s["true_violations"], 0, "{tag}: {s}; faults {faults:?}");
        assert_eq!(
            s["infeasible_subproblems"], 0,
            "{tag}: {s}; faults {faults:?}"
        );
        let u = &s["team"];
        assert_eq!(u["reached_goal"], 5, "{tag}: {s}; faults {faults:?}");
        assert_eq!(u["separation_violations"], 0, "{tag}: {s}");
        assert_eq!(u["limit_violations"], 0, "{tag}: {s}");
        assert!(
            s["status"].as_str().unwrap().starts_with("ok"),
            "{tag}: {s}"
        );
    }
    eprintln!("UAV soak: {total} steps over ten missions");
}
