//! Seeing a run: figures, a Foxglove recording and a live Foxglove feed.
//!
//! Everything here reads the run directory only (the files the plant, the agents and the
//! analysis write), never the processes, so it works the same on a finished multi-process run,
//! an in-process simulation and a run still flying. [`data`] parses the files once; [`plot`]
//! draws figures with `plotters` (pure Rust, font compiled in); [`scene`] turns the same data
//! into Foxglove's well-known messages, which [`mcap`] records into `run.mcap` and [`live`]
//! serves over the Foxglove WebSocket protocol while the files grow.

pub mod data;
pub mod live;
pub mod mcap;
pub mod plot;
pub mod scene;

pub use live::serve_live;
pub use mcap::write_mcap;
pub use plot::{plot_compare, plot_run};

use anyhow::Result;
use std::path::{Path, PathBuf};

/// Every figure of the run in `dir` and its `run.mcap`, written into `out`; returns the files
/// written.
pub fn plot_into(dir: &Path, out: &Path) -> Result<Vec<PathBuf>> {
    let run = data::RunData::load(dir)?;
    let mut files = plot::plot_data(&run, out)?;
    files.push(mcap::write_data(&run, &out.join(mcap::FILE))?);
    Ok(files)
}

/// What to do with a finished (and analysed) run directory: every figure and `run.mcap`, in
/// the directory.
pub fn after_run(dir: &Path) -> Result<()> {
    plot_into(dir, dir)?;
    Ok(())
}
