//! Scenario files: the immutable description of a whole run (the *model*, in MuJoCo's sense).
//!
//! A scenario is TOML. Every field has a unit in its name where it has one and a documented
//! default; `scenarios/README.md` is the reference. Loading goes through [`load_scenario`] /
//! [`load_scenario_str`], which parse, apply `--set` overrides, and validate; a [`Scenario`]
//! that exists has passed validation.

mod assert_cfg;
pub mod bounds;
mod camera_cfg;
mod controller_cfg;
mod currents_cfg;
mod load;
mod reach;
mod sensing_cfg;
mod validate;

pub use assert_cfg::{AssertConfig, AssertOverride};
pub use camera_cfg::{CameraConfig, FrameRenderer};
pub use controller_cfg::{
    AmpcWeightAxes, ControllerConfig, ControllerKind, OffsetFree, QpForm, QpSolverKind, VoForm,
    VoThresholdMeasure,
};
pub use currents_cfg::{
    CirculationConfig, CurrentsConfig, GaussMarkovConfig, GustsConfig, SteadyConfig, WakesConfig,
    MAX_CIRCULATION_MODE,
};
pub use load::{
    load_scenario, load_scenario_str, load_scenario_str_with_warnings, load_scenario_with_warnings,
    resolved_toml, IssueOrigin, Override, ScenarioError, ScenarioIssue, Severity,
};
pub use reach::warnings;
pub use sensing_cfg::{
    FilterConfig, NoiseConfig, TrackerConfig, MARKER_PALETTE_RGB, MIN_MEASUREMENT_SIGMA,
};
pub use validate::{validate, FieldIssue};

use serde::{Deserialize, Serialize};

/// A whole run, as read from a scenario file and validated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Scenario name; names the default output folder `runs/<name>/`.
    pub name: String,
    /// Free text shown in reports.
    #[serde(default)]
    pub description: String,
    /// Seed of every random process in the run (currents, obstacle speeds, noise, RS-AMPC).
    #[serde(default)]
    pub seed: u64,
    /// Simulated duration, s.
    pub duration_s: f64,
    /// Physics step, s (default 0.005: chosen against the closed forms, see `world`).
    #[serde(default = "default_physics_dt_s")]
    pub physics_dt_s: f64,
    /// Control period T, s; a whole multiple of `physics_dt_s` (default 0.1).
    #[serde(default = "default_control_period_s")]
    pub control_period_s: f64,
    /// The pool, or open water.
    #[serde(default)]
    pub pool: PoolConfig,
    /// The robots (at least one).
    pub robots: Vec<RobotConfig>,
    /// Moving obstacles.
    #[serde(default)]
    pub obstacles: Vec<ObstacleConfig>,
    /// Virtual-structure formation (eq 7–8); members track it instead of their own references.
    #[serde(default)]
    pub formation: Option<FormationConfig>,
    /// Disturbance currents (SPEC §3); all off by default.
    #[serde(default)]
    pub currents: CurrentsConfig,
    /// The controller every robot runs.
    #[serde(default)]
    pub controller: ControllerConfig,
    /// What the controller sees.
    #[serde(default)]
    pub sensing: SensingConfig,
    /// What a run writes.
    #[serde(default)]
    pub outputs: OutputsConfig,
    /// Named variants, each the base scenario with field overrides; `shoal run` runs them all.
    #[serde(default)]
    pub variants: Vec<VariantConfig>,
    /// Limits `shoal check` holds the run to (`shoal run` ignores them).
    #[serde(default)]
    pub assert: AssertConfig,
}

/// A named variant: the base scenario with `set` applied (keys are `--set` paths).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariantConfig {
    /// Variant name; its outputs go to `DIR/<name>/`.
    pub name: String,
    /// Field overrides, `"controller.kind" = "mpc"`.
    #[serde(default)]
    pub set: std::collections::BTreeMap<String, toml::Value>,
}

fn default_physics_dt_s() -> f64 {
    0.005
}
fn default_control_period_s() -> f64 {
    0.1
}

/// Pool or open water.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PoolKind {
    /// A rectangular pool: floor at z = -depth, walls at x = 0, x = length, y = 0, y = width.
    #[default]
    Pool,
    /// No walls and no floor (the paper's simulations).
    Open,
}

/// The pool's geometry (SPEC §1: origin at the south-west floor corner in plan, surface z = 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoolConfig {
    /// `pool` (default) or `open`.
    #[serde(default)]
    pub kind: PoolKind,
    /// Length along x, m (default 3.3).
    #[serde(default = "default_pool_length_m")]
    pub length_m: f64,
    /// Width along y, m (default 2.2).
    #[serde(default = "default_pool_width_m")]
    pub width_m: f64,
    /// Water depth, m (default 1.0).
    #[serde(default = "default_pool_depth_m")]
    pub depth_m: f64,
}

fn default_pool_length_m() -> f64 {
    3.3
}
fn default_pool_width_m() -> f64 {
    2.2
}
fn default_pool_depth_m() -> f64 {
    1.0
}

impl Default for PoolConfig {
    fn default() -> Self {
        Self {
            kind: PoolKind::Pool,
            length_m: default_pool_length_m(),
            width_m: default_pool_width_m(),
            depth_m: default_pool_depth_m(),
        }
    }
}

impl PoolConfig {
    /// The pool's walls, or `None` for open water.
    pub fn bounds(&self) -> Option<PoolBounds> {
        match self.kind {
            PoolKind::Pool => Some(PoolBounds {
                length_m: self.length_m,
                width_m: self.width_m,
                depth_m: self.depth_m,
            }),
            PoolKind::Open => None,
        }
    }
}

/// The water volume of a pool: 0 ≤ x ≤ length, 0 ≤ y ≤ width, −depth ≤ z ≤ 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoolBounds {
    /// Length along x, m.
    pub length_m: f64,
    /// Width along y, m.
    pub width_m: f64,
    /// Depth, m.
    pub depth_m: f64,
}

/// One robot (USR).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// Identifier used in every output (default `robot-<n>`, 1-based).
    #[serde(default)]
    pub id: Option<String>,
    /// Start position in the world frame, m.
    pub start_m: [f64; 3],
    /// Start yaw about +z, rad (default 0).
    #[serde(default)]
    pub yaw_rad: f64,
    /// The robot's own reference (used by the `pd` controller and when no formation is set).
    #[serde(default)]
    pub reference: ReferenceConfig,
    /// Plant parameters (SPEC §2 defaults).
    #[serde(default)]
    pub plant: PlantConfig,
    /// How commands become forces.
    #[serde(default)]
    pub actuation: ActuationConfig,
}

/// Kind of a robot's own reference.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceKind {
    /// Stay at the start position.
    #[default]
    Hold,
    /// From the start to `end_m` at `speed_mps`, then hold the end.
    Line,
    /// From the start through `points_m` at `speed_mps`, then hold the last point.
    Waypoints,
}

/// A robot's own reference trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ReferenceConfig {
    /// `hold` (default), `line` or `waypoints`.
    #[serde(default)]
    pub kind: ReferenceKind,
    /// End point for `line`, m.
    #[serde(default)]
    pub end_m: Option<[f64; 3]>,
    /// Points for `waypoints`, m.
    #[serde(default)]
    pub points_m: Vec<[f64; 3]>,
    /// Speed along the path, m/s (required for `line` and `waypoints`).
    #[serde(default)]
    pub speed_mps: Option<f64>,
    /// Distance to the final point under which the goal counts as reached, m (default 0.05).
    #[serde(default)]
    pub goal_tolerance_m: Option<f64>,
}

/// Plant parameters of one robot (SPEC §2). Vectors are (x, y, z) in the body frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    /// Dry mass m, kg (6.5).
    pub mass_kg: f64,
    /// Added mass m_a per axis, kg (3.5 each). x and y must be equal (the shell is axisymmetric).
    pub added_mass_kg: [f64; 3],
    /// Yaw inertia I_z, kg m² (0.06).
    pub yaw_inertia_kgm2: f64,
    /// Linear damping D_l per axis, N s/m (2, 2, 3).
    pub linear_damping_nspm: [f64; 3],
    /// Linear yaw damping, N m s (0.05).
    pub yaw_linear_damping_nms: f64,
    /// Quadratic damping D_nl per axis, N s²/m² (18, 18, 30).
    pub quadratic_damping_ns2pm2: [f64; 3],
    /// Quadratic yaw damping, N m s² (0.02).
    pub yaw_quadratic_damping_nms2: f64,
    /// Buoyancy minus weight, N (0: neutral).
    pub buoyancy_offset_n: f64,
    /// Radius of the collision ball, m (0.15).
    pub collision_radius_m: f64,
    /// Avoidance radius r_rob used by the VO and the clearance metric, m (0.30).
    pub avoidance_radius_m: f64,
}

impl Default for PlantConfig {
    fn default() -> Self {
        Self {
            mass_kg: 6.5,
            added_mass_kg: [3.5, 3.5, 3.5],
            yaw_inertia_kgm2: 0.06,
            linear_damping_nspm: [2.0, 2.0, 3.0],
            yaw_linear_damping_nms: 0.05,
            quadratic_damping_ns2pm2: [18.0, 18.0, 30.0],
            yaw_quadratic_damping_nms2: 0.02,
            buoyancy_offset_n: 0.0,
            collision_radius_m: 0.15,
            avoidance_radius_m: 0.30,
        }
    }
}

/// Kind of a formation centre trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CenterKind {
    /// Eq 34: x = x0 + speed·t, y = y0 + amplitude·sin(rate·t), z = z0.
    #[default]
    Sine,
    /// From `start_m` to `end_m` at `speed_mps`.
    Line,
    /// From `start_m` through `points_m` at `speed_mps`.
    Waypoints,
}

/// The virtual structure's centre trajectory P_VS(t).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CenterConfig {
    /// `sine` (default, eq 34), `line` or `waypoints`.
    #[serde(default)]
    pub kind: CenterKind,
    /// Position at t = 0, m.
    pub start_m: [f64; 3],
    /// End point for `line`, m.
    #[serde(default)]
    pub end_m: Option<[f64; 3]>,
    /// Points after the start for `waypoints`, m.
    #[serde(default)]
    pub points_m: Vec<[f64; 3]>,
    /// Speed: along x for `sine` (eq 34: 0.1), along the path otherwise, m/s.
    pub speed_mps: f64,
    /// `sine`: amplitude of the y oscillation, m (1.0).
    #[serde(default = "default_amplitude_m")]
    pub amplitude_m: f64,
    /// `sine`: angular rate of the oscillation, rad/s (0.1).
    #[serde(default = "default_angular_rate_radps")]
    pub angular_rate_radps: f64,
    /// `sine`: time the centre stops, s (default: the run's duration).
    #[serde(default)]
    pub duration_s: Option<f64>,
}

fn default_amplitude_m() -> f64 {
    1.0
}
fn default_angular_rate_radps() -> f64 {
    0.1
}

/// Shape of a formation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum FormationShape {
    /// An equilateral triangle of side `side_m` about the centre, apex ahead (+Y_F).
    #[default]
    Triangle,
    /// Explicit offsets P_Fi in the formation frame (X_F right, Y_F ahead, z up), m.
    Offsets,
}

/// A virtual-structure formation (§2.3, eq 7–8).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FormationConfig {
    /// The centre trajectory.
    pub center: CenterConfig,
    /// `triangle` (default) or `offsets`.
    #[serde(default)]
    pub shape: FormationShape,
    /// Triangle side D_VS, m (default 1.0).
    #[serde(default)]
    pub side_m: Option<f64>,
    /// Offsets for `offsets`, one per member, m.
    #[serde(default)]
    pub offsets_m: Vec<[f64; 3]>,
    /// Robot indices (0-based) that are members, in offset order (default: all robots).
    #[serde(default)]
    pub members: Option<Vec<usize>>,
    /// Rotate the offsets with the centre's heading, eq 7 (default true).
    #[serde(default = "default_true")]
    pub rotate_with_heading: bool,
}

fn default_true() -> bool {
    true
}

/// Kind of actuation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ActuationKind {
    /// The commanded body force and yaw torque, saturated, through a first-order lag.
    #[default]
    Direct,
    /// Four water-jets in an X (SPEC §2): base thrust plus bounded per-jet increments.
    XJets,
}

/// Actuation parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActuationConfig {
    /// `direct` (default) or `x_jets`.
    pub kind: ActuationKind,
    /// First-order thrust lag time constant, s (0.1; 0 means none).
    pub lag_s: f64,
    /// `direct`: lower force bound per world axis, N (−1.5 each).
    pub force_min_n: [f64; 3],
    /// `direct`: upper force bound per world axis, N (1.5 each).
    pub force_max_n: [f64; 3],
    /// `direct`: yaw torque bound (symmetric), N m (0.2).
    pub torque_max_nm: f64,
    /// `x_jets`: base thrust of every jet, N (1.7).
    pub base_thrust_n: f64,
    /// `x_jets`: how far each jet may move from its base thrust, N (0.4).
    pub jet_bound_n: f64,
    /// `x_jets`: distance of each jet from the centre, m (0.15).
    pub jet_arm_m: f64,
    /// `x_jets`: angle of each jet's thrust away from the inward radial, deg (15; alternating
    /// sense, see `actuation`: 0° gives no yaw authority and 45° no sway authority).
    pub jet_cant_deg: f64,
    /// `x_jets`: how far the legs may tilt all four jets out of the horizontal plane together,
    /// deg (10; the vertical force is the jets' total thrust times the tilt's sine; 0 gives no
    /// vertical authority).
    pub jet_tilt_max_deg: f64,
}

impl Default for ActuationConfig {
    fn default() -> Self {
        Self {
            kind: ActuationKind::Direct,
            lag_s: 0.1,
            force_min_n: [-1.5, -1.5, -1.5],
            force_max_n: [1.5, 1.5, 1.5],
            torque_max_nm: 0.2,
            base_thrust_n: 1.7,
            jet_bound_n: 0.4,
            jet_arm_m: 0.15,
            jet_cant_deg: 15.0,
            jet_tilt_max_deg: 10.0,
        }
    }
}

/// Shape of an obstacle's collider.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ObstacleShape {
    /// A ball of `radius_m`.
    #[default]
    Ball,
    /// A vertical cylinder of `radius_m` and `height_m`, centred on its path.
    Cylinder,
}

/// A moving obstacle: a kinematic body following a path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleConfig {
    /// Identifier (default `obstacle-<n>`, 1-based).
    #[serde(default)]
    pub id: Option<String>,
    /// `ball` (default) or `cylinder`.
    #[serde(default)]
    pub shape: ObstacleShape,
    /// Collider radius, m.
    pub radius_m: f64,
    /// Cylinder height, m (default 0.3).
    #[serde(default)]
    pub height_m: Option<f64>,
    /// Avoidance radius r_obs, m (default: `radius_m`).
    #[serde(default)]
    pub avoidance_radius_m: Option<f64>,
    /// The path it follows.
    pub path: PathConfig,
}

/// Kind of an obstacle path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PathKind {
    /// From `start_m` to `end_m`.
    #[default]
    Line,
    /// From `start_m` through `points_m`.
    Waypoints,
}

/// What an obstacle does at the end of its path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PathEnd {
    /// Stop at the end (default).
    #[default]
    Stop,
    /// Turn round and go back, forever.
    Bounce,
    /// Jump back to the start (waypoints: close the loop).
    Loop,
}

/// An obstacle's path and speed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathConfig {
    /// `line` (default) or `waypoints`.
    #[serde(default)]
    pub kind: PathKind,
    /// Start point, m.
    pub start_m: [f64; 3],
    /// End point for `line`, m.
    #[serde(default)]
    pub end_m: Option<[f64; 3]>,
    /// Points after the start for `waypoints`, m.
    #[serde(default)]
    pub points_m: Vec<[f64; 3]>,
    /// Nominal speed, m/s.
    pub speed_mps: f64,
    /// Optional seeded speed variation: the speed wanders uniformly in [min, max], m/s.
    #[serde(default)]
    pub speed_range_mps: Option<[f64; 2]>,
    /// Time between new speed targets when `speed_range_mps` is set, s (default 2).
    #[serde(default)]
    pub speed_change_period_s: Option<f64>,
    /// Time before it starts moving, s (default 0).
    #[serde(default)]
    pub start_delay_s: f64,
    /// `stop` (default), `bounce` or `loop`.
    #[serde(default)]
    pub at_end: PathEnd,
}

/// Sensing mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SensingMode {
    /// The controller sees ground truth.
    #[default]
    Truth,
    /// Ground truth with sensor noise and latency (no renderer needed).
    Noisy,
    /// The whole UAV camera loop: render, track, filter.
    Camera,
}

impl SensingMode {
    /// The mode as a scenario file spells it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Truth => "truth",
            Self::Noisy => "noisy",
            Self::Camera => "camera",
        }
    }
}

/// What the controller sees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SensingConfig {
    /// `truth` (default), `noisy` or `camera`.
    #[serde(default)]
    pub mode: SensingMode,
    /// The overhead camera (used by `camera` mode and `shoal frames`).
    #[serde(default)]
    pub camera: CameraConfig,
    /// Sensor noise and latency (`noisy` mode; the pressure sensor and IMU in `camera` mode).
    #[serde(default)]
    pub noise: NoiseConfig,
    /// The vision tracker of `camera` mode.
    #[serde(default)]
    pub tracker: TrackerConfig,
    /// The Kalman filter (Appendix A) of `camera` mode.
    #[serde(default)]
    pub filter: FilterConfig,
}

/// What a run writes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputsConfig {
    /// Write `trajectory.csv` (default true).
    pub trajectory: bool,
    /// Write a trajectory row every this many control steps (default 1).
    pub trajectory_every: u32,
    /// Write every k-th camera frame with its labels into `frames/` (default: none); the
    /// command line's `--frames-every` overrides it.
    pub frames_every: Option<u32>,
}

impl Default for OutputsConfig {
    fn default() -> Self {
        Self {
            trajectory: true,
            trajectory_every: 1,
            frames_every: None,
        }
    }
}

impl Scenario {
    /// The id of robot `index` (0-based): its `id` or `robot-<index+1>`.
    pub fn robot_id(&self, index: usize) -> String {
        self.robots
            .get(index)
            .and_then(|r| r.id.clone())
            .unwrap_or_else(|| format!("robot-{}", index + 1))
    }

    /// The id of obstacle `index` (0-based): its `id` or `obstacle-<index+1>`.
    pub fn obstacle_id(&self, index: usize) -> String {
        self.obstacles
            .get(index)
            .and_then(|o| o.id.clone())
            .unwrap_or_else(|| format!("obstacle-{}", index + 1))
    }

    /// A seed for random stream `stream`, item `index`, derived from the scenario seed
    /// (SplitMix64 finaliser: distinct, well-mixed seeds for every robot and purpose).
    pub fn derived_seed(&self, stream: u64, index: u64) -> u64 {
        crate::math::splitmix64_mix(
            self.seed
                .wrapping_add(stream.wrapping_mul(crate::math::GOLDEN_GAMMA))
                .wrapping_add(index.wrapping_add(1).wrapping_mul(0xD1B5_4A32_D192_ED03)),
        )
    }

    /// Physics steps per control period (validated to be a whole number ≥ 1).
    pub fn physics_steps_per_control(&self) -> u32 {
        (self.control_period_s / self.physics_dt_s).round().max(1.0) as u32
    }

    /// Number of control steps in the run.
    pub fn control_steps(&self) -> u64 {
        (self.duration_s / self.control_period_s).round().max(0.0) as u64
    }
}

impl ObstacleConfig {
    /// Avoidance radius: `avoidance_radius_m` or the collider radius.
    pub fn avoidance_radius(&self) -> f64 {
        self.avoidance_radius_m.unwrap_or(self.radius_m)
    }
}

impl Scenario {
    /// Variant `v` of this scenario: the base with `v.set` applied, validated, without variants.
    pub fn variant(&self, v: &VariantConfig) -> Result<Scenario, ScenarioError> {
        let origin = || IssueOrigin::Set {
            arg: format!("variants `{}`", v.name),
        };
        let invalid = |field: &str, message: String| ScenarioError::Invalid {
            issues: vec![ScenarioIssue {
                severity: Severity::Error,
                origin: origin(),
                field: field.to_string(),
                message,
            }],
        };
        let mut base = self.clone();
        base.variants.clear();
        let text = resolved_toml(&base).map_err(|e| invalid("(scenario)", e.to_string()))?;
        let overrides: Vec<Override> = v
            .set
            .iter()
            .map(|(path, value)| {
                Override::new(path, &value.to_string()).map_err(|m| invalid(path, m))
            })
            .collect::<Result<_, _>>()?;
        let mut s = load_scenario_str(&text, &format!("variant {}", v.name), &overrides)?;
        s.name = format!("{}-{}", self.name, v.name);
        Ok(s)
    }
}
