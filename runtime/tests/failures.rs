//! The typed failures of the runtime (promoted from a text variant) say what the text
//! said, byte for byte: the processes' exit messages and `failure` events are unchanged.

use dmpc_runtime::{Failure, NotRecorded, RecordingFault};
use std::path::PathBuf;

#[test]
fn typed_failures_keep_their_messages() {
    let file = PathBuf::from("/run/agent-1.rec");
    let cases: Vec<(Failure, &str)> = vec![
        (
            Failure::InconsistentPlan {
                which: "the plan message of subsystem",
                subsystem: 2,
            },
            "the plan message of subsystem 2 has inconsistent lengths",
        ),
        (
            Failure::MeasurementDims {
                subsystem: 1,
                step: 4,
                got: (3, 1),
                expected: (2, 1),
            },
            "the measurement of subsystem 1 at step 4 has dimensions (3, 1), expected (2, 1)",
        ),
        (
            Failure::NoMeasurement {
                subsystem: 0,
                step: 7,
            },
            "no measurement of subsystem 0 at step 7",
        ),
        (
            Failure::PlantSilent { step: 9 },
            "the plant did not publish the measurements of step 9",
        ),
        (
            Failure::ResumeFailed {
                step: None,
                missing: Vec::new(),
            },
            "resume: the plant sequenced no step by this coordinator",
        ),
        (
            Failure::ResumeFailed {
                step: Some(5),
                missing: vec![1, 3],
            },
            "resume at step 5: no standing plan from subsystem(s) [1, 3]",
        ),
        (
            Failure::PlanNeverArrived {
                subsystem: 2,
                step: 6,
                source_id: 1,
            },
            "the plan of subsystem 2 made at step 6 (source 1) never arrived",
        ),
        (
            Failure::NothingToFly { pid: 42 },
            "the coordinator (pid 42) died before the initial plans (Algorithm 4.1 step 1): nothing to fly",
        ),
        (
            Failure::NoContinuation {
                step: 3,
                subsystems: vec![0, 2],
                waited_ms: 400.4,
            },
            "step 3: no command from subsystem(s) [0, 2] within 400 ms: the coordinator is lost and their agents sent no continuation",
        ),
        (
            Failure::NoCommand {
                step: 2,
                subsystem: 1,
            },
            "step 2: no command for subsystem 1 from the committed source",
        ),
        (
            Failure::WrongMachine {
                want: "plant",
                built: "the coordinator".into(),
            },
            "the machine to build is a plant, but the recording built the coordinator",
        ),
        (
            Failure::Recording {
                file: file.clone(),
                why: RecordingFault::NoStartFrame,
            },
            "/run/agent-1.rec: the recording does not begin with a start frame",
        ),
        (
            Failure::Recording {
                file: file.clone(),
                why: RecordingFault::OtherAgent {
                    recorded: 2,
                    wanted: 1,
                },
            },
            "/run/agent-1.rec: recorded by the agent of subsystem 2, not 1",
        ),
        (
            Failure::Recording {
                file,
                why: RecordingFault::NoInputs { life: 0 },
            },
            "/run/agent-1.rec: life 0 recorded no inputs (run with --record-inputs to replay the machine)",
        ),
        (
            Failure::NotRecorded(NotRecorded::Taken {
                step: 4,
                subsystem: 1,
                made_at: 3,
                source_id: 2,
            }),
            "step 4: the plan of subsystem 1 made at step 3 (source 2) is not in the coordinator's recording",
        ),
        (
            Failure::NotRecorded(NotRecorded::Subsystem(9)),
            "a recorded plan names subsystem 9",
        ),
    ];
    for (f, text) in cases {
        assert_eq!(f.to_string(), text);
    }
}
