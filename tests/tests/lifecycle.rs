//! Process life cycle of a run, with real processes: isolation, clean-up, orphans, Ctrl-C,
//! kills and restarts by hand, an agent killed at start-up, a crippled UAV's process leaving,
//! `status` on a flying mission, and bad input of `run` and `assign`.

use std::path::Path;
use std::time::Duration;
use uav_contract::ids::UavId;
use uav_contract::records::{AgentEvent, Ending, Pids, PlantEvent, RunMeta};
use uav_tests::*;

const WATCHDOG: Duration = Duration::from_secs(600);

fn short(dir: &Path, seconds: f64) -> std::path::PathBuf {
    shortened(dir, "loss3", seconds, &[("at = 60.0", "at = 1.0")])
}

#[test]
fn after_a_run_no_process_and_no_iceoryx2_file_of_it_is_left() {
    let dir = test_dir("cleanup");
    let out = dir.join("run");
    run_mission(&short(&dir, 10.0), &out, &[], WATCHDOG);
    for pid in pids(&out) {
        assert!(!alive(pid), "process {pid} of the run is still alive");
    }
    let files = prefix_files(&prefix(&out));
    assert!(files.is_empty(), "files of the run's prefix are left: {files:?}");
    // What the run directory of a process run holds, read back as its records.
    let meta = RunMeta::read(&out).expect("run.json");
    assert_eq!((meta.mode.as_str(), meta.ended), ("run", Some(Ending::Completed)));
    let p = Pids::read(&out).expect("pids.json");
    assert_eq!(p.agents.keys().map(|u| u.get()).collect::<Vec<_>>(), vec![1, 2, 3], "one agent per UAV: {p:?}");
    assert!(!p.agents.values().any(|a| *a == p.plant), "{p:?}");
    let (ticks, _, stopped) = plant_finished(&out);
    assert_eq!((ticks, stopped), (10_000, false), "the plant's 10 s at 1 ms, to the end");
    let rows = trajectory(&out);
    assert_eq!((rows[0].t, rows[0].uav), (0.0, 0), "the trajectory starts with the target's row");
    assert!(!error_rows(&out).is_empty());
    let summary = summary_json(&out);
    assert_eq!((summary["ended"].as_str(), summary["simulated_s"].as_f64()), (Some("completed"), Some(10.0)));
}

#[test]
fn a_watchdog_report_shows_each_process_of_a_flying_run() {
    let dir = test_dir("report");
    let out = dir.join("run");
    let child = start_paced(&short(&dir, 30.0), &out, "1");
    // Without stacks (gdb takes seconds a process): the logs' tails, states and wait channels.
    let report = run_report(&out, false);
    for want in [
        "== plant.jsonl (last 25 lines):",
        "\"event\":\"agent_ready\"",
        "== agent-2.stderr.log (last 15 lines):",
        "== orchestrator (pid ",
        "== plant (pid ",
        "== agent 3 (pid ",
        ": wchan ",
    ] {
        assert!(report.contains(want), "{want:?} missing from\n{report}");
    }
    assert!(!report.contains("no pids") && !report.contains(": gone"), "{report}");
    // SAFETY: plain kill(2) of our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let o = wait_run(child, &out, Duration::from_secs(60));
    assert_eq!(o.status.code(), Some(130), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn two_runs_in_parallel_do_not_interfere() {
    let dir = test_dir("parallel");
    let sc = short(&dir, 20.0);
    let a = dir.join("a");
    let b = dir.join("b");
    // A generous tick deadline, so only a real interference could make the runs differ.
    let slow = ["--tick-deadline-ms", "20000"];
    let (sa, sb) = std::thread::scope(|s| {
        let ha = s.spawn(|| run_mission(&sc, &a, &slow, WATCHDOG));
        let hb = s.spawn(|| run_mission(&sc, &b, &slow, WATCHDOG));
        (ha.join().expect("run a"), hb.join().expect("run b"))
    });
    assert_ne!(prefix(&a), prefix(&b));
    // Same mission, isolated runs: the same bytes.
    let ta = std::fs::read(a.join("trajectory.csv")).expect("a");
    let tb = std::fs::read(b.join("trajectory.csv")).expect("b");
    assert!(ta == tb, "parallel runs of one mission differ\n{sa}\n{sb}");
}

#[test]
fn killing_the_orchestrator_leaves_no_orphan_process() {
    let dir = test_dir("orphans");
    let out = dir.join("run");
    let mut child = start_paced(&scenario("fire6"), &out, "1");
    let pids = pids(&out);
    eventually("all processes up", Duration::from_secs(60), || pids.iter().all(|p| alive(*p)));
    child.kill().expect("SIGKILL orchestrator");
    let _ = child.wait();
    eventually("children gone", Duration::from_secs(30), || pids.iter().all(|p| !alive(*p)));
    // The next run removes what the killed one could not.
    let pre = prefix(&out);
    let next = dir.join("next");
    run_mission(&short(&dir, 2.0), &next, &[], WATCHDOG);
    let files = prefix_files(&pre);
    assert!(files.is_empty(), "the killed run's files survived the next run: {files:?}");
}

#[test]
fn ctrl_c_stops_every_child_and_cleans_up() {
    let dir = test_dir("ctrlc");
    let out = dir.join("run");
    let child = start_paced(&scenario("fire6"), &out, "1");
    let pids = pids(&out);
    // Interrupt mid-flight: once the plant has flushed some trajectory rows.
    eventually_in("the mission flies", &out, Duration::from_secs(60), || {
        std::fs::metadata(out.join("trajectory.csv")).map(|m| m.len() > 4096).unwrap_or(false)
    });
    // SAFETY: plain kill(2) of our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let o = wait_run(child, &out, Duration::from_secs(60));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(130),
        "an interrupted run exits 130\n{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // The run says how it ended, and what ran is kept and summarised.
    let meta = RunMeta::read(&out).expect("run.json");
    assert_eq!(meta.ended, Some(Ending::Interrupted { signal: "SIGINT".into() }));
    let summary = summary_json(&out);
    assert_eq!(summary["ended"], "interrupted (SIGINT)", "{summary}");
    assert_eq!(summary["result"], "INCOMPLETE", "nothing it reached failed: {summary}");
    let flown = summary["simulated_s"].as_f64().expect("simulated_s");
    assert!(flown > 0.0 && flown < 100.0, "{flown} s simulated");
    assert!(error_rows(&out).iter().any(|r| r.t > 0.0), "errors.csv holds what was flown");
    let (_, _, stopped) = plant_finished(&out);
    assert!(stopped, "the plant ended cleanly, on the stop");
    let stderr = std::fs::read_to_string(out.join("plant.stderr.log")).unwrap_or_default();
    assert!(!stderr.contains("panicked") && !stderr.contains("error"), "plant stderr: {stderr}");
    for pid in pids {
        assert!(!alive(pid), "process {pid} survived Ctrl-C");
    }
    assert!(prefix_files(&prefix(&out)).is_empty());
}

#[test]
fn a_bad_scenario_is_refused_with_file_field_and_problem() {
    let dir = test_dir("bad");
    let sc = variant(&dir, "fire6", &[("dt = 0.001", "dt = -0.001")]);
    let o = orchestrator(
        &["run", sc.to_str().expect("utf-8"), "--out", dir.join("run").to_str().expect("utf-8")],
        Duration::from_secs(30),
    );
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("fire6-variant.toml") && err.contains("`dt`") && err.contains("positive"), "{err}");
    assert!(!dir.join("run").exists(), "nothing is created for a refused scenario");
}

#[test]
fn a_non_empty_run_directory_is_never_overwritten() {
    let dir = test_dir("nonempty");
    let out = dir.join("run");
    std::fs::create_dir_all(&out).expect("mkdir");
    std::fs::write(out.join("keep.txt"), "precious").expect("write");
    let o = orchestrator(
        &["run", scenario("loss3").to_str().expect("utf-8"), "--out", out.to_str().expect("utf-8")],
        Duration::from_secs(30),
    );
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("not empty"));
    assert_eq!(std::fs::read_to_string(out.join("keep.txt")).expect("kept"), "precious");
}

#[test]
fn assign_prints_the_optimal_assignment_as_json_and_names_a_bad_line() {
    let dir = test_dir("assign");
    let csv = dir.join("costs.csv");
    std::fs::write(&csv, "4, 1, 3\n2, 0, 5\n\n3, 2, inf\n").expect("write");
    let o = orchestrator(&["assign", csv.to_str().expect("utf-8")], Duration::from_secs(30));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    // Row 3 may not take column 3; of the four remaining permutations the best is
    // 3 + 0 + 3 = 6 (rows 1, 2, 3 -> columns 3, 2, 1, numbered from 1 as in the file).
    assert_eq!(v["cost"].as_f64(), Some(6.0), "{v}");
    let pairs: Vec<(u64, u64, f64)> = v["pairs"]
        .as_array()
        .expect("pairs")
        .iter()
        .map(|p| (p["row"].as_u64().expect("row"), p["col"].as_u64().expect("col"), p["cost"].as_f64().expect("cost")))
        .collect();
    assert_eq!(pairs, vec![(1, 3, 3.0), (2, 2, 0.0), (3, 1, 3.0)]);
    assert!(v["solve_ms"].as_f64().is_some_and(|t| t >= 0.0));
    // A rectangular matrix is refused, naming its shape, unless --partial asks for a partial one.
    std::fs::write(&csv, "1, 2\n4, 5\n3, 3\n").expect("write");
    let rect = orchestrator(&["assign", csv.to_str().expect("utf-8")], Duration::from_secs(30));
    assert_eq!(rect.status.code(), Some(2));
    let err = String::from_utf8_lossy(&rect.stderr);
    assert!(err.contains("3 rows x 2 columns") && err.contains("--partial"), "{err}");
    let part = orchestrator(&["assign", "--partial", csv.to_str().expect("utf-8")], Duration::from_secs(30));
    assert!(part.status.success(), "{}", String::from_utf8_lossy(&part.stderr));
    let v: serde_json::Value = serde_json::from_slice(&part.stdout).expect("JSON");
    // Best two of three rows: row 1 -> col 1 (1) and row 3 -> col 2 (3); row 2 is left over.
    assert_eq!(v["cost"].as_f64(), Some(4.0), "{v}");
    assert_eq!(v["rows_unassigned"], serde_json::json!([2]), "{v}");
    std::fs::write(&csv, "1, 2\n3, x\n").expect("write");
    let bad = orchestrator(&["assign", csv.to_str().expect("utf-8")], Duration::from_secs(30));
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("costs.csv") && err.contains("line 2") && err.contains("\"x\""), "{err}");
}

#[test]
fn an_agent_killed_before_the_start_does_not_hold_the_mission_up() {
    let dir = test_dir("earlykill");
    let sc = short(&dir, 10.0);
    let out = dir.join("run");
    let child = std::process::Command::new(bin_dir().join("orchestrator"))
        .args(["run", sc.to_str().expect("utf-8"), "--out", out.to_str().expect("utf-8")])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start");
    eventually_in("pids.json", &out, Duration::from_secs(60), || out.join("pids.json").exists());
    let pids = Pids::read(&out).expect("pids.json");
    let pid = pids.agents[&UavId::lit(2)] as i32;
    // SAFETY: plain kill(2) of a process of this test's run.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    let o = wait_run(child, &out, Duration::from_secs(120));
    assert!(o.status.success(), "{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let plant = plant_log(&out);
    let down = plant.iter().any(|l| matches!(l.event, PlantEvent::AgentDown { uav, .. } if uav.get() == 2));
    assert!(down, "the plant never took UAV 2 out");
    let (ticks, _, stopped) = plant_finished(&out);
    assert_eq!((ticks, stopped), (10_000, false), "the mission ran to its end");
}

#[test]
fn status_reads_a_flying_mission_and_piped_output_has_no_control_characters() {
    let dir = test_dir("status");
    let sc = shortened(&dir, "fire6", 70.0, &[]);
    let out = dir.join("run");
    // Paced at 5 times wall time: the 20 s after the fault at 50 s last 4 s.
    let child = start_paced(&sc, &out, "5");
    // Once the fault at 50 s has been handled and the trajectory shows the five survivors.
    let status = || {
        let st = orchestrator(&["status", out.to_str().expect("utf-8")], Duration::from_secs(30));
        assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
        String::from_utf8_lossy(&st.stdout).into_owned()
    };
    let mut text = String::new();
    eventually_in("status shows the survivors", &out, Duration::from_secs(120), || {
        text = status();
        text.contains("live UAVs: 5 [1, 2, 3, 4, 5]") && text.contains("assignment agreed")
    });
    assert!(text.contains("(running, orchestrator pid"), "{text}");
    assert!(text.contains("live UAVs: 5 [1, 2, 3, 4, 5]"), "{text}");
    assert!(text.contains("membership: epoch 1, 5 members [1, 2, 3, 4, 5]"), "{text}");
    assert!(text.contains("lost UAV 6") && text.contains("distance to slot at"), "{text}");
    let o = wait_run(child, &out, WATCHDOG);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // What a user reads (the subject here is the printed text): the fault's time, detection,
    // agreement and re-forming as times after it, the tick rate (faults.rs checks the
    // expectations' lines, and the figures themselves as summary fields).
    let summary = String::from_utf8_lossy(&o.stdout);
    for want in [
        "5 UAVs after losing [6] at 50.000 s: detected +0.",
        "re-formed (every member within 0.5 m) +",
        "k plant ticks/s",
    ] {
        assert!(summary.contains(want), "{want:?} missing from\n{summary}");
    }
    // Piped (as here), the progress bar stays off: no escape sequences, no carriage returns.
    for (name, bytes) in [("stdout", &o.stdout), ("stderr", &o.stderr)] {
        assert!(!bytes.iter().any(|b| *b == 0x1b || *b == b'\r'), "control characters on {name}");
    }
    let done = orchestrator(&["status", out.to_str().expect("utf-8")], Duration::from_secs(30));
    let text = String::from_utf8_lossy(&done.stdout);
    assert!(text.contains("(ended: completed)") && text.contains("simulated time: 70.00 s of 70.00 s"), "{text}");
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
    assert_errors_below(&out, 40.0, 45.0, 0.5, &survivors);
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
        decisions(&out, 1).iter().any(|d| d.members.len() == 5)
    });
    let s = orchestrator(&["spawn", "--run", run, "--uav", "2"], Duration::from_secs(30));
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    let again = orchestrator(&["spawn", "--run", run, "--uav", "2"], Duration::from_secs(30));
    assert!(!again.status.success(), "a second spawn of a running UAV must be refused");
    let o = wait_run(child, &out, WATCHDOG);
    assert!(o.status.success(), "{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let a = agreed_assignment(&out, &[1, 2, 3, 4, 5, 6]);
    assert_eq!(a.members.len(), 6);
    assert_eq!(starts(&out, 2), 2, "UAV 2 started twice");
}

#[test]
fn a_crippled_uav_s_process_leaves_and_the_plant_lands_its_body_as_in_one_process() {
    // fire6-crippled (UAV 3 loses 90 % of its actuator effectiveness) cut to 12 s, with the
    // loss at 3 s instead of 30 s.
    let dir = test_dir("crippled-process");
    let sc = shortened(&dir, "fire6-crippled", 12.0, &[("at = 30.0", "at = 3.0")]);
    let out = dir.join("run");
    run_mission(&sc, &out, &["--tick-deadline-ms", "20000", "--no-plot"], WATCHDOG);
    let left = agent_log(&out, 3).into_iter().find(|l| matches!(l.event, AgentEvent::Leaving { .. }));
    let left = left.expect("UAV 3 did not leave");
    let plant = plant_log(&out);
    let landed = plant.iter().find(|l| matches!(l.event, PlantEvent::AgentLanded { uav } if uav.get() == 3));
    let landed = landed.expect("the plant did not land UAV 3");
    assert!(landed.t >= left.t && landed.t < left.t + 0.1, "left at {} s, landed at {} s", left.t, landed.t);
    // It left on its own: the plant took no UAV down, and its process ended without an error.
    assert!(!plant.iter().any(|l| matches!(l.event, PlantEvent::AgentDown { .. })), "a UAV was taken down");
    assert_eq!(RunMeta::read(&out).expect("run.json").ended, Some(Ending::Completed));
    let stderr = std::fs::read_to_string(out.join("agent-3.stderr.log")).unwrap_or_default();
    assert!(!stderr.contains("panicked") && !stderr.contains("error"), "agent 3's stderr: {stderr}");
    agreed_assignment(&out, &[1, 2, 4, 5, 6]);
    // The same flight as in one process, but for the stopped line UAV 3's process logs on its
    // end sample (`simulate` does not log it yet: see the oracle).
    let sim = dir.join("sim");
    simulate(&sc, &sim, WATCHDOG);
    assert_same_bytes(&out, &sim, &["trajectory.csv", "errors.csv"]);
    assert_same_agent_logs(&out, &sim, [1, 2, 4, 5, 6]);
    assert_leaver_log_is_the_simulation_s_and_a_stopped_line(&out, &sim, 3);
}
