//! What a frame shows ([`Scene`]: the pool, robots and obstacles, with their colours and the
//! robots' outline as drawn) and how it becomes mesh instances: pool floor, walls and deck,
//! robots, obstacles.

use nalgebra::{Matrix4, Rotation3, Translation3, Vector3};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, TAU};

use super::mesh::{Instance, Material, MeshKind};
use super::textures::linear_rgb;
use crate::scenario::{PoolBounds, MARKER_PALETTE_RGB};

/// The paint of an obstacle that sets no colour of its own (a black rubber ball), sRGB.
pub const OBSTACLE_RGB: [u8; 3] = [16, 16, 18];
/// The robots' shell plastic, sRGB.
pub const SHELL_RGB: [u8; 3] = [226, 229, 231];
/// Height of the pool deck above the water surface, m.
pub const DECK_HEIGHT_M: f64 = 0.1;

/// A robot's water-jet pods, in shell radii: distance of their axes from the centre, their
/// radius, half-height and the height of their middle (below the centre).
const POD_RADIAL: f64 = 1.18;
const POD_RADIUS: f64 = 0.13;
const POD_HALF_HEIGHT: f64 = 0.17;
const POD_Z: f64 = -0.5;

/// Thickness of the pool's walls, m.
pub(super) const WALL_THICKNESS_M: f64 = 0.12;
/// How far the deck reaches beyond the pool, m (past any view from the altitudes we fly).
const DECK_MARGIN_M: f64 = 200.0;
/// Depth of the backdrop that stands for the bottomless open water, m below the surface.
pub(super) const ABYSS_DEPTH_M: f64 = 200.0;
/// Half-size of that backdrop, m.
const ABYSS_HALF_SIZE_M: f64 = 1000.0;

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
                POD_RADIAL * heading.cos(),
                POD_RADIAL * heading.sin(),
                POD_Z,
            );
        for dz in [-POD_HALF_HEIGHT, POD_HALF_HEIGHT] {
            for k in 0..24 {
                let a = TAU * f64::from(k) / 24.0;
                pts.push(axis + r * Vector3::new(POD_RADIUS * a.cos(), POD_RADIUS * a.sin(), dz));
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

/// The pool of the warm-up frame.
pub(super) const WARM_UP_POOL: PoolBounds = PoolBounds {
    length_m: 3.3,
    width_m: 2.2,
    depth_m: 1.0,
};

/// The bodies of the warm-up frame: a robot and an obstacle in [`WARM_UP_POOL`].
pub(super) fn warm_up_bodies() -> [SceneBody; 2] {
    [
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
    ]
}

/// Instances grouped by part of the scene (`Material::part`), then by mesh in `MeshKind` order.
#[derive(Debug, Default)]
pub(crate) struct Batches(pub [[Vec<Instance>; super::mesh::MESH_KINDS]; super::mesh::PARTS]);

impl Batches {
    /// Empties every batch, keeping the allocations.
    pub fn clear(&mut self) {
        self.0.iter_mut().flatten().for_each(Vec::clear);
    }

    fn push(
        &mut self,
        mesh: MeshKind,
        world_from_local: &Matrix4<f64>,
        albedo: [f64; 3],
        material: Material,
        marker: [f64; 3],
        marker_cos: f64,
    ) {
        self.0[material.part()][mesh as usize].push(Instance::new(
            world_from_local,
            albedo,
            material,
            marker,
            marker_cos,
        ));
    }
}

fn translation(x: f64, y: f64, z: f64) -> Matrix4<f64> {
    Translation3::new(x, y, z).to_homogeneous()
}

fn scaling(x: f64, y: f64, z: f64) -> Matrix4<f64> {
    Matrix4::new_nonuniform_scaling(&Vector3::new(x, y, z))
}

fn about_z(angle_rad: f64) -> Matrix4<f64> {
    Rotation3::from_axis_angle(&Vector3::z_axis(), angle_rad).to_homogeneous()
}

/// Floor, walls and deck of `pool` (origin at its south-west floor corner in plan).
pub(crate) fn push_pool(batches: &mut Batches, pool: &PoolBounds) {
    let (l, w, d) = (pool.length_m, pool.width_m, pool.depth_m);
    let white = [1.0; 3];
    batches.push(
        MeshKind::Panel,
        &(translation(0.0, 0.0, -d) * scaling(l, w, 1.0)),
        white,
        Material::Tiles,
        [0.0; 3],
        1.0,
    );
    // Walls: tiled slabs outside the water, their tops just under the deck.
    let (th, top) = (WALL_THICKNESS_M, DECK_HEIGHT_M - 0.002);
    let (zc, zh) = ((top - d) / 2.0, top + d);
    for (centre, size) in [
        ([-th / 2.0, w / 2.0], [th, w + 2.0 * th]),
        ([l + th / 2.0, w / 2.0], [th, w + 2.0 * th]),
        ([l / 2.0, -th / 2.0], [l + 2.0 * th, th]),
        ([l / 2.0, w + th / 2.0], [l + 2.0 * th, th]),
    ] {
        batches.push(
            MeshKind::Slab,
            &(translation(centre[0], centre[1], zc) * scaling(size[0], size[1], zh)),
            white,
            Material::Tiles,
            [0.0; 3],
            1.0,
        );
    }
    let concrete = linear_rgb([178, 172, 162]);
    let m = DECK_MARGIN_M;
    for (x0, y0, sx, sy) in [
        (-m, -m, l + 2.0 * m, m),
        (-m, w, l + 2.0 * m, m),
        (-m, 0.0, m, w),
        (l, 0.0, m, w),
    ] {
        batches.push(
            MeshKind::Quad,
            &(translation(x0, y0, DECK_HEIGHT_M) * scaling(sx, sy, 1.0)),
            concrete,
            Material::Deck,
            [0.0; 3],
            1.0,
        );
    }
}

/// Open water: a dark plane deep below `centre_xy_m`, which the water's attenuation turns into
/// its own veiling colour (and which gives every pixel a fragment, so noise and glare reach it).
pub(crate) fn push_abyss(batches: &mut Batches, centre_xy_m: [f64; 2]) {
    let h = ABYSS_HALF_SIZE_M;
    batches.push(
        MeshKind::Quad,
        &(translation(centre_xy_m[0] - h, centre_xy_m[1] - h, -ABYSS_DEPTH_M)
            * scaling(2.0 * h, 2.0 * h, 1.0)),
        linear_rgb([8, 30, 52]),
        Material::Abyss,
        [0.0; 3],
        1.0,
    );
}

/// Cosine of the half-angle, seen from the dome's centre, of a marker whose rim has radius
/// `marker_radius_m` on a dome of radius `dome_radius_m` (a cap of the sphere).
fn marker_cos(marker_radius_m: f64, dome_radius_m: f64) -> f64 {
    let s = (marker_radius_m / dome_radius_m).clamp(0.0, 1.0);
    (1.0 - s * s).sqrt()
}

/// One robot or obstacle.
pub(crate) fn push_body(batches: &mut Batches, body: &SceneBody) {
    let p = body.position_m;
    let r = body.radius_m.max(1e-4);
    let at = translation(p.x, p.y, p.z);
    match body.kind {
        BodyKind::Robot => {
            batches.push(
                MeshKind::Dome,
                &(at * about_z(body.yaw_rad) * scaling(r, r, r)),
                linear_rgb(SHELL_RGB),
                Material::Shell,
                linear_rgb(body.marker_rgb),
                marker_cos(body.marker_radius_m, r),
            );
            // The X-shaped vector drive: four legs 90° apart, 45° off the heading, each
            // ending in a water-jet pod that shows beyond the shell from above.
            let dark = linear_rgb([22, 22, 24]);
            let tilt =
                Rotation3::from_axis_angle(&Vector3::y_axis(), 20f64.to_radians()).to_homogeneous();
            for k in 0..4 {
                let turn = at * about_z(body.yaw_rad + FRAC_PI_4 + f64::from(k) * FRAC_PI_2);
                batches.push(
                    MeshKind::Box,
                    &(turn
                        * translation(0.72 * r, 0.0, -0.22 * r)
                        * tilt
                        * scaling(0.95 * r, 0.16 * r, 0.1 * r)),
                    dark,
                    Material::Dark,
                    [0.0; 3],
                    1.0,
                );
                batches.push(
                    MeshKind::Cylinder,
                    &(turn
                        * translation(POD_RADIAL * r, 0.0, POD_Z * r)
                        * scaling(POD_RADIUS * r, POD_RADIUS * r, 2.0 * POD_HALF_HEIGHT * r)),
                    dark,
                    Material::Dark,
                    [0.0; 3],
                    1.0,
                );
            }
        }
        BodyKind::Obstacle => {
            let paint = linear_rgb(body.marker_rgb);
            match body.height_m {
                Some(h) if h > 0.0 => batches.push(
                    MeshKind::Cylinder,
                    &(translation(p.x, p.y, p.z - h / 2.0) * scaling(r, r, h)),
                    paint,
                    Material::Obstacle,
                    [0.0; 3],
                    1.0,
                ),
                _ => batches.push(
                    MeshKind::Sphere,
                    &(at * scaling(r, r, r)),
                    paint,
                    Material::Obstacle,
                    [0.0; 3],
                    1.0,
                ),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
