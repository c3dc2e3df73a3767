//! Opening the run's services with one set of settings, whoever creates them first.
//! iceoryx2 refuses an opener whose requested limits exceed the creator's, so every
//! process asks for exactly the limits computed here from the team size.

use crate::messages::*;
use crate::Sizes;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::fmt::Debug;
use std::time::Duration;

/// A publisher of a fixed-size message `T` (no user header).
pub type Pub<T> = Publisher<ipc::Service, T, ()>;
/// A subscriber of a fixed-size message `T` (no user header).
pub type Sub<T> = Subscriber<ipc::Service, T, ()>;
/// A publisher of a header `H` and a slice of `T` (lengths per sample, maximum per run).
pub type SlicePub<H, T> = Publisher<ipc::Service, [T], H>;
/// A subscriber of a header `H` and a slice of `T`.
pub type SliceSub<H, T> = Subscriber<ipc::Service, [T], H>;
/// A notifier on an event service.
pub type Notif = Notifier<ipc::Service>;
/// A listener on an event service.
pub type Listen = Listener<ipc::Service>;

/// iceoryx2's own error, the source of a [`ProtocolError`] (its name, e.g.
/// `InterruptSignal`, ends the message).
pub type Iceoryx2Error = Box<dyn std::error::Error + Send + Sync + 'static>;

/// An iceoryx2 failure, by the operation that failed and the service it concerns;
/// iceoryx2's own error is the source.
#[derive(Debug, thiserror::Error)]
pub enum ProtocolError {
    /// The node's name is not one iceoryx2 accepts.
    #[error("iceoryx2: node name {name}: {source:?}")]
    NodeName {
        /// The node name.
        name: String,
        /// iceoryx2's error.
        source: Iceoryx2Error,
    },
    /// The node could not be created.
    #[error("iceoryx2: node {name}: {source:?}")]
    Node {
        /// The node name.
        name: String,
        /// iceoryx2's error.
        source: Iceoryx2Error,
    },
    /// A service could not be named, opened or created.
    #[error("iceoryx2: {service}: {source:?}")]
    Service {
        /// The service's name.
        service: String,
        /// iceoryx2's error.
        source: Iceoryx2Error,
    },
    /// A publisher of the service could not be created.
    #[error("iceoryx2: publisher of {service}: {source:?}")]
    Publisher {
        /// The service's name.
        service: String,
        /// iceoryx2's error.
        source: Iceoryx2Error,
    },
    /// A subscriber of the service could not be created.
    #[error("iceoryx2: subscriber of {service}: {source:?}")]
    Subscriber {
        /// The service's name.
        service: String,
        /// iceoryx2's error.
        source: Iceoryx2Error,
    },
    /// A notifier on the event service could not be created.
    #[error("iceoryx2: notifier of {service}: {source:?}")]
    Notifier {
        /// The service's name.
        service: String,
        /// iceoryx2's error.
        source: Iceoryx2Error,
    },
    /// A listener on the event service could not be created.
    #[error("iceoryx2: listener of {service}: {source:?}")]
    Listener {
        /// The service's name.
        service: String,
        /// iceoryx2's error.
        source: Iceoryx2Error,
    },
    /// A publisher could not update its connections.
    #[error("iceoryx2: update connections: {source:?}")]
    UpdateConnections {
        /// iceoryx2's error.
        source: Iceoryx2Error,
    },
    /// No sample could be loaned for a fixed-size message.
    #[error("iceoryx2: loan: {source:?}")]
    Loan {
        /// iceoryx2's error.
        source: Iceoryx2Error,
    },
    /// No sample of `len` elements could be loaned for a slice message.
    #[error("iceoryx2: loan of {len} elements: {source:?}")]
    LoanSlice {
        /// The elements asked for.
        len: usize,
        /// iceoryx2's error.
        source: Iceoryx2Error,
    },
    /// A sample could not be sent.
    #[error("iceoryx2: send: {source:?}")]
    Send {
        /// iceoryx2's error.
        source: Iceoryx2Error,
    },
    /// A sample could not be received.
    #[error("iceoryx2: receive: {source:?}")]
    Receive {
        /// iceoryx2's error.
        source: Iceoryx2Error,
    },
    /// An event could not be notified.
    #[error("iceoryx2: notify: {source:?}")]
    Notify {
        /// iceoryx2's error.
        source: Iceoryx2Error,
    },
    /// Waiting for events failed.
    #[error("iceoryx2: wait: {source:?}")]
    Wait {
        /// iceoryx2's error.
        source: Iceoryx2Error,
    },
}

/// iceoryx2's error as a [`ProtocolError`] source.
fn iox(e: impl std::error::Error + Send + Sync + 'static) -> Iceoryx2Error {
    Box::new(e)
}

/// The settings every pub/sub service of a run gets (its limits, safe overflow), on a
/// builder of either payload kind (fixed or slice), then open or create.
macro_rules! with_limits {
    ($builder:expr, $l:expr, $nodes:expr) => {
        $builder
            .max_publishers($l.publishers)
            .max_subscribers($l.subscribers)
            .history_size($l.history)
            .subscriber_max_buffer_size($l.buffer)
            .subscriber_max_borrowed_samples(2)
            .max_nodes($nodes)
            .enable_safe_overflow(true)
            .open_or_create()
    };
}

/// Limits of one pub/sub service.
struct PubSub {
    publishers: usize,
    subscribers: usize,
    history: usize,
    buffer: usize,
}

/// A node in the run's namespace and the run's sizes that fix every service's limits.
pub struct Ports {
    /// This process's iceoryx2 node.
    pub node: Node<ipc::Service>,
    sizes: Sizes,
}

/// A node named `name` in the namespace `config`. Termination signals keep their
/// default action (the runtime ends processes through its own messages and pid checks).
pub fn node(config: &Config, name: &str) -> Result<Node<ipc::Service>, ProtocolError> {
    let node_name = NodeName::new(name).map_err(|e| ProtocolError::NodeName {
        name: name.to_string(),
        source: iox(e),
    })?;
    NodeBuilder::new()
        .name(&node_name)
        .config(config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| ProtocolError::Node {
            name: name.to_string(),
            source: iox(e),
        })
}

impl Ports {
    /// Creates this process's node (named `name`) in the namespace `config`.
    pub fn new(config: &Config, name: &str, sizes: Sizes) -> Result<Self, ProtocolError> {
        Ok(Self {
            node: node(config, name)?,
            sizes,
        })
    }

    /// The run's message sizes.
    pub fn sizes(&self) -> Sizes {
        self.sizes
    }

    /// The longest slice a service's samples carry.
    fn max_slice(&self, service: &str) -> usize {
        let z = &self.sizes;
        match service.split('/').next() {
            Some("plan") => z.plan,
            Some("meas") => z.measurement,
            Some("cmd") => z.command,
            // order, then the step and source of every subsystem's plan
            Some("token") => 3 * z.agents,
            Some("commit") => z.agents,
            _ => 1,
        }
        .max(1)
    }

    fn limits(&self, service: &str) -> PubSub {
        let n = self.sizes.agents;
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
        // for the link of a multi-host run: its bridge holds a publisher and a
        // subscriber on every service it carries, and it has a subscriber of its own
        // to see what came in (single-host runs leave them unused)
        PubSub {
            publishers: publishers + 1,
            subscribers: subscribers + 2,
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
        let name = ServiceName::new(service).map_err(|e| ProtocolError::Service {
            service: service.to_string(),
            source: iox(e),
        })?;
        let builder = self.node.service_builder(&name).publish_subscribe::<T>();
        with_limits!(builder, l, self.sizes.agents + 8).map_err(|e| ProtocolError::Service {
            service: service.to_string(),
            source: iox(e),
        })
    }

    fn slice_pubsub<H: Debug + ZeroCopySend + Default, T: Debug + ZeroCopySend + Copy + Default>(
        &self,
        service: &str,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [T], H>,
        ProtocolError,
    > {
        let l = self.limits(service);
        let name = ServiceName::new(service).map_err(|e| ProtocolError::Service {
            service: service.to_string(),
            source: iox(e),
        })?;
        let builder = self
            .node
            .service_builder(&name)
            .publish_subscribe::<[T]>()
            .user_header::<H>();
        with_limits!(builder, l, self.sizes.agents + 8).map_err(|e| ProtocolError::Service {
            service: service.to_string(),
            source: iox(e),
        })
    }

    /// A publisher of header `H` + slice of `T`, its longest slice fixed by the run.
    pub fn slice_publisher<H, T>(&self, service: &str) -> Result<SlicePub<H, T>, ProtocolError>
    where
        H: Debug + ZeroCopySend + Default,
        T: Debug + ZeroCopySend + Copy + Default,
    {
        self.slice_pubsub::<H, T>(service)?
            .publisher_builder()
            .initial_max_slice_len(self.max_slice(service))
            .max_loaned_samples(2)
            .create()
            .map_err(|e| ProtocolError::Publisher {
                service: service.to_string(),
                source: iox(e),
            })
    }

    /// A subscriber of header `H` + slice of `T`, with the service's buffer size.
    pub fn slice_subscriber<H, T>(&self, service: &str) -> Result<SliceSub<H, T>, ProtocolError>
    where
        H: Debug + ZeroCopySend + Default,
        T: Debug + ZeroCopySend + Copy + Default,
    {
        let l = self.limits(service);
        self.slice_pubsub::<H, T>(service)?
            .subscriber_builder()
            .buffer_size(l.buffer)
            .create()
            .map_err(|e| ProtocolError::Subscriber {
                service: service.to_string(),
                source: iox(e),
            })
    }

    /// A publisher of the fixed-size message `T`.
    pub fn publisher<T: Debug + ZeroCopySend + Zeroable>(
        &self,
        service: &str,
    ) -> Result<Pub<T>, ProtocolError> {
        self.pubsub::<T>(service)?
            .publisher_builder()
            .max_loaned_samples(2)
            .create()
            .map_err(|e| ProtocolError::Publisher {
                service: service.to_string(),
                source: iox(e),
            })
    }

    /// A subscriber of the fixed-size message `T`, with the service's buffer size.
    pub fn subscriber<T: Debug + ZeroCopySend + Zeroable>(
        &self,
        service: &str,
    ) -> Result<Sub<T>, ProtocolError> {
        let l = self.limits(service);
        self.pubsub::<T>(service)?
            .subscriber_builder()
            .buffer_size(l.buffer)
            .create()
            .map_err(|e| ProtocolError::Subscriber {
                service: service.to_string(),
                source: iox(e),
            })
    }

    fn event(
        &self,
        service: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, ProtocolError>
    {
        let name = ServiceName::new(service).map_err(|e| ProtocolError::Service {
            service: service.to_string(),
            source: iox(e),
        })?;
        self.node
            .service_builder(&name)
            .event()
            .max_notifiers(self.sizes.agents + 8)
            // the process that waits on it, a restarted one, and a multi-host run's link
            .max_listeners(4)
            .max_nodes(self.sizes.agents + 8)
            .event_id_max_value(self.sizes.max_event_id())
            .open_or_create()
            .map_err(|e| ProtocolError::Service {
                service: service.to_string(),
                source: iox(e),
            })
    }

    /// A notifier on the event service `service`.
    pub fn notifier(&self, service: &str) -> Result<Notif, ProtocolError> {
        self.event(service)?
            .notifier_builder()
            .create()
            .map_err(|e| ProtocolError::Notifier {
                service: service.to_string(),
                source: iox(e),
            })
    }

    /// A listener on the event service `service`.
    pub fn listener(&self, service: &str) -> Result<Listen, ProtocolError> {
        self.event(service)?
            .listener_builder()
            .create()
            .map_err(|e| ProtocolError::Listener {
                service: service.to_string(),
                source: iox(e),
            })
    }
}

/// Every service of a run, created at once (by the launcher, before any process
/// starts) and held until the run ends. A process killed while it *creates* a service
/// leaves it half made, and every later open of it fails with iceoryx2's
/// `HangsInCreation` after the creation timeout; processes that only open services that
/// exist cannot do that.
pub struct RunServices {
    _factories: Vec<Box<dyn std::any::Any>>,
    _ports: Ports,
}

impl Ports {
    /// Creates (or opens) every service of the run with the run's limits and holds
    /// them: see [`RunServices`].
    pub fn create_all(self) -> Result<RunServices, ProtocolError> {
        let mut f: Vec<Box<dyn std::any::Any>> = Vec::new();
        for q in 0..self.sizes.agents {
            f.push(Box::new(
                self.slice_pubsub::<PlanHeader, f64>(&names::plan(q))?,
            ));
            f.push(Box::new(
                self.slice_pubsub::<MeasurementHeader, f64>(&names::meas(q))?,
            ));
            f.push(Box::new(
                self.slice_pubsub::<TokenHeader, u64>(&names::token(q))?,
            ));
            f.push(Box::new(self.event(&names::wake(q))?));
        }
        f.push(Box::new(
            self.slice_pubsub::<CommandHeader, f64>(names::CMD)?,
        ));
        f.push(Box::new(
            self.slice_pubsub::<CommitHeader, u32>(names::COMMIT)?,
        ));
        f.push(Box::new(self.pubsub::<HelloMsg>(names::HELLO)?));
        f.push(Box::new(self.pubsub::<ControlMsg>(names::CONTROL)?));
        f.push(Box::new(self.event(names::COORD)?));
        f.push(Box::new(self.event(names::PLANT)?));
        Ok(RunServices {
            _factories: f,
            _ports: self,
        })
    }
}

/// Opens one port per subsystem `0..n` on the services `name(q)`.
pub fn each<T>(
    n: usize,
    name: fn(usize) -> String,
    open: impl Fn(&str) -> Result<T, ProtocolError>,
) -> Result<Vec<T>, ProtocolError> {
    (0..n).map(|q| open(&name(q))).collect()
}

/// Service names of a run (the namespace itself comes from [`crate::ipc_config`]).
pub mod names {
    /// `plan/{p}`: subsystem p's plans.
    pub fn plan(p: usize) -> String {
        format!("plan/{p}")
    }
    /// `meas/{p}`: subsystem p's measurements.
    pub fn meas(p: usize) -> String {
        format!("meas/{p}")
    }
    /// `token/{p}`: agent p's tokens.
    pub fn token(p: usize) -> String {
        format!("token/{p}")
    }
    /// `wake/{p}`: the event service agent p waits on.
    pub fn wake(p: usize) -> String {
        format!("wake/{p}")
    }
    /// The commands for the plant.
    pub const CMD: &str = "cmd";
    /// The coordinator's commits.
    pub const COMMIT: &str = "commit";
    /// The event service the coordinator waits on.
    pub const COORD: &str = "coord";
    /// The event service the plant waits on.
    pub const PLANT: &str = "plant";
    /// Every process's hellos.
    pub const HELLO: &str = "hello";
    /// The coordinator's control messages.
    pub const CONTROL: &str = "control";
}

/// Connects subscribers that appeared since the last send and hands them the service's
/// history (iceoryx2 does it only on a send): a process that starts while the publisher
/// waits gets the last sample at once.
pub fn deliver_history<H, T>(publisher: &SlicePub<H, T>) -> Result<(), ProtocolError>
where
    H: Debug + ZeroCopySend,
    T: Debug + ZeroCopySend,
{
    use iceoryx2::port::update_connections::UpdateConnections;
    publisher
        .update_connections()
        .map_err(|e| ProtocolError::UpdateConnections { source: iox(e) })
}

/// Loans a sample, zeroes it in place, lets `fill` write the message in shared memory,
/// and sends it: the zero-copy path (no copy of the message, no serialization).
pub fn send<T: Debug + ZeroCopySend + Zeroable>(
    publisher: &Pub<T>,
    fill: impl FnOnce(&mut T),
) -> Result<(), ProtocolError> {
    let mut sample = publisher
        .loan_uninit()
        .map_err(|e| ProtocolError::Loan { source: iox(e) })?;
    // SAFETY: `T: Zeroable` — all-zero bytes are a valid `T`; the pointer is the loaned
    // sample's own payload, valid for one `T`.
    let mut sample = unsafe {
        std::ptr::write_bytes(sample.payload_mut().as_mut_ptr(), 0, 1);
        sample.assume_init()
    };
    fill(sample.payload_mut());
    sample
        .send()
        .map_err(|e| ProtocolError::Send { source: iox(e) })?;
    Ok(())
}

/// Loans a sample of header `H` and `len` elements of `T`, zeroes it in place, lets
/// `fill` write header and slice in shared memory, and sends it. An error (nothing sent)
/// when `len` exceeds the run's maximum for the service.
pub fn send_slice<H, T>(
    publisher: &SlicePub<H, T>,
    len: usize,
    fill: impl FnOnce(&mut H, &mut [T]),
) -> Result<(), ProtocolError>
where
    H: Debug + ZeroCopySend + Default + Copy,
    T: Debug + ZeroCopySend + Copy + Default,
{
    let sample = publisher
        .loan_slice_uninit(len)
        .map_err(|e| ProtocolError::LoanSlice {
            len,
            source: iox(e),
        })?;
    let mut sample = sample.write_from_fn(|_| T::default());
    // the small header is written through a local (the sample lends header and slice
    // one at a time); the slice is written in place
    let mut h = H::default();
    fill(&mut h, sample.payload_mut());
    *sample.user_header_mut() = h;
    sample
        .send()
        .map_err(|e| ProtocolError::Send { source: iox(e) })?;
    Ok(())
}

/// Takes every waiting sample of a slice service and hands header and slice to `f`
/// where they lie, in shared memory.
pub fn drain_slice<H, T>(
    sub: &SliceSub<H, T>,
    mut f: impl FnMut(&H, &[T]),
) -> Result<(), ProtocolError>
where
    H: Debug + ZeroCopySend + Default,
    T: Debug + ZeroCopySend + Copy + Default,
{
    while let Some(s) = sub
        .receive()
        .map_err(|e| ProtocolError::Receive { source: iox(e) })?
    {
        f(s.user_header(), s.payload());
    }
    Ok(())
}

/// Notifies `id` on an event service.
pub fn notify(notifier: &Notif, id: usize) -> Result<(), ProtocolError> {
    notifier
        .notify_with_custom_event_id(EventId::new(id))
        .map(|_| ())
        .map_err(|e| ProtocolError::Notify { source: iox(e) })
}

/// How a process waits for its events.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitMode {
    /// Block in the kernel until an event comes (no CPU while idle).
    Event,
    /// Poll without sleeping: lowest latency, one core busy.
    Spin,
}

/// The shortest timeout handed to iceoryx2's timed wait (see [`wait`]).
const MIN_TIMED_WAIT: Duration = Duration::from_micros(1);

/// Waits up to `timeout` for events and returns their ids (empty on timeout).
///
/// A wait that a signal interrupts (`SIGSTOP` then `SIGCONT`, Ctrl-Z then `fg`: the
/// kernel ends the blocking call with EINTR) is resumed for the rest of the timeout:
/// a paused process is late, not broken. Termination signals keep their default
/// action (the nodes do not handle them), so this never swallows a Ctrl-C.
pub fn wait(
    listener: &Listen,
    mode: WaitMode,
    timeout: Duration,
    ids: &mut Vec<usize>,
) -> Result<(), ProtocolError> {
    ids.clear();
    match mode {
        WaitMode::Event => {
            let end = std::time::Instant::now() + timeout;
            loop {
                let left = end.saturating_duration_since(std::time::Instant::now());
                if left < MIN_TIMED_WAIT {
                    // iceoryx2 waits on a socket with SO_RCVTIMEO in whole microseconds,
                    // and a timeout that rounds to 0 means *no* timeout: a wait of less
                    // than 1 µs blocked until the next event (a lockstep run hung after a
                    // SIGSTOP). Shorter waits are a poll.
                    listener
                        .try_wait(|e| ids.push(e.id.as_value()))
                        .map_err(|e| ProtocolError::Wait { source: iox(e) })?;
                    break;
                }
                match listener.timed_wait(|e| ids.push(e.id.as_value()), left) {
                    Ok(_) => break,
                    Err(ListenerWaitError::InterruptSignal)
                        if ids.is_empty() && !left.is_zero() =>
                    {
                        continue
                    }
                    Err(ListenerWaitError::InterruptSignal) => break,
                    Err(e) => return Err(ProtocolError::Wait { source: iox(e) }),
                }
            }
        }
        WaitMode::Spin => {
            let end = std::time::Instant::now() + timeout;
            loop {
                listener
                    .try_wait(|e| ids.push(e.id.as_value()))
                    .map_err(|e| ProtocolError::Wait { source: iox(e) })?;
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
    while let Some(s) = sub
        .receive()
        .map_err(|e| ProtocolError::Receive { source: iox(e) })?
    {
        f(s.payload());
    }
    Ok(())
}
