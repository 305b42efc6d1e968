//! # shoal
//!
//! A physics-backed simulator of teams of bionic underwater spherical robots (USRs), after the
//! MOAC-AMPC paper (Li, Guo et al.): robots fly in formation in a pool under wall-reflected
//! disturbance currents, avoid moving obstacles and each other, and report what happened.
//!
//! The modules read in data-flow order:
//!
//! ```text
//!  scenario ──► world (rapier3d) ◄── hydro, currents
//!                  │ truth
//!                  ▼
//!              sensing ──► planning ──► control ──► actuation ──► world
//!                  │                                                │ pairs (parry)
//!                  └────────────────► metrics ◄─────────────────────┘
//!                                       │
//!                      output / run / frames / plot / mcap_log / check
//! ```
//!
//! In `camera` mode, sensing is the paper's UAV loop: the world is rendered by wgpu
//! ([`sensing::render`], on a GPU or Mesa's software rasterizers), the vision tracker
//! ([`sensing::Tracker`]) finds each body in the frame, and an Appendix A Kalman filter per body
//! ([`sensing::TrackFilter`]) gives planning and control all they know.
//!
//! One control step of [`sim::Simulation::step`]:
//!
//! ```text
//! sense     (world truth)                 => estimates
//! plan      (t, references)               => reference horizons
//! control   (estimates, horizons)         => commands            <- controller hook
//! for each physics step in the control period:
//!   currents  (t, robot states)           => water velocity at each robot
//!   actuate   (commands, yaw)             => applied wrenches
//!   physics   (wrenches, currents)        => world at t + dt, pair distances (parry)
//!   measure   (world, pairs, wrenches)    => metrics
//!   camera    (world truth, when a frame is due) => frame => tracker fixes => filters
//! ```
//!
//! The validated [`scenario::Scenario`] is immutable; all mutable state lives in
//! [`sim::SimData`]. Setup errors are `Result`s; controller outcomes are status values.

#![warn(missing_docs)]

pub mod actuation;
pub mod check;
pub mod control;
pub mod currents;
pub mod frames;
pub mod hydro;
pub mod math;
pub mod mcap_log;
pub mod metrics;
pub mod output;
pub mod planning;
pub mod plot;
pub mod run;
pub mod scenario;
pub mod sensing;
pub mod sim;
pub mod world;
