//! UAV teams on the realtime clock (issue 15): each UAV measured and commanded at its
//! own offsets within the wall-clock step (Algorithm 4.2 for MILP subproblems), so that
//! its command never acts later than the design assumes. Its own test binary: cargo runs
//! test binaries one after another, so these wall-clock runs do not share the machine
//! with the other multi-process tests.

use dmpc_system_tests::*;

/// `uav-team.toml` has no `[run.timing]`: the realtime clock gives each UAV a
/// deadline-long slot (measured at its start, commanded at its end) and designs the team
/// for it; `uav-team-delays.toml` states its offsets and measurement noise. Both: every
/// UAV arrives, no true constraint is violated, no command is late or missed.
#[test]
fn realtime_uav_teams_arrive_keeping_every_true_constraint() {
    for (name, derived) in [("uav-team.toml", true), ("uav-team-delays.toml", false)] {
        let file = scenario(name);
        let dir = temp_dir(&format!("realtime-{name}"));
        let s = run_json(&[
            "run",
            file.to_str().unwrap(),
            "--clock",
            "realtime",
            "--out",
            dir.to_str().unwrap(),
            "--json",
        ]);
        assert_eq!(s["status"], "ok", "{name}: {s}");
        assert_eq!(s["clock"], "realtime", "{name}: {s}");
        assert_eq!(s["true_violations"], 0, "{name}: {s}");
        assert_eq!(s["infeasible_subproblems"], 0, "{name}: {s}");
        assert_eq!(s["overruns"], 0, "{name}: {s}");
        assert_eq!(s["commands_missed"], 0, "{name}: {s}");
        assert_eq!(s["timing"]["derived"], derived, "{name}: {s}");
        let u = &s["team"];
        assert_eq!(u["reached_goal"], u["uavs"], "{name}: {s}");
        assert_eq!(u["separation_violations"], 0, "{name}: {s}");
        assert_eq!(u["limit_violations"], 0, "{name}: {s}");
        assert_eq!(u["left_outside_goal"], 0, "{name}: {s}");
        // every command acted within its UAV's allowance
        let apply = s["timing"]["apply_ms"].as_array().unwrap();
        let measure = s["timing"]["measure_ms"].as_array().unwrap();
        let allowance = apply
            .iter()
            .zip(measure)
            .map(|(a, m)| a.as_f64().unwrap() - m.as_f64().unwrap())
            .fold(f64::INFINITY, f64::min);
        assert!(
            s["command_latency_us"]["max"].as_f64().unwrap() < allowance * 1e3,
            "{name}: {s}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
