//! The state machines over real links.
//!
//! - [`VehicleLink`] (the agent's): a rust-mavlink connection of any address it takes
//!   (`udpin:HOST:PORT` to listen where the vehicle sends, as PX4's simulated vehicles expect
//!   of an offboard program on port 14540 + i; `udpout:`, `tcpout:`, `tcpin:`,
//!   `serial:DEVICE:BAUD`), one thread receiving into the [`Offboard`] client, and one polling
//!   it at the setpoint rate, so the newest setpoint is re-sent steadily whatever the brain's
//!   period (a 2 Hz brain keeps PX4's >2 Hz stream alive); a new command goes out at once
//!   ([`VehicleLink::command`]), so a brain faster than that rate is not held to it.
//! - [`SimPort`] (the plant's): one UDP socket per simulated vehicle, sending to its peer and
//!   read without blocking from the plant's loop.

use crate::client::{Config, Offboard};
use crate::COMPANION_COMPONENT;
use mavlink::dialects::common::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::{MavConnection, MavHeader};
use std::io;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// The agent's link to its vehicle.
pub struct VehicleLink {
    client: Arc<Mutex<Offboard>>,
    conn: Arc<dyn MavConnection<MavMessage> + Send + Sync>,
    sequence: Arc<std::sync::atomic::AtomicU8>,
    start: Instant,
    stop: Arc<AtomicBool>,
    address: String,
}

impl VehicleLink {
    /// Opens `address` and starts the receiving and the sending threads; setpoints go out at
    /// `rate_hz`.
    pub fn open(address: &str, cfg: Config, rate_hz: f64) -> io::Result<Self> {
        if !(rate_hz.is_finite() && rate_hz > 2.0) {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("the setpoint rate must be above PX4's 2 Hz, got {rate_hz}"),
            ));
        }
        let conn = mavlink::connect::<MavMessage>(address)
            .map_err(|e| io::Error::new(e.kind(), format!("vehicle link {address}: {e}")))?;
        let conn: Arc<dyn MavConnection<MavMessage> + Send + Sync> = Arc::new(conn);
        let start = Instant::now();
        let client = Arc::new(Mutex::new(Offboard::new(cfg.clone(), 0.0)));
        let stop = Arc::new(AtomicBool::new(false));
        let sequence = Arc::new(std::sync::atomic::AtomicU8::new(0));
        {
            let (conn, client, stop) = (Arc::clone(&conn), Arc::clone(&client), Arc::clone(&stop));
            std::thread::Builder::new().name("vehicle-rx".into()).spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    match conn.recv() {
                        Ok((h, m)) => lock(&client).receive(start.elapsed().as_secs_f64(), &h, &m),
                        // A link that cannot read (a closed TCP peer, a gone serial device) is
                        // the same to the client as a silent vehicle: its heartbeat timeout
                        // says so. Do not spin on it.
                        Err(MessageReadError::Io(_)) => std::thread::sleep(Duration::from_millis(10)),
                        Err(_) => {}
                    }
                }
            })?;
        }
        {
            let (client, stop, conn, seq) =
                (Arc::clone(&client), Arc::clone(&stop), Arc::clone(&conn), Arc::clone(&sequence));
            let period = Duration::from_secs_f64(1.0 / rate_hz);
            let system = u32::from(cfg.system);
            std::thread::Builder::new().name("vehicle-tx".into()).spawn(move || {
                let mut out = Vec::new();
                let mut due = Instant::now();
                while !stop.load(Ordering::Relaxed) {
                    // Sent under the client's lock, as `command` sends: a setpoint built from the
                    // last command can never go out after the next one.
                    let mut c = lock(&client);
                    c.poll(start.elapsed().as_secs_f64(), &mut out);
                    for m in out.drain(..) {
                        let sequence = seq.fetch_add(1, Ordering::Relaxed);
                        let h = MavHeader { system_id: system, component_id: COMPANION_COMPONENT, sequence };
                        // A UDP server link has nowhere to send before the vehicle was heard.
                        let _ = conn.send(&h, &m);
                    }
                    drop(c);
                    due += period;
                    match due.checked_duration_since(Instant::now()) {
                        Some(wait) => std::thread::sleep(wait),
                        None => due = Instant::now(),
                    }
                }
            })?;
        }
        Ok(Self { client, conn, sequence, start, stop, address: address.to_string() })
    }

    /// A new command from the brain (mission plane, m/s^2): sent at once as a setpoint (a
    /// brain faster than the re-send rate must not be held to it), then re-sent by the sending
    /// thread until the next one. Nothing is sent once the client has failed; returns whether
    /// it was sent.
    pub fn command(&self, u: [f64; 2]) -> bool {
        let (mut c, now) = self.client();
        if c.fault().is_some() || !c.flying() {
            return false;
        }
        c.set_accel(u);
        let m = c.setpoint(now);
        let system = u32::from(c.config().system);
        let sequence = self.sequence.fetch_add(1, Ordering::Relaxed);
        let _ = self.conn.send(&MavHeader { system_id: system, component_id: COMPANION_COMPONENT, sequence }, &m);
        drop(c);
        true
    }

    /// The client, locked, and the link's clock (s since it opened).
    pub fn client(&self) -> (MutexGuard<'_, Offboard>, f64) {
        (lock(&self.client), self.start.elapsed().as_secs_f64())
    }

    /// The address it was opened on.
    pub fn address(&self) -> &str {
        &self.address
    }
}

impl Drop for VehicleLink {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

fn lock(m: &Mutex<Offboard>) -> MutexGuard<'_, Offboard> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// A simulated vehicle's UDP socket in the plant.
pub struct SimPort {
    conn: Box<dyn MavConnection<MavMessage> + Send + Sync>,
    peer: String,
    sequence: u8,
}

impl SimPort {
    /// A socket sending to `peer` (HOST:PORT), taking whatever arrives on it.
    pub fn open(peer: &str) -> io::Result<Self> {
        let conn = mavlink::connect::<MavMessage>(&format!("udpout:{peer}"))
            .map_err(|e| io::Error::new(e.kind(), format!("simulated vehicle's link to {peer}: {e}")))?;
        Ok(Self { conn: Box::new(conn), peer: peer.to_string(), sequence: 0 })
    }

    /// Every message that came since the last call, into `out`; frames that failed to parse
    /// (CRC, unknown message) are counted in `bad`.
    pub fn receive(&mut self, out: &mut Vec<(MavHeader, MavMessage)>, bad: &mut u64) {
        loop {
            match self.conn.try_recv() {
                Ok(m) => out.push(m),
                Err(MessageReadError::Io(e)) if e.kind() == io::ErrorKind::WouldBlock => return,
                Err(MessageReadError::Io(_)) => return,
                Err(_) => *bad += 1,
            }
        }
    }

    /// Sends `msgs` (errors ignored: a peer not there yet is the same as a lost datagram).
    pub fn send(&mut self, header: MavHeader, msgs: &mut Vec<MavMessage>) {
        for m in msgs.drain(..) {
            let h = MavHeader { sequence: self.sequence, ..header };
            self.sequence = self.sequence.wrapping_add(1);
            let _ = self.conn.send(&h, &m);
        }
    }

    /// Where it sends.
    pub fn peer(&self) -> &str {
        &self.peer
    }
}
