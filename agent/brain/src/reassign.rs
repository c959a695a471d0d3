//! Algorithm 2: the decentralized Hungarian reassignment after a membership change.
//!
//! Each survivor computes its own cost row (distance from its position at the agreed fault
//! tick t_f to every slot target T_j of eq. 32 for the new member count), floods every row it
//! holds for that view to its neighbours each tick, and merges what it receives (a received
//! finite row replaces the unknown one: the paper's "C^i_rj <- C^k_rj if finite"). Once it holds
//! the row of every member of its view it runs the Hungarian solver locally. Rows are bitwise
//! identical everywhere (each is computed once, by its owner) and the solver is deterministic,
//! so every survivor reaches the same assignment, the centralized optimum of that matrix, after
//! at most diameter-many rounds. Rows of another view (a different member set or t_f) are
//! ignored, so a second failure during a reassignment simply starts the next one. After its
//! decision a UAV floods the rows only until every radio neighbour of the view acknowledged
//! the decision (`Share::decided`, see the brain's `unacknowledged`).
//!
//! A flooding share names the rows its sender holds ([`Reassignment::held_into`], the
//! `Share::held` bitmap), and carries only the rows that some neighbour lacks by its last
//! bitmap ([`Reassignment::rows_into`] with the brain's `needed_into`): every UAV still merges exactly
//! the rows, at exactly the ticks, that a flood of every row would have given it.

use crate::hungarian::{self, CostMatrix};
use uav_contract::ids::UavId;
use uav_contract::wire::agent_to_agent::{CostRow, ViewTag};

/// The outcome every member of a view agrees on.
#[derive(Clone, Debug, PartialEq)]
pub struct Decision {
    /// (uav, slot) for every member, in member order; slots are 1-based.
    pub slots: Vec<(UavId, u16)>,
    /// The cost matrix, rows in member order, columns slots 1..=n.
    pub matrix: Vec<Vec<f64>>,
    /// Total cost of the assignment.
    pub cost: f64,
    /// Message rounds (ticks) from the start of the reassignment here to the decision.
    pub rounds: u64,
}

/// A reassignment under way (or decided) for one view.
#[derive(Clone, Debug)]
pub struct Reassignment {
    /// The view.
    pub tag: ViewTag,
    /// Members, ascending: the matrix row order.
    pub members: Vec<UavId>,
    rows: Vec<Option<Vec<f64>>>,
    /// Tick at which this UAV started it.
    pub started: u64,
    /// The decision, once every row is in.
    pub decision: Option<Decision>,
}

impl Reassignment {
    /// Starts a reassignment with this UAV's own row.
    pub fn new(tag: ViewTag, members: Vec<UavId>, me: UavId, own_row: Vec<f64>, tick: u64) -> Self {
        let mut rows = vec![None; members.len()];
        if let Ok(i) = members.binary_search(&me) {
            rows[i] = Some(own_row);
        }
        Self { tag, members, rows, started: tick, decision: None }
    }

    /// Merges rows flooded by a neighbour (ignored unless they belong to this view).
    pub fn merge(&mut self, tag: Option<ViewTag>, rows: &[CostRow]) {
        if tag != Some(self.tag) {
            return;
        }
        let n = self.members.len();
        for r in rows {
            if let Ok(i) = self.members.binary_search(&r.uav) {
                if self.rows[i].is_none() && r.costs.len() == n && r.costs.iter().all(|c| c.is_finite()) {
                    self.rows[i] = Some(r.costs.clone());
                }
            }
        }
    }

    /// Rows held, for flooding.
    pub fn rows(&self) -> Vec<CostRow> {
        let mut v = Vec::new();
        self.rows_into(|_| true, &mut v);
        v
    }

    /// The rows held of the members `wanted` picks (by index in `members`), into `out`: its
    /// rows and their entries refilled in the capacity they have (no allocation once it has
    /// the room).
    pub fn rows_into(&self, wanted: impl Fn(usize) -> bool, out: &mut Vec<CostRow>) {
        let mut n = 0;
        for (i, (&uav, r)) in self.members.iter().zip(&self.rows).enumerate() {
            let Some(costs) = r.as_ref().filter(|_| wanted(i)) else {
                continue;
            };
            if n < out.len() {
                out[n].uav = uav;
                out[n].costs.clone_from(costs);
            } else {
                out.push(CostRow { uav, costs: costs.clone() });
            }
            n += 1;
        }
        out.truncate(n);
    }

    /// Which rows this UAV holds, as the bitmap of [`Share::held`]: bit `i % 8` of byte `i / 8`
    /// for the `i`-th member, into `out` (cleared first).
    ///
    /// [`Share::held`]: uav_contract::wire::agent_to_agent::Share::held
    pub fn held_into(&self, out: &mut Vec<u8>) {
        out.clear();
        out.resize(self.rows.len().div_ceil(8), 0);
        for (i, r) in self.rows.iter().enumerate() {
            if r.is_some() {
                out[i / 8] |= 1 << (i % 8);
            }
        }
    }

    /// Whether the `i`-th member's row is held.
    pub fn holds(&self, i: usize) -> bool {
        self.rows.get(i).is_some_and(|r| r.is_some())
    }

    /// How many rows are still missing.
    pub fn missing(&self) -> usize {
        self.rows.iter().filter(|r| r.is_none()).count()
    }

    /// Solves once the matrix is complete; returns the decision when it was made by this call.
    pub fn try_decide(&mut self, tick: u64) -> Option<&Decision> {
        if self.decision.is_some() || self.missing() > 0 {
            return None;
        }
        let matrix: Vec<Vec<f64>> = self.rows.iter().flatten().cloned().collect();
        let cm = CostMatrix::from_rows(&matrix).ok()?;
        let a = hungarian::solve(&cm).ok()?;
        let slots = self.members.iter().zip(&a.row_to_col).filter_map(|(&u, c)| c.map(|c| (u, c as u16 + 1))).collect();
        self.decision = Some(Decision { slots, matrix, cost: a.cost, rounds: tick.saturating_sub(self.started) });
        self.decision.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id(n: u16) -> UavId {
        UavId::new(n as u64).expect("id")
    }

    fn tag() -> ViewTag {
        ViewTag { members_hash: 7, fault_tick: 100 }
    }

    #[test]
    fn a_complete_matrix_is_solved_to_its_optimum_and_rows_of_other_views_are_ignored() {
        let members = vec![id(1), id(2), id(4)];
        let mut r = Reassignment::new(tag(), members.clone(), id(2), vec![1.0, 0.0, 5.0], 10);
        assert!(r.try_decide(10).is_none());
        let other = ViewTag { members_hash: 8, fault_tick: 100 };
        r.merge(Some(other), &[CostRow { uav: id(1), costs: vec![0.0, 9.0, 9.0] }]);
        assert_eq!(r.missing(), 2);
        r.merge(
            Some(tag()),
            &[CostRow { uav: id(1), costs: vec![0.0, 9.0, 9.0] }, CostRow { uav: id(4), costs: vec![3.0, 9.0, 1.0] }],
        );
        let d = r.try_decide(13).cloned().expect("decided");
        assert_eq!(d.slots, vec![(id(1), 1), (id(2), 2), (id(4), 3)]);
        assert_eq!(d.cost, 1.0);
        assert_eq!(d.rounds, 3);
        assert!(r.try_decide(14).is_none(), "decides once");
    }

    #[test]
    fn rows_of_the_wrong_length_or_with_non_finite_costs_are_refused() {
        let mut r = Reassignment::new(tag(), vec![id(1), id(2)], id(1), vec![1.0, 2.0], 0);
        r.merge(
            Some(tag()),
            &[CostRow { uav: id(2), costs: vec![1.0] }, CostRow { uav: id(2), costs: vec![f64::NAN, 1.0] }],
        );
        assert_eq!(r.missing(), 1);
        r.merge(Some(tag()), &[CostRow { uav: id(9), costs: vec![1.0, 1.0] }]);
        assert_eq!(r.missing(), 1);
    }

    #[test]
    fn the_held_bitmap_names_the_rows_held_and_rows_into_picks_and_reuses() {
        // Nine members: the bitmap takes two bytes; member i is bit i % 8 of byte i / 8.
        let members: Vec<UavId> = (1..=9).map(id).collect();
        let mut r = Reassignment::new(tag(), members, id(2), vec![2.0; 9], 0);
        r.merge(
            Some(tag()),
            &[CostRow { uav: id(9), costs: vec![9.0; 9] }, CostRow { uav: id(4), costs: vec![4.0; 9] }],
        );
        let mut held = vec![0xff; 5];
        r.held_into(&mut held);
        assert_eq!(held, vec![0b0000_1010, 0b0000_0001]);
        assert!(r.holds(1) && r.holds(3) && r.holds(8) && !r.holds(0) && !r.holds(9));
        // Rows picked by member index, written over what `out` held (capacity kept).
        let mut out: Vec<CostRow> = (0..3).map(|_| CostRow { uav: id(7), costs: Vec::with_capacity(16) }).collect();
        let keep = out[0].costs.as_ptr();
        r.rows_into(|i| i != 3, &mut out);
        assert_eq!(out, vec![CostRow { uav: id(2), costs: vec![2.0; 9] }, CostRow { uav: id(9), costs: vec![9.0; 9] }]);
        assert_eq!(out[0].costs.as_ptr(), keep);
        r.rows_into(|_| true, &mut out);
        assert_eq!(out.iter().map(|c| c.uav.get()).collect::<Vec<_>>(), vec![2, 4, 9]);
        assert_eq!(out, r.rows());
        r.rows_into(|_| false, &mut out);
        assert!(out.is_empty());
    }
}
