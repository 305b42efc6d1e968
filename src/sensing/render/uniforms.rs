//! What the shader is told each frame ([`FrameUniform`], camera.wgsl's `Frame`): the camera, the
//! lens, the sun, the water, the pool and the noise seed; and the seeded water behind it
//! (surface waves, the caustic pattern's salt and offset).

use nalgebra::{Vector2, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::projection::clip_from_world;
use super::Scene;
use crate::math::{splitmix64, GOLDEN_GAMMA};
use crate::scenario::CameraConfig;
use crate::sensing::CameraModel;

/// Period of the floor tile texture on the floor, m (4 × 4 tiles of 0.125 m).
const TILE_PERIOD_M: f64 = 0.5;
const SKY_IRRADIANCE: f64 = 0.35;
const SUN_IRRADIANCE: f64 = 0.85;
/// Stream constant mixed into the seed of the sensor noise.
const NOISE_STREAM: u64 = 0x4E4F_4953_4553_454E; // "NOISESEN"

#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct FrameUniform {
    clip_from_world: [[f32; 4]; 4],
    rot: [[f32; 4]; 3],
    camera_pos: [f32; 4],
    intrinsics: [f32; 4],
    lens: [f32; 4],
    sun: [f32; 4],
    attenuation: [f32; 4],
    water: [f32; 4],
    caustics: [f32; 4],
    pool: [f32; 4],
    misc: [f32; 4],
    waves: [[f32; 4]; 3],
    noise: [f32; 4],
    seed: [u32; 4],
}

/// One travelling surface wave: wave vector (rad/m), slope amplitude, phase at t = 0 and
/// angular frequency (deep-water dispersion ω² = g k).
#[derive(Debug, Clone, Copy)]
struct Wave {
    k: Vector2<f64>,
    slope: f64,
    phase0: f64,
    omega: f64,
}

/// The seeded water: three surface waves, and the salt and offset of the caustic pattern.
pub(super) struct Water {
    waves: [Wave; 3],
    caustic_salt: u32,
    caustic_offset_m: [f64; 2],
}

impl Water {
    /// The water drawn from `rng` (the water stream, after the caustic cells' feature points).
    pub fn seeded(water_rng: &mut ChaCha8Rng) -> Self {
        let waves = std::array::from_fn(|_| {
            let wavelength_m = water_rng.random_range(0.25..0.9);
            let heading = water_rng.random_range(0.0..std::f64::consts::TAU);
            let k = std::f64::consts::TAU / wavelength_m;
            Wave {
                k: Vector2::new(heading.cos(), heading.sin()) * k,
                slope: water_rng.random_range(0.02..0.045),
                phase0: water_rng.random_range(0.0..std::f64::consts::TAU),
                omega: (9.81 * k).sqrt(),
            }
        });
        let caustic_salt = water_rng.random_range(0..(1u32 << 24));
        let caustic_offset_m = [
            water_rng.random_range(0.0..100.0),
            water_rng.random_range(0.0..100.0),
        ];
        Self {
            waves,
            caustic_salt,
            caustic_offset_m,
        }
    }
}

/// The uniform of frame `scene` through `camera`, drawn with `cfg`'s effects by a renderer
/// seeded with `seed`.
pub(super) fn frame_uniform(
    cfg: &CameraConfig,
    camera: &CameraModel,
    scene: &Scene<'_>,
    seed: u64,
    water: &Water,
) -> FrameUniform {
    let cam = camera.world_from_camera.translation.vector;
    let (elev, azim) = (
        cfg.sun_elevation_deg.to_radians(),
        cfg.sun_azimuth_deg.to_radians(),
    );
    let sun = Vector3::new(elev.cos() * azim.cos(), elev.cos() * azim.sin(), elev.sin());
    let m = clip_from_world(camera).cast::<f32>();
    let r = camera.world_from_camera.rotation.to_rotation_matrix();
    let rm = r.matrix();
    let pool = scene.pool.map_or([0.0; 4], |p| {
        [p.length_m as f32, p.width_m as f32, p.depth_m as f32, 1.0]
    });
    let (a, w) = (cfg.attenuation_per_m, cfg.water_rgb);
    let noise_seed =
        splitmix64(splitmix64(seed ^ NOISE_STREAM) ^ scene.frame_index.wrapping_mul(GOLDEN_GAMMA));
    let waves = water.waves.map(|wv| {
        let phase = (wv.phase0 + wv.omega * scene.t_s).rem_euclid(std::f64::consts::TAU);
        [wv.k.x as f32, wv.k.y as f32, wv.slope as f32, phase as f32]
    });
    FrameUniform {
        clip_from_world: [0, 1, 2, 3].map(|j| [m[(0, j)], m[(1, j)], m[(2, j)], m[(3, j)]]),
        rot: [0, 1, 2].map(|j| [rm[(0, j)] as f32, rm[(1, j)] as f32, rm[(2, j)] as f32, 0.0]),
        camera_pos: [cam.x as f32, cam.y as f32, cam.z as f32, 1.0],
        intrinsics: [
            camera.focal_px as f32,
            camera.principal_px.x as f32,
            camera.principal_px.y as f32,
            0.0,
        ],
        lens: [
            cfg.lens_k1 as f32,
            cfg.lens_k2 as f32,
            camera.width_px as f32,
            camera.height_px as f32,
        ],
        sun: [
            sun.x as f32,
            sun.y as f32,
            sun.z as f32,
            SUN_IRRADIANCE as f32,
        ],
        attenuation: [a[0] as f32, a[1] as f32, a[2] as f32, SKY_IRRADIANCE as f32],
        water: [
            w[0] as f32,
            w[1] as f32,
            w[2] as f32,
            cfg.glare_strength as f32,
        ],
        caustics: [
            cfg.caustics_strength as f32,
            (1.0 / cfg.caustics_scale_m) as f32,
            // The phase only feeds sines: wrap it to keep f32 precision over long runs.
            (scene.t_s * cfg.caustics_speed_radps).rem_euclid(2.0e3 * std::f64::consts::TAU) as f32,
            water.caustic_salt as f32,
        ],
        pool,
        misc: [
            camera.refractive_index as f32,
            TILE_PERIOD_M as f32,
            water.caustic_offset_m[0] as f32,
            water.caustic_offset_m[1] as f32,
        ],
        waves,
        noise: [cfg.noise_std as f32, 0.0, 0.0, 0.0],
        seed: [noise_seed as u32, (noise_seed >> 32) as u32, 0, 0],
    }
}
