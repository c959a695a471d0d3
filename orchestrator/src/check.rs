//! An independent checker of a finished run directory (`orchestrator analyse --strict`).
//!
//! # What it checks
//!
//! A *view* is a member set with its agreed fault tick t_f, as agents logged it in `membership`
//! and `assignment` events of `agent-K.jsonl` (the view of the launch, all UAVs with the slots
//! of their `started` events, is checked too, as `initial`). Per view:
//!
//! 1. **Agreement.** Every member logged an `assignment` for the view, all with the same member
//!    set, slot map and cost matrix (`agreed`). A member that is no longer in the world (no
//!    trajectory sample) or that the plant reported not answering (`deadline_missed` until
//!    `agent_responsive` in `plant.jsonl`) before the view's deadline is excused. A view nobody, or only some members,
//!    decided is `superseded` (not a failure) only when every member that did not decide moved
//!    on to another view (logged a `membership` or `assignment` for it) by the view's deadline:
//!    start + diameter + extra rounds, where start = max(t_f, first tick a member logged the
//!    view), diameter is the members' radio graph at t_f (scenario links minus the link cuts in
//!    force) and extra rounds the scenario's `assignment_agreed` allowance (2 by default). Rows
//!    need diameter rounds to reach everyone, so a view replaced within that time could not
//!    have been decided; two kills three ticks apart are told apart from a stuck view this way.
//!    A view whose members' graph is disconnected cannot be decided at all; its deadline is
//!    start + silence timeout + n ticks (the time to detect the cut). Otherwise it is a failure:
//!    `disagreed` (decisions differ), `partial` or `undecided`. A view the run ended too early
//!    to judge is `not measured`.
//! 2. **Slots.** The decided map is a bijection from the members onto 1..=n; and from the
//!    agents' own `slot`/`started` events, at the decision tick + [`SLOT_CHECK_AFTER_TICKS`] and
//!    at the last tick of the epoch (before any member decides a later view), every member still
//!    in the world flies its decided slot of n, and no two fly the same slot of the same n. A
//!    UAV that logged `reincarnated` must not fly a slot of a view it is not a member of.
//! 3. **Optimality**, for every n. Each member's row is recomputed from the plant's ground
//!    truth: its position at t_f (cubic Hermite between the `trajectory.csv` samples around
//!    t_f, with their velocities) to every slot point of the n-slot circle around the true
//!    target position at t_f. That matrix is solved by a second solver, the `pathfinding`
//!    crate's Kuhn-Munkres on micrometre integers (not the project's Jonker-Volgenant). The
//!    decided assignment's ground-truth cost must be within `2 n eps + n um` of that optimum,
//!    eps = [`ROW_TOLERANCE_M`]: if every logged entry is within eps of the truth, an assignment
//!    optimal for the logged matrix costs at most 2 n eps more than the true optimum, so a larger
//!    gap is not estimation error. Costs are compared, never assignment identity, so near-ties
//!    cannot fail. The decision must also be optimal for its own logged matrix (second solver,
//!    within n um). The max |logged - truth| entry is reported (above eps the detail says so).
//!    While it is below eps the ground-truth verdict follows from the logged one; it bites when
//!    the agents' rows are off by more than eps and that made the decision measurably worse in
//!    the real world. Views a member entered holding station (no target information, rows on a
//!    stale target) are not judged against the truth.
//! 4. **Separation.** Minimum UAV-UAV distance over the whole trajectory and per epoch, judged
//!    against the scenario's `min_uav_distance` expectation when it has one.
//! 5. **Re-convergence.** After each decided change, the time until every member's tracking
//!    error (`errors.csv`, written by the analysis, which the caller runs first) stays below
//!    [`RECONVERGED_M`] for the rest of the epoch; "never" fails only when the member's epoch
//!    lasted at least [`NEVER_AFTER_S`] past the decision, else it is "not reached". Members
//!    holding station (no target information, e.g. the blind half of a partition) are not
//!    measured.
//! 6. **Reincarnation.** A UAV that logged `reincarnated` (declared departed while alive, e.g.
//!    frozen by SIGSTOP) must appear in a later agreed view, or never fly again.
//!
//! Nothing to check (no membership change, an empty window) is "not measured", never a pass.
//!
//! # Why it is independent
//!
//! It takes nothing from `analysis` and reads the files again with its own strict readers (a
//! malformed line is an error naming file:line). Optimality is judged on the plant's ground
//! truth, not only on the rows the agents logged, with a solver from another crate; agreement
//! is judged from every member's log, and membership views nobody decided are looked for, not
//! skipped. From the project it uses only the definitions it checks against: the scenario
//! model, the formation's slot points (`Circle::slot_point`, eq. 32) and the minimum separation
//! ([`crate::measure::min_separation`]). The rules it owns are lent the other way: the
//! analysis judges "within the diameter" and optimality above 8 rows by this module's `truth`
//! (the graph diameter with the scheduled link cuts applied, the second solver), so
//! `summary.json` and `check.json` cannot disagree on them.

mod after;
mod read;
mod render;
pub(crate) mod truth;
mod views;

pub use render::render_check;

#[cfg(test)]
mod tests;

use anyhow::Result;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use uav_contract::scenario::{Expectation, Scenario};

/// Estimation error allowed per matrix entry, m (the optimality tolerance is 2 n of it). An
/// agent computes its row at the tick it learns the view (a few ticks after t_f, ~10 in
/// ring64) by propagating its current position back to t_f at its current velocity, and the
/// target's last fix forward: off by about a (k dt)^2 / 2. Measured: below 0.1 mm in every
/// run except the blind half of fire6-partition (7 mm: its last target fix is a silence
/// timeout old). 1 cm covers that without hiding a wrong row.
pub const ROW_TOLERANCE_M: f64 = 0.01;
/// Tracking error below which a UAV counts as re-converged, m.
pub const RECONVERGED_M: f64 = 0.5;
/// A member that never re-converged fails only when its epoch lasted this long, s.
pub const NEVER_AFTER_S: f64 = 40.0;
/// The first flown-slot check is this many ticks after the decision.
pub const SLOT_CHECK_AFTER_TICKS: u64 = 5;

/// Verdict of one check.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Checked and held.
    Pass,
    /// Checked and did not hold.
    Fail,
    /// Nothing to check (never a pass).
    NotMeasured,
}

/// A check's verdict and what was seen.
#[derive(Clone, Debug, Serialize)]
pub struct Finding {
    /// The verdict.
    pub outcome: Outcome,
    /// What was measured or why nothing was.
    pub detail: String,
}

impl Finding {
    fn new(outcome: Outcome, detail: impl Into<String>) -> Self {
        Self { outcome, detail: detail.into() }
    }
    fn not_measured(detail: impl Into<String>) -> Self {
        Self::new(Outcome::NotMeasured, detail)
    }
}

/// How a view ended (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Agreement {
    /// The launch view (slots from `started`).
    Initial,
    /// Every member decided the same.
    Agreed,
    /// Replaced by a later view before its members could decide.
    Superseded,
    /// Decisions differ (failure).
    Disagreed,
    /// Some members decided, others neither decided nor moved on in time (failure).
    Partial,
    /// Logged, not superseded in time, decided by nobody (failure).
    Undecided,
    /// Cannot be judged (the run ended first, or only non-members logged it).
    NotMeasured,
}

/// Optimality of a decision against the ground truth.
#[derive(Clone, Debug, Serialize)]
pub struct Optimality {
    /// Verdict.
    pub outcome: Outcome,
    /// What was measured.
    pub detail: String,
    /// Ground-truth cost of the decided assignment, m.
    pub truth_cost: Option<f64>,
    /// Ground-truth optimum (second solver), m.
    pub truth_optimum: Option<f64>,
    /// truth_cost - truth_optimum, m.
    pub gap_m: Option<f64>,
    /// Accepted gap, m.
    pub tolerance_m: Option<f64>,
    /// Max |logged row entry - ground-truth entry|, m.
    pub max_row_deviation_m: Option<f64>,
}

/// Re-convergence after a decided change.
#[derive(Clone, Debug, Serialize)]
pub struct Reconvergence {
    /// Verdict.
    pub outcome: Outcome,
    /// Seconds from the decision until every measured member stayed below 0.5 m.
    pub seconds: Option<f64>,
    /// What was measured.
    pub detail: String,
}

/// The checks of one view.
#[derive(Clone, Debug, Serialize)]
pub struct EpochCheck {
    /// Members, ascending.
    pub members: Vec<u16>,
    /// Agreed fault tick t_f.
    pub fault_tick: u64,
    /// Formation size.
    pub n: usize,
    /// How the view ended.
    pub agreement: Agreement,
    /// Why.
    pub agreement_detail: String,
    /// Members that logged a `membership` for it.
    pub logged_by: Vec<u16>,
    /// Members that logged an `assignment` for it.
    pub decided_by: Vec<u16>,
    /// Latest decision tick.
    pub decision_tick: Option<u64>,
    /// Radio graph diameter among the members at t_f (None: disconnected).
    pub diameter: Option<u32>,
    /// Tick by which the view had to be decided or replaced.
    pub deadline_tick: Option<u64>,
    /// Last tick of the epoch (before a member decided a later view, or the run's end).
    pub end_tick: Option<u64>,
    /// The decided slot map.
    pub slots: BTreeMap<u16, u16>,
    /// The slot map is a bijection onto 1..=n.
    pub slot_map: Finding,
    /// The slots the members flew.
    pub slots_flown: Finding,
    /// Ground-truth optimality.
    pub optimality: Optimality,
    /// Minimum UAV-UAV distance over the epoch, m.
    pub min_uav_distance: Option<f64>,
    /// Re-convergence.
    pub reconvergence: Reconvergence,
}

/// UAV-UAV separation over the run.
#[derive(Clone, Debug, Serialize)]
pub struct Separation {
    /// Minimum distance, m, the time and the pair.
    pub min: Option<(f64, f64, u16, u16)>,
    /// The scenario's expectation (limit m, from s).
    pub expected: Option<(f64, f64)>,
    /// Verdict against it.
    pub finding: Finding,
}

/// A UAV that logged `reincarnated`.
#[derive(Clone, Debug, Serialize)]
pub struct Reincarnation {
    /// Which.
    pub uav: u16,
    /// When.
    pub tick: u64,
    /// Its new incarnation.
    pub incarnation: u64,
    /// Rejoined or never flew again.
    pub finding: Finding,
}

/// What [`check_run`] found (`check.json`).
#[derive(Clone, Debug, Serialize)]
pub struct CheckReport {
    /// Scenario name.
    pub scenario: String,
    /// Simulated seconds covered by the trajectory.
    pub simulated_s: f64,
    /// Every view, in fault-tick order; the first is the launch view.
    pub epochs: Vec<EpochCheck>,
    /// Separation.
    pub separation: Separation,
    /// Reincarnated UAVs.
    pub reincarnations: Vec<Reincarnation>,
    /// The plant's agent_down / agent_landed / agent_rejoined / finished events.
    pub plant_events: Vec<String>,
    /// Missing files and other remarks.
    pub notes: Vec<String>,
    /// Every failed check, one line each.
    pub failures: Vec<String>,
    /// Fail when a check failed; NotMeasured when there was no membership change to check.
    pub verdict: Outcome,
}

/// Checks the run directory `dir` of a run of `s`. Run the analysis first (it writes
/// `errors.csv`). Errors only on unreadable or malformed files.
pub fn check_run(s: &Scenario, dir: &Path) -> Result<CheckReport> {
    let mut notes = Vec::new();
    let tr = read::trajectory(dir)?;
    if tr.is_none() {
        notes.push("no trajectory.csv: ground truth not measured".into());
    }
    let mut logs = BTreeMap::new();
    for uav in 1..=s.n() as u16 {
        match read::agent(dir, uav)? {
            Some(l) => {
                logs.insert(uav, l);
            }
            None => notes.push(format!("no agent-{uav}.jsonl")),
        }
    }
    let errors = read::errors(dir)?;
    if errors.is_none() {
        notes.push("no errors.csv (run the analysis first): re-convergence not measured".into());
    }
    // Plant ticks are plant steps; agents count control periods.
    let every = s.control_every();
    let plant = read::plant(dir)?.map(|v| v.into_iter().map(|(e, k, u)| (e, k / every, u)).collect::<Vec<_>>());
    // Agents the plant stopped waiting for (deadline missed) until they answered again.
    let mut stalled: BTreeMap<u16, Vec<(u64, u64)>> = BTreeMap::new();
    for (ev, k, u) in plant.iter().flatten() {
        let Some(u) = u else { continue };
        let v = stalled.entry(*u).or_default();
        match ev.as_str() {
            "deadline_missed" if v.last().is_none_or(|x| x.1 != u64::MAX) => v.push((*k, u64::MAX)),
            "agent_responsive" => {
                if let Some(x) = v.last_mut().filter(|x| x.1 == u64::MAX) {
                    x.1 = *k;
                }
            }
            _ => {}
        }
    }
    let plant_events: Vec<String> = plant
        .iter()
        .flatten()
        .filter(|(e, ..)| !matches!(e.as_str(), "deadline_missed" | "agent_responsive"))
        .map(|(e, k, u)| format!("{e} tick {k}{}", u.map(|u| format!(" uav {u}")).unwrap_or_default()))
        .collect();
    let end_tick = match &tr {
        Some(t) => (t.end_t / s.control_period()).round() as u64,
        None => logs
            .values()
            .flat_map(|l| l.views.iter().map(|v| v.0).chain(l.slots.iter().map(|x| x.0)))
            .max()
            .unwrap_or(0),
    };
    let extra_rounds = s
        .expect
        .iter()
        .find_map(|e| match e {
            Expectation::AssignmentAgreed { extra_rounds } => Some(*extra_rounds as u64),
            _ => None,
        })
        .unwrap_or(2);
    let ctx = views::Ctx { s, logs: &logs, tr: tr.as_ref(), errors: errors.as_ref(), stalled, end_tick, extra_rounds };
    let keys: BTreeSet<(u64, Vec<u16>)> =
        logs.values().flat_map(|l| l.views.iter().map(|(_, (m, ft))| (*ft, m.clone()))).collect();
    let mut epochs = vec![ctx.initial()];
    for (ft, members) in &keys {
        epochs.push(ctx.view(members, *ft));
    }
    let separation = ctx.separation();
    let reincarnations = ctx.reincarnations(&epochs);
    let mut failures = Vec::new();
    for e in &epochs {
        let name = view_name(e, s.n());
        if matches!(e.agreement, Agreement::Disagreed | Agreement::Partial | Agreement::Undecided) {
            failures.push(format!("{name}: agreement: {:?}: {}", e.agreement, e.agreement_detail).to_lowercase());
        }
        for (what, f) in [("slot map", &e.slot_map), ("slots flown", &e.slots_flown)] {
            if f.outcome == Outcome::Fail {
                failures.push(format!("{name}: {what}: {}", f.detail));
            }
        }
        if e.optimality.outcome == Outcome::Fail {
            failures.push(format!("{name}: optimality: {}", e.optimality.detail));
        }
        if e.reconvergence.outcome == Outcome::Fail {
            failures.push(format!("{name}: re-convergence: {}", e.reconvergence.detail));
        }
    }
    if separation.finding.outcome == Outcome::Fail {
        failures.push(format!("separation: {}", separation.finding.detail));
    }
    for r in reincarnations.iter().filter(|r| r.finding.outcome == Outcome::Fail) {
        failures.push(format!("reincarnated UAV {}: {}", r.uav, r.finding.detail));
    }
    let verdict = if !failures.is_empty() {
        Outcome::Fail
    } else if epochs.len() <= 1 {
        Outcome::NotMeasured
    } else {
        Outcome::Pass
    };
    Ok(CheckReport {
        scenario: s.name.clone(),
        simulated_s: tr.as_ref().map(|t| t.end_t).unwrap_or(0.0),
        epochs,
        separation,
        reincarnations,
        plant_events,
        notes,
        failures,
        verdict,
    })
}

fn view_name(e: &EpochCheck, n_all: usize) -> String {
    if e.agreement == Agreement::Initial {
        return "initial view".into();
    }
    let out: Vec<u16> = (1..=n_all as u16).filter(|u| !e.members.contains(u)).collect();
    format!("view n={} out={out:?} t_f={}", e.n, e.fault_tick)
}
