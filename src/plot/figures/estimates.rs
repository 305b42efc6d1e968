//! What the controllers saw: each body's estimate error against the truth over time
//! (`estimates.csv`, `noisy` and `camera` runs), with the camera filter's own 1-σ.

use super::panels::{panels, Line};
use super::{robot_color, OBSTACLE_COLOR, SERIES_H, SERIES_W};
use crate::output::{EstimateRow, RowKind};
use crate::plot::data::RunData;

/// Each body's rows in file order, robots first (scenario order), then obstacles.
fn bodies(data: &RunData) -> Vec<(&str, RowKind, usize, Vec<&EstimateRow>)> {
    data.tracks
        .iter()
        .map(|t| {
            let kind = if t.robot {
                RowKind::Robot
            } else {
                RowKind::Obstacle
            };
            let rows = data
                .estimates
                .iter()
                .filter(|r| r.kind == kind && r.id == t.id)
                .collect();
            (t.id.as_str(), kind, t.index, rows)
        })
        .collect()
}

fn color(kind: RowKind, index: usize) -> plotters::style::RGBColor {
    match kind {
        RowKind::Robot => robot_color(index),
        RowKind::Obstacle => OBSTACLE_COLOR,
    }
}

figure! {
    /// The estimate errors |p̂ − p| (plan) and |v̂ − v| of every body over time.
    pub(crate) struct EstimateErrors<'a> {
        data: &'a RunData,
    }
    name: "estimate_errors",
    size: (SERIES_W, SERIES_H),
    caption: |data| {
        let sigma = if data.estimates.iter().any(|r| r.variance.is_some()) {
            "; dashed: the camera filter's own 1-σ plan uncertainty √(σx² + σy²)"
        } else {
            ""
        };
        format!(
            "What the controllers acted on against the truth (estimates.csv): plan position \
             error |p̂ − p|, velocity error |v̂ − v| and, for robots, the yaw error per body \
             (obstacles in grey){sigma}."
        )
    },
    draw: |data, root| {
        let mut position = Vec::new();
        let mut velocity = Vec::new();
        let mut yaw = Vec::new();
        for (id, kind, index, rows) in bodies(data) {
            let c = color(kind, index);
            let line = |label: Option<String>, dashed: bool, points: Vec<(f64, f64)>| Line {
                label,
                color: c,
                dashed,
                width: if dashed { 1 } else { 2 },
                points,
            };
            position.push(line(
                Some(id.to_string()),
                false,
                rows.iter().map(|r| (r.t_s, r.plan_error_m())).collect(),
            ));
            let sigma: Vec<(f64, f64)> = rows
                .iter()
                .filter_map(|r| Some((r.t_s, r.plan_sigma_m()?)))
                .collect();
            if !sigma.is_empty() {
                position.push(line(None, true, sigma));
            }
            velocity.push(line(
                None,
                false,
                rows.iter().map(|r| (r.t_s, r.velocity_error_mps())).collect(),
            ));
            if kind == RowKind::Robot {
                yaw.push(line(
                    None,
                    false,
                    rows.iter()
                        .filter_map(|r| {
                            let e = crate::math::wrap_angle(r.est_yaw_rad? - r.yaw_rad);
                            Some((r.t_s, e.abs().to_degrees()))
                        })
                        .collect(),
                ));
            }
        }
        panels(
            root,
            &format!("{}: estimate errors", data.model.scenario().name),
            data.time_range_s(),
            vec![
                ("plan position error (m)".to_string(), position),
                ("velocity error (m/s)".to_string(), velocity),
                ("yaw error (°)".to_string(), yaw),
            ],
        )
    },
}
