//! The paper's formation missions, flown in one process (`uav_tests::fly`): tracking, the
//! non-adaptive comparison, switching graphs, a moving target and slots agreed at take-off.
//! The processes write the same bytes (`determinism.rs`; every one of these missions as
//! processes: `missions_as_processes.rs`, full tier).

use std::collections::BTreeMap;
use uav_tests::*;

#[test]
fn fire6_nofault_converges_below_half_a_metre_in_both_windows() {
    let f = fly_shipped("fire6-nofault");
    assert_every_error_below(&f.dir, 45.0, 50.0, 0.5, 6);
    assert_every_error_below(&f.dir, 95.0, 100.0, 0.5, 6);
    f.assert_expectations_pass();
    // The trajectory starts at t = 0 with the target's row, then every UAV's, in the file's
    // format (the typed reader below also holds it to its header).
    let text = std::fs::read_to_string(f.dir.join("trajectory.csv")).expect("trajectory.csv");
    assert!(text.starts_with("t,uav,px,py,vx,vy\n0.000,0,"), "{}", &text[..80.min(text.len())]);
    let rows = trajectory(&f.dir);
    assert_eq!((rows[0].t, rows[0].uav), (0.0, 0), "{:?}", rows[0]);
    assert_eq!(rows.iter().take_while(|r| r.t == 0.0).map(|r| r.uav).collect::<Vec<_>>(), (0..=6).collect::<Vec<_>>());
    assert!(f.summary.uavs.iter().all(|u| u.survived && u.final_error < 0.5), "{:#?}", f.summary.uavs);
}

#[test]
fn fire6_static_protocol_diverges_past_ten_metres() {
    let f = fly_shipped("fire6-static");
    let m = max_errors(&f.dir, 95.0, 100.0);
    assert!(m.values().any(|e| *e > 10.0), "no UAV diverged past 10 m: {m:?}");
}

#[test]
fn switch3_reconverges_after_every_switch() {
    let f = fly_shipped("switch3");
    for k in 2..=5 {
        let until = 50.0 * k as f64;
        assert_every_error_below(&f.dir, until - 10.0, until, 0.3, 3);
    }
}

#[test]
fn moving3_tracks_the_moving_target() {
    let f = fly_shipped("moving3");
    assert_every_error_below(&f.dir, 150.0, 180.0, 0.3, 3);
}

#[test]
fn slots_agreed_at_take_off_are_one_optimal_assignment_over_the_start_positions() {
    // ring16 from its start line with `assign_at_start`: 8 s, no kills yet.
    let dir = test_dir("assign-at-start");
    let f = fly(&ring16_assigned_at_take_off(&dir), &dir.join("sim"));
    let first = decisions(&f.dir, 1).into_iter().next().expect("UAV 1 logged the take-off assignment");
    assert_eq!(first.fault_tick, 0);
    for u in 2..=16 {
        let a = decisions(&f.dir, u).into_iter().next().unwrap_or_else(|| panic!("UAV {u} logged no assignment"));
        assert_eq!(a.slots, first.slots, "UAV {u} decided otherwise");
        assert!(a.cost_matrix == first.cost_matrix, "UAV {u} holds another matrix");
    }
    // Every row measures to slots around the same target (the rows waited for it): the chosen
    // cost is no more than flying slot i as UAV i, and the slots are not that identity.
    let m = &first.cost_matrix;
    let identity: f64 = (0..16).map(|i| m[i][i]).sum();
    assert!(first.cost <= identity + 1e-9, "chosen {} against slot i = UAV i {identity}", first.cost);
    assert!(first.slots.iter().any(|(u, s)| u != s), "the identity: {:?}", first.slots);
    assert!(m.iter().all(|row| row.iter().all(|c| *c > 1.0)), "no UAV starts on its slot: {m:?}");
    // Every UAV flies the slot it was given.
    let flown: BTreeMap<u16, u16> = (1..=16)
        .map(|u| {
            let slot = agent_events(&f.dir, u).iter().rev().find_map(|e| e.slot()).map(|(s, _)| s).expect("a slot");
            (u, slot)
        })
        .collect();
    assert_eq!(flown, first.slots);
}
