//! Sensing: what the controllers are allowed to know, built from the world's ground truth.
//!
//! [`Sensing`] is one value per mode:
//! * `truth` hands the ground truth through unchanged;
//! * `noisy` ([`NoisySensor`]): truth delayed by `latency_s`, with white Gaussian noise;
//! * `camera` ([`CameraSensing`]): the UAV loop of SPEC §7. The simulation draws a frame
//!   (render, [`FrameSource`]) whenever one is due and hands it to
//!   [`CameraSensing::observe_frame`]: the vision [`Tracker`] finds each body and the Appendix A
//!   filter ([`TrackFilter`]) of each body fuses the fix; between frames the filters predict.
//!
//! The estimates ([`Estimates`]: [`RobotEstimate`], [`BodyEstimate`]) are the only view of the
//! world that planning and control get.

mod camera_loop;
mod estimator;
mod frame_source;
mod noisy;
pub mod render;
pub mod synthetic;
mod vision;

pub use crate::model::CameraModel;
pub use camera_loop::CameraSensing;
pub use estimator::{wrap_angle, DepthFilter, FilterParams, TrackFilter, UpdateOutcome};
pub use frame_source::{scene_bodies, FrameSource};
pub use noisy::NoisySensor;
pub use render::{marker_rgb, BodyKind, RenderError, Renderer, Scene, SceneBody};
pub use vision::{Appearance, Detection, DetectionStatus, RejectReason, Target, Tracker};

use nalgebra::Vector3;

use crate::model::Model;
use crate::scenario::SensingMode;
use crate::world::BodyState;

/// Random stream of `noisy` mode.
const NOISY_SEED_STREAM: u64 = 0x4e4f_4953_5931;

/// What the controller knows of its own robot (an estimate, not ground truth in general).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotEstimate {
    /// Position in the world frame, m.
    pub position_m: Vector3<f64>,
    /// Velocity in the world frame, m/s.
    pub velocity_mps: Vector3<f64>,
    /// Yaw about +z, rad.
    pub yaw_rad: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate_radps: f64,
}

/// Another body the robot must avoid (an obstacle or another robot), as estimated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyEstimate {
    /// Position in the world frame, m.
    pub position_m: Vector3<f64>,
    /// Velocity in the world frame, m/s.
    pub velocity_mps: Vector3<f64>,
    /// Avoidance radius, m.
    pub avoidance_radius_m: f64,
    /// True for another robot, false for an obstacle.
    pub is_robot: bool,
}

/// The diagonal of one body's camera-filter covariance at control time: the Appendix A
/// state [x, y, v, θ] (plan position, speed, course) and, for robots, the depth filter's z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimateVariance {
    /// Variance of the plan x, m².
    pub x_m2: f64,
    /// Variance of the plan y, m².
    pub y_m2: f64,
    /// Variance of the plan speed v, (m/s)².
    pub speed_m2ps2: f64,
    /// Variance of the course θ, rad².
    pub course_rad2: f64,
    /// Variance of the depth z (robots: the pressure-sensor filter), m².
    pub z_m2: Option<f64>,
}

/// The estimates of every body at one control step.
#[derive(Debug, Clone, Default)]
pub struct Estimates {
    /// Robots, in scenario order.
    pub robots: Vec<RobotEstimate>,
    /// Obstacles, in scenario order.
    pub obstacles: Vec<BodyEstimate>,
    /// The filters' variances of the robots, in scenario order (`camera` mode; empty in the
    /// modes without a filter).
    pub robot_variances: Vec<EstimateVariance>,
    /// The filters' variances of the obstacles, in scenario order (as `robot_variances`).
    pub obstacle_variances: Vec<EstimateVariance>,
}

/// What became of one body in one camera frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObservationStatus {
    /// Found and fused.
    Accepted,
    /// Not found; the filter predicts.
    Missed,
    /// The tracker saw something there but rejected it.
    Rejected(RejectReason),
    /// Found, but outside the filter's gate (squared Mahalanobis distance `nis`).
    Outlier {
        /// Normalised innovation squared.
        nis: f64,
    },
    /// Found after being lost, or restarted after consistent outliers: the track starts anew.
    Restarted,
}

/// One body in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyObservation {
    /// Outcome.
    pub status: ObservationStatus,
    /// The tracker's fix (world, m) when it found the body.
    pub fix_m: Option<Vector3<f64>>,
    /// The tracker's detection.
    pub detection: Detection,
}

/// Everything one frame gave.
#[derive(Debug, Clone, Default)]
pub struct FrameReport {
    /// Time of the frame, s.
    pub t_s: f64,
    /// Robots, in scenario order.
    pub robots: Vec<BodyObservation>,
    /// Obstacles, in scenario order.
    pub obstacles: Vec<BodyObservation>,
}

/// Turns ground truth into estimates: one value per sensing mode.
#[derive(Debug, Clone)]
pub enum Sensing {
    /// `truth`: the ground truth, unchanged.
    Truth {
        /// Obstacles' avoidance radii, m.
        obstacle_radii_m: Vec<f64>,
    },
    /// `noisy`: truth delayed and with noise.
    Noisy {
        /// The sensor.
        sensor: Box<NoisySensor>,
        /// Obstacles' avoidance radii, m.
        obstacle_radii_m: Vec<f64>,
    },
    /// `camera`: the UAV loop.
    Camera(Box<CameraSensing>),
}

impl Sensing {
    /// The sensing `model`'s mode asks for.
    pub fn new(model: &Model) -> Self {
        let obstacle_radii_m = model
            .obstacles()
            .iter()
            .map(|o| o.avoidance_radius_m)
            .collect();
        match model.sensing_mode() {
            SensingMode::Truth => Self::Truth { obstacle_radii_m },
            SensingMode::Noisy => Self::Noisy {
                sensor: Box::new(NoisySensor::new(
                    &model.sensing().noise,
                    model.derived_seed(NOISY_SEED_STREAM, 0),
                )),
                obstacle_radii_m,
            },
            SensingMode::Camera => Self::Camera(Box::new(CameraSensing::new(model))),
        }
    }

    /// The sensing mode.
    pub fn mode(&self) -> SensingMode {
        match self {
            Self::Truth { .. } => SensingMode::Truth,
            Self::Noisy { .. } => SensingMode::Noisy,
            Self::Camera(_) => SensingMode::Camera,
        }
    }

    /// The camera loop, in `camera` mode.
    pub fn camera_mut(&mut self) -> Option<&mut CameraSensing> {
        match self {
            Self::Camera(c) => Some(c),
            _ => None,
        }
    }

    /// Estimates at control time `t_s` from the true states of robots and obstacles.
    pub fn sense(&mut self, t_s: f64, robots: &[BodyState], obstacles: &[BodyState]) -> Estimates {
        match self {
            Self::Truth { obstacle_radii_m } => estimates_of(robots, obstacles, obstacle_radii_m),
            Self::Noisy {
                sensor,
                obstacle_radii_m,
            } => {
                let (r, o) = sensor.sense(t_s, robots, obstacles);
                estimates_of(&r, &o, obstacle_radii_m)
            }
            Self::Camera(c) => c.estimates(t_s, robots, obstacles),
        }
    }
}

fn estimates_of(robots: &[BodyState], obstacles: &[BodyState], radii_m: &[f64]) -> Estimates {
    Estimates {
        robots: robots.iter().map(robot_estimate).collect(),
        obstacles: obstacles
            .iter()
            .zip(radii_m)
            .map(|(s, r)| BodyEstimate {
                position_m: s.position_m,
                velocity_mps: s.velocity_mps,
                avoidance_radius_m: *r,
                is_robot: false,
            })
            .collect(),
        robot_variances: Vec::new(),
        obstacle_variances: Vec::new(),
    }
}

pub(crate) fn robot_estimate(s: &BodyState) -> RobotEstimate {
    RobotEstimate {
        position_m: s.position_m,
        velocity_mps: s.velocity_mps,
        yaw_rad: s.yaw_rad,
        yaw_rate_radps: s.yaw_rate_radps,
    }
}
