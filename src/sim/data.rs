//! The data of a run (MuJoCo's `mjData`): everything that changes while it is stepped, in one
//! value that can be copied. A snapshot is a copy; restoring one is an assignment.

use std::sync::Arc;

use image::RgbImage;
use nalgebra::Vector3;

use crate::actuation::Actuator;
use crate::control::{
    build_controller, BodyEstimate, Command, ControlInput, ControlStatus, Controller,
    ReferenceHorizon, RobotEstimate,
};
use crate::currents::CurrentField;
use crate::metrics::Metrics;
use crate::model::{CameraModel, Model};
use crate::sensing::{Estimates, FrameReport, Sensing};
use crate::world::{BodyState, World};

/// Random stream of the controllers (RS-AMPC's escape draws), one seed per robot.
pub(super) const CONTROLLER_SEED_STREAM: u64 = 0x434f_4e54;

/// The run's one clock. No stage keeps time of its own: each is told it from here.
///
/// Counters give the instants of the grids: control step k at k·T, physics step n at n·dt,
/// camera frame f due at f / `rate_hz`. The time the moving parts integrate over (the current
/// field, the obstacles' paths) is accumulated step by step, t ← t + dt, as MuJoCo does; it
/// agrees with n·dt to a few units in the last place.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Clock {
    /// Control steps taken.
    pub control_step: u64,
    /// Physics steps taken.
    pub physics_step: u64,
    /// Camera frames taken (drawn or skipped); frame k is due at k / `rate_hz`.
    pub frame: u64,
    /// Simulated time integrated over the physics steps taken (t ← t + dt), s.
    pub integrated_s: f64,
}

impl Clock {
    /// Simulated time at the present control step, s.
    pub fn time_s(&self, model: &Model) -> f64 {
        self.control_step as f64 * model.control_period_s()
    }

    /// Simulated time after the physics steps taken, on the physics grid (n·dt), s.
    pub fn physics_time_s(&self, model: &Model) -> f64 {
        self.physics_step as f64 * model.physics_dt_s()
    }

    /// One physics step of `dt_s`: the integrated time before and after it.
    pub fn tick(&mut self, dt_s: f64) -> (f64, f64) {
        let t0_s = self.integrated_s;
        self.physics_step += 1;
        self.integrated_s = t0_s + dt_s;
        (t0_s, self.integrated_s)
    }
}

/// Who decides a robot's command.
#[derive(Clone)]
pub enum Driver {
    /// A controller (the built-in one of the scenario, or yours).
    Controller(Box<dyn Controller>),
    /// A fixed command, held until changed (direct driving, e.g. by a learning agent).
    Command(Command),
}

impl Driver {
    /// Prediction steps of the reference it is given.
    pub fn horizon(&self) -> usize {
        match self {
            Self::Controller(c) => c.horizon(),
            Self::Command(_) => 0,
        }
    }
}

/// What one control step leaves for the outputs: the state at its start and what was decided.
#[derive(Debug, Clone, Default)]
pub struct StepRecord {
    /// Time at the start of the step, s.
    pub t_s: f64,
    /// True robot states at `t_s`.
    pub robots: Vec<BodyState>,
    /// True obstacle states at `t_s`.
    pub obstacles: Vec<BodyState>,
    /// Each robot's reference position at `t_s`, m.
    pub references_m: Vec<Vector3<f64>>,
    /// Each robot's command, N.
    pub commands: Vec<Command>,
    /// Water velocity at each robot at `t_s`, m/s.
    pub robot_currents_mps: Vec<Vector3<f64>>,
    /// Water velocity at each obstacle at `t_s`, m/s.
    pub obstacle_currents_mps: Vec<Vector3<f64>>,
    /// Each robot's control status.
    pub statuses: Vec<ControlStatus>,
    /// The estimates the controllers acted on at `t_s`.
    pub estimates: Estimates,
}

/// One camera frame of a step: when, through which camera, the bodies' true states, what the
/// tracker made of it (`camera` mode) and the image itself when it is kept (filming).
#[derive(Debug, Clone)]
pub struct FrameRecord {
    /// Frame number in the run (frame k is due at k / `rate_hz`).
    pub index: u64,
    /// Simulated time of the frame, s.
    pub t_s: f64,
    /// The camera that took it (with the UAV's drift, if any).
    pub camera: CameraModel,
    /// True robot states at `t_s`.
    pub robots: Vec<BodyState>,
    /// True obstacle states at `t_s`.
    pub obstacles: Vec<BodyState>,
    /// The tracker's and the filters' outcome per body (`camera` mode).
    pub report: Option<FrameReport>,
    /// The image, when the frame is kept ([`crate::Simulation::film`]).
    pub image: Option<Arc<RgbImage>>,
}

/// What a robot's controller sees at a control step (an owned [`ControlInput`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// Simulated time, s.
    pub t_s: f64,
    /// Control period T, s.
    pub period_s: f64,
    /// The robot's own estimate.
    pub robot: RobotEstimate,
    /// Its avoidance radius, m.
    pub avoidance_radius_m: f64,
    /// Reference over the horizon its controller asked for.
    pub reference: ReferenceHorizon,
    /// Obstacles, then the other robots, as estimated.
    pub neighbours: Vec<BodyEstimate>,
    /// The force commanded at the previous step, N.
    pub last_force_n: Vector3<f64>,
}

impl Observation {
    /// The borrowed form a [`Controller`] takes.
    pub fn input(&self) -> ControlInput<'_> {
        ControlInput {
            t_s: self.t_s,
            period_s: self.period_s,
            robot: &self.robot,
            avoidance_radius_m: self.avoidance_radius_m,
            reference: &self.reference,
            neighbours: &self.neighbours,
            last_force_n: self.last_force_n,
        }
    }
}

/// All mutable state of a run.
#[derive(Clone)]
pub struct Data {
    pub(super) clock: Clock,
    pub(super) world: World,
    pub(super) currents: CurrentField,
    pub(super) sensing: Sensing,
    pub(super) drivers: Vec<Driver>,
    pub(super) actuators: Vec<Actuator>,
    pub(super) commands: Vec<Command>,
    pub(super) last_force_n: Vec<Vector3<f64>>,
    pub(super) metrics: Metrics,
    /// Sensing at the present control time, for the next control stage.
    pub(super) estimates: Estimates,
    pub(super) last_step: Option<StepRecord>,
    /// The camera frames of the last step.
    pub(super) frames: Vec<FrameRecord>,
    pub(super) last_image: Option<Arc<RgbImage>>,
    /// Why the run cannot go on (a camera or controller failure), once it happened.
    pub(super) fault: Option<String>,
}

impl std::fmt::Debug for Data {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Data")
            .field("clock", &self.clock)
            .field("world", &self.world)
            .field("fault", &self.fault)
            .finish_non_exhaustive()
    }
}

impl Data {
    /// The data of `model` at t = 0, with the scenario's built-in controllers.
    pub fn new(model: &Model, reference_lengths_m: Vec<f64>) -> Self {
        let world = World::new(model);
        let mut sensing = Sensing::new(model);
        let robots = world.robot_states();
        let obstacles = world.obstacle_states();
        let estimates = sensing.sense(0.0, &robots, &obstacles);
        let n = model.robots().len();
        Self {
            clock: Clock::default(),
            currents: CurrentField::new(model.currents(), model.pool(), model.seed()),
            drivers: model
                .robots()
                .iter()
                .enumerate()
                .map(|(i, r)| {
                    Driver::Controller(build_controller(
                        model.controller(),
                        &r.plant,
                        model.derived_seed(CONTROLLER_SEED_STREAM, i as u64),
                    ))
                })
                .collect(),
            actuators: model
                .robots()
                .iter()
                .map(|r| Actuator::new(&r.actuation))
                .collect(),
            commands: vec![Command::default(); n],
            last_force_n: vec![Vector3::zeros(); n],
            metrics: Metrics::new(model, reference_lengths_m),
            estimates,
            last_step: None,
            frames: Vec::new(),
            last_image: None,
            fault: None,
            world,
            sensing,
        }
    }

    /// The clock.
    pub fn clock(&self) -> Clock {
        self.clock
    }

    /// The physics world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The current field.
    pub fn currents(&self) -> &CurrentField {
        &self.currents
    }

    /// The metrics so far.
    pub fn metrics(&self) -> &Metrics {
        &self.metrics
    }

    /// What the robots' controllers will see at the next control step.
    pub fn estimates(&self) -> &Estimates {
        &self.estimates
    }
}
