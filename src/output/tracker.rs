//! `tracker.csv` (camera runs): one row per body per camera frame ([`TrackerRow`]).

use std::path::Path;

use nalgebra::Vector3;

use super::{parse_f64, parse_vec, read_csv, vec_fields, CsvRow, OutputError, RowKind};

/// Header of `tracker.csv`.
pub const TRACKER_HEADER: &str =
    "t_s,id,kind,status,fix_x_m,fix_y_m,fix_z_m,pixel_u,pixel_v,true_x_m,true_y_m,true_z_m,error_m";

/// What the tracker and the filter made of one body in one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackerStatus {
    /// Found and fused.
    Accepted,
    /// Found after being lost (or after consistent outliers): the track started anew.
    Restarted,
    /// Not found.
    Missed,
    /// Found outside the filter's gate.
    Outlier,
    /// Seen but rejected: its blob's area was off.
    RejectedArea,
    /// Seen but rejected: it did not match the template.
    RejectedTemplate,
    /// Seen but rejected: off the plane it should be on.
    RejectedOffPlane,
    /// Seen but rejected: partly covered by a nearer body.
    RejectedOccluded,
}

impl TrackerStatus {
    const ALL: [Self; 8] = [
        Self::Accepted,
        Self::Restarted,
        Self::Missed,
        Self::Outlier,
        Self::RejectedArea,
        Self::RejectedTemplate,
        Self::RejectedOffPlane,
        Self::RejectedOccluded,
    ];

    /// The status as written (`accepted`, `rejected-area`, …).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Accepted => "accepted",
            Self::Restarted => "restarted",
            Self::Missed => "missed",
            Self::Outlier => "outlier",
            Self::RejectedArea => "rejected-area",
            Self::RejectedTemplate => "rejected-template",
            Self::RejectedOffPlane => "rejected-off-plane",
            Self::RejectedOccluded => "rejected-occluded",
        }
    }

    /// True when the fix was fused (accepted or restarted).
    pub fn fused(self) -> bool {
        matches!(self, Self::Accepted | Self::Restarted)
    }
}

/// One row of `tracker.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerRow {
    /// Time of the frame, s.
    pub t_s: f64,
    /// Body id.
    pub id: String,
    /// Robot or obstacle.
    pub kind: RowKind,
    /// What became of it.
    pub status: TrackerStatus,
    /// The tracker's fix (world, m), if any.
    pub fix_m: Option<Vector3<f64>>,
    /// The detection's pixel, if it saw anything.
    pub pixel_px: Option<[f64; 2]>,
    /// The body's true position, m.
    pub true_m: Vector3<f64>,
}

impl TrackerRow {
    /// The horizontal error of the fix against the truth, m.
    pub fn error_m(&self) -> Option<f64> {
        self.fix_m.map(|f| (f - self.true_m).xy().norm())
    }

    /// The row in `record` (fields in [`TRACKER_HEADER`] order).
    pub fn parse(record: &csv::StringRecord) -> Result<Self, String> {
        let status_text = record.get(3).unwrap_or("");
        let status = TrackerStatus::ALL
            .into_iter()
            .find(|s| s.as_str() == status_text)
            .ok_or_else(|| format!("`status`: unknown `{status_text}`"))?;
        let pixel = match (record.get(7), record.get(8)) {
            (Some(u), Some(v)) if !u.is_empty() && !v.is_empty() => Some([
                parse_f64(record, 7, "pixel_u")?,
                parse_f64(record, 8, "pixel_v")?,
            ]),
            _ => None,
        };
        Ok(Self {
            t_s: parse_f64(record, 0, "t_s")?,
            id: record.get(1).unwrap_or("").to_string(),
            kind: RowKind::parse(record.get(2).unwrap_or(""))?,
            status,
            fix_m: parse_vec(record, 4, "fix")?,
            pixel_px: pixel,
            true_m: parse_vec(record, 9, "true position")?.ok_or("no true position")?,
        })
    }
}

impl CsvRow for TrackerRow {
    fn fields(&self) -> Vec<String> {
        let mut out = Vec::with_capacity(13);
        out.push(format!("{:.4}", self.t_s));
        out.push(self.id.clone());
        out.push(self.kind.as_str().to_string());
        out.push(self.status.as_str().to_string());
        vec_fields(&mut out, self.fix_m, 6);
        match self.pixel_px {
            Some([u, v]) => {
                out.push(format!("{u:.3}"));
                out.push(format!("{v:.3}"));
            }
            None => out.extend([String::new(), String::new()]),
        }
        vec_fields(&mut out, Some(self.true_m), 6);
        out.push(self.error_m().map_or(String::new(), |e| format!("{e:.6}")));
        out
    }
}

/// Read a `tracker.csv`.
pub fn read_tracker(path: &Path) -> Result<Vec<TrackerRow>, OutputError> {
    read_csv(path, TRACKER_HEADER, TrackerRow::parse)
}
