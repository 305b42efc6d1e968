//! The `[sensing.camera]` block: the overhead UAV camera (SPEC §7). The camera work fills in
//! the water and sensor effects.

use serde::{Deserialize, Serialize};

/// The overhead camera: where it is, what it sees, how often.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Height of the camera's centre of projection above the water surface, m (4.0).
    pub altitude_m: f64,
    /// Plan position `[x, y]` of the camera, m (default: the pool's centre, or the origin).
    pub position_xy_m: Option<[f64; 2]>,
    /// Horizontal field of view, deg (60).
    pub fov_deg: f64,
    /// Image width, px (1024).
    pub width_px: u32,
    /// Image height, px (1024).
    pub height_px: u32,
    /// Frame rate, Hz (10); independent of the control rate.
    pub rate_hz: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            altitude_m: 4.0,
            position_xy_m: None,
            fov_deg: 60.0,
            width_px: 1024,
            height_px: 1024,
            rate_hz: 10.0,
        }
    }
}
