//! Collision avoidance, flown in one process (`uav_tests::fly`): distances measured from the
//! plant's `trajectory.csv`, manoeuvres from the agents' logs. Each mission as processes:
//! `missions_as_processes.rs` (full tier).

use std::path::Path;
use uav_contract::records::{AgentEvent, Threat};
use uav_tests::*;

fn obstacle_manoeuvres(run: &Path, n: u16) -> usize {
    (1..=n)
        .map(|u| count_events(run, u, |e| matches!(e, AgentEvent::AvoidanceStart { kind: Threat::Obstacle, .. })))
        .sum()
}

#[test]
fn obstacle3_keeps_clear_of_the_obstacle_and_of_each_other() {
    let f = fly_shipped("obstacle3");
    let d = min_obstacle_distance(&f.dir, [5.0, 0.0], [0.0, 0.0]);
    assert!(d >= 1.35, "a UAV came {d:.3} m from the obstacle centre");
    let u = min_uav_distance(&f.dir, 0.0);
    assert!(u >= 1.0, "two UAVs came {u:.3} m close");
    assert!(obstacle_manoeuvres(&f.dir, 3) >= 6, "the obstacle on the circle should be avoided about every 10 s");
    f.assert_expectations_pass();
}

#[test]
fn a_head_on_moving_obstacle_is_avoided() {
    let f = fly_shipped("headon3");
    let d = min_obstacle_distance(&f.dir, [20.0, 5.0], [-1.0, 0.0]);
    assert!(d >= 1.35, "a UAV came {d:.3} m from the moving obstacle");
    assert!(obstacle_manoeuvres(&f.dir, 3) >= 1, "no UAV met the obstacle");
    f.assert_expectations_pass();
}

#[test]
fn a_crossing_moving_obstacle_is_avoided() {
    let f = fly_shipped("crossing3");
    let d = min_obstacle_distance(&f.dir, [-20.0, 0.0], [1.0, 0.0]);
    assert!(d >= 1.35, "a UAV came {d:.3} m from the crossing obstacle");
    assert!(obstacle_manoeuvres(&f.dir, 3) >= 1, "no UAV met the obstacle");
    f.assert_expectations_pass();
}

#[test]
fn two_obstacles_close_together_are_both_avoided() {
    let f = fly_shipped("twoobstacles3");
    for o in [[5.0, 0.0], [4.7766, -1.4776]] {
        let d = min_obstacle_distance(&f.dir, o, [0.0, 0.0]);
        assert!(d >= 1.35, "a UAV came {d:.3} m from the obstacle at {o:?}");
    }
    f.assert_expectations_pass();
}

#[test]
fn the_shield_keeps_apart_two_formations_on_one_circle_where_algorithm_3_alone_does_not() {
    // fire6-safe partitioned on one circle (`uav_tests::fire6_safe_partitioned`).
    let dir = test_dir("shield-partition");
    // Algorithm 3 alone: the conflict is real.
    let alone = fly(&fire6_safe_partitioned(&dir, "geometric"), &dir.join("geometric"));
    let closest = min_uav_distance(&alone.dir, 13.0);
    assert!(closest < 1.0, "Algorithm 3 alone kept {closest:.3} m: the mission no longer tests the shield");
    // Shielded.
    let f = fly(&fire6_safe_partitioned(&dir, "shielded"), &dir.join("shielded"));
    let kept = min_uav_distance(&f.dir, 0.0);
    assert!(kept >= 1.4, "two UAVs came {kept:.3} m close under the shield");
    let engaged: Vec<usize> =
        (1..=6).map(|u| count_events(&f.dir, u, |e| matches!(e, AgentEvent::ShieldStart { .. }))).collect();
    assert!(engaged.iter().sum::<usize>() > 0, "the shield never engaged");
    // The summary counts them, UAV by UAV.
    let counted: Vec<usize> = f.summary.uavs.iter().map(|u| u.shield_interventions).collect();
    assert_eq!(counted, engaged, "summary.json's shield_interventions");
    assert_eq!(summary_json(&f.dir)["uavs"][0]["shield_interventions"], engaged[0], "as written to summary.json");
}
