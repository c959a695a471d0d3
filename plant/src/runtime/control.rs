//! The orchestrator's control channel (iceoryx2, same host): the plant's status reports, the
//! control messages it reads (start, stop, kills, faults done) and the waits for one.

use super::*;
use std::sync::atomic::Ordering;

impl Plant {
    pub(super) fn report(&mut self, st: &Status) -> Result<()> {
        self.status.send(st)?;
        self.status_event.notify().map_err(|e| anyhow!("status notify: {e:?}"))?;
        Ok(())
    }

    /// The next control message; undecodable ones are logged and skipped.
    pub(super) fn next_control(&mut self) -> Result<Option<Control>> {
        loop {
            match self.control.next::<Control>() {
                Ok(c) => return Ok(c),
                Err(e) => self.reject("control", &e.to_string())?,
            }
        }
    }

    /// Handles pending control messages; returns true on Stop (or a stop signal).
    pub(super) fn handle_control(&mut self) -> Result<bool> {
        while let Some(c) = self.next_control()? {
            match c {
                Control::Stop => self.stop = true,
                Control::Gone { uav, pid } => self.gone(uav, pid)?,
                Control::FaultDone { down, .. } => {
                    for u in down {
                        self.down(u, "killed (scheduled)")?;
                    }
                }
                Control::Back { .. } | Control::Start => {}
            }
        }
        self.stop |= STOP_SIGNAL.load(Ordering::SeqCst);
        Ok(self.stop)
    }

    /// UAV `uav`'s process `pid` died outside the schedule.
    pub(super) fn gone(&mut self, uav: UavId, pid: u32) -> Result<()> {
        if let Some(i) = uav.index_in(self.lock.n()) {
            self.dead[i].push(pid);
        }
        self.down(uav, "process gone")
    }

    pub(super) fn wait_control<T>(&mut self, what: &str, mut pick: impl FnMut(&Control) -> Option<T>) -> Result<T> {
        let start = Instant::now();
        loop {
            if STOP_SIGNAL.load(Ordering::SeqCst) {
                return Err(StoppedEarly.into());
            }
            while let Some(c) = self.next_control()? {
                if c == Control::Stop {
                    return Err(StoppedEarly.into());
                }
                if let Control::Gone { uav, pid } = c {
                    self.gone(uav, pid)?;
                    continue;
                }
                if let Some(v) = pick(&c) {
                    return Ok(v);
                }
            }
            if start.elapsed() > self.cfg.startup_timeout {
                bail!("no {what} from the orchestrator within {:?}", self.cfg.startup_timeout);
            }
            self.serve_vehicles(false)?;
            self.net.wait(IDLE_WAIT, &mut self.fired)?;
        }
    }
}
