//! The iceoryx2 implementation of the link traits: an agent's ports ([`IoxAgent`]) and the
//! plant's ([`IoxPlant`]), over the services [`super`] names and sizes.

use super::{limits, names, BytesService, Ipc, Limits, MsgPublisher, MsgSubscriber};
use crate::{AgentLink, PlantLink, Received, RunPrefix, SharePool, Shares, TransportError};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use std::collections::BTreeMap;
use std::time::Duration;
use uav_contract::ids::UavId;
use uav_contract::wire::agent_to_agent::Share;
use uav_contract::wire::agent_to_plant::AgentMsg;
use uav_contract::wire::plant_to_agent::Sample;

/// iceoryx2: an agent's ports. It waits for the plant's wake-up on its listener's socket
/// ([`super::wait_notified`]), not in a wait set: it has one thing to wait for.
pub struct IoxAgent {
    node: Node<Ipc>,
    sample_sub: MsgSubscriber,
    wake: Listener<Ipc>,
    command: MsgPublisher,
    ack: Notifier<Ipc>,
    share_pub: MsgPublisher,
    share_limits: super::Limits,
    services: BTreeMap<UavId, BytesService>,
    subs: BTreeMap<UavId, MsgSubscriber>,
    plant: super::NodeWatch,
    /// Where samples are decoded before one becomes the caller's.
    scratch: Sample,
}

impl IoxAgent {
    /// Opens UAV `id`'s ports in run `prefix`, its share channels with the run's `share_limits`
    /// ([`limits::share`]); a `rejoin`ing agent first cleans up what dead nodes left (its
    /// previous incarnation's ports).
    pub fn open(prefix: &RunPrefix, id: UavId, share_limits: Limits, rejoin: bool) -> Result<Self, TransportError> {
        let node = super::agent_node(prefix, &format!("uav-{id}"), rejoin)?;
        let sample_sub = super::subscriber(&node, &names::sample(id), limits::SAMPLE)?;
        let wake = super::listener(&node, &names::wake(id))?;
        let command = super::publisher(&node, &names::command(id), limits::COMMAND).map_err(|e| {
            TransportError(format!(
                "UAV {id} is already running in this run, a second agent --id {id} is refused ({e})"
            ))
        })?;
        let ack = super::notifier(&node, &names::ack(id))?;
        let share_pub = super::publisher(&node, &names::share(id), share_limits)?;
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
            plant: super::NodeWatch::new(prefix, "plant"),
            scratch: Sample::blank(),
        })
    }
}

impl AgentLink for IoxAgent {
    fn samples(
        &mut self,
        timeout: Duration,
        sample: &mut Sample,
        bad: &mut Vec<TransportError>,
    ) -> Result<bool, TransportError> {
        let woke = super::wait_notified(&self.wake, timeout)?;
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

    fn to_plant(&mut self, msg: &AgentMsg) -> Result<(), TransportError> {
        self.command.send(msg)?;
        self.ack.notify().map_err(|e| TransportError(format!("ack: {e:?}")))?;
        Ok(())
    }

    fn publish(&mut self, share: &Share) -> Result<(), TransportError> {
        self.share_pub.send(share)
    }

    fn open(&mut self, j: UavId) -> Result<(), TransportError> {
        let svc = match self.services.get(&j) {
            Some(s) => s,
            None => {
                let s = super::bytes_service(&self.node, &names::share(j), self.share_limits)?;
                self.services.entry(j).or_insert(s)
            }
        };
        let sub = MsgSubscriber::new(svc).map_err(|e| {
            TransportError(format!(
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

    fn drain(&mut self, j: UavId, newest: u64, pool: &mut SharePool, out: &mut Shares) -> Result<(), TransportError> {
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

    fn plant_alive(&mut self) -> Result<bool, TransportError> {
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
    pub fn open(
        node: &Node<Ipc>,
        n: usize,
        share_limits: Limits,
        control: Listener<Ipc>,
    ) -> Result<Self, TransportError> {
        let mut samples = Vec::with_capacity(n);
        let mut wakes = Vec::with_capacity(n);
        let mut commands = Vec::with_capacity(n);
        let mut acks = Vec::with_capacity(n);
        for k in UavId::all(n) {
            samples.push(super::publisher(node, &names::sample(k), limits::SAMPLE)?);
            wakes.push(super::notifier(node, &names::wake(k))?);
            commands.push(super::subscriber(node, &names::command(k), limits::COMMAND)?);
            acks.push(super::listener(node, &names::ack(k))?);
        }
        let radio = UavId::all(n)
            .map(|k| super::bytes_service(node, &names::share(k), share_limits))
            .collect::<Result<_, _>>()?;
        let acks: &'static [Listener<Ipc>] = Box::leak(acks.into_boxed_slice());
        let control: &'static Listener<Ipc> = Box::leak(Box::new(control));
        let waitset: &'static WaitSet<Ipc> = Box::leak(Box::new(super::waitset()?));
        let guards = acks
            .iter()
            .map(|l| waitset.attach_notification(l))
            .collect::<Result<_, _>>()
            .map_err(|e| TransportError(format!("attach ack listener: {e:?}")))?;
        let control_guard = waitset
            .attach_notification(control)
            .map_err(|e| TransportError(format!("attach control listener: {e:?}")))?;
        Ok(Self { samples, wakes, commands, acks, waitset, guards, control, control_guard, _radio: radio })
    }
}

impl PlantLink for IoxPlant {
    fn send(&mut self, i: usize, s: &Sample) -> Result<(), TransportError> {
        self.samples[i].send(s)?;
        self.wakes[i].notify().map_err(|e| TransportError(format!("wake {}: {e:?}", i + 1)))?;
        Ok(())
    }

    fn drain(&mut self, i: usize, limit: usize, out: &mut Vec<Received<AgentMsg>>) -> Result<(), TransportError> {
        for _ in 0..limit {
            let mut m = AgentMsg::Subscribed { uav: uav_contract::ids::UavId::from_index(i) };
            match self.commands[i].with_next(|b| uav_contract::wire::decode_into(b, &mut m)) {
                Ok(Some(r)) => out.push(r.map(|()| m).map_err(|e| TransportError(e.to_string()))),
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

    fn wait(&mut self, timeout: Duration, fired: &mut Vec<usize>) -> Result<bool, TransportError> {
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
            .map_err(|e| TransportError(format!("wait: {e:?}")))?;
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
            let node = crate::iceoryx::node(&prefix, "plant").expect("plant node");
            let control = crate::iceoryx::listener(&node, names::CONTROL_EVENT).expect("control");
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
        crate::iceoryx::remove_run_files(&prefix);
    }
}
