//! One UAV of the swarm.
//!
//! The agent's brain ([`brain::Brain`]) is a pure state machine: a sensor sample, the
//! neighbours' latest shares and the clock go in; a command for the plant, a share for the
//! neighbours and log events come out. It owns only this UAV's state: the adaptive controller
//! (c_i, kappa-hat_i0, kappa-hat_i), its slot, its membership view and the cost rows flooding
//! gave it. The [`runtime`] module is the thin iceoryx2 adapter around it; tests drive the
//! brain in-process without IPC.

pub mod are;
pub mod avoidance;
pub mod barrier;
pub mod brain;
pub mod controller;
pub mod fault;
pub mod formation;
pub mod hungarian;
pub mod identify;
pub mod log;
pub mod membership;
pub mod reassign;
pub mod runtime;
