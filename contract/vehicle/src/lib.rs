//! MAVLink offboard for the swarm (docs/VEHICLES.md): how an agent flies a real autopilot, and
//! the simulated autopilot the plant serves so that it can be tried without one.
//!
//! - [`client::Offboard`]: the agent's side, a pure state machine (messages and the time in,
//!   messages, the vehicle's state and a fault out): it waits for the vehicle's heartbeat,
//!   streams setpoints, switches to OFFBOARD and arms (or attaches to a vehicle already flying
//!   OFFBOARD), and turns a vehicle that goes silent, refuses, or leaves OFFBOARD into a fault.
//! - [`sim::Px4Vehicle`]: the plant's side, a pure state machine keeping PX4's offboard rules
//!   (stream before OFFBOARD, command acks, offboard loss after `COM_OF_LOSS_T`, hold for
//!   `COM_FAIL_ACT_T`, then `COM_OBL_RC_ACT`).
//! - [`link`]: the two over real links: the agent's over any rust-mavlink address (UDP, TCP,
//!   serial), with a thread that re-sends the newest setpoint at a steady rate; the plant's
//!   over UDP, polled without blocking from its loop.
//! - [`frame`]: the mission's plane (x east, y north) against MAVLink's local NED.
//! - [`px4`]: PX4's flight modes in HEARTBEAT's `custom_mode`.
//!
//! Nothing here knows the brain or the world: the agent and the plant runtimes wire them.

pub mod client;
pub mod frame;
pub mod link;
pub mod px4;
pub mod sim;

pub use mavlink;
pub use mavlink::dialects::common::MavMessage;

/// The MAVLink component id of an autopilot (MAV_COMP_ID_AUTOPILOT1).
pub const AUTOPILOT_COMPONENT: u8 = 1;
/// The component id the agent speaks as (MAV_COMP_ID_ONBOARD_COMPUTER): a companion computer.
pub const COMPANION_COMPONENT: u8 = 191;

/// The type mask of an acceleration-only setpoint: position, velocity, yaw and yaw rate
/// ignored (0x0C3F).
pub const ACCEL_ONLY: u16 = 0x0C3F;
/// Velocity only, yaw and yaw rate ignored (0x0DC7).
pub const VELOCITY_ONLY: u16 = 0x0DC7;
/// Velocity and yaw (MAVSDK's `set_velocity_ned`, 0x09C7).
pub const VELOCITY_YAW: u16 = 0x09C7;

#[cfg(test)]
mod tests;
