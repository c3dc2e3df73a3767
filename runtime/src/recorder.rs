//! The flight recorder: what each process sends and receives, as a compact binary
//! stream `<out>/<name>.rec`, and its reader. A stream is a sequence of frames, each a
//! little-endian `u32` length and one [`Record`] in bincode 2 (serde, standard
//! configuration). Frames are encoded after the message they describe has gone out (the
//! iceoryx2 hot path stays `#[repr(C)]` and unserialized) into a buffer that is written
//! with one `write` when it holds [`FLUSH_BYTES`], when [`FLUSH_EVERY`] has passed since
//! the last write, on [`Recorder::flush`] (the coordinator flushes after every commit)
//! and when the recorder is dropped: one write per frame cost 5–10 % of a six-mass step
//! (measured), buffered the cost is the encoding. So a SIGKILL loses at most the last
//! [`FLUSH_EVERY`] of an agent's frames; every frame written is whole but perhaps the
//! last, which the reader drops. A restarted process appends after a new
//! [`Record::Start`].
//!
//! What an agent received is recorded once, where it was decided: the plans a token
//! names are the ones the coordinator took or made, in the coordinator's recording, so
//! an agent's [`Turn`] holds the token (which names them), its measurement and what it
//! sent, and its own named plan only when that is not the one it sent before (a
//! stand-in, an initial plan). That keeps a recording O(P) per step, not O(P²).
//!
//! The plan an agent sent last is also kept at once, in a memory-mapped file beside
//! its recording ([`kept`]): a restarted agent continues from it, and keeping it costs
//! a copy, not the `write` a flush per turn cost (8.8 % of a six-mass step, measured).
//!
//! `dmpc replay` ([`crate::replay`]) reads an agent's stream, rebuilds each subproblem
//! from it and solves it again. With `--record-inputs` every process also records its
//! machine's inputs ([`Record::Built`], [`Record::Input`], [`Record::Poll`],
//! [`Record::Idle`]), and `dmpc replay --machine` runs the machine again on them
//! ([`crate::replay::machine`]).

pub mod kept;

use crate::convert::PlanMeta;
use dmpc_protocol::PlanHeader;
use mpc::team_kind::{PlanRecord, PlanView, SolveDetail};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// A plan message as it travelled: the header's fields that describe the plan and the
/// flat slice ([`crate::convert`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanMsg {
    /// The step the plan was made at.
    pub step: u64,
    /// The subsystem the plan is for.
    pub subsystem: u32,
    /// Who made it: `dmpc_protocol::SOURCE_*`.
    pub source: u32,
    /// How it was made: `dmpc_protocol::STATUS_*`.
    pub status: u32,
    /// State dimension.
    pub nx: u32,
    /// Input dimension.
    pub nu: u32,
    /// Number of states in the payload.
    pub nstates: u32,
    /// Number of inputs in the payload.
    pub ninputs: u32,
    /// Number of shared output rows.
    pub nrows: u32,
    /// Number of shared values in the payload.
    pub nshared: u32,
    /// A variable-horizon plan's arrival step N(k); 0 otherwise.
    pub arrival: u32,
    /// The plan's cost.
    pub cost: f64,
    /// The flat plan ([`crate::convert`]).
    pub payload: Vec<f64>,
}

impl PlanMsg {
    /// The message a header and slice make.
    pub fn of(h: &PlanHeader, payload: &[f64]) -> Self {
        Self {
            step: h.step,
            subsystem: h.subsystem,
            source: h.source,
            status: h.status,
            nx: h.nx,
            nu: h.nu,
            nstates: h.nstates,
            ninputs: h.ninputs,
            nrows: h.nrows,
            nshared: h.nshared,
            arrival: h.arrival,
            cost: h.cost,
            payload: payload.to_vec(),
        }
    }

    /// The message a plan makes, as [`crate::convert::write_plan`] writes it.
    pub fn from_record(meta: PlanMeta, r: &PlanRecord) -> Self {
        let mut h = PlanHeader::default();
        let mut payload = vec![0.0; crate::convert::plan_len(r)];
        crate::convert::write_plan(&mut h, &mut payload, meta, r);
        Self::of(&h, &payload)
    }

    /// Subsystem p's plan made at `step` by `source` with `status`, as a message
    /// (times zero): what the agent sends and what the replay compares.
    pub fn of_plan<K: mpc::team_kind::TeamKind>(
        kind: &K,
        p: usize,
        (step, source, status): (u64, u32, u32),
        plan: &K::Plan,
        from: &nalgebra::DVector<f64>,
    ) -> Self {
        let meta = PlanMeta {
            step,
            subsystem: p as u32,
            source,
            status,
            token_sent_ns: 0,
            woke_ns: 0,
            solve_ns: 0,
        };
        Self::from_record(meta, &kind.encode(p, plan, from))
    }

    /// The header again (times zero).
    pub fn header(&self) -> PlanHeader {
        PlanHeader {
            step: self.step,
            subsystem: self.subsystem,
            source: self.source,
            status: self.status,
            nx: self.nx,
            nu: self.nu,
            nstates: self.nstates,
            ninputs: self.ninputs,
            nrows: self.nrows,
            nshared: self.nshared,
            arrival: self.arrival,
            cost: self.cost,
            ..PlanHeader::default()
        }
    }

    /// The plan, read in place; `None` for inconsistent lengths.
    pub fn view(&self) -> Option<PlanView<'_>> {
        crate::convert::view(&self.header(), &self.payload)
    }
}

/// One agent turn: everything its subproblem was built from, and what it sent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Turn {
    /// The step of the turn.
    pub step: u64,
    /// The token: the order, the holder's position, the plan of each subsystem to use.
    pub order: Vec<usize>,
    /// The holder's position in the order.
    pub position: usize,
    /// Per subsystem: the step of the plan to use.
    pub use_step: Vec<u64>,
    /// Per subsystem: the source of the plan to use.
    pub use_source: Vec<u32>,
    /// The measurement and the control in force when it was taken.
    pub z: Vec<f64>,
    /// The control in force when the measurement was taken.
    pub u_in_force: Vec<f64>,
    /// The agent's own plan the token named, when it is not the plan the agent sent at
    /// that step (a stand-in, an initial plan, a plan replayed after a restart).
    pub own: Option<PlanMsg>,
    /// The plan it published.
    pub sent: PlanMsg,
    /// The command it sent (none for an infeasible subproblem).
    pub command: Option<Vec<f64>>,
    /// It applied its candidate, and what the solver said.
    pub fallback: bool,
    /// What the solver said.
    pub detail: SolveDetail,
}

/// An agent's candidate continuation without a coordinator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Continuation {
    /// The step flown.
    pub step: u64,
    /// The measurement it continued from.
    pub z: Vec<f64>,
    /// The control in force when it was taken.
    pub u_in_force: Vec<f64>,
    /// The standing plan it continued (none: nothing to continue).
    pub standing: Option<PlanMsg>,
    /// The plan it published (none: no continuation).
    pub sent: Option<PlanMsg>,
}

/// One frame of a flight recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Record {
    /// A process started (again): its name, pid and command line.
    Start {
        /// The process's run name (`plant`, `coordinator`, `agent-<p>`).
        name: String,
        /// Its pid.
        pid: u32,
        /// Its command line, program name first.
        args: Vec<String>,
    },
    /// Agent: a turn with the token.
    Turn(Box<Turn>),
    /// Agent: a continuation flown without the coordinator.
    Continued(Box<Continuation>),
    /// Plant: the measurement of subsystem p at step k, as sent.
    Measured {
        /// The step k.
        step: u64,
        /// The subsystem p.
        subsystem: usize,
        /// The measurement.
        z: Vec<f64>,
        /// The control in force when it was taken.
        u_in_force: Vec<f64>,
        /// A coordinator sequences the step (else the agent flies its continuation).
        coordinated: bool,
    },
    /// Plant: the command that acted on p over step k (`None`: the previous one held),
    /// whose it was and how late (model time).
    Applied {
        /// The step k.
        step: u64,
        /// The subsystem p.
        subsystem: usize,
        /// The command applied (`None`: the previous one held).
        u: Option<Vec<f64>>,
        /// How late it acted after its application instant, model time.
        late: f64,
    },
    /// Coordinator: a token sent.
    Token {
        /// The step to plan.
        step: u64,
        /// The subsystem whose agent holds it.
        holder: usize,
        /// The holder's position in the order.
        position: usize,
        /// The subsystems that plan this step, in order.
        order: Vec<usize>,
        /// Per subsystem: the (step, source) of its plan to use.
        named: Vec<(u64, u32)>,
    },
    /// Coordinator: a plan it took (an agent's, accepted) or made (initial, stand-in).
    Plan(PlanMsg),
    /// Coordinator (sent) and plant (received): whose command counts at step k.
    Commit {
        /// The step k.
        step: u64,
        /// Per subsystem: the source whose command counts (`dmpc_protocol::SOURCE_*`).
        sources: Vec<u32>,
    },
    /// With `--record-inputs`: what the process's machine was built from, once per
    /// life, after [`Record::Start`] (`dmpc replay --machine` builds it again from it).
    Built(Built),
    /// With `--record-inputs`: each input the driver gave the machine, with its instant.
    Input {
        /// When it was given, ns of the driver's clock.
        now: crate::message::Nanos,
        /// The input.
        input: crate::message::Input,
    },
    /// With `--record-inputs`: each poll of the machine and each idle call, with its
    /// instant. The frames a call's outputs record follow it.
    Poll {
        /// When the machine was polled, ns of the driver's clock.
        now: crate::message::Nanos,
    },
    /// With `--record-inputs`: each idle call of the machine, with its instant.
    Idle {
        /// When the machine was called, ns of the driver's clock.
        now: crate::message::Nanos,
    },
}

impl Record {
    /// An input-recording frame (what a machine was given, not what it did).
    pub fn is_input(&self) -> bool {
        matches!(
            self,
            Record::Built(_) | Record::Input { .. } | Record::Poll { .. } | Record::Idle { .. }
        )
    }
}

/// What a process's machine was built from besides the scenario and the command line:
/// what it found in the run folder and its own pid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Built {
    /// An agent: its subsystem, itself, the coordinator the launcher's pids named, and
    /// the newest plan that counted for it in the run folder's recordings.
    Agent {
        /// Its subsystem.
        subsystem: usize,
        /// The agent itself.
        me: crate::message::Peer,
        /// The coordinator the launcher's pids named (`None`: none).
        coordinator: Option<crate::message::Peer>,
        /// The newest plan that counted for it in the run folder's recordings.
        earlier: Option<PlanMsg>,
    },
    /// The coordinator: itself, the processes the launcher recorded, and the plans that
    /// counted in its predecessor's recording.
    Coordinator {
        /// The coordinator itself.
        me: crate::message::Peer,
        /// The processes the launcher recorded (`None`: none recorded).
        launched: Option<crate::message::Launched>,
        /// Per subsystem: the plan that counted in its predecessor's recording.
        earlier: Vec<Option<PlanMsg>>,
    },
    /// The plant: itself.
    Plant {
        /// The plant itself.
        me: crate::message::Peer,
    },
}

/// The buffer is written once it holds this many bytes.
pub const FLUSH_BYTES: usize = 64 * 1024;
/// … or once this long has passed since the last write (checked at each frame).
pub const FLUSH_EVERY: std::time::Duration = std::time::Duration::from_millis(100);

/// A process's recorder: frames appended to `<out>/<name>.rec`. Recording is best
/// effort, like the event log: a failed write does not stop a run (it is counted).
pub struct Recorder {
    file: Option<std::fs::File>,
    /// The recording's path, and the plan kept beside it (made at the first keep).
    recording: PathBuf,
    kept: Option<kept::Kept>,
    buf: Vec<u8>,
    last_write: std::time::Instant,
    /// Frames that could not be written.
    pub failed: usize,
    /// Record the machine's inputs too ([`Record::Input`]; `--record-inputs`).
    inputs: bool,
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.flush();
    }
}

/// The recording of process `name` in run folder `out`.
pub fn path(out: &Path, name: &str) -> PathBuf {
    out.join(format!("{name}.rec"))
}

impl Recorder {
    /// Opens (appending) `<out>/<name>.rec` and writes the [`Record::Start`] frame.
    pub fn open(out: &Path, name: &str) -> Result<Self, String> {
        let p = path(out, name);
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&p)
            .map_err(|e| format!("cannot open {}: {e}", p.display()))?;
        let mut r = Self {
            file: Some(file),
            recording: p,
            kept: None,
            buf: Vec::with_capacity(FLUSH_BYTES + 16 * 1024),
            last_write: std::time::Instant::now(),
            failed: 0,
            inputs: false,
        };
        r.record(&Record::Start {
            name: name.into(),
            pid: std::process::id(),
            args: std::env::args().collect(),
        });
        Ok(r)
    }

    /// A recorder that records nothing.
    pub fn off() -> Self {
        Self {
            file: None,
            recording: PathBuf::new(),
            kept: None,
            buf: Vec::new(),
            last_write: std::time::Instant::now(),
            failed: 0,
            inputs: false,
        }
    }

    /// Records what the machine was built from and, from now on, its inputs, polls and
    /// idle calls ([`Record::Built`], [`Record::Input`]): the recording then replays
    /// through the machine (`dmpc replay --machine`). Off by default: an agent then
    /// records every plan it receives, O(P²) per step for the team.
    pub fn record_inputs(&mut self, built: Built) {
        self.inputs = true;
        self.record(&Record::Built(built));
    }

    /// True when the machine's inputs are recorded.
    pub fn records_inputs(&self) -> bool {
        self.inputs && self.file.is_some()
    }

    /// Appends one frame (to the buffer; see the module docs for when it is written).
    pub fn record(&mut self, r: &Record) {
        if self.file.is_none() {
            return;
        }
        let start = self.buf.len();
        self.buf.extend_from_slice(&[0; 4]);
        match bincode::serde::encode_into_std_write(r, &mut self.buf, bincode::config::standard())
            .ok()
            .and_then(|n| u32::try_from(n).ok())
        {
            Some(n) => self.buf[start..start + 4].copy_from_slice(&n.to_le_bytes()),
            None => {
                self.buf.truncate(start);
                self.failed += 1;
            }
        }
        if self.buf.len() >= FLUSH_BYTES || self.last_write.elapsed() >= FLUSH_EVERY {
            self.flush();
        }
    }

    /// Keeps `m`, the plan this agent just sent, where a restart finds it at once
    /// ([`kept`]); where that cannot be, the recording (which holds it) is flushed.
    pub fn keep(&mut self, m: &PlanMsg) {
        if self.file.is_none() {
            return;
        }
        let done = match &mut self.kept {
            Some(k) => k.keep(m).is_ok(),
            None => match kept::Kept::create(&self.recording, m) {
                Ok(k) => {
                    self.kept = Some(k);
                    true
                }
                Err(_) => false,
            },
        };
        if !done {
            self.flush();
        }
    }

    /// Writes the buffered frames.
    pub fn flush(&mut self) {
        self.last_write = std::time::Instant::now();
        let Some(file) = &mut self.file else {
            return;
        };
        if self.buf.is_empty() {
            return;
        }
        if file.write_all(&self.buf).is_err() {
            self.failed += 1;
        }
        self.buf.clear();
    }
}

/// Reads a recording: every complete frame, in order. An unreadable file is an error;
/// a truncated last frame (the process was killed while writing it) is dropped, a
/// frame that does not decode is an error naming its offset.
pub fn read(path: &Path) -> Result<Vec<Record>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let mut out = Vec::new();
    let mut at = 0usize;
    while at + 4 <= bytes.len() {
        let n = u32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes")) as usize;
        let Some(frame) = bytes.get(at + 4..at + 4 + n) else {
            break;
        };
        let (r, used): (Record, usize) =
            bincode::serde::decode_from_slice(frame, bincode::config::standard()).map_err(|e| {
                format!(
                    "{}: frame at byte {at} does not decode: {e}",
                    path.display()
                )
            })?;
        if used != n {
            return Err(format!(
                "{}: frame at byte {at} has {} bytes left over",
                path.display(),
                n - used
            ));
        }
        out.push(r);
        at += 4 + n;
    }
    Ok(out)
}

/// The newest plan an agent's recording says it sent (a turn's or a continuation's),
/// with its step, or the newer one kept beside it ([`kept`]): what a restarted agent
/// continues from when no coordinator runs to replay its standing plan. `None` without
/// a recording or a plan in it.
pub fn last_sent(path: &Path) -> Option<PlanMsg> {
    let recorded = read(path).ok().and_then(|records| {
        records
            .into_iter()
            .filter_map(|r| match r {
                Record::Turn(t) if t.command.is_some() => Some(t.sent),
                Record::Continued(c) => c.sent,
                _ => None,
            })
            .max_by_key(|m| m.step)
    });
    newest(kept::read_kept(path), recorded)
}

/// The newest plan subsystem p's recordings hold besides its own: the coordinator's
/// (`Record::Plan`: the plans it took or made, a stand-in among them). A restarted
/// agent that was dead while the coordinator stood in for it continues from that one
/// when no coordinator is left to replay it.
pub fn last_counted(path: &Path, p: usize) -> Option<PlanMsg> {
    last_counted_all(path, p + 1).pop().flatten()
}

/// [`last_counted`] for every subsystem `0..np`, reading the recording once (the later
/// of two plans of one step).
pub fn last_counted_all(path: &Path, np: usize) -> Vec<Option<PlanMsg>> {
    let mut newest_of: Vec<Option<PlanMsg>> = vec![None; np];
    for r in read(path).unwrap_or_default() {
        if let Record::Plan(m) = r {
            if let Some(slot) = newest_of.get_mut(m.subsystem as usize) {
                if slot.as_ref().is_none_or(|s| m.step >= s.step) {
                    *slot = Some(m);
                }
            }
        }
    }
    newest_of
}

/// The newer of two plans (by step; `a` when equal).
pub fn newest(a: Option<PlanMsg>, b: Option<PlanMsg>) -> Option<PlanMsg> {
    match (a, b) {
        (Some(a), Some(b)) => Some(if b.step > a.step { b } else { a }),
        (a, b) => a.or(b),
    }
}

/// Writes `records` as a recording (for tools and tests that edit one).
pub fn write(path: &Path, records: &[Record]) -> Result<(), String> {
    let _ = std::fs::remove_file(path);
    let mut r = Recorder {
        file: Some(
            std::fs::File::create(path)
                .map_err(|e| format!("cannot create {}: {e}", path.display()))?,
        ),
        recording: path.to_path_buf(),
        kept: None,
        buf: Vec::new(),
        last_write: std::time::Instant::now(),
        failed: 0,
        inputs: false,
    };
    for x in records {
        r.record(x);
    }
    r.flush();
    match r.failed {
        0 => Ok(()),
        n => Err(format!("{}: {n} frames not written", path.display())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::convert::PlanCopy;
    use crate::message::{Command, Control, Input, Msg, Peer};
    use crate::wire::Measurement;
    use nalgebra::DVector;

    /// The machine's inputs survive the recording whole: every header field of a plan
    /// (its stamps too), vectors, peers, controls.
    #[test]
    fn input_frames_read_back_as_written() {
        let me = Peer { pid: 7, host: 1 };
        let header = PlanHeader {
            step: 3,
            subsystem: 1,
            source: 2,
            nx: 2,
            host: 1,
            token_sent_ns: 11,
            woke_ns: 12,
            published_ns: 13,
            solve_ns: 14,
            cost: 0.25,
            ..PlanHeader::default()
        };
        let frames = vec![
            Record::Start {
                name: "agent-1".into(),
                pid: 7,
                args: vec!["dmpc-agent".into()],
            },
            Record::Built(Built::Agent {
                subsystem: 1,
                me,
                coordinator: Some(Peer { pid: 9, host: 0 }),
                earlier: None,
            }),
            Record::Input {
                now: 5,
                input: Input::Received(Msg::Plan(PlanCopy {
                    header,
                    payload: vec![1.0, -2.5],
                })),
            },
            Record::Input {
                now: 6,
                input: Input::Received(Msg::Measurement {
                    subsystem: 1,
                    m: Measurement {
                        step: 3,
                        measured_ns: 4,
                        z: DVector::from_vec(vec![0.1, f64::MIN_POSITIVE]),
                        u_in_force: DVector::from_vec(vec![-0.0]),
                        irregular: true,
                        coordinated: false,
                        sequencer: 9,
                    },
                }),
            },
            Record::Input {
                now: 7,
                input: Input::Received(Msg::Command(Command {
                    step: 3,
                    subsystem: 1,
                    source: 1,
                    u: DVector::from_vec(vec![0.5]),
                    leaves: false,
                    sent_ns: 8,
                    host: 0,
                })),
            },
            Record::Input {
                now: 8,
                input: Input::Received(Msg::Control(Control::Resume {
                    coordinator: me,
                    step: 4,
                })),
            },
            Record::Input {
                now: 9,
                input: Input::Gone(me),
            },
            Record::Poll { now: 10 },
            Record::Idle { now: 11 },
        ];
        let path = std::env::temp_dir().join(format!("dmpc-rec-inputs-{}.rec", std::process::id()));
        write(&path, &frames).expect("write");
        let back = read(&path).expect("read");
        let _ = std::fs::remove_file(&path);
        assert_eq!(back, frames);
        assert!(back[1..].iter().all(Record::is_input));
        assert!(!back[0].is_input());
    }
}
