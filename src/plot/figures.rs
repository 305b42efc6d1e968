//! The figures (SPEC §8; the paper's Fig 7, 10b, 11–20).

use nalgebra::Vector3;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::data::{RunData, Track};
use super::{DrawCtx, Figure, FONT};
use crate::currents::{CurrentField, WakeSource};
use crate::planning::Reference;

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
        .x_desc("x (m)")
        .y_desc("y (m)")
        .label_style((FONT, 14))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .d()?;
    Ok(chart)
}

/// Draw body `t` at sample `k` onto a plan chart: collider disc, avoidance circle, velocity arrow.
fn draw_body<DB: DrawingBackend>(
    chart: &mut PlanChart<'_, DB>,
    t: &Track,
    k: usize,
    color: RGBColor,
    arrow_s: f64,
) -> Result<(), String> {
    let Some(s) = t.samples.get(k) else {
        return Ok(());
    };
    let c = (s.position_m.x, s.position_m.y);
    draw_shape(
        Ink::Fill,
        chart,
        circle_pts(c, t.radius_m),
        color.mix(0.35).filled(),
    )?;
    draw_shape(
        Ink::Stroke,
        chart,
        circle_pts(c, t.radius_m),
        color.stroke_width(1),
    )?;
    chart
        .draw_series(DashedLineSeries::new(
            circle_pts(c, t.avoidance_radius_m),
            4,
            3,
            color.mix(0.7).stroke_width(1),
        ))
        .d()?;
    let v = s.velocity_mps;
    let tip = (c.0 + arrow_s * v.x, c.1 + arrow_s * v.y);
    arrow(chart, c, tip, color.stroke_width(2))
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

/// Seconds of velocity an arrow shows so that the fastest body's arrow is `len_m` long.
fn arrow_scale(data: &RunData, len_m: f64) -> f64 {
    let vmax = data
        .tracks
        .iter()
        .flat_map(|t| t.samples.iter())
        .map(|s| (s.velocity_mps.x.powi(2) + s.velocity_mps.y.powi(2)).sqrt())
        .fold(0.0, f64::max);
    if vmax > 1e-9 {
        len_m / vmax
    } else {
        0.0
    }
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

/// Fig 11–12, 14, 17, 20: the plan view.
pub(crate) struct TopDown<'a> {
    pub data: &'a RunData,
}

const PLAN_W: u32 = 1000;
const PLAN_H: u32 = 760;

impl Figure for TopDown<'_> {
    fn name(&self) -> String {
        "trajectories".to_string()
    }
    fn caption(&self) -> String {
        "Top-down view: desired (dashed) and actual (solid) paths, obstacle paths, bodies at a few \
         instants with their collider discs, avoidance radii (dashed circles), velocity arrows \
         and formation links (grey)."
            .to_string()
    }
    fn size_px(&self) -> (u32, u32) {
        (PLAN_W, PLAN_H)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let data = self.data;
        let (x0, x1, y0, y1) = equal_aspect(
            plan_extent(data),
            f64::from(PLAN_W - 100),
            f64::from(PLAN_H - 120),
        );
        let mut chart = plan_chart(
            root,
            format!("{}: trajectories (top view)", data.model.scenario().name),
            (x0, x1, y0, y1),
        )?;
        if let Some(outline) = pool_outline(data) {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    outline,
                    RGBColor(0, 80, 160).stroke_width(3),
                )))
                .d()?
                .label("pool wall")
                .legend(|(x, y)| {
                    PathElement::new(
                        vec![(x, y), (x + 20, y)],
                        RGBColor(0, 80, 160).stroke_width(3),
                    )
                });
        }
        for (i, path) in desired_paths(data).into_iter().enumerate() {
            let c = robot_color(i);
            chart
                .draw_series(DashedLineSeries::new(
                    path,
                    8,
                    5,
                    c.mix(0.8).stroke_width(2),
                ))
                .d()?;
        }
        let n = data.steps();
        for t in &data.tracks {
            let c = track_color(t);
            let pts = plan_points(&t.samples);
            let width = if t.robot { 2 } else { 1 };
            chart
                .draw_series(LineSeries::new(pts, c.stroke_width(width)))
                .d()?
                .label(if t.robot {
                    format!("{} (actual; desired dashed)", t.id)
                } else {
                    format!("{} path", t.id)
                })
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
        let arrow_s = arrow_scale(data, 0.12 * (x1 - x0).min(y1 - y0));
        let links = formation_links(data);
        for &k in &instants(n, 4) {
            for &(a, b) in &links {
                let (Some(sa), Some(sb)) = (
                    data.tracks.get(a).and_then(|t| t.samples.get(k)),
                    data.tracks.get(b).and_then(|t| t.samples.get(k)),
                ) else {
                    continue;
                };
                draw_shape(
                    Ink::Stroke,
                    &mut chart,
                    vec![
                        (sa.position_m.x, sa.position_m.y),
                        (sb.position_m.x, sb.position_m.y),
                    ],
                    RGBColor(120, 120, 120).stroke_width(1),
                )?;
            }
            for t in &data.tracks {
                draw_body(&mut chart, t, k, track_color(t), arrow_s)?;
            }
            if let Some(s) = data.tracks.first().and_then(|t| t.samples.get(k)) {
                let r = data.tracks[0].avoidance_radius_m;
                chart
                    .draw_series(std::iter::once(Text::new(
                        format!("t={:.0}s", s.t_s),
                        (s.position_m.x + 0.7 * r, s.position_m.y + 0.7 * r),
                        (FONT, 13).into_font().color(&BLACK),
                    )))
                    .d()?;
            }
        }
        draw_legend(&mut chart, 13)
    }
}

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

fn hline(t: (f64, f64), y: f64, label: Option<String>, color: RGBColor) -> Line {
    Line {
        label,
        color,
        dashed: true,
        width: 1,
        points: vec![(t.0, y), (t.1, y)],
    }
}

const SERIES_W: u32 = 1000;
const SERIES_H: u32 = 760;
const AXES: [&str; 3] = ["x", "y", "z"];

/// Fig 10b, 15, 18: distances between robot–obstacle and robot–robot pairs.
pub(crate) struct Distances<'a> {
    pub data: &'a RunData,
}

/// One line per pair: a robot–obstacle pair in the robot's colour (solid for the robot's first
/// obstacle, dashed and darker for the others), robot–robot pairs in the colours after the
/// robots' own; with the safe (avoidance-radius) and contact (collider-radius) sums.
fn pair_distance_lines(data: &RunData, width: u32) -> Vec<(String, Line, f64, f64)> {
    let n = data.steps();
    let robots = data.robots().count();
    let mut robot_pairs = 0;
    let first_obstacle = data.tracks.iter().find(|t| !t.robot).map(|t| t.index);
    data.pairs()
        .into_iter()
        .map(|(a, b)| {
            let (ta, tb) = (&data.tracks[a], &data.tracks[b]);
            let points = (0..n)
                .map(|i| {
                    let (sa, sb) = (&ta.samples[i], &tb.samples[i]);
                    (sa.t_s, (sa.position_m - sb.position_m).norm())
                })
                .collect();
            let name = format!("{} – {}", ta.id, tb.id);
            let (color, dashed) = if tb.robot {
                robot_pairs += 1;
                (robot_color(robots + robot_pairs - 1), false)
            } else if Some(tb.index) == first_obstacle {
                (robot_color(ta.index), false)
            } else {
                let RGBColor(r, g, b) = robot_color(ta.index);
                let dark = |c: u8| (f64::from(c) * 0.6) as u8;
                (RGBColor(dark(r), dark(g), dark(b)), true)
            };
            (
                name.clone(),
                Line {
                    label: Some(name),
                    color,
                    dashed,
                    width,
                    points,
                },
                ta.avoidance_radius_m + tb.avoidance_radius_m,
                ta.radius_m + tb.radius_m,
            )
        })
        .collect()
}

impl Figure for Distances<'_> {
    fn name(&self) -> String {
        "distances".to_string()
    }
    fn caption(&self) -> String {
        "Centre distances of every robot–obstacle and robot–robot pair; dashed: the sum of the \
         avoidance radii (the safe distance), dotted grey: the sum of the collider radii (contact)."
            .to_string()
    }
    fn size_px(&self) -> (u32, u32) {
        (SERIES_W, 520)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let data = self.data;
        let tr = data.time_range_s();
        let mut lines = Vec::new();
        // One reference line per distinct sum, not one per pair (they repeat).
        let mut safes: Vec<f64> = Vec::new();
        let mut contacts: Vec<f64> = Vec::new();
        let add = |v: &mut Vec<f64>, x: f64| {
            if !v.iter().any(|y| (y - x).abs() < 5e-4) {
                v.push(x);
            }
        };
        for (_, line, safe, contact) in pair_distance_lines(data, 2) {
            add(&mut safes, safe);
            add(&mut contacts, contact);
            lines.push(line);
        }
        safes.sort_by(f64::total_cmp);
        for safe in safes {
            lines.push(hline(
                tr,
                safe,
                Some(format!("safe {safe:.2} m")),
                RGBColor(70, 70, 70),
            ));
        }
        for contact in contacts {
            lines.push(hline(tr, contact, None, RGBColor(160, 160, 160)));
        }
        panels(
            root,
            &format!("{}: pair distances", data.model.scenario().name),
            tr,
            vec![("distance (m)".to_string(), lines)],
        )
    }
}

fn per_axis_robot_lines(
    data: &RunData,
    value: impl Fn(&[super::data::Sample], usize) -> Option<f64>,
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
fn axis_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &RunData,
    what: &str,
    (symbol, unit): (&str, &str),
    bounds: Option<(&[f64; 3], &[f64; 3])>,
    value: impl Fn(&[super::data::Sample], usize, usize) -> Option<f64>,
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

/// Fig 16, 19: control inputs τ per axis with their bounds.
pub(crate) struct Inputs<'a> {
    pub data: &'a RunData,
}

impl Figure for Inputs<'_> {
    fn name(&self) -> String {
        "control_inputs".to_string()
    }
    fn caption(&self) -> String {
        "Commanded forces τ per axis and robot; dashed: the controller's bounds τ_min, τ_max."
            .to_string()
    }
    fn size_px(&self) -> (u32, u32) {
        (SERIES_W, SERIES_H)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let c = &self.data.model.scenario().controller;
        axis_panels(
            root,
            self.data,
            "control inputs",
            ("τ", "N"),
            Some((&c.tau_min_n, &c.tau_max_n)),
            |s, i, a| s[i].force_n.map(|f| f[a]),
        )
    }
}

/// Fig 16, 19: control increments Δτ per axis with their bounds.
pub(crate) struct Increments<'a> {
    pub data: &'a RunData,
}

impl Figure for Increments<'_> {
    fn name(&self) -> String {
        "control_increments".to_string()
    }
    fn caption(&self) -> String {
        let every = self.data.model.scenario().outputs.trajectory_every.max(1);
        let note = if every > 1 {
            format!(" (rows are {every} control steps apart, so Δτ spans {every} steps)")
        } else {
            String::new()
        };
        format!(
            "Increments Δτ between consecutive trajectory rows per axis and robot{note}; dashed: \
             the bounds Δτ_min, Δτ_max."
        )
    }
    fn size_px(&self) -> (u32, u32) {
        (SERIES_W, SERIES_H)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let c = &self.data.model.scenario().controller;
        axis_panels(
            root,
            self.data,
            "control increments",
            ("Δτ", "N"),
            Some((&c.dtau_min_n, &c.dtau_max_n)),
            |s, i, a| {
                if i == 0 {
                    return None;
                }
                match (s[i].force_n, s[i - 1].force_n) {
                    (Some(f), Some(g)) => Some(f[a] - g[a]),
                    _ => None,
                }
            },
        )
    }
}

/// Fig 7: tracking errors per axis.
pub(crate) struct Tracking<'a> {
    pub data: &'a RunData,
}

impl Figure for Tracking<'_> {
    fn name(&self) -> String {
        "tracking_errors".to_string()
    }
    fn caption(&self) -> String {
        "Tracking errors p − p_ref per axis and robot.".to_string()
    }
    fn size_px(&self) -> (u32, u32) {
        (SERIES_W, SERIES_H)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        axis_panels(
            root,
            self.data,
            "tracking errors",
            ("e", "m"),
            None,
            |s, i, a| s[i].reference_m.map(|r| s[i].position_m[a] - r[a]),
        )
    }
}

/// The current field over the pool at a few instants, re-simulated from the resolved scenario
/// with the robots' recorded trajectories as wake sources.
pub(crate) struct CurrentArrows<'a> {
    data: &'a RunData,
    /// (t_s, grid points with their plan velocity) per instant.
    frames: Vec<(f64, Vec<GridArrow>)>,
    active: bool,
}

const GRID: usize = 14;

/// A grid point in plan and the plan velocity of the water there.
type GridArrow = ((f64, f64), (f64, f64));

impl<'a> CurrentArrows<'a> {
    /// Re-simulate the field along the recorded run and sample it on a grid at 4 instants.
    pub fn new(data: &'a RunData) -> Self {
        let s = data.model.scenario();
        let mut field = CurrentField::new(&s.currents, s.pool.bounds(), s.seed);
        let active = field.is_active();
        let n = data.steps();
        let wanted = instants(n, 4);
        let (x0, x1, y0, y1) = plan_extent(data);
        let robots: Vec<&Track> = data.robots().collect();
        let z = {
            let zs: Vec<f64> = robots
                .iter()
                .filter_map(|t| t.samples.first())
                .map(|s| s.position_m.z)
                .collect();
            if zs.is_empty() {
                -0.3
            } else {
                zs.iter().sum::<f64>() / zs.len() as f64
            }
        };
        let mut frames = Vec::new();
        let mut t_prev = 0.0;
        for k in 0..n {
            let t_k = robots
                .first()
                .and_then(|t| t.samples.get(k))
                .map_or(0.0, |s| s.t_s);
            let sources: Vec<WakeSource> = robots
                .iter()
                .filter_map(|t| t.samples.get(k))
                .map(|s| WakeSource {
                    position_m: s.position_m,
                    velocity_mps: s.velocity_mps,
                })
                .collect();
            // Advance in physics-sized substeps so the wake history is as dense as in the run.
            let dt = (t_k - t_prev).max(0.0);
            let sub = ((dt / s.physics_dt_s.max(1e-4)).ceil() as usize).clamp(1, 50);
            for j in 0..sub {
                field.advance(
                    t_prev + dt * j as f64 / sub as f64,
                    dt / sub as f64,
                    &sources,
                );
            }
            t_prev = t_k;
            if wanted.contains(&k) {
                let mut pts = Vec::new();
                for gx in 0..GRID {
                    for gy in 0..GRID {
                        let p = Vector3::new(
                            x0 + (x1 - x0) * (gx as f64 + 0.5) / GRID as f64,
                            y0 + (y1 - y0) * (gy as f64 + 0.5) / GRID as f64,
                            z,
                        );
                        let u = field.sample(&p, t_k, None);
                        pts.push(((p.x, p.y), (u.x, u.y)));
                    }
                }
                frames.push((t_k, pts));
            }
        }
        Self {
            data,
            frames,
            active,
        }
    }
}

impl Figure for CurrentArrows<'_> {
    fn name(&self) -> String {
        "current_field".to_string()
    }
    fn caption(&self) -> String {
        if self.active {
            "Disturbance current in the robots' plane at four instants, re-simulated from the \
             scenario with the robots' recorded motion as wake sources; arrows share one scale \
             (the longest is the largest speed over the panels); robots shown as discs."
                .to_string()
        } else {
            "Disturbance current: none in this scenario (all terms off).".to_string()
        }
    }
    fn size_px(&self) -> (u32, u32) {
        (1000, 760)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let data = self.data;
        let umax = self
            .frames
            .iter()
            .flat_map(|f| f.1.iter())
            .map(|(_, u)| (u.0 * u.0 + u.1 * u.1).sqrt())
            .fold(0.0, f64::max);
        let title = format!(
            "{}: current field (max {:.1} mm/s)",
            data.model.scenario().name,
            1000.0 * umax
        );
        let titled = root.titled(&title, (FONT, 22)).d()?;
        let areas = titled.split_evenly((2, 2));
        let ext = plan_extent(data);
        let (x0, x1, y0, y1) = equal_aspect(ext, 420.0, 300.0);
        let cell = ((ext.1 - ext.0) / GRID as f64).min((ext.3 - ext.2) / GRID as f64);
        let scale = if umax > 1e-12 { 0.9 * cell / umax } else { 0.0 };
        let robots: Vec<&Track> = data.robots().collect();
        for (area, (t_s, pts)) in areas.iter().zip(&self.frames) {
            let mut chart = ChartBuilder::on(area)
                .caption(format!("t = {t_s:.1} s"), (FONT, 16))
                .margin(8)
                .x_label_area_size(30)
                .y_label_area_size(45)
                .build_cartesian_2d(x0..x1, y0..y1)
                .d()?;
            chart
                .configure_mesh()
                .label_style((FONT, 12))
                .light_line_style(RGBColor(240, 240, 240))
                .draw()
                .d()?;
            draw_pool_wall(&mut chart, data, 2)?;
            for &(p, u) in pts {
                let speed = (u.0 * u.0 + u.1 * u.1).sqrt();
                if speed * scale < 1e-4 {
                    continue;
                }
                // Colour from light to dark blue with speed.
                let f = if umax > 0.0 { speed / umax } else { 0.0 };
                let c = RGBColor(
                    (160.0 * (1.0 - f)) as u8,
                    (160.0 * (1.0 - f) + 40.0) as u8,
                    (200.0 + 55.0 * f) as u8,
                );
                arrow(
                    &mut chart,
                    p,
                    (p.0 + scale * u.0, p.1 + scale * u.1),
                    c.stroke_width(1),
                )?;
            }
            let k = data
                .tracks
                .first()
                .and_then(|t| t.samples.iter().position(|s| s.t_s >= *t_s - 1e-9))
                .unwrap_or(0);
            let discs = robots
                .iter()
                .map(|t| (*t, robot_color(t.index).mix(0.5)))
                .chain(data.obstacles().map(|t| (t, OBSTACLE_COLOR.mix(0.4))));
            for (t, fill) in discs {
                if let Some(s) = t.samples.get(k) {
                    let c = (s.position_m.x, s.position_m.y);
                    draw_shape(
                        Ink::Fill,
                        &mut chart,
                        circle_pts(c, t.radius_m),
                        fill.filled(),
                    )?;
                }
            }
        }
        if !self.active {
            root.draw(&Text::new(
                "no currents in this scenario",
                (380, 380),
                (FONT, 24).into_font().color(&RED),
            ))
            .d()?;
        }
        Ok(())
    }
}

/// Variant overlays: one colour per variant.
fn variant_color(k: usize) -> RGBColor {
    ROBOT_COLORS[k % ROBOT_COLORS.len()]
}

/// The base scenario's name (a variant's scenario is named `<base>-<variant>`).
fn base_name(runs: &[(String, RunData)]) -> String {
    runs.first().map_or_else(String::new, |(v, d)| {
        let name = d.model.name();
        name.strip_suffix(&format!("-{v}"))
            .unwrap_or(name)
            .to_string()
    })
}

/// Overlay of the variants' plan views.
pub(crate) struct VariantsTopDown<'a> {
    pub runs: &'a [(String, RunData)],
}

impl Figure for VariantsTopDown<'_> {
    fn name(&self) -> String {
        "variants_trajectories".to_string()
    }
    fn caption(&self) -> String {
        "Variants overlaid (top view): one colour per variant, robots solid, obstacles thin, the \
         desired paths dashed black."
            .to_string()
    }
    fn size_px(&self) -> (u32, u32) {
        (PLAN_W, PLAN_H)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let Some((_, first)) = self.runs.first() else {
            return Ok(());
        };
        let mut e = plan_extent(first);
        for (_, d) in self.runs {
            let f = plan_extent(d);
            e = (e.0.min(f.0), e.1.max(f.1), e.2.min(f.2), e.3.max(f.3));
        }
        let (x0, x1, y0, y1) = equal_aspect(e, f64::from(PLAN_W - 100), f64::from(PLAN_H - 120));
        let mut chart = plan_chart(
            root,
            format!("{}: variants (top view)", base_name(self.runs)),
            (x0, x1, y0, y1),
        )?;
        draw_pool_wall(&mut chart, first, 3)?;
        for path in desired_paths(first) {
            chart
                .draw_series(DashedLineSeries::new(path, 8, 5, BLACK.stroke_width(1)))
                .d()?;
        }
        for (k, (name, d)) in self.runs.iter().enumerate() {
            let c = variant_color(k);
            for (j, t) in d.tracks.iter().enumerate() {
                let pts = plan_points(&t.samples);
                let style = if t.robot {
                    c.stroke_width(2)
                } else {
                    c.mix(0.6).stroke_width(1)
                };
                let s = chart.draw_series(LineSeries::new(pts, style)).d()?;
                if j == 0 {
                    s.label(name.clone()).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                    });
                }
                if let Some(last) = t.samples.last() {
                    let p = (last.position_m.x, last.position_m.y);
                    draw_shape(
                        Ink::Stroke,
                        &mut chart,
                        circle_pts(p, t.radius_m),
                        c.stroke_width(1),
                    )?;
                }
            }
        }
        draw_legend(&mut chart, 14)
    }
}

/// Overlay of the variants' minimum pair distances.
pub(crate) struct VariantsDistances<'a> {
    pub runs: &'a [(String, RunData)],
}

fn runs_time_range(runs: &[(String, RunData)]) -> (f64, f64) {
    runs.iter()
        .map(|(_, d)| d.time_range_s())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |a, b| {
            (a.0.min(b.0), a.1.max(b.1))
        })
}

impl Figure for VariantsDistances<'_> {
    fn name(&self) -> String {
        "variants_distances".to_string()
    }
    fn caption(&self) -> String {
        "Variants overlaid: the distance of every pair (one colour per variant, one panel per \
         pair); dashed: the safe distance (sum of avoidance radii)."
            .to_string()
    }
    fn size_px(&self) -> (u32, u32) {
        (SERIES_W, SERIES_H)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let tr = runs_time_range(self.runs);
        let Some((_, first)) = self.runs.first() else {
            return Ok(());
        };
        let names: Vec<String> = pair_distance_lines(first, 2)
            .into_iter()
            .map(|p| p.0)
            .take(4)
            .collect();
        let mut p = Vec::new();
        for (pi, pname) in names.iter().enumerate() {
            let mut lines = Vec::new();
            let mut safe = None;
            for (k, (vname, d)) in self.runs.iter().enumerate() {
                if let Some((_, mut l, s, _)) = pair_distance_lines(d, 2).into_iter().nth(pi) {
                    l.color = variant_color(k);
                    l.dashed = false;
                    l.label = (pi == 0).then(|| vname.clone());
                    lines.push(l);
                    safe = Some(s);
                }
            }
            if let Some(s) = safe {
                lines.push(hline(tr, s, None, BLACK));
            }
            p.push((format!("{pname} (m)"), lines));
        }
        panels(
            root,
            &format!("{}: variants, pair distances", base_name(self.runs)),
            tr,
            p,
        )
    }
}

/// Overlay of the variants' tracking-error norms per robot.
pub(crate) struct VariantsTracking<'a> {
    pub runs: &'a [(String, RunData)],
}

impl Figure for VariantsTracking<'_> {
    fn name(&self) -> String {
        "variants_tracking_errors".to_string()
    }
    fn caption(&self) -> String {
        "Variants overlaid: tracking-error norm |p − p_ref| per robot (one panel per robot, one \
         colour per variant)."
            .to_string()
    }
    fn size_px(&self) -> (u32, u32) {
        (SERIES_W, SERIES_H)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        variant_robot_panels(self.runs, root, "tracking error", "|e| (m)", |s| {
            s.reference_m.map(|r| (s.position_m - r).norm())
        })
    }
}

/// Overlay of the variants' control-input norms per robot.
pub(crate) struct VariantsInputs<'a> {
    pub runs: &'a [(String, RunData)],
}

impl Figure for VariantsInputs<'_> {
    fn name(&self) -> String {
        "variants_control_inputs".to_string()
    }
    fn caption(&self) -> String {
        "Variants overlaid: commanded-force norm |τ| per robot (one panel per robot, one colour \
         per variant)."
            .to_string()
    }
    fn size_px(&self) -> (u32, u32) {
        (SERIES_W, SERIES_H)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        variant_robot_panels(self.runs, root, "control inputs", "|τ| (N)", |s| {
            s.force_n.map(|f| f.norm())
        })
    }
}

fn variant_robot_panels<DB: DrawingBackend>(
    runs: &[(String, RunData)],
    root: &DrawingArea<DB, Shift>,
    what: &str,
    unit: &str,
    value: impl Fn(&super::data::Sample) -> Option<f64>,
) -> Result<(), String> {
    let tr = runs_time_range(runs);
    let Some((_, first)) = runs.first() else {
        return Ok(());
    };
    let robots = first.model.scenario().robots.len().min(4);
    let p = (0..robots)
        .map(|i| {
            let lines = runs
                .iter()
                .enumerate()
                .filter_map(|(k, (vname, d))| {
                    d.tracks.get(i).filter(|t| t.robot).map(|t| Line {
                        label: (i == 0).then(|| vname.clone()),
                        color: variant_color(k),
                        dashed: false,
                        width: 2,
                        points: t
                            .samples
                            .iter()
                            .filter_map(|s| value(s).map(|v| (s.t_s, v)))
                            .collect(),
                    })
                })
                .collect();
            (
                format!("{} {unit}", first.model.scenario().robot_id(i)),
                lines,
            )
        })
        .collect();
    panels(
        root,
        &format!("{}: variants, {what}", base_name(runs)),
        tr,
        p,
    )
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

    #[test]
    fn instants_span_the_run_without_repeats() {
        assert_eq!(instants(10, 4), vec![0, 3, 6, 9]);
        assert_eq!(instants(2, 4), vec![0, 1]);
        assert!(instants(0, 4).is_empty());
    }
}
