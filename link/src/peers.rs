//! What a host's link reports about the other hosts: when all of them are first
//! reachable, and each one lost, back, or gone after the run ended.
//!
//! A peer's Zenoh liveliness token disappears the same way whether its link crashed,
//! its machine or the network went, or its launcher stopped it because the team had
//! finished. Which it was is told by the run, not by Zenoh: once the run's end has
//! been seen (the coordinator's `CONTROL_SHUTDOWN`, or the last step measured with no
//! coordinator to say so, see [`RunEnd`]), a host that leaves has finished its part
//! and is not a lost link. Without this, on a split run each launcher stops its links
//! half a second after its team is done, and a host whose link outlived the other's by
//! a few milliseconds reported the departure as a lost link (issue 33: 10 of 40 split
//! six-mass runs on a loaded 2-core machine said "degraded: host link lost").

use std::cell::Cell;
use std::collections::BTreeSet;

/// Whether the run has ended, as the link sees it in the samples it carries.
#[derive(Debug, Default)]
pub struct RunEnd {
    ended: Cell<bool>,
    /// The run's last step, if known: its measurement with no coordinator sequencing
    /// it ends the run (the agents stop after it on their own, nobody sends a shutdown).
    last_step: Option<u64>,
}

impl RunEnd {
    /// A run of `steps` steps (0: not known).
    pub fn new(steps: u64) -> Self {
        Self {
            ended: Cell::new(false),
            last_step: steps.checked_sub(1),
        }
    }

    /// A control message of `kind` passed (local or relayed).
    pub fn control(&self, kind: u32) {
        if kind == dmpc_protocol::messages::CONTROL_SHUTDOWN {
            self.ended.set(true);
        }
    }

    /// A measurement of `step` passed; `coordinated` as in its header.
    pub fn measurement(&self, step: u64, coordinated: bool) {
        if !coordinated && self.last_step.is_some_and(|last| step >= last) {
            self.ended.set(true);
        }
    }

    /// The run is over: hosts that leave from now on have finished.
    pub fn ended(&self) -> bool {
        self.ended.get()
    }
}

/// A change in which other hosts are reachable, as the link reports it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PeerChange {
    /// Every host the link waits for is reachable (once, at start).
    Linked,
    /// A host went before the run ended: its agents are cut off.
    Lost(String),
    /// A lost host is reachable again.
    Back(String),
    /// A host went after the run ended (its launcher stopped it): not a loss.
    Left(String),
}

/// Which of the `wanted` hosts are reachable, pass by pass, and what changed.
#[derive(Debug)]
pub struct Peers {
    wanted: BTreeSet<String>,
    linked: bool,
    up: BTreeSet<String>,
}

impl Peers {
    /// A link that waits for the hosts `wanted`.
    pub fn new(wanted: BTreeSet<String>) -> Self {
        Self {
            wanted,
            linked: false,
            up: BTreeSet::new(),
        }
    }

    /// True once every wanted host has been reachable.
    pub fn linked(&self) -> bool {
        self.linked
    }

    /// The wanted hosts not reachable now.
    pub fn missing(&self) -> BTreeSet<String> {
        self.wanted.difference(&self.up).cloned().collect()
    }

    /// The hosts reachable now are `now` (others are ignored); `ended`: the run is
    /// over ([`RunEnd::ended`]). Returns what changed since the last call.
    pub fn observe(&mut self, now: &BTreeSet<String>, ended: bool) -> Vec<PeerChange> {
        let now: BTreeSet<String> = now.intersection(&self.wanted).cloned().collect();
        let mut changes = Vec::new();
        if !self.linked {
            if now == self.wanted {
                self.linked = true;
                changes.push(PeerChange::Linked);
            }
        } else {
            for peer in self.up.difference(&now) {
                changes.push(if ended {
                    PeerChange::Left(peer.clone())
                } else {
                    PeerChange::Lost(peer.clone())
                });
            }
            for peer in now.difference(&self.up) {
                changes.push(PeerChange::Back(peer.clone()));
            }
        }
        self.up = now;
        changes
    }
}

/// Failed bridge propagations, summed and reported at most once per `every` (a host
/// that floods the link with bad frames must not flood the log too).
#[derive(Debug)]
pub struct Faults {
    every: std::time::Duration,
    pending: usize,
    last: Option<std::time::Instant>,
}

impl Faults {
    pub fn new(every: std::time::Duration) -> Self {
        Self {
            every,
            pending: 0,
            last: None,
        }
    }

    /// `failed` bridges failed in a pass at `now`; returns the failures to report now
    /// (the pending ones once `every` has passed since the last report; `flush`: all).
    pub fn add(&mut self, failed: usize, now: std::time::Instant, flush: bool) -> Option<usize> {
        self.pending += failed;
        let due = flush
            || self
                .last
                .map_or(true, |t| now.duration_since(t) >= self.every);
        if self.pending == 0 || !due {
            return None;
        }
        self.last = Some(now);
        Some(std::mem::take(&mut self.pending))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dmpc_protocol::messages::{CONTROL_RESUME, CONTROL_SHUTDOWN, CONTROL_START};

    fn set(names: &[&str]) -> BTreeSet<String> {
        names.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn a_host_that_goes_before_the_end_is_lost_and_after_it_has_left() {
        let mut peers = Peers::new(set(&["A", "C"]));
        assert_eq!(peers.observe(&set(&["A"]), false), vec![]);
        assert!(!peers.linked());
        assert_eq!(peers.missing(), set(&["C"]));
        // hosts outside the team are not counted
        assert_eq!(
            peers.observe(&set(&["A", "C", "X"]), false),
            vec![PeerChange::Linked]
        );
        assert_eq!(
            peers.observe(&set(&["C"]), false),
            vec![PeerChange::Lost("A".into())]
        );
        assert_eq!(
            peers.observe(&set(&["A", "C"]), false),
            vec![PeerChange::Back("A".into())]
        );
        assert_eq!(
            peers.observe(&set(&[]), true),
            vec![PeerChange::Left("A".into()), PeerChange::Left("C".into())]
        );
    }

    #[test]
    fn faults_are_summed_and_reported_at_most_once_a_period() {
        use std::time::{Duration, Instant};
        let mut f = Faults::new(Duration::from_secs(1));
        let t0 = Instant::now();
        assert_eq!(f.add(0, t0, false), None);
        assert_eq!(f.add(2, t0, false), Some(2));
        assert_eq!(f.add(1, t0 + Duration::from_millis(10), false), None);
        assert_eq!(f.add(3, t0 + Duration::from_millis(500), false), None);
        assert_eq!(f.add(0, t0 + Duration::from_millis(1000), false), Some(4));
        assert_eq!(f.add(1, t0 + Duration::from_millis(1001), true), Some(1));
        assert_eq!(f.add(0, t0 + Duration::from_secs(9), true), None);
    }

    #[test]
    fn the_run_ends_at_a_shutdown_or_at_the_last_uncoordinated_measurement() {
        let end = RunEnd::new(10);
        end.control(CONTROL_START);
        end.control(CONTROL_RESUME);
        end.measurement(9, true);
        end.measurement(8, false);
        assert!(!end.ended());
        end.measurement(9, false);
        assert!(end.ended());
        let end = RunEnd::new(10);
        end.control(CONTROL_SHUTDOWN);
        assert!(end.ended());
        // steps not known: only the shutdown ends it
        let end = RunEnd::new(0);
        end.measurement(u64::MAX, false);
        assert!(!end.ended());
    }
}
