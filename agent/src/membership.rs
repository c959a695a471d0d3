//! Who is still in the mission, as one UAV sees it: a flooded-heartbeat failure detector.
//!
//! Every UAV keeps, for every UAV, the latest tick it is known to have been alive (`heard`),
//! learnt directly (its own clock, a neighbour's share) or by flooding (neighbours relay their
//! whole `heard` list, merged by taking the later entry). A UAV not heard of for longer than the
//! silence timeout is declared departed; the departure (with the last tick it was heard) floods
//! the same way, so non-neighbours learn it too, and a UAV that announces it is leaving is
//! declared at once. Because every survivor merges the same facts with the same max rule, all
//! views converge to the same member set, also when several UAVs fail a few ticks apart.
//!
//! The agreed fault tick t_f of a view is derived from flooded facts only: for a departure the
//! last tick it was heard plus the timeout, for a (re)join its incarnation (the tick its process
//! started) plus the timeout; t_f is the largest such tick over the view. No clock reading of any
//! one UAV enters it, so every survivor computes the same t_f.
//!
//! Incarnations make rejoin safe: a restarted process gets a larger incarnation than the one
//! that was declared departed, so an old departure never hides a new arrival.

use uav_contract::ids::UavId;
use uav_contract::wire::agent_to_agent::{Heard, Share, ViewTag};

/// A change of this UAV's view.
#[derive(Clone, Debug, PartialEq)]
pub enum MembershipEvent {
    /// A UAV was declared departed (silent, or announced leaving).
    Lost {
        /// Which.
        uav: UavId,
        /// Last tick it was heard.
        last_heard: u64,
        /// True when this UAV itself detected the silence (not learnt by flooding).
        detected_here: bool,
    },
    /// A UAV (re)joined.
    Joined {
        /// Which.
        uav: UavId,
        /// Its incarnation.
        incarnation: u32,
    },
}

/// One UAV's membership view.
#[derive(Clone, Debug)]
pub struct Membership {
    me: UavId,
    incarnation: u32,
    timeout: u64,
    heard: Vec<Option<Heard>>,
    departed: Vec<Option<Heard>>,
    /// `departed`'s entries, kept with it (they change only when the view is dirty): flooded
    /// every tick, they are cloned, not gathered from all n slots each time.
    departed_list: Vec<Heard>,
    members: Vec<UavId>,
    epoch: u32,
    /// The current view's tag, kept with `members` (both change only with an incarnation, a
    /// departure or a new entry, not with a heartbeat's tick).
    tag: ViewTag,
    /// Since the last refresh, something that `members` or `tag` depend on changed.
    dirty: bool,
}

fn later(a: &Heard, b: &Heard) -> bool {
    (b.incarnation, b.tick) > (a.incarnation, a.tick)
}

impl Membership {
    /// A view of `n` UAVs, all alive at `start_tick`, for UAV `me` of incarnation `incarnation`.
    /// A rejoining UAV (incarnation > 0) starts knowing only itself and learns the rest by
    /// flooding.
    pub fn new(me: UavId, incarnation: u32, n: usize, timeout_ticks: u64, start_tick: u64) -> Self {
        let heard = UavId::all(n)
            .map(|u| {
                if u == me {
                    Some(Heard { uav: u, incarnation, tick: start_tick })
                } else if incarnation == 0 {
                    Some(Heard { uav: u, incarnation: 0, tick: start_tick })
                } else {
                    None
                }
            })
            .collect();
        let mut m = Self {
            me,
            incarnation,
            timeout: timeout_ticks,
            heard,
            departed: vec![None; n],
            departed_list: Vec::new(),
            members: Vec::new(),
            epoch: 0,
            tag: ViewTag { members_hash: 0, fault_tick: 0 },
            dirty: false,
        };
        m.members = m.compute_members();
        m.tag = m.compute_tag();
        m
    }

    /// Members, ascending ids.
    pub fn members(&self) -> &[UavId] {
        &self.members
    }

    /// Number of view changes seen.
    pub fn epoch(&self) -> u32 {
        self.epoch
    }

    /// Whether `uav` is in the view.
    pub fn contains(&self, uav: UavId) -> bool {
        self.members.binary_search(&uav).is_ok()
    }

    /// This UAV's incarnation.
    pub fn incarnation(&self) -> u32 {
        self.incarnation
    }

    /// The heartbeat list to flood (one allocation of the exact length).
    pub fn heard(&self) -> Vec<Heard> {
        flatten(&self.heard)
    }

    /// [`Self::heard`] into `v` (cleared first; no allocation once it has the room).
    pub fn heard_into(&self, v: &mut Vec<Heard>) {
        v.clear();
        v.extend(self.heard.iter().flatten().copied());
    }

    /// [`Self::departed`] into `v` (cleared first; no allocation once it has the room).
    pub fn departed_into(&self, v: &mut Vec<Heard>) {
        v.clear();
        v.extend_from_slice(&self.departed_list);
    }

    /// The departures to flood (none allocated when there are none).
    pub fn departed(&self) -> Vec<Heard> {
        self.departed_list.clone()
    }

    /// Whether some UAV flooded that this incarnation of us departed (we were cut off or frozen).
    pub fn declared_dead(&self) -> bool {
        self.departed.get(self.me.index()).copied().flatten().is_some_and(|d| d.incarnation >= self.incarnation)
    }

    /// Starts a new incarnation at `tick` (after being declared dead while alive).
    pub fn reincarnate(&mut self, tick: u64) {
        self.incarnation = tick.min(u32::MAX as u64) as u32;
        self.heard[self.me.index()] = Some(Heard { uav: self.me, incarnation: self.incarnation, tick });
        self.members = self.compute_members();
        self.tag = self.compute_tag();
    }

    /// The tag naming the current view and its agreed fault tick.
    pub fn tag(&self) -> ViewTag {
        self.tag
    }

    fn compute_tag(&self) -> ViewTag {
        let mut h = ViewHash::new();
        let mut fault_tick = 0;
        for &u in &self.members {
            let inc = self.heard[u.index()].map(|x| x.incarnation).unwrap_or(0);
            h.member(u, inc);
            if inc > 0 {
                fault_tick = fault_tick.max(inc as u64 + self.timeout);
            }
        }
        for d in self.departed.iter().flatten() {
            if !self.contains(d.uav) {
                fault_tick = fault_tick.max(d.tick + self.timeout);
            }
        }
        ViewTag { members_hash: h.finish(), fault_tick }
    }

    fn compute_members(&self) -> Vec<UavId> {
        (0..self.heard.len())
            .filter(|&i| match (self.heard[i], self.departed[i]) {
                (Some(h), Some(d)) => h.incarnation > d.incarnation,
                (Some(_), None) => true,
                (None, _) => false,
            })
            .map(UavId::from_index)
            .collect()
    }

    fn merge_heard(&mut self, h: &Heard) {
        let Some(slot) = self.heard.get_mut(h.uav.index()) else {
            return;
        };
        match slot {
            Some(cur) if !later(cur, h) => {}
            Some(cur) if cur.incarnation == h.incarnation => cur.tick = h.tick,
            _ => {
                *slot = Some(*h);
                self.dirty = true;
            }
        }
    }

    fn merge_departed(&mut self, d: &Heard) {
        let Some(slot) = self.departed.get_mut(d.uav.index()) else {
            return;
        };
        match slot {
            Some(cur) if !later(cur, d) => {}
            _ => {
                *slot = Some(*d);
                self.dirty = true;
            }
        }
    }

    /// Advances the view to `tick` with the shares heard this tick; returns what changed.
    pub fn step<'a>(&mut self, tick: u64, shares: impl IntoIterator<Item = &'a Share>) -> Vec<MembershipEvent> {
        let me = self.me.index();
        self.heard[me] = Some(Heard { uav: self.me, incarnation: self.incarnation, tick });
        let mut announced = Vec::new();
        for s in shares {
            for h in &s.heard {
                if h.uav != self.me {
                    self.merge_heard(h);
                }
            }
            for d in &s.departed {
                self.merge_departed(d);
            }
            if s.leaving {
                // Declared once, at the first announcement: the leaver goes on announcing for a
                // while, and re-merging its ever newer heartbeat would creep the view's fault
                // tick t_f forward without any member change (and without a log line).
                let known = self.departed.get(s.from.index()).copied().flatten();
                if let Some(h) = self.heard.get(s.from.index()).copied().flatten() {
                    if known.is_none_or(|d| d.incarnation < h.incarnation) {
                        announced.push(h);
                    }
                }
            }
        }
        let mut detected = Vec::new();
        for h in announced {
            self.merge_departed(&h);
        }
        for i in 0..self.heard.len() {
            if i == me {
                continue;
            }
            if let Some(h) = self.heard[i] {
                let already = self.departed[i].is_some_and(|d| d.incarnation >= h.incarnation);
                if !already && tick.saturating_sub(h.tick) > self.timeout {
                    self.departed[i] = Some(h);
                    self.dirty = true;
                    detected.push(h.uav);
                }
            }
        }
        let mut events = Vec::new();
        if !std::mem::take(&mut self.dirty) {
            return events;
        }
        self.departed_list = flatten(&self.departed);
        let new_members = self.compute_members();
        if new_members != self.members {
            for &u in &self.members {
                if new_members.binary_search(&u).is_err() {
                    let last_heard = self.departed[u.index()].map(|d| d.tick).unwrap_or(0);
                    events.push(MembershipEvent::Lost { uav: u, last_heard, detected_here: detected.contains(&u) });
                }
            }
            for &u in &new_members {
                if self.members.binary_search(&u).is_err() {
                    let incarnation = self.heard[u.index()].map(|h| h.incarnation).unwrap_or(0);
                    events.push(MembershipEvent::Joined { uav: u, incarnation });
                }
            }
            self.members = new_members;
            self.epoch += 1;
        }
        self.tag = self.compute_tag();
        events
    }
}

/// The hash naming a member set on the wire: 64-bit FNV-1a over each member's id (u16) and
/// incarnation (u32), little-endian, in ascending id order. It is specified here, not left to
/// `std`'s `DefaultHasher` (whose output may change between Rust releases), so UAVs built by
/// different compilers agree on a view's name.
struct ViewHash(u64);

impl ViewHash {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;

    fn new() -> Self {
        Self(Self::OFFSET)
    }

    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= x as u64;
            self.0 = self.0.wrapping_mul(Self::PRIME);
        }
    }

    fn member(&mut self, uav: UavId, incarnation: u32) {
        self.bytes(&uav.get().to_le_bytes());
        self.bytes(&incarnation.to_le_bytes());
    }

    fn finish(&self) -> u64 {
        self.0
    }
}

/// The entries that are there, in a vector allocated once at its exact length (`collect` of a
/// flattening iterator knows no length and grows it step by step).
fn flatten(entries: &[Option<Heard>]) -> Vec<Heard> {
    let mut v = Vec::with_capacity(entries.iter().flatten().count());
    v.extend(entries.iter().flatten().copied());
    v
}

#[cfg(test)]
mod tests;
