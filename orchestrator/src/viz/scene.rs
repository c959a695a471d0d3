//! A run as Foxglove topics, shared by the MCAP recording and the live server.
//!
//! [`Topics`] owns one channel per topic on an explicit [`Context`] (never the SDK's global
//! one, so two recordings in one process never mix), and turns run data into messages:
//!
//! | topic | schema | one message per |
//! | --- | --- | --- |
//! | `/scene` | `foxglove.SceneUpdate` | sample time: UAV spheres with labels, the fire, obstacles, the formation circle (a faint disk), radio links (grey lines) and target sensing (red lines) |
//! | `/uavs` | `foxglove.PosesInFrame` | sample time: every flying UAV, heading along its velocity |
//! | `/target` | `foxglove.PoseInFrame` | target row of `trajectory.csv` |
//! | `/uav/K/tracking_error` | `trackingerror.TrackingError` | `errors.csv` row of UAV K (`pos_err_m`) |
//! | `/uav/K/telemetry` | `telemetry.Telemetry` | `telemetry` line of UAV K (`c`, `xi`, `omega`, `slot`, `n`; the magnitudes of `u`, `feedback`, `feed_forward`, `identified`, NaN without `[output] command_parts`) |
//! | `/events` | `foxglove.Log` | other log line: faults, membership, assignments, avoidance, ... |
//!
//! Message times are simulated time (nanoseconds from 0), in the frame `world` (metres, z up,
//! the mission plane at z = 0).

use crate::viz::data::{radio_at, Event, Row, Source};
use foxglove::messages::{
    line_primitive, log, Color, CylinderPrimitive, LinePrimitive, Log, Point3, Pose, PoseInFrame, PosesInFrame,
    Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, TextPrimitive, Timestamp, Vector3,
};
use foxglove::{Channel, Context};
use std::collections::BTreeMap;
use std::sync::Arc;
use uav_contract::records::AgentEvent;
use uav_contract::scenario::{Fault, Scenario};
use uav_world::World;

/// The frame every message is in.
pub const FRAME: &str = "world";

/// One UAV's tracking error (plot `/uav/K/tracking_error.pos_err_m`).
#[derive(foxglove::Encode, Clone, Copy, Debug)]
pub struct TrackingError {
    /// The UAV.
    pub uav: u32,
    /// |p_i - p_0 - f_i|, m.
    pub pos_err_m: f64,
}

/// One UAV's `telemetry` line (plot `/uav/K/telemetry.c`).
#[derive(foxglove::Encode, Clone, Copy, Debug)]
pub struct Telemetry {
    /// The UAV.
    pub uav: u32,
    /// Adaptive coupling gain c_i.
    pub c: f64,
    /// Adaptive state xi_i.
    pub xi: f64,
    /// Estimated loss of effectiveness Omega_i.
    pub omega: f64,
    /// Slot flown (1-based).
    pub slot: u32,
    /// Slots in the formation.
    pub n: u32,
    /// |u|, the command sent, m/s^2.
    pub u: f64,
    /// |c K xi|, the protocol's feedback, m/s^2.
    pub feedback: f64,
    /// |gamma_i|, its feed-forward, m/s^2.
    pub feed_forward: f64,
    /// The magnitude of its identified (robust) or adapted (the paper's law) target input less
    /// disturbance, m/s^2.
    pub identified: f64,
}

/// Nanoseconds of simulated time `t` (s); negative or non-finite times clamp to 0.
pub fn nanos(t: f64) -> u64 {
    if t.is_finite() && t > 0.0 {
        (t * 1e9).round() as u64
    } else {
        0
    }
}

fn stamp(t: f64) -> Option<Timestamp> {
    let ns = nanos(t);
    Some(Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32))
}

fn rgba(c: (u8, u8, u8), a: f64) -> Option<Color> {
    Some(Color { r: c.0 as f64 / 255.0, g: c.1 as f64 / 255.0, b: c.2 as f64 / 255.0, a })
}

fn pose(p: [f64; 2], yaw: f64) -> Option<Pose> {
    let (s, c) = (yaw / 2.0).sin_cos();
    Some(Pose {
        position: Some(Vector3 { x: p[0], y: p[1], z: 0.0 }),
        orientation: Some(Quaternion { x: 0.0, y: 0.0, z: s, w: c }),
    })
}

fn heading(v: [f64; 2]) -> f64 {
    if v[0] == 0.0 && v[1] == 0.0 {
        0.0
    } else {
        v[1].atan2(v[0])
    }
}

fn point(p: [f64; 2]) -> Point3 {
    Point3 { x: p[0], y: p[1], z: 0.0 }
}

fn line(kind: line_primitive::Type, points: Vec<Point3>, colour: Option<Color>, thickness: f64) -> LinePrimitive {
    LinePrimitive {
        r#type: kind as i32,
        pose: pose([0.0, 0.0], 0.0),
        thickness,
        scale_invariant: true,
        points,
        color: colour,
        ..Default::default()
    }
}

fn entity(t: f64, id: String) -> SceneEntity {
    SceneEntity { timestamp: stamp(t), frame_id: FRAME.into(), id, ..Default::default() }
}

const UAV_RGB: [(u8, u8, u8); 9] = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
];

/// Every channel of a run, on one context.
pub struct Topics {
    scenario: Scenario,
    faults: Vec<Fault>,
    scene: Channel<SceneUpdate>,
    uavs: Channel<PosesInFrame>,
    target: Channel<PoseInFrame>,
    events: Channel<Log>,
    errors: BTreeMap<u16, Channel<TrackingError>>,
    telemetry: BTreeMap<u16, Channel<Telemetry>>,
}

impl Topics {
    /// Creates every channel of a run of `scenario` on `ctx`.
    pub fn new(ctx: &Arc<Context>, scenario: &Scenario) -> Self {
        let ids = 1..=scenario.n() as u16;
        Self {
            scenario: scenario.clone(),
            faults: scenario.all_faults(),
            scene: ctx.channel_builder("/scene").build(),
            uavs: ctx.channel_builder("/uavs").build(),
            target: ctx.channel_builder("/target").build(),
            events: ctx.channel_builder("/events").build(),
            errors: ids.clone().map(|u| (u, ctx.channel_builder(format!("/uav/{u}/tracking_error")).build())).collect(),
            telemetry: ids.map(|u| (u, ctx.channel_builder(format!("/uav/{u}/telemetry")).build())).collect(),
        }
    }

    /// Logs the scene, the UAV poses and the target pose of one sample time; `rows` are the
    /// bodies sampled at `t` (uav 0 the target).
    pub fn frame(&self, t: f64, rows: &[Row]) {
        let ns = nanos(t);
        let target = rows.iter().find(|r| r.uav == 0);
        let flying: BTreeMap<u16, &Row> = rows.iter().filter(|r| r.uav != 0).map(|r| (r.uav, r)).collect();
        if let Some(r) = target {
            self.target.log_with_time(
                &PoseInFrame { timestamp: stamp(t), frame_id: FRAME.into(), pose: pose(r.p, heading(r.v)) },
                ns,
            );
        }
        let poses = flying.values().filter_map(|r| pose(r.p, heading(r.v))).collect();
        self.uavs.log_with_time(&PosesInFrame { timestamp: stamp(t), frame_id: FRAME.into(), poses }, ns);
        self.scene.log_with_time(&self.scene_at(t, target, &flying), ns);
    }

    fn scene_at(&self, t: f64, target: Option<&Row>, flying: &BTreeMap<u16, &Row>) -> SceneUpdate {
        let mut entities = Vec::with_capacity(flying.len() + 4);
        for (u, r) in flying {
            let mut e = entity(t, format!("uav/{u}"));
            let c = UAV_RGB[(*u as usize).saturating_sub(1) % UAV_RGB.len()];
            let size = Some(Vector3 { x: 1.0, y: 1.0, z: 1.0 });
            e.spheres.push(SpherePrimitive { pose: pose(r.p, 0.0), size, color: rgba(c, 1.0) });
            e.texts.push(TextPrimitive {
                pose: pose([r.p[0], r.p[1] + 1.2], 0.0),
                billboard: true,
                font_size: 14.0,
                scale_invariant: true,
                color: rgba((20, 20, 20), 1.0),
                text: format!("UAV {u}"),
            });
            entities.push(e);
        }
        let radio = radio_at(&self.scenario, &self.faults, t);
        let mut links = entity(t, "radio".into());
        let ends: Vec<Point3> = radio
            .edges
            .iter()
            .filter_map(|e| Some([point(flying.get(&e[0])?.p), point(flying.get(&e[1])?.p)]))
            .flatten()
            .collect();
        links.lines.push(line(line_primitive::Type::LineList, ends, rgba((90, 90, 90), 0.9), 2.0));
        if let Some(tr) = target {
            let mut fire = entity(t, "target".into());
            fire.cylinders.push(CylinderPrimitive {
                pose: pose(tr.p, 0.0),
                size: Some(Vector3 { x: 1.5, y: 1.5, z: 0.3 }),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: rgba((214, 39, 40), 1.0),
            });
            // The formation circle as a faint disk of radius R (a ring would cost 64 points a frame).
            let d = 2.0 * self.scenario.formation.radius;
            fire.cylinders.push(CylinderPrimitive {
                pose: pose([tr.p[0], tr.p[1]], 0.0),
                size: Some(Vector3 { x: d, y: d, z: 0.02 }),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: rgba((160, 160, 160), 0.15),
            });
            entities.push(fire);
            let sensing =
                radio.pinned.iter().filter_map(|u| flying.get(u)).flat_map(|r| [point(tr.p), point(r.p)]).collect();
            links.lines.push(line(line_primitive::Type::LineList, sensing, rgba((214, 39, 40), 0.8), 1.5));
        }
        entities.push(links);
        for (k, o) in self.scenario.obstacles.iter().enumerate() {
            let mut e = entity(t, format!("obstacle/{k}"));
            e.cylinders.push(CylinderPrimitive {
                pose: pose(World::obstacle_at(o, t).0, 0.0),
                size: Some(Vector3 { x: 2.0 * o.radius, y: 2.0 * o.radius, z: 2.0 }),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: rgba((120, 120, 120), 0.9),
            });
            entities.push(e);
        }
        SceneUpdate { deletions: Vec::new(), entities }
    }

    /// Logs one tracking error sample.
    pub fn error(&self, t: f64, uav: u16, pos_err_m: f64) {
        if let Some(ch) = self.errors.get(&uav) {
            ch.log_with_time(&TrackingError { uav: uav as u32, pos_err_m }, nanos(t));
        }
    }

    /// Logs one log line: `telemetry` to its UAV's topic, everything else to `/events`.
    pub fn event(&self, e: &Event) {
        let ns = nanos(e.t);
        if let Some((uav, &AgentEvent::Telemetry { c, xi, omega, slot, n, u, feedback, feed_forward, identified })) =
            e.agent()
        {
            if let Some(ch) = self.telemetry.get(&uav) {
                let norm = |v: Option<[f64; 2]>| v.map_or(f64::NAN, |v| v[0].hypot(v[1]));
                let m = Telemetry {
                    uav: uav as u32,
                    c,
                    xi,
                    omega,
                    slot: slot.into(),
                    n: n as u32,
                    u: norm(u),
                    feedback: norm(feedback),
                    feed_forward: norm(feed_forward),
                    identified: norm(identified),
                };
                ch.log_with_time(&m, ns);
            }
            return;
        }
        self.events.log_with_time(&log_of(e), ns);
    }
}

/// The `foxglove.Log` of a log line: level by kind, the fields as compact JSON.
pub fn log_of(e: &Event) -> Log {
    let level = match e.kind() {
        "fault"
        | "agent_down"
        | "neighbour_lost"
        | "partition_suspected"
        | "deadline_missed"
        | "vehicle_failsafe"
        | "vehicle_lost"
        | "vehicle_refused"
        | "vehicle_fault" => log::Level::Warning,
        "aborted" => log::Level::Error,
        "avoidance_start" | "avoidance_end" | "progress" | "setpoint" => log::Level::Debug,
        _ => log::Level::Info,
    };
    let mut fields = e.fields();
    if let Some(m) = fields.as_object_mut() {
        m.remove("p"); // the ARE solution of `started`: noise in a log view
    }
    let (name, file) = match e.source {
        Source::Plant => ("plant".to_string(), "plant.jsonl".to_string()),
        Source::Agent(u) => (format!("uav-{u}"), format!("agent-{u}.jsonl")),
        Source::Schedule => ("schedule".to_string(), "the mission file".to_string()),
    };
    Log { timestamp: stamp(e.t), level: level as i32, message: format!("{}: {fields}", e.kind()), name, file, line: 0 }
}
