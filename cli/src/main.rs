//! `dmpc`: design tools and Monte Carlo simulation for robust MPC (Richards 2005).

mod plot;
mod report;
mod scenario;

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
        scenario: PathBuf,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Monte Carlo closed-loop simulation of robust (or nominal) MPC.
    Sim {
        scenario: PathBuf,
        #[arg(long)]
        runs: Option<usize>,
        #[arg(long)]
        steps: Option<usize>,
        #[arg(long)]
        seed: Option<u64>,
        /// Turn constraint tightening off (nominal MPC).
        #[arg(long)]
        nominal: bool,
        /// Draw disturbances from the vertices of W (worst case) instead of uniformly.
        #[arg(long)]
        vertices: bool,
        #[arg(long)]
        json: bool,
        /// Write state-history and phase-plane plots to this SVG file.
        #[arg(long)]
        plot: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Design { scenario, json } => report::design(&scenario, json),
        Command::Sim {
            scenario,
            runs,
            steps,
            seed,
            nominal,
            vertices,
            json,
            plot,
        } => report::sim(&report::SimArgs {
            scenario,
            runs,
            steps,
            seed,
            nominal,
            vertices,
            json,
            plot,
        }),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
