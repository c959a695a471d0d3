//! `orchestrator sweep`: a small grid over a short fire6, every row from a real in-process run;
//! a grid point that makes a bad mission is refused before anything flies.

use std::time::Duration;
use uav_tests::*;

const WATCHDOG: Duration = Duration::from_secs(600);

#[test]
fn a_grid_of_victims_and_periods_gives_one_row_per_run() {
    let dir = test_dir("sweep");
    let sc = shortened(&dir, "fire6", 8.0, &[("at = 50.0", "at = 4.0")]);
    let out = dir.join("grid");
    let o = orchestrator(
        &[
            "sweep",
            sc.to_str().expect("utf-8"),
            "--set",
            "faults[0].uav=5,6",
            "--set",
            "control_period=0.001,0.002",
            "--out",
            out.to_str().expect("utf-8"),
        ],
        WATCHDOG,
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("4 runs"), "{stdout}");
    let csv = std::fs::read_to_string(out.join("sweep.csv")).expect("sweep.csv");
    let rows: Vec<Vec<&str>> = csv.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 5, "{csv}");
    assert_eq!(&rows[0][..4], &["run", "faults[0].uav", "control_period", "result"]);
    assert_eq!((rows[1][1], rows[1][2]), ("5", "0.001"));
    assert_eq!((rows[4][1], rows[4][2]), ("6", "0.002"));
    for (i, r) in rows[1..].iter().enumerate() {
        // Each row is its run: the victim it names is the one its survivors lost.
        let victim: u16 = r[1].parse().expect("victim");
        let run = out.join(format!("run-{i:04}"));
        let lost = events(&run, if victim == 1 { 2 } else { 1 }, "neighbour_lost");
        assert!(lost.iter().any(|e| e["lost"] == victim), "run {i}: {lost:?}");
        assert_eq!(r[5], "1", "run {i}: one membership change");
        assert_eq!((r[6], r[7]), ("true", "true"), "run {i}: agreed and optimal");
    }
}

#[test]
fn a_grid_point_that_breaks_the_mission_is_refused_before_anything_flies() {
    let dir = test_dir("sweep-bad");
    let sc = scenario("fire6");
    let out = dir.join("grid");
    let o = orchestrator(
        &["sweep", sc.to_str().expect("utf-8"), "--set", "faults[0].uav=6,9", "--out", out.to_str().expect("utf-8")],
        WATCHDOG,
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("grid point 1 (faults[0].uav=9)") && err.contains("UAV 9 does not exist"), "{err}");
    assert!(!out.join("run-0000").exists(), "nothing flew");
    let o = orchestrator(
        &["sweep", sc.to_str().expect("utf-8"), "--set", "gains.rho", "--out", out.to_str().expect("utf-8")],
        WATCHDOG,
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("KEY=VALUES"), "{err}");
}

#[test]
fn runs_that_pass_keep_only_their_mission_when_asked() {
    let dir = test_dir("sweep-keep");
    let sc = shortened(&dir, "fire6", 2.0, &[("at = 50.0", "at = 1.0")]);
    let out = dir.join("grid");
    let o = orchestrator(
        &[
            "sweep",
            sc.to_str().expect("utf-8"),
            "--set",
            "faults[0].uav=5,6",
            "--keep",
            "failed",
            "--out",
            out.to_str().expect("utf-8"),
        ],
        WATCHDOG,
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("2 runs, 2 passed"), "{stdout}");
    let csv = std::fs::read_to_string(out.join("sweep.csv")).expect("sweep.csv");
    assert_eq!(csv.lines().filter(|l| l.contains(",PASS,")).count(), 2, "{csv}");
    for i in 0..2 {
        let run = out.join(format!("run-{i:04}"));
        let left: Vec<String> = std::fs::read_dir(&run)
            .expect("run dir")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(left, vec!["mission.toml".to_string()], "run {i} kept {left:?}");
    }
    let o = orchestrator(&["sweep", sc.to_str().expect("utf-8"), "--set", "x=1", "--keep", "some"], WATCHDOG);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("invalid value 'some' for '--keep"), "{err}");
}
