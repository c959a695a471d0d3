//! The plant's simulated autopilot: a pure state machine keeping PX4's offboard rules, for one
//! body of the world. The plant feeds it what came over its link ([`Px4Vehicle::receive`]) and
//! the wall time, asks it how to move the body ([`Px4Vehicle::actuate`]), and sends what it has
//! to say ([`Px4Vehicle::emit`]): heartbeats, telemetry, command acks.
//!
//! The rules (docs/VEHICLES.md has their sources):
//! - it starts disarmed in AUTO_LOITER, standing still where its body starts (take-off is not
//!   simulated: the world is a plane at `altitude`);
//! - a setpoint stream is setpoints less than 0.5 s apart (faster than 2 Hz); OFFBOARD is
//!   refused (DENIED) until one has run `offboard_stream_s`, and arming in OFFBOARD without a
//!   live stream is refused too;
//! - SET_POSITION_TARGET_LOCAL_NED in LOCAL_NED is flown by its type mask: acceleration alone,
//!   velocity alone (yaw may be set), position (with or without velocity); another frame or
//!   mask is refused (logged once per kind);
//! - every COMMAND_LONG addressed to it gets a COMMAND_ACK; MAV_CMD_DO_SET_MODE needs the
//!   custom-mode flag in param 1 (MAVSDK sends 1 or 129) and takes OFFBOARD, POSCTL,
//!   AUTO_LOITER and AUTO_LAND; MAV_CMD_SET_MESSAGE_INTERVAL sets LOCAL_POSITION_NED's rate;
//!   other commands are UNSUPPORTED;
//! - in OFFBOARD, no setpoint for `COM_OF_LOSS_T` is an offboard loss: it holds (AUTO_LOITER)
//!   for `COM_FAIL_ACT_T`, then does `COM_OBL_RC_ACT` (land, hold, position = hold);
//! - landing is instant in this plane world: the body is down and the vehicle disarms.

use crate::px4::Mode;
use crate::{frame, AUTOPILOT_COMPONENT};
use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavModeFlag, MavResult, MavState, MavType, COMMAND_ACK_DATA,
    COMMAND_LONG_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use mavlink::MavHeader;
use uav_contract::scenario::{OffboardLossAction, Vehicle};

/// Setpoints closer together than this are one stream (faster than 2 Hz), s.
pub const STREAM_GAP: f64 = 0.5;
/// Gains of the simulated position and velocity loops (1/s^2, 1/s), as the world's hold.
const POS_KP: f64 = 1.0;
const VEL_KD: f64 = 2.0;
/// PX4's magic number for a forced disarm in the air (MAV_CMD_COMPONENT_ARM_DISARM param 2).
const FORCE_DISARM: f32 = 21196.0;

/// A setpoint as the vehicle flies it (NED).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Target {
    /// Acceleration, m/s^2.
    Accel([f64; 3]),
    /// Velocity, m/s.
    Velocity([f64; 3]),
    /// Position, m, with a velocity feed-forward (zero when not given).
    Position([f64; 3], [f64; 3]),
}

/// How the world moves the body this step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Actuation {
    /// Apply this acceleration (mission plane: east, north), m/s^2.
    Fly([f64; 2]),
    /// The autopilot holds its position (the world's position hold).
    Hold,
    /// It lands (the world puts the body down).
    Land,
}

/// What the vehicle did that the plant logs.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// New mode or armed state.
    Mode {
        /// Mode.
        mode: Mode,
        /// Armed.
        armed: bool,
        /// Why.
        why: String,
    },
    /// Offboard loss: the failsafe runs.
    Failsafe {
        /// `hold`, then `land` / `position` / `hold` as `COM_OBL_RC_ACT` says.
        action: String,
        /// Since the last setpoint, s.
        without_setpoint_s: f64,
    },
    /// A command or setpoint refused.
    Refused {
        /// What.
        command: String,
        /// Why.
        why: String,
    },
}

impl Event {
    /// The event as `plant.jsonl` records it, for UAV `uav`'s vehicle.
    pub fn record(self, uav: uav_contract::ids::UavId) -> uav_contract::records::PlantEvent {
        use uav_contract::records::PlantEvent;
        match self {
            Event::Mode { mode, armed, why } => PlantEvent::VehicleMode { uav, mode: mode.name(), armed, why },
            Event::Failsafe { action, without_setpoint_s } => {
                PlantEvent::VehicleFailsafe { uav, action, without_setpoint_s }
            }
            Event::Refused { command, why } => PlantEvent::VehicleRefused { uav, command, why },
        }
    }
}

/// One simulated PX4 vehicle.
#[derive(Clone, Debug)]
pub struct Px4Vehicle {
    system: u8,
    rules: Vehicle,
    born: f64,
    mode: Mode,
    armed: bool,
    landed: bool,
    target: Option<Target>,
    last_setpoint: Option<f64>,
    stream_since: Option<f64>,
    /// In the failsafe's hold since then (offboard lost), before `COM_OBL_RC_ACT`.
    lost_at: Option<f64>,
    next_heartbeat: f64,
    next_telemetry: f64,
    /// LOCAL_POSITION_NED per second now (`telemetry_hz`, or as MAV_CMD_SET_MESSAGE_INTERVAL set).
    telemetry_hz: f64,
    acks: Vec<MavMessage>,
    events: Vec<Event>,
    refused_kinds: Vec<String>,
}

impl Px4Vehicle {
    /// Vehicle `system` (its UAV's id) under `rules`, booted at `now`.
    pub fn new(system: u8, rules: Vehicle, now: f64) -> Self {
        let telemetry_hz = rules.telemetry_hz;
        Self {
            system,
            rules,
            born: now,
            mode: Mode::Hold,
            armed: false,
            landed: false,
            target: None,
            last_setpoint: None,
            stream_since: None,
            lost_at: None,
            next_heartbeat: now,
            next_telemetry: now,
            telemetry_hz,
            acks: Vec::new(),
            events: Vec::new(),
            refused_kinds: Vec::new(),
        }
    }

    /// Its flight mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Armed.
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// What it did since the last call, oldest first.
    pub fn take_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }

    fn set_mode(&mut self, mode: Mode, armed: bool, why: &str) {
        if mode != self.mode || armed != self.armed {
            self.mode = mode;
            self.armed = armed;
            self.events.push(Event::Mode { mode, armed, why: why.to_string() });
        }
    }

    fn refuse_once(&mut self, command: &str, why: String) {
        let kind = format!("{command}: {why}");
        if !self.refused_kinds.contains(&kind) {
            self.refused_kinds.push(kind);
            self.events.push(Event::Refused { command: command.to_string(), why });
        }
    }

    fn streaming(&self, now: f64) -> bool {
        self.last_setpoint.is_some_and(|t| now - t < STREAM_GAP)
    }

    /// A message that came over its link at `now`.
    pub fn receive(&mut self, now: f64, header: &MavHeader, msg: &MavMessage) {
        match msg {
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) if self.for_me(sp.target_system) => self.setpoint(now, sp),
            MavMessage::COMMAND_LONG(c) if self.for_me(c.target_system) => {
                let result = self.command(now, header, c);
                self.acks.push(MavMessage::COMMAND_ACK(COMMAND_ACK_DATA { command: c.command, result }));
            }
            _ => {}
        }
    }

    fn for_me(&self, target: u8) -> bool {
        target == self.system || target == 0
    }

    fn setpoint(&mut self, now: f64, sp: &SET_POSITION_TARGET_LOCAL_NED_DATA) {
        if sp.coordinate_frame != MavFrame::MAV_FRAME_LOCAL_NED {
            return self.refuse_once(
                "SET_POSITION_TARGET_LOCAL_NED",
                format!("frame {:?} is not flown (only MAV_FRAME_LOCAL_NED)", sp.coordinate_frame),
            );
        }
        let m = sp.type_mask.bits();
        let (pos, vel, acc) = (m & 0x7 != 0x7, m & 0x38 != 0x38, m & 0x1c0 != 0x1c0);
        let partial = [0x7u16, 0x38, 0x1c0].iter().any(|&g| m & g != 0 && m & g != g);
        let f = |a: f32, b: f32, c: f32| [f64::from(a), f64::from(b), f64::from(c)];
        let target = match (pos, vel, acc) {
            _ if partial => None,
            (false, false, true) => Some(Target::Accel(f(sp.afx, sp.afy, sp.afz))),
            (false, true, false) => Some(Target::Velocity(f(sp.vx, sp.vy, sp.vz))),
            (true, false, false) => Some(Target::Position(f(sp.x, sp.y, sp.z), [0.0; 3])),
            (true, true, false) => Some(Target::Position(f(sp.x, sp.y, sp.z), f(sp.vx, sp.vy, sp.vz))),
            _ => None,
        };
        let Some(target) = target else {
            return self.refuse_once(
                "SET_POSITION_TARGET_LOCAL_NED",
                format!("type mask {m:#06x} is not a combination flown (acceleration, velocity, position, position and velocity)"),
            );
        };
        let finite = match target {
            Target::Accel(a) | Target::Velocity(a) => a.iter().all(|x| x.is_finite()),
            Target::Position(p, v) => p.iter().chain(&v).all(|x| x.is_finite()),
        };
        if !finite {
            return self.refuse_once("SET_POSITION_TARGET_LOCAL_NED", "a field it flies is not a number".into());
        }
        if !self.streaming(now) {
            self.stream_since = Some(now);
        }
        self.last_setpoint = Some(now);
        self.target = Some(target);
    }

    fn command(&mut self, now: f64, header: &MavHeader, c: &COMMAND_LONG_DATA) -> MavResult {
        let who = format!("system {} component {}", header.system_id, header.component_id);
        match c.command {
            MavCmd::MAV_CMD_DO_SET_MODE => {
                let flag = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits();
                if !c.param1.is_finite() || (c.param1 as u32) & u32::from(flag) == 0 {
                    self.refuse_once("MAV_CMD_DO_SET_MODE", "param 1 lacks MAV_MODE_FLAG_CUSTOM_MODE_ENABLED".into());
                    return MavResult::MAV_RESULT_DENIED;
                }
                let sub = if c.param3.is_finite() { c.param3 as u8 } else { 0 };
                let mode = Mode::from_main_sub(c.param2 as u8, sub);
                match mode {
                    Mode::Offboard => {
                        let ran = self.stream_since.map_or(0.0, |s| now - s);
                        if !self.streaming(now) || ran < self.rules.offboard_stream_s {
                            let why = format!(
                                "OFFBOARD needs setpoints streaming faster than 2 Hz for {} s first (streamed {:.2} s)",
                                self.rules.offboard_stream_s,
                                if self.streaming(now) { ran } else { 0.0 }
                            );
                            self.events.push(Event::Refused { command: "OFFBOARD".into(), why });
                            return MavResult::MAV_RESULT_DENIED;
                        }
                    }
                    Mode::Position | Mode::Hold | Mode::Land => {}
                    other => {
                        self.events.push(Event::Refused {
                            command: format!("mode {}", other.name()),
                            why: "not a mode the simulated vehicle flies".into(),
                        });
                        return MavResult::MAV_RESULT_UNSUPPORTED;
                    }
                }
                if self.landed && mode != Mode::Land {
                    return MavResult::MAV_RESULT_DENIED;
                }
                self.lost_at = None;
                self.set_mode(mode, self.armed, &format!("MAV_CMD_DO_SET_MODE from {who}"));
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                if c.param1 == 1.0 {
                    if self.landed {
                        self.events.push(Event::Refused { command: "arming".into(), why: "it has landed".into() });
                        return MavResult::MAV_RESULT_DENIED;
                    }
                    if self.mode == Mode::Offboard && !self.streaming(now) {
                        self.events.push(Event::Refused {
                            command: "arming".into(),
                            why: "in OFFBOARD without a setpoint stream".into(),
                        });
                        return MavResult::MAV_RESULT_DENIED;
                    }
                    self.set_mode(self.mode, true, &format!("armed by {who}"));
                    MavResult::MAV_RESULT_ACCEPTED
                } else if c.param1 == 0.0 {
                    if !self.landed && self.armed && c.param2 != FORCE_DISARM {
                        self.events.push(Event::Refused { command: "disarming".into(), why: "in the air".into() });
                        return MavResult::MAV_RESULT_DENIED;
                    }
                    self.set_mode(self.mode, false, &format!("disarmed by {who}"));
                    MavResult::MAV_RESULT_ACCEPTED
                } else {
                    MavResult::MAV_RESULT_DENIED
                }
            }
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL if c.param1 == 32.0 => {
                // LOCAL_POSITION_NED: param 2 the interval in us (0: the default, -1: off).
                let us = c.param2;
                self.telemetry_hz = match us {
                    0.0 => self.rules.telemetry_hz,
                    x if x.is_finite() && x > 0.0 => (1e6 / f64::from(x)).clamp(0.1, 1000.0),
                    _ => return MavResult::MAV_RESULT_DENIED,
                };
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_NAV_LAND => {
                self.lost_at = None;
                self.set_mode(Mode::Land, self.armed, &format!("MAV_CMD_NAV_LAND from {who}"));
                MavResult::MAV_RESULT_ACCEPTED
            }
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        }
    }

    /// Runs the offboard-loss rules to `now` and says how the body moves, given its mission-plane
    /// position and velocity (east, north).
    pub fn actuate(&mut self, now: f64, position: [f64; 2], velocity: [f64; 2]) -> Actuation {
        if self.mode == Mode::Offboard {
            let silent = self.last_setpoint.map_or(f64::INFINITY, |t| now - t);
            if silent > self.rules.com_of_loss_t {
                self.lost_at = Some(now);
                let silent = if silent.is_finite() { silent } else { now - self.born };
                self.events.push(Event::Failsafe { action: "hold".into(), without_setpoint_s: silent });
                self.set_mode(Mode::Hold, self.armed, "offboard lost (COM_OF_LOSS_T)");
            }
        }
        if let Some(lost) = self.lost_at {
            if now - lost >= self.rules.com_fail_act_t {
                self.lost_at = None;
                let silent = self.last_setpoint.map_or(now - self.born, |t| now - t);
                let (action, mode) = match self.rules.com_obl_rc_act {
                    OffboardLossAction::Land => ("land", Mode::Land),
                    OffboardLossAction::Hold => ("hold", Mode::Hold),
                    OffboardLossAction::Position => ("position", Mode::Position),
                };
                self.events.push(Event::Failsafe { action: action.into(), without_setpoint_s: silent });
                self.set_mode(mode, self.armed, "offboard lost (COM_OBL_RC_ACT after COM_FAIL_ACT_T)");
            }
        }
        if self.landed {
            return Actuation::Land;
        }
        if self.mode == Mode::Land {
            self.landed = true;
            self.set_mode(Mode::Land, false, "landed");
            return Actuation::Land;
        }
        if !self.armed || self.mode != Mode::Offboard {
            return Actuation::Hold;
        }
        let v = frame::plane_to_ned(velocity, 0.0);
        let p = frame::plane_position_to_ned(position, [0.0, 0.0], -self.rules.altitude);
        let a = match self.target {
            None => return Actuation::Hold,
            Some(Target::Accel(a)) => a,
            Some(Target::Velocity(vs)) => [VEL_KD * (vs[0] - v[0]), VEL_KD * (vs[1] - v[1]), 0.0],
            Some(Target::Position(ps, vs)) => [
                POS_KP * (ps[0] - p[0]) + VEL_KD * (vs[0] - v[0]),
                POS_KP * (ps[1] - p[1]) + VEL_KD * (vs[1] - v[1]),
                0.0,
            ],
        };
        Actuation::Fly(frame::ned_to_plane(a))
    }

    /// Appends what is due at `now` to `out`: command acks, a heartbeat at `heartbeat_hz`,
    /// LOCAL_POSITION_NED of the body's (measured) position and velocity at `telemetry_hz`,
    /// stamped (`time_boot_ms`) with `measured`, the world's time of that measurement: the
    /// simulated vehicle's clock is the world's, so an agent can fly each sample on the
    /// position of its instant (`agent --vehicle-clock world`).
    pub fn emit(&mut self, now: f64, measured: f64, position: [f64; 2], velocity: [f64; 2], out: &mut Vec<MavMessage>) {
        out.append(&mut self.acks);
        if now >= self.next_heartbeat {
            self.next_heartbeat = next(self.next_heartbeat, now, self.rules.heartbeat_hz);
            out.push(self.heartbeat());
        }
        if now >= self.next_telemetry {
            self.next_telemetry = next(self.next_telemetry, now, self.telemetry_hz);
            let p = frame::plane_position_to_ned(position, [0.0, 0.0], -self.rules.altitude);
            let v = frame::plane_to_ned(velocity, 0.0);
            out.push(MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms: (measured.max(0.0) * 1000.0).round() as u32,
                x: p[0] as f32,
                y: p[1] as f32,
                z: p[2] as f32,
                vx: v[0] as f32,
                vy: v[1] as f32,
                vz: 0.0,
            }));
        }
    }

    /// Appends a LOCAL_POSITION_NED of now whatever its rate, and counts it as the one due (the
    /// plant sends one as each control period's sample goes out: see `Plant::wall_tick`).
    pub fn position_now(
        &mut self,
        now: f64,
        measured: f64,
        position: [f64; 2],
        velocity: [f64; 2],
        out: &mut Vec<MavMessage>,
    ) {
        self.next_telemetry = now;
        let acks = std::mem::take(&mut self.acks);
        let due_heartbeat = self.next_heartbeat;
        self.next_heartbeat = f64::INFINITY;
        self.emit(now, measured, position, velocity, out);
        self.next_heartbeat = due_heartbeat;
        self.acks = acks;
    }

    /// Its HEARTBEAT now.
    pub fn heartbeat(&self) -> MavMessage {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if self.armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: self.mode.custom_mode(),
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: base,
            system_status: if self.armed { MavState::MAV_STATE_ACTIVE } else { MavState::MAV_STATE_STANDBY },
            mavlink_version: 3,
        })
    }

    /// The header its messages go out with (the link numbers them).
    pub fn header(&self) -> MavHeader {
        MavHeader { system_id: u32::from(self.system), component_id: AUTOPILOT_COMPONENT, sequence: 0 }
    }
}

/// The next due time of a periodic message at `hz`, never in the past.
fn next(due: f64, now: f64, hz: f64) -> f64 {
    let step = 1.0 / hz;
    let n = due + step;
    if n > now {
        n
    } else {
        now + step
    }
}
