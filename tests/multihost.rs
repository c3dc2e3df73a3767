//! Issue 17: a team split over hosts, each host its own iceoryx2 domain (own root and
//! prefix: nothing shared in memory), joined by `dmpc-link` over Zenoh.
//!
//! - six masses split 3 + 3 and the 5-UAV team split 2 + 3 over two linked domains on
//!   127.0.0.1 equal the single-host run bit for bit (`state_digest`);
//! - a killed link (SIGKILL of host B's `dmpc-link` at step 15 of 60, restarted by
//!   `--restart link`) and a paused one (SIGSTOP past Zenoh's lease): B's agents are
//!   stood in for, 0 violations, the run reports the lost link by host, and B's agents
//!   plan again;
//! - a host whose peer never comes fails within the startup timeout, naming the peer
//!   and its endpoint; bad hosts files are refused before anything starts;
//! - where the machine allows it (root, `ip netns add`), host B in its own network
//!   namespace joined by a veth pair, started by its own `dmpc host`.

use dmpc_runtime::events::Event;
use dmpc_system_tests::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU16, Ordering};
use std::time::Duration;

/// Ports for this test binary's hosts files: a block per process, one pair per file,
/// all below Linux's ephemeral range (32768–60999), where an outgoing connection's
/// source port could take a listener's.
fn ports() -> (u16, u16) {
    static NEXT: AtomicU16 = AtomicU16::new(0);
    let base = 21000 + (std::process::id() % 400) as u16 * 25;
    let i = NEXT.fetch_add(2, Ordering::Relaxed);
    (base + i, base + i + 1)
}

/// A hosts file: host A (plant, coordinator, agents `a`) at `ea`, host B (agents `b`) at
/// `eb`.
fn hosts_file(tag: &str, a: &str, b: &str, ea: &str, eb: &str) -> PathBuf {
    let dir = temp_dir(&format!("hosts-{tag}"));
    let file = dir.join("hosts.toml");
    std::fs::write(
        &file,
        format!(
            "team = \"{tag}\"\n\
             [[hosts]]\nname = \"A\"\nendpoint = \"tcp/{ea}\"\nprocesses = [\"plant\", \"coordinator\", \"{a}\"]\n\
             [[hosts]]\nname = \"B\"\nendpoint = \"tcp/{eb}\"\nprocesses = [\"{b}\"]\n"
        ),
    )
    .unwrap();
    file
}

fn loopback(tag: &str, a: &str, b: &str) -> PathBuf {
    let (pa, pb) = ports();
    hosts_file(
        tag,
        a,
        b,
        &format!("127.0.0.1:{pa}"),
        &format!("127.0.0.1:{pb}"),
    )
}

fn plant_step(dir: &Path) -> i64 {
    refereed(dir).last().map_or(-1, |r| r.step as i64)
}

/// The run ids (iceoryx2 domains) the launcher gave the processes of a run.
fn run_ids(dir: &Path) -> Vec<(String, String)> {
    commands(dir)
        .into_iter()
        .map(|c| {
            let id = c.arg("--run-id").expect("--run-id").to_string();
            (c.name, id)
        })
        .collect()
}

/// `dmpc host SCENARIO --hosts FILE --name NAME --out DIR` and `extra`.
fn host_args<'a>(
    scenario: &'a Path,
    hosts: &'a Path,
    name: &'a str,
    out: &'a Path,
    extra: &[&'a str],
) -> Vec<&'a str> {
    let mut v = vec![
        "host",
        scenario.to_str().unwrap(),
        "--hosts",
        hosts.to_str().unwrap(),
        "--name",
        name,
        "--out",
        out.to_str().unwrap(),
    ];
    v.extend(extra);
    v
}

#[test]
fn a_team_split_over_two_linked_domains_equals_the_single_host_run() {
    for (scenario_file, a, b, extra) in [
        ("six-mass.toml", "agent-0..2", "agent-3..5", vec![]),
        (
            "uav-team.toml",
            "agent-0..1",
            "agent-2..4",
            vec!["--deadline-ms", "5000"],
        ),
    ] {
        let file = scenario(scenario_file);
        let single = temp_dir(&format!("mh-single-{scenario_file}"));
        let split = temp_dir(&format!("mh-split-{scenario_file}"));
        let hosts = loopback(&format!("eq-{}", scenario_file.replace('.', "-")), a, b);
        let mut args = vec![
            "run",
            file.to_str().unwrap(),
            "--json",
            "--clock",
            "lockstep",
        ];
        args.extend(&extra);
        let mut one = args.clone();
        one.extend(["--out", single.to_str().unwrap()]);
        let s1 = run_json(&one);
        let mut two = args.clone();
        two.extend([
            "--out",
            split.to_str().unwrap(),
            "--hosts",
            hosts.to_str().unwrap(),
        ]);
        let s2 = run_json(&two);
        let name = scenario_file;
        assert!(s1["state_digest"].is_string(), "{name}: {s1}");
        assert_eq!(s1["state_digest"], s2["state_digest"], "{name}: {s1}\n{s2}");
        assert_eq!(s2["status"], "ok", "{name}: {s2}");
        assert_eq!(s2["true_violations"], 0, "{name}: {s2}");
        assert_eq!(s2["stand_in_steps"], 0, "{name}: {s2}");
        // two domains: host B's processes in another iceoryx2 namespace than A's
        let ids = run_ids(&split);
        let id_of = |n: &str| ids.iter().find(|(p, _)| p == n).unwrap().1.clone();
        let last_b = b.rsplit("..").next().unwrap();
        assert_ne!(
            id_of("coordinator"),
            id_of(&format!("agent-{last_b}")),
            "{ids:?}"
        );
        assert_eq!(id_of("coordinator"), id_of("plant"));
        // every B agent's hop crossed hosts and is reported from round trips
        let h = &s2["hosts"];
        let cross = &h["per_host"]["1"];
        assert_eq!(cross["cross_host"], true, "{name}: {h}");
        assert_eq!(h["per_host"]["0"]["cross_host"], false, "{name}: {h}");
        assert!(
            h["cross_host_hop_latency_us"]["count"].as_u64().unwrap() > 0,
            "{h}"
        );
        assert!(
            h["cross_host_hop_latency_us"]["median"].as_f64().unwrap() > 0.0,
            "{h}"
        );
        assert!(
            h["local_hop_latency_us"]["count"].as_u64().unwrap() > 0,
            "{h}"
        );
        assert_eq!(h["links"].as_array().unwrap().len(), 2, "{h}");
        assert!(s2["step_wall_time_us"]["median"].as_f64().unwrap() > 0.0);
        assert!(processes_matching(split.to_str().unwrap()).is_empty());
    }
}

/// Planned events of agent `p` after step `k`.
fn planned_after(dir: &Path, p: usize, k: u64) -> usize {
    events(dir, &format!("agent-{p}"))
        .iter()
        .filter(|e| matches!(e, Event::Planned(pl) if pl.step > k))
        .count()
}

#[test]
fn a_lost_link_is_stood_in_for_and_the_host_rejoins() {
    for (how, signal) in [("killed", libc::SIGKILL), ("paused", libc::SIGSTOP)] {
        let dir = temp_dir(&format!("mh-link-{how}"));
        let hosts = loopback(&format!("link-{how}"), "agent-0..2", "agent-3..5");
        let mut args = vec![
            "run",
            "deploy/scenarios/six-mass.toml",
            "--json",
            "--clock",
            "lockstep",
            "--steps",
            "60",
            // long enough that the run outlasts a 3.5 s pause by several seconds
            "--pace-ms",
            "100",
            "--out",
            dir.to_str().unwrap(),
            "--hosts",
            hosts.to_str().unwrap(),
        ];
        let file = scenario("six-mass.toml");
        args[1] = file.to_str().unwrap();
        if signal == libc::SIGKILL {
            args.extend(["--restart", "link"]);
        }
        let launcher = spawn_dmpc(&args);
        let link = pid_of(&dir, "link-B");
        wait_until("step 15", Duration::from_secs(120), || {
            plant_step(&dir) >= 15
        });
        // SAFETY: signals to a process of this test's run.
        assert_eq!(unsafe { libc::kill(link, signal) }, 0);
        if signal == libc::SIGSTOP {
            // past the 2 s lease: host A drops B
            std::thread::sleep(Duration::from_millis(3500));
            assert_eq!(unsafe { libc::kill(link, libc::SIGCONT) }, 0);
        }
        let s = summary_of(launcher);
        let name = how;
        assert_eq!(s["steps"], 60, "{name}: {s}");
        assert_eq!(s["true_violations"], 0, "{name}: {s}");
        assert_eq!(s["infeasible_subproblems"], 0, "{name}: {s}");
        let status = s["status"].as_str().unwrap();
        assert!(
            status.starts_with("ok, degraded")
                && status.contains("host link lost")
                && status.contains("B from A"),
            "{name}: {s}"
        );
        assert!(s["stand_in_steps"].as_u64().unwrap() > 0, "{name}: {s}");
        assert!(
            !s["hosts"]["link_back"].as_array().unwrap().is_empty() || signal == libc::SIGKILL,
            "{name}: {s}"
        );
        // B's agents plan again once the link is back
        let kill_step = 15;
        for p in 3..6 {
            assert!(
                planned_after(&dir, p, kill_step + 10) > 0,
                "{name}: agent-{p} never planned again: {s}"
            );
        }
        if signal == libc::SIGKILL {
            assert_eq!(s["restarts"].as_array().unwrap().len(), 1, "{name}: {s}");
        }
    }
}

#[test]
fn an_unreachable_host_is_named_within_the_startup_timeout() {
    let dir = temp_dir("mh-unreachable");
    let (pa, pb) = ports();
    let hosts = hosts_file(
        "unreachable",
        "agent-0..2",
        "agent-3..5",
        &format!("127.0.0.1:{pa}"),
        &format!("127.0.0.1:{pb}"),
    );
    let file = dir.join("six-mass-quick.toml");
    let text = std::fs::read_to_string(scenario("six-mass.toml")).unwrap();
    let text = if text.contains("[run]\n") {
        text.replace("[run]\n", "[run]\nstartup_timeout_s = 2\n")
    } else {
        format!("{text}\n[run]\nstartup_timeout_s = 2\n")
    };
    std::fs::write(&file, text).unwrap();
    let t0 = std::time::Instant::now();
    // host A alone: B is never started
    let out = dmpc(&host_args(&file, &hosts, "A", &dir.join("a"), &[]));
    let took = t0.elapsed();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains(&format!("host B at tcp/127.0.0.1:{pb}")) && err.contains("startup timeout"),
        "{err}"
    );
    assert!(took < Duration::from_secs(15), "{took:?}");
    assert!(processes_matching(dir.to_str().unwrap()).is_empty());
}

#[test]
fn bad_hosts_files_are_refused_before_anything_starts() {
    let file = scenario("six-mass.toml");
    for (tag, a, b, says) in [
        (
            "twice",
            "agent-0..3",
            "agent-3..5",
            "hosts[1].processes: `agent-3` is also on host `A`",
        ),
        (
            "none",
            "agent-0..2",
            "agent-3..4",
            "hosts: agent-5 on no host",
        ),
    ] {
        let hosts = loopback(&format!("bad-{tag}"), a, b);
        let dir = temp_dir(&format!("mh-bad-{tag}"));
        let out = dmpc(&[
            "run",
            file.to_str().unwrap(),
            "--hosts",
            hosts.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert!(
            err.contains(says) && err.contains("hosts.toml"),
            "{tag}: {err}"
        );
        assert!(!dir.join("pids.json").exists(), "{tag}: something started");
    }
    // a malformed endpoint
    let hosts = hosts_file(
        "bad-endpoint",
        "agent-0..2",
        "agent-3..5",
        "127.0.0.1:7000",
        "localhost:7001",
    );
    let out = dmpc(&[
        "run",
        file.to_str().unwrap(),
        "--hosts",
        hosts.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("hosts[1].endpoint") && err.contains("numeric IP"),
        "{err}"
    );
    // `dmpc host` with a name the file does not have
    let hosts = loopback("bad-name", "agent-0..2", "agent-3..5");
    let out = dmpc(&host_args(
        &file,
        &hosts,
        "C",
        &temp_dir("mh-bad-name"),
        &[],
    ));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no host `C`"), "{err}");
    // realtime with the plant and the coordinator apart
    let dir = temp_dir("mh-bad-realtime");
    let rt = dir.join("hosts.toml");
    let (pa, pb) = ports();
    std::fs::write(
        &rt,
        format!(
            "[[hosts]]\nname = \"A\"\nendpoint = \"tcp/127.0.0.1:{pa}\"\nprocesses = [\"plant\", \"agent-0..2\"]\n\
             [[hosts]]\nname = \"B\"\nendpoint = \"tcp/127.0.0.1:{pb}\"\nprocesses = [\"coordinator\", \"agent-3..5\"]\n"
        ),
    )
    .unwrap();
    let out = dmpc(&[
        "run",
        file.to_str().unwrap(),
        "--clock",
        "realtime",
        "--deadline-ms",
        "10",
        "--hosts",
        rt.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("same host"), "{err}");
}

/// Runs `cmd` (a shell line) and says whether it succeeded.
fn sh(cmd: &str) -> bool {
    std::process::Command::new("sh")
        .args(["-c", cmd])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

#[test]
fn a_host_in_its_own_network_namespace_over_veth() {
    // SAFETY: getuid has no preconditions.
    let root = unsafe { libc::getuid() } == 0;
    let ns = format!("dmpc-b-{}", std::process::id());
    if !root || !sh(&format!("ip netns add {ns}")) {
        eprintln!(
            "skipped: a network namespace needs root and `ip netns add` (root: {root}); the loopback tests cover the link"
        );
        return;
    }
    let n = (std::process::id() % 200 + 20) as u8;
    let (va, vb) = (format!("dva{n}"), format!("dvb{n}"));
    let (ipa, ipb) = (format!("10.231.{n}.1"), format!("10.231.{n}.2"));
    let setup = [
        format!("ip link add {va} type veth peer name {vb}"),
        format!("ip link set {vb} netns {ns}"),
        format!("ip addr add {ipa}/24 dev {va}"),
        format!("ip link set {va} up"),
        format!("ip netns exec {ns} ip addr add {ipb}/24 dev {vb}"),
        format!("ip netns exec {ns} ip link set {vb} up"),
        format!("ip netns exec {ns} ip link set lo up"),
    ];
    let cleanup = || {
        sh(&format!("ip link del {va}"));
        sh(&format!("ip netns del {ns}"));
    };
    for cmd in &setup {
        if !sh(cmd) {
            cleanup();
            eprintln!("skipped: `{cmd}` failed here");
            return;
        }
    }
    let (pa, pb) = ports();
    let hosts = hosts_file(
        "netns",
        "agent-0..2",
        "agent-3..5",
        &format!("{ipa}:{pa}"),
        &format!("{ipb}:{pb}"),
    );
    let file = scenario("six-mass.toml");
    let single = temp_dir("mh-netns-single");
    let s1 = run_json(&[
        "run",
        file.to_str().unwrap(),
        "--json",
        "--out",
        single.to_str().unwrap(),
    ]);
    let (dir_a, dir_b) = (temp_dir("mh-netns-a"), temp_dir("mh-netns-b"));
    // host B: its own `dmpc host`, inside the namespace
    let b = std::process::Command::new("ip")
        .args(["netns", "exec", &ns])
        .arg(bin_dir().join("dmpc"))
        .args(host_args(&file, &hosts, "B", &dir_b, &[]))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("dmpc host B starts");
    let a = dmpc(&host_args(&file, &hosts, "A", &dir_a, &["--json"]));
    let b = b.wait_with_output().unwrap();
    cleanup();
    assert!(a.status.success(), "{}", String::from_utf8_lossy(&a.stderr));
    assert!(b.status.success(), "{}", String::from_utf8_lossy(&b.stderr));
    let s2: Value = serde_json::from_slice(&a.stdout).unwrap();
    assert_eq!(s1["state_digest"], s2["state_digest"], "{s1}\n{s2}");
    assert_eq!(s2["true_violations"], 0);
    // B's agents ran in B's folder, A has none of their logs
    assert!(dir_b.join("agent-5.jsonl").is_file() && !dir_a.join("agent-5.jsonl").exists());
}
