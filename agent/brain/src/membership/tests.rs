#![allow(clippy::needless_range_loop)] // index-based lockstep mirrors the runtime
use super::*;

/// Runs `n` membership views over a graph, in lockstep: at tick k every alive UAV reads the
/// shares its alive neighbours published at tick k-1. `dead(k)` says who is dead at tick k.
struct Net {
    views: Vec<Membership>,
    last: Vec<Option<Share>>,
    edges: Vec<(u16, u16)>,
}

fn share_of(m: &Membership, from: u16, tick: u64, leaving: bool) -> Share {
    Share {
        tick,
        incarnation: m.incarnation(),
        heard_at: m.heard_at(),
        heard: m.heard(),
        departed: m.departed(),
        leaving,
        ..Share::blank(UavId::lit(from))
    }
}

impl Net {
    fn ring(n: u16, timeout: u64) -> Self {
        let edges = (1..=n).map(|i| (i, i % n + 1)).collect();
        let views = (1..=n).map(|i| Membership::new(UavId::lit(i), 0, n as usize, timeout, 0)).collect();
        Self { views, last: vec![None; n as usize], edges }
    }

    fn neighbours(&self, u: u16) -> Vec<u16> {
        self.edges
            .iter()
            .filter_map(|&(a, b)| {
                if a == u {
                    Some(b)
                } else if b == u {
                    Some(a)
                } else {
                    None
                }
            })
            .collect()
    }

    fn tick(
        &mut self,
        k: u64,
        alive: &dyn Fn(u16) -> bool,
        leaving: &dyn Fn(u16) -> bool,
    ) -> Vec<(u16, MembershipEvent)> {
        let mut events = Vec::new();
        let mut next = vec![None; self.views.len()];
        for i in 0..self.views.len() {
            let u = i as u16 + 1;
            if !alive(u) {
                continue;
            }
            let shares: Vec<&Share> =
                self.neighbours(u).iter().filter_map(|&j| self.last[j as usize - 1].as_ref()).collect();
            for e in self.views[i].step(k, shares.iter().copied()) {
                events.push((u, e));
            }
            // The view and its tag are kept, not recomputed per call: they must equal a fresh
            // computation after every step, in every scenario below.
            let v = &self.views[i];
            assert_eq!(v.members, v.compute_members(), "UAV {u} at tick {k}");
            assert_eq!(v.tag(), v.compute_tag(), "UAV {u} at tick {k}");
            next[i] = Some(share_of(&self.views[i], u, k, leaving(u)));
        }
        self.last = next;
        events
    }
}

#[test]
fn a_killed_uav_is_dropped_by_every_survivor_with_one_agreed_tag() {
    let mut net = Net::ring(6, 50);
    let kill_at = 1000;
    for k in 0..1200 {
        net.tick(k, &|u| !(u == 6 && k >= kill_at), &|_| false);
    }
    let tag = net.views[0].tag();
    for v in &net.views[..5] {
        assert_eq!(v.members().iter().map(|u| u.get()).collect::<Vec<_>>(), [1, 2, 3, 4, 5]);
        assert_eq!(v.tag(), tag);
    }
    // Last heard at tick 999, declared after the 50-tick timeout.
    assert_eq!(tag.fault_tick, 999 + 50);
}

#[test]
fn non_neighbours_learn_a_departure_by_flooding() {
    let mut net = Net::ring(6, 50);
    let mut learnt = Vec::new();
    for k in 0..1200 {
        for (u, e) in net.tick(k, &|u| !(u == 6 && k >= 500), &|_| false) {
            if let MembershipEvent::Lost { uav, detected_here, .. } = e {
                if uav.get() == 6 {
                    learnt.push((u, detected_here, k));
                }
            }
        }
    }
    assert_eq!(learnt.len(), 5, "{learnt:?}");
    // UAV 3 is not a neighbour of 6; it learns by flooding (or its own timeout, a few ticks later).
    let (_, _, k3) = learnt.iter().find(|(u, ..)| *u == 3).copied().expect("3 learns");
    assert!(k3 <= 500 + 50 + 6, "learnt at {k3}");
}

#[test]
fn two_failures_a_few_ticks_apart_end_in_one_view() {
    let mut net = Net::ring(6, 50);
    for k in 0..1500 {
        net.tick(k, &|u| !((u == 6 && k >= 1000) || (u == 5 && k >= 1003)), &|_| false);
    }
    let tag = net.views[0].tag();
    for i in [0, 1, 2, 3] {
        assert_eq!(net.views[i].members().iter().map(|u| u.get()).collect::<Vec<_>>(), [1, 2, 3, 4]);
        assert_eq!(net.views[i].tag(), tag);
    }
}

#[test]
fn a_partition_leaves_each_component_with_its_own_view() {
    let mut net = Net::ring(6, 50);
    for k in 0..1500 {
        net.tick(k, &|u| !((u == 6 && k >= 1000) || (u == 3 && k >= 1003)), &|_| false);
    }
    assert_eq!(net.views[0].members().iter().map(|u| u.get()).collect::<Vec<_>>(), [1, 2]);
    assert_eq!(net.views[1].members().iter().map(|u| u.get()).collect::<Vec<_>>(), [1, 2]);
    assert_eq!(net.views[3].members().iter().map(|u| u.get()).collect::<Vec<_>>(), [4, 5]);
    assert_ne!(net.views[0].tag(), net.views[3].tag());
}

#[test]
fn an_announced_departure_is_taken_at_once() {
    let mut net = Net::ring(4, 1000);
    for k in 0..40 {
        net.tick(k, &|u| !(u == 2 && k >= 20), &|u| u == 2 && k >= 10);
    }
    for i in [0, 2, 3] {
        assert_eq!(net.views[i].members().iter().map(|u| u.get()).collect::<Vec<_>>(), [1, 3, 4], "UAV {} view", i + 1);
    }
}

#[test]
fn a_rejoined_uav_is_admitted_with_a_new_incarnation() {
    let mut net = Net::ring(4, 30);
    for k in 0..300 {
        net.tick(k, &|u| !(u == 4 && k >= 100), &|_| false);
    }
    assert_eq!(net.views[0].members().iter().map(|u| u.get()).collect::<Vec<_>>(), [1, 2, 3]);
    net.views[3] = Membership::new(UavId::lit(4), 300, 4, 30, 300);
    for k in 300..500 {
        net.tick(k, &|_| true, &|_| false);
    }
    let tag = net.views[0].tag();
    for v in &net.views {
        assert_eq!(v.members().iter().map(|u| u.get()).collect::<Vec<_>>(), [1, 2, 3, 4]);
        assert_eq!(v.tag(), tag);
    }
    assert_eq!(tag.fault_tick, 330);
}

#[test]
fn a_uav_declared_dead_while_alive_notices_it() {
    let mut net = Net::ring(3, 20);
    // UAV 3 freezes (publishes nothing) from 50 to 120, then resumes.
    for k in 0..150 {
        net.tick(k, &|u| !(u == 3 && (50..120).contains(&k)), &|_| false);
    }
    assert!(net.views[2].declared_dead());
    net.views[2].reincarnate(150);
    for k in 150..250 {
        net.tick(k, &|_| true, &|_| false);
    }
    for v in &net.views {
        assert_eq!(v.members().iter().map(|u| u.get()).collect::<Vec<_>>(), [1, 2, 3]);
    }
}

#[test]
fn the_view_hash_is_fnv1a_and_stable_across_builds() {
    // FNV-1a 64 reference vectors.
    let mut h = ViewHash::new();
    assert_eq!(h.finish(), 0xcbf2_9ce4_8422_2325);
    h.bytes(b"a");
    assert_eq!(h.finish(), 0xaf63_dc4c_8601_ec8c);
    // The tag of a fresh 3-UAV view is pinned (value computed independently, in Python): a
    // change here changes the wire.
    let m = Membership::new(UavId::lit(1), 0, 3, 50, 0);
    let mut want = ViewHash::new();
    for u in 1..=3u16 {
        want.bytes(&u.to_le_bytes());
        want.bytes(&0u32.to_le_bytes());
    }
    assert_eq!(m.tag().members_hash, want.finish());
    assert_eq!(m.tag().members_hash, 0xb5da_269e_9bfc_c8ed_u64, "{:#x}", m.tag().members_hash);
}

#[test]
fn a_delta_is_merged_only_on_the_list_it_was_made_for() {
    // UAV 2 of 3 hears UAV 1, whose list says UAV 3 was alive at tick 40.
    let mut sender = Membership::new(UavId::lit(1), 0, 3, 1000, 0);
    let mut v = Membership::new(UavId::lit(2), 0, 3, 1000, 0);
    let mut s = share_of(&sender, 1, 0, false);
    sender.step(40, std::iter::empty());
    s.heard_at = 40;
    s.heard = sender.heard();
    v.step(41, [&s]);
    assert_eq!(v.holds_list_of(UavId::lit(1)), Some((0, 40)));
    let three = |m: &Membership| m.heard().iter().find(|h| h.uav.get() == 3).map(|h| h.tick);
    // A delta on that list (base 40): UAV 3's entry moved to tick 45, the rest as it was.
    let mut d = s.clone();
    (d.heard_at, d.heard_base) = (50, Some(40));
    d.heard = vec![Heard { uav: UavId::lit(3), incarnation: 0, tick: 45 }];
    v.step(51, [&d]);
    assert_eq!((three(&v), v.undecodable()), (Some(45), 0));
    // UAV 1's own entry was not in the delta: rebuilt at its unchanged age 0, tick 50.
    assert_eq!(v.heard().iter().find(|h| h.uav.get() == 1).map(|h| h.tick), Some(50));
    // A delta on a later list than the one held (base 60 > 50) is refused and counted.
    let mut late = d.clone();
    (late.heard_at, late.heard_base) = (70, Some(60));
    late.heard = vec![Heard { uav: UavId::lit(3), incarnation: 0, tick: 69 }];
    v.step(71, [&late]);
    assert_eq!((three(&v), v.undecodable()), (Some(45), 1));
    // So is one of another incarnation of the sender (a restarted process).
    let mut other = d.clone();
    (other.heard_at, other.heard_base, other.incarnation) = (80, Some(50), 77);
    other.heard = vec![Heard { uav: UavId::lit(3), incarnation: 0, tick: 79 }];
    v.step(81, [&other]);
    assert_eq!((three(&v), v.undecodable()), (Some(45), 2));
    // A whole list is always taken, and becomes the base.
    let mut whole = d.clone();
    (whole.heard_at, whole.heard_base) = (90, None);
    whole.heard = vec![
        Heard { uav: UavId::lit(1), incarnation: 0, tick: 90 },
        Heard { uav: UavId::lit(3), incarnation: 0, tick: 88 },
    ];
    v.step(91, [&whole]);
    assert_eq!((three(&v), v.undecodable(), v.holds_list_of(UavId::lit(1))), (Some(88), 2, Some((0, 90))));
}

#[test]
fn a_departed_uav_leaves_the_heartbeat_lists_and_the_deltas_fall_quiet() {
    let mut net = Net::ring(6, 50);
    for k in 0..700 {
        net.tick(k, &|u| !(u == 6 && k >= 500), &|_| false);
    }
    let mut delta = Vec::new();
    for (i, v) in net.views[..5].iter().enumerate() {
        assert!(v.heard().iter().all(|h| h.uav.get() != 6), "UAV {} still floods 6: {:?}", i + 1, v.heard());
        // The departed entry's age grows, but nothing in the list changes any more.
        v.heard_into(Some(650), &mut delta);
        assert!(delta.is_empty(), "UAV {}: {delta:?}", i + 1);
        assert!(v.growing.iter().all(|&j| j != 5), "UAV {} re-evaluates 6 every step", i + 1);
        // Its last heartbeat is kept, not lost: the departure carries it.
        assert_eq!(v.departed.get(5).copied().flatten().map(|d| d.tick), Some(499));
    }
    // A later incarnation is not covered: it is listed again, and admitted.
    net.views[5] = Membership::new(UavId::lit(6), 700, 6, 50, 700);
    for k in 700..900 {
        net.tick(k, &|_| true, &|_| false);
    }
    for (i, v) in net.views.iter().enumerate() {
        let six = v.heard().iter().find(|h| h.uav.get() == 6).copied();
        assert_eq!(six.map(|h| h.incarnation), Some(700), "UAV {}", i + 1);
        assert_eq!(v.members().len(), 6, "UAV {}", i + 1);
    }
}

#[test]
fn a_receiver_drops_from_a_rebuilt_list_what_the_shares_departures_cover() {
    // UAV 2 of 3 follows UAV 1's entry for UAV 3; then 1's delta carries 3's departure and
    // (as its sender leaves it out) no entry for 3.
    let mut sender = Membership::new(UavId::lit(1), 0, 3, 1000, 0);
    let mut v = Membership::new(UavId::lit(2), 0, 3, 1000, 0);
    sender.step(40, std::iter::empty());
    let mut s = share_of(&sender, 1, 40, false);
    s.heard = vec![
        Heard { uav: UavId::lit(1), incarnation: 0, tick: 40 },
        Heard { uav: UavId::lit(3), incarnation: 0, tick: 39 },
    ];
    v.step(41, [&s]);
    assert_eq!(v.pin[2], 0, "3's entry follows UAV 1's list");
    let mut d = s.clone();
    (d.heard_at, d.heard_base, d.tick) = (41, Some(40), 41);
    d.heard = Vec::new();
    d.departed = vec![Heard { uav: UavId::lit(3), incarnation: 0, tick: 39 }];
    v.step(42, [&d]);
    assert_eq!(v.undecodable(), 0);
    let held = v.peers[0].as_ref().expect("1's list");
    assert_eq!(held.ages[2], None, "the rebuilt list keeps no entry the departures cover");
    assert_eq!(v.pin[2], NO_PIN, "3's entry stopped following 1's list");
    // It kept the tick it had (not advanced with 1's list), and it is out of v's own list.
    assert_eq!(v.value(2).map(|h| h.tick), Some(39));
    assert!(v.heard().iter().all(|h| h.uav.get() != 3));
    assert_eq!(v.members().iter().map(|u| u.get()).collect::<Vec<_>>(), [1, 2]);
}
