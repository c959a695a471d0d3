//! The radio graph: who can hear whom at one instant, and the two measures of it the project
//! judges by. Mission validation, the run analysis (`summary.json`) and the independent run
//! checker (`check.json`) all measure through this module, so they cannot disagree.
//!
//! Rules:
//! - The graph at time t ([`RadioGraph::at`]) is the links of the mission's interval in force at
//!   t ([`Scenario::links_at`]) less every link cut in force at t (`at <= t < until`). Links are
//!   undirected; a self-link and a link to a UAV outside the mission are ignored.
//! - A measure among `members` uses only links between two members: a UAV that is dead or not
//!   yet admitted relays nothing.
//! - [`RadioGraph::diameter`] is the longest shortest path, in hops, between two members, and
//!   `None` when the members are partitioned (some member cannot reach another): agreement
//!   within the diameter is only owed by a connected swarm. One member has diameter 0.
//! - [`RadioGraph::longest_path`] is the longest shortest path between two members that are
//!   connected, ignoring pairs in different components: how old a flooded heartbeat can be
//!   when it arrives, which bounds the silence timeout even in a partition study. `None` when
//!   no two members are connected.
//! - [`RadioGraph::unreachable`] lists the UAVs with no path to any UAV of a set (the UAVs
//!   that see the target): the formation protocol needs every UAV to reach one.

use crate::ids::UavId;
use crate::scenario::{Fault, LinkInterval, Scenario};

/// The undirected radio links among the UAVs `1..=n` at one instant.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RadioGraph {
    /// Neighbours by UAV index, ascending, no duplicates.
    adj: Vec<Vec<usize>>,
}

impl RadioGraph {
    /// The links of `interval` among UAVs `1..=n`, less the links in `cut`.
    pub fn new(n: usize, interval: &LinkInterval, cut: &[[UavId; 2]]) -> Self {
        let is_cut = |a: UavId, b: UavId| cut.iter().any(|c| (c[0] == a && c[1] == b) || (c[0] == b && c[1] == a));
        let mut adj = vec![Vec::new(); n];
        for e in &interval.edges {
            let (a, b) = (e[0], e[1]);
            if a == b || !a.in_mission(n) || !b.in_mission(n) || is_cut(a, b) {
                continue;
            }
            adj[a.index()].push(b.index());
            adj[b.index()].push(a.index());
        }
        for list in &mut adj {
            list.sort_unstable();
            list.dedup();
        }
        Self { adj }
    }

    /// The graph in force at time `t`: the interval of `t` less the link cuts in force at `t`.
    pub fn at(s: &Scenario, t: f64) -> Self {
        let cuts: Vec<[UavId; 2]> = s
            .all_faults()
            .iter()
            .filter_map(|f| match f {
                Fault::LinkCut { edge, at, until } if *at <= t && t < *until => Some(*edge),
                _ => None,
            })
            .collect();
        Self::new(s.n(), s.links_at(t), &cuts)
    }

    /// The mission's size n.
    pub fn n(&self) -> usize {
        self.adj.len()
    }

    /// The UAVs linked to `id`, ascending.
    pub fn neighbours(&self, id: UavId) -> impl Iterator<Item = UavId> + '_ {
        self.adj.get(id.index()).into_iter().flatten().map(|&j| UavId::from_index(j))
    }

    /// Whether `a` and `b` are linked.
    pub fn linked(&self, a: UavId, b: UavId) -> bool {
        self.adj.get(a.index()).is_some_and(|l| l.binary_search(&b.index()).is_ok())
    }

    /// The UAVs of `1..=n` with no path to any UAV of `from`.
    pub fn unreachable(&self, from: &[UavId]) -> Vec<UavId> {
        let n = self.n();
        let mut reached = vec![false; n];
        let mut queue: Vec<usize> = from.iter().filter(|u| u.in_mission(n)).map(|u| u.index()).collect();
        for &u in &queue {
            reached[u] = true;
        }
        while let Some(u) = queue.pop() {
            for &v in &self.adj[u] {
                if !reached[v] {
                    reached[v] = true;
                    queue.push(v);
                }
            }
        }
        UavId::all(n).filter(|u| !reached[u.index()]).collect()
    }

    /// The longest shortest path between two members, `None` when the members are partitioned
    /// (or there are none); one member has diameter 0. See the module's rules.
    pub fn diameter(&self, members: &[UavId]) -> Option<u32> {
        let m = self.among(members);
        let count = m.member.iter().filter(|&&x| x).count();
        if count == 0 {
            return None;
        }
        let mut best = 0;
        let mut bfs = Bfs::new(self.n());
        for src in (0..self.n()).filter(|&u| m.member[u]) {
            let (reached, far) = bfs.run(&self.adj, &m.member, src);
            if reached < count {
                return None;
            }
            best = best.max(far);
        }
        Some(best)
    }

    /// The longest shortest path between two connected members, pairs in different components
    /// left out; `None` when no two members are connected. See the module's rules.
    pub fn longest_path(&self, members: &[UavId]) -> Option<u32> {
        let m = self.among(members);
        let mut best = None;
        let mut bfs = Bfs::new(self.n());
        for src in (0..self.n()).filter(|&u| m.member[u]) {
            let (reached, far) = bfs.run(&self.adj, &m.member, src);
            if reached > 1 {
                best = Some(best.unwrap_or(0).max(far));
            }
        }
        best
    }

    fn among(&self, members: &[UavId]) -> Members {
        let mut member = vec![false; self.n()];
        for u in members.iter().filter(|u| u.in_mission(self.n())) {
            member[u.index()] = true;
        }
        Members { member }
    }
}

struct Members {
    member: Vec<bool>,
}

/// Breadth-first search over members only, its buffers kept across sources.
struct Bfs {
    dist: Vec<u32>,
    queue: Vec<usize>,
}

impl Bfs {
    fn new(n: usize) -> Self {
        Self { dist: vec![u32::MAX; n], queue: Vec::with_capacity(n) }
    }

    /// How many members `src` reaches (itself included) and the farthest one's distance.
    fn run(&mut self, adj: &[Vec<usize>], member: &[bool], src: usize) -> (usize, u32) {
        self.dist.fill(u32::MAX);
        self.dist[src] = 0;
        self.queue.clear();
        self.queue.push(src);
        let (mut head, mut far) = (0, 0);
        while let Some(&u) = self.queue.get(head) {
            head += 1;
            for &v in &adj[u] {
                if member[v] && self.dist[v] == u32::MAX {
                    self.dist[v] = self.dist[u] + 1;
                    far = far.max(self.dist[v]);
                    self.queue.push(v);
                }
            }
        }
        (self.queue.len(), far)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id(u: u64) -> UavId {
        UavId::new(u).expect("id")
    }

    /// Floyd-Warshall over `members`: every pair's distance (`u32::MAX`: not connected).
    fn all_pairs(edges: &[[UavId; 2]], members: &[UavId]) -> Vec<Vec<u32>> {
        let m = members.len();
        let at = |u: UavId| members.iter().position(|&x| x == u);
        let mut d = vec![vec![u32::MAX; m]; m];
        for (i, row) in d.iter_mut().enumerate() {
            row[i] = 0;
        }
        for e in edges {
            if let (Some(a), Some(b)) = (at(e[0]), at(e[1])) {
                if a != b {
                    d[a][b] = 1;
                    d[b][a] = 1;
                }
            }
        }
        for k in 0..m {
            for i in 0..m {
                for j in 0..m {
                    if d[i][k] != u32::MAX && d[k][j] != u32::MAX {
                        d[i][j] = d[i][j].min(d[i][k] + d[k][j]);
                    }
                }
            }
        }
        d
    }

    fn interval(edges: Vec<[UavId; 2]>) -> LinkInterval {
        LinkInterval { from: 0.0, until: None, edges, pinned: vec![], partitioned: false }
    }

    #[test]
    fn both_measures_equal_all_pairs_shortest_paths_on_random_graphs_with_cuts() {
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = |m: u64| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x % m
        };
        for case in 0..400 {
            let n = 1 + next(12);
            let edges: Vec<[UavId; 2]> = (0..next(3 * n)).map(|_| [id(1 + next(n)), id(1 + next(n))]).collect();
            let cut: Vec<[UavId; 2]> = edges.iter().copied().filter(|_| next(5) == 0).collect();
            let mut members: Vec<UavId> = (1..=n).filter(|_| next(4) != 0).map(id).collect();
            let g = RadioGraph::new(n as usize, &interval(edges.clone()), &cut);
            if case % 7 == 0 {
                members.push(id(n + 3)); // outside the mission: no link reaches it, it is no member
            }
            let inside: Vec<UavId> = members.iter().copied().filter(|u| u.in_mission(n as usize)).collect();
            let kept: Vec<[UavId; 2]> = edges
                .iter()
                .copied()
                .filter(|e| !cut.iter().any(|c| c == e || (c[0] == e[1] && c[1] == e[0])))
                .collect();
            let d = all_pairs(&kept, &inside);
            let pairs =
                || (0..inside.len()).flat_map(|i| (0..inside.len()).filter(move |&j| j != i).map(move |j| (i, j)));
            let longest = pairs().filter_map(|(i, j)| (d[i][j] != u32::MAX).then_some(d[i][j])).max();
            let partitioned = pairs().any(|(i, j)| d[i][j] == u32::MAX);
            let diameter = (!inside.is_empty() && !partitioned).then(|| longest.unwrap_or(0));
            assert_eq!(g.longest_path(&members), longest, "case {case}: {edges:?} less {cut:?}, {members:?}");
            assert_eq!(g.diameter(&members), diameter, "case {case}: {edges:?} less {cut:?}, {members:?}");
        }
    }

    #[test]
    fn a_ring_of_128_has_diameter_64_and_one_cut_stretches_it_to_a_path() {
        let ring: Vec<[UavId; 2]> = (1..=128).map(|u| [id(u), id(u % 128 + 1)]).collect();
        let all: Vec<UavId> = (1..=128).map(id).collect();
        let g = RadioGraph::new(128, &interval(ring.clone()), &[]);
        assert_eq!((g.diameter(&all), g.longest_path(&all)), (Some(64), Some(64)));
        let cut = RadioGraph::new(128, &interval(ring.clone()), &[[id(2), id(1)]]);
        assert_eq!(cut.diameter(&all), Some(127));
        let split = RadioGraph::new(128, &interval(ring), &[[id(1), id(2)], [id(64), id(65)]]);
        assert_eq!(split.diameter(&all), None, "two cuts partition the ring");
        assert_eq!(split.longest_path(&all), Some(64), "the longer arc, UAVs 65..=128 and 1");
        assert_eq!(split.unreachable(&[id(1)]), (2..=64).map(id).collect::<Vec<_>>());
        assert_eq!((g.diameter(&[]), g.longest_path(&[])), (None, None));
        assert_eq!((g.diameter(&[id(5)]), g.longest_path(&[id(5)])), (Some(0), None));
    }

    #[test]
    fn a_dead_member_relays_nothing() {
        // 1 - 2 - 3: without 2 among the members, 1 and 3 are partitioned.
        let g = RadioGraph::new(3, &interval(vec![[id(1), id(2)], [id(2), id(3)]]), &[]);
        assert_eq!(g.diameter(&[id(1), id(2), id(3)]), Some(2));
        assert_eq!(g.diameter(&[id(1), id(3)]), None);
        assert_eq!(g.longest_path(&[id(1), id(3)]), None);
        assert!(g.linked(id(2), id(1)) && !g.linked(id(1), id(3)));
        assert_eq!(g.neighbours(id(2)).collect::<Vec<_>>(), [id(1), id(3)]);
    }
}
