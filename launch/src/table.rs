//! The run's summary as the text table `dmpc run` prints.

use crate::summary::{RunSummary, Stats};
use std::fmt::Write;
use std::path::Path;

/// The plots a run folder may hold and what each shows.
const PLOTS: [(&str, &str); 4] = [
    (
        "paths.svg",
        "planar teams: each vehicle's true path from its start to its arrival, the goal boxes, the closest sampled approach",
    ),
    (
        "trajectories.svg",
        "the true first state of each subsystem over the steps",
    ),
    (
        "latency.svg",
        "histogram of the token hops (coordinator sent → agent awake)",
    ),
    (
        "solve_time.svg",
        "each agent's solve time per step (log scale)",
    ),
];

/// The summary of the run in `out` as text, one line per figure, then the plots found
/// in the folder.
pub fn table(out: &Path, s: &RunSummary) -> String {
    let mut t = String::new();
    // writing into a String cannot fail
    let _ = write_table(&mut t, out, s);
    t
}

fn write_table(t: &mut String, out: &Path, s: &RunSummary) -> std::fmt::Result {
    writeln!(t, "run folder            {}", out.display())?;
    writeln!(t, "status                {}", s.status)?;
    writeln!(t, "steps × agents        {} × {}", s.steps, s.agents)?;
    writeln!(
        t,
        "infeasible / true violations / fallbacks   {} / {} / {}",
        s.infeasible_subproblems, s.true_violations, s.fallbacks
    )?;
    if !s.fallback_steps.is_empty() {
        let each: Vec<String> = s
            .fallback_steps
            .iter()
            .map(|f| {
                format!(
                    "agent {} at step {} (solver: {})",
                    f.agent, f.step, f.solver
                )
            })
            .collect();
        writeln!(
            t,
            "agent fallbacks       {}: the subproblem did not finish in its budget or missed a constraint, so the agent flew its candidate plan (Remark 2.4)",
            each.join(", ")
        )?;
    }
    if s.stand_in_steps > 0 {
        writeln!(
            t,
            "stand-ins             {} subsystem-steps flew the coordinator's candidate (an agent late or dead; coordinator.jsonl has each hop)",
            s.stand_in_steps
        )?;
    }
    if let Some(timing) = s.launched.as_ref().and_then(|l| l.timing.as_ref()) {
        let list = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.0}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        writeln!(
            t,
            "timing (Alg. 4.2)     measured at [{}] ms, commanded at [{}] ms of each step{}",
            list(&timing.measure_ms),
            list(&timing.apply_ms),
            if timing.derived {
                " (realtime: one deadline-long slot per subsystem; set [run.timing] to choose)"
            } else {
                ""
            }
        )?;
    }
    if s.overruns + s.commands_missed > 0 || s.prediction_error.count > 0 {
        writeln!(
            t,
            "[run.timing] overruns / commands missed   {} / {}; prediction error max {:.4}",
            s.overruns, s.commands_missed, s.prediction_error.max
        )?;
    }
    // the kind's own totals, in the kind's words (its report, by the kind table)
    if let (Some(kind), Some(team)) = (&s.kind, &s.team) {
        if let Some(report) = dmpc_scenario::report_of(kind) {
            let lines = report
                .table(team)
                .unwrap_or_else(|e| vec![format!("the {kind} report does not read: {e}")]);
            for line in lines {
                writeln!(t, "{line}")?;
            }
        }
    }
    let rows: [(&Stats, &str); 5] = [
        (&s.hop_latency_us, "token hop (µs)"),
        (&s.handoff_latency_us, "agent→next agent (µs)"),
        (&s.solve_time_us, "solve time (µs)"),
        (&s.step_wall_time_us, "step wall time (µs)"),
        (&s.command_latency_us, "measure→command (µs)"),
    ];
    for (st, label) in rows {
        writeln!(
            t,
            "{label:<22}median {:>9.1}   p99 {:>9.1}   max {:>9.1}",
            st.median, st.p99, st.max
        )?;
    }
    writeln!(t, "plots (SVG, in the run folder):")?;
    for (file, what) in PLOTS {
        if out.join(file).is_file() {
            writeln!(t, "  {file:<18}{what}")?;
        }
    }
    Ok(())
}
