//! Two iceoryx2 domains on this machine (separate roots and prefixes: nothing shared in
//! memory) joined by two `HostLink`s over Zenoh on 127.0.0.1: a plan published in one
//! arrives, bit for bit, in the other, and the answer comes back, each woken by the
//! link's `EVENT_RELAYED`.

mod common;

use common::{sizes, TwoDomains};
use dmpc_link::spawn_on_thread;
use dmpc_protocol::messages::PlanHeader;
use dmpc_protocol::ports::{drain_slice, names, notify, send_slice, wait, WaitMode};
use dmpc_protocol::{Ports, EVENT_RELAYED};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[test]
fn a_plan_crosses_two_linked_domains_and_the_answer_comes_back() {
    let domains = TwoDomains::new("lt", 10000);
    let (cfg_a, cfg_b, ea, eb) = domains.parts();
    let stop = Arc::new(AtomicBool::new(false));
    let la = spawn_on_thread(cfg_a.clone(), sizes(), "test", "A", ea, eb, stop.clone());
    let lb = spawn_on_thread(cfg_b.clone(), sizes(), "test", "B", eb, ea, stop.clone());

    // B echoes plan/0 as plan/1
    let stop_b = stop.clone();
    let echo = std::thread::spawn(move || {
        let ports = Ports::new(&cfg_b, "echo", sizes()).unwrap();
        let sub = ports
            .slice_subscriber::<PlanHeader, f64>(&names::plan(0))
            .unwrap();
        let publ = ports
            .slice_publisher::<PlanHeader, f64>(&names::plan(1))
            .unwrap();
        let coord_l = ports.listener(names::COORD).unwrap();
        let coord_n = ports.notifier(names::COORD).unwrap();
        let mut ids = Vec::new();
        while !stop_b.load(Ordering::Relaxed) {
            wait(
                &coord_l,
                WaitMode::Event,
                Duration::from_millis(50),
                &mut ids,
            )
            .unwrap();
            let mut got = Vec::new();
            drain_slice(&sub, |h, s| got.push((*h, s.to_vec()))).unwrap();
            for (h, s) in got {
                send_slice(&publ, s.len(), |hh, ss| {
                    *hh = h;
                    ss.copy_from_slice(&s);
                })
                .unwrap();
                notify(&coord_n, 8).unwrap();
            }
        }
    });

    let ports = Ports::new(&cfg_a, "ping", sizes()).unwrap();
    let publ = ports
        .slice_publisher::<PlanHeader, f64>(&names::plan(0))
        .unwrap();
    let sub = ports
        .slice_subscriber::<PlanHeader, f64>(&names::plan(1))
        .unwrap();
    let coord_l = ports.listener(names::COORD).unwrap();
    let coord_n = ports.notifier(names::COORD).unwrap();
    let mut ids = Vec::new();
    let mut rtts = Vec::new();
    let started = Instant::now();
    let mut i = 0u64;
    while rtts.len() < 200 {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "only {} round trips in 30 s",
            rtts.len()
        );
        i += 1;
        let payload: Vec<f64> = (0..5)
            .map(|j| (i as f64) * 0.1 + j as f64 * 1e-300)
            .collect();
        let t0 = Instant::now();
        send_slice(&publ, payload.len(), |h, s| {
            h.step = i;
            s.copy_from_slice(&payload);
        })
        .unwrap();
        notify(&coord_n, 8).unwrap();
        let mut back = None;
        let end = Instant::now() + Duration::from_millis(500);
        while back.is_none() && Instant::now() < end {
            wait(
                &coord_l,
                WaitMode::Event,
                Duration::from_millis(100),
                &mut ids,
            )
            .unwrap();
            drain_slice(&sub, |h, s| {
                if h.step == i {
                    back = Some(s.to_vec());
                }
            })
            .unwrap();
            if !ids.is_empty() && back.is_none() {
                assert!(
                    ids.iter().all(|&id| id == EVENT_RELAYED || id == 8),
                    "{ids:?}"
                );
            }
        }
        if let Some(back) = back {
            // bit for bit
            let same = back
                .iter()
                .zip(&payload)
                .all(|(x, y)| x.to_bits() == y.to_bits());
            assert!(same && back.len() == payload.len());
            rtts.push(t0.elapsed().as_secs_f64() * 1e6);
        }
    }
    stop.store(true, Ordering::Relaxed);
    rtts.sort_by(|x, y| x.partial_cmp(y).unwrap());
    eprintln!(
        "round trip over the link: median {:.0} µs, p90 {:.0} µs ({} iterations before 200 returned)",
        rtts[100],
        rtts[180],
        i
    );
    echo.join().unwrap();
    la.join().unwrap().unwrap();
    lb.join().unwrap().unwrap();
    drop((ports, publ, sub, coord_l, coord_n));
    drop(domains);
}
