//! Figures of a run directory, as SVG and PNG files beside the data.
//!
//! Each figure is a value built from [`RunData`] (what to draw, already reduced) and drawn by
//! one generic `draw` into both backends ([`style::save`]), so the SVG and the PNG always show
//! the same thing. Figures: `trajectories` (fig. 6), `errors` (fig. 7, log scale, faults,
//! radio switches and avoidance marked), `gains` (c_i), `assignment` (slots before and after
//! each membership change), `radio` (the graph at each switch); and `compare-max-error` for two
//! runs.

mod crisp;
mod graphs;
pub mod style;
mod timeseries;
mod traj;

use crate::viz::data::RunData;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

pub use traj::marked_times;

/// The figure stems [`plot_run`] writes, each as `.svg` and `.png`.
pub const RUN_FIGURES: [&str; 5] = ["trajectories", "errors", "gains", "assignment", "radio"];

/// Draws every figure of the run in `dir` into `dir`; returns the files written.
pub fn plot_run(dir: &Path) -> Result<Vec<PathBuf>> {
    let run = RunData::load(dir)?;
    plot_data(&run, dir)
}

/// Draws every figure of `run` into `out`.
pub fn plot_data(run: &RunData, out: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut files = Vec::new();
    files.extend(style::save(&traj::Trajectories::new(run), out, RUN_FIGURES[0])?);
    files.extend(style::save(&timeseries::Errors::new(run), out, RUN_FIGURES[1])?);
    files.extend(style::save(&timeseries::Gains::new(run), out, RUN_FIGURES[2])?);
    files.extend(style::save(&graphs::Assignments::new(run), out, RUN_FIGURES[3])?);
    files.extend(style::save(&graphs::RadioGraphs::new(run), out, RUN_FIGURES[4])?);
    Ok(files)
}

/// Overlays the worst tracking error over time of runs `a` and `b` into
/// `out/compare-max-error.{svg,png}`; returns the files written.
pub fn plot_compare(a: &Path, b: &Path, out: &Path) -> Result<Vec<PathBuf>> {
    let (ra, rb) = (RunData::load(a)?, RunData::load(b)?);
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    style::save(&timeseries::Compare::new(&ra, &rb), out, "compare-max-error")
}

/// The worst UAV's error at each sample time of `run`.
pub fn max_error(run: &RunData) -> Vec<(f64, f64)> {
    timeseries::max_error(run)
}
