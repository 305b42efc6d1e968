//! Fig 10b, 15, 18: centre distances of every robot–obstacle and robot–robot pair.

use plotters::prelude::*;

use super::panels::{hline, panels, Line};
use super::{robot_color, SERIES_W};
use crate::plot::data::RunData;

/// One line per pair: a robot–obstacle pair in the robot's colour (solid for the robot's first
/// obstacle, dashed and darker for the others), robot–robot pairs in the colours after the
/// robots' own; with the safe (avoidance-radius) and contact (collider-radius) sums.
pub(super) fn pair_distance_lines(data: &RunData, width: u32) -> Vec<(String, Line, f64, f64)> {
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

figure! {
    /// Fig 10b, 15, 18: distances between robot–obstacle and robot–robot pairs.
    pub(crate) struct Distances<'a> {
        data: &'a RunData,
    }
    name: "distances",
    size: (SERIES_W, 520),
    caption: |_| {
        "Centre distances of every robot–obstacle and robot–robot pair; dashed: the sum of the \
         avoidance radii (the safe distance), dotted grey: the sum of the collider radii (contact)."
    },
    draw: |data, root| {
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
    },
}
