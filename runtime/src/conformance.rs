//! The trait-level conformance suite of team kinds, in the style of iceoryx2's
//! `conformance-tests`: one generic body per property a kind must have for the runtime
//! to serve it, and [`kind_conformance!`](crate::kind_conformance) to instantiate every
//! body as a `#[test]` for one kind. Every shipped kind runs it
//! (`runtime/tests/kinds.rs`), and so does the example kind `runtime/examples/platoon.rs`.
//!
//! - [`wire_round_trips`]: a plan encoded into a plan message, read in place and decoded
//!   is the plan the sender had, bit for bit. What the others read of it (`decode_shared`)
//!   equals what the sender shares.
//! - [`stand_ins_are_feasible`]: after one step under a disturbance from W, every
//!   subsystem's stand-in from its previous plan exists. That is the candidate (4.39) that
//!   Theorem 4.1 makes feasible. The continuation exists too.
//! - [`digests_are_deterministic`]: two lockstep runs with one seed have one state digest,
//!   and another seed gives another.
//! - [`reports_read_back`]: the kind's referee reports (per step and totals) are JSON
//!   objects that read back as what was logged.

use crate::convert::{plan_copy, view, PlanMeta};
use crate::sim::lockstep;
use mpc::team_kind::{Held, KindReport, Others, TeamKind, TrueTeam};
use nalgebra::DVector;
use rand::SeedableRng;
use std::fmt::Debug;

/// Every subsystem's accepted plan, `None` for those without one.
type HeldPlans<K> = Vec<Option<Held<<K as mpc::team_kind::Team>::Plan>>>;

/// Algorithm 4.1 step 1 on the true team's measurements of step 0: the order, the
/// estimates and the initial plans (every subsystem scheduled at step 0).
fn step_zero<K: TeamKind, T: TrueTeam>(
    kind: &mut K,
    world: &mut T,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> (Vec<usize>, Vec<DVector<f64>>, HeldPlans<K>) {
    kind.sync_to(0).expect("the changes of step 0 apply");
    let scheduled = world.begin_step(0, rng).expect("the plant begins step 0");
    let states = estimates(kind, world, 0);
    let order = kind
        .schedule(0, Some(&states))
        .expect("step 0 has a schedule");
    assert_eq!(
        sorted(&order),
        sorted(&scheduled),
        "the planners and the plant schedule the same subsystems at step 0"
    );
    let init = kind
        .initial_plans(&order, &states)
        .expect("the initial plans exist");
    let mut held = vec![None; kind.size()];
    for (p, plan) in init.plans {
        kind.adopted(0, p, &plan);
        held[p] = Some(Held {
            plan,
            from: states[p].clone(),
        });
    }
    (order, states, held)
}

fn sorted(v: &[usize]) -> Vec<usize> {
    let mut v = v.to_vec();
    v.sort_unstable();
    v
}

fn estimates<K: TeamKind, T: TrueTeam>(kind: &K, world: &mut T, k: usize) -> Vec<DVector<f64>> {
    (0..kind.size())
        .map(|p| {
            let m = world.measure(k, p).expect("a measurement");
            kind.estimate(p, &m.z, &m.u_in_force)
        })
        .collect()
}

/// The plan message of p's plan, read in place as the receivers read it.
fn through_the_wire<K: TeamKind, R>(
    kind: &K,
    p: usize,
    held: &Held<K::Plan>,
    read: impl FnOnce(&mpc::team_kind::PlanView<'_>) -> R,
) -> (mpc::team_kind::PlanRecord, R) {
    let record = kind.encode(p, &held.plan, &held.from);
    let meta = PlanMeta {
        step: 0,
        subsystem: p as u32,
        source: 0,
        status: 0,
        token_sent_ns: 0,
        woke_ns: 0,
        solve_ns: 0,
    };
    let copy = plan_copy(meta, &record);
    let v = view(&copy.header, &copy.payload).expect("a plan message reads back");
    let out = read(&v);
    (record, out)
}

fn bits(r: &mpc::team_kind::PlanRecord) -> Vec<u64> {
    let mut v = vec![r.nx as u64, r.nu as u64, r.arrival as u64, r.cost.to_bits()];
    for part in [&r.from, &r.x, &r.u, &r.shared] {
        v.push(part.len() as u64);
        v.extend(part.iter().map(|x| x.to_bits()));
    }
    v.extend(r.rows.iter().map(|&x| u64::from(x)));
    v
}

/// Encode → message → decode gives the sender's plan bit for bit, and `decode_shared`
/// gives what the sender shares.
pub fn wire_round_trips<K: TeamKind, T: TrueTeam>(mut kind: K, mut world: T)
where
    K::Shared: PartialEq + Debug,
{
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let (_, _, held) = step_zero(&mut kind, &mut world, &mut rng);
    let mut checked = 0;
    for (p, h) in held.iter().enumerate() {
        let Some(h) = h else { continue };
        let (record, (decoded, shared)) = through_the_wire(&kind, p, h, |v| {
            (
                kind.decode(p, v).expect("the plan decodes"),
                kind.decode_shared(p, v).expect("the shared part decodes"),
            )
        });
        let again = kind.encode(p, &decoded, &h.from);
        assert_eq!(
            bits(&record),
            bits(&again),
            "{}: subsystem {p}'s plan changed on the wire",
            kind.name()
        );
        assert_eq!(
            shared,
            kind.share(p, &h.plan),
            "{}: subsystem {p}: what the others read differs from what it shares",
            kind.name()
        );
        checked += 1;
    }
    assert!(checked > 0, "{}: no initial plan to check", kind.name());
}

/// After step 0 is flown under a disturbance from W, every subsystem scheduled at
/// step 1 has a stand-in from its previous plan, checked against its subproblem with
/// the others' plans (the earlier ones' stand-ins, the later ones' previous plans), and
/// a continuation.
pub fn stand_ins_are_feasible<K: TeamKind, T: TrueTeam>(mut kind: K, mut world: T) {
    for seed in 0..4 {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let (mut k0, mut w0) = (kind.clone(), world.clone());
        let (_, _, held) = step_zero(&mut k0, &mut w0, &mut rng);
        for (p, h) in held.iter().enumerate() {
            if let Some(h) = h {
                let u = k0.command(0, p, h);
                w0.settle(0, p, Some(&u), 0.0, k0.leaves(&h.plan))
                    .expect("step 0 settles");
            }
        }
        let r = w0.referee(0).expect("step 0 is refereed");
        assert!(
            !r.violated,
            "{}: step 0 violated a true constraint",
            k0.name()
        );
        let scheduled = w0.begin_step(1, &mut rng).expect("the plant begins step 1");
        if scheduled.is_empty() {
            continue; // the mission ended at once
        }
        k0.sync_to(1).expect("the changes of step 1 apply");
        let states = estimates(&k0, &mut w0, 1);
        let order = k0
            .schedule(1, Some(&states))
            .expect("step 1 has a schedule");
        let mut shared: Vec<Option<K::Shared>> = held
            .iter()
            .enumerate()
            .map(|(q, h)| h.as_ref().map(|h| k0.share(q, &h.plan)))
            .collect();
        for (i, &p) in order.iter().enumerate() {
            let refs: Vec<Option<&K::Shared>> = (0..k0.size())
                .map(|q| shared[q].as_ref().filter(|_| q != p))
                .collect();
            let others = Others {
                order: &order,
                position: i,
                plans: &refs,
            };
            let previous = held[p].as_ref();
            let stand_in = k0
                .stand_in(p, &states[p], &others, previous)
                .expect("the stand-in check runs");
            let Some(plan) = stand_in else {
                panic!(
                    "{} (seed {seed}): subsystem {p} has no feasible stand-in at step 1",
                    k0.name()
                );
            };
            if let Some(previous) = previous {
                let c = k0
                    .continuation(p, &states[p], previous)
                    .expect("the continuation runs");
                assert!(
                    c.is_some(),
                    "{}: subsystem {p} has no continuation",
                    k0.name()
                );
            }
            shared[p] = Some(k0.share(p, &plan));
        }
    }
    let _ = (&mut kind, &mut world);
}

/// One seed, one digest; another seed, another digest (the disturbances reach the states).
pub fn digests_are_deterministic<K: TeamKind, T: TrueTeam>(kind: K, world: T) {
    let run = |seed| lockstep(&kind, &world, 6, seed).expect("the lockstep run");
    let (a, b, c) = (run(11), run(11), run(12));
    assert_eq!(a.digest, b.digest, "{}: one seed, two digests", kind.name());
    assert_eq!(a.states, b.states, "{}: one seed, two runs", kind.name());
    assert_ne!(a.digest, c.digest, "{}: two seeds, one digest", kind.name());
    assert_eq!(a.violations, 0, "{}: a true violation", kind.name());
}

/// The referee's reports are JSON objects (what the logs carry) that read back equal.
pub fn reports_read_back<K: TeamKind, T: TrueTeam>(kind: K, world: T) {
    let mut w = world.clone();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut k = kind.clone();
    let (_, _, held) = step_zero(&mut k, &mut w, &mut rng);
    for (p, h) in held.iter().enumerate() {
        if let Some(h) = h {
            w.settle(0, p, Some(&k.command(0, p, h)), 0.0, false)
                .expect("step 0 settles");
        }
    }
    let step = w.referee(0).expect("step 0 is refereed").kind;
    let summary = w.summary(1).kind;
    let as_object = |v: serde_json::Value, what: &str| match v {
        serde_json::Value::Object(m) => m,
        other => panic!(
            "{}: the {what} report is not a JSON object: {other}",
            kind.name()
        ),
    };
    let s = as_object(serde_json::to_value(&step).expect("serializes"), "step");
    let back: <T::Report as KindReport>::Step =
        serde_json::from_value(serde_json::Value::Object(s)).expect("the step report reads back");
    assert_eq!(back, step, "{}: the step report changed", kind.name());
    let m = as_object(
        serde_json::to_value(&summary).expect("serializes"),
        "summary",
    );
    let back: <T::Report as KindReport>::Summary =
        serde_json::from_value(serde_json::Value::Object(m)).expect("the summary reads back");
    assert_eq!(back, summary, "{}: the summary changed", kind.name());
}

/// Every body of [`crate::conformance`] as a `#[test]` in a module `$name`, for the kind
/// and true team `$build()` returns:
///
/// ```ignore
/// dmpc_runtime::kind_conformance!(platoon, || platoon(3));
/// ```
#[macro_export]
macro_rules! kind_conformance {
    ($name:ident, $build:expr) => {
        mod $name {
            #[allow(unused_imports)]
            use super::*;
            #[test]
            fn wire_round_trips() {
                let (k, w) = ($build)();
                $crate::conformance::wire_round_trips(k, w);
            }
            #[test]
            fn stand_ins_are_feasible() {
                let (k, w) = ($build)();
                $crate::conformance::stand_ins_are_feasible(k, w);
            }
            #[test]
            fn digests_are_deterministic() {
                let (k, w) = ($build)();
                $crate::conformance::digests_are_deterministic(k, w);
            }
            #[test]
            fn reports_read_back() {
                let (k, w) = ($build)();
                $crate::conformance::reports_read_back(k, w);
            }
        }
    };
}
