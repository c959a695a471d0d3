//! Analysis tests: the independent optimality judgement, the radio diameter the checker uses,
//! and real in-process simulations turned into the run directories a user met.

use super::read::Assign;
use super::*;
use std::path::PathBuf;
use uav_contract::ids::UavId;
use uav_contract::records::{Ending, PlantEvent, PlantLine, RunMeta};
use uav_contract::scenario::{Expectation, Fault};

fn scenario(name: &str) -> Scenario {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"));
    Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

/// fire6 cut to `duration` s, flying `faults` instead of its own.
fn fire6(duration: f64, faults: Vec<Fault>) -> Scenario {
    let mut s = scenario("fire6");
    s.duration = duration;
    s.faults = faults;
    s
}

/// A fresh directory holding an in-process simulation of `s`.
fn simulated(name: &str, s: &Scenario) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("uav-analysis-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    crate::sim::simulate(s, &dir).unwrap_or_else(|e| panic!("{e:#}"));
    dir
}

fn write_plant_log(dir: &Path, lines: &[PlantLine]) {
    let text: String = lines.iter().map(|l| serde_json::to_string(l).expect("a plant line") + "\n").collect();
    std::fs::write(dir.join("plant.jsonl"), text).expect("plant.jsonl");
}

fn change<'a>(sum: &'a Summary, members: &[u16]) -> &'a MembershipChange {
    // The last: a take-off assignment has all the members too.
    sum.membership_changes
        .iter()
        .rfind(|c| c.members == members)
        .unwrap_or_else(|| panic!("no change to {members:?} in {:?}", sum.membership_changes))
}

fn assign(members: &[u16], slots: &[(u16, u16)], matrix: &[Vec<f64>]) -> Assign {
    Assign {
        uav: 1,
        tick: 0,
        fault_tick: 0,
        members: members.to_vec(),
        slots: slots.iter().copied().collect(),
        matrix: matrix.to_vec(),
        rounds: 0,
    }
}

#[test]
fn a_logged_assignment_is_judged_optimal_only_when_it_is() {
    let matrix = vec![vec![4.0, 1.0, 3.0], vec![2.0, 0.0, 5.0], vec![3.0, 2.0, 2.0]];
    // 1 + 2 + 2 = 5 is the optimum (rows 0, 1, 2 -> columns 1, 0, 2).
    assert!(changes::optimal(&assign(&[1, 2, 3], &[(1, 2), (2, 1), (3, 3)], &matrix)));
    assert!(!changes::optimal(&assign(&[1, 2, 3], &[(1, 1), (2, 2), (3, 3)], &matrix)));
    assert_eq!(changes::brute_force_cost(&matrix), 5.0);
    // A damaged log's ragged matrix is not optimal (and no panic).
    let ragged = vec![vec![4.0, 1.0], vec![2.0, 0.0, 5.0, 1.0], vec![3.0, 2.0, 2.0]];
    assert!(!changes::optimal(&assign(&[1, 2, 3], &[(1, 2), (2, 1), (3, 3)], &ragged)));
}

#[test]
fn an_assignment_of_more_than_eight_rows_is_judged_by_the_second_solver_not_the_agents() {
    // Twelve rows whose only optimum pairs row r with column (r + 5) mod 12, at cost 0.
    let n = 12u16;
    let matrix: Vec<Vec<f64>> = (0..n)
        .map(|r| (0..n).map(|c| if c == (r + 5) % n { 0.0 } else { 1.0 + f64::from((r * 7 + c * 3) % 5) }).collect())
        .collect();
    let members: Vec<u16> = (1..=n).collect();
    let best: Vec<(u16, u16)> = (0..n).map(|r| (r + 1, (r + 5) % n + 1)).collect();
    assert!(changes::optimal(&assign(&members, &best, &matrix)));
    let mut swapped = best.clone();
    (swapped[0].1, swapped[1].1) = (best[1].1, best[0].1);
    assert!(!changes::optimal(&assign(&members, &swapped, &matrix)));
    // A member without a slot is never optimal.
    assert!(!changes::optimal(&assign(&members, &best[1..], &matrix)));
}

#[test]
fn the_summarys_radio_diameter_applies_link_cuts_as_the_checker_does() {
    // fire6-partition cuts two links of the ring at 50 s: the six are no longer connected.
    let s = scenario("fire6-partition");
    let before = crate::check::truth::diameter(&s, 10.0, &[1, 2, 3, 4, 5, 6]);
    assert_eq!(before, Some(3));
    assert_eq!(crate::check::truth::diameter(&s, 50.5, &[1, 2, 3, 4, 5, 6]), None);
    // The analysis of its simulation names the same diameters as the checker (check.json).
    let mut short = s.clone();
    short.duration = 53.0;
    let dir = simulated("partition", &short);
    let sum = analyse(&short, &dir).unwrap_or_else(|e| panic!("{e:#}"));
    let report = crate::check::check_run(&short, &dir).unwrap_or_else(|e| panic!("{e:#}"));
    let _ = std::fs::remove_dir_all(&dir);
    assert!(!sum.membership_changes.is_empty());
    for c in &sum.membership_changes {
        let e = report.epochs.iter().find(|e| e.members == c.members && e.fault_tick == c.fault_tick);
        assert_eq!(e.map(|e| e.diameter), Some(c.diameter), "{:?}", c.members);
        // A partition by scheduled link cuts is dated from them.
        assert_eq!(c.fault_s, Some(50.0), "{c:?}");
    }
}

#[test]
fn a_kill_and_a_spawn_by_hand_are_dated_from_the_plants_agent_down_and_agent_rejoined() {
    // What flew: UAV 3 killed at 3 s and started again at 6 s. What the mission file says: no
    // fault at all (both were done by hand, `orchestrator kill` and `orchestrator spawn`).
    let uav = UavId::lit(3);
    let flown = fire6(12.0, vec![Fault::Kill { uav, at: 3.0 }, Fault::Rejoin { uav, at: 6.0 }]);
    let planned = fire6(12.0, Vec::new());
    let dir = simulated("by-hand", &flown);
    let scheduled = analyse(&flown, &dir).unwrap_or_else(|e| panic!("{e:#}"));
    // The plant's own record of the two, at the ticks it carried them out.
    write_plant_log(
        &dir,
        &[
            PlantLine { t: 3.0, tick: 3000, event: PlantEvent::AgentDown { uav, why: "killed".into() } },
            PlantLine { t: 6.0, tick: 6000, event: PlantEvent::AgentRejoined { uav, pid: 4242 } },
        ],
    );
    let by_hand = analyse(&planned, &dir).unwrap_or_else(|e| panic!("{e:#}"));
    let _ = std::fs::remove_dir_all(&dir);
    let (lost, back) = ([1, 2, 4, 5, 6], [1, 2, 3, 4, 5, 6]);
    assert_eq!(change(&by_hand, &lost).fault_s, Some(3.0));
    assert_eq!(change(&by_hand, &back).fault_s, Some(6.0));
    // Dated the same as had the mission file scheduled them, so the times after agree too.
    for members in [&lost[..], &back[..]] {
        let (a, b) = (change(&by_hand, members), change(&scheduled, members));
        assert_eq!(
            (a.fault_s, a.detected_after_s, a.decided_after_s),
            (b.fault_s, b.detected_after_s, b.decided_after_s)
        );
    }
    assert!(!render(&by_hand).contains("at ? s"), "{}", render(&by_hand));
}

#[test]
fn each_minimum_distance_of_the_summary_says_the_span_it_covers() {
    let s = fire6(12.0, Vec::new());
    let dir = simulated("spans", &s);
    let mut with_from = s.clone();
    with_from.expect = vec![
        Expectation::MinUavDistance { limit: 1.0, from: 0.0 },
        Expectation::MinUavDistance { limit: 1.0, from: 5.0 },
    ];
    let sum = analyse(&with_from, &dir).unwrap_or_else(|e| panic!("{e:#}"));
    let _ = std::fs::remove_dir_all(&dir);
    let whole = sum.min_uav_distance.expect("six UAVs flew together");
    let [all, late] = &sum.expectations[..] else { panic!("two expectations: {:?}", sum.expectations) };
    assert_eq!(all.worst, Some(whole));
    assert!(all.measured.ends_with("m over the whole run"), "{}", all.measured);
    assert!(late.measured.starts_with("closest ") && late.measured.ends_with("m from 5 s on"), "{}", late.measured);
    assert!(late.worst.is_some_and(|d| d >= whole));
    assert!(render(&sum).contains("min UAV-UAV distance over the whole run: "), "{}", render(&sum));
}

#[test]
fn a_diverged_run_keeps_its_huge_errors_to_their_columns() {
    let s = fire6(2.0, Vec::new());
    let dir = simulated("huge", &s);
    let mut sum = analyse(&s, &dir).unwrap_or_else(|e| panic!("{e:#}"));
    let _ = std::fs::remove_dir_all(&dir);
    sum.uavs[0].final_error = 3.5e154;
    sum.uavs[0].max_error_last_5s = -2.0e7;
    let text = render(&sum);
    let row = text.lines().find(|l| l.trim_start().starts_with("1 ")).expect("UAV 1's row");
    assert!(row.contains("3.50e154") && row.contains("-2.00e7"), "{row}");
    let header = text.lines().nth(1).expect("header");
    assert!(row.len() <= header.len() + 2, "the row keeps to the table's width:\n{header}\n{row}");
}

#[test]
fn an_interrupted_run_says_why_nothing_was_measured_and_prints_no_inf_or_nan() {
    // fire6 stopped by Ctrl-C after 2 s: its expectations speak of 50 s on, and no UAV was lost.
    let s = fire6(2.0, Vec::new());
    let dir = simulated("interrupted", &s);
    let mut meta = RunMeta {
        scenario: PathBuf::from("fire6.toml"),
        mode: "run".into(),
        prefix: None,
        orchestrator_pid: None,
        bin_dir: None,
        speed: None,
        zenoh_endpoint: None,
        ended: Some(Ending::Interrupted { signal: "SIGINT".into() }),
    };
    meta.write(&dir).expect("run.json");
    let full = scenario("fire6");
    let sum = analyse(&full, &dir).unwrap_or_else(|e| panic!("{e:#}"));
    // Then only the target's rows: no two UAVs ever flew at once.
    let traj = dir.join("trajectory.csv");
    let text = std::fs::read_to_string(&traj).expect("trajectory");
    let target_only: String = text
        .lines()
        .filter(|l| l.starts_with('t') || l.split(',').nth(1) == Some("0"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&traj, target_only).expect("trajectory");
    meta.ended = Some(Ending::Interrupted { signal: "SIGTERM".into() });
    meta.write(&dir).expect("run.json");
    let alone = analyse(&full, &dir).unwrap_or_else(|e| panic!("{e:#}"));
    let _ = std::fs::remove_dir_all(&dir);
    for sum in [&sum, &alone] {
        assert_eq!(sum.result, "INCOMPLETE");
        for e in &sum.expectations {
            assert!(!e.measured.trim().is_empty(), "{} measured nothing and says nothing", e.expectation);
        }
        let agreed = sum.expectations.iter().find(|e| e.expectation.starts_with("every membership change"));
        assert_eq!(
            agreed.map(|e| (e.status, e.measured.as_str())),
            Some((Judgement::NotMeasured, "no membership change to judge"))
        );
        let text = render(sum);
        for bad in [" inf", "inf m", "NaN", ": \n"] {
            assert!(!text.contains(bad), "{bad:?} in\n{text}");
        }
    }
    assert_eq!(alone.min_uav_distance, None);
    let apart = alone.expectations.iter().find(|e| e.expectation.starts_with("no two UAVs"));
    assert_eq!(
        apart.map(|e| (e.status, e.measured.as_str(), e.worst)),
        Some((Judgement::NotReached, "no two UAVs flew at once from 50 s on", None))
    );
}
