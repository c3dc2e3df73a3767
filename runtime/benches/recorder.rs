//! The flight recorder's cost per agent turn (issue 16: recording costs at most 2 % of
//! the step time). One six-mass agent turn: the token, the measurement and the 10-step
//! plan of a 2-state mass with its shared rows (the plans it was named are in the
//! coordinator's recording).

use criterion::{criterion_group, criterion_main, Criterion};
use dmpc_runtime::recorder::{PlanMsg, Record, Recorder, Turn};
use mpc::team_kind::SolveDetail;

fn plan(q: u32, n: usize) -> PlanMsg {
    PlanMsg {
        step: 7,
        subsystem: q,
        source: 0,
        status: 0,
        nx: 2,
        nu: 1,
        nstates: 12,
        ninputs: 11,
        nrows: 7,
        nshared: 7 * 13,
        arrival: 0,
        cost: 0.25,
        payload: (0..n).map(|i| (i as f64 * 0.37).sin()).collect(),
    }
}

fn turn() -> Record {
    let n = 2 + 24 + 11 + 7 + 91;
    Record::Turn(Box::new(Turn {
        step: 7,
        order: (0..6).collect(),
        position: 2,
        use_step: vec![7, 7, 6, 6, 6, 6],
        use_source: vec![0; 6],
        z: vec![0.1, -0.02],
        u_in_force: vec![0.3],
        own: None,
        sent: plan(2, n),
        command: Some(vec![0.31]),
        fallback: false,
        detail: SolveDetail {
            solver: "solved".into(),
            ..SolveDetail::default()
        },
    }))
}

fn bench(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("dmpc-bench-rec-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut rec = Recorder::open(&dir, "agent-2").unwrap();
    let r = turn();
    c.bench_function("record one six-mass agent turn (encode + write)", |b| {
        b.iter(|| rec.record(std::hint::black_box(&r)))
    });
    assert_eq!(rec.failed, 0);
    // what an agent's turn costs since issue 34: the frame on disk at once (a restart
    // while no coordinator runs continues from it), one write per turn
    c.bench_function(
        "record and flush one six-mass agent turn (encode + one write)",
        |b| {
            b.iter(|| {
                rec.record(std::hint::black_box(&r));
                rec.flush()
            })
        },
    );
    assert_eq!(rec.failed, 0);
    let mut buf = Vec::with_capacity(16384);
    c.bench_function(
        "encode one six-mass agent turn (bincode 2, no write)",
        |b| {
            b.iter(|| {
                buf.clear();
                bincode::serde::encode_into_std_write(
                    std::hint::black_box(&r),
                    &mut buf,
                    bincode::config::standard(),
                )
                .unwrap()
            })
        },
    );
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, bench);
criterion_main!(benches);
