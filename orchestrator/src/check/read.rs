//! Strict readers of the run directory files the checker uses. Nothing here trusts the files:
//! a malformed line is an error naming `file:line`, never a panic and never a silent default.
//! A missing file is reported to the caller as `None` (the check then says "not measured").

use crate::measure::{closest_pairs, Closest};
use anyhow::{bail, Result};
use std::collections::BTreeMap;
use std::path::Path;
use uav_contract::ids::UavId;
use uav_contract::records::{read_agent_log, read_trajectory, AgentEvent};

/// One body's ground-truth state at a sample time: `[px, py, vx, vy]`.
pub(super) type State = [f64; 4];

/// `trajectory.csv`: each body's samples (uav 0 is the target) and the closest pair per sample
/// (the orchestrator's one separation rule, [`crate::measure`]).
#[derive(Clone, Debug, Default)]
pub(super) struct Trajectory {
    pub series: BTreeMap<u16, Vec<(f64, State)>>,
    pub closest: Vec<Closest>,
    pub end_t: f64,
}

/// Reads `dir/trajectory.csv` (None when absent), through the contract's typed reader, and
/// refuses what the plant never writes: time going back, a body twice in one sample.
pub(super) fn trajectory(dir: &Path) -> Result<Option<Trajectory>> {
    let path = dir.join("trajectory.csv");
    let Some(rows) = read_trajectory(&path)? else { return Ok(None) };
    let mut tr = Trajectory::default();
    let mut last_t = f64::NEG_INFINITY;
    for (i, r) in rows.iter().enumerate() {
        let at = format!("{}:{}", path.display(), i + 2);
        let (t, uav, x) = (r.t, r.uav, [r.px, r.py, r.vx, r.vy]);
        if t < last_t {
            bail!("{at}: time goes back ({t} after {last_t})");
        }
        last_t = t;
        let s = tr.series.entry(uav).or_default();
        if s.last().is_some_and(|p| p.0 == t) {
            bail!("{at}: uav {uav} appears twice at t = {t}");
        }
        s.push((t, x));
        tr.end_t = t;
    }
    tr.closest = closest_pairs(&rows);
    Ok(Some(tr))
}

impl Trajectory {
    /// Position of `uav` at time `t`: cubic Hermite between the two samples around `t` (exact
    /// for constant acceleration), or the nearest sample propagated at its velocity when `t`
    /// is at the edge of the body's presence. None when no sample lies within `period` of `t`
    /// (the body was not in the world then).
    pub fn position_at(&self, uav: u16, t: f64, period: f64) -> Option<[f64; 2]> {
        let s = self.series.get(&uav)?;
        let i = s.partition_point(|p| p.0 <= t);
        let prev = i.checked_sub(1).map(|k| s[k]);
        let next = s.get(i).copied();
        match (prev, next) {
            (Some((t0, a)), Some((t1, b))) if t1 - t0 <= 1.5 * period => {
                let h = t1 - t0;
                let u = if h > 0.0 { (t - t0) / h } else { 0.0 };
                let (h00, h10, h01, h11) = (
                    2.0 * u.powi(3) - 3.0 * u * u + 1.0,
                    u.powi(3) - 2.0 * u * u + u,
                    3.0 * u * u - 2.0 * u.powi(3),
                    u.powi(3) - u * u,
                );
                let p = |k: usize| h00 * a[k] + h10 * h * a[k + 2] + h01 * b[k] + h11 * h * b[k + 2];
                Some([p(0), p(1)])
            }
            _ => {
                let near =
                    [prev, next].into_iter().flatten().min_by(|x, y| (x.0 - t).abs().total_cmp(&(y.0 - t).abs()))?;
                let dt = t - near.0;
                (dt.abs() <= period).then(|| [near.1[0] + near.1[2] * dt, near.1[1] + near.1[3] * dt])
            }
        }
    }

    /// Whether `uav` was in the world at time `t`: it is in the first sample at or after `t`
    /// (a body taken down between two samples is absent from the next one), or, past its last
    /// sample, that sample was the trajectory's last and `t` is within a period of it.
    pub fn present(&self, uav: u16, t: f64, period: f64) -> bool {
        let Some(s) = self.series.get(&uav) else { return false };
        let i = s.partition_point(|p| p.0 < t - 1e-9);
        match s.get(i) {
            Some(p) => p.0 <= t + period + 1e-9,
            None => s.last().is_some_and(|p| p.0 >= self.end_t - 1e-9) && t <= self.end_t + period + 1e-9,
        }
    }

    /// Last time `uav` was in the world.
    pub fn last_seen(&self, uav: u16) -> Option<f64> {
        self.series.get(&uav).and_then(|s| s.last()).map(|p| p.0)
    }
}

/// A decision an agent logged (`assignment`).
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Decision {
    pub tick: u64,
    pub fault_tick: u64,
    pub members: Vec<u16>,
    pub slots: BTreeMap<u16, u16>,
    pub matrix: Vec<Vec<f64>>,
    pub rounds: u64,
}

/// What the checker reads from one `agent-K.jsonl`.
#[derive(Clone, Debug, Default)]
pub(super) struct AgentLog {
    /// (tick, slot, n) from `started` and `slot`, in log order.
    pub slots: Vec<(u64, u16, usize)>,
    /// (tick, members, fault_tick) from `membership`.
    pub memberships: Vec<(u64, Vec<u16>, u64)>,
    pub decisions: Vec<Decision>,
    /// (tick, new incarnation).
    pub reincarnated: Vec<(u64, u64)>,
    /// (tick, active) from `hold_station`.
    pub hold: Vec<(u64, bool)>,
    /// Every (tick, view key) the agent entered, membership or assignment, in log order.
    pub views: Vec<(u64, (Vec<u16>, u64))>,
}

fn ids_of(ids: &[UavId], k: &str, at: &str) -> Result<Vec<u16>> {
    let ids: Vec<u16> = ids.iter().map(|u| u.get()).collect();
    if ids.windows(2).any(|w| w[0] >= w[1]) {
        bail!("{at}: `{k}` is not strictly ascending: {ids:?}");
    }
    Ok(ids)
}

fn decision_of(
    (members, slots, matrix): (&[UavId], &BTreeMap<UavId, u16>, &[Vec<f64>]),
    (tick, fault_tick, rounds): (u64, u64, u64),
    at: &str,
) -> Result<Decision> {
    let members = ids_of(members, "members", at)?;
    let slots: BTreeMap<u16, u16> = slots.iter().map(|(u, s)| (u.get(), *s)).collect();
    for (r, row) in matrix.iter().enumerate() {
        if row.iter().any(|c| !c.is_finite()) {
            bail!("{at}: cost_matrix row {r} has a non-finite entry");
        }
        if row.len() != members.len() {
            bail!("{at}: cost_matrix row {r} has {} entries for {} members", row.len(), members.len());
        }
    }
    if matrix.len() != members.len() {
        bail!("{at}: cost_matrix has {} rows for {} members", matrix.len(), members.len());
    }
    Ok(Decision { tick, fault_tick, members, slots, matrix: matrix.to_vec(), rounds })
}

/// Reads `dir/agent-{uav}.jsonl` (None when absent), through the contract's typed reader, and
/// refuses what an agent never writes: a slot outside its formation, members out of order, a
/// cost matrix that is not square over the members, another UAV's line.
pub(super) fn agent(dir: &Path, uav: u16) -> Result<Option<AgentLog>> {
    let path = dir.join(format!("agent-{uav}.jsonl"));
    let Some(lines) = read_agent_log(&path)? else { return Ok(None) };
    let mut log = AgentLog::default();
    for (i, l) in lines.iter().enumerate() {
        // Blank lines are skipped by the reader, so this is the line's place among the events.
        let at = format!("{}: event {}", path.display(), i + 1);
        if l.uav.get() != uav {
            bail!("{at}: a line of UAV {} in UAV {uav}'s log", l.uav);
        }
        let tick = l.tick;
        match &l.event {
            AgentEvent::Started { slot, n, .. } | AgentEvent::Slot { slot, n } => {
                if *slot == 0 || usize::from(*slot) > *n || *n > u16::MAX as usize {
                    bail!("{at}: slot {slot} of {n} is not a slot");
                }
                log.slots.push((tick, *slot, *n));
            }
            AgentEvent::Membership { members, fault_tick, .. } => {
                let members = ids_of(members, "members", &at)?;
                log.views.push((tick, (members.clone(), *fault_tick)));
                log.memberships.push((tick, members, *fault_tick));
            }
            AgentEvent::Assignment { members, cost_matrix, slots, rounds, fault_tick, .. } => {
                let d = decision_of((members, slots, cost_matrix), (tick, *fault_tick, *rounds), &at)?;
                log.views.push((tick, (d.members.clone(), d.fault_tick)));
                log.decisions.push(d);
            }
            AgentEvent::Reincarnated { incarnation } => log.reincarnated.push((tick, u64::from(*incarnation))),
            AgentEvent::HoldStation { active } => log.hold.push((tick, *active)),
            _ => {}
        }
    }
    Ok(Some(log))
}

impl AgentLog {
    /// The (slot, n) flown at `tick`, from the agent's own log.
    pub fn slot_at(&self, tick: u64) -> Option<(u16, usize)> {
        self.slots.iter().rev().find(|s| s.0 <= tick).map(|s| (s.1, s.2))
    }

    /// Whether the agent held station (no target information) at any time in [from, until].
    pub fn held_in(&self, from: u64, until: u64) -> bool {
        let before = self.hold.iter().rev().find(|h| h.0 <= from).is_some_and(|h| h.1);
        before || self.hold.iter().any(|h| h.0 > from && h.0 <= until && h.1)
    }
}

/// `errors.csv` per UAV: (t, pos_err).
pub(super) type Errors = BTreeMap<u16, Vec<(f64, f64)>>;

/// Reads `dir/errors.csv` (written by the analysis, through the contract's one typed reader)
/// per UAV (None when absent).
pub(super) fn errors(dir: &Path) -> Result<Option<Errors>> {
    let Some(rows) = uav_contract::records::read_errors(&dir.join("errors.csv"))? else { return Ok(None) };
    let mut out = Errors::new();
    for r in rows {
        out.entry(r.uav).or_default().push((r.t, r.pos_err));
    }
    Ok(Some(out))
}

/// One line of `plant.jsonl` the checker reports: (event, tick, uav).
pub(super) type PlantEvent = (String, u64, Option<u16>);

/// Reads the plant's `agent_down`, `agent_landed`, `agent_rejoined`, `finished`,
/// `deadline_missed` and `agent_responsive` events (None when absent: an in-process
/// simulation writes no plant log).
pub(super) fn plant(dir: &Path) -> Result<Option<Vec<PlantEvent>>> {
    // The contract's typed reader: every line must be one of the plant's events.
    let Some(lines) = uav_contract::records::read_plant_log(&dir.join("plant.jsonl"))? else { return Ok(None) };
    Ok(Some(
        lines
            .iter()
            .filter(|l| {
                matches!(
                    l.event.name(),
                    "agent_down"
                        | "agent_landed"
                        | "agent_rejoined"
                        | "finished"
                        | "deadline_missed"
                        | "agent_responsive"
                )
            })
            .map(|l| (l.event.name().to_string(), l.tick, l.event.uav().map(|u| u.get())))
            .collect(),
    ))
}
