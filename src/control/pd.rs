//! PD tracker of the reference with damping feed-forward: the baseline controller (`pd`).

use nalgebra::Vector3;

use super::{Command, ControlInput, ControlOutput, ControlStatus, Controller};
use crate::math::wrap_angle;
use crate::scenario::{ControllerConfig, PlantConfig};

/// τ = Kp (p_ref − p) + Kd (v_ref − v) + D(v_ref), yaw held by a PD on the reference yaw.
#[derive(Debug, Clone)]
pub struct PdController {
    kp_npm: Vector3<f64>,
    kd_nspm: Vector3<f64>,
    yaw_kp: f64,
    yaw_kd: f64,
    feedforward: bool,
    linear_damping_nspm: Vector3<f64>,
    quadratic_damping_ns2pm2: Vector3<f64>,
}

impl PdController {
    /// A PD controller with the gains of `config`; feed-forward uses `plant`'s nominal damping.
    pub fn new(config: &ControllerConfig, plant: &PlantConfig) -> Self {
        Self {
            kp_npm: Vector3::from(config.kp_npm),
            kd_nspm: Vector3::from(config.kd_nspm),
            yaw_kp: config.yaw_kp_nmprad,
            yaw_kd: config.yaw_kd_nmsprad,
            feedforward: config.feedforward,
            linear_damping_nspm: Vector3::from(plant.linear_damping_nspm),
            quadratic_damping_ns2pm2: Vector3::from(plant.quadratic_damping_ns2pm2),
        }
    }
}

impl Controller for PdController {
    fn horizon(&self) -> usize {
        0
    }

    fn parallel_safe(&self) -> bool {
        true
    }

    fn step(&mut self, input: &ControlInput<'_>) -> ControlOutput {
        let (p_ref, v_ref) = match (
            input.reference.position_m.first(),
            input.reference.velocity_mps.first(),
        ) {
            (Some(p), Some(v)) => (*p, *v),
            _ => {
                return ControlOutput {
                    status: ControlStatus::Fallback("empty reference".to_string()),
                    ..ControlOutput::from_command(Command::default())
                }
            }
        };
        let e_p = p_ref - input.robot.position_m;
        let e_v = v_ref - input.robot.velocity_mps;
        let mut force = self.kp_npm.component_mul(&e_p) + self.kd_nspm.component_mul(&e_v);
        if self.feedforward {
            let drag = self.linear_damping_nspm.component_mul(&v_ref)
                + self
                    .quadratic_damping_ns2pm2
                    .component_mul(&v_ref.abs())
                    .component_mul(&v_ref);
            force += drag;
        }
        let e_yaw = wrap_angle(input.reference.yaw_rad - input.robot.yaw_rad);
        let torque = self.yaw_kp * e_yaw - self.yaw_kd * input.robot.yaw_rate_radps;
        ControlOutput::from_command(Command {
            force_n: force,
            torque_z_nm: torque,
        })
    }
}
