//! `orchestrator sweep`: a small grid over a short fire6, every row from a real in-process run;
//! a grid point that makes a bad mission is refused before anything flies.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;
use uav_tests::*;

const WATCHDOG: Duration = Duration::from_secs(600);

/// `sweep.csv`: its header, and each row as column name -> value.
fn sweep_csv(out: &Path) -> (Vec<String>, Vec<BTreeMap<String, String>>) {
    let csv = std::fs::read_to_string(out.join("sweep.csv")).expect("sweep.csv");
    let mut lines = csv.lines();
    let header: Vec<String> = lines.next().expect("header").split(',').map(str::to_string).collect();
    let rows = lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            assert_eq!(cells.len(), header.len(), "a row of {} cells under {header:?}: {l}", cells.len());
            header.iter().cloned().zip(cells.into_iter().map(str::to_string)).collect()
        })
        .collect();
    (header, rows)
}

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
    let (header, rows) = sweep_csv(&out);
    assert_eq!(rows.len(), 4, "one row per run: {rows:?}");
    assert_eq!(&header[..4], &["run", "faults[0].uav", "control_period", "result"]);
    let grid: Vec<(&str, &str)> =
        rows.iter().map(|r| (r["faults[0].uav"].as_str(), r["control_period"].as_str())).collect();
    assert_eq!(grid, [("5", "0.001"), ("5", "0.002"), ("6", "0.001"), ("6", "0.002")], "the grid, last axis fastest");
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r["run"], i.to_string());
        // Each row is its run: the victim it names is the one its survivors lost.
        let victim: u16 = r["faults[0].uav"].parse().expect("victim");
        let run = out.join(format!("run-{i:04}"));
        assert!(learnt_lost(&run, if victim == 1 { 2 } else { 1 }, victim), "run {i}: UAV {victim} not lost");
        assert_eq!(r["changes"], "1", "run {i}: one membership change");
        assert_eq!((r["agreed"].as_str(), r["optimal"].as_str()), ("true", "true"), "run {i}: agreed and optimal");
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
    let (_, rows) = sweep_csv(&out);
    let results: Vec<&str> = rows.iter().map(|r| r["result"].as_str()).collect();
    assert_eq!(results, ["PASS", "PASS"], "two runs, both passed");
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
