//! Control periods longer than the plant step, sensors, latency and motors, flown in one
//! process (`uav_tests::fly`): the robust sampled-data protocol holds the paper's missions at
//! 10 ms and at the paper's own 2 Hz, and the paper's law at 10 ms diverges, as its mission file
//! says. A control period as processes (the plant steps, the agents wake once a period) is in
//! `determinism.rs`; each mission as processes in `missions_as_processes.rs` (full tier).

use uav_contract::records::AgentEvent;
use uav_contract::scenario::Expectation;
use uav_orchestrator::analysis::Judgement;
use uav_tests::*;

#[test]
fn fire6_robust_at_10_ms_tracks_agrees_and_computes_once_per_period() {
    let f = fly_shipped("fire6-robust-10ms");
    f.assert_expectations_pass();
    for (from, until) in [(45.0, 50.0), (95.0, 100.0)] {
        let m = max_errors(&f.dir, from, until);
        assert!(m.values().all(|e| *e < 0.5), "[{from}, {until}): {m:?}");
    }
    // Re-formed on five slots within 5 s of the kill at 50 s, as the paper's law does at 1 ms
    // (the re-formation pin: docs/CONTROL.md); without it the slow mode of the pinned path took
    // 12.4 s.
    let kill = &f.summary.membership_changes[0];
    assert!(kill.reformed_after_s.is_some_and(|s| s < 5.0), "{kill:?}");
    // 100 s at 10 ms: the brains computed 10,000 times.
    let stopped = agent_log(&f.dir, 1).into_iter().rev().find(|l| matches!(l.event, AgentEvent::Stopped { .. }));
    assert_eq!(stopped.map(|l| l.tick), Some(10_000));
}

/// The edit of a shipped mission that logs each command in its parts (`[output]
/// command_parts`): a table of its own before the UAVs.
const COMMAND_PARTS: (&str, &str) = ("[[uav]]", "[output]\ncommand_parts = true\n\n[[uav]]");

#[test]
fn without_the_reformation_pin_fire6_robust_at_10_ms_rings_for_over_twice_as_long() {
    // The knob users compare with (docs/CONTROL.md): the consensus law alone, whose slow mode
    // of the pinned path rings; the steady state before the kill is the same (the pin starts
    // at the kill).
    let dir = test_dir("no-reform-pin");
    let sc =
        variant(&dir, "fire6-robust-10ms", &[("protocol = \"robust\"", "protocol = \"robust\"\nreform_pin = false")]);
    let off = fly(&sc, &dir.join("sim"));
    let pin = test_dir("reform-pin");
    let on = fly(&variant(&pin, "fire6-robust-10ms", &[COMMAND_PARTS]), &pin.join("sim"));
    let reformed = |f: &Flight| f.summary.membership_changes[0].reformed_after_s.expect("re-formed");
    let (slow, fast) = (reformed(&off), reformed(&on));
    assert!(fast < 5.0 && slow > 2.0 * fast, "re-formed after {slow} s without the pin, {fast} s with it");
    assert_eq!(max_errors(&off.dir, 45.0, 50.0), max_errors(&on.dir, 45.0, 50.0), "the same until the kill");
    // The parts logged add up to the command sent where the UAV neither avoids nor is bounded.
    let mut lines = 0;
    for l in agent_log(&on.dir, 3) {
        if let AgentEvent::Telemetry {
            u: Some(u),
            feedback: Some(fb),
            feed_forward: Some(ff),
            identified: Some(id),
            ..
        } = l.event
        {
            let sum = [0, 1].map(|i| fb[i] + ff[i] + id[i]);
            if (sum[0] - u[0]).hypot(sum[1] - u[1]) < 1e-9 * (1.0 + u[0].hypot(u[1])) {
                lines += 1;
            }
        }
    }
    assert!(lines > 9_000, "{lines} of UAV 3's telemetry lines have parts that add up to their command");
}

#[test]
fn the_paper_law_at_10_ms_diverges_as_its_file_says() {
    let f = fly_shipped("fire6-paper-10ms");
    let v =
        f.verdict(|e| matches!(e, Expectation::MaxErrorAbove { from, limit, .. } if *from == 45.0 && *limit == 10.0));
    // A diverged error is not finite: summary.json has no number for it (`worst` is null).
    assert!(v.status == Judgement::Pass && v.worst.is_none_or(|w| w > 10.0), "{v:?}");
}

#[test]
fn the_three_flight_experiments_hold_at_2_hz() {
    for name in ["switch3-2hz", "moving3-2hz", "loss3-2hz"] {
        fly_shipped(name).assert_expectations_pass();
    }
}

#[test]
fn fire6_robust_holds_with_noisy_sensors_radio_latency_and_bounded_motors() {
    let f = fly_shipped("fire6-robust-noisy");
    f.assert_expectations_pass();
    let m = max_errors(&f.dir, 95.0, 100.0);
    assert!(m.values().all(|e| *e < 0.5), "[95, 100): {m:?}");
    // The motors' bound held: no command above 40 m/s^2 reached a body. The plant's speed
    // changes between trajectory rows stay within the bound plus the wind, whose
    // [8 sin 2t, 0.1 t cos 2t] is at most 12.81 m/s^2 within 100 s.
    let (acc, uav, t) = max_acceleration(&f.dir);
    assert!(acc <= 40.0 + 12.81, "UAV {uav} accelerates at {acc} m/s^2 at {t} s");
}

#[test]
fn states_of_the_same_instant_bring_fire6_close_to_the_continuous_time_figure() {
    // The paper's law at 1 ms with a second hop per tick (delay_ticks = 0).
    let f = fly_shipped("fire6-nofault-delay0");
    f.assert_expectations_pass();
    let m = max_errors(&f.dir, 95.0, 100.0);
    assert!(m.values().all(|e| *e < 0.2), "[95, 100): {m:?}");
}

#[test]
fn ring64_flies_from_its_start_line_with_real_airframe_limits_and_no_close_pass() {
    // 64 UAVs at 50 Hz with noisy sensors and 10 m/s^2 motors, reciprocal avoidance from the
    // start line onto the ring, eight kills between 20 and 30 s. As 65 processes, byte for
    // byte the same: missions_as_processes.rs (full tier).
    let f = fly_shipped("ring64-realistic");
    f.assert_expectations_pass();
    let closest = min_uav_distance(&f.dir, 0.0);
    assert!(closest >= 1.0, "two UAVs came within {closest} m");
    let m = max_errors(&f.dir, 55.0, 60.0);
    assert!(m.len() >= 56 && m.values().all(|e| *e < 0.5), "[55, 60): {m:?}");
    let (acc, uav, t) = max_acceleration(&f.dir);
    assert!(acc <= 10.0 + 1e-3, "UAV {uav} accelerates at {acc} m/s^2 at {t} s");
}
