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
