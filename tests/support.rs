//! Helpers for the runtime tests: where the built binaries are, running `dmpc run`, and
//! reading a run folder's logs.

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

/// The plant's per-step true states and applied controls.
pub fn plant_trajectory(dir: &Path) -> (Series, Series) {
    let steps: Vec<Value> = log(dir, "plant")
        .into_iter()
        .filter(|v| v["event"] == "step")
        .collect();
    let field = |v: &Value, k: &str| -> Vec<Vec<f64>> {
        serde_json::from_str(v[k].as_str().expect("logged as text")).expect("a JSON array")
    };
    (
        steps.iter().map(|v| field(v, "states")).collect(),
        steps.iter().map(|v| field(v, "controls")).collect(),
    )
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
