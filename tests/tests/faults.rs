//! What the survivors of a fault do, flown in one process (`uav_tests::fly`): scheduled kills,
//! actuator loss, failures close together, a rejoin, a partition, losing the UAV that sees
//! the fire. Agreement is checked from the agents' own logs against a brute-force optimum
//! (`uav_tests::agreed_assignment`). Kills and restarts of real processes are in
//! `lifecycle.rs`; each of these missions as processes in `missions_as_processes.rs` (full).

use std::collections::BTreeMap;
use uav_contract::records::{AgentEvent, Health};
use uav_contract::scenario::Expectation;
use uav_orchestrator::analysis::Judgement;
use uav_tests::*;

/// The last time UAV `uav`'s body is in the world (its last row of trajectory.csv).
fn last_row(run: &std::path::Path, uav: u16) -> f64 {
    trajectory(run).iter().rev().find(|r| r.uav == uav).map(|r| r.t).expect("rows of the UAV")
}

#[test]
fn fire6_survivors_agree_on_the_optimal_assignment_and_reconverge() {
    let f = fly_shipped("fire6");
    f.assert_expectations_pass();
    // The change, in seconds: the fault at 50 s, detected within a second of it.
    let changes: Vec<_> = f.summary.membership_changes.iter().filter(|c| !c.superseded).collect();
    assert_eq!(changes.len(), 1, "{changes:#?}");
    let c = changes[0];
    assert_eq!(c.members, vec![1, 2, 3, 4, 5]);
    assert_eq!(c.fault_s, Some(50.0), "{c:#?}");
    assert!(c.detected_after_s.is_some_and(|d| (0.0..1.0).contains(&d)), "{c:#?}");
    assert!(c.agreed && c.optimal && c.reformed_after_s.is_some(), "{c:#?}");
    let window = f.verdict(|e| matches!(e, Expectation::MaxErrorBelow { from, .. } if *from == 95.0));
    assert!(window.status == Judgement::Pass && window.worst.is_some_and(|w| w < 0.5), "{window:?}");
    let apart = f.verdict(|e| matches!(e, Expectation::MinUavDistance { .. }));
    assert!(apart.status == Judgement::Pass && apart.worst.is_some_and(|w| w >= 1.0), "{apart:?}");
    // The logs themselves, independently of the analysis.
    let a = agreed_assignment(&f.dir, &[1, 2, 3, 4, 5]);
    assert!(a.rounds <= 4 + 2, "rounds within diameter + 2: {a:?}");
    assert_errors_below(&f.dir, 95.0, 100.0, 0.5, &[1, 2, 3, 4, 5]);
    for u in 1..=5 {
        assert!(learnt_lost(&f.dir, u, 6), "UAV {u} never learnt that 6 is gone");
    }
    let d = min_uav_distance(&f.dir, 50.0);
    assert!(d >= 1.0, "two UAVs came {d:.3} m close during the re-formation");
}

#[test]
fn the_printed_table_gives_each_figure_with_its_unit_and_the_fault_s_times_after_it() {
    // The subject is the text a user reads (`orchestrator run` and `simulate` print it); the
    // figures themselves are asserted as summary fields above.
    let f = fly_shipped("fire6");
    let table = uav_orchestrator::analysis::render(&f.summary);
    for want in [
        "5 UAVs after losing [6] at 50.000 s: detected +0.",
        "[PASS] max error over [95, 100) s below 0.5 m (survivors): worst 0.",
        "[PASS] every membership change agreed, optimal, within diameter + 2 rounds: 5 UAVs: agreed, optimal, ",
        "[PASS] no two UAVs closer than 1 m (from 50 s): closest ",
    ] {
        assert!(table.contains(want), "{want:?} missing from\n{table}");
    }
}

#[test]
fn loss3_survivors_end_opposite_each_other() {
    let f = fly_shipped("loss3");
    agreed_assignment(&f.dir, &[1, 2]);
    assert_errors_below(&f.dir, 110.0, 120.0, 0.5, &[1, 2]);
    let samples = positions(&f.dir);
    let (_, last) = samples.last().expect("rows");
    let rows: BTreeMap<u16, (f64, f64)> = last.iter().map(|r| (r.0, (r.1, r.2))).collect();
    let (t, a, b) = (rows[&0], rows[&1], rows[&2]);
    let (ax, ay, bx, by) = (a.0 - t.0, a.1 - t.1, b.0 - t.0, b.1 - t.1);
    let cos = (ax * bx + ay * by) / (ax.hypot(ay) * bx.hypot(by));
    assert!(cos < -0.99, "the two survivors are not opposite on the circle (cos = {cos:.3})");
}

#[test]
fn two_kills_three_ticks_apart_end_in_one_agreed_assignment() {
    let f = fly_shipped("fire6-twokills");
    agreed_assignment(&f.dir, &[1, 2, 3, 4]);
    assert_errors_below(&f.dir, 95.0, 100.0, 0.5, &[1, 2, 3, 4]);
}

#[test]
fn a_kill_during_a_reassignment_ends_in_one_agreed_assignment() {
    let f = fly_shipped("fire6-midreassign");
    agreed_assignment(&f.dir, &[1, 2, 3, 4]);
    // Some survivors had decided for the five-member view before UAV 5 died.
    let five: usize = (1..=4).map(|u| decisions(&f.dir, u).iter().filter(|d| d.members.len() == 5).count()).sum();
    assert!(five > 0, "the second kill did not land during the first reassignment");
    assert_errors_below(&f.dir, 95.0, 100.0, 0.5, &[1, 2, 3, 4]);
}

#[test]
fn a_loss_of_effectiveness_below_omega_hat_keeps_the_uav_flying_degraded() {
    let f = fly_shipped("fire6-degraded");
    let health: Vec<(Health, f64)> = agent_events(&f.dir, 3)
        .into_iter()
        .filter_map(|e| match e {
            AgentEvent::Health { health, omega } => Some((health, omega)),
            _ => None,
        })
        .collect();
    assert!(health.iter().any(|(h, _)| *h == Health::Degraded), "UAV 3 never logged degraded: {health:?}");
    assert_eq!(count_events(&f.dir, 3, |e| matches!(e, AgentEvent::Leaving { .. })), 0, "UAV 3 left below Omega-hat");
    let omega = health.last().map(|h| h.1).expect("omega");
    assert!((omega - 0.3).abs() < 0.05, "Omega-hat {omega} far from 0.3");
    assert_errors_below(&f.dir, 95.0, 100.0, 0.5, &[1, 2, 3, 4, 5, 6]);
}

#[test]
fn a_loss_of_effectiveness_above_omega_hat_makes_the_uav_leave_and_the_rest_reassign() {
    let f = fly_shipped("fire6-crippled");
    let left = agent_log(&f.dir, 3).into_iter().find(|l| matches!(l.event, AgentEvent::Leaving { .. }));
    let left = left.expect("UAV 3 did not leave").t;
    // Its body landed (left the world) as it left; its process side is in lifecycle.rs.
    let gone = last_row(&f.dir, 3);
    assert!(gone >= left && gone < left + 0.1, "UAV 3 left at {left} s, its body was last seen at {gone} s");
    assert!(!f.summary.uavs[2].survived, "{:?}", f.summary.uavs[2]);
    agreed_assignment(&f.dir, &[1, 2, 4, 5, 6]);
    assert_errors_below(&f.dir, 95.0, 100.0, 0.5, &[1, 2, 4, 5, 6]);
}

#[test]
fn a_scheduled_rejoin_brings_the_formation_back_to_six_slots() {
    let f = fly_shipped("fire6-rejoin");
    let a = agreed_assignment(&f.dir, &[1, 2, 3, 4, 5, 6]);
    assert_eq!(a.members.len(), 6);
    assert_errors_below(&f.dir, 95.0, 100.0, 0.5, &[1, 2, 3, 4, 5, 6]);
}

#[test]
fn a_partition_leaves_each_component_agreed_and_the_blind_one_holding_station() {
    let f = fly_shipped("fire6-partition");
    // The component that still sees the fire agrees on a four-slot formation and tracks it.
    agreed_assignment(&f.dir, &[1, 2, 5, 6]);
    // The other one forms its own view, says it suspects a partition, and holds station.
    agreed_assignment(&f.dir, &[3, 4]);
    for u in [3, 4] {
        let flagged =
            count_events(&f.dir, u, |e| matches!(e, AgentEvent::Membership { partition_suspected: true, .. }));
        assert!(flagged > 0, "UAV {u} did not flag the partition");
        let held = count_events(&f.dir, u, |e| matches!(e, AgentEvent::HoldStation { active: true }));
        assert!(held > 0, "UAV {u} did not hold station");
    }
    let rows = positions(&f.dir);
    let (_, last) = rows.last().expect("rows");
    for r in last.iter().filter(|r| r.0 == 3 || r.0 == 4) {
        let early =
            rows.iter().find(|(t, _)| *t == 60.0).and_then(|(_, v)| v.iter().find(|x| x.0 == r.0)).expect("t = 60");
        let drift = (r.1 - early.1).hypot(r.2 - early.2);
        assert!(drift < 2.0, "UAV {} drifted {drift:.2} m while holding station", r.0);
    }
}

#[test]
fn losing_the_uav_that_sees_the_fire_hands_tracking_to_the_backup_sensor() {
    let dir = test_dir("pinloss");
    let f = fly(&fire6_losing_its_pinned_uav(&dir), &dir.join("sim"));
    let pinned = count_events(
        &f.dir,
        4,
        |e| matches!(e, AgentEvent::Pinned { pinned: true, reason } if reason == "backup sensor"),
    );
    assert!(pinned > 0, "UAV 4 never pinned itself for the backup sensor");
    agreed_assignment(&f.dir, &[2, 3, 4, 5, 6]);
    assert_errors_below(&f.dir, 95.0, 100.0, 0.5, &[2, 3, 4, 5, 6]);
}
