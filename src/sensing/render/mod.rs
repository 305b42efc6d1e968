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

mod device;
mod mesh;
mod noise;
mod pipeline;
mod projection;
mod scene;
mod textures;
mod uniforms;

pub use device::BACKEND_ENV;
pub use projection::{clip_from_world, distort_pixel};
pub use scene::{
    marker_rgb, robot_outline_points, BodyKind, Scene, SceneBody, DECK_HEIGHT_M, OBSTACLE_RGB,
    SHELL_RGB,
};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::scenario::{CameraConfig, PoolBounds};
use crate::sensing::CameraModel;
use device::{ErrorSink, Gpu};
use mesh::{Instance, MeshBuffers};
use noise::SensorNoise;
use pipeline::Pipelines;
use projection::HoverDrift;
use textures::{LensInput, Targets};
use uniforms::Water;

/// Stream constant mixed into the seed of the water (caustic cells, waves).
const WATER_STREAM: u64 = 0x5741_5445_5253_5246; // "WATERSRF"

/// Why the renderer could not start or draw.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No adapter on any backend tried.
    #[error("no GPU adapter found (backends tried: {tried}); {hint}", hint = device::INSTALL_HINT)]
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

/// The off-screen UAV camera: one wgpu device, its pipelines and buffers, reused every frame.
pub struct Renderer {
    config: CameraConfig,
    info: wgpu::AdapterInfo,
    device: wgpu::Device,
    queue: wgpu::Queue,
    errors: ErrorSink,
    linear_format: wgpu::TextureFormat,
    pipelines: Pipelines,
    meshes: MeshBuffers,
    /// For the current image size.
    targets: Option<Targets>,
    /// What the static layer in `targets` shows: the camera and pool it was drawn for.
    baked: Option<(CameraModel, Option<PoolBounds>)>,
    /// On an adapter that cannot draw the lens map: the focal length and principal point, px,
    /// the CPU's map in `targets` was computed for (it does not depend on the pose).
    lens_map_for: Option<(f64, [f64; 2])>,
    batches: scene::Batches,
    seed: u64,
    drift: HoverDrift,
    water: Water,
    /// The sensor noise, when the camera has any.
    noise: Option<SensorNoise>,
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

/// `config`'s first invalid field as an error. The checks are the scenario's own
/// ([`CameraConfig::validate`], located messages); they run here too so that a config built in
/// code fails the same way instead of reaching the GPU.
fn validated(config: &CameraConfig) -> Result<(), RenderError> {
    let mut issues = Vec::new();
    config.validate(&mut issues);
    match issues.first() {
        Some(issue) => Err(RenderError::Config(format!(
            "{}: {}",
            issue.path, issue.message
        ))),
        None => Ok(()),
    }
}

impl Renderer {
    /// Starts the renderer for `config`: picks an adapter, builds the pipelines (with only the
    /// effects `config` turns on) and draws one warm-up frame (shaders compile on the first
    /// draw). `seed` drives every random effect (caustics, waves, noise, jitter).
    pub fn new(config: &CameraConfig, seed: u64) -> Result<Self, RenderError> {
        validated(config)?;
        let gpu = Gpu::open(device::backends_from_env()?)?;
        // The water stream draws the caustic cells first, then the waves.
        let mut water_rng = ChaCha8Rng::seed_from_u64(seed ^ WATER_STREAM);
        let tiles = textures::floor_tiles(&gpu.device, &gpu.queue)?;
        let caustics = textures::caustic_texture(&gpu.device, &gpu.queue, &mut water_rng);
        let pipelines = Pipelines::new(
            &gpu.device,
            config,
            gpu.linear_format,
            gpu.lens_map_drawn,
            &tiles,
            &caustics,
        );
        let meshes = MeshBuffers::upload(&gpu.device, &gpu.queue);
        let mut renderer = Self {
            config: config.clone(),
            info: gpu.info,
            device: gpu.device,
            queue: gpu.queue,
            errors: gpu.errors,
            linear_format: gpu.linear_format,
            pipelines,
            meshes,
            targets: None,
            baked: None,
            lens_map_for: None,
            batches: Default::default(),
            seed,
            drift: HoverDrift::seeded(seed),
            water: Water::seeded(&mut water_rng),
            noise: SensorNoise::seeded(seed, config.noise_std),
        };
        renderer.warm_up()?;
        Ok(renderer)
    }

    /// The adapter in use: name, backend, device type (and driver).
    pub fn adapter_info(&self) -> String {
        device::describe(&self.info)
    }

    /// The camera of frame `frame_index`: `nominal` moved by the UAV's seeded hover drift
    /// (smooth sums of sinusoids of 0.05…0.6 Hz; standard deviations `jitter_position_m` per
    /// axis and `jitter_angle_deg` per angle). Without jitter it is `nominal` itself.
    pub fn camera_for_frame(&self, nominal: &CameraModel, frame_index: u64) -> CameraModel {
        self.drift.camera(&self.config, nominal, frame_index)
    }

    /// Draws `scene` through `camera` and reads the image back (`camera.width_px` ×
    /// `camera.height_px`, which may differ from the configured size).
    pub fn render(
        &mut self,
        scene: &Scene<'_>,
        camera: &CameraModel,
    ) -> Result<image::RgbImage, RenderError> {
        let (width, height) = (camera.width_px, camera.height_px);
        // The configured size was validated; a camera of another size must fit the adapter.
        let max = self.device.limits().max_texture_dimension_2d;
        if width > max || height > max {
            return Err(RenderError::Config(format!(
                "image {width}×{height} px is larger than this adapter's {max} px"
            )));
        }
        if !(camera.focal_px.is_finite() && camera.focal_px > 0.0) {
            return Err(RenderError::Config("focal length must be > 0".into()));
        }
        self.ensure_targets(width, height);
        self.upload_instances(scene, camera);
        let frame = uniforms::frame_uniform(&self.config, camera, scene, &self.water);
        self.queue
            .write_buffer(&self.pipelines.frame_uniform, 0, bytemuck::bytes_of(&frame));
        let Some(t) = self.targets.as_ref() else {
            return Err(RenderError::Gpu("render targets missing".into()));
        };
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("camera frame"),
            });
        // The static layer is drawn again only when the camera or the pool changed (a UAV's
        // hover drift moves the camera every frame).
        let key = (*camera, scene.pool);
        let rebake = self.baked != Some(key);
        if rebake {
            self.pipelines
                .encode_bake(&mut encoder, t, &self.meshes, &self.batches);
            let intrinsics = (
                camera.focal_px,
                [camera.principal_px.x, camera.principal_px.y],
            );
            if let (None, Some(lens), false) = (
                &self.pipelines.lens_map,
                &t.linear,
                self.lens_map_for == Some(intrinsics),
            ) {
                // No pipeline draws the lens map on this adapter: upload the CPU's, once for
                // these targets and intrinsics.
                self.lens_map_for = Some(intrinsics);
                let texels = textures::lens_map_texels(
                    width,
                    height,
                    camera.focal_px as f32,
                    [camera.principal_px.x as f32, camera.principal_px.y as f32],
                    self.config.lens_k1 as f32,
                    self.config.lens_k2 as f32,
                );
                self.queue.write_texture(
                    lens.map.as_image_copy(),
                    bytemuck::cast_slice(&texels),
                    wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(8 * width),
                        rows_per_image: Some(height),
                    },
                    lens.map.size(),
                );
            }
        }
        self.pipelines
            .encode_frame(&mut encoder, t, &self.meshes, &self.batches);
        t.encode_readback(&mut encoder);
        self.queue.submit([encoder.finish()]);
        // Until this frame is read, the layer is not known to hold anything.
        self.baked = None;
        let noise = self.noise.as_ref().map(|n| n.frame(scene.frame_index));
        let image = t.read_image(&self.device, &self.errors, noise)?;
        self.baked = Some(key);
        Ok(image)
    }

    /// One frame of a pool with a robot and an obstacle: compiles the shaders now, not in the
    /// middle of a run.
    fn warm_up(&mut self) -> Result<(), RenderError> {
        let pool = scene::WARM_UP_POOL;
        let bodies = scene::warm_up_bodies();
        let scene = Scene {
            pool: Some(pool),
            bodies: &bodies,
            t_s: 0.0,
            frame_index: 0,
        };
        let camera = CameraModel::nominal(&self.config, Some(&pool));
        self.render(&scene, &camera).map(|_| ())
    }

    /// Makes the render targets fit a `width × height` image.
    fn ensure_targets(&mut self, width: u32, height: u32) {
        if self.targets.as_ref().is_some_and(|t| t.fit(width, height)) {
            return;
        }
        let lens = self.pipelines.post.as_ref().map(|_| LensInput {
            format: self.linear_format,
            map_drawn: self.pipelines.lens_map.is_some(),
            layout: &self.pipelines.post_layout,
            sampler: &self.pipelines.post_sampler,
        });
        self.targets = Some(Targets::new(
            &self.device,
            width,
            height,
            &self.pipelines.layer_layout,
            lens,
        ));
        self.baked = None;
        self.lens_map_for = None;
    }

    /// Writes the instances of `scene` (the pool, or the open-water backdrop under `camera`,
    /// then the bodies).
    fn upload_instances(&mut self, scene: &Scene<'_>, camera: &CameraModel) {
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
        self.meshes.write_instances(&self.device, &self.queue, &all);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_configs_are_errors_not_panics() {
        let narrow = CameraConfig {
            width_px: 0,
            ..CameraConfig::default()
        };
        let murky = CameraConfig {
            attenuation_per_m: [0.3, f64::NAN, 0.1],
            ..CameraConfig::default()
        };
        for (config, field) in [
            (narrow, "sensing.camera.width_px"),
            (murky, "sensing.camera.attenuation_per_m[1]"),
        ] {
            match Renderer::new(&config, 0) {
                Err(RenderError::Config(e)) => assert!(e.contains(field), "{e}"),
                other => panic!("{field}: {other:?}"),
            }
        }
        assert!(validated(&CameraConfig::default()).is_ok());
    }
}
