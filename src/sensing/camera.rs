//! The camera model: a pinhole above the pool looking straight down (SPEC §7).
//!
//! Frames: the camera frame has x to the image's right, y to the image's bottom and z along
//! the optical axis. The nominal camera looks along world −z with image right = world +x and
//! image up = world +y, so an image reads like a map of the pool with north (+y) up. Refraction
//! at the water surface is not modelled: rays are straight, and `world_from_pixel` takes the
//! depth of the plane to intersect (the robots' pressure sensors give it). With radial lens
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
        }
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
        let p_c = self
            .world_from_camera
            .inverse_transform_point(&Point3::from(*p_world_m));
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
        let dir_w = self.world_from_camera.rotation * dir_c;
        let origin = self.world_from_camera.translation.vector;
        if dir_w.z.abs() < 1e-15 {
            return None;
        }
        let s = (z_world_m - origin.z) / dir_w.z;
        if s <= 0.0 {
            return None;
        }
        Some(origin + dir_w * s)
    }

    /// Metres per pixel on the plane at height `z_world_m` under the nominal (nadir) view.
    pub fn metres_per_pixel_at(&self, z_world_m: f64) -> f64 {
        (self.world_from_camera.translation.vector.z - z_world_m) / self.focal_px
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
