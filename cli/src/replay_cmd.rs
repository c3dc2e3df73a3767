//! `dmpc replay RUN_DIR`: each agent's subproblems rebuilt from its flight recording and
//! solved again ([`dmpc_runtime::replay`]); shows that they reproduce the recorded plans
//! bit for bit, or where and how they differ and why the agent fell back when it did.

use clap::Args;
use dmpc_runtime::replay::machine::replay_machine;
use dmpc_runtime::replay::{named_plans, replay_agent, Replayed};
use serde_json::json;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// A run folder of `dmpc run` (its `agent-<p>.rec` recordings).
    pub run_dir: PathBuf,
    /// The agent (subsystem) to replay.
    #[arg(long)]
    pub agent: Option<usize>,
    /// Show only this step (the steps before it are replayed too: the solver's warm
    /// starts follow the agent's).
    #[arg(long)]
    pub step: Option<u64>,
    /// Every step of every agent.
    #[arg(long)]
    pub all: bool,
    /// Run a process's machine again on the inputs it recorded (a run with
    /// `--record-inputs`) and compare every frame it records: `plant`, `coordinator`,
    /// `agent-P`, or `all` (every process of the folder).
    #[arg(long, value_name = "NAME", conflicts_with_all = ["agent", "all", "step"])]
    pub machine: Option<String>,
    #[arg(long)]
    pub json: bool,
}

/// The agents with a recording in `dir`.
fn recorded_agents(dir: &std::path::Path) -> Vec<usize> {
    (0..)
        .take_while(|p| dmpc_runtime::recorder::path(dir, &format!("agent-{p}")).is_file())
        .collect()
}

pub fn run(a: &ReplayArgs) -> Result<(), String> {
    if !a.run_dir.is_dir() {
        return Err(format!("{}: no such run folder", a.run_dir.display()));
    }
    if let Some(name) = &a.machine {
        return machines(a, name);
    }
    let agents = match (a.agent, a.all) {
        (Some(_), true) => return Err("give --agent P or --all, not both".into()),
        (Some(p), false) => vec![p],
        (None, true) => recorded_agents(&a.run_dir),
        (None, false) => return Err("give --agent P (one agent) or --all (every agent)".into()),
    };
    if agents.is_empty() {
        return Err(format!(
            "{}: no agent recordings (agent-<p>.rec) in this folder",
            a.run_dir.display()
        ));
    }
    let taken = named_plans(&a.run_dir).map_err(|e| format!("{}: {e}", a.run_dir.display()))?;
    let mut all = Vec::new();
    for &p in &agents {
        let mut steps = replay_agent(&a.run_dir, p, &taken)
            .map_err(|e| format!("{}: agent {p}: {e}", a.run_dir.display()))?;
        if let Some(k) = a.step {
            steps.retain(|r| r.step == k);
            if steps.is_empty() {
                return Err(format!(
                    "{}: agent {p} recorded no turn at step {k}",
                    a.run_dir.display()
                ));
            }
        }
        all.push((p, steps));
    }
    let differ: usize = all
        .iter()
        .map(|(_, s)| s.iter().filter(|r| !r.identical).count())
        .sum();
    let timed: usize = all
        .iter()
        .map(|(_, s)| s.iter().filter(|r| r.time_limited).count())
        .sum();
    let total: usize = all.iter().map(|(_, s)| s.len()).sum();
    if a.json {
        let agents: Vec<_> = all
            .iter()
            .map(|(p, s)| json!({"agent": p, "steps": s}))
            .collect();
        let v = json!({
            "replayed": total,
            "identical": total - differ,
            "different": differ,
            "time_limited": timed,
            "agents": agents,
        });
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
    } else {
        for (p, steps) in &all {
            for r in steps {
                // every difference, and every turn the agent fell back to its candidate
                // (continuations are candidates by definition: counted below)
                if a.step.is_some() || !r.identical || (r.recorded.fallback && r.what == "turn") {
                    print_step(*p, r);
                }
            }
        }
        let continuations: usize = all
            .iter()
            .map(|(_, s)| s.iter().filter(|r| r.what == "continuation").count())
            .sum();
        println!(
            "{total} step(s) of {} agent(s) replayed ({continuations} of them continuations flown without the coordinator): {} identical bit for bit, {differ} different ({timed} of them where a time limit ended a solve: wall time does not replay)",
            all.len(),
            total - differ
        );
    }
    if differ > timed {
        return Err(format!(
            "{} replayed step(s) differ from the recording with no time limit to explain it",
            differ - timed
        ));
    }
    Ok(())
}

fn print_step(p: usize, r: &Replayed) {
    let same = if r.identical {
        "identical".to_string()
    } else if r.time_limited {
        format!(
            "different (largest difference {:e}), a time limit ended a solve",
            r.max_abs_diff
        )
    } else {
        format!("DIFFERENT (largest difference {:e})", r.max_abs_diff)
    };
    println!(
        "agent {p} step {} ({}): {same}; recorded: status {} {}{}; replayed: status {} {}{}",
        r.step,
        r.what,
        r.recorded.status,
        r.recorded.solver,
        if r.recorded.fallback {
            ", fell back to the candidate"
        } else {
            ""
        },
        r.replayed.status,
        r.replayed.solver,
        if r.replayed.fallback {
            ", fell back to the candidate"
        } else {
            ""
        },
    );
}

/// `--machine NAME`: the machines run again on their recorded inputs.
fn machines(a: &ReplayArgs, name: &str) -> Result<(), String> {
    let names: Vec<String> = if name == "all" {
        let mut v: Vec<String> = ["plant", "coordinator"]
            .iter()
            .map(|s| s.to_string())
            .chain(
                recorded_agents(&a.run_dir)
                    .into_iter()
                    .map(|p| format!("agent-{p}")),
            )
            .collect();
        v.retain(|n| dmpc_runtime::recorder::path(&a.run_dir, n).is_file());
        v
    } else {
        vec![name.to_string()]
    };
    let mut all = Vec::new();
    for n in &names {
        let r = replay_machine(&a.run_dir, n).map_err(|e| e.to_string())?;
        all.push((n.clone(), r));
    }
    let differ: usize = all.iter().map(|(_, r)| r.mismatches.len()).sum();
    if a.json {
        let v: Vec<_> = all
            .iter()
            .map(|(n, r)| json!({"process": n, "replay": r}))
            .collect();
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({"machines": v, "different": differ}))
                .expect("json")
        );
    } else {
        for (n, r) in &all {
            println!(
                "{n}: {} life(s), {} inputs and {} calls given, {} recorded frames made again identical, {} different{}{}",
                r.lives,
                r.inputs,
                r.calls,
                r.identical,
                r.mismatches.len(),
                match r.time_limited.len() {
                    0 => String::new(),
                    k => format!(", {k} different where a time limit ended a solve (wall time does not replay)"),
                },
                match r.after_the_end {
                    0 => String::new(),
                    k => format!(", {k} made after the recording ended (killed before they were written)"),
                }
            );
            for m in r.mismatches.iter().chain(&r.time_limited) {
                println!("  {m}");
            }
        }
    }
    if differ > 0 {
        return Err(format!(
            "{differ} frame(s) differ: a machine is not a function of its recorded inputs"
        ));
    }
    Ok(())
}
