//! The scenario model: what a mission file (TOML) may say, and how it is checked.
//!
//! [`Scenario::load`] parses a file with unknown keys rejected, then validates it; every error
//! names the file, the field (a path such as `links[2].until`) and the problem. A validated
//! [`Scenario`] is the whole mission, which only the plant and the orchestrator see. A UAV is
//! briefed with [`MissionPlan`], made by [`Scenario::plan`]: the formation, the gains, the base
//! functions and the sensor roles, but not the disturbance matrices kappa, the obstacles or the
//! fault schedule (the paper's agents do not know kappa; they estimate it).

use crate::basis::Basis;
use crate::ids::UavId;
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
}

impl Default for Gains {
    fn default() -> Self {
        Self { q: vec![1.0; 4], r: vec![1.0; 2], rho: 0.1, tau: 1.0, sigma: 1.0, c0: 1.0, protocol: Protocol::Adaptive }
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
    /// UAVs of 1..=n with no path to a pinned UAV over this interval's links, leaving out the
    /// links in `cut`.
    pub fn unreachable(&self, n: usize, cut: &[[UavId; 2]]) -> Vec<UavId> {
        let mut reached = vec![false; n];
        let mut queue: Vec<UavId> = self.pinned.iter().copied().filter(|p| p.in_mission(n)).collect();
        for p in &queue {
            reached[p.index()] = true;
        }
        let is_cut = |a: UavId, b: UavId| cut.iter().any(|c| (c[0] == a && c[1] == b) || (c[0] == b && c[1] == a));
        while let Some(u) = queue.pop() {
            for v in self.neighbours_of(u) {
                if v.in_mission(n) && !reached[v.index()] && !is_cut(u, v) {
                    reached[v.index()] = true;
                    queue.push(v);
                }
            }
        }
        UavId::all(n).filter(|u| !reached[u.index()]).collect()
    }

    /// The longest shortest path, in hops, between two UAVs of `members` that are connected
    /// by this interval's links among `members` (UAVs in different components do not count).
    /// None when no two members are connected at all or `members` is empty.
    pub fn diameter(&self, members: &[UavId]) -> Option<u32> {
        // Breadth-first from every member over index-addressed adjacency lists: every agent
        // validates its mission at start, so this runs once per process (128 times at ring128).
        let size = members.iter().map(|u| u.index() + 1).max()?;
        let mut member = vec![false; size];
        for u in members {
            member[u.index()] = true;
        }
        let mut adj: Vec<Vec<usize>> = vec![Vec::new(); size];
        for e in &self.edges {
            let (a, b) = (e[0].index(), e[1].index());
            if a < size && b < size && member[a] && member[b] && a != b {
                adj[a].push(b);
                adj[b].push(a);
            }
        }
        let mut best = None;
        let mut dist = vec![u32::MAX; size];
        let mut queue = Vec::with_capacity(size);
        for src in (0..size).filter(|&u| member[u]) {
            dist.fill(u32::MAX);
            dist[src] = 0;
            queue.clear();
            queue.push(src);
            let (mut head, mut far) = (0, 0);
            while let Some(&u) = queue.get(head) {
                head += 1;
                for &v in &adj[u] {
                    if dist[v] == u32::MAX {
                        dist[v] = dist[u] + 1;
                        far = far.max(dist[v]);
                        queue.push(v);
                    }
                }
            }
            if queue.len() > 1 {
                best = Some(best.unwrap_or(0).max(far));
            }
        }
        best
    }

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
}

impl Fault {
    /// When the fault strikes.
    pub fn at(&self) -> f64 {
        match self {
            Fault::Kill { at, .. }
            | Fault::Actuator { at, .. }
            | Fault::LinkCut { at, .. }
            | Fault::Freeze { at, .. }
            | Fault::Rejoin { at, .. } => *at,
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
}

impl Default for Output {
    fn default() -> Self {
        Self { sample_period: 0.01 }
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
}

struct Check<'a> {
    file: &'a Path,
}

impl Check<'_> {
    fn fail(&self, field: impl Into<String>, problem: impl Into<String>) -> ScenarioError {
        ScenarioError::Invalid { file: self.file.to_path_buf(), field: field.into(), problem: problem.into() }
    }

    fn positive(&self, field: &str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.fail(field, format!("must be a positive number, got {v}")))
        }
    }

    fn finite(&self, field: &str, v: &[f64]) -> Result<(), ScenarioError> {
        match v.iter().position(|x| !x.is_finite()) {
            Some(i) => Err(self.fail(format!("{field}[{i}]"), "must be a finite number")),
            None => Ok(()),
        }
    }

    fn uav(&self, field: String, id: UavId, n: usize) -> Result<(), ScenarioError> {
        if !id.in_mission(n) {
            return Err(self.fail(field, format!("UAV {id} does not exist (the scenario has UAVs 1..={n})")));
        }
        Ok(())
    }

    fn kappa(&self, field: &str, kappa: &[Vec<f64>], cols: usize, theta_field: &str) -> Result<(), ScenarioError> {
        if kappa.is_empty() {
            return Ok(()); // absent: zero
        }
        if kappa.len() != 2 {
            return Err(self.fail(field, format!("must have 2 rows (x and y), got {}", kappa.len())));
        }
        for (r, row) in kappa.iter().enumerate() {
            if row.len() != cols {
                return Err(self.fail(
                    format!("{field}[{r}]"),
                    format!("has {} columns but `{theta_field}` lists {cols} base functions", row.len()),
                ));
            }
            self.finite(&format!("{field}[{r}]"), row)?;
        }
        Ok(())
    }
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
                let before = &text[..sp.start.min(text.len())];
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
        linked.iter().map(Vec::len).max().unwrap_or(0).min(n.saturating_sub(1)) + 2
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
                let off = l.unreachable(n, &[]);
                w.push(format!(
                    "links[{i}] is partitioned on purpose: UAVs {off:?} have no path to the target's information"
                ));
            }
        }
        for (i, f) in self.faults.iter().enumerate() {
            if let Fault::LinkCut { at, until, .. } = f {
                // Every link cut in force at `at`, against the topology of that moment.
                let cuts: Vec<[UavId; 2]> = self
                    .faults
                    .iter()
                    .filter_map(|g| match g {
                        Fault::LinkCut { edge, at: a, until: u } if a <= at && at < u => Some(*edge),
                        _ => None,
                    })
                    .collect();
                let off = self.links_at(*at).unreachable(n, &cuts);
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

    /// Checks every rule of the model; the first broken one is returned.
    pub fn validate(&self, file: &Path) -> Result<(), ScenarioError> {
        let c = Check { file };
        if self.name.trim().is_empty() {
            return Err(c.fail("name", "must not be empty"));
        }
        c.positive("dt", self.dt)?;
        c.positive("duration", self.duration)?;
        if self.dt > self.duration {
            return Err(c.fail("dt", format!("{} is longer than the mission ({} s)", self.dt, self.duration)));
        }
        if let Some(cp) = self.control_period {
            c.positive("control_period", cp)?;
            let ratio = cp / self.dt;
            if (ratio - ratio.round()).abs() > 1e-6 || ratio.round() < 1.0 {
                return Err(c.fail(
                    "control_period",
                    format!("{cp} s is not a whole number of plant steps (dt = {} s)", self.dt),
                ));
            }
            if cp > self.duration {
                return Err(c.fail("control_period", format!("{cp} s is longer than the mission")));
            }
        }
        c.positive("formation.radius", self.formation.radius)?;
        c.finite("formation.omega", &[self.formation.omega])?;
        let g = &self.gains;
        if g.q.len() != 4 {
            return Err(c.fail("gains.q", format!("must list the 4 diagonal entries of Q, got {}", g.q.len())));
        }
        if g.r.len() != 2 {
            return Err(c.fail("gains.r", format!("must list the 2 diagonal entries of R, got {}", g.r.len())));
        }
        for (i, v) in g.q.iter().enumerate() {
            c.positive(&format!("gains.q[{i}]"), *v)?;
        }
        for (i, v) in g.r.iter().enumerate() {
            c.positive(&format!("gains.r[{i}]"), *v)?;
        }
        c.positive("gains.rho", g.rho)?;
        c.positive("gains.tau", g.tau)?;
        c.positive("gains.sigma", g.sigma)?;
        c.positive("gains.c0", g.c0)?;
        c.finite("target.x0", &self.target.x0)?;
        c.kappa("target.kappa", &self.target.kappa, self.target.theta.len(), "target.theta")?;
        if self.target.kappa.is_empty() && !self.target.theta.is_empty() {
            return Err(c.fail("target.kappa", "missing: `target.theta` lists base functions but no kappa0 is given"));
        }
        let n = self.uav.len();
        if n == 0 {
            return Err(c.fail("uav", "the scenario has no UAV (N = 0)"));
        }
        for (i, u) in self.uav.iter().enumerate() {
            if let Some(k) = self.uav[..i].iter().position(|o| o.id == u.id) {
                return Err(c.fail(format!("uav[{i}].id"), format!("UAV {} is listed twice (also uav[{k}])", u.id)));
            }
            if u.id.index() != i {
                return Err(c.fail(
                    format!("uav[{i}].id"),
                    format!("is {}, expected {} (ids run 1..=N in order)", u.id, i + 1),
                ));
            }
            c.finite(&format!("uav[{i}].p0"), &u.p0)?;
            c.finite(&format!("uav[{i}].v0"), &u.v0)?;
            c.kappa(&format!("uav[{i}].kappa"), &u.kappa, self.wind.theta.len(), "wind.theta")?;
        }
        self.validate_links(&c, n)?;
        for (i, b) in self.backup_sensor.iter().enumerate() {
            c.uav(format!("backup_sensor[{i}].uav"), b.uav, n)?;
            c.uav(format!("backup_sensor[{i}].covers"), b.covers, n)?;
            if b.uav == b.covers {
                return Err(c.fail(format!("backup_sensor[{i}]"), "a UAV cannot back itself up"));
            }
        }
        self.validate_faults(&c, n)?;
        let hw = &self.hardware;
        for (field, v) in
            [("hardware.position_noise", hw.position_noise), ("hardware.velocity_noise", hw.velocity_noise)]
        {
            if !(v.is_finite() && v >= 0.0) {
                return Err(c.fail(field, format!("must be a number >= 0, got {v}")));
            }
        }
        if let Some(a) = hw.max_accel {
            c.positive("hardware.max_accel", a)?;
        }
        let ft = &self.fault_tolerance;
        c.positive("fault_tolerance.silence_timeout", ft.silence_timeout)?;
        let control_period = self.control_period();
        let silent_periods = (self.fault_tolerance.silence_timeout / control_period).ceil() as u64;
        if self.hardware.delay_ticks >= silent_periods.max(3) {
            return Err(c.fail(
                "hardware.delay_ticks",
                format!(
                    "{} periods of latency reach the silence timeout ({} s = {} periods): every neighbour would be declared lost",
                    self.hardware.delay_ticks, self.fault_tolerance.silence_timeout, silent_periods.max(3)
                ),
            ));
        }
        // Heartbeats are flooded one hop per radio delay: a UAV as far as the graph's diameter D
        // is last heard D * delay periods ago (D - 1 without latency, whose first hop carries
        // what the last step learnt). Older than the silence timeout, it is declared lost
        // while alive.
        let timeout_periods = silent_periods.max(3);
        let all: Vec<UavId> = UavId::all(n).collect();
        for (i, l) in self.links.iter().enumerate() {
            let Some(d) = l.diameter(&all) else { continue };
            let d = d as u64;
            let age = if self.hardware.delay_ticks == 0 { d.saturating_sub(1) } else { d * self.hardware.delay_ticks };
            if age > timeout_periods {
                return Err(c.fail(
                    "fault_tolerance.silence_timeout",
                    format!(
                        "{} s is {timeout_periods} control periods, but a heartbeat is {age} periods old when it has \
                         crossed the radio graph of links[{i}] (diameter {d}): UAVs that far would be declared lost \
                         while alive; use at least {} s",
                        ft.silence_timeout,
                        age as f64 * control_period
                    ),
                ));
            }
        }
        if !(0.0..=1.0).contains(&ft.omega_threshold) {
            return Err(
                c.fail("fault_tolerance.omega_threshold", format!("must lie in [0, 1], got {}", ft.omega_threshold))
            );
        }
        if let Some(a) = &self.avoidance {
            c.positive("avoidance.safety_radius", a.safety_radius)?;
            c.positive("avoidance.sensing_range", a.sensing_range)?;
            c.positive("avoidance.tcpa_threshold", a.tcpa_threshold)?;
            c.positive("avoidance.pn_gain", a.pn_gain)?;
            c.positive("avoidance.max_accel", a.max_accel)?;
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            c.positive(&format!("obstacles[{i}].radius"), o.radius)?;
            c.finite(&format!("obstacles[{i}].pos"), &o.pos)?;
            c.finite(&format!("obstacles[{i}].vel"), &o.vel)?;
            if !o.waypoints.is_empty() {
                c.positive(&format!("obstacles[{i}].speed"), o.speed)?;
            }
        }
        if !self.obstacles.is_empty() && self.avoidance.is_none() {
            return Err(c.fail("avoidance", "obstacles are given but no [avoidance] parameters"));
        }
        for (i, e) in self.expect.iter().enumerate() {
            let window = match e {
                Expectation::MaxErrorBelow { from, until, limit, .. }
                | Expectation::MaxErrorAbove { from, until, limit }
                | Expectation::FarSideErrorBelow { from, until, limit, .. } => Some((*from, *until, *limit)),
                Expectation::MinObstacleDistance { limit } | Expectation::MinUavDistance { limit, .. } => {
                    c.positive(&format!("expect[{i}].limit"), *limit)?;
                    None
                }
                Expectation::AssignmentAgreed { .. } => None,
            };
            if let Some((from, until, limit)) = window {
                c.positive(&format!("expect[{i}].limit"), limit)?;
                if !(from >= 0.0 && from < until && until <= self.duration + 1e-9) {
                    return Err(c.fail(
                        format!("expect[{i}]"),
                        format!("window [{from}, {until}) must be non-empty and inside [0, {}]", self.duration),
                    ));
                }
            }
            if let Expectation::FarSideErrorBelow { obstacle, .. } = e {
                if *obstacle >= self.obstacles.len() {
                    return Err(c.fail(format!("expect[{i}].obstacle"), format!("obstacle {obstacle} does not exist")));
                }
            }
        }
        c.positive("output.sample_period", self.output.sample_period)?;
        Ok(())
    }

    fn validate_links(&self, c: &Check<'_>, n: usize) -> Result<(), ScenarioError> {
        if self.links.is_empty() {
            return Err(c.fail("links", "at least one link interval is required"));
        }
        let mut expected_from = 0.0;
        let last = self.links.len() - 1;
        for (i, l) in self.links.iter().enumerate() {
            c.finite(&format!("links[{i}].from"), &[l.from])?;
            if (l.from - expected_from).abs() > 1e-9 {
                let what = if l.from > expected_from { "leaves a gap" } else { "overlaps the previous interval" };
                return Err(c.fail(
                    format!("links[{i}].from"),
                    format!("is {} but the previous interval ends at {expected_from}: the schedule {what}", l.from),
                ));
            }
            match l.until {
                Some(u) if u <= l.from => {
                    return Err(c.fail(format!("links[{i}].until"), format!("{u} is not after from = {}", l.from)));
                }
                Some(u) => expected_from = u,
                None if i != last => {
                    return Err(c.fail(format!("links[{i}].until"), "only the last interval may omit `until`"));
                }
                None => expected_from = f64::INFINITY,
            }
            for (k, e) in l.edges.iter().enumerate() {
                c.uav(format!("links[{i}].edges[{k}][0]"), e[0], n)?;
                c.uav(format!("links[{i}].edges[{k}][1]"), e[1], n)?;
                if e[0] == e[1] {
                    return Err(c.fail(format!("links[{i}].edges[{k}]"), format!("UAV {} linked to itself", e[0])));
                }
                if l.edges[..k].iter().any(|o| (o[0] == e[0] && o[1] == e[1]) || (o[0] == e[1] && o[1] == e[0])) {
                    return Err(
                        c.fail(format!("links[{i}].edges[{k}]"), format!("link {}-{} listed twice", e[0], e[1]))
                    );
                }
            }
            if l.pinned.is_empty() {
                return Err(c.fail(format!("links[{i}].pinned"), "no UAV sees the target in this interval"));
            }
            for (k, p) in l.pinned.iter().enumerate() {
                c.uav(format!("links[{i}].pinned[{k}]"), *p, n)?;
            }
            let cut_off = l.unreachable(n, &[]);
            if !cut_off.is_empty() && !l.partitioned {
                let ids: Vec<String> = cut_off.iter().map(|u| u.to_string()).collect();
                return Err(c.fail(
                    format!("links[{i}].edges"),
                    format!(
                        "UAV {} has no path to a UAV that sees the target (pinned {:?}); connect it, or set \
                         `partitioned = true` on this interval if the partition is meant",
                        ids.join(", "),
                        l.pinned.iter().map(|p| p.get()).collect::<Vec<_>>()
                    ),
                ));
            }
        }
        if expected_from < self.duration - 1e-9 {
            return Err(c.fail(
                format!("links[{last}].until"),
                format!("the schedule ends at {expected_from} before the mission ends at {}", self.duration),
            ));
        }
        Ok(())
    }

    fn validate_faults(&self, c: &Check<'_>, n: usize) -> Result<(), ScenarioError> {
        for (i, f) in self.faults.iter().enumerate() {
            let at = f.at();
            if !(at.is_finite() && at >= 0.0 && at < self.duration) {
                return Err(
                    c.fail(format!("faults[{i}].at"), format!("{at} is outside the mission [0, {})", self.duration))
                );
            }
            match f {
                Fault::Kill { uav, .. } | Fault::Rejoin { uav, .. } => c.uav(format!("faults[{i}].uav"), *uav, n)?,
                Fault::Freeze { uav, seconds, .. } => {
                    c.uav(format!("faults[{i}].uav"), *uav, n)?;
                    c.positive(&format!("faults[{i}].seconds"), *seconds)?;
                }
                Fault::Actuator { uav, omega, .. } => {
                    c.uav(format!("faults[{i}].uav"), *uav, n)?;
                    if !(0.0..=1.0).contains(omega) {
                        return Err(c.fail(format!("faults[{i}].omega"), format!("must lie in [0, 1], got {omega}")));
                    }
                }
                Fault::LinkCut { edge, until, .. } => {
                    c.uav(format!("faults[{i}].edge[0]"), edge[0], n)?;
                    c.uav(format!("faults[{i}].edge[1]"), edge[1], n)?;
                    if *until <= at {
                        return Err(c.fail(format!("faults[{i}].until"), "must be after `at`"));
                    }
                }
            }
        }
        if let Some(rk) = &self.random_kills {
            if !(rk.from >= 0.0 && rk.from < rk.until && rk.until <= self.duration) {
                return Err(c.fail("random_kills", "the window [from, until) must be non-empty and inside the mission"));
            }
            if rk.count > n {
                return Err(c.fail("random_kills.count", format!("{} kills but only {n} UAVs", rk.count)));
            }
            for (k, s) in rk.spare.iter().enumerate() {
                c.uav(format!("random_kills.spare[{k}]"), *s, n)?;
            }
        }
        Ok(())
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

/// A small, well-known PRNG so seeded draws are identical on every machine.
#[derive(Clone, Debug)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

#[cfg(test)]
mod tests;
