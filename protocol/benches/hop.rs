//! Raw iceoryx2 event ping-pong between two threads, each with its own node, as the
//! reference for the runtime's token hop: half the round trip is the one-way figure the
//! coordinator → agent hop (`hop_latency_us` of a run) is compared with. Event-based
//! (blocking wait) and spinning (`try_wait` loop), as the agents' `--spin` option.

use criterion::{criterion_group, criterion_main, Criterion};
use dmpc_protocol::ports::{notify, wait, WaitMode};
use dmpc_protocol::{ipc_config, Ports, RunDir};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

fn pingpong(c: &mut Criterion) {
    let run = RunDir::new(&format!("bench{}", std::process::id())).unwrap();
    run.claim(std::process::id()).unwrap();
    let cfg = ipc_config(&run).unwrap();
    let mut group = c.benchmark_group("iceoryx2_event_round_trip");
    for (label, mode) in [("event", WaitMode::Event), ("spin", WaitMode::Spin)] {
        let stop = Arc::new(AtomicBool::new(false));
        let (cfg2, stop2) = (cfg.clone(), stop.clone());
        let ports = Ports::new(&cfg, "ping", dmpc_protocol::Sizes::new(2, 1, 1, 1, 1)).unwrap();
        let ping = ports.notifier("bench/ping").unwrap();
        let pong_l = ports.listener("bench/pong").unwrap();
        let echo = std::thread::spawn(move || {
            let ports =
                Ports::new(&cfg2, "pong", dmpc_protocol::Sizes::new(2, 1, 1, 1, 1)).unwrap();
            let ping_l = ports.listener("bench/ping").unwrap();
            let pong = ports.notifier("bench/pong").unwrap();
            let mut ids = Vec::new();
            while !stop2.load(Ordering::Relaxed) {
                wait(&ping_l, mode, Duration::from_millis(50), &mut ids).unwrap();
                if !ids.is_empty() {
                    notify(&pong, 1).unwrap();
                }
            }
        });
        std::thread::sleep(Duration::from_millis(100));
        let mut ids = Vec::new();
        group.bench_function(label, |b| {
            b.iter(|| {
                notify(&ping, 1).unwrap();
                loop {
                    wait(&pong_l, mode, Duration::from_millis(100), &mut ids).unwrap();
                    if !ids.is_empty() {
                        break;
                    }
                    notify(&ping, 1).unwrap();
                }
            })
        });
        stop.store(true, Ordering::Relaxed);
        echo.join().unwrap();
    }
    group.finish();
    run.remove();
}

criterion_group!(benches, pingpong);
criterion_main!(benches);
