//! The `[sensing.noise]`, `[sensing.tracker]` and `[sensing.filter]` blocks, and their checks.

use serde::{Deserialize, Serialize};

use super::FieldIssue;

/// The `[sensing.noise]` block: sensor noise (white, Gaussian, per control step) and latency.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseConfig {
    /// `noisy` mode: standard deviation of the horizontal position noise per axis, m (0.01).
    pub position_sigma_m: f64,
    /// `noisy` mode: standard deviation of the velocity noise per axis, m/s (0.01).
    pub velocity_sigma_mps: f64,
    /// Standard deviation of the depth (z) noise of the pressure sensor, m (0.005).
    pub depth_sigma_m: f64,
    /// Standard deviation of the IMU's yaw noise, rad (0.02).
    pub yaw_sigma_rad: f64,
    /// Standard deviation of the IMU's yaw-rate noise, rad/s (0.01).
    pub yaw_rate_sigma_radps: f64,
    /// `noisy` mode: age of what the controller sees, s (0.1); states between control steps
    /// are interpolated.
    pub latency_s: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        Self {
            position_sigma_m: 0.01,
            velocity_sigma_mps: 0.01,
            depth_sigma_m: 0.005,
            yaw_sigma_rad: 0.02,
            yaw_rate_sigma_radps: 0.01,
            latency_s: 0.1,
        }
    }
}

/// The robots' marker colours, sRGB, robot i wearing colour i modulo six: yellow and red as in
/// the paper's pool runs, then green, magenta, orange and violet, all away from the water's
/// blues. The renderer paints them and the tracker looks for them.
pub const MARKER_PALETTE_RGB: [[u8; 3]; 6] = [
    [255, 214, 0],
    [226, 28, 36],
    [40, 200, 60],
    [214, 40, 200],
    [255, 128, 0],
    [130, 60, 230],
];

/// The `[sensing.tracker]` block: how the vision tracker finds bodies in a top-down frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerConfig {
    /// Marker colours `[r, g, b]`; robot i wears colour i modulo the list's length (yellow,
    /// red, green, magenta, orange, violet).
    pub marker_palette_rgb: Vec<[u8; 3]>,
    /// Radius of the marker painted on top of each robot, seen from above, m (0.08): the
    /// renderer paints the cap of the shell inside this radius.
    pub marker_radius_m: f64,
    /// Height above the robot's centre of the plane a marker's centroid is projected onto, m
    /// (0.14: the painted cap spans 0.127–0.15 m on a 0.15 m shell).
    pub marker_height_m: f64,
    /// Largest hue difference from a marker colour that still counts as that colour, deg (20).
    pub hue_tolerance_deg: f64,
    /// Smallest saturation (0–1, HSV) of a marker pixel (0.3: the surface's glare whitens a
    /// marker; the hue gate keeps the water out).
    pub min_saturation: f64,
    /// Smallest value (0–1, HSV) of a marker pixel (0.2).
    pub min_value: f64,
    /// Largest value (0–1, HSV: the brightest channel) of an obstacle pixel (0.22).
    pub dark_max_value: f64,
    /// Largest value (0–1) of a neutral-grey obstacle pixel (0.42): a black body seen through
    /// the surface's glare is grey, not black.
    pub grey_max_value: f64,
    /// Largest saturation (0–1) of such a grey pixel (0.3).
    pub grey_max_saturation: f64,
    /// Radius of the square structuring element of the opening and closing, px (1; 0: none).
    pub morphology_radius_px: u8,
    /// Smallest and largest blob area as a fraction of the expected area (0.7, 1.6: a marker
    /// half hidden by a nearer shell gives a biased centroid, better a miss).
    pub area_ratio_range: [f64; 2],
    /// Smallest normalised cross-correlation with the body's template to accept a blob (0.8).
    pub min_template_score: f64,
    /// Search margin around each predicted position beyond the filter's 3σ, m (0.1).
    pub search_margin_m: f64,
    /// Pixel stride of the coarse full-frame scan that (re)acquires lost bodies, px (4).
    pub acquire_stride_px: u32,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            marker_palette_rgb: MARKER_PALETTE_RGB.to_vec(),
            marker_radius_m: 0.08,
            marker_height_m: 0.14,
            hue_tolerance_deg: 20.0,
            min_saturation: 0.3,
            min_value: 0.2,
            dark_max_value: 0.22,
            grey_max_value: 0.42,
            grey_max_saturation: 0.3,
            morphology_radius_px: 1,
            area_ratio_range: [0.7, 1.6],
            min_template_score: 0.8,
            search_margin_m: 0.1,
            acquire_stride_px: 4,
        }
    }
}

/// The `[sensing.filter]` block: the Appendix A Kalman filter, state [x, y, v, θ].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterConfig {
    /// Standard deviation of a camera position fix per axis (R), m (0.005).
    pub position_sigma_m: f64,
    /// Standard deviation of a heading observation (R), rad (0.05).
    pub heading_sigma_rad: f64,
    /// Process noise: robots' acceleration along their course, m/s² (0.1).
    pub robot_accel_sigma_mps2: f64,
    /// Process noise: robots' turn rate, rad/s (0.5).
    pub robot_turn_sigma_radps: f64,
    /// Process noise: obstacles' acceleration along their course, m/s² (0.002: nearly constant
    /// velocity, so the velocity estimate settles to mm/s).
    pub obstacle_accel_sigma_mps2: f64,
    /// Process noise: obstacles' turn rate, rad/s (0.02).
    pub obstacle_turn_sigma_radps: f64,
    /// Outlier gate on the squared Mahalanobis distance of a position fix (13.8: χ², 2 dof,
    /// 99.9 %).
    pub gate_chi2: f64,
    /// Feed the IMU's yaw to the filter as the heading θ (the paper's z = [x, y, θ]); off by
    /// default because our robots can sway, so their course is not their yaw (false).
    pub heading_from_yaw: bool,
    /// Time between the two positions whose displacement observes the course θ, s (0.5).
    pub course_baseline_s: f64,
    /// Standard deviation of the initial speed, m/s (0.3).
    pub initial_speed_sigma_mps: f64,
    /// Frames without an accepted fix after which a track counts as lost and is re-acquired
    /// from the whole frame (10).
    pub lost_after_frames: u32,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            position_sigma_m: 0.005,
            heading_sigma_rad: 0.05,
            robot_accel_sigma_mps2: 0.1,
            robot_turn_sigma_radps: 0.5,
            obstacle_accel_sigma_mps2: 0.002,
            obstacle_turn_sigma_radps: 0.02,
            gate_chi2: 13.8,
            heading_from_yaw: false,
            course_baseline_s: 0.5,
            initial_speed_sigma_mps: 0.3,
            lost_after_frames: 10,
        }
    }
}

/// Push an issue at `path` unless `ok`.
fn require(out: &mut Vec<FieldIssue>, ok: bool, path: String, message: String) {
    if !ok {
        out.push(FieldIssue::new(path, message));
    }
}

impl NoiseConfig {
    /// Every problem of the block at `prefix` (`sensing.noise`).
    pub fn validate(&self, prefix: &str, out: &mut Vec<FieldIssue>) {
        for (name, v) in [
            ("position_sigma_m", self.position_sigma_m),
            ("velocity_sigma_mps", self.velocity_sigma_mps),
            ("depth_sigma_m", self.depth_sigma_m),
            ("yaw_sigma_rad", self.yaw_sigma_rad),
            ("yaw_rate_sigma_radps", self.yaw_rate_sigma_radps),
            ("latency_s", self.latency_s),
        ] {
            require(
                out,
                !v.is_finite() || v >= 0.0,
                format!("{prefix}.{name}"),
                format!("must not be negative, found {v}"),
            );
        }
    }
}

impl TrackerConfig {
    /// Every problem of the block at `prefix` (`sensing.tracker`).
    pub fn validate(&self, prefix: &str, out: &mut Vec<FieldIssue>) {
        let at = |name: &str| format!("{prefix}.{name}");
        require(
            out,
            !self.marker_palette_rgb.is_empty(),
            at("marker_palette_rgb"),
            "needs at least one colour [r, g, b]".to_string(),
        );
        for (name, v) in [
            ("marker_radius_m", self.marker_radius_m),
            ("hue_tolerance_deg", self.hue_tolerance_deg),
        ] {
            require(
                out,
                !v.is_finite() || v > 0.0,
                at(name),
                format!("must be positive, found {v}"),
            );
        }
        require(
            out,
            !self.hue_tolerance_deg.is_finite() || self.hue_tolerance_deg <= 90.0,
            at("hue_tolerance_deg"),
            format!(
                "must be at most 90 deg (wider matches every colour), found {}",
                self.hue_tolerance_deg
            ),
        );
        for (name, v) in [
            ("min_saturation", self.min_saturation),
            ("min_value", self.min_value),
            ("dark_max_value", self.dark_max_value),
            ("grey_max_value", self.grey_max_value),
            ("grey_max_saturation", self.grey_max_saturation),
            ("min_template_score", self.min_template_score),
        ] {
            require(
                out,
                !v.is_finite() || (0.0..=1.0).contains(&v),
                at(name),
                format!("must be within [0, 1], found {v}"),
            );
        }
        let [lo, hi] = self.area_ratio_range;
        require(
            out,
            !(lo.is_finite() && hi.is_finite()) || (0.0 <= lo && lo <= hi && hi > 0.0),
            at("area_ratio_range"),
            format!("is [min, max] with 0 ≤ min ≤ max and max > 0, found [{lo}, {hi}]"),
        );
        require(
            out,
            !self.search_margin_m.is_finite() || self.search_margin_m >= 0.0,
            at("search_margin_m"),
            format!("must not be negative, found {}", self.search_margin_m),
        );
        require(
            out,
            self.acquire_stride_px >= 1,
            at("acquire_stride_px"),
            "must be at least 1 px".to_string(),
        );
    }
}

impl FilterConfig {
    /// Every problem of the block at `prefix` (`sensing.filter`).
    pub fn validate(&self, prefix: &str, out: &mut Vec<FieldIssue>) {
        let at = |name: &str| format!("{prefix}.{name}");
        for (name, v) in [
            ("position_sigma_m", self.position_sigma_m),
            ("heading_sigma_rad", self.heading_sigma_rad),
        ] {
            // A zero measurement noise would make the innovation covariance singular.
            require(
                out,
                !v.is_finite() || v >= MIN_MEASUREMENT_SIGMA,
                at(name),
                format!("must be at least {MIN_MEASUREMENT_SIGMA} (the filter needs measurement noise), found {v}"),
            );
        }
        for (name, v) in [
            ("robot_accel_sigma_mps2", self.robot_accel_sigma_mps2),
            ("robot_turn_sigma_radps", self.robot_turn_sigma_radps),
            ("obstacle_accel_sigma_mps2", self.obstacle_accel_sigma_mps2),
            ("obstacle_turn_sigma_radps", self.obstacle_turn_sigma_radps),
            ("course_baseline_s", self.course_baseline_s),
            ("initial_speed_sigma_mps", self.initial_speed_sigma_mps),
        ] {
            require(
                out,
                !v.is_finite() || v >= 0.0,
                at(name),
                format!("must not be negative, found {v}"),
            );
        }
        require(
            out,
            !self.gate_chi2.is_finite() || self.gate_chi2 > 0.0,
            at("gate_chi2"),
            format!("must be positive, found {}", self.gate_chi2),
        );
        require(
            out,
            self.lost_after_frames >= 1,
            at("lost_after_frames"),
            "must be at least 1 frame".to_string(),
        );
    }
}

/// Smallest standard deviation of a filter observation (position m, heading rad).
pub const MIN_MEASUREMENT_SIGMA: f64 = 1e-4;
