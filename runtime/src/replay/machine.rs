//! `dmpc replay RUN_DIR --machine NAME`: a process's machine run again on the inputs its
//! flight recording holds (a run with `--record-inputs`). Each process life is built
//! again from its [`Record::Built`] frame and the recorded command line, given every
//! recorded input, poll and idle call at its recorded instant, and what it records
//! ([`crate::machine::Output::Record`]: the agent's turns and continuations, the
//! coordinator's tokens, plans and commits, the plant's measurements and applied
//! commands) is compared, frame by frame, with what the process recorded. The machines
//! read no clock and no file, so a replay that differs is a machine that is not a
//! function of its inputs, or a recording that lost frames.

use crate::machine::{build, Machine, Output};
use crate::recorder::{self, Built, Record};
use crate::{Common, Failure, Result, WithPlanners, WithPlant};
use clap::Parser;
use dmpc_protocol::Sizes;
use dmpc_scenario::run_file::RunSettings;
use mpc::team_kind::{TeamKind, TrueTeam};
use serde::Serialize;
use std::collections::VecDeque;
use std::path::Path;

/// What a machine replay found.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct MachineReplay {
    /// Process lives replayed (a restarted process is a new life).
    pub lives: usize,
    /// Inputs given, and polls and idle calls made.
    pub inputs: usize,
    /// Polls and idle calls made.
    pub calls: usize,
    /// Frames the machine recorded again and found equal to the process's.
    pub identical: usize,
    /// Where the replay differs: `life L, frame F: what`.
    pub mismatches: Vec<String>,
    /// Turns that differ where a time limit ended the recorded or the replayed solve:
    /// wall time does not replay (the solver's budget is a wall-clock one), so these are
    /// reported, not counted as differences (as `dmpc replay --agent`). So are the
    /// differences after one in the same life: the machine plans on from its own plan
    /// (its candidate), which then differs from the recorded one.
    pub time_limited: Vec<String>,
    /// Frames the replayed machine made after its recording ended (a process killed
    /// before its last frames were written: not a difference).
    pub after_the_end: usize,
}

/// Any process's command line, as its recording's `Start` frame holds it.
#[derive(Parser, Debug)]
struct ProcessLine {
    #[command(flatten)]
    common: Common,
    #[arg(long)]
    subsystem: Option<usize>,
    #[arg(long)]
    spin: bool,
}

/// Replays process `name` (`plant`, `coordinator`, `agent-<p>`) of run folder `out`.
pub fn replay_machine(out: &Path, name: &str) -> Result<MachineReplay> {
    let file = recorder::path(out, name);
    if !file.is_file() {
        return Err(Failure::Recording {
            file,
            why: crate::RecordingFault::Missing {
                name: name.to_string(),
            },
        });
    }
    let lives = super::lives(&file)?;
    let mut found = MachineReplay::default();
    for (i, (args, frames)) in lives.iter().enumerate() {
        let Some(Record::Built(built)) = frames.iter().find(|f| matches!(f, Record::Built(_)))
        else {
            return Err(Failure::Recording {
                file: file.clone(),
                why: crate::RecordingFault::NoInputs { life: i },
            });
        };
        let line = ProcessLine::try_parse_from(args).map_err(|e| Failure::Recording {
            file: file.clone(),
            why: crate::RecordingFault::CommandLine(e.to_string()),
        })?;
        let team = crate::load(&line.common)?;
        let life = Life {
            index: i,
            built,
            frames,
            found: &mut found,
        };
        match built {
            Built::Plant { .. } => crate::with_plant(&team, life)?,
            Built::Agent { .. } | Built::Coordinator { .. } => crate::with_planners(&team, life)?,
        }
        found.lives += 1;
    }
    Ok(found)
}

/// One process life replayed over the kind the scenario describes.
struct Life<'a> {
    index: usize,
    built: &'a Built,
    frames: &'a [Record],
    found: &'a mut MachineReplay,
}

impl WithPlanners for Life<'_> {
    type Out = ();
    fn run<K: TeamKind>(self, kind: K, run: &RunSettings, _: Sizes) -> Result<()> {
        match self.built {
            Built::Coordinator { .. } => {
                let mut m = build::coordinator(kind, run, self.built)?;
                feed(&mut m, self.index, self.frames, self.found);
            }
            _ => {
                let mut m = build::agent(kind, run, self.built)?;
                feed(&mut m, self.index, self.frames, self.found);
            }
        }
        Ok(())
    }
}

impl WithPlant for Life<'_> {
    type Out = ();
    fn run<T: TrueTeam>(self, world: T, run: &RunSettings, _: Sizes) -> Result<()> {
        let mut m = build::plant(world, run, self.built)?;
        feed(&mut m, self.index, self.frames, self.found);
        Ok(())
    }
}

/// The frames among `outs` (what the machine asks to record).
fn recorded(outs: Vec<Output>, made: &mut VecDeque<Record>) {
    made.extend(outs.into_iter().filter_map(|o| match o {
        Output::Record(r) => Some(r),
        _ => None,
    }));
}

/// Gives `machine` the life's inputs and calls in order and compares the frames it
/// records with the recorded ones in order.
fn feed(machine: &mut dyn Machine, life: usize, frames: &[Record], found: &mut MachineReplay) {
    let mut made: VecDeque<Record> = VecDeque::new();
    // a time limit changed a plan of this life: what follows plans on from it
    let mut after_limit = false;
    for (f, frame) in frames.iter().enumerate() {
        match frame {
            Record::Built(_) | Record::Start { .. } => {}
            Record::Input { now, input } => {
                found.inputs += 1;
                machine.input(*now, input.clone());
            }
            Record::Poll { now } => {
                found.calls += 1;
                recorded(machine.poll(*now), &mut made);
            }
            Record::Idle { now } => {
                found.calls += 1;
                recorded(machine.idle(*now), &mut made);
            }
            frame => match made.pop_front() {
                Some(r) if &r == frame => found.identical += 1,
                Some(r) if after_limit || time_limited(frame, &r) => {
                    found.time_limited.push(format!(
                        "life {life}, frame {f}: {}{}{}",
                        describe(frame),
                        match (frame, &r) {
                            (Record::Turn(a), Record::Turn(b)) => turn_differences(a, b),
                            _ => String::new(),
                        },
                        if after_limit {
                            " (after a time limit ended an earlier solve)"
                        } else {
                            ""
                        }
                    ));
                    after_limit = true;
                }
                Some(r) => found.mismatches.push(format!(
                    "life {life}, frame {f}: recorded {}, the replay made {}{}",
                    describe(frame),
                    describe(&r),
                    match (frame, &r) {
                        (Record::Turn(a), Record::Turn(b)) => turn_differences(a, b),
                        _ => String::new(),
                    }
                )),
                None => found.mismatches.push(format!(
                    "life {life}, frame {f}: recorded {}, the replay made nothing",
                    describe(frame)
                )),
            },
        }
    }
    found.after_the_end += made.len();
}

/// Two turns of the same step, one of whose solves a time limit ended.
fn time_limited(a: &Record, b: &Record) -> bool {
    let limited = |t: &recorder::Turn| super::time_limited(&t.detail.solver);
    match (a, b) {
        (Record::Turn(a), Record::Turn(b)) => a.step == b.step && (limited(a) || limited(b)),
        _ => false,
    }
}

/// A frame in a few words (its kind and step).
fn describe(r: &Record) -> String {
    match r {
        Record::Turn(t) => format!("a turn at step {}", t.step),
        Record::Continued(c) => format!("a continuation at step {}", c.step),
        Record::Measured {
            step, subsystem, ..
        } => format!("the measurement of {subsystem} at step {step}"),
        Record::Applied {
            step, subsystem, ..
        } => format!("the command applied to {subsystem} over step {step}"),
        Record::Token { step, holder, .. } => format!("the token to {holder} at step {step}"),
        Record::Plan(m) => format!(
            "the plan of {} made at step {} (source {})",
            m.subsystem, m.step, m.source
        ),
        Record::Commit { step, .. } => format!("the commit of step {step}"),
        other => format!("{other:?}"),
    }
}

/// What differs between two turns, as `: differ in a, b`.
fn turn_differences(a: &recorder::Turn, b: &recorder::Turn) -> String {
    let mut d = Vec::new();
    let mut check = |name: &str, same: bool| {
        if !same {
            d.push(name.to_string());
        }
    };
    check("step", a.step == b.step);
    check(
        "the token",
        (&a.order, a.position, &a.use_step, &a.use_source)
            == (&b.order, b.position, &b.use_step, &b.use_source),
    );
    check(
        "the measurement",
        (&a.z, &a.u_in_force) == (&b.z, &b.u_in_force),
    );
    check("its own named plan", a.own == b.own);
    check("the plan sent", a.sent == b.sent);
    check("the command", a.command == b.command);
    check("the fallback", a.fallback == b.fallback);
    if a.detail != b.detail {
        d.push(format!(
            "the solver's report ({:?} recorded, {:?} replayed)",
            a.detail, b.detail
        ));
    }
    format!(": they differ in {}", d.join(", "))
}
