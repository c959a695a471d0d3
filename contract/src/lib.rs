//! The contract every process of a swarm run shares: validated ids, the scenario model (what a
//! mission file may say and how it is checked), the wire messages with their one codec, the
//! run records and the lockstep rules.
//!
//! Pure types and rules: no transport, no command line, no async runtime (the links are
//! `uav-transport`'s). Nothing here runs a controller or a physics step; `uav-brain` and
//! `uav-world` do.
//!
//! The scenario is split by who may know what: [`scenario::Scenario`] is the whole mission (the
//! plant's and orchestrator's view, with the disturbance matrices), while
//! [`scenario::MissionPlan`] is the part a UAV is briefed with (no kappa matrices, no obstacles,
//! no fault schedule).

pub mod alloc_count;
pub mod basis;
pub mod ids;
pub mod jsonl;
pub mod lockstep;
pub mod radio;
pub mod records;
pub mod rng;
pub mod scenario;
pub mod wire;

pub use ids::UavId;
