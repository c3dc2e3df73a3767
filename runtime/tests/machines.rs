//! The protocol's state machines fed input sequences by hand, their outputs checked:
//! no process, no simulator, no clock (time is a value).

use dmpc_protocol::{SOURCE_AGENT, SOURCE_COORDINATOR, STATUS_CONTINUATION, STATUS_STAND_IN};
use dmpc_runtime::events::Event;
use dmpc_runtime::machine::{
    Agent, Command, Commit, Control, Coordinator, Hello, Input, Launched, Machine, Msg, Nanos,
    Output, Peer, Plant,
};
use dmpc_runtime::wire::Measurement;
use dmpc_runtime::{with_team, Failure, Result, WithTeam};
use dmpc_scenario::run_file::{Clock, RunSettings};
use dmpc_scenario::RunOverrides;
use mpc::team_kind::{TeamKind, TrueTeam};
use std::path::PathBuf;

const MS: Nanos = 1_000_000;
const PLANT: Peer = Peer { pid: 10, host: 0 };
const COORD: Peer = Peer { pid: 11, host: 0 };

fn agent_peer(p: usize) -> Peer {
    Peer {
        pid: 20 + p as u32,
        host: 0,
    }
}

/// Runs `body` with the two masses of Section 4.5 (lockstep).
fn two_mass<V: WithTeam>(v: V) -> V::Out {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/two-mass.toml");
    let overrides = RunOverrides {
        clock: Some(Clock::Lockstep),
        steps: Some(5),
        pace_ms: Some(0.0),
        ..RunOverrides::default()
    };
    let team = dmpc_scenario::load_team_run(&path, &overrides).unwrap();
    with_team(&team, v).unwrap()
}

fn sent(out: &[Output]) -> Vec<&Msg> {
    out.iter()
        .filter_map(|o| match o {
            Output::Send(m) => Some(m),
            _ => None,
        })
        .collect()
}

fn logged(out: &[Output]) -> Vec<&Event> {
    out.iter()
        .filter_map(|o| match o {
            Output::Log(e) => Some(e),
            _ => None,
        })
        .collect()
}

fn stopped(out: &[Output]) -> Option<&Option<Failure>> {
    out.iter().find_map(|o| match o {
        Output::Stop(f) => Some(f),
        _ => None,
    })
}

/// Feeds `msgs` to `m` at `now` and polls it; messages come back stamped.
fn feed(m: &mut dyn Machine, now: Nanos, msgs: Vec<Msg>) -> Vec<Output> {
    for msg in msgs {
        m.input(now, Input::Received(msg));
    }
    let mut out = m.poll(now);
    for o in &mut out {
        if let Output::Send(msg) = o {
            msg.stamp(now, 0);
        }
    }
    out
}

fn messages(out: &[Output]) -> Vec<Msg> {
    sent(out).into_iter().cloned().collect()
}

fn hello_of_agent(p: usize) -> Msg {
    Msg::Hello(Hello {
        role: dmpc_protocol::ROLE_AGENT,
        subsystem: p,
        peer: agent_peer(p),
        started: None,
    })
}

fn plant_hello(started: Option<u64>) -> Msg {
    Msg::Hello(Hello {
        role: dmpc_protocol::ROLE_PLANT,
        subsystem: 0,
        peer: PLANT,
        started,
    })
}

/// The plant's hello (`started`: the step of a run already going) and every agent's.
fn everyones_hellos(np: usize, started: Option<u64>) -> Vec<Msg> {
    std::iter::once(plant_hello(started))
        .chain((0..np).map(hello_of_agent))
        .collect()
}

/// The plant's measurements of step 0 (it starts when the coordinator says so).
fn step0_measurements<T: TrueTeam>(world: T, run: &RunSettings) -> Vec<Msg> {
    let mut plant = Plant::new(world, run, PLANT).unwrap();
    feed(&mut plant, 0, vec![]);
    let out = feed(
        &mut plant,
        MS,
        vec![Msg::Control(Control::Start { coordinator: COORD })],
    );
    messages(&out)
        .into_iter()
        .filter(|m| matches!(m, Msg::Measurement { .. }))
        .collect()
}

/// A coordinator connected and through step 0; returns it with the step-0 outputs.
fn coordinator_at_step_1<K: TeamKind, T: TrueTeam>(
    kind: K,
    world: T,
    run: &RunSettings,
) -> (Coordinator<K>, Vec<Output>) {
    let np = kind.size();
    let mut c = Coordinator::new(kind, run, COORD, None);
    let out = feed(&mut c, 0, everyones_hellos(np, None));
    assert!(
        sent(&out).iter().any(|m| matches!(
            m,
            Msg::Control(Control::Start { coordinator }) if *coordinator == COORD
        )),
        "the start once everyone said hello"
    );
    let out = feed(&mut c, MS, step0_measurements(world, run));
    (c, out)
}

#[test]
fn the_coordinator_starts_only_when_everyone_said_hello_and_fails_the_start_after_the_timeout() {
    struct T;
    impl WithTeam for T {
        type Out = ();
        fn run<K: TeamKind, W: TrueTeam>(self, kind: K, _: W, run: &RunSettings) -> Result<()> {
            let mut c = Coordinator::new(kind, run, COORD, None);
            let out = feed(&mut c, 0, vec![plant_hello(None), hello_of_agent(0)]);
            assert!(!sent(&out)
                .iter()
                .any(|m| matches!(m, Msg::Control(Control::Start { .. }))));
            assert!(stopped(&out).is_none());
            let end = c.timer().expect("the startup timeout is armed");
            assert!(end >= (run.startup_timeout_s * 1e9) as Nanos);
            let out = feed(&mut c, end, vec![]);
            match stopped(&out) {
                Some(Some(Failure::Startup(why))) => {
                    assert!(why.contains("agents [1]"), "{why}")
                }
                other => panic!("expected a startup failure, got {other:?}"),
            }
            assert!(sent(&out)
                .iter()
                .any(|m| matches!(m, Msg::Control(Control::Shutdown { .. }))));
            Ok(())
        }
    }
    two_mass(T);
}

#[test]
fn step_0_publishes_the_initial_plans_with_their_commands_and_commits_them() {
    struct T;
    impl WithTeam for T {
        type Out = ();
        fn run<K: TeamKind, W: TrueTeam>(self, kind: K, world: W, run: &RunSettings) -> Result<()> {
            let np = kind.size();
            let (_, out) = coordinator_at_step_1(kind, world, run);
            let msgs = sent(&out);
            let plans = msgs
                .iter()
                .filter(|m| matches!(m, Msg::Plan(c) if c.header.source == SOURCE_COORDINATOR))
                .count();
            let commands = msgs
                .iter()
                .filter(|m| matches!(m, Msg::Command(c) if c.source == SOURCE_COORDINATOR))
                .count();
            assert_eq!((plans, commands), (np, np));
            let commit = msgs.iter().find_map(|m| match m {
                Msg::Commit(c) => Some(c.clone()),
                _ => None,
            });
            assert_eq!(
                commit,
                Some(Commit {
                    step: 0,
                    sources: vec![SOURCE_COORDINATOR; np]
                })
            );
            assert!(logged(&out)
                .iter()
                .any(|e| matches!(e, Event::Initial { .. })));
            Ok(())
        }
    }
    two_mass(T);
}

/// The plant's measurements of step 1, after it applied step 0's commands.
fn step1_measurements<T: TrueTeam>(world: T, run: &RunSettings, step0: &[Output]) -> Vec<Msg> {
    let mut plant = Plant::new(world, run, PLANT).unwrap();
    feed(&mut plant, 0, vec![]);
    feed(
        &mut plant,
        MS,
        vec![Msg::Control(Control::Start { coordinator: COORD })],
    );
    let out = feed(&mut plant, 2 * MS, messages(step0));
    messages(&out)
        .into_iter()
        .filter(|m| matches!(m, Msg::Measurement { m, .. } if m.step == 1))
        .collect()
}

#[test]
fn a_token_unanswered_by_its_deadline_gets_the_stand_in_and_the_token_moves_on() {
    struct T;
    impl WithTeam for T {
        type Out = ();
        fn run<K: TeamKind, W: TrueTeam>(self, kind: K, world: W, run: &RunSettings) -> Result<()> {
            let order = kind.timing().order;
            let (mut c, step0) = coordinator_at_step_1(kind, world.clone(), run);
            let t1 = 3 * MS;
            let out = feed(&mut c, t1, step1_measurements(world, run, &step0));
            let token = sent(&out).iter().find_map(|m| match m {
                Msg::Token(t) => Some(t.clone()),
                _ => None,
            });
            let token = token.expect("the token goes out at step 1");
            assert_eq!((token.step, token.holder, token.position), (1, order[0], 0));
            // the token names the initial plans
            assert!(token.use_step.iter().all(|&s| s == 0));
            assert!(token.use_source.iter().all(|&s| s == SOURCE_COORDINATOR));
            let deadline = c.timer().expect("the deadline is armed");
            assert_eq!(deadline, t1 + (run.deadline_ms * 1e6) as Nanos);
            // nothing before the deadline
            assert!(sent(&feed(&mut c, deadline - 1, vec![])).is_empty());
            let out = feed(&mut c, deadline, vec![]);
            let events = logged(&out);
            assert!(events.iter().any(|e| matches!(e, Event::DeadlineMissed { step: 1, subsystem } if *subsystem == order[0])));
            assert!(events
                .iter()
                .any(|e| matches!(e, Event::Hop(h) if h.stand_in && h.status == STATUS_STAND_IN)));
            let msgs = sent(&out);
            assert!(msgs.iter().any(|m| matches!(m, Msg::Plan(p) if p.header.subsystem as usize == order[0] && p.header.status == STATUS_STAND_IN && p.header.source == SOURCE_COORDINATOR)));
            // the next token names the stand-in
            let next = msgs.iter().find_map(|m| match m {
                Msg::Token(t) => Some(t.clone()),
                _ => None,
            });
            let next = next.expect("the token moves on");
            assert_eq!(next.holder, order[1]);
            assert_eq!(next.use_step[order[0]], 1);
            assert_eq!(next.use_source[order[0]], SOURCE_COORDINATOR);
            // the stand-in is on disk before the step goes on
            assert!(out.iter().any(|o| matches!(o, Output::Flush)));
            Ok(())
        }
    }
    two_mass(T);
}

#[test]
fn an_agent_seen_gone_is_stood_in_for_at_once_and_gets_no_more_tokens() {
    struct T;
    impl WithTeam for T {
        type Out = ();
        fn run<K: TeamKind, W: TrueTeam>(self, kind: K, world: W, run: &RunSettings) -> Result<()> {
            let order = kind.timing().order;
            let (mut c, step0) = coordinator_at_step_1(kind, world.clone(), run);
            feed(&mut c, 3 * MS, step1_measurements(world, run, &step0));
            c.input(4 * MS, Input::Gone(agent_peer(order[0])));
            let out = feed(&mut c, 4 * MS, vec![]);
            assert!(logged(&out).iter().any(
                |e| matches!(e, Event::AgentDead { step: 1, subsystem } if *subsystem == order[0])
            ));
            assert!(sent(&out)
                .iter()
                .any(|m| matches!(m, Msg::Token(t) if t.holder == order[1])));
            Ok(())
        }
    }
    two_mass(T);
}

#[test]
fn a_measurement_of_the_wrong_dimensions_stops_the_coordinator_with_a_message() {
    struct T;
    impl WithTeam for T {
        type Out = ();
        fn run<K: TeamKind, W: TrueTeam>(self, kind: K, _: W, run: &RunSettings) -> Result<()> {
            let np = kind.size();
            let mut c = Coordinator::new(kind, run, COORD, None);
            feed(&mut c, 0, everyones_hellos(np, None));
            let bad = Measurement {
                step: 0,
                measured_ns: 0,
                z: nalgebra::DVector::zeros(7),
                u_in_force: nalgebra::DVector::zeros(1),
                irregular: false,
                coordinated: true,
                sequencer: COORD.pid,
            };
            let out = feed(
                &mut c,
                MS,
                vec![Msg::Measurement {
                    subsystem: 0,
                    m: bad,
                }],
            );
            match stopped(&out) {
                Some(Some(Failure::MeasurementDims {
                    subsystem: 0,
                    got,
                    expected,
                    ..
                })) => assert_ne!(got, expected),
                other => panic!("expected a dimension failure, got {other:?}"),
            }
            Ok(())
        }
    }
    two_mass(T);
}

#[test]
fn a_dead_launched_process_fails_the_start_after_the_grace_naming_it() {
    struct T;
    impl WithTeam for T {
        type Out = ();
        fn run<K: TeamKind, W: TrueTeam>(self, kind: K, _: W, run: &RunSettings) -> Result<()> {
            let np = kind.size();
            let launched = Launched {
                plant: Some(PLANT),
                agents: (0..np).map(|q| Some(agent_peer(q))).collect(),
            };
            let mut c = Coordinator::new(kind, run, COORD, Some(launched));
            let out = feed(&mut c, 0, vec![plant_hello(None), hello_of_agent(0)]);
            let watched: Vec<Peer> = out
                .iter()
                .filter_map(|o| match o {
                    Output::Watch(p) => Some(*p),
                    _ => None,
                })
                .collect();
            assert!(watched.contains(&agent_peer(1)));
            c.input(MS, Input::Gone(agent_peer(1)));
            assert!(
                stopped(&feed(&mut c, MS, vec![])).is_none(),
                "not before the grace"
            );
            let t = c.timer().unwrap();
            assert_eq!(
                t,
                MS + dmpc_runtime::machine::coordinator::DEAD_AT_STARTUP_GRACE
            );
            match stopped(&feed(&mut c, t, vec![])) {
                Some(Some(Failure::Startup(why))) => {
                    assert!(
                        why.contains("agent-1 (pid 21) exited before connecting"),
                        "{why}"
                    )
                }
                other => panic!("expected a startup failure, got {other:?}"),
            }
            Ok(())
        }
    }
    two_mass(T);
}

#[test]
fn an_agent_says_hello_then_stops_on_shutdown() {
    struct T;
    impl WithTeam for T {
        type Out = ();
        fn run<K: TeamKind, W: TrueTeam>(self, kind: K, _: W, run: &RunSettings) -> Result<()> {
            let mut a = Agent::new(kind, 1, run, agent_peer(1), Some(COORD), None)?;
            let out = feed(&mut a, 0, vec![]);
            assert!(sent(&out).iter().any(
                |m| matches!(m, Msg::Hello(h) if h.subsystem == 1 && h.peer == agent_peer(1))
            ));
            assert!(out
                .iter()
                .any(|o| matches!(o, Output::Watch(p) if *p == COORD)));
            assert_eq!(a.timer(), Some(dmpc_runtime::machine::agent::HEARTBEAT));
            let out = feed(
                &mut a,
                MS,
                vec![Msg::Control(Control::Shutdown { step: 3 })],
            );
            assert!(logged(&out)
                .iter()
                .any(|e| matches!(e, Event::Shutdown { .. })));
            assert!(matches!(stopped(&out), Some(None)));
            assert!(a.stopped());
            Ok(())
        }
    }
    two_mass(T);
}

#[test]
fn an_agent_without_its_measurement_holds_the_token_then_skips_the_turn() {
    struct T;
    impl WithTeam for T {
        type Out = ();
        fn run<K: TeamKind, W: TrueTeam>(self, kind: K, _: W, run: &RunSettings) -> Result<()> {
            let np = kind.size();
            let mut a = Agent::new(kind, 0, run, agent_peer(0), Some(COORD), None)?;
            feed(&mut a, 0, vec![]);
            let token = dmpc_runtime::wire::Token {
                step: 1,
                sent_ns: MS,
                host: 0,
                holder: 0,
                position: 0,
                order: (0..np).collect(),
                use_step: vec![0; np],
                use_source: vec![SOURCE_COORDINATOR; np],
            };
            let out = feed(&mut a, MS, vec![Msg::Token(token)]);
            assert!(
                logged(&out).is_empty(),
                "held, not skipped: {:?}",
                logged(&out)
            );
            let patience = (run.deadline_ms * 1e6) as Nanos;
            assert!(a.timer().unwrap() <= MS + patience);
            let out = feed(&mut a, MS + patience, vec![]);
            assert!(logged(&out).iter().any(|e| matches!(e, Event::Skip { step: 1, subsystem: 0, reason } if reason.contains("no measurement"))));
            assert!(sent(&out)
                .iter()
                .all(|m| !matches!(m, Msg::Plan(_) | Msg::Command(_))));
            Ok(())
        }
    }
    two_mass(T);
}

#[test]
fn without_a_coordinator_an_agent_flies_its_continuation_from_the_initial_plan() {
    struct T;
    impl WithTeam for T {
        type Out = ();
        fn run<K: TeamKind, W: TrueTeam>(self, kind: K, world: W, run: &RunSettings) -> Result<()> {
            let (_, step0) = coordinator_at_step_1(kind.clone(), world.clone(), run);
            let mut a = Agent::new(kind, 1, run, agent_peer(1), Some(COORD), None)?;
            feed(&mut a, 0, vec![]);
            // the initial plans, then step 1 measured without a coordinator
            let plans: Vec<Msg> = messages(&step0)
                .into_iter()
                .filter(|m| matches!(m, Msg::Plan(_)))
                .collect();
            feed(&mut a, MS, plans);
            let mut m1: Vec<Msg> = step1_measurements(world, run, &step0);
            for m in &mut m1 {
                if let Msg::Measurement { m, .. } = m {
                    m.coordinated = false;
                    m.sequencer = 0;
                }
            }
            let out = feed(&mut a, 2 * MS, m1);
            assert!(logged(&out).iter().any(|e| matches!(
                e,
                Event::Continued {
                    step: 1,
                    subsystem: 1,
                    none: false
                }
            )));
            let msgs = sent(&out);
            let plan_at = msgs.iter().position(|m| matches!(m, Msg::Plan(p) if p.header.step == 1 && p.header.status == STATUS_CONTINUATION && p.header.source == SOURCE_AGENT));
            let command_at = msgs
                .iter()
                .position(|m| matches!(m, Msg::Command(c) if c.step == 1 && c.subsystem == 1));
            // the plan before the command: when the plant moves on, every plan is out
            assert!(plan_at.unwrap() < command_at.unwrap());
            // kept, where a restart finds it, before it is sent: the plan sent
            let keep = out
                .iter()
                .position(|o| matches!(o, Output::Keep(m) if m.step == 1 && m.status == STATUS_CONTINUATION))
                .unwrap();
            let send = out
                .iter()
                .position(|o| matches!(o, Output::Send(Msg::Plan(_))))
                .unwrap();
            assert!(keep < send);
            Ok(())
        }
    }
    two_mass(T);
}

#[test]
fn the_plant_applies_a_step_only_once_committed_and_fails_on_a_committed_command_missing() {
    struct T;
    impl WithTeam for T {
        type Out = ();
        fn run<K: TeamKind, W: TrueTeam>(self, kind: K, world: W, run: &RunSettings) -> Result<()> {
            let np = kind.size();
            let mut plant = Plant::new(world, run, PLANT).unwrap();
            let out = feed(&mut plant, 0, vec![]);
            assert!(sent(&out)
                .iter()
                .any(|m| matches!(m, Msg::Hello(h) if h.started.is_none())));
            let out = feed(
                &mut plant,
                MS,
                vec![Msg::Control(Control::Start { coordinator: COORD })],
            );
            assert_eq!(
                sent(&out)
                    .iter()
                    .filter(
                        |m| matches!(m, Msg::Measurement { m, .. } if m.step == 0 && m.coordinated)
                    )
                    .count(),
                np
            );
            let u = nalgebra::DVector::zeros(1);
            let command = |q: usize| {
                Msg::Command(Command {
                    step: 0,
                    subsystem: q,
                    source: SOURCE_AGENT,
                    u: u.clone(),
                    leaves: false,
                    sent_ns: MS,
                    host: 0,
                })
            };
            // commands without their commit: nothing moves
            let out = feed(&mut plant, 2 * MS, (0..np).map(command).collect());
            assert!(sent(&out).is_empty());
            // the commit names the coordinator's for subsystem 0, which never came
            let mut sources = vec![SOURCE_AGENT; np];
            sources[0] = SOURCE_COORDINATOR;
            let out = feed(
                &mut plant,
                3 * MS,
                vec![Msg::Commit(Commit { step: 0, sources })],
            );
            match stopped(&out) {
                Some(Some(f @ Failure::NoCommand { subsystem: 0, .. })) => {
                    assert!(f.to_string().contains("no command for subsystem 0"), "{f}")
                }
                other => panic!("expected a missing command, got {other:?}"),
            }
            Ok(())
        }
    }
    two_mass(T);
}

#[test]
fn a_plant_that_loses_its_coordinator_flies_on_the_agents_commands() {
    struct T;
    impl WithTeam for T {
        type Out = ();
        fn run<K: TeamKind, W: TrueTeam>(self, kind: K, world: W, run: &RunSettings) -> Result<()> {
            let np = kind.size();
            let mut plant = Plant::new(world, run, PLANT).unwrap();
            feed(&mut plant, 0, vec![]);
            feed(
                &mut plant,
                MS,
                vec![Msg::Control(Control::Start { coordinator: COORD })],
            );
            let command = |k: u64, q: usize| {
                Msg::Command(Command {
                    step: k,
                    subsystem: q,
                    source: SOURCE_AGENT,
                    u: nalgebra::DVector::zeros(1),
                    leaves: false,
                    sent_ns: MS,
                    host: 0,
                })
            };
            let mut msgs: Vec<Msg> = (0..np).map(|q| command(0, q)).collect();
            msgs.push(Msg::Commit(Commit {
                step: 0,
                sources: vec![SOURCE_AGENT; np],
            }));
            let out = feed(&mut plant, 2 * MS, msgs);
            assert!(sent(&out)
                .iter()
                .any(|m| matches!(m, Msg::Measurement { m, .. } if m.step == 1 && m.coordinated)));
            // step 1: the coordinator dies; the plant flies on the agents' commands
            plant.input(3 * MS, Input::Gone(COORD));
            let out = feed(&mut plant, 3 * MS, vec![]);
            assert!(logged(&out)
                .iter()
                .any(|e| matches!(e, Event::CoordinatorLost { step: 1, .. })));
            let out = feed(&mut plant, 4 * MS, (0..np).map(|q| command(1, q)).collect());
            let measured: Vec<&Measurement> = sent(&out)
                .into_iter()
                .filter_map(|m| match m {
                    Msg::Measurement { m, .. } => Some(m),
                    _ => None,
                })
                .collect();
            assert_eq!(measured.len(), np);
            assert!(measured
                .iter()
                .all(|m| m.step == 2 && !m.coordinated && m.sequencer == 0));
            // and says hello with the step, for a coordinator that restarts
            assert!(sent(&out)
                .iter()
                .any(|m| matches!(m, Msg::Hello(h) if h.started == Some(2))));
            Ok(())
        }
    }
    two_mass(T);
}

/// A restarted coordinator (the plant says the run has started) seeded with the plans
/// that counted in its predecessor's recording publishes them again as it asks to
/// resume: an agent cut off from the team while its predecessor stood in for it has not
/// had them, and its continuation needs the plan of the step before.
#[test]
fn a_restarted_coordinator_publishes_the_plans_that_counted_as_it_resumes() {
    struct T;
    impl WithTeam for T {
        type Out = ();
        fn run<K: TeamKind, W: TrueTeam>(self, kind: K, world: W, run: &RunSettings) -> Result<()> {
            let np = kind.size();
            let (_, step0) = coordinator_at_step_1(kind.clone(), world, run);
            let earlier: Vec<Option<dmpc_runtime::recorder::PlanMsg>> = (0..np)
                .map(|q| {
                    messages(&step0).into_iter().find_map(|m| match m {
                        Msg::Plan(c) if c.header.subsystem as usize == q => {
                            Some(dmpc_runtime::recorder::PlanMsg::of(&c.header, &c.payload))
                        }
                        _ => None,
                    })
                })
                .collect();
            assert!(
                earlier.iter().all(Option::is_some),
                "step 0 plans every subsystem"
            );
            let restarted = Peer { pid: 12, host: 0 };
            let mut c = Coordinator::new(kind, run, restarted, None).with_earlier(earlier.clone());
            let out = feed(&mut c, 0, everyones_hellos(np, Some(3)));
            let msgs = sent(&out);
            assert!(msgs.iter().any(|m| matches!(
                m,
                Msg::Control(Control::Resume { coordinator, .. }) if *coordinator == restarted
            )));
            for m in earlier.into_iter().flatten() {
                assert!(
                    msgs.iter().any(|s| matches!(
                        s,
                        Msg::Plan(c) if dmpc_runtime::recorder::PlanMsg::of(&c.header, &c.payload) == m
                    )),
                    "the plan of subsystem {} at step {} is published again",
                    m.subsystem,
                    m.step
                );
            }
            // published once: a later resume has nothing more to send of them
            let again = feed(&mut c, 10 * MS, vec![]);
            assert!(!sent(&again).iter().any(|m| matches!(m, Msg::Plan(_))));
            Ok(())
        }
    }
    two_mass(T);
}
