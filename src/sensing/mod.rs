//! Sensing: what the controllers are allowed to know, built from the world's ground truth.
//!
//! * `truth` hands the ground truth through unchanged.
//! * `noisy` ([`NoisySensor`]): truth delayed by `latency_s`, with white Gaussian noise.
//! * `camera`: the UAV loop of SPEC §7. The lead renders a frame whenever [`Sensing::frame_due`]
//!   says so and hands it to [`Sensing::observe_frame`]; the [`Tracker`] finds each body and the
//!   Appendix A filter ([`TrackFilter`]) of each body fuses the fix. Between frames the filters
//!   only predict: [`Sensing::sense`] (control rate) reads every filter at the control instant.
//!   Robots' depth comes from a noisy pressure sensor (through [`DepthFilter`]), their yaw and yaw
//!   rate from a noisy IMU; obstacles' depth is known from the scenario (their paths), as the
//!   camera cannot see it.
//!
//! Tracks start from the scenario's start positions (the deployment is known) with unknown
//! velocity. A track whose fixes are rejected `REINIT_AFTER_REJECTIONS` times running, by
//! mutually consistent fixes, is restarted at them; one without an accepted fix for
//! `lost_after_frames` frames is lost and searched for over the whole frame.
//!
//! The estimates are the only view of the world that planning and control get.

mod camera;
mod estimator;
mod frame_source;
mod noisy;
pub mod render;
pub mod synthetic;
mod vision;

pub use camera::CameraModel;
pub use estimator::{wrap_angle, DepthFilter, FilterParams, TrackFilter, UpdateOutcome};
pub use frame_source::{scene_bodies, FrameSource};
pub use noisy::NoisySensor;
pub use render::{marker_rgb, BodyKind, RenderError, Renderer, Scene, SceneBody};
pub use vision::{Appearance, Detection, DetectionStatus, RejectReason, Target, Tracker};

use image::RgbImage;
use nalgebra::{SymmetricEigen, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::control::{BodyEstimate, RobotEstimate};
use crate::scenario::{FilterConfig, Scenario, SensingMode};
use crate::world::BodyState;

/// Random stream of `noisy` mode.
const NOISY_SEED_STREAM: u64 = 0x4e4f_4953_5931;
/// Random stream of the on-board sensors (pressure, IMU) in `camera` mode.
const ONBOARD_SEED_STREAM: u64 = 0x494d_5550_5253;
/// Consecutive rejected (but mutually consistent) fixes that restart a track.
const REINIT_AFTER_REJECTIONS: u32 = 3;
/// Fastest plausible body, m/s (consistency of fixes that restart a track).
const MAX_SPEED_MPS: f64 = 1.0;
/// Largest search radius of a tracked body, m.
const MAX_SEARCH_RADIUS_M: f64 = 1.0;
/// Position standard deviation of a track started from the scenario, m.
const START_SIGMA_M: f64 = 0.05;

/// The estimates of every body at one control step.
#[derive(Debug, Clone, Default)]
pub struct Estimates {
    /// Robots, in scenario order.
    pub robots: Vec<RobotEstimate>,
    /// Obstacles, in scenario order.
    pub obstacles: Vec<BodyEstimate>,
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

/// Standard deviations of the on-board sensors.
#[derive(Debug, Clone, Copy)]
struct Onboard {
    depth_sigma_m: f64,
    yaw_sigma_rad: f64,
    yaw_rate_sigma_radps: f64,
}

fn sigma(x: f64) -> f64 {
    if x.is_finite() && x > 0.0 {
        x
    } else {
        0.0
    }
}

/// One body's track.
#[derive(Debug, Clone)]
struct BodyTrack {
    filter: TrackFilter,
    params: FilterParams,
    /// Frames since the last accepted fix.
    misses: u32,
    /// Consecutive rejected fixes, the last of them.
    rejections: u32,
    last_rejected: Option<(f64, Vector2<f64>)>,
}

impl BodyTrack {
    fn new(t_s: f64, xy: Vector2<f64>, params: FilterParams) -> Self {
        Self {
            filter: TrackFilter::new(t_s, xy, START_SIGMA_M, params),
            params,
            misses: 0,
            rejections: 0,
            last_rejected: None,
        }
    }

    fn lost(&self, cfg: &FilterConfig) -> bool {
        self.misses >= cfg.lost_after_frames.max(1)
    }

    /// 3σ of the plan position at `t_s`, m.
    fn search_radius_m(&self, t_s: f64) -> f64 {
        let c = self.filter.position_covariance_at(t_s);
        let l = SymmetricEigen::new(c).eigenvalues.max().max(0.0);
        (3.0 * l.sqrt()).min(MAX_SEARCH_RADIUS_M)
    }

    /// Fuse a fix, restarting the track where it was lost or consistently rejected, unless
    /// `may_restart` is false (the fix may belong to another body).
    fn fuse(
        &mut self,
        t_s: f64,
        z: Vector2<f64>,
        cfg: &FilterConfig,
        may_restart: bool,
    ) -> ObservationStatus {
        if self.lost(cfg) {
            // Still where the model says (e.g. after an occlusion): carry on.
            if self.filter.update_position(t_s, z).accepted() {
                self.misses = 0;
                self.rejections = 0;
                self.last_rejected = None;
                return ObservationStatus::Accepted;
            }
            if !may_restart {
                self.misses += 1;
                return ObservationStatus::Rejected(RejectReason::Occluded);
            }
            self.restart(t_s, z);
            return ObservationStatus::Restarted;
        }
        match self.filter.update_position(t_s, z) {
            UpdateOutcome::Accepted { .. } => {
                self.misses = 0;
                self.rejections = 0;
                self.last_rejected = None;
                ObservationStatus::Accepted
            }
            UpdateOutcome::Rejected { nis } => {
                self.misses += 1;
                let consistent = self.last_rejected.is_none_or(|(t0, z0)| {
                    (z - z0).norm()
                        <= MAX_SPEED_MPS * (t_s - t0).abs() + 5.0 * self.params.position_sigma_m
                });
                self.rejections = if consistent { self.rejections + 1 } else { 1 };
                let previous = self.last_rejected;
                self.last_rejected = Some((t_s, z));
                if self.rejections >= REINIT_AFTER_REJECTIONS && may_restart {
                    // The body is not where the model says: restart from the last two fixes.
                    self.restart_from(previous, t_s, z);
                    return ObservationStatus::Restarted;
                }
                ObservationStatus::Outlier { nis }
            }
        }
    }

    fn restart(&mut self, t_s: f64, z: Vector2<f64>) {
        self.restart_from(None, t_s, z);
    }

    fn restart_from(&mut self, previous: Option<(f64, Vector2<f64>)>, t_s: f64, z: Vector2<f64>) {
        let sp = self.params.position_sigma_m;
        self.filter = match previous {
            Some((t0, z0)) => {
                let mut f = TrackFilter::new(t0, z0, sp, self.params);
                let _ = f.update_position(t_s, z);
                f
            }
            None => TrackFilter::new(t_s, z, sp, self.params),
        };
        self.misses = 0;
        self.rejections = 0;
        self.last_rejected = None;
    }
}

/// The camera loop's state.
#[derive(Debug, Clone)]
struct CameraSensing {
    tracker: Tracker,
    filter_cfg: FilterConfig,
    onboard: Onboard,
    rng: ChaCha8Rng,
    frame_period_s: f64,
    next_frame_s: f64,
    robots: Vec<BodyTrack>,
    obstacles: Vec<BodyTrack>,
    depth: Vec<DepthFilter>,
    /// Obstacles' known depth and vertical velocity.
    obstacle_z: Vec<(f64, f64)>,
    obstacle_radius_m: Vec<f64>,
    /// Each robot's shell radius, m (its outline seen from above).
    robot_radius_m: Vec<f64>,
    last_report: Option<FrameReport>,
}

/// Turns ground truth into estimates according to the scenario's sensing mode.
#[derive(Debug, Clone)]
pub struct Sensing {
    mode: SensingMode,
    obstacle_radii_m: Vec<f64>,
    control_period_s: f64,
    steps: u64,
    noisy: NoisySensor,
    camera: CameraSensing,
}

impl Sensing {
    /// Sensing for `scenario`.
    pub fn new(scenario: &Scenario) -> Self {
        let cfg = &scenario.sensing;
        let fcfg = cfg.filter.clone();
        let mut tracker = Tracker::new(&cfg.tracker);
        let cam = CameraModel::nominal(&cfg.camera, scenario.pool.bounds().as_ref());
        // Templates for the bodies at their start depths, drawn now.
        let mut radii: Vec<f64> = scenario
            .robots
            .iter()
            .map(|r| {
                cfg.tracker.marker_radius_m
                    / cam.metres_per_pixel_at(r.start_m[2] + cfg.tracker.marker_height_m)
            })
            .collect();
        radii.extend(
            scenario
                .obstacles
                .iter()
                .map(|o| o.radius_m / cam.metres_per_pixel_at(o.path.start_m[2])),
        );
        tracker.prepare_templates(&radii);
        let xy = |p: &[f64; 3]| Vector2::new(p[0], p[1]);
        let onboard = Onboard {
            depth_sigma_m: sigma(cfg.noise.depth_sigma_m),
            yaw_sigma_rad: sigma(cfg.noise.yaw_sigma_rad),
            yaw_rate_sigma_radps: sigma(cfg.noise.yaw_rate_sigma_radps),
        };
        let rate = cfg.camera.rate_hz;
        let camera = CameraSensing {
            tracker,
            onboard,
            rng: ChaCha8Rng::seed_from_u64(scenario.derived_seed(ONBOARD_SEED_STREAM, 0)),
            frame_period_s: if rate.is_finite() && rate > 0.0 {
                1.0 / rate
            } else {
                f64::INFINITY
            },
            next_frame_s: 0.0,
            robots: scenario
                .robots
                .iter()
                .map(|r| BodyTrack::new(0.0, xy(&r.start_m), FilterParams::robot(&fcfg)))
                .collect(),
            obstacles: scenario
                .obstacles
                .iter()
                .map(|o| BodyTrack::new(0.0, xy(&o.path.start_m), FilterParams::obstacle(&fcfg)))
                .collect(),
            depth: scenario
                .robots
                .iter()
                .map(|r| {
                    DepthFilter::new(
                        0.0,
                        r.start_m[2],
                        onboard.depth_sigma_m,
                        fcfg.robot_accel_sigma_mps2,
                    )
                })
                .collect(),
            obstacle_z: scenario
                .obstacles
                .iter()
                .map(|o| (o.path.start_m[2], 0.0))
                .collect(),
            obstacle_radius_m: scenario.obstacles.iter().map(|o| o.radius_m).collect(),
            robot_radius_m: scenario
                .robots
                .iter()
                .map(|r| r.plant.collision_radius_m)
                .collect(),
            filter_cfg: fcfg,
            last_report: None,
        };
        Self {
            mode: cfg.mode,
            obstacle_radii_m: scenario
                .obstacles
                .iter()
                .map(|o| o.avoidance_radius())
                .collect(),
            control_period_s: scenario.control_period_s,
            steps: 0,
            noisy: NoisySensor::new(&cfg.noise, scenario.derived_seed(NOISY_SEED_STREAM, 0)),
            camera,
        }
    }

    /// The sensing mode.
    pub fn mode(&self) -> SensingMode {
        self.mode
    }

    /// Estimates at the next control step (k·T for the k-th call) from the true states.
    pub fn sense(&mut self, robots: &[BodyState], obstacles: &[BodyState]) -> Estimates {
        let t_s = self.steps as f64 * self.control_period_s;
        self.sense_at(t_s, robots, obstacles)
    }

    /// Estimates at `t_s` from the true states of robots and obstacles.
    pub fn sense_at(
        &mut self,
        t_s: f64,
        robots: &[BodyState],
        obstacles: &[BodyState],
    ) -> Estimates {
        self.steps += 1;
        match self.mode {
            SensingMode::Truth => self.estimates_of(robots, obstacles),
            SensingMode::Noisy => {
                let (r, o) = self.noisy.sense(t_s, robots, obstacles);
                self.estimates_of(&r, &o)
            }
            SensingMode::Camera => self.camera_estimates(t_s, robots, obstacles),
        }
    }

    fn estimates_of(&self, robots: &[BodyState], obstacles: &[BodyState]) -> Estimates {
        Estimates {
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
        }
    }

    /// True when a camera frame is due at `t_s` (frames at whole multiples of 1 / `rate_hz`).
    pub fn frame_due(&self, t_s: f64) -> bool {
        t_s + 1e-9 >= self.camera.next_frame_s
    }

    /// The report of the last frame observed.
    pub fn last_frame(&self) -> Option<&FrameReport> {
        self.camera.last_report.as_ref()
    }

    /// Track the bodies in `image`, taken at `t_s` by `camera`, and fuse the fixes.
    /// `robot_z_m` is each robot's true depth (world z) at `t_s`: the pressure sensor's noise is
    /// added here. Works in every mode (only `camera` mode uses the result).
    pub fn observe_frame(
        &mut self,
        t_s: f64,
        image: &RgbImage,
        camera: &CameraModel,
        robot_z_m: &[f64],
    ) -> &FrameReport {
        let c = &mut self.camera;
        let tcfg = c.tracker.config().clone();
        let palette = tcfg.marker_palette_rgb.len().max(1);
        let mut targets = Vec::with_capacity(c.robots.len() + c.obstacles.len());
        for (i, tr) in c.robots.iter().enumerate() {
            let n: f64 = c.rng.sample(StandardNormal);
            let z = robot_z_m
                .get(i)
                .copied()
                .unwrap_or_else(|| c.depth[i].z_at(t_s))
                + n * c.onboard.depth_sigma_m;
            targets.push(Target {
                appearance: Appearance::Marker(i % palette),
                plane_z_m: z + tcfg.marker_height_m,
                radius_m: tcfg.marker_radius_m,
                predicted_m: tr.filter.position_at(t_s),
                search_radius_m: tr.search_radius_m(t_s),
                lost: tr.lost(&c.filter_cfg),
                outline_radius_m: c.robot_radius_m[i],
                top_z_m: z + c.robot_radius_m[i],
            });
        }
        for (j, tr) in c.obstacles.iter().enumerate() {
            targets.push(Target {
                appearance: Appearance::Dark,
                plane_z_m: c.obstacle_z[j].0,
                radius_m: c.obstacle_radius_m[j],
                predicted_m: tr.filter.position_at(t_s),
                search_radius_m: tr.search_radius_m(t_s),
                lost: tr.lost(&c.filter_cfg),
                outline_radius_m: c.obstacle_radius_m[j],
                top_z_m: c.obstacle_z[j].0 + c.obstacle_radius_m[j],
            });
        }
        let detections = c.tracker.detect(image, camera, &targets);
        let nr = c.robots.len();
        // A fix may restart a track only if it is clearly its own: not split from a shared
        // blob, and not where another body of the same looks is expected.
        let may_restart: Vec<bool> = detections
            .iter()
            .enumerate()
            .map(|(k, d)| {
                let z = Vector2::new(d.position_m.x, d.position_m.y);
                !d.merged
                    && targets.iter().enumerate().all(|(j, o)| {
                        j == k
                            || o.appearance != targets[k].appearance
                            || (o.predicted_m - z).norm() > o.radius_m + targets[k].radius_m
                    })
            })
            .collect();
        let mut report = FrameReport {
            t_s,
            ..FrameReport::default()
        };
        let fcfg = c.filter_cfg.clone();
        for (k, d) in detections.iter().enumerate() {
            let track = if k < nr {
                &mut c.robots[k]
            } else {
                &mut c.obstacles[k - nr]
            };
            let (status, fix) = match d.status {
                DetectionStatus::Detected => {
                    let z = Vector2::new(d.position_m.x, d.position_m.y);
                    (
                        track.fuse(t_s, z, &fcfg, may_restart[k]),
                        Some(d.position_m),
                    )
                }
                DetectionStatus::Missed => {
                    track.misses += 1;
                    (ObservationStatus::Missed, None)
                }
                DetectionStatus::Rejected(r) => {
                    track.misses += 1;
                    (ObservationStatus::Rejected(r), None)
                }
            };
            let obs = BodyObservation {
                status,
                fix_m: fix,
                detection: *d,
            };
            if k < nr {
                report.robots.push(obs);
            } else {
                report.obstacles.push(obs);
            }
        }
        if c.frame_period_s.is_finite() {
            c.next_frame_s = ((t_s / c.frame_period_s + 1e-9).floor() + 1.0) * c.frame_period_s;
        }
        c.last_report = Some(report);
        c.last_report.get_or_insert_with(FrameReport::default)
    }

    fn camera_estimates(
        &mut self,
        t_s: f64,
        robots: &[BodyState],
        obstacles: &[BodyState],
    ) -> Estimates {
        let c = &mut self.camera;
        let on = c.onboard;
        let mut out = Estimates::default();
        for (i, s) in robots.iter().enumerate() {
            // Draw order: depth, yaw, yaw rate, per robot.
            let nz: f64 = c.rng.sample(StandardNormal);
            let ny: f64 = c.rng.sample(StandardNormal);
            let nr: f64 = c.rng.sample(StandardNormal);
            let yaw = wrap_angle(s.yaw_rad + ny * on.yaw_sigma_rad);
            let (Some(track), Some(depth)) = (c.robots.get_mut(i), c.depth.get_mut(i)) else {
                out.robots.push(robot_estimate(s));
                continue;
            };
            depth.update(t_s, s.position_m.z + nz * on.depth_sigma_m);
            if c.filter_cfg.heading_from_yaw {
                let _ = track.filter.update_heading(t_s, yaw);
            }
            let xy = track.filter.position_at(t_s);
            let v = track.filter.velocity_mps();
            out.robots.push(RobotEstimate {
                position_m: Vector3::new(xy.x, xy.y, depth.z_at(t_s)),
                velocity_mps: Vector3::new(v.x, v.y, depth.vz_mps()),
                yaw_rad: yaw,
                yaw_rate_radps: s.yaw_rate_radps + nr * on.yaw_rate_sigma_radps,
            });
        }
        for (j, s) in obstacles.iter().enumerate() {
            let radius = self.obstacle_radii_m.get(j).copied().unwrap_or(0.0);
            let Some(track) = c.obstacles.get(j) else {
                out.obstacles.push(BodyEstimate {
                    position_m: s.position_m,
                    velocity_mps: s.velocity_mps,
                    avoidance_radius_m: radius,
                    is_robot: false,
                });
                continue;
            };
            // The obstacle's depth is known (its path); the camera gives the plan.
            c.obstacle_z[j] = (s.position_m.z, s.velocity_mps.z);
            let xy = track.filter.position_at(t_s);
            let v = track.filter.velocity_mps();
            out.obstacles.push(BodyEstimate {
                position_m: Vector3::new(xy.x, xy.y, s.position_m.z),
                velocity_mps: Vector3::new(v.x, v.y, s.velocity_mps.z),
                avoidance_radius_m: radius,
                is_robot: false,
            });
        }
        out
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
