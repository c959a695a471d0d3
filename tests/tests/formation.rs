//! The paper's formation missions, flown as real processes over iceoryx2.

use std::time::Duration;
use uav_tests::*;

const WATCHDOG: Duration = Duration::from_secs(600);

fn assert_all_below(run: &std::path::Path, from: f64, until: f64, limit: f64, n: usize) {
    let m = max_errors(run, from, until);
    assert_eq!(m.len(), n, "errors of every UAV over [{from}, {until}): {m:?}");
    for (u, e) in &m {
        assert!(*e < limit, "UAV {u}: max error {e:.3} m over [{from}, {until}) s is not below {limit} m ({m:?})");
    }
}

#[test]
fn fire6_nofault_converges_below_half_a_metre_in_both_windows() {
    let dir = test_dir("fire6-nofault");
    let out = dir.join("run");
    let stdout = run_mission(&scenario("fire6-nofault"), &out, &[], WATCHDOG);
    assert_all_below(&out, 45.0, 50.0, 0.5, 6);
    assert_all_below(&out, 95.0, 100.0, 0.5, 6);
    assert!(stdout.contains("result: PASS"), "{stdout}");
    for f in ["trajectory.csv", "errors.csv", "summary.json", "pids.json", "plant.jsonl"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let header = std::fs::read_to_string(out.join("trajectory.csv")).expect("trajectory");
    assert!(header.starts_with("t,uav,px,py,vx,vy\n0.000,0,"), "trajectory starts with the target row");
}

#[test]
fn fire6_static_protocol_diverges_past_ten_metres() {
    let dir = test_dir("fire6-static");
    let out = dir.join("run");
    run_mission(&scenario("fire6-static"), &out, &[], WATCHDOG);
    let m = max_errors(&out, 95.0, 100.0);
    assert!(m.values().any(|e| *e > 10.0), "no UAV diverged past 10 m: {m:?}");
}

#[test]
fn switch3_reconverges_after_every_switch() {
    let dir = test_dir("switch3");
    let out = dir.join("run");
    run_mission(&scenario("switch3"), &out, &[], WATCHDOG);
    for k in 2..=5 {
        let until = 50.0 * k as f64;
        assert_all_below(&out, until - 10.0, until, 0.3, 3);
    }
}

#[test]
fn moving3_tracks_the_moving_target() {
    let dir = test_dir("moving3");
    let out = dir.join("run");
    run_mission(&scenario("moving3"), &out, &[], WATCHDOG);
    assert_all_below(&out, 150.0, 180.0, 0.3, 3);
}

#[test]
fn a_multi_process_run_is_byte_identical_to_the_in_process_simulation() {
    let dir = test_dir("determinism");
    // switch3 cut to 60 s: one topology switch, at 50 s.
    let sc = shortened(&dir, "switch3", 60.0, &[]);
    let check = orchestrator(&["check", sc.to_str().expect("utf-8")], Duration::from_secs(30));
    assert!(check.status.success(), "variant invalid: {}", String::from_utf8_lossy(&check.stderr));
    let a = dir.join("run");
    let b = dir.join("sim");
    // A generous tick deadline: a missed deadline under a loaded CI machine is the one thing
    // that may legitimately change a trajectory.
    run_mission(&sc, &a, &["--tick-deadline-ms", "20000"], WATCHDOG);
    let o = orchestrator(&["simulate", sc.to_str().expect("utf-8"), "--out", b.to_str().expect("utf-8")], WATCHDOG);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let ta = std::fs::read(a.join("trajectory.csv")).expect("run trajectory");
    let tb = std::fs::read(b.join("trajectory.csv")).expect("sim trajectory");
    assert!(ta.len() > 100_000, "trajectory too short: {} bytes", ta.len());
    assert!(ta == tb, "the multi-process trajectory differs from the in-process one");
}

#[test]
fn slots_agreed_at_take_off_are_one_optimal_assignment_over_the_start_positions() {
    // ring16 from its start line with `assign_at_start`: 8 s, no kills yet, in one process.
    let dir = test_dir("assign-at-start");
    let edits = [
        ("omega = 0.05", "omega = 0.05\nassign_at_start = true"),
        ("[random_kills]\ncount = 2\nfrom = 20.0\nuntil = 30.0\nseed = 2026\nspare = [1]\n", ""),
    ];
    let sc = shortened(&dir, "ring16", 8.0, &edits);
    let out = dir.join("sim");
    let o = orchestrator(
        &["simulate", sc.to_str().expect("utf-8"), "--out", out.to_str().expect("utf-8"), "--no-plot"],
        WATCHDOG,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let first = events(&out, 1, "assignment");
    let first = first.first().expect("UAV 1 logged the take-off assignment");
    assert_eq!(first["fault_tick"], 0);
    for u in 2..=16 {
        let a = events(&out, u, "assignment");
        let a = a.first().unwrap_or_else(|| panic!("UAV {u} logged no assignment"));
        assert_eq!(a["slots"], first["slots"], "UAV {u} decided otherwise");
        assert_eq!(a["cost_matrix"], first["cost_matrix"], "UAV {u} holds another matrix");
    }
    // Every row measures to slots around the same target (the rows waited for it): the chosen
    // cost is no more than flying slot i as UAV i, and the slots are not that identity.
    let m: Vec<Vec<f64>> = serde_json::from_value(first["cost_matrix"].clone()).expect("matrix");
    let identity: f64 = (0..16).map(|i| m[i][i]).sum();
    let cost = first["cost"].as_f64().expect("cost");
    assert!(cost <= identity + 1e-9, "chosen {cost} against slot i = UAV i {identity}");
    let slots: std::collections::BTreeMap<String, u64> = serde_json::from_value(first["slots"].clone()).expect("slots");
    assert!(slots.iter().any(|(u, s)| u.parse::<u64>().ok() != Some(*s)), "the identity: {slots:?}");
    assert!(m.iter().all(|row| row.iter().all(|c| *c > 1.0)), "no UAV starts on its slot: {m:?}");
}
