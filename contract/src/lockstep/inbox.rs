//! Which neighbours' shares a brain hears at a tick: the delivery half of the lockstep, used by
//! the agent process (fed from its subscribers) and by the in-process simulation (fed
//! directly), so that both hear exactly the same shares.
//!
//! The rule, for a UAV at control tick k with radio latency d periods:
//! - it holds one channel per UAV in its sample's `neighbours` and `links_soon` (links that
//!   come up within two ticks); a channel of a UAV that left both lists is closed and its
//!   queued shares are dropped;
//! - of each channel it takes the newest share sent at tick k - d or earlier (d = 0: the
//!   share of this very tick, published in the tick's first hop) and delivers it only if the
//!   sender is a `neighbour` now; a share of a link still coming up waits in the queue;
//! - it never delivers a share older than the brain's first tick, nor older than the tick the
//!   channel was opened. Whether such a share reached a process depends on which process ran
//!   first (a rejoining UAV's channels open just before its first tick; a share sent before a
//!   subscriber existed may or may not have been kept), so it is dropped everywhere.

use super::share_buffer;
use crate::ids::{ByUav, UavId};
use crate::wire::agent_to_agent::Share;
use crate::wire::plant_to_agent::Sample;
use std::collections::VecDeque;
use std::sync::Arc;

/// One radio channel to a neighbour.
#[derive(Debug, Default)]
struct Channel {
    /// Control tick at which it was opened.
    opened: u64,
    /// Shares received and not yet delivered or dropped, oldest first.
    queue: VecDeque<Arc<Share>>,
}

/// The shares a UAV has received from its radio neighbours, and the rule that delivers them.
#[derive(Debug)]
pub struct Inbox {
    own: UavId,
    /// Latency in periods; None: deliver the newest share whatever its tick (wall clock).
    delay: Option<u64>,
    capacity: usize,
    first: Option<u64>,
    /// The open channels, by neighbour.
    channels: ByUav<Channel>,
    /// The radio lists (neighbours, links coming up) last followed: the same lists again open
    /// and close nothing, so [`Inbox::follow`] returns at once.
    followed: (Vec<UavId>, Vec<UavId>),
}

impl Inbox {
    /// An inbox for UAV `own` with a radio latency of `delay` control periods.
    pub fn new(own: UavId, delay: u64) -> Self {
        Self {
            own,
            delay: Some(delay),
            capacity: share_buffer(delay),
            first: None,
            channels: ByUav::default(),
            followed: Default::default(),
        }
    }

    /// An inbox for the wall-clock mode: each tick hears the newest share of each neighbour,
    /// whenever it was sent (what a UAV on its own clock has).
    pub fn newest(own: UavId) -> Self {
        Self {
            own,
            delay: None,
            capacity: share_buffer(1),
            first: None,
            channels: ByUav::default(),
            followed: Default::default(),
        }
    }

    /// Follows the radio of `sample`: closes the channels of UAVs in neither `neighbours` nor
    /// `links_soon`, opens the missing ones. Returns the UAVs whose channel was opened now.
    pub fn follow(&mut self, sample: &Sample) -> Vec<UavId> {
        if sample.neighbours == self.followed.0 && sample.links_soon == self.followed.1 {
            return Vec::new();
        }
        self.followed.0.clone_from(&sample.neighbours);
        self.followed.1.clone_from(&sample.links_soon);
        let wanted = |j: &UavId| sample.neighbours.contains(j) || sample.links_soon.contains(j);
        self.channels.retain(|j, _| wanted(&j));
        let mut opened = Vec::new();
        for &j in sample.neighbours.iter().chain(&sample.links_soon) {
            if j == self.own || self.channels.contains(j) {
                continue;
            }
            self.channels.insert(j, Channel { opened: sample.tick, queue: VecDeque::new() });
            opened.push(j);
        }
        opened
    }

    /// Whether a channel to `j` is open.
    pub fn holds(&self, j: UavId) -> bool {
        self.channels.contains(j)
    }

    /// The UAVs whose channels are open, ascending.
    pub fn channels(&self) -> impl Iterator<Item = UavId> + '_ {
        self.channels.keys()
    }

    /// A share received on `j`'s channel (shared, not copied: in one process every receiver
    /// holds the same allocation) (the caller has checked it claims to be from `j`).
    /// Ignored when no channel to `j` is open. A queue holds at most what an iceoryx2
    /// subscriber keeps unread ([`share_buffer`]), the oldest dropped beyond: a UAV
    /// read every tick never gets there; a stopped one finds the same shares on waking in a
    /// process and in the simulation.
    pub fn receive(&mut self, j: UavId, share: Arc<Share>) {
        if let Some(c) = self.channels.get_mut(j) {
            if c.queue.len() == self.capacity {
                c.queue.pop_front();
            }
            c.queue.push_back(share);
        }
    }

    /// The shares this UAV hears at `sample`'s tick, in ascending sender order, into `out`
    /// (cleared). The first call fixes the brain's first tick.
    pub fn deliver(&mut self, sample: &Sample, out: &mut Vec<Arc<Share>>) {
        out.clear();
        let k = sample.tick;
        let first = *self.first.get_or_insert(k);
        for (j, c) in self.channels.iter_mut() {
            let mut best = None;
            while c.queue.front().is_some_and(|s| self.delay.is_none_or(|d| s.tick + d <= k)) {
                best = c.queue.pop_front();
            }
            let Some(best) = best.filter(|sh| sh.tick >= first && sh.tick >= c.opened) else {
                continue;
            };
            if sample.neighbours.contains(&j) {
                out.push(best);
            } else {
                c.queue.push_front(best);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::plant_to_agent::Hop;

    fn id(i: u16) -> UavId {
        UavId::new(i.into()).expect("id")
    }

    fn sample(tick: u64, neighbours: &[u16], soon: &[u16]) -> Sample {
        Sample {
            tick,
            t: tick as f64,
            state: [0.0; 4],
            target: None,
            neighbours: neighbours.iter().map(|&i| id(i)).collect(),
            links_soon: soon.iter().map(|&i| id(i)).collect(),
            preflight: false,
            hop: Hop::Command,
            commanded: true,
            tracks: Vec::new(),
            end: false,
        }
    }

    fn share(from: u16, tick: u64) -> Arc<Share> {
        Arc::new(Share { tick, ..Share::blank(id(from)) })
    }

    fn heard(inbox: &mut Inbox, s: &Sample) -> Vec<(u16, u64)> {
        let mut out = Vec::new();
        inbox.deliver(s, &mut out);
        out.iter().map(|sh| (sh.from.get(), sh.tick)).collect()
    }

    #[test]
    fn one_period_of_latency_delivers_the_previous_ticks_share_and_keeps_a_faster_ones() {
        let mut inbox = Inbox::new(id(1), 1);
        assert_eq!(inbox.follow(&sample(0, &[2, 3], &[])), vec![id(2), id(3)]);
        assert!(heard(&mut inbox, &sample(0, &[2, 3], &[])).is_empty());
        inbox.receive(id(2), share(2, 0));
        inbox.receive(id(3), share(3, 0));
        // UAV 3 ran ahead and already published tick 1's share: it waits for tick 2.
        inbox.receive(id(3), share(3, 1));
        assert_eq!(heard(&mut inbox, &sample(1, &[2, 3], &[])), vec![(2, 0), (3, 0)]);
        assert_eq!(heard(&mut inbox, &sample(2, &[2, 3], &[])), vec![(3, 1)]);
    }

    #[test]
    fn a_latency_of_three_periods_delivers_the_newest_share_old_enough() {
        let mut inbox = Inbox::new(id(1), 3);
        inbox.follow(&sample(0, &[2], &[]));
        assert!(heard(&mut inbox, &sample(0, &[2], &[])).is_empty());
        for k in 0..5 {
            inbox.receive(id(2), share(2, k));
        }
        assert!(heard(&mut inbox, &sample(2, &[2], &[])).is_empty());
        assert_eq!(heard(&mut inbox, &sample(4, &[2], &[])), vec![(2, 1)]);
        assert_eq!(heard(&mut inbox, &sample(5, &[2], &[])), vec![(2, 2)]);
    }

    #[test]
    fn no_latency_delivers_the_share_of_the_same_tick() {
        let mut inbox = Inbox::new(id(1), 0);
        inbox.follow(&sample(0, &[2], &[]));
        inbox.receive(id(2), share(2, 0));
        assert_eq!(heard(&mut inbox, &sample(0, &[2], &[])), vec![(2, 0)]);
    }

    #[test]
    fn a_link_coming_up_is_heard_only_once_it_is_up() {
        let mut inbox = Inbox::new(id(1), 1);
        inbox.follow(&sample(5, &[], &[2]));
        assert!(inbox.holds(id(2)));
        inbox.receive(id(2), share(2, 5));
        assert!(heard(&mut inbox, &sample(6, &[], &[2])).is_empty());
        inbox.receive(id(2), share(2, 6));
        assert_eq!(heard(&mut inbox, &sample(7, &[2], &[])), vec![(2, 6)]);
    }

    #[test]
    fn shares_older_than_the_channel_or_the_first_tick_are_dropped() {
        let mut inbox = Inbox::new(id(1), 1);
        inbox.follow(&sample(10, &[2], &[]));
        inbox.receive(id(2), share(2, 9));
        assert!(heard(&mut inbox, &sample(10, &[2], &[])).is_empty());
        // A channel opened later: a share from before it is not delivered either.
        inbox.follow(&sample(11, &[2, 3], &[]));
        inbox.receive(id(3), share(3, 10));
        inbox.receive(id(2), share(2, 10));
        assert_eq!(heard(&mut inbox, &sample(11, &[2, 3], &[])), vec![(2, 10)]);
    }

    #[test]
    fn a_closed_channel_forgets_its_queue_and_ignores_what_still_arrives() {
        let mut inbox = Inbox::new(id(1), 1);
        inbox.follow(&sample(0, &[2], &[]));
        inbox.receive(id(2), share(2, 0));
        inbox.follow(&sample(1, &[], &[]));
        assert!(!inbox.holds(id(2)));
        inbox.receive(id(2), share(2, 1));
        assert_eq!(inbox.follow(&sample(2, &[2], &[])), vec![id(2)]);
        assert!(heard(&mut inbox, &sample(2, &[2], &[])).is_empty());
    }

    #[test]
    fn a_queue_keeps_what_a_subscriber_buffer_keeps() {
        let mut inbox = Inbox::new(id(1), 1);
        inbox.follow(&sample(0, &[2], &[]));
        let keep = share_buffer(1) as u64;
        assert!(heard(&mut inbox, &sample(0, &[2], &[])).is_empty());
        for k in 0..20 {
            inbox.receive(id(2), share(2, k));
        }
        assert_eq!(inbox.channels.get(id(2)).and_then(|c| c.queue.front()).map(|s| s.tick), Some(20 - keep));
        assert_eq!(heard(&mut inbox, &sample(20, &[2], &[])), vec![(2, 19)]);
    }

    #[test]
    fn on_the_wall_clock_the_newest_share_is_heard() {
        let mut inbox = Inbox::newest(id(1));
        inbox.follow(&sample(0, &[2], &[]));
        assert!(heard(&mut inbox, &sample(0, &[2], &[])).is_empty());
        inbox.receive(id(2), share(2, 1));
        inbox.receive(id(2), share(2, 2));
        assert_eq!(heard(&mut inbox, &sample(2, &[2], &[])), vec![(2, 2)]);
        // Nothing new: the last one is not heard twice.
        assert!(heard(&mut inbox, &sample(3, &[2], &[])).is_empty());
    }

    #[test]
    fn its_own_id_never_gets_a_channel() {
        let mut inbox = Inbox::new(id(1), 1);
        assert_eq!(inbox.follow(&sample(0, &[1, 2], &[1])), vec![id(2)]);
        assert_eq!(inbox.channels().collect::<Vec<_>>(), vec![id(2)]);
    }
}
