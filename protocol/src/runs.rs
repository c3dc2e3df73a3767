//! One iceoryx2 namespace per run, and cleanup of the resources of runs whose launcher
//! died (SIGKILL leaves shared memory and service files behind).
//!
//! A run `id` keeps its iceoryx2 files under `<tmp>/dmpc-iox2/<id>/` and its shared
//! memory under the prefix `dmpc_<id>_`, so two runs on one machine never see each
//! other's services. The launcher writes its pid to `owner.pid` in that folder; a run
//! whose owner is gone is stale.

use iceoryx2::prelude::*;
use std::path::PathBuf;

/// The folder and namespace of one run.
#[derive(Debug, Clone)]
pub struct RunDir {
    pub id: String,
    pub root: PathBuf,
}

fn base() -> PathBuf {
    std::env::temp_dir().join("dmpc-iox2")
}

fn prefix(id: &str) -> String {
    format!("dmpc_{id}_")
}

impl RunDir {
    pub fn new(id: &str) -> Result<Self, String> {
        if id.is_empty()
            || id.len() > 32
            || !id.chars().all(|c| c.is_ascii_alphanumeric() || c == '-')
        {
            return Err(format!(
                "run id `{id}` must be 1 to 32 characters of [A-Za-z0-9-]"
            ));
        }
        Ok(Self {
            id: id.to_string(),
            root: base().join(id),
        })
    }

    /// Creates the folder and records `pid` as the run's owner.
    pub fn claim(&self, pid: u32) -> std::io::Result<()> {
        std::fs::create_dir_all(&self.root)?;
        std::fs::write(self.root.join("owner.pid"), pid.to_string())
    }

    /// Removes the run's folder and shared memory.
    pub fn remove(&self) {
        let _ = std::fs::remove_dir_all(&self.root);
        remove_shm(&prefix(&self.id));
    }
}

/// See [`ipc_config`].
pub const CREATION_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(30);

/// The iceoryx2 configuration of run `run`: its own root folder and file prefix.
pub fn ipc_config(run: &RunDir) -> Result<Config, String> {
    let mut cfg = Config::default();
    let root = format!("{}/", run.root.display());
    let path =
        Path::new(root.as_bytes()).map_err(|e| format!("iceoryx2 root path {root}: {e:?}"))?;
    cfg.global.set_root_path(&path);
    let p = prefix(&run.id);
    cfg.global.prefix =
        FileName::new(p.as_bytes()).map_err(|e| format!("iceoryx2 prefix {p}: {e:?}"))?;
    // How long opening a service waits for another process that is creating it. The
    // default (1 s) is too short when a large team starts at once on few cores: with
    // 102 processes on 2 cores a creator was descheduled past it and the opener failed
    // with `HangsInCreation`. A creator that really died is still reported, later.
    cfg.global.creation_timeout = CREATION_TIMEOUT;
    Ok(cfg)
}

fn alive(pid: u32) -> bool {
    if pid == 0 || pid > i32::MAX as u32 {
        return false;
    }
    // SAFETY: signal 0 only checks that the process exists.
    if unsafe { libc::kill(pid as libc::pid_t, 0) } == 0 {
        return true;
    }
    std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

fn remove_shm(prefix: &str) {
    if let Ok(entries) = std::fs::read_dir("/dev/shm") {
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(prefix) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// Removes every run whose owner process is gone; returns their ids.
pub fn remove_stale_runs() -> Vec<String> {
    let mut removed = Vec::new();
    let Ok(entries) = std::fs::read_dir(base()) else {
        return removed;
    };
    for e in entries.flatten() {
        let id = e.file_name().to_string_lossy().to_string();
        let owner = std::fs::read_to_string(e.path().join("owner.pid"))
            .ok()
            .and_then(|s| s.trim().parse::<u32>().ok());
        let young = e
            .metadata()
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|age| age.as_secs() < 10);
        // a folder without an owner yet may be a run that is just starting
        if owner.map_or(young, alive) {
            continue;
        }
        if let Ok(run) = RunDir::new(&id) {
            run.remove();
            removed.push(id);
        }
    }
    removed
}

/// True when process `pid` exists.
pub fn process_alive(pid: u32) -> bool {
    alive(pid)
}
