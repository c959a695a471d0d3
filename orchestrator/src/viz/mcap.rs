//! `run.mcap`: a run recorded for Foxglove, with Foxglove's own SDK and well-known schemas.
//!
//! The recording is written from the run directory after the run (the topics are those of
//! [`scene`](super::scene)), in simulated-time order: at each sample time first the log lines
//! and errors up to it, then the frame. Scheduled faults appear on `/events` even when no
//! plant log recorded them (in-process simulations). It goes to `run.mcap.partial` on its own
//! [`Context`] and is renamed into place when complete, so a reader never sees half a file and
//! a failed write leaves the previous recording alone. Chunks are LZ4-compressed.

use crate::viz::data::{Event, Record, RunData, Source};
use crate::viz::scene::Topics;
use anyhow::{Context as _, Result};
use foxglove::{Context, McapCompression, McapWriteOptions};
use std::path::{Path, PathBuf};
use uav_contract::records::PlantEvent;

/// The file name of the recording in a run directory.
pub const FILE: &str = "run.mcap";

/// Writes `dir/run.mcap` from the run directory `dir`; returns its path.
pub fn write_mcap(dir: &Path) -> Result<PathBuf> {
    let run = RunData::load(dir)?;
    write_data(&run, &dir.join(FILE))
}

/// The run's log lines, plus a `fault` line for each scheduled fault when the plant logged
/// none (`simulate` writes no `plant.jsonl`), so `/events` shows the faults in every run.
fn with_scheduled_faults(run: &RunData) -> Vec<Event> {
    let mut events = run.events.clone();
    if !events.iter().any(|e| matches!(e.plant(), Some(PlantEvent::Fault { .. }))) {
        for fault in run.scenario.all_faults() {
            let (t, tick) = (fault.at(), (fault.at() / run.scenario.dt).round() as u64);
            let record = Record::Plant(PlantEvent::Fault { fault });
            events.push(Event { t, tick, source: Source::Schedule, record });
        }
        events.sort_by(|a, b| a.t.total_cmp(&b.t));
    }
    events
}

/// Writes the recording of `run` to `path`.
pub fn write_data(run: &RunData, path: &Path) -> Result<PathBuf> {
    let partial = path.with_extension("mcap.partial");
    let _ = std::fs::remove_file(&partial);
    let ctx = Context::new();
    let options = McapWriteOptions::new().compression(Some(McapCompression::Lz4));
    let writer = ctx
        .mcap_writer_with_options(options)
        .create_new_buffered_file(&partial)
        .with_context(|| format!("cannot create {}", partial.display()))?;
    let topics = Topics::new(&ctx, &run.scenario);
    let events = with_scheduled_faults(run);
    let (mut ev, mut er) = (0, 0);
    let mut i = 0;
    while i < run.rows.len() {
        let t = run.rows[i].t;
        let j = i + run.rows[i..].iter().take_while(|r| r.t == t).count();
        while ev < events.len() && events[ev].t <= t {
            topics.event(&events[ev]);
            ev += 1;
        }
        while er < run.errors.len() && run.errors[er].0 <= t {
            let (te, u, e) = run.errors[er];
            topics.error(te, u, e);
            er += 1;
        }
        topics.frame(t, &run.rows[i..j]);
        i = j;
    }
    for e in &events[ev..] {
        topics.event(e);
    }
    for &(t, u, e) in &run.errors[er..] {
        topics.error(t, u, e);
    }
    drop(topics);
    // `ctx` lives until here: the writer holds only a weak reference to it.
    writer.close().with_context(|| format!("cannot finish {}", partial.display()))?;
    std::fs::rename(&partial, path).with_context(|| format!("cannot rename {} into place", partial.display()))?;
    Ok(path.to_path_buf())
}
