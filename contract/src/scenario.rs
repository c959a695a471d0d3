//! The scenario model: what a mission file (TOML) may say. Its rules are in `validate.rs`, the
//! radio graph's measures in [`crate::radio`].
//!
//! [`Scenario::load`] parses a file with unknown keys rejected, then validates it; every error
//! names the file, the field (a path such as `links[2].until`) and the problem. A validated
//! [`Scenario`] is the whole mission, which only the plant and the orchestrator see. A UAV is
//! briefed with [`MissionPlan`], made by [`Scenario::plan`]: the formation, the gains, the base
//! functions and the sensor roles, but not the disturbance matrices kappa, the obstacles or the
//! fault schedule (the paper's agents do not know kappa; they estimate it).

use crate::basis::Basis;
use crate::ids::UavId;
use crate::radio::RadioGraph;
use crate::rng::SplitMix64;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::{Path, PathBuf};

/// Why a scenario could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read (missing, unreadable, not UTF-8 text).
    #[error("{file}: cannot read: {reason}")]
    Io {
        /// The file.
        file: PathBuf,
        /// What went wrong, in words (the OS error's kind).
        reason: String,
    },
    /// The file is not valid TOML for the model (unknown key, wrong type, missing field).
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: PathBuf,
        /// The parser's message, which names the key and the line.
        message: String,
    },
    /// The file parsed but a value is not acceptable.
    #[error("{file}: field `{field}`: {problem}")]
    Invalid {
        /// The file.
        file: PathBuf,
        /// Path of the offending field, e.g. `links[1].edges[0]`.
        field: String,
        /// What is wrong with it.
        problem: String,
    },
}

/// Which formation protocol the agents fly.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Protocol {
    /// Protocol 7 of the paper: adaptive coupling gain and disturbance/target estimation.
    #[default]
    Adaptive,
    /// The comparison of the paper's fig. 7b: fixed c = c0, no estimation.
    Static,
    /// Protocol 7 for sampled-data control at longer periods (`docs/CONTROL.md`): the adaptive
    /// laws normalised by `1 + 0.1 |theta|^2`.
    Robust,
}

/// The circular formation (eq. 6).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Formation {
    /// Circle radius R, metres.
    pub radius: f64,
    /// Angular velocity w, rad/s.
    pub omega: f64,
    /// At take-off the swarm agrees on its slots by the decentralized Hungarian algorithm
    /// (Algorithm 2 over the start positions) instead of flying slot i as UAV i. Off in the
    /// paper's missions; with many UAVs starting far from their circle it avoids paths that
    /// cross (a minimal sum of distances has no two straight paths crossing).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub assign_at_start: bool,
}

/// Controller design parameters (ARE 8 and protocol 7).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Gains {
    /// Diagonal of Q (4 entries, state order px, vx, py, vy).
    pub q: Vec<f64>,
    /// Diagonal of R (2 entries).
    pub r: Vec<f64>,
    /// rho_i of the coupling-gain law.
    pub rho: f64,
    /// tau_i of the target-input estimator.
    pub tau: f64,
    /// sigma_i of the disturbance estimator.
    pub sigma: f64,
    /// c_i(0).
    pub c0: f64,
    /// The protocol flown.
    pub protocol: Protocol,
    /// Robust protocol only: after a decision that moves its slot, each UAV also steers against
    /// the target estimate it holds for a while (docs/CONTROL.md, "Re-forming after a fault").
    /// False flies the consensus law alone, to compare; the other protocols have no such pin.
    pub reform_pin: bool,
}

impl Default for Gains {
    fn default() -> Self {
        Self {
            q: vec![1.0; 4],
            r: vec![1.0; 2],
            rho: 0.1,
            tau: 1.0,
            sigma: 1.0,
            c0: 1.0,
            protocol: Protocol::Adaptive,
            reform_pin: true,
        }
    }
}

/// The target (the fire, or a virtual point): x0' = A x0 + B kappa0 theta0(t).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    /// Initial state [px, vx, py, vy].
    pub x0: [f64; 4],
    /// Base functions theta0 (known to the agents).
    #[serde(default)]
    pub theta: Vec<Basis>,
    /// kappa0: 2 rows, one column per base function (known only to the plant).
    #[serde(default)]
    pub kappa: Vec<Vec<f64>>,
}

/// Base functions of the UAV disturbances, shared by every UAV (known to the agents).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Wind {
    /// theta_i.
    #[serde(default)]
    pub theta: Vec<Basis>,
}

/// One UAV of the mission.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UavSpec {
    /// 1-based id; the list must hold ids 1..=N in order.
    pub id: UavId,
    /// Initial position.
    pub p0: [f64; 2],
    /// Initial velocity.
    #[serde(default)]
    pub v0: [f64; 2],
    /// Disturbance matrix kappa_i: 2 rows, one column per wind base function (plant only).
    #[serde(default)]
    pub kappa: Vec<Vec<f64>>,
}

/// The radio topology over one time interval [from, until).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkInterval {
    /// Start of the interval, s.
    pub from: f64,
    /// End of the interval, s; the last interval may omit it (open to the end of the mission).
    #[serde(default)]
    pub until: Option<f64>,
    /// Undirected links between UAVs.
    pub edges: Vec<[UavId; 2]>,
    /// UAVs whose sensor sees the target in this interval (g_i = 1).
    pub pinned: Vec<UavId>,
    /// The graph of this interval leaves some UAV without a path to a pinned one on purpose
    /// (a partition study). Without it such an interval is refused: the formation protocol
    /// needs every UAV connected to the target's information (the paper's Theorem 1).
    #[serde(default)]
    pub partitioned: bool,
}

impl LinkInterval {
    /// The UAVs linked to `id` in this interval (each undirected edge counted from both ends).
    pub fn neighbours_of(&self, id: UavId) -> impl Iterator<Item = UavId> + '_ {
        self.edges.iter().filter_map(move |e| {
            if e[0] == id {
                Some(e[1])
            } else if e[1] == id {
                Some(e[0])
            } else {
                None
            }
        })
    }
}

/// A UAV carrying a backup target sensor: it pins itself once `covers` has left its view.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BackupSensor {
    /// The UAV carrying the backup sensor.
    pub uav: UavId,
    /// The UAV whose loss makes it pin itself.
    pub covers: UavId,
}

/// A fault the plant and orchestrator inject at a scheduled time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Fault {
    /// The UAV's process is killed (SIGKILL) at time `at`.
    Kill {
        /// Which UAV.
        uav: UavId,
        /// When, s.
        at: f64,
    },
    /// From time `at` the plant applies (1 - omega) u to the UAV (loss of effectiveness).
    Actuator {
        /// Which UAV.
        uav: UavId,
        /// When, s.
        at: f64,
        /// Loss of effectiveness, in [0, 1].
        omega: f64,
    },
    /// The radio link between two UAVs is down over [at, until).
    LinkCut {
        /// The two ends.
        edge: [UavId; 2],
        /// Start, s.
        at: f64,
        /// End, s.
        until: f64,
    },
    /// The UAV's process is frozen (SIGSTOP) at time `at` and resumed (SIGCONT) `seconds` later:
    /// wall-clock seconds in a multi-process run (the plant's tick deadline stands in for it
    /// meanwhile), simulated seconds in the in-process simulation.
    Freeze {
        /// Which UAV.
        uav: UavId,
        /// When, s.
        at: f64,
        /// How long, s.
        seconds: f64,
    },
    /// A killed UAV's process is started again at time `at`.
    Rejoin {
        /// Which UAV.
        uav: UavId,
        /// When, s.
        at: f64,
    },
    /// The UAV's autopilot dies at time `at` (MAVLink vehicles only): it sends nothing more,
    /// takes no setpoint, and its body comes down. Its agent is left without a vehicle.
    VehicleLost {
        /// Which UAV.
        uav: UavId,
        /// When, s.
        at: f64,
    },
}

impl Fault {
    /// When the fault strikes.
    pub fn at(&self) -> f64 {
        match self {
            Fault::Kill { at, .. }
            | Fault::Actuator { at, .. }
            | Fault::LinkCut { at, .. }
            | Fault::Freeze { at, .. }
            | Fault::Rejoin { at, .. }
            | Fault::VehicleLost { at, .. } => *at,
        }
    }
}

/// Random kills, drawn reproducibly from a seed (the ringN missions).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomKills {
    /// How many distinct UAVs are killed.
    pub count: usize,
    /// Kill times are uniform in [from, until).
    pub from: f64,
    /// See `from`.
    pub until: f64,
    /// PRNG seed.
    pub seed: u64,
    /// UAVs never drawn (e.g. the one that sees the target).
    #[serde(default)]
    pub spare: Vec<UavId>,
}

/// What the UAVs' sensors, radios and motors are like (absent: perfect, one period of radio
/// delay, unbounded acceleration).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Hardware {
    /// Standard deviation of the noise on a UAV's own position estimate, m (seeded, Gaussian).
    pub position_noise: f64,
    /// Standard deviation of the noise on its own velocity estimate, m/s.
    pub velocity_noise: f64,
    /// Seed of the noise.
    pub noise_seed: u64,
    /// Radio latency in control periods: a neighbour's share is heard this many periods after
    /// it was sent (1: the next period, the default). 0: neighbours exchange their states of
    /// the same instant before forming their commands (the paper's continuous-time information
    /// model), which costs a second hop per control period.
    pub delay_ticks: u64,
    /// Bound of the acceleration a UAV's motors deliver, m/s^2 (the command is saturated, with
    /// the adaptive states frozen while it is).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_accel: Option<f64>,
}

impl Default for Hardware {
    fn default() -> Self {
        Self { position_noise: 0.0, velocity_noise: 0.0, noise_seed: 0, delay_ticks: 1, max_accel: None }
    }
}

/// How the swarm detects and handles faults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaultTolerance {
    /// A neighbour silent for this long (simulated seconds) is declared lost.
    pub silence_timeout: f64,
    /// Omega-hat: an estimated loss of effectiveness above this makes a UAV leave.
    pub omega_threshold: f64,
}

impl Default for FaultTolerance {
    fn default() -> Self {
        Self { silence_timeout: 0.05, omega_threshold: 0.5 }
    }
}

/// What PX4 does when the offboard setpoints stop (`COM_OBL_RC_ACT`), as far as the simulated
/// vehicle flies it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "u8", into = "u8")]
pub enum OffboardLossAction {
    /// 0, "Position mode": holds its position (no pilot here to fly it).
    Position,
    /// 4, "Land mode".
    Land,
    /// 5, "Hold mode".
    Hold,
}

impl TryFrom<u8> for OffboardLossAction {
    type Error = String;
    fn try_from(v: u8) -> Result<Self, String> {
        match v {
            0 => Ok(Self::Position),
            4 => Ok(Self::Land),
            5 => Ok(Self::Hold),
            1..=3 | 6 | 7 => Err(format!(
                "COM_OBL_RC_ACT = {v} is a PX4 action the simulated vehicle does not fly (1 altitude, 2 manual, \
                 3 return, 6 terminate, 7 disarm): use 0 (position), 4 (land) or 5 (hold)"
            )),
            _ => Err(format!("COM_OBL_RC_ACT = {v} is not a PX4 value (0-7)")),
        }
    }
}

impl From<OffboardLossAction> for u8 {
    fn from(a: OffboardLossAction) -> u8 {
        match a {
            OffboardLossAction::Position => 0,
            OffboardLossAction::Land => 4,
            OffboardLossAction::Hold => 5,
        }
    }
}

/// The simulated autopilot of every UAV when a run flies MAVLink vehicles (`[vehicle]`): its
/// offboard rules, with PX4's parameter names where PX4 has one (docs/VEHICLES.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Vehicle {
    /// PX4 `COM_OF_LOSS_T`: setpoints silent this long (s) is an offboard loss.
    #[serde(rename = "COM_OF_LOSS_T")]
    pub com_of_loss_t: f64,
    /// PX4 `COM_OBL_RC_ACT`: what an offboard loss ends in (0 position, 4 land, 5 hold).
    #[serde(rename = "COM_OBL_RC_ACT")]
    pub com_obl_rc_act: OffboardLossAction,
    /// PX4 `COM_FAIL_ACT_T`: how long the vehicle holds after a loss before that action, s.
    #[serde(rename = "COM_FAIL_ACT_T")]
    pub com_fail_act_t: f64,
    /// How long setpoints must have streamed faster than 2 Hz before OFFBOARD is accepted, s.
    pub offboard_stream_s: f64,
    /// LOCAL_POSITION_NED messages per second.
    pub telemetry_hz: f64,
    /// HEARTBEAT messages per second.
    pub heartbeat_hz: f64,
    /// Flight altitude, m (the world is a plane: reported as z = -altitude, never changed).
    pub altitude: f64,
}

impl Default for Vehicle {
    fn default() -> Self {
        Self {
            com_of_loss_t: 1.0,
            com_obl_rc_act: OffboardLossAction::Land,
            com_fail_act_t: 5.0,
            offboard_stream_s: 1.0,
            telemetry_hz: 50.0,
            heartbeat_hz: 1.0,
            altitude: 10.0,
        }
    }
}

/// Collision-avoidance parameters (Algorithm 3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Avoidance {
    /// Safety-circle radius r around an obstacle centre, m.
    pub safety_radius: f64,
    /// Onboard sensing range, m.
    pub sensing_range: f64,
    /// Resolution triggers when TCPA is below this, s (geometric method; default 3).
    #[serde(default = "default_three")]
    pub tcpa_threshold: f64,
    /// Proportional-navigation constant (geometric method; default 3).
    #[serde(default = "default_three")]
    pub pn_gain: f64,
    /// Saturation of the avoidance acceleration, m/s^2.
    #[serde(default = "default_max_accel")]
    pub max_accel: f64,
    /// Which avoidance law: the paper's geometric Algorithm 3 (default) or reciprocal safety
    /// barriers (dense swarms with bounded motors; `tcpa_threshold` and `pn_gain` unused).
    #[serde(default)]
    pub method: AvoidanceMethod,
}

fn default_max_accel() -> f64 {
    20.0
}

fn default_three() -> f64 {
    3.0
}

/// The collision-avoidance law (`[avoidance] method`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AvoidanceMethod {
    /// Algorithm 3: CPA/TCPA trigger, tangent-point waypoint, proportional navigation.
    #[default]
    Geometric,
    /// Safety barrier certificates shared between the two UAVs of a pair.
    Barrier,
    /// Algorithm 3, its command then passed through the barrier's filter: the paper's
    /// manoeuvres, with the barrier's separation kept when several conflicts overlap.
    Shielded,
}

/// An obstacle: a circle, static, moving at constant velocity, or along waypoints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Obstacle {
    /// Position at t = 0 (or the first waypoint).
    pub pos: [f64; 2],
    /// Physical radius, m.
    pub radius: f64,
    /// Constant velocity (ignored when waypoints are given).
    #[serde(default)]
    pub vel: [f64; 2],
    /// Waypoints visited in order after `pos`, at `speed`; the obstacle stops at the last.
    #[serde(default)]
    pub waypoints: Vec<[f64; 2]>,
    /// Speed along the waypoints, m/s.
    #[serde(default)]
    pub speed: f64,
}

/// Which UAVs an expectation speaks of.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Who {
    /// The UAVs still in the mission at the end of the window.
    #[default]
    Survivors,
    /// Every UAV of the scenario.
    All,
}

/// A pass/fail check of the run, printed in the summary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Expectation {
    /// The max position error over [from, until) stays below `limit` for every UAV of `who`.
    MaxErrorBelow {
        /// Window start, s.
        from: f64,
        /// Window end, s.
        until: f64,
        /// Metres.
        limit: f64,
        /// Which UAVs.
        #[serde(default)]
        who: Who,
    },
    /// The max position error over [from, until) exceeds `limit` for some UAV (divergence).
    MaxErrorAbove {
        /// Window start, s.
        from: f64,
        /// Window end, s.
        until: f64,
        /// Metres.
        limit: f64,
    },
    /// No UAV comes closer than `limit` to any obstacle centre.
    MinObstacleDistance {
        /// Metres.
        limit: f64,
    },
    /// No two UAVs come closer than `limit` (optionally only from time `from`).
    MinUavDistance {
        /// Metres.
        limit: f64,
        /// Only samples at or after this time count, s.
        #[serde(default)]
        from: f64,
    },
    /// Over [from, until), samples of UAVs on the far half of the circle (bearing from the target
    /// more than 90 degrees from obstacle `obstacle`'s) have error below `limit`.
    FarSideErrorBelow {
        /// Window start, s.
        from: f64,
        /// Window end, s.
        until: f64,
        /// Metres.
        limit: f64,
        /// 0-based obstacle index.
        #[serde(default)]
        obstacle: usize,
    },
    /// Every membership change ends in one assignment all survivors agree on, optimal for the
    /// logged cost matrix, within `extra_rounds` rounds more than the graph diameter.
    AssignmentAgreed {
        /// Allowed rounds beyond the diameter.
        #[serde(default = "default_extra_rounds")]
        extra_rounds: u32,
    },
}

fn default_extra_rounds() -> u32 {
    2
}

/// Output settings of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Output {
    /// Period of `trajectory.csv` / `errors.csv` rows, simulated seconds.
    pub sample_period: f64,
    /// Whether each agent's telemetry lines also carry its command: the command sent and the
    /// protocol's command in its parts (docs/CONTROL.md). Off by default: they double the size
    /// of a run's logs.
    pub command_parts: bool,
}

impl Default for Output {
    fn default() -> Self {
        Self { sample_period: 0.01, command_parts: false }
    }
}

/// A mission file as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name (used in logs and the summary).
    pub name: String,
    /// One line for humans.
    #[serde(default)]
    pub description: String,
    /// Plant step (the world's integration step), s; also the control period unless
    /// `control_period` says otherwise.
    pub dt: f64,
    /// The agents' control period, s: an integer multiple of `dt`. Each agent computes once per
    /// period and the plant holds its command in between (zero-order hold). Default: `dt`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub control_period: Option<f64>,
    /// Mission length, s.
    pub duration: f64,
    /// The formation.
    pub formation: Formation,
    /// Controller gains.
    #[serde(default)]
    pub gains: Gains,
    /// The target.
    pub target: Target,
    /// Wind base functions.
    #[serde(default)]
    pub wind: Wind,
    /// The UAVs, ids 1..=N in order.
    pub uav: Vec<UavSpec>,
    /// Radio schedule, intervals tiling [0, duration).
    pub links: Vec<LinkInterval>,
    /// Backup target sensors.
    #[serde(default)]
    pub backup_sensor: Vec<BackupSensor>,
    /// Scheduled faults.
    #[serde(default)]
    pub faults: Vec<Fault>,
    /// Seeded random kills.
    #[serde(default)]
    pub random_kills: Option<RandomKills>,
    /// Fault detection settings.
    #[serde(default)]
    pub fault_tolerance: FaultTolerance,
    /// Sensor noise, radio latency, acceleration bound.
    #[serde(default)]
    pub hardware: Hardware,
    /// Collision avoidance (absent: off).
    #[serde(default)]
    pub avoidance: Option<Avoidance>,
    /// Obstacles.
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
    /// The simulated autopilots, when the run flies MAVLink vehicles (`--vehicles mavlink`).
    #[serde(default)]
    pub vehicle: Vehicle,
    /// Pass/fail checks.
    #[serde(default)]
    pub expect: Vec<Expectation>,
    /// Output settings.
    #[serde(default)]
    pub output: Output,
}

/// What a UAV is briefed with before take-off.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MissionPlan {
    /// Mission name.
    pub name: String,
    /// Control period, s.
    pub dt: f64,
    /// Mission length, s.
    pub duration: f64,
    /// Number of UAVs launched.
    pub n: usize,
    /// The formation.
    pub formation: Formation,
    /// Controller gains.
    pub gains: Gains,
    /// theta0.
    pub target_theta: Vec<Basis>,
    /// theta_i.
    pub wind_theta: Vec<Basis>,
    /// Backup sensors (who covers whom).
    pub backup_sensor: Vec<BackupSensor>,
    /// Fault detection settings.
    pub fault_tolerance: FaultTolerance,
    /// What its hardware is like (a UAV knows its own sensors' noise and motors' bound).
    pub hardware: Hardware,
    /// Collision avoidance.
    pub avoidance: Option<Avoidance>,
    /// Period of the run's recorded samples (trajectory.csv rows, and the brain's telemetry), s.
    pub sample_period: f64,
    /// Telemetry lines carry the command and its parts (`[output] command_parts`).
    pub command_parts: bool,
}

impl Scenario {
    /// Reads, parses and validates a mission file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
            file: path.to_path_buf(),
            reason: match e.kind() {
                std::io::ErrorKind::InvalidData => "it is not UTF-8 text (a binary file?)".to_string(),
                std::io::ErrorKind::NotFound => "no such file".to_string(),
                std::io::ErrorKind::IsADirectory => "it is a directory, not a mission file".to_string(),
                _ => e.to_string(),
            },
        })?;
        Self::from_toml(&text, path)
    }

    /// Parses and validates mission text; `file` names it in errors.
    pub fn from_toml(text: &str, file: &Path) -> Result<Self, ScenarioError> {
        let s: Scenario = toml::from_str(text).map_err(|e| {
            // One line: where (line and column from the error's span) and the parser's words.
            let at = e.span().map(|sp| {
                let before = &text[..unknown_key_at(text, sp.start, e.message()).unwrap_or(sp.start).min(text.len())];
                let line = before.matches('\n').count() + 1;
                let start = before.rfind('\n').map(|i| i + 1).unwrap_or(0);
                let col = before.len() - start + 1;
                let src = text[start..].lines().next().unwrap_or("").trim();
                format!("line {line}, column {col} (`{src}`): ")
            });
            ScenarioError::Parse {
                file: file.to_path_buf(),
                message: format!("{}{}", at.unwrap_or_default(), e.message().trim_end().replace('\n', " ")),
            }
        })?;
        s.validate(file)?;
        Ok(s)
    }

    /// Why this mission cannot fly without MAVLink vehicles (a `vehicle_lost` fault), if so.
    pub fn needs_vehicles(&self) -> Option<String> {
        self.faults.iter().enumerate().find_map(|(i, f)| match f {
            Fault::VehicleLost { uav, at } => Some(format!(
                "faults[{i}]: a vehicle_lost fault (UAV {uav} at {at} s) needs MAVLink vehicles \
                 (orchestrator run --vehicles mavlink)"
            )),
            _ => None,
        })
    }

    /// Number of UAVs.
    pub fn n(&self) -> usize {
        self.uav.len()
    }

    /// Plant steps per control period.
    pub fn control_every(&self) -> u64 {
        self.control_period.map(|c| (c / self.dt).round().max(1.0) as u64).unwrap_or(1)
    }

    /// The agents' control period, s (a whole number of plant steps).
    pub fn control_period(&self) -> f64 {
        self.control_every() as f64 * self.dt
    }

    /// Number of plant ticks in the mission.
    pub fn ticks(&self) -> u64 {
        (self.duration / self.dt).round() as u64
    }

    /// The tick at which something scheduled at time `t` happens (first tick with t_k >= t).
    pub fn tick_of(&self, t: f64) -> u64 {
        (t / self.dt - 1e-9).ceil().max(0.0) as u64
    }

    /// The radio interval in force at time t.
    pub fn links_at(&self, t: f64) -> &LinkInterval {
        &self.links[self.link_index_at(t)]
    }

    /// The index in `links` of the interval [`Scenario::links_at`] gives for `t`.
    pub fn link_index_at(&self, t: f64) -> usize {
        self.links.iter().rposition(|l| l.from <= t).unwrap_or(0)
    }

    /// How many subscribers a UAV's share channel admits: the most UAVs the radio schedule
    /// ever links one UAV to (over all intervals: only a scheduled neighbour opens a channel,
    /// and a frozen agent may hold one from an earlier interval), plus two for the ports of
    /// dead processes that are not yet cleaned up when their UAV's new process subscribes.
    /// iceoryx2 walks every subscriber slot of a channel on each publish and sets up every
    /// slot when a port opens, so this is sized to the schedule (6 at ring64 and ring128,
    /// whose UAVs have at most four neighbours) rather than to the swarm (n + 2, 130 at
    /// ring128).
    pub fn share_subscribers(&self) -> usize {
        let n = self.n();
        self.ever_linked().iter().map(Vec::len).max().unwrap_or(0).min(n.saturating_sub(1)) + 2
    }

    /// Per UAV (index K-1), the UAVs the radio schedule ever links it to, in id order: the
    /// share channels its agent may ever open (the Zenoh router's access control allows those
    /// and no others).
    pub fn ever_linked(&self) -> Vec<Vec<UavId>> {
        let n = self.n();
        let mut linked = vec![Vec::<UavId>::new(); n];
        for l in &self.links {
            for e in &l.edges {
                let (a, b) = (e[0], e[1]);
                if a == b || !a.in_mission(n) || !b.in_mission(n) {
                    continue;
                }
                for (x, y) in [(a, b), (b, a)] {
                    if !linked[x.index()].contains(&y) {
                        linked[x.index()].push(y);
                    }
                }
            }
        }
        for l in &mut linked {
            l.sort();
        }
        linked
    }

    /// The briefing a UAV gets.
    pub fn plan(&self) -> MissionPlan {
        MissionPlan {
            name: self.name.clone(),
            dt: self.control_period(),
            duration: self.duration,
            n: self.n(),
            formation: self.formation.clone(),
            gains: self.gains.clone(),
            target_theta: self.target.theta.clone(),
            wind_theta: self.wind.theta.clone(),
            backup_sensor: self.backup_sensor.clone(),
            fault_tolerance: self.fault_tolerance.clone(),
            hardware: self.hardware.clone(),
            avoidance: self.avoidance.clone(),
            sample_period: self.output.sample_period,
            command_parts: self.output.command_parts,
        }
    }

    /// Scheduled kills, including the seeded random ones, sorted by time.
    pub fn all_faults(&self) -> Vec<Fault> {
        let mut v = self.faults.clone();
        if let Some(rk) = &self.random_kills {
            let mut rng = SplitMix64(rk.seed);
            let mut pool: Vec<UavId> = UavId::all(self.n()).filter(|u| !rk.spare.contains(u)).collect();
            for _ in 0..rk.count.min(pool.len()) {
                let k = (rng.next_u64() % pool.len() as u64) as usize;
                let uav = pool.swap_remove(k);
                let u = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
                v.push(Fault::Kill { uav, at: rk.from + u * (rk.until - rk.from) });
            }
        }
        v.sort_by(|a, b| a.at().total_cmp(&b.at()));
        v
    }

    /// What is allowed but deserves a word: link cuts that partition the graph on purpose, and
    /// intervals marked `partitioned`. `check` and `run` print these.
    pub fn warnings(&self) -> Vec<String> {
        let n = self.n();
        let mut w = Vec::new();
        for (i, l) in self.links.iter().enumerate() {
            if l.partitioned {
                let off = RadioGraph::new(n, l, &[]).unreachable(&l.pinned);
                w.push(format!(
                    "links[{i}] is partitioned on purpose: UAVs {off:?} have no path to the target's information"
                ));
            }
        }
        for (i, f) in self.faults.iter().enumerate() {
            if let Fault::LinkCut { at, until, .. } = f {
                // Every link cut in force at `at`, against the topology of that moment.
                let off = RadioGraph::at(self, *at).unreachable(&self.links_at(*at).pinned);
                if !off.is_empty() {
                    let off: Vec<u16> = off.iter().map(|u| u.get()).collect();
                    w.push(format!(
                        "faults[{i}]: the link cuts in force over [{at}, {until}) s cut UAVs {off:?} off the target's information (a partition)"
                    ));
                }
            }
        }
        w
    }
}

impl fmt::Display for Protocol {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Protocol::Adaptive => "adaptive",
            Protocol::Static => "static",
            Protocol::Robust => "robust",
        })
    }
}

/// Where the key an "unknown field `X`" error names is written, when the parser's span points
/// at the header of the table it is in (it does inside an array of tables such as `[[faults]]`,
/// whose entries are tagged by `kind`): the byte offset of the first line of that table that
/// sets `X`, so the error names the typo's own line.
fn unknown_key_at(text: &str, span_start: usize, message: &str) -> Option<usize> {
    let key = message.strip_prefix("unknown field `")?.split('`').next()?;
    let line_start = text[..span_start.min(text.len())].rfind('\n').map(|i| i + 1).unwrap_or(0);
    let mut offset = line_start;
    for (k, line) in text[line_start..].split_inclusive('\n').enumerate() {
        let trimmed = line.trim_start();
        if k == 0 && !trimmed.starts_with('[') {
            return None;
        }
        if k > 0 && trimmed.starts_with('[') {
            return None;
        }
        let name = trimmed.split('=').next().unwrap_or("").trim().trim_matches('"');
        if k > 0 && trimmed.contains('=') && name == key {
            return Some(offset + (line.len() - trimmed.len()));
        }
        offset += line.len();
    }
    None
}

mod validate;

#[cfg(test)]
mod tests;
