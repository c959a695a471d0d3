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
