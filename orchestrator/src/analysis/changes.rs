//! Membership changes as the survivors handled them: grouped from every agent's `assignment`
//! lines, checked for agreement and optimality, and put in seconds from when each began.

use super::read::{AgentLog, Assign};
use super::{MembershipChange, UavSummary, CONVERGED_M};
use std::collections::{BTreeMap, BTreeSet};
use uav_contract::jsonl::stamp;
use uav_contract::records::{PlantEvent, PlantLine};
use uav_contract::scenario::{Fault, Scenario};

/// Matrices up to this many rows are solved by brute force (8! = 40320 assignments).
const BRUTE_FORCE_ROWS: usize = 8;

/// The diameter of the radio graph among `members` at time `t` (None: disconnected). The
/// checker's rule (scheduled links minus the link cuts in force), so `summary.json` and
/// `check.json` agree; the one call to switch when the radio graph gets its own module.
fn radio_diameter(s: &Scenario, t: f64, members: &[u16]) -> Option<u32> {
    crate::check::truth::diameter(s, t, members)
}

pub(super) fn brute_force_cost(m: &[Vec<f64>]) -> f64 {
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

/// Whether a logged decision is optimal for its logged matrix, judged independently of the
/// agents' solver: brute force up to [`BRUTE_FORCE_ROWS`] rows (exact), above that the checker's
/// second solver (the `pathfinding` crate's Kuhn-Munkres on micrometres, so within n um).
pub(super) fn optimal(a: &Assign) -> bool {
    // A matrix that is not square over the members (a damaged log) decides nothing.
    let n = a.members.len();
    if a.matrix.len() != n || a.matrix.iter().any(|row| row.len() != n) {
        return false;
    }
    let chosen: f64 = a
        .members
        .iter()
        .enumerate()
        .map(|(r, u)| {
            a.slots
                .get(u)
                .and_then(|s| a.matrix.get(r)?.get((*s as usize).checked_sub(1)?))
                .copied()
                .unwrap_or(f64::INFINITY)
        })
        .sum();
    let (best, tolerance) = if n <= BRUTE_FORCE_ROWS {
        (brute_force_cost(&a.matrix), 0.0)
    } else {
        match crate::check::truth::second_solver(&a.matrix) {
            Ok((_, cost)) => (cost, n as f64 / crate::check::truth::SCALE),
            Err(_) => return false,
        }
    };
    (chosen - best).abs() <= tolerance + 1e-9 * best.abs().max(1.0)
}

/// The membership changes the agents logged, one per (fault tick, members), in that order;
/// times in seconds are set by [`time_changes`].
pub(super) fn membership_changes(s: &Scenario, logs: &BTreeMap<u16, AgentLog>) -> Vec<MembershipChange> {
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
        let decision_tick = list.iter().map(|a| a.tick).max().unwrap_or(0);
        let detection_tick = logs
            .values()
            .flat_map(|l| l.lost.iter())
            .filter(|(t, u, here)| *here && lost.contains(u) && *t <= decision_tick)
            .map(|(t, ..)| *t)
            .max();
        let t_f = *fault_tick as f64 * s.control_period();
        out.push(MembershipChange {
            members: members.clone(),
            fault_tick: *fault_tick,
            detection_tick,
            decision_tick,
            rounds: list.iter().map(|a| a.rounds).max().unwrap_or(0),
            diameter: radio_diameter(s, t_f, members),
            decided_by,
            agreed: all && identical,
            optimal: list.iter().all(|a| optimal(a)),
            superseded,
            slots: first.slots.clone(),
            fault_s: None,
            t_f_s: stamp(t_f),
            detected_after_s: None,
            decided_after_s: None,
            reformed_after_s: None,
        });
    }
    out
}

/// What dates a membership change besides the agents' own logs.
pub(super) struct Clues<'a> {
    /// Each UAV's figures (its last presence).
    pub uavs: &'a [UavSummary],
    /// Each UAV's tracking error series (t, m).
    pub per: &'a BTreeMap<u16, Vec<(f64, f64)>>,
    /// `plant.jsonl` (empty without one).
    pub plant: &'a [PlantLine],
    /// (uav, t) of the deadlines the plant logged missed.
    pub missed: &'a [(u16, f64)],
}

/// When change `c` began, s, given that the last change judged before it had its agreed fault
/// time at `prev_tf`: of the events after `prev_tf` and at or before its own t_f, the first that
/// explains it, in this order:
/// 1. the earliest scheduled kill, rejoin, freeze or actuator fault, or link cut between a
///    member and a UAV that is not one (the mission file's own times, the same for a run and
///    `simulate`);
/// 2. the earliest event of the plant's about a UAV that left (`agent_down`, `agent_landed`,
///    `failsafe_landed`) or a member that came back (`agent_rejoined`): a kill or a spawn by
///    hand, a crash, a crippled UAV leaving;
/// 3. the last time the plant stopped hearing a lost UAV (a deadline missed: a stopped process);
/// 4. the last time a lost UAV was in the world.
fn began(s: &Scenario, c: &MembershipChange, prev_tf: f64, clues: &Clues) -> Option<f64> {
    let in_window = |t: f64| t <= c.t_f_s + 1e-9 && t > prev_tf;
    let member = |u: u16| c.members.contains(&u);
    let scheduled = s
        .all_faults()
        .iter()
        .filter_map(|f| match f {
            // Of any UAV: one that left, came back, or (an actuator fault) is still a member.
            Fault::Kill { at, .. }
            | Fault::Rejoin { at, .. }
            | Fault::Actuator { at, .. }
            | Fault::Freeze { at, .. } => Some(*at),
            Fault::LinkCut { edge, at, .. } if member(edge[0].get()) != member(edge[1].get()) => Some(*at),
            _ => None,
        })
        .filter(|at| in_window(*at))
        .fold(f64::NAN, f64::min);
    let plant = clues
        .plant
        .iter()
        .filter(|l| match &l.event {
            PlantEvent::AgentDown { uav, .. }
            | PlantEvent::AgentLanded { uav }
            | PlantEvent::FailsafeLanded { uav, .. } => !member(uav.get()),
            PlantEvent::AgentRejoined { uav, .. } => member(uav.get()),
            _ => false,
        })
        .map(|l| l.t)
        .filter(|t| in_window(*t))
        .fold(f64::NAN, f64::min);
    let unheard =
        clues.missed.iter().filter(|(u, t)| !member(*u) && in_window(*t)).map(|x| x.1).fold(f64::NAN, f64::max);
    let lost_seen = clues
        .uavs
        .iter()
        .filter(|u| !member(u.uav) && u.last_seen <= c.t_f_s)
        .map(|u| u.last_seen)
        .fold(f64::NAN, f64::max);
    [scheduled, plant, unheard, lost_seen].into_iter().find(|t| t.is_finite())
}

/// Puts each membership change in seconds: when it began, and detection, decision and
/// re-formation as times after that.
pub(super) fn time_changes(s: &Scenario, changes: &mut [MembershipChange], clues: &Clues) {
    let cp = s.control_period();
    let starts: Vec<f64> = changes.iter().map(|c| c.t_f_s).collect();
    // The agreed fault times of the changes judged so far (not superseded): what began after
    // the last one earlier than a change belongs to it. Changes of one t_f (the components of
    // a partition) share their window.
    let mut judged_tf: Vec<f64> = Vec::new();
    for (i, c) in changes.iter_mut().enumerate() {
        let prev_tf = judged_tf.iter().copied().filter(|t| *t < c.t_f_s).fold(f64::NEG_INFINITY, f64::max);
        let fault = began(s, c, prev_tf, clues);
        c.fault_s = fault;
        let base = fault.unwrap_or(c.t_f_s);
        // Differences of tick times, rounded to the nanosecond (0.049, not 0.04899999999999949).
        c.detected_after_s = c.detection_tick.map(|k| stamp(k as f64 * cp - base));
        c.decided_after_s = Some(stamp(c.decision_tick as f64 * cp - base));
        if c.superseded {
            continue;
        }
        judged_tf.push(c.t_f_s);
        let until = starts.get(i + 1).copied().unwrap_or(f64::INFINITY);
        let decided = c.decision_tick as f64 * cp;
        let mut last_bad = decided;
        let mut measured = false;
        for m in &c.members {
            for (t, e) in clues.per.get(m).map(|v| v.as_slice()).unwrap_or(&[]) {
                if *t >= decided && *t < until {
                    measured = true;
                    if *e >= CONVERGED_M {
                        last_bad = last_bad.max(*t);
                    }
                }
            }
        }
        let end = clues.per.values().filter_map(|v| v.last().map(|x| x.0)).fold(0.0, f64::max).min(until);
        c.reformed_after_s = (measured && last_bad < end - 1e-9).then_some(stamp(last_bad - base));
    }
}
