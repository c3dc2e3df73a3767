//! `dmpc`: design tools and Monte Carlo simulation for robust MPC (Richards 2005).

mod launch;
mod output_feedback_report;
mod plot;
mod polytope_cmd;
mod predict_report;
mod report;
mod run_report;
mod sets_report;
pub(crate) use dmpc_scenario::scenario;
mod team_report;
pub(crate) use dmpc_scenario::team_scenario;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "dmpc",
    version,
    about = "Robust constrained and decentralized MPC (Richards 2005)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Offline design: K(j), L(j), tightened sets Y(j), terminal set, delta_max, alpha, beta.
    Design {
        /// Scenario file (TOML), e.g. deploy/scenarios/robust-feasibility.toml.
        scenario: PathBuf,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Monte Carlo closed-loop simulation of robust (or nominal) MPC.
    Sim(report::SimArgs),
    /// Team scaling (Figs. 4-4, 4-5): per-step time and RMS(u) of centralized vs
    /// decentralized MPC for a `[masses]` family at several team sizes.
    Scale(team_report::ScaleArgs),
    /// Run a team as separate processes over iceoryx2: one plant, one coordinator, one
    /// agent per subsystem; writes a run folder with logs, summary.json and plots.
    Run(launch::RunArgs),
    /// The sets of the graphical robustness proof (Section 2.5.3): C∞, X_F, X_feas,
    /// X_next and the inclusion X_next ⊆ X_feas.
    Sets(sets_report::SetsArgs),
    /// Polytope calculator on sets given in JSON (see README): pdiff, minkowski, map,
    /// project, intersect, contains, minimal, volume, mrci, mroa.
    Polytope(polytope_cmd::PolytopeArgs),
    /// Analytical performance prediction (Algorithm 5.2) at one (W_a, W_p).
    Predict(predict_report::PredictArgs),
    /// Trade study: the prediction over a 1-D or 2-D sweep, optionally beside
    /// simulation (Figs. 5-2 … 5-6).
    Study(predict_report::StudyArgs),
    /// Re-render a run folder's summary table and plots from its logs.
    Report {
        run_dir: PathBuf,
        #[arg(long)]
        json: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Design { scenario, json } => {
            report::design(&scenario, json).map_err(|e| e.to_string())
        }
        Command::Sim(args) => report::sim(&args).map_err(|e| e.to_string()),
        Command::Scale(args) => team_report::scale(&args).map_err(|e| e.to_string()),
        Command::Run(args) => launch::run(&args),
        Command::Polytope(args) => polytope_cmd::run(&args),
        Command::Sets(args) => sets_report::sets(&args).map_err(|e| e.to_string()),
        Command::Predict(args) => predict_report::predict(&args).map_err(|e| e.to_string()),
        Command::Study(args) => predict_report::study(&args).map_err(|e| e.to_string()),
        Command::Report { run_dir, json } => run_report::report(&run_dir, json),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
