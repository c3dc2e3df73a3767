//! Each role's machine built from what it was built from ([`Built`]): the process
//! binaries build theirs here from the run folder, and `dmpc replay --machine` builds
//! the same machine again from the recording's [`crate::recorder::Record::Built`].

use super::{Agent, Coordinator, Plant};
use crate::recorder::Built;
use crate::{Failure, Result};
use dmpc_scenario::run_file::RunSettings;
use mpc::team_kind::{TeamKind, TrueTeam};

fn other(want: &'static str, built: &Built) -> Failure {
    Failure::WrongMachine {
        want,
        built: match built {
            Built::Agent { subsystem, .. } => format!("the agent of subsystem {subsystem}"),
            Built::Coordinator { .. } => "the coordinator".into(),
            Built::Plant { .. } => "the plant".into(),
        },
    }
}

/// The agent's machine, its solver's wall-clock budget set first: with offsets in
/// realtime the plan is due at p's application instant (its allowance t̄_p − t_p), else
/// `run.deadline_ms`. Only subsystem p's subproblem is built.
pub fn agent<K: TeamKind>(mut kind: K, run: &RunSettings, built: &Built) -> Result<Agent<K>> {
    let Built::Agent {
        subsystem,
        me,
        coordinator,
        earlier,
    } = built
    else {
        return Err(other("an agent", built));
    };
    let timing = kind.timing();
    kind.set_deadline(crate::agent_deadline_s(&timing, run, *subsystem));
    Agent::new(kind, *subsystem, run, *me, *coordinator, earlier.clone())
}

/// The coordinator's machine; a restarted one publishes the plans that counted in its
/// predecessor's recording as it resumes.
pub fn coordinator<K: TeamKind>(
    kind: K,
    run: &RunSettings,
    built: &Built,
) -> Result<Coordinator<K>> {
    let Built::Coordinator {
        me,
        launched,
        earlier,
    } = built
    else {
        return Err(other("coordinator", built));
    };
    Ok(Coordinator::new(kind, run, *me, launched.clone()).with_earlier(earlier.clone()))
}

/// The plant's machine; `Err(reason)` when the world cannot run on the run's clock.
pub fn plant<T: TrueTeam>(world: T, run: &RunSettings, built: &Built) -> Result<Plant<T>> {
    let Built::Plant { me } = built else {
        return Err(other("plant", built));
    };
    Plant::new(world, run, *me).map_err(Failure::Unsupported)
}
