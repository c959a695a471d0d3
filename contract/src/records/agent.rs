//! `agent-K.jsonl`: one UAV's log, as typed records ([`AgentEvent`] stamped into [`AgentLine`]).

use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::Path;

use super::RecordError;
use crate::ids::UavId;

/// The paper's three actuator-health cases (section 3.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Health {
    /// Omega = 0 (within tolerance).
    Nominal,
    /// 0 < Omega <= Omega-hat: keep flying with degraded performance.
    Degraded,
    /// Omega > Omega-hat: leave the mission and land.
    Failed,
}

/// What a collision-avoidance manoeuvre avoids.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Threat {
    /// A static obstacle (its `id` is the obstacle's index in the mission).
    Obstacle,
    /// Another UAV (its `id` is the UAV's).
    Uav,
}

/// JSON has no NaN or infinity: serde_json writes a non-finite float as `null` (a diverging
/// controller's gain, a forbidden pair's cost). The log is read back with `null` as NaN, so the
/// line stays readable and the value stays "not a number" rather than becoming a default.
mod nan_if_null {
    use serde::{Deserialize, Deserializer};

    fn or_nan(x: Option<f64>) -> f64 {
        x.unwrap_or(f64::NAN)
    }

    pub fn number<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Option::<f64>::deserialize(d).map(or_nan)
    }

    pub fn numbers<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        Ok(Vec::<Option<f64>>::deserialize(d)?.into_iter().map(or_nan).collect())
    }

    pub fn pair<'de, D: Deserializer<'de>>(d: D) -> Result<Option<[f64; 2]>, D::Error> {
        Ok(Option::<[Option<f64>; 2]>::deserialize(d)?.map(|[x, y]| [or_nan(x), or_nan(y)]))
    }

    pub fn rows<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Vec<f64>>, D::Error> {
        Ok(Vec::<Vec<Option<f64>>>::deserialize(d)?.into_iter().map(|r| r.into_iter().map(or_nan).collect()).collect())
    }
}

/// One event of `agent-K.jsonl`: what one UAV's brain (or its process adapter) decided or saw.
/// The brain returns these from every step; the agent writes them, stamped, as [`AgentLine`];
/// the analysis, the checker, the plots and `status` read them back as this type.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case", deny_unknown_fields)]
pub enum AgentEvent {
    /// Controller designed; first tick seen.
    Started {
        /// Incarnation.
        incarnation: u32,
        /// Slot flown.
        slot: u16,
        /// Slots in the formation.
        n: usize,
        /// ARE solution P (row-major).
        #[serde(deserialize_with = "nan_if_null::numbers")]
        p: Vec<f64>,
    },
    /// A UAV left the view (logged as `lost`: the line's `uav` is the logging UAV).
    NeighbourLost {
        /// Which.
        #[serde(rename = "lost")]
        uav: UavId,
        /// Last tick heard.
        last_heard: u64,
        /// Detected by this UAV's own timeout (else learnt by flooding).
        detected_here: bool,
    },
    /// A UAV (re)joined the view (logged as `joined`).
    Joined {
        /// Which.
        #[serde(rename = "joined")]
        uav: UavId,
        /// Its incarnation.
        incarnation: u32,
    },
    /// The membership view changed.
    Membership {
        /// Local epoch counter.
        epoch: u32,
        /// Members, ascending.
        members: Vec<UavId>,
        /// The view's agreed fault tick.
        fault_tick: u64,
        /// Several UAVs went silent together: as likely a cut through the graph (a partition:
        /// this component goes on alone, the others form their own) as several failures.
        partition_suspected: bool,
    },
    /// A reassignment was decided.
    Assignment {
        /// Local epoch counter.
        epoch: u32,
        /// Members in matrix row order.
        members: Vec<UavId>,
        /// Rows in member order, columns slots 1..=n.
        #[serde(deserialize_with = "nan_if_null::rows")]
        cost_matrix: Vec<Vec<f64>>,
        /// uav id -> slot.
        slots: BTreeMap<UavId, u16>,
        /// Total cost.
        #[serde(deserialize_with = "nan_if_null::number")]
        cost: f64,
        /// Message rounds since the reassignment started here.
        rounds: u64,
        /// Agreed fault tick.
        fault_tick: u64,
        /// Tick the reassignment started here.
        started_tick: u64,
    },
    /// The formation slot flown changed.
    Slot {
        /// Slot.
        slot: u16,
        /// Slots in the formation.
        n: usize,
    },
    /// Pinned to the target (g_i) changed.
    Pinned {
        /// Now pinned.
        pinned: bool,
        /// Why.
        reason: Cow<'static, str>,
    },
    /// Actuator health case changed.
    Health {
        /// The case.
        health: Health,
        /// Omega-hat.
        #[serde(deserialize_with = "nan_if_null::number")]
        omega: f64,
    },
    /// Leaving the mission.
    Leaving {
        /// Omega-hat at the decision.
        #[serde(deserialize_with = "nan_if_null::number")]
        omega: f64,
    },
    /// No fresh target information: holding station.
    HoldStation {
        /// True on entering, false on leaving.
        active: bool,
    },
    /// Declared departed by the others while alive: rejoining with a new incarnation.
    Reincarnated {
        /// New incarnation.
        incarnation: u32,
    },
    /// Avoidance started.
    AvoidanceStart {
        /// What is avoided.
        kind: Threat,
        /// Obstacle index or UAV id.
        id: u32,
        /// Closest approach distance predicted.
        #[serde(deserialize_with = "nan_if_null::number")]
        cpa_distance: f64,
        /// Time to closest approach.
        #[serde(deserialize_with = "nan_if_null::number")]
        tcpa: f64,
    },
    /// Avoidance ended.
    AvoidanceEnd {
        /// What is avoided.
        kind: Threat,
        /// Obstacle index or UAV id.
        id: u32,
        /// Minimum distance during the manoeuvre.
        #[serde(deserialize_with = "nan_if_null::number")]
        min_distance: f64,
    },
    /// The safety shield of `method = "shielded"` started changing Algorithm 3's command to
    /// keep this track's barrier (the pair could no longer stop closing before the safety
    /// distance): a conflict Algorithm 3's manoeuvre did not resolve, typically several at once.
    ShieldStart {
        /// What is kept away.
        kind: Threat,
        /// Obstacle index or UAV id.
        id: u32,
        /// Closest approach distance predicted at the current velocities.
        #[serde(deserialize_with = "nan_if_null::number")]
        cpa_distance: f64,
        /// Time to that closest approach.
        #[serde(deserialize_with = "nan_if_null::number")]
        tcpa: f64,
    },
    /// The shield let go of the track (its barrier held without changing the command for a
    /// while).
    ShieldEnd {
        /// What was kept away.
        kind: Threat,
        /// Obstacle index or UAV id.
        id: u32,
        /// Minimum distance while the shield held it.
        #[serde(deserialize_with = "nan_if_null::number")]
        min_distance: f64,
    },
    /// The mission ended with this UAV flying (the last line of its log).
    Stopped {
        /// Coupling gain c_i.
        #[serde(deserialize_with = "nan_if_null::number")]
        c: f64,
        /// Slot.
        slot: u16,
        /// Slots.
        n: usize,
    },
    /// The agent process found the plant gone (no sample for `silent_s`) and exits; `t` and
    /// `tick` are the last sample's.
    PlantGone {
        /// Wall time without a sample, s.
        #[serde(deserialize_with = "nan_if_null::number")]
        silent_s: f64,
    },
    /// The agent's MAVLink vehicle (`agent --vehicle`) is in a new flight mode or armed state, as
    /// its heartbeat says; `t` and `tick` are the last sample's (before the first: 0).
    Vehicle {
        /// PX4's name of the mode (`OFFBOARD`, `AUTO_LOITER`, ...).
        mode: String,
        /// Whether it is armed.
        armed: bool,
    },
    /// The command the agent handed its MAVLink vehicle's link at this tick (mission plane,
    /// east and north), which re-sends it as an acceleration setpoint until the next one.
    Setpoint {
        /// Acceleration, m/s^2.
        u: [f64; 2],
    },
    /// The agent's vehicle failed it (silent, refused a mode or arming, left OFFBOARD): the UAV
    /// leaves the mission as a crippled one does.
    VehicleFault {
        /// What happened, in words.
        reason: String,
    },
    /// A message that could not be decoded or was not its sender's to send (every one of the
    /// first 8 per channel, then every power of two); `t` and `tick` are the last sample's.
    BadMessage {
        /// The channel.
        channel: String,
        /// What was wrong.
        problem: String,
        /// How many so far on that channel.
        count: u64,
    },
    /// The controller's adaptive states, every `[output] sample_period` (as trajectory.csv).
    Telemetry {
        /// Coupling gain c_i.
        #[serde(deserialize_with = "nan_if_null::number")]
        c: f64,
        /// |xi_i|.
        #[serde(deserialize_with = "nan_if_null::number")]
        xi: f64,
        /// Omega-hat.
        #[serde(deserialize_with = "nan_if_null::number")]
        omega: f64,
        /// Slot.
        slot: u16,
        /// Slots.
        n: usize,
        /// With `[output] command_parts` (absent otherwise): the command sent, m/s^2 (x, y),
        /// the protocol's or avoidance's while avoiding, bounded by the motors' bound, ...
        #[serde(default, skip_serializing_if = "Option::is_none", deserialize_with = "nan_if_null::pair")]
        u: Option<[f64; 2]>,
        /// ... and the protocol's command in its parts, which add up to it: the feedback
        /// `c K xi`, ...
        #[serde(default, skip_serializing_if = "Option::is_none", deserialize_with = "nan_if_null::pair")]
        feedback: Option<[f64; 2]>,
        /// ... the feed-forward gamma_i of the slot flown, ...
        #[serde(default, skip_serializing_if = "Option::is_none", deserialize_with = "nan_if_null::pair")]
        feed_forward: Option<[f64; 2]>,
        /// ... and the target's input less the own disturbance as estimated (identified by the
        /// robust law, adapted by the paper's).
        #[serde(default, skip_serializing_if = "Option::is_none", deserialize_with = "nan_if_null::pair")]
        identified: Option<[f64; 2]>,
    },
}

impl AgentEvent {
    /// Its name in the log (`event`).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Started { .. } => "started",
            Self::NeighbourLost { .. } => "neighbour_lost",
            Self::Joined { .. } => "joined",
            Self::Membership { .. } => "membership",
            Self::Assignment { .. } => "assignment",
            Self::Slot { .. } => "slot",
            Self::Pinned { .. } => "pinned",
            Self::Health { .. } => "health",
            Self::Leaving { .. } => "leaving",
            Self::HoldStation { .. } => "hold_station",
            Self::Reincarnated { .. } => "reincarnated",
            Self::AvoidanceStart { .. } => "avoidance_start",
            Self::AvoidanceEnd { .. } => "avoidance_end",
            Self::ShieldStart { .. } => "shield_start",
            Self::ShieldEnd { .. } => "shield_end",
            Self::Stopped { .. } => "stopped",
            Self::PlantGone { .. } => "plant_gone",
            Self::BadMessage { .. } => "bad_message",
            Self::Telemetry { .. } => "telemetry",
            Self::Vehicle { .. } => "vehicle",
            Self::Setpoint { .. } => "setpoint",
            Self::VehicleFault { .. } => "vehicle_fault",
        }
    }

    /// The (slot, n) flown from this event on, for the events that say it.
    pub fn slot(&self) -> Option<(u16, usize)> {
        match self {
            Self::Started { slot, n, .. } | Self::Slot { slot, n } => Some((*slot, *n)),
            _ => None,
        }
    }
}

/// One line of `agent-K.jsonl`, as read back.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentLine {
    /// Simulated time, s (rounded to the nanosecond).
    pub t: f64,
    /// Control tick.
    pub tick: u64,
    /// The logging UAV.
    pub uav: UavId,
    /// What happened.
    #[serde(flatten)]
    pub event: AgentEvent,
}

/// One line of `agent-K.jsonl`, as written (borrowing the event: the same JSON as [`AgentLine`]).
#[derive(Serialize)]
pub struct AgentLineRef<'a> {
    /// Simulated time, s (rounded to the nanosecond: [`crate::jsonl::stamp`]).
    pub t: f64,
    /// Control tick.
    pub tick: u64,
    /// The logging UAV.
    pub uav: UavId,
    /// What happened.
    #[serde(flatten)]
    pub event: &'a AgentEvent,
}

impl AgentLineRef<'_> {
    /// The line's JSON appended to `out`: the bytes of its `Serialize` form. A telemetry line
    /// (nearly every line of a log) has its keys written as the constants they are and only
    /// its values through serde_json: the general form, an internally tagged enum flattened
    /// into the stamp, goes through serde's map serializer and escapes every key, which costs
    /// more than the rest of the line. A test holds both to the same bytes.
    pub fn write_json(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
        let AgentEvent::Telemetry { c, xi, omega, slot, n, u, feedback, feed_forward, identified } = *self.event else {
            return serde_json::to_writer(out, self);
        };
        out.extend_from_slice(b"{\"t\":");
        serde_json::to_writer(&mut *out, &self.t)?;
        out.extend_from_slice(b",\"tick\":");
        serde_json::to_writer(&mut *out, &self.tick)?;
        out.extend_from_slice(b",\"uav\":");
        serde_json::to_writer(&mut *out, &self.uav)?;
        out.extend_from_slice(b",\"event\":\"telemetry\",\"c\":");
        serde_json::to_writer(&mut *out, &c)?;
        out.extend_from_slice(b",\"xi\":");
        serde_json::to_writer(&mut *out, &xi)?;
        out.extend_from_slice(b",\"omega\":");
        serde_json::to_writer(&mut *out, &omega)?;
        out.extend_from_slice(b",\"slot\":");
        serde_json::to_writer(&mut *out, &slot)?;
        out.extend_from_slice(b",\"n\":");
        serde_json::to_writer(&mut *out, &n)?;
        for (key, v) in [
            (&b",\"u\":"[..], u),
            (b",\"feedback\":", feedback),
            (b",\"feed_forward\":", feed_forward),
            (b",\"identified\":", identified),
        ] {
            if let Some(v) = v {
                out.extend_from_slice(key);
                serde_json::to_writer(&mut *out, &v)?;
            }
        }
        out.push(b'}');
        Ok(())
    }
}

/// Parses one line of `agent-K.jsonl`; the error is the problem, without the place.
///
/// A telemetry line (nearly every line of a log: one per sample period) is tried first as a
/// plain struct: the general form, an internally tagged enum flattened into the stamp, has
/// serde buffer every field of every line before it reads them, which made reading the logs
/// back most of a simulation's analysis. Only a line that form takes whole is taken from it,
/// with the values the general form gives (a test compares both on written and damaged
/// lines); anything else, errors included, goes the general way.
pub fn parse_agent_line(line: &str) -> Result<AgentLine, String> {
    if line.contains("\"telemetry\"") {
        if let Ok(l) = serde_json::from_str::<TelemetryLine>(line) {
            let TelemetryLine {
                t,
                tick,
                uav,
                event: TelemetryTag::Telemetry,
                c,
                xi,
                omega,
                slot,
                n,
                u,
                feedback,
                feed_forward,
                identified,
            } = l;
            let event = AgentEvent::Telemetry { c, xi, omega, slot, n, u, feedback, feed_forward, identified };
            return Ok(AgentLine { t, tick, uav, event });
        }
    }
    serde_json::from_str(line).map_err(|e| e.to_string())
}

/// [`parse_agent_line`]'s form of a telemetry line: [`AgentLine`] with
/// [`AgentEvent::Telemetry`], field for field.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TelemetryLine {
    t: f64,
    tick: u64,
    uav: UavId,
    event: TelemetryTag,
    #[serde(deserialize_with = "nan_if_null::number")]
    c: f64,
    #[serde(deserialize_with = "nan_if_null::number")]
    xi: f64,
    #[serde(deserialize_with = "nan_if_null::number")]
    omega: f64,
    slot: u16,
    n: usize,
    #[serde(default, deserialize_with = "nan_if_null::pair")]
    u: Option<[f64; 2]>,
    #[serde(default, deserialize_with = "nan_if_null::pair")]
    feedback: Option<[f64; 2]>,
    #[serde(default, deserialize_with = "nan_if_null::pair")]
    feed_forward: Option<[f64; 2]>,
    #[serde(default, deserialize_with = "nan_if_null::pair")]
    identified: Option<[f64; 2]>,
}

#[derive(Deserialize)]
#[serde(rename_all = "snake_case")]
enum TelemetryTag {
    Telemetry,
}

/// Reads `agent-K.jsonl` (None when absent). Every line must be an [`AgentLine`]; one that is
/// not is an error naming the file and line.
pub fn read_agent_log(path: &Path) -> Result<Option<Vec<AgentLine>>, RecordError> {
    super::read_jsonl(path, parse_agent_line)
}

/// Writes every event of one step of UAV `uav` as its log lines (time, tick and id stamped on
/// each), one whole line per write: what an agent process and `simulate` both log.
pub fn write_agent_events(
    log: &mut crate::jsonl::JsonlLog,
    uav: UavId,
    tick: u64,
    t: f64,
    events: &[AgentEvent],
) -> std::io::Result<()> {
    for event in events {
        let line = AgentLineRef { t: crate::jsonl::stamp(t), tick, uav, event };
        log.write_with(|out| line.write_json(out))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_is_written_with_the_bytes_of_its_serialize_form() {
        let mut rng = crate::rng::SplitMix64(9);
        let x = |rng: &mut crate::rng::SplitMix64| match rng.next_u64() % 8 {
            0 => f64::NAN,
            1 => 0.0,
            2 => -0.0,
            3 => f64::NEG_INFINITY,
            _ => f64::from_bits(rng.next_u64() >> 2) * if rng.next_u64().is_multiple_of(2) { 1.0 } else { -1.0 },
        };
        let mut out = Vec::new();
        for k in 0..2_000u64 {
            let event = match k % 4 {
                0 => AgentEvent::Pinned { pinned: k % 8 == 0, reason: "scheduled".into() },
                _ => AgentEvent::Telemetry {
                    c: x(&mut rng),
                    xi: x(&mut rng),
                    omega: x(&mut rng),
                    slot: rng.next_u64() as u16,
                    n: (rng.next_u64() % 1_000) as usize,
                    u: (k % 3 != 0).then(|| [x(&mut rng), x(&mut rng)]),
                    feedback: (k % 3 != 0).then(|| [x(&mut rng), x(&mut rng)]),
                    feed_forward: (k % 3 != 0).then(|| [x(&mut rng), x(&mut rng)]),
                    identified: (k % 3 != 0).then(|| [x(&mut rng), x(&mut rng)]),
                },
            };
            let line = AgentLineRef {
                t: x(&mut rng),
                tick: rng.next_u64() >> (k % 64),
                uav: UavId::lit((k % 300 + 1) as u16),
                event: &event,
            };
            out.clear();
            out.extend_from_slice(b"kept ");
            line.write_json(&mut out).expect("json");
            assert_eq!(&out[..5], b"kept ", "appends");
            assert_eq!(std::str::from_utf8(&out[5..]).expect("utf-8"), serde_json::to_string(&line).expect("json"));
        }
    }

    #[test]
    fn a_telemetry_line_reads_as_the_general_form_reads_it() {
        let general = |line: &str| serde_json::from_str::<AgentLine>(line).map_err(|e| e.to_string());
        // Values compared as JSON, where NaN (written as null) equals itself.
        let text =
            |r: &Result<AgentLine, String>| r.as_ref().map(|l| serde_json::to_string(l).unwrap()).map_err(Clone::clone);
        let mut rng = crate::rng::SplitMix64(7);
        let mut lines = Vec::new();
        for k in 0..300u64 {
            let x = |rng: &mut crate::rng::SplitMix64| match rng.next_u64() % 8 {
                0 => f64::NAN,
                1 => 0.0,
                2 => -0.0,
                _ => f64::from_bits(rng.next_u64() >> 2) * if rng.next_u64().is_multiple_of(2) { 1.0 } else { -1.0 },
            };
            let event = AgentEvent::Telemetry {
                c: x(&mut rng),
                xi: x(&mut rng),
                omega: x(&mut rng),
                slot: (rng.next_u64() % 70_000) as u16,
                n: (rng.next_u64() % 200) as usize,
                u: (k % 3 != 0).then(|| [x(&mut rng), x(&mut rng)]),
                feedback: (k % 3 != 0).then(|| [x(&mut rng), x(&mut rng)]),
                feed_forward: (k % 3 != 0).then(|| [x(&mut rng), x(&mut rng)]),
                identified: (k % 3 != 0).then(|| [x(&mut rng), x(&mut rng)]),
            };
            let t = crate::jsonl::stamp(k as f64 * 0.01);
            lines.push(serde_json::to_string(&AgentLineRef { t, tick: k, uav: UavId::lit(3), event: &event }).unwrap());
        }
        let written = lines.clone();
        for l in &written {
            // Reordered, extended, duplicated, truncated, retyped, renamed.
            lines.push(l.replacen(r#"{"t":"#, r#"{"zz":1,"t":"#, 1));
            lines.push(l.replacen(r#""slot":"#, r#""slot":1,"slot":"#, 1));
            lines.push(l.replacen(r#""n":"#, r#""n":-"#, 1));
            lines.push(l.replacen(r#""tick":"#, r#""tick":0.5,"x":"#, 1));
            lines.push(l.replacen(r#""uav":3"#, r#""uav":0"#, 1));
            lines.push(l.replacen(r#""c":"#, r#""c":"1","q":"#, 1));
            lines.push(l.replacen(r#""telemetry""#, r#""telemetry2""#, 1));
            lines.push(l.replacen(r#""event":"telemetry","#, "", 1) + r#","event":"telemetry"}"#);
            lines.push(l[..l.len() / 2].to_string());
            // Without the command's parts.
            if let Some(i) = l.find(r#","u":"#) {
                lines.push(l[..i].to_string() + "}");
            }
            lines.push(l.replacen(r#""u":["#, r#""u":null,"v":["#, 1));
            lines.push(l.replacen(r#""feedback":["#, r#""feedback":[1,"#, 1));
            lines.push(l.replacen(r#""u":["#, r#""u":"#, 1));
            let fields: Vec<&str> = l.trim_matches(|c| c == '{' || c == '}').split(',').collect();
            lines.push(format!("{{{}}}", fields.iter().rev().copied().collect::<Vec<_>>().join(",")));
        }
        let mut fast = 0;
        for l in &lines {
            let (ours, theirs) = (parse_agent_line(l), general(l));
            assert_eq!(text(&ours), text(&theirs), "{l}");
            fast += usize::from(ours.is_ok());
        }
        assert!(fast >= written.len() * 2, "written and reordered lines read: {fast}");
    }

    #[test]
    fn an_agent_line_is_written_and_read_as_the_same_json() {
        let event = AgentEvent::AvoidanceStart { kind: Threat::Uav, id: 3, cpa_distance: 0.5, tcpa: 1.25 };
        let text = serde_json::to_string(&AgentLineRef { t: 12.5, tick: 1250, uav: UavId::lit(2), event: &event })
            .expect("json");
        assert_eq!(
            text,
            r#"{"t":12.5,"tick":1250,"uav":2,"event":"avoidance_start","kind":"uav","id":3,"cpa_distance":0.5,"tcpa":1.25}"#
        );
        let back = parse_agent_line(&text).expect("back");
        assert_eq!(back.event, event);
        assert_eq!(back.event.name(), "avoidance_start");
        let lost = parse_agent_line(
            r#"{"t":50.049,"tick":5049,"uav":1,"event":"neighbour_lost","lost":6,"last_heard":4999,"detected_here":true}"#,
        )
        .expect("lost");
        assert!(matches!(lost.event, AgentEvent::NeighbourLost { uav, detected_here: true, .. } if uav.get() == 6));
        let slots = BTreeMap::from([(UavId::lit(1), 2u16)]);
        let a = AgentEvent::Assignment {
            epoch: 1,
            members: vec![UavId::lit(1)],
            cost_matrix: vec![vec![0.5]],
            slots,
            cost: 0.5,
            rounds: 2,
            fault_tick: 10,
            started_tick: 11,
        };
        let text =
            serde_json::to_string(&AgentLineRef { t: 1.0, tick: 100, uav: UavId::lit(1), event: &a }).expect("json");
        assert!(text.contains(r#""slots":{"1":2}"#), "{text}");
        assert_eq!(parse_agent_line(&text).expect("assignment").event, a);
    }

    #[test]
    fn a_diverged_value_logged_as_null_reads_back_as_nan() {
        let event = AgentEvent::Telemetry {
            c: f64::INFINITY,
            xi: f64::NAN,
            omega: 0.25,
            slot: 1,
            n: 6,
            u: Some([f64::NAN, 1.5]),
            feedback: Some([1.0, 0.5]),
            feed_forward: None,
            identified: Some([f64::NEG_INFINITY, 0.0]),
        };
        let text = serde_json::to_string(&AgentLineRef { t: 9.0, tick: 900, uav: UavId::lit(1), event: &event })
            .expect("json");
        assert!(text.contains(r#""c":null,"xi":null"#) && text.contains(r#""u":[null,1.5]"#), "{text}");
        match parse_agent_line(&text).expect("readable").event {
            AgentEvent::Telemetry { c, xi, omega, u: Some(u), feed_forward: None, identified: Some(id), .. } => {
                assert!(c.is_nan() && xi.is_nan() && omega == 0.25 && u[0].is_nan() && u[1] == 1.5);
                assert!(id[0].is_nan() && id[1] == 0.0);
            }
            e => panic!("{e:?}"),
        }
        // A line without the command (not asked for, or written before it was logged) reads.
        let old = r#"{"t":9.0,"tick":900,"uav":1,"event":"telemetry","c":2.0,"xi":0.5,"omega":1.0,"slot":1,"n":6}"#;
        match parse_agent_line(old).expect("an older line").event {
            AgentEvent::Telemetry { c, u: None, feedback: None, feed_forward: None, identified: None, .. } => {
                assert_eq!(c, 2.0)
            }
            e => panic!("{e:?}"),
        }
        let a = r#"{"t":1.0,"tick":1,"uav":1,"event":"assignment","epoch":1,"members":[1,2],"cost_matrix":[[0.5,null],[1.0,2.0]],"slots":{"1":1,"2":2},"cost":2.5,"rounds":1,"fault_tick":0,"started_tick":0}"#;
        match parse_agent_line(a).expect("readable").event {
            AgentEvent::Assignment { cost_matrix, .. } => {
                assert!(cost_matrix[0][1].is_nan() && cost_matrix[1][1] == 2.0)
            }
            e => panic!("{e:?}"),
        }
    }

    #[test]
    fn a_line_that_is_not_an_agent_event_is_refused_with_its_reason() {
        for (line, why) in [
            (r#"{"t":1.0,"tick":1,"uav":1,"event":"teleported"}"#, "unknown variant"),
            (r#"{"t":1.0,"tick":1,"uav":0,"event":"slot","slot":1,"n":6}"#, ""),
            (r#"{"t":1.0,"tick":1,"uav":1,"event":"slot","slot":1}"#, "missing field `n`"),
            (r#"{"tick":1,"uav":1,"event":"slot","slot":1,"n":6}"#, "missing field `t`"),
            (r#"{"t":1.0,"tick":1,"uav":1,"event":"slot","slot":1,"n":6,"x":1}"#, "unknown field"),
        ] {
            let e = parse_agent_line(line).expect_err(line);
            assert!(e.contains(why), "{line}: {e}");
        }
        let dir = std::env::temp_dir().join(format!("uav-agent-log-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("agent-1.jsonl");
        std::fs::write(&path, "{\"t\":0.0,\"tick\":0,\"uav\":1,\"event\":\"slot\",\"slot\":1,\"n\":6}\n{not json\n")
            .expect("write");
        let e = read_agent_log(&path).expect_err("bad line").to_string();
        assert!(e.contains("agent-1.jsonl") && e.contains("line 2"), "{e}");
        assert!(read_agent_log(&dir.join("agent-9.jsonl")).expect("absent").is_none());
        std::fs::remove_dir_all(&dir).ok();
    }
}
