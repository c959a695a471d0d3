//! The trajectory figure (the paper's fig. 6): every UAV's path, the fire's path, and the
//! formation polygon at marked times.
//!
//! Marked times are the start, the last sample before each kill (at most three) and the end.
//! A UAV's path is broken where it was out of the world (killed, then rejoined): a red cross
//! marks where it was lost and a ring where it came back, as the time figures mark kills and
//! rejoins.
//! At each, the UAVs' positions are joined in slot order (dashed), the desired circle of radius R
//! about the target is drawn in grey and obstacles are filled where they were. The axes have
//! equal scale, so the circle looks like one.

use super::style::{text, tick, uav_colour, Figure, GONE, LEGEND_UAVS, REJOIN, TARGET};
use crate::viz::data::{Row, RunData};
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::collections::BTreeMap;
use uav_world::World;

/// Vertical distance between stacked time labels, px.
const LABEL_STEP: i32 = 24;

/// The marked times of a run: start, before each kill (at most three), end.
pub fn marked_times(run: &RunData) -> Vec<f64> {
    let times: Vec<f64> = {
        let mut v: Vec<f64> = run.rows.iter().map(|r| r.t).collect();
        v.dedup();
        v
    };
    let Some(&end) = times.last() else { return Vec::new() };
    let mut marks = vec![times[0]];
    for k in run.kills().iter().take(3) {
        if let Some(&t) = times.iter().rev().find(|&&t| t < k.t) {
            marks.push(t);
        }
    }
    marks.push(end);
    marks.sort_by(f64::total_cmp);
    marks.dedup_by(|a, b| (*a - *b).abs() < 0.02 * end.max(1.0));
    marks
}

/// One marked time: where each body was.
struct Mark {
    t: f64,
    target: Option<[f64; 2]>,
    polygon: Vec<(u16, [f64; 2])>,
    obstacles: Vec<([f64; 2], f64)>,
}

/// A UAV's event on the map: where it was lost or came back.
struct Event {
    uav: u16,
    at: (f64, f64),
    lost: bool,
}

/// The trajectory figure of one run.
pub struct Trajectories {
    title: String,
    /// Each body's path, as runs of samples without a gap.
    paths: BTreeMap<u16, Vec<Vec<(f64, f64)>>>,
    events: Vec<Event>,
    marks: Vec<Mark>,
    radius: f64,
    x: (f64, f64),
    y: (f64, f64),
}

const W: u32 = 1000;
const H: u32 = 900;

impl Trajectories {
    /// Prepares the figure of `run`.
    pub fn new(run: &RunData) -> Self {
        let tracks = run.tracks();
        let paths: BTreeMap<u16, Vec<Vec<(f64, f64)>>> = tracks
            .iter()
            .map(|(u, rows)| {
                let step = rows.len().div_ceil(3000).max(1);
                let pieces = pieces(rows)
                    .into_iter()
                    .map(|piece| {
                        let mut pts: Vec<(f64, f64)> = piece.iter().step_by(step).map(|r| (r.p[0], r.p[1])).collect();
                        if let Some(last) = piece.last() {
                            pts.push((last.p[0], last.p[1]));
                        }
                        pts
                    })
                    .collect();
                (*u, pieces)
            })
            .collect();
        let mut events = Vec::new();
        for k in run.kills() {
            // Where it was last seen at or before the kill.
            if let Some(r) = tracks.get(&k.uav).and_then(|rows| rows.iter().rev().find(|r| r.t <= k.t + 1e-9)) {
                events.push(Event { uav: k.uav, at: (r.p[0], r.p[1]), lost: true });
            }
        }
        for k in run.rejoins() {
            if let Some(r) = tracks.get(&k.uav).and_then(|rows| rows.iter().find(|r| r.t >= k.t - 1e-9)) {
                events.push(Event { uav: k.uav, at: (r.p[0], r.p[1]), lost: false });
            }
        }
        let radius = run.scenario.formation.radius;
        let marks: Vec<Mark> = marked_times(run)
            .into_iter()
            .map(|t| {
                let at: Vec<&Row> = run.rows.iter().filter(|r| r.t == t).collect();
                let slots = run.slots_at(t);
                let mut polygon: Vec<(u16, u16, [f64; 2])> = at
                    .iter()
                    .filter(|r| r.uav != 0)
                    .map(|r| (slots.get(&r.uav).map(|s| s.0).unwrap_or(r.uav), r.uav, r.p))
                    .collect();
                polygon.sort_by_key(|p| (p.0, p.1));
                let obstacles = run.scenario.obstacles.iter().map(|o| (World::obstacle_at(o, t).0, o.radius)).collect();
                Mark {
                    t,
                    target: at.iter().find(|r| r.uav == 0).map(|r| r.p),
                    polygon: polygon.into_iter().map(|p| (p.1, p.2)).collect(),
                    obstacles,
                }
            })
            .collect();
        let (mut x, mut y) = ((f64::INFINITY, f64::NEG_INFINITY), (f64::INFINITY, f64::NEG_INFINITY));
        let mut grow = |p: (f64, f64), r: f64| {
            x = (x.0.min(p.0 - r), x.1.max(p.0 + r));
            y = (y.0.min(p.1 - r), y.1.max(p.1 + r));
        };
        for p in paths.values().flatten().flatten() {
            grow(*p, 0.0);
        }
        for m in &marks {
            if let Some(c) = m.target {
                grow((c[0], c[1]), radius * 1.3);
            }
            for (c, r) in &m.obstacles {
                grow((c[0], c[1]), *r);
            }
        }
        if !x.0.is_finite() {
            (x, y) = ((-1.0, 1.0), (-1.0, 1.0));
        }
        let (x, y) = equal_aspect(x, y, (W - 65 - 30) as f64 / (H - 50 - 70) as f64);
        Self { title: format!("{}: trajectories and formation", run.scenario.name), paths, events, marks, radius, x, y }
    }
}

/// A track cut where its samples stop and start again: a gap of more than four times its usual
/// sampling step (a UAV out of the world between a kill and its rejoin).
fn pieces(rows: &[Row]) -> Vec<&[Row]> {
    let mut steps: Vec<f64> = rows.windows(2).map(|w| w[1].t - w[0].t).filter(|d| *d > 0.0).collect();
    if steps.is_empty() {
        return vec![rows];
    }
    steps.sort_by(f64::total_cmp);
    let usual = steps[steps.len() / 2];
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..rows.len() {
        if rows[i].t - rows[i - 1].t > 4.0 * usual {
            out.push(&rows[start..i]);
            start = i;
        }
    }
    out.push(&rows[start..]);
    out
}

/// Pads the ranges by 5 % and widens one so that a metre is as long on both axes.
fn equal_aspect(x: (f64, f64), y: (f64, f64), px_ratio: f64) -> ((f64, f64), (f64, f64)) {
    let (mut w, mut h) = ((x.1 - x.0).max(1e-6) * 1.1, (y.1 - y.0).max(1e-6) * 1.1);
    if w / h < px_ratio {
        w = h * px_ratio;
    } else {
        h = w / px_ratio;
    }
    let (cx, cy) = ((x.0 + x.1) / 2.0, (y.0 + y.1) / 2.0);
    ((cx - w / 2.0, cx + w / 2.0), (cy - h / 2.0, cy + h / 2.0))
}

fn circle(c: [f64; 2], r: f64) -> Vec<(f64, f64)> {
    (0..=72)
        .map(|k| k as f64 * std::f64::consts::TAU / 72.0)
        .map(|a| (c[0] + r * a.cos(), c[1] + r * a.sin()))
        .collect()
}

impl Figure for Trajectories {
    fn size(&self) -> (u32, u32) {
        (W, H)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, text(24))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(65)
            .build_cartesian_2d(self.x.0..self.x.1, self.y.0..self.y.1)?;
        chart
            .configure_mesh()
            .x_desc("x (m)")
            .y_desc("y (m)")
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .label_style(text(15))
            .axis_desc_style(text(18))
            .light_line_style(RGBColor(242, 242, 242))
            .draw()?;
        let mut first_obstacle = true;
        for m in &self.marks {
            for (c, r) in &m.obstacles {
                let s = chart.draw_series(std::iter::once(Polygon::new(circle(*c, *r), GONE.filled())))?;
                if std::mem::take(&mut first_obstacle) {
                    s.label("obstacle").legend(|(x, y)| Circle::new((x + 10, y), 6, GONE.filled()));
                }
            }
            if let Some(c) = m.target {
                chart.draw_series(DashedLineSeries::new(circle(c, self.radius), 3, 4, GONE.stroke_width(1)))?;
            }
        }
        for (uav, pieces) in self.paths.iter().filter(|(u, _)| **u != 0) {
            let c = uav_colour(*uav);
            for (i, pts) in pieces.iter().enumerate() {
                let s = chart.draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(1)))?;
                if i == 0 && *uav <= LEGEND_UAVS {
                    s.label(format!("UAV {uav}"))
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
                }
            }
        }
        for (i, pts) in self.paths.get(&0).into_iter().flatten().enumerate() {
            let s = chart.draw_series(LineSeries::new(pts.iter().copied(), TARGET.stroke_width(2)))?;
            if i == 0 {
                s.label("target (fire)")
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], TARGET.stroke_width(3)));
            }
        }
        let (mut lost_legend, mut back_legend) = (true, true);
        for e in &self.events {
            let label = Text::new(
                format!("UAV {} {}", e.uav, if e.lost { "lost" } else { "rejoins" }),
                // Lost above, back below: a UAV that rejoins where it was lost gets both.
                (12, if e.lost { -20 } else { 6 }),
                text(14),
            );
            if e.lost {
                let s = chart.draw_series(std::iter::once(
                    EmptyElement::at(e.at) + Cross::new((0, 0), 9, TARGET.stroke_width(3)) + label,
                ))?;
                if std::mem::take(&mut lost_legend) {
                    s.label("UAV lost (killed)").legend(|(x, y)| Cross::new((x + 10, y), 6, TARGET.stroke_width(3)));
                }
            } else {
                let s = chart.draw_series(std::iter::once(
                    EmptyElement::at(e.at) + Circle::new((0, 0), 10, REJOIN.stroke_width(3)) + label,
                ))?;
                if std::mem::take(&mut back_legend) {
                    s.label("UAV rejoins").legend(|(x, y)| Circle::new((x + 10, y), 6, REJOIN.stroke_width(3)));
                }
            }
        }
        let mut placed: Vec<(i32, i32, i32)> = Vec::new();
        for (i, m) in self.marks.iter().enumerate() {
            let mut ring: Vec<(f64, f64)> = m.polygon.iter().map(|(_, p)| (p[0], p[1])).collect();
            if ring.len() > 2 {
                ring.push(ring[0]);
            }
            let top = ring.iter().copied().max_by(|a, b| a.1.total_cmp(&b.1));
            let s = chart.draw_series(DashedLineSeries::new(ring, 8, 4, BLACK.stroke_width(2)))?;
            if i == 0 {
                s.label("formation at marked times (slot order)").legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 8, y), (x + 12, y), (x + 20, y)], BLACK.stroke_width(2))
                });
            }
            chart.draw_series(m.polygon.iter().map(|(u, p)| Circle::new((p[0], p[1]), 5, uav_colour(*u).filled())))?;
            if let Some(c) = m.target {
                chart.draw_series(std::iter::once(Cross::new((c[0], c[1]), 7, TARGET.stroke_width(3))))?;
            }
            if let Some(at) = top {
                // A boxed label just above the polygon's top vertex, lifted above the labels
                // already placed where it would cover them (polygons of nearby times share
                // their top vertex).
                let label = format!("t = {:.2} s", m.t);
                let (w, _) = root.estimate_text_size(&label, &text(16))?;
                let (px, py) = chart.backend_coord(&at);
                let w = w as i32;
                let mut lift = 0;
                while placed.iter().any(|&(x, y, pw): &(i32, i32, i32)| {
                    (py - lift - y).abs() < LABEL_STEP && px < x + pw + 8 && x < px + w + 8
                }) {
                    lift += LABEL_STEP;
                }
                placed.push((px, py - lift, w));
                let boxed = EmptyElement::at(at)
                    + Rectangle::new([(-4, -31 - lift), (w + 4, -9 - lift)], WHITE.mix(0.85).filled())
                    + Rectangle::new([(-4, -31 - lift), (w + 4, -9 - lift)], BLACK.stroke_width(1))
                    + Text::new(label, (0, -24 - lift), text(16));
                chart.draw_series(std::iter::once(boxed))?;
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(text(14))
            .draw()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::equal_aspect;

    #[test]
    fn equal_aspect_gives_both_axes_the_same_scale() {
        let (x, y) = equal_aspect((0.0, 10.0), (0.0, 1.0), 2.0);
        let (w, h) = (x.1 - x.0, y.1 - y.0);
        assert!((w / h - 2.0).abs() < 1e-9, "{w} / {h}");
        assert!(x.0 < 0.0 && x.1 > 10.0 && y.0 < 0.0 && y.1 > 1.0);
    }
}
