//! One iceoryx2 namespace per run, and cleanup of the resources of runs whose launcher
//! died (SIGKILL leaves shared memory and service files behind).
//!
//! A run `id` keeps its iceoryx2 files under `<tmp>/dmpc-iox2-<uid>/<id>/` and its shared
//! memory under the prefix `dmpc_<id>_`, so two runs on one machine never see each
//! other's services. The launcher writes its pid to `owner.pid` in that folder; a run
//! whose owner is gone is stale.

use iceoryx2::prelude::*;
use std::path::PathBuf;

/// The folder and namespace of one run.
#[derive(Debug, Clone)]
pub struct RunDir {
    /// The run id.
    pub id: String,
    /// The run's folder, `<tmp>/dmpc-iox2-<uid>/<id>/`.
    pub root: PathBuf,
}

/// The folder of all runs of this user (per user: it is owner-only).
fn base() -> PathBuf {
    // SAFETY: getuid has no preconditions and cannot fail.
    let uid = unsafe { libc::getuid() };
    std::env::temp_dir().join(format!("dmpc-iox2-{uid}"))
}

fn prefix(id: &str) -> String {
    format!("dmpc_{id}_")
}

impl RunDir {
    /// The run `id` (1 to 32 characters of `[A-Za-z0-9-]`, else an error); creates
    /// nothing.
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

    /// Creates the folder (owner-only, as is the folder of all runs) and records `pid`
    /// as the run's owner.
    pub fn claim(&self, pid: u32) -> std::io::Result<()> {
        use std::os::unix::fs::{DirBuilderExt, OpenOptionsExt, PermissionsExt};
        std::fs::DirBuilder::new()
            .recursive(true)
            .mode(0o700)
            .create(&self.root)?;
        // in case they existed with a wider mode
        for dir in [base(), self.root.clone()] {
            std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700))?;
        }
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .mode(0o600)
            .open(self.root.join("owner.pid"))?;
        std::io::Write::write_all(&mut f, pid.to_string().as_bytes())
    }

    /// Makes the run's iceoryx2 namespace owner-only before any process of the run
    /// starts. iceoryx2 0.10 creates the namespace's node-id counter (the shared memory
    /// `…node…global_mgmt`) readable and writable by every user (`enable_global_access`,
    /// hard-coded), and another user who writes into it breaks node creation
    /// (`UnableToGenerateUniqueNodeId`). So the launcher creates it here, with a
    /// throw-away node, and sets it to 0600 at once; the processes then open the existing
    /// segment. What is left: the microseconds between iceoryx2's chmod and ours, in
    /// which another user could open it (an upstream option for owner-only global
    /// management would close that).
    pub fn seal(&self) -> Result<(), String> {
        use std::os::unix::fs::PermissionsExt;
        let cfg = ipc_config(self)?;
        let node =
            crate::ports::node(&cfg, "launcher").map_err(|e| format!("run {}: {e}", self.id))?;
        let mut sealed = 0;
        for path in shm_files(&prefix(&self.id)) {
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600))
                .map_err(|e| format!("cannot make {} owner-only: {e}", path.display()))?;
            sealed += 1;
        }
        drop(node);
        if sealed == 0 {
            return Err(format!(
                "run {}: no iceoryx2 shared memory found under /dev/shm to make owner-only",
                self.id
            ));
        }
        Ok(())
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

/// The shared-memory files whose names start with `prefix`.
fn shm_files(prefix: &str) -> Vec<std::path::PathBuf> {
    let Ok(entries) = std::fs::read_dir("/dev/shm") else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(prefix))
        .map(|e| e.path())
        .collect()
}

fn remove_shm(prefix: &str) {
    for path in shm_files(prefix) {
        let _ = std::fs::remove_file(path);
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
