//! Every bad input a user can hand the command line gets exit code 2 and one line naming the
//! file (or flag), the field and the problem; nothing is created or half-written. The cases
//! here are the table of `docs/RELIABILITY.md`.

use std::path::Path;
use std::time::Duration;
use uav_tests::*;

const WATCHDOG: Duration = Duration::from_secs(60);

/// Runs the orchestrator and asserts exit code 2 and a one-line error holding every `want`.
fn refused(args: &[&str], want: &[&str]) -> String {
    let o = orchestrator(args, WATCHDOG);
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(2), "{args:?}: exit code {:?}\nstderr: {err}", o.status.code());
    let lines: Vec<&str> =
        err.lines().filter(|l| !l.trim().is_empty() && !l.starts_with("For more information")).collect();
    assert_eq!(lines.len(), 1, "{args:?}: one line expected, got:\n{err}");
    for w in want {
        assert!(err.contains(w), "{args:?}: {w:?} missing from {err:?}");
    }
    err
}

/// fire6 with one edit, checked with `orchestrator check`.
fn check_edit(dir: &Path, from: &str, to: &str, want: &[&str]) -> String {
    let sc = variant(dir, "fire6", &[(from, to)]);
    let mut w = vec!["fire6-variant.toml"];
    w.extend_from_slice(want);
    refused(&["check", sc.to_str().expect("utf-8")], &w)
}

#[test]
fn a_missing_or_binary_mission_file_is_named_once() {
    let dir = test_dir("bad-file");
    let missing = dir.join("nope.toml");
    refused(&["check", missing.to_str().expect("utf-8")], &["nope.toml", "no such file"]);
    let bin = dir.join("binary.toml");
    std::fs::write(&bin, [0xffu8, 0xfe, 0x00, 0x81, 0x92]).expect("write");
    let err = refused(&["check", bin.to_str().expect("utf-8")], &["binary.toml", "not UTF-8 text"]);
    assert_eq!(err.matches("UTF-8").count(), 1, "said once: {err}");
}

#[test]
fn mission_values_that_break_a_rule_name_their_field() {
    let dir = test_dir("bad-fields");
    check_edit(&dir, "dt = 0.001", "dt = \"fast\"", &["dt", "invalid type"]);
    check_edit(&dir, "dt = 0.001", "dt = 0.001\nradious = 4", &["radious"]);
    check_edit(&dir, "dt = 0.001", "dt = -0.001", &["`dt`", "positive"]);
    check_edit(
        &dir,
        "dt = 0.001",
        "dt = 0.001\ncontrol_period = 0.0015",
        &["control_period", "whole number of plant steps"],
    );
    check_edit(
        &dir,
        "[[uav]]",
        "[hardware]\ndelay_ticks = 100\n\n[[uav]]",
        &["hardware.delay_ticks", "reach the silence timeout"],
    );
    check_edit(&dir, "[[uav]]", "[hardware]\nvelocity_noise = -1.0\n\n[[uav]]", &["hardware.velocity_noise", ">= 0"]);
    check_edit(
        &dir,
        "[[uav]]",
        "[hardware]\ndelay_ticks = 2\n\n[fault_tolerance]\nsilence_timeout = 0.003\n\n[[uav]]",
        &["fault_tolerance.silence_timeout", "diameter 3", "declared lost while alive"],
    );
    check_edit(
        &dir,
        "protocol = \"adaptive\"",
        "protocol = \"adaptive\"\nreform_pin = false",
        &["gains.reform_pin", "only the robust protocol has a re-formation pin"],
    );
    check_edit(&dir, "id = 2\n", "id = 0\n", &["UAV id 0 is invalid"]);
    check_edit(&dir, "id = 3\n", "id = 2\n", &["uav[2].id", "UAV 2 is listed twice"]);
    check_edit(&dir, "[5, 6], [6, 1]]", "[5, 9], [6, 1]]", &["links[0].edges[4][1]", "UAV 9 does not exist"]);
    check_edit(&dir, "[5, 6], [6, 1]]", "[5, 1]]", &["links[0].edges", "UAV 6 has no path", "partitioned = true"]);
    check_edit(&dir, "at = 50.0", "at = 150.0", &["faults[0].at", "outside the mission"]);
    check_edit(&dir, "at = 50.0", "at = -1.0", &["faults[0].at", "outside the mission"]);
    check_edit(&dir, "uav = 6\nat = 50.0", "uav = 7\nat = 50.0", &["faults[0].uav", "UAV 7 does not exist"]);
    check_edit(&dir, "until = 50.0", "until = 150.0", &["expect[0]", "inside [0, 100]"]);
}

#[test]
fn a_partition_on_purpose_is_a_warning_not_an_error() {
    let o = orchestrator(&["check", scenario("fire6-partition").to_str().expect("utf-8")], WATCHDOG);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("warning"), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn bad_flags_and_run_directories_are_refused_and_nothing_is_created() {
    let dir = test_dir("bad-flags");
    let sc = scenario("loss3");
    let sc = sc.to_str().expect("utf-8");
    let out = dir.join("run");
    let o = out.to_str().expect("utf-8");
    refused(&["run", sc, "--out", o, "--speed", "0"], &["--speed"]);
    refused(&["run", sc, "--out", o, "--tick-deadline-ms", "0"], &["--tick-deadline-ms"]);
    assert!(!out.exists(), "a refused run creates nothing");
    std::fs::create_dir_all(&out).expect("mkdir");
    std::fs::write(out.join("keep.txt"), "precious").expect("write");
    refused(&["run", sc, "--out", o], &["not empty"]);
    assert_eq!(std::fs::read_to_string(out.join("keep.txt")).expect("kept"), "precious");
    refused(&["analyse", o], &["not a run directory", "run.json"]);
    refused(&["kill", "--run", o, "--uav", "3"], &["not a run directory"]);
    refused(&["kill", "--run", o, "--uav", "0"], &["UAV id 0"]);
    let csv = dir.join("costs.csv");
    std::fs::write(&csv, "1, 2\n3, x\n").expect("write");
    refused(&["assign", csv.to_str().expect("utf-8")], &["costs.csv", "line 2"]);
}

#[test]
fn kill_and_spawn_refuse_a_finished_mission_at_once() {
    let dir = test_dir("finished");
    let sc = shortened(&dir, "loss3", 2.0, &[("at = 60.0", "at = 1.0")]);
    let out = dir.join("run");
    run_mission(&sc, &out, &[], WATCHDOG);
    let o = out.to_str().expect("utf-8");
    refused(&["kill", "--run", o, "--uav", "2"], &["not running", "completed"]);
    refused(&["spawn", "--run", o, "--uav", "2"], &["not running"]);
    // Refused before any request was left for an orchestrator that is gone (no 10 s wait).
    assert!(!out.join("requests").join("spawn-2").exists());
    // Every agent of the finished run is gone, and nothing was signalled.
    for pid in pids(&out) {
        assert!(!alive(pid));
    }
}

#[test]
fn bad_vehicle_input_is_named_and_flies_nothing() {
    let dir = test_dir("bad-vehicles");
    // PX4 actions the simulated vehicle does not fly, and values out of range.
    check_edit(&dir, "[[uav]]", "[vehicle]\nCOM_OBL_RC_ACT = 3\n\n[[uav]]", &["COM_OBL_RC_ACT = 3", "return"]);
    check_edit(&dir, "[[uav]]", "[vehicle]\nCOM_OF_LOSS_T = 0\n\n[[uav]]", &["vehicle.COM_OF_LOSS_T", "positive"]);
    check_edit(&dir, "[[uav]]", "[vehicle]\ntelemetry_hz = -1\n\n[[uav]]", &["vehicle.telemetry_hz"]);
    // A vehicle_lost fault without vehicles: refused before a run directory exists.
    let sc =
        variant(&dir, "fire6", &[("[[uav]]", "[[faults]]\nkind = \"vehicle_lost\"\nuav = 2\nat = 8.0\n\n[[uav]]")]);
    let out = dir.join("never");
    let (sc, o) = (sc.to_str().expect("utf-8"), out.to_str().expect("utf-8"));
    refused(&["run", sc, "--out", o], &["faults[", "vehicle_lost", "--vehicles mavlink"]);
    refused(&["simulate", sc, "--out", o], &["vehicle_lost", "simulate flies the plant's bodies only"]);
    assert!(!out.exists(), "nothing created");
    let fire6 = mission::scenario("fire6");
    let fire6 = fire6.to_str().expect("utf-8");
    refused(
        &["run", fire6, "--out", o, "--vehicles", "mavlink", "--clock", "lockstep"],
        &["wall clock", "--clock lockstep"],
    );
    refused(&["run", fire6, "--out", o, "--mavlink-port", "14540"], &["need --vehicles mavlink"]);
    refused(
        &["run", fire6, "--out", o, "--vehicles", "mavlink", "--vehicle-peer", "2=nowhere"],
        &["--vehicle-peer", "nowhere"],
    );
    assert!(!out.exists(), "nothing created");
    // The agent's own vehicle options.
    let agent = bin_dir().join("agent");
    for (args, want) in
        [(vec!["--setpoint-hz", "2"], "above PX4's 2 Hz"), (vec!["--vehicle-origin", "3"], "EAST,NORTH")]
    {
        let mut all = vec!["--id", "1", "--scenario", fire6, "--prefix", "badvehicle", "--run-dir", o];
        all.extend(["--vehicle", "udpin:127.0.0.1:1"]);
        all.extend(args);
        let r = std::process::Command::new(&agent).args(&all).output().expect("run agent");
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{all:?}: {err}");
        assert!(err.contains(want), "{want:?} missing from {err}");
    }
}
