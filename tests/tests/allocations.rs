//! The processes' hot path allocates nothing of its own. Over the steady ticks of a flight, each
//! agent process and the plant allocate no more per tick than the bare iceoryx2 chain of the
//! same shape (`chain`), whose processes make the same iceoryx2 calls and nothing else: what is
//! left is iceoryx2's own (an `Arc` per loaned sample, two per wait of a process that waits in a
//! wait set: a blocking plant; agents wait on their listener's socket). Counted by the
//! binaries' counting allocator with `UAV_ALLOC_REPORT` set (`uav_contract::alloc_count`).

use std::collections::BTreeMap;
use std::process::{Command, Stdio};
use std::time::Duration;
use uav_tests::*;

/// One process's `alloc_report` line (`uav_contract::alloc_count::Report::line`).
#[derive(serde::Deserialize)]
struct AllocReport {
    /// The process.
    alloc_report: String,
    /// Steady ticks counted.
    ticks: u64,
    /// Allocations over them.
    allocations: u64,
}

/// Per-tick allocations by process name, from the `alloc_report` lines of `text`.
fn reports(text: &str) -> BTreeMap<String, (f64, u64)> {
    text.lines()
        .filter(|l| l.contains("alloc_report"))
        .map(|l| {
            let r: AllocReport = serde_json::from_str(l).unwrap_or_else(|e| panic!("report line {l:?}: {e}"));
            (r.alloc_report, (r.allocations as f64 / r.ticks.max(1) as f64, r.ticks))
        })
        .collect()
}

#[test]
fn agents_and_plant_allocate_per_tick_no_more_than_the_bare_chain() {
    let dir = test_dir("allocations");
    let sc = shortened(&dir, "fire6-nofault", 4.0, &[]);
    let out = dir.join("run");
    let child = Command::new(bin_dir().join("orchestrator"))
        .args(["run", sc.to_str().expect("utf-8"), "--out", out.to_str().expect("utf-8"), "--no-plot"])
        .env(uav_contract::alloc_count::REPORT_ENV, "1")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start orchestrator");
    let o = wait_run(child, &out, Duration::from_secs(300));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut run = BTreeMap::new();
    for e in std::fs::read_dir(&out).expect("run directory").flatten() {
        if e.file_name().to_string_lossy().ends_with(".stderr.log") {
            run.extend(reports(&std::fs::read_to_string(e.path()).expect("stderr log")));
        }
    }
    let chain = Command::new(bin_dir().join("chain"))
        .arg(&sc)
        .env(uav_contract::alloc_count::REPORT_ENV, "1")
        .output()
        .expect("run chain");
    assert!(chain.status.success(), "{}", String::from_utf8_lossy(&chain.stderr));
    let chain = reports(&String::from_utf8_lossy(&chain.stderr));

    // Every process reported, over the 3,000 ticks after the warm-up.
    let agents: Vec<_> = run.iter().filter(|(k, _)| k.starts_with("agent")).collect();
    assert_eq!(agents.len(), 6, "{run:?}");
    assert!(run.iter().all(|(_, &(_, ticks))| ticks >= 2990), "{run:?}");
    let chain_agent =
        chain.iter().filter(|(k, _)| k.starts_with("chain agent")).map(|(_, &(a, _))| a).fold(f64::NAN, f64::max);
    let chain_plant = chain.get("chain plant").expect("the chain's plant reported").0;
    assert!(chain_agent > 0.0, "{chain:?}");
    // One allocation more per tick in any process would show as 1.0 here; a rare extra wait
    // (a safety timeout) costs iceoryx2 two.
    const SLACK: f64 = 0.1;
    for (who, &(per_tick, _)) in &agents {
        assert!(
            per_tick <= chain_agent + SLACK,
            "{who}: {per_tick:.3} allocations a tick, the chain's agents {chain_agent:.3}"
        );
    }
    let plant = run.get("plant").expect("the plant reported").0;
    assert!(plant <= chain_plant + SLACK, "plant: {plant:.3} allocations a tick, the chain's plant {chain_plant:.3}");
}
