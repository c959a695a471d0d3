//! Turns a run directory into what a user reads: `errors.csv`, `summary.json` and the table.
//!
//! Everything is derived from files the processes wrote: the plant's ground truth
//! (`trajectory.csv`, and `plant.jsonl` when the run had a plant process) and each agent's own
//! log (`agent-K.jsonl`: the slot it flew and when, its assignments, its coupling gain). The
//! position tracking error of UAV i at time t is `|p_i - p_0 - f_i|` with f_i the formation
//! offset of the slot UAV i itself was flying then.
//!
//! [`analyse`] does four things, one module each: `read` the files, `measure` the figures
//! (errors, separation, membership changes in `changes`), `judge` the mission's expectations
//! on them, and `render` the table ([`render()`]). The rules it shares with the checker and the
//! rest of the orchestrator are not its own: the minimum separation and the tracking error are
//! [`crate::measure`]'s, the radio graph's diameter and the optimality solver for more than 8
//! rows are the checker's ([`crate::check`]).

mod changes;
mod judge;
mod measure;
mod read;
mod render;
pub mod vehicles;

#[cfg(test)]
mod tests;

pub use render::render;

use anyhow::Result;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;
use uav_contract::records::write_errors;
use uav_contract::scenario::Scenario;

/// Errors at or below this count as converged (m), for "time it first stayed below".
pub const CONVERGED_M: f64 = 0.5;

/// Per-UAV figures of the summary.
#[derive(Clone, Debug, Serialize)]
pub struct UavSummary {
    /// Id.
    pub uav: u16,
    /// Still flying at the end.
    pub survived: bool,
    /// Last time it was in the world, s.
    pub last_seen: f64,
    /// Error at its last sample, m.
    pub final_error: f64,
    /// Max error over the last 5 s of its presence, m.
    pub max_error_last_5s: f64,
    /// RMS error over the last 5 s of its presence, m.
    pub rms_error_last_5s: f64,
    /// Time from which its error stayed below 0.5 m (None: never).
    pub converged_at: Option<f64>,
    /// Last logged coupling gain c_i.
    pub final_c: Option<f64>,
    /// Final slot and formation size.
    pub slot: Option<(u16, usize)>,
    /// Avoidance manoeuvres started.
    pub avoidance_manoeuvres: usize,
    /// Tracks the safety shield (`method = "shielded"`) engaged: conflicts Algorithm 3's
    /// manoeuvres alone did not resolve.
    pub shield_interventions: usize,
}

/// One membership change, as the survivors handled it.
#[derive(Clone, Debug, Serialize)]
pub struct MembershipChange {
    /// Members of the new view.
    pub members: Vec<u16>,
    /// Agreed fault tick t_f.
    pub fault_tick: u64,
    /// Earliest tick a survivor detected a loss (by its own timeout).
    pub detection_tick: Option<u64>,
    /// Latest tick a member decided.
    pub decision_tick: u64,
    /// Max message rounds a member needed.
    pub rounds: u64,
    /// Diameter of the survivors' radio graph at t_f (None: disconnected).
    pub diameter: Option<u32>,
    /// Members that logged a decision for this view.
    pub decided_by: Vec<u16>,
    /// Every member decided, all decisions identical.
    pub agreed: bool,
    /// The decision is optimal for the logged matrix (checked independently).
    pub optimal: bool,
    /// A later view replaced this one before every member decided.
    pub superseded: bool,
    /// Slot map.
    pub slots: BTreeMap<u16, u16>,
    /// When the change began, s: the earliest scheduled kill, rejoin, freeze, actuator fault or
    /// separating link cut; else the earliest `agent_down`, `agent_landed`, `failsafe_landed`
    /// of a UAV that left or `agent_rejoined` of one that came back in `plant.jsonl` (a kill or
    /// a spawn by hand); else when the plant last stopped hearing a lost UAV (a deadline
    /// missed); else the last time a lost UAV was in the world (None: nothing explains it).
    pub fault_s: Option<f64>,
    /// The agreed fault time t_f, s.
    pub t_f_s: f64,
    /// First detection by a survivor's own timeout, s after `fault_s`.
    pub detected_after_s: Option<f64>,
    /// The last member's decision, s after `fault_s`.
    pub decided_after_s: Option<f64>,
    /// From when every member stayed below 0.5 m (until the next change or the end), s after
    /// `fault_s` (None: never, or superseded).
    pub reformed_after_s: Option<f64>,
}

/// How an expectation came out.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Judgement {
    /// Held.
    Pass,
    /// Did not hold over what the run reached.
    Fail,
    /// The run ended (interrupted, crashed) before the window this speaks of.
    NotReached,
    /// Nothing to measure: e.g. no membership change in a run without faults.
    NotMeasured,
}

impl Judgement {
    /// The word the table prints.
    pub fn label(self) -> &'static str {
        match self {
            Judgement::Pass => "PASS",
            Judgement::Fail => "FAIL",
            Judgement::NotReached => "NOT REACHED",
            Judgement::NotMeasured => "NOT MEASURED",
        }
    }
}

/// One expectation of the mission, measured and judged (an entry of `summary.json`'s
/// `expectations`).
#[derive(Clone, Debug, Serialize)]
pub struct ExpectationResult {
    /// What was expected.
    pub expectation: String,
    /// True when it held (`status` is `pass`).
    pub pass: bool,
    /// Pass, fail, not reached or not measured.
    pub status: Judgement,
    /// What was measured, in words (with the span it covers), or why nothing was.
    pub measured: String,
    /// The measured figure as one number where there is one (the largest error of a window,
    /// the smallest distance, the most rounds an agreement took), for sweeps and scripts.
    pub worst: Option<f64>,
}

/// The run's summary (`summary.json`).
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Simulated seconds covered by the trajectory.
    pub simulated_s: f64,
    /// Per-UAV figures.
    pub uavs: Vec<UavSummary>,
    /// Membership changes.
    pub membership_changes: Vec<MembershipChange>,
    /// Minimum distance between two UAVs over the whole run, m (None: no two UAVs flew at
    /// once). An expectation's own span is in its `measured` text.
    pub min_uav_distance: Option<f64>,
    /// Ticks at which the plant went on without a live agent's answer (its tick deadline passed:
    /// a cut link, a stopped or overloaded process), per UAV. A run with any may differ from
    /// the in-process simulation of the same mission.
    pub deadline_misses: BTreeMap<u16, u64>,
    /// Minimum distance of any UAV to each obstacle centre over the whole run, m (null: no UAV
    /// was in the world).
    pub min_obstacle_distance: Vec<f64>,
    /// Each expectation, judged.
    pub expectations: Vec<ExpectationResult>,
    /// How the run ended (`completed`, or why it stopped early).
    pub ended: String,
    /// Every expectation passed.
    pub pass: bool,
    /// `PASS`, `FAIL` (some expectation failed over what ran), or `INCOMPLETE` (the run ended
    /// early and nothing it reached failed).
    pub result: String,
    /// Each MAVLink vehicle's last mode, armed state, failsafes and link health (empty: the
    /// run flew the plant's bodies).
    pub vehicles: Vec<vehicles::VehicleView>,
}

/// Analyses `dir` (written by a run or a simulation of `s`), writes `errors.csv` and
/// `summary.json`, and returns the summary.
pub fn analyse(s: &Scenario, dir: &Path) -> Result<Summary> {
    let files = read::RunFiles::read(s, dir)?;
    let m = measure::measure(s, &files);
    write_errors(&dir.join("errors.csv"), &m.error_rows)?;
    let judged = judge::judge(s, &files, &m);
    let summary = Summary {
        scenario: s.name.clone(),
        simulated_s: m.end_t,
        uavs: m.uavs,
        membership_changes: m.changes,
        min_uav_distance: crate::measure::min_separation(&m.closest, crate::measure::Span::WHOLE).map(|c| c.d),
        deadline_misses: m.deadline_misses.iter().fold(BTreeMap::new(), |mut n, (u, _)| {
            *n.entry(*u).or_insert(0) += 1;
            n
        }),
        min_obstacle_distance: m.min_obs,
        expectations: judged.expectations,
        ended: judged.ended,
        pass: judged.pass,
        result: judged.result,
        vehicles: files.vehicles.0.values().cloned().collect(),
    };
    std::fs::write(dir.join("summary.json"), serde_json::to_string_pretty(&summary)?)?;
    Ok(summary)
}
