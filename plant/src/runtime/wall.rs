//! The wall clock: no lockstep. The plant integrates in real time and applies each agent's
//! newest command while it is fresh ([`super::WALL_STALE_PERIODS`]).

use super::*;

impl Plant {
    /// Plant tick `k` on the wall clock: at a control tick every agent in contact gets its
    /// sample; answers land whenever they come and are applied from the next plant step.
    pub(super) fn wall_tick(&mut self, k: u64) -> Result<()> {
        if self.world.control_tick() {
            self.vehicle_positions();
            for i in 0..self.lock.n() {
                if self.lock.standing(i) == Standing::Live {
                    let s = self.world.sample(UavId::from_index(i));
                    self.send_sample(i, &s)?;
                }
            }
        }
        self.wall_step(k / self.s.control_every())
    }

    /// Wall clock, at plant step `k`: the newest command counts, whichever tick it answered
    /// (none from the future). Returns whether agent `i`'s answer was taken.
    pub(super) fn wall_answer(&mut self, i: usize, k: u64, answer: Answer) -> Result<bool> {
        let Answer::Command { tick, u, leaving } = answer else {
            return Ok(false);
        };
        let newest = tick <= k && self.latest[i].is_none_or(|(t, _)| t <= tick);
        if !newest || !u.iter().all(|x| x.is_finite()) || self.lock.standing(i) != Standing::Live {
            return Ok(false);
        }
        self.latest[i] = Some((tick, u));
        if leaving {
            self.lock.gone(i);
            self.land(i)?;
        }
        Ok(true)
    }

    /// One plant step on the wall clock: every answer that came is read, and each body gets its
    /// agent's newest command, or none (the failsafe holds it) once that is older than
    /// `WALL_STALE_PERIODS` control periods.
    pub(super) fn wall_step(&mut self, k: u64) -> Result<()> {
        self.drain_commands(k, Hop::Command)?;
        for &i in &self.answered {
            // Nobody waits on the acks here: consume them, so they do not pile up.
            self.net.rearm(i);
        }
        if self.vehicles.is_some() {
            // Each body flies what its simulated vehicle makes of the setpoints it got.
            self.serve_vehicles(true)?;
        } else {
            for i in 0..self.lock.n() {
                self.wall_commands[i] = self.latest[i]
                    .filter(|(t, _)| {
                        k.saturating_sub(*t) <= WALL_STALE_PERIODS && self.lock.standing(i) == Standing::Live
                    })
                    .map(|(_, u)| u);
            }
        }
        self.world.step(&self.wall_commands);
        self.after_step()
    }
}
