//! Control: turns estimates and references into body-force commands.
//!
//! `control` never sees the physics world: its inputs are the sensing stage's estimates and
//! the planning stage's reference horizon. Solver outcomes are status values
//! ([`ControlStatus`]), never panics; a [`Command`] that leaves here is always finite.

pub mod model;
pub mod mpc;
pub mod observer;
mod pd;
pub mod qp;
pub mod vo;

pub use mpc::{MpcController, MpcStats, MpcStepInfo, MpcVariant};
pub use pd::PdController;
pub use qp::{QpDump, QpForm};
// What a controller is given, as its producers define it.
pub use crate::planning::ReferenceHorizon;
pub use crate::sensing::{BodyEstimate, RobotEstimate};

use dyn_clone::DynClone;
use nalgebra::Vector3;

use crate::scenario::{ControllerConfig, ControllerKind, PlantConfig};

/// Everything a controller sees at one control step.
#[derive(Debug, Clone, Copy)]
pub struct ControlInput<'a> {
    /// Simulated time, s.
    pub t_s: f64,
    /// Control period T, s.
    pub period_s: f64,
    /// The robot's own estimate.
    pub robot: &'a RobotEstimate,
    /// Its avoidance radius, m.
    pub avoidance_radius_m: f64,
    /// Reference over the horizon.
    pub reference: &'a ReferenceHorizon,
    /// Obstacles and the other robots.
    pub neighbours: &'a [BodyEstimate],
    /// The force actually commanded at the previous step (τ_{k-1}), N.
    pub last_force_n: Vector3<f64>,
}

/// A body-force command in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// Force, N.
    pub force_n: Vector3<f64>,
    /// Yaw torque, N m.
    pub torque_z_nm: f64,
}

impl Command {
    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.force_n.iter().all(|v| v.is_finite()) && self.torque_z_nm.is_finite()
    }
}

/// How a control step went.
#[derive(Debug, Clone, PartialEq)]
pub enum ControlStatus {
    /// The command is the controller's own answer.
    Ok,
    /// The controller failed and a safe fallback command was sent; the reason says why.
    Fallback(String),
    /// The controller could not run at all (a user's controller raised an error): the
    /// simulation step fails with this reason and nothing reaches the physics.
    Error(String),
}

/// One control step's result.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlOutput {
    /// The command (always finite).
    pub command: Command,
    /// Whether it is the controller's answer or a fallback.
    pub status: ControlStatus,
    /// True when a soft (slack) constraint was active.
    pub slack_active: bool,
    /// Solver time, µs, when a solver ran.
    pub solve_us: Option<f64>,
    /// True when a QP was attempted and its answer could not be used (counted as a QP failure).
    pub qp_failed: bool,
    /// True when the robot is dodging a moving obstacle: its reference velocity lies inside an
    /// obstacle's velocity obstacle, so staying on the reference would bring the two within
    /// their radii inside the horizon. Station keeping is not measured while it dodges
    /// ([`crate::metrics::RobotSummary::hold_error_clear_m`]); a controller that never says so is
    /// measured all the time.
    pub avoiding: bool,
}

impl ControlOutput {
    /// A command that is the controller's own answer (no solver, no slack).
    pub fn from_command(command: Command) -> Self {
        Self {
            command,
            status: ControlStatus::Ok,
            slack_active: false,
            solve_us: None,
            qp_failed: false,
            avoiding: false,
        }
    }
}

/// A controller of one robot: the built-in ones, or yours ([`crate::Simulation::set_controller`]).
///
/// Each control step it is given what the robot's sensing and planning give it
/// ([`ControlInput`]: its own estimate, the reference over its horizon, the neighbours'
/// estimates, the last force) and returns a body-force command. A controller is `Clone` (any
/// `#[derive(Clone)]` type is), so that a snapshot of a simulation carries it with its state.
pub trait Controller: DynClone + Send {
    /// Prediction steps it wants in the reference horizon (0: only the sample at k = 0).
    fn horizon(&self) -> usize;
    /// One control step.
    fn step(&mut self, input: &ControlInput<'_>) -> ControlOutput;
    /// The QP of the latest step and its outcome, for controllers that solve one.
    fn last_qp(&self) -> Option<QpDump> {
        None
    }
    /// True when this controller's steps may run on another thread at the same time as other
    /// robots' (the built-in controllers: each step touches only its own state). The default is
    /// false: a controller that calls back into a host (a Python interpreter) is stepped on the
    /// simulation's own thread, robot after robot.
    fn parallel_safe(&self) -> bool {
        false
    }
}

dyn_clone::clone_trait_object!(Controller);

/// Build the controller `config` describes for a robot with `plant`; `seed` (derived per robot
/// from the scenario seed by the caller) drives RS-AMPC's random escape draws.
pub fn build_controller(
    config: &ControllerConfig,
    plant: &PlantConfig,
    seed: u64,
) -> Box<dyn Controller> {
    let variant = match config.kind {
        ControllerKind::Pd => return Box::new(PdController::new(config, plant)),
        ControllerKind::Mpc => MpcVariant::Mpc,
        ControllerKind::Ampc => MpcVariant::Ampc,
        ControllerKind::MoacAmpc => MpcVariant::MoacAmpc,
        ControllerKind::RsAmpc => MpcVariant::RsAmpc,
    };
    Box::new(MpcController::new(config, variant, seed))
}

/// Replace a non-finite command by zero force: the last line of defence before actuation.
pub fn sanitize(output: ControlOutput) -> ControlOutput {
    if output.command.is_finite() {
        return output;
    }
    let status = match output.status {
        ControlStatus::Error(e) => ControlStatus::Error(e),
        _ => ControlStatus::Fallback("non-finite command".to_string()),
    };
    ControlOutput {
        command: Command::default(),
        status,
        ..output
    }
}
