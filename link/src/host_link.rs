//! One host's end of a team's link: the iceoryx2 link over Zenoh, the wake-ups that
//! make it event-driven, and which other hosts are reachable.

use dmpc_protocol::ports::{names, Listen, Notif};
use dmpc_protocol::{Ports, EVENT_RELAYED};
use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::prelude::*;
use iceoryx2::service::header::payload_header::PayloadHeader;
use iceoryx2_integrations_zenoh_link_carrier::ZenohCarrier;
use iceoryx2_link::Link;
use iceoryx2_link_tunnel::Tunnel;
use std::collections::BTreeSet;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;

use crate::peers::RunEnd;

/// Why a link could not start or stopped.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct LinkError(pub String);

fn lerr(what: &str, e: impl std::fmt::Debug) -> LinkError {
    LinkError(format!("{what}: {e:?}"))
}

/// True for the services a team's link carries between hosts: every pub/sub service of
/// the run (plans, measurements, tokens, commands, commits, hellos, control). Event
/// services stay local (see the crate docs).
pub fn bridged(name: &str) -> bool {
    let first = name.split('/').next().unwrap_or("");
    matches!(first, "plan" | "meas" | "token")
        || [names::CMD, names::COMMIT, names::HELLO, names::CONTROL].contains(&name)
}

/// Runs host `name`'s end of a link on a thread of this process until `stop` is set:
/// two domains of one process joined by two such threads are a split team's transport
/// without its processes (the link's own test and benchmark).
pub fn spawn_on_thread(
    ipc: Config,
    sizes: dmpc_protocol::Sizes,
    team: &str,
    name: &str,
    listen: std::net::SocketAddr,
    connect: std::net::SocketAddr,
    stop: Arc<std::sync::atomic::AtomicBool>,
) -> std::thread::JoinHandle<Result<(), LinkError>> {
    let (team, name) = (team.to_string(), name.to_string());
    std::thread::spawn(move || {
        let ports = Ports::new(&ipc, &format!("link-{name}"), sizes)
            .map_err(|e| LinkError(e.to_string()))?;
        let zenoh = crate::zenoh_config(listen, &[connect]).map_err(LinkError)?;
        let mut link = HostLink::open(ports, &ipc, zenoh, &team, &name, 0)?;
        link.run(Duration::from_millis(20), |_, _| {
            if stop.load(std::sync::atomic::Ordering::Relaxed) {
                std::ops::ControlFlow::Break(())
            } else {
                std::ops::ControlFlow::Continue(())
            }
        })
    })
}

/// The event services of a run of `agents` subsystems, on which the run's processes
/// wake each other.
fn event_services(agents: usize) -> Vec<String> {
    let mut v: Vec<String> = (0..agents).map(names::wake).collect();
    v.push(names::COORD.into());
    v.push(names::PLANT.into());
    v
}

/// The local event with which the link's helper thread reports the carrier's wake.
const POKE: &str = "link/poke";

/// When the link looks again for services that appeared or went, after a host came
/// or went. A discovery lists every service of the domain from its files and
/// re-announces what it exports; no sample moves meanwhile, and it stalled hops by
/// 15–60 ms here (six masses, 2 cores) each time. Periodic discovery (every 50 ms,
/// then 250 ms) made every such period's hop slow. The bridges need one discovery:
/// every service of the run exists before the link starts (the launcher made them),
/// and a service this side has is exported whether or not a peer offers it yet. So
/// the link discovers at start and once more this long after the set of reachable
/// hosts changed after start (a restarted host's services, should any be new).
const REDISCOVERY_DELAY: Duration = Duration::from_secs(1);

/// What one pass of the link did.
#[derive(Debug, Default, Clone, Copy)]
pub struct Pass {
    /// Something came from another host (the carrier woke the link).
    pub inbound: bool,
    /// The run has ended ([`RunEnd`]): a host that leaves now has finished.
    pub ended: bool,
    /// Bridges whose propagation failed in this pass (iceoryx2-link tries every bridge
    /// and counts the failures; a failed bridge dropped what it was moving, e.g. a
    /// frame from a host that came back from a pause, and moves again next pass).
    pub failed_bridges: usize,
}

type ZenohLink = Link<ipc::Service, Tunnel<ZenohCarrier>>;

/// What the link waits on: listeners on the run's event services (a local publish is
/// always followed by a notification on one of them) and the poke.
struct Waits {
    listeners: Vec<Listen>,
    poke: Listen,
}

/// Drains the link's own subscriber on one bridged service; true when a sample the
/// link's bridge published (one that came from another host) was among them. Samples
/// that tell the run's end are shown to the [`RunEnd`] on the way.
type Probe = Box<dyn Fn(&UniqueNodeId, &RunEnd) -> bool>;

/// The probe over a subscriber; `|sample, end| body` looks at each sample on the way
/// (iceoryx2's `receive` is a different method for fixed and slice payloads, hence a
/// macro, not a generic function).
macro_rules! probe_of {
    ($sub:expr) => {
        probe_of!($sub, |_s, _end| {})
    };
    ($sub:expr, |$s:ident, $end:ident| $seen:expr) => {{
        let sub = $sub.map_err(|e| LinkError(e.to_string()))?;
        let probe: Probe = Box::new(move |link, $end| {
            let mut came = false;
            while let Ok(Some($s)) = sub.receive() {
                came |= $s.header().node_id() == *link;
                $seen
            }
            came
        });
        Ok(probe)
    }};
}

fn slice_probe<H, T>(ports: &Ports, service: &str) -> Result<Probe, LinkError>
where
    H: std::fmt::Debug + ZeroCopySend + Default + 'static,
    T: std::fmt::Debug + ZeroCopySend + Copy + Default + 'static,
{
    probe_of!(ports.slice_subscriber::<H, T>(service))
}

fn probe<T>(ports: &Ports, service: &str) -> Result<Probe, LinkError>
where
    T: std::fmt::Debug + ZeroCopySend + dmpc_protocol::Zeroable + 'static,
{
    probe_of!(ports.subscriber::<T>(service))
}

/// Each bridged service's probe and the event services (indices into
/// [`event_services`]) whose listeners read it: who to wake when it brings something
/// from another host. Plans wake every agent too: one may hold a token that names them.
fn arrivals(ports: &Ports) -> Result<Vec<(Probe, Vec<usize>)>, LinkError> {
    use dmpc_protocol::messages::*;
    let n = ports.sizes().agents;
    let (coord, plant) = (n, n + 1);
    let wakes: Vec<usize> = (0..n).collect();
    let mut v: Vec<(Probe, Vec<usize>)> = Vec::new();
    for q in 0..n {
        let mut to = wakes.clone();
        to.push(coord);
        v.push((slice_probe::<PlanHeader, f64>(ports, &names::plan(q))?, to));
        let meas: Result<Probe, LinkError> = probe_of!(
            ports.slice_subscriber::<MeasurementHeader, f64>(&names::meas(q)),
            |s, end| end.measurement(s.user_header().step, s.user_header().coordinated != 0)
        );
        v.push((meas?, vec![q, coord]));
        v.push((
            slice_probe::<TokenHeader, u64>(ports, &names::token(q))?,
            vec![q],
        ));
    }
    v.push((
        slice_probe::<CommandHeader, f64>(ports, names::CMD)?,
        vec![plant],
    ));
    v.push((
        slice_probe::<CommitHeader, u32>(ports, names::COMMIT)?,
        vec![plant],
    ));
    v.push((probe::<HelloMsg>(ports, names::HELLO)?, vec![coord]));
    Ok(v)
}

/// The probe of the control service, which every pass drains (it is how a link learns
/// that the run ended, from its own host's coordinator as from another's), and whom
/// its relayed samples wake: every agent and the plant.
fn control_probe(ports: &Ports) -> Result<(Probe, Vec<usize>), LinkError> {
    use dmpc_protocol::messages::ControlMsg;
    let n = ports.sizes().agents;
    let probe: Result<Probe, LinkError> =
        probe_of!(ports.subscriber::<ControlMsg>(names::CONTROL), |s, end| end
            .control(s.payload().kind));
    Ok((probe?, (0..n).chain([n + 1]).collect()))
}

/// What moves samples: the iceoryx2 link, and what wakes the local listeners of what it
/// brought in ([`EVENT_RELAYED`]).
struct Mover {
    link: ZenohLink,
    relayed: Vec<Notif>,
    arrivals: Vec<(Probe, Vec<usize>)>,
    control: (Probe, Vec<usize>),
    end: RunEnd,
    /// The next discovery, if one is due (see [`REDISCOVERY_DELAY`]).
    discover_at: Option<Instant>,
}

/// One host's end of the link.
pub struct HostLink {
    waits: Waits,
    mover: Mover,
    session: zenoh::Session,
    _token: zenoh::liveliness::LivelinessToken,
    _hosts_sub: zenoh::pubsub::Subscriber<()>,
    hosts: Arc<Mutex<BTreeSet<String>>>,
    _ports: Ports,
}

fn host_key(team: &str, name: &str) -> String {
    format!("dmpc/{team}/host/{name}")
}

impl HostLink {
    /// Opens host `name`'s end of team `team`'s link: the Zenoh session of `zenoh`, a
    /// liveliness token that tells the other hosts this one is up, and the iceoryx2 link
    /// over the run's services (which `ports` opens with the run's settings; the
    /// launcher has created them). `steps`: the run's length, for telling its end when
    /// no coordinator is left to send the shutdown ([`RunEnd`]; 0 if not known).
    pub fn open(
        ports: Ports,
        ipc: &Config,
        zenoh: zenoh::Config,
        team: &str,
        name: &str,
        steps: u64,
    ) -> Result<Self, LinkError> {
        let session = zenoh::open(zenoh)
            .wait()
            .map_err(|e| LinkError(format!("cannot open the Zenoh session: {e}")))?;
        let carrier = ZenohCarrier::open(session.clone())
            .map_err(|e| lerr("the Zenoh carrier of the iceoryx2 link", e))?;
        let node = dmpc_protocol::ports::node(ipc, &format!("link-{name}"))
            .map_err(|e| LinkError(e.to_string()))?;
        let mut link =
            Link::new(node, Tunnel::new(carrier, ipc)).with_filter(|n| bridged(n.as_str()));
        let wake = link
            .listener()
            .map_err(|e| lerr("the link's wake listener", e))?;
        let agents = ports.sizes().agents;
        let services = event_services(agents);
        let listeners = services
            .iter()
            .map(|s| ports.listener(s))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| LinkError(e.to_string()))?;
        let relayed = services
            .iter()
            .map(|s| ports.notifier(s))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| LinkError(e.to_string()))?;
        let poke_service = ports
            .node
            .service_builder(&ServiceName::new(POKE).map_err(|e| lerr(POKE, e))?)
            .event()
            .open_or_create()
            .map_err(|e| lerr(POKE, e))?;
        let poke = poke_service
            .listener_builder()
            .create()
            .map_err(|e| lerr(POKE, e))?;
        // the carrier signals the link's wake (a local, thread-safe event); a helper
        // thread turns it into the run-local poke the main loop waits on with the rest
        let ipc_cfg = ipc.clone();
        let helper_name = format!("link-{name}-wake");
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        std::thread::Builder::new()
            .name("link-wake".into())
            .spawn(move || {
                let opened = (|| {
                    let node = dmpc_protocol::ports::node(&ipc_cfg, &helper_name).ok()?;
                    let svc = node
                        .service_builder(&ServiceName::new(POKE).ok()?)
                        .event()
                        .open_or_create()
                        .ok()?;
                    let notifier = svc.notifier_builder().create().ok()?;
                    Some((node, svc, notifier))
                })();
                let ok = opened.is_some();
                let _ = ready_tx.send(ok);
                let Some((_node, _svc, notifier)) = opened else {
                    return;
                };
                loop {
                    let mut any = false;
                    if wake.blocking_wait(|_| any = true).is_err() {
                        std::thread::sleep(Duration::from_millis(1));
                    }
                    if any {
                        let _ = notifier.notify();
                    }
                }
            })
            .map_err(|e| lerr("the link's wake thread", e))?;
        if ready_rx.recv() != Ok(true) {
            return Err(LinkError(
                "the link's wake thread could not open its poke".into(),
            ));
        }
        let token = session
            .liveliness()
            .declare_token(host_key(team, name))
            .wait()
            .map_err(|e| LinkError(format!("cannot announce host {name} on Zenoh: {e}")))?;
        let hosts = Arc::new(Mutex::new(BTreeSet::new()));
        let prefix = host_key(team, "");
        let seen = hosts.clone();
        let hosts_sub = session
            .liveliness()
            .declare_subscriber(host_key(team, "*"))
            .history(true)
            .callback(move |sample| {
                let key = sample.key_expr().as_str();
                let Some(host) = key.strip_prefix(&prefix) else {
                    return;
                };
                let mut set = seen.lock().unwrap_or_else(|e| e.into_inner());
                match sample.kind() {
                    zenoh::sample::SampleKind::Put => set.insert(host.to_string()),
                    zenoh::sample::SampleKind::Delete => set.remove(host),
                };
            })
            .wait()
            .map_err(|e| LinkError(format!("cannot watch the team's hosts on Zenoh: {e}")))?;
        let arrivals = arrivals(&ports)?;
        let control = control_probe(&ports)?;
        let mut mover = Mover {
            link,
            relayed,
            arrivals,
            control,
            end: RunEnd::new(steps),
            discover_at: None,
        };
        mover.discover()?;
        Ok(Self {
            waits: Waits { listeners, poke },
            mover,
            session,
            _token: token,
            _hosts_sub: hosts_sub,
            hosts,
            _ports: ports,
        })
    }

    /// The other hosts whose link is up now, by name.
    pub fn reachable(&self) -> BTreeSet<String> {
        self.hosts.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }

    /// This host's Zenoh id.
    pub fn zid(&self) -> String {
        self.session.zid().to_string()
    }

    /// Moves samples until `each` (called after every pass, and at least every
    /// `tick`) says stop.
    pub fn run(
        &mut self,
        tick: Duration,
        mut each: impl FnMut(&Pass, &BTreeSet<String>) -> std::ops::ControlFlow<()>,
    ) -> Result<(), LinkError> {
        let Self {
            waits,
            mover,
            hosts,
            ..
        } = self;
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| lerr("the link's WaitSet", e))?;
        let mut guards = Vec::new();
        for l in waits.listeners.iter().chain(std::iter::once(&waits.poke)) {
            guards.push(
                waitset
                    .attach_notification(l)
                    .map_err(|e| lerr("the link's WaitSet", e))?,
            );
        }
        let mut before = BTreeSet::new();
        loop {
            // an interrupted wait (SIGSTOP/SIGCONT) is a pass like any other
            let _ = waitset.wait_and_process_once_with_timeout(|_| CallbackProgression::Stop, tick);
            let mut pass = waits.take();
            let up = hosts.lock().unwrap_or_else(|e| e.into_inner()).clone();
            if up != before {
                // a host came back or went (not the first hosts coming at start: the
                // discovery at start has made every bridge)
                if !before.is_empty() {
                    mover.discover_at = Some(Instant::now() + REDISCOVERY_DELAY);
                }
                before = up.clone();
            }
            pass.failed_bridges = mover.pass(&pass)?;
            pass.ended = mover.end.ended();
            if each(&pass, &up).is_break() {
                return Ok(());
            }
        }
    }
}

impl Waits {
    fn take(&self) -> Pass {
        let mut pass = Pass::default();
        // local notifications only wake the link (it propagates on every pass)
        for l in &self.listeners {
            let _ = l.try_wait(|_| {});
        }
        let _ = self.poke.try_wait(|_| pass.inbound = true);
        pass
    }
}

impl Mover {
    fn discover(&mut self) -> Result<(), LinkError> {
        self.discover_at = None;
        self.link
            .discover()
            .map_err(|e| lerr("iceoryx2 link discovery", e))
    }

    /// Moves what is pending both ways, and wakes the local listeners after anything
    /// came in (the samples are in place before the wake-up). Returns how many bridges
    /// failed to propagate: a sample lost on the way, which the protocol copes with as
    /// with one lost on the network (deadlines, stand-ins), so it is reported, not
    /// fatal (a fatal one stopped the whole team when a paused host came back under
    /// load, issue 33).
    fn pass(&mut self, pass: &Pass) -> Result<usize, LinkError> {
        if self.discover_at.is_some_and(|t| Instant::now() >= t) {
            self.discover()?;
        }
        let failed = match self.link.propagate() {
            Ok(()) => 0,
            Err(iceoryx2_link::PropagateError::Bridges(n)) => n,
        };
        // wake exactly the listeners of what came in; looked for after the carrier
        // woke us (a sample that landed in an earlier pass is found then: its wake
        // is on its way). The control service is looked at on every pass, for the
        // run's end.
        let link = *self.link.node().id();
        let mut wake = vec![false; self.relayed.len()];
        let probes =
            std::iter::once(&self.control).chain(self.arrivals.iter().filter(|_| pass.inbound));
        for (probe, to) in probes {
            if probe(&link, &self.end) {
                for &i in to {
                    wake[i] = true;
                }
            }
        }
        for (n, _) in self.relayed.iter().zip(&wake).filter(|(_, &w)| w) {
            let _ = n.notify_with_custom_event_id(EventId::new(EVENT_RELAYED));
        }
        Ok(failed)
    }
}
