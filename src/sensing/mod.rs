//! Sensing: what the controllers are allowed to know, built from the world's ground truth.
//!
//! `truth` mode hands the ground truth through unchanged. The estimates are the only view of
//! the world that planning and control get.

mod camera;

pub use camera::CameraModel;

use crate::control::{BodyEstimate, RobotEstimate};
use crate::scenario::{Scenario, SensingMode};
use crate::world::BodyState;

/// The estimates of every body at one control step.
#[derive(Debug, Clone, Default)]
pub struct Estimates {
    /// Robots, in scenario order.
    pub robots: Vec<RobotEstimate>,
    /// Obstacles, in scenario order.
    pub obstacles: Vec<BodyEstimate>,
}

/// Turns ground truth into estimates according to the scenario's sensing mode.
#[derive(Debug, Clone)]
pub struct Sensing {
    mode: SensingMode,
    obstacle_radii_m: Vec<f64>,
}

impl Sensing {
    /// Sensing for `scenario`.
    pub fn new(scenario: &Scenario) -> Self {
        Self {
            mode: scenario.sensing.mode,
            obstacle_radii_m: scenario
                .obstacles
                .iter()
                .map(|o| o.avoidance_radius())
                .collect(),
        }
    }

    /// Estimates from the true states of robots and obstacles.
    pub fn sense(&mut self, robots: &[BodyState], obstacles: &[BodyState]) -> Estimates {
        match self.mode {
            // Placeholder until the camera work: noisy and camera modes see truth.
            SensingMode::Truth | SensingMode::Noisy | SensingMode::Camera => Estimates {
                robots: robots.iter().map(robot_estimate).collect(),
                obstacles: obstacles
                    .iter()
                    .zip(&self.obstacle_radii_m)
                    .map(|(s, r)| BodyEstimate {
                        position_m: s.position_m,
                        velocity_mps: s.velocity_mps,
                        avoidance_radius_m: *r,
                        is_robot: false,
                    })
                    .collect(),
            },
        }
    }
}

fn robot_estimate(s: &BodyState) -> RobotEstimate {
    RobotEstimate {
        position_m: s.position_m,
        velocity_mps: s.velocity_mps,
        yaw_rad: s.yaw_rad,
        yaw_rate_radps: s.yaw_rate_radps,
    }
}
