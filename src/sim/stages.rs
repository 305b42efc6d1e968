//! The stages of one control step, in order, each over `(&Model, &mut Data)`:
//!
//! ```text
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
//! The reference horizons come from planning ([`Reference`]), sampled at the control step's
//! time over each controller's own horizon.

use std::sync::Arc;

use image::RgbImage;
use nalgebra::Vector3;
use rayon::prelude::*;

use super::data::{Data, Driver, FrameRecord, Observation, StepRecord};
use super::SimError;
use crate::actuation::Actuator;
use crate::control::{sanitize, BodyEstimate, ControlOutput, ControlStatus};
use crate::currents::WakeSource;
use crate::metrics::PairKindLabel;
use crate::model::{CameraModel, Model};
use crate::planning::Reference;
use crate::sensing::{scene_bodies, Estimates, FrameSource};
use crate::world::{BodyState, PairKind};

/// What a step's camera stage may do: draw through `source`, keep every `film_every`-th frame.
pub(super) struct Camera<'a> {
    pub source: &'a mut FrameSource,
    pub film_every: Option<u64>,
}

/// Every body as the controllers see them: the obstacles, then the robots in order (robot j
/// at `obstacles.len() + j`).
fn bodies(estimates: &Estimates, model: &Model) -> Vec<BodyEstimate> {
    let mut out = Vec::with_capacity(estimates.obstacles.len() + estimates.robots.len());
    out.extend_from_slice(&estimates.obstacles);
    out.extend(
        estimates
            .robots
            .iter()
            .zip(model.robots())
            .map(|(r, spec)| BodyEstimate {
                position_m: r.position_m,
                velocity_mps: r.velocity_mps,
                avoidance_radius_m: spec.plant.avoidance_radius_m,
                is_robot: true,
            }),
    );
    out
}

/// Obstacles and the other robots as robot `i`'s controller sees them: `bodies` less robot i.
fn neighbours_of(i: usize, bodies: &[BodyEstimate], n_obstacles: usize) -> Vec<BodyEstimate> {
    let me = n_obstacles + i;
    let mut out = Vec::with_capacity(bodies.len().saturating_sub(1));
    out.extend_from_slice(&bodies[..me.min(bodies.len())]);
    out.extend_from_slice(bodies.get(me + 1..).unwrap_or(&[]));
    out
}

/// What robot `i`'s controller sees now, its reference sampled over `horizon` steps.
pub(super) fn observation(
    model: &Model,
    references: &[Reference],
    data: &Data,
    i: usize,
    horizon: usize,
) -> Observation {
    Seen::of(model, data).observation(model, references, i, horizon)
}

/// The parts of a step's data every robot's observation reads (shared between threads).
struct Seen<'a> {
    estimates: &'a Estimates,
    /// [`bodies`] of the estimates.
    bodies: Vec<BodyEstimate>,
    last_force_n: &'a [Vector3<f64>],
    t_s: f64,
}

impl<'a> Seen<'a> {
    fn of(model: &Model, d: &'a Data) -> Self {
        Seen {
            estimates: &d.estimates,
            bodies: bodies(&d.estimates, model),
            last_force_n: &d.last_force_n,
            t_s: d.clock.time_s(model),
        }
    }

    fn observation(
        &self,
        model: &Model,
        references: &[Reference],
        i: usize,
        horizon: usize,
    ) -> Observation {
        let (t_s, period_s) = (self.t_s, model.control_period_s());
        Observation {
            t_s,
            period_s,
            robot: self.estimates.robots[i],
            avoidance_radius_m: model.robots()[i].plant.avoidance_radius_m,
            reference: references[i].horizon(t_s, period_s, horizon),
            neighbours: neighbours_of(i, &self.bodies, self.estimates.obstacles.len()),
            last_force_n: self.last_force_n[i],
        }
    }
}

/// Every robot's observation, in robot order; on rayon's threads from
/// [`PARALLEL_CONTROL_MIN_ROBOTS`] robots (each copies the n − 1 neighbours' estimates: the
/// step's one all-pairs copy).
fn observations(model: &Model, references: &[Reference], d: &Data) -> Vec<Observation> {
    let horizons: Vec<usize> = d.drivers.iter().map(|dr| dr.horizon()).collect();
    let seen = Seen::of(model, d);
    let one = |i: usize| seen.observation(model, references, i, horizons[i]);
    if horizons.len() >= PARALLEL_CONTROL_MIN_ROBOTS {
        (0..horizons.len()).into_par_iter().map(one).collect()
    } else {
        (0..horizons.len()).map(one).collect()
    }
}

/// Robots from which the control stage steps controllers on rayon's threads: below this a
/// step's controllers cost less than handing them out.
const PARALLEL_CONTROL_MIN_ROBOTS: usize = 4;

/// Each driver's output for its observation, in robot order. The controllers' steps are
/// independent (each reads only its own observation and state), so when every controller says
/// [`crate::control::Controller::parallel_safe`] they run on rayon's threads; the outputs, and
/// everything computed from them, are the same bytes as in a sequential loop.
fn control_outputs(drivers: &mut [Driver], observations: &[Observation]) -> Vec<ControlOutput> {
    let step = |(driver, obs): (&mut Driver, &Observation)| match driver {
        Driver::Controller(c) => sanitize(c.step(&obs.input())),
        Driver::Command(command) => ControlOutput::from_command(*command),
    };
    let parallel = drivers.len() >= PARALLEL_CONTROL_MIN_ROBOTS
        && drivers.iter().all(|d| match d {
            Driver::Controller(c) => c.parallel_safe(),
            Driver::Command(_) => true,
        });
    if parallel {
        drivers
            .par_iter_mut()
            .zip(observations.par_iter())
            .map(step)
            .collect()
    } else {
        drivers.iter_mut().zip(observations).map(step).collect()
    }
}

/// One control period: every stage, in order.
pub(super) fn control_step(
    model: &Model,
    references: &[Reference],
    mut camera: Option<Camera<'_>>,
    d: &mut Data,
) -> Result<(), SimError> {
    let t_s = d.clock.time_s(model);
    let robots = d.world.robot_states();
    let obstacles = d.world.obstacle_states();

    // control: (estimates, reference horizons) => commands
    let observations = observations(model, references, d);
    let outputs = control_outputs(&mut d.drivers, &observations);
    let mut statuses = Vec::with_capacity(robots.len());
    let mut references_m = Vec::with_capacity(robots.len());
    for (i, (obs, out)) in observations.iter().zip(outputs).enumerate() {
        references_m.push(obs.reference.position_m[0]);
        if let ControlStatus::Error(message) = &out.status {
            return Err(SimError::Controller {
                robot: model.robots()[i].id.clone(),
                message: message.clone(),
            });
        }
        d.metrics.observe_control(i, t_s, &out);
        d.commands[i] = out.command;
        d.last_force_n[i] = out.command.force_n;
        statuses.push(out.status);
    }

    // record: (world truth, references, commands) => step record, tracking metrics
    let now_s = d.clock.integrated_s;
    let record = StepRecord {
        t_s,
        references_m,
        commands: d.commands.clone(),
        jet_thrusts_n: d.actuators.iter().map(Actuator::jet_thrusts_n).collect(),
        robot_currents_mps: robots
            .iter()
            .enumerate()
            .map(|(i, s)| d.currents.sample(&s.position_m, now_s, Some(i)))
            .collect(),
        obstacle_currents_mps: obstacles
            .iter()
            .map(|s| d.currents.sample(&s.position_m, now_s, None))
            .collect(),
        statuses,
        estimates: d.estimates.clone(),
        robots,
        obstacles,
    };
    // Tracking is sampled at control steps, against the reference at the same instant.
    for (i, (robot, reference_m)) in record.robots.iter().zip(&record.references_m).enumerate() {
        d.metrics
            .observe_tracking(i, t_s, &robot.position_m, reference_m);
    }

    d.frames.clear();
    let mut camera_fault = None;
    for _ in 0..model.physics_steps_per_control() {
        physics_step(model, d)?;
        if let (Some(cam), None) = (camera.as_mut(), &camera_fault) {
            camera_fault = camera_stage(model, cam, d).err();
        }
    }
    d.clock.control_step += 1;
    d.last_step = Some(record);

    // sense: (world truth) => estimates for the next step
    let t_next_s = d.clock.time_s(model);
    let robots = d.world.robot_states();
    let obstacles = d.world.obstacle_states();
    d.estimates = d.sensing.sense(t_next_s, &robots, &obstacles);
    match camera_fault {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// Largest |position| (m) and |velocity| (m/s) of a body before the run counts as diverged:
/// far beyond any validated scenario, where rapier's f32 state no longer means anything.
const DIVERGED_POSITION_M: f64 = 1e6;
const DIVERGED_SPEED_MPS: f64 = 1e4;

/// guard: (world) => an error when a body's state is not finite or has run away (the
/// integration diverged), before any metric or output sees it.
fn guard(model: &Model, d: &Data) -> Result<(), SimError> {
    let robots = d.world.robot_states();
    let obstacles = d.world.obstacle_states();
    let ids = model
        .robots()
        .iter()
        .map(|r| &r.id)
        .chain(model.obstacles().iter().map(|o| &o.id));
    for (s, id) in robots.iter().chain(&obstacles).zip(ids) {
        let ok = s
            .position_m
            .iter()
            .all(|v| v.is_finite() && v.abs() <= DIVERGED_POSITION_M)
            && s.velocity_mps
                .iter()
                .all(|v| v.is_finite() && v.abs() <= DIVERGED_SPEED_MPS)
            && s.yaw_rad.is_finite()
            && s.yaw_rate_radps.is_finite();
        if !ok {
            return Err(SimError::Diverged {
                body: id.clone(),
                t_s: d.clock.physics_time_s(model),
            });
        }
    }
    Ok(())
}

/// currents → actuate → physics → guard → measure, for one physics step.
fn physics_step(model: &Model, d: &mut Data) -> Result<(), SimError> {
    let dt_s = model.physics_dt_s();
    let states = d.world.robot_states();
    let n = states.len();

    // currents: (t, robot states) => water velocity at each robot
    let sources: Vec<WakeSource> = states
        .iter()
        .map(|s| WakeSource {
            position_m: s.position_m,
            velocity_mps: s.velocity_mps,
        })
        .collect();
    let (t0_s, t1_s) = d.clock.tick(dt_s);
    d.currents.advance(t0_s, dt_s, &sources);
    let water: Vec<Vector3<f64>> = states
        .iter()
        .enumerate()
        .map(|(i, s)| d.currents.sample(&s.position_m, t1_s, Some(i)))
        .collect();

    // actuate: (commands, yaw) => applied wrenches
    let mut wrenches = Vec::with_capacity(n);
    let mut saturated = Vec::with_capacity(n);
    for ((actuator, command), state) in d.actuators.iter_mut().zip(&d.commands).zip(&states) {
        let a = actuator.actuate(command, state.yaw_rad, dt_s);
        wrenches.push((a.force_world_n, a.torque_z_nm));
        saturated.push(a.saturated);
    }

    // physics: (wrenches, currents) => world at t + dt, pair distances
    let pairs = d.world.step(t0_s, t1_s, &wrenches, &water).to_vec();
    let t_after_s = d.clock.physics_time_s(model);
    guard(model, d)?;

    // measure: (world, pairs, wrenches) => metrics
    let robot_positions: Vec<Vector3<f64>> = d
        .world
        .robot_states()
        .iter()
        .map(|s| s.position_m)
        .collect();
    let obstacle_positions: Vec<Vector3<f64>> = d
        .world
        .obstacle_states()
        .iter()
        .map(|s| s.position_m)
        .collect();
    for (i, p) in robot_positions.iter().enumerate() {
        d.metrics
            .observe_physics(i, t_after_s, dt_s, p, &wrenches[i].0, saturated[i]);
    }
    for s in &pairs {
        let label = match s.kind {
            PairKind::RobotWall => {
                d.metrics.observe_wall(s.a, s.touching);
                continue;
            }
            PairKind::RobotRobot => PairKindLabel::RobotRobot,
            PairKind::RobotObstacle => PairKindLabel::RobotObstacle,
        };
        let b_position = match label {
            PairKindLabel::RobotRobot => robot_positions.get(s.b),
            PairKindLabel::RobotObstacle => obstacle_positions.get(s.b),
        };
        let positions = robot_positions.get(s.a).zip(b_position);
        if let Some(k) = d.metrics.pair_index(label, s.a, s.b) {
            d.metrics
                .observe_pair_at(k, t_after_s, s.centre_distance_m, s.touching, positions);
        }
    }
    Ok(())
}

/// camera: (world truth, t) => frame => tracker fixes => filters, when a frame is due.
fn camera_stage(model: &Model, cam: &mut Camera<'_>, d: &mut Data) -> Result<(), SimError> {
    let t_s = d.clock.physics_time_s(model);
    let period_s = 1.0 / model.sensing().camera.rate_hz;
    if t_s + 1e-9 < d.clock.frame as f64 * period_s {
        return Ok(());
    }
    let index = d.clock.frame;
    d.clock.frame += 1;
    let keep = cam.film_every.is_some_and(|k| index.is_multiple_of(k));
    let tracking = d.sensing.camera_mut().is_some();
    if !tracking && !keep {
        // Filming only: draw just the frames that are kept.
        return Ok(());
    }
    let robots = d.world.robot_states();
    let obstacles = d.world.obstacle_states();
    let nominal = model.camera();
    let (image, taken_by) = draw(model, cam.source, &robots, &obstacles, t_s, index)?;
    let report = d.sensing.camera_mut().map(|c| {
        let z: Vec<f64> = robots.iter().map(|s| s.position_m.z).collect();
        // The tracker knows only the nominal camera, not the UAV's drift.
        c.observe_frame(t_s, &image, nominal, &z)
    });
    if let Some(report) = &report {
        let truth: Vec<Vector3<f64>> = robots
            .iter()
            .chain(obstacles.iter())
            .map(|s| s.position_m)
            .collect();
        // Inside the view: the centre projects into the image of the camera that took it.
        let (w, h) = (f64::from(taken_by.width_px), f64::from(taken_by.height_px));
        let in_view: Vec<bool> = truth
            .iter()
            .map(|p| {
                taken_by
                    .pixel_from_world(p)
                    .is_some_and(|px| (0.0..w).contains(&px.x) && (0.0..h).contains(&px.y))
            })
            .collect();
        d.metrics.observe_frame(report, &truth, &in_view);
    }
    let image = Arc::new(image);
    d.frames.push(FrameRecord {
        index,
        t_s,
        camera: taken_by,
        robots,
        obstacles,
        report,
        image: keep.then(|| Arc::clone(&image)),
    });
    d.last_image = Some(image);
    Ok(())
}

/// Frame `index` at `t_s` of the bodies in their true states, and the camera that took it.
fn draw(
    model: &Model,
    source: &mut FrameSource,
    robots: &[BodyState],
    obstacles: &[BodyState],
    t_s: f64,
    index: u64,
) -> Result<(RgbImage, CameraModel), SimError> {
    let bodies = scene_bodies(model, robots, obstacles);
    let taken_by = source.camera_for_frame(model.camera(), index);
    let image = source
        .draw(model.pool(), &bodies, t_s, index, &taken_by)
        .map_err(|e| {
            tracing::error!(error = %e, frame = index, "the camera failed; no more frames");
            SimError::CameraFrame(format!("camera frame {index} at t = {t_s:.3} s: {e}"))
        })?;
    Ok((image, taken_by))
}

/// The frame the camera would take now (the next frame's index, the present time), drawn
/// without changing the data.
pub(super) fn frame_now(
    model: &Model,
    source: &mut FrameSource,
    d: &Data,
) -> Result<RgbImage, SimError> {
    let (robots, obstacles) = truth(d);
    let t_s = d.clock.physics_time_s(model);
    draw(model, source, &robots, &obstacles, t_s, d.clock.frame).map(|(image, _)| image)
}

/// The true states of every body now (robots, obstacles).
pub(super) fn truth(d: &Data) -> (Vec<BodyState>, Vec<BodyState>) {
    (d.world.robot_states(), d.world.obstacle_states())
}
