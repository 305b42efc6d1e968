//! The simulation: the validated scenario (the model, immutable) and all mutable run state
//! (the data, in [`SimData`]), advanced one control step at a time by [`Simulation::step`].
//!
//! One control step is an ordered list of named stages:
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
//! In `camera` mode the frames come from the [`FrameSource`] the scenario picks (the wgpu
//! renderer, or the CPU ray caster) and the controller sees only the filters' estimates. Any run
//! can also keep its frames with their ground truth ([`Simulation::record_frames`]).

use nalgebra::Vector3;

use crate::actuation::Actuator;
use crate::control::{
    build_controller, sanitize, BodyEstimate, Command, ControlInput, ControlStatus, Controller,
};
use crate::currents::{CurrentField, WakeSource};
use crate::frames::{LabelBody, LabelShape, CATEGORY_OBSTACLE, CATEGORY_ROBOT};
use crate::metrics::{Metrics, PairKindLabel};
use crate::planning::Reference;
use crate::scenario::SensingMode;
use crate::scenario::{ObstacleShape, Scenario};
use crate::sensing::{
    scene_bodies, CameraModel, Estimates, FrameReport, FrameSource, ObservationStatus, RenderError,
    Sensing,
};
use crate::world::{BodyState, PairKind, World, WorldError};

/// Why a simulation could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The world could not be built from the scenario.
    #[error("cannot build the world: {0}")]
    World(#[from] WorldError),
    /// The camera's renderer could not start.
    #[error("cannot start the camera renderer: {0}")]
    Camera(#[from] RenderError),
}

/// What the tracker made of one camera frame, with the truth to judge it by (camera mode).
#[derive(Debug, Clone)]
pub struct FrameObservation {
    /// Frame number in the run.
    pub index: u64,
    /// The tracker's and the filters' outcome per body (robots, then obstacles).
    pub report: FrameReport,
    /// Every body's true position at the frame (robots, then obstacles), m.
    pub truth_m: Vec<Vector3<f64>>,
}

/// A camera frame kept for the outputs, with what it shows.
#[derive(Debug, Clone)]
pub struct CapturedFrame {
    /// Frame number in the run (0-based; frames at `index / rate_hz`).
    pub index: u64,
    /// Simulated time of the frame, s.
    pub t_s: f64,
    /// The image.
    pub image: image::RgbImage,
    /// The camera that took it (with the UAV's drift, if any).
    pub camera: CameraModel,
    /// Every body's true state and shape at `t_s`, for the labels.
    pub bodies: Vec<LabelBody>,
}

/// Random stream of the controllers (RS-AMPC's escape draws), one seed per robot.
const CONTROLLER_SEED_STREAM: u64 = 0x434f_4e54;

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
}

/// All mutable state of a run.
pub struct SimData {
    /// Simulated time, s.
    pub t_s: f64,
    /// Control steps taken.
    pub control_step: u64,
    /// Physics steps taken.
    pub physics_step: u64,
    world: World,
    currents: CurrentField,
    sensing: Sensing,
    references: Vec<Reference>,
    controllers: Vec<Box<dyn Controller>>,
    actuators: Vec<Actuator>,
    commands: Vec<Command>,
    last_force_n: Vec<Vector3<f64>>,
    metrics: Metrics,
    camera: Option<CameraLoop>,
}

/// The camera loop's state: the nominal camera, the frame source, the frames kept for the
/// outputs, and tracker statistics.
struct CameraLoop {
    camera: CameraModel,
    source: FrameSource,
    frame: u64,
    period_s: f64,
    /// Feed the frames to the tracker (`camera` mode).
    track: bool,
    /// Keep every k-th frame for [`Simulation::take_frames`].
    record_every: Option<u64>,
    recorded: Vec<CapturedFrame>,
    /// Keep every frame's tracker report for [`Simulation::take_observations`].
    keep_observations: bool,
    observations: Vec<FrameObservation>,
    stats: TrackerStats,
    /// The first error of the frame source; the camera stops there.
    fault: Option<String>,
}

impl CameraLoop {
    fn new(scenario: &Scenario, track: bool) -> Result<Self, RenderError> {
        let rate = scenario.sensing.camera.rate_hz;
        Ok(Self {
            camera: CameraModel::nominal(&scenario.sensing.camera, scenario.pool.bounds().as_ref()),
            source: FrameSource::for_scenario(scenario)?,
            frame: 0,
            period_s: if rate.is_finite() && rate > 0.0 {
                1.0 / rate
            } else {
                f64::INFINITY
            },
            track,
            record_every: None,
            recorded: Vec::new(),
            keep_observations: false,
            observations: Vec::new(),
            stats: TrackerStats::default(),
            fault: None,
        })
    }
}

/// How the vision tracker did against ground truth over a run (camera mode).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct TrackerStats {
    /// Camera frames processed.
    pub frames: u64,
    /// Fraction of body sightings (bodies × frames) the tracker fixed and the filter accepted.
    pub recall: f64,
    /// RMSE of the accepted fixes against the true positions (horizontal), m.
    pub rmse_m: f64,
    /// Fixes closer to another body's true position than to their own track's body.
    pub id_switches: u64,
    #[serde(skip)]
    sightings: u64,
    #[serde(skip)]
    accepted: u64,
    #[serde(skip)]
    sq_err_m2: f64,
}

/// A run in progress: the model and its data.
pub struct Simulation<'a> {
    model: &'a Scenario,
    data: SimData,
}

impl<'a> Simulation<'a> {
    /// Build the world, currents, controllers and actuators of `scenario` at t = 0.
    pub fn new(scenario: &'a Scenario) -> Result<Self, SimError> {
        let world = World::new(scenario)?;
        let references = Reference::for_scenario(scenario);
        let metrics = Metrics::new(scenario, references.iter().map(|r| r.length_m()).collect());
        let data = SimData {
            t_s: 0.0,
            control_step: 0,
            physics_step: 0,
            world,
            currents: CurrentField::new(&scenario.currents, scenario.pool.bounds(), scenario.seed),
            sensing: Sensing::new(scenario),
            controllers: scenario
                .robots
                .iter()
                .enumerate()
                .map(|(i, r)| {
                    build_controller(
                        &scenario.controller,
                        &r.plant,
                        scenario.derived_seed(CONTROLLER_SEED_STREAM, i as u64),
                    )
                })
                .collect(),
            actuators: scenario
                .robots
                .iter()
                .map(|r| Actuator::new(&r.actuation))
                .collect(),
            commands: vec![Command::default(); scenario.robots.len()],
            last_force_n: vec![Vector3::zeros(); scenario.robots.len()],
            references,
            metrics,
            camera: if scenario.sensing.mode == SensingMode::Camera {
                Some(CameraLoop::new(scenario, true)?)
            } else {
                None
            },
        };
        Ok(Self {
            model: scenario,
            data,
        })
    }

    /// The scenario being run.
    pub fn model(&self) -> &Scenario {
        self.model
    }

    /// The vision tracker's statistics so far (camera mode only).
    pub fn tracker_stats(&self) -> Option<TrackerStats> {
        self.data
            .camera
            .as_ref()
            .filter(|c| c.track)
            .map(|c| c.stats)
    }

    /// Keep every `every`-th camera frame (from the first) with its ground truth, for
    /// [`take_frames`](Self::take_frames). Runs that are not in `camera` mode start the
    /// scenario's camera for it (frames only; the controllers' sensing is unchanged).
    pub fn record_frames(&mut self, every: u64) -> Result<(), SimError> {
        let cam = match self.data.camera.as_mut() {
            Some(cam) => cam,
            None => self.data.camera.insert(CameraLoop::new(self.model, false)?),
        };
        cam.record_every = Some(every.max(1));
        Ok(())
    }

    /// Keep every camera frame's tracker report for [`take_observations`](Self::take_observations)
    /// (camera mode; otherwise there are none).
    pub fn keep_observations(&mut self) {
        if let Some(cam) = self.data.camera.as_mut() {
            cam.keep_observations = true;
        }
    }

    /// The tracker reports kept since the last call (see
    /// [`keep_observations`](Self::keep_observations)).
    pub fn take_observations(&mut self) -> Vec<FrameObservation> {
        self.data
            .camera
            .as_mut()
            .map(|c| std::mem::take(&mut c.observations))
            .unwrap_or_default()
    }

    /// The frames kept since the last call (see [`record_frames`](Self::record_frames)).
    pub fn take_frames(&mut self) -> Vec<CapturedFrame> {
        self.data
            .camera
            .as_mut()
            .map(|c| std::mem::take(&mut c.recorded))
            .unwrap_or_default()
    }

    /// What draws the camera frames (`wgpu: <adapter>` or `raycast (CPU)`), if there is a camera.
    pub fn frame_source(&self) -> Option<String> {
        self.data.camera.as_ref().map(|c| c.source.describe())
    }

    /// The first error of the camera's frame source, if it failed mid-run; the camera stops
    /// drawing from then on (in `camera` mode the filters only predict).
    pub fn fault(&self) -> Option<&str> {
        self.data.camera.as_ref().and_then(|c| c.fault.as_deref())
    }

    /// The run's metrics so far.
    pub fn metrics(&self) -> &Metrics {
        &self.data.metrics
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.data.t_s
    }

    /// Control steps taken so far.
    pub fn control_steps_done(&self) -> u64 {
        self.data.control_step
    }

    /// Physics steps taken so far.
    pub fn physics_steps_done(&self) -> u64 {
        self.data.physics_step
    }

    /// The QP robot `i`'s controller solved at its latest step (QP-based controllers only).
    pub fn last_qp(&self, i: usize) -> Option<crate::control::QpDump> {
        self.data.controllers.get(i).and_then(|c| c.last_qp())
    }

    /// True once the scenario's duration has been simulated.
    pub fn finished(&self) -> bool {
        self.data.control_step >= self.model.control_steps()
    }

    fn robot_states(&self) -> Vec<BodyState> {
        (0..self.data.world.robot_count())
            .map(|i| self.data.world.robot_state(i))
            .collect()
    }

    fn obstacle_states(&self) -> Vec<BodyState> {
        (0..self.data.world.obstacle_count())
            .map(|j| self.data.world.obstacle_state(j))
            .collect()
    }

    /// Advance one control period; returns the record of the step's start.
    pub fn step(&mut self) -> StepRecord {
        let model = self.model;
        let period_s = model.control_period_s;
        let dt_s = model.physics_dt_s;
        let t_s = self.data.t_s;

        // sense: (world truth) => estimates
        let robots = self.robot_states();
        let obstacles = self.obstacle_states();
        let estimates = self.data.sensing.sense(&robots, &obstacles);

        // plan: (t, references) => reference horizons
        let horizons: Vec<_> = self
            .data
            .references
            .iter()
            .zip(&self.data.controllers)
            .map(|(r, c)| r.horizon(t_s, period_s, c.horizon()))
            .collect();

        // control: (estimates, horizons) => commands
        let mut statuses = Vec::with_capacity(robots.len());
        for (i, horizon) in horizons.iter().enumerate() {
            let neighbours = neighbours_of(i, &estimates, model);
            let input = ControlInput {
                t_s,
                period_s,
                robot: &estimates.robots[i],
                avoidance_radius_m: model.robots[i].plant.avoidance_radius_m,
                reference: horizon,
                neighbours: &neighbours,
                last_force_n: self.data.last_force_n[i],
            };
            let out = sanitize(self.data.controllers[i].step(&input));
            self.data.metrics.observe_control(i, &out);
            self.data.commands[i] = out.command;
            self.data.last_force_n[i] = out.command.force_n;
            statuses.push(out.status);
        }

        let record = StepRecord {
            t_s,
            references_m: horizons
                .iter()
                .map(|h| h.position_m.first().copied().unwrap_or_else(Vector3::zeros))
                .collect(),
            commands: self.data.commands.clone(),
            robot_currents_mps: robots
                .iter()
                .enumerate()
                .map(|(i, s)| self.data.currents.sample(&s.position_m, Some(i)))
                .collect(),
            obstacle_currents_mps: obstacles
                .iter()
                .map(|s| self.data.currents.sample(&s.position_m, None))
                .collect(),
            statuses,
            robots,
            obstacles,
        };

        // tracking is sampled at control steps, against the reference at the same instant.
        for (i, r) in self.data.references.iter().enumerate() {
            self.data.metrics.observe_tracking(
                i,
                t_s,
                &record.robots[i].position_m,
                &record.references_m[i],
                &r.goal_m(),
                r.goal_tolerance_m(),
            );
        }

        for _ in 0..model.physics_steps_per_control() {
            self.physics_step(dt_s);
            self.camera_stage();
        }
        self.data.control_step += 1;
        self.data.t_s = self.data.control_step as f64 * period_s;
        record
    }

    /// camera: (world truth, t) => frame => tracker fixes => filters (when a frame is due).
    fn camera_stage(&mut self) {
        let model = self.model;
        let d = &mut self.data;
        let t_s = d.world.time_s();
        let Some(cam) = d.camera.as_mut() else {
            return;
        };
        if cam.fault.is_some() || t_s + 1e-9 < cam.frame as f64 * cam.period_s {
            return;
        }
        let robots: Vec<BodyState> = (0..d.world.robot_count())
            .map(|i| d.world.robot_state(i))
            .collect();
        let obstacles: Vec<BodyState> = (0..d.world.obstacle_count())
            .map(|j| d.world.obstacle_state(j))
            .collect();
        let index = cam.frame;
        cam.frame += 1;
        let keep = cam.record_every.is_some_and(|k| index % k == 0);
        if !cam.track && !keep {
            // Filming only: draw just the frames that are kept.
            return;
        }
        let bodies = scene_bodies(model, &robots, &obstacles);
        let taken_by = cam.source.camera_for_frame(&cam.camera, index);
        let image = match cam
            .source
            .draw(model.pool.bounds(), &bodies, t_s, index, &taken_by)
        {
            Ok(image) => image,
            Err(e) => {
                tracing::error!(error = %e, frame = index, "the camera failed; no more frames");
                cam.fault = Some(format!("camera frame {index} at t = {t_s:.3} s: {e}"));
                return;
            }
        };
        if keep {
            cam.recorded.push(CapturedFrame {
                index,
                t_s,
                image: image.clone(),
                camera: taken_by,
                bodies: label_bodies(model, &robots, &obstacles),
            });
        }
        if !cam.track {
            return;
        }
        let z: Vec<f64> = robots.iter().map(|s| s.position_m.z).collect();
        // The tracker knows only the nominal camera, not the UAV's drift.
        let report = d.sensing.observe_frame(t_s, &image, &cam.camera, &z);
        let truth: Vec<Vector3<f64>> = robots
            .iter()
            .chain(obstacles.iter())
            .map(|s| s.position_m)
            .collect();
        if cam.keep_observations {
            cam.observations.push(FrameObservation {
                index,
                report: report.clone(),
                truth_m: truth.clone(),
            });
        }
        let st = &mut cam.stats;
        st.frames += 1;
        for (k, obs) in report
            .robots
            .iter()
            .chain(report.obstacles.iter())
            .enumerate()
        {
            st.sightings += 1;
            let accepted = matches!(
                obs.status,
                ObservationStatus::Accepted | ObservationStatus::Restarted
            );
            if let (true, Some(fix)) = (accepted, obs.fix_m) {
                st.accepted += 1;
                let e = (fix - truth[k]).xy().norm();
                st.sq_err_m2 += e * e;
                let nearest = truth
                    .iter()
                    .enumerate()
                    .min_by(|a, b| (fix - a.1).xy().norm().total_cmp(&(fix - b.1).xy().norm()))
                    .map(|(n, _)| n);
                if nearest != Some(k) {
                    st.id_switches += 1;
                }
            }
        }
        st.recall = st.accepted as f64 / st.sightings.max(1) as f64;
        st.rmse_m = (st.sq_err_m2 / st.accepted.max(1) as f64).sqrt();
    }

    fn physics_step(&mut self, dt_s: f64) {
        let d = &mut self.data;
        let n = d.world.robot_count();
        let states: Vec<BodyState> = (0..n).map(|i| d.world.robot_state(i)).collect();

        // currents: (t, robot states) => water velocity at each robot
        let sources: Vec<WakeSource> = states
            .iter()
            .map(|s| WakeSource {
                position_m: s.position_m,
                velocity_mps: s.velocity_mps,
            })
            .collect();
        let field_t_s = d.currents.time_s();
        d.currents.advance(field_t_s, dt_s, &sources);
        let water: Vec<Vector3<f64>> = states
            .iter()
            .enumerate()
            .map(|(i, s)| d.currents.sample(&s.position_m, Some(i)))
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
        let pairs = d.world.step(&wrenches, &water).to_vec();
        d.physics_step += 1;
        let t_after_s = d.world.time_s();

        // measure: (world, pairs, wrenches) => metrics
        let robot_positions: Vec<Vector3<f64>> =
            (0..n).map(|i| d.world.robot_state(i).position_m).collect();
        let obstacle_positions: Vec<Vector3<f64>> = (0..d.world.obstacle_count())
            .map(|j| d.world.obstacle_state(j).position_m)
            .collect();
        for (i, p) in robot_positions.iter().enumerate() {
            d.metrics
                .observe_physics(i, dt_s, p, &wrenches[i].0, saturated[i]);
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
    }
}

/// Obstacles and the other robots as robot `i`'s controller sees them.
fn neighbours_of(i: usize, estimates: &Estimates, model: &Scenario) -> Vec<BodyEstimate> {
    let mut out: Vec<BodyEstimate> = estimates.obstacles.clone();
    for (j, r) in estimates.robots.iter().enumerate() {
        if j != i {
            out.push(BodyEstimate {
                position_m: r.position_m,
                velocity_mps: r.velocity_mps,
                avoidance_radius_m: model.robots[j].plant.avoidance_radius_m,
                is_robot: true,
            });
        }
    }
    out
}

/// The bodies at their true states, shaped for the frame labels (track ids: robots first).
fn label_bodies(model: &Scenario, robots: &[BodyState], obstacles: &[BodyState]) -> Vec<LabelBody> {
    let robot_labels = robots.iter().enumerate().map(|(i, s)| LabelBody {
        id: model.robot_id(i),
        track_id: i as u32,
        category_id: CATEGORY_ROBOT,
        position_m: s.position_m,
        velocity_mps: s.velocity_mps,
        yaw_rad: s.yaw_rad,
        shape: LabelShape::Robot(model.robots[i].plant.collision_radius_m),
    });
    let obstacle_labels = obstacles.iter().enumerate().map(|(j, s)| {
        let o = &model.obstacles[j];
        LabelBody {
            id: model.obstacle_id(j),
            track_id: (robots.len() + j) as u32,
            category_id: CATEGORY_OBSTACLE,
            position_m: s.position_m,
            velocity_mps: s.velocity_mps,
            yaw_rad: s.yaw_rad,
            shape: match (o.shape, o.height_m) {
                (ObstacleShape::Cylinder, Some(h)) => LabelShape::Cylinder(o.radius_m, h),
                _ => LabelShape::Ball(o.radius_m),
            },
        }
    });
    robot_labels.chain(obstacle_labels).collect()
}
