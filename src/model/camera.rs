//! The camera model: a pinhole above the pool looking straight down (SPEC §7).
//!
//! Frames: the camera frame has x to the image's right, y to the image's bottom and z along
//! the optical axis. The nominal camera looks along world −z with image right = world +x and
//! image up = world +y, so an image reads like a map of the pool with north (+y) up. Rays bend
//! at the flat water surface (z = 0) by Snell's law with the water's `refractive_index` (1.333;
//! 1 for straight rays): a submerged point is seen where its refracted ray leaves the surface.
//! `world_from_pixel` takes the depth of the plane to intersect (the robots' pressure sensors
//! give it). With radial lens
//! distortion (`lens_k`), pixels are where the distorted image shows a point:
//! x_d = x_u (1 + k1 r² + k2 r⁴) in normalised coordinates.

use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3,
};

use crate::scenario::{CameraConfig, PoolBounds};

/// Pinhole intrinsics and extrinsics of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraModel {
    /// Focal length, px.
    pub focal_px: f64,
    /// Principal point (cx, cy), px.
    pub principal_px: Vector2<f64>,
    /// Image width, px.
    pub width_px: u32,
    /// Image height, px.
    pub height_px: u32,
    /// Pose of the camera in the world: maps camera-frame points to world points.
    pub world_from_camera: Isometry3<f64>,
    /// Radial lens distortion (k1, k2); zeros for an ideal pinhole.
    pub lens_k: [f64; 2],
    /// Refractive index of the water below z = 0 relative to the air (1: straight rays).
    pub refractive_index: f64,
}

impl CameraModel {
    /// The nominal camera of `config` above `pool` (centred on it, or on the origin in open water).
    pub fn nominal(config: &CameraConfig, pool: Option<&PoolBounds>) -> Self {
        let xy = config.position_xy_m.unwrap_or(match pool {
            Some(p) => [p.length_m / 2.0, p.width_m / 2.0],
            None => [0.0, 0.0],
        });
        let mut camera = Self::looking_down(
            Vector3::new(xy[0], xy[1], config.altitude_m),
            config.fov_deg.to_radians(),
            config.width_px,
            config.height_px,
        );
        camera.lens_k = [config.lens_k1, config.lens_k2];
        camera.refractive_index = config.refractive_index;
        camera
    }

    /// A camera at `position_m` looking straight down, horizontal field of view `fov_rad`.
    pub fn looking_down(
        position_m: Vector3<f64>,
        fov_rad: f64,
        width_px: u32,
        height_px: u32,
    ) -> Self {
        let focal_px = (width_px as f64 / 2.0) / (fov_rad / 2.0).tan();
        // Camera axes in world coordinates: x_c = +x_w, y_c = −y_w, z_c = −z_w.
        let r = Rotation3::from_matrix_unchecked(Matrix3::new(
            1.0, 0.0, 0.0, //
            0.0, -1.0, 0.0, //
            0.0, 0.0, -1.0,
        ));
        Self {
            focal_px,
            principal_px: Vector2::new(width_px as f64 / 2.0, height_px as f64 / 2.0),
            width_px,
            height_px,
            world_from_camera: Isometry3::from_parts(
                Translation3::from(position_m),
                UnitQuaternion::from_rotation_matrix(&r),
            ),
            lens_k: [0.0, 0.0],
            refractive_index: 1.0,
        }
    }

    /// Where the ray from the camera to the submerged point `p_world_m` crosses the water
    /// surface (z = 0): the point the camera sees it through (Snell: sin θ_air = n sin θ_water).
    /// Points at or above the surface, or a camera below it, are their own.
    pub fn surface_point(&self, p_world_m: &Vector3<f64>) -> Vector3<f64> {
        let c = self.world_from_camera.translation.vector;
        let (h, d, n) = (c.z, -p_world_m.z, self.refractive_index);
        let along = (p_world_m - c).xy();
        let reach = along.norm();
        if h <= 0.0 || d <= 0.0 || n == 1.0 || reach < 1e-12 {
            // Straight: where the straight ray crosses the surface (or the point itself).
            if h > 0.0 && d > 0.0 {
                let s = h / (h + d);
                return Vector3::new(c.x + along.x * s, c.y + along.y * s, 0.0);
            }
            return *p_world_m;
        }
        // f(x) = sin θ_air − n sin θ_water along the plan line from the camera's foot to the
        // point rises from < 0 at x = 0 to > 0 at x = reach: Newton, kept inside by bisection.
        let f = |x: f64| {
            x / (x * x + h * h).sqrt() - n * (reach - x) / ((reach - x).powi(2) + d * d).sqrt()
        };
        let df = |x: f64| {
            h * h / (x * x + h * h).powf(1.5) + n * d * d / ((reach - x).powi(2) + d * d).powf(1.5)
        };
        let (mut lo, mut hi) = (0.0, reach);
        let mut x = reach * h / (h + d);
        for _ in 0..60 {
            let fx = f(x);
            if fx > 0.0 {
                hi = x;
            } else {
                lo = x;
            }
            let step = fx / df(x);
            if step.abs() < 1e-14 * reach.max(1.0) {
                break;
            }
            let next = x - step;
            x = if next > lo && next < hi {
                next
            } else {
                0.5 * (lo + hi)
            };
        }
        let s = x / reach;
        Vector3::new(c.x + along.x * s, c.y + along.y * s, 0.0)
    }

    /// Where the lens moves the ideal (pinhole) pixel `px`.
    pub fn distort(&self, px: &Vector2<f64>) -> Vector2<f64> {
        let [k1, k2] = self.lens_k;
        if k1 == 0.0 && k2 == 0.0 {
            return *px;
        }
        let x = (px - self.principal_px) / self.focal_px;
        let r2 = x.norm_squared();
        self.principal_px + x * (self.focal_px * (1.0 + k1 * r2 + k2 * r2 * r2))
    }

    /// The ideal (pinhole) pixel that the lens moves to `px`: the inverse of
    /// [`distort`](Self::distort), by fixed-point iteration.
    pub fn undistort(&self, px: &Vector2<f64>) -> Vector2<f64> {
        let [k1, k2] = self.lens_k;
        if k1 == 0.0 && k2 == 0.0 {
            return *px;
        }
        let xd = (px - self.principal_px) / self.focal_px;
        let mut xu = xd;
        for _ in 0..20 {
            let r2 = xu.norm_squared();
            xu = xd / (1.0 + k1 * r2 + k2 * r2 * r2);
        }
        self.principal_px + xu * self.focal_px
    }

    /// The same camera displaced by `offset_m` and turned by small angles (roll, pitch, yaw), rad,
    /// about its own axes: UAV jitter.
    pub fn perturbed(&self, offset_m: Vector3<f64>, roll_pitch_yaw_rad: Vector3<f64>) -> Self {
        let turn = UnitQuaternion::from_euler_angles(
            roll_pitch_yaw_rad.x,
            roll_pitch_yaw_rad.y,
            roll_pitch_yaw_rad.z,
        );
        let mut out = *self;
        out.world_from_camera = Isometry3::from_parts(
            Translation3::from(self.world_from_camera.translation.vector + offset_m),
            self.world_from_camera.rotation * turn,
        );
        out
    }

    /// The 3×3 intrinsic matrix K.
    pub fn intrinsics(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.focal_px,
            0.0,
            self.principal_px.x, //
            0.0,
            self.focal_px,
            self.principal_px.y, //
            0.0,
            0.0,
            1.0,
        )
    }

    /// The pixel (u, v) where world point `p_world_m` projects, or `None` behind the camera.
    pub fn pixel_from_world(&self, p_world_m: &Vector3<f64>) -> Option<Vector2<f64>> {
        // A submerged point is seen where its bent ray leaves the surface.
        let seen = if p_world_m.z < 0.0 && self.refractive_index != 1.0 {
            self.surface_point(p_world_m)
        } else {
            *p_world_m
        };
        let p_c = self
            .world_from_camera
            .inverse_transform_point(&Point3::from(seen));
        if p_c.z <= 1e-12 {
            return None;
        }
        Some(self.distort(&Vector2::new(
            self.principal_px.x + self.focal_px * p_c.x / p_c.z,
            self.principal_px.y + self.focal_px * p_c.y / p_c.z,
        )))
    }

    /// The world point at height `z_world_m` seen at pixel `px`, or `None` if the ray misses it.
    pub fn world_from_pixel(&self, px: &Vector2<f64>, z_world_m: f64) -> Option<Vector3<f64>> {
        let px = self.undistort(px);
        let dir_c = Vector3::new(
            (px.x - self.principal_px.x) / self.focal_px,
            (px.y - self.principal_px.y) / self.focal_px,
            1.0,
        );
        let mut dir_w = (self.world_from_camera.rotation * dir_c).normalize();
        let mut origin = self.world_from_camera.translation.vector;
        let n = self.refractive_index;
        if z_world_m < 0.0 && origin.z > 0.0 && n != 1.0 {
            // To the surface, then bent into the water (Snell, in vector form).
            if dir_w.z >= -1e-15 {
                return None;
            }
            origin += dir_w * (-origin.z / dir_w.z);
            let up = Vector3::z();
            let cos_i = -dir_w.dot(&up);
            let eta = 1.0 / n;
            let k = 1.0 - eta * eta * (1.0 - cos_i * cos_i);
            if k < 0.0 {
                return None;
            }
            dir_w = eta * dir_w + (eta * cos_i - k.sqrt()) * up;
        }
        if dir_w.z.abs() < 1e-15 {
            return None;
        }
        let s = (z_world_m - origin.z) / dir_w.z;
        if s <= 0.0 {
            return None;
        }
        Some(origin + dir_w * s)
    }

    /// Metres per pixel on the plane at height `z_world_m` under the nominal (nadir) view (a
    /// submerged plane looks nearer by its depth × (1 − 1/n)).
    pub fn metres_per_pixel_at(&self, z_world_m: f64) -> f64 {
        let h = self.world_from_camera.translation.vector.z;
        if z_world_m < 0.0 && h > 0.0 {
            (h - z_world_m / self.refractive_index) / self.focal_px
        } else {
            (h - z_world_m) / self.focal_px
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refraction_round_trips_and_obeys_snell() {
        let mut cam =
            CameraModel::looking_down(Vector3::new(1.65, 1.1, 4.0), 60f64.to_radians(), 1024, 1024);
        cam.refractive_index = 1.333;
        cam.lens_k = [-0.05, 0.0];
        for p in [
            Vector3::new(3.1, 2.0, -0.9),
            Vector3::new(1.65, 1.1, -0.3),
            Vector3::new(0.2, 0.3, -0.5),
            Vector3::new(2.0, 1.0, 0.1),
        ] {
            let px = cam.pixel_from_world(&p).unwrap();
            let back = cam.world_from_pixel(&px, p.z).unwrap();
            assert!((back - p).norm() < 1e-9, "{p} -> {px} -> {back}");
        }
        // Snell at the surface point: sin θ_air = n sin θ_water.
        let p = Vector3::new(3.0, 2.0, -0.8);
        let s = cam.surface_point(&p);
        let c = cam.world_from_camera.translation.vector;
        let (air, water) = ((s - c).normalize(), (p - s).normalize());
        let sin = |v: Vector3<f64>| v.xy().norm();
        let gap = sin(air) - 1.333 * sin(water);
        assert!(gap.abs() < 1e-12, "{gap}");
        // A submerged point looks shallower: off-axis, it is seen farther from the nadir than
        // with straight rays.
        let straight = CameraModel {
            refractive_index: 1.0,
            ..cam
        };
        let nadir = cam.principal_px;
        assert!(
            (cam.pixel_from_world(&p).unwrap() - nadir).norm()
                > (straight.pixel_from_world(&p).unwrap() - nadir).norm() + 5.0
        );
    }

    #[test]
    fn a_distorting_lens_round_trips_and_moves_the_corners_inward() {
        let mut cam =
            CameraModel::looking_down(Vector3::new(1.65, 1.1, 4.0), 60f64.to_radians(), 1024, 1024);
        let corner = Vector3::new(3.3, 2.2, -0.5);
        let pinhole = cam.pixel_from_world(&corner).unwrap();
        cam.lens_k = [-0.12, 0.02];
        let barrel = cam.pixel_from_world(&corner).unwrap();
        assert!((barrel - cam.principal_px).norm() < (pinhole - cam.principal_px).norm() - 5.0);
        for p in [
            corner,
            Vector3::new(1.65, 1.1, -0.3),
            Vector3::new(0.1, 2.1, -1.0),
        ] {
            let px = cam.pixel_from_world(&p).unwrap();
            let back = cam.world_from_pixel(&px, p.z).unwrap();
            assert!((back - p).norm() < 1e-9, "{p} -> {px} -> {back}");
        }
    }

    #[test]
    fn pixel_and_world_round_trip() {
        let cams = [
            CameraModel::looking_down(Vector3::new(1.65, 1.1, 4.0), 60f64.to_radians(), 1024, 1024),
            CameraModel::looking_down(Vector3::new(1.65, 1.1, 4.0), 60f64.to_radians(), 640, 480)
                .perturbed(
                    Vector3::new(0.02, -0.01, 0.05),
                    Vector3::new(0.01, -0.02, 0.3),
                ),
        ];
        for cam in cams {
            for p in [
                Vector3::new(0.3, 0.2, -0.3),
                Vector3::new(2.9, 1.9, -0.9),
                Vector3::new(1.65, 1.1, 0.0),
            ] {
                let px = cam.pixel_from_world(&p).unwrap();
                let back = cam.world_from_pixel(&px, p.z).unwrap();
                assert!((back - p).norm() < 1e-9, "{p} -> {px} -> {back}");
            }
        }
    }

    #[test]
    fn nominal_view_is_a_map_with_north_up() {
        let cam =
            CameraModel::looking_down(Vector3::new(0.0, 0.0, 4.0), 60f64.to_radians(), 1000, 1000);
        let c = cam.pixel_from_world(&Vector3::new(0.0, 0.0, 0.0)).unwrap();
        assert!((c - Vector2::new(500.0, 500.0)).norm() < 1e-9);
        let east = cam.pixel_from_world(&Vector3::new(1.0, 0.0, 0.0)).unwrap();
        let north = cam.pixel_from_world(&Vector3::new(0.0, 1.0, 0.0)).unwrap();
        assert!(east.x > c.x && (east.y - c.y).abs() < 1e-9);
        assert!(north.y < c.y && (north.x - c.x).abs() < 1e-9);
        // Horizontal field of view: the image edge is at altitude·tan(30°).
        let edge = cam
            .pixel_from_world(&Vector3::new(4.0 * 30f64.to_radians().tan(), 0.0, 0.0))
            .unwrap();
        assert!((edge.x - 1000.0).abs() < 1e-9);
        assert!((cam.metres_per_pixel_at(-1.0) - 5.0 / cam.focal_px).abs() < 1e-15);
    }
}
