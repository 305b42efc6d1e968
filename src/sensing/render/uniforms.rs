//! What the shader is told each frame ([`FrameUniform`], camera.wgsl's `Frame`): the camera, the
//! lens, the sun, the water and the pool; and the seeded water behind it
//! (surface waves, the caustic pattern's salt and offset).

use nalgebra::{Matrix4, Vector2, Vector3, Vector4};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::projection::clip_from_world;
use super::scene::{ABYSS_DEPTH_M, DECK_HEIGHT_M, WALL_THICKNESS_M};
use super::Scene;
use crate::scenario::{CameraConfig, PoolBounds};
use crate::sensing::CameraModel;

/// Period of the floor tile texture on the floor, m (4 × 4 tiles of 0.125 m).
const TILE_PERIOD_M: f64 = 0.5;
const SKY_IRRADIANCE: f64 = 0.35;
const SUN_IRRADIANCE: f64 = 0.85;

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
    wave_phase: [f32; 4],
    floor: [f32; 4],
    floor_rect: [f32; 4],
    pool_rect: [f32; 4],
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

/// The share of an upward-facing surface's light that comes from the sun (the part the
/// caustics modulate), the sun `sun_z_up` above the horizon (sine of its elevation):
/// sun / (sky + sun) in camera.wgsl's lighting.
fn sun_share_of_floor_light(sun_z_up: f64) -> f64 {
    let sun = SUN_IRRADIANCE * sun_z_up.max(0.0);
    sun / (SKY_IRRADIANCE + sun)
}

/// The screen rectangle (NDC x0, y0, x1, y1, within the screen) that holds the plan box
/// `[x0, x1] × [y0, y1]` from `z0` up to `z1` (m) as `clip_from_world` sees it; the whole screen
/// when part of it is not in front of the camera. A submerged point is seen where its bent ray
/// crosses the surface, between its own image and that of the point straight above it on the
/// surface, so a box that reaches the surface holds all its points are seen at.
fn screen_rect(clip_from_world: &Matrix4<f64>, plan: [f64; 4], z0: f64, z1: f64) -> [f32; 4] {
    let mut r = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for i in 0..8 {
        let corner = Vector4::new(
            plan[if i & 1 == 0 { 0 } else { 1 }],
            plan[if i & 2 == 0 { 2 } else { 3 }],
            if i & 4 == 0 { z0 } else { z1 },
            1.0,
        );
        let clip = clip_from_world * corner;
        if clip.w < 1e-6 {
            return [-1.0, -1.0, 1.0, 1.0];
        }
        let (x, y) = (clip.x / clip.w, clip.y / clip.w);
        r = [r[0].min(x), r[1].min(y), r[2].max(x), r[3].max(y)];
    }
    r.map(|v| v.clamp(-1.0, 1.0) as f32)
}

/// The frame's water rectangles (camera.wgsl's `floor_rect`, `pool_rect`): the pool's floor,
/// and the pool with its walls up to the deck; the whole screen in open water.
fn water_rects(camera: &CameraModel, pool: Option<&PoolBounds>) -> ([f32; 4], [f32; 4]) {
    let Some(p) = pool else {
        return ([-1.0, -1.0, 1.0, 1.0], [-1.0, -1.0, 1.0, 1.0]);
    };
    let m = clip_from_world(camera);
    let floor = screen_rect(&m, [0.0, p.length_m, 0.0, p.width_m], -p.depth_m, 0.0);
    let w = WALL_THICKNESS_M;
    let whole = screen_rect(
        &m,
        [-w, p.length_m + w, -w, p.width_m + w],
        -p.depth_m,
        DECK_HEIGHT_M,
    );
    (floor, whole)
}

/// The uniform of frame `scene` through `camera`, drawn with `cfg`'s effects in `water`.
pub(super) fn frame_uniform(
    cfg: &CameraConfig,
    camera: &CameraModel,
    scene: &Scene<'_>,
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
    let waves = water.waves.map(|wv| {
        let along = wv.k.normalize() * wv.slope;
        [wv.k.x as f32, wv.k.y as f32, along.x as f32, along.y as f32]
    });
    let phases = water
        .waves
        .map(|wv| (wv.phase0 + wv.omega * scene.t_s).rem_euclid(std::f64::consts::TAU) as f32);
    let (floor_rect, pool_rect) = water_rects(camera, scene.pool.as_ref());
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
        wave_phase: [phases[0], phases[1], phases[2], 0.0],
        floor: [
            scene.pool.map_or(ABYSS_DEPTH_M, |p| p.depth_m) as f32,
            sun_share_of_floor_light(sun.z) as f32,
            0.0,
            0.0,
        ],
        floor_rect,
        pool_rect,
    }
}
