//! What every report shares: the `dmpc sim` flags and their resolution against a
//! scenario's `[sim]`, the size check, the errors naming a file.
//! The reports (`report.rs` and each `*_report.rs`) use it; it uses none of them.

use crate::scenario::ScenarioError;
use mpc::sets::SampleMode;
use std::path::{Path, PathBuf};

/// A design failure of `file`, as the scenario error naming it.
pub(crate) fn design_error(file: &Path, e: impl std::fmt::Display) -> ScenarioError {
    ScenarioError::Design {
        file: file.to_path_buf(),
        reason: e.to_string(),
    }
}

#[derive(clap::Args)]
pub struct SimArgs {
    /// Scenario file (TOML), e.g. deploy/scenarios/robust-feasibility.toml.
    pub scenario: PathBuf,
    /// Number of runs (default: the scenario's sim.runs).
    #[arg(long)]
    pub runs: Option<usize>,
    /// Steps per run (default: sim.steps).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Seed of the disturbance streams (default: sim.seed); run i uses stream i.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Turn constraint tightening off (nominal MPC).
    #[arg(long)]
    pub nominal: bool,
    /// Draw disturbances from the vertices of W (worst case) instead of uniformly.
    #[arg(long)]
    pub vertices: bool,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Write state-history and phase-plane plots to this SVG file.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Write every run's step records (state, input, plan cost, status, candidate use,
    /// solve time, true margin) to this file, one JSON object per run per line.
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Team scenarios: centralized, decentralized (Algorithm 4.1) or decoupled.
    #[arg(long)]
    pub method: Option<String>,
    /// Online QP solver: auto (the dense active-set solver for small strictly convex QPs,
    /// else clarabel), active-set or clarabel (default: the scenario's `[solver] kind`).
    #[arg(long)]
    pub solver: Option<mpc::solver::SolverKind>,
}

/// The Monte Carlo settings of one `dmpc sim`: the flags where given, else the
/// scenario's `[sim]` values.
pub(crate) struct SimRun {
    pub runs: usize,
    pub steps: usize,
    pub seed: u64,
    pub mode: SampleMode,
}

pub(crate) use dmpc_scenario::scenario::check_sim_size;

impl SimArgs {
    /// Resolves `--runs`, `--steps`, `--seed`, `--vertices` against the scenario's
    /// defaults, checked by [`check_sim_size`].
    pub(crate) fn resolve(
        &self,
        runs: usize,
        steps: usize,
        seed: u64,
        mode: SampleMode,
    ) -> Result<SimRun, ScenarioError> {
        let (runs, steps) = (self.runs.unwrap_or(runs), self.steps.unwrap_or(steps));
        check_sim_size(&self.scenario, runs, steps)?;
        Ok(SimRun {
            runs,
            steps,
            seed: self.seed.unwrap_or(seed),
            mode: if self.vertices {
                SampleMode::Vertices
            } else {
                mode
            },
        })
    }
}

/// A plot writer's failure, as the scenario error naming the output file.
pub(crate) fn plot_error(file: &Path, reason: impl std::fmt::Display) -> ScenarioError {
    ScenarioError::Write {
        file: file.to_path_buf(),
        reason: reason.to_string(),
    }
}
