//! Opening the run's services with one set of settings, whoever creates them first.
//! iceoryx2 refuses an opener whose requested limits exceed the creator's, so every
//! process asks for exactly the limits computed here from the team size.

use crate::messages::*;
use crate::MAX_EVENT_ID;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::fmt::Debug;
use std::time::Duration;

pub type Pub<T> = Publisher<ipc::Service, T, ()>;
pub type Sub<T> = Subscriber<ipc::Service, T, ()>;
pub type Notif = Notifier<ipc::Service>;
pub type Listen = Listener<ipc::Service>;

/// An iceoryx2 failure, with the service it concerns.
#[derive(Debug, thiserror::Error)]
#[error("iceoryx2: {what}: {reason}")]
pub struct ProtocolError {
    pub what: String,
    pub reason: String,
}

fn perr(what: impl Into<String>, e: impl Debug) -> ProtocolError {
    ProtocolError {
        what: what.into(),
        reason: format!("{e:?}"),
    }
}

/// Limits of one pub/sub service.
struct PubSub {
    publishers: usize,
    subscribers: usize,
    history: usize,
    buffer: usize,
}

/// A node in the run's namespace and the team size that fixes every service's limits.
pub struct Ports {
    pub node: Node<ipc::Service>,
    agents: usize,
}

impl Ports {
    /// Creates this process's node (named `name`) in the namespace `config`.
    pub fn new(config: &Config, name: &str, agents: usize) -> Result<Self, ProtocolError> {
        let node_name = NodeName::new(name).map_err(|e| perr(format!("node name {name}"), e))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| perr(format!("node {name}"), e))?;
        Ok(Self { node, agents })
    }

    pub fn agents(&self) -> usize {
        self.agents
    }

    fn limits(&self, service: &str) -> PubSub {
        let n = self.agents;
        let (publishers, subscribers, history, buffer) = match service.split('/').next() {
            // agent p, coordinator, and a restarted agent while the dead one is cleaned up
            Some("plan") => (4, n + 4, 3, 8),
            Some("meas") => (2, 4, 1, 4),
            Some("token") => (2, 4, 1, 4),
            // agents + coordinator stand-ins, twice over, for one step
            Some("cmd") => (n + 4, 2, 0, 4 * n + 8),
            Some("commit") => (2, 2, 0, 8),
            Some("hello") => (n + 8, 2, 1, 2 * n + 16),
            Some("control") => (2, n + 8, 1, 4),
            _ => (2, 2, 1, 4),
        };
        PubSub {
            publishers,
            subscribers,
            history,
            buffer,
        }
    }

    fn pubsub<T: Debug + ZeroCopySend + Zeroable>(
        &self,
        service: &str,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
        ProtocolError,
    > {
        let l = self.limits(service);
        let name = ServiceName::new(service).map_err(|e| perr(service, e))?;
        self.node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .max_publishers(l.publishers)
            .max_subscribers(l.subscribers)
            .history_size(l.history)
            .subscriber_max_buffer_size(l.buffer)
            .subscriber_max_borrowed_samples(2)
            .max_nodes(self.agents + 8)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| perr(service, e))
    }

    pub fn publisher<T: Debug + ZeroCopySend + Zeroable>(
        &self,
        service: &str,
    ) -> Result<Pub<T>, ProtocolError> {
        self.pubsub::<T>(service)?
            .publisher_builder()
            .max_loaned_samples(2)
            .create()
            .map_err(|e| perr(format!("publisher of {service}"), e))
    }

    pub fn subscriber<T: Debug + ZeroCopySend + Zeroable>(
        &self,
        service: &str,
    ) -> Result<Sub<T>, ProtocolError> {
        let l = self.limits(service);
        self.pubsub::<T>(service)?
            .subscriber_builder()
            .buffer_size(l.buffer)
            .create()
            .map_err(|e| perr(format!("subscriber of {service}"), e))
    }

    fn event(
        &self,
        service: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, ProtocolError>
    {
        let name = ServiceName::new(service).map_err(|e| perr(service, e))?;
        self.node
            .service_builder(&name)
            .event()
            .max_notifiers(self.agents + 8)
            .max_listeners(4)
            .max_nodes(self.agents + 8)
            .event_id_max_value(MAX_EVENT_ID)
            .open_or_create()
            .map_err(|e| perr(service, e))
    }

    pub fn notifier(&self, service: &str) -> Result<Notif, ProtocolError> {
        self.event(service)?
            .notifier_builder()
            .create()
            .map_err(|e| perr(format!("notifier of {service}"), e))
    }

    pub fn listener(&self, service: &str) -> Result<Listen, ProtocolError> {
        self.event(service)?
            .listener_builder()
            .create()
            .map_err(|e| perr(format!("listener of {service}"), e))
    }
}

/// Service names of a run (the namespace itself comes from [`crate::ipc_config`]).
pub mod names {
    pub fn plan(p: usize) -> String {
        format!("plan/{p}")
    }
    pub fn meas(p: usize) -> String {
        format!("meas/{p}")
    }
    pub fn token(p: usize) -> String {
        format!("token/{p}")
    }
    pub fn wake(p: usize) -> String {
        format!("wake/{p}")
    }
    pub const CMD: &str = "cmd";
    pub const COMMIT: &str = "commit";
    pub const COORD: &str = "coord";
    pub const PLANT: &str = "plant";
    pub const HELLO: &str = "hello";
    pub const CONTROL: &str = "control";
}

/// Loans a sample, zeroes it in place, lets `fill` write the message in shared memory,
/// and sends it: the zero-copy path (no copy of the message, no serialization).
pub fn send<T: Debug + ZeroCopySend + Zeroable>(
    publisher: &Pub<T>,
    fill: impl FnOnce(&mut T),
) -> Result<(), ProtocolError> {
    let mut sample = publisher.loan_uninit().map_err(|e| perr("loan", e))?;
    // SAFETY: `T: Zeroable` — all-zero bytes are a valid `T`; the pointer is the loaned
    // sample's own payload, valid for one `T`.
    let mut sample = unsafe {
        std::ptr::write_bytes(sample.payload_mut().as_mut_ptr(), 0, 1);
        sample.assume_init()
    };
    fill(sample.payload_mut());
    sample.send().map_err(|e| perr("send", e))?;
    Ok(())
}

/// Notifies `id` on an event service.
pub fn notify(notifier: &Notif, id: usize) -> Result<(), ProtocolError> {
    notifier
        .notify_with_custom_event_id(EventId::new(id))
        .map(|_| ())
        .map_err(|e| perr("notify", e))
}

/// How a process waits for its events.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitMode {
    /// Block in the kernel until an event comes (no CPU while idle).
    Event,
    /// Poll without sleeping: lowest latency, one core busy.
    Spin,
}

/// Waits up to `timeout` for events and returns their ids (empty on timeout).
pub fn wait(
    listener: &Listen,
    mode: WaitMode,
    timeout: Duration,
    ids: &mut Vec<usize>,
) -> Result<(), ProtocolError> {
    ids.clear();
    match mode {
        WaitMode::Event => {
            listener
                .timed_wait(|e| ids.push(e.id.as_value()), timeout)
                .map_err(|e| perr("wait", e))?;
        }
        WaitMode::Spin => {
            let end = std::time::Instant::now() + timeout;
            loop {
                listener
                    .try_wait(|e| ids.push(e.id.as_value()))
                    .map_err(|e| perr("wait", e))?;
                if !ids.is_empty() || std::time::Instant::now() >= end {
                    break;
                }
                std::hint::spin_loop();
            }
        }
    }
    Ok(())
}

/// Takes every waiting sample of `sub` and hands each to `f` where it lies, in shared memory.
pub fn drain<T: Debug + ZeroCopySend + Zeroable>(
    sub: &Sub<T>,
    mut f: impl FnMut(&T),
) -> Result<(), ProtocolError> {
    while let Some(s) = sub.receive().map_err(|e| perr("receive", e))? {
        f(s.payload());
    }
    Ok(())
}
