//! How a lockstep hop waits for the agents' answers: `Wait::Poll` reads the queues of the agents
//! still awaited and yields the core between reads; `Wait::Block` sleeps in the transport's wait
//! until an agent's ack wakes it (and always over Zenoh).

use super::*;

impl Plant {
    /// [`Plant::hop`]'s wait with `Wait::Block` (and over Zenoh): sleeps in the transport's
    /// wait until answers come. Only the queues of agents whose ack fired (`fired`) are read:
    /// at N = 64 reading every queue on every wake-up cost more than the rest of the tick.
    /// After a quiet timeout all are read.
    pub(super) fn block_hop(&mut self, k: u64, hop: Hop, deadline: Instant, fired: &mut Vec<usize>) -> Result<bool> {
        let mut quiet = false;
        loop {
            if quiet {
                self.drain_commands(k, hop)?;
                // Found after a quiet timeout: its notification may have been lost.
                for &i in &self.answered {
                    self.net.rearm(i);
                }
            } else {
                self.drain_some(k, hop, fired.iter().copied())?;
            }
            let now = Instant::now();
            if self.hop_over(now, deadline)? {
                return Ok(true);
            }
            let control = self.net.wait(SAFETY_WAIT.min(deadline - now), fired)?;
            quiet = fired.is_empty() && !control;
            if control && self.handle_control()? {
                // Stop: integrate this tick with the commands in hand, end after it (nobody
                // missed a deadline).
                return Ok(false);
            }
        }
    }

    /// Ends the hop when no agent is awaited any more, or when `deadline` passed (those still
    /// awaited miss it and are logged). Returns whether the hop ended.
    pub(super) fn hop_over(&mut self, now: Instant, deadline: Instant) -> Result<bool> {
        if !self.lock.waiting() {
            self.lock.end_hop();
            return Ok(true);
        }
        if now < deadline {
            return Ok(false);
        }
        for i in self.lock.end_hop() {
            self.event(PlantEvent::DeadlineMissed { uav: UavId::from_index(i) })?;
        }
        Ok(true)
    }

    /// [`Plant::hop`]'s wait with `Wait::Poll`: the queues of every agent that has not answered
    /// this hop are read (an awaited one's answer, an unresponsive one coming back, a new
    /// process's `Ready`) until none is awaited or the deadline passed, yielding the core
    /// between two rounds. The agents' ack events are not consumed here: iceoryx2 sends no
    /// datagram to a listener that is still notified, so an agent's ack then costs it an atomic
    /// check. The control channel is read every [`POLL_CONTROL_EVERY`].
    pub(super) fn poll_hop(&mut self, k: u64, hop: Hop, deadline: Instant) -> Result<bool> {
        let mut which = std::mem::take(&mut self.polled);
        let mut next_control = Instant::now() + POLL_CONTROL_EVERY;
        let result = loop {
            which.clear();
            // Everyone but those who answered: an unresponsive agent may come back, and a
            // gone or absent one may be a new process saying it is ready.
            which.extend(
                (0..self.lock.n()).filter(|&i| self.lock.awaited(i) || self.lock.standing(i) != Standing::Live),
            );
            self.drain_some(k, hop, which.iter().copied())?;
            let now = Instant::now();
            if self.hop_over(now, deadline)? {
                break true;
            }
            if now >= next_control {
                next_control = now + POLL_CONTROL_EVERY;
                if self.handle_control()? {
                    break false;
                }
            }
            std::thread::yield_now();
        };
        self.polled = which;
        Ok(result)
    }
}
