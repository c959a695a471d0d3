//! The smallest host of a brain: six of them and the world in one plain loop, no IPC, no
//! threads, no clock. A ROS 2 node, a companion computer's process or a notebook embeds the
//! brain the same way: a sample and the neighbours' shares in, a command and a share out.
//!
//! Run: `cargo run --release -p uav-brain --example plain_loop [MISSION]` (default
//! fire6-nofault). The radio here is the simplest one: each UAV hears the shares its current
//! neighbours sent one control period ago (the missions' `delay_ticks = 1`).

use std::sync::Arc;
use uav_brain::brain::Brain;
use uav_contract::ids::UavId;
use uav_contract::scenario::Scenario;
use uav_contract::wire::agent_to_agent::Share;
use uav_contract::wire::agent_to_plant::AgentMsg;
use uav_world::World;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).unwrap_or_else(|| "scenarios/fire6-nofault.toml".into());
    let scenario = Scenario::load(path.as_ref())?;
    let mut world = World::new(&scenario);
    let ids: Vec<UavId> = UavId::all(scenario.n()).collect();
    let mut brains: Vec<Brain> = ids.iter().map(|&id| Brain::new(id, 0, scenario.plan())).collect::<Result<_, _>>()?;
    let mut shares: Vec<Option<Arc<Share>>> = vec![None; ids.len()];
    let mut commands: Vec<Option<[f64; 2]>> = vec![None; ids.len()];
    for _ in 0..scenario.ticks() {
        if world.control_tick() {
            let mut sent = Vec::with_capacity(ids.len());
            for (brain, &id) in brains.iter_mut().zip(&ids) {
                let sample = world.sample(id);
                let heard: Vec<Arc<Share>> =
                    sample.neighbours.iter().filter_map(|j| shares[j.index()].clone()).collect();
                let out = brain.step(&sample, &heard);
                if let AgentMsg::Command { u, .. } = out.command {
                    commands[id.index()] = Some(u);
                }
                sent.push(out.share);
            }
            shares = sent;
        }
        world.step(&commands);
    }
    let [tx, _, ty, _] = world.target;
    for (body, id) in world.bodies.iter().zip(&ids) {
        let r = (body.x[0] - tx).hypot(body.x[2] - ty);
        println!(
            "UAV {id}: {r:.3} m from the target at {:.1} s (circle radius {} m)",
            world.t(),
            scenario.formation.radius
        );
    }
    Ok(())
}
