//! Determinism as a contract: a multi-process run over iceoryx2 writes the same bytes as the
//! in-process simulation (`orchestrator simulate`) of the same mission, for every output a user
//! reads, also with faults, collision avoidance, a rejoin, sensor noise, radio latency, bounded
//! motors, a second hop per tick and a control period of several plant steps in the mission.
//! This is what lets the outcome tests (`formation.rs`, `faults.rs`, `avoidance.rs`,
//! `control.rs`) fly in one process; `missions_as_processes.rs` (full tier) holds every one of
//! their missions to it at full length.
//!
//! Each run has a generous tick deadline: a missed deadline on a loaded machine is the one thing
//! that may legitimately change a run.

use std::time::Duration;
use uav_contract::records::AgentEvent;
use uav_tests::*;

const WATCHDOG: Duration = Duration::from_secs(600);
const SLOW: [&str; 2] = ["--tick-deadline-ms", "20000"];

#[test]
fn every_output_of_a_run_with_a_kill_avoidance_and_a_rejoin_matches_the_simulation() {
    let dir = test_dir("determinism-wide");
    // obstacle3 (avoidance around a static obstacle) cut to 40 s, UAV 3 killed at 15 s and
    // started again at 25 s.
    let faults = "[[faults]]\nkind = \"kill\"\nuav = 3\nat = 15.0\n\n[[faults]]\nkind = \"rejoin\"\nuav = 3\nat = 25.0\n\n[avoidance]";
    let sc = shortened(&dir, "obstacle3", 40.0, &[("[avoidance]", faults)]);
    let a = dir.join("run");
    let b = dir.join("sim");
    run_mission(&sc, &a, &SLOW, WATCHDOG);
    let o = orchestrator(&["simulate", sc.to_str().expect("utf-8"), "--out", b.to_str().expect("utf-8")], WATCHDOG);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The mission did what it says: a kill, a rejoin, avoidance manoeuvres.
    assert!(learnt_lost(&a, 1, 3), "UAV 3's loss was noticed");
    assert_eq!(starts(&a, 3), 2, "UAV 3 started twice");
    let avoided = (1..=3).any(|u| count_events(&a, u, |e| matches!(e, AgentEvent::AvoidanceStart { .. })) > 0);
    assert!(avoided, "someone avoided the obstacle");
    assert!(trajectory(&a).len() > 1000 && error_rows(&a).len() > 1000, "outputs too short");
    assert_same_bytes(&a, &b, &["trajectory.csv", "errors.csv"]);
    assert_eq!(summary_json(&a), summary_json(&b), "summaries differ");
    assert_same_agent_logs(&a, &b, 1..=3);
}

#[test]
fn sensor_noise_radio_latency_and_a_motor_bound_are_the_same_in_processes_and_in_one() {
    let dir = test_dir("determinism-hardware");
    // switch3 at 2 Hz, 60 s (one topology switch), with noise, three periods of radio latency
    // and bounded motors: every source of difference a real radio and sensors bring.
    let hw = "[hardware]\nposition_noise = 0.02\nvelocity_noise = 0.02\nnoise_seed = 3\ndelay_ticks = 3\nmax_accel = 2.0\n\n[fault_tolerance]";
    // Three periods of latency: a heartbeat is 6 periods old across the graph (diameter 2), so
    // the silence timeout grows from 4 periods to 8 (a mission file with less is refused).
    let sc = shortened(
        &dir,
        "switch3-2hz",
        60.0,
        &[("[fault_tolerance]", hw), ("silence_timeout = 2.0", "silence_timeout = 4.0")],
    );
    let a = dir.join("run");
    let b = dir.join("sim");
    // The plant blocking on the agents' acks (the other tests use the default, polling): both
    // ways of waiting give the same bytes.
    run_mission(&sc, &a, &[SLOW[0], SLOW[1], "--no-plot", "--plant-wait", "block"], WATCHDOG);
    simulate(&sc, &b, WATCHDOG);
    assert_same_bytes(&a, &b, &["trajectory.csv", "errors.csv"]);
    assert_same_agent_logs(&a, &b, 1..=3);
    // The bound holds: no UAV's speed changes faster than 2 m/s^2 (plus the wind) between two
    // trajectory rows (10 ms apart).
    // Wind (switch3's theta = [1, sin 0.5t], kappa up to 0.3) adds at most 0.6 m/s^2.
    let (acc, uav, t) = max_acceleration(&a);
    assert!(acc <= 2.0 + 0.6 + 1e-6, "UAV {uav} accelerates at {acc} m/s^2 at {t} s");
}

#[test]
fn a_second_hop_for_states_of_the_same_instant_is_the_same_in_processes_and_in_one() {
    let dir = test_dir("determinism-delay0");
    // fire6-nofault-delay0 (every tick: shares first, then commands) cut to 8 s, UAV 6 killed
    // at 3 s and started again at 5 s.
    let faults = "[[faults]]\nkind = \"kill\"\nuav = 6\nat = 3.0\n\n[[faults]]\nkind = \"rejoin\"\nuav = 6\nat = 5.0\n\n[hardware]";
    let sc = shortened(&dir, "fire6-nofault-delay0", 8.0, &[("[hardware]", faults)]);
    let a = dir.join("run");
    let b = dir.join("sim");
    run_mission(&sc, &a, &[SLOW[0], SLOW[1], "--no-plot"], WATCHDOG);
    simulate(&sc, &b, WATCHDOG);
    assert!(learnt_lost(&a, 1, 6), "UAV 6's loss was noticed");
    assert_eq!(starts(&a, 6), 2, "UAV 6 started twice");
    assert_same_bytes(&a, &b, &["trajectory.csv", "errors.csv"]);
    assert_same_agent_logs(&a, &b, 1..=6);
}

#[test]
fn a_multi_process_run_with_a_topology_switch_is_byte_identical_to_the_simulation() {
    let dir = test_dir("determinism");
    // switch3 cut to 60 s: one topology switch, at 50 s.
    let sc = shortened(&dir, "switch3", 60.0, &[]);
    let check = orchestrator(&["check", sc.to_str().expect("utf-8")], Duration::from_secs(30));
    assert!(check.status.success(), "variant invalid: {}", String::from_utf8_lossy(&check.stderr));
    let a = dir.join("run");
    let b = dir.join("sim");
    run_mission(&sc, &a, &SLOW, WATCHDOG);
    let o = orchestrator(&["simulate", sc.to_str().expect("utf-8"), "--out", b.to_str().expect("utf-8")], WATCHDOG);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // 60 s of 10 ms rows of the target and three UAVs.
    assert_eq!(trajectory(&a).len(), 6001 * 4, "trajectory rows");
    assert_same_bytes(&a, &b, &["trajectory.csv"]);
}

#[test]
fn with_a_control_period_of_ten_plant_steps_the_agent_processes_compute_once_a_period() {
    // fire6-robust-10ms (the plant steps 1 ms, the agents compute every 10 ms) cut to 10 s,
    // UAV 6 killed at 5 s.
    let dir = test_dir("determinism-period");
    let sc = shortened(&dir, "fire6-robust-10ms", 10.0, &[("at = 50.0", "at = 5.0")]);
    let a = dir.join("run");
    let b = dir.join("sim");
    run_mission(&sc, &a, &[SLOW[0], SLOW[1], "--no-plot"], WATCHDOG);
    simulate(&sc, &b, WATCHDOG);
    // The plant process stepped 10,000 times, each agent process computed 1,000 times.
    let (ticks, misses, stopped) = plant_finished(&a);
    assert_eq!((ticks, misses, stopped), (10_000, 0, false));
    for u in 1..=5 {
        let last = agent_log(&a, u).into_iter().rev().find(|l| matches!(l.event, AgentEvent::Stopped { .. }));
        assert_eq!(last.map(|l| l.tick), Some(1_000), "UAV {u}'s last control tick");
    }
    assert_same_bytes(&a, &b, &["trajectory.csv", "errors.csv"]);
    assert_same_agent_logs(&a, &b, 1..=6);
}
