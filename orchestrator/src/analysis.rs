//! Turns a run directory into what a user reads: `errors.csv`, `summary.json` and the table.
//!
//! Everything is derived from files the processes wrote: the plant's ground truth
//! (`trajectory.csv`) and each agent's own log (`agent-K.jsonl`: the slot it flew and when,
//! its assignments, its coupling gain). The position tracking error of UAV i at time t is
//! `|p_i - p_0 - f_i|` with f_i the formation offset of the slot UAV i itself was flying then.

use anyhow::{bail, Result};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::fmt::Write as _;
use std::path::Path;
use uav_brain::formation::{Circle, SlotIndex};
use uav_brain::hungarian::{self, CostMatrix};
use uav_contract::ids::UavId;
use uav_contract::jsonl::stamp;
use uav_contract::records::{read_agent_log, read_plant_log, write_errors, AgentEvent, ErrorRow, PlantEvent, RunMeta};
use uav_contract::scenario::{Expectation, Fault, Scenario, Who};
use uav_world::World;

/// Errors at or below this count as converged (m), for "time it first stayed below".
pub const CONVERGED_M: f64 = 0.5;

#[derive(Clone, Copy, Debug)]
struct Row {
    t: f64,
    uav: u16,
    p: [f64; 2],
}

#[derive(Clone, Debug, Default)]
struct AgentLog {
    slots: Vec<(u64, u16, usize)>,
    c: Option<f64>,
    assignments: Vec<Assign>,
    lost: Vec<(u64, u16, bool)>,
    avoidance: usize,
    shield: usize,
}

#[derive(Clone, Debug)]
struct Assign {
    uav: u16,
    tick: u64,
    fault_tick: u64,
    members: Vec<u16>,
    slots: BTreeMap<u16, u16>,
    matrix: Vec<Vec<f64>>,
    rounds: u64,
}

/// Per-UAV figures of the summary.
#[derive(Clone, Debug, Serialize)]
pub struct UavSummary {
    /// Id.
    pub uav: u16,
    /// Still flying at the end.
    pub survived: bool,
    /// Last time it was in the world, s.
    pub last_seen: f64,
    /// Error at its last sample, m.
    pub final_error: f64,
    /// Max error over the last 5 s of its presence, m.
    pub max_error_last_5s: f64,
    /// RMS error over the last 5 s of its presence, m.
    pub rms_error_last_5s: f64,
    /// Time from which its error stayed below 0.5 m (None: never).
    pub converged_at: Option<f64>,
    /// Last logged coupling gain c_i.
    pub final_c: Option<f64>,
    /// Final slot and formation size.
    pub slot: Option<(u16, usize)>,
    /// Avoidance manoeuvres started.
    pub avoidance_manoeuvres: usize,
    /// Tracks the safety shield (`method = "shielded"`) engaged: conflicts Algorithm 3's
    /// manoeuvres alone did not resolve.
    pub shield_interventions: usize,
}

/// One membership change, as the survivors handled it.
#[derive(Clone, Debug, Serialize)]
pub struct MembershipChange {
    /// Members of the new view.
    pub members: Vec<u16>,
    /// Agreed fault tick t_f.
    pub fault_tick: u64,
    /// Earliest tick a survivor detected a loss (by its own timeout).
    pub detection_tick: Option<u64>,
    /// Latest tick a member decided.
    pub decision_tick: u64,
    /// Max message rounds a member needed.
    pub rounds: u64,
    /// Diameter of the survivors' radio graph at t_f (None: disconnected).
    pub diameter: Option<u32>,
    /// Members that logged a decision for this view.
    pub decided_by: Vec<u16>,
    /// Every member decided, all decisions identical.
    pub agreed: bool,
    /// The decision is optimal for the logged matrix (checked independently).
    pub optimal: bool,
    /// A later view replaced this one before every member decided.
    pub superseded: bool,
    /// Slot map.
    pub slots: BTreeMap<u16, u16>,
    /// When the change began, s: the earliest scheduled kill, rejoin or departure of a UAV that
    /// left or joined, else when the plant last stopped hearing a lost UAV (a deadline missed:
    /// a cut link, a stopped process), else the last time a lost UAV was in the world.
    pub fault_s: Option<f64>,
    /// The agreed fault time t_f, s.
    pub t_f_s: f64,
    /// First detection by a survivor's own timeout, s after `fault_s`.
    pub detected_after_s: Option<f64>,
    /// The last member's decision, s after `fault_s`.
    pub decided_after_s: Option<f64>,
    /// From when every member stayed below 0.5 m (until the next change or the end), s after
    /// `fault_s` (None: never, or superseded).
    pub reformed_after_s: Option<f64>,
}

/// How an expectation came out.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Judgement {
    /// Held.
    Pass,
    /// Did not hold over what the run reached.
    Fail,
    /// The run ended (interrupted, crashed) before the window this speaks of.
    NotReached,
    /// Nothing to measure: e.g. no membership change in a run without faults.
    NotMeasured,
}

impl Judgement {
    fn label(self) -> &'static str {
        match self {
            Judgement::Pass => "PASS",
            Judgement::Fail => "FAIL",
            Judgement::NotReached => "NOT REACHED",
            Judgement::NotMeasured => "NOT MEASURED",
        }
    }
}

/// One expectation's verdict.
#[derive(Clone, Debug, Serialize)]
pub struct Verdict {
    /// What was expected.
    pub expectation: String,
    /// True when it held (`status` is `pass`).
    pub pass: bool,
    /// Pass, fail, not reached or not measured.
    pub status: Judgement,
    /// What was measured.
    pub measured: String,
    /// The measured figure as one number where there is one (the largest error of a window,
    /// the smallest distance, the most rounds an agreement took), for sweeps and scripts.
    pub worst: Option<f64>,
}

/// The run's summary (`summary.json`).
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Simulated seconds covered by the trajectory.
    pub simulated_s: f64,
    /// Per-UAV figures.
    pub uavs: Vec<UavSummary>,
    /// Membership changes.
    pub membership_changes: Vec<MembershipChange>,
    /// Minimum distance between two UAVs, m.
    pub min_uav_distance: Option<f64>,
    /// Ticks at which the plant went on without a live agent's answer (its tick deadline passed:
    /// a cut link, a stopped or overloaded process), per UAV. A run with any may differ from
    /// the in-process simulation of the same mission.
    pub deadline_misses: BTreeMap<u16, u64>,
    /// Minimum distance of any UAV to each obstacle centre, m.
    pub min_obstacle_distance: Vec<f64>,
    /// Expectation verdicts.
    pub expectations: Vec<Verdict>,
    /// How the run ended (`completed`, or why it stopped early).
    pub ended: String,
    /// Every expectation passed.
    pub pass: bool,
    /// `PASS`, `FAIL` (some expectation failed over what ran), or `INCOMPLETE` (the run ended
    /// early and nothing it reached failed).
    pub result: String,
}

fn read_trajectory(dir: &Path, completed: bool) -> Result<Vec<Row>> {
    let path = dir.join("trajectory.csv");
    match uav_contract::records::read_trajectory(&path)? {
        Some(rows) => Ok(rows.iter().map(|r| Row { t: r.t, uav: r.uav, p: r.p() }).collect()),
        // A run stopped before tick 0 never wrote one: nothing was flown.
        None if !completed => Ok(Vec::new()),
        None => bail!("cannot open {}: the run completed but left no trajectory", path.display()),
    }
}

fn read_agent(dir: &Path, uav: u16) -> Result<AgentLog> {
    let mut log = AgentLog::default();
    let Some(lines) = read_agent_log(&dir.join(format!("agent-{uav}.jsonl")))? else { return Ok(log) };
    for l in lines {
        let tick = l.tick;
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

fn slot_at(log: &AgentLog, tick: u64) -> Option<(u16, usize)> {
    let i = log.slots.partition_point(|s| s.0 <= tick);
    (i > 0).then(|| (log.slots[i - 1].1, log.slots[i - 1].2))
}

fn diameter(s: &Scenario, t: f64, members: &[u16]) -> Option<u32> {
    let members: Vec<UavId> = members.iter().filter_map(|&u| UavId::new(u as u64).ok()).collect();
    let set: BTreeSet<UavId> = members.iter().copied().collect();
    let links = s.links_at(t);
    let adj = |u: UavId| -> Vec<UavId> { links.neighbours_of(u).filter(|j| set.contains(j)).collect() };
    let mut best = 0;
    for &src in &members {
        let mut dist: BTreeMap<UavId, u32> = BTreeMap::new();
        dist.insert(src, 0);
        let mut q = VecDeque::from([src]);
        while let Some(u) = q.pop_front() {
            let d = dist[&u];
            for v in adj(u) {
                if let std::collections::btree_map::Entry::Vacant(e) = dist.entry(v) {
                    e.insert(d + 1);
                    q.push_back(v);
                }
            }
        }
        if dist.len() < members.len() {
            return None;
        }
        best = best.max(dist.values().copied().max().unwrap_or(0));
    }
    Some(best)
}

fn brute_force_cost(m: &[Vec<f64>]) -> f64 {
    fn go(m: &[Vec<f64>], row: usize, used: &mut Vec<bool>, acc: f64, best: &mut f64) {
        if row == m.len() {
            *best = best.min(acc);
            return;
        }
        for c in 0..m[row].len() {
            if !used[c] {
                used[c] = true;
                go(m, row + 1, used, acc + m[row][c], best);
                used[c] = false;
            }
        }
    }
    let mut best = f64::INFINITY;
    go(m, 0, &mut vec![false; m.first().map(|r| r.len()).unwrap_or(0)], 0.0, &mut best);
    best
}

/// Independent optimality check of a logged decision: brute force up to 8 rows, else the
/// solver on the logged matrix.
fn optimal(a: &Assign) -> bool {
    let chosen: f64 = a
        .members
        .iter()
        .enumerate()
        .map(|(r, u)| a.slots.get(u).map(|s| a.matrix[r][*s as usize - 1]).unwrap_or(f64::INFINITY))
        .sum();
    let best = if a.matrix.len() <= 8 {
        brute_force_cost(&a.matrix)
    } else {
        CostMatrix::from_rows(&a.matrix)
            .ok()
            .and_then(|m| hungarian::solve(&m).ok())
            .map(|s| s.cost)
            .unwrap_or(f64::NAN)
    };
    (chosen - best).abs() <= 1e-9 * best.abs().max(1.0)
}

fn membership_changes(s: &Scenario, logs: &BTreeMap<u16, AgentLog>) -> Vec<MembershipChange> {
    let mut groups: BTreeMap<(u64, Vec<u16>), Vec<&Assign>> = BTreeMap::new();
    for log in logs.values() {
        for a in &log.assignments {
            groups.entry((a.fault_tick, a.members.clone())).or_default().push(a);
        }
    }
    let keys: Vec<(u64, Vec<u16>)> = groups.keys().cloned().collect();
    let mut out = Vec::new();
    for ((fault_tick, members), list) in &groups {
        let decided_by: Vec<u16> = list.iter().map(|a| a.uav).collect::<BTreeSet<_>>().into_iter().collect();
        let first = list[0];
        let identical = list.iter().all(|a| a.slots == first.slots && a.matrix == first.matrix);
        let all = members.iter().all(|m| decided_by.contains(m));
        let superseded = !all && keys.iter().any(|(ft, _)| ft > fault_tick);
        let lost: BTreeSet<u16> = (1..=s.n() as u16).filter(|u| !members.contains(u)).collect();
        let detection_tick = logs
            .values()
            .flat_map(|l| l.lost.iter())
            .filter(|(t, u, here)| *here && lost.contains(u) && *t <= list.iter().map(|a| a.tick).max().unwrap_or(0))
            .map(|(t, ..)| *t)
            .max();
        out.push(MembershipChange {
            members: members.clone(),
            fault_tick: *fault_tick,
            detection_tick,
            decision_tick: list.iter().map(|a| a.tick).max().unwrap_or(0),
            rounds: list.iter().map(|a| a.rounds).max().unwrap_or(0),
            diameter: diameter(s, *fault_tick as f64 * s.control_period(), members),
            decided_by,
            agreed: all && identical,
            optimal: list.iter().all(|a| optimal(a)),
            superseded,
            slots: first.slots.clone(),
            fault_s: None,
            t_f_s: stamp(*fault_tick as f64 * s.control_period()),
            detected_after_s: None,
            decided_after_s: None,
            reformed_after_s: None,
        });
    }
    out
}

/// Analyses `dir` (written by a run or a simulation of `s`), writes `errors.csv` and
/// `summary.json`, and returns the summary.
pub fn analyse(s: &Scenario, dir: &Path) -> Result<Summary> {
    let ending = RunMeta::read(dir).ok().and_then(|m| m.ended);
    let completed = ending.as_ref().is_none_or(|e| e.completed());
    let rows = read_trajectory(dir, completed)?;
    let mut logs = BTreeMap::new();
    for uav in 1..=s.n() as u16 {
        logs.insert(uav, read_agent(dir, uav)?);
    }
    let circle = Circle { radius: s.formation.radius, omega: s.formation.omega };
    let end_t = rows.last().map(|r| r.t).unwrap_or(0.0);
    // Errors, in trajectory order.
    let mut errors: Vec<(f64, u16, f64)> = Vec::with_capacity(rows.len());
    let mut error_rows: Vec<ErrorRow> = Vec::with_capacity(rows.len());
    let mut i = 0;
    let mut min_uav = f64::INFINITY;
    let mut min_obs = vec![f64::INFINITY; s.obstacles.len()];
    let uav_dist_from = s.expect.iter().find_map(|e| match e {
        Expectation::MinUavDistance { from, .. } => Some(*from),
        _ => None,
    });
    let mut min_uav_checked = f64::INFINITY;
    let mut far_side: Vec<(f64, f64)> = Vec::new(); // (t, err) samples on the far side of obstacle 0
    let far_obstacle = s.expect.iter().find_map(|e| match e {
        Expectation::FarSideErrorBelow { obstacle, .. } => Some(*obstacle),
        _ => None,
    });
    while i < rows.len() {
        let t = rows[i].t;
        let mut j = i;
        while j < rows.len() && rows[j].t == t {
            j += 1;
        }
        let group = &rows[i..j];
        let target = group.iter().find(|r| r.uav == 0).map(|r| r.p);
        let tick = (t / s.control_period() + 1e-6).floor() as u64; // agents log control ticks
        let obstacles: Vec<[f64; 2]> = s.obstacles.iter().map(|o| World::obstacle_at(o, t).0).collect();
        for (a, r) in group.iter().enumerate() {
            if r.uav == 0 {
                continue;
            }
            if let (Some(p0), Some(log)) = (target, logs.get(&r.uav)) {
                if let Some((slot, n)) = slot_at(log, tick) {
                    let q = circle.slot_point(t, SlotIndex::new(slot).unwrap_or(SlotIndex::new(1).expect("1")), n, p0);
                    let (ex, ey) = (r.p[0] - q[0], r.p[1] - q[1]);
                    let e = (ex * ex + ey * ey).sqrt();
                    errors.push((t, r.uav, e));
                    error_rows.push(ErrorRow { t, uav: r.uav, pos_err: e, err_x: ex, err_y: ey, slot, n: n as u16 });
                    if let Some(k) = far_obstacle {
                        if let Some(o) = obstacles.get(k) {
                            let bu = (r.p[1] - p0[1]).atan2(r.p[0] - p0[0]);
                            let bo = (o[1] - p0[1]).atan2(o[0] - p0[0]);
                            let mut d = (bu - bo).abs() % (2.0 * std::f64::consts::PI);
                            if d > std::f64::consts::PI {
                                d = 2.0 * std::f64::consts::PI - d;
                            }
                            if d > std::f64::consts::FRAC_PI_2 {
                                far_side.push((t, e));
                            }
                        }
                    }
                }
            }
            for (k, o) in obstacles.iter().enumerate() {
                min_obs[k] = min_obs[k].min(((r.p[0] - o[0]).powi(2) + (r.p[1] - o[1]).powi(2)).sqrt());
            }
            for b in &group[a + 1..] {
                if b.uav == 0 {
                    continue;
                }
                let d = ((r.p[0] - b.p[0]).powi(2) + (r.p[1] - b.p[1]).powi(2)).sqrt();
                min_uav = min_uav.min(d);
                if uav_dist_from.is_some_and(|f| t >= f) {
                    min_uav_checked = min_uav_checked.min(d);
                }
            }
        }
        i = j;
    }
    write_errors(&dir.join("errors.csv"), &error_rows)?;
    // Per UAV.
    let mut per: BTreeMap<u16, Vec<(f64, f64)>> = BTreeMap::new();
    for (t, u, e) in &errors {
        per.entry(*u).or_default().push((*t, *e));
    }
    let mut uavs = Vec::new();
    for uav in 1..=s.n() as u16 {
        let series = per.get(&uav).cloned().unwrap_or_default();
        let last_seen = series.last().map(|x| x.0).unwrap_or(0.0);
        let survived = (end_t - last_seen).abs() < 1e-9 && !series.is_empty();
        let final_error = series.last().map(|x| x.1).unwrap_or(f64::NAN);
        let max_error_last_5s = series.iter().filter(|x| x.0 >= last_seen - 5.0).map(|x| x.1).fold(f64::NAN, f64::max);
        let tail: Vec<f64> = series.iter().filter(|x| x.0 >= last_seen - 5.0).map(|x| x.1).collect();
        let rms_error_last_5s = (tail.iter().map(|e| e * e).sum::<f64>() / tail.len().max(1) as f64).sqrt();
        let converged_at = match series.iter().rposition(|x| x.1 >= CONVERGED_M) {
            None => series.first().map(|x| x.0),
            Some(k) if k + 1 < series.len() => Some(series[k + 1].0),
            Some(_) => None,
        };
        let log = &logs[&uav];
        uavs.push(UavSummary {
            uav,
            survived,
            last_seen,
            final_error,
            max_error_last_5s,
            rms_error_last_5s,
            converged_at,
            final_c: log.c,
            slot: log.slots.last().map(|s| (s.1, s.2)),
            avoidance_manoeuvres: log.avoidance,
            shield_interventions: log.shield,
        });
    }
    let mut membership_changes = membership_changes(s, &logs);
    let plant_log = read_plant_log(&dir.join("plant.jsonl"))?.unwrap_or_default();
    // When the plant stopped hearing a UAV (a cut link, a stopped process): where a change
    // without a scheduled fault began.
    let missed: Vec<(u16, f64)> = plant_log
        .iter()
        .filter_map(|l| match l.event {
            PlantEvent::DeadlineMissed { uav } => Some((uav.get(), l.t)),
            _ => None,
        })
        .collect();
    time_changes(s, &mut membership_changes, &uavs, &per, &missed);
    let reach = Reach {
        completed,
        until: end_t,
        fault_seen: logs.values().any(|l| !l.lost.is_empty())
            || plant_log
                .iter()
                .any(|l| matches!(l.event, PlantEvent::AgentDown { .. } | PlantEvent::AgentLanded { .. }))
            || s.all_faults().iter().any(|f| matches!(f, Fault::Kill { at, .. } if *at < end_t)),
        any_pair_from: min_uav_checked.is_finite(),
    };
    let window_max = |from: f64, until: f64, who: Who| -> Vec<(u16, f64)> {
        per.iter()
            .filter(|(_, series)| match who {
                Who::All => true,
                Who::Survivors => series.last().is_some_and(|x| x.0 >= until - 2.0 * s.output.sample_period),
            })
            .map(|(u, series)| {
                (*u, series.iter().filter(|x| x.0 >= from && x.0 < until).map(|x| x.1).fold(0.0, f64::max))
            })
            .collect()
    };
    let num = |e: f64| if e.is_finite() && e < 1e4 { format!("{e:.3}") } else { format!("{e:.2e}") };
    let fmt_max = |v: &[(u16, f64)]| {
        let worst = v.iter().copied().max_by(|a, b| a.1.total_cmp(&b.1));
        let each = v.iter().map(|(u, e)| format!("{u}:{}", num(*e))).collect::<Vec<_>>().join(" ");
        match worst {
            Some((u, e)) => format!("worst {} m (UAV {u}); per UAV, m: {each}", num(e)),
            None => "no UAV flew in the window".to_string(),
        }
    };
    let mut verdicts = Vec::new();
    for e in &s.expect {
        let v = match e {
            Expectation::MaxErrorBelow { from, until, limit, who } => {
                let m = window_max(*from, *until, *who);
                Verdict {
                    status: Judgement::Pass,
                    expectation: format!("max error over [{from}, {until}) s below {limit} m ({who:?})").to_lowercase(),
                    pass: !m.is_empty() && m.iter().all(|x| x.1 < *limit),
                    measured: fmt_max(&m),
                    worst: m.iter().map(|x| x.1).reduce(f64::max),
                }
            }
            Expectation::MaxErrorAbove { from, until, limit } => {
                let m = window_max(*from, *until, Who::All);
                Verdict {
                    status: Judgement::Pass,
                    expectation: format!("max error over [{from}, {until}) s above {limit} m (divergence)"),
                    pass: m.iter().any(|x| x.1 > *limit),
                    measured: fmt_max(&m),
                    worst: m.iter().map(|x| x.1).reduce(f64::max),
                }
            }
            Expectation::MinObstacleDistance { limit } => Verdict {
                status: Judgement::Pass,
                expectation: format!("no UAV closer than {limit} m to an obstacle centre"),
                pass: !min_obs.is_empty() && min_obs.iter().all(|d| *d >= *limit),
                measured: min_obs.iter().map(|d| format!("{d:.3} m")).collect::<Vec<_>>().join(", "),
                worst: min_obs.iter().copied().reduce(f64::min),
            },
            Expectation::MinUavDistance { limit, from } => Verdict {
                status: Judgement::Pass,
                expectation: format!("no two UAVs closer than {limit} m (from {from} s)"),
                pass: min_uav_checked >= *limit,
                measured: format!("closest {min_uav_checked:.3} m"),
                worst: min_uav_checked.is_finite().then_some(min_uav_checked),
            },
            Expectation::FarSideErrorBelow { from, until, limit, .. } => {
                let m = far_side.iter().filter(|x| x.0 >= *from && x.0 < *until).map(|x| x.1).fold(0.0, f64::max);
                Verdict {
                    status: Judgement::Pass,
                    expectation: format!("far-side error over [{from}, {until}) s below {limit} m"),
                    pass: !far_side.is_empty() && m < *limit,
                    measured: format!("worst {m:.3} m"),
                    worst: (!far_side.is_empty()).then_some(m),
                }
            }
            Expectation::AssignmentAgreed { extra_rounds } => {
                let judged: Vec<&MembershipChange> = membership_changes.iter().filter(|c| !c.superseded).collect();
                // Slots agreed at take-off (`assign_at_start`): the rows wait until the target's
                // position has crossed the graph, so twice the diameter.
                let hops = |c: &MembershipChange, d: u32| {
                    if c.fault_tick == 0 && s.formation.assign_at_start {
                        2 * d
                    } else {
                        d
                    }
                };
                let ok = !judged.is_empty()
                    && judged.iter().all(|c| {
                        c.agreed
                            && c.optimal
                            && c.diameter.is_some_and(|d| c.rounds <= (hops(c, d) + extra_rounds) as u64)
                    });
                Verdict {
                    status: Judgement::Pass,
                    expectation: format!(
                        "every membership change agreed, optimal, within diameter + {extra_rounds} rounds"
                    ),
                    pass: ok,
                    measured: judged
                        .iter()
                        .map(|c| {
                            format!(
                                "{} UAVs: {}, {}, {} rounds (graph diameter {})",
                                c.members.len(),
                                if c.agreed { "agreed" } else { "NOT agreed" },
                                if c.optimal { "optimal" } else { "NOT optimal" },
                                c.rounds,
                                c.diameter.map_or("- (not connected)".to_string(), |d| d.to_string())
                            )
                        })
                        .collect::<Vec<_>>()
                        .join("; "),
                    worst: judged.iter().map(|c| c.rounds as f64).reduce(f64::max),
                }
            }
        };
        verdicts.push(judge(e, v, &reach, &membership_changes));
    }
    let failed = verdicts.iter().any(|v| v.status == Judgement::Fail);
    let summary = Summary {
        scenario: s.name.clone(),
        simulated_s: end_t,
        pass: verdicts.iter().all(|v| v.pass),
        ended: ending.as_ref().map(|e| e.to_string()).unwrap_or_else(|| {
            if reach.completed {
                "completed".into()
            } else {
                "did not finish (no end recorded: the orchestrator or the plant was killed?)".into()
            }
        }),
        result: if failed {
            "FAIL"
        } else if verdicts.iter().all(|v| v.pass) {
            "PASS"
        } else {
            "INCOMPLETE"
        }
        .into(),
        uavs,
        membership_changes,
        min_uav_distance: min_uav.is_finite().then_some(min_uav),
        deadline_misses: missed.iter().fold(BTreeMap::new(), |mut m, (u, _)| {
            *m.entry(*u).or_insert(0) += 1;
            m
        }),
        min_obstacle_distance: min_obs,
        expectations: verdicts,
    };
    std::fs::write(dir.join("summary.json"), serde_json::to_string_pretty(&summary)?)?;
    Ok(summary)
}

/// Puts each membership change in seconds: when it began, and detection, decision and
/// re-formation as times after that.
fn time_changes(
    s: &Scenario,
    changes: &mut [MembershipChange],
    uavs: &[UavSummary],
    per: &BTreeMap<u16, Vec<(f64, f64)>>,
    missed: &[(u16, f64)],
) {
    let cp = s.control_period();
    let faults = s.all_faults();
    let starts: Vec<f64> = changes.iter().map(|c| c.t_f_s).collect();
    // The agreed fault time of the last change that was not superseded: what began after it
    // belongs to the changes that follow.
    let mut prev_tf = f64::NEG_INFINITY;
    for (i, c) in changes.iter_mut().enumerate() {
        let changed: Vec<u16> = (1..=s.n() as u16)
            .filter(|u| !c.members.contains(u) || uavs.iter().any(|x| x.uav == *u && x.last_seen < c.t_f_s))
            .collect();
        let scheduled = faults
            .iter()
            .filter_map(|f| match f {
                Fault::Kill { uav, at } | Fault::Rejoin { uav, at } | Fault::Actuator { uav, at, .. }
                    if *at <= c.t_f_s + 1e-9 && (changed.contains(&uav.get()) || c.members.contains(&uav.get())) =>
                {
                    Some(*at)
                }
                _ => None,
            })
            .filter(|at| *at > prev_tf)
            .fold(f64::NAN, f64::min);
        let lost_seen = uavs
            .iter()
            .filter(|u| !c.members.contains(&u.uav) && u.last_seen <= c.t_f_s)
            .map(|u| u.last_seen)
            .fold(f64::NAN, f64::max);
        let unheard = missed
            .iter()
            .filter(|(u, t)| !c.members.contains(u) && *t <= c.t_f_s && *t > prev_tf)
            .map(|x| x.1)
            .fold(f64::NAN, f64::max);
        let fault = [scheduled, unheard, lost_seen].into_iter().find(|t| t.is_finite());
        c.fault_s = fault;
        let base = fault.unwrap_or(c.t_f_s);
        // Differences of tick times, rounded to the nanosecond (0.049, not 0.04899999999999949).
        c.detected_after_s = c.detection_tick.map(|k| stamp(k as f64 * cp - base));
        c.decided_after_s = Some(stamp(c.decision_tick as f64 * cp - base));
        if c.superseded {
            continue;
        }
        prev_tf = c.t_f_s;
        let until = starts.get(i + 1).copied().unwrap_or(f64::INFINITY);
        let decided = c.decision_tick as f64 * cp;
        let mut last_bad = decided;
        let mut measured = false;
        for m in &c.members {
            for (t, e) in per.get(m).map(|v| v.as_slice()).unwrap_or(&[]) {
                if *t >= decided && *t < until {
                    measured = true;
                    if *e >= CONVERGED_M {
                        last_bad = last_bad.max(*t);
                    }
                }
            }
        }
        let end = per.values().filter_map(|v| v.last().map(|x| x.0)).fold(0.0, f64::max).min(until);
        c.reformed_after_s = (measured && last_bad < end - 1e-9).then_some(stamp(last_bad - base));
    }
}

/// What the run reached, for judging expectations.
struct Reach {
    /// The mission ran to its end.
    completed: bool,
    /// Last simulated time recorded, s.
    until: f64,
    /// A UAV went down or left (so a membership change was due).
    fault_seen: bool,
    /// Samples of UAV pairs at or after each `from` exist (MinUavDistance).
    any_pair_from: bool,
}

/// Turns a raw verdict into pass / fail / not reached / not measured.
fn judge(e: &Expectation, mut v: Verdict, r: &Reach, changes: &[MembershipChange]) -> Verdict {
    let eps = 1e-9;
    let window_unreached = |until: f64| !r.completed && until > r.until + eps;
    let held = v.pass;
    v.status = match e {
        Expectation::MaxErrorBelow { until, .. }
        | Expectation::MaxErrorAbove { until, .. }
        | Expectation::FarSideErrorBelow { until, .. }
            if window_unreached(*until) =>
        {
            Judgement::NotReached
        }
        Expectation::MinUavDistance { from, .. } if !r.any_pair_from => {
            if !r.completed && *from > r.until {
                Judgement::NotReached
            } else {
                Judgement::NotMeasured
            }
        }
        Expectation::MinObstacleDistance { .. } if r.until <= 0.0 => Judgement::NotMeasured,
        Expectation::AssignmentAgreed { .. } if changes.iter().all(|c| c.superseded) && !r.fault_seen => {
            Judgement::NotMeasured
        }
        _ if held => Judgement::Pass,
        _ => Judgement::Fail,
    };
    v.pass = v.status == Judgement::Pass;
    v
}

fn opt(v: Option<f64>, prec: usize) -> String {
    v.filter(|x| x.is_finite()).map(|x| format!("{x:.prec$}")).unwrap_or_else(|| "-".into())
}

/// The table printed at the end of a run.
pub fn render(s: &Summary) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "mission {} ({:.1} s simulated)", s.scenario, s.simulated_s);
    let _ = writeln!(
        o,
        "{:>4} {:>11} {:>9} {:>9} {:>9} {:>10} {:>8} {:>7} {:>6}",
        "UAV", "status", "final", "max 5 s", "RMS 5 s", "< 0.5 m", "gain c", "slot", "avoid"
    );
    let _ = writeln!(
        o,
        "{:>4} {:>11} {:>9} {:>9} {:>9} {:>10} {:>8} {:>7} {:>6}",
        "", "", "err (m)", "err (m)", "err (m)", "since (s)", "", "k/n", "(#)"
    );
    for u in &s.uavs {
        let status = if u.survived { "flying".to_string() } else { format!("gone {:.1} s", u.last_seen) };
        let slot = u.slot.map(|(a, n)| format!("{a}/{n}")).unwrap_or_else(|| "-".into());
        let _ = writeln!(
            o,
            "{:>4} {:>11} {:>9} {:>9} {:>9} {:>10} {:>8} {:>7} {:>6}",
            u.uav,
            status,
            opt(Some(u.final_error), 3),
            opt(Some(u.max_error_last_5s), 3),
            opt(Some(u.rms_error_last_5s), 3),
            opt(u.converged_at, 2),
            opt(u.final_c, 2),
            slot,
            u.avoidance_manoeuvres
        );
    }
    let _ = writeln!(
        o,
        "(error: distance to the UAV's own formation slot; the last 5 s of its flight; \"< 0.5 m since\": from when it stayed below; c: the adaptive coupling gain; slot k of n; avoidance manoeuvres)"
    );
    let shielded: Vec<String> = s
        .uavs
        .iter()
        .filter(|u| u.shield_interventions > 0)
        .map(|u| format!("{} ({})", u.uav, u.shield_interventions))
        .collect();
    if !shielded.is_empty() {
        let _ = writeln!(
            o,
            "safety shield: Algorithm 3's command changed to keep a barrier, by UAV (tracks engaged): {}",
            shielded.join(", ")
        );
    }
    if !s.membership_changes.is_empty() {
        let _ = writeln!(o, "membership changes:");
        let all: Vec<u16> = (1..=s.uavs.len() as u16).collect();
        let secs = |v: Option<f64>| v.map(|x| format!("+{x:.3} s")).unwrap_or_else(|| "-".into());
        let mut prev: Vec<u16> = all.clone();
        for c in &s.membership_changes {
            let lost: Vec<u16> = prev.iter().copied().filter(|u| !c.members.contains(u)).collect();
            let came: Vec<u16> = c.members.iter().copied().filter(|u| !prev.contains(u)).collect();
            let what = match (lost.is_empty(), came.is_empty()) {
                (false, true) => format!("after losing {lost:?}"),
                (true, false) => format!("after {came:?} rejoined"),
                (false, false) => format!("after losing {lost:?} and {came:?} rejoining"),
                (true, true) if c.fault_tick == 0 => "(slots agreed at take-off)".to_string(),
                (true, true) => "(the same members, a new fault tick)".to_string(),
            };
            if !c.superseded {
                prev = c.members.clone();
            }
            let _ = writeln!(
                o,
                "  {} UAVs {what} at {} s: detected {}, agreed {} ({} rounds, graph diameter {}), agreed by all: {}, optimal: {}; re-formed (every member within 0.5 m) {}{}",
                c.members.len(),
                c.fault_s.or((c.fault_tick == 0).then_some(0.0)).map(|t| format!("{t:.3}")).unwrap_or_else(|| "?".into()),
                secs(c.detected_after_s),
                secs(c.decided_after_s),
                c.rounds,
                c.diameter.map(|d| d.to_string()).unwrap_or_else(|| "- (disconnected)".into()),
                if c.agreed { "yes" } else { "NO" },
                if c.optimal { "yes" } else { "NO" },
                secs(c.reformed_after_s),
                if c.superseded { " (superseded by the next change)" } else { "" }
            );
        }
    }
    let _ = writeln!(o, "min UAV-UAV distance: {} m", opt(s.min_uav_distance, 3));
    if !s.deadline_misses.is_empty() {
        let who: Vec<String> = s.deadline_misses.iter().map(|(u, n)| format!("UAV {u}: {n}")).collect();
        let _ = writeln!(
            o,
            "deadline misses: {} (the plant went on without these answers, so this run may differ from `simulate`)",
            who.join(", ")
        );
    }
    for (k, d) in s.min_obstacle_distance.iter().enumerate() {
        let _ = writeln!(o, "min distance to obstacle {k}: {d:.3} m");
    }
    let _ = writeln!(o, "expectations:");
    for v in &s.expectations {
        let _ = writeln!(o, "  [{}] {}: {}", v.status.label(), v.expectation, v.measured);
    }
    if s.ended != "completed" {
        let _ = writeln!(o, "run ended early at {:.2} s: {}", s.simulated_s, s.ended);
    }
    let _ = writeln!(o, "result: {}", s.result);
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fire6() -> Scenario {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/fire6.toml");
        Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn the_diameter_of_the_ring_without_one_uav_is_that_of_a_path() {
        let s = fire6();
        assert_eq!(diameter(&s, 0.0, &[1, 2, 3, 4, 5, 6]), Some(3));
        assert_eq!(diameter(&s, 60.0, &[1, 2, 3, 4, 5]), Some(4));
        // Without 3 and 6 the ring falls apart.
        assert_eq!(diameter(&s, 60.0, &[1, 2, 4, 5]), None);
    }

    #[test]
    fn a_logged_assignment_is_judged_optimal_only_when_it_is() {
        let matrix = vec![vec![4.0, 1.0, 3.0], vec![2.0, 0.0, 5.0], vec![3.0, 2.0, 2.0]];
        let assign = |slots: &[(u16, u16)]| Assign {
            uav: 1,
            tick: 0,
            fault_tick: 0,
            members: vec![1, 2, 3],
            slots: slots.iter().copied().collect(),
            matrix: matrix.clone(),
            rounds: 0,
        };
        // 1 + 2 + 2 = 5 is the optimum (rows 0, 1, 2 -> columns 1, 0, 2).
        assert!(optimal(&assign(&[(1, 2), (2, 1), (3, 3)])));
        assert!(!optimal(&assign(&[(1, 1), (2, 2), (3, 3)])));
        assert_eq!(brute_force_cost(&matrix), 5.0);
    }
}
