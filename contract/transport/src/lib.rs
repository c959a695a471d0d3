//! The transport seam: everything the agent and plant processes send and receive, behind two
//! small traits, so the same runtimes run over iceoryx2 on one host (the default, zero-copy
//! shared memory) or over a network transport.
//!
//! - [`AgentLink`]: an agent's samples from the plant, its answers to the plant, its share, and
//!   the share channels of its current radio neighbours (opened and closed as the radio says).
//! - [`PlantLink`]: the plant's samples to each agent, their answers, and one wait that wakes on
//!   an answer or on the orchestrator's control channel.
//!
//! Messages cross as [`uav_contract::wire`] encodings; a message that does not decode is handed
//! up as an error, never dropped silently, so the runtimes can log and count it. The plant's
//! control and status channels with the orchestrator are always iceoryx2: the orchestrator and
//! the plant run on the same host (the plant is the simulated world).
//!
//! Modules: [`iceoryx`] (the run's iceoryx2 services and the default links), `zenoh` (cargo
//! feature `zenoh`, on by default: the links over a network), `cli` (cargo feature `cli`, on by
//! default: the command-line arguments every child process of a run takes). Nothing of the brain
//! or the world is here: this crate only moves [`uav_contract`]'s messages.

use std::sync::Arc;
use std::time::Duration;
use uav_contract::ids::UavId;
use uav_contract::wire::agent_to_agent::Share;
use uav_contract::wire::agent_to_plant::AgentMsg;
use uav_contract::wire::plant_to_agent::Sample;

#[cfg(feature = "cli")]
pub mod cli;
pub mod iceoryx;
mod prefix;
#[cfg(feature = "zenoh")]
pub mod zenoh;

pub use prefix::{InvalidPrefix, RunPrefix};

/// A transport operation failed; the message names the node, service, key or port and the
/// transport's own reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct TransportError(pub String);

impl From<String> for TransportError {
    fn from(s: String) -> Self {
        Self(s)
    }
}

/// A message received, or why it could not be decoded.
pub type Received<T> = Result<T, TransportError>;
/// Neighbours' shares as an agent's transport hands them over ([`AgentLink::drain`]).
pub type Shares = Vec<Received<Arc<Share>>>;

/// Which transport carries a run's agent traffic.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum TransportKind {
    /// iceoryx2 shared memory, one host (the default).
    #[default]
    Iceoryx2,
    /// Zenoh over a network: the plant is the run's router, every agent a client
    /// (`--zenoh-endpoint`; TLS with a certificate per process unless `--zenoh-insecure`).
    Zenoh,
}

/// Who drives time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum Clock {
    /// The plant integrates tick k only after every live agent answered it or its deadline
    /// passed; a run is reproducible (the default).
    #[default]
    Lockstep,
    /// No lockstep: the plant integrates in real time and applies the newest command each agent
    /// sent; an agent computes on each sample with whatever its neighbours last sent, as on
    /// real companion computers. Not reproducible.
    Wall,
}

/// How the plant waits for the answers of a lockstep hop over iceoryx2 (Zenoh always blocks).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Wait {
    /// Reads the answer queues of the agents still awaited, and yields its core between two
    /// reads (`sched_yield`): the agents that share its core run at once, and an answer costs
    /// the plant no wake-up. The plant's core is busy while a hop is open, at most until the
    /// tick deadline.
    #[default]
    Poll,
    /// Sleeps in its wait set until an agent's ack event wakes it (one wake-up per answer).
    Block,
}

/// What an agent process needs from its transport.
pub trait AgentLink {
    /// Waits up to `timeout` for the plant to wake this agent, then takes the newest sample that
    /// came since the last call (older ones are not kept: over iceoryx2 the subscriber holds
    /// one, over Zenoh every queued one is read): when it decodes it is written into `sample`
    /// (its lists refilled in their capacity) and true returned; false when none came or none
    /// decoded (`sample` unchanged). Why each undecodable one was refused goes to `bad`.
    fn samples(
        &mut self,
        timeout: Duration,
        sample: &mut Sample,
        bad: &mut Vec<TransportError>,
    ) -> Result<bool, TransportError>;
    /// Sends a message to the plant and wakes it.
    fn to_plant(&mut self, msg: &AgentMsg) -> Result<(), TransportError>;
    /// Publishes this UAV's share to whoever holds its channel.
    fn publish(&mut self, share: &Share) -> Result<(), TransportError>;
    /// Opens the channel of UAV `j`'s shares.
    fn open(&mut self, j: UavId) -> Result<(), TransportError>;
    /// Closes the channels of every UAV for which `keep` is false.
    fn retain(&mut self, keep: &dyn Fn(UavId) -> bool);
    /// The shares received on `j`'s channel since the last call, oldest first, into `out`,
    /// each decoded into an allocation of `pool` that nobody holds any more: every one, or up
    /// to and including the first of tick `newest` or later. In lockstep the caller passes its
    /// sample's tick: no neighbour can publish a later share before this agent has answered,
    /// so the queue is empty behind that one, and the read that would find it empty (about a
    /// fifth of a share's cost in iceoryx2) is left out; what a late agent leaves is read at
    /// its next tick. `u64::MAX` reads the channel empty.
    fn drain(&mut self, j: UavId, newest: u64, pool: &mut SharePool, out: &mut Shares) -> Result<(), TransportError>;
    /// Whether the plant is still there (checked when samples stop coming).
    fn plant_alive(&mut self) -> Result<bool, TransportError>;
}

/// The allocations an agent decodes its neighbours' shares into. A received share is held by
/// the inbox until delivered and by the brain until the sender's next one replaces it; once
/// both let go, the pool's own `Arc` is the only one left, and the next share decodes into it
/// ([`uav_contract::wire::decode_into`]): heartbeat lists and cost rows refilled in their capacity,
/// no `Arc` allocated. A steady tick then allocates nothing to receive.
#[derive(Debug, Default)]
pub struct SharePool {
    kept: Vec<Arc<Share>>,
    /// Where the search for a free one starts: the one after the last taken.
    next: usize,
}

impl SharePool {
    /// At most this many allocations are kept: beyond, a share is decoded into a fresh one
    /// (shares held at once: a few per radio neighbour, at most the inbox's queue each).
    pub const KEEP: usize = 64;

    /// An empty pool.
    pub fn new() -> Self {
        Self::default()
    }

    /// Decodes `bytes` as a share, into a kept allocation nobody else holds when there is one.
    pub fn decode(&mut self, bytes: &[u8]) -> Result<Arc<Share>, uav_contract::wire::WireError> {
        let n = self.kept.len();
        let free = (0..n).map(|k| (self.next + k) % n).find(|&i| Arc::get_mut(&mut self.kept[i]).is_some());
        let i = match free {
            Some(i) => i,
            None if n < Self::KEEP => {
                self.kept.push(Arc::new(Share::blank(uav_contract::ids::UavId::from_index(0))));
                n
            }
            None => return uav_contract::wire::decode::<Share>(bytes).map(Arc::new),
        };
        let place = Arc::get_mut(&mut self.kept[i]).expect("nobody else holds it");
        uav_contract::wire::decode_into(bytes, place)?;
        self.next = i + 1;
        Ok(Arc::clone(&self.kept[i]))
    }

    /// Decodes `bytes` as [`Self::decode`] does onto the end of `out`; returns whether a drain
    /// bounded by `newest` ([`AgentLink::drain`]) reads on: false after a share of tick
    /// `newest` or later.
    pub fn decode_onto(&mut self, bytes: &[u8], newest: u64, out: &mut Shares) -> bool {
        let r = self.decode(bytes);
        let on = !r.as_ref().is_ok_and(|sh| sh.tick >= newest);
        out.push(r.map_err(|e| TransportError(e.to_string())));
        on
    }

    /// How many allocations the pool keeps.
    pub fn kept(&self) -> usize {
        self.kept.len()
    }
}

/// The orchestrator's control event, as a link that cannot wait on it natively watches it
/// while it waits for answers (the Zenoh plant; iceoryx2's waits on it in its wait set).
pub trait ControlEvent {
    /// Whether the event was notified since the last call; takes the notification.
    fn take(&mut self) -> Result<bool, TransportError>;
}

/// What the plant process needs from its transport to the agents.
pub trait PlantLink {
    /// Sends agent `i` (index) its sample and wakes it.
    fn send(&mut self, i: usize, s: &Sample) -> Result<(), TransportError>;
    /// The messages agent `i` sent since the last call, oldest first, into `out`: at most
    /// `limit` of them (the rest stay queued for the next call). The lockstep's plant reads one
    /// at a time and stops at the agent's answer to the hop, which is the last thing it sends
    /// before its next sample: the read that would find the queue empty is left out.
    fn drain(&mut self, i: usize, limit: usize, out: &mut Vec<Received<AgentMsg>>) -> Result<(), TransportError>;
    /// Waits up to `timeout` for an agent's answer or a control message. Puts the agents whose
    /// answer woke it (their queues are worth reading) into `fired` (cleared) and returns
    /// whether control did.
    fn wait(&mut self, timeout: Duration, fired: &mut Vec<usize>) -> Result<bool, TransportError>;
    /// Re-arms agent `i`'s wake-up after its answer was found without one (lost wake-up).
    fn rearm(&mut self, i: usize);
    /// What the transport refused since the last call, one line each (Zenoh's access control:
    /// a member that put or subscribed where it may not), for the plant's log. None by default:
    /// iceoryx2 refuses a second publisher when it opens, so there is nothing to watch.
    fn refusals(&mut self, _out: &mut Vec<String>) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use uav_contract::wire::agent_to_agent::Heard;
    use uav_contract::wire::{encode_into, WireError};

    fn share(from: u64, tick: u64) -> Vec<u8> {
        let mut s = Share::blank(UavId::new(from).expect("id"));
        s.tick = tick;
        s.heard = (1..=8).map(|u| Heard { uav: UavId::new(u).expect("id"), incarnation: 0, tick }).collect();
        let mut buf = Vec::new();
        encode_into(&s, &mut buf).expect("encodes");
        buf
    }

    #[test]
    fn a_share_decodes_into_an_allocation_nobody_holds_any_more() {
        let mut pool = SharePool::new();
        // Held by a receiver (an inbox, a brain): the next share needs another allocation.
        let a = pool.decode(&share(2, 10)).expect("decodes");
        let b = pool.decode(&share(3, 10)).expect("decodes");
        assert!(!Arc::ptr_eq(&a, &b));
        assert_eq!((a.from.get(), a.tick, b.from.get()), (2, 10, 3));
        assert_eq!(pool.kept(), 2);
        // Once let go, its allocation (and its heartbeat list's) carries the next one.
        let (where_a, list_a) = (Arc::as_ptr(&a), a.heard.as_ptr());
        drop(a);
        let c = pool.decode(&share(2, 11)).expect("decodes");
        assert_eq!((Arc::as_ptr(&c), c.heard.as_ptr()), (where_a, list_a));
        assert_eq!((c.tick, c.heard[7].tick), (11, 11));
        assert_eq!(pool.kept(), 2);
        // A steady stream, each share let go after the next came: the pool stays small.
        let mut held = c;
        for t in 12..1000 {
            let next = pool.decode(&share(2, t)).expect("decodes");
            assert_eq!(next.tick, t);
            held = next;
        }
        assert!(pool.kept() <= 3, "{} kept", pool.kept());
        assert_eq!((held.tick, b.tick), (999, 10), "a held share is never written over");
    }

    #[test]
    fn a_damaged_share_is_an_error_and_the_pool_goes_on() {
        let mut pool = SharePool::new();
        let mut bad = share(2, 10);
        bad.truncate(bad.len() - 3);
        assert!(matches!(pool.decode(&bad), Err(WireError::Body(_))));
        let ok = pool.decode(&share(4, 12)).expect("decodes");
        assert_eq!((ok.from.get(), ok.tick, ok.heard.len()), (4, 12, 8));
        // Beyond KEEP held at once, shares still decode (into fresh allocations).
        let held: Vec<_> =
            (0..SharePool::KEEP + 5).map(|t| pool.decode(&share(5, t as u64)).expect("decodes")).collect();
        assert_eq!(pool.kept(), SharePool::KEEP);
        assert!(held.iter().enumerate().all(|(t, s)| s.tick == t as u64));
    }
}
