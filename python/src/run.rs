//! `dmpc.run()`: the team as separate processes, through the same launcher as `dmpc run`
//! (`dmpc_launch::run`), in this process: no CLI in between.

use crate::analysis::to_dict;
use crate::errors::DmpcError;
use crate::scenario::ScenarioArg;
use dmpc_launch::{Ended, RunOptions};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Runs a team scenario as processes (plant, coordinator, one agent per subsystem, over
/// iceoryx2), as `dmpc run` does, and returns the run's `summary.json` as a dict, with
/// `run_dir` added.
///
/// `out` is the run folder (default: a new temporary folder). The keyword arguments
/// are `dmpc run`'s flags (`clock` is `"lockstep"` or `"realtime"`); `extra_args` are
/// further `dmpc run` flags as text (e.g. `["--restart", "agents"]`). `bin_dir` is the
/// folder of dmpc-plant, dmpc-coordinator and dmpc-agent (default: `$DMPC_BIN_DIR`,
/// else the interpreter's folder if it holds them, else the first folder on PATH that
/// does; `make bins` builds them in `target/release`). `timeout` (s, counted from the
/// call, the design included) stops the team and raises. Ctrl-C stops the team and
/// raises `KeyboardInterrupt` once the folder is written. A run that fails raises
/// `DmpcError` with the message `dmpc run` prints. Releases the GIL while it runs.
#[pyfunction]
#[pyo3(signature = (scenario, *, out=None, vehicles=None, steps=None, seed=None, clock=None,
    deadline_ms=None, time_scale=None, solver=None, extra_args=Vec::new(), bin_dir=None,
    timeout=None))]
#[allow(clippy::too_many_arguments)]
pub fn run<'py>(
    py: Python<'py>,
    scenario: ScenarioArg,
    out: Option<PathBuf>,
    vehicles: Option<usize>,
    steps: Option<usize>,
    seed: Option<u64>,
    clock: Option<String>,
    deadline_ms: Option<f64>,
    time_scale: Option<f64>,
    solver: Option<String>,
    extra_args: Vec<String>,
    bin_dir: Option<PathBuf>,
    timeout: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let path = match scenario {
        ScenarioArg::Loaded(s) if !s.path.is_file() => {
            return Err(DmpcError::new_err(format!(
                "{}: run() starts processes that read the scenario file; this scenario came from text (write it to a file first)",
                s.path.display()
            )))
        }
        ScenarioArg::Loaded(s) => s.path,
        ScenarioArg::Path(p) => p,
    };
    if let Some(t) = timeout.filter(|t| !(t.is_finite() && *t > 0.0)) {
        return Err(pyo3::exceptions::PyValueError::new_err(format!(
            "timeout must be a positive number of seconds, got {t}"
        )));
    }
    let out = match out {
        Some(o) => o,
        None => {
            let kwargs = pyo3::types::PyDict::new(py);
            kwargs.set_item("prefix", "dmpc-run-")?;
            PathBuf::from(
                py.import("tempfile")?
                    .call_method("mkdtemp", (), Some(&kwargs))?
                    .extract::<String>()?,
            )
        }
    };
    // the keyword arguments as `dmpc run`'s flags: one parser for both
    let mut args: Vec<String> = vec![path.display().to_string()];
    let mut flag = |name: &str, value: Option<String>| {
        if let Some(v) = value {
            args.push(format!("--{name}"));
            args.push(v);
        }
    };
    flag("out", Some(out.display().to_string()));
    flag("vehicles", vehicles.map(|v| v.to_string()));
    flag("steps", steps.map(|v| v.to_string()));
    flag("seed", seed.map(|v| v.to_string()));
    flag("clock", clock);
    flag("deadline-ms", deadline_ms.map(|v| v.to_string()));
    flag("time-scale", time_scale.map(|v| v.to_string()));
    flag("solver", solver);
    flag("bin-dir", bin_dir.map(|d| d.display().to_string()));
    args.extend(extra_args);
    let options = RunOptions::parse(&args).map_err(DmpcError::new_err)?;
    let interrupted: Mutex<Option<PyErr>> = Mutex::new(None);
    let deadline = timeout.map(|t| (t, Instant::now() + Duration::from_secs_f64(t)));
    let ended = py.detach(|| {
        let stop = || {
            if let Err(e) = Python::attach(|py| py.check_signals()) {
                *interrupted.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
                return Some("interrupted from Python".to_string());
            }
            match deadline {
                Some((t, at)) if Instant::now() > at => Some(format!("timed out after {t} s")),
                _ => None,
            }
        };
        dmpc_launch::run(&options, &stop)
    });
    if let Some(e) = interrupted.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e);
    }
    let ended = ended.map_err(DmpcError::new_err)?;
    ended.verdict().map_err(DmpcError::new_err)?;
    let dict = match &ended {
        Ended::Team { out, summary, .. } => {
            let d = to_dict(py, summary.as_ref())?;
            d.set_item("run_dir", out.display().to_string())?;
            d
        }
        Ended::HostPart {
            host, processes, ..
        } => {
            let d = PyDict::new(py);
            d.set_item("host", host)?;
            d.set_item("processes", processes)?;
            d
        }
    };
    Ok(dict)
}
