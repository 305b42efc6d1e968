//! The camera loop's state (SPEC §7): the vision tracker, the Appendix A filter of every
//! body, the robots' pressure sensors and IMUs.
//!
//! Each camera frame goes through [`CameraSensing::observe_frame`]: the [`Tracker`] finds each
//! body and its [`TrackFilter`] fuses the fix. Between frames the filters only predict:
//! [`CameraSensing::estimates`] (control rate) reads every filter at the control instant.
//! Robots' depth comes from a noisy pressure sensor (through [`DepthFilter`]), their yaw and yaw
//! rate from a noisy IMU; obstacles' depth is known from the scenario (their paths), as the
//! camera cannot see it.
//!
//! Tracks start from the scenario's start positions (the deployment is known) with unknown
//! velocity. A track whose fixes are rejected [`REINIT_AFTER_REJECTIONS`] times running, by
//! mutually consistent fixes, is restarted at them; one without an accepted fix for
//! `lost_after_frames` frames is lost and searched for over the whole frame.

use image::RgbImage;
use nalgebra::{SymmetricEigen, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::estimator::{wrap_angle, DepthFilter, FilterParams, TrackFilter, UpdateOutcome};
use super::vision::{Appearance, DetectionStatus, RejectReason, Target, Tracker};
use super::{
    robot_estimate, BodyEstimate, BodyObservation, EstimateVariance, Estimates, FrameReport,
    ObservationStatus, RobotEstimate,
};
use crate::model::{CameraModel, Model};
use crate::scenario::FilterConfig;
use crate::world::BodyState;

/// Random stream of the on-board sensors (pressure, IMU).
const ONBOARD_SEED_STREAM: u64 = 0x494d_5550_5253;
/// Consecutive rejected (but mutually consistent) fixes that restart a track.
pub const REINIT_AFTER_REJECTIONS: u32 = 3;
/// Fastest plausible body, m/s (consistency of fixes that restart a track).
const MAX_SPEED_MPS: f64 = 1.0;
/// Largest search radius of a tracked body, m.
const MAX_SEARCH_RADIUS_M: f64 = 1.0;
/// Position standard deviation of a track started from the scenario, m.
const START_SIGMA_M: f64 = 0.05;

/// Standard deviations of the on-board sensors.
#[derive(Debug, Clone, Copy)]
struct Onboard {
    depth_sigma_m: f64,
    yaw_sigma_rad: f64,
    yaw_rate_sigma_radps: f64,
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

/// The camera loop's state: tracker, filters and on-board sensors.
#[derive(Debug, Clone)]
pub struct CameraSensing {
    tracker: Tracker,
    filter_cfg: FilterConfig,
    onboard: Onboard,
    rng: ChaCha8Rng,
    robots: Vec<BodyTrack>,
    obstacles: Vec<BodyTrack>,
    depth: Vec<DepthFilter>,
    /// Obstacles' known depth and vertical velocity.
    obstacle_z: Vec<(f64, f64)>,
    obstacle_radius_m: Vec<f64>,
    obstacle_avoidance_radius_m: Vec<f64>,
    /// Each robot's shell radius, m (its outline seen from above).
    robot_radius_m: Vec<f64>,
}

impl CameraSensing {
    /// The camera loop of `model` (its mode is `camera`): tracks start at the bodies' start
    /// positions, templates are drawn for their start depths.
    pub fn new(model: &Model) -> Self {
        let cfg = model.sensing();
        let fcfg = cfg.filter.clone();
        let mut tracker = Tracker::new(&cfg.tracker);
        let cam = model.camera();
        // Templates for the bodies at their start depths, drawn now.
        let mut radii: Vec<f64> = model
            .robots()
            .iter()
            .map(|r| {
                cfg.tracker.marker_radius_m
                    / cam.metres_per_pixel_at(r.start_m.z + cfg.tracker.marker_height_m)
            })
            .collect();
        radii.extend(
            model
                .obstacles()
                .iter()
                .map(|o| o.geometry.radius_m() / cam.metres_per_pixel_at(o.path.start_m[2])),
        );
        tracker.prepare_templates(&radii, cam.width_px.min(cam.height_px));
        let xy = |p: &[f64; 3]| Vector2::new(p[0], p[1]);
        let onboard = Onboard {
            depth_sigma_m: cfg.noise.depth_sigma_m,
            yaw_sigma_rad: cfg.noise.yaw_sigma_rad,
            yaw_rate_sigma_radps: cfg.noise.yaw_rate_sigma_radps,
        };
        Self {
            tracker,
            onboard,
            rng: ChaCha8Rng::seed_from_u64(model.derived_seed(ONBOARD_SEED_STREAM, 0)),
            robots: model
                .robots()
                .iter()
                .map(|r| BodyTrack::new(0.0, r.start_m.xy(), FilterParams::robot(&fcfg)))
                .collect(),
            obstacles: model
                .obstacles()
                .iter()
                .map(|o| BodyTrack::new(0.0, xy(&o.path.start_m), FilterParams::obstacle(&fcfg)))
                .collect(),
            depth: model
                .robots()
                .iter()
                .map(|r| {
                    DepthFilter::new(
                        0.0,
                        r.start_m.z,
                        onboard.depth_sigma_m,
                        fcfg.robot_accel_sigma_mps2,
                    )
                })
                .collect(),
            obstacle_z: model
                .obstacles()
                .iter()
                .map(|o| (o.path.start_m[2], 0.0))
                .collect(),
            obstacle_radius_m: model
                .obstacles()
                .iter()
                .map(|o| o.geometry.radius_m())
                .collect(),
            obstacle_avoidance_radius_m: model
                .obstacles()
                .iter()
                .map(|o| o.avoidance_radius_m)
                .collect(),
            robot_radius_m: model
                .robots()
                .iter()
                .map(|r| r.plant.collision_radius_m)
                .collect(),
            filter_cfg: fcfg,
        }
    }

    /// Track the bodies in `image`, taken at `t_s` by `camera`, and fuse the fixes.
    /// `robot_z_m` is each robot's true depth (world z) at `t_s`: the pressure sensor's noise is
    /// added here.
    pub fn observe_frame(
        &mut self,
        t_s: f64,
        image: &RgbImage,
        camera: &CameraModel,
        robot_z_m: &[f64],
    ) -> FrameReport {
        let c = self;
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
        report
    }

    /// Every body's estimate at control time `t_s` (the on-board sensors read the truth
    /// `robots`; the camera's filters give the plan positions and velocities).
    pub fn estimates(
        &mut self,
        t_s: f64,
        robots: &[BodyState],
        obstacles: &[BodyState],
    ) -> Estimates {
        let c = self;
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
            out.robot_variances
                .push(variance(&track.filter, t_s, Some(depth.z_variance_at(t_s))));
            out.robots.push(RobotEstimate {
                position_m: Vector3::new(xy.x, xy.y, depth.z_at(t_s)),
                velocity_mps: Vector3::new(v.x, v.y, depth.vz_mps()),
                yaw_rad: yaw,
                yaw_rate_radps: s.yaw_rate_radps + nr * on.yaw_rate_sigma_radps,
            });
        }
        for (j, s) in obstacles.iter().enumerate() {
            let radius = c.obstacle_avoidance_radius_m.get(j).copied().unwrap_or(0.0);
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
            out.obstacle_variances
                .push(variance(&track.filter, t_s, None));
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

/// The logged diagonal of `filter`'s covariance at `t_s`, with the depth variance `z_m2`.
fn variance(filter: &TrackFilter, t_s: f64, z_m2: Option<f64>) -> EstimateVariance {
    let d = filter.variance_at(t_s);
    EstimateVariance {
        x_m2: d[0],
        y_m2: d[1],
        speed_m2ps2: d[2],
        course_rad2: d[3],
        z_m2,
    }
}
