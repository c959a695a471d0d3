//! The files of a run directory the analysis reads, through the contract's typed readers, into
//! the few facts it uses.

use anyhow::{bail, Result};
use std::collections::BTreeMap;
use std::path::Path;
use uav_contract::records::{
    read_agent_log, read_plant_log, read_trajectory, AgentEvent, Ending, PlantLine, RunMeta, TrajectoryRow,
};
use uav_contract::scenario::Scenario;

/// What the analysis takes from one `agent-K.jsonl`.
#[derive(Clone, Debug, Default)]
pub(super) struct AgentLog {
    /// (tick, slot, n) from `started` and `slot`, by tick.
    pub slots: Vec<(u64, u16, usize)>,
    /// The last finite coupling gain c_i.
    pub c: Option<f64>,
    pub assignments: Vec<Assign>,
    /// (tick, lost UAV, detected here) from `neighbour_lost`.
    pub lost: Vec<(u64, u16, bool)>,
    pub avoidance: usize,
    pub shield: usize,
}

/// A decision an agent logged (`assignment`).
#[derive(Clone, Debug)]
pub(super) struct Assign {
    pub uav: u16,
    pub tick: u64,
    pub fault_tick: u64,
    pub members: Vec<u16>,
    pub slots: BTreeMap<u16, u16>,
    pub matrix: Vec<Vec<f64>>,
    pub rounds: u64,
}

/// A run directory, read.
pub(super) struct RunFiles {
    /// How `run.json` says the run ended (None: not recorded).
    pub ending: Option<Ending>,
    /// The mission ran to its end (or no ending was recorded).
    pub completed: bool,
    /// `trajectory.csv` in file order (empty when a run stopped before tick 0).
    pub rows: Vec<TrajectoryRow>,
    /// Each UAV's log (empty for a UAV that logged nothing).
    pub logs: BTreeMap<u16, AgentLog>,
    /// `plant.jsonl` (empty for `simulate`, which writes none).
    pub plant: Vec<PlantLine>,
    /// The MAVLink vehicles, when the run flew some.
    pub vehicles: super::vehicles::Vehicles,
}

impl RunFiles {
    /// Reads `dir`, a run directory of `s`.
    pub fn read(s: &Scenario, dir: &Path) -> Result<Self> {
        let ending = RunMeta::read(dir).ok().and_then(|m| m.ended);
        let completed = ending.as_ref().is_none_or(|e| e.completed());
        let path = dir.join("trajectory.csv");
        let rows = match read_trajectory(&path)? {
            Some(rows) => rows,
            // A run stopped before tick 0 never wrote one: nothing was flown.
            None if !completed => Vec::new(),
            None => bail!("cannot open {}: the run completed but left no trajectory", path.display()),
        };
        let mut logs = BTreeMap::new();
        let mut vehicles = super::vehicles::Vehicles::default();
        let plant = read_plant_log(&dir.join("plant.jsonl"))?.unwrap_or_default();
        for l in &plant {
            vehicles.plant(l.t, &l.event);
        }
        for uav in 1..=s.n() as u16 {
            logs.insert(uav, read_agent(dir, uav, &mut vehicles)?);
        }
        Ok(Self { ending, completed, rows, logs, plant, vehicles })
    }
}

fn read_agent(dir: &Path, uav: u16, vehicles: &mut super::vehicles::Vehicles) -> Result<AgentLog> {
    let mut log = AgentLog::default();
    let Some(lines) = read_agent_log(&dir.join(format!("agent-{uav}.jsonl")))? else { return Ok(log) };
    for l in lines {
        let tick = l.tick;
        vehicles.agent(uav, l.t, &l.event);
        match l.event {
            AgentEvent::Started { slot, n, .. } | AgentEvent::Slot { slot, n } => log.slots.push((tick, slot, n)),
            // The last finite gain (a diverged controller logs null, read as NaN).
            AgentEvent::Telemetry { c, .. } | AgentEvent::Stopped { c, .. } if c.is_finite() => log.c = Some(c),
            AgentEvent::NeighbourLost { uav: lost, detected_here, .. } => {
                log.lost.push((tick, lost.get(), detected_here))
            }
            AgentEvent::AvoidanceStart { .. } => log.avoidance += 1,
            AgentEvent::ShieldStart { .. } => log.shield += 1,
            AgentEvent::Assignment { members, cost_matrix, slots, rounds, fault_tick, .. } => {
                log.assignments.push(Assign {
                    uav,
                    tick,
                    fault_tick,
                    members: members.iter().map(|m| m.get()).collect(),
                    slots: slots.iter().map(|(k, s)| (k.get(), *s)).collect(),
                    matrix: cost_matrix,
                    rounds,
                });
            }
            _ => {}
        }
    }
    log.slots.sort_by_key(|s| s.0);
    Ok(log)
}

impl AgentLog {
    /// The (slot, n) the UAV flew at control tick `tick`.
    pub fn slot_at(&self, tick: u64) -> Option<(u16, usize)> {
        let i = self.slots.partition_point(|s| s.0 <= tick);
        (i > 0).then(|| (self.slots[i - 1].1, self.slots[i - 1].2))
    }
}
