//! The transport seam: everything the agent and plant processes send and receive, behind two
//! small traits, so the same runtimes run over iceoryx2 on one host (the default, zero-copy
//! shared memory) or over a network transport.
//!
//! - [`AgentLink`]: an agent's samples from the plant, its answers to the plant, its share, and
//!   the share channels of its current radio neighbours (opened and closed as the radio says).
//! - [`PlantLink`]: the plant's samples to each agent, their answers, and one wait that wakes on
//!   an answer or on the orchestrator's control channel.
//!
//! Messages cross as [`crate::wire`] encodings; a message that does not decode is handed up as
//! an error, never dropped silently, so the runtimes can log and count it. The plant's
//! control and status channels with the orchestrator are always iceoryx2: the orchestrator and
//! the plant run on the same host (the plant is the simulated world).

use crate::ids::UavId;
use crate::ipc::{self, limits, names, BytesService, Ipc, IpcError, Limits, MsgPublisher, MsgSubscriber, RunPrefix};
use crate::wire::agent_to_agent::Share;
use crate::wire::agent_to_plant::AgentMsg;
use crate::wire::plant_to_agent::Sample;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Duration;

pub mod zenoh;

/// A message received, or why it could not be decoded.
pub type Received<T> = Result<T, IpcError>;
/// Neighbours' shares as an agent's transport hands them over ([`AgentLink::drain`]).
pub type Shares = Vec<Received<Arc<Share>>>;

/// Which transport carries a run's agent traffic.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TransportKind {
    /// iceoryx2 shared memory, one host (the default).
    #[default]
    Iceoryx2,
    /// Zenoh over TCP: the plant is the run's router, every agent a client (`--zenoh-endpoint`).
    Zenoh,
}

/// Who drives time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize)]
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
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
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
    fn samples(&mut self, timeout: Duration, sample: &mut Sample, bad: &mut Vec<IpcError>) -> Result<bool, IpcError>;
    /// Sends a message to the plant and wakes it.
    fn to_plant(&mut self, msg: &AgentMsg) -> Result<(), IpcError>;
    /// Publishes this UAV's share to whoever holds its channel.
    fn publish(&mut self, share: &Share) -> Result<(), IpcError>;
    /// Opens the channel of UAV `j`'s shares.
    fn open(&mut self, j: UavId) -> Result<(), IpcError>;
    /// Closes the channels of every UAV for which `keep` is false.
    fn retain(&mut self, keep: &dyn Fn(UavId) -> bool);
    /// The shares received on `j`'s channel since the last call, oldest first, into `out`,
    /// each decoded into an allocation of `pool` that nobody holds any more: every one, or up
    /// to and including the first of tick `newest` or later. In lockstep the caller passes its
    /// sample's tick: no neighbour can publish a later share before this agent has answered,
    /// so the queue is empty behind that one, and the read that would find it empty (about a
    /// fifth of a share's cost in iceoryx2) is left out; what a late agent leaves is read at
    /// its next tick. `u64::MAX` reads the channel empty.
    fn drain(&mut self, j: UavId, newest: u64, pool: &mut SharePool, out: &mut Shares) -> Result<(), IpcError>;
    /// Whether the plant is still there (checked when samples stop coming).
    fn plant_alive(&mut self) -> Result<bool, IpcError>;
}

/// The allocations an agent decodes its neighbours' shares into. A received share is held by
/// the inbox until delivered and by the brain until the sender's next one replaces it; once
/// both let go, the pool's own `Arc` is the only one left, and the next share decodes into it
/// ([`crate::wire::decode_into`]): heartbeat lists and cost rows refilled in their capacity,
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
    pub fn decode(&mut self, bytes: &[u8]) -> Result<Arc<Share>, crate::wire::WireError> {
        let n = self.kept.len();
        let free = (0..n).map(|k| (self.next + k) % n).find(|&i| Arc::get_mut(&mut self.kept[i]).is_some());
        let i = match free {
            Some(i) => i,
            None if n < Self::KEEP => {
                self.kept.push(Arc::new(Share::blank(crate::ids::UavId::from_index(0))));
                n
            }
            None => return crate::wire::decode::<Share>(bytes).map(Arc::new),
        };
        let place = Arc::get_mut(&mut self.kept[i]).expect("nobody else holds it");
        crate::wire::decode_into(bytes, place)?;
        self.next = i + 1;
        Ok(Arc::clone(&self.kept[i]))
    }

    /// Decodes `bytes` as [`Self::decode`] does onto the end of `out`; returns whether a drain
    /// bounded by `newest` ([`AgentLink::drain`]) reads on: false after a share of tick
    /// `newest` or later.
    pub fn decode_onto(&mut self, bytes: &[u8], newest: u64, out: &mut Shares) -> bool {
        let r = self.decode(bytes);
        let on = !r.as_ref().is_ok_and(|sh| sh.tick >= newest);
        out.push(r.map_err(|e| IpcError(e.to_string())));
        on
    }

    /// How many allocations the pool keeps.
    pub fn kept(&self) -> usize {
        self.kept.len()
    }
}

/// What the plant process needs from its transport to the agents.
pub trait PlantLink {
    /// Sends agent `i` (index) its sample and wakes it.
    fn send(&mut self, i: usize, s: &Sample) -> Result<(), IpcError>;
    /// The messages agent `i` sent since the last call, oldest first, into `out`: at most
    /// `limit` of them (the rest stay queued for the next call). The lockstep's plant reads one
    /// at a time and stops at the agent's answer to the hop, which is the last thing it sends
    /// before its next sample: the read that would find the queue empty is left out.
    fn drain(&mut self, i: usize, limit: usize, out: &mut Vec<Received<AgentMsg>>) -> Result<(), IpcError>;
    /// Waits up to `timeout` for an agent's answer or a control message. Puts the agents whose
    /// answer woke it (their queues are worth reading) into `fired` (cleared) and returns
    /// whether control did.
    fn wait(&mut self, timeout: Duration, fired: &mut Vec<usize>) -> Result<bool, IpcError>;
    /// Re-arms agent `i`'s wake-up after its answer was found without one (lost wake-up).
    fn rearm(&mut self, i: usize);
}

/// iceoryx2: an agent's ports. It waits for the plant's wake-up on its listener's socket
/// ([`ipc::wait_notified`]), not in a wait set: it has one thing to wait for.
pub struct IoxAgent {
    node: Node<Ipc>,
    sample_sub: MsgSubscriber,
    wake: Listener<Ipc>,
    command: MsgPublisher,
    ack: Notifier<Ipc>,
    share_pub: MsgPublisher,
    share_limits: ipc::Limits,
    services: BTreeMap<UavId, BytesService>,
    subs: BTreeMap<UavId, MsgSubscriber>,
    plant: ipc::NodeWatch,
    /// Where samples are decoded before one becomes the caller's.
    scratch: Sample,
}

impl IoxAgent {
    /// Opens UAV `id`'s ports in run `prefix`, its share channels with the run's `share_limits`
    /// ([`limits::share`]); a `rejoin`ing agent first cleans up what dead nodes left (its
    /// previous incarnation's ports).
    pub fn open(prefix: &RunPrefix, id: UavId, share_limits: Limits, rejoin: bool) -> Result<Self, IpcError> {
        let node = ipc::agent_node(prefix, &format!("uav-{id}"), rejoin)?;
        let sample_sub = ipc::subscriber(&node, &names::sample(id), limits::SAMPLE)?;
        let wake = ipc::listener(&node, &names::wake(id))?;
        let command = ipc::publisher(&node, &names::command(id), limits::COMMAND).map_err(|e| {
            IpcError(format!("UAV {id} is already running in this run, a second agent --id {id} is refused ({e})"))
        })?;
        let ack = ipc::notifier(&node, &names::ack(id))?;
        let share_pub = ipc::publisher(&node, &names::share(id), share_limits)?;
        Ok(Self {
            node,
            sample_sub,
            wake,
            command,
            ack,
            share_pub,
            share_limits,
            services: BTreeMap::new(),
            subs: BTreeMap::new(),
            plant: ipc::NodeWatch::new(prefix, "plant"),
            scratch: Sample::blank(),
        })
    }
}

impl AgentLink for IoxAgent {
    fn samples(&mut self, timeout: Duration, sample: &mut Sample, bad: &mut Vec<IpcError>) -> Result<bool, IpcError> {
        let woke = ipc::wait_notified(&self.wake, timeout)?;
        // Consume exactly the wake-up the wait reported.
        if woke {
            let _ = self.wake.try_wait(|_| {});
        }
        let (mut any, mut fresh) = (false, false);
        // The subscriber holds one sample, the newest (`limits::SAMPLE`), so one read takes
        // whatever came: a sample published after it comes with a notification of its own,
        // which the next wait finds. It decodes into the scratch one, which becomes `sample`
        // when it decodes: a damaged sample never leaves `sample` part-written.
        match self.sample_sub.next_into(&mut self.scratch) {
            Ok(Some(Ok(()))) => {
                std::mem::swap(sample, &mut self.scratch);
                (any, fresh) = (true, true);
            }
            Ok(Some(Err(e))) => {
                any = true;
                bad.push(e);
            }
            Ok(None) => {}
            // iceoryx2 could not hand a sample over: reported like a damaged one, and the
            // queue is read again on the next wake-up.
            Err(e) => bad.push(e),
        }
        if !woke && any {
            // A sample came without its wake-up: re-arm the listener.
            let _ = self.wake.try_wait(|_| {});
        }
        Ok(fresh)
    }

    fn to_plant(&mut self, msg: &AgentMsg) -> Result<(), IpcError> {
        self.command.send(msg)?;
        self.ack.notify().map_err(|e| IpcError(format!("ack: {e:?}")))?;
        Ok(())
    }

    fn publish(&mut self, share: &Share) -> Result<(), IpcError> {
        self.share_pub.send(share)
    }

    fn open(&mut self, j: UavId) -> Result<(), IpcError> {
        let svc = match self.services.get(&j) {
            Some(s) => s,
            None => {
                let s = ipc::bytes_service(&self.node, &names::share(j), self.share_limits)?;
                self.services.entry(j).or_insert(s)
            }
        };
        let sub = MsgSubscriber::new(svc).map_err(|e| {
            IpcError(format!(
                "subscribing to UAV {j}'s shares (its channel admits {} subscribers: every UAV the schedule links \
                 to it, and two dead ports): {}",
                self.share_limits.subscribers, e.0
            ))
        })?;
        self.subs.insert(j, sub);
        Ok(())
    }

    fn retain(&mut self, keep: &dyn Fn(UavId) -> bool) {
        self.subs.retain(|j, _| keep(*j));
    }

    fn drain(&mut self, j: UavId, newest: u64, pool: &mut SharePool, out: &mut Shares) -> Result<(), IpcError> {
        if let Some(sub) = self.subs.get(&j) {
            loop {
                match sub.with_next(|bytes| pool.decode_onto(bytes, newest, out)) {
                    Ok(Some(true)) => {}
                    Ok(Some(false)) | Ok(None) => break,
                    // Reported like a damaged share; the queue is read again next tick.
                    Err(e) => {
                        out.push(Err(e));
                        break;
                    }
                }
            }
        }
        Ok(())
    }

    fn plant_alive(&mut self) -> Result<bool, IpcError> {
        self.plant.alive()
    }
}

/// iceoryx2: the plant's ports to every agent, and one wait set over every agent's ack and the
/// orchestrator's control event (leaked to `'static` like the agent's: one plant per process).
pub struct IoxPlant {
    samples: Vec<MsgPublisher>,
    wakes: Vec<Notifier<Ipc>>,
    commands: Vec<MsgSubscriber>,
    acks: &'static [Listener<Ipc>],
    waitset: &'static WaitSet<Ipc>,
    guards: Vec<WaitSetGuard<'static, 'static, Ipc>>,
    control: &'static Listener<Ipc>,
    control_guard: WaitSetGuard<'static, 'static, Ipc>,
    _radio: Vec<BytesService>,
}

impl IoxPlant {
    /// Opens the plant's side for `n` UAVs on `node`; `control` is the orchestrator's control
    /// event listener, waited on together with the agents' acks. The plant also creates every
    /// share service of the run (the radio's channels) and holds them, so every service exists
    /// before any agent starts.
    pub fn open(node: &Node<Ipc>, n: usize, share_limits: Limits, control: Listener<Ipc>) -> Result<Self, IpcError> {
        let mut samples = Vec::with_capacity(n);
        let mut wakes = Vec::with_capacity(n);
        let mut commands = Vec::with_capacity(n);
        let mut acks = Vec::with_capacity(n);
        for k in UavId::all(n) {
            samples.push(ipc::publisher(node, &names::sample(k), limits::SAMPLE)?);
            wakes.push(ipc::notifier(node, &names::wake(k))?);
            commands.push(ipc::subscriber(node, &names::command(k), limits::COMMAND)?);
            acks.push(ipc::listener(node, &names::ack(k))?);
        }
        let radio = UavId::all(n)
            .map(|k| ipc::bytes_service(node, &names::share(k), share_limits))
            .collect::<Result<_, _>>()?;
        let acks: &'static [Listener<Ipc>] = Box::leak(acks.into_boxed_slice());
        let control: &'static Listener<Ipc> = Box::leak(Box::new(control));
        let waitset: &'static WaitSet<Ipc> = Box::leak(Box::new(ipc::waitset()?));
        let guards = acks
            .iter()
            .map(|l| waitset.attach_notification(l))
            .collect::<Result<_, _>>()
            .map_err(|e| IpcError(format!("attach ack listener: {e:?}")))?;
        let control_guard =
            waitset.attach_notification(control).map_err(|e| IpcError(format!("attach control listener: {e:?}")))?;
        Ok(Self { samples, wakes, commands, acks, waitset, guards, control, control_guard, _radio: radio })
    }
}

impl PlantLink for IoxPlant {
    fn send(&mut self, i: usize, s: &Sample) -> Result<(), IpcError> {
        self.samples[i].send(s)?;
        self.wakes[i].notify().map_err(|e| IpcError(format!("wake {}: {e:?}", i + 1)))?;
        Ok(())
    }

    fn drain(&mut self, i: usize, limit: usize, out: &mut Vec<Received<AgentMsg>>) -> Result<(), IpcError> {
        for _ in 0..limit {
            let mut m = AgentMsg::Subscribed { uav: crate::ids::UavId::from_index(i) };
            match self.commands[i].with_next(|b| crate::wire::decode_into(b, &mut m)) {
                Ok(Some(r)) => out.push(r.map(|()| m).map_err(|e| IpcError(e.to_string()))),
                Ok(None) => return Ok(()),
                // iceoryx2 could not hand a message over: reported, read again next time.
                Err(e) => {
                    out.push(Err(e));
                    return Ok(());
                }
            }
        }
        Ok(())
    }

    fn wait(&mut self, timeout: Duration, fired: &mut Vec<usize>) -> Result<bool, IpcError> {
        fired.clear();
        let mut control = false;
        let (guards, control_guard) = (&self.guards, &self.control_guard);
        self.waitset
            .wait_and_process_once_with_timeout(
                |id| {
                    if id.has_event_from(control_guard) {
                        control = true;
                    }
                    for (i, g) in guards.iter().enumerate() {
                        if id.has_event_from(g) {
                            fired.push(i);
                        }
                    }
                    CallbackProgression::Continue
                },
                timeout,
            )
            .map_err(|e| IpcError(format!("wait: {e:?}")))?;
        // Consume exactly the notifications the wait set reported.
        for &i in fired.iter() {
            let _ = self.acks[i].try_wait(|_| {});
        }
        if control {
            let _ = self.control.try_wait(|_| {});
        }
        Ok(control)
    }

    fn rearm(&mut self, i: usize) {
        let _ = self.acks[i].try_wait(|_| {});
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::agent_to_agent::Heard;
    use crate::wire::{encode_into, WireError};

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

    /// The bounded reads over real iceoryx2 ports, in this process under a prefix of its own:
    /// an agent takes the newest sample in one read; its share drain stops after the share of
    /// the tick it is given, leaving the rest for its next call; the plant reads an agent's
    /// queue `limit` messages at a time.
    #[test]
    fn the_lockstep_reads_stop_where_nothing_newer_can_be_queued_and_lose_nothing() {
        let prefix = RunPrefix::new(&format!("br{}_", std::process::id())).expect("prefix");
        let (one, two) = (UavId::new(1).expect("id"), UavId::new(2).expect("id"));
        let share_limits = limits::share(4, 1);
        {
            let node = ipc::node(&prefix, "plant").expect("plant node");
            let control = ipc::listener(&node, names::CONTROL_EVENT).expect("control");
            let mut plant = IoxPlant::open(&node, 2, share_limits, control).expect("plant ports");
            let mut a = IoxAgent::open(&prefix, one, share_limits, false).expect("agent 1");
            let mut b = IoxAgent::open(&prefix, two, share_limits, false).expect("agent 2");
            b.open(one).expect("2 hears 1");

            // Two samples before the agent looks: it takes the newest, and nothing is left.
            let mut s = Sample::blank();
            for tick in [7, 8] {
                s.tick = tick;
                plant.send(0, &s).expect("send");
            }
            let (mut got, mut bad) = (Sample::blank(), Vec::new());
            assert_eq!(a.samples(Duration::from_secs(10), &mut got, &mut bad), Ok(true));
            assert_eq!((got.tick, bad.len()), (8, 0));
            assert_eq!(a.samples(Duration::ZERO, &mut got, &mut bad), Ok(false), "no older sample queued");

            // Shares of ticks 5, 6 and 7 queued: drained up to tick 6, then the rest.
            for tick in 5..=7 {
                let mut sh = Share::blank(one);
                sh.tick = tick;
                a.publish(&sh).expect("publish");
            }
            let (mut pool, mut out) = (SharePool::new(), Vec::new());
            let ticks = |out: &mut Shares| -> Vec<u64> { out.drain(..).map(|r| r.expect("decodes").tick).collect() };
            b.drain(one, 6, &mut pool, &mut out).expect("drain");
            assert_eq!(ticks(&mut out), [5, 6]);
            b.drain(one, u64::MAX, &mut pool, &mut out).expect("drain");
            assert_eq!(ticks(&mut out), [7], "the share behind the bound is read next time");
            b.drain(one, u64::MAX, &mut pool, &mut out).expect("drain");
            assert!(out.is_empty());

            // The plant: one message a call with limit 1, then the rest.
            a.to_plant(&AgentMsg::Ready { uav: one, pid: 1 }).expect("ready");
            for tick in [8, 9] {
                a.to_plant(&AgentMsg::Command { uav: one, tick, u: [0.0; 2], leaving: false }).expect("command");
            }
            let mut msgs = Vec::new();
            plant.drain(0, 1, &mut msgs).expect("drain");
            assert!(matches!(msgs[..], [Ok(AgentMsg::Ready { .. })]), "{msgs:?}");
            msgs.clear();
            plant.drain(0, usize::MAX, &mut msgs).expect("drain");
            let answered: Vec<u64> = msgs
                .iter()
                .map(|m| match m {
                    Ok(AgentMsg::Command { tick, .. }) => *tick,
                    other => panic!("{other:?}"),
                })
                .collect();
            assert_eq!(answered, [8, 9]);
        }
        ipc::remove_run_files(&prefix);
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
