//! Figures over time: tracking errors (the paper's fig. 7), adaptive gains, and the comparison
//! of two runs' worst error.
//!
//! Event marks are shared: a red vertical line per kill, a blue dashed one per radio switch,
//! and (errors only) a bar per span of avoidance along the bottom (Algorithm 3 or the safety
//! shield engaged on at least one track, [`crate::viz::data::engagement_spans`]), one row per
//! UAV in the UAV's colour. Long series are thinned to bucket extremes so a spike is never dropped.

use super::style::{log_range, text, thin, tick, uav_colour, Figure, LEGEND_UAVS, REJOIN, SWITCH, TARGET};
use crate::viz::data::{Kill, RunData};
use anyhow::Result;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::collections::BTreeMap;

const W: u32 = 1100;
const H: u32 = 650;
const MAX_POINTS: usize = 2500;

/// What is marked on a time axis.
#[derive(Clone, Debug, Default)]
struct Marks {
    kills: Vec<Kill>,
    rejoins: Vec<Kill>,
    switches: Vec<f64>,
    avoidance: Vec<(u16, f64, f64)>,
}

impl Marks {
    fn of(run: &RunData) -> Self {
        Self {
            kills: run.kills(),
            rejoins: run.rejoins(),
            switches: run.radio_changes().iter().map(|r| r.t).filter(|t| *t > 0.0).collect(),
            avoidance: run.avoidance(),
        }
    }
}

/// Draws the vertical marks over [lo, hi] of a chart with any y coordinate.
fn draw_verticals<DB: DrawingBackend, Y: Ranged<ValueType = f64>>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, Y>>,
    marks: &Marks,
    lo: f64,
    hi: f64,
    label_y: f64,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    for (i, t) in marks.switches.iter().enumerate() {
        let s = chart.draw_series(DashedLineSeries::new([(*t, lo), (*t, hi)], 6, 4, SWITCH.stroke_width(2)))?;
        if i == 0 {
            s.label("radio switch")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], SWITCH.stroke_width(2)));
        }
    }
    for (i, k) in marks.kills.iter().enumerate() {
        let s = chart.draw_series(LineSeries::new([(k.t, lo), (k.t, hi)], TARGET.stroke_width(2)))?;
        if i == 0 {
            s.label("UAV killed").legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], TARGET.stroke_width(2)));
        }
        chart.draw_series(std::iter::once(Text::new(format!(" UAV {} killed", k.uav), (k.t, label_y), text(14))))?;
    }
    for (i, k) in marks.rejoins.iter().enumerate() {
        let s = chart.draw_series(LineSeries::new([(k.t, lo), (k.t, hi)], REJOIN.stroke_width(2)))?;
        if i == 0 {
            s.label("UAV rejoins").legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], REJOIN.stroke_width(2)));
        }
        chart.draw_series(std::iter::once(Text::new(format!(" UAV {} rejoins", k.uav), (k.t, label_y), text(14))))?;
    }
    Ok(())
}

fn fmt_log(y: &f64) -> String {
    if *y >= 1.0 {
        format!("{y:.0}")
    } else {
        let s = format!("{y:.4}");
        s.trim_end_matches('0').to_string()
    }
}

/// Each UAV's tracking error over time, log scale.
pub struct Errors {
    title: String,
    series: BTreeMap<u16, Vec<(f64, f64)>>,
    marks: Marks,
    end: f64,
}

impl Errors {
    /// Prepares the figure of `run`.
    pub fn new(run: &RunData) -> Self {
        let series = run.error_series().into_iter().map(|(u, s)| (u, thin(&s, MAX_POINTS))).collect();
        Self {
            title: format!("{}: tracking error per UAV", run.scenario.name),
            series,
            marks: Marks::of(run),
            end: run.end(),
        }
    }
}

impl Figure for Errors {
    fn size(&self) -> (u32, u32) {
        (W, H)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let (lo, hi) = log_range(self.series.values().flatten().map(|p| p.1), 1e-4);
        let rows: Vec<u16> = self.series.keys().copied().take(LEGEND_UAVS as usize).collect();
        // Room for one avoidance row per UAV below the data.
        let step = 1.35f64;
        let axis_lo = lo / step.powi(rows.len() as i32 + 1);
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, text(24))
            .margin(15)
            .margin_right(35)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(0.0..self.end.max(1e-3), (axis_lo..hi).log_scale())?;
        chart
            .configure_mesh()
            .x_label_formatter(&tick)
            .x_desc("time (s)")
            .y_desc("tracking error |p_i − p_0 − f_i| (m)")
            .y_label_formatter(&fmt_log)
            .label_style(text(15))
            .axis_desc_style(text(18))
            .light_line_style(RGBColor(242, 242, 242))
            .draw()?;
        chart
            .draw_series(DashedLineSeries::new([(0.0, 0.5), (self.end, 0.5)], 4, 4, BLACK.mix(0.5).stroke_width(1)))?
            .label("0.5 m")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.5).stroke_width(1)));
        draw_verticals(&mut chart, &self.marks, axis_lo, hi, hi / 1.6)?;
        for (uav, pts) in &self.series {
            let c = uav_colour(*uav);
            let floor = axis_lo * 1.0001;
            let s =
                chart.draw_series(LineSeries::new(pts.iter().map(|&(t, e)| (t, e.max(floor))), c.stroke_width(2)))?;
            if *uav <= LEGEND_UAVS {
                s.label(format!("UAV {uav}"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
            }
        }
        let mut first = true;
        for (row, uav) in rows.iter().enumerate() {
            let y = lo / step.powi(row as i32 + 1);
            let c = uav_colour(*uav);
            for (_, a, b) in self.marks.avoidance.iter().filter(|m| m.0 == *uav) {
                let s = chart
                    .draw_series(LineSeries::new([(*a, y), (b.max(a + self.end * 1e-3), y)], c.stroke_width(5)))?;
                if std::mem::take(&mut first) {
                    s.label("avoidance (bars at the bottom)")
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(5)));
                }
            }
        }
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

/// Each UAV's adaptive coupling gain c_i over time.
pub struct Gains {
    title: String,
    series: BTreeMap<u16, Vec<(f64, f64)>>,
    marks: Marks,
    end: f64,
}

impl Gains {
    /// Prepares the figure of `run`.
    pub fn new(run: &RunData) -> Self {
        let marks = Marks { avoidance: Vec::new(), ..Marks::of(run) };
        Self {
            title: format!("{}: adaptive coupling gains", run.scenario.name),
            series: run.gains(),
            marks,
            end: run.end(),
        }
    }
}

impl Figure for Gains {
    fn size(&self) -> (u32, u32) {
        (W, H)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let hi = self.series.values().flatten().map(|p| p.1).filter(|c| c.is_finite()).fold(1.0f64, f64::max) * 1.12;
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, text(24))
            .margin(15)
            .margin_right(35)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..self.end.max(1e-3), 0.0..hi)?;
        chart
            .configure_mesh()
            .x_label_formatter(&tick)
            .x_desc("time (s)")
            .y_desc("coupling gain c_i (dimensionless)")
            .y_label_formatter(&tick)
            .label_style(text(15))
            .axis_desc_style(text(18))
            .light_line_style(RGBColor(242, 242, 242))
            .draw()?;
        draw_verticals(&mut chart, &self.marks, 0.0, hi, hi * 0.97)?;
        for (uav, pts) in &self.series {
            let c = uav_colour(*uav);
            // Telemetry comes at the trajectory's rate: a line, no markers.
            let s = chart.draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))?;
            if *uav <= LEGEND_UAVS {
                s.label(format!("UAV {uav}"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(text(14))
            .draw()?;
        Ok(())
    }
}

/// The worst UAV's error at each sample time: (t, max_i e_i).
pub fn max_error(run: &RunData) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    for &(t, _, e) in &run.errors {
        match out.last_mut() {
            Some(last) if last.0 == t => last.1 = last.1.max(e),
            _ => out.push((t, e)),
        }
    }
    out
}

/// The worst error over time of two runs, overlaid.
pub struct Compare {
    title: String,
    runs: Vec<(String, Vec<(f64, f64)>)>,
    marks: Marks,
    end: f64,
}

impl Compare {
    /// Prepares the comparison of `a` and `b` (the marks are `a`'s kills and switches).
    pub fn new(a: &RunData, b: &RunData) -> Self {
        let runs = vec![(a.label(), thin(&max_error(a), MAX_POINTS)), (b.label(), thin(&max_error(b), MAX_POINTS))];
        let mut marks = Marks { avoidance: Vec::new(), ..Marks::of(a) };
        for k in b.kills() {
            if !marks.kills.iter().any(|m| m.uav == k.uav && (m.t - k.t).abs() < 1e-6) {
                marks.kills.push(k);
            }
        }
        Self {
            title: format!("max tracking error: {} vs {}", a.scenario.name, b.scenario.name),
            runs,
            marks,
            end: a.end().max(b.end()),
        }
    }
}

impl Figure for Compare {
    fn size(&self) -> (u32, u32) {
        (W, H)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let (lo, hi) = log_range(self.runs.iter().flat_map(|r| r.1.iter().map(|p| p.1)), 1e-4);
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, text(22))
            .margin(15)
            .margin_right(35)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(0.0..self.end.max(1e-3), (lo..hi).log_scale())?;
        chart
            .configure_mesh()
            .x_label_formatter(&tick)
            .x_desc("time (s)")
            .y_desc("max_i tracking error (m)")
            .y_label_formatter(&fmt_log)
            .label_style(text(15))
            .axis_desc_style(text(18))
            .light_line_style(RGBColor(242, 242, 242))
            .draw()?;
        draw_verticals(&mut chart, &self.marks, lo, hi, hi / 1.6)?;
        for (i, (label, pts)) in self.runs.iter().enumerate() {
            let c = [RGBColor(31, 119, 180), RGBColor(255, 127, 14)][i % 2];
            chart
                .draw_series(LineSeries::new(pts.iter().map(|&(t, e)| (t, e.max(lo))), c.stroke_width(2)))?
                .label(label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
        }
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
