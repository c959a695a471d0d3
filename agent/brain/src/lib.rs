//! The brain of one UAV, as a pure library.
//!
//! [`brain::Brain`] is a state machine: a sensor sample and the neighbours' latest shares go in
//! (time comes with the sample); a command for the body, a share for the neighbours and log
//! events come out. It owns only this UAV's state: the adaptive controller (c_i, kappa-hat_i0,
//! kappa-hat_i), its slot, its membership view and the cost rows flooding gave it. It does no
//! I/O, reads no clock and knows no transport, so the same brain runs in an agent process over
//! iceoryx2 or Zenoh, in one process beside the others (`orchestrator simulate`), or in any
//! host program (`cargo run -p uav-brain --example plain_loop`).
//!
//! The parts, each a plain struct that takes its inputs and `dt`:
//! - [`controller`]: the formation-tracking protocols (the paper's adaptive law, the robust
//!   variant for real control rates), with gains from [`riccati`] (the algebraic Riccati
//!   equation solved in code);
//! - [`formation`]: the circle and its slots; [`identify`]: the target's unknown input;
//! - [`health`]: actuator-health (loss of effectiveness) estimation of this UAV's own body;
//! - [`membership`]: who is alive, agreed over the switching graph by heartbeats and views;
//! - [`hungarian`] and [`reassign`]: slots reassigned by the decentralized Hungarian algorithm;
//! - [`avoidance`] and [`barrier`]: geometric collision avoidance (CPA/TCPA, tangent waypoint,
//!   proportional navigation) and the safety filter on the command.

pub mod avoidance;
pub mod barrier;
pub mod brain;
pub mod controller;
pub mod formation;
pub mod health;
pub mod hungarian;
pub mod identify;
pub mod membership;
pub mod reassign;
pub mod riccati;
