//! Simulated MAVLink vehicles (`--vehicles mavlink`): each body is served as a PX4-rule vehicle
//! ([`uav_vehicle::sim::Px4Vehicle`]) on its own UDP socket, and flies what that vehicle's
//! rules make of the setpoints that reach it, not the agents' answers to the plant. The rules
//! run on the wall clock (a real autopilot's timeouts are seconds of real time, whatever the
//! plant's pace), so these runs are on `--clock wall` only.

use super::*;
use uav_vehicle::link::SimPort;
use uav_vehicle::sim::{Actuation, Px4Vehicle};

/// One body's simulated vehicle.
pub(super) struct SimVehicle {
    port: SimPort,
    rules: Px4Vehicle,
    /// Its autopilot died (a `vehicle_lost` fault): it says and does nothing more.
    dead: bool,
    /// Frames that did not parse.
    bad: u64,
    logged_bad: u64,
}

/// The run's vehicles and their clock.
pub(super) struct Vehicles {
    pub(super) all: Vec<SimVehicle>,
    clock: Instant,
    inbox: Vec<(uav_vehicle::mavlink::MavHeader, uav_vehicle::MavMessage)>,
    outbox: Vec<uav_vehicle::MavMessage>,
}

impl Vehicles {
    /// Vehicle K (1-based) sends to `peers[K - 1]`.
    pub(super) fn open(s: &Scenario, peers: &[String]) -> Result<Self> {
        if peers.len() != s.n() {
            bail!("--vehicle-peer: {} peers for the mission's {} UAVs", peers.len(), s.n());
        }
        let clock = Instant::now();
        let mut all = Vec::with_capacity(peers.len());
        for (i, peer) in peers.iter().enumerate() {
            let system = u8::try_from(i + 1).map_err(|_| anyhow!("MAVLink system ids end at 255: UAV {}", i + 1))?;
            all.push(SimVehicle {
                port: SimPort::open(peer)?,
                rules: Px4Vehicle::new(system, s.vehicle.clone(), 0.0),
                dead: false,
                bad: 0,
                logged_bad: 0,
            });
        }
        Ok(Self { all, clock, inbox: Vec::new(), outbox: Vec::new() })
    }
}

impl Plant {
    /// Reads every vehicle's link, runs its rules, and sends what is due. With `fly`, a plant
    /// step follows: each body's command for it goes into `wall_commands` (a vehicle that lands
    /// its body puts it down now).
    pub(super) fn serve_vehicles(&mut self, fly: bool) -> Result<()> {
        let Some(mut v) = self.vehicles.take() else { return Ok(()) };
        let now = v.clock.elapsed().as_secs_f64();
        let mut result = Ok(());
        for i in 0..v.all.len() {
            let uav = UavId::from_index(i);
            let sim = &mut v.all[i];
            if sim.dead {
                continue;
            }
            sim.port.receive(&mut v.inbox, &mut sim.bad);
            for (h, m) in v.inbox.drain(..) {
                sim.rules.receive(now, &h, &m);
            }
            let m = self.world.measured(uav);
            let (p, vel) = ([m[0], m[2]], [m[1], m[3]]);
            if fly {
                let flying = self.world.bodies[i].state == BodyState::Flying;
                self.wall_commands[i] = match sim.rules.actuate(now, p, vel) {
                    Actuation::Fly(u) if flying => Some(u),
                    Actuation::Land if flying => {
                        self.world.land(uav);
                        None
                    }
                    _ => None,
                };
            }
            sim.rules.emit(now, self.world.t(), p, vel, &mut v.outbox);
            let header = sim.rules.header();
            sim.port.send(header, &mut v.outbox);
            let events = sim.rules.take_events();
            let bad = (sim.bad > sim.logged_bad).then_some(sim.bad);
            sim.logged_bad = sim.bad;
            for e in events {
                if result.is_ok() {
                    result = self.event(e.record(uav));
                }
            }
            if let (Some(count), true) = (bad, result.is_ok()) {
                result = self.reject_counted(
                    &format!("MAVLink link of vehicle {uav}"),
                    &format!("{count} frames so far that did not parse (CRC or unknown message)"),
                    &format!("mavlink {uav}"),
                );
            }
        }
        self.vehicles = Some(v);
        result
    }

    /// A LOCAL_POSITION_NED from every live vehicle now, just before a control period's samples
    /// go out: each agent's brain then flies on its vehicle's position of the sampling instant.
    pub(super) fn vehicle_positions(&mut self) {
        let Some(v) = self.vehicles.as_mut() else { return };
        let now = v.clock.elapsed().as_secs_f64();
        for (i, sim) in v.all.iter_mut().enumerate() {
            if sim.dead {
                continue;
            }
            let m = self.world.measured(UavId::from_index(i));
            sim.rules.position_now(now, self.world.t(), [m[0], m[2]], [m[1], m[3]], &mut v.outbox);
            let header = sim.rules.header();
            sim.port.send(header, &mut v.outbox);
        }
    }

    /// A `vehicle_lost` fault: UAV `uav`'s autopilot dies, and its body comes down.
    pub(super) fn vehicle_lost(&mut self, uav: UavId) -> Result<()> {
        let Some(v) = self.vehicles.as_mut() else {
            bail!("a vehicle_lost fault needs MAVLink vehicles (`--vehicles mavlink`)");
        };
        if let Some(sim) = v.all.get_mut(uav.index()) {
            sim.dead = true;
        }
        self.world.take_down(uav);
        self.event(PlantEvent::VehicleLost { uav })
    }
}
