//! The UAV camera's off-screen renderer (SPEC §7): wgpu, no window, no surface.
//!
//! The scene pass (shaders/camera.wgsl) draws the pool floor (tiles from assets/, lane lines),
//! the walls and the deck, robots (a shaded hemispherical shell, dome up, four legs in an X, a
//! coloured marker painted on top) and obstacles (dark balls or cylinders) in true perspective
//! through [`CameraModel`], with a depth buffer, animated caustics and Beer–Lambert attenuation
//! per channel along the light and the line of sight, then finishes each pixel: the sun's glare
//! on the wavy surface, tone mapping to sRGB and seeded sensor noise. With radial lens
//! distortion on, the scene goes to a linear-light texture and a second pass resamples it
//! through the lens before finishing. The 8-bit image is read back into an [`image::RgbImage`].
//! Every random effect derives from the seed given to [`Renderer::new`]: the same seed, scene
//! and frame give byte-identical images on one adapter.
//!
//! Adapters: the best available (discrete, then integrated GPU), falling back to Mesa's
//! software rasterizers (lavapipe through Vulkan, llvmpipe through GL/EGL);
//! `SHOAL_WGPU_BACKEND=vulkan|gl` restricts the choice. One device serves a whole run.

mod adapter;
mod mesh;
mod scene;

pub use adapter::BACKEND_ENV;

use std::sync::{Arc, Mutex};

use nalgebra::{Matrix4, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::math::{splitmix64, GOLDEN_GAMMA};
use crate::scenario::{CameraConfig, PoolBounds, MARKER_PALETTE_RGB};
use crate::sensing::CameraModel;
use mesh::{Instance, MeshSet, Vertex};

/// The paint of an obstacle that sets no colour of its own (a black rubber ball), sRGB.
pub const OBSTACLE_RGB: [u8; 3] = [16, 16, 18];
/// The robots' shell plastic, sRGB.
pub const SHELL_RGB: [u8; 3] = [226, 229, 231];
/// Height of the pool deck above the water surface, m.
pub const DECK_HEIGHT_M: f64 = 0.1;

/// Period of the floor tile texture on the floor, m (4 × 4 tiles of 0.125 m).
const TILE_PERIOD_M: f64 = 0.5;
/// Depth range of the projection, m from the camera.
const NEAR_M: f64 = 0.05;
const FAR_M: f64 = 500.0;
const SKY_IRRADIANCE: f64 = 0.35;
const SUN_IRRADIANCE: f64 = 0.85;
/// The camera image: 8-bit sRGB values, encoded by the shader.
const OUTPUT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// Size of the caustic cell texture, texels per side.
const CAUSTIC_TEXELS: usize = 512;
/// Cells per side of the caustic texture (camera.wgsl's CAUSTIC_CELLS).
const CAUSTIC_CELLS: usize = 8;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
const CAMERA_WGSL: &str = include_str!("../../../shaders/camera.wgsl");
const FLOOR_TILES_PNG: &[u8] = include_bytes!("../../../assets/floor_tiles.png");
/// Per-stream constants mixed into the seed.
const JITTER_STREAM: u64 = 0x4A49_5454_4552_5541; // "JITTERUA"
const WATER_STREAM: u64 = 0x5741_5445_5253_5246; // "WATERSRF"
const NOISE_STREAM: u64 = 0x4E4F_4953_4553_454E; // "NOISESEN"

/// Why the renderer could not start or draw.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No adapter on any backend tried.
    #[error("no GPU adapter found (backends tried: {tried}); {hint}", hint = adapter::INSTALL_HINT)]
    NoAdapter {
        /// The backends asked, and the adapters that refused a device.
        tried: String,
    },
    /// `SHOAL_WGPU_BACKEND` names no backend.
    #[error("{0}")]
    Backend(String),
    /// Adapters were found but none gave a device.
    #[error("no adapter gave a device: {0}")]
    Device(String),
    /// The camera cannot be rendered as configured.
    #[error("camera: {0}")]
    Config(String),
    /// The GPU reported an error while drawing or reading back.
    #[error("GPU: {0}")]
    Gpu(String),
    /// A built-in asset did not decode.
    #[error("asset: {0}")]
    Asset(String),
}

/// What a body is, for the way it is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BodyKind {
    /// A USR: hemispherical shell dome up, four legs in an X, a marker on top.
    Robot,
    /// An obstacle: a ball, or an upright cylinder when it has a height.
    Obstacle,
}

/// One body in the camera's view.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneBody {
    /// Robot or obstacle.
    pub kind: BodyKind,
    /// World position, m: a robot's shell centre (the dome rises `radius_m` above it), an
    /// obstacle's centre.
    pub position_m: Vector3<f64>,
    /// Heading about +z, rad (turns a robot's legs).
    pub yaw_rad: f64,
    /// Radius of the drawn shell or obstacle, m (a USR's shell: 0.15).
    pub radius_m: f64,
    /// Height of an upright cylinder, m; `None` draws a ball (robots ignore it).
    pub height_m: Option<f64>,
    /// sRGB colour: a robot's marker ([`marker_rgb`]), an obstacle's paint ([`OBSTACLE_RGB`]).
    pub marker_rgb: [u8; 3],
    /// Radius of a robot's marker seen from above, m: the marker is the cap of the dome inside
    /// this radius, painted on the shell (obstacles ignore it).
    pub marker_radius_m: f64,
}

/// Everything one frame shows.
#[derive(Debug, Clone, Copy)]
pub struct Scene<'a> {
    /// The pool (floor, walls, deck), or `None` for open water.
    pub pool: Option<PoolBounds>,
    /// Robots and obstacles.
    pub bodies: &'a [SceneBody],
    /// Simulation time, s (animates caustics and surface waves).
    pub t_s: f64,
    /// Frame number (seeds the sensor noise).
    pub frame_index: u64,
}

/// Points on the outline of a robot as drawn (its dome and the rims of its four water-jet pods,
/// which reach beyond the shell), for tight label boxes: shell centre `position_m`, heading
/// `yaw_rad`, shell radius `radius_m`.
pub fn robot_outline_points(
    position_m: &Vector3<f64>,
    yaw_rad: f64,
    radius_m: f64,
) -> Vec<Vector3<f64>> {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, TAU};
    let r = radius_m;
    let mut pts = Vec::with_capacity(4 * 2 * 24 + 72 * 7);
    for i in 0..=6 {
        let lat = FRAC_PI_2 * f64::from(i) / 6.0;
        for k in 0..72 {
            let a = TAU * f64::from(k) / 72.0;
            pts.push(
                position_m + r * Vector3::new(lat.cos() * a.cos(), lat.cos() * a.sin(), lat.sin()),
            );
        }
    }
    for leg in 0..4 {
        let heading = yaw_rad + FRAC_PI_4 + f64::from(leg) * FRAC_PI_2;
        let axis = position_m
            + r * Vector3::new(
                scene::POD_RADIAL * heading.cos(),
                scene::POD_RADIAL * heading.sin(),
                scene::POD_Z,
            );
        for dz in [-scene::POD_HALF_HEIGHT, scene::POD_HALF_HEIGHT] {
            for k in 0..24 {
                let a = TAU * f64::from(k) / 24.0;
                pts.push(
                    axis + r * Vector3::new(
                        scene::POD_RADIUS * a.cos(),
                        scene::POD_RADIUS * a.sin(),
                        dz,
                    ),
                );
            }
        }
    }
    pts
}

/// The marker colour of robot `robot_index` (0-based), sRGB: yellow and red as in the paper's
/// pool runs, then colours far from both, from each other and from the water's blues.
pub fn marker_rgb(robot_index: usize) -> [u8; 3] {
    MARKER_PALETTE_RGB[robot_index % MARKER_PALETTE_RGB.len()]
}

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

/// The inverse of [`distort_pixel`] (fixed-point iteration, as the post shader does it).
pub fn undistort_pixel(camera: &CameraModel, k1: f64, k2: f64, px: &Vector2<f64>) -> Vector2<f64> {
    CameraModel {
        lens_k: [k1, k2],
        ..*camera
    }
    .undistort(px)
}

fn srgb_to_linear(c: u8) -> f64 {
    let c = f64::from(c) / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn linear_rgb(rgb: [u8; 3]) -> [f64; 3] {
    rgb.map(srgb_to_linear)
}

#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct FrameUniform {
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

/// One sinusoid of the UAV's hover drift (unit amplitude scale).
#[derive(Debug, Clone, Copy)]
struct Drift {
    amplitude: f64,
    omega: f64,
    phase: f64,
}

/// Render targets and readback for one image size.
struct Targets {
    width: u32,
    height: u32,
    depth_view: wgpu::TextureView,
    output: wgpu::Texture,
    output_view: wgpu::TextureView,
    /// With lens distortion: the linear-light scene and the post pass's bind group.
    linear: Option<(wgpu::TextureView, wgpu::BindGroup)>,
    readback: wgpu::Buffer,
    padded_row_bytes: u32,
}

/// The off-screen UAV camera: one wgpu device, its pipelines and buffers, reused every frame.
pub struct Renderer {
    config: CameraConfig,
    info: wgpu::AdapterInfo,
    device: wgpu::Device,
    queue: wgpu::Queue,
    /// Per part of the scene (camera.wgsl's `PART`): pool, deck, bodies.
    scene_pipelines: [wgpu::RenderPipeline; 3],
    /// Only with lens distortion.
    post_pipeline: Option<wgpu::RenderPipeline>,
    frame_bind_group: wgpu::BindGroup,
    post_layout: wgpu::BindGroupLayout,
    post_sampler: wgpu::Sampler,
    frame_uniform: wgpu::Buffer,
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    ranges: [(u32, u32, i32); mesh::MESH_KINDS],
    instance_buffer: wgpu::Buffer,
    instance_capacity: usize,
    linear_format: wgpu::TextureFormat,
    targets: Option<Targets>,
    errors: Arc<Mutex<Option<String>>>,
    batches: scene::Batches,
    seed: u64,
    drift: [[Drift; 3]; 6],
    waves: [Wave; 3],
    caustic_salt: u32,
    caustic_offset_m: [f64; 2],
}

// The caller may move the renderer to a worker thread.
const _: fn() = || {
    fn send<T: Send>() {}
    send::<Renderer>();
};

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer")
            .field("adapter", &self.adapter_info())
            .field("seed", &self.seed)
            .finish_non_exhaustive()
    }
}

fn check_config(config: &CameraConfig) -> Result<(), RenderError> {
    let finite = [
        config.altitude_m,
        config.fov_deg,
        config.rate_hz,
        config.caustics_strength,
        config.caustics_scale_m,
        config.caustics_speed_radps,
        config.glare_strength,
        config.sun_elevation_deg,
        config.sun_azimuth_deg,
        config.noise_std,
        config.lens_k1,
        config.lens_k2,
        config.jitter_position_m,
        config.jitter_angle_deg,
    ]
    .iter()
    .chain(&config.attenuation_per_m)
    .chain(&config.water_rgb)
    .all(|v| v.is_finite());
    let problem = if !finite {
        Some("every camera parameter must be finite")
    } else if config.width_px == 0 || config.height_px == 0 {
        Some("width_px and height_px must be ≥ 1")
    } else if config.altitude_m <= 0.0 {
        Some("altitude_m must be > 0 (the camera flies above the water)")
    } else if config.rate_hz <= 0.0 {
        Some("rate_hz must be > 0")
    } else if !(config.fov_deg > 0.0 && config.fov_deg < 180.0) {
        Some("fov_deg must be in (0, 180)")
    } else if config.attenuation_per_m.iter().any(|&c| c < 0.0)
        || config.water_rgb.iter().any(|&c| !(0.0..=1.0).contains(&c))
    {
        Some("attenuation_per_m must be ≥ 0 and water_rgb in 0…1")
    } else if config.caustics_strength < 0.0
        || config.glare_strength < 0.0
        || config.noise_std < 0.0
        || config.jitter_position_m < 0.0
        || config.jitter_angle_deg < 0.0
    {
        Some("effect strengths, noise_std and jitter must be ≥ 0")
    } else if config.caustics_scale_m <= 0.0 {
        Some("caustics_scale_m must be > 0")
    } else {
        None
    };
    problem.map_or(Ok(()), |p| Err(RenderError::Config(p.to_string())))
}

/// Decodes the tile texture into linear light (RGBA8, plenty for these pale colours, and no
/// sRGB decoding per sample on a software rasterizer) with its mip chain (2×2 box filter).
fn tile_mips() -> Result<Vec<(u32, Vec<u8>)>, RenderError> {
    let img = image::load_from_memory_with_format(FLOOR_TILES_PNG, image::ImageFormat::Png)
        .map_err(|e| RenderError::Asset(format!("floor_tiles.png: {e}")))?
        .to_rgba8();
    let size = img.width();
    if size != img.height() || !size.is_power_of_two() {
        return Err(RenderError::Asset(
            "floor_tiles.png must be square, a power of two".into(),
        ));
    }
    let mut linear: Vec<f32> = img
        .into_raw()
        .chunks_exact(4)
        .flat_map(|px| {
            let l = |c: u8| srgb_to_linear(c) as f32;
            [l(px[0]), l(px[1]), l(px[2]), f32::from(px[3]) / 255.0]
        })
        .collect();
    let quantise = |v: &[f32]| {
        v.iter()
            .map(|&c| (c * 255.0).round().clamp(0.0, 255.0) as u8)
            .collect()
    };
    let mut levels = vec![(size, quantise(&linear))];
    let mut s = size as usize;
    while s > 1 {
        let half = s / 2;
        let mut next = vec![0f32; half * half * 4];
        for y in 0..half {
            for x in 0..half {
                for c in 0..4 {
                    let at = |xx: usize, yy: usize| linear[(yy * s + xx) * 4 + c];
                    next[(y * half + x) * 4 + c] = 0.25
                        * (at(2 * x, 2 * y)
                            + at(2 * x + 1, 2 * y)
                            + at(2 * x, 2 * y + 1)
                            + at(2 * x + 1, 2 * y + 1));
                }
            }
        }
        levels.push((half as u32, quantise(&next)));
        (linear, s) = (next, half);
    }
    Ok(levels)
}

/// A tileable cellular pattern for the caustics: per texel, the distance to the nearest cell
/// edge (in cells, ×2, clamped), of `CAUSTIC_CELLS`² cells with seeded feature points.
fn caustic_cells(rng: &mut ChaCha8Rng) -> Vec<u8> {
    let n = CAUSTIC_CELLS;
    let points: Vec<Vector2<f64>> = (0..n * n)
        .map(|_| Vector2::new(rng.random_range(0.1..0.9), rng.random_range(0.1..0.9)))
        .collect();
    let texels_per_cell = (CAUSTIC_TEXELS / n) as f64;
    let mut out = vec![0u8; CAUSTIC_TEXELS * CAUSTIC_TEXELS];
    for (i, texel) in out.iter_mut().enumerate() {
        let q = Vector2::new(
            ((i % CAUSTIC_TEXELS) as f64 + 0.5) / texels_per_cell,
            ((i / CAUSTIC_TEXELS) as f64 + 0.5) / texels_per_cell,
        );
        let (cx, cy) = (q.x.floor() as i64, q.y.floor() as i64);
        // The nearest two feature points among the 5×5 cells around (wrapping: tileable).
        let (mut p1, mut d1, mut p2, mut d2) = (q, f64::MAX, q, f64::MAX);
        for dy in -2..=2 {
            for dx in -2..=2 {
                let (x, y) = (cx + dx, cy + dy);
                let k = (y.rem_euclid(n as i64) as usize) * n + x.rem_euclid(n as i64) as usize;
                let p = Vector2::new(x as f64, y as f64) + points[k];
                let d = (p - q).norm_squared();
                if d < d1 {
                    (p2, d2, p1, d1) = (p1, d1, p, d);
                } else if d < d2 {
                    (p2, d2) = (p, d);
                }
            }
        }
        // Distance from q to the bisector of its two nearest points: the cell edge.
        let edge = (d2 - d1) / (2.0 * (p2 - p1).norm().max(1e-9));
        *texel = (edge * 2.0 * 255.0).round().clamp(0.0, 255.0) as u8;
    }
    out
}

/// Picks the adapter and opens its device: best ranked first, the next if one refuses.
fn open_device(
    backends: wgpu::Backends,
) -> Result<(wgpu::Adapter, wgpu::Device, wgpu::Queue), RenderError> {
    adapter::ensure_runtime_dir();
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    desc.backends = backends;
    let instance = wgpu::Instance::new(desc);
    let mut adapters = pollster::block_on(instance.enumerate_adapters(backends));
    if adapters.is_empty() {
        return Err(RenderError::NoAdapter {
            tried: format!("{backends:?}"),
        });
    }
    adapters.sort_by_key(|a| {
        let info = a.get_info();
        adapter::rank(info.device_type, info.backend)
    });
    let mut refusals = Vec::new();
    for a in adapters {
        let request = wgpu::DeviceDescriptor {
            label: Some("shoal camera"),
            required_limits: a.limits(),
            ..Default::default()
        };
        match pollster::block_on(a.request_device(&request)) {
            Ok((device, queue)) => return Ok((a, device, queue)),
            Err(e) => refusals.push(format!("{}: {e}", adapter::describe(&a.get_info()))),
        }
    }
    Err(RenderError::Device(refusals.join("; ")))
}

fn uniform_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn texture_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable: true },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    }
}

fn sampler_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
        count: None,
    }
}

/// Uploads a square texture with its mips (`(size, texels)` per level); returns its view.
fn upload_texture(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    label: &str,
    format: wgpu::TextureFormat,
    mips: &[(u32, Vec<u8>)],
) -> wgpu::TextureView {
    let bytes_per_texel = format.block_copy_size(None).unwrap_or(4);
    let tile_size = mips.first().map_or(1, |m| m.0);
    let tiles = device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width: tile_size,
            height: tile_size,
            depth_or_array_layers: 1,
        },
        mip_level_count: mips.len() as u32,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    for (level, (size, data)) in mips.iter().enumerate() {
        queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &tiles,
                mip_level: level as u32,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            data,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(bytes_per_texel * size),
                rows_per_image: Some(*size),
            },
            wgpu::Extent3d {
                width: *size,
                height: *size,
                depth_or_array_layers: 1,
            },
        );
    }
    tiles.create_view(&wgpu::TextureViewDescriptor::default())
}

impl Renderer {
    /// Starts the renderer for `config`: picks an adapter, builds the pipelines (with only the
    /// effects `config` turns on) and draws one warm-up frame (shaders compile on the first
    /// draw). `seed` drives every random effect (caustics, waves, noise, jitter).
    pub fn new(config: &CameraConfig, seed: u64) -> Result<Self, RenderError> {
        check_config(config)?;
        let (adapter, device, queue) = open_device(adapter::backends_from_env()?)?;
        let errors = Arc::new(Mutex::new(None::<String>));
        let sink = errors.clone();
        // wgpu's default handler panics; keep the first error and report it as a RenderError.
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut slot) = sink.lock() {
                slot.get_or_insert_with(|| e.to_string());
            }
        }));
        let info = adapter.get_info();
        let linear_format = {
            let f = adapter.get_texture_format_features(wgpu::TextureFormat::Rgba16Float);
            let usage =
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING;
            if f.allowed_usages.contains(usage)
                && f.flags
                    .contains(wgpu::TextureFormatFeatureFlags::FILTERABLE)
            {
                wgpu::TextureFormat::Rgba16Float
            } else {
                wgpu::TextureFormat::Rgba8Unorm
            }
        };

        let tiles_view = upload_texture(
            &device,
            &queue,
            "floor tiles",
            wgpu::TextureFormat::Rgba8Unorm,
            &tile_mips()?,
        );
        let mut water_rng = ChaCha8Rng::seed_from_u64(seed ^ WATER_STREAM);
        let caustic_view = upload_texture(
            &device,
            &queue,
            "caustic cells",
            wgpu::TextureFormat::R8Unorm,
            &[(CAUSTIC_TEXELS as u32, caustic_cells(&mut water_rng))],
        );
        let tiles_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("tiles"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            address_mode_w: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let post_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("linear scene"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let frame_uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("frame"),
            size: std::mem::size_of::<FrameUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let frame_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("frame"),
            entries: &[
                uniform_entry(0),
                texture_entry(1),
                sampler_entry(2),
                texture_entry(3),
            ],
        });
        let post_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("linear scene"),
            entries: &[texture_entry(0), sampler_entry(1)],
        });
        let frame_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("frame"),
            layout: &frame_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: frame_uniform.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&tiles_view),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(&tiles_sampler),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: wgpu::BindingResource::TextureView(&caustic_view),
                },
            ],
        });

        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("camera.wgsl"),
            source: wgpu::ShaderSource::Wgsl(CAMERA_WGSL.into()),
        });
        let flag = |on: bool| if on { 1.0 } else { 0.0 };
        let distorts = config.lens_k1 != 0.0 || config.lens_k2 != 0.0;
        let constants = |part: usize| {
            [
                ("PART", part as f64),
                ("CAUSTICS", flag(config.caustics_strength > 0.0)),
                (
                    "WATER",
                    flag(config.attenuation_per_m.iter().any(|&c| c > 0.0)),
                ),
                ("GLARE", flag(config.glare_strength > 0.0)),
                ("NOISE", flag(config.noise_std > 0.0)),
                ("DIRECT", flag(!distorts)),
            ]
        };
        let vertex_attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
        let instance_attributes = wgpu::vertex_attr_array![
            2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Float32x4,
            6 => Float32x4, 7 => Float32x4, 8 => Float32x4, 9 => Float32x4, 10 => Float32x4
        ];
        let scene_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene"),
            bind_group_layouts: &[Some(&frame_layout)],
            immediate_size: 0,
        });
        let scene_pipeline = |part: usize| {
            let constants = constants(part);
            let options = wgpu::PipelineCompilationOptions {
                constants: &constants,
                ..Default::default()
            };
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("scene"),
                layout: Some(&scene_layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs_scene"),
                    compilation_options: options.clone(),
                    buffers: &[
                        Some(wgpu::VertexBufferLayout {
                            array_stride: std::mem::size_of::<Vertex>() as u64,
                            step_mode: wgpu::VertexStepMode::Vertex,
                            attributes: &vertex_attributes,
                        }),
                        Some(wgpu::VertexBufferLayout {
                            array_stride: std::mem::size_of::<Instance>() as u64,
                            step_mode: wgpu::VertexStepMode::Instance,
                            attributes: &instance_attributes,
                        }),
                    ],
                },
                primitive: wgpu::PrimitiveState {
                    topology: wgpu::PrimitiveTopology::TriangleList,
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::Less),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some("fs_scene"),
                    compilation_options: options.clone(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: if distorts {
                            linear_format
                        } else {
                            OUTPUT_FORMAT
                        },
                        blend: None,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        // One pipeline per part of the scene: pool, deck, bodies.
        let scene_pipelines = [scene_pipeline(0), scene_pipeline(1), scene_pipeline(2)];
        let post_pipeline = distorts.then(|| {
            let constants = constants(0);
            let options = wgpu::PipelineCompilationOptions {
                constants: &constants,
                ..Default::default()
            };
            let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("post"),
                bind_group_layouts: &[Some(&frame_layout), Some(&post_layout)],
                immediate_size: 0,
            });
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("post"),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs_post"),
                    compilation_options: options.clone(),
                    buffers: &[],
                },
                primitive: Default::default(),
                depth_stencil: None,
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some("fs_post"),
                    compilation_options: options.clone(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: OUTPUT_FORMAT,
                        blend: None,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        });

        let meshes = MeshSet::build();
        let buffer_with = |label, bytes: &[u8], usage| {
            let b = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: (bytes.len() as u64).next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT),
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            queue.write_buffer(&b, 0, bytes);
            b
        };
        let vertices = buffer_with(
            "mesh vertices",
            bytemuck::cast_slice(&meshes.vertices),
            wgpu::BufferUsages::VERTEX,
        );
        let indices = buffer_with(
            "mesh indices",
            bytemuck::cast_slice(&meshes.indices),
            wgpu::BufferUsages::INDEX,
        );
        let instance_capacity = 64;
        let instance_buffer = Self::instance_buffer(&device, instance_capacity);

        // Seeded effects: surface waves, caustic pattern, hover drift.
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
        let mut jitter_rng = ChaCha8Rng::seed_from_u64(seed ^ JITTER_STREAM);
        let drift = std::array::from_fn(|_| {
            std::array::from_fn(|_| Drift {
                // Three sinusoids of amplitude √(2/3): their sum has unit standard deviation.
                amplitude: (2.0f64 / 3.0).sqrt(),
                omega: std::f64::consts::TAU * jitter_rng.random_range(0.05..0.6),
                phase: jitter_rng.random_range(0.0..std::f64::consts::TAU),
            })
        });

        let mut renderer = Self {
            config: config.clone(),
            info,
            device,
            queue,
            scene_pipelines,
            post_pipeline,
            frame_bind_group,
            post_layout,
            post_sampler,
            frame_uniform,
            vertices,
            indices,
            ranges: meshes.ranges,
            instance_buffer,
            instance_capacity,
            linear_format,
            targets: None,
            errors,
            batches: Default::default(),
            seed,
            drift,
            waves,
            caustic_salt,
            caustic_offset_m,
        };
        renderer.warm_up()?;
        Ok(renderer)
    }

    /// The adapter in use: name, backend, device type (and driver).
    pub fn adapter_info(&self) -> String {
        adapter::describe(&self.info)
    }

    /// The camera configuration this renderer draws with.
    pub fn config(&self) -> &CameraConfig {
        &self.config
    }

    /// The camera of frame `frame_index`: `nominal` moved by the UAV's seeded hover drift
    /// (smooth sums of sinusoids of 0.05…0.6 Hz; standard deviations `jitter_position_m` per
    /// axis and `jitter_angle_deg` per angle). Without jitter it is `nominal` itself.
    pub fn camera_for_frame(&self, nominal: &CameraModel, frame_index: u64) -> CameraModel {
        let (sigma_p, sigma_a) = (
            self.config.jitter_position_m,
            self.config.jitter_angle_deg.to_radians(),
        );
        if sigma_p == 0.0 && sigma_a == 0.0 {
            return *nominal;
        }
        let t_s = frame_index as f64 / self.config.rate_hz;
        let value = |axis: usize| -> f64 {
            self.drift[axis]
                .iter()
                .map(|d| d.amplitude * (d.omega * t_s + d.phase).sin())
                .sum()
        };
        nominal.perturbed(
            Vector3::new(value(0), value(1), value(2)) * sigma_p,
            Vector3::new(value(3), value(4), value(5)) * sigma_a,
        )
    }

    /// Draws `scene` through `camera` and reads the image back (`camera.width_px` ×
    /// `camera.height_px`, which may differ from the configured size).
    pub fn render(
        &mut self,
        scene: &Scene<'_>,
        camera: &CameraModel,
    ) -> Result<image::RgbImage, RenderError> {
        let (width, height) = (camera.width_px, camera.height_px);
        let max = self.device.limits().max_texture_dimension_2d;
        if width == 0 || height == 0 || width > max || height > max {
            return Err(RenderError::Config(format!(
                "image {width}×{height} px is outside 1…{max} px on this adapter"
            )));
        }
        if !(camera.focal_px.is_finite() && camera.focal_px > 0.0) {
            return Err(RenderError::Config("focal length must be > 0".into()));
        }
        self.ensure_targets(width, height);
        let instance_count = self.upload_scene(scene, camera);
        let Some(t) = self.targets.as_ref() else {
            return Err(RenderError::Gpu("render targets missing".into()));
        };

        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("camera frame"),
            });
        let colour_attachment = |view| {
            Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                    store: wgpu::StoreOp::Store,
                },
            })
        };
        {
            let target = t.linear.as_ref().map_or(&t.output_view, |(view, _)| view);
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("scene"),
                color_attachments: &[colour_attachment(target)],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &t.depth_view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.frame_bind_group, &[]);
            pass.set_vertex_buffer(0, self.vertices.slice(..));
            if instance_count > 0 {
                pass.set_vertex_buffer(1, self.instance_buffer.slice(..));
            }
            pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
            let mut first_instance = 0u32;
            for (pipeline, meshes) in self.scene_pipelines.iter().zip(&self.batches.0) {
                pass.set_pipeline(pipeline);
                for (kind, batch) in meshes.iter().enumerate() {
                    let n = batch.len() as u32;
                    if n > 0 {
                        let (first, count, base) = self.ranges[kind];
                        pass.draw_indexed(
                            first..first + count,
                            base,
                            first_instance..first_instance + n,
                        );
                    }
                    first_instance += n;
                }
            }
        }
        if let (Some(pipeline), Some((_, bind_group))) = (&self.post_pipeline, &t.linear) {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("lens"),
                color_attachments: &[colour_attachment(&t.output_view)],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &self.frame_bind_group, &[]);
            pass.set_bind_group(1, bind_group, &[]);
            pass.draw(0..3, 0..1);
        }
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &t.output,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &t.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(t.padded_row_bytes),
                    rows_per_image: Some(height),
                },
            },
            wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
        );
        self.queue.submit([encoder.finish()]);

        let (sender, receiver) = std::sync::mpsc::channel();
        t.readback.map_async(wgpu::MapMode::Read, .., move |r| {
            let _ = sender.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Gpu(format!("waiting for the frame: {e}")))?;
        self.take_error()?;
        receiver
            .recv()
            .map_err(|_| RenderError::Gpu("readback never completed".into()))?
            .map_err(|e| RenderError::Gpu(format!("mapping the readback buffer: {e}")))?;
        let image = {
            let view = t
                .readback
                .get_mapped_range(..)
                .map_err(|e| RenderError::Gpu(format!("reading the readback buffer: {e}")))?;
            let row = t.padded_row_bytes as usize;
            let mut rgb = vec![0u8; width as usize * height as usize * 3];
            for (dst, src) in rgb
                .chunks_exact_mut(width as usize * 3)
                .zip(view.chunks_exact(row))
            {
                for (d, s) in dst.chunks_exact_mut(3).zip(src.chunks_exact(4)) {
                    d.copy_from_slice(&s[..3]);
                }
            }
            image::RgbImage::from_raw(width, height, rgb)
        };
        t.readback.unmap();
        image.ok_or_else(|| RenderError::Gpu("readback has the wrong size".into()))
    }

    fn take_error(&self) -> Result<(), RenderError> {
        match self.errors.lock().ok().and_then(|mut e| e.take()) {
            Some(e) => Err(RenderError::Gpu(e)),
            None => Ok(()),
        }
    }

    fn instance_buffer(device: &wgpu::Device, capacity: usize) -> wgpu::Buffer {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("instances"),
            size: (capacity * std::mem::size_of::<Instance>()) as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// One frame of a pool with a robot and an obstacle: compiles the shaders now, not in the
    /// middle of a run.
    fn warm_up(&mut self) -> Result<(), RenderError> {
        let pool = PoolBounds {
            length_m: 3.3,
            width_m: 2.2,
            depth_m: 1.0,
        };
        let bodies = [
            SceneBody {
                kind: BodyKind::Robot,
                position_m: Vector3::new(1.2, 1.1, -0.4),
                yaw_rad: 0.0,
                radius_m: 0.15,
                height_m: None,
                marker_rgb: marker_rgb(0),
                marker_radius_m: 0.086,
            },
            SceneBody {
                kind: BodyKind::Obstacle,
                position_m: Vector3::new(2.2, 1.1, -0.4),
                yaw_rad: 0.0,
                radius_m: 0.15,
                height_m: None,
                marker_rgb: OBSTACLE_RGB,
                marker_radius_m: 0.0,
            },
        ];
        let scene = Scene {
            pool: Some(pool),
            bodies: &bodies,
            t_s: 0.0,
            frame_index: 0,
        };
        let camera = CameraModel::nominal(&self.config, Some(&pool));
        self.render(&scene, &camera).map(|_| ())
    }

    fn ensure_targets(&mut self, width: u32, height: u32) {
        if self
            .targets
            .as_ref()
            .is_some_and(|t| t.width == width && t.height == height)
        {
            return;
        }
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let texture = |label, format, usage| {
            self.device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let depth = texture(
            "scene depth",
            DEPTH_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let output = texture(
            "camera image",
            OUTPUT_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        );
        let linear = self.post_pipeline.as_ref().map(|_| {
            let view = texture(
                "linear scene",
                self.linear_format,
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            )
            .create_view(&Default::default());
            let bind_group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("linear scene"),
                layout: &self.post_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::TextureView(&view),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::Sampler(&self.post_sampler),
                    },
                ],
            });
            (view, bind_group)
        });
        // Texture → buffer copies need rows padded to 256 bytes.
        let padded_row_bytes = (4 * width).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let readback = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: u64::from(padded_row_bytes) * u64::from(height),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.targets = Some(Targets {
            width,
            height,
            depth_view: depth.create_view(&Default::default()),
            output_view: output.create_view(&Default::default()),
            output,
            linear,
            readback,
            padded_row_bytes,
        });
    }

    /// Instances and uniforms for one frame; returns the number of instances.
    fn upload_scene(&mut self, scene: &Scene<'_>, camera: &CameraModel) -> usize {
        self.batches.clear();
        let cam = camera.world_from_camera.translation.vector;
        match &scene.pool {
            Some(pool) => scene::push_pool(&mut self.batches, pool),
            None => scene::push_abyss(&mut self.batches, [cam.x, cam.y]),
        }
        for body in scene.bodies {
            scene::push_body(&mut self.batches, body);
        }
        let all: Vec<Instance> = self.batches.0.iter().flatten().flatten().copied().collect();
        if all.len() > self.instance_capacity {
            self.instance_capacity = all.len().next_power_of_two();
            self.instance_buffer = Self::instance_buffer(&self.device, self.instance_capacity);
        }
        if !all.is_empty() {
            self.queue
                .write_buffer(&self.instance_buffer, 0, bytemuck::cast_slice(&all));
        }

        let cfg = &self.config;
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
        let noise_seed = splitmix64(
            splitmix64(self.seed ^ NOISE_STREAM) ^ scene.frame_index.wrapping_mul(GOLDEN_GAMMA),
        );
        let waves = self.waves.map(|wv| {
            let phase = (wv.phase0 + wv.omega * scene.t_s).rem_euclid(std::f64::consts::TAU);
            [wv.k.x as f32, wv.k.y as f32, wv.slope as f32, phase as f32]
        });
        let frame = FrameUniform {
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
                (scene.t_s * cfg.caustics_speed_radps).rem_euclid(2.0e3 * std::f64::consts::TAU)
                    as f32,
                self.caustic_salt as f32,
            ],
            pool,
            misc: [
                camera.refractive_index as f32,
                TILE_PERIOD_M as f32,
                self.caustic_offset_m[0] as f32,
                self.caustic_offset_m[1] as f32,
            ],
            waves,
            noise: [cfg.noise_std as f32, 0.0, 0.0, 0.0],
            seed: [noise_seed as u32, (noise_seed >> 32) as u32, 0, 0],
        };
        self.queue
            .write_buffer(&self.frame_uniform, 0, bytemuck::bytes_of(&frame));
        all.len()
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
        let back = undistort_pixel(&cam, -0.12, 0.02, &d);
        assert!((back - px).norm() < 1e-6, "{back}");
    }

    #[test]
    fn markers_start_yellow_then_red_and_stay_distinct() {
        assert_eq!(marker_rgb(0), [255, 214, 0]);
        assert_eq!(marker_rgb(1), [226, 28, 36]);
        for i in 0..MARKER_PALETTE_RGB.len() {
            for j in 0..i {
                let (a, b) = (marker_rgb(i), marker_rgb(j));
                let d: i32 = (0..3)
                    .map(|c| (i32::from(a[c]) - i32::from(b[c])).abs())
                    .sum();
                assert!(d > 80, "markers {i} and {j} too alike");
            }
        }
    }

    #[test]
    fn bad_configs_are_errors_not_panics() {
        let narrow = CameraConfig {
            width_px: 0,
            ..CameraConfig::default()
        };
        assert!(matches!(check_config(&narrow), Err(RenderError::Config(_))));
        let murky = CameraConfig {
            attenuation_per_m: [0.3, f64::NAN, 0.1],
            ..CameraConfig::default()
        };
        assert!(matches!(check_config(&murky), Err(RenderError::Config(_))));
        assert!(matches!(
            Renderer::new(&narrow, 0),
            Err(RenderError::Config(_))
        ));
        assert!(check_config(&CameraConfig::default()).is_ok());
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn no_adapter_is_an_error_that_says_how_to_fix_it() {
        // Linux has no Metal adapter: the same path as a machine without any driver.
        let e = open_device(wgpu::Backends::METAL).map(|_| ()).unwrap_err();
        assert!(matches!(e, RenderError::NoAdapter { .. }), "{e}");
        assert!(e.to_string().contains("mesa-vulkan-drivers"), "{e}");
    }

    #[test]
    fn tile_mips_reach_one_texel() {
        let mips = tile_mips().unwrap();
        assert_eq!(mips.last().unwrap().0, 1);
        for (s, data) in &mips {
            assert_eq!(data.len(), (*s * *s * 4) as usize);
        }
    }
}
