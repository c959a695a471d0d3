//! The same mission in one process, without IPC: the plant's world and one brain per UAV,
//! driven by the lockstep's rules that the plant and agent processes follow
//! ([`uav_contract::lockstep`]): the [`Lockstep`] decides who is sent each hop's sample, which
//! answer counts and which command each body gets; each agent's [`Inbox`] decides which shares
//! it hears (with one period of latency those its radio neighbours published at tick k-1;
//! without latency those of tick k, published in a first hop). A share reaches every UAV that
//! holds a channel to its sender when it is sent, as an iceoryx2 subscriber would. It writes the same run
//! directory, so the analysis, the tests and the multi-process runs speak of the same files;
//! `orchestrator simulate` exposes it for quick studies and as a reference for determinism.

use anyhow::{Context, Result};
use std::path::Path;
use std::sync::Arc;
use uav_brain::brain::Brain;
use uav_contract::ids::UavId;
use uav_contract::jsonl::JsonlLog;
use uav_contract::lockstep::{self, Answer, Inbox, Lockstep, Verdict};
use uav_contract::records::write_agent_events;
use uav_contract::records::{sample_every, TrajectoryWriter};
use uav_contract::scenario::{Fault, Scenario};
use uav_contract::wire::agent_to_agent::Share;
use uav_contract::wire::agent_to_plant::AgentMsg;
use uav_contract::wire::plant_to_agent::{Hop, Sample};
use uav_world::{BodyState, World};

struct SimAgent {
    brain: Brain,
    log: JsonlLog,
    inbox: Inbox,
    /// This UAV's earlier shares as sent ([`keep`]).
    pool: Vec<Arc<Share>>,
}

/// At most this many earlier shares are kept per UAV: a share is held by its receivers' inboxes
/// for the radio latency and by their brains until the next share from the same sender.
const POOL: usize = 8;

/// Keeps `share`, just sent, among its sender's shares in flight, and hands the brain back an
/// earlier one that no receiver holds any more: its allocation and lists carry the brain's
/// next share ([`Brain::recycle`]), so a steady tick allocates no share.
fn keep(pool: &mut Vec<Arc<Share>>, share: &Arc<Share>, brain: &mut Brain) {
    if let Some(i) = pool.iter().position(|a| Arc::strong_count(a) == 1) {
        brain.recycle(pool.swap_remove(i));
    }
    if pool.len() == POOL {
        pool.remove(0);
    }
    pool.push(Arc::clone(share));
}

impl SimAgent {
    /// Ends this UAV's process: what its batched log holds goes to disk, an error reported.
    fn close(mut self) -> std::io::Result<()> {
        self.log.flush()
    }
}

/// Hands each share to every UAV holding a channel to its sender (a stopped one too: its
/// subscriber still receives). One allocation per share, held by every receiver; each inbox
/// walks its own channels (its radio neighbours), not the whole swarm. `shares` is emptied
/// (left all `None`) for the next hop.
fn broadcast(
    agents: &mut [Option<SimAgent>],
    shares: &mut [Option<Arc<Share>>],
    sent: &mut [Option<Arc<Share>>],
    open: &mut Vec<UavId>,
) {
    for (i, (a, s)) in sent.iter_mut().zip(shares.iter_mut()).enumerate() {
        *a = s.take();
        if let (Some(sh), Some(slot)) = (a.as_ref(), agents[i].as_mut()) {
            keep(&mut slot.pool, sh, &mut slot.brain);
        }
    }
    for slot in agents.iter_mut().flatten() {
        open.clear();
        open.extend(slot.inbox.channels());
        for &j in open.iter() {
            if let Some(Some(sh)) = sent.get(j.index()) {
                slot.inbox.receive(j, Arc::clone(sh));
            }
        }
    }
    sent.fill(None);
}

/// Agents whose body the failsafe landed (no command for `FAILSAFE_LAND_S`) leave, as the
/// plant tells their processes: each logs its `stopped` event on that end sample.
fn failsafe_landings(world: &World, lock: &mut Lockstep, agents: &mut [Option<SimAgent>], every: u64) -> Result<()> {
    for (i, a) in agents.iter_mut().enumerate() {
        if world.bodies[i].state != BodyState::Landed {
            continue;
        }
        lock.gone(i);
        if let Some(mut slot) = a.take() {
            let stopped = slot.brain.stopped();
            write_agent_events(&mut slot.log, UavId::from_index(i), world.tick / every, world.t(), &[stopped])?;
            slot.close()?;
        }
    }
    Ok(())
}

/// Runs `scenario` in-process into `dir`; returns the ticks run.
pub fn simulate(scenario: &Scenario, dir: &Path) -> Result<u64> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let n = scenario.n();
    let plan = scenario.plan();
    let delay = scenario.hardware.delay_ticks;
    let mut world = World::new(scenario);
    let mut agents: Vec<Option<SimAgent>> = Vec::with_capacity(n);
    let mut lock = Lockstep::new(n);
    for id in UavId::all(n) {
        lock.ready(id.index());
        let log = JsonlLog::open_batched(&dir.join(format!("agent-{id}.jsonl")))?;
        agents.push(Some(SimAgent {
            brain: Brain::new(id, 0, plan.clone())?,
            log,
            inbox: Inbox::new(id, delay),
            pool: Vec::new(),
        }));
    }
    let mut traj = TrajectoryWriter::create(dir, sample_every(scenario.dt, scenario.output.sample_period))?;
    let faults = scenario.all_faults();
    let ticks = scenario.ticks();
    // A frozen agent (Fault::Freeze) skips its steps until this tick; its body gets no command.
    let mut frozen_until: Vec<u64> = vec![0; n];
    let every = scenario.control_every();
    let mut shares = Vec::new();
    let mut open = Vec::new();
    // Kept across ticks, so a tick allocates nothing of its own: the sample of each UAV (its
    // vectors reused), who is sent one, and the shares of a hop before and after they are sent.
    let mut samples: Vec<Sample> = UavId::all(n).map(|id| world.sample(id)).collect();
    let mut sampled = vec![false; n];
    let mut hop_shares: Vec<Option<Arc<Share>>> = vec![None; n];
    let mut sent: Vec<Option<Arc<Share>>> = vec![None; n];
    for k in 0..ticks {
        for f in &faults {
            match f {
                Fault::Kill { uav, at } if scenario.tick_of(*at) == k => {
                    if let Some(slot) = agents[uav.index()].take() {
                        slot.close()?;
                    }
                    lock.gone(uav.index());
                    world.take_down(*uav);
                }
                Fault::Freeze { uav, at, seconds } if scenario.tick_of(*at) == k => {
                    frozen_until[uav.index()] = k + (seconds / scenario.dt).round() as u64;
                }
                Fault::Rejoin { uav, at } if scenario.tick_of(*at) == k => {
                    let i = uav.index();
                    if agents[i].is_none() {
                        let log = JsonlLog::open_batched(&dir.join(format!("agent-{uav}.jsonl")))?;
                        // Its process computes first at the next control tick, which is its
                        // incarnation (as the agent process takes its first sample's tick).
                        let incarnation = k.div_ceil(every);
                        agents[i] = Some(SimAgent {
                            brain: Brain::new(*uav, incarnation as u32, plan.clone())?,
                            log,
                            inbox: Inbox::new(*uav, delay),
                            pool: Vec::new(),
                        });
                        world.rejoin(*uav);
                        lock.restarted(i);
                        lock.ready(i);
                    }
                }
                _ => {}
            }
        }
        traj.record(world.tick, world.trajectory_rows())?;
        if !world.control_tick() {
            // Between control ticks the agents sleep and their commands are held.
            world.step(lock.commands());
            failsafe_landings(&world, &mut lock, &mut agents, every)?;
            continue;
        }
        let kc = k / every;
        lock.start_tick(kc);
        // Who is sent this tick's samples and computes (a frozen agent's process sleeps through
        // them); its inbox follows the radio first.
        for i in 0..n {
            sampled[i] = false;
            let Some(slot) = agents[i].as_mut() else { continue };
            if !lock.addressed(i) || world.bodies[i].state != BodyState::Flying || k < frozen_until[i] {
                continue;
            }
            world.sample_into(UavId::from_index(i), &mut samples[i]);
            slot.inbox.follow(&samples[i]);
            sampled[i] = true;
        }
        for &hop in lockstep::hops(delay) {
            lock.start_hop(hop);
            for i in 0..n {
                let Some(slot) = agents[i].as_mut() else { continue };
                if !sampled[i] || !lock.addressed(i) {
                    continue;
                }
                let sample = &samples[i];
                if hop == Hop::Share {
                    // The first hop: every share of this instant, before any command.
                    hop_shares[i] = slot.brain.share_first(sample);
                    lock.answer(i, Answer::Shared { tick: kc });
                    continue;
                }
                let id = UavId::from_index(i);
                slot.inbox.deliver(sample, &mut shares);
                let out = slot.brain.step(sample, &shares);
                write_agent_events(&mut slot.log, id, kc, sample.t, &out.events)?;
                slot.brain.recycle_events(out.events);
                hop_shares[i] = out.share;
                if let AgentMsg::Command { tick, u, leaving, .. } = out.command {
                    if let Verdict::Counted { leaving: true, .. } = lock.answer(i, Answer::Command { tick, u, leaving })
                    {
                        world.bodies[i].state = BodyState::Landed;
                        if let Some(slot) = agents[i].take() {
                            slot.close()?;
                        }
                    }
                }
            }
            // Who did not answer (a frozen agent) missed the deadline.
            lock.end_hop();
            broadcast(&mut agents, &mut hop_shares, &mut sent, &mut open);
        }
        world.step(lock.commands());
        failsafe_landings(&world, &mut lock, &mut agents, every)?;
    }
    traj.record(world.tick, world.trajectory_rows())?;
    traj.finish()?;
    // As the agent processes do on the plant's end sample.
    for (i, slot) in agents.iter_mut().enumerate() {
        if let Some(mut slot) = slot.take() {
            if world.bodies[i].state == BodyState::Flying {
                write_agent_events(
                    &mut slot.log,
                    UavId::from_index(i),
                    world.tick / every,
                    world.t(),
                    &[slot.brain.stopped()],
                )?;
            }
            slot.close()?;
        }
    }
    Ok(ticks)
}
