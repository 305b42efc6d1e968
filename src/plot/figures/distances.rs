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

/// Most pairs the figure draws: beyond this many, lines of a dozen colours can no longer be told
/// apart, so only the pairs that came closest to their safe distance are drawn.
pub(crate) const MAX_PAIRS_SHOWN: usize = 10;

/// Ten colours that stay distinct from each other and from the grey reference lines (Tableau 10
/// with its grey replaced), for figures with more pairs than the robots' own colours can mark.
const PAIR_COLORS: [RGBColor; MAX_PAIRS_SHOWN] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(0, 0, 128),
];

/// The pair lines the figure draws, and how many pairs there were: all of them when they are
/// few, else the [`MAX_PAIRS_SHOWN`] that came closest to their safe distance (in the pairs'
/// order). Where two drawn lines would share a colour and dash, all get [`PAIR_COLORS`].
fn shown_pairs(data: &RunData) -> (Vec<(Line, f64, f64)>, usize) {
    let mut all: Vec<(Line, f64, f64)> = pair_distance_lines(data, 2)
        .into_iter()
        .map(|(_, line, safe, contact)| (line, safe, contact))
        .collect();
    let n = all.len();
    if n > MAX_PAIRS_SHOWN {
        let margin = |(l, safe, _): &(Line, f64, f64)| {
            l.points
                .iter()
                .map(|p| p.1 - safe)
                .fold(f64::INFINITY, f64::min)
        };
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| margin(&all[a]).total_cmp(&margin(&all[b])).then(a.cmp(&b)));
        let mut keep = order[..MAX_PAIRS_SHOWN].to_vec();
        keep.sort_unstable();
        let mut k = 0;
        all.retain(|_| {
            let kept = keep.binary_search(&k).is_ok();
            k += 1;
            kept
        });
    }
    let style = |l: &Line| (l.color.0, l.color.1, l.color.2, l.dashed);
    let repeats = all
        .iter()
        .enumerate()
        .any(|(i, a)| all[..i].iter().any(|b| style(&b.0) == style(&a.0)));
    if repeats {
        for (k, (l, _, _)) in all.iter_mut().enumerate() {
            l.color = PAIR_COLORS[k % PAIR_COLORS.len()];
            l.dashed = false;
        }
    }
    (all, n)
}

figure! {
    /// Fig 10b, 15, 18: distances between robot–obstacle and robot–robot pairs.
    pub(crate) struct Distances<'a> {
        data: &'a RunData,
    }
    name: "distances",
    size: (SERIES_W, 520),
    caption: |data| {
        let n = data.pair_count();
        let which = if n > MAX_PAIRS_SHOWN {
            format!(
                "the {MAX_PAIRS_SHOWN} of the {n} robot–obstacle and robot–robot pairs that came \
                 closest to their safe distance"
            )
        } else {
            "every robot–obstacle and robot–robot pair".to_string()
        };
        format!(
            "Centre distances of {which}; dashed: the sum of the avoidance radii (the safe \
             distance), dotted grey: the sum of the collider radii (contact)."
        )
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
        let (shown, n) = shown_pairs(data);
        for (line, safe, contact) in shown {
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
        let title = match n > MAX_PAIRS_SHOWN {
            true => format!(
                "{}: pair distances (the {MAX_PAIRS_SHOWN} closest of {n} pairs)",
                data.model.scenario().name
            ),
            false => format!("{}: pair distances", data.model.scenario().name),
        };
        panels(
            root,
            &title,
            tr,
            vec![("distance (m)".to_string(), lines)],
        )
    },
}
