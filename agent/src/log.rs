//! The agent's JSONL log line: the brain's event stamped with time, tick and UAV id.

use crate::brain::Event;
use serde::Serialize;
use uav_contract::ids::UavId;
use uav_contract::jsonl::{stamp, JsonlLog};

/// One line of `agent-K.jsonl`.
#[derive(Serialize)]
pub struct LogLine<'a> {
    /// Simulated time, s (rounded to the nanosecond).
    pub t: f64,
    /// Tick.
    pub tick: u64,
    /// The UAV.
    pub uav: UavId,
    /// The event (its `event` field names the kind).
    #[serde(flatten)]
    pub event: &'a Event,
}

/// Writes every event of one step.
pub fn write_events(log: &mut JsonlLog, uav: UavId, tick: u64, t: f64, events: &[Event]) -> std::io::Result<()> {
    for event in events {
        log.write(&LogLine { t: stamp(t), tick, uav, event })?;
    }
    Ok(())
}
