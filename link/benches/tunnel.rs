//! One-way latency on loopback (round trip / 2) of a plan-sized message (header + 64
//! f64), in one run, three ways:
//! - `tunnel`: two iceoryx2 domains joined by two `HostLink`s (iceoryx2's tunnel over
//!   Zenoh), each side woken by the link's `EVENT_RELAYED`, as a split run's hops;
//! - `zenoh`: raw Zenoh pub/sub between two peer sessions over TCP on 127.0.0.1 (what
//!   the tunnel is built on);
//! - `iceoryx2`: the same message within one domain (pub/sub + event), as a local hop.

use criterion::{criterion_group, criterion_main, Criterion};
use dmpc_link::{spawn_on_thread, zenoh_config};
use dmpc_protocol::messages::PlanHeader;
use dmpc_protocol::ports::{drain_slice, names, notify, send_slice, wait, WaitMode};
use dmpc_protocol::{ipc_config, Ports, RunDir, Sizes};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::Wait;

const LEN: usize = 64;

fn sizes() -> Sizes {
    Sizes::new(2, 20, 2, 1, 1)
}

/// Echoes `plan/0` as `plan/1` in domain `cfg`, woken on `coord`, waking `wake/0`.
fn echo(cfg: iceoryx2::config::Config, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let ports = Ports::new(&cfg, "echo", sizes()).unwrap();
        let sub = ports
            .slice_subscriber::<PlanHeader, f64>(&names::plan(0))
            .unwrap();
        let publ = ports
            .slice_publisher::<PlanHeader, f64>(&names::plan(1))
            .unwrap();
        let listener = ports.listener(names::COORD).unwrap();
        let notifier = ports.notifier(&names::wake(0)).unwrap();
        let mut ids = Vec::new();
        let mut got: Vec<(PlanHeader, Vec<f64>)> = Vec::new();
        while !stop.load(Ordering::Relaxed) {
            wait(
                &listener,
                WaitMode::Event,
                Duration::from_millis(20),
                &mut ids,
            )
            .unwrap();
            drain_slice(&sub, |h, s| got.push((*h, s.to_vec()))).unwrap();
            for (h, s) in got.drain(..) {
                send_slice(&publ, s.len(), |hh, ss| {
                    *hh = h;
                    ss.copy_from_slice(&s);
                })
                .unwrap();
                notify(&notifier, 1).unwrap();
            }
        }
    })
}

/// Round trips from domain `cfg` (plan/0 out, plan/1 back, woken on `wake/0`), one way
/// = half.
fn ping(cfg: &iceoryx2::config::Config, iters: u64) -> Duration {
    let ports = Ports::new(cfg, "ping", sizes()).unwrap();
    let publ = ports
        .slice_publisher::<PlanHeader, f64>(&names::plan(0))
        .unwrap();
    let sub = ports
        .slice_subscriber::<PlanHeader, f64>(&names::plan(1))
        .unwrap();
    // plans wake the agents (`wake/{p}`) and the coordinator where they arrive
    let listener = ports.listener(&names::wake(0)).unwrap();
    let notifier = ports.notifier(names::COORD).unwrap();
    let payload = vec![0.5; LEN];
    let mut ids = Vec::new();
    let mut total = Duration::ZERO;
    for i in 0..iters {
        let t0 = Instant::now();
        send_slice(&publ, LEN, |h, s| {
            h.step = i + 1;
            s.copy_from_slice(&payload);
        })
        .unwrap();
        notify(&notifier, 8).unwrap();
        let mut back = false;
        while !back {
            wait(
                &listener,
                WaitMode::Event,
                Duration::from_millis(200),
                &mut ids,
            )
            .unwrap();
            drain_slice(&sub, |h, _| back |= h.step == i + 1).unwrap();
        }
        total += t0.elapsed() / 2;
    }
    total
}

fn domain(
    tag: &str,
) -> (
    RunDir,
    iceoryx2::config::Config,
    dmpc_protocol::ports::RunServices,
) {
    let run = RunDir::new(&format!("bt{}{tag}", std::process::id())).unwrap();
    run.claim(std::process::id()).unwrap();
    let cfg = ipc_config(&run).unwrap();
    let services = Ports::new(&cfg, "launcher", sizes())
        .unwrap()
        .create_all()
        .unwrap();
    (run, cfg, services)
}

fn one_way(c: &mut Criterion) {
    let mut group = c.benchmark_group("one_way_latency");
    group
        .sample_size(30)
        .measurement_time(Duration::from_secs(6));

    // iceoryx2 within one domain
    {
        let (run, cfg, services) = domain("l");
        let stop = Arc::new(AtomicBool::new(false));
        let e = echo(cfg.clone(), stop.clone());
        std::thread::sleep(Duration::from_millis(100));
        group.bench_function("iceoryx2", |b| b.iter_custom(|n| ping(&cfg, n)));
        stop.store(true, Ordering::Relaxed);
        e.join().unwrap();
        drop(services);
        run.remove();
    }

    // the tunnel between two domains
    {
        // ports below Linux's ephemeral range (32768–60999)
        let port = 24000 + (std::process::id() % 4000) as u16;
        let (run_a, cfg_a, svc_a) = domain("a");
        let (run_b, cfg_b, svc_b) = domain("b");
        let ea: SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
        let eb: SocketAddr = format!("127.0.0.1:{}", port + 1).parse().unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let links = [
            spawn_on_thread(cfg_a.clone(), sizes(), "bench", "A", ea, eb, stop.clone()),
            spawn_on_thread(cfg_b.clone(), sizes(), "bench", "B", eb, ea, stop.clone()),
        ];
        let e = echo(cfg_b.clone(), stop.clone());
        // the bridges form within a few discovery periods
        std::thread::sleep(Duration::from_millis(1500));
        group.bench_function("tunnel", |b| b.iter_custom(|n| ping(&cfg_a, n)));
        stop.store(true, Ordering::Relaxed);
        e.join().unwrap();
        for l in links {
            l.join().unwrap().unwrap();
        }
        drop((svc_a, svc_b));
        run_a.remove();
        run_b.remove();
    }

    // raw Zenoh pub/sub between two peer sessions
    {
        let port = 28000 + (std::process::id() % 4000) as u16;
        let ea: SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
        let eb: SocketAddr = format!("127.0.0.1:{}", port + 1).parse().unwrap();
        let a = zenoh::open(zenoh_config(ea, &[eb]).unwrap())
            .wait()
            .unwrap();
        let b = zenoh::open(zenoh_config(eb, &[ea]).unwrap())
            .wait()
            .unwrap();
        let pong = b.declare_publisher("bench/pong").wait().unwrap();
        let _echo = b
            .declare_subscriber("bench/ping")
            .callback(move |s| {
                let _ = pong.put(s.payload().clone()).wait();
            })
            .wait()
            .unwrap();
        let (tx, rx) = std::sync::mpsc::channel::<()>();
        let _back = a
            .declare_subscriber("bench/pong")
            .callback(move |_| {
                let _ = tx.send(());
            })
            .wait()
            .unwrap();
        let publ = a.declare_publisher("bench/ping").wait().unwrap();
        let bytes = vec![0u8; LEN * 8 + 96];
        std::thread::sleep(Duration::from_millis(1000));
        group.bench_function("zenoh", |bch| {
            bch.iter_custom(|n| {
                let mut total = Duration::ZERO;
                for _ in 0..n {
                    let t0 = Instant::now();
                    publ.put(bytes.clone()).wait().unwrap();
                    rx.recv_timeout(Duration::from_secs(1)).unwrap();
                    total += t0.elapsed() / 2;
                }
                total
            })
        });
    }
    group.finish();
}

criterion_group!(benches, one_way);
criterion_main!(benches);
