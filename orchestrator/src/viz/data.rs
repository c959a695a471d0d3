//! What the viewers read from a run directory, parsed once into plain values.
//!
//! The plots, the MCAP writer and the live server all start here, so each file format of the run
//! directory is parsed in one place. Parsing is line by line ([`parse_trajectory_line`],
//! [`parse_event_line`]) so the live server can feed the same parsers from a growing file.
//! Every refusal names the file, the line and the problem. The derived views (kills, radio
//! graphs, avoidance intervals, gains, assignments) are methods of [`RunData`]; they read the
//! scenario for what was scheduled and the logs for what happened.

use crate::error::user;
use anyhow::{bail, Context, Result};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use uav_contract::ids::UavId;
use uav_contract::records::{self, AgentEvent, PlantEvent, RunMeta, TrajectoryRow};
use uav_contract::scenario::{Fault, LinkInterval, Scenario};

/// One row of `trajectory.csv`: a body's state at a sample time (uav 0 is the target).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    /// Simulated time, s.
    pub t: f64,
    /// UAV id, 0 for the target.
    pub uav: u16,
    /// Position, m.
    pub p: [f64; 2],
    /// Velocity, m/s.
    pub v: [f64; 2],
}

impl From<TrajectoryRow> for Row {
    fn from(r: TrajectoryRow) -> Self {
        Self { t: r.t, uav: r.uav, p: r.p(), v: r.v() }
    }
}

/// Who wrote a log line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Source {
    /// `plant.jsonl`.
    Plant,
    /// `agent-K.jsonl`.
    Agent(u16),
    /// Not a log line: a fault the mission file schedules, shown for a run that has no plant
    /// log (`simulate`).
    Schedule,
}

/// What a log line says, as the contract's typed record.
#[derive(Clone, Debug, PartialEq)]
pub enum Record {
    /// A line of `plant.jsonl` (or, from [`Source::Schedule`], a scheduled fault).
    Plant(PlantEvent),
    /// A line of `agent-K.jsonl`.
    Agent(AgentEvent),
}

/// One line of a JSONL log.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    /// Simulated time, s.
    pub t: f64,
    /// The line's tick (the plant's step, or the agent's control tick).
    pub tick: u64,
    /// Who wrote it.
    pub source: Source,
    /// What it says.
    pub record: Record,
}

impl Event {
    /// The `event` name of the line.
    pub fn kind(&self) -> &'static str {
        match &self.record {
            Record::Plant(e) => e.name(),
            Record::Agent(e) => e.name(),
        }
    }

    /// The agent event and its UAV, for a line of an agent log.
    pub fn agent(&self) -> Option<(u16, &AgentEvent)> {
        match (&self.record, self.source) {
            (Record::Agent(e), Source::Agent(u)) => Some((u, e)),
            _ => None,
        }
    }

    /// The plant event, for a line of the plant log (or a scheduled fault).
    pub fn plant(&self) -> Option<&PlantEvent> {
        match &self.record {
            Record::Plant(e) => Some(e),
            Record::Agent(_) => None,
        }
    }

    /// The event's own fields as JSON (without `t`, `tick`, `uav` of the line and `event`).
    pub fn fields(&self) -> Value {
        let mut v = match &self.record {
            Record::Plant(e) => serde_json::to_value(e),
            Record::Agent(e) => serde_json::to_value(e),
        }
        .unwrap_or(Value::Null);
        if let Some(m) = v.as_object_mut() {
            m.remove("event");
        }
        v
    }
}

/// A UAV leaving the swarm by a kill (scheduled, or seen by the plant).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kill {
    /// When, s.
    pub t: f64,
    /// Which UAV.
    pub uav: u16,
}

/// The radio graph from time `t` on.
#[derive(Clone, Debug, PartialEq)]
pub struct Radio {
    /// Start, s.
    pub t: f64,
    /// Links up (scheduled and not cut), each pair ascending.
    pub edges: Vec<[u16; 2]>,
    /// UAVs seeing the target.
    pub pinned: Vec<u16>,
}

/// An agreed assignment as first logged by a member.
#[derive(Clone, Debug, PartialEq)]
pub struct Assignment {
    /// When it was decided (earliest member), s.
    pub t: f64,
    /// Membership epoch.
    pub epoch: u64,
    /// Slot of each member (1-based).
    pub slots: BTreeMap<u16, u16>,
}

/// A run directory, read.
#[derive(Clone, Debug)]
pub struct RunData {
    /// The directory.
    pub dir: PathBuf,
    /// The mission it flew.
    pub scenario: Scenario,
    /// `trajectory.csv`, in file order (time ascending).
    pub rows: Vec<Row>,
    /// `errors.csv` as (t, uav, pos_err), in file order.
    pub errors: Vec<(f64, u16, f64)>,
    /// Every line of `plant.jsonl` and `agent-K.jsonl`, sorted by time (stable per file).
    pub events: Vec<Event>,
}

/// Parses one data line of `trajectory.csv` (the contract's typed row); `where_` names it in
/// errors.
pub fn parse_trajectory_line(line: &str, where_: &dyn Fn() -> String) -> Result<Row> {
    let r = records::parse_trajectory_line(line).map_err(|e| anyhow::anyhow!("{}: {e}", where_()))?;
    Ok(Row::from(r))
}

/// Parses one JSONL log line of `source` (the contract's `PlantLine` or `AgentLine`); `where_`
/// names it in errors. A line of `agent-K.jsonl` must be UAV K's.
pub fn parse_event_line(line: &str, source: Source, where_: &dyn Fn() -> String) -> Result<Event> {
    match source {
        Source::Agent(u) => {
            let l = records::parse_agent_line(line).map_err(|e| anyhow::anyhow!("{}: {e}", where_()))?;
            if l.uav.get() != u {
                bail!("{}: a line of UAV {} in UAV {u}'s log", where_(), l.uav);
            }
            Ok(Event { t: l.t, tick: l.tick, source, record: Record::Agent(l.event) })
        }
        Source::Plant | Source::Schedule => {
            let l: records::PlantLine =
                serde_json::from_str(line).with_context(|| format!("{}: not a plant log line", where_()))?;
            Ok(Event { t: l.t, tick: l.tick, source, record: Record::Plant(l.event) })
        }
    }
}

/// The scenario a run directory flew, from the path in its `run.json` (the contract's
/// [`RunMeta`]). A directory that is not a run directory is bad input ([`user`]).
pub fn scenario_of(dir: &Path) -> Result<Scenario> {
    let meta = RunMeta::read(dir).map_err(user)?;
    Scenario::load(&meta.scenario).with_context(|| format!("the scenario named by {}", dir.join("run.json").display()))
}

fn lines_of(path: &Path) -> Result<Vec<String>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    Ok(text.lines().map(str::to_string).collect())
}

fn read_errors(path: &Path) -> Result<Vec<(f64, u16, f64)>> {
    let rows = uav_contract::records::read_errors(path)?.ok_or_else(|| {
        user(format!("{}: no such file: it is written by the analysis (`orchestrator analyse DIR`)", path.display()))
    })?;
    Ok(rows.iter().map(|r| (r.t, r.uav, r.pos_err)).collect())
}

fn read_log(path: &Path, source: Source, out: &mut Vec<Event>) -> Result<()> {
    if !path.exists() {
        return Ok(()); // `simulate` writes no plant.jsonl; an agent that never started writes nothing
    }
    for (i, l) in lines_of(path)?.iter().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        out.push(parse_event_line(l, source, &|| format!("{}:{}", path.display(), i + 1))?);
    }
    Ok(())
}

impl RunData {
    /// Reads `dir` (its scenario from `run.json`).
    pub fn load(dir: &Path) -> Result<Self> {
        let scenario = scenario_of(dir)?;
        Self::load_with(dir, scenario)
    }

    /// Reads `dir`, which flew `scenario`.
    pub fn load_with(dir: &Path, scenario: Scenario) -> Result<Self> {
        let path = dir.join("trajectory.csv");
        let rows = records::read_trajectory(&path)?
            .ok_or_else(|| user(format!("{}: no such file: the run flew nothing to draw", path.display())))?;
        let rows = rows.into_iter().map(Row::from).collect();
        let errors = read_errors(&dir.join("errors.csv"))?;
        let mut events = Vec::new();
        read_log(&dir.join("plant.jsonl"), Source::Plant, &mut events)?;
        for uav in 1..=scenario.n() as u16 {
            read_log(&dir.join(format!("agent-{uav}.jsonl")), Source::Agent(uav), &mut events)?;
        }
        events.sort_by(|a, b| a.t.total_cmp(&b.t));
        Ok(Self { dir: dir.to_path_buf(), scenario, rows, errors, events })
    }

    /// A short name for legends: the scenario name and the directory name.
    pub fn label(&self) -> String {
        let d = self.dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if d.is_empty() || d == self.scenario.name {
            self.scenario.name.clone()
        } else {
            format!("{} ({d})", self.scenario.name)
        }
    }

    /// The last sample time.
    pub fn end(&self) -> f64 {
        self.rows.last().map(|r| r.t).unwrap_or(self.scenario.duration)
    }

    /// Each body's samples (0 = target).
    pub fn tracks(&self) -> BTreeMap<u16, Vec<Row>> {
        let mut m: BTreeMap<u16, Vec<Row>> = BTreeMap::new();
        for r in &self.rows {
            m.entry(r.uav).or_default().push(*r);
        }
        m
    }

    /// Each UAV's tracking error series (t, m).
    pub fn error_series(&self) -> BTreeMap<u16, Vec<(f64, f64)>> {
        let mut m: BTreeMap<u16, Vec<(f64, f64)>> = BTreeMap::new();
        for &(t, u, e) in &self.errors {
            m.entry(u).or_default().push((t, e));
        }
        m
    }

    /// Scheduled kills, plus kills the plant saw (`agent_down`) that no schedule explains.
    pub fn kills(&self) -> Vec<Kill> {
        let mut v: Vec<Kill> = self
            .scenario
            .all_faults()
            .iter()
            .filter_map(|f| match f {
                Fault::Kill { uav, at } => Some(Kill { t: *at, uav: uav.get() }),
                _ => None,
            })
            .collect();
        for e in &self.events {
            if let (Source::Plant, Some(PlantEvent::AgentDown { uav, .. })) = (e.source, e.plant()) {
                let uav = uav.get();
                if !v.iter().any(|k| k.uav == uav && (k.t - e.t).abs() < 1.0) {
                    v.push(Kill { t: e.t, uav });
                }
            }
        }
        v.sort_by(|a, b| a.t.total_cmp(&b.t));
        v
    }

    /// Scheduled rejoins, plus rejoins the plant saw (`agent_rejoined`) that no schedule
    /// explains (a spawn by hand).
    pub fn rejoins(&self) -> Vec<Kill> {
        let mut v: Vec<Kill> = self
            .scenario
            .all_faults()
            .iter()
            .filter_map(|f| match f {
                Fault::Rejoin { uav, at } => Some(Kill { t: *at, uav: uav.get() }),
                _ => None,
            })
            .collect();
        for e in &self.events {
            if let (Source::Plant, Some(PlantEvent::AgentRejoined { uav, .. })) = (e.source, e.plant()) {
                let uav = uav.get();
                if !v.iter().any(|k| k.uav == uav && (k.t - e.t).abs() < 1.0) {
                    v.push(Kill { t: e.t, uav });
                }
            }
        }
        v.sort_by(|a, b| a.t.total_cmp(&b.t));
        v
    }

    /// The UAVs down at time `t`: killed at or before it and not rejoined since, ascending,
    /// each once.
    pub fn down_at(&self, t: f64) -> Vec<u16> {
        let (kills, rejoins) = (self.kills(), self.rejoins());
        let mut down: Vec<u16> = kills
            .iter()
            .filter(|k| k.t <= t)
            .filter(|k| !rejoins.iter().any(|r| r.uav == k.uav && r.t > k.t && r.t <= t))
            .map(|k| k.uav)
            .collect();
        down.sort_unstable();
        down.dedup();
        down
    }

    /// The radio graph at the start and at every switch (scheduled interval or link cut).
    pub fn radio_changes(&self) -> Vec<Radio> {
        let s = &self.scenario;
        let faults = s.all_faults();
        let mut times: Vec<f64> = s.links.iter().map(|l| l.from).collect();
        for f in &faults {
            if let Fault::LinkCut { at, until, .. } = f {
                times.extend([*at, *until]);
            }
        }
        times.retain(|t| *t >= 0.0 && *t < s.duration);
        times.sort_by(f64::total_cmp);
        times.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
        let mut out: Vec<Radio> = Vec::new();
        for t in times {
            let r = radio_at(s, &faults, t);
            if out.last().is_none_or(|last| last.edges != r.edges || last.pinned != r.pinned) {
                out.push(r);
            }
        }
        out
    }

    /// Avoidance as (uav, start, end): see [`engagement_spans`].
    pub fn avoidance(&self) -> Vec<(u16, f64, f64)> {
        engagement_spans(self.events.iter().filter_map(|e| e.agent().map(|(u, a)| (u, e.t, a))), self.end())
    }

    /// Each UAV's adaptive coupling gain c_i over time, from `telemetry` lines (finite values:
    /// a diverged controller logs null).
    pub fn gains(&self) -> BTreeMap<u16, Vec<(f64, f64)>> {
        let mut m: BTreeMap<u16, Vec<(f64, f64)>> = BTreeMap::new();
        for e in &self.events {
            if let Some((u, &AgentEvent::Telemetry { c, .. })) = e.agent() {
                if c.is_finite() {
                    m.entry(u).or_default().push((e.t, c));
                }
            }
        }
        m
    }

    /// The slots the UAVs started in (from `started`).
    pub fn initial_slots(&self) -> BTreeMap<u16, u16> {
        self.events
            .iter()
            .filter_map(|e| match e.agent()? {
                (u, AgentEvent::Started { slot, .. }) => Some((u, *slot)),
                _ => None,
            })
            .collect()
    }

    /// Each UAV's (slot, n) in force at `t`, from `started` and `slot` lines.
    pub fn slots_at(&self, t: f64) -> BTreeMap<u16, (u16, usize)> {
        let mut m = BTreeMap::new();
        for e in self.events.iter().take_while(|e| e.t <= t + 1e-9) {
            if let Some((u, slot)) = e.agent().and_then(|(u, a)| Some((u, a.slot()?))) {
                m.insert(u, slot);
            }
        }
        m
    }

    /// Every reassignment, once per (epoch, slots), at the time its first member logged it.
    pub fn assignments(&self) -> Vec<Assignment> {
        let mut out: Vec<Assignment> = Vec::new();
        for e in &self.events {
            let Some((_, AgentEvent::Assignment { epoch, slots, .. })) = e.agent() else { continue };
            let slots: BTreeMap<u16, u16> = slots.iter().map(|(k, s)| (k.get(), *s)).collect();
            let epoch = u64::from(*epoch);
            if !out.iter().any(|a| a.epoch == epoch && a.slots == slots) {
                out.push(Assignment { t: e.t, epoch, slots });
            }
        }
        out
    }
}

/// The radio graph in force at `t`: the scheduled interval minus the links cut at `t`.
pub fn radio_at(s: &Scenario, faults: &[Fault], t: f64) -> Radio {
    let links: &LinkInterval = s.links_at(t);
    let cut = |a: UavId, b: UavId| {
        faults.iter().any(|f| {
            matches!(f, Fault::LinkCut { edge, at, until }
                if ((edge[0] == a && edge[1] == b) || (edge[0] == b && edge[1] == a)) && *at <= t && t < *until)
        })
    };
    let mut edges: Vec<[u16; 2]> =
        links.edges.iter().filter(|e| !cut(e[0], e[1])).map(|e| [e[0].min(e[1]).get(), e[0].max(e[1]).get()]).collect();
    edges.sort_unstable();
    edges.dedup();
    let mut pinned: Vec<u16> = links.pinned.iter().map(|p| p.get()).collect();
    pinned.sort_unstable();
    Radio { t, edges, pinned }
}

/// The spans (uav, start, end) in which a UAV had at least one avoidance engagement open,
/// Algorithm 3's (`avoidance_start` .. `avoidance_end`) or the safety shield's (`shield_start`
/// .. `shield_end`), each track on its own: overlapping engagements make one span that lasts
/// until the last of them ends. One still open at `end` closes there.
pub fn engagement_spans<'a>(
    events: impl Iterator<Item = (u16, f64, &'a AgentEvent)>,
    end: f64,
) -> Vec<(u16, f64, f64)> {
    // An engagement: (the shield's?, kind, id). Per UAV: since when its span runs, and the
    // engagements open.
    type Engagement = (bool, records::Threat, u32);
    let mut open: BTreeMap<u16, (f64, Vec<Engagement>)> = BTreeMap::new();
    let mut out = Vec::new();
    for (u, t, a) in events {
        let (key, starts) = match *a {
            AgentEvent::AvoidanceStart { kind, id, .. } => ((false, kind, id), true),
            AgentEvent::AvoidanceEnd { kind, id, .. } => ((false, kind, id), false),
            AgentEvent::ShieldStart { kind, id, .. } => ((true, kind, id), true),
            AgentEvent::ShieldEnd { kind, id, .. } => ((true, kind, id), false),
            _ => continue,
        };
        if starts {
            let (_, tracks) = open.entry(u).or_insert_with(|| (t, Vec::new()));
            if !tracks.contains(&key) {
                tracks.push(key);
            }
        } else if let Some((t0, tracks)) = open.get_mut(&u) {
            tracks.retain(|k| *k != key);
            if tracks.is_empty() {
                out.push((u, *t0, t));
                open.remove(&u);
            }
        }
    }
    out.extend(open.into_iter().map(|(u, (t0, _))| (u, t0, end)));
    out
}

#[cfg(test)]
mod span_tests {
    use super::*;
    use records::Threat;

    fn start(id: u32) -> AgentEvent {
        AgentEvent::AvoidanceStart { kind: Threat::Uav, id, cpa_distance: 1.0, tcpa: 1.0 }
    }
    fn stop(id: u32) -> AgentEvent {
        AgentEvent::AvoidanceEnd { kind: Threat::Uav, id, min_distance: 1.0 }
    }

    #[test]
    fn overlapping_engagements_make_one_span_until_the_last_ends() {
        let shield = AgentEvent::ShieldStart { kind: Threat::Uav, id: 5, cpa_distance: 1.0, tcpa: 1.0 };
        let shield_end = AgentEvent::ShieldEnd { kind: Threat::Uav, id: 5, min_distance: 1.0 };
        let log = [
            (2, 1.0, start(4)),
            (2, 2.0, start(5)),
            (2, 2.5, shield.clone()),
            (2, 3.0, stop(4)),
            (2, 4.0, stop(5)),
            (2, 4.5, shield_end),
            (3, 5.0, start(1)),
            (3, 6.0, stop(2)), // not engaged: ignored
            (2, 7.0, start(4)),
            (2, 8.0, stop(4)),
        ];
        let spans = engagement_spans(log.iter().map(|(u, t, e)| (*u, *t, e)), 10.0);
        assert_eq!(spans, vec![(2, 1.0, 4.5), (2, 7.0, 8.0), (3, 5.0, 10.0)]);
    }
}
