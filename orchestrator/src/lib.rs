//! Launches a mission and tells how it went.
//!
//! `orchestrator run` spawns the plant and one agent process per UAV on a fresh iceoryx2
//! prefix, injects the scheduled process faults, stops everything at the end (or on Ctrl-C, or
//! when the plant fails) and removes every iceoryx2 file of the run; [`analysis`] then turns the
//! run directory into `errors.csv`, `summary.json` and the printed table. [`sim`] flies the same
//! mission in one process.

pub mod analysis;
pub mod check;
pub mod cli;
pub mod control;
pub mod error;
pub mod measure;
pub mod run;
pub mod sim;
pub mod soak;
pub mod status;
pub mod sweep;
pub mod viz;
