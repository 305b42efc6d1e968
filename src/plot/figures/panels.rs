//! Stacked time-series panels (a shared time axis, one legend on the top panel kept clear of
//! the lines) and the per-axis panels of the robots' signals.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{draw_legend, robot_color, AXES};
use crate::plot::data::{RunData, Sample};
use crate::plot::{DrawCtx, FONT};

/// One line of a time-series panel.
pub(crate) struct Line {
    pub label: Option<String>,
    pub color: RGBColor,
    pub dashed: bool,
    pub width: u32,
    pub points: Vec<(f64, f64)>,
}

const PANEL_TITLE_TOP_PX: u32 = 6;
const PANEL_MARGIN_PX: u32 = 8;
const PANEL_Y_LABEL_PX: u32 = 75;
/// Smallest y span of a panel (its unit: m, N).
const PANEL_MIN_SPAN: f64 = 0.01;
/// Legend rows and characters at the 12 px legend font, measured on our renders.
const LEGEND_ROW_PX: f64 = 17.0;
const LEGEND_CHAR_PX: f64 = 6.5;

/// The top of a panel's y range such that no line runs under its upper-right legend: only the
/// points in the legend's time span count, and at most 60 % of the height goes to the legend.
fn legend_headroom(
    lines: &[Line],
    (w_px, h_px): (u32, u32),
    x_label_px: u32,
    (t0, t1): (f64, f64),
    (bottom, top): (f64, f64),
) -> f64 {
    let labels: Vec<&String> = lines.iter().filter_map(|l| l.label.as_ref()).collect();
    if labels.is_empty() {
        return top;
    }
    let plot_w = f64::from(w_px) - f64::from(2 * PANEL_MARGIN_PX + PANEL_Y_LABEL_PX);
    let plot_h = f64::from(h_px) - f64::from(2 * PANEL_MARGIN_PX + x_label_px);
    if plot_w <= 0.0 || plot_h <= 0.0 {
        return top;
    }
    let chars = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0);
    let legend_w = LEGEND_CHAR_PX * chars as f64 + 60.0;
    let legend_h = LEGEND_ROW_PX * labels.len() as f64 + 20.0;
    let t_cut = t1 - (legend_w / plot_w).min(1.0) * (t1 - t0);
    let under = lines
        .iter()
        .flat_map(|l| l.points.iter())
        .filter(|p| p.1.is_finite())
        // Dense samples, and a reference line's end point lies at t1: points suffice.
        .filter(|p| p.0 >= t_cut)
        .map(|p| p.1)
        .fold(f64::NEG_INFINITY, f64::max);
    if !under.is_finite() {
        return top;
    }
    let f = (legend_h / plot_h).min(0.6);
    if (under - bottom) / (top - bottom) <= 1.0 - f {
        return top;
    }
    bottom + (under - bottom) / (1.0 - f)
}

/// Draw stacked time-series panels (one per entry of `panels`: y label and lines).
pub(crate) fn panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    t_range: (f64, f64),
    panels: Vec<(String, Vec<Line>)>,
) -> Result<(), String> {
    // A few pixels above the title, so that its ascenders are not cut by the image edge.
    let titled = root
        .margin(PANEL_TITLE_TOP_PX, 0, 0, 0)
        .titled(title, (FONT, 22))
        .d()?;
    let areas = titled.split_evenly((panels.len().max(1), 1));
    let last = panels.len().saturating_sub(1);
    for (k, ((ylabel, lines), area)) in panels.into_iter().zip(areas.iter()).enumerate() {
        let (mut lo, mut hi) = lines
            .iter()
            .flat_map(|l| l.points.iter())
            .filter(|p| p.1.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p.1), hi.max(p.1))
            });
        if !lo.is_finite() {
            (lo, hi) = (-1.0, 1.0);
        }
        // A flat signal (e_z of a planar run) gets a readable axis instead of repeated "0.0".
        if hi - lo < PANEL_MIN_SPAN {
            let c = 0.5 * (lo + hi);
            (lo, hi) = (c - 0.5 * PANEL_MIN_SPAN, c + 0.5 * PANEL_MIN_SPAN);
        }
        let pad = 0.08 * (hi - lo);
        let (t0, t1) = (t_range.0, t_range.1.max(t_range.0 + 1e-6));
        let x_label_px = if k == last { 40 } else { 22 };
        let (bottom, mut top) = (lo - pad, hi + pad);
        if k == 0 {
            top = legend_headroom(
                &lines,
                area.dim_in_pixel(),
                x_label_px,
                (t0, t1),
                (bottom, top),
            );
        }
        let mut chart = ChartBuilder::on(area)
            .margin(PANEL_MARGIN_PX)
            .x_label_area_size(x_label_px)
            .y_label_area_size(PANEL_Y_LABEL_PX)
            .build_cartesian_2d(t0..t1, bottom..top)
            .d()?;
        let mut mesh = chart.configure_mesh();
        mesh.y_desc(ylabel.as_str())
            .x_label_formatter(&crate::plot::tick)
            .y_label_formatter(&crate::plot::tick)
            .label_style((FONT, 13))
            .light_line_style(RGBColor(235, 235, 235));
        if k == last {
            mesh.x_desc("t (s)");
        }
        mesh.draw().d()?;
        let mut any_label = false;
        for l in lines {
            let style = l.color.stroke_width(l.width);
            let c = l.color;
            if l.dashed {
                let s = chart
                    .draw_series(DashedLineSeries::new(l.points, 6, 4, style))
                    .d()?;
                if let Some(label) = l.label {
                    any_label = true;
                    s.label(label).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 8, y)], c.stroke_width(2))
                    });
                }
            } else {
                let s = chart.draw_series(LineSeries::new(l.points, style)).d()?;
                if let Some(label) = l.label {
                    any_label = true;
                    s.label(label).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                    });
                }
            }
        }
        // One legend, on the top panel: the lines are the same in every panel.
        if any_label && k == 0 {
            draw_legend(&mut chart, 12)?;
        }
    }
    Ok(())
}

pub(super) fn hline(t: (f64, f64), y: f64, label: Option<String>, color: RGBColor) -> Line {
    Line {
        label,
        color,
        dashed: true,
        width: 1,
        points: vec![(t.0, y), (t.1, y)],
    }
}

pub(super) fn per_axis_robot_lines(
    data: &RunData,
    value: impl Fn(&[Sample], usize) -> Option<f64>,
) -> Vec<Line> {
    data.robots()
        .map(|t| Line {
            label: Some(t.id.clone()),
            color: robot_color(t.index),
            dashed: false,
            width: 2,
            points: (0..t.samples.len())
                .filter_map(|i| value(&t.samples, i).map(|v| (t.samples[i].t_s, v)))
                .filter(|p| p.1.is_finite())
                .collect(),
        })
        .collect()
}

/// One panel per axis (y label `<symbol>_<axis> (<unit>)`) with the robots' lines and, if given,
/// the dashed bounds `(min, max)`; `value(samples, i, axis)` is the signal of sample `i`.
pub(super) fn axis_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &RunData,
    what: &str,
    (symbol, unit): (&str, &str),
    bounds: Option<(&[f64; 3], &[f64; 3])>,
    value: impl Fn(&[Sample], usize, usize) -> Option<f64>,
) -> Result<(), String> {
    let tr = data.time_range_s();
    let p = (0..3)
        .map(|a| {
            let mut lines = per_axis_robot_lines(data, |s, i| value(s, i, a));
            if let Some((min, max)) = bounds {
                lines.push(hline(tr, max[a], Some("bounds".into()), BLACK));
                lines.push(hline(tr, min[a], None, BLACK));
            }
            (format!("{symbol}_{} ({unit})", AXES[a]), lines)
        })
        .collect();
    panels(
        root,
        &format!("{}: {what}", data.model.scenario().name),
        tr,
        p,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use plotters::style::BLACK;

    fn flat(label: Option<&str>, y: f64) -> Line {
        Line {
            label: label.map(str::to_string),
            color: BLACK,
            dashed: false,
            width: 1,
            points: (0..=100).map(|k| (f64::from(k), y)).collect(),
        }
    }

    #[test]
    fn legend_headroom_lifts_the_top_only_when_a_line_runs_under_the_legend() {
        let px = (1000, 300);
        // A line at the top under a labelled legend: the top rises so it clears the legend.
        let top = legend_headroom(&[flat(Some("a"), 1.0)], px, 40, (0.0, 100.0), (0.0, 1.0));
        assert!(top > 1.0);
        let plot_h = 300.0 - f64::from(2 * PANEL_MARGIN_PX + 40);
        let legend_h = LEGEND_ROW_PX + 20.0;
        approx::assert_relative_eq!(1.0 / top, 1.0 - legend_h / plot_h, epsilon = 1e-12);
        // No labels, or the line low enough: unchanged.
        assert_eq!(
            legend_headroom(&[flat(None, 1.0)], px, 40, (0.0, 100.0), (0.0, 1.0)),
            1.0
        );
        let lines = [flat(Some("a"), 0.2), flat(None, 0.0)];
        assert_eq!(
            legend_headroom(&lines, px, 40, (0.0, 100.0), (0.0, 1.0)),
            1.0
        );
    }
}
