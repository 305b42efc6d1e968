//! Fig 16, 19: control inputs τ and increments Δτ per axis, with their bounds; Fig 16's jets
//! about their base thrust.

use plotters::style::{RGBColor, BLACK};

use super::panels::{self, axis_panels, hline, per_axis_robot_lines};
use super::{SERIES_H, SERIES_W};
use crate::output::JET_COUNT;
use crate::plot::data::RunData;
use crate::scenario::ActuationKind;

figure! {
    /// Fig 16, 19: control inputs τ per axis with their bounds.
    pub(crate) struct Inputs<'a> {
        data: &'a RunData,
    }
    name: "control_inputs",
    size: (SERIES_W, SERIES_H),
    caption: |_| {
        "Commanded forces τ per axis and robot; dashed: the controller's bounds τ_min, τ_max."
    },
    draw: |data, root| {
        let c = &data.model.scenario().controller;
        axis_panels(
            root,
            data,
            "control inputs",
            ("τ", "N"),
            Some((&c.tau_min_n, &c.tau_max_n)),
            |s, i, a| s[i].force_n.map(|f| f[a]),
        )
    },
}

figure! {
    /// Fig 16, 19: control increments Δτ per axis with their bounds.
    pub(crate) struct Increments<'a> {
        data: &'a RunData,
    }
    name: "control_increments",
    size: (SERIES_W, SERIES_H),
    caption: |data| {
        let every = data.model.scenario().outputs.trajectory_every.max(1);
        let note = if every > 1 {
            format!(" (rows are {every} control steps apart, so Δτ spans {every} steps)")
        } else {
            String::new()
        };
        format!(
            "Increments Δτ between consecutive trajectory rows per axis and robot{note}; dashed: \
             the bounds Δτ_min, Δτ_max."
        )
    },
    draw: |data, root| {
        let c = &data.model.scenario().controller;
        axis_panels(
            root,
            data,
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
    },
}

figure! {
    /// Fig 16: the four jets' thrusts of `x_jets` robots about their base thrust.
    pub(crate) struct Jets<'a> {
        data: &'a RunData,
    }
    name: "jet_thrusts",
    size: (SERIES_W, SERIES_H),
    caption: |_| {
        "Thrust of each of the four water-jets per robot (x_jets drive; jet k at body angle \
         45° + 90° k), after the thrust lag; green: the base thrust at which the robot holds \
         still, dashed: base ± the jet bound."
    },
    draw: |data, root| {
        let tr = data.time_range_s();
        let jets = data
            .model
            .robots()
            .iter()
            .find(|r| r.actuation.kind == ActuationKind::XJets)
            .map(|r| &r.actuation);
        let panels = (0..JET_COUNT)
            .map(|k| {
                let mut lines = per_axis_robot_lines(data, |s, i| {
                    s[i].jet_thrusts_n.map(|j| j[k])
                });
                if let Some(a) = jets {
                    lines.push(hline(tr, a.base_thrust_n, Some("base".into()), GREEN_BASE));
                    lines.push(hline(
                        tr,
                        a.base_thrust_n + a.jet_bound_n,
                        Some("bounds".into()),
                        BLACK,
                    ));
                    lines.push(hline(tr, (a.base_thrust_n - a.jet_bound_n).max(0.0), None, BLACK));
                }
                (format!("jet {k} (N)"), lines)
            })
            .collect();
        panels::panels(
            root,
            &format!("{}: jet thrusts", data.model.scenario().name),
            tr,
            panels,
        )
    },
}

/// The base-thrust line (the paper's Fig 16 draws it green).
const GREEN_BASE: RGBColor = RGBColor(0, 150, 60);
