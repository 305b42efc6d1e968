//! Fig 7: tracking errors p − p_ref per axis.

use super::panels::axis_panels;
use super::{SERIES_H, SERIES_W};
use crate::plot::data::RunData;

figure! {
    /// Fig 7: tracking errors per axis.
    pub(crate) struct Tracking<'a> {
        data: &'a RunData,
    }
    name: "tracking_errors",
    size: (SERIES_W, SERIES_H),
    caption: |_| "Tracking errors p − p_ref per axis and robot.",
    draw: |data, root| {
        axis_panels(
            root,
            data,
            "tracking errors",
            ("e", "m"),
            None,
            |s, i, a| s[i].reference_m.map(|r| s[i].position_m[a] - r[a]),
        )
    },
}
