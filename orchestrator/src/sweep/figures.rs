//! The figures of a merged sweep, as SVG and PNG beside its `sweep.csv`.
//!
//! Each expectation column gets its own figures, drawn from its worst figure and its status, and
//! so do the re-formation time (`reform_s`) and the closest pass (`min_uav_distance`), unmarked:
//! - one axis: `sweep-COLUMN.{svg,png}`, the worst figure against the axis (the worst over the
//!   seed replicas of each point), a green dot where every run passed, a red cross where one
//!   failed, grey where nothing was measured;
//! - two axes or more: `sweep-COLUMN-A-B.{svg,png}` for every pair of axes A, B, a heat map of
//!   the worst over every other axis and the seeds, a black cross on every cell where a run
//!   failed.
//!
//! Worst is the higher figure for an error or a count of rounds and the lower for a distance
//! (the manifest's `worse`).

use super::store::Merged;
use crate::viz::plot::style::{save, text, tick, Figure, TARGET};
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};

const PASS: RGBColor = RGBColor(44, 160, 44);
const OTHER: RGBColor = RGBColor(150, 150, 150);
/// Most value labels along a heat map's axis.
const MAX_LABELS: usize = 14;

/// What one cell (or one x) of a figure shows: the worst figure, and whether a run failed,
/// all passed, or none was judged.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Cell {
    worst: Option<f64>,
    failed: bool,
    passed: bool,
}

impl Cell {
    fn add(&mut self, value: Option<f64>, status: &str, higher_worse: bool) {
        if let Some(v) = value {
            self.worst = Some(match self.worst {
                None => v,
                Some(w) if higher_worse => w.max(v),
                Some(w) => w.min(v),
            });
        }
        match status {
            "fail" => self.failed = true,
            "pass" => self.passed = true,
            _ => {}
        }
    }
}

/// An axis value as a tick reads it (`45`, not `45.0`).
fn value_label(v: &toml::Value) -> String {
    match v {
        toml::Value::Float(x) => tick(x),
        other => super::grid::cell(other),
    }
}

/// A file-name-safe form of a column or an axis key.
fn stem(s: &str) -> String {
    let mut out = String::new();
    for c in s.chars() {
        if c.is_ascii_alphanumeric() {
            out.push(c);
        } else if !out.ends_with('_') {
            out.push('_');
        }
    }
    out.trim_matches('_').to_string()
}

/// Draws every figure of `m` into `out`; returns the files written.
pub fn draw(m: &Merged, out: &Path) -> Result<Vec<PathBuf>> {
    let man = &m.manifest;
    let n_axes = man.axes.len();
    let per_point = man.seeds.max(1) as usize;
    let sizes: Vec<usize> = man.axes.iter().map(|a| a.values.len()).collect();
    // Each row's index along every axis (the last axis varies fastest).
    let coords: Vec<Vec<usize>> = (0..m.rows.len())
        .map(|r| {
            let mut p = r / per_point;
            let mut c = vec![0; n_axes];
            for k in (0..n_axes).rev() {
                c[k] = p % sizes[k];
                p /= sizes[k];
            }
            c
        })
        .collect();
    // Titles name the base mission, not where the sweep was written.
    let base = Path::new(&man.base);
    let name = format!("{} sweep", base.file_stem().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default());
    let mut files = Vec::new();
    // The expectations' columns, then the re-formation time and the closest pass of any run.
    let mut drawn: Vec<(&String, bool)> =
        man.header.iter().filter_map(|h| man.worse.get(h).map(|w| (h, w == "higher"))).collect();
    for (extra, higher) in [("reform_s", true), ("min_uav_distance", false)] {
        if let Some(h) = man.header.iter().find(|h| *h == extra) {
            drawn.push((h, higher));
        }
    }
    for (col, higher) in drawn {
        let Some(vi) = man.header.iter().position(|h| h == col) else {
            continue;
        };
        // A column without a status (not an expectation) marks nothing passed or failed.
        let si = man.header.iter().position(|h| h == &format!("{col}_status"));
        let value = |r: &Vec<String>| r.get(vi).and_then(|v| v.parse::<f64>().ok());
        let status = |r: &Vec<String>| si.and_then(|si| r.get(si).cloned()).unwrap_or_default();
        let what = format!("{col} (worst; {} is worse)", if higher { "higher" } else { "lower" });
        if n_axes == 1 {
            let mut cells = vec![Cell::default(); sizes[0]];
            for (r, c) in m.rows.iter().zip(&coords) {
                cells[c[0]].add(value(r), &status(r), higher);
            }
            let axis = &man.axes[0];
            let numeric: Option<Vec<f64>> =
                axis.values.iter().map(|v| v.as_float().or(v.as_integer().map(|i| i as f64))).collect();
            let fig = Line {
                title: format!("{name}: {col} against {}", axis.key),
                x_desc: axis.key.clone(),
                y_desc: what.clone(),
                labels: axis.values.iter().map(value_label).collect(),
                xs: numeric,
                cells,
            };
            files.extend(save(&fig, out, &format!("sweep-{}", stem(col)))?);
            continue;
        }
        for a in 0..n_axes {
            for b in a + 1..n_axes {
                let mut cells = vec![vec![Cell::default(); sizes[b]]; sizes[a]];
                for (r, c) in m.rows.iter().zip(&coords) {
                    cells[c[a]][c[b]].add(value(r), &status(r), higher);
                }
                let rest: Vec<&str> =
                    (0..n_axes).filter(|k| *k != a && *k != b).map(|k| man.axes[k].key.as_str()).collect();
                let mut over = rest.join(", ");
                if man.seeds > 0 {
                    over = if over.is_empty() { "seeds".into() } else { format!("{over}, seeds") };
                }
                let fig = Heat {
                    title: if over.is_empty() {
                        format!("{name}: {col}")
                    } else {
                        format!("{name}: {col}, worst over {over}")
                    },
                    what: what.clone(),
                    x: (man.axes[a].key.clone(), man.axes[a].values.iter().map(value_label).collect()),
                    y: (man.axes[b].key.clone(), man.axes[b].values.iter().map(value_label).collect()),
                    cells,
                    higher,
                };
                let file = format!("sweep-{}-{}-{}", stem(col), stem(&man.axes[a].key), stem(&man.axes[b].key));
                files.extend(save(&fig, out, &file)?);
            }
        }
    }
    Ok(files)
}

/// One axis: the worst figure against it.
struct Line {
    title: String,
    x_desc: String,
    y_desc: String,
    labels: Vec<String>,
    /// The axis values as numbers, when they all are.
    xs: Option<Vec<f64>>,
    cells: Vec<Cell>,
}

fn span(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(hi.abs() * 0.05).max(1e-6);
    (lo - pad, hi + pad)
}

impl Figure for Line {
    fn size(&self) -> (u32, u32) {
        (1000, 520)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let x_of = |i: usize| self.xs.as_ref().map_or(i as f64, |xs| xs[i]);
        let pts: Vec<(f64, f64, Cell)> =
            self.cells.iter().enumerate().filter_map(|(i, c)| c.worst.map(|w| (x_of(i), w, *c))).collect();
        let n = self.cells.len();
        let (x0, x1) = match &self.xs {
            Some(xs) => span(
                xs.iter().copied().fold(f64::INFINITY, f64::min),
                xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            ),
            None => (-0.5, n as f64 - 0.5),
        };
        let (y0, y1) = span(
            pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min),
            pts.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max),
        );
        let labels = self.labels.clone();
        let categorical = self.xs.is_none();
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, text(22))
            .margin(15)
            .margin_right(30)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_desc)
            .y_desc(&self.y_desc)
            .x_labels(if categorical { n.min(MAX_LABELS) } else { 12 })
            .x_label_formatter(&|x: &f64| {
                if categorical {
                    let i = x.round();
                    if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < labels.len() {
                        return labels[i as usize].clone();
                    }
                    return String::new();
                }
                tick(x)
            })
            .y_label_formatter(&|y: &f64| format!("{y:.3}"))
            .label_style(text(14))
            .axis_desc_style(text(16))
            .draw()?;
        chart.draw_series(LineSeries::new(pts.iter().map(|p| (p.0, p.1)), OTHER.stroke_width(1)))?;
        let r = 5;
        chart
            .draw_series(
                pts.iter().filter(|p| !p.2.failed && p.2.passed).map(|p| Circle::new((p.0, p.1), r, PASS.filled())),
            )?
            .label("every run passed")
            .legend(move |(x, y)| Circle::new((x + 10, y), r, PASS.filled()));
        chart
            .draw_series(
                pts.iter().filter(|p| p.2.failed).map(|p| Cross::new((p.0, p.1), r + 1, TARGET.stroke_width(3))),
            )?
            .label("a run failed")
            .legend(move |(x, y)| Cross::new((x + 10, y), r + 1, TARGET.stroke_width(3)));
        chart.draw_series(
            pts.iter().filter(|p| !p.2.failed && !p.2.passed).map(|p| Circle::new((p.0, p.1), r, OTHER.filled())),
        )?;
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(text(14))
            .draw()?;
        Ok(())
    }
}

/// Two axes: a heat map of the worst figure.
struct Heat {
    title: String,
    what: String,
    x: (String, Vec<String>),
    y: (String, Vec<String>),
    /// `cells[i][j]`: x value i, y value j.
    cells: Vec<Vec<Cell>>,
    higher: bool,
}

/// The colour of `f` in [0, 1], 0 the best: pale yellow to dark red.
fn shade(f: f64) -> RGBColor {
    let f = f.clamp(0.0, 1.0);
    let (a, b, c) = ((255.0, 247.0, 188.0), (253.0, 141.0, 60.0), (128.0, 0.0, 38.0));
    let lerp = |p: (f64, f64, f64), q: (f64, f64, f64), t: f64| {
        RGBColor((p.0 + (q.0 - p.0) * t) as u8, (p.1 + (q.1 - p.1) * t) as u8, (p.2 + (q.2 - p.2) * t) as u8)
    };
    if f < 0.5 {
        lerp(a, b, f * 2.0)
    } else {
        lerp(b, c, (f - 0.5) * 2.0)
    }
}

impl Figure for Heat {
    fn size(&self) -> (u32, u32) {
        (1100, 760)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let (nx, ny) = (self.x.1.len(), self.y.1.len());
        let vals: Vec<f64> = self.cells.iter().flatten().filter_map(|c| c.worst).collect();
        let lo = vals.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let badness = |v: f64| {
            let f = if hi > lo { (v - lo) / (hi - lo) } else { 0.5 };
            if self.higher {
                f
            } else {
                1.0 - f
            }
        };
        let (main, bar) = root.split_horizontally(960);
        let mut chart = ChartBuilder::on(&main)
            .caption(&self.title, text(22))
            .margin(15)
            .x_label_area_size(55)
            .y_label_area_size(90)
            .build_cartesian_2d(-0.5..nx as f64 - 0.5, -0.5..ny as f64 - 0.5)?;
        let (xl, yl) = (self.x.1.clone(), self.y.1.clone());
        let pick = |labels: &[String], v: &f64| {
            let i = v.round();
            if (v - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < labels.len() {
                labels[i as usize].clone()
            } else {
                String::new()
            }
        };
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(&self.x.0)
            .y_desc(&self.y.0)
            .x_labels(nx.min(MAX_LABELS))
            .y_labels(ny.min(MAX_LABELS))
            .x_label_formatter(&|v: &f64| pick(&xl, v))
            .y_label_formatter(&|v: &f64| pick(&yl, v))
            .label_style(text(14))
            .axis_desc_style(text(16))
            .draw()?;
        for (i, col) in self.cells.iter().enumerate() {
            for (j, c) in col.iter().enumerate() {
                let (x, y) = (i as f64, j as f64);
                let colour = c.worst.map_or(WHITE, |v| shade(badness(v)));
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                    colour.filled(),
                )))?;
                if c.failed {
                    let (dx, dy) = (0.3, 0.3);
                    chart.draw_series(std::iter::once(PathElement::new(
                        vec![(x - dx, y - dy), (x + dx, y + dy)],
                        BLACK.stroke_width(2),
                    )))?;
                    chart.draw_series(std::iter::once(PathElement::new(
                        vec![(x - dx, y + dy), (x + dx, y - dy)],
                        BLACK.stroke_width(2),
                    )))?;
                }
            }
        }
        // The colour bar: the best at the bottom, the worst at the top, and what a cross means.
        let (_, h) = bar.dim_in_pixel();
        let (top, bottom, left, width) = (70i32, h as i32 - 120, 20i32, 30i32);
        let steps = 60;
        for k in 0..steps {
            let f0 = k as f64 / steps as f64;
            let y1 = bottom - ((bottom - top) as f64 * f0) as i32;
            let y0 = bottom - ((bottom - top) as f64 * (f0 + 1.0 / steps as f64)) as i32;
            bar.draw(&Rectangle::new([(left, y0 - 1), (left + width, y1)], shade(f0).filled()))?;
        }
        bar.draw(&Rectangle::new([(left, top), (left + width, bottom)], BLACK.stroke_width(1)))?;
        let (best, worst) = if self.higher { (lo, hi) } else { (hi, lo) };
        let fmt = |v: f64| if v.is_finite() { format!("{v:.3}") } else { "-".into() };
        let label = text(13).pos(Pos::new(HPos::Left, VPos::Center));
        bar.draw(&Text::new(fmt(worst), (left, top - 14), label.clone()))?;
        bar.draw(&Text::new(fmt(best), (left, bottom + 14), label.clone()))?;
        if self.cells.iter().flatten().any(|c| c.failed) {
            bar.draw(&Text::new("x: a run failed".to_string(), (left - 10, bottom + 40), label.clone()))?;
        }
        bar.draw(&Text::new(self.what.split(' ').next().unwrap_or("").to_string(), (left - 10, top - 40), label))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cell_keeps_the_worst_figure_and_any_failure() {
        let mut c = Cell::default();
        c.add(Some(1.0), "pass", true);
        c.add(Some(3.0), "fail", true);
        c.add(Some(2.0), "pass", true);
        assert_eq!((c.worst, c.failed, c.passed), (Some(3.0), true, true));
        let mut d = Cell::default();
        d.add(Some(1.0), "pass", false);
        d.add(Some(0.5), "pass", false);
        d.add(None, "notmeasured", false);
        assert_eq!((d.worst, d.failed), (Some(0.5), false));
        assert_eq!(stem("faults[0].at"), "faults_0_at");
    }
}
