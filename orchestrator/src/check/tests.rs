//! Checker tests: hand-made run directories whose answer is known, the second solver against
//! brute force and the project's solver, and one real in-process simulation.

use super::truth::{cost_of, second_solver};
use super::*;
use proptest::prelude::*;
use serde_json::{json, Value};
use std::path::PathBuf;

/// Three UAVs on a static circle (omega 0, R 10) around a target at rest at the origin:
/// UAV 1 at (0, 10) (slot 1 of 2), UAV 2 at (0, -10) (slot 2 of 2), UAV 3 at (10, 0), killed
/// at 1 s. Sampled every 0.1 s, ticks of 0.01 s: t_f tick 150 is a sample.
const TINY: &str = r#"
name = "tiny3"
dt = 0.01
duration = 50.0
[formation]
radius = 10.0
omega = 0.0
[target]
x0 = [0.0, 0.0, 0.0, 0.0]
[[uav]]
id = 1
p0 = [0.0, 10.0]
[[uav]]
id = 2
p0 = [0.0, -10.0]
[[uav]]
id = 3
p0 = [10.0, 0.0]
[[links]]
from = 0.0
edges = [[1, 2], [2, 3], [3, 1]]
pinned = [1]
[output]
sample_period = 0.1
"#;

fn tiny() -> Scenario {
    Scenario::from_toml(TINY, Path::new("tiny3.toml")).unwrap_or_else(|e| panic!("{e}"))
}

/// The true cost matrix of view [1, 2] at t_f (slot 1 at (0, 10), slot 2 at (0, -10)).
const TRUE_ROWS: [[f64; 2]; 2] = [[0.0, 20.0], [20.0, 0.0]];

struct Run {
    dir: PathBuf,
    logs: BTreeMap<u16, Vec<Value>>,
    /// Per UAV: (position, last time in the world).
    bodies: Vec<(u16, [f64; 2], f64)>,
    /// Members' error is 1 m before this time, 0.1 m after.
    converged_at: f64,
}

impl Run {
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("uav-check-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        let mut logs = BTreeMap::new();
        for u in 1..=3u16 {
            logs.insert(u, vec![json!({"t": 0.0, "tick": 0, "uav": u, "event": "started", "incarnation": 0, "slot": u, "n": 3, "p": []})]);
        }
        Self {
            dir,
            logs,
            bodies: vec![(1, [0.0, 10.0], 50.0), (2, [0.0, -10.0], 50.0), (3, [10.0, 0.0], 0.95)],
            converged_at: 2.0,
        }
    }

    fn push(&mut self, uav: u16, tick: u64, event: &str, mut fields: Value) {
        fields["t"] = json!(tick as f64 * 0.01);
        fields["tick"] = json!(tick);
        fields["uav"] = json!(uav);
        fields["event"] = json!(event);
        self.logs.entry(uav).or_default().push(fields);
    }

    fn membership(&mut self, uav: u16, tick: u64, members: &[u16], ft: u64) {
        self.push(
            uav,
            tick,
            "membership",
            json!({"epoch": 1, "members": members, "fault_tick": ft, "partition_suspected": false}),
        );
    }

    fn assignment(&mut self, uav: u16, tick: u64, members: &[u16], matrix: &[Vec<f64>], slots: &[(u16, u16)], ft: u64) {
        let slots: serde_json::Map<String, Value> = slots.iter().map(|(u, s)| (u.to_string(), json!(s))).collect();
        self.push(
            uav,
            tick,
            "assignment",
            json!({"epoch": 1, "members": members, "cost_matrix": matrix, "slots": slots,
            "cost": 0.0, "rounds": tick - ft, "fault_tick": ft, "started_tick": ft + 1}),
        );
    }

    fn slot(&mut self, uav: u16, tick: u64, slot: u16, n: usize) {
        self.push(uav, tick, "slot", json!({"slot": slot, "n": n}));
    }

    /// UAV 3 lost; 1 and 2 agree on the optimal map at ticks 152 and 153.
    fn agreed(name: &str) -> Self {
        let mut r = Self::new(name);
        let m: Vec<Vec<f64>> = TRUE_ROWS.iter().map(|r| r.to_vec()).collect();
        for (u, tick) in [(1, 152), (2, 153)] {
            r.membership(u, 151, &[1, 2], 150);
            r.assignment(u, tick, &[1, 2], &m, &[(1, 1), (2, 2)], 150);
            r.slot(u, tick, u, 2);
        }
        r
    }

    fn check(&self) -> CheckReport {
        self.write();
        check_run(&tiny(), &self.dir).unwrap_or_else(|e| panic!("{e:#}"))
    }

    fn write(&self) {
        let mut traj = String::from("t,uav,px,py,vx,vy\n");
        let mut errs = format!("{}\n", uav_contract::records::ERRORS_HEADER);
        for k in 0..=500 {
            let t = k as f64 * 0.1;
            traj.push_str(&format!("{t:.3},0,0.000000,0.000000,0.000000,0.000000\n"));
            for (u, p, until) in &self.bodies {
                if t <= *until {
                    traj.push_str(&format!("{t:.3},{u},{:.6},{:.6},0.000000,0.000000\n", p[0], p[1]));
                    let e = if *u != 3 && t < self.converged_at { 1.0 } else { 0.1 };
                    errs.push_str(&format!("{t:.3},{u},{e:.6},{e:.6},0.0,{u},3\n"));
                }
            }
        }
        std::fs::write(self.dir.join("trajectory.csv"), traj).expect("write");
        std::fs::write(self.dir.join("errors.csv"), errs).expect("write");
        for (u, lines) in &self.logs {
            let text: String = lines.iter().map(|l| format!("{l}\n")).collect();
            std::fs::write(self.dir.join(format!("agent-{u}.jsonl")), text).expect("write");
        }
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn change(r: &CheckReport) -> &EpochCheck {
    assert_eq!(r.epochs.len(), 2, "one change expected: {}", render_check(r));
    &r.epochs[1]
}

#[test]
fn an_agreed_optimal_change_passes() {
    let r = Run::agreed("agreed").check();
    let e = change(&r);
    assert_eq!(e.agreement, Agreement::Agreed, "{}", render_check(&r));
    assert_eq!((e.members.clone(), e.fault_tick, e.diameter, e.deadline_tick), (vec![1, 2], 150, Some(1), Some(154)));
    assert_eq!(e.slot_map.outcome, Outcome::Pass);
    assert_eq!(e.slots_flown.outcome, Outcome::Pass, "{}", e.slots_flown.detail);
    assert_eq!(e.optimality.outcome, Outcome::Pass, "{}", e.optimality.detail);
    assert!(e.optimality.gap_m.is_some_and(|g| g.abs() < 1e-9));
    assert!(e.optimality.max_row_deviation_m.is_some_and(|d| d < 1e-9));
    // Error 1 m until 2.0 s, decision at tick 153 (1.53 s).
    assert_eq!(e.reconvergence.outcome, Outcome::Pass);
    assert!(e.reconvergence.seconds.is_some_and(|s| (s - 0.47).abs() < 1e-6), "{:?}", e.reconvergence);
    assert!(r.failures.is_empty(), "{:?}", r.failures);
    assert_eq!(r.verdict, Outcome::Pass);
}

#[test]
fn a_member_that_logged_another_slot_map_fails() {
    let mut run = Run::new("disagree");
    let m: Vec<Vec<f64>> = TRUE_ROWS.iter().map(|r| r.to_vec()).collect();
    for (u, slots) in [(1, [(1, 1), (2, 2)]), (2, [(1, 2), (2, 1)])] {
        run.membership(u, 151, &[1, 2], 150);
        run.assignment(u, 152, &[1, 2], &m, &slots, 150);
    }
    let r = run.check();
    assert_eq!(change(&r).agreement, Agreement::Disagreed);
    assert_eq!(r.verdict, Outcome::Fail);
    assert!(r.failures.iter().any(|f| f.contains("disagreed")), "{:?}", r.failures);
}

#[test]
fn a_slot_held_twice_fails() {
    let mut run = Run::new("twice");
    let m: Vec<Vec<f64>> = TRUE_ROWS.iter().map(|r| r.to_vec()).collect();
    for u in [1, 2] {
        run.membership(u, 151, &[1, 2], 150);
        run.assignment(u, 152, &[1, 2], &m, &[(1, 1), (2, 1)], 150);
        run.slot(u, 152, 1, 2);
    }
    let r = run.check();
    let e = change(&r);
    assert_eq!(e.agreement, Agreement::Agreed);
    assert_eq!(e.slot_map.outcome, Outcome::Fail, "{}", e.slot_map.detail);
    assert_eq!(e.slots_flown.outcome, Outcome::Fail);
    assert!(e.slots_flown.detail.contains("both fly slot 1/2"), "{}", e.slots_flown.detail);
    assert_eq!(r.verdict, Outcome::Fail);
}

#[test]
fn a_member_flying_another_slot_than_decided_fails() {
    let mut run = Run::agreed("flown");
    run.logs.get_mut(&2).expect("log").retain(|l| l["event"] != "slot");
    let r = run.check();
    let e = change(&r);
    assert_eq!(e.slot_map.outcome, Outcome::Pass);
    assert_eq!(e.slots_flown.outcome, Outcome::Fail);
    assert!(e.slots_flown.detail.contains("UAV 2 flies 2/3 but was given 2/2"), "{}", e.slots_flown.detail);
}

#[test]
fn a_decision_optimal_only_for_wrong_rows_fails_on_the_ground_truth() {
    // The agents logged rows that make the swap optimal; the trajectory says it costs 40 m.
    let mut run = Run::new("wrongrows");
    let m = vec![vec![20.0, 0.0], vec![0.0, 20.0]];
    for u in [1, 2] {
        run.membership(u, 151, &[1, 2], 150);
        run.assignment(u, 152, &[1, 2], &m, &[(1, 2), (2, 1)], 150);
        run.slot(u, 152, 3 - u, 2);
    }
    let r = run.check();
    let o = &change(&r).optimality;
    assert_eq!(o.outcome, Outcome::Fail, "{}", o.detail);
    assert!(o.gap_m.is_some_and(|g| (g - 40.0).abs() < 1e-6));
    assert!(o.max_row_deviation_m.is_some_and(|d| (d - 20.0).abs() < 1e-6));
    assert!(o.detail.contains("ground-truth cost"), "{}", o.detail);
    assert_eq!(r.verdict, Outcome::Fail);
}

#[test]
fn a_decision_not_optimal_for_its_own_matrix_fails() {
    let mut run = Run::new("nonopt");
    let m: Vec<Vec<f64>> = TRUE_ROWS.iter().map(|r| r.to_vec()).collect();
    for u in [1, 2] {
        run.membership(u, 151, &[1, 2], 150);
        run.assignment(u, 152, &[1, 2], &m, &[(1, 2), (2, 1)], 150);
        run.slot(u, 152, 3 - u, 2);
    }
    let r = run.check();
    let o = &change(&r).optimality;
    assert_eq!(o.outcome, Outcome::Fail);
    assert!(o.detail.contains("not optimal for its own logged matrix"), "{}", o.detail);
}

#[test]
fn a_view_logged_and_never_decided_fails() {
    let mut run = Run::new("undecided");
    for u in [1, 2] {
        run.membership(u, 151, &[1, 2], 150);
    }
    let r = run.check();
    assert_eq!(change(&r).agreement, Agreement::Undecided);
    assert_eq!(r.verdict, Outcome::Fail);
}

#[test]
fn a_view_replaced_within_its_diameter_passes_and_one_replaced_late_fails() {
    // UAV 2 is killed at 1.52 s, right after both logged view [1, 2] (t_f 150, deadline 154).
    let quick = |name: &str, moved_at: u64| {
        let mut run = Run::new(name);
        run.bodies[1].2 = 1.5;
        run.membership(1, 151, &[1, 2], 150);
        run.membership(2, 151, &[1, 2], 150);
        run.membership(1, moved_at, &[1], moved_at - 1);
        run.assignment(1, moved_at, &[1], &[vec![0.0]], &[(1, 1)], moved_at - 1);
        run.slot(1, moved_at, 1, 1);
        run.check()
    };
    let r = quick("quick", 153);
    assert_eq!(r.epochs.len(), 3, "{}", render_check(&r));
    assert_eq!(r.epochs[1].agreement, Agreement::Superseded, "{}", r.epochs[1].agreement_detail);
    assert_eq!(r.epochs[2].agreement, Agreement::Agreed);
    assert_eq!(r.verdict, Outcome::Pass, "{:?}", r.failures);
    let r = quick("late", 170);
    assert_eq!(r.epochs[1].agreement, Agreement::Undecided, "{}", r.epochs[1].agreement_detail);
    assert_eq!(r.verdict, Outcome::Fail);
}

#[test]
fn a_run_without_a_change_is_not_measured() {
    let r = Run::new("nochange").check();
    assert_eq!(r.epochs.len(), 1);
    assert_eq!(r.epochs[0].agreement, Agreement::Initial);
    assert!(r.failures.is_empty(), "{:?}", r.failures);
    assert_eq!(r.verdict, Outcome::NotMeasured);
    assert!(render_check(&r).contains("not measured"));
}

#[test]
fn a_member_that_never_reconverges_fails_only_after_40_s() {
    let mut run = Run::agreed("never");
    run.converged_at = 60.0;
    let r = run.check();
    assert_eq!(change(&r).reconvergence.outcome, Outcome::Fail, "{:?}", change(&r).reconvergence);
    assert_eq!(r.verdict, Outcome::Fail);
    // The same errors, but the epoch ends 10 s after the decision (a later view is decided).
    run.membership(1, 1100, &[1], 1099);
    run.assignment(1, 1100, &[1], &[vec![0.0]], &[(1, 1)], 1099);
    run.membership(2, 1100, &[2], 1099);
    run.assignment(2, 1100, &[2], &[vec![0.0]], &[(2, 1)], 1099);
    let r = run.check();
    assert_eq!(r.epochs[1].reconvergence.outcome, Outcome::NotMeasured, "{:?}", r.epochs[1].reconvergence);
}

#[test]
fn a_malformed_line_is_an_error_naming_the_file_and_line() {
    let run = Run::agreed("malformed");
    run.write();
    let path = run.dir.join("agent-2.jsonl");
    let mut text = std::fs::read_to_string(&path).expect("read");
    text.push_str("{\"event\":\"assignment\",\"tick\":160,\"members\":[1,2]}\n");
    std::fs::write(&path, text).expect("write");
    let e = check_run(&tiny(), &run.dir).expect_err("malformed");
    assert!(format!("{e:#}").contains("agent-2.jsonl: line 5: missing field `t`"), "{e:#}");
    std::fs::write(run.dir.join("trajectory.csv"), "t,uav,px,py,vx,vy\n0.000,1,0,0,0\n").expect("write");
    let e = check_run(&tiny(), &run.dir).expect_err("malformed");
    assert!(format!("{e:#}").contains("trajectory.csv: line 2"), "{e:#}");
}

fn brute_force(m: &[Vec<f64>]) -> f64 {
    fn go(m: &[Vec<f64>], r: usize, used: &mut [bool], acc: f64) -> f64 {
        if r == m.len() {
            return acc;
        }
        let mut best = f64::INFINITY;
        for c in 0..m.len() {
            if !used[c] {
                used[c] = true;
                best = best.min(go(m, r + 1, used, acc + m[r][c]));
                used[c] = false;
            }
        }
        best
    }
    go(m, 0, &mut vec![false; m.len()], 0.0)
}

fn square(max: usize) -> impl Strategy<Value = Vec<Vec<f64>>> {
    (1..=max).prop_flat_map(|n| proptest::collection::vec(proptest::collection::vec(0.0..100.0f64, n), n))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn the_second_solver_matches_brute_force(m in square(8)) {
        let (cols, cost) = second_solver(&m).expect("solves");
        let mut seen = cols.clone();
        seen.sort_unstable();
        prop_assert_eq!(seen, (0..m.len()).collect::<Vec<_>>());
        prop_assert!((cost - brute_force(&m)).abs() <= m.len() as f64 * 1e-6 + 1e-9, "{} vs {}", cost, brute_force(&m));
    }

    #[test]
    fn the_second_solver_matches_the_projects_solver(m in square(40)) {
        let (_, cost) = second_solver(&m).expect("solves");
        let cm = uav_brain::hungarian::CostMatrix::from_rows(&m).expect("matrix");
        let theirs = uav_brain::hungarian::solve(&cm).expect("solves").cost;
        prop_assert!((cost - theirs).abs() <= m.len() as f64 * 1e-6 + 1e-9, "{} vs {}", cost, theirs);
    }
}

#[test]
fn cost_of_refuses_a_map_without_every_member() {
    let m: Vec<Vec<f64>> = TRUE_ROWS.iter().map(|r| r.to_vec()).collect();
    assert_eq!(cost_of(&m, &[1, 2], &BTreeMap::from([(1, 2), (2, 1)])), Some(40.0));
    assert_eq!(cost_of(&m, &[1, 2], &BTreeMap::from([(1, 1)])), None);
    assert_eq!(cost_of(&m, &[1, 2], &BTreeMap::from([(1, 1), (2, 3)])), None);
}

#[test]
fn a_real_simulated_kill_passes_with_one_agreed_optimal_change() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/fire6.toml");
    let mut s = Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"));
    s.duration = 10.0;
    s.faults = vec![uav_contract::scenario::Fault::Kill { uav: uav_contract::ids::UavId::lit(6), at: 3.0 }];
    s.expect.clear();
    let dir = std::env::temp_dir().join(format!("uav-check-sim-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    crate::sim::simulate(&s, &dir).unwrap_or_else(|e| panic!("{e:#}"));
    crate::analysis::analyse(&s, &dir).unwrap_or_else(|e| panic!("{e:#}"));
    let r = check_run(&s, &dir).unwrap_or_else(|e| panic!("{e:#}"));
    let _ = std::fs::remove_dir_all(&dir);
    let e = change(&r);
    assert_eq!(e.members, vec![1, 2, 3, 4, 5]);
    assert_eq!(e.agreement, Agreement::Agreed, "{}", e.agreement_detail);
    assert_eq!(e.decided_by, vec![1, 2, 3, 4, 5]);
    assert_eq!(e.slot_map.outcome, Outcome::Pass);
    assert_eq!(e.slots_flown.outcome, Outcome::Pass, "{}", e.slots_flown.detail);
    assert_eq!(e.optimality.outcome, Outcome::Pass, "{}", e.optimality.detail);
    assert!(e.optimality.max_row_deviation_m.is_some_and(|d| d < ROW_TOLERANCE_M));
    assert_ne!(e.reconvergence.outcome, Outcome::Fail);
    assert!(r.failures.is_empty(), "{:?}", r.failures);
    assert_eq!(r.verdict, Outcome::Pass);
}

#[test]
fn a_member_the_plant_reported_not_answering_is_excused() {
    let mut run = Run::agreed("stalled");
    run.logs.get_mut(&2).expect("log").retain(|l| l["event"] == "started");
    let r = run.check();
    assert_eq!(change(&r).agreement, Agreement::Partial, "{}", change(&r).agreement_detail);
    let plant = "{\"event\":\"deadline_missed\",\"t\":1.4,\"tick\":140,\"uav\":2}\n\
                 {\"event\":\"agent_responsive\",\"t\":2.0,\"tick\":200,\"uav\":2}\n";
    std::fs::write(run.dir.join("plant.jsonl"), plant).expect("write");
    let r = run.check();
    let e = change(&r);
    assert_eq!(e.agreement, Agreement::Agreed, "{}", e.agreement_detail);
    assert!(e.agreement_detail.contains("not answering"), "{}", e.agreement_detail);
}
