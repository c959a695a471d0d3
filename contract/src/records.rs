//! Typed records of a run directory that more than one process (or a later `analyse`) reads:
//! `run.json` ([`RunMeta`]) and how the run ended ([`Ending`]), `pids.json` ([`Pids`]),
//! `trajectory.csv` ([`TrajectoryRow`]), `errors.csv` ([`ErrorRow`]), `plant.jsonl`
//! ([`PlantLine`]) and `agent-K.jsonl` ([`AgentLine`]). Each file is written and read through
//! its type here, so a reader refuses what a writer would never write, naming file and line.

mod agent;
mod fixed;
mod trajectory;

pub use agent::{
    parse_agent_line, read_agent_log, write_agent_events, AgentEvent, AgentLine, AgentLineRef, Health, Threat,
};
pub use trajectory::{
    parse_trajectory_line, read_trajectory, sample_every, TrajectoryRow, TrajectoryWriter, FLUSH_EVERY,
    TRAJECTORY_HEADER,
};

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use crate::ids::UavId;

/// How a run ended, as the orchestrator saw it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Ending {
    /// The mission ran to its end.
    Completed,
    /// Stopped by a signal (Ctrl-C, SIGTERM, SIGHUP) before its end.
    Interrupted {
        /// The signal's name.
        signal: String,
    },
    /// The plant process died before the mission ended.
    PlantDied {
        /// Its pid.
        pid: u32,
        /// Its exit status.
        status: String,
    },
    /// An agent exited with an error (not a kill, which is a fault the swarm handles).
    AgentFailed {
        /// The UAV.
        uav: UavId,
        /// Its exit status.
        status: String,
    },
    /// The plant gave up (its reason).
    Aborted {
        /// Why.
        reason: String,
    },
}

impl Ending {
    /// True when the mission ran to its end.
    pub fn completed(&self) -> bool {
        matches!(self, Ending::Completed)
    }
}

impl std::fmt::Display for Ending {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Ending::Completed => write!(f, "completed"),
            Ending::Interrupted { signal } => write!(f, "interrupted ({signal})"),
            Ending::PlantDied { pid, status } => write!(f, "the plant (pid {pid}) died: {status}"),
            Ending::AgentFailed { uav, status } => write!(f, "agent {uav} failed: {status}"),
            Ending::Aborted { reason } => write!(f, "the plant aborted: {reason}"),
        }
    }
}

/// `run.json`: what a run directory is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunMeta {
    /// The mission file (absolute).
    pub scenario: PathBuf,
    /// `run` (processes over iceoryx2) or `simulate` (one process).
    pub mode: String,
    /// The run's iceoryx2 prefix (`run` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prefix: Option<String>,
    /// The orchestrator's pid (`run` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orchestrator_pid: Option<u32>,
    /// Where the binaries came from (`run` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bin_dir: Option<PathBuf>,
    /// Pacing, times wall time (None: as fast as possible).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed: Option<f64>,
    /// Over Zenoh, the plant's router endpoint (where an agent of this run connects).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zenoh_endpoint: Option<String>,
    /// How it ended; absent while it runs (or when its orchestrator was killed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ended: Option<Ending>,
}

impl RunMeta {
    /// The record of a `simulate` run of `scenario` (an absolute path), still under way.
    pub fn simulation(scenario: PathBuf) -> Self {
        Self {
            scenario,
            mode: "simulate".into(),
            prefix: None,
            orchestrator_pid: None,
            bin_dir: None,
            speed: None,
            zenoh_endpoint: None,
            ended: None,
        }
    }

    /// Reads `dir/run.json`.
    pub fn read(dir: &Path) -> Result<Self, String> {
        let path = dir.join("run.json");
        let text = std::fs::read_to_string(&path)
            .map_err(|e| format!("{} is not a run directory: cannot read {}: {e}", dir.display(), path.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Writes `dir/run.json` whole ([`write_whole`]).
    pub fn write(&self, dir: &Path) -> std::io::Result<()> {
        write_whole(
            &dir.join("run.json"),
            serde_json::to_string_pretty(self).map_err(std::io::Error::other)?.as_bytes(),
        )
    }
}

/// Writes `path` whole: a reader finds the old contents or the new ones, never a file being
/// written (an empty or half-written one). The bytes go to `.NAME.tmp-PID` beside it first,
/// which is then renamed over `path` (a rename within a directory is atomic); the hidden name
/// keeps the temporary out of listings that skip dot-files.
pub fn write_whole(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let name = path.file_name().ok_or_else(|| std::io::Error::other(format!("{} names no file", path.display())))?;
    let tmp = path.with_file_name(format!(".{}.tmp-{}", name.to_string_lossy(), std::process::id()));
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}

/// `pids.json`: the processes of a running mission (`run` only), rewritten whole on every
/// spawn so `orchestrator kill` and the soak find the current ones.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pids {
    /// The plant's pid.
    pub plant: u32,
    /// Each UAV's agent pid.
    pub agents: std::collections::BTreeMap<UavId, u32>,
}

impl Pids {
    /// Reads `dir/pids.json`.
    pub fn read(dir: &Path) -> Result<Self, RecordError> {
        let path = dir.join("pids.json");
        let fail = |problem: String| RecordError { path: path.clone(), problem };
        let text = std::fs::read_to_string(&path).map_err(|e| fail(format!("cannot read: {e}")))?;
        serde_json::from_str(&text).map_err(|e| fail(e.to_string()))
    }

    /// Writes `dir/pids.json` whole (a temporary file renamed over it).
    pub fn write(&self, dir: &Path) -> std::io::Result<()> {
        write_whole(
            &dir.join("pids.json"),
            serde_json::to_string_pretty(self).map_err(std::io::Error::other)?.as_bytes(),
        )
    }

    /// Every pid, the plant's first.
    pub fn all(&self) -> Vec<u32> {
        std::iter::once(self.plant).chain(self.agents.values().copied()).collect()
    }
}

#[cfg(test)]
mod pids {
    use super::*;

    #[test]
    fn pids_json_round_trips_and_refuses_what_is_not_a_pid() {
        let dir = std::env::temp_dir().join(format!("uav-pids-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let p = Pids { plant: 100, agents: [(UavId::lit(1), 101), (UavId::lit(12), 112)].into() };
        p.write(&dir).expect("write");
        let text = std::fs::read_to_string(dir.join("pids.json")).expect("read");
        assert!(text.contains("\"12\": 112"), "{text}");
        assert_eq!(Pids::read(&dir).expect("back"), p);
        assert_eq!(p.all(), vec![100, 101, 112]);
        std::fs::write(dir.join("pids.json"), r#"{"plant": 1, "agents": {"1": -5}}"#).expect("write");
        let e = Pids::read(&dir).expect_err("negative").to_string();
        assert!(e.contains("pids.json"), "{e}");
        std::fs::write(dir.join("pids.json"), r#"{"plant": 1, "agents": {"0": 5}}"#).expect("write");
        assert!(Pids::read(&dir).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }
}

/// One row of `errors.csv`: a UAV's tracking error at one sample time, against the slot it
/// flew then. Written by the analysis, read by the plots, the checker, the soak and the tests,
/// all through [`read_errors`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ErrorRow {
    /// Simulated time, s (to the millisecond).
    pub t: f64,
    /// The UAV.
    pub uav: u16,
    /// Distance to its formation slot, m: `|p_i - p_0 - f_i|`.
    pub pos_err: f64,
    /// The error's x component, m (position minus slot point).
    pub err_x: f64,
    /// The error's y component, m.
    pub err_y: f64,
    /// The slot flown, 1-based.
    pub slot: u16,
    /// The number of slots of the formation then.
    pub n: u16,
}

/// The header of `errors.csv`.
pub const ERRORS_HEADER: &str = "t,uav,pos_err,err_x,err_y,slot,n";

/// A record file that cannot be read as its type: the file, the line and what is wrong.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {problem}")]
pub struct RecordError {
    /// The file.
    pub path: PathBuf,
    /// What is wrong, with the line where there is one.
    pub problem: String,
}

/// A csv row error in words: a row of the wrong length says what the header asks for.
fn csv_problem(e: &csv::Error, header: &str) -> String {
    match e.kind() {
        csv::ErrorKind::UnequalLengths { expected_len, len, .. } => {
            format!("expected {expected_len} fields {header}, got {len}")
        }
        csv::ErrorKind::Deserialize { err, .. } => match err.field() {
            Some(i) => {
                format!("field {} ({}): {}", i + 1, header.split(',').nth(i as usize).unwrap_or("?"), err.kind())
            }
            None => err.kind().to_string(),
        },
        _ => e.to_string(),
    }
}

/// Writes `errors.csv`; times are rounded to the millisecond and errors to the micrometre.
pub fn write_errors(path: &Path, rows: &[ErrorRow]) -> Result<(), RecordError> {
    let fail = |e: &dyn std::fmt::Display| RecordError { path: path.to_path_buf(), problem: e.to_string() };
    let mut w = csv::Writer::from_path(path).map_err(|e| fail(&e))?;
    let um = |x: f64| (x * 1e6).round() / 1e6;
    for r in rows {
        let r = ErrorRow {
            t: (r.t * 1e3).round() / 1e3,
            pos_err: um(r.pos_err),
            err_x: um(r.err_x),
            err_y: um(r.err_y),
            ..*r
        };
        w.serialize(r).map_err(|e| fail(&e))?;
    }
    w.flush().map_err(|e| fail(&e))
}

/// Reads `errors.csv` (None when the file does not exist). The header must be
/// [`ERRORS_HEADER`]; a malformed row is an error naming its line.
pub fn read_errors(path: &Path) -> Result<Option<Vec<ErrorRow>>, RecordError> {
    let fail = |problem: String| RecordError { path: path.to_path_buf(), problem };
    let stale = " (written by another version? run `orchestrator analyse` again)";
    let Some(mut r) = open_csv(path, ERRORS_HEADER, stale)? else { return Ok(None) };
    let mut rows = Vec::new();
    for (i, row) in r.deserialize::<ErrorRow>().enumerate() {
        let row = row.map_err(|e| fail(format!("line {}: {}", i + 2, csv_problem(&e, ERRORS_HEADER))))?;
        if ![row.t, row.pos_err, row.err_x, row.err_y].iter().all(|x| x.is_finite()) {
            return Err(fail(format!("line {}: a value is not finite", i + 2)));
        }
        rows.push(row);
    }
    Ok(Some(rows))
}

#[cfg(test)]
mod error_rows {
    use super::*;

    #[test]
    fn errors_csv_round_trips_and_a_bad_row_names_its_line() {
        let dir = std::env::temp_dir().join(format!("uav-errors-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("errors.csv");
        let rows = [
            ErrorRow { t: 9.415000000000001, uav: 2, pos_err: 0.5, err_x: 0.3, err_y: -0.4, slot: 2, n: 6 },
            ErrorRow { t: 9.416, uav: 3, pos_err: 1.25, err_x: 0.0, err_y: 1.25, slot: 3, n: 6 },
        ];
        write_errors(&path, &rows).expect("write");
        let text = std::fs::read_to_string(&path).expect("read");
        assert!(text.starts_with("t,uav,pos_err,err_x,err_y,slot,n\n9.415,2,0.5,0.3,-0.4,2,6\n"), "{text}");
        let back = read_errors(&path).expect("read").expect("present");
        assert_eq!(back[1], rows[1]);
        assert_eq!(back[0].t, 9.415);
        std::fs::write(&path, format!("{ERRORS_HEADER}\n1.0,2,x,0,0,1,6\n")).expect("write");
        let e = read_errors(&path).expect_err("bad row").to_string();
        assert!(e.contains("errors.csv") && e.contains("line 2"), "{e}");
        std::fs::write(&path, "t,uav,pos_err\n1.0,2,0.5\n").expect("write");
        let e = read_errors(&path).expect_err("old header").to_string();
        assert!(e.contains("expected the header"), "{e}");
        assert!(read_errors(&dir.join("absent.csv")).expect("absent").is_none());
        std::fs::remove_dir_all(&dir).ok();
    }
}

/// The exit status of an agent whose MAVLink vehicle failed it before the start (refused
/// OFFBOARD or arming, never answered): it has left the mission, and the orchestrator reports it
/// gone as it does a killed one.
pub const EXIT_VEHICLE_FAILED: i32 = 3;

/// One event of `plant.jsonl`: what the physical world and its clock saw. The plant writes
/// these and nothing else; the analysis, the checker and `status` read them back as this type.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case", deny_unknown_fields)]
pub enum PlantEvent {
    /// The plant created the run's services.
    Started {
        /// Mission name.
        scenario: String,
        /// UAVs launched.
        n: usize,
        /// Plant steps of the whole mission.
        ticks: u64,
        /// Plant step, s.
        dt: f64,
    },
    /// An agent reported ready (its process is up and subscribed).
    AgentReady {
        /// The UAV.
        uav: UavId,
        /// Its pid.
        pid: u32,
    },
    /// An agent came back after its body had left (a rejoin).
    AgentRejoined {
        /// The UAV.
        uav: UavId,
        /// Its pid.
        pid: u32,
    },
    /// A scheduled fault was carried out (it is the scenario's own record).
    Fault {
        /// The fault.
        fault: crate::scenario::Fault,
    },
    /// A body left the mission: its process was killed or is gone.
    AgentDown {
        /// The UAV.
        uav: UavId,
        /// Why, in words.
        why: String,
    },
    /// An agent left on its own (it found itself crippled) and its body landed.
    AgentLanded {
        /// The UAV.
        uav: UavId,
    },
    /// The autopilot's failsafe landed a body that had no command for `without_command_s`.
    FailsafeLanded {
        /// The UAV.
        uav: UavId,
        /// How long it held without a command, s (a simulated MAVLink vehicle: how long it
        /// held before it landed; its `vehicle_failsafe` says how long no setpoint had come).
        without_command_s: f64,
    },
    /// A simulated MAVLink vehicle changed its flight mode or armed state.
    VehicleMode {
        /// The UAV.
        uav: UavId,
        /// PX4's name of the mode now flown (`OFFBOARD`, `AUTO_LOITER`, `AUTO_LAND`, ...).
        mode: String,
        /// Whether it is armed now.
        armed: bool,
        /// Why, in words (the command that asked for it, a failsafe).
        why: String,
    },
    /// A simulated MAVLink vehicle lost its offboard setpoints and ran its failsafe.
    VehicleFailsafe {
        /// The UAV.
        uav: UavId,
        /// What it does now (`hold`, `land`, `position`).
        action: String,
        /// How long no setpoint had come, s (wall clock).
        without_setpoint_s: f64,
    },
    /// A simulated MAVLink vehicle refused a command (answered with a COMMAND_ACK other than
    /// accepted) or a setpoint it does not fly.
    VehicleRefused {
        /// The UAV.
        uav: UavId,
        /// The command or message refused.
        command: String,
        /// Why.
        why: String,
    },
    /// A simulated vehicle's autopilot died (a `vehicle_lost` fault): it sends nothing more.
    VehicleLost {
        /// The UAV.
        uav: UavId,
    },
    /// An agent missed a tick's deadline: the lockstep went on without it.
    DeadlineMissed {
        /// The UAV.
        uav: UavId,
    },
    /// An agent that missed deadlines answered in time again.
    AgentResponsive {
        /// The UAV.
        uav: UavId,
    },
    /// A message that could not be decoded or was not its sender's to send (rate-limited).
    BadMessage {
        /// The channel.
        channel: String,
        /// What was wrong.
        problem: String,
        /// How many so far on that channel.
        count: u64,
    },
    /// Throughput so far (paced or long runs).
    Progress {
        /// Plant steps per wall second.
        ticks_per_s: f64,
    },
    /// A stop was requested (Ctrl-C, SIGTERM, the orchestrator).
    Stopped {},
    /// The mission's last tick (or the stop's).
    Finished {
        /// Plant steps integrated.
        ticks: u64,
        /// Wall time of the flight, s (absent when it stopped before flying).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        wall_s: Option<f64>,
        /// Plant steps per wall second.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        ticks_per_s: Option<f64>,
        /// Deadlines missed over the run.
        deadline_misses: u64,
        /// Whether it ended on a stop rather than at the mission's end.
        stopped: bool,
    },
    /// The plant gave up.
    Aborted {
        /// Why.
        reason: String,
    },
}

impl PlantEvent {
    /// The UAV the event is about, if any.
    pub fn uav(&self) -> Option<UavId> {
        match self {
            Self::AgentReady { uav, .. }
            | Self::AgentRejoined { uav, .. }
            | Self::AgentDown { uav, .. }
            | Self::AgentLanded { uav }
            | Self::FailsafeLanded { uav, .. }
            | Self::VehicleMode { uav, .. }
            | Self::VehicleFailsafe { uav, .. }
            | Self::VehicleRefused { uav, .. }
            | Self::VehicleLost { uav }
            | Self::DeadlineMissed { uav }
            | Self::AgentResponsive { uav } => Some(*uav),
            _ => None,
        }
    }

    /// Its name in the log (`event`).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Started { .. } => "started",
            Self::AgentReady { .. } => "agent_ready",
            Self::AgentRejoined { .. } => "agent_rejoined",
            Self::Fault { .. } => "fault",
            Self::AgentDown { .. } => "agent_down",
            Self::AgentLanded { .. } => "agent_landed",
            Self::FailsafeLanded { .. } => "failsafe_landed",
            Self::VehicleMode { .. } => "vehicle_mode",
            Self::VehicleFailsafe { .. } => "vehicle_failsafe",
            Self::VehicleRefused { .. } => "vehicle_refused",
            Self::VehicleLost { .. } => "vehicle_lost",
            Self::DeadlineMissed { .. } => "deadline_missed",
            Self::AgentResponsive { .. } => "agent_responsive",
            Self::BadMessage { .. } => "bad_message",
            Self::Progress { .. } => "progress",
            Self::Stopped {} => "stopped",
            Self::Finished { .. } => "finished",
            Self::Aborted { .. } => "aborted",
        }
    }
}

/// One line of `plant.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlantLine {
    /// Simulated time, s (rounded to the nanosecond).
    pub t: f64,
    /// Plant step.
    pub tick: u64,
    /// What happened.
    #[serde(flatten)]
    pub event: PlantEvent,
}

/// Reads `plant.jsonl` (None when absent: `simulate` writes none). Every line must be a
/// [`PlantLine`]; one that is not is an error naming the file and line.
pub fn read_plant_log(path: &Path) -> Result<Option<Vec<PlantLine>>, RecordError> {
    read_jsonl(path, |l| serde_json::from_str(l).map_err(|e| e.to_string()))
}

/// Reads a JSONL log line by line through `parse` (None when the file does not exist); blank
/// lines are skipped, a line `parse` refuses is an error naming the file and line.
fn read_jsonl<T>(path: &Path, parse: impl Fn(&str) -> Result<T, String>) -> Result<Option<Vec<T>>, RecordError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(RecordError { path: path.to_path_buf(), problem: format!("cannot read: {e}") }),
    };
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        out.push(
            parse(line)
                .map_err(|e| RecordError { path: path.to_path_buf(), problem: format!("line {}: {e}", i + 1) })?,
        );
    }
    Ok(Some(out))
}

/// Opens a CSV record file and checks its header (None when the file does not exist); an
/// empty file or another header is an error, `stale` says what to do about the latter.
fn open_csv(path: &Path, header: &str, stale: &str) -> Result<Option<csv::Reader<std::fs::File>>, RecordError> {
    let fail = |problem: String| RecordError { path: path.to_path_buf(), problem };
    let mut r = match csv::Reader::from_path(path) {
        Ok(r) => r,
        Err(e) => match e.kind() {
            csv::ErrorKind::Io(io) if io.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            _ => return Err(fail(e.to_string())),
        },
    };
    let found = r.headers().map_err(|e| fail(e.to_string()))?.iter().collect::<Vec<_>>().join(",");
    if found.is_empty() {
        return Err(fail("empty file (no header)".into()));
    }
    if found != header {
        return Err(fail(format!("expected the header {header:?}, got {found:?}{stale}")));
    }
    Ok(Some(r))
}

#[cfg(test)]
mod plant_lines {
    use super::*;

    #[test]
    fn a_plant_line_round_trips_and_reads_as_the_log_always_did() {
        let l = PlantLine {
            t: 50.0,
            tick: 50000,
            event: PlantEvent::AgentDown { uav: UavId::lit(6), why: "killed (scheduled)".into() },
        };
        let text = serde_json::to_string(&l).expect("json");
        assert_eq!(text, r#"{"t":50.0,"tick":50000,"event":"agent_down","uav":6,"why":"killed (scheduled)"}"#);
        assert_eq!(serde_json::from_str::<PlantLine>(&text).expect("back"), l);
        let f: PlantLine = serde_json::from_str(
            r#"{"t":1.0,"tick":1,"event":"finished","ticks":1,"deadline_misses":0,"stopped":true}"#,
        )
        .expect("finished");
        assert!(matches!(f.event, PlantEvent::Finished { wall_s: None, stopped: true, .. }));
        assert!(
            serde_json::from_str::<PlantLine>(r#"{"t":1.0,"tick":1,"event":"agent_down","uav":0,"why":""}"#).is_err()
        );
    }
}
