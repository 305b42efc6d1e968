//! The renderer's camera math: the world → clip matrix that matches [`CameraModel`]'s pinhole,
//! the lens distortion as the post pass draws it, and the UAV's seeded hover drift.

use nalgebra::{Matrix4, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::scenario::CameraConfig;
use crate::sensing::CameraModel;

/// Depth range of the projection, m from the camera.
const NEAR_M: f64 = 0.05;
const FAR_M: f64 = 500.0;
/// Stream constant mixed into the seed of the hover drift.
const JITTER_STREAM: u64 = 0x4A49_5454_4552_5541; // "JITTERUA"

/// The world → clip matrix of `camera` in wgpu's conventions (x right, y up, depth 0…1): its
/// clip-space x/w, y/w map to exactly [`CameraModel::pixel_from_world`]'s pinhole pixel (before
/// any lens distortion, which the post pass adds).
pub fn clip_from_world(camera: &CameraModel) -> Matrix4<f64> {
    let (w, h) = (f64::from(camera.width_px), f64::from(camera.height_px));
    let (f, c) = (camera.focal_px, camera.principal_px);
    // ndc_x = 2u/W − 1, ndc_y = 1 − 2v/H with u = cx + f x/z, v = cy + f y/z (camera frame).
    let depth = FAR_M / (FAR_M - NEAR_M);
    #[rustfmt::skip]
    let projection = Matrix4::new(
        2.0 * f / w, 0.0, 2.0 * c.x / w - 1.0, 0.0,
        0.0, -2.0 * f / h, 1.0 - 2.0 * c.y / h, 0.0,
        0.0, 0.0, depth, -depth * NEAR_M,
        0.0, 0.0, 1.0, 0.0,
    );
    projection * camera.world_from_camera.inverse().to_homogeneous()
}

/// Where the radial lens distortion (k1, k2) moves the undistorted pixel `px`: the pixel the
/// rendered image shows it at, x_d = x_u (1 + k1 r² + k2 r⁴) in normalised coordinates.
pub fn distort_pixel(camera: &CameraModel, k1: f64, k2: f64, px: &Vector2<f64>) -> Vector2<f64> {
    CameraModel {
        lens_k: [k1, k2],
        ..*camera
    }
    .distort(px)
}

/// One sinusoid of the UAV's hover drift (unit amplitude scale).
#[derive(Debug, Clone, Copy)]
struct Drift {
    amplitude: f64,
    omega: f64,
    phase: f64,
}

/// The UAV's hover drift: per camera axis (x, y, z offsets, then roll, pitch, yaw) a sum of three
/// seeded sinusoids with unit standard deviation.
pub(super) struct HoverDrift([[Drift; 3]; 6]);

impl HoverDrift {
    /// The drift of the renderer seeded with `seed`.
    pub fn seeded(seed: u64) -> Self {
        let mut jitter_rng = ChaCha8Rng::seed_from_u64(seed ^ JITTER_STREAM);
        Self(std::array::from_fn(|_| {
            std::array::from_fn(|_| Drift {
                // Three sinusoids of amplitude √(2/3): their sum has unit standard deviation.
                amplitude: (2.0f64 / 3.0).sqrt(),
                omega: std::f64::consts::TAU * jitter_rng.random_range(0.05..0.6),
                phase: jitter_rng.random_range(0.0..std::f64::consts::TAU),
            })
        }))
    }

    /// `nominal` moved by the drift at frame `frame_index` of a camera running at
    /// `config.rate_hz`, scaled to `config`'s jitter deviations; `nominal` itself without jitter.
    pub fn camera(
        &self,
        config: &CameraConfig,
        nominal: &CameraModel,
        frame_index: u64,
    ) -> CameraModel {
        let (sigma_p, sigma_a) = (
            config.jitter_position_m,
            config.jitter_angle_deg.to_radians(),
        );
        if sigma_p == 0.0 && sigma_a == 0.0 {
            return *nominal;
        }
        let t_s = frame_index as f64 / config.rate_hz;
        let value = |axis: usize| -> f64 {
            self.0[axis]
                .iter()
                .map(|d| d.amplitude * (d.omega * t_s + d.phase).sin())
                .sum()
        };
        nominal.perturbed(
            Vector3::new(value(0), value(1), value(2)) * sigma_p,
            Vector3::new(value(3), value(4), value(5)) * sigma_a,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_matrix_agrees_with_pixel_from_world() {
        let cam =
            CameraModel::looking_down(Vector3::new(1.65, 1.1, 4.0), 60f64.to_radians(), 640, 480)
                .perturbed(
                    Vector3::new(0.03, -0.02, 0.05),
                    Vector3::new(0.01, -0.015, 0.2),
                );
        let m = clip_from_world(&cam).cast::<f32>();
        for p in [
            Vector3::new(0.1, 0.2, -1.0),
            Vector3::new(3.1, 2.0, -0.3),
            Vector3::new(1.65, 1.1, 0.0),
            Vector3::new(2.5, 0.4, 0.1),
        ] {
            let expected = cam.pixel_from_world(&p).unwrap();
            let clip = m * nalgebra::Vector4::new(p.x as f32, p.y as f32, p.z as f32, 1.0);
            let (nx, ny, nz) = (clip.x / clip.w, clip.y / clip.w, clip.z / clip.w);
            let u = f64::from((nx + 1.0) / 2.0) * 640.0;
            let v = f64::from((1.0 - ny) / 2.0) * 480.0;
            assert!(
                (u - expected.x).abs() < 0.01 && (v - expected.y).abs() < 0.01,
                "{p}"
            );
            assert!((0.0..1.0).contains(&nz), "depth {nz} inside the range");
        }
    }

    #[test]
    fn distortion_round_trips_and_is_the_identity_when_off() {
        let cam =
            CameraModel::looking_down(Vector3::new(0.0, 0.0, 4.0), 60f64.to_radians(), 1024, 1024);
        let px = Vector2::new(900.0, 100.0);
        assert_eq!(distort_pixel(&cam, 0.0, 0.0, &px), px);
        let d = distort_pixel(&cam, -0.12, 0.02, &px);
        // Barrel distortion pulls the corner toward the centre.
        assert!((d - cam.principal_px).norm() < (px - cam.principal_px).norm());
        let lens = CameraModel {
            lens_k: [-0.12, 0.02],
            ..cam
        };
        let back = lens.undistort(&d);
        assert!((back - px).norm() < 1e-6, "{back}");
    }
}
