//! The physics world: rapier3d rigid bodies, our hydrodynamics, moving obstacles, and
//! per-physics-step contact / distance checks with parry (SPEC §1–4).
//!
//! This is the only module that touches rapier; glam (rapier's f32 math) ↔ nalgebra f64 happens
//! in [`to_glam`] / [`from_glam`] only.
//!
//! # Model
//! - rapier's gravity is zero: we apply weight W = m g and buoyancy B = W + `buoyancy_offset_n`
//!   ourselves (neutral by default, so the net vertical force is exactly 0). The water surface is
//!   not a boundary: buoyancy does not change near z = 0.
//! - A pool has a static floor (z = −depth) and four static walls (x = 0, x = length, y = 0,
//!   y = width), cuboids outside the water rising [`WALL_TOP_M`] above the surface; open water has
//!   none.
//! - Each robot is a dynamic body with a ball collider of `collision_radius_m` (density 0: the mass
//!   comes from the plant), roll and pitch locked, yaw inertia I_z. rapier's mass is
//!   m + m_a,xy (x and y added masses must be equal). For z the applied force is scaled by
//!   (m + m_a,xy)/(m + m_a,z) so the free z dynamics see the effective mass m + m_a,z; contact
//!   impulses along z still see m + m_a,xy.
//! - Hydrodynamic damping acts on the velocity relative to the water, per body axis and in yaw,
//!   implicitly (see [`crate::hydro`]): every step the user forces are reset and the wrench
//!   (actuation + B − W + implicit damping) is applied afresh.
//! - Obstacles are kinematic position-based bodies driven by their [`ObstaclePath`]; their
//!   reported velocity is the path's analytic one. Colliders: ball or vertical cylinder.
//! - Contacts: rapier resolves them (friction [`FRICTION`], no restitution). After every step each
//!   robot–robot, robot–obstacle and robot–wall pair is measured with parry on the colliders'
//!   actual shapes and poses ([`PairSample`]); a pair also counts as touching when rapier's
//!   solver applied a contact impulse to it in that step. A world of more than
//!   [`ALL_PAIRS_MAX`] pairs (a swarm) measures only the pairs parry's BVH finds within
//!   [`PAIR_RANGE_M`] of each other, not all n² of them, and two balls of those more than
//!   [`BALLS_APART_M`] apart by the closed form rather than parry's queries.
//!
//! # Choice of the physics step
//! Stopping distance of a coasting default robot (m + m_a = 10 kg, b = 2 N s/m, c = 18 N s²/m²)
//! against the closed form (m/c) ln(1 + c v0/b), integrated in this world until v < 1e-4 m/s plus
//! the linear tail m v / b, and the terminal speed under 1 N against the root of b v + c v² = F
//! (printed first by `cargo bench --bench physics`, or alone with `-- --table-only`):
//!
//! | dt (s) | v0 = 0.5 m/s (exact 0.94710 m) | v0 = 1.0 m/s (exact 1.27921 m) | terminal, F = 1 N |
//! |---|---|---|---|
//! | 0.01  | 0.94741 m (+0.034 %) | 1.27926 m (+0.003 %) | −0.0018 % |
//! | 0.005 | 0.94724 m (+0.017 %) | 1.27921 m (+0.000 %) | −0.0037 % |
//! | 0.002 | 0.94713 m (+0.005 %) | 1.27931 m (+0.007 %) | −0.0092 % |
//!
//! For comparison, explicit damping forces (symplectic Euler, same stop rule, in f64) give
//! −0.69 % / −1.07 % at 0.01 s, −0.35 % / −0.54 % at 0.005 s and −0.14 % / −0.21 % at 0.002 s.
//! The implicit damping makes every dt accurate to < 0.05 %, so dt is not set by the damping. We keep the schema default 0.005 s: half the contact and
//! pair-sampling interval of 0.01 s at 6.7 µs per step for 3 robots + 1 obstacle in a pool
//! (`benches/physics.rs`; about 1.3 ms per simulated second). rapier is f32: a velocity stops
//! changing once the per substep increment is below half an ulp, which is the terminal-speed
//! column's small negative bias growing as dt shrinks (rapier takes 4 substeps per step);
//! smaller dt buys nothing.

mod obstacles;

pub use obstacles::ObstaclePath;

use nalgebra::Vector3;
use rapier3d::parry::bounding_volume::{Aabb, BoundingVolume};
use rapier3d::parry::partitioning::{Bvh, BvhBuildStrategy};
use rapier3d::parry::query;
use rapier3d::parry::shape::Shape;
use rapier3d::prelude::{
    CCDSolver, ColliderBuilder, ColliderHandle, CollisionPipeline, LockedAxes, MassProperties,
    PhysicsPipeline, PhysicsWorld, Pose, RigidBodyBuilder, RigidBodyHandle, Vector as GVec,
};

use crate::hydro::Hydro;
use crate::math::rotate_z;
use crate::model::{Model, ObstacleGeometry};
use crate::scenario::PoolBounds;

/// Half thickness of the pool's floor and wall cuboids, m.
pub const WALL_HALF_THICKNESS_M: f64 = 0.25;
/// Height of the walls above the water surface, m.
pub const WALL_TOP_M: f64 = 0.5;
/// Friction coefficient of every collider (wet shells slide).
pub const FRICTION: f64 = 0.1;
/// Surface distance under which a pair counts as touching, m.
pub const TOUCH_TOLERANCE_M: f64 = 1e-6;
/// Most robot–robot plus robot–obstacle pairs a world measures all of at every physics step
/// (every scenario of a few bodies); a larger world measures only its near pairs
/// ([`PAIR_RANGE_M`]).
pub const ALL_PAIRS_MAX: usize = 64;
/// Range of the near pairs, m: a world with more than [`ALL_PAIRS_MAX`] pairs measures, at every
/// physics step, the pairs whose bounding boxes (collider and avoidance ball, each grown by half
/// this) overlap, found with parry's BVH. That includes every pair whose surface distance or
/// clearance (centre distance minus both avoidance radii) is within this range, so contacts,
/// near misses and every clearance up to it are measured exactly, at O(n log n) per step.
pub const PAIR_RANGE_M: f64 = 1.0;
/// In a world measuring its near pairs only ([`PAIR_RANGE_M`]), two balls (robots, ball
/// obstacles) whose surfaces are more than this apart, m, are measured by the closed form
/// (centre distance minus both radii, in f64) instead of parry's queries; nearer pairs, and
/// every pair with another shape, go to parry. Most of a crowd's measured pairs are that far
/// apart.
pub const BALLS_APART_M: f64 = 0.1;
/// Skin of the near-pair candidate list, m: the BVH is built over each body's near-pair box grown
/// by this, and its overlapping pairs are kept until some body's box leaves its grown one (a
/// Verlet list). Every step then tests only those candidates against the current boxes, which
/// finds exactly the pairs a fresh BVH would, at a rebuild every few dozen physics steps.
const PAIR_SKIN_M: f32 = 0.2;

/// The near-pair candidates of a large world (see [`PAIR_SKIN_M`]).
#[derive(Debug, Clone, Default)]
struct PairCandidates {
    /// Each robot's near-pair box grown by the skin, at the last rebuild.
    robot_boxes: Vec<Aabb>,
    /// Each obstacle's, likewise.
    obstacle_boxes: Vec<Aabb>,
    /// Robot–robot pairs (a < b) whose grown boxes overlap, sorted.
    robot_pairs: Vec<BodyPair>,
    /// Robot–obstacle pairs whose grown boxes overlap, sorted.
    obstacle_pairs: Vec<BodyPair>,
    /// Rebuilds so far.
    builds: u64,
}

impl PairCandidates {
    /// True while every current box lies within its grown one: then every overlapping pair of
    /// current boxes is a candidate.
    fn covers(&self, robot_boxes: &[Aabb], obstacle_boxes: &[Aabb]) -> bool {
        self.robot_boxes.len() == robot_boxes.len()
            && self.obstacle_boxes.len() == obstacle_boxes.len()
            && robot_boxes
                .iter()
                .zip(&self.robot_boxes)
                .chain(obstacle_boxes.iter().zip(&self.obstacle_boxes))
                .all(|(b, grown)| grown.contains(b))
    }

    /// Candidates for the current boxes: their overlapping pairs after growing each by the skin.
    fn build(robot_boxes: &[Aabb], obstacle_boxes: &[Aabb], builds: u64) -> Self {
        let grow = |b: &Aabb| b.loosened(PAIR_SKIN_M);
        let robot_grown: Vec<Aabb> = robot_boxes.iter().map(grow).collect();
        let obstacle_grown: Vec<Aabb> = obstacle_boxes.iter().map(grow).collect();
        let robot_tree = Bvh::from_leaves(BvhBuildStrategy::Binned, &robot_grown);
        let obstacle_tree = Bvh::from_leaves(BvhBuildStrategy::Binned, &obstacle_grown);
        let mut robot_pairs = Vec::new();
        let mut obstacle_pairs = Vec::new();
        for (i, b) in robot_grown.iter().enumerate() {
            robot_pairs.extend(
                robot_tree
                    .intersect_aabb(b)
                    .map(|j| j as usize)
                    .filter(|j| *j > i)
                    .map(|j| (i, j)),
            );
            obstacle_pairs.extend(obstacle_tree.intersect_aabb(b).map(|j| (i, j as usize)));
        }
        robot_pairs.sort_unstable();
        obstacle_pairs.sort_unstable();
        Self {
            robot_boxes: robot_grown,
            obstacle_boxes: obstacle_grown,
            robot_pairs,
            obstacle_pairs,
            builds,
        }
    }
}
/// Names of the pool's walls, by the wall index used in [`PairSample::b`] for
/// [`PairKind::RobotWall`].
pub const WALL_NAMES: [&str; 5] = ["floor", "west", "east", "south", "north"];

/// nalgebra f64 → glam f32 (rapier's math). The only place that converts this way.
pub fn to_glam(v: &Vector3<f64>) -> GVec {
    GVec::new(v.x as f32, v.y as f32, v.z as f32)
}

/// glam f32 (rapier's math) → nalgebra f64. The only place that converts this way.
pub fn from_glam(v: GVec) -> Vector3<f64> {
    Vector3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z))
}

/// Kinematic state of a body in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyState {
    /// Position of the centre, m.
    pub position_m: Vector3<f64>,
    /// Velocity, m/s.
    pub velocity_mps: Vector3<f64>,
    /// Yaw about +z, rad, in (−π, π].
    pub yaw_rad: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate_radps: f64,
}

impl BodyState {
    /// All zeros (returned for an index out of range).
    pub const ZERO: BodyState = BodyState {
        position_m: Vector3::new(0.0, 0.0, 0.0),
        velocity_mps: Vector3::new(0.0, 0.0, 0.0),
        yaw_rad: 0.0,
        yaw_rate_radps: 0.0,
    };
}

/// What a [`PairSample`] pairs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PairKind {
    /// Robot `a` and robot `b` (a < b).
    RobotRobot,
    /// Robot `a` and obstacle `b`.
    RobotObstacle,
    /// Robot `a` and pool wall `b` (index into [`WALL_NAMES`]).
    RobotWall,
}

impl PairKind {
    /// Position of the kind in the order of [`World::pair_samples`].
    fn rank(self) -> u8 {
        match self {
            Self::RobotRobot => 0,
            Self::RobotObstacle => 1,
            Self::RobotWall => 2,
        }
    }
}

/// One pair measured with parry after a physics step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairSample {
    /// Robot index.
    pub a: usize,
    /// Robot, obstacle or wall index, by `kind`.
    pub b: usize,
    /// What is paired.
    pub kind: PairKind,
    /// Centre-to-centre distance, m (robot–wall: robot centre to the wall's inner face).
    pub centre_distance_m: f64,
    /// Distance between the collider surfaces, m (parry); negative: penetration depth.
    pub surface_distance_m: f64,
    /// In physical contact: parry finds the shapes intersecting or within
    /// [`TOUCH_TOLERANCE_M`], or rapier's contact solver pushed the pair apart this step
    /// (`contact_impulse_ns > 0`: rapier resolves contacts with speculative margins, so bodies
    /// pressed together can rest a few µm to ~1 mm apart).
    pub touching: bool,
    /// Magnitude of the contact impulse rapier applied between the pair this step, N s.
    pub contact_impulse_ns: f64,
}

#[derive(Debug, Clone)]
struct RobotBody {
    body: RigidBodyHandle,
    collider: ColliderHandle,
    /// Avoidance radius, m (the near-pair boxes cover it).
    avoidance_radius_m: f64,
    hydro: Hydro,
    /// (m + m_a,xy)/(m + m_a,z): scale of the applied z force.
    z_force_scale: f64,
}

#[derive(Debug, Clone)]
struct ObstacleBody {
    body: RigidBodyHandle,
    collider: ColliderHandle,
    /// Avoidance radius, m.
    avoidance_radius_m: f64,
    path: ObstaclePath,
}

/// Indices (a, b) of a pair of bodies.
type BodyPair = (usize, usize);

#[derive(Debug, Clone, Copy)]
struct Wall {
    collider: ColliderHandle,
    /// Inner face: a point on it and its normal into the water.
    point: Vector3<f64>,
    normal: Vector3<f64>,
}

/// The physics world of one run.
pub struct World {
    phys: PhysicsWorld,
    dt_s: f64,
    robots: Vec<RobotBody>,
    obstacles: Vec<ObstacleBody>,
    walls: Vec<Wall>,
    samples: Vec<PairSample>,
    /// Near-pair candidates of a large world (a cache: it never changes what is measured).
    candidates: PairCandidates,
}

impl Clone for World {
    /// A copy that steps exactly as the original: every set of bodies, colliders, contacts and
    /// islands, and the broad phase, is copied; the pipelines hold only per-step workspace.
    fn clone(&self) -> Self {
        let p = &self.phys;
        let phys = PhysicsWorld {
            gravity: p.gravity,
            integration_parameters: p.integration_parameters,
            physics_pipeline: PhysicsPipeline::new(),
            collision_pipeline: CollisionPipeline::new(),
            islands: p.islands.clone(),
            broad_phase: p.broad_phase.clone(),
            narrow_phase: p.narrow_phase.clone(),
            bodies: p.bodies.clone(),
            colliders: p.colliders.clone(),
            impulse_joints: p.impulse_joints.clone(),
            multibody_joints: p.multibody_joints.clone(),
            soft_bodies: p.soft_bodies.clone(),
            ccd_solver: CCDSolver::new(),
        };
        Self {
            phys,
            dt_s: self.dt_s,
            robots: self.robots.clone(),
            obstacles: self.obstacles.clone(),
            walls: self.walls.clone(),
            samples: self.samples.clone(),
            candidates: self.candidates.clone(),
        }
    }
}

impl std::fmt::Debug for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("World")
            .field("dt_s", &self.dt_s)
            .field("robots", &self.robots.len())
            .field("obstacles", &self.obstacles.len())
            .field("walls", &self.walls.len())
            .finish()
    }
}

/// Yaw of a rotation about +z (the x axis's heading).
fn yaw_of(rot: &rapier3d::prelude::Rotation) -> f64 {
    let x = *rot * GVec::X;
    f64::from(x.y).atan2(f64::from(x.x))
}

/// Surface distance (negative when penetrating) and touching, or `None` if parry cannot answer.
fn measure(p1: &Pose, s1: &dyn Shape, p2: &Pose, s2: &dyn Shape) -> Option<(f64, bool)> {
    // Most measured pairs are apart, and then the distance query alone answers (it is zero
    // for shapes that touch or overlap, whose depth the contact query gives).
    let apart = f64::from(query::distance(p1, s1, p2, s2).ok()?.distance);
    if apart > 0.0 {
        return Some((apart, apart <= TOUCH_TOLERANCE_M));
    }
    let intersecting = query::intersection_test(p1, s1, p2, s2).ok()?.intersecting;
    let dist = if intersecting {
        query::contact(p1, s1, p2, s2, 0.0)
            .ok()
            .flatten()
            .map_or(0.0, |c| f64::from(c.dist).min(0.0))
    } else {
        apart
    };
    Some((dist, intersecting || dist <= TOUCH_TOLERANCE_M))
}

impl World {
    /// Build the world of `model`: pool, robots at their starts, obstacles at their path starts.
    pub fn new(model: &Model) -> World {
        let dt_s = model.physics_dt_s();
        let mut phys = PhysicsWorld::new();
        phys.gravity = GVec::ZERO;
        phys.integration_parameters.dt = dt_s as f32;

        let walls = match model.pool() {
            Some(b) => Self::build_pool(&mut phys, &b),
            None => Vec::new(),
        };

        let mut robots = Vec::with_capacity(model.robots().len());
        for r in model.robots() {
            let hydro = Hydro::from_plant(&r.plant);
            let m_xy = hydro.effective_mass_kg[0];
            let iz = r.plant.yaw_inertia_kgm2 as f32;
            let body = RigidBodyBuilder::dynamic()
                .translation(to_glam(&r.start_m))
                .rotation(GVec::new(0.0, 0.0, r.yaw_rad as f32))
                .locked_axes(LockedAxes::ROTATION_LOCKED_X | LockedAxes::ROTATION_LOCKED_Y)
                .additional_mass_properties(MassProperties::new(
                    GVec::ZERO,
                    m_xy as f32,
                    GVec::splat(iz),
                ))
                .linear_damping(0.0)
                .angular_damping(0.0)
                .can_sleep(false);
            let collider = ColliderBuilder::ball(r.plant.collision_radius_m as f32)
                .density(0.0)
                .friction(FRICTION as f32)
                .restitution(0.0);
            let (body, collider) = phys.insert(body, collider);
            robots.push(RobotBody {
                body,
                collider,
                avoidance_radius_m: r.plant.avoidance_radius_m,
                hydro,
                z_force_scale: m_xy / hydro.effective_mass_kg[2],
            });
        }

        let mut obstacles = Vec::with_capacity(model.obstacles().len());
        for (j, o) in model.obstacles().iter().enumerate() {
            let path = ObstaclePath::new(&o.path, model.seed(), j);
            let collider = match o.geometry {
                ObstacleGeometry::Ball { radius_m } => ColliderBuilder::ball(radius_m as f32),
                ObstacleGeometry::Cylinder { radius_m, height_m } => {
                    // parry's cylinder axis is +y; turn it to +z.
                    ColliderBuilder::cylinder(0.5 * height_m as f32, radius_m as f32)
                        .rotation(GVec::new(std::f32::consts::FRAC_PI_2, 0.0, 0.0))
                }
            }
            .density(0.0)
            .friction(FRICTION as f32)
            .restitution(0.0);
            let body = RigidBodyBuilder::kinematic_position_based()
                .translation(to_glam(&path.position_m()))
                .can_sleep(false);
            let (body, collider) = phys.insert(body, collider);
            obstacles.push(ObstacleBody {
                body,
                collider,
                avoidance_radius_m: o.avoidance_radius_m,
                path,
            });
        }

        let mut world = World {
            phys,
            dt_s,
            robots,
            obstacles,
            walls,
            samples: Vec::new(),
            candidates: PairCandidates::default(),
        };
        // Colliders' world poses are synchronised by the pipeline; a collision-only pass makes
        // the first samples valid before any step.
        world.phys.detect_collisions(&(), &());
        world.measure_pairs();
        world
    }

    fn build_pool(phys: &mut PhysicsWorld, b: &PoolBounds) -> Vec<Wall> {
        let t = WALL_HALF_THICKNESS_M;
        let (l, w, d) = (b.length_m, b.width_m, b.depth_m);
        let z_lo = -d - 2.0 * t;
        let zc = 0.5 * (WALL_TOP_M + z_lo);
        let hz = 0.5 * (WALL_TOP_M - z_lo);
        // (centre, half extents, inner-face point, inward normal), in WALL_NAMES order.
        let specs = [
            (
                [0.5 * l, 0.5 * w, -d - t],
                [0.5 * l + 2.0 * t, 0.5 * w + 2.0 * t, t],
                [0.0, 0.0, -d],
                [0.0, 0.0, 1.0],
            ),
            (
                [-t, 0.5 * w, zc],
                [t, 0.5 * w + 2.0 * t, hz],
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
            ),
            (
                [l + t, 0.5 * w, zc],
                [t, 0.5 * w + 2.0 * t, hz],
                [l, 0.0, 0.0],
                [-1.0, 0.0, 0.0],
            ),
            (
                [0.5 * l, -t, zc],
                [0.5 * l + 2.0 * t, t, hz],
                [0.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
            ),
            (
                [0.5 * l, w + t, zc],
                [0.5 * l + 2.0 * t, t, hz],
                [0.0, w, 0.0],
                [0.0, -1.0, 0.0],
            ),
        ];
        specs
            .iter()
            .map(|(c, h, p, n)| {
                let collider = ColliderBuilder::cuboid(h[0] as f32, h[1] as f32, h[2] as f32)
                    .translation(to_glam(&Vector3::from(*c)))
                    .friction(FRICTION as f32)
                    .restitution(0.0);
                Wall {
                    collider: phys.insert_collider(collider, None),
                    point: Vector3::from(*p),
                    normal: Vector3::from(*n),
                }
            })
            .collect()
    }

    /// Physics step, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Number of robots.
    pub fn robot_count(&self) -> usize {
        self.robots.len()
    }

    /// Number of obstacles.
    pub fn obstacle_count(&self) -> usize {
        self.obstacles.len()
    }

    /// State of robot `i` ([`BodyState::ZERO`] if out of range).
    pub fn robot_state(&self, i: usize) -> BodyState {
        let Some(rb) = self
            .robots
            .get(i)
            .and_then(|r| self.phys.bodies.get(r.body))
        else {
            return BodyState::ZERO;
        };
        BodyState {
            position_m: from_glam(rb.translation()),
            velocity_mps: from_glam(rb.linvel()),
            yaw_rad: yaw_of(rb.rotation()),
            yaw_rate_radps: f64::from(rb.angvel().z),
        }
    }

    /// Every robot's state, in scenario order.
    pub fn robot_states(&self) -> Vec<BodyState> {
        (0..self.robots.len())
            .map(|i| self.robot_state(i))
            .collect()
    }

    /// Every obstacle's state, in scenario order.
    pub fn obstacle_states(&self) -> Vec<BodyState> {
        (0..self.obstacles.len())
            .map(|j| self.obstacle_state(j))
            .collect()
    }

    /// State of obstacle `j` from its path, exact in f64 ([`BodyState::ZERO`] if out of range).
    pub fn obstacle_state(&self, j: usize) -> BodyState {
        let Some(o) = self.obstacles.get(j) else {
            return BodyState::ZERO;
        };
        BodyState {
            position_m: o.path.position_m(),
            velocity_mps: o.path.velocity_mps(),
            yaw_rad: 0.0,
            yaw_rate_radps: 0.0,
        }
    }

    /// Set robot `i`'s velocity and yaw rate (initial conditions, tests). Ignored if out of range.
    pub fn set_robot_velocity(
        &mut self,
        i: usize,
        velocity_mps: &Vector3<f64>,
        yaw_rate_radps: f64,
    ) {
        if let Some(rb) = self
            .robots
            .get(i)
            .and_then(|r| self.phys.bodies.get_mut(r.body))
        {
            rb.set_linvel(to_glam(velocity_mps), true);
            rb.set_angvel(GVec::new(0.0, 0.0, yaw_rate_radps as f32), true);
        }
    }

    /// Put robot `i` at `position_m` (initial conditions, tests) and measure every pair there.
    /// Ignored if out of range.
    pub fn set_robot_position(&mut self, i: usize, position_m: &Vector3<f64>) {
        if let Some(rb) = self
            .robots
            .get(i)
            .and_then(|r| self.phys.bodies.get_mut(r.body))
        {
            rb.set_translation(to_glam(position_m), true);
            self.phys.detect_collisions(&(), &());
            self.measure_pairs();
        }
    }

    /// The pair samples of the last step (or of the initial poses before any step).
    ///
    /// Order: robot–robot pairs (a < b, lexicographic), then robot–obstacle pairs (robot-major),
    /// then robot–wall pairs (robot-major, walls in [`WALL_NAMES`] order). A world of more than
    /// [`ALL_PAIRS_MAX`] pairs has only its near robot–robot and robot–obstacle pairs here
    /// ([`PAIR_RANGE_M`]); every robot–wall pair is always measured.
    pub fn pair_samples(&self) -> &[PairSample] {
        &self.samples
    }

    /// Index in [`Self::pair_samples`] of robots `a` and `b` (any order, a ≠ b); `None` when
    /// the pair was not measured (out of range, or beyond [`PAIR_RANGE_M`] in a large world).
    pub fn robot_pair_index(&self, a: usize, b: usize) -> Option<usize> {
        (a != b).then(|| self.sample_index(PairKind::RobotRobot, a.min(b), a.max(b)))?
    }

    /// Index in [`Self::pair_samples`] of robot `a` and obstacle `b` (`None`: not measured).
    pub fn robot_obstacle_index(&self, a: usize, b: usize) -> Option<usize> {
        self.sample_index(PairKind::RobotObstacle, a, b)
    }

    /// Index in [`Self::pair_samples`] of robot `a` and wall `w` (`None`: no such wall).
    pub fn robot_wall_index(&self, a: usize, w: usize) -> Option<usize> {
        self.sample_index(PairKind::RobotWall, a, w)
    }

    /// The samples are sorted by (kind, a, b): a binary search finds a pair.
    fn sample_index(&self, kind: PairKind, a: usize, b: usize) -> Option<usize> {
        let key = (kind.rank(), a, b);
        self.samples
            .binary_search_by(|s| (s.kind.rank(), s.a, s.b).cmp(&key))
            .ok()
    }

    /// True when this world measures only its near pairs ([`PAIR_RANGE_M`]).
    pub fn measures_near_pairs_only(&self) -> bool {
        let (n, m) = (self.robots.len(), self.obstacles.len());
        n * n.saturating_sub(1) / 2 + n * m > ALL_PAIRS_MAX
    }

    /// The robot–robot (a < b) and robot–obstacle pairs to measure this step, each list sorted:
    /// all of them in a small world, else those whose near-pair boxes overlap (parry's BVH, over
    /// the candidates of [`PairCandidates`]).
    /// Each robot's and obstacle's near-pair box: its collider's box merged with its avoidance
    /// ball, grown by half of [`PAIR_RANGE_M`].
    fn near_pair_boxes(&self) -> (Vec<Aabb>, Vec<Aabb>) {
        let cols = &self.phys.colliders;
        let grown = |c: ColliderHandle, avoidance_radius_m: f64| {
            cols.get(c).map_or(Aabb::new_invalid(), |k| {
                let ball = Aabb::from_half_extents(
                    k.translation(),
                    GVec::splat(avoidance_radius_m as f32),
                );
                k.compute_aabb()
                    .merged(&ball)
                    .loosened(0.5 * PAIR_RANGE_M as f32)
            })
        };
        let robot_boxes = self
            .robots
            .iter()
            .map(|r| grown(r.collider, r.avoidance_radius_m))
            .collect();
        let obstacle_boxes = self
            .obstacles
            .iter()
            .map(|o| grown(o.collider, o.avoidance_radius_m))
            .collect();
        (robot_boxes, obstacle_boxes)
    }

    fn pairs_to_measure(&mut self) -> (Vec<BodyPair>, Vec<BodyPair>) {
        let (n, m) = (self.robots.len(), self.obstacles.len());
        if !self.measures_near_pairs_only() {
            let rr = (0..n)
                .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
                .collect();
            let ro = (0..n).flat_map(|i| (0..m).map(move |j| (i, j))).collect();
            return (rr, ro);
        }
        let (robot_boxes, obstacle_boxes) = self.near_pair_boxes();
        if !self.candidates.covers(&robot_boxes, &obstacle_boxes) {
            let builds = self.candidates.builds + 1;
            self.candidates = PairCandidates::build(&robot_boxes, &obstacle_boxes, builds);
        }
        // The pairs whose current boxes overlap: exactly those a BVH of the current boxes finds.
        let c = &self.candidates;
        let rr = c
            .robot_pairs
            .iter()
            .copied()
            .filter(|&(i, j)| robot_boxes[i].intersects(&robot_boxes[j]))
            .collect();
        let ro = c
            .obstacle_pairs
            .iter()
            .copied()
            .filter(|&(i, j)| robot_boxes[i].intersects(&obstacle_boxes[j]))
            .collect();
        (rr, ro)
    }

    /// One physics step from `t0_s` to `t1_s` (the run's clock; `t1_s − t0_s` is the physics
    /// step): `wrenches[i]` = (world force N, yaw torque N m) for robot i (after actuation),
    /// `currents[i]` = water velocity at robot i (m/s). Missing entries count as zero,
    /// non-finite components as zero. Moves the obstacles, steps rapier, then measures every pair
    /// with parry and returns the samples (order: [`Self::pair_samples`]).
    pub fn step(
        &mut self,
        t0_s: f64,
        t1_s: f64,
        wrenches: &[(Vector3<f64>, f64)],
        currents: &[Vector3<f64>],
    ) -> &[PairSample] {
        let dt = self.dt_s;
        let clean = |v: f64| if v.is_finite() { v } else { 0.0 };
        for (i, robot) in self.robots.iter().enumerate() {
            let Some(rb) = self.phys.bodies.get_mut(robot.body) else {
                continue;
            };
            let (force_w, torque) = wrenches
                .get(i)
                .map_or((Vector3::zeros(), 0.0), |(f, t)| (f.map(clean), clean(*t)));
            let current_w = currents.get(i).map_or(Vector3::zeros(), |c| c.map(clean));
            let yaw = yaw_of(rb.rotation());
            let v_w = from_glam(rb.linvel());
            let r = f64::from(rb.angvel().z);
            let h = &robot.hydro;

            // Body frame: rotate world vectors by −yaw.
            let v_b = rotate_z(&v_w, -yaw);
            let c_b = rotate_z(&current_w, -yaw);
            let f_b = rotate_z(&force_w, -yaw) + Vector3::new(0.0, 0.0, h.net_buoyancy_n());
            let mut total_b = f_b + h.implicit_damping_body_n(&v_b, &c_b, &f_b, dt);
            total_b.z *= robot.z_force_scale;
            let total_torque = torque + h.implicit_yaw_damping_nm(r, torque, dt);

            rb.reset_forces(false);
            rb.reset_torques(false);
            rb.add_force(to_glam(&rotate_z(&total_b, yaw)), true);
            rb.add_torque(GVec::new(0.0, 0.0, total_torque as f32), true);
        }
        for o in &mut self.obstacles {
            let jumped = o.path.advance(t0_s, t1_s);
            let target = to_glam(&o.path.position_m());
            if let Some(rb) = self.phys.bodies.get_mut(o.body) {
                if jumped {
                    rb.set_position(Pose::from_translation(target), true);
                } else {
                    rb.set_next_kinematic_translation(target);
                }
            }
        }
        self.phys.step();
        self.measure_pairs();
        &self.samples
    }

    fn measure_pairs(&mut self) {
        let (robot_pairs, obstacle_pairs) = self.pairs_to_measure();
        self.samples.clear();
        let n = self.robots.len();
        let closed_form = self.measures_near_pairs_only();
        let cols = &self.phys.colliders;
        let narrow = &self.phys.narrow_phase;
        let push = |a: usize,
                    b: usize,
                    kind: PairKind,
                    c1: ColliderHandle,
                    c2: ColliderHandle,
                    centre: f64,
                    approx: f64,
                    samples: &mut Vec<PairSample>| {
            let (Some(k1), Some(k2)) = (cols.get(c1), cols.get(c2)) else {
                return;
            };
            let balls = k1.shape().as_ball().is_some() && k2.shape().as_ball().is_some();
            let (surface, touching) = if closed_form && balls && approx > BALLS_APART_M {
                // Two balls well apart: `approx` is their surface distance, in f64 (parry's
                // is f32); rapier's impulse is still asked below.
                (approx, false)
            } else {
                measure(k1.position(), k1.shape(), k2.position(), k2.shape())
                    .unwrap_or((approx, approx <= TOUCH_TOLERANCE_M))
            };
            let impulse = narrow
                .contact_pair(c1, c2)
                .map_or(0.0, |p| f64::from(p.total_impulse_magnitude()));
            samples.push(PairSample {
                a,
                b,
                kind,
                centre_distance_m: centre,
                surface_distance_m: surface,
                touching: touching || impulse > 0.0,
                contact_impulse_ns: impulse,
            });
        };
        let centre = |c: ColliderHandle| {
            cols.get(c)
                .map_or(Vector3::zeros(), |k| from_glam(k.translation()))
        };
        let radius = |c: ColliderHandle| {
            cols.get(c)
                .and_then(|k| k.shape().as_ball().map(|b| f64::from(b.radius)))
                .unwrap_or(0.0)
        };
        let mut samples = std::mem::take(&mut self.samples);
        for (i, j) in robot_pairs {
            let (ci, cj) = (self.robots[i].collider, self.robots[j].collider);
            let d = (centre(ci) - centre(cj)).norm();
            let approx = d - radius(ci) - radius(cj);
            push(i, j, PairKind::RobotRobot, ci, cj, d, approx, &mut samples);
        }
        for (i, j) in obstacle_pairs {
            let (ci, cj) = (self.robots[i].collider, self.obstacles[j].collider);
            let d = (centre(ci) - centre(cj)).norm();
            let approx = d - radius(ci) - radius(cj);
            push(
                i,
                j,
                PairKind::RobotObstacle,
                ci,
                cj,
                d,
                approx,
                &mut samples,
            );
        }
        for i in 0..n {
            for (w, wall) in self.walls.iter().enumerate() {
                let ci = self.robots[i].collider;
                let d = (centre(ci) - wall.point).dot(&wall.normal);
                let approx = d - radius(ci);
                push(
                    i,
                    w,
                    PairKind::RobotWall,
                    ci,
                    wall.collider,
                    d,
                    approx,
                    &mut samples,
                );
            }
        }
        self.samples = samples;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(toml_text: &str) -> Model {
        Model::from_toml(toml_text, "t.toml", &[]).unwrap()
    }

    #[test]
    fn free_body_velocity_update_is_exact() {
        // With no damping, rapier must give v + dt F / m exactly (to f32), which the implicit
        // damping relies on.
        let s = model(
            r#"
            name = "t"
            duration_s = 1.0
            pool = { kind = "open" }
            [[robots]]
            start_m = [0.0, 0.0, -0.5]
            plant = { linear_damping_nspm = [0.0, 0.0, 0.0], quadratic_damping_ns2pm2 = [0.0, 0.0, 0.0], yaw_linear_damping_nms = 0.0, yaw_quadratic_damping_nms2 = 0.0, added_mass_kg = [3.5, 3.5, 1.5] }
            "#,
        );
        let mut w = World::new(&s);
        for k in 0..200 {
            let t = k as f64 * 0.005;
            w.step(t, t + 0.005, &[(Vector3::new(1.0, -0.5, 0.8), 0.01)], &[]);
        }
        let st = w.robot_state(0);
        assert!(
            (st.velocity_mps.x - 0.1).abs() < 1e-5,
            "{}",
            st.velocity_mps.x
        );
        assert!((st.velocity_mps.y + 0.05).abs() < 1e-5);
        assert!(
            (st.velocity_mps.z - 0.1).abs() < 1e-5,
            "z uses m + m_a,z = 8 kg"
        );
        assert!(
            (st.yaw_rate_radps - 0.01 / 0.06).abs() < 1e-4,
            "{}",
            st.yaw_rate_radps
        );
    }

    #[test]
    fn near_pair_candidates_find_exactly_the_overlapping_boxes() {
        // 12 robots (66 pairs > ALL_PAIRS_MAX) on a 0.6 m grid pushed about, and two obstacles
        // sweeping through them: every step, the cached candidates give exactly the pairs whose
        // boxes overlap now (all pairs tested), with the cache both kept and rebuilt.
        let mut text = String::from(
            "name = \"t\"\nduration_s = 10.0\npool = { kind = \"open\" }\n\
             [[obstacles]]\nradius_m = 0.1\npath = { start_m = [-2.0, 0.3, -0.5], end_m = [4.0, 0.3, -0.5], speed_mps = 0.6 }\n\
             [[obstacles]]\nradius_m = 0.2\nshape = \"cylinder\"\npath = { start_m = [1.0, -3.0, -0.5], end_m = [1.0, 4.0, -0.5], speed_mps = 0.4 }\n",
        );
        for k in 0..12 {
            let (x, y) = ((k % 4) as f64 * 0.6, (k / 4) as f64 * 0.6);
            text.push_str(&format!("[[robots]]\nstart_m = [{x}, {y}, -0.5]\n"));
        }
        let s = model(&text);
        let mut w = World::new(&s);
        assert!(w.measures_near_pairs_only());
        let mut state = 3u64;
        let mut draw = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let (mut seen_rr, mut seen_ro) = (0, 0);
        for k in 0..1500 {
            let t = k as f64 * 0.005;
            let wrenches: Vec<_> = (0..12)
                .map(|_| (Vector3::new(3.0 * draw(), 3.0 * draw(), 0.0), 0.0))
                .collect();
            w.step(t, t + 0.005, &wrenches, &[]);
            let (rb, ob) = w.near_pair_boxes();
            let mut rr = Vec::new();
            let mut ro = Vec::new();
            for i in 0..rb.len() {
                for j in i + 1..rb.len() {
                    if rb[i].intersects(&rb[j]) {
                        rr.push((i, j));
                    }
                }
                for (j, o) in ob.iter().enumerate() {
                    if rb[i].intersects(o) {
                        ro.push((i, j));
                    }
                }
            }
            seen_rr += rr.len();
            seen_ro += ro.len();
            assert_eq!(w.pairs_to_measure(), (rr, ro), "step {k}");
        }
        assert!(seen_rr > 0 && seen_ro > 0, "{seen_rr} {seen_ro}");
        let builds = w.candidates.builds;
        // 1500 steps × 2 calls: rebuilt now and then, kept most of the time.
        assert!(builds > 3 && builds < 1500, "{builds} rebuilds");
    }

    #[test]
    fn pair_indices_follow_the_documented_order() {
        let s = model(
            r#"
            name = "t"
            duration_s = 1.0
            [[robots]]
            start_m = [0.5, 0.5, -0.5]
            [[robots]]
            start_m = [1.5, 0.5, -0.5]
            [[robots]]
            start_m = [2.5, 0.5, -0.5]
            [[obstacles]]
            radius_m = 0.1
            path = { start_m = [1.0, 1.5, -0.5], end_m = [2.0, 1.5, -0.5], speed_mps = 0.1 }
            [[obstacles]]
            radius_m = 0.1
            shape = "cylinder"
            path = { start_m = [1.0, 1.8, -0.5], end_m = [2.0, 1.8, -0.5], speed_mps = 0.1 }
            "#,
        );
        let w = World::new(&s);
        let samples = w.pair_samples();
        assert_eq!(samples.len(), 3 + 6 + 15);
        for a in 0..3 {
            for b in 0..3 {
                if a != b {
                    let p = samples[w.robot_pair_index(a, b).unwrap()];
                    assert_eq!(
                        (p.kind, p.a, p.b),
                        (PairKind::RobotRobot, a.min(b), a.max(b))
                    );
                }
            }
            for b in 0..2 {
                let p = samples[w.robot_obstacle_index(a, b).unwrap()];
                assert_eq!((p.kind, p.a, p.b), (PairKind::RobotObstacle, a, b));
            }
            for b in 0..5 {
                let p = samples[w.robot_wall_index(a, b).unwrap()];
                assert_eq!((p.kind, p.a, p.b), (PairKind::RobotWall, a, b));
            }
        }
        // Robot 0 (centre y = 0.5, r = 0.15) to the south wall.
        let p = samples[w.robot_wall_index(0, 3).unwrap()];
        assert!((p.centre_distance_m - 0.5).abs() < 1e-6);
        assert!((p.surface_distance_m - 0.35).abs() < 1e-5);
        // Robot 0 to the vertical cylinder (r 0.1) at (1.0, 1.8): horizontal gap.
        let p = samples[w.robot_obstacle_index(0, 1).unwrap()];
        let d = (0.5f64 * 0.5 + 1.3 * 1.3).sqrt();
        assert!((p.surface_distance_m - (d - 0.25)).abs() < 1e-4, "{p:?}");
    }
}
