//! The checks of [`super::check_run`] after a decision: re-convergence of an epoch, the
//! run-wide separation and the reincarnation check.

use super::views::{list, Ctx};
use super::*;
use crate::measure::{min_separation, Span};

impl Ctx<'_> {
    pub(super) fn reconvergence(&self, e: &EpochCheck, decided: u64, end: u64) -> Reconvergence {
        let nm = |d: String| Reconvergence { outcome: Outcome::NotMeasured, seconds: None, detail: d };
        let Some(errors) = self.errors else { return nm("no errors.csv".into()) };
        let (td, te) = (decided as f64 * self.s.control_period(), end as f64 * self.s.control_period());
        let (mut worst, mut never, mut short, mut held) = (None::<f64>, Vec::new(), Vec::new(), Vec::new());
        let mut why = Vec::new();
        for &m in &e.members {
            if !self.alive(m, decided) {
                continue;
            }
            if self.logs.get(&m).is_some_and(|l| l.held_in(decided, end)) {
                held.push(m);
                continue;
            }
            let until = self.tr.and_then(|t| t.last_seen(m)).map_or(te, |l| l.min(te));
            let series: Vec<(f64, f64)> =
                errors.get(&m).into_iter().flatten().copied().filter(|x| x.0 >= td && x.0 <= until).collect();
            if series.is_empty() {
                continue;
            }
            match series.iter().rposition(|x| x.1 >= RECONVERGED_M) {
                None => worst = Some(worst.unwrap_or(0.0).max(0.0)),
                Some(k) if k + 1 < series.len() => worst = Some(worst.unwrap_or(0.0).max(series[k + 1].0 - td)),
                Some(k) => {
                    let first_below = series.iter().find(|x| x.1 < RECONVERGED_M).map(|x| format!("{:.2}", x.0));
                    why.push(format!(
                        "UAV {m}: first below at {} s, last >= {RECONVERGED_M} m at {:.2} s ({:.3} m)",
                        first_below.unwrap_or_else(|| "-".into()),
                        series[k].0,
                        series[k].1
                    ));
                    if until - td >= NEVER_AFTER_S {
                        never.push(m)
                    } else {
                        short.push(m)
                    }
                }
            }
        }
        let held_note = if held.is_empty() {
            String::new()
        } else {
            format!("; {} held station (no target information), not measured", list(held))
        };
        if !never.is_empty() {
            return Reconvergence {
                outcome: Outcome::Fail,
                seconds: None,
                detail: format!(
                    "UAV(s) {} never stayed below {RECONVERGED_M} m in the {:.1} s after the decision ({}){held_note}",
                    list(never),
                    te - td,
                    why.join("; ")
                ),
            };
        }
        if !short.is_empty() {
            return nm(format!("UAV(s) {} not below {RECONVERGED_M} m by the epoch's end ({:.1} s < {NEVER_AFTER_S} s after the decision){held_note}", list(short), te - td));
        }
        match worst {
            Some(w) => Reconvergence {
                outcome: Outcome::Pass,
                seconds: Some(w),
                detail: format!(
                    "every measured member below {RECONVERGED_M} m from {w:.2} s after the decision{held_note}"
                ),
            },
            None => nm(format!("no error samples of the members in the epoch{held_note}")),
        }
    }

    /// Run-wide minimum UAV-UAV distance, against the scenario's expectation.
    pub fn separation(&self) -> Separation {
        let closest = self.tr.map(|t| t.closest.as_slice()).unwrap_or(&[]);
        let min = min_separation(closest, Span::WHOLE).map(|c| (c.d, c.t, c.a, c.b));
        let expected = self.s.expect.iter().find_map(|e| match e {
            Expectation::MinUavDistance { limit, from } => Some((*limit, *from)),
            _ => None,
        });
        let overall = min
            .map(|m| format!("min {:.3} m at t={:.2} s (UAVs {} and {})", m.0, m.1, m.2, m.3))
            .unwrap_or_else(|| "no two UAVs sampled together".into());
        let finding = match expected {
            None => Finding::not_measured(format!("{overall}; no min_uav_distance expectation")),
            Some((limit, from)) => match min_separation(closest, Span::since(from)) {
                None => Finding::not_measured(format!("{overall}; no sample from {from} s")),
                Some(c) => Finding::new(
                    if c.d >= limit { Outcome::Pass } else { Outcome::Fail },
                    format!(
                        "{overall}; from {from} s: {:.3} m at t={:.2} s (UAVs {} and {}), expected >= {limit} m",
                        c.d, c.t, c.a, c.b
                    ),
                ),
            },
        };
        Separation { min, expected, finding }
    }

    /// Every `reincarnated` event: rejoined a later agreed view, or never flew again.
    pub fn reincarnations(&self, epochs: &[EpochCheck]) -> Vec<Reincarnation> {
        let mut out = Vec::new();
        for (&u, l) in self.logs {
            for &(tick, incarnation) in &l.reincarnated {
                let rejoined = epochs
                    .iter()
                    .find(|e| e.agreement == Agreement::Agreed && e.members.contains(&u) && e.fault_tick >= tick);
                let after = (tick + self.timeout_ticks()) as f64 * self.s.control_period();
                let flies = self.tr.and_then(|t| t.last_seen(u)).is_some_and(|l| l > after);
                let finding = match rejoined {
                    Some(e) => {
                        Finding::new(Outcome::Pass, format!("member of the agreed view n={} t_f={}", e.n, e.fault_tick))
                    }
                    None if !flies => Finding::new(Outcome::Pass, "never flew again"),
                    None if tick + self.timeout_ticks() * 4 > self.end_tick => {
                        Finding::not_measured("the run ended before it could rejoin")
                    }
                    None => Finding::new(
                        Outcome::Fail,
                        format!("still flying after tick {tick} but in no later agreed view"),
                    ),
                };
                out.push(Reincarnation { uav: u, tick, incarnation, finding });
            }
        }
        out
    }
}
