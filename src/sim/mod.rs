//! The simulation: a [`Model`] (immutable) and its [`Data`] (everything that changes), stepped
//! one control period at a time by [`Simulation::step`] through the stages of `sim/stages.rs`:
//! control, record, then for each physics step currents, actuate, physics, measure and camera,
//! and last sense (the crate docs draw them with their inputs and outputs).
//!
//! Between steps a user may put their own controller on any robot
//! ([`Simulation::set_controller`]), drive a robot by direct commands
//! ([`Simulation::set_command`]), read what each controller sees
//! ([`Simulation::observation`]), the true state of every body ([`Simulation::state`]), the
//! last camera frame ([`Simulation::camera_frame`]) and the metrics so far
//! ([`Simulation::summary`]), and take or restore a snapshot ([`Simulation::snapshot`]): a copy
//! of the data that, restored into any simulation of the same model, steps on to the same bytes.

mod data;
mod stages;

pub use data::{Clock, Data, Driver, FrameRecord, Observation, StepRecord};

use std::time::{Duration, Instant};

use image::RgbImage;

use crate::control::{build_controller, Command, Controller, QpDump};
use crate::metrics::Metrics;
use crate::model::Model;
use crate::planning::Reference;
use crate::scenario::{ScenarioError, SensingMode};
use crate::sensing::{FrameSource, RenderError};
use crate::summary::{Provenance, RunStatus, Summary};
use crate::world::BodyState;

/// Why a simulation could not be set up, or a step could not be taken.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The camera's renderer could not start.
    #[error("cannot start the camera renderer: {0}")]
    Camera(#[from] RenderError),
    /// The camera failed while drawing a frame; the run cannot go on.
    #[error("{0}")]
    CameraFrame(String),
    /// A robot's controller could not run (a user's controller raised an error).
    #[error("the controller of {robot} failed: {message}")]
    Controller {
        /// The robot's id.
        robot: String,
        /// What it said.
        message: String,
    },
    /// No robot has this id.
    #[error("no robot `{id}` in the scenario (ids: {ids})")]
    UnknownRobot {
        /// As asked for.
        id: String,
        /// The scenario's robot ids.
        ids: String,
    },
    /// A direct command is not a finite force and torque.
    #[error("the command for {robot} is not finite: {command:?}")]
    BadCommand {
        /// The robot's id.
        robot: String,
        /// The command.
        command: Command,
    },
    /// The snapshot was taken of a simulation of another model.
    #[error("the snapshot belongs to another scenario (sha256 {theirs}, this one {ours})")]
    SnapshotMismatch {
        /// The snapshot's model hash.
        theirs: String,
        /// This simulation's model hash.
        ours: String,
    },
    /// The whole duration has been simulated.
    #[error("the run is finished (t = {t_s} s)")]
    Finished {
        /// Simulated time, s.
        t_s: f64,
    },
    /// A body's state stopped being finite or ran away: the integration diverged.
    #[error(
        "the physics diverged: {body}'s state is not finite or out of range at t = {t_s:.3} s"
    )]
    Diverged {
        /// The body's id.
        body: String,
        /// Simulated time, s.
        t_s: f64,
    },
    /// An earlier step failed; the run cannot go on.
    #[error("the run failed earlier: {0}")]
    Failed(String),
    /// A new seed does not make a valid scenario.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
}

/// A copy of a simulation's data: restore it into a simulation of the same model to go on from
/// there ([`Simulation::restore`]). It carries the robots' controllers, your own included.
#[derive(Clone, Debug)]
pub struct Snapshot {
    model_hash: String,
    data: Data,
}

impl Snapshot {
    /// Simulated time of the snapshot, s.
    pub fn time_s(&self, model: &Model) -> f64 {
        self.data.clock().time_s(model)
    }
}

/// Every body's true state (robots, then obstacles, in scenario order).
#[derive(Debug, Clone, PartialEq)]
pub struct TrueState {
    /// Simulated time, s.
    pub t_s: f64,
    /// Robots.
    pub robots: Vec<BodyState>,
    /// Obstacles.
    pub obstacles: Vec<BodyState>,
}

/// A run in progress: its model, the drawing resources and its data.
pub struct Simulation {
    model: Model,
    /// Planning's references, compiled from the model (immutable).
    references: Vec<Reference>,
    /// What draws the camera's frames (a resource, not state: a snapshot does not carry it).
    frames: Option<FrameSource>,
    /// Keep every k-th camera frame's image.
    film_every: Option<u64>,
    data: Data,
    /// Wall-clock time spent stepping (not deterministic).
    wall: Duration,
}

impl std::fmt::Debug for Simulation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Simulation")
            .field("scenario", &self.model.name())
            .field("data", &self.data)
            .finish_non_exhaustive()
    }
}

impl Simulation {
    /// A simulation of `model` at t = 0 with the scenario's built-in controllers. In `camera`
    /// mode the renderer starts here (an error when the scenario asks for wgpu and there is no
    /// adapter).
    pub fn new(model: &Model) -> Result<Self, SimError> {
        let references = Reference::for_model(model);
        let frames = match model.sensing_mode() {
            SensingMode::Camera => Some(FrameSource::for_model(model)?),
            _ => None,
        };
        let data = Data::new(model, references.iter().map(Reference::length_m).collect());
        Ok(Self {
            model: model.clone(),
            references,
            frames,
            film_every: None,
            data,
            wall: Duration::ZERO,
        })
    }

    /// The model being run.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The run's data (read only; step it with [`Simulation::step`]).
    pub fn data(&self) -> &Data {
        &self.data
    }

    /// Keep every `every`-th camera frame's image (from the first) in
    /// [`Simulation::frames`]. A run not in `camera` mode starts the scenario's camera for it
    /// (the controllers' sensing is unchanged).
    pub fn film(&mut self, every: u64) -> Result<(), SimError> {
        if self.frames.is_none() {
            self.frames = Some(FrameSource::for_model(&self.model)?);
        }
        self.film_every = Some(every.max(1));
        Ok(())
    }

    /// Advance one control period.
    ///
    /// An error (a camera that failed, a controller that raised) ends the run: the data keeps
    /// what happened up to it, [`Simulation::summary`] says `failed`, and later steps fail too.
    pub fn step(&mut self) -> Result<(), SimError> {
        if let Some(f) = &self.data.fault {
            return Err(SimError::Failed(f.clone()));
        }
        if self.finished() {
            return Err(SimError::Finished { t_s: self.time_s() });
        }
        let started = Instant::now();
        let camera = self.frames.as_mut().map(|source| stages::Camera {
            source,
            film_every: self.film_every,
        });
        let out = stages::control_step(&self.model, &self.references, camera, &mut self.data);
        self.wall += started.elapsed();
        if let Err(e) = &out {
            self.data.fault = Some(e.to_string());
        }
        out
    }

    /// True once the scenario's duration has been simulated.
    pub fn finished(&self) -> bool {
        self.data.clock.control_step >= self.model.control_steps()
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.data.clock.time_s(&self.model)
    }

    /// Control steps taken so far.
    pub fn control_steps_done(&self) -> u64 {
        self.data.clock.control_step
    }

    /// Physics steps taken so far.
    pub fn physics_steps_done(&self) -> u64 {
        self.data.clock.physics_step
    }

    /// The robot index of `id`, or the error that names the scenario's ids.
    pub fn robot_index(&self, id: &str) -> Result<usize, SimError> {
        self.model
            .robot_index(id)
            .ok_or_else(|| SimError::UnknownRobot {
                id: id.to_string(),
                ids: self
                    .model
                    .robots()
                    .iter()
                    .map(|r| r.id.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// Put `controller` on robot `id` from the next step on.
    pub fn set_controller(
        &mut self,
        id: &str,
        controller: Box<dyn Controller>,
    ) -> Result<(), SimError> {
        let i = self.robot_index(id)?;
        self.data.drivers[i] = Driver::Controller(controller);
        Ok(())
    }

    /// Put the scenario's built-in controller (fresh) back on robot `id`.
    pub fn set_builtin_controller(&mut self, id: &str) -> Result<(), SimError> {
        let i = self.robot_index(id)?;
        let plant = &self.model.robots()[i].plant;
        let seed = self
            .model
            .derived_seed(data::CONTROLLER_SEED_STREAM, i as u64);
        self.data.drivers[i] =
            Driver::Controller(build_controller(self.model.controller(), plant, seed));
        Ok(())
    }

    /// Drive robot `id` by `command` (world-frame force and yaw torque) from the next step on,
    /// instead of any controller; it holds until changed. Actuation still saturates it.
    pub fn set_command(&mut self, id: &str, command: Command) -> Result<(), SimError> {
        let i = self.robot_index(id)?;
        if !command.is_finite() {
            return Err(SimError::BadCommand {
                robot: id.to_string(),
                command,
            });
        }
        self.data.drivers[i] = Driver::Command(command);
        Ok(())
    }

    /// What robot `id`'s controller sees at the next step: its estimate, its reference over the
    /// horizon its controller asks for, the neighbours' estimates and its last force.
    pub fn observation(&self, id: &str) -> Result<Observation, SimError> {
        let i = self.robot_index(id)?;
        let horizon = self.data.drivers[i].horizon();
        Ok(stages::observation(
            &self.model,
            &self.references,
            &self.data,
            i,
            horizon,
        ))
    }

    /// What robot `id`'s controller sees at the next step, with the reference sampled over
    /// `horizon` steps (e.g. for a learning agent's observation).
    pub fn observation_with_horizon(
        &self,
        id: &str,
        horizon: usize,
    ) -> Result<Observation, SimError> {
        let i = self.robot_index(id)?;
        Ok(stages::observation(
            &self.model,
            &self.references,
            &self.data,
            i,
            horizon,
        ))
    }

    /// The true state of every body now.
    pub fn state(&self) -> TrueState {
        let (robots, obstacles) = stages::truth(&self.data);
        TrueState {
            t_s: self.time_s(),
            robots,
            obstacles,
        }
    }

    /// The record of the last step: the state at its start and what was commanded.
    pub fn last_step(&self) -> Option<&StepRecord> {
        self.data.last_step.as_ref()
    }

    /// The camera frames of the last step (`camera` mode, or filming).
    pub fn frames(&self) -> &[FrameRecord] {
        &self.data.frames
    }

    /// The last camera frame drawn (`camera` mode, or filming).
    pub fn camera_frame(&self) -> Option<&RgbImage> {
        self.data.last_image.as_deref()
    }

    /// What draws the camera frames (`wgpu: <adapter>` or `raycast (CPU)`), if there is a camera.
    pub fn frame_source(&self) -> Option<String> {
        self.frames.as_ref().map(FrameSource::describe)
    }

    /// The QP robot `i`'s controller solved at its latest step (QP-based controllers only).
    pub fn last_qp(&self, i: usize) -> Option<QpDump> {
        match self.data.drivers.get(i)? {
            Driver::Controller(c) => c.last_qp(),
            Driver::Command(_) => None,
        }
    }

    /// The run's metrics so far.
    pub fn metrics(&self) -> &Metrics {
        &self.data.metrics
    }

    /// A copy of the data: the state of every body, controller, filter, random stream and
    /// metric. Restored, it steps on to the same bytes.
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            model_hash: self.model.hash().to_string(),
            data: self.data.clone(),
        }
    }

    /// Go back (or forward) to `snapshot`, taken of a simulation of the same model.
    pub fn restore(&mut self, snapshot: Snapshot) -> Result<(), SimError> {
        if snapshot.model_hash != self.model.hash() {
            return Err(SimError::SnapshotMismatch {
                theirs: snapshot.model_hash,
                ours: self.model.hash().to_string(),
            });
        }
        self.data = snapshot.data;
        Ok(())
    }

    /// Start again at t = 0 with the built-in controllers; with `seed`, under that seed.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<(), SimError> {
        if let Some(seed) = seed.filter(|s| *s != self.model.seed()) {
            let model = self.model.with_seed(seed)?;
            let film = self.film_every;
            *self = Self::new(&model)?;
            if let Some(k) = film {
                self.film(k)?;
            }
            return Ok(());
        }
        let lengths = self.references.iter().map(Reference::length_m).collect();
        self.data = Data::new(&self.model, lengths);
        self.wall = Duration::ZERO;
        Ok(())
    }

    /// The summary so far: `complete` once finished, `failed` after an error, else `running`.
    /// It is what `summary.json` is written from.
    pub fn summary(&self) -> Summary {
        let m = &self.data.metrics;
        let status = match (&self.data.fault, self.finished()) {
            (Some(_), _) => RunStatus::Failed,
            (None, true) => RunStatus::Complete,
            (None, false) => RunStatus::Running,
        };
        let wall_time_s = self.wall.as_secs_f64();
        Summary {
            scenario: self.model.name().to_string(),
            seed: self.model.seed(),
            status,
            complete: status == RunStatus::Complete,
            stop_reason: self.data.fault.clone(),
            sim_time_s: self.time_s(),
            control_steps: self.control_steps_done(),
            physics_steps: self.physics_steps_done(),
            wall_time_s,
            real_time_factor: if wall_time_s > 0.0 {
                self.time_s() / wall_time_s
            } else {
                0.0
            },
            contacts: m.total_contacts(),
            wall_contacts: m.wall_contacts(),
            min_clearance_m: m.min_clearance_m(),
            robots: m.robot_summaries(),
            pairs: m.pair_summaries(),
            tracker: m.tracker_stats(),
            camera_renderer: self.frame_source(),
            frames_written: None,
            provenance: Some(Provenance::of(&self.model)),
        }
    }
}
