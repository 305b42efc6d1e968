//! The figures (SPEC §8; the paper's Fig 7, 10b, 11–20), one file per family: the plan view
//! (`plan`), pair distances (`distances`), control inputs and increments (`inputs`), tracking
//! errors (`tracking`), the estimate errors (`estimates`), the current field (`currents`) and the variant overlays (`variants`).
//! This module holds what they share: the palette, the plan-view helpers (extent, chart, shapes,
//! legend); `panels` the stacked time-series panels.

/// Declares a figure over borrowed data: its struct (one field) and its [`Figure`] impl, with
/// `name` the file stem under `plots/`, `size` its size in pixels, and `caption` and `draw`
/// written like closures over the field's value (`draw` also gets the drawing area).
///
/// [`Figure`]: crate::plot::Figure
macro_rules! figure {
    (
        $(#[$doc:meta])*
        $vis:vis struct $name:ident<'a> {
            $field:ident: &'a $ty:ty $(,)?
        }
        name: $stem:literal,
        size: $size:expr,
        caption: |$cap:pat_param| $caption:expr,
        draw: |$arg:pat_param, $root:ident| $draw:block $(,)?
    ) => {
        $(#[$doc])*
        $vis struct $name<'a> {
            pub $field: &'a $ty,
        }

        impl $crate::plot::Figure for $name<'_> {
            fn name(&self) -> String {
                $stem.to_string()
            }
            fn caption(&self) -> String {
                let $cap = self.$field;
                String::from($caption)
            }
            fn size_px(&self) -> (u32, u32) {
                $size
            }
            fn draw<DB: ::plotters::prelude::DrawingBackend>(
                &self,
                $root: &::plotters::prelude::DrawingArea<DB, ::plotters::coord::Shift>,
            ) -> Result<(), String> {
                let $arg = self.$field;
                $draw
            }
        }
    };
}

mod currents;
mod distances;
mod estimates;
mod inputs;
mod panels;
mod plan;
mod tracking;
mod variants;

pub(crate) use currents::CurrentArrows;
pub(crate) use distances::Distances;
pub(crate) use estimates::EstimateErrors;
pub(crate) use inputs::{Increments, Inputs};
pub(crate) use plan::TopDown;
pub(crate) use tracking::Tracking;
pub(crate) use variants::{VariantsDistances, VariantsInputs, VariantsTopDown, VariantsTracking};

use nalgebra::Vector3;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::data::{RunData, Track};
use super::{DrawCtx, FONT};
use crate::planning::Reference;

/// Size of the plan views, px.
const PLAN_W: u32 = 1000;
const PLAN_H: u32 = 760;
/// Size of the time-series figures, px.
const SERIES_W: u32 = 1000;
const SERIES_H: u32 = 760;
const AXES: [&str; 3] = ["x", "y", "z"];

/// Robot colours (colour-blind-safe-ish tableau order).
pub(crate) const ROBOT_COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];
/// Obstacle colour.
pub(crate) const OBSTACLE_COLOR: RGBColor = RGBColor(60, 60, 60);

pub(crate) fn robot_color(i: usize) -> RGBColor {
    ROBOT_COLORS[i % ROBOT_COLORS.len()]
}

/// A track's colour: its robot's, or the obstacle colour.
pub(crate) fn track_color(t: &Track) -> RGBColor {
    if t.robot {
        robot_color(t.index)
    } else {
        OBSTACLE_COLOR
    }
}

/// Variant overlays: one colour per variant.
fn variant_color(k: usize) -> RGBColor {
    ROBOT_COLORS[k % ROBOT_COLORS.len()]
}

/// Plan-view extent (x0, x1, y0, y1) of the pool, or of everything drawn in open water.
pub(crate) fn plan_extent(data: &RunData) -> (f64, f64, f64, f64) {
    if let Some(b) = data.model.scenario().pool.bounds() {
        return (0.0, b.length_m, 0.0, b.width_m);
    }
    let mut x0 = f64::INFINITY;
    let mut x1 = f64::NEG_INFINITY;
    let mut y0 = f64::INFINITY;
    let mut y1 = f64::NEG_INFINITY;
    let mut add = |p: &Vector3<f64>, r: f64| {
        x0 = x0.min(p.x - r);
        x1 = x1.max(p.x + r);
        y0 = y0.min(p.y - r);
        y1 = y1.max(p.y + r);
    };
    for t in &data.tracks {
        for s in &t.samples {
            add(&s.position_m, t.avoidance_radius_m);
        }
    }
    for path in desired_paths(data) {
        for p in path {
            add(&Vector3::new(p.0, p.1, 0.0), 0.0);
        }
    }
    if !x0.is_finite() {
        return (-1.0, 1.0, -1.0, 1.0);
    }
    let pad = 0.05 * (x1 - x0).max(y1 - y0).max(0.5);
    (x0 - pad, x1 + pad, y0 - pad, y1 + pad)
}

/// Grow `(x0, x1, y0, y1)` so that one metre is as long on x as on y in a `w × h` plot area.
pub(crate) fn equal_aspect(e: (f64, f64, f64, f64), w: f64, h: f64) -> (f64, f64, f64, f64) {
    let (x0, x1, y0, y1) = e;
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let (mut dx, mut dy) = ((x1 - x0).max(1e-3), (y1 - y0).max(1e-3));
    if dx / dy > w / h {
        dy = dx * h / w;
    } else {
        dx = dy * w / h;
    }
    (cx - 0.5 * dx, cx + 0.5 * dx, cy - 0.5 * dy, cy + 0.5 * dy)
}

/// The desired path of each robot in plan (the references of `Reference::for_model`).
pub(crate) fn desired_paths(data: &RunData) -> Vec<Vec<(f64, f64)>> {
    let refs = Reference::for_model(&data.model);
    let (t0, t1) = (0.0, data.model.scenario().duration_s.max(0.0));
    let n = 400;
    refs.iter()
        .map(|r| {
            (0..=n)
                .map(|k| {
                    let t = t0 + (t1 - t0) * k as f64 / n as f64;
                    let (p, _) = r.sample(t);
                    (p.x, p.y)
                })
                .collect()
        })
        .collect()
}

fn circle_pts(c: (f64, f64), r: f64) -> Vec<(f64, f64)> {
    circle_polygon(c, r, 48)
}

/// A closed polygon of `segments` sides approximating the circle of radius `r` about `c`.
pub(crate) fn circle_polygon(c: (f64, f64), r: f64, segments: u32) -> Vec<(f64, f64)> {
    (0..=segments)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / segments as f64;
            (c.0 + r * a.cos(), c.1 + r * a.sin())
        })
        .collect()
}

/// Sample indices of the instants at which bodies are drawn.
pub(crate) fn instants(n: usize, count: usize) -> Vec<usize> {
    if n == 0 {
        return Vec::new();
    }
    let count = count.max(2);
    let mut out: Vec<usize> = (0..count)
        .map(|k| ((n - 1) as f64 * k as f64 / (count - 1) as f64).round() as usize)
        .collect();
    out.dedup();
    out
}

/// Robot pairs joined by formation links: the formation's members in a ring (or all robots).
pub(crate) fn formation_links(data: &RunData) -> Vec<(usize, usize)> {
    let n = data.model.scenario().robots.len();
    let members: Vec<usize> = match &data.model.scenario().formation {
        Some(f) => f.members.clone().unwrap_or_else(|| (0..n).collect()),
        None => (0..n).collect(),
    };
    let m = members.len();
    match m {
        0 | 1 => Vec::new(),
        2 => vec![(members[0], members[1])],
        _ => (0..m).map(|k| (members[k], members[(k + 1) % m])).collect(),
    }
}

/// A chart with metres (or seconds) on both axes: the plan views and the time-series panels.
pub(crate) type PlanChart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// The plan positions (x, y) of `samples`.
pub(crate) fn plan_points(samples: &[super::data::Sample]) -> Vec<(f64, f64)> {
    samples
        .iter()
        .map(|s| (s.position_m.x, s.position_m.y))
        .collect()
}

/// How [`draw_shape`] draws its points.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Ink {
    /// A filled polygon.
    Fill,
    /// An open path.
    Stroke,
}

/// Draw the points `pts` on `chart` as a filled polygon or an open path.
pub(crate) fn draw_shape<DB: DrawingBackend>(
    ink: Ink,
    chart: &mut PlanChart<'_, DB>,
    pts: Vec<(f64, f64)>,
    style: ShapeStyle,
) -> Result<(), String> {
    match ink {
        Ink::Fill => chart.draw_series(std::iter::once(Polygon::new(pts, style))),
        Ink::Stroke => chart.draw_series(std::iter::once(PathElement::new(pts, style))),
    }
    .d()?;
    Ok(())
}

/// The pool wall (if the scenario has a pool), `width_px` wide.
pub(crate) fn draw_pool_wall<DB: DrawingBackend>(
    chart: &mut PlanChart<'_, DB>,
    data: &RunData,
    width_px: u32,
) -> Result<(), String> {
    match pool_outline(data) {
        Some(outline) => draw_shape(
            Ink::Stroke,
            chart,
            outline,
            RGBColor(0, 80, 160).stroke_width(width_px),
        ),
        None => Ok(()),
    }
}

/// The boxed series legend in the upper right corner, in a `font_px` font.
fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut PlanChart<'a, DB>,
    font_px: u32,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((FONT, font_px))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .d()
}

/// The full-size plan chart on `root` over `extent` (x0, x1, y0, y1), with its mesh drawn.
fn plan_chart<'a, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, Shift>,
    caption: String,
    (x0, x1, y0, y1): (f64, f64, f64, f64),
) -> Result<PlanChart<'a, DB>, String> {
    let mut chart = ChartBuilder::on(root)
        .caption(caption, (FONT, 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)
        .d()?;
    chart
        .configure_mesh()
        .x_label_formatter(&crate::plot::tick)
        .y_label_formatter(&crate::plot::tick)
        .x_desc("x (m)")
        .y_desc("y (m)")
        .label_style((FONT, 14))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .d()?;
    Ok(chart)
}

fn arrow<DB: DrawingBackend>(
    chart: &mut PlanChart<'_, DB>,
    from: (f64, f64),
    to: (f64, f64),
    style: ShapeStyle,
) -> Result<(), String> {
    let (dx, dy) = (to.0 - from.0, to.1 - from.1);
    let len = (dx * dx + dy * dy).sqrt();
    if len < 1e-9 {
        return Ok(());
    }
    let head = 0.3 * len;
    let (ux, uy) = (dx / len, dy / len);
    let back = (to.0 - head * ux, to.1 - head * uy);
    let side = (-uy * 0.5 * head, ux * 0.5 * head);
    draw_shape(Ink::Stroke, chart, vec![from, to], style)?;
    draw_shape(
        Ink::Fill,
        chart,
        vec![
            to,
            (back.0 + side.0, back.1 + side.1),
            (back.0 - side.0, back.1 - side.1),
        ],
        style.color.filled(),
    )
}

fn pool_outline(data: &RunData) -> Option<Vec<(f64, f64)>> {
    data.model.scenario().pool.bounds().map(|b| {
        vec![
            (0.0, 0.0),
            (b.length_m, 0.0),
            (b.length_m, b.width_m),
            (0.0, b.width_m),
            (0.0, 0.0),
        ]
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_aspect_gives_equal_metres_per_pixel() {
        let (x0, x1, y0, y1) = equal_aspect((0.0, 3.3, 0.0, 2.2), 900.0, 640.0);
        assert!(x0 <= 0.0 && x1 >= 3.3 && y0 <= 0.0 && y1 >= 2.2);
        approx::assert_relative_eq!((x1 - x0) / 900.0, (y1 - y0) / 640.0, epsilon = 1e-12);
    }

    #[test]
    fn instants_span_the_run_without_repeats() {
        assert_eq!(instants(10, 4), vec![0, 3, 6, 9]);
        assert_eq!(instants(2, 4), vec![0, 1]);
        assert!(instants(0, 4).is_empty());
    }
}
