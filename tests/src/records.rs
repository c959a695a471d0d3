//! A run directory read back through the contract's typed records (`uav_contract::records`):
//! a line or row those readers refuse (a torn line, a wrong field) fails the test, naming the
//! file and line. `summary.json` has no reader of its own (the orchestrator only writes it), so
//! it is read as JSON and asserted on by field.

use serde_json::Value;
use std::path::Path;
use uav_contract::records::{
    read_agent_log, read_errors, read_plant_log, read_trajectory, AgentEvent, AgentLine, ErrorRow, PlantEvent,
    PlantLine, TrajectoryRow,
};

/// `trajectory.csv`: the plant's ground truth, every row typed.
pub fn trajectory(run: &Path) -> Vec<TrajectoryRow> {
    read_trajectory(&run.join("trajectory.csv")).unwrap_or_else(|e| panic!("{e}")).expect("trajectory.csv")
}

/// One sample time of trajectory.csv: (t, [(uav, px, py)]); uav 0 is the target.
pub type Sample = (f64, Vec<(u16, f64, f64)>);

/// The rows of `trajectory.csv` per sample time.
pub fn positions(run: &Path) -> Vec<Sample> {
    trajectory(run)
        .chunk_by(|a, b| a.t == b.t)
        .map(|g| (g[0].t, g.iter().map(|r| (r.uav, r.px, r.py)).collect()))
        .collect()
}

/// `errors.csv`: each UAV's tracking error against the slot it flew.
pub fn error_rows(run: &Path) -> Vec<ErrorRow> {
    read_errors(&run.join("errors.csv")).unwrap_or_else(|e| panic!("{e}")).expect("errors.csv exists")
}

/// Every line of `agent-K.jsonl`.
pub fn agent_log(run: &Path, uav: u16) -> Vec<AgentLine> {
    let path = run.join(format!("agent-{uav}.jsonl"));
    read_agent_log(&path).unwrap_or_else(|e| panic!("{e}")).unwrap_or_else(|| panic!("{} is missing", path.display()))
}

/// The events UAV `uav` logged, in order.
pub fn agent_events(run: &Path, uav: u16) -> Vec<AgentEvent> {
    agent_log(run, uav).into_iter().map(|l| l.event).collect()
}

/// How many events of UAV `uav`'s log `pick` takes.
pub fn count_events(run: &Path, uav: u16, pick: impl Fn(&AgentEvent) -> bool) -> usize {
    agent_events(run, uav).iter().filter(|e| pick(e)).count()
}

/// Whether UAV `uav` logged that it lost UAV `lost` (by its own timeout or by flooding).
pub fn learnt_lost(run: &Path, uav: u16, lost: u16) -> bool {
    count_events(run, uav, |e| matches!(e, AgentEvent::NeighbourLost { uav, .. } if uav.get() == lost)) > 0
}

/// How many times UAV `uav`'s brain started (its first start and every rejoin).
pub fn starts(run: &Path, uav: u16) -> usize {
    count_events(run, uav, |e| matches!(e, AgentEvent::Started { .. }))
}

/// Every line of `plant.jsonl` (a process run's; `simulate` writes none).
pub fn plant_log(run: &Path) -> Vec<PlantLine> {
    let path = run.join("plant.jsonl");
    read_plant_log(&path).unwrap_or_else(|e| panic!("{e}")).unwrap_or_else(|| panic!("{} is missing", path.display()))
}

/// The plant's `finished` event: (ticks integrated, deadlines missed, stopped early).
pub fn plant_finished(run: &Path) -> (u64, u64, bool) {
    plant_log(run)
        .iter()
        .find_map(|l| match l.event {
            PlantEvent::Finished { ticks, deadline_misses, stopped, .. } => Some((ticks, deadline_misses, stopped)),
            _ => None,
        })
        .unwrap_or_else(|| panic!("{}: the plant logged no finished event", run.display()))
}

/// `summary.json`, as JSON: the tests assert on its fields' values.
pub fn summary_json(run: &Path) -> Value {
    let path = run.join("summary.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}
