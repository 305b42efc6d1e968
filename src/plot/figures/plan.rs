//! Fig 11–12, 14, 17, 20: the plan view of a run.

use plotters::prelude::*;

use super::{
    arrow, circle_pts, desired_paths, draw_legend, draw_shape, equal_aspect, formation_links,
    instants, plan_chart, plan_extent, plan_points, pool_outline, robot_color, track_color, Ink,
    PlanChart, PLAN_H, PLAN_W,
};
use crate::plot::data::{RunData, Track};
use crate::plot::{DrawCtx, FONT};

figure! {
    /// Fig 11–12, 14, 17, 20: the plan view.
    pub(crate) struct TopDown<'a> {
        data: &'a RunData,
    }
    name: "trajectories",
    size: (PLAN_W, PLAN_H),
    caption: |_| {
        "Top-down view: desired (dashed) and actual (solid) paths, obstacle paths, bodies at a few \
         instants with their collider discs, avoidance radii (dashed circles), velocity arrows \
         and formation links (grey)."
    },
    draw: |data, root| {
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
    },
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
