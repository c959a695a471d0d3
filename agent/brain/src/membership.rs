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
//!
//! **Heartbeat lists as deltas.** On the wire an entry is read as an age (the tick of the
//! sender's step minus the entry's tick), which stays the same from tick to tick while the
//! graph and the members do: in the steady state nothing in a list changes. A share therefore
//! carries only the entries whose age or incarnation changed since a step `b` of the sender
//! (`Share::heard_base`), and each receiver rebuilds the sender's whole list on the one it
//! holds ([`Membership::step`]) before merging it. That is exact when the
//! receiver holds the sender's list of step `b` or a later one: an entry not sent is then the
//! same in the held list as now. Each share says which list of each radio neighbour its
//! sender holds (`Share::acks`), and the sender takes `b` as the oldest of those over its
//! radio neighbours and the links coming up ([`crate::brain`]); a neighbour it knows nothing
//! fresh of gets the whole list. A list only goes forward (shares of one sender arrive in
//! order), so a held list acknowledged once is still held, or a later one, when the share
//! arrives: shares lost or skipped on the way change nothing. A share whose base the
//! receiver does not hold (which that rule never sends) is not merged, but counted
//! ([`Membership::undecodable`]) and reported ([`Membership::refused`]; the brain logs each as
//! a `bad_message` event naming the sender, the base and the list held). The merge thus sees
//! the same lists as with every share carrying its whole list; only the encoding and decoding
//! of unchanged entries are gone.
//!
//! **Departed entries leave the list.** An entry whose UAV this view counts departed (of the
//! departed incarnation or an earlier one: `covered` below) decides nothing any more:
//! membership compares incarnations with the departure, the view's fault tick comes from the
//! departure's tick, and silence is not looked for again. Its age, though, grows every step,
//! so it would be in every delta and re-evaluated by every receiver at every step for the rest
//! of the mission (16 entries at ring128 after its kills). It is therefore left out of the
//! list a UAV floods, whole or as a delta. A delta cannot name a removal, so a receiver drops
//! from the list it rebuilds every entry the share's own `departed` list covers: exactly what
//! the sender left out, since a share carries its sender's departures whole and a departure
//! is never withdrawn (a later incarnation's entry is not covered and travels as any other).
//! A receiver always learns the departures with the list that leaves their entries out, so
//! no view keeps a departed UAV by an entry it was not sent.
//!
//! **The merge touches only what changed.** An entry of the view that came from a neighbour
//! whose shares keep arriving every step, with that entry's age unchanged, is that
//! neighbour's entry: it advances with it and is neither overtaken (every such neighbour's
//! entries advance alike) nor silent (its age is constant). So a step re-evaluates only the
//! entries the deltas name and those that follow no neighbour (their age grows: a UAV whose
//! freshest source stopped; not the departed, whose age no longer matters), and everything
//! only when a neighbour's shares stop, skip or come whole. In the steady state a step costs
//! O(degree), not O(N x degree). The result is, entry for entry, what merging every share's
//! whole list by the max rule and scanning every entry for silence gives:
//! `brain::tests::fly_both_ways` runs both side by side, and every mission gives the same run
//! directory as with whole lists.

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
    /// Every UAV's latest heartbeat known here, for the entries that follow no neighbour (see
    /// `pin`); an entry that follows one has its tick there.
    own: Vec<Option<Heard>>,
    /// For each entry, the neighbour (index into `peers`) whose list it follows, or
    /// [`NO_PIN`]: the entry is that neighbour's entry, the latest tick any share brought,
    /// and advances with that neighbour's shares as long as they come every step with the
    /// entry unchanged. Anything else about that neighbour (a missing or irregular share, a
    /// change of the entry) re-evaluates the entry.
    pin: Vec<u32>,
    /// The entries that follow no neighbour and are known: their age grows each step until a
    /// share brings a later tick, so every step re-evaluates them.
    growing: Vec<u32>,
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
    /// The tick of the last step (the start tick before the first): the list's ages are
    /// relative to it.
    at: u64,
    /// The list in age form as of the last step: (incarnation, `at` minus the entry's tick).
    ages: Vec<Option<(u32, u64)>>,
    /// The step at which each entry of `ages` last changed.
    changed_at: Vec<u64>,
    /// The latest of `changed_at`: a delta on a base at or after it is empty, found without
    /// looking at the N entries (the steady state of a static graph).
    last_change: u64,
    /// The heartbeat list of each UAV heard from, rebuilt from its shares.
    peers: Vec<Option<Peer>>,
    /// The neighbours whose share was merged at the last step, in the order they came.
    delivering: Vec<u32>,
    /// Shares whose heartbeat list could not be rebuilt (a base not held), not merged.
    undecodable: u64,
    /// The shares refused at the last step, for the caller to report.
    refused: Vec<Refused>,
    /// Scratch of a step: the neighbours merged now, the entries to re-evaluate and their
    /// marks (`stamp` of the step that queued them).
    now: Vec<u32>,
    todo: Vec<u32>,
    mark: Vec<u64>,
    stamp: u64,
}

/// A share whose heartbeat list was a delta on a list this UAV does not hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Refused {
    /// Its sender.
    pub from: UavId,
    /// The sender's incarnation and the step its delta was made on.
    pub incarnation: u32,
    /// The base step.
    pub base: u64,
    /// The list of the sender held here: its incarnation and step, if any.
    pub held: Option<(u32, u64)>,
}

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "a heartbeat delta on UAV {}'s list of step {} (incarnation {}), ",
            self.from, self.base, self.incarnation
        )?;
        match self.held {
            Some((inc, at)) => write!(f, "but the list held is of step {at} (incarnation {inc})"),
            None => write!(f, "but no list of it is held"),
        }?;
        write!(f, "; its heartbeats were not merged")
    }
}

/// No neighbour: the entry holds its own tick.
const NO_PIN: u32 = u32::MAX;

/// A neighbour's heartbeat list as rebuilt from its shares.
#[derive(Clone, Debug)]
struct Peer {
    /// The incarnation whose list this is.
    incarnation: u32,
    /// The sender's step the list is of (its share's `heard_at`).
    at: u64,
    /// Its entries by UAV index, in age form.
    ages: Vec<Option<(u32, u64)>>,
    /// The step of this UAV at which its last share was merged.
    merged_at: u64,
    /// [`covering`] of the departures its list was last cleared by.
    covered_by: (usize, u64),
}

/// What decides which entries a list of departures covers: how many there are and the sum of
/// their incarnations. A sender's departures only grow (a new UAV, or a later tick or
/// incarnation of one), so the set they cover grows exactly when this changes.
fn covering(departed: &[Heard]) -> (usize, u64) {
    (departed.len(), departed.iter().map(|d| d.incarnation as u64).sum())
}

impl Peer {
    /// Its entry for UAV index `j`, as a heartbeat.
    #[inline]
    fn entry(&self, j: usize) -> Option<Heard> {
        self.ages[j].map(|(incarnation, age)| Heard {
            uav: UavId::from_index(j),
            incarnation,
            tick: self.at.wrapping_sub(age),
        })
    }
}

fn later(a: &Heard, b: &Heard) -> bool {
    (b.incarnation, b.tick) > (a.incarnation, a.tick)
}

impl Membership {
    /// A view of `n` UAVs, all alive at `start_tick`, for UAV `me` of incarnation `incarnation`.
    /// A rejoining UAV (incarnation > 0) starts knowing only itself and learns the rest by
    /// flooding.
    pub fn new(me: UavId, incarnation: u32, n: usize, timeout_ticks: u64, start_tick: u64) -> Self {
        let own: Vec<Option<Heard>> = UavId::all(n)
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
        let growing = (0..n).filter(|&j| j != me.index() && own[j].is_some()).map(|j| j as u32).collect();
        let mut m = Self {
            me,
            incarnation,
            timeout: timeout_ticks,
            own,
            pin: vec![NO_PIN; n],
            growing,
            departed: vec![None; n],
            departed_list: Vec::new(),
            members: Vec::new(),
            epoch: 0,
            tag: ViewTag { members_hash: 0, fault_tick: 0 },
            dirty: false,
            at: start_tick,
            ages: vec![None; n],
            changed_at: vec![start_tick; n],
            last_change: start_tick,
            peers: vec![None; n],
            delivering: Vec::new(),
            undecodable: 0,
            refused: Vec::new(),
            now: Vec::new(),
            todo: Vec::new(),
            mark: vec![0; n],
            stamp: 0,
        };
        m.members = m.compute_members();
        m.tag = m.compute_tag();
        for j in 0..n {
            m.note(j, start_tick);
        }
        m
    }

    /// The latest heartbeat of UAV index `j` known here.
    #[inline]
    fn value(&self, j: usize) -> Option<Heard> {
        match self.pin[j] {
            NO_PIN => self.own[j],
            k => self.peers[k as usize].as_ref().expect("a pinned entry's neighbour").entry(j),
        }
    }

    /// Whether this view counts heartbeat `h` of UAV index `j` departed: an entry of that
    /// incarnation or an earlier one says nothing any more (membership and the view's tag go
    /// by the departure), so it is out of the heartbeat list this UAV floods.
    #[inline]
    fn covered(&self, j: usize, h: &Heard) -> bool {
        self.departed[j].is_some_and(|d| d.incarnation >= h.incarnation)
    }

    /// Entry `j` of the heartbeat list this UAV floods: its latest heartbeat unless departed.
    #[inline]
    fn listed(&self, j: usize) -> Option<Heard> {
        self.value(j).filter(|h| !self.covered(j, h))
    }

    /// Brings entry `j` of `ages` and `changed_at` up to date as of step `tick`.
    #[inline]
    fn note(&mut self, j: usize, tick: u64) {
        let now = self.listed(j).map(|h| (h.incarnation, tick.wrapping_sub(h.tick)));
        if now != self.ages[j] {
            self.ages[j] = now;
            self.changed_at[j] = tick;
            self.last_change = self.last_change.max(tick);
        }
    }

    /// Entry `j` stops following its neighbour: it keeps the tick it has now.
    #[inline]
    fn unpin(&mut self, j: usize) {
        if self.pin[j] != NO_PIN {
            self.own[j] = self.value(j);
            self.pin[j] = NO_PIN;
        }
    }

    /// Every entry that follows neighbour index `k` stops following it.
    fn unpin_all_of(&mut self, k: u32) {
        for j in 0..self.pin.len() {
            if self.pin[j] == k {
                self.unpin(j);
            }
        }
    }

    /// The tick of the step the heartbeat list is of (the start tick before the first step).
    pub fn heard_at(&self) -> u64 {
        self.at
    }

    /// The list of UAV `j` this UAV holds, rebuilt from its shares: `j`'s incarnation and the
    /// step (`heard_at`) the list is of.
    pub fn holds_list_of(&self, j: UavId) -> Option<(u32, u64)> {
        self.peers.get(j.index()).and_then(|p| p.as_ref()).map(|p| (p.incarnation, p.at))
    }

    /// Shares whose heartbeat list was a delta on a list this UAV did not hold, so it was not
    /// merged (none while the senders follow the acknowledgements).
    pub fn undecodable(&self) -> u64 {
        self.undecodable
    }

    /// The shares of the last step refused that way.
    pub fn refused(&self) -> &[Refused] {
        &self.refused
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
        let mut v = Vec::with_capacity(self.own.len());
        self.heard_into(None, &mut v);
        v
    }

    /// [`Self::heard`] into `v` (cleared first; no allocation once it has the room): the whole
    /// list with `since` None, else only the entries that changed after step `since` (the
    /// form of `Share::heard` with `heard_base = since`).
    pub fn heard_into(&self, since: Option<u64>, v: &mut Vec<Heard>) {
        v.clear();
        match since {
            None => v.extend((0..self.own.len()).filter_map(|j| self.listed(j))),
            Some(b) if self.last_change <= b => {}
            Some(b) => v.extend((0..self.own.len()).filter(|&j| self.changed_at[j] > b).filter_map(|j| self.listed(j))),
        }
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
        self.own[self.me.index()] = Some(Heard { uav: self.me, incarnation: self.incarnation, tick });
        self.members = self.compute_members();
        self.tag = self.compute_tag();
        self.note(self.me.index(), tick);
    }

    /// The tag naming the current view and its agreed fault tick.
    pub fn tag(&self) -> ViewTag {
        self.tag
    }

    fn compute_tag(&self) -> ViewTag {
        let mut h = ViewHash::new();
        let mut fault_tick = 0;
        for &u in &self.members {
            let inc = self.value(u.index()).map(|x| x.incarnation).unwrap_or(0);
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
        (0..self.own.len())
            .filter(|&i| match (self.value(i), self.departed[i]) {
                (Some(h), Some(d)) => h.incarnation > d.incarnation,
                (Some(_), None) => true,
                (None, _) => false,
            })
            .map(UavId::from_index)
            .collect()
    }

    /// Rebuilds the heartbeat list of share `s`'s sender; returns the sender's index and
    /// whether its entries advanced as before (`regular`: its last share was merged at the
    /// last step, `prev`, and this one is a delta `dt` ticks of its steps later). None when
    /// `s` is a delta on a list not held here (then nothing changes but the count). Entries
    /// about to change that follow the sender stop following it first, keeping the tick they
    /// had: those the share names, or all of them when it is not regular. The entries the
    /// share names go to `todo`.
    fn rebuild(&mut self, s: &Share, prev: u64, dt: u64) -> Option<(u32, bool)> {
        let n = self.own.len();
        let k = s.from.index();
        if k >= n {
            return None;
        }
        let ok = match (s.heard_base, self.peers[k].as_ref()) {
            (None, _) => true,
            (Some(b), Some(p)) => p.incarnation == s.incarnation && b <= p.at && p.at <= s.heard_at,
            (Some(_), None) => false,
        };
        if !ok {
            self.undecodable += 1;
            let held = self.peers[k].as_ref().map(|p| (p.incarnation, p.at));
            let base = s.heard_base.unwrap_or(0);
            self.refused.push(Refused { from: s.from, incarnation: s.incarnation, base, held });
            return None;
        }
        let regular = s.heard_base.is_some()
            && self.peers[k].as_ref().is_some_and(|p| p.merged_at == prev && s.heard_at.wrapping_sub(p.at) == dt)
            && self.delivering.contains(&(k as u32));
        if !regular {
            self.unpin_all_of(k as u32);
        }
        // The entries the share names: unpinned from the sender while it still has their old
        // ticks, and queued for re-evaluation.
        for h in &s.heard {
            let j = h.uav.index();
            if j < n {
                if self.pin[j] == k as u32 {
                    self.unpin(j);
                }
                self.queue(j);
            }
        }
        // The sender's list leaves out the entries its departures cover (`covered`), which
        // a delta cannot name: so does the list rebuilt here. Entries following the sender
        // there stop following it first. Only when the departures cover more than the last
        // time (a whole list holds nothing they cover).
        let covers = covering(&s.departed);
        let cover = s.heard_base.is_some() && self.peers[k].as_ref().is_some_and(|p| p.covered_by != covers);
        if cover {
            for d in &s.departed {
                let j = d.uav.index();
                if j < n && self.pin[j] == k as u32 && self.value(j).is_some_and(|h| h.incarnation <= d.incarnation) {
                    self.unpin(j);
                    self.queue(j);
                }
            }
        }
        let p = self.peers[k].get_or_insert_with(|| Peer {
            incarnation: 0,
            at: 0,
            ages: vec![None; n],
            merged_at: 0,
            covered_by: (0, 0),
        });
        if s.heard_base.is_none() {
            p.ages.fill(None);
        }
        p.incarnation = s.incarnation;
        p.at = s.heard_at;
        for h in &s.heard {
            if let Some(e) = p.ages.get_mut(h.uav.index()) {
                *e = Some((h.incarnation, s.heard_at.wrapping_sub(h.tick)));
            }
        }
        if cover {
            for d in &s.departed {
                if let Some(e) = p.ages.get_mut(d.uav.index()) {
                    if e.is_some_and(|(incarnation, _)| incarnation <= d.incarnation) {
                        *e = None;
                    }
                }
            }
        }
        p.covered_by = covers;
        Some((k as u32, regular))
    }

    /// Merges a flooded departure; true when it changed this view's.
    fn merge_departed(&mut self, d: &Heard) -> bool {
        let Some(slot) = self.departed.get_mut(d.uav.index()) else {
            return false;
        };
        match slot {
            Some(cur) if !later(cur, d) => false,
            _ => {
                *slot = Some(*d);
                self.dirty = true;
                true
            }
        }
    }

    /// Queues entry `j` for re-evaluation at this step (once).
    #[inline]
    fn queue(&mut self, j: usize) {
        if self.mark[j] != self.stamp {
            self.mark[j] = self.stamp;
            self.todo.push(j as u32);
        }
    }

    /// Advances the view to `tick` with the shares heard this tick; returns what changed.
    ///
    /// The result is that of merging every share's whole list into the view by the max rule,
    /// share after share, then scanning every entry for silence. It is reached by touching
    /// only what can have changed. An entry that follows a neighbour (`pin`) whose shares keep
    /// coming every step, with that entry unchanged in them, advances with it: it can neither
    /// be overtaken (the entries of every such neighbour advance alike) nor fall silent (its
    /// age stays the same). A step re-evaluates, against every share of the step, the
    /// entries a share names and the entries that follow no neighbour (`growing`), and all of
    /// them when a neighbour's shares stopped, came irregularly or came whole.
    pub fn step<'a>(&mut self, tick: u64, shares: impl IntoIterator<Item = &'a Share>) -> Vec<MembershipEvent> {
        let me = self.me.index();
        let n = self.own.len();
        let (prev, dt) = (self.at, tick.wrapping_sub(self.at));
        self.own[me] = Some(Heard { uav: self.me, incarnation: self.incarnation, tick });
        self.stamp += 1;
        self.todo.clear();
        self.now.clear();
        self.refused.clear();
        let mut all = false;
        let mut announced = Vec::new();
        for s in shares {
            let twice = s.from.index() < n && self.now.contains(&(s.from.index() as u32));
            if twice {
                // Two shares of one sender in a step (no inbox delivers that): the first one's
                // entries are merged before the second replaces them.
                self.merge_now(me);
            }
            if let Some((k, regular)) = self.rebuild(s, prev, dt) {
                all |= !regular || twice;
                if !twice {
                    self.now.push(k);
                }
            }
            for d in &s.departed {
                if self.merge_departed(d) {
                    // Its entry leaves the list this UAV floods (`covered`): noted this step.
                    self.queue(d.uav.index());
                }
            }
            if s.leaving {
                // Declared once, at the first announcement: the leaver goes on announcing for a
                // while, and re-merging its ever newer heartbeat would creep the view's fault
                // tick t_f forward without any member change (and without a log line).
                let f = s.from.index();
                let known = self.departed.get(f).copied().flatten();
                if let Some(h) = self.merged_so_far(f) {
                    if known.is_none_or(|d| d.incarnation < h.incarnation) {
                        announced.push(h);
                    }
                }
            }
        }
        // Neighbours merged at the last step and not at this one: their entries stop.
        for i in 0..self.delivering.len() {
            let k = self.delivering[i];
            if !self.now.contains(&k) {
                all = true;
                self.unpin_all_of(k);
            }
        }
        std::mem::swap(&mut self.delivering, &mut self.now);
        for &k in &self.delivering {
            if let Some(p) = self.peers[k as usize].as_mut() {
                p.merged_at = tick;
            }
        }
        if all {
            self.todo.clear();
            self.todo.extend((0..n as u32).filter(|&j| j as usize != me));
        } else {
            for i in 0..self.growing.len() {
                let j = self.growing[i] as usize;
                if self.mark[j] != self.stamp {
                    self.mark[j] = self.stamp;
                    self.todo.push(j as u32);
                }
            }
        }
        // Re-evaluate: the later of what the entry had and every share's entry.
        self.growing.clear();
        let todo = std::mem::take(&mut self.todo);
        for &j in &todo {
            let j = j as usize;
            if j == me {
                continue;
            }
            let before = self.value(j);
            let (mut best, mut pin) = (before, self.pin[j]);
            for &k in &self.delivering {
                let Some(c) = self.peers[k as usize].as_ref().and_then(|p| p.entry(j)) else { continue };
                match best {
                    Some(b) if later(&b, &c) => (best, pin) = (Some(c), k),
                    Some(b) if b == c && pin == NO_PIN => pin = k,
                    Some(_) => {}
                    None => (best, pin) = (Some(c), k),
                }
            }
            if pin == NO_PIN {
                self.own[j] = best;
                // A departed entry grows old, but nothing goes by its age any more.
                if best.is_some_and(|h| !self.covered(j, &h)) {
                    self.growing.push(j as u32);
                }
            }
            self.pin[j] = pin;
            if best.is_some_and(|h| before.is_none_or(|b| b.incarnation != h.incarnation)) {
                self.dirty = true;
            }
        }
        let mut detected = Vec::new();
        for h in &announced {
            self.merge_departed(h);
        }
        // Silence: only a re-evaluated entry's age or incarnation can have changed.
        for &j in &todo {
            let j = j as usize;
            if let Some(h) = self.value(j).filter(|_| j != me) {
                let already = self.departed[j].is_some_and(|d| d.incarnation >= h.incarnation);
                if !already && tick.saturating_sub(h.tick) > self.timeout {
                    self.departed[j] = Some(h);
                    self.dirty = true;
                    detected.push(h.uav);
                }
            }
        }
        self.at = tick;
        for &j in &todo {
            self.note(j as usize, tick);
        }
        for h in &announced {
            if h.uav.index() < n {
                self.note(h.uav.index(), tick);
            }
        }
        self.note(me, tick);
        self.todo = todo;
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
                    let incarnation = self.value(u.index()).map(|h| h.incarnation).unwrap_or(0);
                    events.push(MembershipEvent::Joined { uav: u, incarnation });
                }
            }
            self.members = new_members;
            self.epoch += 1;
        }
        self.tag = self.compute_tag();
        events
    }

    /// Entry `f` as merged with the shares of this step so far.
    fn merged_so_far(&self, f: usize) -> Option<Heard> {
        if f >= self.own.len() {
            return None;
        }
        let mut h = self.value(f);
        for &k in &self.now {
            if let Some(c) = self.peers[k as usize].as_ref().and_then(|p| p.entry(f)) {
                if h.is_none_or(|h| later(&h, &c)) {
                    h = Some(c);
                }
            }
        }
        h
    }

    /// Merges the lists of this step's senders so far into the entries themselves (no entry
    /// follows a neighbour afterwards).
    fn merge_now(&mut self, me: usize) {
        for j in 0..self.own.len() {
            self.unpin(j);
            if j != me {
                let h = self.merged_so_far(j);
                if h.is_some_and(|h| self.own[j].is_none_or(|b| b.incarnation != h.incarnation)) {
                    self.dirty = true;
                }
                self.own[j] = h;
            }
        }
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
