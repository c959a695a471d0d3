//! The checker's own arithmetic: ground-truth cost rows from the plant's trajectory, the second
//! assignment solver (the `pathfinding` crate's Kuhn-Munkres, not the project's Jonker-Volgenant)
//! and the radio graph's diameter with scheduled link cuts applied.

use super::read::Trajectory;
use anyhow::{bail, Result};
use pathfinding::kuhn_munkres::kuhn_munkres_min;
use pathfinding::matrix::Matrix;
use std::collections::BTreeMap;
use uav_brain::formation::{Circle, SlotIndex};
use uav_contract::ids::UavId;
use uav_contract::scenario::Scenario;

/// Costs are handed to the integer solver in micrometres.
pub(crate) const SCALE: f64 = 1e6;

/// Ground-truth cost matrix of a view: row i is member i's distance at t_f (its true position,
/// from the trajectory) to every slot point of an n-slot formation around the true target
/// position at t_f. Err names the body missing from the trajectory at t_f.
pub(super) fn ground_truth_rows(
    s: &Scenario,
    tr: &Trajectory,
    tf: f64,
    members: &[u16],
) -> Result<Vec<Vec<f64>>, String> {
    let period = s.output.sample_period;
    let p0 = tr.position_at(0, tf, period).ok_or_else(|| format!("no target sample near t_f = {tf:.3} s"))?;
    let circle = Circle { radius: s.formation.radius, omega: s.formation.omega };
    let n = members.len();
    members
        .iter()
        .map(|&m| {
            let p =
                tr.position_at(m, tf, period).ok_or_else(|| format!("UAV {m} has no sample near t_f = {tf:.3} s"))?;
            Ok((1..=n as u16)
                .filter_map(SlotIndex::new)
                .map(|j| {
                    let q = circle.slot_point(tf, j, n, p0);
                    (p[0] - q[0]).hypot(p[1] - q[1])
                })
                .collect())
        })
        .collect()
}

/// The optimum of a square cost matrix by the second solver: the column of each row and the
/// f64 cost of that assignment. The solver works on costs rounded to micrometres, so the
/// returned cost is within `n` micrometres of the true f64 optimum.
pub(crate) fn second_solver(m: &[Vec<f64>]) -> Result<(Vec<usize>, f64)> {
    let n = m.len();
    if n == 0 {
        return Ok((Vec::new(), 0.0));
    }
    let mut scaled = Vec::with_capacity(n);
    for (r, row) in m.iter().enumerate() {
        if row.len() != n {
            bail!("cost matrix row {r} has {} entries, expected {n}", row.len());
        }
        let mut out = Vec::with_capacity(n);
        for (c, &x) in row.iter().enumerate() {
            if !x.is_finite() || x.abs() > 1e9 {
                bail!("cost ({r}, {c}) = {x} cannot be solved exactly in micrometres");
            }
            out.push((x * SCALE).round() as i64);
        }
        scaled.push(out);
    }
    let w = Matrix::from_rows(scaled).map_err(|e| anyhow::anyhow!("cost matrix: {e}"))?;
    let (_, cols) = kuhn_munkres_min(&w);
    let cost = cols.iter().enumerate().map(|(r, &c)| m[r][c]).sum();
    Ok((cols, cost))
}

/// Cost of `slots` (uav -> 1-based slot) on `m` (rows in `members` order); None when a member
/// has no slot or a slot is out of range.
pub(super) fn cost_of(m: &[Vec<f64>], members: &[u16], slots: &BTreeMap<u16, u16>) -> Option<f64> {
    members
        .iter()
        .enumerate()
        .map(|(r, u)| slots.get(u).and_then(|&s| m.get(r)?.get((s as usize).checked_sub(1)?)))
        .sum()
}

/// Diameter of the radio graph among `members` at time t, by the project's one rule
/// ([`uav_contract::radio`]: the interval's links less the link cuts in force at t; `None` when
/// the members are partitioned). The summary's "agreed within the diameter" uses it too.
pub(crate) fn diameter(s: &Scenario, t: f64, members: &[u16]) -> Option<u32> {
    let ids: Vec<UavId> = members.iter().filter_map(|&u| UavId::new(u as u64).ok()).collect();
    uav_contract::radio::RadioGraph::at(s, t).diameter(&ids)
}
