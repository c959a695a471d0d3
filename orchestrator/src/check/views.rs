//! The per-view checks of [`super::check_run`]: agreement, slot map, flown slots, ground-truth
//! optimality, per-epoch separation and re-convergence, plus the run-wide separation and the
//! reincarnation check.

use super::read::{AgentLog, Decision, Trajectory};
use super::truth;
use super::*;
use crate::measure::{min_separation, Span};
use uav_contract::scenario::Scenario;

type ViewKey = (Vec<u16>, u64);

pub(super) struct Ctx<'a> {
    pub s: &'a Scenario,
    pub logs: &'a BTreeMap<u16, AgentLog>,
    pub tr: Option<&'a Trajectory>,
    pub errors: Option<&'a super::read::Errors>,
    /// Per UAV, [from, until) tick intervals the plant did not wait for it (missed deadline).
    pub stalled: BTreeMap<u16, Vec<(u64, u64)>>,
    pub end_tick: u64,
    pub extra_rounds: u64,
}

pub(super) fn list(v: impl IntoIterator<Item = u16>) -> String {
    let v: Vec<String> = v.into_iter().map(|u| u.to_string()).collect();
    format!("[{}]", v.join(","))
}

impl Ctx<'_> {
    pub(super) fn period(&self) -> f64 {
        self.s.output.sample_period
    }

    /// In the world at `tick` (unknown without a trajectory: assumed).
    pub(super) fn alive(&self, uav: u16, tick: u64) -> bool {
        self.tr.is_none_or(|t| t.present(uav, tick as f64 * self.s.control_period(), self.period()))
    }

    /// The plant reported `uav` not answering at some tick of [from, to].
    fn stalled(&self, uav: u16, from: u64, to: u64) -> bool {
        self.stalled.get(&uav).is_some_and(|v| v.iter().any(|&(a, b)| a <= to && b > from))
    }

    pub(super) fn timeout_ticks(&self) -> u64 {
        (self.s.fault_tolerance.silence_timeout / self.s.control_period()).ceil().max(1.0) as u64
    }

    /// The launch view: every UAV, the slots of its first `started` event (at tick 0, or at the
    /// first tick it answered when it started late).
    pub fn initial(&self) -> EpochCheck {
        let members: Vec<u16> = (1..=self.s.n() as u16).collect();
        let slots: BTreeMap<u16, u16> =
            self.logs.iter().filter_map(|(u, l)| l.slots.first().map(|s| (*u, s.1))).collect();
        let mut e = self.blank(&members, 0, Agreement::Initial, "launch view (slots from `started`)");
        e.decision_tick = Some(0);
        e.slots = slots;
        self.decided_checks(&mut e, 0, None);
        e.optimality.detail = "initial slots are the scenario's, not a decision".into();
        e.reconvergence = Reconvergence { outcome: Outcome::NotMeasured, seconds: None, detail: "launch".into() };
        e
    }

    fn blank(&self, members: &[u16], ft: u64, a: Agreement, detail: &str) -> EpochCheck {
        let nm = || Finding::not_measured("no decision");
        EpochCheck {
            members: members.to_vec(),
            fault_tick: ft,
            n: members.len(),
            agreement: a,
            agreement_detail: detail.into(),
            logged_by: Vec::new(),
            decided_by: Vec::new(),
            decision_tick: None,
            diameter: None,
            deadline_tick: None,
            end_tick: None,
            slots: BTreeMap::new(),
            slot_map: nm(),
            slots_flown: nm(),
            optimality: Optimality {
                outcome: Outcome::NotMeasured,
                detail: "no decision".into(),
                truth_cost: None,
                truth_optimum: None,
                gap_m: None,
                tolerance_m: None,
                max_row_deviation_m: None,
            },
            min_uav_distance: None,
            reconvergence: Reconvergence { outcome: Outcome::NotMeasured, seconds: None, detail: "no decision".into() },
        }
    }

    /// One view logged by some agent.
    pub fn view(&self, members: &[u16], ft: u64) -> EpochCheck {
        let key: ViewKey = (members.to_vec(), ft);
        let mut e = self.blank(members, ft, Agreement::NotMeasured, "");
        let mut entry: BTreeMap<u16, u64> = BTreeMap::new();
        let mut decisions: Vec<(u16, &Decision)> = Vec::new();
        for &m in members {
            let Some(l) = self.logs.get(&m) else { continue };
            if let Some((k, _)) = l.views.iter().find(|v| v.1 == key) {
                entry.insert(m, *k);
            }
            if l.memberships.iter().any(|x| x.1 == members && x.2 == ft) {
                e.logged_by.push(m);
            }
            if let Some(d) = l.decisions.iter().find(|d| d.members == members && d.fault_tick == ft) {
                decisions.push((m, d));
            }
        }
        e.decided_by = decisions.iter().map(|d| d.0).collect();
        e.decision_tick = decisions.iter().map(|d| d.1.tick).max();
        e.diameter = truth::diameter(self.s, ft as f64 * self.s.control_period(), members);
        let Some(first_entry) = entry.values().min().copied() else {
            e.agreement_detail = "logged only by UAVs outside it".into();
            return e;
        };
        let start = first_entry.max(ft);
        let deadline = match e.diameter {
            Some(d) => start + d as u64 + self.extra_rounds,
            None => start + self.timeout_ticks() + members.len() as u64,
        };
        e.deadline_tick = Some(deadline);
        let by =
            if e.diameter.is_some() { "start + diameter + extra rounds" } else { "disconnected: start + timeout + n" };
        // Members still in the world at the deadline that did not decide.
        let judged_at = deadline.min(self.end_tick);
        let undecided: Vec<u16> = members
            .iter()
            .copied()
            .filter(|m| !e.decided_by.contains(m) && self.alive(*m, judged_at) && self.logs.contains_key(m))
            .collect();
        let (stalled, undecided): (Vec<u16>, Vec<u16>) =
            undecided.into_iter().partition(|m| self.stalled(*m, start, deadline));
        let stalled_note = if stalled.is_empty() {
            String::new()
        } else {
            format!("; {} excused: not answering the plant (deadline missed)", list(stalled))
        };
        let differ: Vec<u16> = decisions
            .iter()
            .filter(|d| d.1.slots != decisions[0].1.slots || d.1.matrix != decisions[0].1.matrix)
            .map(|d| d.0)
            .collect();
        if !differ.is_empty() {
            e.agreement = Agreement::Disagreed;
            e.agreement_detail =
                format!("UAV(s) {} logged another slot map or matrix than UAV {}", list(differ), decisions[0].0);
        } else if !decisions.is_empty() && undecided.is_empty() {
            e.agreement = Agreement::Agreed;
            let gone: Vec<u16> = members.iter().copied().filter(|m| !e.decided_by.contains(m)).collect();
            e.agreement_detail = format!(
                "decided by {} by tick {}{}",
                list(e.decided_by.iter().copied()),
                e.decision_tick.unwrap_or(0),
                if gone.is_empty() { String::new() } else { format!(" ({} gone from the world)", list(gone)) }
            ) + &stalled_note;
        } else {
            // Who of the undecided moved on to another view, and when.
            let moved: Vec<(u16, Option<u64>)> = undecided
                .iter()
                .map(|&m| {
                    let from = entry.get(&m).copied().unwrap_or(start);
                    let next =
                        self.logs.get(&m).and_then(|l| l.views.iter().find(|v| v.0 >= from && v.1 != key)).map(|v| v.0);
                    (m, next)
                })
                .collect();
            let late: Vec<u16> = moved.iter().filter(|(_, k)| k.is_none_or(|k| k > deadline)).map(|x| x.0).collect();
            let when = moved
                .iter()
                .map(|(m, k)| format!("{m}@{}", k.map(|k| k.to_string()).unwrap_or("-".into())))
                .collect::<Vec<_>>()
                .join(" ");
            if late.is_empty() {
                e.agreement = Agreement::Superseded;
                e.agreement_detail = format!("replaced before tick {deadline} ({by}); moved on: {when}{stalled_note}");
            } else if deadline > self.end_tick && moved.iter().all(|(_, k)| k.is_none()) {
                e.agreement_detail = format!("the run ended (tick {}) before the deadline {deadline}", self.end_tick);
            } else {
                e.agreement = if decisions.is_empty() { Agreement::Undecided } else { Agreement::Partial };
                e.agreement_detail = format!(
                    "UAV(s) {} neither decided nor moved on by tick {deadline} ({by}, t_f {ft}, first logged {first_entry}); moved on: {when}",
                    list(late)
                );
            }
        }
        if let Some((_, d)) = decisions.first() {
            e.slots = d.slots.clone();
            let d = (*d).clone();
            let at = e.decision_tick.unwrap_or(d.tick);
            self.decided_checks(&mut e, at, Some(&d));
        }
        e
    }

    /// Slot map, flown slots, optimality, separation and re-convergence of a decided view.
    fn decided_checks(&self, e: &mut EpochCheck, decided: u64, d: Option<&Decision>) {
        let n = e.n;
        let held: BTreeSet<u16> = e.slots.values().copied().collect();
        let missing: Vec<u16> = e.members.iter().copied().filter(|m| !e.slots.contains_key(m)).collect();
        let strangers: Vec<u16> = e.slots.keys().copied().filter(|u| !e.members.contains(u)).collect();
        let bad: Vec<u16> = held.iter().copied().filter(|s| *s == 0 || *s as usize > n).collect();
        let twice = e.slots.len() - held.len();
        e.slot_map = if missing.is_empty() && strangers.is_empty() && bad.is_empty() && twice == 0 && held.len() == n {
            Finding::new(Outcome::Pass, format!("bijection onto 1..={n}"))
        } else {
            Finding::new(Outcome::Fail, format!(
                "not a bijection onto 1..={n}: members without a slot {}, non-members {}, slots out of range {}, {twice} slot(s) held twice, {} of {n} slots covered",
                list(missing), list(strangers), list(bad), held.iter().filter(|s| **s >= 1 && **s as usize <= n).count()
            ))
        };
        // The epoch ends before any member decides a later view.
        let end = e
            .members
            .iter()
            .filter_map(|m| {
                self.logs
                    .get(m)?
                    .decisions
                    .iter()
                    .find(|x| x.tick > decided && (x.members != e.members || x.fault_tick != e.fault_tick))
                    .map(|x| x.tick - 1)
            })
            .min()
            .unwrap_or(self.end_tick)
            .max(decided);
        e.end_tick = Some(end);
        e.slots_flown = self.flown(e, decided, end);
        if let Some(d) = d {
            e.optimality = self.optimality(e, d);
        }
        let (t0, t1) = (decided as f64 * self.s.control_period(), end as f64 * self.s.control_period());
        e.min_uav_distance =
            self.tr.and_then(|t| min_separation(&t.closest, Span { from: t0, until: t1 })).map(|c| c.d);
        e.reconvergence = self.reconvergence(e, decided, end);
    }

    fn flown(&self, e: &EpochCheck, decided: u64, end: u64) -> Finding {
        let mut checkpoints = vec![(decided + SLOT_CHECK_AFTER_TICKS).min(end), end];
        checkpoints.dedup();
        let mut problems = Vec::new();
        let mut seen = 0;
        for &c in &checkpoints {
            let mut flying: BTreeMap<(u16, usize), u16> = BTreeMap::new();
            for &m in &e.members {
                if !self.alive(m, c) || !self.logs.contains_key(&m) {
                    continue;
                }
                let got = self.logs.get(&m).and_then(|l| l.slot_at(c));
                if got.is_none() {
                    continue; // not started yet (its first tick came later)
                }
                seen += 1;
                let want = e.slots.get(&m).map(|s| (*s, e.n));
                if got != want {
                    problems.push(format!(
                        "tick {c}: UAV {m} flies {} but was given {}",
                        fmt_slot(got),
                        fmt_slot(want)
                    ));
                }
                if let Some(g) = got {
                    if let Some(other) = flying.insert(g, m) {
                        problems.push(format!("tick {c}: UAVs {other} and {m} both fly slot {}/{}", g.0, g.1));
                    }
                }
            }
            // A reincarnated non-member must not fly one of this view's slots.
            for (&u, l) in self.logs {
                if e.members.contains(&u) || !l.reincarnated.iter().any(|r| r.0 <= c) || !self.alive(u, c) {
                    continue;
                }
                // Justified when its own latest decision since it reincarnated gave it that slot.
                let since = l.reincarnated.iter().rev().find(|r| r.0 <= c).map_or(0, |r| r.0);
                let own = l.decisions.iter().rev().find(|d| d.tick <= c && d.tick >= since);
                let justified =
                    |g: &(u16, usize)| own.is_some_and(|d| d.slots.get(&u) == Some(&g.0) && d.members.len() == g.1);
                if let Some(g) = l.slot_at(c).filter(|g| flying.contains_key(g) && !justified(g)) {
                    problems.push(format!("tick {c}: reincarnated UAV {u}, not a member, flies slot {}/{}", g.0, g.1));
                }
            }
        }
        if !problems.is_empty() {
            Finding::new(Outcome::Fail, problems.join("; "))
        } else if seen == 0 {
            Finding::not_measured("no member in the world at the checkpoints")
        } else {
            Finding::new(Outcome::Pass, format!("checked at ticks {checkpoints:?}"))
        }
    }

    fn optimality(&self, e: &EpochCheck, d: &Decision) -> Optimality {
        let mut o = self.blank(&[], 0, Agreement::NotMeasured, "").optimality;
        let n = e.n as f64;
        let Some(tr) = self.tr else {
            o.detail = "no trajectory".into();
            return o;
        };
        let gt = match truth::ground_truth_rows(self.s, tr, e.fault_tick as f64 * self.s.control_period(), &e.members) {
            Ok(m) => m,
            Err(why) => {
                o.detail = why;
                return o;
            }
        };
        let solved = truth::second_solver(&d.matrix).and_then(|l| Ok((l, truth::second_solver(&gt)?)));
        let ((_, logged_opt), (_, truth_opt)) = match solved {
            Ok(x) => x,
            Err(why) => {
                o.outcome = Outcome::Fail;
                o.detail = format!("cannot solve: {why}");
                return o;
            }
        };
        let (Some(logged_cost), Some(truth_cost)) =
            (truth::cost_of(&d.matrix, &e.members, &d.slots), truth::cost_of(&gt, &e.members, &d.slots))
        else {
            o.detail = "the slot map does not assign every member a slot of 1..=n".into();
            return o;
        };
        let dev = d.matrix.iter().flatten().zip(gt.iter().flatten()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        let tol = 2.0 * n * ROW_TOLERANCE_M + n / truth::SCALE;
        let gap = truth_cost - truth_opt;
        let logged_gap = logged_cost - logged_opt;
        let mut bad = Vec::new();
        if gap > tol {
            bad.push(format!("ground-truth cost {truth_cost:.6} m exceeds the ground-truth optimum {truth_opt:.6} m by {gap:.6} m > {tol:.6} m"));
        }
        if logged_gap > n / truth::SCALE + 1e-9 * logged_opt.abs() {
            bad.push(format!("not optimal for its own logged matrix: {logged_cost:.6} m vs {logged_opt:.6} m"));
        }
        let off = if dev > ROW_TOLERANCE_M {
            format!("; rows deviate from the ground truth by more than {ROW_TOLERANCE_M} m (the tolerance assumes they do not)")
        } else {
            String::new()
        };
        let blind: Vec<u16> = e
            .members
            .iter()
            .copied()
            .filter(|m| self.logs.get(m).is_some_and(|l| l.held_in(e.fault_tick, e.fault_tick)))
            .collect();
        o.outcome = if bad.is_empty() { Outcome::Pass } else { Outcome::Fail };
        o.detail = if bad.is_empty() {
            format!("ground-truth gap {gap:.6} m <= {tol:.6} m; logged gap {logged_gap:.2e} m; max row deviation {dev:.6} m{off}")
        } else {
            format!("{}; max row deviation {dev:.6} m{off}", bad.join("; "))
        };
        if !blind.is_empty() && logged_gap <= n / truth::SCALE + 1e-9 * logged_opt.abs() {
            o.outcome = Outcome::NotMeasured;
            o.detail = format!(
                "{} held station at t_f (no target information, rows on a stale target): {}",
                list(blind),
                o.detail
            );
        }
        o.truth_cost = Some(truth_cost);
        o.truth_optimum = Some(truth_opt);
        o.gap_m = Some(gap);
        o.tolerance_m = Some(tol);
        o.max_row_deviation_m = Some(dev);
        o
    }
}

fn fmt_slot(s: Option<(u16, usize)>) -> String {
    s.map(|(a, n)| format!("{a}/{n}")).unwrap_or_else(|| "no slot".into())
}
