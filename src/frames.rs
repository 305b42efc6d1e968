//! Synthetic camera frames with ground-truth labels: PNG images plus COCO JSON, YOLO txt and a
//! per-frame ground-truth JSON (camera intrinsics and extrinsics, every body's pose).
//!
//! Labels come from the camera model, not from the image: a body's box is the tight box of its
//! projected silhouette (sampled on its collision shape), clipped to the image.

use std::path::{Path, PathBuf};

use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::model::{CameraModel, Model, ObstacleGeometry};
use crate::output::{self, OutputError};
use crate::world::BodyState;

/// COCO category of robots.
pub const CATEGORY_ROBOT: u32 = 1;
/// COCO category of obstacles.
pub const CATEGORY_OBSTACLE: u32 = 2;

/// Shape of a labelled body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LabelShape {
    /// A ball of this radius, m.
    Ball(f64),
    /// A vertical cylinder (radius, height), m, centred on the position.
    Cylinder(f64, f64),
    /// A robot as the renderer draws it: dome of this shell radius, m, and four water-jet pods
    /// that reach beyond it (turned by the body's yaw).
    Robot(f64),
}

/// A body to label.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelBody {
    /// Body id (`robot-1`, …).
    pub id: String,
    /// Stable track id across frames (0-based: robots first, then obstacles).
    pub track_id: u32,
    /// [`CATEGORY_ROBOT`] or [`CATEGORY_OBSTACLE`].
    pub category_id: u32,
    /// Position, m.
    pub position_m: Vector3<f64>,
    /// Velocity, m/s.
    pub velocity_mps: Vector3<f64>,
    /// Yaw, rad.
    pub yaw_rad: f64,
    /// Shape whose silhouette is boxed.
    pub shape: LabelShape,
}

/// The bodies of `model` at their true states, shaped for the labels (track ids: robots first).
pub fn label_bodies(
    model: &Model,
    robots: &[BodyState],
    obstacles: &[BodyState],
) -> Vec<LabelBody> {
    let robot_labels = robots
        .iter()
        .zip(model.robots())
        .enumerate()
        .map(|(i, (s, r))| LabelBody {
            id: r.id.clone(),
            track_id: i as u32,
            category_id: CATEGORY_ROBOT,
            position_m: s.position_m,
            velocity_mps: s.velocity_mps,
            yaw_rad: s.yaw_rad,
            shape: LabelShape::Robot(r.plant.collision_radius_m),
        });
    let obstacle_labels = obstacles
        .iter()
        .zip(model.obstacles())
        .enumerate()
        .map(|(j, (s, o))| LabelBody {
            id: o.id.clone(),
            track_id: (robots.len() + j) as u32,
            category_id: CATEGORY_OBSTACLE,
            position_m: s.position_m,
            velocity_mps: s.velocity_mps,
            yaw_rad: s.yaw_rad,
            shape: match o.geometry {
                ObstacleGeometry::Ball { radius_m } => LabelShape::Ball(radius_m),
                ObstacleGeometry::Cylinder { radius_m, height_m } => {
                    LabelShape::Cylinder(radius_m, height_m)
                }
            },
        });
    robot_labels.chain(obstacle_labels).collect()
}

/// One body's label in one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameLabel {
    /// Body id.
    pub id: String,
    /// Track id.
    pub track_id: u32,
    /// Category.
    pub category_id: u32,
    /// `[x, y, width, height]` of the clipped box, px (COCO convention).
    pub bbox_px: [f64; 4],
    /// Where the body's centre projects, px.
    pub centre_px: [f64; 2],
    /// Depth of the body's centre below the water surface, m.
    pub depth_m: f64,
    /// Distance from the camera along its optical axis, m.
    pub range_m: f64,
}

/// Points on the surface of `shape` about `c` (enough for a tight silhouette box).
fn silhouette_points(c: &Vector3<f64>, yaw_rad: f64, shape: LabelShape) -> Vec<Vector3<f64>> {
    let mut pts = Vec::new();
    match shape {
        LabelShape::Robot(r) => pts = crate::sensing::render::robot_outline_points(c, yaw_rad, r),
        LabelShape::Ball(r) => {
            for i in 0..12 {
                let lat =
                    std::f64::consts::PI * (i as f64 + 0.5) / 12.0 - std::f64::consts::FRAC_PI_2;
                for j in 0..24 {
                    let lon = std::f64::consts::TAU * j as f64 / 24.0;
                    pts.push(
                        c + r * Vector3::new(
                            lat.cos() * lon.cos(),
                            lat.cos() * lon.sin(),
                            lat.sin(),
                        ),
                    );
                }
            }
            for k in 0..72 {
                let a = std::f64::consts::TAU * k as f64 / 72.0;
                pts.push(c + r * Vector3::new(a.cos(), a.sin(), 0.0));
            }
        }
        LabelShape::Cylinder(r, h) => {
            for z in [-h / 2.0, h / 2.0] {
                for k in 0..72 {
                    let a = std::f64::consts::TAU * k as f64 / 72.0;
                    pts.push(c + Vector3::new(r * a.cos(), r * a.sin(), z));
                }
            }
        }
    }
    pts
}

/// The labels of `bodies` seen by `camera`; bodies wholly outside the image get none.
pub fn labels_for(camera: &CameraModel, bodies: &[LabelBody]) -> Vec<FrameLabel> {
    let (w, h) = (camera.width_px as f64, camera.height_px as f64);
    let cam_pos = camera.world_from_camera.translation.vector;
    let axis = camera.world_from_camera.rotation * Vector3::z();
    bodies
        .iter()
        .filter_map(|b| {
            let centre = camera.pixel_from_world(&b.position_m)?;
            let mut lo = Vector2::new(f64::INFINITY, f64::INFINITY);
            let mut hi = Vector2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
            for p in silhouette_points(&b.position_m, b.yaw_rad, b.shape) {
                let px = camera.pixel_from_world(&p)?;
                lo = lo.inf(&px);
                hi = hi.sup(&px);
            }
            let (x0, y0) = (lo.x.clamp(0.0, w), lo.y.clamp(0.0, h));
            let (x1, y1) = (hi.x.clamp(0.0, w), hi.y.clamp(0.0, h));
            if x1 - x0 <= 0.0 || y1 - y0 <= 0.0 {
                return None;
            }
            Some(FrameLabel {
                id: b.id.clone(),
                track_id: b.track_id,
                category_id: b.category_id,
                bbox_px: [x0, y0, x1 - x0, y1 - y0],
                centre_px: [centre.x, centre.y],
                depth_m: -b.position_m.z,
                range_m: (b.position_m - cam_pos).dot(&axis),
            })
        })
        .collect()
}

/// An image of `coco.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CocoImage {
    /// Image id (the frame number).
    pub id: u64,
    /// `images/NNNNNN.png`.
    pub file_name: String,
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Simulated time of the frame, s.
    pub t_s: f64,
}

/// An annotation of `coco.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CocoAnnotation {
    /// Annotation id (1-based).
    pub id: u64,
    /// The image's id.
    pub image_id: u64,
    /// [`CATEGORY_ROBOT`] or [`CATEGORY_OBSTACLE`].
    pub category_id: u32,
    /// Stable track id across frames.
    pub track_id: u32,
    /// `[x, y, width, height]`, px.
    pub bbox: [f64; 4],
    /// Box area, px².
    pub area: f64,
    /// Always 0.
    pub iscrowd: u8,
    /// Where the body's centre projects, px.
    pub centre_px: [f64; 2],
    /// Depth of the body's centre below the surface, m.
    pub depth_m: f64,
}

/// A category of `coco.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CocoCategory {
    /// Category id.
    pub id: u32,
    /// `robot` or `obstacle`.
    pub name: String,
    /// `body`.
    pub supercategory: String,
}

/// `coco.json`: the dataset's images, annotations and categories.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Coco {
    /// The frames.
    pub images: Vec<CocoImage>,
    /// The labels.
    pub annotations: Vec<CocoAnnotation>,
    /// Robot and obstacle.
    pub categories: Vec<CocoCategory>,
}

/// The camera of one frame, as written in its ground-truth JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameCamera {
    /// Image width, px.
    pub width_px: u32,
    /// Image height, px.
    pub height_px: u32,
    /// Row-major 3×3 K.
    pub intrinsics: [[f64; 3]; 3],
    /// Row-major 4×4 world_from_camera.
    pub world_from_camera: [[f64; 4]; 4],
    /// Row-major 3×4 P = K [R | t] with [R | t] = camera_from_world (the pinhole part).
    pub pixel_from_world: [[f64; 4]; 3],
    /// Radial lens distortion [k1, k2] applied after P in normalised coordinates (zeros: none).
    pub distortion_k: [f64; 2],
    /// Refractive index of the water relative to the air (1: straight rays). A submerged point
    /// is seen where its ray, bent by Snell's law, leaves the surface: `centre_px` is
    /// `pixel_from_world` (then the distortion) of that surface point, not of the point itself.
    pub refractive_index: f64,
    /// Height of the flat water surface where rays bend, m (always 0: the world frame's z = 0).
    pub water_surface_z_m: f64,
}

/// A body's true state in a frame's ground-truth JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameBody {
    /// Body id.
    pub id: String,
    /// Stable track id.
    pub track_id: u32,
    /// Category.
    pub category_id: u32,
    /// Position, m.
    pub position_m: [f64; 3],
    /// Velocity, m/s.
    pub velocity_mps: [f64; 3],
    /// Yaw, rad.
    pub yaw_rad: f64,
}

/// `gt/NNNNNN.json`: a frame's ground truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameGroundTruth {
    /// Frame number in the run.
    pub frame: u64,
    /// Simulated time of the frame, s.
    pub t_s: f64,
    /// The image, relative to the dataset folder.
    pub image: String,
    /// The camera that took it.
    pub camera: FrameCamera,
    /// Every body's true state.
    pub bodies: Vec<FrameBody>,
    /// Every visible body's label.
    pub labels: Vec<FrameLabel>,
}

impl FrameGroundTruth {
    /// Read a `gt/NNNNNN.json`.
    pub fn read(path: &Path) -> Result<Self, OutputError> {
        let text = std::fs::read_to_string(path).map_err(output::io_err(path))?;
        serde_json::from_str(&text).map_err(|e| OutputError::Parse {
            path: path.to_path_buf(),
            line: e.line(),
            message: e.to_string(),
        })
    }
}

fn camera_json(camera: &CameraModel) -> FrameCamera {
    let k = camera.intrinsics();
    let m = camera.world_from_camera.to_homogeneous();
    let cfw = camera.world_from_camera.inverse().to_homogeneous();
    let p = k * cfw.fixed_view::<3, 4>(0, 0);
    FrameCamera {
        width_px: camera.width_px,
        height_px: camera.height_px,
        intrinsics: std::array::from_fn(|r| std::array::from_fn(|c| k[(r, c)])),
        world_from_camera: std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)])),
        pixel_from_world: std::array::from_fn(|r| std::array::from_fn(|c| p[(r, c)])),
        distortion_k: camera.lens_k,
        refractive_index: camera.refractive_index,
        water_surface_z_m: 0.0,
    }
}

/// Writes a folder of frames: `images/NNNNNN.png`, `labels/NNNNNN.txt` (YOLO), `gt/NNNNNN.json`,
/// and `coco.json` (rewritten atomically after every frame, so a stopped run leaves it valid).
pub struct FrameDataset {
    dir: PathBuf,
    coco: Coco,
    next_annotation: u64,
}

impl FrameDataset {
    /// Start a dataset in `dir` (created with its sub-folders).
    pub fn create(dir: &Path) -> Result<Self, OutputError> {
        for sub in ["images", "labels", "gt"] {
            output::create_dir(&dir.join(sub))?;
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            coco: Coco {
                images: Vec::new(),
                annotations: Vec::new(),
                categories: vec![
                    CocoCategory {
                        id: CATEGORY_ROBOT,
                        name: "robot".to_string(),
                        supercategory: "body".to_string(),
                    },
                    CocoCategory {
                        id: CATEGORY_OBSTACLE,
                        name: "obstacle".to_string(),
                        supercategory: "body".to_string(),
                    },
                ],
            },
            next_annotation: 1,
        })
    }

    /// Frames written so far.
    pub fn frames(&self) -> usize {
        self.coco.images.len()
    }

    /// Write frame `index` at `t_s`: the image, its labels and its ground truth.
    pub fn add_frame(
        &mut self,
        index: u64,
        t_s: f64,
        image: &image::RgbImage,
        camera: &CameraModel,
        bodies: &[LabelBody],
    ) -> Result<Vec<FrameLabel>, OutputError> {
        let stem = format!("{index:06}");
        let image_name = format!("images/{stem}.png");
        let mut png = Vec::new();
        image::DynamicImage::ImageRgb8(image.clone())
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .map_err(|e| OutputError::Serialize {
                what: image_name.clone(),
                message: e.to_string(),
            })?;
        output::write_atomic(&self.dir.join(&image_name), &png)?;

        let labels = labels_for(camera, bodies);
        let (w, h) = (camera.width_px as f64, camera.height_px as f64);
        let mut yolo = String::new();
        for l in &labels {
            let [x, y, bw, bh] = l.bbox_px;
            // YOLO: class (0-based) and the normalised box centre and size.
            yolo.push_str(&format!(
                "{} {:.6} {:.6} {:.6} {:.6}\n",
                l.category_id - 1,
                (x + bw / 2.0) / w,
                (y + bh / 2.0) / h,
                bw / w,
                bh / h
            ));
        }
        output::write_atomic(
            &self.dir.join(format!("labels/{stem}.txt")),
            yolo.as_bytes(),
        )?;

        let gt = FrameGroundTruth {
            frame: index,
            t_s,
            image: image_name.clone(),
            camera: camera_json(camera),
            bodies: bodies
                .iter()
                .map(|b| FrameBody {
                    id: b.id.clone(),
                    track_id: b.track_id,
                    category_id: b.category_id,
                    position_m: b.position_m.into(),
                    velocity_mps: b.velocity_mps.into(),
                    yaw_rad: b.yaw_rad,
                })
                .collect(),
            labels: labels.clone(),
        };
        output::write_json(&self.dir.join(format!("gt/{stem}.json")), &gt)?;

        self.coco.images.push(CocoImage {
            id: index,
            file_name: image_name,
            width: camera.width_px,
            height: camera.height_px,
            t_s,
        });
        for l in &labels {
            self.coco.annotations.push(CocoAnnotation {
                id: self.next_annotation,
                image_id: index,
                category_id: l.category_id,
                track_id: l.track_id,
                bbox: l.bbox_px,
                area: l.bbox_px[2] * l.bbox_px[3],
                iscrowd: 0,
                centre_px: l.centre_px,
                depth_m: l.depth_m,
            });
            self.next_annotation += 1;
        }
        output::write_json(&self.dir.join("coco.json"), &self.coco)?;
        Ok(labels)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> CameraModel {
        CameraModel::looking_down(Vector3::new(0.0, 0.0, 4.0), 60f64.to_radians(), 1000, 1000)
    }

    #[test]
    fn a_ball_below_the_camera_gets_a_square_box_of_its_projected_size() {
        let b = LabelBody {
            id: "robot-1".into(),
            track_id: 0,
            category_id: CATEGORY_ROBOT,
            position_m: Vector3::new(0.0, 0.0, -1.0),
            velocity_mps: Vector3::zeros(),
            yaw_rad: 0.0,
            shape: LabelShape::Ball(0.15),
        };
        let l = &labels_for(&cam(), &[b])[0];
        let f = cam().focal_px;
        // The silhouette of a ball at range 5 m: half-width f·r/sqrt(d² − r²).
        let half = f * 0.15 / (5.0f64.powi(2) - 0.15f64.powi(2)).sqrt();
        assert!(
            (l.bbox_px[2] - 2.0 * half).abs() < 0.05 * half,
            "{:?} vs {}",
            l.bbox_px,
            2.0 * half
        );
        assert!((l.bbox_px[2] - l.bbox_px[3]).abs() < 1e-9);
        assert!((l.centre_px[0] - 500.0).abs() < 1e-9);
        assert_eq!(l.depth_m, 1.0);
        assert!((l.range_m - 5.0).abs() < 1e-12);
    }

    #[test]
    fn boxes_are_clipped_and_bodies_outside_are_dropped() {
        let body = |x: f64| LabelBody {
            id: "o".into(),
            track_id: 1,
            category_id: CATEGORY_OBSTACLE,
            position_m: Vector3::new(x, 0.0, 0.0),
            velocity_mps: Vector3::zeros(),
            yaw_rad: 0.0,
            shape: LabelShape::Cylinder(0.2, 0.3),
        };
        let edge = 4.0 * 30f64.to_radians().tan();
        let ls = labels_for(&cam(), &[body(edge), body(edge + 1.0)]);
        assert_eq!(ls.len(), 1);
        let [x, _, w, _] = ls[0].bbox_px;
        assert!((x + w - 1000.0).abs() < 1e-9);
    }
}
