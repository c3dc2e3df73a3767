//! The six-mass team's step time (the coordinator's `step_wall_time_us` median, steps
//! ≥ 1) on one host and split 3 + 3 over two linked domains on this machine, in one
//! run: each iteration is one `dmpc run` of 100 lockstep steps (the built binaries,
//! `make bins`). The goal: split ≤ single + 2 × (cross-host handoffs) × the
//! tunnel's one-way latency (`tunnel` bench); six masses split 3 + 3 have 6 cross-host
//! handoffs per step (a token to and a plan from each of B's agents).

use criterion::{criterion_group, criterion_main, Criterion};
use std::path::PathBuf;
use std::time::Duration;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The median step time of one run, as a duration.
fn step_time(hosts: Option<&str>, i: u64) -> Duration {
    let dmpc = repo().join("target/release/dmpc");
    assert!(dmpc.is_file(), "build the binaries first: make bins");
    let out = std::env::temp_dir().join(format!("dmpc-bench-step-{}-{i}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mut cmd = std::process::Command::new(&dmpc);
    cmd.current_dir(repo()).args([
        "run",
        "deploy/scenarios/six-mass.toml",
        "--steps",
        "100",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    if let Some(h) = hosts {
        cmd.args(["--hosts", h]);
    }
    let run = cmd.output().expect("dmpc runs");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let s: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let _ = std::fs::remove_dir_all(&out);
    Duration::from_secs_f64(s["step_wall_time_us"]["median"].as_f64().unwrap() / 1e6)
}

fn six_mass_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("six_mass_step");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(1));
    for (label, hosts) in [
        ("single_host", None),
        ("split_3_3", Some("deploy/hosts/loopback-2.toml")),
    ] {
        group.bench_function(label, |b| {
            b.iter_custom(|n| (0..n).map(|i| step_time(hosts, i)).sum())
        });
    }
    group.finish();
}

criterion_group!(benches, six_mass_step);
criterion_main!(benches);
