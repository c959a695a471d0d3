//! Typed records of a run directory that more than one process (or a later `analyse`) reads:
//! `run.json` ([`RunMeta`]) and how the run ended ([`Ending`]).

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
    /// How it ended; absent while it runs (or when its orchestrator was killed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ended: Option<Ending>,
}

impl RunMeta {
    /// Reads `dir/run.json`.
    pub fn read(dir: &Path) -> Result<Self, String> {
        let path = dir.join("run.json");
        let text = std::fs::read_to_string(&path)
            .map_err(|e| format!("{} is not a run directory: cannot read {}: {e}", dir.display(), path.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Writes `dir/run.json` whole (a temporary file renamed over it).
    pub fn write(&self, dir: &Path) -> std::io::Result<()> {
        let tmp = dir.join("run.json.tmp");
        std::fs::write(&tmp, serde_json::to_string_pretty(self).map_err(std::io::Error::other)?)?;
        std::fs::rename(&tmp, dir.join("run.json"))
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
    let mut r = match csv::Reader::from_path(path) {
        Ok(r) => r,
        Err(e) => match e.kind() {
            csv::ErrorKind::Io(io) if io.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            _ => return Err(fail(e.to_string())),
        },
    };
    let header = r.headers().map_err(|e| fail(e.to_string()))?.iter().collect::<Vec<_>>().join(",");
    if header != ERRORS_HEADER {
        return Err(fail(format!("expected the header {ERRORS_HEADER:?}, got {header:?} (written by another version? run `orchestrator analyse` again)")));
    }
    let mut rows = Vec::new();
    for (i, row) in r.deserialize::<ErrorRow>().enumerate() {
        let row = row.map_err(|e| fail(format!("line {}: {e}", i + 2)))?;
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
