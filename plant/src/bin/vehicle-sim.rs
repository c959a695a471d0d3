//! `vehicle-sim MISSION --uav K --peer HOST:PORT`: one of the plant's simulated PX4-rule
//! vehicles alone, in real time, for a MAVLink program of someone else's to fly (a ground
//! station, MAVSDK, a script): the same rules and the same world as in a run with
//! `--vehicles mavlink`, without the swarm. Every other body of the mission stands still.
//! Its events go to `--log` as JSON lines (the plant's `vehicle_*` records).

use anyhow::{bail, Context, Result};
use clap::Parser;
use std::time::{Duration, Instant};
use uav_contract::ids::UavId;
use uav_contract::jsonl::JsonlLog;
use uav_contract::records::PlantLine;
use uav_contract::scenario::Scenario;
use uav_vehicle::link::SimPort;
use uav_vehicle::sim::{Actuation, Px4Vehicle};
use uav_world::World;

/// One simulated PX4-rule vehicle of a mission, served alone in real time.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// Mission file (its `[vehicle]` section, its UAV's start, its wind).
    scenario: std::path::PathBuf,
    /// Which UAV's vehicle (its MAVLink system id).
    #[arg(long)]
    uav: UavId,
    /// Where it sends (the program that flies it listens there), HOST:PORT.
    #[arg(long)]
    peer: String,
    /// Stop after this many seconds.
    #[arg(long, default_value_t = 60.0)]
    seconds: f64,
    /// Write its events here (JSON lines).
    #[arg(long)]
    log: Option<std::path::PathBuf>,
}

fn main() {
    if let Err(e) = run(Args::parse()) {
        eprintln!("error: {e:#}");
        std::process::exit(if e.chain().any(|c| c.is::<uav_contract::scenario::ScenarioError>()) { 2 } else { 1 });
    }
}

fn run(a: Args) -> Result<()> {
    let s = Scenario::load(&a.scenario)?;
    let Some(i) = a.uav.index_in(s.n()) else { bail!("--uav {}: the mission has UAVs 1..={}", a.uav, s.n()) };
    let system = u8::try_from(a.uav.get()).context("MAVLink system ids end at 255")?;
    let mut world = World::new(&s);
    world.failsafe_land_s = None;
    let mut port = SimPort::open(&a.peer)?;
    let mut log = a.log.as_ref().map(|p| JsonlLog::open(p)).transpose().context("--log")?;
    let clock = Instant::now();
    let mut v = Px4Vehicle::new(system, s.vehicle.clone(), 0.0);
    let (mut inbox, mut outbox, mut bad) = (Vec::new(), Vec::new(), 0u64);
    let mut commands = vec![None; s.n()];
    let dt = Duration::from_secs_f64(s.dt);
    let mut due = Instant::now();
    while clock.elapsed().as_secs_f64() < a.seconds {
        let now = clock.elapsed().as_secs_f64();
        port.receive(&mut inbox, &mut bad);
        for (h, m) in inbox.drain(..) {
            v.receive(now, &h, &m);
        }
        let m = world.measured(a.uav);
        let (p, vel) = ([m[0], m[2]], [m[1], m[3]]);
        commands[i] = match v.actuate(now, p, vel) {
            Actuation::Fly(u) => Some(u),
            Actuation::Land => {
                world.land(a.uav);
                None
            }
            Actuation::Hold => None,
        };
        world.step(&commands);
        v.emit(now, world.t(), p, vel, &mut outbox);
        port.send(v.header(), &mut outbox);
        for e in v.take_events() {
            let event = e.record(a.uav);
            if let Some(l) = log.as_mut() {
                l.write(&PlantLine { t: uav_contract::jsonl::stamp(world.t()), tick: world.tick, event })?;
            }
        }
        due += dt;
        match due.checked_duration_since(Instant::now()) {
            Some(w) => std::thread::sleep(w),
            None => due = Instant::now(),
        }
    }
    Ok(())
}
