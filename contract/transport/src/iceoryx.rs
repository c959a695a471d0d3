//! iceoryx2 naming, limits and isolation of one run.
//!
//! Every run gets its own [`RunPrefix`]; all its nodes use [`config`] with that prefix, so runs
//! in parallel never see each other's services. Service names are fixed here, in one place.
//! Ports exchange `[u8]` samples carrying [`uav_contract::wire`] messages. The links an agent
//! and the plant fly over are [`IoxAgent`] and [`IoxPlant`].

mod link;

pub use link::{IoxAgent, IoxPlant};

use crate::{InvalidPrefix, RunPrefix, TransportError};
use iceoryx2::config::Config;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use std::time::Duration;
use uav_contract::ids::UavId;

/// The iceoryx2 service flavour of every port of a run (inter-process).
pub type Ipc = ipc::Service;

/// Byte-payload publish-subscribe port factory.
pub type BytesService = iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [u8], ()>;
/// Event port factory.
pub type EventService = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

/// Where iceoryx2 keeps the files of every run (service and node descriptions, event
/// sockets): on tmpfs, beside its shared memory in /dev/shm, instead of iceoryx2's default
/// `/tmp/iceoryx2/`, which is a disk file system on most machines.
pub const ROOT: &str = "/dev/shm/iceoryx2-uav/";

/// How many connections to publishers that went away a subscriber keeps while they still hold
/// unread or borrowed samples (iceoryx2's default is 128). A subscriber's connection table has
/// room for these plus its live publishers, and iceoryx2 walks every slot of it on each
/// `receive`: with 128 that walk is most of a receive's cost, paid by the agents on every
/// sample and share and by the plant on every poll of every agent's command queue. Every channel of a run has one
/// publisher, replaced only when its UAV's process is killed and started again, and every
/// sample is read and released within the tick it arrives in, so a few suffice; beyond them
/// iceoryx2 drops the oldest expired connection that holds no borrowed sample, with a warning.
pub const EXPIRED_CONNECTIONS: usize = 4;

/// The iceoryx2 configuration of a run.
pub fn config(prefix: &RunPrefix) -> Result<Config, InvalidPrefix> {
    let mut c = Config::default();
    c.global.prefix =
        FileName::new(prefix.as_str().as_bytes()).map_err(|_| InvalidPrefix(prefix.as_str().to_string()))?;
    c.global.set_root_path(&iceoryx2::prelude::Path::new(ROOT.as_bytes()).expect("ROOT is a valid path"));
    c.defaults.publish_subscribe.subscriber_expired_connection_buffer = EXPIRED_CONNECTIONS;
    Ok(c)
}

/// A node of the run, named e.g. `plant` or `uav-3`. Signals are left to the process (iceoryx2
/// does not install handlers), so SIGTERM/SIGINT behave as the binaries decide.
pub fn node(prefix: &RunPrefix, name: &str) -> Result<Node<ipc::Service>, TransportError> {
    create_node(config(prefix).map_err(|e| TransportError(e.to_string()))?, name)
}

/// An agent's node. iceoryx2 by default lists every node of the run (to clean up dead ones)
/// when a node is created and again when it is dropped: with N agents starting and ending at
/// once that is O(N^2) node listings, seconds at N = 128. An agent's node only does it when it
/// rejoins (a previous incarnation may have left ports behind); the plant's node, created
/// first and dropped last, and the orchestrator's clean-up of a run's files do it for the rest.
pub fn agent_node(prefix: &RunPrefix, name: &str, rejoin: bool) -> Result<Node<ipc::Service>, TransportError> {
    let mut cfg = config(prefix).map_err(|e| TransportError(e.to_string()))?;
    cfg.global.node.cleanup_dead_nodes_on_creation = rejoin;
    cfg.global.node.cleanup_dead_nodes_on_destruction = false;
    create_node(cfg, name)
}

fn create_node(cfg: Config, name: &str) -> Result<Node<ipc::Service>, TransportError> {
    let node_name = NodeName::new(name).map_err(|e| TransportError(format!("node name {name:?}: {e:?}")))?;
    NodeBuilder::new()
        .config(&cfg)
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| TransportError(format!("cannot create iceoryx2 node {name}: {e:?}")))
}

/// Service names of a run.
pub mod names {
    use super::UavId;

    /// Plant -> UAV k sensor samples.
    pub fn sample(uav: UavId) -> String {
        format!("plant/sample/{uav}")
    }
    /// Plant -> UAV k wake-up event.
    pub fn wake(uav: UavId) -> String {
        format!("plant/wake/{uav}")
    }
    /// UAV k -> plant commands.
    pub fn command(uav: UavId) -> String {
        format!("uav/{uav}/command")
    }
    /// UAV k -> neighbours shares.
    pub fn share(uav: UavId) -> String {
        format!("uav/{uav}/share")
    }
    /// UAV k -> plant: "my command is out". One event per agent, so every listener has exactly
    /// one notifier that notifies once per tick (see the lost-wake-up note in `plant::runtime`).
    pub fn ack(uav: UavId) -> String {
        format!("uav/{uav}/ack")
    }
    /// Plant -> orchestrator status.
    pub const STATUS: &str = "ctl/status";
    /// Orchestrator -> plant control.
    pub const CONTROL: &str = "ctl/control";
    /// Event raised with every status.
    pub const STATUS_EVENT: &str = "ctl/status_event";
    /// Event raised with every control message.
    pub const CONTROL_EVENT: &str = "ctl/control_event";
}

/// The limits of every service of a run, in one place: both ends open a service with the
/// same values (an opener asking for more than the creator set would be refused).
pub mod limits {
    use super::Limits;

    /// Plant -> agent samples: one publisher; the agent, plus room for a restarted process while
    /// the dead one's port is not yet cleaned up. A subscriber holds one sample: only the newest
    /// is worth computing on (a late or stopped agent finds no stale ones), and the agent takes
    /// it with one read per wake-up (`transport::IoxAgent::samples`).
    pub const SAMPLE: Limits = Limits { publishers: 1, subscribers: 3, history: 0, buffer: 1 };
    /// Agent -> plant commands: only UAV k may publish as UAV k.
    pub const COMMAND: Limits = Limits { publishers: 1, subscribers: 2, history: 0, buffer: 8 };
    /// Agent -> neighbours shares: `subscribers` is what the mission's radio schedule allows
    /// ([`uav_contract::scenario::Scenario::share_subscribers`]: every UAV ever linked to the owner,
    /// and room for dead ports); a new subscriber gets the last two shares at once (history 2:
    /// the previous tick's is among them even when the neighbour already published this
    /// tick's). The buffer holds a radio latency of `delay_ticks` periods with room to spare;
    /// it is also what a stopped (frozen) agent finds on waking, which the in-process
    /// simulation's inbox mimics (both take it from [`uav_contract::lockstep::share_buffer`]).
    pub fn share(subscribers: usize, delay_ticks: u64) -> Limits {
        Limits { publishers: 1, subscribers, history: 2, buffer: uav_contract::lockstep::share_buffer(delay_ticks) }
    }
    /// Plant <-> orchestrator control and status. With history, a message sent before the
    /// other end was connected (an agent killed while the plant is still starting up) is
    /// delivered when it connects instead of being lost.
    pub const CONTROL: Limits = Limits { publishers: 1, subscribers: 2, history: 8, buffer: 16 };
    /// Notifiers per wake/ack event (a restarted agent's port may coexist with a stale one).
    pub const EVENT_PORTS: usize = 3;
}

/// Limits of a byte service.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    /// Max publishers (1: only the owner may publish).
    pub publishers: usize,
    /// Max subscribers.
    pub subscribers: usize,
    /// Samples a late subscriber receives on connection.
    pub history: usize,
    /// Subscriber queue depth.
    pub buffer: usize,
}

fn service_name(name: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(name).map_err(|e| TransportError(format!("service name {name:?}: {e:?}")))
}

/// Retries `f` for up to 5 s: two processes opening the same service at the same moment can
/// see it half-created.
fn retry<T>(what: &str, mut f: impl FnMut() -> Result<T, String>) -> Result<T, TransportError> {
    let start = std::time::Instant::now();
    loop {
        match f() {
            Ok(v) => return Ok(v),
            Err(e) if start.elapsed() > std::time::Duration::from_secs(5) => {
                return Err(TransportError(format!("{what}: {e}")))
            }
            Err(_) => std::thread::sleep(std::time::Duration::from_millis(5)),
        }
    }
}

/// Opens or creates a `[u8]` publish-subscribe service with the run's limits.
pub fn bytes_service(node: &Node<ipc::Service>, name: &str, l: Limits) -> Result<BytesService, TransportError> {
    let sn = service_name(name)?;
    retry(name, || {
        node.service_builder(&sn)
            .publish_subscribe::<[u8]>()
            .max_publishers(l.publishers)
            .max_subscribers(l.subscribers)
            .history_size(l.history)
            .subscriber_max_buffer_size(l.buffer)
            .enable_safe_overflow(true)
            .max_nodes(l.subscribers + l.publishers + 2)
            .open_or_create()
            .map_err(|e| format!("cannot open service {name}: {e:?}"))
    })
}

/// Opens or creates an event service (event ids unused: max value 0).
pub fn event_service(
    node: &Node<ipc::Service>,
    name: &str,
    notifiers: usize,
    listeners: usize,
) -> Result<EventService, TransportError> {
    let sn = service_name(name)?;
    retry(name, || {
        node.service_builder(&sn)
            .event()
            .max_notifiers(notifiers)
            .max_listeners(listeners)
            .max_nodes(notifiers + listeners + 2)
            .event_id_max_value(0)
            .open_or_create()
            .map_err(|e| format!("cannot open event service {name}: {e:?}"))
    })
}

/// A publisher of wire messages on byte service `name`.
pub fn publisher(node: &Node<ipc::Service>, name: &str, l: Limits) -> Result<MsgPublisher, TransportError> {
    MsgPublisher::new(&bytes_service(node, name, l)?)
}

/// A subscriber of wire messages on byte service `name`.
pub fn subscriber(node: &Node<ipc::Service>, name: &str, l: Limits) -> Result<MsgSubscriber, TransportError> {
    MsgSubscriber::new(&bytes_service(node, name, l)?)
}

/// The notifier end of event service `name` (wake, ack, status, control: limits as in
/// [`limits::EVENT_PORTS`]).
pub fn notifier(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<iceoryx2::port::notifier::Notifier<Ipc>, TransportError> {
    event_service(node, name, limits::EVENT_PORTS, limits::EVENT_PORTS)?
        .notifier_builder()
        .create()
        .map_err(|e| TransportError(format!("notifier of {name}: {e:?}")))
}

/// The listener end of event service `name`.
pub fn listener(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<iceoryx2::port::listener::Listener<Ipc>, TransportError> {
    event_service(node, name, limits::EVENT_PORTS, limits::EVENT_PORTS)?
        .listener_builder()
        .create()
        .map_err(|e| TransportError(format!("listener of {name}: {e:?}")))
}

/// Waits up to `timeout` for listener `l` to be notified, without taking the notification (the
/// caller's `try_wait` does): true when one is pending, false when the time ran out or a signal
/// came. One `ppoll` on the listener's socket. iceoryx2's wait set does the same with an
/// `epoll_wait` and, for every wake-up it reports, an `fcntl` that checks the descriptor is
/// still open, plus bookkeeping of its own and two allocations, which every agent of a
/// lockstep run would pay once per tick.
pub fn wait_notified(l: &iceoryx2::port::listener::Listener<Ipc>, timeout: Duration) -> Result<bool, TransportError> {
    // SAFETY: the descriptor belongs to `l`, which outlives this call; ppoll only reads it.
    let fd = unsafe { l.file_descriptor().native_handle() };
    let mut pfd = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
    let ts = libc::timespec {
        tv_sec: timeout.as_secs().min(libc::time_t::MAX as u64) as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask.
    let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
    if r < 0 {
        let e = std::io::Error::last_os_error();
        if e.kind() == std::io::ErrorKind::Interrupted {
            return Ok(false);
        }
        return Err(TransportError(format!("wait for a notification: {e}")));
    }
    if pfd.revents & libc::POLLNVAL != 0 {
        return Err(TransportError("wait for a notification: the listener's socket is closed".into()));
    }
    // An error pending on the socket counts as a wake-up, as in iceoryx2's wait set: the
    // caller's `try_wait` reads (and drops) it.
    Ok(r > 0 && pfd.revents & (libc::POLLIN | libc::POLLERR) != 0)
}

/// Whether a node named `name` of the run is alive (listed and its process not dead). Costs a
/// listing of the run's nodes (about 0.1 ms with a few nodes, 16 ms with 129): call it only when
/// something is already overdue, or watch the process with [`NodeWatch`].
pub fn node_alive(prefix: &RunPrefix, name: &str) -> Result<bool, TransportError> {
    Ok(alive_node_pid(prefix, name)?.is_some())
}

/// The process id of the alive node named `name` of the run, if there is one.
fn alive_node_pid(prefix: &RunPrefix, name: &str) -> Result<Option<u32>, TransportError> {
    let cfg = config(prefix).map_err(|e| TransportError(e.to_string()))?;
    let mut pid = None;
    Node::<ipc::Service>::list(&cfg, |state| {
        if let NodeState::Alive(view) = state {
            if let Some(d) = view.details().as_ref().filter(|d| d.name().as_str() == name) {
                pid = Some(d.process_id().value() as u32);
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| TransportError(format!("cannot list the run's nodes: {e:?}")))?;
    Ok(pid)
}

/// Watches whether a node of the run is alive, cheaply. The first check lists the run's nodes
/// and remembers the node's process (its pid and start time, from `/proc`); later checks only
/// read `/proc/PID/stat`, so an agent can check its plant twice a second however many nodes the
/// run has (with 128 agents waiting at start-up, a listing each was most of the start-up
/// time). A process that is gone, a zombie, or a new process under the same pid reads as dead
/// and is confirmed by a listing. Without `/proc` every check lists.
#[derive(Debug)]
pub struct NodeWatch {
    prefix: RunPrefix,
    name: String,
    /// The watched process: pid and start time (clock ticks since boot).
    process: Option<(u32, u64)>,
}

impl NodeWatch {
    /// Watches node `name` of run `prefix` (nothing is read until the first check).
    pub fn new(prefix: &RunPrefix, name: &str) -> Self {
        Self { prefix: prefix.clone(), name: name.to_string(), process: None }
    }

    /// Whether the node is alive now.
    pub fn alive(&mut self) -> Result<bool, TransportError> {
        if let Some((pid, start)) = self.process {
            if process_start(pid) == Some(start) {
                return Ok(true);
            }
            self.process = None;
        }
        let pid = alive_node_pid(&self.prefix, &self.name)?;
        self.process = pid.and_then(|p| process_start(p).map(|s| (p, s)));
        Ok(pid.is_some())
    }
}

/// The start time of live process `pid` (field 22 of `/proc/PID/stat`), None when it is gone, a
/// zombie or `/proc` cannot be read.
fn process_start(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) is in parentheses and may hold spaces: split after it.
    let rest = &stat[stat.rfind(')')? + 1..];
    let mut fields = rest.split_ascii_whitespace();
    let state = fields.next()?;
    if matches!(state, "Z" | "X" | "x") {
        return None;
    }
    // Fields 4.. follow the state (field 3); the start time is field 22.
    fields.nth(18)?.parse().ok()
}

/// A publisher of wire messages: encodes into a scratch buffer, then copies into a loaned sample.
///
/// Why not straight into the loan: an iceoryx2 slice is loaned at its final length, so the
/// message would have to be sized first, a pass that costs as much as the encoding, while the
/// copy of a few hundred bytes costs little (BENCHMARKS.md, tried and not kept). A loan larger
/// than the message would skip the sizing but leave bytes the subscriber reads unwritten, or
/// need a length field and zeroed padding on the wire.
pub struct MsgPublisher {
    port: iceoryx2::port::publisher::Publisher<ipc::Service, [u8], ()>,
    buf: Vec<u8>,
}

impl MsgPublisher {
    /// Creates the port on `service`.
    pub fn new(service: &BytesService) -> Result<Self, TransportError> {
        let port = service
            .publisher_builder()
            .initial_max_slice_len(1024)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| match e {
                iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers => {
                    format!("{} already has its one publisher (another process owns it)", service.name().as_str())
                }
                e => format!("cannot create publisher on {}: {e:?}", service.name().as_str()),
            })?;
        Ok(Self { port, buf: Vec::with_capacity(1024) })
    }

    /// Publishes one message.
    pub fn send<T: uav_contract::wire::Message>(&mut self, msg: &T) -> Result<(), TransportError> {
        uav_contract::wire::encode_into(msg, &mut self.buf).map_err(|e| e.to_string())?;
        let sample = self.port.loan_slice_uninit(self.buf.len()).map_err(|e| format!("loan failed: {e:?}"))?;
        let sample = sample.write_from_slice(&self.buf);
        sample.send().map_err(|e| format!("send failed: {e:?}"))?;
        Ok(())
    }
}

/// A subscriber of wire messages.
pub struct MsgSubscriber {
    port: iceoryx2::port::subscriber::Subscriber<ipc::Service, [u8], ()>,
}

impl MsgSubscriber {
    /// Creates the port on `service`.
    pub fn new(service: &BytesService) -> Result<Self, TransportError> {
        let port = service.subscriber_builder().create().map_err(|e| format!("cannot create subscriber: {e:?}"))?;
        Ok(Self { port })
    }

    /// Takes the next message, if any; undecodable samples are reported as errors.
    pub fn next<T: serde::de::DeserializeOwned>(&self) -> Result<Option<T>, TransportError> {
        match self.port.receive() {
            Ok(Some(sample)) => {
                uav_contract::wire::decode::<T>(sample.payload()).map(Some).map_err(|e| TransportError(e.to_string()))
            }
            Ok(None) => Ok(None),
            Err(e) => Err(TransportError(format!("receive failed: {e:?}"))),
        }
    }

    /// Takes the next sample, if any, and hands its bytes to `f`.
    pub fn with_next<R>(&self, f: impl FnOnce(&[u8]) -> R) -> Result<Option<R>, TransportError> {
        match self.port.receive() {
            Ok(Some(sample)) => Ok(Some(f(sample.payload()))),
            Ok(None) => Ok(None),
            Err(e) => Err(TransportError(format!("receive failed: {e:?}"))),
        }
    }

    /// Takes the next message, if any, decoding it into `place` ([`uav_contract::wire::decode_into`]):
    /// `Some(Err)` for a sample that does not decode (then `place` is part-written).
    pub fn next_into<T: uav_contract::wire::codec::DecodeInPlace>(
        &self,
        place: &mut T,
    ) -> Result<Option<Result<(), TransportError>>, TransportError> {
        self.with_next(|bytes| uav_contract::wire::decode_into(bytes, place).map_err(|e| TransportError(e.to_string())))
    }

    /// Drains the queue and returns the last message (None when the queue was empty).
    pub fn latest<T: serde::de::DeserializeOwned>(&self) -> Result<Option<T>, TransportError> {
        let mut last = None;
        while let Some(m) = self.next::<T>()? {
            last = Some(m);
        }
        Ok(last)
    }
}

/// Removes whatever files a run's prefix left under /dev/shm and [`ROOT`], and the node
/// directories they leave empty.
/// Returns how many were removed.
pub fn remove_run_files(prefix: &RunPrefix) -> usize {
    let files = run_files(prefix);
    let removed = files.iter().filter(|p| std::fs::remove_file(p).is_ok()).count();
    // A node's directory (`ROOT/nodes/<id>/`) holds only that node's files: once they are gone
    // it is empty, and is removed too (`remove_dir` refuses a directory that is not empty).
    let root = std::path::Path::new(ROOT);
    for dir in files.iter().filter_map(|p| p.parent()).filter(|d| d.starts_with(root.join("nodes"))) {
        let _ = std::fs::remove_dir(dir);
    }
    removed
}

/// Lists files of a run's prefix still present under /dev/shm and [`ROOT`].
pub fn run_files(prefix: &RunPrefix) -> Vec<std::path::PathBuf> {
    let mut found = Vec::new();
    // ROOT lies under /dev/shm, so one walk covers both.
    let mut dirs = vec![std::path::PathBuf::from("/dev/shm")];
    while let Some(dir) = dirs.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            if e.file_type().map(|t| t.is_dir()).unwrap_or(false) {
                dirs.push(e.path());
            } else if e.file_name().to_string_lossy().starts_with(prefix.as_str()) {
                found.push(e.path());
            }
        }
    }
    found
}

/// The orchestrator's control event as a [`crate::ControlEvent`]: its listener, taken by
/// `try_wait`.
pub struct ControlListener(pub iceoryx2::port::listener::Listener<Ipc>);

impl crate::ControlEvent for ControlListener {
    fn take(&mut self) -> Result<bool, TransportError> {
        self.0.try_wait(|_| {}).map(|n| n > 0).map_err(|e| TransportError(format!("control: {e:?}")))
    }
}

/// A wait set that leaves signals to the process (iceoryx2's own termination handling would
/// replace the orchestrator's Ctrl-C handler).
pub fn waitset() -> Result<WaitSet<Ipc>, TransportError> {
    WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| TransportError(format!("cannot create wait set: {e:?}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_live_process_has_a_stable_start_time_and_a_reaped_one_has_none() {
        let me = std::process::id();
        let start = process_start(me).expect("this process is alive");
        assert_eq!(process_start(me), Some(start));
        let mut child = std::process::Command::new("true").spawn().expect("spawn true");
        let pid = child.id();
        child.wait().expect("wait");
        assert_eq!(process_start(pid), None, "an exited, reaped process is not alive");
    }

    #[test]
    fn a_listener_is_waited_for_until_notified_and_the_wait_leaves_the_notification() {
        let prefix = RunPrefix::new(&format!("wn{}_", std::process::id())).expect("prefix");
        let node = node(&prefix, "waiter").expect("node");
        let l = listener(&node, "ev").expect("listener");
        let n = notifier(&node, "ev").expect("notifier");
        assert_eq!(wait_notified(&l, Duration::from_millis(5)), Ok(false), "nothing notified yet");
        n.notify().expect("notify");
        // A watchdog, not a timing: the notification is already there.
        assert_eq!(wait_notified(&l, Duration::from_secs(10)), Ok(true));
        assert_eq!(wait_notified(&l, Duration::ZERO), Ok(true), "waiting does not take it");
        let mut taken = 0;
        l.try_wait(|_| taken += 1).expect("try_wait");
        assert!(taken > 0);
        assert_eq!(wait_notified(&l, Duration::ZERO), Ok(false), "taken by try_wait");
        drop((l, n, node));
        remove_run_files(&prefix);
    }

    #[test]
    fn a_zombie_is_not_alive() {
        let mut child = std::process::Command::new("true").spawn().expect("spawn true");
        let pid = child.id();
        // Exited but not reaped yet: a zombie until `wait`.
        let t0 = std::time::Instant::now();
        while process_start(pid).is_some() {
            assert!(t0.elapsed() < std::time::Duration::from_secs(10), "watchdog: `true` never exited");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert!(std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok(), "still a zombie");
        child.wait().expect("wait");
    }
}
