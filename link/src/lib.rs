//! A run's iceoryx2 domain linked to the other hosts of its team: iceoryx2 0.10's link
//! (`iceoryx2-link`) with its tunnel backend (`iceoryx2-link-tunnel`) over the Zenoh
//! carrier (`iceoryx2-integrations-zenoh-link-carrier`). Inside a host every message
//! stays zero-copy in shared memory; only samples that cross hosts go through Zenoh.
//!
//! What this crate adds to the upstream link, and why:
//! - **Only the run's pub/sub services cross** ([`bridged`]). Event services stay
//!   local. The link relays a service's samples and its notifications on separate
//!   bridges, one after the other in each pass, so a notification sent right after its
//!   sample could overtake it on the wire and wake a receiver before the data is there.
//!   Instead the receiving side's link, once a pass has published what came in, wakes
//!   the local listeners of what came in with [`dmpc_protocol::EVENT_RELAYED`] ("data
//!   came from another host: look again"): data always lands before its wake-up. It
//!   sees what came in on subscribers of its own (samples its bridge published); waking
//!   every listener of the domain instead made the split six-mass step ~14 % slower.
//! - **Event-driven, both ways.** Outbound: every sample a process publishes is
//!   followed by a notification on a local event service; the link listens on all of
//!   them and propagates at once. Inbound: the carrier signals the link's wake
//!   listener; a helper thread turns that into a local `link/poke` event, so one
//!   WaitSet serves both.
//! - **Zenoh in peer mode with explicit endpoints** and no multicast scouting
//!   ([`zenoh_config`]): a team's hosts find each other by the hosts file only.

pub mod endpoint;
pub mod host_link;
pub mod peers;

pub use endpoint::zenoh_config;
pub use host_link::{bridged, spawn_on_thread, HostLink, LinkError, Pass};
pub use peers::{Faults, PeerChange, Peers, RunEnd};
