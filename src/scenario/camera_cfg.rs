//! The `[sensing.camera]` block: the overhead UAV camera (SPEC §7): where it is, and the water
//! and sensor effects its renderer draws. Every random effect is driven by the scenario seed.

use serde::{Deserialize, Serialize};

use super::currents_cfg::Checker;
use super::FieldIssue;

/// What draws the camera's frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FrameRenderer {
    /// The wgpu renderer on the best adapter found (a GPU, else Mesa's software rasterizers);
    /// the CPU ray caster, with a warning, when no adapter is found.
    #[default]
    Auto,
    /// The wgpu renderer, and an error when no adapter is found.
    Wgpu,
    /// The CPU ray caster (`sensing::synthetic`): simpler looks, no GPU stack needed.
    Raycast,
}

/// The overhead camera: where it is, what it sees, how often, and what the water and the sensor
/// do to the picture.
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
    /// What draws the frames (`auto`): the wgpu renderer, or the CPU ray caster.
    pub renderer: FrameRenderer,
    /// Refractive index of the water relative to the air (1.333); rays bend at the surface
    /// (z = 0) for the renderer, the labels and the tracker alike. 1 gives straight rays.
    pub refractive_index: f64,
    /// Beer–Lambert attenuation coefficient of the water per channel (r, g, b), 1/m
    /// ([0.35, 0.06, 0.035], clear pool water); zeros turn attenuation and haze off.
    pub attenuation_per_m: [f64; 3],
    /// Colour of the water's in-scattered (veiling) light, linear rgb in 0…1 ([0.03, 0.30, 0.40]).
    pub water_rgb: [f64; 3],
    /// Strength of the animated caustics on the floor and the bodies, fraction of the sunlight (0.6);
    /// 0 turns them off.
    pub caustics_strength: f64,
    /// Size of one caustic cell on the floor, m (0.35).
    pub caustics_scale_m: f64,
    /// How fast the caustic pattern changes, rad/s of its phase (1.2).
    pub caustics_speed_radps: f64,
    /// Strength of the sun's glare on the water surface, fraction of full scale (0.35); 0 turns it off.
    pub glare_strength: f64,
    /// Elevation of the sun above the horizon, deg (72); lights the scene and places the glare.
    pub sun_elevation_deg: f64,
    /// Azimuth of the sun, deg counter-clockwise from +x (130).
    pub sun_azimuth_deg: f64,
    /// Standard deviation of the sensor noise per channel, fraction of full scale (0.012, about
    /// 3 grey levels); 0 turns it off.
    pub noise_std: f64,
    /// Radial lens distortion k1 (0: off): the nominal `CameraModel` carries it, so
    /// `pixel_from_world` gives the pixel the distorted image shows a point at.
    pub lens_k1: f64,
    /// Radial lens distortion k2 (0: off).
    pub lens_k2: f64,
    /// UAV hover drift: standard deviation of the camera's position offset per axis, m (0: off;
    /// 0.02 is a steady drone).
    pub jitter_position_m: f64,
    /// UAV hover drift: standard deviation of the camera's roll, pitch and yaw, deg (0: off;
    /// 0.5 is a steady drone).
    pub jitter_angle_deg: f64,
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
            renderer: FrameRenderer::Auto,
            refractive_index: 1.333,
            attenuation_per_m: [0.35, 0.06, 0.035],
            water_rgb: [0.03, 0.30, 0.40],
            caustics_strength: 0.6,
            caustics_scale_m: 0.35,
            caustics_speed_radps: 1.2,
            glare_strength: 0.35,
            sun_elevation_deg: 72.0,
            sun_azimuth_deg: 130.0,
            noise_std: 0.012,
            lens_k1: 0.0,
            lens_k2: 0.0,
            jitter_position_m: 0.0,
            jitter_angle_deg: 0.0,
        }
    }
}

impl CameraConfig {
    /// The same camera with every water and sensor effect off: a clean pinhole picture under
    /// plain sunlight (geometry tests, ground truth for the tracker).
    pub fn without_effects(&self) -> Self {
        Self {
            attenuation_per_m: [0.0; 3],
            caustics_strength: 0.0,
            glare_strength: 0.0,
            noise_std: 0.0,
            lens_k1: 0.0,
            lens_k2: 0.0,
            jitter_position_m: 0.0,
            jitter_angle_deg: 0.0,
            ..self.clone()
        }
    }
}

impl CameraConfig {
    /// Push a [`FieldIssue`] (path `sensing.camera.<field>`) for every invalid field.
    pub fn validate(&self, out: &mut Vec<FieldIssue>) {
        let mut c = Checker {
            prefix: "sensing.camera",
            out,
        };
        c.positive("altitude_m", self.altitude_m);
        if !(self.fov_deg.is_finite() && self.fov_deg > 0.0 && self.fov_deg < 180.0) {
            c.push(
                "fov_deg",
                format!("must be in (0, 180), found {}", self.fov_deg),
            );
        }
        for (field, px) in [("width_px", self.width_px), ("height_px", self.height_px)] {
            if !(1..=8192).contains(&px) {
                c.push(field, format!("must be in 1…8192, found {px}"));
            }
        }
        c.positive("rate_hz", self.rate_hz);
        if !(self.refractive_index.is_finite() && (1.0..=3.0).contains(&self.refractive_index)) {
            c.push(
                "refractive_index",
                format!("must be in 1…3, found {}", self.refractive_index),
            );
        }
        if let Some(xy) = &self.position_xy_m {
            c.finite("position_xy_m[0]", xy[0]);
            c.finite("position_xy_m[1]", xy[1]);
        }
        for i in 0..3 {
            c.non_negative(
                &format!("attenuation_per_m[{i}]"),
                self.attenuation_per_m[i],
            );
            let w = self.water_rgb[i];
            if !(w.is_finite() && (0.0..=1.0).contains(&w)) {
                c.push(
                    &format!("water_rgb[{i}]"),
                    format!("must be in 0…1, found {w}"),
                );
            }
        }
        for (field, v) in [
            ("caustics_strength", self.caustics_strength),
            ("caustics_speed_radps", self.caustics_speed_radps),
            ("glare_strength", self.glare_strength),
            ("noise_std", self.noise_std),
            ("jitter_position_m", self.jitter_position_m),
            ("jitter_angle_deg", self.jitter_angle_deg),
        ] {
            c.non_negative(field, v);
        }
        c.positive("caustics_scale_m", self.caustics_scale_m);
        if !(self.sun_elevation_deg.is_finite()
            && self.sun_elevation_deg > 0.0
            && self.sun_elevation_deg <= 90.0)
        {
            c.push(
                "sun_elevation_deg",
                format!("must be in (0, 90], found {}", self.sun_elevation_deg),
            );
        }
        c.finite("sun_azimuth_deg", self.sun_azimuth_deg);
        c.finite("lens_k1", self.lens_k1);
        c.finite("lens_k2", self.lens_k2);
    }
}
