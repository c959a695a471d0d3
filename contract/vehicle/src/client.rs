//! The agent's side of MAVLink offboard: a pure state machine. Messages from the vehicle and the
//! time go in ([`Offboard::receive`], [`Offboard::poll`]); the messages to send, the vehicle's
//! state and position, and a fault come out. It never blocks and owns no socket
//! ([`crate::link::VehicleLink`] runs it over one).
//!
//! The sequence with [`Policy::Arm`] (PX4's offboard rules, docs/VEHICLES.md):
//! 1. wait for the autopilot's HEARTBEAT (system id as configured, component 1);
//! 2. stream setpoints (every [`Offboard::poll`], which its link calls at a steady rate, 20 Hz
//!    by default, whatever the brain's control period) for `stream_before_offboard` seconds;
//! 3. MAV_CMD_DO_SET_MODE to OFFBOARD until a COMMAND_ACK accepts it (or a HEARTBEAT shows
//!    OFFBOARD), then MAV_CMD_COMPONENT_ARM_DISARM the same way; heartbeats come at 1 Hz, so
//!    the acks are what moves it on, and the heartbeats after that must agree;
//! 4. fly: the newest command, as an acceleration setpoint.
//!
//! With [`Policy::Attach`] it streams and waits for someone else (a ground station, a pilot) to
//! put the vehicle in OFFBOARD armed. Faults, each ending the offboard control for good: no
//! first heartbeat within `connect_timeout`; a heartbeat silence longer than
//! `heartbeat_timeout`; a mode or arming refused (DENIED, FAILED, UNSUPPORTED, or still
//! TEMPORARILY_REJECTED after `tries`), or never answered; and once flying, a heartbeat that
//! shows another mode than OFFBOARD (a pilot took over, a failsafe ran) or the vehicle disarmed.
//! After a fault nothing more is sent: the vehicle's own offboard-loss failsafe takes it.
//!
//! The vertical axis is the adapter's: the missions fly a plane, so the setpoint's vertical
//! acceleration holds the altitude the vehicle had when it was first heard (a PD on its local
//! z and vz), which keeps every axis set as ArduPilot asks.

use crate::frame;
use crate::px4::Mode;
use crate::{ACCEL_ONLY, AUTOPILOT_COMPONENT};
use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavModeFlag, MavResult, MavState, MavType, PositionTargetTypemask,
    COMMAND_LONG_DATA, HEARTBEAT_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use mavlink::MavHeader;

/// How the agent takes control of its vehicle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Policy {
    /// Stream, switch to OFFBOARD, arm.
    Arm,
    /// Stream and wait until the vehicle is armed in OFFBOARD (someone else switches it).
    Attach,
}

/// The client's settings.
#[derive(Clone, Debug)]
pub struct Config {
    /// The vehicle's MAVLink system id (the agent speaks with the same one, as a companion).
    pub system: u8,
    /// How it takes control.
    pub policy: Policy,
    /// A vehicle without a heartbeat for this long is lost, s.
    pub heartbeat_timeout: f64,
    /// Longest wait for the first heartbeat, and with `Policy::Attach` for OFFBOARD armed, s.
    pub connect_timeout: f64,
    /// How long setpoints stream before the mode switch, s (PX4 wants about one second).
    pub stream_before_offboard: f64,
    /// Wait for a COMMAND_ACK (and the heartbeat that shows its effect) this long, s.
    pub ack_timeout: f64,
    /// Sends of a command before it is given up.
    pub tries: u32,
    /// The vehicle's local NED origin in mission coordinates (east, north), m.
    pub origin: [f64; 2],
    /// Ask the vehicle for LOCAL_POSITION_NED at this interval (MAV_CMD_SET_MESSAGE_INTERVAL),
    /// s: the agent's control period, so each step flies on a fresh position. None: the
    /// vehicle's own rate.
    pub telemetry_interval: Option<f64>,
}

impl Config {
    /// The defaults for vehicle `system`: arm, 3 s heartbeat timeout (MAVSDK's), 10 s to connect.
    pub fn new(system: u8) -> Self {
        Self {
            system,
            policy: Policy::Arm,
            heartbeat_timeout: 3.0,
            connect_timeout: 10.0,
            stream_before_offboard: 1.2,
            ack_timeout: 1.0,
            tries: 3,
            origin: [0.0, 0.0],
            telemetry_interval: None,
        }
    }
}

/// Where the client is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Phase {
    /// No heartbeat yet.
    Waiting,
    /// Streaming setpoints since the time given, before the mode switch.
    Streaming(f64),
    /// Asked for OFFBOARD.
    SettingMode,
    /// Asked to arm.
    Arming,
    /// Flying the setpoints, armed in OFFBOARD.
    Flying,
    /// Gave up ([`Offboard::fault`] says why).
    Failed,
}

/// The vehicle as its heartbeats say.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VehicleState {
    /// Flight mode.
    pub mode: Mode,
    /// Armed.
    pub armed: bool,
    /// When the last heartbeat came, s.
    pub heard: f64,
}

/// The vehicle's newest LOCAL_POSITION_NED, in mission coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Telemetry {
    /// When it came, s (the client's clock).
    pub at: f64,
    /// The vehicle's `time_boot_ms`.
    pub boot_ms: u32,
    /// Position (east, north), m.
    pub position: [f64; 2],
    /// Velocity (east, north), m/s.
    pub velocity: [f64; 2],
    /// Local NED z and vz (down positive).
    pub z: [f64; 2],
}

/// How far apart (s) a position's measurement may be from the instant asked for and still be
/// the one of that instant: the vehicle's `time_boot_ms` counts whole milliseconds.
pub const SAME_INSTANT: f64 = 0.0015;
/// Positions kept to pick from ([`Offboard::telemetry_at`]): about 0.1 s of them at 250 Hz.
const KEPT_POSITIONS: usize = 32;

#[derive(Clone, Copy, Debug)]
struct Pending {
    command: MavCmd,
    sent: f64,
    tries: u32,
    accepted: bool,
}

/// Altitude hold: vertical acceleration = -KP (z - z_ref) - KD vz (1/s^2, 1/s).
const ALT_KP: f64 = 1.0;
/// See [`ALT_KP`].
const ALT_KD: f64 = 2.0;
/// HEARTBEATs the agent sends per second (a companion's, so the vehicle sees it is there).
const HEARTBEAT_EVERY: f64 = 1.0;

/// The offboard client.
#[derive(Clone, Debug)]
pub struct Offboard {
    cfg: Config,
    born: f64,
    phase: Phase,
    vehicle: Option<VehicleState>,
    first_heard: Option<f64>,
    telemetry: Option<Telemetry>,
    accel: [f64; 2],
    z_ref: Option<f64>,
    pending: Option<Pending>,
    fault: Option<String>,
    changes: Vec<VehicleState>,
    heartbeat_sent: Option<f64>,
    /// When it started flying: heartbeats older than that may predate the accepted commands.
    flying_since: f64,
    /// The last positions received, oldest first.
    positions: std::collections::VecDeque<Telemetry>,
}

impl Offboard {
    /// A client started at `now`.
    pub fn new(cfg: Config, now: f64) -> Self {
        Self {
            cfg,
            born: now,
            phase: Phase::Waiting,
            vehicle: None,
            first_heard: None,
            telemetry: None,
            accel: [0.0; 2],
            z_ref: None,
            pending: None,
            fault: None,
            changes: Vec::new(),
            heartbeat_sent: None,
            flying_since: f64::INFINITY,
            positions: std::collections::VecDeque::new(),
        }
    }

    /// The settings.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// Where it is.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Armed in OFFBOARD, flying the setpoints.
    pub fn flying(&self) -> bool {
        self.phase == Phase::Flying
    }

    /// Why it gave up, if it did.
    pub fn fault(&self) -> Option<&str> {
        self.fault.as_deref()
    }

    /// The vehicle's state from its last heartbeat.
    pub fn vehicle(&self) -> Option<VehicleState> {
        self.vehicle
    }

    /// The newest telemetry.
    pub fn telemetry(&self) -> Option<Telemetry> {
        self.telemetry
    }

    /// The position measured at the instant something received at `link_time` (the client's
    /// clock) was sent, matched by the vehicle's own clock: the newest one measured no later
    /// than that, and whether it is that instant's (within [`SAME_INSTANT`]). The vehicle's
    /// clock is placed against the link's by the smallest delay seen between a position's
    /// `time_boot_ms` and its arrival over the positions kept.
    ///
    /// A brain that pairs a sample's time with a position a few milliseconds off flies a
    /// different law: fire6-robust-10ms, unbounded motors and a 100 Hz law, did not converge
    /// on its vehicles' newest positions (docs/VEHICLES.md).
    pub fn telemetry_at(&self, link_time: f64) -> Option<(Telemetry, bool)> {
        let boot = |t: &Telemetry| f64::from(t.boot_ms) / 1000.0;
        let offset = self.positions.iter().map(|t| t.at - boot(t)).fold(f64::INFINITY, f64::min);
        let instant = link_time - offset;
        let t = self.positions.iter().rev().find(|t| boot(t) <= instant + SAME_INSTANT).or(self.positions.front())?;
        Some((*t, (boot(t) - instant).abs() <= SAME_INSTANT))
    }

    /// The position stamped `time_boot_ms` = `ms`, if one of those kept is.
    pub fn telemetry_stamped(&self, ms: u32) -> Option<Telemetry> {
        self.positions.iter().rev().find(|t| t.boot_ms == ms).copied()
    }

    /// The mode and armed changes since the last call (oldest first).
    pub fn take_changes(&mut self) -> Vec<VehicleState> {
        std::mem::take(&mut self.changes)
    }

    /// The acceleration to fly from now on (mission plane: east, north), m/s^2.
    pub fn set_accel(&mut self, a: [f64; 2]) {
        if a.iter().all(|x| x.is_finite()) {
            self.accel = a;
        }
    }

    /// Positions silent this long while heartbeats still come are a fault: a second more than
    /// the heartbeat timeout, so a vehicle silent altogether is always found silent by its
    /// heartbeats first (its last heartbeat may have come after its last position).
    fn telemetry_timeout(&self) -> f64 {
        self.cfg.heartbeat_timeout + 1.0
    }

    /// Ends offboard control from the agent's side (it leaves the mission): nothing more is sent.
    pub fn give_up(&mut self, why: &str) {
        self.fail(why.to_string());
    }

    fn fail(&mut self, why: String) {
        if self.fault.is_none() {
            self.fault = Some(why);
        }
        self.phase = Phase::Failed;
        self.pending = None;
    }

    /// A message from the link; only the configured vehicle's autopilot is listened to.
    pub fn receive(&mut self, now: f64, header: &MavHeader, msg: &MavMessage) {
        if header.system_id != u32::from(self.cfg.system) || header.component_id != AUTOPILOT_COMPONENT {
            return;
        }
        match msg {
            MavMessage::HEARTBEAT(h) => {
                let state = VehicleState {
                    mode: Mode::from_custom_mode(h.custom_mode),
                    armed: h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
                    heard: now,
                };
                if self.vehicle.is_none_or(|v| v.mode != state.mode || v.armed != state.armed) {
                    self.changes.push(state);
                }
                self.vehicle = Some(state);
                self.first_heard.get_or_insert(now);
            }
            MavMessage::LOCAL_POSITION_NED(p) => {
                let pos = [f64::from(p.x), f64::from(p.y), f64::from(p.z)];
                let vel = [f64::from(p.vx), f64::from(p.vy), f64::from(p.vz)];
                self.z_ref.get_or_insert(pos[2]);
                self.telemetry = Some(Telemetry {
                    at: now,
                    boot_ms: p.time_boot_ms,
                    position: frame::ned_position_to_plane(pos, self.cfg.origin),
                    velocity: frame::ned_to_plane(vel),
                    z: [pos[2], vel[2]],
                });
                let t = self.telemetry.expect("just set");
                if self.positions.len() == KEPT_POSITIONS {
                    self.positions.pop_front();
                }
                self.positions.push_back(t);
            }
            MavMessage::COMMAND_ACK(a) => {
                // Acks of commands others sent reach this link too: only the one awaited counts.
                let Some(p) = self.pending.as_mut() else { return };
                if a.command != p.command {
                    return;
                }
                let what = command_name(p.command);
                match a.result {
                    MavResult::MAV_RESULT_ACCEPTED => p.accepted = true,
                    MavResult::MAV_RESULT_IN_PROGRESS => {}
                    MavResult::MAV_RESULT_TEMPORARILY_REJECTED if p.tries < self.cfg.tries => {}
                    r => self.fail(format!("the vehicle refused {what}: COMMAND_ACK {}", result_name(r))),
                }
            }
            _ => {}
        }
    }

    /// Advances to `now` and appends what to send: the setpoint (unless failed or no vehicle was
    /// heard yet), a heartbeat once a second, a command when one is due. Call it at the setpoint
    /// rate.
    pub fn poll(&mut self, now: f64, out: &mut Vec<MavMessage>) {
        if self.phase == Phase::Failed {
            return;
        }
        self.check(now);
        if self.phase == Phase::Failed {
            return;
        }
        if self.heartbeat_sent.is_none_or(|t| now - t >= HEARTBEAT_EVERY) {
            self.heartbeat_sent = Some(now);
            out.push(heartbeat());
        }
        if self.vehicle.is_none() {
            return;
        }
        out.push(self.setpoint(now));
        self.advance(now, out);
    }

    fn check(&mut self, now: f64) {
        let Some(v) = self.vehicle else {
            if now - self.born > self.cfg.connect_timeout {
                let t = self.cfg.connect_timeout;
                self.fail(format!("no heartbeat from vehicle {} within {t} s", self.cfg.system));
            }
            return;
        };
        let silent = now - v.heard;
        if silent > self.cfg.heartbeat_timeout {
            let limit = self.cfg.heartbeat_timeout;
            self.fail(format!("the vehicle went silent: no heartbeat for {silent:.2} s (limit {limit} s)"));
            return;
        }
        if self.phase == Phase::Flying && v.heard > self.flying_since {
            if v.mode != Mode::Offboard {
                self.fail(format!(
                    "the vehicle left OFFBOARD by itself: now {} (a pilot or a failsafe took over)",
                    v.mode.name()
                ));
            } else if !v.armed {
                self.fail("the vehicle disarmed in flight".to_string());
            } else if let Some(age) = self.telemetry.map(|t| now - t.at).filter(|&a| a > self.telemetry_timeout()) {
                self.fail(format!("no LOCAL_POSITION_NED from the vehicle for {age:.2} s"));
            } else if self.telemetry.is_none() && now - self.flying_since > self.telemetry_timeout() {
                self.fail("the vehicle sends no LOCAL_POSITION_NED".to_string());
            }
        }
    }

    fn advance(&mut self, now: f64, out: &mut Vec<MavMessage>) {
        let v = self.vehicle.expect("checked by the caller");
        match self.phase {
            Phase::Waiting => {
                self.phase = Phase::Streaming(now);
                if let Some(every) = self.cfg.telemetry_interval {
                    out.push(self.message_interval(every));
                }
            }
            Phase::Streaming(since) => match self.cfg.policy {
                Policy::Attach => {
                    if v.mode == Mode::Offboard && v.armed {
                        self.phase = Phase::Flying;
                        self.flying_since = now;
                    } else if now - self.first_heard.unwrap_or(now) > self.cfg.connect_timeout {
                        self.fail(format!(
                            "the vehicle was not armed in OFFBOARD within {} s (policy attach): {}, {}",
                            self.cfg.connect_timeout,
                            v.mode.name(),
                            if v.armed { "armed" } else { "disarmed" }
                        ));
                    }
                }
                Policy::Arm if now - since >= self.cfg.stream_before_offboard => {
                    if v.mode == Mode::Offboard {
                        self.phase = Phase::Arming;
                    } else {
                        self.phase = Phase::SettingMode;
                        self.send(now, MavCmd::MAV_CMD_DO_SET_MODE, out);
                    }
                }
                Policy::Arm => {}
            },
            Phase::SettingMode => {
                // An accepting ack is the switch (the next heartbeat, at 1 Hz, confirms it).
                let done = self.pending.is_some_and(|p| p.accepted) || v.mode == Mode::Offboard;
                if done {
                    self.pending = None;
                    self.phase = Phase::Arming;
                    self.send(now, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, out);
                } else {
                    self.retry(now, out);
                }
            }
            Phase::Arming => {
                if self.pending.is_some_and(|p| p.accepted) || v.armed && v.mode == Mode::Offboard {
                    self.pending = None;
                    self.phase = Phase::Flying;
                    self.flying_since = now;
                } else {
                    self.retry(now, out);
                }
            }
            Phase::Flying | Phase::Failed => {}
        }
    }

    /// Re-sends the pending command after `ack_timeout`, or gives up after `tries` sends.
    fn retry(&mut self, now: f64, out: &mut Vec<MavMessage>) {
        let Some(p) = self.pending else { return };
        if now - p.sent < self.cfg.ack_timeout {
            return;
        }
        if p.tries >= self.cfg.tries {
            let what = command_name(p.command);
            self.fail(format!("no COMMAND_ACK accepting {what} after {} tries", p.tries));
            return;
        }
        self.send(now, p.command, out);
    }

    fn send(&mut self, now: f64, command: MavCmd, out: &mut Vec<MavMessage>) {
        let tries = match self.pending {
            Some(p) if p.command == command => p.tries + 1,
            _ => 1,
        };
        self.pending = Some(Pending { command, sent: now, tries, accepted: false });
        let (main, sub) = Mode::Offboard.main_sub();
        let (param1, param2, param3) = match command {
            MavCmd::MAV_CMD_DO_SET_MODE => {
                (f32::from(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits()), f32::from(main), f32::from(sub))
            }
            _ => (1.0, 0.0, 0.0),
        };
        out.push(MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1,
            param2,
            param3,
            param4: 0.0,
            param5: 0.0,
            param6: 0.0,
            param7: 0.0,
            command,
            target_system: self.cfg.system,
            target_component: AUTOPILOT_COMPONENT,
            confirmation: (tries - 1).min(255) as u8,
        }));
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL for LOCAL_POSITION_NED (message 32) every `every` s. Its ack
    /// is not awaited: a vehicle that keeps its own rate is flown at that rate.
    fn message_interval(&self, every: f64) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: 32.0,
            param2: (every * 1e6) as f32,
            param3: 0.0,
            param4: 0.0,
            param5: 0.0,
            param6: 0.0,
            param7: 0.0,
            command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            target_system: self.cfg.system,
            target_component: AUTOPILOT_COMPONENT,
            confirmation: 0,
        })
    }

    /// The setpoint of now: the command as NED acceleration, the vertical one holding altitude.
    pub fn setpoint(&self, now: f64) -> MavMessage {
        let a = frame::plane_to_ned(self.accel, 0.0);
        let az = match (self.z_ref, self.telemetry) {
            (Some(z_ref), Some(t)) => -ALT_KP * (t.z[0] - z_ref) - ALT_KD * t.z[1],
            _ => 0.0,
        };
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: ((now - self.born).max(0.0) * 1000.0) as u32,
            x: 0.0,
            y: 0.0,
            z: 0.0,
            vx: 0.0,
            vy: 0.0,
            vz: 0.0,
            afx: a[0] as f32,
            afy: a[1] as f32,
            afz: az as f32,
            yaw: 0.0,
            yaw_rate: 0.0,
            type_mask: PositionTargetTypemask::from_bits_truncate(ACCEL_ONLY),
            target_system: self.cfg.system,
            target_component: AUTOPILOT_COMPONENT,
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        })
    }
}

/// A companion computer's heartbeat.
fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// A command's name as the log says it.
pub fn command_name(c: MavCmd) -> &'static str {
    match c {
        MavCmd::MAV_CMD_DO_SET_MODE => "OFFBOARD (MAV_CMD_DO_SET_MODE)",
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => "arming (MAV_CMD_COMPONENT_ARM_DISARM)",
        _ => "a command",
    }
}

/// A COMMAND_ACK result's name.
pub fn result_name(r: MavResult) -> String {
    format!("{r:?}").trim_start_matches("MAV_RESULT_").to_string()
}
