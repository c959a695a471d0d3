//! Collision avoidance with the real processes: distances measured from `trajectory.csv`.

use std::path::Path;
use std::time::Duration;
use uav_tests::*;

const WATCHDOG: Duration = Duration::from_secs(600);

/// Min distance of any UAV to an obstacle at `pos` moving at `vel`.
fn min_obstacle_distance(run: &Path, pos: [f64; 2], vel: [f64; 2]) -> f64 {
    let mut best = f64::INFINITY;
    for (t, rows) in positions(run) {
        let o = [pos[0] + vel[0] * t, pos[1] + vel[1] * t];
        for r in rows.iter().filter(|r| r.0 != 0) {
            best = best.min(((r.1 - o[0]).powi(2) + (r.2 - o[1]).powi(2)).sqrt());
        }
    }
    best
}

fn obstacle_manoeuvres(run: &Path, n: u16) -> usize {
    (1..=n).map(|u| events(run, u, "avoidance_start").iter().filter(|e| e["kind"] == "obstacle").count()).sum()
}

fn summary_passes(run: &Path) {
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).expect("summary")).expect("json");
    for v in s["expectations"].as_array().expect("expectations") {
        assert_eq!(v["pass"], true, "expectation failed: {v}");
    }
}

fn fly(name: &str) -> std::path::PathBuf {
    let dir = test_dir(name);
    let out = dir.join("run");
    run_mission(&scenario(name), &out, &[], WATCHDOG);
    out
}

#[test]
fn obstacle3_keeps_clear_of_the_obstacle_and_of_each_other() {
    let out = fly("obstacle3");
    let d = min_obstacle_distance(&out, [5.0, 0.0], [0.0, 0.0]);
    assert!(d >= 1.35, "a UAV came {d:.3} m from the obstacle centre");
    let u = min_uav_distance(&out, 0.0);
    assert!(u >= 1.0, "two UAVs came {u:.3} m close");
    assert!(obstacle_manoeuvres(&out, 3) >= 6, "the obstacle on the circle should be avoided about every 10 s");
    summary_passes(&out);
}

#[test]
fn a_head_on_moving_obstacle_is_avoided() {
    let out = fly("headon3");
    let d = min_obstacle_distance(&out, [20.0, 5.0], [-1.0, 0.0]);
    assert!(d >= 1.35, "a UAV came {d:.3} m from the moving obstacle");
    assert!(obstacle_manoeuvres(&out, 3) >= 1, "no UAV met the obstacle");
    summary_passes(&out);
}

#[test]
fn a_crossing_moving_obstacle_is_avoided() {
    let out = fly("crossing3");
    let d = min_obstacle_distance(&out, [-20.0, 0.0], [1.0, 0.0]);
    assert!(d >= 1.35, "a UAV came {d:.3} m from the crossing obstacle");
    assert!(obstacle_manoeuvres(&out, 3) >= 1, "no UAV met the obstacle");
    summary_passes(&out);
}

#[test]
fn two_obstacles_close_together_are_both_avoided() {
    let out = fly("twoobstacles3");
    for o in [[5.0, 0.0], [4.7766, -1.4776]] {
        let d = min_obstacle_distance(&out, o, [0.0, 0.0]);
        assert!(d >= 1.35, "a UAV came {d:.3} m from the obstacle at {o:?}");
    }
    summary_passes(&out);
}

/// fire6-safe cut into two components (links 2-3 and 6-1 at 13.552 s: {1, 2} and {3, 4, 5, 6}),
/// flown to 42 s. Both components re-form on the same circle, so their UAVs keep crossing; at
/// 39 s UAV 2, turning away from UAV 4, turns into UAV 5 coming in at about 10 m/s: Algorithm 3
/// steers around one conflict at a time and lets 2 and 5 pass 0.43 m apart (a case of the soak,
/// seed 7540242143475930292). Shielded by the barrier, no two come within 1.4 m.
fn partitioned(dir: &Path, method: &str) -> std::path::PathBuf {
    let cut =
        |a: u16, b: u16| format!("[[faults]]\nkind = \"link_cut\"\nedge = [{a}, {b}]\nat = 13.552\nuntil = 42.0\n");
    let faults = format!("{}\n{}", cut(2, 3), cut(6, 1));
    let edits = [
        ("[[faults]]\nkind = \"kill\"\nuav = 6\nat = 50.0\n", faults.as_str()),
        ("method = \"shielded\"", &format!("method = \"{method}\"")),
    ];
    let path = dir.join(format!("{method}.toml"));
    std::fs::rename(shortened(dir, "fire6-safe", 42.0, &edits), &path).expect("rename");
    path
}

#[test]
fn the_shield_keeps_apart_two_formations_on_one_circle_where_algorithm_3_alone_does_not() {
    let dir = test_dir("shield-partition");
    // Algorithm 3 alone, in one process: the conflict is real.
    let geometric = partitioned(&dir, "geometric");
    let sim = dir.join("geometric");
    simulate(&geometric, &sim, WATCHDOG);
    let alone = min_uav_distance(&sim, 13.0);
    assert!(alone < 1.0, "Algorithm 3 alone kept {alone:.3} m: the mission no longer tests the shield");
    // Shielded, as processes.
    let out = dir.join("run");
    run_mission(&partitioned(&dir, "shielded"), &out, &[], WATCHDOG);
    let kept = min_uav_distance(&out, 0.0);
    assert!(kept >= 1.4, "two UAVs came {kept:.3} m close under the shield");
    let shield: usize = (1..=6).map(|u| events(&out, u, "shield_start").len()).sum();
    assert!(shield > 0, "the shield never engaged");
    let summary = std::fs::read_to_string(out.join("summary.json")).expect("summary");
    assert!(summary.contains("\"shield_interventions\""), "summary.json does not count the shield");
}
