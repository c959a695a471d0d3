//! A mission flown in this process: the orchestrator library's simulation
//! (`uav_orchestrator::sim::simulate`: the plant's world, one brain per UAV, the lockstep's
//! rules) and its analysis, into a run directory with the same files and bytes as
//! `orchestrator simulate` and, as `tests/tests/determinism.rs` holds, as the processes.

use crate::mission::{scenario, test_dir};
use std::path::{Path, PathBuf};
use uav_contract::records::{Ending, RunMeta};
use uav_contract::scenario::{Expectation, Scenario};
use uav_orchestrator::analysis::{analyse, ExpectationResult, Judgement, Summary};

/// A finished in-process flight: its run directory, its mission and its typed summary (the
/// one written to `summary.json`).
pub struct Flight {
    /// The run directory.
    pub dir: PathBuf,
    /// The mission flown.
    pub mission: Scenario,
    /// What the analysis made of it.
    pub summary: Summary,
}

/// Flies `mission` in this process into `dir` and analyses it, as `orchestrator simulate
/// --no-plot` does (`run.json` included).
pub fn fly(mission: &Path, dir: &Path) -> Flight {
    let s = Scenario::load(mission).unwrap_or_else(|e| panic!("{e}"));
    std::fs::create_dir_all(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let mut meta = RunMeta::simulation(mission.canonicalize().expect("mission path"));
    meta.write(dir).expect("run.json");
    uav_orchestrator::sim::simulate(&s, dir).unwrap_or_else(|e| panic!("simulate {}: {e:#}", mission.display()));
    meta.ended = Some(Ending::Completed);
    meta.write(dir).expect("run.json");
    let summary = analyse(&s, dir).unwrap_or_else(|e| panic!("analyse {}: {e:#}", dir.display()));
    Flight { dir: dir.to_path_buf(), mission: s, summary }
}

/// A shipped mission (`scenarios/NAME.toml`) flown in this process, in a fresh test directory.
pub fn fly_shipped(name: &str) -> Flight {
    fly(&scenario(name), &test_dir(name).join("sim"))
}

impl Flight {
    /// Asserts that every expectation of the mission file passed (what `--strict` exits 0
    /// for), naming each that did not.
    pub fn assert_expectations_pass(&self) {
        let failed: Vec<&ExpectationResult> =
            self.summary.expectations.iter().filter(|v| v.status != Judgement::Pass).collect();
        assert!(
            failed.is_empty() && self.summary.pass && self.summary.result == "PASS",
            "{}: expectations not met: {failed:#?}",
            self.summary.scenario
        );
        assert_eq!(self.summary.expectations.len(), self.mission.expect.len(), "one verdict per expectation");
    }

    /// The verdict of the mission's first expectation that `pick` takes.
    pub fn verdict(&self, pick: impl Fn(&Expectation) -> bool) -> &ExpectationResult {
        self.mission
            .expect
            .iter()
            .zip(&self.summary.expectations)
            .find_map(|(e, v)| pick(e).then_some(v))
            .unwrap_or_else(|| panic!("{}: no such expectation", self.summary.scenario))
    }
}
