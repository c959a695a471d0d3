//! MAVLink vehicles (docs/VEHICLES.md), checked against implementations this project did not
//! write: pymavlink decodes every frame an agent sends in a mission and plays a vehicle that
//! breaks the rules (tests/python/mavlink_tap.py, a relay between the plant's simulated vehicle
//! and its agent); MAVSDK flies the plant's simulated vehicle as it would a PX4
//! (tests/python/mavsdk_client.py against `vehicle-sim`). Every run is on the wall clock.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;
use uav_contract::records::{AgentEvent, PlantEvent};
use uav_tests::*;

/// `n` consecutive UDP ports free now on 127.0.0.1 (the agents' `--mavlink-port` base), and one
/// more for the relay.
fn free_ports(n: u16) -> (u16, u16) {
    for _ in 0..200 {
        let probe = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
        let base = probe.local_addr().expect("addr").port();
        drop(probe);
        if base > 60000 {
            continue;
        }
        let held: Vec<_> = (0..=n).map(|k| std::net::UdpSocket::bind(("127.0.0.1", base + k))).collect();
        if held.iter().all(|h| h.is_ok()) {
            return (base, base + n);
        }
    }
    panic!("no {n} consecutive free UDP ports");
}

/// The relay in front of UAV `k`'s agent: the plant's vehicle sends to `tap`, the relay to the
/// agent's port.
fn start_tap(tap: u16, agent: u16, mode: &str, after: f64, out: &Path) -> Child {
    let c = Command::new(python_env())
        .arg(mission::root().join("tests/python/mavlink_tap.py"))
        .args(["--listen", &format!("127.0.0.1:{tap}"), "--agent", &format!("127.0.0.1:{agent}")])
        .args(["--mode", mode, "--after", &after.to_string(), "--seconds", "120"])
        .arg("--out")
        .arg(out)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the pymavlink relay");
    std::thread::sleep(Duration::from_millis(700)); // its socket is bound before the plant sends
    c
}

fn stop_tap(mut c: Child, out: &Path) -> Value {
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
    let start = std::time::Instant::now();
    while c.try_wait().expect("wait").is_none() {
        if start.elapsed() > Duration::from_secs(20) {
            let _ = c.kill();
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let mut err = String::new();
    if let Some(mut e) = c.stderr.take() {
        let _ = std::io::Read::read_to_string(&mut e, &mut err);
    }
    let text = std::fs::read_to_string(out).unwrap_or_else(|e| panic!("{}: {e}\nrelay stderr:\n{err}", out.display()));
    serde_json::from_str(&text).expect("the relay's JSON")
}

/// `orchestrator run SC --out OUT --vehicles mavlink --no-plot EXTRA...` to its end.
fn run_with_vehicles(sc: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["run", sc.to_str().expect("utf-8"), "--out", out.to_str().expect("utf-8")];
    args.extend(["--vehicles", "mavlink", "--no-plot"]);
    args.extend_from_slice(extra);
    orchestrator(&args, Duration::from_secs(180))
}

/// Flies `sc` with MAVLink vehicles, UAV `k`'s through the relay in `mode`; returns the run
/// directory, the orchestrator's exit status and the relay's report.
fn fly_through_tap(dir: &Path, sc: &Path, k: u16, mode: &str, after: f64) -> (PathBuf, bool, Value) {
    let (base, tap) = free_ports(3);
    let report = dir.join(format!("tap-{mode}.json"));
    let relay = start_tap(tap, base + k - 1, mode, after, &report);
    let out = dir.join(format!("run-{mode}"));
    let peer = format!("{k}=127.0.0.1:{tap}");
    let o = run_with_vehicles(sc, &out, &["--mavlink-port", &base.to_string(), "--vehicle-peer", &peer]);
    (out, o.status.success(), stop_tap(relay, &report))
}

fn agent_fault(run: &Path, k: u16) -> Option<String> {
    agent_events(run, k).into_iter().find_map(|e| match e {
        AgentEvent::VehicleFault { reason } => Some(reason),
        _ => None,
    })
}

#[test]
fn pymavlink_decodes_every_frame_an_agent_sends_and_each_setpoint_is_its_logged_command() {
    let dir = test_dir("mavlink-decode");
    let sc = shortened(&dir, "switch3-2hz", 20.0, &[]);
    let (out, ok, tap) = fly_through_tap(&dir, &sc, 2, "pass", 0.0);
    assert!(ok, "the run failed: {}", run_report(&out, false));
    let agent = &tap["agent"];
    assert_eq!(agent["bad_crc"], 0, "{agent}");
    assert_eq!(agent["unparsed_bytes"], 0, "{agent}");
    assert_eq!(agent["mavlink_version"], serde_json::json!([2]), "MAVLink 2 only");
    assert_eq!(agent["sysids"], serde_json::json!([2]), "the agent speaks as its vehicle's system");
    assert_eq!(agent["compids"], serde_json::json!([191]), "as an onboard computer");
    let by = &agent["by_msg"];
    assert!(by["HEARTBEAT"].as_u64().unwrap_or(0) >= 15, "{by}");
    // The commands: LOCAL_POSITION_NED four times per control period (0.125 s), OFFBOARD (custom main
    // mode 6), then arming, each once.
    let cmds: Vec<(u64, Vec<f64>)> = agent["commands"]
        .as_array()
        .expect("commands")
        .iter()
        .map(|c| {
            let p = c["params"].as_array().expect("p").iter().map(|p| p.as_f64().unwrap_or(f64::NAN)).collect();
            (c["command"].as_u64().expect("id"), p)
        })
        .collect();
    assert_eq!(cmds.len(), 3, "{cmds:?}");
    assert_eq!((cmds[0].0, cmds[0].1[0], cmds[0].1[1]), (511, 32.0, 125_000.0), "SET_MESSAGE_INTERVAL: {cmds:?}");
    assert_eq!((cmds[1].0, cmds[1].1[0], cmds[1].1[1]), (176, 1.0, 6.0), "DO_SET_MODE custom OFFBOARD: {cmds:?}");
    assert_eq!((cmds[2].0, cmds[2].1[0]), (400, 1.0), "ARM: {cmds:?}");
    // Every setpoint: LOCAL_NED, acceleration only, addressed to vehicle 2's autopilot, at a
    // steady rate far above PX4's 2 Hz although the brain computes at 2 Hz.
    let sps = agent["setpoints"].as_array().expect("setpoints");
    assert!(sps.len() >= 300, "{} setpoints in 20 s", sps.len());
    let logged: Vec<[f32; 2]> = agent_events(&out, 2)
        .into_iter()
        .filter_map(|e| match e {
            AgentEvent::Setpoint { u } => Some([u[0] as f32, u[1] as f32]),
            _ => None,
        })
        .collect();
    assert!(logged.len() >= 30, "{} commands logged", logged.len());
    let mut seen = vec![false; logged.len()];
    let (mut last_t, mut last_boot, mut worst_gap) = (None::<f64>, 0u64, 0.0f64);
    for sp in sps {
        assert_eq!(sp["coordinate_frame"], 1, "MAV_FRAME_LOCAL_NED: {sp}");
        assert_eq!(sp["type_mask"], 0x0C3F, "acceleration only: {sp}");
        assert_eq!((sp["target_system"].as_u64(), sp["target_component"].as_u64()), (Some(2), Some(1)), "{sp}");
        let boot = sp["time_boot_ms"].as_u64().expect("time_boot_ms");
        assert!(boot >= last_boot, "time_boot_ms went back: {sp}");
        last_boot = boot;
        let t = sp["t"].as_f64().expect("t");
        if let Some(l) = last_t {
            worst_gap = worst_gap.max(t - l);
        }
        last_t = Some(t);
        // NED: afx is north (the plane's y), afy east (x).
        let (afx, afy) = (sp["afx"].as_f64().expect("afx") as f32, sp["afy"].as_f64().expect("afy") as f32);
        let afz = sp["afz"].as_f64().expect("afz");
        assert!(afz.is_finite() && afz.abs() < 1e-3, "altitude held level in a plane world: {sp}");
        match logged.iter().position(|u| u[0] == afy && u[1] == afx) {
            Some(i) => seen[i] = true,
            None => assert!(afx == 0.0 && afy == 0.0, "a setpoint no command logged: {sp}"),
        }
    }
    assert!(worst_gap < 0.25, "the stream had a {worst_gap:.3} s gap");
    let unsent = seen.iter().filter(|s| !**s).count();
    assert!(unsent <= 1, "{unsent} of {} logged commands never went out as a setpoint", logged.len());
    // Every vehicle flew armed in OFFBOARD, as the plant logged it.
    let mut armed: Vec<u16> = plant_log(&out)
        .iter()
        .filter_map(|l| match &l.event {
            PlantEvent::VehicleMode { uav, mode, armed: true, .. } if mode == "OFFBOARD" => Some(uav.get()),
            _ => None,
        })
        .collect();
    armed.sort();
    assert_eq!(armed, vec![1, 2, 3], "each vehicle armed in OFFBOARD once");
}

#[test]
fn a_vehicle_that_breaks_the_rules_makes_its_uav_leave_for_the_right_reason() {
    let dir = test_dir("mavlink-violations");
    let sc = shortened(&dir, "switch3-2hz", 16.0, &[]);
    for (mode, reason) in [
        ("refuse-offboard", "refused OFFBOARD (MAV_CMD_DO_SET_MODE): COMMAND_ACK DENIED"),
        ("silent", "went silent"),
        ("leave-offboard", "left OFFBOARD by itself: now POSCTL"),
    ] {
        let (out, _, tap) = fly_through_tap(&dir, &sc, 3, mode, 3.0);
        let fault = agent_fault(&out, 3).unwrap_or_else(|| panic!("{mode}: no vehicle fault logged\n{tap}"));
        assert!(fault.contains(reason), "{mode}: {fault}");
        assert!(tap["violation_at"].is_number() || mode == "refuse-offboard", "{mode}: {tap}");
        let events = agent_events(&out, 3);
        if mode == "refuse-offboard" {
            // It never started: the other two fly the mission without it.
            assert!(!events.iter().any(|e| matches!(e, AgentEvent::Started { .. })), "{mode}");
        } else {
            assert!(events.iter().any(|e| matches!(e, AgentEvent::Leaving { .. })), "{mode}: it leaves");
            let landed = plant_log(&out).iter().any(|l| {
                matches!(l.event, PlantEvent::AgentLanded { uav } | PlantEvent::FailsafeLanded { uav, .. } if uav.get() == 3)
            });
            assert!(landed, "{mode}: its body is down");
        }
        // The survivors learn it is gone.
        for k in [1, 2] {
            assert!(learnt_lost(&out, k, 3), "{mode}: UAV {k} never learnt UAV 3 is gone");
        }
    }
}

#[test]
fn a_killed_agent_s_vehicle_holds_then_lands_and_a_dead_vehicle_s_uav_leaves() {
    let dir = test_dir("mavlink-failsafe");
    let sc = shortened(&dir, "switch3-2hz", 20.0, &[]);
    let text = std::fs::read_to_string(&sc).expect("mission")
        + "\n[[faults]]\nkind = \"kill\"\nuav = 3\nat = 4.0\n\n[[faults]]\nkind = \"vehicle_lost\"\nuav = 2\nat = 8.0\n";
    let sc = dir.join("switch3-failsafe.toml");
    std::fs::write(&sc, text).expect("write");
    let out = dir.join("run");
    let o = run_with_vehicles(&sc, &out, &[]);
    assert!(o.status.success(), "{}", run_report(&out, false));
    let plant = plant_log(&out);
    let failsafe = |action: &str| {
        plant.iter().find_map(|l| match &l.event {
            PlantEvent::VehicleFailsafe { uav, action: a, without_setpoint_s } if uav.get() == 3 && a == action => {
                Some((l.t, *without_setpoint_s))
            }
            _ => None,
        })
    };
    let rules = uav_contract::scenario::Vehicle::default();
    let (t_hold, silent) = failsafe("hold").unwrap_or_else(|| panic!("no hold failsafe\n{}", run_report(&out, false)));
    assert!(silent <= rules.com_of_loss_t + 0.1, "held after {silent} s without a setpoint");
    assert!(t_hold - 4.0 <= rules.com_of_loss_t + 0.5, "hold at {t_hold} s, killed at 4 s");
    let (t_land, _) = failsafe("land").expect("then it lands");
    assert!((t_land - t_hold - rules.com_fail_act_t).abs() < 0.5, "land at {t_land} s, hold at {t_hold} s");
    // UAV 2's vehicle died at 8 s: its agent finds it silent and leaves.
    assert!(plant.iter().any(|l| matches!(l.event, PlantEvent::VehicleLost { uav } if uav.get() == 2)));
    let fault = agent_fault(&out, 2).expect("UAV 2's vehicle fault");
    assert!(fault.contains("went silent"), "{fault}");
    assert!(learnt_lost(&out, 1, 2) && learnt_lost(&out, 1, 3), "UAV 1 learnt both are gone");
    // The summary and `status` show each vehicle's mode, armed state and link.
    let sum = summary_json(&out);
    let v = sum["vehicles"].as_array().expect("summary.json: vehicles");
    assert_eq!(v.len(), 3, "{sum}");
    assert_eq!((v[0]["mode"].as_str(), v[0]["armed"].as_bool()), (Some("OFFBOARD"), Some(true)), "{}", v[0]);
    assert_eq!(v[2]["mode"], "AUTO_LAND", "{}", v[2]);
    let actions: Vec<&str> =
        v[2]["failsafes"].as_array().expect("failsafes").iter().filter_map(|f| f[1].as_str()).collect();
    assert_eq!(actions, ["hold", "land"], "{}", v[2]);
    let status = orchestrator(&["status", out.to_str().expect("utf-8")], Duration::from_secs(30));
    let text = String::from_utf8_lossy(&status.stdout);
    assert!(text.contains("MAVLink vehicles:"), "{text}");
    assert!(text.contains("UAV 1: OFFBOARD armed; link: ok"), "{text}");
    assert!(text.contains("UAV 2:") && text.contains("link: vehicle dead at 8.00 s"), "{text}");
    assert!(text.contains("UAV 3: AUTO_LAND disarmed; failsafe: hold at"), "{text}");
}

#[test]
fn mavsdk_flies_the_plant_s_simulated_vehicle_as_it_would_a_px4() {
    let dir = test_dir("mavsdk");
    let (port, _) = free_ports(0);
    let log = dir.join("vehicle.jsonl");
    let mut sim = Command::new(bin_dir().join("vehicle-sim"))
        .arg(mission::scenario("switch3-2hz"))
        .args(["--uav", "1", "--peer", &format!("127.0.0.1:{port}"), "--seconds", "60", "--log"])
        .arg(&log)
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start vehicle-sim");
    let report = dir.join("mavsdk.json");
    let o = Command::new(python_env())
        .arg(mission::root().join("tests/python/mavsdk_client.py"))
        .args(["--port", &port.to_string(), "--out"])
        .arg(&report)
        .output()
        .expect("run the MAVSDK client");
    let _ = sim.kill();
    let _ = sim.wait();
    let r: Value = serde_json::from_str(&std::fs::read_to_string(&report).expect("report")).expect("json");
    let step = |name: &str| -> Value {
        r["steps"].as_array().expect("steps").iter().find(|s| s["step"] == name).cloned().unwrap_or(Value::Null)
    };
    assert!(o.status.success(), "{}\n{}", String::from_utf8_lossy(&o.stderr), r);
    assert_eq!(step("first_autopilot")["autopilot"], "PX4", "{r}");
    assert_eq!(step("telemetry")["flight_mode"], "HOLD");
    assert_eq!(step("telemetry")["armed"], false);
    // The vehicle's position as MAVSDK reads it: UAV 1's start, (east, north) -> NED.
    let p = &step("telemetry")["position"];
    let start = uav_contract::scenario::Scenario::load(&mission::scenario("switch3-2hz")).expect("mission").uav[0].p0;
    assert_eq!((p["north_m"].as_f64(), p["east_m"].as_f64()), (Some(start[1]), Some(start[0])), "{p}");
    assert_eq!(step("offboard_start_before_setpoint")["result"], "NO_SETPOINT_SET");
    assert_eq!(step("offboard_start_at_once")["result"], "COMMAND_DENIED", "the stream had not run 1 s");
    assert_eq!(step("offboard_start_after_stream")["result"], "SUCCESS");
    assert_eq!(step("arm")["result"], "SUCCESS");
    assert_eq!(step("velocity_result")["along_command"], true, "{r}");
    assert_eq!(step("acceleration_result")["along_command"], true, "{r}");
    let vlog = std::fs::read_to_string(&log).expect("vehicle log");
    assert!(vlog.contains("\"vehicle_refused\"") && vlog.contains("OFFBOARD needs setpoints streaming"), "{vlog}");
    assert!(vlog.contains("MAV_CMD_DO_SET_MODE from system 245"), "{vlog}");
}
