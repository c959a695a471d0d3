//! The agent process of one UAV: a thin runtime that feeds the brain ([`uav_brain::brain::Brain`])
//! the plant's samples and the neighbours' shares from a transport ([`uav_transport`]), sends
//! its commands and share back, and logs its events into the run directory. Everything the UAV
//! decides is the brain's; everything here is I/O.

pub mod runtime;
