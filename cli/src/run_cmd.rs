//! `dmpc run`, `dmpc host` and `dmpc report`: the launcher (`dmpc_launch`) with the run's
//! summary printed as a table or as JSON.

use clap::Args;
use dmpc_launch::{Ended, RunOptions, RunSummary};
use std::path::Path;

#[derive(Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub run: RunOptions,
    /// Print summary.json.
    #[arg(long)]
    pub json: bool,
}

/// `dmpc host`: one machine's part of a team split over several (its link and the
/// processes the hosts file assigns to it).
#[derive(Args, Debug)]
pub struct HostArgs {
    #[command(flatten)]
    pub run: RunArgs,
    /// This machine's host name in the hosts file.
    #[arg(long)]
    pub name: String,
}

/// `dmpc run`.
pub fn run(a: RunArgs) -> Result<(), String> {
    launch(&a.run, a.json)
}

/// `dmpc host`.
pub fn host(a: HostArgs) -> Result<(), String> {
    launch(&a.run.run.on_host(a.name)?, a.run.json)
}

fn launch(options: &RunOptions, json: bool) -> Result<(), String> {
    let ended = dmpc_launch::run(options, &dmpc_launch::stop_on_signals())?;
    match &ended {
        Ended::Team { out, summary, .. } => show(out, summary, json)?,
        Ended::HostPart {
            host, processes, ..
        } => println!(
            "host {host}: {} ended; the run's summary.json is written on the plant's host",
            processes.join(", ")
        ),
    }
    ended.verdict()
}

/// `dmpc report RUN_DIR`: the summary and plots computed again from the run's logs.
pub fn report(dir: &Path, json: bool) -> Result<(), String> {
    let s = dmpc_launch::summary::recompute(dir)?;
    dmpc_launch::summary::write(dir, &s)?;
    show(dir, &s, json)
}

fn show(out: &Path, s: &RunSummary, json: bool) -> Result<(), String> {
    if json {
        let text = serde_json::to_string_pretty(s).map_err(|e| format!("summary: {e}"))?;
        println!("{text}");
    } else {
        print!("{}", dmpc_launch::table(out, s));
    }
    Ok(())
}
