//! # shoal
//!
//! A physics-backed simulator of teams of bionic underwater spherical robots (USRs), after the
//! MOAC-AMPC paper (Li, Guo et al.): robots fly in formation in a pool under wall-reflected
//! disturbance currents, avoid moving obstacles and each other, and report what happened. It is
//! a testbed: bring your own controller, step the run yourself, snapshot it, compare.
//!
//! ## Stepping a run
//!
//! A scenario file is loaded and validated once into an immutable [`Model`]; a [`Simulation`]
//! holds everything that changes (its [`sim::Data`]) and advances one control period per
//! [`Simulation::step`]. Between steps you may put your own [`Controller`] on any robot, drive a
//! robot by direct [`Command`]s, read what each controller sees, the true state of every body,
//! the last camera frame and the metrics, and snapshot or restore the run:
//!
//! ```no_run
//! use shoal::control::{Command, ControlInput, ControlOutput, Controller};
//! use shoal::{Model, Simulation};
//!
//! #[derive(Clone)]
//! struct Hold; // a user's controller: push towards the first reference sample
//! impl Controller for Hold {
//!     fn horizon(&self) -> usize { 0 }
//!     fn step(&mut self, input: &ControlInput<'_>) -> ControlOutput {
//!         let error_m = input.reference.position_m[0] - input.robot.position_m;
//!         let force_n = (error_m * 4.0 - input.robot.velocity_mps * 6.0).map(|f| f.clamp(-1.5, 1.5));
//!         ControlOutput::from_command(Command { force_n, torque_z_nm: 0.0 })
//!     }
//! }
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let model = Model::load("scenarios/pool_formation.toml", &[("sensing.mode", "truth")])?;
//! let mut sim = Simulation::new(&model)?;
//! sim.set_controller("robot-1", Box::new(Hold))?;
//! let halfway = loop {
//!     sim.step()?;
//!     if sim.time_s() >= 20.0 { break sim.snapshot(); }
//! };
//! while !sim.finished() { sim.step()?; }
//! println!("robot-1 rmse {:.3} m", sim.summary().robots[0].tracking_rmse_m);
//! sim.restore(halfway)?; // and on again from 20 s, to the same bytes
//! # Ok(()) }
//! ```
//!
//! ## One control step
//!
//! The modules read in data-flow order; a step is an ordered list of named stages
//! (`(inputs) => (outputs)`), the controller hook between sensing and actuation:
//!
//! ```text
//! scenario ─► model ─► world (rapier3d, hydro) ◄── currents
//!                        │ truth
//!                        ▼
//!                    sensing ──► planning ──► control ──► actuation ──► world
//!                        │                                                │ pairs (parry)
//!                        └──────────────────► metrics ◄──────────────────┘
//!                                               │
//!                   summary ◄── sim ◄── driver ◄─ run / frames / check / plot / mcap_log / sweep
//!
//! control   (estimates, reference horizons)     => commands            <- controller hook
//! record    (world truth, references, commands) => step record, tracking metrics
//! for each physics step in the control period:
//!   currents  (t, robot states)                 => water velocity at each robot
//!   actuate   (commands, yaw)                   => applied wrenches
//!   physics   (wrenches, currents)              => world at t + dt, pair distances (parry)
//!   measure   (world, pairs, wrenches)          => metrics
//!   camera    (world truth, when a frame is due) => frame => tracker fixes => filters
//! sense     (world truth)                       => estimates for the next step
//! ```
//!
//! In `camera` mode, sensing is the paper's UAV loop: the world is rendered by wgpu
//! ([`sensing::render`], on a GPU or Mesa's software rasterizers), the vision tracker
//! ([`sensing::Tracker`]) finds each body in the frame, and an Appendix A Kalman filter per body
//! ([`sensing::TrackFilter`]) gives planning and control all they know.
//!
//! Setup errors are `Result`s ([`ScenarioError`], [`SimError`]); controller and vision
//! outcomes are status values the caller reads ([`control::ControlStatus`],
//! [`sensing::ObservationStatus`]).

#![warn(missing_docs)]

pub mod actuation;
pub mod check;
pub mod control;
pub mod currents;
pub mod driver;
pub mod frames;
#[doc(hidden)]
pub mod fuzzing;
pub mod hydro;
pub mod interrupt;
pub mod math;
pub mod mcap_log;
pub mod metrics;
pub mod model;
pub mod output;
pub mod planning;
pub mod plot;
pub mod run;
pub mod scenario;
pub mod sensing;
pub mod sim;
pub mod summary;
pub mod sweep;
pub mod world;

pub use control::{Command, ControlInput, ControlOutput, Controller};
pub use driver::{drive, Flow, Observer};
pub use model::{CameraModel, Model};
pub use run::{run_model, run_variants, RunOptions};
pub use scenario::{Override, Scenario, ScenarioError};
pub use sim::{Observation, SimError, Simulation, Snapshot, StepRecord, TrueState};
pub use summary::{RunStatus, Summary};
pub use world::BodyState;
