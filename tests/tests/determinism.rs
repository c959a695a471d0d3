//! Determinism as a contract: a multi-process run over iceoryx2 writes the same bytes as the
//! in-process simulation of the same mission, for every output a user reads, also with faults,
//! collision avoidance and a rejoin in the mission.

use std::path::Path;
use std::time::Duration;
use uav_tests::*;

const WATCHDOG: Duration = Duration::from_secs(600);

/// An agent log, every line checked to be whole JSON.
fn brain_lines(run: &Path, uav: u16) -> Vec<String> {
    let path = run.join(format!("agent-{uav}.jsonl"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    for l in text.lines() {
        let _: serde_json::Value =
            serde_json::from_str(l).unwrap_or_else(|e| panic!("{}: torn line {l:?}: {e}", path.display()));
    }
    text.lines().map(str::to_string).collect()
}

#[test]
fn every_output_of_a_run_with_a_kill_avoidance_and_a_rejoin_matches_the_simulation() {
    let dir = test_dir("determinism-wide");
    // obstacle3 (avoidance around a static obstacle) cut to 40 s, UAV 3 killed at 15 s and
    // started again at 25 s.
    let faults = "[[faults]]\nkind = \"kill\"\nuav = 3\nat = 15.0\n\n[[faults]]\nkind = \"rejoin\"\nuav = 3\nat = 25.0\n\n[avoidance]";
    let sc = shortened(&dir, "obstacle3", 40.0, &[("[avoidance]", faults)]);
    let a = dir.join("run");
    let b = dir.join("sim");
    // A generous tick deadline: a missed deadline on a loaded machine is the one thing that may
    // legitimately change a run.
    run_mission(&sc, &a, &["--tick-deadline-ms", "20000"], WATCHDOG);
    let o = orchestrator(&["simulate", sc.to_str().expect("utf-8"), "--out", b.to_str().expect("utf-8")], WATCHDOG);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The mission did what it says: a kill, a rejoin, avoidance manoeuvres.
    assert!(!events(&a, 1, "neighbour_lost").is_empty(), "UAV 3's loss was noticed");
    assert!(!events(&a, 3, "started").is_empty() && events(&a, 3, "started").len() == 2, "UAV 3 started twice");
    assert!((1..=3).any(|u| !events(&a, u, "avoidance_start").is_empty()), "someone avoided the obstacle");
    for f in ["trajectory.csv", "errors.csv"] {
        let ra = std::fs::read(a.join(f)).expect("run output");
        let rb = std::fs::read(b.join(f)).expect("sim output");
        assert!(ra.len() > 10_000, "{f} too short");
        assert!(ra == rb, "{f} of the multi-process run differs from the in-process one");
    }
    let sa: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("summary.json")).expect("a")).expect("json");
    let sb: serde_json::Value =
        serde_json::from_slice(&std::fs::read(b.join("summary.json")).expect("b")).expect("json");
    assert_eq!(sa, sb, "summaries differ");
    for u in 1..=3 {
        let la = brain_lines(&a, u);
        let lb = brain_lines(&b, u);
        assert!(!la.is_empty());
        assert!(
            la == lb,
            "agent-{u}.jsonl differs: first difference at line {:?}",
            la.iter().zip(&lb).position(|(x, y)| x != y)
        );
    }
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
    run_mission(&sc, &a, &["--tick-deadline-ms", "20000", "--no-plot", "--plant-wait", "block"], WATCHDOG);
    simulate(&sc, &b, WATCHDOG);
    assert_same_bytes(&a, &b, &["trajectory.csv", "errors.csv", "agent-1.jsonl", "agent-2.jsonl", "agent-3.jsonl"]);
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
    run_mission(&sc, &a, &["--tick-deadline-ms", "20000", "--no-plot"], WATCHDOG);
    simulate(&sc, &b, WATCHDOG);
    assert!(!events(&a, 1, "neighbour_lost").is_empty(), "UAV 6's loss was noticed");
    assert_eq!(events(&a, 6, "started").len(), 2, "UAV 6 started twice");
    assert_same_bytes(&a, &b, &["trajectory.csv", "errors.csv"]);
    for u in 1..=6 {
        let la = brain_lines(&a, u);
        let lb = brain_lines(&b, u);
        assert!(
            la == lb,
            "agent-{u}.jsonl differs: first difference at line {:?}",
            la.iter().zip(&lb).position(|(x, y)| x != y)
        );
    }
}
