//! Fig 11(a): a 3-D view of a run whose robots move in depth (desired dashed, actual solid,
//! bodies as wire spheres of their avoidance radii at a few instants).

use plotters::prelude::*;

use super::{desired_paths_3d, instants, track_color, PLAN_H, PLAN_W};
use crate::plot::data::{RunData, Track};
use crate::plot::{DrawCtx, FONT};

/// Depth range under which a run counts as planar and gets no 3-D view, m.
const DEPTH_MOTION_M: f64 = 0.05;

/// True when the run's robots move in depth (a 3-D plan, or a depth range above a few cm).
pub(crate) fn has_depth_motion(data: &RunData) -> bool {
    if !data.model.controller().planar {
        return true;
    }
    data.robots().any(|t| {
        let (lo, hi) = t
            .samples
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| {
                (lo.min(s.position_m.z), hi.max(s.position_m.z))
            });
        hi - lo > DEPTH_MOTION_M
    })
}

/// World (x, y, z) to the chart's (x, z, y): plotters draws its second axis upwards.
fn to_chart(x: f64, y: f64, z: f64) -> (f64, f64, f64) {
    (x, z, y)
}

figure! {
    /// Fig 11(a): the 3-D view.
    pub(crate) struct Perspective<'a> {
        data: &'a RunData,
    }
    name: "trajectories_3d",
    size: (PLAN_W, PLAN_H),
    caption: |_| {
        "3-D view (depth up): desired (dashed) and actual (solid) paths, obstacle paths, and every \
         body at a few instants as a wire sphere of its avoidance radius."
    },
    draw: |data, root| {
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for t in &data.tracks {
            for s in &t.samples {
                for a in 0..3 {
                    lo[a] = lo[a].min(s.position_m[a] - t.avoidance_radius_m);
                    hi[a] = hi[a].max(s.position_m[a] + t.avoidance_radius_m);
                }
            }
        }
        if !lo[0].is_finite() {
            return Ok(());
        }
        let mut chart = ChartBuilder::on(root)
            .caption(
                format!("{}: trajectories (3-D view)", data.model.scenario().name),
                (FONT, 22),
            )
            .margin(20)
            .build_cartesian_3d(lo[0]..hi[0], lo[2]..hi[2], lo[1]..hi[1])
            .d()?;
        chart.with_projection(|mut p| {
            p.pitch = 0.45;
            p.yaw = 0.65;
            p.scale = 0.85;
            p.into_matrix()
        });
        chart
            .configure_axes()
            .label_style((FONT, 13))
            .light_grid_style(RGBColor(230, 230, 230))
            .max_light_lines(3)
            .draw()
            .d()?;
        for (i, path) in desired_paths_3d(data).into_iter().enumerate() {
            let c = super::robot_color(i).mix(0.7);
            // plotters has no dashed 3-D series: every other short segment.
            let pts: Vec<_> = path.iter().map(|p| to_chart(p.x, p.y, p.z)).collect();
            for seg in pts.chunks(4).step_by(2) {
                chart
                    .draw_series(std::iter::once(PathElement::new(seg.to_vec(), c.stroke_width(2))))
                    .d()?;
            }
        }
        for t in &data.tracks {
            let c = track_color(t);
            let pts = t
                .samples
                .iter()
                .map(|s| to_chart(s.position_m.x, s.position_m.y, s.position_m.z));
            chart
                .draw_series(LineSeries::new(pts, c.stroke_width(if t.robot { 2 } else { 1 })))
                .d()?
                .label(t.id.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        }
        for &k in &instants(data.steps(), 3) {
            for t in &data.tracks {
                wire_sphere(&mut chart, t, k)?;
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font((FONT, 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .d()
    },
}

/// Three great circles of `t`'s avoidance sphere at sample `k`.
fn wire_sphere<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        plotters::coord::ranged3d::Cartesian3d<
            plotters::coord::types::RangedCoordf64,
            plotters::coord::types::RangedCoordf64,
            plotters::coord::types::RangedCoordf64,
        >,
    >,
    t: &Track,
    k: usize,
) -> Result<(), String> {
    let Some(s) = t.samples.get(k) else {
        return Ok(());
    };
    let (c, r) = (s.position_m, t.avoidance_radius_m);
    let color = track_color(t).mix(0.6);
    for plane in 0..3 {
        let pts: Vec<_> = (0..=36)
            .map(|n| {
                let a = std::f64::consts::TAU * f64::from(n) / 36.0;
                let (u, v) = (r * a.cos(), r * a.sin());
                let d = match plane {
                    0 => [u, v, 0.0],
                    1 => [u, 0.0, v],
                    _ => [0.0, u, v],
                };
                to_chart(c.x + d[0], c.y + d[1], c.z + d[2])
            })
            .collect();
        chart
            .draw_series(std::iter::once(PathElement::new(
                pts,
                color.stroke_width(1),
            )))
            .d()?;
    }
    Ok(())
}
