//! Where the camera's frames come from: the wgpu renderer ([`Renderer`]) or the CPU ray caster
//! ([`synthetic`](super::synthetic)), behind one call, chosen by `sensing.camera.renderer`.
//!
//! Both draw the same bodies from the same description ([`scene_bodies`]): the marker colours
//! and size come from the tracker's configuration, so what is painted is what is looked for.

use image::RgbImage;

use super::render::{BodyKind, RenderError, Renderer, Scene, SceneBody, OBSTACLE_RGB};
use super::synthetic::{self, SceneBodyKind, SceneStyle};
use crate::model::{CameraModel, Model};
use crate::scenario::{FrameRenderer, PoolBounds};
use crate::world::BodyState;

/// Random stream of the camera frames (sensor noise, caustics, waves, UAV drift).
const CAMERA_SEED_STREAM: u64 = 0x4341_4d45;

/// What draws the camera's frames for a run; one per run (the GPU device is reused).
pub enum FrameSource {
    /// The wgpu off-screen renderer.
    Wgpu(Box<Renderer>),
    /// The CPU ray caster, and the marker height it paints the flat marker discs at.
    Raycast {
        /// The scene's looks.
        style: SceneStyle,
        /// Height of a robot's marker disc above its centre, m.
        marker_height_m: f64,
    },
}

impl FrameSource {
    /// The frame source `model` asks for (`sensing.camera.renderer`). With `auto`, no
    /// adapter falls back to the ray caster with a warning; with `wgpu` it is an error.
    pub fn for_model(model: &Model) -> Result<Self, RenderError> {
        let camera = &model.sensing().camera;
        let seed = model.derived_seed(CAMERA_SEED_STREAM, 0);
        let raycast = || Self::Raycast {
            style: SceneStyle {
                floor_z_m: model.pool().map_or(-3.0, |p| -p.depth_m),
                seed,
                ..SceneStyle::default()
            },
            marker_height_m: model.sensing().tracker.marker_height_m,
        };
        match camera.renderer {
            FrameRenderer::Raycast => Ok(raycast()),
            FrameRenderer::Wgpu => Ok(Self::Wgpu(Box::new(Renderer::new(camera, seed)?))),
            FrameRenderer::Auto => match Renderer::new(camera, seed) {
                Ok(r) => Ok(Self::Wgpu(Box::new(r))),
                Err(e @ (RenderError::NoAdapter { .. } | RenderError::Device(_))) => {
                    tracing::warn!(
                        error = %e,
                        "no wgpu adapter: drawing the camera frames with the CPU ray caster \
                         (set sensing.camera.renderer = \"raycast\" to silence this)"
                    );
                    Ok(raycast())
                }
                Err(e) => Err(e),
            },
        }
    }

    /// One line naming what draws: `wgpu: <adapter>` or `raycast (CPU)`.
    pub fn describe(&self) -> String {
        match self {
            Self::Wgpu(r) => format!("wgpu: {}", r.adapter_info()),
            Self::Raycast { .. } => "raycast (CPU)".to_string(),
        }
    }

    /// The camera that takes frame `frame_index`: the nominal one moved by the UAV's seeded
    /// hover drift (wgpu; the ray caster has no drift).
    pub fn camera_for_frame(&self, nominal: &CameraModel, frame_index: u64) -> CameraModel {
        match self {
            Self::Wgpu(r) => r.camera_for_frame(nominal, frame_index),
            Self::Raycast { .. } => *nominal,
        }
    }

    /// Draws frame `frame_index` at `t_s` of `bodies` in `pool` through `camera`.
    pub fn draw(
        &mut self,
        pool: Option<PoolBounds>,
        bodies: &[SceneBody],
        t_s: f64,
        frame_index: u64,
        camera: &CameraModel,
    ) -> Result<RgbImage, RenderError> {
        match self {
            Self::Wgpu(r) => r.render(
                &Scene {
                    pool,
                    bodies,
                    t_s,
                    frame_index,
                },
                camera,
            ),
            Self::Raycast {
                style,
                marker_height_m,
            } => {
                let cast: Vec<synthetic::SceneBody> = bodies
                    .iter()
                    .map(|b| synthetic::SceneBody {
                        position_m: b.position_m,
                        kind: match b.kind {
                            BodyKind::Robot => SceneBodyKind::Robot {
                                marker_rgb: b.marker_rgb,
                                shell_radius_m: b.radius_m,
                                marker_radius_m: b.marker_radius_m,
                                marker_height_m: *marker_height_m,
                                yaw_rad: b.yaw_rad,
                            },
                            BodyKind::Obstacle => SceneBodyKind::Ball {
                                radius_m: b.radius_m,
                                rgb: b.marker_rgb,
                            },
                        },
                    })
                    .collect();
                Ok(synthetic::draw_frame(camera, &cast, style, frame_index))
            }
        }
    }
}

/// The bodies of `model` in their states `robots` and `obstacles`, as the camera draws them:
/// robot i wears its marker colour at the tracker's marker size; obstacles are dark balls or
/// posts.
pub fn scene_bodies(
    model: &Model,
    robots: &[BodyState],
    obstacles: &[BodyState],
) -> Vec<SceneBody> {
    let marker_radius_m = model.sensing().tracker.marker_radius_m;
    let robot_bodies = robots.iter().zip(model.robots()).map(|(s, r)| SceneBody {
        kind: BodyKind::Robot,
        position_m: s.position_m,
        yaw_rad: s.yaw_rad,
        radius_m: r.plant.collision_radius_m,
        height_m: None,
        marker_rgb: r.marker_rgb,
        marker_radius_m,
    });
    let obstacle_bodies = obstacles
        .iter()
        .zip(model.obstacles())
        .map(|(s, o)| SceneBody {
            kind: BodyKind::Obstacle,
            position_m: s.position_m,
            yaw_rad: s.yaw_rad,
            radius_m: o.geometry.radius_m(),
            height_m: o.geometry.height_m(),
            marker_rgb: OBSTACLE_RGB,
            marker_radius_m: 0.0,
        });
    robot_bodies.chain(obstacle_bodies).collect()
}
