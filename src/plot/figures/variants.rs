//! The variant overlays: plan views, pair distances, tracking-error and input norms of every
//! variant of a scenario, one colour per variant.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::distances::pair_distance_lines;
use super::panels::{hline, panels, Line};
use super::{
    circle_pts, desired_paths, draw_legend, draw_pool_wall, draw_shape, equal_aspect, plan_chart,
    plan_extent, plan_points, variant_color, Ink, PLAN_H, PLAN_W, SERIES_H, SERIES_W,
};
use crate::plot::data::{RunData, Sample};
use crate::plot::DrawCtx;

/// The base scenario's name (a variant's scenario is named `<base>-<variant>`).
fn base_name(runs: &[(String, RunData)]) -> String {
    runs.first().map_or_else(String::new, |(v, d)| {
        let name = d.model.name();
        name.strip_suffix(&format!("-{v}"))
            .unwrap_or(name)
            .to_string()
    })
}

figure! {
    /// Overlay of the variants' plan views.
    pub(crate) struct VariantsTopDown<'a> {
        runs: &'a [(String, RunData)],
    }
    name: "variants_trajectories",
    size: (PLAN_W, PLAN_H),
    caption: |_| {
        "Variants overlaid (top view): one colour per variant, robots solid, obstacles thin, the \
         desired paths dashed black."
    },
    draw: |runs, root| {
        let Some((_, first)) = runs.first() else {
            return Ok(());
        };
        let mut e = plan_extent(first);
        for (_, d) in runs {
            let f = plan_extent(d);
            e = (e.0.min(f.0), e.1.max(f.1), e.2.min(f.2), e.3.max(f.3));
        }
        let (x0, x1, y0, y1) = equal_aspect(e, f64::from(PLAN_W - 100), f64::from(PLAN_H - 120));
        let mut chart = plan_chart(
            root,
            format!("{}: variants (top view)", base_name(runs)),
            (x0, x1, y0, y1),
        )?;
        draw_pool_wall(&mut chart, first, 3)?;
        for path in desired_paths(first) {
            chart
                .draw_series(DashedLineSeries::new(path, 8, 5, BLACK.stroke_width(1)))
                .d()?;
        }
        for (k, (name, d)) in runs.iter().enumerate() {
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
    },
}

fn runs_time_range(runs: &[(String, RunData)]) -> (f64, f64) {
    runs.iter()
        .map(|(_, d)| d.time_range_s())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |a, b| {
            (a.0.min(b.0), a.1.max(b.1))
        })
}

figure! {
    /// Overlay of the variants' minimum pair distances.
    pub(crate) struct VariantsDistances<'a> {
        runs: &'a [(String, RunData)],
    }
    name: "variants_distances",
    size: (SERIES_W, SERIES_H),
    caption: |_| {
        "Variants overlaid: the distance of every pair (one colour per variant, one panel per \
         pair); dashed: the safe distance (sum of avoidance radii)."
    },
    draw: |runs, root| {
        let tr = runs_time_range(runs);
        let Some((_, first)) = runs.first() else {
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
            for (k, (vname, d)) in runs.iter().enumerate() {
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
            &format!("{}: variants, pair distances", base_name(runs)),
            tr,
            p,
        )
    },
}

figure! {
    /// Overlay of the variants' tracking-error norms per robot.
    pub(crate) struct VariantsTracking<'a> {
        runs: &'a [(String, RunData)],
    }
    name: "variants_tracking_errors",
    size: (SERIES_W, SERIES_H),
    caption: |_| {
        "Variants overlaid: tracking-error norm |p − p_ref| per robot (one panel per robot, one \
         colour per variant)."
    },
    draw: |runs, root| {
        variant_robot_panels(runs, root, "tracking error", "|e| (m)", |s| {
            s.reference_m.map(|r| (s.position_m - r).norm())
        })
    },
}

figure! {
    /// Overlay of the variants' control-input norms per robot.
    pub(crate) struct VariantsInputs<'a> {
        runs: &'a [(String, RunData)],
    }
    name: "variants_control_inputs",
    size: (SERIES_W, SERIES_H),
    caption: |_| {
        "Variants overlaid: commanded-force norm |τ| per robot (one panel per robot, one colour \
         per variant)."
    },
    draw: |runs, root| {
        variant_robot_panels(runs, root, "control inputs", "|τ| (N)", |s| {
            s.force_n.map(|f| f.norm())
        })
    },
}

fn variant_robot_panels<DB: DrawingBackend>(
    runs: &[(String, RunData)],
    root: &DrawingArea<DB, Shift>,
    what: &str,
    unit: &str,
    value: impl Fn(&Sample) -> Option<f64>,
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
