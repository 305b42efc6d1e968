//! Fig 16, 19: control inputs τ and increments Δτ per axis, with their bounds.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::panels::axis_panels;
use super::{SERIES_H, SERIES_W};
use crate::plot::data::RunData;
use crate::plot::Figure;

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
        let c = &self.data.scenario.controller;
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
        let every = self.data.scenario.outputs.trajectory_every.max(1);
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
        let c = &self.data.scenario.controller;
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
