//! Fig 7: tracking errors p − p_ref per axis.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::panels::axis_panels;
use super::{SERIES_H, SERIES_W};
use crate::plot::data::RunData;
use crate::plot::Figure;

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
