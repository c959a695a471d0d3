//! Every message that crosses a process boundary, and the one codec for them.
//!
//! Modules are named by direction. On the wire a message is a 2-byte little-endian version
//! stamp followed by its postcard encoding; [`decode`] rejects another version and trailing
//! bytes. Call sites only ever use [`encode_into`], [`decode`] and [`decode_into`], never the
//! codec itself. The per-tick messages (share, sample, command) are written and read by
//! hand ([`codec`]: the same bytes, values and errors as serde's postcard, which the tests
//! check; [`decode_into`] writes into a kept value), every other message through serde.
//! Messages travel as iceoryx2 `[u8]` samples: encoded into the publisher's kept buffer, copied
//! into a sample loaned from shared memory at the message's length, and decoded by the subscriber
//! straight from the shared sample (why the encoder does not write into the loan itself:
//! `ipc::MsgPublisher`).

pub use crate::ids::UavId;
use serde::{Deserialize, Serialize};

pub mod codec;
pub mod heard_list;

/// Version of this contract; bumped on any change of a message's layout or of what a field
/// means to its receiver (10: heartbeat lists leave out the entries the share's departures
/// cover; 11: `Control::Gone` names the dead process's pid).
pub const WIRE_VERSION: u16 = 11;

/// Why a message could not be encoded or decoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    /// Fewer than the two version bytes.
    #[error("message of {0} bytes is too short for the version stamp")]
    TooShort(usize),
    /// Another contract version sent it.
    #[error("message has wire version {got}, this build speaks {want}")]
    Version {
        /// Version found.
        got: u16,
        /// Version expected.
        want: u16,
    },
    /// The body does not decode as the expected message.
    #[error("message body does not decode: {0}")]
    Body(String),
    /// Bytes left after the message.
    #[error("{0} trailing bytes after the message")]
    Trailing(usize),
    /// The message could not be encoded.
    #[error("message does not encode: {0}")]
    Encode(String),
}

/// A message that crosses a process boundary.
pub trait Message: Serialize {
    /// Appends the message's postcard body to `out`: serde's encoding, unless the message
    /// writes the same bytes by hand ([`codec`]).
    fn put_body(&self, out: &mut Vec<u8>) -> Result<(), WireError> {
        put_serde_body(self, out)
    }
}

impl Message for agent_to_agent::Share {
    #[inline]
    fn put_body(&self, out: &mut Vec<u8>) -> Result<(), WireError> {
        self.put(out);
        Ok(())
    }
}

impl Message for plant_to_agent::Sample {
    #[inline]
    fn put_body(&self, out: &mut Vec<u8>) -> Result<(), WireError> {
        self.put(out);
        Ok(())
    }
}

impl Message for agent_to_plant::AgentMsg {
    #[inline]
    fn put_body(&self, out: &mut Vec<u8>) -> Result<(), WireError> {
        self.put(out);
        Ok(())
    }
}

impl Message for plant_to_orchestrator::Status {}
impl Message for orchestrator_to_plant::Control {}

fn put_serde_body<T: Serialize + ?Sized>(msg: &T, out: &mut Vec<u8>) -> Result<(), WireError> {
    let taken = std::mem::take(out);
    *out = postcard::to_extend(msg, taken).map_err(|e| WireError::Encode(e.to_string()))?;
    Ok(())
}

/// Encodes `msg` (version stamp first) into `buf`, which is cleared.
pub fn encode_into<T: Message>(msg: &T, buf: &mut Vec<u8>) -> Result<(), WireError> {
    buf.clear();
    buf.extend_from_slice(&WIRE_VERSION.to_le_bytes());
    msg.put_body(buf)
}

/// Encodes `msg` as [`encode_into`] does, always through serde: the reference the hand-written
/// bodies are held to (tests, benches).
pub fn encode_serde_into<T: Serialize>(msg: &T, buf: &mut Vec<u8>) -> Result<(), WireError> {
    buf.clear();
    buf.extend_from_slice(&WIRE_VERSION.to_le_bytes());
    put_serde_body(msg, buf)
}

/// Decodes one whole message.
pub fn decode<'a, T: Deserialize<'a>>(bytes: &'a [u8]) -> Result<T, WireError> {
    let body = body(bytes)?;
    let (msg, rest) = postcard::take_from_bytes(body).map_err(|e| WireError::Body(e.to_string()))?;
    if !rest.is_empty() {
        return Err(WireError::Trailing(rest.len()));
    }
    Ok(msg)
}

/// Decodes one whole per-tick message by hand into `place`, reusing its lists' allocations
/// ([`codec`]); the value equals what [`decode`] returns, and so does the error. On an error
/// `place` is left part-written and must not be read.
pub fn decode_into<T: codec::DecodeInPlace>(bytes: &[u8], place: &mut T) -> Result<(), WireError> {
    let mut r = codec::Reader::new(body(bytes)?);
    T::take_into(&mut r, place).map_err(|e| WireError::Body(e.to_string()))?;
    if r.rest() > 0 {
        return Err(WireError::Trailing(r.rest()));
    }
    Ok(())
}

/// The body of a message after its version stamp, which must be this build's.
fn body(bytes: &[u8]) -> Result<&[u8], WireError> {
    if bytes.len() < 2 {
        return Err(WireError::TooShort(bytes.len()));
    }
    let got = u16::from_le_bytes([bytes[0], bytes[1]]);
    if got != WIRE_VERSION {
        return Err(WireError::Version { got, want: WIRE_VERSION });
    }
    Ok(&bytes[2..])
}

/// What the plant tells one UAV each tick: only what its own sensors and radio would.
pub mod plant_to_agent {
    use super::*;

    /// A target fix from the UAV's onboard target sensor.
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    pub struct TargetFix {
        /// Target state [px, vx, py, vy].
        pub state: [f64; 4],
        /// True when the radio schedule pins this UAV (g_i = 1); false for a backup sensor,
        /// which the UAV only uses once the UAV it covers has left.
        pub primary: bool,
    }

    /// What kind of thing a sensed track is.
    #[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
    pub enum TrackKind {
        /// A scenario obstacle (index).
        Obstacle,
        /// Another UAV (id).
        Uav,
    }

    /// Something the onboard obstacle sensor sees within range.
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    pub struct Track {
        /// Obstacle or UAV.
        pub kind: TrackKind,
        /// Obstacle index or UAV id.
        pub id: u32,
        /// Position.
        pub pos: [f64; 2],
        /// Velocity.
        pub vel: [f64; 2],
        /// Physical radius (0 for a UAV).
        pub radius: f64,
    }

    /// The hops of one tick. With a radio delay of one tick or more a tick is one hop: sample
    /// in, command (and share) out. With `delay_ticks = 0` (neighbours' states of the same
    /// instant) it is two: first every agent publishes its share of this tick and answers
    /// `Shared`; once all have, the plant sends the same sample again to ask for the command.
    #[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
    pub enum Hop {
        /// Publish this tick's share, answer `Shared`.
        Share,
        /// Compute and send the command.
        Command,
    }

    /// One tick's sensor sample.
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    pub struct Sample {
        /// Tick index k (t = k dt).
        pub tick: u64,
        /// Simulated time, s.
        pub t: f64,
        /// Own state [px, vx, py, vy] (GNSS/INS).
        pub state: [f64; 4],
        /// Target fix, when this UAV's sensor sees the target.
        pub target: Option<TargetFix>,
        /// UAVs within radio contact now (the switching graph's neighbours), ascending ids.
        pub neighbours: Vec<UavId>,
        /// UAVs whose link comes up within the next two ticks (the radio's link set-up): the
        /// agent opens their channels now, so their first share reaches it on the tick the
        /// link is up, whichever process runs first.
        pub links_soon: Vec<UavId>,
        /// Before tick 0: open channels to `neighbours` and `links_soon`, answer `Subscribed`.
        pub preflight: bool,
        /// Which half of the tick this sample opens (two only with `delay_ticks = 0`).
        pub hop: Hop,
        /// The body flew a command of this UAV over the last plant step (false: the autopilot's
        /// failsafe held it, its agent's commands did not arrive in time). The UAV only
        /// learns its actuators' health from steps its own command flew.
        pub commanded: bool,
        /// Obstacles and UAVs within sensing range.
        pub tracks: Vec<Track>,
        /// The mission is over: answer nothing and exit.
        pub end: bool,
    }
}

impl plant_to_agent::Sample {
    /// A sample to decode into ([`decode_into`]): every field is overwritten before it is read.
    pub fn blank() -> Self {
        Self {
            tick: 0,
            t: 0.0,
            state: [0.0; 4],
            target: None,
            neighbours: Vec::new(),
            links_soon: Vec::new(),
            preflight: false,
            hop: plant_to_agent::Hop::Command,
            commanded: false,
            tracks: Vec::new(),
            end: false,
        }
    }
}

/// What a UAV tells the plant (its actuators).
pub mod agent_to_plant {
    use super::*;

    /// An agent's message to the plant.
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    pub enum AgentMsg {
        /// The agent has opened every service and waits for tick 0.
        Ready {
            /// Its id.
            uav: UavId,
            /// Its process id (for the run's records).
            pid: u32,
        },
        /// The agent opened its channels for the preflight sample.
        Subscribed {
            /// Its id.
            uav: UavId,
        },
        /// This tick's share is published (first hop of a `delay_ticks = 0` tick).
        Shared {
            /// Its id.
            uav: UavId,
            /// The tick.
            tick: u64,
        },
        /// The command for one tick.
        Command {
            /// Its id.
            uav: UavId,
            /// The tick the command answers.
            tick: u64,
            /// Acceleration command u_i.
            u: [f64; 2],
            /// The UAV leaves the mission (fault beyond Omega-hat) and lands.
            leaving: bool,
        },
    }
}

/// What a UAV tells its radio neighbours.
pub mod agent_to_agent {
    use super::*;

    /// "UAV `uav` (process incarnation `incarnation`) was alive at tick `tick`", as known to the
    /// sender directly or by flooding. In `departed` lists the tick is the last one it was heard.
    #[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
    pub struct Heard {
        /// The UAV.
        pub uav: UavId,
        /// Its process incarnation (0 at launch, +1 on every rejoin).
        pub incarnation: u32,
        /// The tick.
        pub tick: u64,
    }

    /// Names one reassignment: the membership it is for and the agreed fault tick t_f.
    #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
    pub struct ViewTag {
        /// Hash of the member list (ids and incarnations).
        pub members_hash: u64,
        /// The fault tick t_f the cost rows refer to.
        pub fault_tick: u64,
    }

    /// One UAV's cost row for one reassignment (Algorithm 2's C^i row).
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    pub struct CostRow {
        /// Whose row.
        pub uav: UavId,
        /// Distances from that UAV at t_f to slots 1..=n of the new formation (eq. 32).
        pub costs: Vec<f64>,
    }

    /// The share a UAV publishes every tick.
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    pub struct Share {
        /// Sender.
        pub from: UavId,
        /// Tick of the state below.
        pub tick: u64,
        /// x_i - f_i at that tick (the formation-offset state protocol 7 needs).
        pub offset: [f64; 4],
        /// The acceleration of that offset over the control period that follows (command plus
        /// identified disturbance minus the formation's own acceleration), when the sender
        /// predicts it (robust protocol): receivers propagate the offset with it instead of by
        /// free motion.
        pub accel: Option<[f64; 2]>,
        /// Freshest target state the sender knows (own sensor or relayed) and its tick.
        pub target: Option<(u64, [f64; 4])>,
        /// The sender's incarnation: its heartbeat list as a stream (`heard_base` refers to an
        /// earlier share of the same incarnation).
        pub incarnation: u32,
        /// The tick of the sender's step whose heartbeat list `heard` is (this share's tick,
        /// or the one before for a share sent ahead of the step, `delay_ticks = 0`). An
        /// entry's age is this tick minus the entry's tick.
        pub heard_at: u64,
        /// What `heard` holds. `None`: the sender's whole heartbeat list. `Some(b)`: only the
        /// entries whose age or incarnation changed since the sender's list of step `b`, or
        /// that it learnt since; every other entry has the age it had then. The sender takes
        /// `b` no later than what every radio neighbour acknowledged holding (`acks`), so each
        /// of them rebuilds the whole list.
        pub heard_base: Option<u64>,
        /// Liveness: the latest tick each UAV is known alive (flooded heartbeats), all of them
        /// or the changed ones (`heard_base`). On the wire in the compact form of
        /// [`crate::wire::heard_list`].
        #[serde(with = "crate::wire::heard_list")]
        pub heard: Vec<Heard>,
        /// UAVs known to have left, with the last tick they were heard (compact, as `heard`).
        #[serde(with = "crate::wire::heard_list")]
        pub departed: Vec<Heard>,
        /// For each radio neighbour (now or soon) whose heartbeat list the sender holds: that
        /// neighbour's incarnation and the step (`heard_at`) of the latest list of it the
        /// sender rebuilt (`uav`, `incarnation`, `tick`; compact, as `heard`).
        #[serde(with = "crate::wire::heard_list")]
        pub acks: Vec<Heard>,
        /// The reassignment the rows below belong to, while the sender floods them: until it
        /// has decided, then until every radio neighbour of that view acknowledged the decision
        /// (`decided`), at most a bounded time.
        pub view: Option<ViewTag>,
        /// Cost rows of `view` that the sender holds (its own and what flooding gave it) and
        /// that some UAV it may reach lacks, as far as it knows from their `held` and
        /// `decided` (all it holds when it knows nothing of them).
        pub rows: Vec<CostRow>,
        /// Which rows of `view` the sender holds: bit `i % 8` of byte `i / 8` for the `i`-th
        /// member of the view in ascending id order (empty without `view`). Its neighbours
        /// send it only the rows it lacks.
        pub held: Vec<u8>,
        /// The view whose assignment the sender has decided (it holds every row of it): the
        /// acknowledgement that lets its neighbours stop flooding those rows.
        pub decided: Option<ViewTag>,
        /// The sender is leaving the mission (fault beyond Omega-hat).
        pub leaving: bool,
        /// The sender is manoeuvring around an obstacle: its offset is off on purpose, so
        /// neighbours leave it out of their formation error until it hands back.
        pub avoiding: bool,
    }
}

impl agent_to_agent::Share {
    /// An empty share of UAV `from` to write or decode into: every field is overwritten before
    /// it is read.
    pub fn blank(from: UavId) -> Self {
        Self {
            from,
            tick: 0,
            offset: [0.0; 4],
            accel: None,
            target: None,
            incarnation: 0,
            heard_at: 0,
            heard_base: None,
            heard: Vec::new(),
            departed: Vec::new(),
            acks: Vec::new(),
            view: None,
            rows: Vec::new(),
            held: Vec::new(),
            decided: None,
            leaving: false,
            avoiding: false,
        }
    }
}

/// The plant's reports to the orchestrator.
pub mod plant_to_orchestrator {
    use super::*;

    /// Plant status.
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    pub enum Status {
        /// Every service of the run exists (the plant creates them all, so an agent killed
        /// while starting cannot leave one half-created); agents may be started.
        Created,
        /// Every agent reported ready; waiting for `Start`.
        Ready,
        /// The plant stopped before tick `tick` to let the orchestrator carry out scheduled
        /// process fault `index` (of the scenario's fault list).
        FaultDue {
            /// The tick about to be run.
            tick: u64,
            /// Index into `Scenario::all_faults()`.
            index: usize,
        },
        /// The mission ran to its end.
        Finished {
            /// Ticks integrated.
            ticks: u64,
        },
        /// The plant gave up.
        Aborted {
            /// Why.
            reason: String,
        },
    }
}

/// The orchestrator's instructions to the plant.
pub mod orchestrator_to_plant {
    use super::*;

    /// Control message.
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    pub enum Control {
        /// Start the mission (after `Ready`).
        Start,
        /// Fault `index` was carried out; `down` lists UAVs whose process is gone now, `up` those
        /// started again.
        FaultDone {
            /// Index of the fault.
            index: usize,
            /// UAVs whose process was killed.
            down: Vec<UavId>,
            /// UAVs whose process was (re)started and reported ready.
            up: Vec<UavId>,
        },
        /// A UAV's process died outside the schedule (killed by hand): stop waiting for it.
        Gone {
            /// Its id.
            uav: UavId,
            /// The pid of the process that died. A `Ready` it sent just before dying may be
            /// read after this message; with its pid it is known for a dead process's, not
            /// taken for a restart.
            pid: u32,
        },
        /// A UAV was started again by hand and is ready.
        Back {
            /// Its id.
            uav: UavId,
        },
        /// Stop now.
        Stop,
    }
}

#[cfg(test)]
mod tests {
    use super::agent_to_plant::AgentMsg;
    use super::*;

    #[test]
    fn a_message_round_trips() {
        let m = AgentMsg::Command { uav: UavId::new(3).expect("id"), tick: 42, u: [1.5, -2.0], leaving: false };
        let mut buf = Vec::new();
        encode_into(&m, &mut buf).expect("encodes");
        assert_eq!(decode::<AgentMsg>(&buf), Ok(m));
    }

    #[test]
    fn another_version_is_rejected() {
        let mut buf = Vec::new();
        encode_into(&AgentMsg::Ready { uav: UavId::new(1).expect("id"), pid: 9 }, &mut buf).expect("encodes");
        buf[0] ^= 0xff;
        assert!(matches!(decode::<AgentMsg>(&buf), Err(WireError::Version { .. })));
        assert_eq!(decode::<AgentMsg>(&buf[..1]), Err(WireError::TooShort(1)));
    }

    #[test]
    fn a_uav_id_of_zero_is_rejected_at_decode() {
        use super::orchestrator_to_plant::Control;
        // FaultDone { index: 0, down: [], up: [0] } encoded by hand: id 0 never decodes.
        let bytes = [WIRE_VERSION.to_le_bytes()[0], WIRE_VERSION.to_le_bytes()[1], 1, 0, 0, 1, 0];
        assert!(matches!(decode::<Control>(&bytes), Err(WireError::Body(_))));
        let ok = [WIRE_VERSION.to_le_bytes()[0], WIRE_VERSION.to_le_bytes()[1], 1, 0, 0, 1, 4];
        let four = UavId::new(4).expect("id");
        assert_eq!(decode::<Control>(&ok), Ok(Control::FaultDone { index: 0, down: vec![], up: vec![four] }));
    }

    #[test]
    fn garbage_never_panics() {
        use super::agent_to_agent::Share;
        use super::plant_to_agent::Sample;
        let mut x = 0x2545_f491_4f6c_dd1du64;
        for len in 0..300 {
            let bytes: Vec<u8> = (0..len)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    x as u8
                })
                .collect();
            let _ = decode::<Share>(&bytes);
            let _ = decode::<Sample>(&bytes);
            let _ = decode::<AgentMsg>(&bytes);
        }
    }

    #[test]
    fn trailing_bytes_are_rejected() {
        let mut buf = Vec::new();
        encode_into(&AgentMsg::Ready { uav: UavId::new(1).expect("id"), pid: 9 }, &mut buf).expect("encodes");
        buf.push(0);
        assert_eq!(decode::<AgentMsg>(&buf), Err(WireError::Trailing(1)));
    }
}
