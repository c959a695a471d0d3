//! The analysis's second job: each expectation of the mission against what was measured, and
//! the run's result. A window the run never reached is "not reached", nothing to measure is
//! "not measured", and every result says in words what it saw (never an empty text, never
//! `inf` or `NaN` as a figure).

use super::measure::Measured;
use super::read::RunFiles;
use super::{ExpectationResult, Judgement, MembershipChange};
use crate::measure::{min_separation, Span};
use uav_contract::records::PlantEvent;
use uav_contract::scenario::{Expectation, Fault, Scenario, Who};

/// What the run reached, for judging expectations.
struct Reach {
    /// The mission ran to its end.
    completed: bool,
    /// Last simulated time recorded, s.
    until: f64,
    /// A UAV went down or left (so a membership change was due).
    fault_seen: bool,
}

/// How the run came out as a whole.
pub(super) struct Judged {
    pub expectations: Vec<ExpectationResult>,
    pub pass: bool,
    pub result: String,
    pub ended: String,
}

/// Judges every expectation of `s` on the run `f` as measured in `m`.
pub(super) fn judge(s: &Scenario, f: &RunFiles, m: &Measured) -> Judged {
    let reach = Reach {
        completed: f.completed,
        until: m.end_t,
        fault_seen: f.logs.values().any(|l| !l.lost.is_empty())
            || f.plant.iter().any(|l| matches!(l.event, PlantEvent::AgentDown { .. } | PlantEvent::AgentLanded { .. }))
            || s.all_faults().iter().any(|x| matches!(x, Fault::Kill { at, .. } if *at < m.end_t)),
    };
    let expectations: Vec<ExpectationResult> = s.expect.iter().map(|e| expectation(s, e, m, &reach)).collect();
    let failed = expectations.iter().any(|v| v.status == Judgement::Fail);
    let pass = expectations.iter().all(|v| v.pass);
    let ended = f.ending.as_ref().map(|e| e.to_string()).unwrap_or_else(|| {
        if f.completed {
            "completed".into()
        } else {
            "did not finish (no end recorded: the orchestrator or the plant was killed?)".into()
        }
    });
    let result = if failed {
        "FAIL"
    } else if pass {
        "PASS"
    } else {
        "INCOMPLETE"
    };
    Judged { expectations, pass, result: result.into(), ended }
}

/// One expectation, measured and judged.
fn expectation(s: &Scenario, e: &Expectation, m: &Measured, r: &Reach) -> ExpectationResult {
    let eps = 1e-9;
    let window_unreached = |until: f64| !r.completed && until > r.until + eps;
    let (raw, measured_something) = measured(s, e, m);
    let status = match e {
        Expectation::MaxErrorBelow { until, .. }
        | Expectation::MaxErrorAbove { until, .. }
        | Expectation::FarSideErrorBelow { until, .. }
            if window_unreached(*until) =>
        {
            Judgement::NotReached
        }
        Expectation::MinUavDistance { from, .. } if !measured_something => {
            if !r.completed && *from > r.until {
                Judgement::NotReached
            } else {
                Judgement::NotMeasured
            }
        }
        Expectation::MinObstacleDistance { .. } if r.until <= 0.0 => Judgement::NotMeasured,
        Expectation::AssignmentAgreed { .. } if m.changes.iter().all(|c| c.superseded) && !r.fault_seen => {
            Judgement::NotMeasured
        }
        _ if raw.pass => Judgement::Pass,
        _ => Judgement::Fail,
    };
    ExpectationResult { pass: status == Judgement::Pass, status, ..raw }
}

/// The figure an expectation speaks of, as an unjudged result (`pass` says whether the figure
/// holds), and whether there was anything to measure.
fn measured(s: &Scenario, e: &Expectation, m: &Measured) -> (ExpectationResult, bool) {
    let result = |expectation: String, pass: bool, measured: String, worst: Option<f64>| ExpectationResult {
        expectation,
        pass,
        status: Judgement::Pass,
        measured,
        worst: worst.filter(|w| w.is_finite()),
    };
    match e {
        Expectation::MaxErrorBelow { from, until, limit, who } => {
            let w = window_max(s, m, *from, *until, *who);
            let text = format!("max error over [{from}, {until}) s below {limit} m ({who:?})").to_lowercase();
            let worst = w.iter().map(|x| x.1).reduce(f64::max);
            (result(text, !w.is_empty() && w.iter().all(|x| x.1 < *limit), fmt_max(&w), worst), !w.is_empty())
        }
        Expectation::MaxErrorAbove { from, until, limit } => {
            let w = window_max(s, m, *from, *until, Who::All);
            let text = format!("max error over [{from}, {until}) s above {limit} m (divergence)");
            let worst = w.iter().map(|x| x.1).reduce(f64::max);
            (result(text, w.iter().any(|x| x.1 > *limit), fmt_max(&w), worst), !w.is_empty())
        }
        Expectation::MinObstacleDistance { limit } => {
            let text = format!("no UAV closer than {limit} m to an obstacle centre");
            let flew = m.min_obs.iter().all(|d| d.is_finite());
            let seen = if m.min_obs.is_empty() {
                "the mission has no obstacle".to_string()
            } else if !flew {
                "no UAV was in the world".to_string()
            } else {
                m.min_obs.iter().map(|d| format!("{d:.3} m")).collect::<Vec<_>>().join(", ")
            };
            let pass = !m.min_obs.is_empty() && m.min_obs.iter().all(|d| *d >= *limit);
            let worst = m.min_obs.iter().copied().reduce(f64::min);
            (result(text, pass, seen, worst), flew && !m.min_obs.is_empty())
        }
        Expectation::MinUavDistance { limit, from } => {
            let text = format!("no two UAVs closer than {limit} m (from {from} s)");
            let span = Span::since(*from);
            let words = span.describe(m.start_t);
            match min_separation(&m.closest, span) {
                Some(c) => (result(text, c.d >= *limit, format!("closest {:.3} m {words}", c.d), Some(c.d)), true),
                None => (result(text, true, format!("no two UAVs flew at once {words}"), None), false),
            }
        }
        Expectation::FarSideErrorBelow { from, until, limit, obstacle } => {
            let text = format!("far-side error over [{from}, {until}) s below {limit} m");
            let w: Vec<f64> = m.far_side.iter().filter(|x| x.0 >= *from && x.0 < *until).map(|x| x.1).collect();
            let worst = w.iter().copied().fold(0.0, f64::max);
            if m.far_side.is_empty() {
                (result(text, false, format!("no UAV was on the far side of obstacle {obstacle}"), None), false)
            } else {
                (result(text, worst < *limit, format!("worst {worst:.3} m"), Some(worst)), true)
            }
        }
        Expectation::AssignmentAgreed { extra_rounds } => {
            let judged: Vec<&MembershipChange> = m.changes.iter().filter(|c| !c.superseded).collect();
            // Slots agreed at take-off (`assign_at_start`): the rows wait until the target's
            // position has crossed the graph, so twice the diameter.
            let hops = |c: &MembershipChange, d: u32| {
                if c.fault_tick == 0 && s.formation.assign_at_start {
                    2 * d
                } else {
                    d
                }
            };
            let ok = !judged.is_empty()
                && judged.iter().all(|c| {
                    c.agreed && c.optimal && c.diameter.is_some_and(|d| c.rounds <= (hops(c, d) + extra_rounds) as u64)
                });
            let text = format!("every membership change agreed, optimal, within diameter + {extra_rounds} rounds");
            let seen = if judged.is_empty() {
                match m.changes.len() {
                    0 => "no membership change to judge".to_string(),
                    k => format!("no membership change to judge ({k} superseded before every member decided)"),
                }
            } else {
                judged.iter().map(|c| describe_change(c)).collect::<Vec<_>>().join("; ")
            };
            let worst = judged.iter().map(|c| c.rounds as f64).reduce(f64::max);
            (result(text, ok, seen, worst), !judged.is_empty())
        }
    }
}

fn describe_change(c: &MembershipChange) -> String {
    format!(
        "{} UAVs: {}, {}, {} rounds (graph diameter {})",
        c.members.len(),
        if c.agreed { "agreed" } else { "NOT agreed" },
        if c.optimal { "optimal" } else { "NOT optimal" },
        c.rounds,
        c.diameter.map_or("- (not connected)".to_string(), |d| d.to_string())
    )
}

/// Each UAV's largest error over [from, until) (survivors: the UAVs still sampled near
/// `until`).
fn window_max(s: &Scenario, m: &Measured, from: f64, until: f64, who: Who) -> Vec<(u16, f64)> {
    m.per
        .iter()
        .filter(|(_, series)| match who {
            Who::All => true,
            Who::Survivors => series.last().is_some_and(|x| x.0 >= until - 2.0 * s.output.sample_period),
        })
        .map(|(u, series)| (*u, series.iter().filter(|x| x.0 >= from && x.0 < until).map(|x| x.1).fold(0.0, f64::max)))
        .collect()
}

fn num(e: f64) -> String {
    if e.is_finite() && e < 1e4 {
        format!("{e:.3}")
    } else {
        format!("{e:.2e}")
    }
}

fn fmt_max(v: &[(u16, f64)]) -> String {
    let worst = v.iter().copied().max_by(|a, b| a.1.total_cmp(&b.1));
    let each = v.iter().map(|(u, e)| format!("{u}:{}", num(*e))).collect::<Vec<_>>().join(" ");
    match worst {
        Some((u, e)) => format!("worst {} m (UAV {u}); per UAV, m: {each}", num(e)),
        None => "no UAV flew in the window".to_string(),
    }
}
