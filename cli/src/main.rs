//! `dmpc`: design tools and Monte Carlo simulation for robust MPC (Richards 2005).

mod adaptive_report;
mod chaos_cmd;
mod common;
mod delay_report;
mod explicit_cmd;
mod output_feedback_report;
mod plot;
mod polytope_cmd;
mod predict_report;
mod replay_cmd;
mod report;
mod rovers_report;
mod run_cmd;
mod sets_report;
mod spheres_report;
mod study;
pub(crate) use dmpc_scenario::scenario;
mod team_report;
mod uav_report;
mod vh_report;
pub(crate) use dmpc_scenario::mass_scenario;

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
    Sim(common::SimArgs),
    /// Team scaling (Figs. 4-4, 4-5): per-step time and RMS(u) of centralized vs
    /// decentralized MPC for a `[masses]` family at several team sizes.
    Scale(team_report::ScaleArgs),
    /// Run a team as separate processes over iceoryx2: one plant, one coordinator, one
    /// agent per subsystem; writes a run folder with logs, summary.json and plots.
    Run(run_cmd::RunArgs),
    /// One machine's part of a team split over several hosts (`--hosts FILE`): links
    /// this machine's iceoryx2 domain to the other hosts over Zenoh and starts the
    /// processes the hosts file assigns to host `--name`. Start it on every machine.
    Host(run_cmd::HostArgs),
    /// The sets of the graphical robustness proof (Section 2.5.3): C∞, X_F, X_feas,
    /// X_next and the inclusion X_next ⊆ X_feas.
    Sets(sets_report::SetsArgs),
    /// Explicit MPC (Section 6.1): the MPC problem solved offline as a piecewise affine
    /// law of the state (mp-LP for one-norm costs, mp-QP for quadratic ones), checked
    /// against the online solve, timed, plotted (Fig. 6-2) and exported as C or Rust.
    Explicit(explicit_cmd::ExplicitArgs),
    /// Polytope calculator on sets given in JSON (see README): pdiff, minkowski, map,
    /// project, intersect, contains, minimal, volume, mrci, mroa.
    Polytope(polytope_cmd::PolytopeArgs),
    /// Bound estimation (thesis 3.A): G_NM(z, λ), the level the next M samples stay
    /// below with probability λ after a maximum z over N samples.
    Bound {
        /// The maximum observed over the past N samples.
        z: f64,
        #[arg(long)]
        n: usize,
        #[arg(long)]
        m: usize,
        #[arg(long)]
        lambda: f64,
        #[arg(long)]
        sigma_min: f64,
        #[arg(long)]
        sigma_max: f64,
        #[arg(long)]
        json: bool,
    },
    /// Analytical performance prediction (Algorithm 5.2) at one (W_a, W_p).
    Predict(predict_report::PredictArgs),
    /// Trade study: the prediction over a 1-D or 2-D sweep, optionally beside
    /// simulation (Figs. 5-2 … 5-6).
    Study(study::StudyArgs),
    /// Rebuild agents' subproblems from a run's flight recordings and solve them again:
    /// the plans they published, bit for bit, or the difference.
    Replay(replay_cmd::ReplayArgs),
    /// The team's protocol under random fault schedules (kills and restarts, pauses,
    /// late agents) in the deterministic simulator: invariants checked, failing
    /// schedules shrunk and written with the command that reproduces them.
    Chaos(chaos_cmd::ChaosArgs),
    /// Re-render a run folder's summary table and plots from its logs.
    Report {
        run_dir: PathBuf,
        #[arg(long)]
        json: bool,
    },
}

fn main() -> ExitCode {
    // Output piped into a reader that closes early (`dmpc sim … | head`) ends the
    // process quietly, as it does other command-line tools; Rust's default (SIGPIPE
    // ignored) made the next println! panic.
    // SAFETY: called first, before any thread exists; SIG_DFL is a valid handler.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Design { scenario, json } => {
            report::design(&scenario, json).map_err(|e| e.to_string())
        }
        Command::Sim(args) => report::sim(&args).map_err(|e| e.to_string()),
        Command::Scale(args) => team_report::scale(&args).map_err(|e| e.to_string()),
        Command::Run(args) => run_cmd::run(args),
        Command::Host(args) => run_cmd::host(args),
        Command::Replay(args) => replay_cmd::run(&args),
        Command::Chaos(args) => match chaos_cmd::run(&args) {
            Ok(true) => Ok(()),
            // a schedule broke an invariant: said above, with how to reproduce it
            Ok(false) => return ExitCode::FAILURE,
            Err(e) => Err(e),
        },
        Command::Explicit(args) => explicit_cmd::run(&args),
        Command::Polytope(args) => polytope_cmd::run(&args),
        Command::Bound {
            z,
            n,
            m,
            lambda,
            sigma_min,
            sigma_max,
            json,
        } => mpc::bounds::g_nm(z, lambda, n, m, sigma_min, sigma_max)
            .map(|g| {
                if json {
                    println!("{}", serde_json::json!({"g": g, "z": z, "n": n, "m": m, "lambda": lambda, "sigma_min": sigma_min, "sigma_max": sigma_max}));
                } else {
                    println!("G_NM(z = {z}, λ = {lambda}) = {g:.6}   (N = {n}, M = {m}, σ ∈ [{sigma_min}, {sigma_max}])");
                }
            })
            .map_err(|e| e.to_string()),
        Command::Sets(args) => sets_report::sets(&args).map_err(|e| e.to_string()),
        Command::Predict(args) => predict_report::predict(&args).map_err(|e| e.to_string()),
        Command::Study(args) => study::study(&args).map_err(|e| e.to_string()),
        Command::Report { run_dir, json } => run_cmd::report(&run_dir, json),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
