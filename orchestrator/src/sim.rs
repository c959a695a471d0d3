//! The same mission in one process, without IPC: the plant's world and one brain per UAV,
//! stepped in the lockstep order of the multi-process runtime (at tick k every agent reads its
//! sample k and the shares its radio neighbours published at tick k-1). It writes the same run
//! directory, so the analysis, the tests and the multi-process runs speak of the same files;
//! `orchestrator simulate` exposes it for quick studies and as a reference for determinism.

use anyhow::{Context, Result};
use std::path::Path;
use uav_agent::brain::Brain;
use uav_agent::log::write_events;
use uav_contract::ids::UavId;
use uav_contract::jsonl::JsonlLog;
use uav_contract::scenario::{Fault, Scenario};
use uav_contract::wire::agent_to_agent::Share;
use uav_contract::wire::agent_to_plant::AgentMsg;
use uav_plant::record::{sample_every, TrajectoryWriter};
use uav_plant::world::{BodyState, World};

struct Slot {
    brain: Brain,
    log: JsonlLog,
    /// Its first control tick: it hears no share older than that (see the agent runtime).
    first: Option<u64>,
    /// The control tick each radio channel it holds was opened (see the agent runtime).
    opened: std::collections::BTreeMap<UavId, u64>,
}

/// Runs `scenario` in-process into `dir`; returns the ticks run.
pub fn simulate(scenario: &Scenario, dir: &Path) -> Result<u64> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let n = scenario.n();
    let plan = scenario.plan();
    let mut world = World::new(scenario);
    let mut agents: Vec<Option<Slot>> = Vec::with_capacity(n);
    for id in UavId::all(n) {
        let log = JsonlLog::open(&dir.join(format!("agent-{id}.jsonl")))?;
        agents.push(Some(Slot {
            brain: Brain::new(id, 0, plan.clone())?,
            log,
            first: None,
            opened: Default::default(),
        }));
    }
    let mut traj = TrajectoryWriter::create(dir, sample_every(scenario.dt, scenario.output.sample_period))?;
    let faults = scenario.all_faults();
    // The shares of the last `delay` control ticks, oldest first: a share sent at tick k is
    // heard at tick k + delay.
    let delay = scenario.hardware.delay_ticks.max(1) as usize;
    let mut sent: std::collections::VecDeque<Vec<Option<Share>>> = (0..delay).map(|_| vec![None; n]).collect();
    let ticks = scenario.ticks();
    let mut commands: Vec<Option<[f64; 2]>> = vec![None; n];
    // A frozen agent (Fault::Freeze) skips its steps until this tick; its body gets no command.
    let mut frozen_until: Vec<u64> = vec![0; n];
    let every = scenario.control_every();
    for k in 0..ticks {
        for f in &faults {
            match f {
                Fault::Kill { uav, at } if scenario.tick_of(*at) == k => {
                    agents[uav.index()] = None;
                    world.take_down(*uav);
                }
                Fault::Freeze { uav, at, seconds } if scenario.tick_of(*at) == k => {
                    frozen_until[uav.index()] = k + (seconds / scenario.dt).round() as u64;
                }
                Fault::Rejoin { uav, at } if scenario.tick_of(*at) == k => {
                    let i = uav.index();
                    if agents[i].is_none() {
                        let log = JsonlLog::open(&dir.join(format!("agent-{uav}.jsonl")))?;
                        // Its process computes first at the next control tick, which is its
                        // incarnation (as the agent process takes its first sample's tick).
                        let incarnation = k.div_ceil(every);
                        agents[i] = Some(Slot {
                            brain: Brain::new(*uav, incarnation as u32, plan.clone())?,
                            log,
                            first: None,
                            opened: Default::default(),
                        });
                        world.rejoin(*uav);
                    }
                }
                _ => {}
            }
        }
        traj.record(&world)?;
        if !world.control_tick() {
            // Between control ticks the agents sleep and their commands are held.
            world.step(&commands);
            continue;
        }
        let kc = k / every;
        let mut next_shares: Vec<Option<Share>> = vec![None; n];
        for i in 0..n {
            commands[i] = None;
            let Some(slot) = agents[i].as_mut() else { continue };
            if world.bodies[i].state != BodyState::Flying || k < frozen_until[i] {
                continue;
            }
            let first = *slot.first.get_or_insert(kc);
            let id = UavId::from_index(i);
            let sample = world.sample(id);
            let wanted = |j: &UavId| sample.neighbours.contains(j) || sample.links_soon.contains(j);
            slot.opened.retain(|j, _| wanted(j));
            for &j in sample.neighbours.iter().chain(&sample.links_soon) {
                slot.opened.entry(j).or_insert(kc);
            }
            let due = &sent[0];
            let shares: Vec<Share> = sample
                .neighbours
                .iter()
                .filter_map(|&j| due[j.index()].clone())
                .filter(|sh| sh.tick >= first && sh.tick >= slot.opened.get(&sh.from).copied().unwrap_or(0))
                .collect();
            let out = slot.brain.step(&sample, &shares);
            write_events(&mut slot.log, id, kc, sample.t, &out.events)?;
            next_shares[i] = out.share;
            if let AgentMsg::Command { u, leaving, .. } = out.command {
                commands[i] = Some(u);
                if leaving {
                    world.bodies[i].state = BodyState::Landed;
                    agents[i] = None;
                }
            }
        }
        sent.pop_front();
        sent.push_back(next_shares);
        world.step(&commands);
    }
    traj.record(&world)?;
    traj.finish()?;
    // As the agent processes do on the plant's end sample.
    for (i, slot) in agents.iter_mut().enumerate() {
        if let Some(slot) = slot {
            if world.bodies[i].state == BodyState::Flying {
                write_events(
                    &mut slot.log,
                    UavId::from_index(i),
                    world.tick / every,
                    world.t(),
                    &[slot.brain.stopped()],
                )?;
            }
        }
    }
    Ok(ticks)
}
