//! The model: a scenario compiled for running (MuJoCo's `mjModel`).
//!
//! A [`Model`] exists only after the loader has parsed a scenario, applied its overrides and
//! validated it ([`crate::scenario::validate`]): every field that reaches a `Model` holds, and
//! nothing downstream checks or clamps it again. Compiling resolves what the file leaves open —
//! default ids, obstacle shapes and heights, avoidance radii, goal tolerances, marker colours,
//! the physics and control step counts, the nominal camera — so that the stages of a step read
//! plain values. A `Model` is immutable and cheap to clone (it is shared, not copied); all that
//! changes during a run lives in the simulation's data ([`crate::sim::Data`]).

mod camera;

pub use camera::CameraModel;

use std::path::Path;
use std::sync::Arc;

use nalgebra::Vector3;
use sha2::{Digest, Sha256};

use crate::scenario::{
    load_scenario_str_with_warnings, load_scenario_with_warnings, resolved_toml, ActuationConfig,
    ControllerConfig, CurrentsConfig, IssueOrigin, ObstacleShape, Override, PathConfig,
    PlantConfig, PoolBounds, ReferenceConfig, Scenario, ScenarioError, ScenarioIssue,
    SensingConfig, SensingMode, Severity, VariantConfig,
};

/// Height of a cylinder obstacle whose `height_m` is not given, m (documented on the field).
pub const DEFAULT_CYLINDER_HEIGHT_M: f64 = 0.3;
/// Goal tolerance of a reference that gives none, m (documented on the field).
pub const DEFAULT_GOAL_TOLERANCE_M: f64 = 0.05;
/// Measurement noise the MPC's observer assumes of ground truth (position m, velocity m/s):
/// tiny, so that it passes the truth through (a zero would make its filter singular).
pub const TRUTH_OBSERVER_SIGMA: f64 = 1e-4;
/// Velocity noise the MPC's observer assumes of the camera loop's filtered estimates, m/s.
pub const CAMERA_OBSERVER_VELOCITY_SIGMA_MPS: f64 = 0.01;

/// A robot as the run sees it: id, start, plant, actuation and reference, defaults resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotModel {
    /// Its id (`id`, or `robot-<n>`, 1-based).
    pub id: String,
    /// Start position, m.
    pub start_m: Vector3<f64>,
    /// Start yaw, rad.
    pub yaw_rad: f64,
    /// Plant parameters.
    pub plant: PlantConfig,
    /// How its commands become forces.
    pub actuation: ActuationConfig,
    /// Its own reference (used when it is not a formation member).
    pub reference: ReferenceConfig,
    /// Distance to its final reference point under which the goal counts as reached, m.
    pub goal_tolerance_m: f64,
    /// The colour of its marker, as the camera paints and the tracker looks for it.
    pub marker_rgb: [u8; 3],
}

/// The collider of an obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObstacleGeometry {
    /// A ball.
    Ball {
        /// Radius, m.
        radius_m: f64,
    },
    /// A vertical cylinder centred on its path.
    Cylinder {
        /// Radius, m.
        radius_m: f64,
        /// Height, m.
        height_m: f64,
    },
}

impl ObstacleGeometry {
    /// Radius in plan, m.
    pub fn radius_m(&self) -> f64 {
        match *self {
            Self::Ball { radius_m } | Self::Cylinder { radius_m, .. } => radius_m,
        }
    }

    /// The height of a cylinder (`None` for a ball), m.
    pub fn height_m(&self) -> Option<f64> {
        match *self {
            Self::Ball { .. } => None,
            Self::Cylinder { height_m, .. } => Some(height_m),
        }
    }
}

/// An obstacle as the run sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleModel {
    /// Its id (`id`, or `obstacle-<n>`, 1-based).
    pub id: String,
    /// Its collider.
    pub geometry: ObstacleGeometry,
    /// Avoidance radius r_obs, m (`avoidance_radius_m`, or the collider radius).
    pub avoidance_radius_m: f64,
    /// Its path.
    pub path: PathConfig,
}

/// A scenario compiled for running: validated once, defaults resolved, immutable and shared.
#[derive(Debug, Clone)]
pub struct Model {
    inner: Arc<Inner>,
}

#[derive(Debug)]
struct Inner {
    scenario: Scenario,
    controller: ControllerConfig,
    warnings: Vec<ScenarioIssue>,
    source: String,
    resolved_toml: String,
    hash: String,
    robots: Vec<RobotModel>,
    obstacles: Vec<ObstacleModel>,
    pool: Option<PoolBounds>,
    camera: CameraModel,
    physics_steps_per_control: u32,
    control_steps: u64,
}

impl PartialEq for Model {
    /// Two models are equal when they compile the same resolved scenario.
    fn eq(&self, other: &Self) -> bool {
        self.inner.resolved_toml == other.inner.resolved_toml
    }
}

impl Model {
    /// Load the scenario file at `path` with `overrides` (`("sensing.mode", "truth")`: the
    /// command line's `--set`; `("seed", "5")` sets the seed) and compile it.
    pub fn load(
        path: impl AsRef<Path>,
        overrides: &[(&str, &str)],
    ) -> Result<Model, ScenarioError> {
        let overrides = Override::parse_pairs(overrides)?;
        Self::load_with(path.as_ref(), &overrides)
    }

    /// Load the scenario file at `path` with parsed `--set` overrides and compile it.
    pub fn load_with(path: &Path, overrides: &[Override]) -> Result<Model, ScenarioError> {
        let (scenario, warnings) = load_scenario_with_warnings(path, overrides)?;
        Ok(Self::compile(
            scenario,
            path.display().to_string(),
            warnings,
        ))
    }

    /// Load scenario TOML `text` (`file` names it in messages) with `overrides` and compile it.
    pub fn from_toml(
        text: &str,
        file: &str,
        overrides: &[Override],
    ) -> Result<Model, ScenarioError> {
        let (scenario, warnings) = load_scenario_str_with_warnings(text, file, overrides)?;
        Ok(Self::compile(scenario, file.to_string(), warnings))
    }

    /// Validate a scenario built in code and compile it. Its problems are located in its
    /// resolved TOML, named `source`.
    pub fn from_scenario(scenario: Scenario, source: &str) -> Result<Model, ScenarioError> {
        let text = resolved_toml(&scenario).map_err(|e| ScenarioError::Invalid {
            issues: vec![ScenarioIssue {
                severity: Severity::Error,
                origin: IssueOrigin::Set {
                    arg: source.to_string(),
                },
                field: "(scenario)".to_string(),
                message: format!("cannot be written as TOML: {e}"),
            }],
        })?;
        Self::from_toml(&text, source, &[])
    }

    /// Compile a scenario the loader has validated, with its located `warnings`.
    fn compile(scenario: Scenario, source: String, warnings: Vec<ScenarioIssue>) -> Model {
        let palette = &scenario.sensing.tracker.marker_palette_rgb;
        let robots = scenario
            .robots
            .iter()
            .enumerate()
            .map(|(i, r)| RobotModel {
                id: scenario.robot_id(i),
                start_m: Vector3::from(r.start_m),
                yaw_rad: r.yaw_rad,
                plant: r.plant.clone(),
                actuation: r.actuation.clone(),
                reference: r.reference.clone(),
                goal_tolerance_m: r
                    .reference
                    .goal_tolerance_m
                    .unwrap_or(DEFAULT_GOAL_TOLERANCE_M),
                marker_rgb: palette
                    .get(i % palette.len().max(1))
                    .copied()
                    .unwrap_or(crate::scenario::MARKER_PALETTE_RGB[i % 6]),
            })
            .collect();
        let obstacles = scenario
            .obstacles
            .iter()
            .enumerate()
            .map(|(j, o)| ObstacleModel {
                id: scenario.obstacle_id(j),
                geometry: match o.shape {
                    ObstacleShape::Ball => ObstacleGeometry::Ball {
                        radius_m: o.radius_m,
                    },
                    ObstacleShape::Cylinder => ObstacleGeometry::Cylinder {
                        radius_m: o.radius_m,
                        height_m: o.height_m.unwrap_or(DEFAULT_CYLINDER_HEIGHT_M),
                    },
                },
                avoidance_radius_m: o.avoidance_radius(),
                path: o.path.clone(),
            })
            .collect();
        let pool = scenario.pool.bounds();
        let camera = CameraModel::nominal(&scenario.sensing.camera, pool.as_ref());
        let controller = resolve_controller(
            &scenario.controller,
            &scenario.sensing,
            scenario.control_period_s,
        );
        // A validated scenario always serialises; an empty text only weakens the hash.
        let resolved_toml = resolved_toml(&scenario).unwrap_or_default();
        let hash = Sha256::digest(resolved_toml.as_bytes())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        Model {
            inner: Arc::new(Inner {
                physics_steps_per_control: scenario.physics_steps_per_control(),
                control_steps: scenario.control_steps(),
                robots,
                obstacles,
                pool,
                camera,
                resolved_toml,
                hash,
                source,
                controller,
                warnings,
                scenario,
            }),
        }
    }

    /// The resolved scenario this model was compiled from (what `scenario.toml` holds).
    pub fn scenario(&self) -> &Scenario {
        &self.inner.scenario
    }

    /// The scenario's located warnings ([`Severity::Warning`]): what runs, but probably not as
    /// meant (a camera that misses part of the pool, formation members inside the VO threshold).
    pub fn warnings(&self) -> &[ScenarioIssue] {
        &self.inner.warnings
    }

    /// Where the scenario came from (its file, as given to the loader).
    pub fn source(&self) -> &str {
        &self.inner.source
    }

    /// The resolved scenario as TOML: loading it gives back this model.
    pub fn resolved_toml(&self) -> &str {
        &self.inner.resolved_toml
    }

    /// SHA-256 of [`Model::resolved_toml`], hex: names the exact scenario a run used.
    pub fn hash(&self) -> &str {
        &self.inner.hash
    }

    /// The scenario's name.
    pub fn name(&self) -> &str {
        &self.inner.scenario.name
    }

    /// The seed of every random process of the run.
    pub fn seed(&self) -> u64 {
        self.inner.scenario.seed
    }

    /// The robots, in scenario order.
    pub fn robots(&self) -> &[RobotModel] {
        &self.inner.robots
    }

    /// The obstacles, in scenario order.
    pub fn obstacles(&self) -> &[ObstacleModel] {
        &self.inner.obstacles
    }

    /// The index of the robot with id `id`.
    pub fn robot_index(&self, id: &str) -> Option<usize> {
        self.inner.robots.iter().position(|r| r.id == id)
    }

    /// The pool's walls, or `None` in open water.
    pub fn pool(&self) -> Option<PoolBounds> {
        self.inner.pool
    }

    /// The nominal overhead camera (before the UAV's hover drift).
    pub fn camera(&self) -> &CameraModel {
        &self.inner.camera
    }

    /// The sensing configuration.
    pub fn sensing(&self) -> &SensingConfig {
        &self.inner.scenario.sensing
    }

    /// The sensing mode.
    pub fn sensing_mode(&self) -> SensingMode {
        self.inner.scenario.sensing.mode
    }

    /// The controller configuration every robot's built-in controller uses, with what the
    /// file leaves open resolved (the observer's measurement noise, from the sensing mode).
    pub fn controller(&self) -> &ControllerConfig {
        &self.inner.controller
    }

    /// The disturbance currents.
    pub fn currents(&self) -> &CurrentsConfig {
        &self.inner.scenario.currents
    }

    /// Simulated duration, s.
    pub fn duration_s(&self) -> f64 {
        self.inner.scenario.duration_s
    }

    /// Physics step, s.
    pub fn physics_dt_s(&self) -> f64 {
        self.inner.scenario.physics_dt_s
    }

    /// Control period T, s.
    pub fn control_period_s(&self) -> f64 {
        self.inner.scenario.control_period_s
    }

    /// Physics steps per control period (≥ 1).
    pub fn physics_steps_per_control(&self) -> u32 {
        self.inner.physics_steps_per_control
    }

    /// Control steps in the run.
    pub fn control_steps(&self) -> u64 {
        self.inner.control_steps
    }

    /// A seed for random stream `stream`, item `index`, derived from the scenario's seed.
    pub fn derived_seed(&self, stream: u64, index: u64) -> u64 {
        self.inner.scenario.derived_seed(stream, index)
    }

    /// The scenario's `[[variants]]`.
    pub fn variants(&self) -> &[VariantConfig] {
        &self.inner.scenario.variants
    }

    /// Variant `v`: this scenario with `v.set` applied, validated and compiled, without variants.
    pub fn variant(&self, v: &VariantConfig) -> Result<Model, ScenarioError> {
        let scenario = self.inner.scenario.variant(v)?;
        let warnings = crate::scenario::warnings(&scenario)
            .into_iter()
            .map(|issue| ScenarioIssue {
                severity: Severity::Warning,
                origin: IssueOrigin::Set {
                    arg: format!("variants `{}`", v.name),
                },
                field: issue.path,
                message: issue.message,
            })
            .collect();
        Ok(Self::compile(scenario, self.inner.source.clone(), warnings))
    }

    /// This model with another seed (everything else the same).
    pub fn with_seed(&self, seed: u64) -> Result<Model, ScenarioError> {
        self.edited(|s| s.seed = seed)
    }

    /// This model with its scenario changed by `edit` (validated again: a bad edit is an error).
    pub fn edited(&self, edit: impl FnOnce(&mut Scenario)) -> Result<Model, ScenarioError> {
        let mut scenario = self.inner.scenario.clone();
        edit(&mut scenario);
        Self::from_scenario(scenario, &self.inner.source)
    }
}

/// `config` with the observer's measurement noise taken from `sensing` where the file gives none:
/// ground truth is trusted, `noisy` readings carry their configured noise, the camera loop's
/// estimates the filter's fix noise.
fn resolve_controller(
    config: &ControllerConfig,
    sensing: &SensingConfig,
    period_s: f64,
) -> ControllerConfig {
    let (position_sigma_m, velocity_sigma_mps) = match sensing.mode {
        SensingMode::Truth => (TRUTH_OBSERVER_SIGMA, TRUTH_OBSERVER_SIGMA),
        SensingMode::Noisy => (
            sensing.noise.position_sigma_m.max(TRUTH_OBSERVER_SIGMA),
            sensing.noise.velocity_sigma_mps.max(TRUTH_OBSERVER_SIGMA),
        ),
        SensingMode::Camera => (
            sensing.filter.position_sigma_m.max(TRUTH_OBSERVER_SIGMA),
            CAMERA_OBSERVER_VELOCITY_SIGMA_MPS,
        ),
    };
    let latency_steps = match sensing.mode {
        SensingMode::Noisy => (sensing.noise.latency_s / period_s).round().max(0.0) as usize,
        _ => 0,
    };
    ControllerConfig {
        observer_latency_steps: Some(config.observer_latency_steps.unwrap_or(latency_steps)),
        observer_position_sigma_m: Some(
            config.observer_position_sigma_m.unwrap_or(position_sigma_m),
        ),
        observer_velocity_sigma_mps: Some(
            config
                .observer_velocity_sigma_mps
                .unwrap_or(velocity_sigma_mps),
        ),
        ..config.clone()
    }
}
