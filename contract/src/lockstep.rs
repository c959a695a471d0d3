//! The lockstep's tick rules, written once: a pure state machine used by the plant process, the
//! agent processes and the in-process simulation alike, so that a run as processes and a run in
//! one process take the same decisions at every tick (the byte-identical test holds them to it).
//!
//! Two halves:
//! - [`Lockstep`], the plant's side: where each agent stands (absent, live, unresponsive,
//!   gone), which hops a control tick has, who is sent a hop's sample, which answer counts for a
//!   hop and which is ignored or refused, who is still awaited, who misses the deadline, and the
//!   commands the bodies get.
//! - [`Inbox`], each agent's side: which of its radio neighbours' shares it hears at a tick, and
//!   which channels it holds as links come up and go down.
//!
//! The drivers only move messages and time. A control tick k (the agents' count) is
//! [`Lockstep::start_tick`], then for each of [`hops`]: [`Lockstep::start_hop`], the hop's
//! samples to every [`Lockstep::addressed`] agent, their answers through [`Lockstep::answer`],
//! and [`Lockstep::end_hop`] once no agent is [`Lockstep::waiting`] or the deadline passed (the
//! plant waits on its transport for that; the simulation, whose brains answer at once, ends the
//! hop as soon as every brain was stepped, so a frozen agent misses the deadline there too).
//! Then the plant steps with [`Lockstep::commands`], held unchanged through the plant steps up
//! to the next control tick.

pub mod inbox;

pub use inbox::Inbox;

/// Shares a receiver keeps unread, the oldest dropped beyond: a radio latency of `delay_ticks`
/// periods with room to spare. It is also what a stopped (frozen) agent finds on waking. The
/// iceoryx2 share services are sized with it and the in-process inbox keeps as many, so both
/// drop the same shares.
pub fn share_buffer(delay_ticks: u64) -> usize {
    delay_ticks as usize + 4
}

use crate::wire::plant_to_agent::Hop;

/// Where an agent stands with the lockstep.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Standing {
    /// Not yet ready (or restarted and not yet ready again): not sent samples, not awaited.
    Absent,
    /// In the lockstep: sent samples, awaited every hop.
    Live,
    /// Missed a deadline: still sent samples, not awaited, back in the lockstep with its next
    /// answer of a current hop.
    Unresponsive,
    /// Gone (process dead, UAV landed or left): nothing is sent, nothing is taken.
    Gone,
}

/// An agent's answer to a hop, as the lockstep judges it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Answer {
    /// Its share of tick `tick` is published (the first hop of a tick without radio latency).
    Shared {
        /// The control tick it answers.
        tick: u64,
    },
    /// Its command for tick `tick`.
    Command {
        /// The control tick it answers.
        tick: u64,
        /// The acceleration command.
        u: [f64; 2],
        /// Its UAV leaves the mission and lands.
        leaving: bool,
    },
}

/// What the lockstep made of an answer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// This hop's answer, counted. `back`: the agent had missed a deadline and is in the
    /// lockstep again. `leaving`: its UAV leaves; the agent is gone from now on (the driver
    /// lands the body and tells the agent the mission is over for it).
    Counted {
        /// It was unresponsive and answers again.
        back: bool,
        /// Its UAV leaves the mission.
        leaving: bool,
    },
    /// Not an answer to the current hop (another tick or hop: late, or early), or from an agent
    /// that is not in the lockstep: ignored, as a message that crossed a state change.
    Ignored,
    /// A current answer that cannot be applied: the reason (the driver logs it).
    Refused(&'static str),
}

/// The hops of one control tick: with one period or more of radio latency only the command
/// hop; without latency first a share hop (every agent publishes this instant's share), so that
/// the command hop hears the shares of the same instant.
pub fn hops(delay_ticks: u64) -> &'static [Hop] {
    if delay_ticks == 0 {
        &[Hop::Share, Hop::Command]
    } else {
        &[Hop::Command]
    }
}

/// The plant's side of the lockstep for a swarm of N agents (indices 0..N).
#[derive(Clone, Debug)]
pub struct Lockstep {
    standing: Vec<Standing>,
    /// Awaited in the current hop.
    pending: Vec<bool>,
    commands: Vec<Option<[f64; 2]>>,
    tick: u64,
    hop: Hop,
    /// A hop is in progress: answers are taken only between `start_hop` and `end_hop`.
    open: bool,
    misses: u64,
}

impl Lockstep {
    /// N agents, none ready yet.
    pub fn new(n: usize) -> Self {
        Self {
            standing: vec![Standing::Absent; n],
            pending: vec![false; n],
            commands: vec![None; n],
            tick: 0,
            hop: Hop::Command,
            open: false,
            misses: 0,
        }
    }

    /// The swarm's size.
    pub fn n(&self) -> usize {
        self.standing.len()
    }

    /// Where agent `i` stands.
    pub fn standing(&self, i: usize) -> Standing {
        self.standing[i]
    }

    /// Agent `i` reported ready. Returns true when this brings it into the lockstep (it was
    /// absent or gone: a start, or a restart); a repeated `Ready` changes nothing.
    pub fn ready(&mut self, i: usize) -> bool {
        let enters = matches!(self.standing[i], Standing::Absent | Standing::Gone);
        if enters {
            self.standing[i] = Standing::Live;
        }
        enters
    }

    /// Agent `i` is gone (its process died, its UAV landed). Returns true when it was not gone
    /// already. It is no longer awaited, and its body gets no command from the next tick on.
    pub fn gone(&mut self, i: usize) -> bool {
        let was = self.standing[i] != Standing::Gone;
        self.standing[i] = Standing::Gone;
        self.pending[i] = false;
        was
    }

    /// Agent `i` was started again by a scheduled fault: absent until it reports ready.
    pub fn restarted(&mut self, i: usize) {
        if self.standing[i] == Standing::Gone {
            self.standing[i] = Standing::Absent;
        }
    }

    /// Whether agent `i` is sent samples: live or unresponsive.
    pub fn addressed(&self, i: usize) -> bool {
        matches!(self.standing[i], Standing::Live | Standing::Unresponsive)
    }

    /// The control tick in progress (the last one started).
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Control tick `k` begins: no body has a command for it yet.
    pub fn start_tick(&mut self, k: u64) {
        self.tick = k;
        self.commands.iter_mut().for_each(|c| *c = None);
        self.open = false;
    }

    /// Hop `hop` of the current tick begins: every live agent is awaited.
    pub fn start_hop(&mut self, hop: Hop) {
        self.hop = hop;
        self.open = true;
        for (p, s) in self.pending.iter_mut().zip(&self.standing) {
            *p = *s == Standing::Live;
        }
    }

    /// Judges agent `i`'s answer `a` (the driver has checked that it comes from agent `i`).
    /// A counted command is applied to its body from this tick's plant step.
    pub fn answer(&mut self, i: usize, a: Answer) -> Verdict {
        let current = self.open
            && match a {
                Answer::Shared { tick } => tick == self.tick && self.hop == Hop::Share,
                Answer::Command { tick, .. } => tick == self.tick && self.hop == Hop::Command,
            };
        if !current || !self.addressed(i) {
            return Verdict::Ignored;
        }
        if let Answer::Command { u, .. } = a {
            if !u.iter().all(|x| x.is_finite()) {
                return Verdict::Refused("command is not finite");
            }
        }
        let back = self.standing[i] == Standing::Unresponsive;
        self.standing[i] = Standing::Live;
        self.pending[i] = false;
        let mut leaving = false;
        if let Answer::Command { u, leaving: l, .. } = a {
            self.commands[i] = Some(u);
            leaving = l;
            if l {
                self.standing[i] = Standing::Gone;
            }
        }
        Verdict::Counted { back, leaving }
    }

    /// Whether agent `i` is awaited in the current hop: live and not answered yet.
    pub fn awaited(&self, i: usize) -> bool {
        self.pending[i] && self.standing[i] == Standing::Live
    }

    /// Whether some live agent has not answered the current hop yet.
    pub fn waiting(&self) -> bool {
        self.pending.iter().zip(&self.standing).any(|(p, s)| *p && *s == Standing::Live)
    }

    /// The hop ends, when no agent is [`waiting`](Self::waiting) any more or its deadline passed:
    /// every live agent that has not answered misses the deadline and becomes unresponsive (its
    /// body gets no command this tick). Returns those, ascending. Until the next hop starts no
    /// answer is taken, so one that comes late cannot change the commands being held.
    pub fn end_hop(&mut self) -> Vec<usize> {
        self.open = false;
        let mut late = Vec::new();
        for i in 0..self.n() {
            if self.pending[i] && self.standing[i] == Standing::Live {
                self.standing[i] = Standing::Unresponsive;
                self.pending[i] = false;
                self.misses += 1;
                late.push(i);
            }
        }
        late
    }

    /// The bodies' commands: those counted in the current (or last) control tick.
    pub fn commands(&self) -> &[Option<[f64; 2]>] {
        &self.commands
    }

    /// Deadlines missed so far, over all agents.
    pub fn misses(&self) -> u64 {
        self.misses
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn command(tick: u64, u: f64) -> Answer {
        Answer::Command { tick, u: [u, -u], leaving: false }
    }

    fn counted() -> Verdict {
        Verdict::Counted { back: false, leaving: false }
    }

    /// Three agents, all ready, in tick `k`'s command hop.
    fn three_at(k: u64) -> Lockstep {
        let mut l = Lockstep::new(3);
        for i in 0..3 {
            assert!(l.ready(i));
        }
        l.start_tick(k);
        l.start_hop(Hop::Command);
        l
    }

    #[test]
    fn a_tick_without_latency_has_a_share_hop_first() {
        assert_eq!(hops(0), &[Hop::Share, Hop::Command]);
        assert_eq!(hops(1), &[Hop::Command]);
        assert_eq!(hops(3), &[Hop::Command]);
    }

    #[test]
    fn the_hop_waits_until_every_live_agent_answered() {
        let mut l = three_at(7);
        let awaited = |l: &Lockstep| (0..3).filter(|&i| l.awaited(i)).collect::<Vec<_>>();
        assert!(l.waiting());
        assert_eq!(awaited(&l), [0, 1, 2]);
        assert_eq!(l.answer(0, command(7, 1.0)), counted());
        assert_eq!(l.answer(2, command(7, 3.0)), counted());
        assert!(l.waiting());
        assert_eq!(awaited(&l), [1]);
        assert_eq!(l.answer(1, command(7, 2.0)), counted());
        assert!(!l.waiting());
        assert!(awaited(&l).is_empty());
        assert_eq!(l.commands(), &[Some([1.0, -1.0]), Some([2.0, -2.0]), Some([3.0, -3.0])]);
        assert!(l.end_hop().is_empty());
    }

    #[test]
    fn answers_to_another_tick_or_hop_are_ignored() {
        let mut l = three_at(7);
        assert_eq!(l.answer(0, command(6, 1.0)), Verdict::Ignored);
        assert_eq!(l.answer(0, command(8, 1.0)), Verdict::Ignored);
        assert_eq!(l.answer(0, Answer::Shared { tick: 7 }), Verdict::Ignored);
        assert_eq!(l.commands()[0], None);
        l.start_tick(8);
        l.start_hop(Hop::Share);
        assert_eq!(l.answer(0, Answer::Shared { tick: 8 }), counted());
        assert_eq!(l.answer(1, command(8, 1.0)), Verdict::Ignored);
        // Only a counted command reaches a body.
        assert_eq!(l.commands(), &[None, None, None]);
    }

    #[test]
    fn nothing_is_taken_between_hops() {
        let mut l = three_at(7);
        l.answer(0, command(7, 1.0));
        assert_eq!(l.end_hop(), vec![1, 2]);
        // A late answer to the hop that ended does not change the commands held.
        assert_eq!(l.answer(1, command(7, 9.0)), Verdict::Ignored);
        assert_eq!(l.commands(), &[Some([1.0, -1.0]), None, None]);
        l.start_tick(8);
        assert_eq!(l.answer(0, command(8, 1.0)), Verdict::Ignored);
    }

    #[test]
    fn a_non_finite_command_is_refused_and_the_agent_stays_awaited() {
        let mut l = three_at(1);
        assert_eq!(l.answer(0, command(1, f64::NAN)), Verdict::Refused("command is not finite"));
        assert_eq!(
            l.answer(0, Answer::Command { tick: 1, u: [0.0, f64::INFINITY], leaving: false }),
            Verdict::Refused("command is not finite")
        );
        assert_eq!(l.commands()[0], None);
        l.answer(1, command(1, 0.0));
        l.answer(2, command(1, 0.0));
        assert!(l.waiting());
        assert_eq!(l.end_hop(), vec![0]);
    }

    #[test]
    fn a_late_agent_misses_the_deadline_then_comes_back_with_a_current_answer() {
        let mut l = three_at(1);
        l.answer(0, command(1, 1.0));
        l.answer(2, command(1, 1.0));
        assert_eq!(l.end_hop(), vec![1]);
        assert_eq!(l.standing(1), Standing::Unresponsive);
        assert_eq!(l.misses(), 1);
        assert_eq!(l.commands()[1], None);
        // Still sent samples, no longer awaited.
        l.start_tick(2);
        l.start_hop(Hop::Command);
        assert!(l.addressed(1));
        l.answer(0, command(2, 1.0));
        l.answer(2, command(2, 1.0));
        assert!(!l.waiting());
        // Its answer to the old tick is ignored; one to the current tick brings it back.
        assert_eq!(l.answer(1, command(1, 5.0)), Verdict::Ignored);
        assert_eq!(l.answer(1, command(2, 5.0)), Verdict::Counted { back: true, leaving: false });
        assert_eq!(l.standing(1), Standing::Live);
        assert_eq!(l.commands()[1], Some([5.0, -5.0]));
        // A second deadline counts as a second miss.
        l.start_tick(3);
        l.start_hop(Hop::Command);
        l.answer(0, command(3, 1.0));
        l.answer(2, command(3, 1.0));
        assert_eq!(l.end_hop(), vec![1]);
        assert_eq!(l.misses(), 2);
    }

    #[test]
    fn a_gone_agent_is_not_awaited_sent_or_heard_until_it_is_ready_again() {
        let mut l = three_at(1);
        l.gone(1);
        assert!(l.awaited(0) && !l.awaited(1) && l.awaited(2));
        let mut l = three_at(4);
        l.answer(0, command(4, 1.0));
        assert!(l.gone(1));
        assert!(!l.gone(1));
        l.answer(2, command(4, 1.0));
        assert!(!l.waiting());
        assert!(!l.addressed(1));
        assert_eq!(l.answer(1, command(4, 1.0)), Verdict::Ignored);
        // A scheduled restart: absent, then live from its Ready.
        l.restarted(1);
        assert_eq!(l.standing(1), Standing::Absent);
        assert!(!l.addressed(1));
        assert!(l.ready(1));
        assert!(!l.ready(1));
        l.start_tick(5);
        l.start_hop(Hop::Command);
        l.answer(0, command(5, 1.0));
        l.answer(2, command(5, 1.0));
        assert!(l.waiting());
        assert_eq!(l.answer(1, command(5, 1.0)), counted());
    }

    #[test]
    fn a_leaving_agent_has_its_last_command_applied_and_is_gone() {
        let mut l = three_at(9);
        let last = Answer::Command { tick: 9, u: [0.5, 0.5], leaving: true };
        assert_eq!(l.answer(0, last), Verdict::Counted { back: false, leaving: true });
        assert_eq!(l.standing(0), Standing::Gone);
        assert_eq!(l.commands()[0], Some([0.5, 0.5]));
        l.start_tick(10);
        assert_eq!(l.commands()[0], None);
        l.start_hop(Hop::Command);
        assert!(!l.addressed(0));
    }

    #[test]
    fn an_absent_agent_is_neither_sent_nor_awaited() {
        let mut l = Lockstep::new(2);
        l.ready(0);
        l.start_tick(0);
        l.start_hop(Hop::Command);
        assert!(!l.addressed(1));
        assert_eq!(l.answer(1, command(0, 1.0)), Verdict::Ignored);
        assert_eq!(l.answer(0, command(0, 1.0)), counted());
        assert!(!l.waiting());
        // A restart of an agent that never left changes nothing.
        l.restarted(0);
        assert_eq!(l.standing(0), Standing::Live);
    }

    #[test]
    fn commands_are_held_until_the_next_tick_starts() {
        let mut l = three_at(2);
        l.answer(0, command(2, 1.0));
        l.end_hop();
        // Between control ticks (plant steps without a tick) the same commands apply.
        assert_eq!(l.commands()[0], Some([1.0, -1.0]));
        assert_eq!(l.commands()[0], Some([1.0, -1.0]));
        l.start_tick(3);
        assert_eq!(l.commands(), &[None, None, None]);
    }
}
