//! Fig 16, 19: control inputs τ and increments Δτ per axis, with their bounds.

use super::panels::axis_panels;
use super::{SERIES_H, SERIES_W};
use crate::plot::data::RunData;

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
