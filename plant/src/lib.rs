//! The plant process of a run: the world ([`uav_world::World`]) on the run's clock, over a
//! transport ([`uav_transport`]).
//!
//! [`runtime`] drives the lockstep rules of [`uav_contract::lockstep`] (or the wall clock),
//! sends each UAV its sample, collects the commands, integrates, and records `trajectory.csv`
//! and `plant.jsonl` into the run directory. Nothing physical is decided here: that is the
//! world's.

pub mod runtime;
