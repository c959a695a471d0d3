//! The client against the simulated vehicle, messages passed by hand on a simulated clock.

use crate::client::{Config, Offboard, Phase, Policy};
use crate::px4::Mode;
use crate::sim::{Actuation, Event, Px4Vehicle};
use crate::{MavMessage, AUTOPILOT_COMPONENT, COMPANION_COMPONENT};
use mavlink::MavHeader;
use uav_contract::scenario::Vehicle;

struct Pair {
    client: Offboard,
    vehicle: Px4Vehicle,
    t: f64,
    /// The vehicle's messages are dropped (it is silent) while set.
    silent: bool,
    /// What the last actuation was.
    act: Actuation,
}

const DT: f64 = 0.05;

impl Pair {
    fn new(cfg: Config) -> Self {
        Self {
            client: Offboard::new(cfg, 0.0),
            vehicle: Px4Vehicle::new(1, Vehicle::default(), 0.0),
            t: 0.0,
            silent: false,
            act: Actuation::Hold,
        }
    }

    /// One step of 50 ms: the client polls (20 Hz), the vehicle reads it, moves, and answers.
    fn step(&mut self, client_sends: bool) {
        self.t += DT;
        let mut out = Vec::new();
        self.client.poll(self.t, &mut out);
        let h = MavHeader { system_id: 1, component_id: COMPANION_COMPONENT, sequence: 0 };
        if client_sends {
            for m in &out {
                self.vehicle.receive(self.t, &h, m);
            }
        }
        self.act = self.vehicle.actuate(self.t, [3.0, 4.0], [0.0, 0.0]);
        let mut back = Vec::new();
        self.vehicle.emit(self.t, self.t, [3.0, 4.0], [1.0, 2.0], &mut back);
        let vh = MavHeader { system_id: 1, component_id: AUTOPILOT_COMPONENT, sequence: 0 };
        if !self.silent {
            for m in &back {
                self.client.receive(self.t, &vh, m);
            }
        }
    }

    fn run(&mut self, seconds: f64, client_sends: bool) {
        for _ in 0..(seconds / DT).round() as usize {
            self.step(client_sends);
        }
    }
}

#[test]
fn the_client_streams_switches_to_offboard_arms_and_flies_the_command() {
    let mut p = Pair::new(Config::new(1));
    p.client.set_accel([0.5, -0.25]); // east, north
    p.run(0.5, true);
    assert!(matches!(p.client.phase(), Phase::Streaming(_)), "{:?}", p.client.phase());
    assert_eq!(p.act, Actuation::Hold, "disarmed in AUTO_LOITER: it stands still");
    p.run(2.0, true);
    assert_eq!(p.client.phase(), Phase::Flying, "{:?}", p.client.fault());
    assert_eq!((p.vehicle.mode(), p.vehicle.armed()), (Mode::Offboard, true));
    assert_eq!(p.act, Actuation::Fly([0.5, -0.25]), "the plane command, through NED and back");
    // Telemetry arrives in mission coordinates.
    let tel = p.client.telemetry().expect("telemetry");
    assert_eq!((tel.position, tel.velocity), ([3.0, 4.0], [1.0, 2.0]));
    let modes: Vec<_> = p.vehicle.take_events();
    assert!(modes.iter().any(|e| matches!(e, Event::Mode { mode: Mode::Offboard, .. })), "{modes:?}");
}

#[test]
fn offboard_before_the_stream_ran_a_second_is_refused_and_the_client_gives_up() {
    let mut cfg = Config::new(1);
    cfg.stream_before_offboard = 0.2;
    let mut p = Pair::new(cfg);
    p.run(1.0, true);
    let fault = p.client.fault().expect("refused").to_string();
    assert!(fault.contains("refused OFFBOARD") && fault.contains("DENIED"), "{fault}");
    let ev = p.vehicle.take_events();
    assert!(ev.iter().any(|e| matches!(e, Event::Refused { command, .. } if command == "OFFBOARD")), "{ev:?}");
    // After the fault the client sends nothing at all.
    let mut out = Vec::new();
    p.client.poll(p.t + 1.0, &mut out);
    assert!(out.is_empty());
}

#[test]
fn a_lost_stream_makes_the_vehicle_hold_then_land_within_its_timeouts() {
    let mut p = Pair::new(Config::new(1));
    p.run(3.0, true);
    assert!(p.client.flying());
    p.vehicle.take_events();
    let lost = p.t;
    let mut hold_at = None;
    let mut land_at = None;
    for _ in 0..200 {
        p.step(false);
        for e in p.vehicle.take_events() {
            if let Event::Failsafe { action, .. } = e {
                match action.as_str() {
                    "hold" => hold_at = Some(p.t - lost),
                    "land" => land_at = Some(p.t - lost),
                    _ => {}
                }
            }
        }
    }
    let (hold, land) = (hold_at.expect("held"), land_at.expect("landed"));
    let r = Vehicle::default();
    assert!(hold > r.com_of_loss_t - DT && hold <= r.com_of_loss_t + 2.0 * DT, "hold after {hold} s");
    assert!((land - hold - r.com_fail_act_t).abs() <= 2.0 * DT, "land {land} s after the loss");
    assert_eq!(p.act, Actuation::Land);
    // The client saw it leave OFFBOARD.
    assert!(p.client.fault().expect("fault").contains("left OFFBOARD"), "{:?}", p.client.fault());
}

#[test]
fn a_silent_vehicle_is_a_fault_after_the_heartbeat_timeout() {
    let mut p = Pair::new(Config::new(1));
    p.run(3.0, true);
    assert!(p.client.flying());
    p.silent = true;
    // Heartbeats come once a second: the last one heard is up to 1 s older than the silence.
    p.run(1.9, true);
    assert!(p.client.fault().is_none(), "within the 3 s limit");
    p.run(2.2, true);
    assert!(p.client.fault().expect("silent").contains("went silent"), "{:?}", p.client.fault());
}

#[test]
fn attach_waits_for_someone_else_to_switch_and_arm() {
    let mut cfg = Config::new(1);
    cfg.policy = Policy::Attach;
    cfg.connect_timeout = 5.0;
    let mut p = Pair::new(cfg);
    p.run(2.0, true);
    assert!(matches!(p.client.phase(), Phase::Streaming(_)));
    assert_eq!(p.vehicle.mode(), Mode::Hold, "the client sent no mode switch");
    // A ground station switches and arms it.
    let gcs = MavHeader { system_id: 255, component_id: 190, sequence: 0 };
    for (cmd, p1, p2) in [
        (mavlink::dialects::common::MavCmd::MAV_CMD_DO_SET_MODE, 129.0, 6.0),
        (mavlink::dialects::common::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, f32::NAN),
    ] {
        let c = mavlink::dialects::common::COMMAND_LONG_DATA {
            param1: p1,
            param2: p2,
            param3: f32::NAN,
            param4: f32::NAN,
            param5: f32::NAN,
            param6: f32::NAN,
            param7: f32::NAN,
            command: cmd,
            target_system: 1,
            target_component: 1,
            confirmation: 0,
        };
        p.vehicle.receive(p.t, &gcs, &MavMessage::COMMAND_LONG(c));
    }
    p.run(1.5, true);
    assert_eq!(p.client.phase(), Phase::Flying, "{:?}", p.client.fault());
    // Without anyone switching, attach gives up after its timeout.
    let mut cfg = Config::new(1);
    cfg.policy = Policy::Attach;
    cfg.connect_timeout = 2.0;
    let mut q = Pair::new(cfg);
    q.run(3.0, true);
    assert!(q.client.fault().expect("gave up").contains("policy attach"), "{:?}", q.client.fault());
}

#[test]
fn the_vehicle_streams_its_position_at_the_interval_asked_for() {
    let mut v = Px4Vehicle::new(1, Vehicle::default(), 0.0);
    let count = |v: &mut Px4Vehicle, from: f64| {
        let mut out = Vec::new();
        for k in 0..1000 {
            v.emit(from + k as f64 * 0.001, 0.0, [0.0; 2], [0.0; 2], &mut out);
        }
        out.iter().filter(|m| matches!(m, MavMessage::LOCAL_POSITION_NED(_))).count()
    };
    assert!((49..=51).contains(&count(&mut v, 0.0)), "50 Hz by default");
    let c = mavlink::dialects::common::COMMAND_LONG_DATA {
        param1: 32.0,
        param2: 10_000.0,
        param3: 0.0,
        param4: 0.0,
        param5: 0.0,
        param6: 0.0,
        param7: 0.0,
        command: mavlink::dialects::common::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    };
    let h = MavHeader { system_id: 1, component_id: COMPANION_COMPONENT, sequence: 0 };
    v.receive(1.0, &h, &MavMessage::COMMAND_LONG(c));
    let n = count(&mut v, 1.0);
    assert!((99..=101).contains(&n), "100 Hz once asked: {n}");
}

#[test]
fn a_sample_flies_on_the_position_of_its_instant() {
    let mut c = Offboard::new(Config::new(1), 0.0);
    let vh = MavHeader { system_id: 1, component_id: AUTOPILOT_COMPONENT, sequence: 0 };
    // Positions every 2.5 ms of the vehicle's clock (booted 100 s before the link opened),
    // arriving 0.3 ms later, one of them 3 ms late.
    for k in 0..20u32 {
        let boot_ms = 100_000 + k * 5 / 2;
        let late = if k == 12 { 0.003 } else { 0.0003 };
        let p = mavlink::dialects::common::LOCAL_POSITION_NED_DATA {
            time_boot_ms: boot_ms,
            x: k as f32,
            y: 0.0,
            z: -10.0,
            vx: 0.0,
            vy: 0.0,
            vz: 0.0,
        };
        c.receive(f64::from(k * 5 / 2) / 1000.0 + late, &vh, &MavMessage::LOCAL_POSITION_NED(p));
    }
    // A sample that came at 25.4 ms of the link's clock was sent at about the vehicle's
    // 100.025 s: position 10 (north 10 m), not the newest (19).
    let (t, same) = c.telemetry_at(0.0254).expect("kept");
    assert_eq!((t.position[1], same), (10.0, true));
    assert_eq!(c.telemetry().expect("newest").position[1], 19.0);
    // By the world's clock the stamp is exact.
    assert_eq!(c.telemetry_stamped(100_025).expect("stamped").position[1], 10.0);
    assert!(c.telemetry_stamped(99_000).is_none(), "not kept");
}
