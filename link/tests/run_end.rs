//! Issue 33: a host whose link goes after the run's shutdown has finished; it is not a
//! lost link. Two iceoryx2 domains joined by two `HostLink`s over Zenoh on 127.0.0.1:
//! host B sees host A go once before the shutdown (a lost link) and once after it (a
//! host that left), with the shutdown published on A and carried to B by the link.

mod common;

use common::{sizes, TwoDomains};
use dmpc_link::{zenoh_config, HostLink, PeerChange, Peers};
use dmpc_protocol::messages::{ControlMsg, CONTROL_SHUTDOWN};
use dmpc_protocol::ports::{names, send};
use dmpc_protocol::Ports;
use std::collections::BTreeSet;
use std::net::SocketAddr;
use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How long the test waits for anything the link does (Zenoh's lease is 2 s: a link
/// whose session closes is seen as gone well within this, however loaded the machine).
const PATIENCE: Duration = Duration::from_secs(60);

/// Runs host A's link until `stop`, publishing one shutdown when `shutdown` is set.
fn host_a(
    cfg: iceoryx2::prelude::Config,
    listen: SocketAddr,
    connect: SocketAddr,
    stop: Arc<AtomicBool>,
    shutdown: Arc<AtomicBool>,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let ports = Ports::new(&cfg, "link-A", sizes()).unwrap();
        let zenoh = zenoh_config(listen, &[connect]).unwrap();
        let mut link = HostLink::open(ports, &cfg, zenoh, "run-end", "A", 0).unwrap();
        let coordinator = Ports::new(&cfg, "coordinator", sizes()).unwrap();
        let control = coordinator.publisher::<ControlMsg>(names::CONTROL).unwrap();
        let mut sent = false;
        link.run(Duration::from_millis(20), |_, _| {
            if !sent && shutdown.load(Ordering::Relaxed) {
                send(&control, |m| {
                    m.kind = CONTROL_SHUTDOWN;
                    m.step = 7;
                })
                .unwrap();
                sent = true;
            }
            if stop.load(Ordering::Relaxed) {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        })
        .unwrap();
    })
}

#[test]
fn a_host_that_goes_after_the_shutdown_has_left_and_before_it_is_lost() {
    // ports apart from two_domains.rs's
    let domains = TwoDomains::new("le", 20000);
    let (cfg_a, cfg_b, ea, eb) = domains.parts();

    // host B: its peers' changes, in order; `ended` as B's link saw it
    let (tx, rx) = mpsc::channel::<PeerChange>();
    let stop_b = Arc::new(AtomicBool::new(false));
    let ended_b = Arc::new(AtomicU8::new(0));
    let b_thread = {
        let (cfg, stop, ended) = (cfg_b.clone(), stop_b.clone(), ended_b.clone());
        std::thread::spawn(move || {
            let ports = Ports::new(&cfg, "link-B", sizes()).unwrap();
            let zenoh = zenoh_config(eb, &[ea]).unwrap();
            let mut link = HostLink::open(ports, &cfg, zenoh, "run-end", "B", 0).unwrap();
            let mut peers = Peers::new(BTreeSet::from(["A".to_string()]));
            link.run(Duration::from_millis(20), |pass, now| {
                ended.store(pass.ended as u8, Ordering::Relaxed);
                for change in peers.observe(now, pass.ended) {
                    tx.send(change).unwrap();
                }
                if stop.load(Ordering::Relaxed) {
                    ControlFlow::Break(())
                } else {
                    ControlFlow::Continue(())
                }
            })
            .unwrap();
        })
    };
    let next = |what: &str| {
        rx.recv_timeout(PATIENCE)
            .unwrap_or_else(|_| panic!("host B saw no {what} within {PATIENCE:?}"))
    };

    // A comes, goes while the run is on (lost), comes back, says shutdown, goes (left)
    let stop_a = Arc::new(AtomicBool::new(false));
    let shutdown = Arc::new(AtomicBool::new(false));
    let a1 = host_a(cfg_a.clone(), ea, eb, stop_a.clone(), shutdown.clone());
    assert_eq!(next("link"), PeerChange::Linked);
    stop_a.store(true, Ordering::Relaxed);
    a1.join().unwrap();
    assert_eq!(next("loss"), PeerChange::Lost("A".into()));
    assert_eq!(ended_b.load(Ordering::Relaxed), 0);

    stop_a.store(false, Ordering::Relaxed);
    let a2 = host_a(cfg_a.clone(), ea, eb, stop_a.clone(), shutdown.clone());
    assert_eq!(next("return"), PeerChange::Back("A".into()));
    shutdown.store(true, Ordering::Relaxed);
    let since = Instant::now();
    while ended_b.load(Ordering::Relaxed) == 0 {
        assert!(
            since.elapsed() < PATIENCE,
            "host B's link never saw A's shutdown"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    stop_a.store(true, Ordering::Relaxed);
    a2.join().unwrap();
    assert_eq!(next("departure"), PeerChange::Left("A".into()));

    stop_b.store(true, Ordering::Relaxed);
    b_thread.join().unwrap();
    drop(domains);
}
