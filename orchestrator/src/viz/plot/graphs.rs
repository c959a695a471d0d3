//! Figures drawn on the formation circle: the slot assignment before and after each membership
//! change, and the radio graph at each switch.
//!
//! Both are small multiples, one panel per state (at most [`MAX_PANELS`]), on a unit circle:
//! slot s of n sits at phase 2(s-1)pi/n measured clockwise from the top, as the formation
//! reference places it at t = 0; in the radio figure UAV k of N sits where slot k of N would.

use super::style::{text, uav_colour, Figure, GONE, LINK, TARGET};
use crate::viz::data::{radio_at, RunData};
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::collections::BTreeMap;

/// Most panels drawn in one figure.
pub const MAX_PANELS: usize = 6;
const PANEL: (u32, u32) = (400, 430);
const MIN_WIDTH: u32 = 700;

fn on_circle(k: usize, n: usize, r: f64) -> (f64, f64) {
    let a = std::f64::consts::TAU * (k as f64 - 1.0) / n.max(1) as f64;
    (r * a.sin(), r * a.cos())
}

fn grid(panels: usize) -> (usize, usize) {
    let cols = panels.clamp(1, 3);
    (panels.div_ceil(cols).max(1), cols)
}

fn centred(size: u32) -> TextStyle<'static> {
    text(size).pos(Pos::new(HPos::Center, VPos::Center))
}

type Panel<'a, DB> =
    ChartContext<'a, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>>;

fn panel<'a, DB: DrawingBackend>(area: &'a DrawingArea<DB, Shift>, title: &str) -> Result<Panel<'a, DB>>
where
    DB::ErrorType: 'static,
{
    Ok(ChartBuilder::on(area).caption(title, text(17)).margin(8).build_cartesian_2d(-1.45..1.45, -1.55..1.45)?)
}

struct SlotPanel {
    title: String,
    n: usize,
    slots: BTreeMap<u16, u16>,
    note: String,
}

/// The assignment at the start and after each reassignment.
pub struct Assignments {
    title: String,
    panels: Vec<SlotPanel>,
}

impl Assignments {
    /// Prepares the figure of `run`.
    pub fn new(run: &RunData) -> Self {
        let mut panels = vec![];
        let start = run.initial_slots();
        panels.push(SlotPanel { title: "start".into(), n: start.len(), slots: start, note: String::new() });
        // In epoch order, each epoch once: a member's late log of an older epoch is not a step
        // after the newer one.
        let mut all = run.assignments();
        all.sort_by_key(|a| a.epoch);
        all.dedup_by_key(|a| a.epoch);
        for a in all.iter().take(MAX_PANELS - 1) {
            let prev = &panels[panels.len() - 1].slots;
            let gone: Vec<String> = prev.keys().filter(|u| !a.slots.contains_key(u)).map(|u| u.to_string()).collect();
            let came: Vec<String> = a.slots.keys().filter(|u| !prev.contains_key(u)).map(|u| u.to_string()).collect();
            let moved = a.slots.iter().filter(|(u, s)| prev.get(u).is_some_and(|p| p != *s)).count();
            let mut note = Vec::new();
            if !gone.is_empty() {
                note.push(format!("UAVs out: {}", gone.join(", ")));
            }
            if !came.is_empty() {
                note.push(format!("UAVs in: {}", came.join(", ")));
            }
            note.push(format!("slot changed: {moved} UAVs"));
            panels.push(SlotPanel {
                title: format!("t = {:.2} s (epoch {})", a.t, a.epoch),
                n: a.slots.len(),
                slots: a.slots.clone(),
                note: note.join("; "),
            });
        }
        let more = if all.len() + 1 > MAX_PANELS {
            format!(" (first {MAX_PANELS} of {})", all.len() + 1)
        } else {
            String::new()
        };
        Self { title: format!("{}: formation slots per UAV{more}", run.scenario.name), panels }
    }
}

impl Figure for Assignments {
    fn size(&self) -> (u32, u32) {
        let (r, c) = grid(self.panels.len());
        ((PANEL.0 * c as u32).max(MIN_WIDTH), PANEL.1 * r as u32 + 40)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let root = root.titled(&self.title, text(22))?;
        let areas = root.split_evenly(grid(self.panels.len()));
        for (p, area) in self.panels.iter().zip(&areas) {
            let mut chart = panel(area, &format!("{}: {} slots", p.title, p.n))?;
            let mut ring: Vec<(f64, f64)> = (1..=p.n).map(|s| on_circle(s, p.n, 1.0)).collect();
            ring.extend(ring.first().copied());
            chart.draw_series(DashedLineSeries::new(ring, 5, 4, GONE.stroke_width(2)))?;
            for s in 1..=p.n {
                let (x, y) = on_circle(s, p.n, 1.27);
                chart.draw_series(std::iter::once(Text::new(format!("s{s}"), (x, y), centred(14))))?;
            }
            for (uav, slot) in &p.slots {
                let (x, y) = on_circle(*slot as usize, p.n, 1.0);
                chart.draw_series(std::iter::once(Circle::new((x, y), 15, uav_colour(*uav).filled())))?;
                chart.draw_series(std::iter::once(Text::new(uav.to_string(), (x, y), centred(15).color(&WHITE))))?;
            }
            chart.draw_series(std::iter::once(Text::new("UAV id in its slot", (0.0, 0.05), centred(13))))?;
            if !p.note.is_empty() {
                chart.draw_series(std::iter::once(Text::new(p.note.clone(), (0.0, -1.48), centred(13))))?;
            }
        }
        Ok(())
    }
}

struct RadioPanel {
    t: f64,
    why: String,
    edges: Vec<[u16; 2]>,
    pinned: Vec<u16>,
    gone: Vec<u16>,
}

/// The radio graph at the start and at each switch.
pub struct RadioGraphs {
    title: String,
    n: usize,
    panels: Vec<RadioPanel>,
}

impl RadioGraphs {
    /// Prepares the figure of `run`.
    pub fn new(run: &RunData) -> Self {
        let kills = run.kills();
        let faults = run.scenario.all_faults();
        // Each switch, each kill (the graph loses a node) and each rejoin (it gets it back), in
        // time order.
        let mut all: Vec<(f64, String)> = run
            .radio_changes()
            .iter()
            .map(|r| (r.t, if r.t > 0.0 { "switch".into() } else { "start".into() }))
            .collect();
        all.extend(kills.iter().map(|k| (k.t, format!("UAV {} killed", k.uav))));
        all.extend(run.rejoins().iter().map(|k| (k.t, format!("UAV {} rejoins", k.uav))));
        all.sort_by(|a, b| a.0.total_cmp(&b.0));
        let panels = all
            .iter()
            .take(MAX_PANELS)
            .map(|(t, why)| {
                let r = radio_at(&run.scenario, &faults, *t);
                RadioPanel { t: *t, why: why.clone(), edges: r.edges, pinned: r.pinned, gone: run.down_at(*t) }
            })
            .collect();
        let more =
            if all.len() > MAX_PANELS { format!(" (first {MAX_PANELS} of {})", all.len()) } else { String::new() };
        Self {
            title: format!("{}: radio graph at each switch, kill and rejoin{more}", run.scenario.name),
            n: run.scenario.n(),
            panels,
        }
    }
}

impl Figure for RadioGraphs {
    fn size(&self) -> (u32, u32) {
        let (r, c) = grid(self.panels.len());
        ((PANEL.0 * c as u32).max(MIN_WIDTH), PANEL.1 * r as u32 + 40)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let root = root.titled(&self.title, text(22))?;
        let areas = root.split_evenly(grid(self.panels.len()));
        let node = |u: u16| on_circle(u as usize, self.n, 1.0);
        let dot = if self.n > 24 { 4 } else { 13 };
        for (p, area) in self.panels.iter().zip(&areas) {
            // The links counted are those up: a gone UAV's are drawn grey and not counted.
            let live = p.edges.iter().filter(|e| !p.gone.contains(&e[0]) && !p.gone.contains(&e[1])).count();
            let mut chart = panel(area, &format!("{}, t = {:.2} s: {live} links", p.why, p.t))?;
            for e in &p.edges {
                let dead = p.gone.contains(&e[0]) || p.gone.contains(&e[1]);
                let style = if dead { GONE.stroke_width(1) } else { LINK.stroke_width(2) };
                chart.draw_series(LineSeries::new([node(e[0]), node(e[1])], style))?;
            }
            for u in &p.pinned {
                chart.draw_series(DashedLineSeries::new([(0.0, 0.0), node(*u)], 5, 4, TARGET.stroke_width(2)))?;
            }
            chart.draw_series(std::iter::once(Cross::new((0.0, 0.0), 8, TARGET.stroke_width(3))))?;
            chart.draw_series(std::iter::once(Text::new("target", (0.0, -0.12), centred(13))))?;
            for u in 1..=self.n as u16 {
                let (x, y) = node(u);
                let c = if p.gone.contains(&u) { GONE } else { uav_colour(u) };
                if p.pinned.contains(&u) {
                    chart.draw_series(std::iter::once(Circle::new((x, y), dot + 5, TARGET.stroke_width(3))))?;
                }
                chart.draw_series(std::iter::once(Circle::new((x, y), dot, c.filled())))?;
                if self.n <= 24 {
                    chart.draw_series(std::iter::once(Text::new(u.to_string(), (x, y), centred(14).color(&WHITE))))?;
                }
            }
            let gone = if p.gone.is_empty() {
                String::new()
            } else {
                format!("; grey: gone ({})", p.gone.iter().map(u16::to_string).collect::<Vec<_>>().join(", "))
            };
            let pinned = p.pinned.iter().map(u16::to_string).collect::<Vec<_>>().join(", ");
            chart.draw_series(std::iter::once(Text::new(
                format!("red ring: sees the target ({pinned}){gone}"),
                (0.0, -1.45),
                centred(13),
            )))?;
        }
        Ok(())
    }
}
