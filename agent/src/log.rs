//! The agent's JSONL log line: the brain's event stamped with time, tick and UAV id, written as
//! the contract's [`AgentLineRef`] (read back as `uav_contract::records::AgentLine`).

use uav_contract::ids::UavId;
use uav_contract::jsonl::{stamp, JsonlLog};
use uav_contract::records::{AgentEvent, AgentLineRef};

/// Writes every event of one step.
pub fn write_events(log: &mut JsonlLog, uav: UavId, tick: u64, t: f64, events: &[AgentEvent]) -> std::io::Result<()> {
    for event in events {
        let line = AgentLineRef { t: stamp(t), tick, uav, event };
        log.write_with(|out| line.write_json(out))?;
    }
    Ok(())
}
