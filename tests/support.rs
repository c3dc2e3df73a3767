//! Helpers for the runtime tests: where the built binaries are, running `dmpc run`, and
//! reading a run folder's logs.

use dmpc_runtime::events::{Event, Refereed};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// `target/<profile>/`, where `cargo build --bins` puts dmpc and the process binaries
/// (the test executable lives in `target/<profile>/deps/`).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable");
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target dir")
        .to_path_buf();
    assert!(
        dir.join("dmpc").is_file() && dir.join("dmpc-agent").is_file(),
        "build the binaries first: cargo build --release --bins (make test does)"
    );
    dir
}

pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("repo")
        .to_path_buf()
}

pub fn scenario(name: &str) -> PathBuf {
    repo().join("deploy/scenarios").join(name)
}

/// A fresh empty folder under the system temp dir.
pub fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dmpc-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Runs `dmpc <args>`.
pub fn dmpc(args: &[&str]) -> Output {
    Command::new(bin_dir().join("dmpc"))
        .args(args)
        .output()
        .expect("dmpc runs")
}

pub fn log(dir: &Path, name: &str) -> Vec<Value> {
    std::fs::read_to_string(dir.join(format!("{name}.jsonl")))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// `[step][subsystem][component]`.
pub type Series = Vec<Vec<Vec<f64>>>;

/// A process's typed events.
pub fn events(dir: &Path, name: &str) -> Vec<Event> {
    dmpc_runtime::events::read(&dir.join(format!("{name}.jsonl")))
}

/// The plant's refereed steps.
pub fn refereed(dir: &Path) -> Vec<Refereed> {
    events(dir, "plant")
        .into_iter()
        .filter_map(|e| match e {
            Event::Refereed(r) => Some(r),
            _ => None,
        })
        .collect()
}

/// The plant's per-step true states and applied controls.
pub fn plant_trajectory(dir: &Path) -> (Series, Series) {
    refereed(dir)
        .into_iter()
        .map(|r| (r.states, r.controls))
        .unzip()
}

/// The last step the coordinator finished (−1 before the first).
pub fn last_step(dir: &Path) -> i64 {
    events(dir, "coordinator")
        .iter()
        .filter_map(|e| match e {
            Event::Step { step, .. } => Some(*step as i64),
            _ => None,
        })
        .max()
        .unwrap_or(-1)
}

/// Runs `dmpc <args>` (with `--json`) and returns the summary; panics on failure.
pub fn run_json(args: &[&str]) -> Value {
    let out = dmpc(args);
    assert!(
        out.status.success(),
        "dmpc {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("summary JSON")
}

/// Starts `dmpc <args>` with its output captured.
pub fn spawn_dmpc(args: &[&str]) -> std::process::Child {
    Command::new(bin_dir().join("dmpc"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("dmpc starts")
}

/// The summary of a spawned `dmpc run --json`.
pub fn summary_of(child: std::process::Child) -> Value {
    let out = child.wait_with_output().expect("dmpc ends");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("summary JSON")
}

pub fn wait_until(what: &str, timeout: std::time::Duration, mut f: impl FnMut() -> bool) {
    let end = std::time::Instant::now() + timeout;
    while !f() {
        assert!(
            std::time::Instant::now() < end,
            "timed out waiting for {what}"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

/// The pid of process `name` of a run (from its `pids.json`, waiting for it).
pub fn pid_of(dir: &Path, name: &str) -> i32 {
    wait_until("pids.json", std::time::Duration::from_secs(60), || {
        dir.join("pids.json").is_file()
    });
    let pids: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("pids.json")).unwrap()).unwrap();
    pids[name].as_u64().expect("pid") as i32
}

/// One process of a run as the launcher wrote it in `commands.json`.
pub struct Launched {
    pub name: String,
    pub program: String,
    pub cwd: String,
    pub args: Vec<String>,
}

impl Launched {
    /// The value after `flag` in its arguments.
    pub fn arg(&self, flag: &str) -> Option<&str> {
        let i = self.args.iter().position(|a| a == flag)?;
        self.args.get(i + 1).map(String::as_str)
    }
}

/// The processes of a run (`commands.json`).
pub fn commands(dir: &Path) -> Vec<Launched> {
    let commands: Vec<Value> =
        serde_json::from_str(&std::fs::read_to_string(dir.join("commands.json")).unwrap()).unwrap();
    commands
        .iter()
        .map(|c| Launched {
            name: c["name"].as_str().unwrap().to_string(),
            program: c["program"].as_str().unwrap().to_string(),
            cwd: c["cwd"].as_str().unwrap().to_string(),
            args: c["args"]
                .as_array()
                .unwrap()
                .iter()
                .map(|a| a.as_str().unwrap().to_string())
                .collect(),
        })
        .collect()
}

/// Restarts process `name` of a run with its original command line (`commands.json`).
pub fn restart(dir: &Path, name: &str) -> std::process::Child {
    let all = commands(dir);
    let cmd = all.iter().find(|c| c.name == name).expect(name);
    Command::new(&cmd.program)
        .args(&cmd.args)
        .spawn()
        .expect("restart")
}

/// Processes whose command line mentions `needle` (to check that none is left over).
pub fn processes_matching(needle: &str) -> Vec<u32> {
    let mut out = Vec::new();
    if let Ok(d) = std::fs::read_dir("/proc") {
        for e in d.flatten() {
            let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            if let Ok(cmd) = std::fs::read(e.path().join("cmdline")) {
                if String::from_utf8_lossy(&cmd).contains(needle) {
                    out.push(pid);
                }
            }
        }
    }
    out
}
