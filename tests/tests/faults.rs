//! Fault tolerance with the real processes: kills (scheduled and by hand), actuator loss,
//! failures close together, rejoin. Agreement is checked from the agents' own logs.

use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;
use uav_tests::*;

const WATCHDOG: Duration = Duration::from_secs(900);

fn brute_force(m: &[Vec<f64>]) -> f64 {
    fn go(m: &[Vec<f64>], r: usize, used: &mut [bool], acc: f64, best: &mut f64) {
        if r == m.len() {
            *best = best.min(acc);
            return;
        }
        for c in 0..m[r].len() {
            if !used[c] {
                used[c] = true;
                go(m, r + 1, used, acc + m[r][c], best);
                used[c] = false;
            }
        }
    }
    let mut best = f64::INFINITY;
    go(m, 0, &mut vec![false; m[0].len()], 0.0, &mut best);
    best
}

/// The last assignment each of `survivors` logged; asserts they are one and the same, optimal
/// for the logged matrix (brute force), a permutation of 1..=n; returns it.
fn agreed_assignment(run: &Path, survivors: &[u16]) -> Value {
    let mut last: BTreeMap<u16, Value> = BTreeMap::new();
    for &u in survivors {
        let a = events(run, u, "assignment");
        last.insert(u, a.last().unwrap_or_else(|| panic!("UAV {u} logged no assignment")).clone());
    }
    let first = last.values().next().expect("one survivor").clone();
    for (u, a) in &last {
        assert_eq!(a["slots"], first["slots"], "UAV {u} disagrees");
        assert_eq!(a["cost_matrix"], first["cost_matrix"], "UAV {u} holds another matrix");
        assert_eq!(a["members"], first["members"], "UAV {u} has another member list");
    }
    let members: Vec<u16> =
        first["members"].as_array().expect("members").iter().map(|v| v.as_u64().expect("id") as u16).collect();
    assert_eq!(members, survivors, "the agreed member set is the survivors");
    let m: Vec<Vec<f64>> = first["cost_matrix"]
        .as_array()
        .expect("matrix")
        .iter()
        .map(|r| r.as_array().expect("row").iter().map(|x| x.as_f64().expect("cost")).collect())
        .collect();
    let mut slots: Vec<u64> = Vec::new();
    let mut chosen = 0.0;
    for (r, u) in members.iter().enumerate() {
        let s = first["slots"][u.to_string()].as_u64().expect("slot");
        slots.push(s);
        chosen += m[r][s as usize - 1];
    }
    slots.sort_unstable();
    assert_eq!(slots, (1..=members.len() as u64).collect::<Vec<_>>(), "slots are a permutation");
    let best = brute_force(&m);
    assert!((chosen - best).abs() < 1e-9, "assignment cost {chosen} is not the optimum {best}");
    first
}

fn assert_below(run: &Path, from: f64, until: f64, limit: f64, uavs: &[u16]) {
    let m = max_errors(run, from, until);
    for u in uavs {
        let e = m.get(u).copied().unwrap_or_else(|| panic!("no error samples of UAV {u} in [{from}, {until}): {m:?}"));
        assert!(e < limit, "UAV {u}: max error {e:.3} over [{from}, {until}) not below {limit} ({m:?})");
    }
}

#[test]
fn fire6_survivors_agree_on_the_optimal_assignment_and_reconverge() {
    let dir = test_dir("fire6");
    let out = dir.join("run");
    let summary = run_mission(&scenario("fire6"), &out, &[], WATCHDOG);
    // The summary gives each figure with its unit and the fault's times as seconds after it.
    for want in [
        "5 UAVs after losing [6] at 50.000 s: detected +0.",
        "[PASS] max error over [95, 100) s below 0.5 m (survivors): worst 0.",
        "[PASS] every membership change agreed, optimal, within diameter + 2 rounds: 5 UAVs: agreed, optimal, ",
        "[PASS] no two UAVs closer than 1 m (from 50 s): closest ",
    ] {
        assert!(summary.contains(want), "{want:?} missing from\n{summary}");
    }
    let a = agreed_assignment(&out, &[1, 2, 3, 4, 5]);
    assert!(a["rounds"].as_u64().expect("rounds") <= 4 + 2, "rounds within diameter + 2: {a}");
    assert_below(&out, 95.0, 100.0, 0.5, &[1, 2, 3, 4, 5]);
    for u in 1..=5 {
        let lost = events(&out, u, "neighbour_lost");
        assert!(lost.iter().any(|e| e["lost"] == 6), "UAV {u} never learnt that 6 is gone");
    }
    let d = min_uav_distance(&out, 50.0);
    assert!(d >= 1.0, "two UAVs came {d:.3} m close during the re-formation");
}

#[test]
fn loss3_survivors_end_opposite_each_other() {
    let dir = test_dir("loss3");
    let out = dir.join("run");
    run_mission(&scenario("loss3"), &out, &[], WATCHDOG);
    agreed_assignment(&out, &[1, 2]);
    assert_below(&out, 110.0, 120.0, 0.5, &[1, 2]);
    let samples = positions(&out);
    let (_, last) = samples.last().expect("rows");
    let rows: BTreeMap<u16, (f64, f64)> = last.iter().map(|r| (r.0, (r.1, r.2))).collect();
    let (t, a, b) = (rows[&0], rows[&1], rows[&2]);
    let (ax, ay, bx, by) = (a.0 - t.0, a.1 - t.1, b.0 - t.0, b.1 - t.1);
    let cos = (ax * bx + ay * by) / ((ax * ax + ay * ay).sqrt() * (bx * bx + by * by).sqrt());
    assert!(cos < -0.99, "the two survivors are not opposite on the circle (cos = {cos:.3})");
}

#[test]
fn two_kills_three_ticks_apart_end_in_one_agreed_assignment() {
    let dir = test_dir("twokills");
    let out = dir.join("run");
    run_mission(&scenario("fire6-twokills"), &out, &[], WATCHDOG);
    agreed_assignment(&out, &[1, 2, 3, 4]);
    assert_below(&out, 95.0, 100.0, 0.5, &[1, 2, 3, 4]);
}

#[test]
fn a_kill_during_a_reassignment_ends_in_one_agreed_assignment() {
    let dir = test_dir("midreassign");
    let out = dir.join("run");
    run_mission(&scenario("fire6-midreassign"), &out, &[], WATCHDOG);
    agreed_assignment(&out, &[1, 2, 3, 4]);
    // Some survivors had decided for the five-member view before UAV 5 died.
    let five: usize = (1..=4)
        .map(|u| {
            events(&out, u, "assignment").iter().filter(|a| a["members"].as_array().map(|m| m.len()) == Some(5)).count()
        })
        .sum();
    assert!(five > 0, "the second kill did not land during the first reassignment");
    assert_below(&out, 95.0, 100.0, 0.5, &[1, 2, 3, 4]);
}

#[test]
fn a_loss_of_effectiveness_below_omega_hat_keeps_the_uav_flying_degraded() {
    let dir = test_dir("degraded");
    let out = dir.join("run");
    run_mission(&scenario("fire6-degraded"), &out, &[], WATCHDOG);
    let h = events(&out, 3, "health");
    assert!(h.iter().any(|e| e["health"] == "degraded"), "UAV 3 never logged degraded: {h:?}");
    assert!(events(&out, 3, "leaving").is_empty(), "UAV 3 left although below Omega-hat");
    let omega = h.last().and_then(|e| e["omega"].as_f64()).expect("omega");
    assert!((omega - 0.3).abs() < 0.05, "Omega-hat {omega} far from 0.3");
    assert_below(&out, 95.0, 100.0, 0.5, &[1, 2, 3, 4, 5, 6]);
}

#[test]
fn a_loss_of_effectiveness_above_omega_hat_makes_the_uav_leave_and_the_rest_reassign() {
    let dir = test_dir("crippled");
    let out = dir.join("run");
    run_mission(&scenario("fire6-crippled"), &out, &[], WATCHDOG);
    assert!(!events(&out, 3, "leaving").is_empty(), "UAV 3 did not leave");
    let plant = log_lines(&out.join("plant.jsonl"));
    assert!(plant.iter().any(|e| e["event"] == "agent_landed" && e["uav"] == 3), "the plant did not land UAV 3");
    agreed_assignment(&out, &[1, 2, 4, 5, 6]);
    assert_below(&out, 95.0, 100.0, 0.5, &[1, 2, 4, 5, 6]);
}

#[test]
fn a_scheduled_rejoin_brings_the_formation_back_to_six_slots() {
    let dir = test_dir("rejoin");
    let out = dir.join("run");
    run_mission(&scenario("fire6-rejoin"), &out, &[], WATCHDOG);
    let a = agreed_assignment(&out, &[1, 2, 3, 4, 5, 6]);
    assert_eq!(a["members"].as_array().map(|m| m.len()), Some(6));
    assert_below(&out, 95.0, 100.0, 0.5, &[1, 2, 3, 4, 5, 6]);
}

fn seed() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(7)
}

#[test]
fn a_random_kill_by_hand_during_a_paced_run_is_survived() {
    let dir = test_dir("handkill");
    let sc = shortened(&dir, "fire6-nofault", 45.0, &[]);
    let out = dir.join("run");
    let mut rng = uav_contract::rng::SplitMix64(seed());
    let victim = (rng.next_u64() % 6) as u16 + 1;
    let at = 12.0 + (rng.next_u64() % 1000) as f64 / 1000.0 * 10.0; // simulated s, paced 3x
    eprintln!("killing UAV {victim} at about t = {at:.2} s");
    let child = start_paced(&sc, &out, "3");
    std::thread::sleep(Duration::from_secs_f64(at / 3.0));
    let k = orchestrator(
        &["kill", "--run", out.to_str().expect("utf-8"), "--uav", &victim.to_string()],
        Duration::from_secs(30),
    );
    assert!(k.status.success(), "{}", String::from_utf8_lossy(&k.stderr));
    let o = wait_run(child, &out, WATCHDOG);
    assert!(o.status.success(), "{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let survivors: Vec<u16> = (1..=6).filter(|u| *u != victim).collect();
    agreed_assignment(&out, &survivors);
    assert_below(&out, 40.0, 45.0, 0.5, &survivors);
}

#[test]
fn a_uav_spawned_again_by_hand_rejoins_and_the_swarm_reassigns_to_n_plus_one() {
    let dir = test_dir("handspawn");
    let sc = shortened(&dir, "fire6-nofault", 60.0, &[]);
    let out = dir.join("run");
    let child = start_paced(&sc, &out, "3");
    std::thread::sleep(Duration::from_secs(5));
    let run = out.to_str().expect("utf-8");
    let k = orchestrator(&["kill", "--run", run, "--uav", "2"], Duration::from_secs(30));
    assert!(k.status.success(), "{}", String::from_utf8_lossy(&k.stderr));
    eventually_in("the others drop UAV 2", &out, Duration::from_secs(60), || {
        events(&out, 1, "assignment").iter().any(|a| a["members"].as_array().map(|m| m.len()) == Some(5))
    });
    let s = orchestrator(&["spawn", "--run", run, "--uav", "2"], Duration::from_secs(30));
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    let again = orchestrator(&["spawn", "--run", run, "--uav", "2"], Duration::from_secs(30));
    assert!(!again.status.success(), "a second spawn of a running UAV must be refused");
    let o = wait_run(child, &out, WATCHDOG);
    assert!(o.status.success(), "{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let a = agreed_assignment(&out, &[1, 2, 3, 4, 5, 6]);
    assert_eq!(a["members"].as_array().map(|m| m.len()), Some(6));
}

#[test]
fn a_partition_leaves_each_component_agreed_and_the_blind_one_holding_station() {
    let dir = test_dir("partition");
    let out = dir.join("run");
    run_mission(&scenario("fire6-partition"), &out, &[], WATCHDOG);
    // The component that still sees the fire agrees on a four-slot formation and tracks it.
    agreed_assignment(&out, &[1, 2, 5, 6]);
    // The other one forms its own view, says it suspects a partition, and holds station.
    agreed_assignment(&out, &[3, 4]);
    for u in [3, 4] {
        let m = events(&out, u, "membership");
        assert!(m.iter().any(|e| e["partition_suspected"] == true), "UAV {u} did not flag the partition");
        assert!(events(&out, u, "hold_station").iter().any(|e| e["active"] == true), "UAV {u} did not hold station");
    }
    let rows = positions(&out);
    let (_, last) = rows.iter().next_back().expect("rows");
    for r in last.iter().filter(|r| r.0 == 3 || r.0 == 4) {
        let early =
            rows.iter().find(|(t, _)| *t == 60.0).and_then(|(_, v)| v.iter().find(|x| x.0 == r.0)).expect("t = 60");
        let drift = ((r.1 - early.1).powi(2) + (r.2 - early.2).powi(2)).sqrt();
        assert!(drift < 2.0, "UAV {} drifted {drift:.2} m while holding station", r.0);
    }
}

#[test]
fn losing_the_uav_that_sees_the_fire_hands_tracking_to_the_backup_sensor() {
    let dir = test_dir("pinloss");
    let sc = variant(&dir, "fire6", &[("uav = 6\nat = 50.0", "uav = 1\nat = 50.0")]);
    let out = dir.join("run");
    run_mission(&sc, &out, &[], WATCHDOG);
    let pins = events(&out, 4, "pinned");
    assert!(
        pins.iter().any(|e| e["pinned"] == true && e["reason"] == "backup sensor"),
        "UAV 4 never pinned itself: {pins:?}"
    );
    agreed_assignment(&out, &[2, 3, 4, 5, 6]);
    assert_below(&out, 95.0, 100.0, 0.5, &[2, 3, 4, 5, 6]);
}
