//! The lockstep clock: tick k is integrated only after every live agent answered it or its
//! deadline passed. The rules are [`uav_contract::lockstep`]'s; here the plant sends the samples
//! of each hop and waits for the answers the way `--wait` chose ([`super::wait`]).

use super::*;

impl Plant {
    /// Sends `hop`'s sample to every agent in contact, records the world in `traj` if given,
    /// and waits until every live one answered or the tick deadline passed (those late leave
    /// the lockstep). False: a stop came.
    pub(super) fn hop(&mut self, hop: Hop, traj: Option<&mut TrajectoryWriter>) -> Result<bool> {
        let n = self.s.n();
        let k = self.lock.tick();
        self.lock.start_hop(hop);
        for i in 0..n {
            if self.lock.addressed(i) {
                self.world.sample_into(UavId::from_index(i), &mut self.scratch);
                self.scratch.hop = hop;
                self.net.send(i, &self.scratch)?;
            }
        }
        if let Some(traj) = traj {
            traj.record(self.world.tick, self.world.trajectory_rows())?;
        }
        let deadline = Instant::now() + self.cfg.tick_deadline;
        if self.cfg.wait == Wait::Poll && self.cfg.transport == TransportKind::Iceoryx2 {
            return self.poll_hop(k, hop, deadline);
        }
        let mut fired = std::mem::take(&mut self.fired);
        fired.clear();
        let result = self.block_hop(k, hop, deadline, &mut fired);
        self.fired = fired;
        result
    }

    /// One lockstep control tick `k` (agents' tick count): samples out, the world recorded in
    /// `traj`, commands in, one plant step. Without radio latency the tick has a first hop, in
    /// which every agent publishes its share of this instant, before the hop that asks for the
    /// commands.
    pub(super) fn tick(&mut self, k: u64, traj: &mut TrajectoryWriter) -> Result<()> {
        self.lock.start_tick(k);
        let mut traj = Some(traj);
        for &hop in lockstep::hops(self.s.hardware.delay_ticks) {
            if !self.hop(hop, traj.take())? {
                // Stop: this tick is integrated with the commands in hand.
                break;
            }
        }
        self.step_held()
    }
}
